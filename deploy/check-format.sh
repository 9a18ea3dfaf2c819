#!/usr/bin/env bash
# Checks that every tracked C++ source and header follows .clang-format, with
# clang-format 14 (Debian 12's; other versions lay out some constructs
# differently, so CI pins the one install-deps.sh installs). Generated code
# (protoc's, CMake's) lives in build folders and is not tracked; the fuzz
# corpora are data. Prints each offending file with how many places in it
# differ and exits 1; exits 0 when every file is formatted, 2 when
# clang-format 14 is missing. CI runs it first (deploy/run-tests.sh).
# Fix a file: clang-format-14 -i FILE
set -euo pipefail
cd "$(dirname "$0")/.."

format=""
for candidate in clang-format-14 clang-format; do
  if command -v "$candidate" >/dev/null && "$candidate" --version | grep -q 'version 14\.'; then
    format=$candidate
    break
  fi
done
if [[ -z "$format" ]]; then
  echo "check-format: clang-format 14 not found (deploy/install-deps.sh installs it)" >&2
  exit 2
fi

mapfile -t files < <(git ls-files -- '*.h' '*.hpp' '*.c' '*.cc' '*.cpp' '*.cc.in' \
                       ':!:tests/fuzz/corpus/**')
if ((${#files[@]} == 0)); then
  echo "check-format: no sources found (not a git checkout?)" >&2
  exit 2
fi

# One diagnostic per place that differs: "FILE:LINE:COL: error: code should
# be clang-formatted [-Wclang-format-violations]".
diagnostics=$("$format" --dry-run -Werror --ferror-limit=0 "${files[@]}" 2>&1 >/dev/null || true)
offending=$(grep -E '^[^ ]+:[0-9]+:[0-9]+: error: ' <<<"$diagnostics" | cut -d: -f1 |
             sort | uniq -c || true)
if [[ -z "$offending" ]]; then
  if grep -q 'error' <<<"$diagnostics"; then
    echo "$diagnostics" >&2  # clang-format itself failed (a bad .clang-format, a missing file)
    exit 2
  fi
  echo "check-format: ${#files[@]} files formatted"
  exit 0
fi
echo "check-format: these files differ from .clang-format (places that differ, file):"
echo "$offending"
echo "check-format: $(wc -l <<<"$offending") of ${#files[@]} files;" \
     "fix with: $format -i FILE..."
exit 1
