#!/usr/bin/env bash
# Builds the libFuzzer targets with clang (ASan + UBSan) into build-fuzz and
# runs each for a share of the given time, starting from the committed seed
# corpus (docs/robustness.md, "Fuzzing"). New inputs go to a scratch corpus;
# crashes are written to build-fuzz/findings/<target>/.
#
#   tests/fuzz/run-fuzz.sh [SECONDS_TOTAL (default 600)] [TARGET...]
#
# Targets: relight_fuzz_upload relight_fuzz_request relight_fuzz_photometry
# (default: all three, the time split evenly). Each run prints libFuzzer's final stats
# (stat::number_of_executed_units, ...); a summary line per target follows.
set -euo pipefail
root="$(cd "$(dirname "$0")/../.." && pwd)"
total="${1:-600}"
shift || true
targets=("$@")
[[ ${#targets[@]} -gt 0 ]] || targets=(relight_fuzz_upload relight_fuzz_request relight_fuzz_photometry)
build="$root/build-fuzz"
jobs="${RELIGHT_FUZZ_BUILD_JOBS:-2}"

nice -n 10 cmake -S "$root" -B "$build" -G Ninja -DCMAKE_BUILD_TYPE=RelWithDebInfo \
  -DCMAKE_CXX_COMPILER=/usr/bin/clang++ -DRELIGHT_FUZZ=ON >/dev/null
nice -n 10 ninja -C "$build" -j"$jobs" "${targets[@]}"

per=$((total / ${#targets[@]}))
for t in "${targets[@]}"; do
  scratch="$build/corpus/$t"
  findings="$build/findings/$t"
  mkdir -p "$scratch" "$findings"
  log="$build/$t.log"
  echo "== $t: ${per} s"
  # -rss_limit_mb: the targets never need much; a jump is a finding.
  ASAN_OPTIONS=detect_leaks=0 nice -n 10 "$build/tests/fuzz/$t" \
    -max_total_time="$per" -print_final_stats=1 -rss_limit_mb=2048 \
    -max_len=65536 -artifact_prefix="$findings/" \
    "$scratch" "$root/tests/fuzz/corpus/$t" 2>&1 | tee "$log" | grep -E "^#[0-9]+ +(INITED|DONE)|stat::|ERROR|SUMMARY" || true
  execs=$(grep -o 'stat::number_of_executed_units: [0-9]*' "$log" | awk '{print $2}' | tail -1)
  echo "== $t: ${execs:-?} executions in ${per} s, $(ls "$findings" | wc -l) finding(s) in $findings"
done
