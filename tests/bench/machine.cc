#include "tests/bench/machine.h"

#include <immintrin.h>
#include <sys/resource.h>

#include <algorithm>
#include <chrono>
#include <cstdint>
#include <cstring>
#include <thread>
#include <vector>

#include "server/engine/huge_buffer.h"
#include "server/engine/job_cost.h"

namespace relight::bench {
namespace {

using Clock = std::chrono::steady_clock;

// XOR-reduce 256-bit words: integer ops keep the loop free of floating-point
// dependencies, four accumulators hide latency, the result defeats DCE.
__attribute__((target("avx2"))) uint64_t ReadAvx2(const std::byte* p, std::size_t bytes) {
  const auto* v = reinterpret_cast<const __m256i*>(p);
  const std::size_t n = bytes / 32;
  __m256i a0 = _mm256_setzero_si256(), a1 = a0, a2 = a0, a3 = a0;
  std::size_t i = 0;
  for (; i + 4 <= n; i += 4) {
    a0 = _mm256_xor_si256(a0, _mm256_load_si256(v + i));
    a1 = _mm256_xor_si256(a1, _mm256_load_si256(v + i + 1));
    a2 = _mm256_xor_si256(a2, _mm256_load_si256(v + i + 2));
    a3 = _mm256_xor_si256(a3, _mm256_load_si256(v + i + 3));
  }
  const __m256i x = _mm256_xor_si256(_mm256_xor_si256(a0, a1), _mm256_xor_si256(a2, a3));
  alignas(32) uint64_t out[4];
  _mm256_store_si256(reinterpret_cast<__m256i*>(out), x);
  return out[0] ^ out[1] ^ out[2] ^ out[3];
}

uint64_t ReadScalar(const std::byte* p, std::size_t bytes) {
  const auto* v = reinterpret_cast<const uint64_t*>(p);
  uint64_t a0 = 0, a1 = 0, a2 = 0, a3 = 0;
  for (std::size_t i = 0; i + 4 <= bytes / 8; i += 4) {
    a0 ^= v[i];
    a1 ^= v[i + 1];
    a2 ^= v[i + 2];
    a3 ^= v[i + 3];
  }
  return a0 ^ a1 ^ a2 ^ a3;
}

}  // namespace

// The engine's own measurement, which the server's time model uses too.
double MeasureSgemmGflops(int m, int repeats) {
  return engine::MeasureGemmGflops(engine::Scalar::kFloat, m, repeats);
}

double MeasureDgemmGflops(int m, int repeats) {
  return engine::MeasureGemmGflops(engine::Scalar::kDouble, m, repeats);
}

double MeasureReadGbps(std::size_t bytes, int threads, int repeats) {
  threads = std::max(1, threads);
  const std::size_t share = bytes / static_cast<std::size_t>(threads) / 4096 * 4096;
  engine::HugeBuffer<std::byte> buf(share * static_cast<std::size_t>(threads));
  std::memset(buf.data(), 0x5a, buf.size());
  const bool avx2 = __builtin_cpu_supports("avx2");
  std::vector<uint64_t> sink(static_cast<std::size_t>(threads));
  double best = 1e30;
  for (int r = 0; r <= repeats; ++r) {  // r == 0 warms up
    std::vector<std::thread> pool;
    std::atomic<int> ready{0};
    std::atomic<bool> go{false};
    std::vector<double> took(static_cast<std::size_t>(threads));
    for (int t = 0; t < threads; ++t) {
      pool.emplace_back([&, t] {
        const std::byte* p = buf.data() + share * static_cast<std::size_t>(t);
        ready.fetch_add(1);
        while (!go.load()) {
        }
        const auto t0 = Clock::now();
        sink[static_cast<std::size_t>(t)] ^= avx2 ? ReadAvx2(p, share) : ReadScalar(p, share);
        took[static_cast<std::size_t>(t)] =
            std::chrono::duration<double>(Clock::now() - t0).count();
      });
    }
    while (ready.load() < threads) {
    }
    go.store(true);
    for (auto& th : pool) th.join();
    if (r > 0) best = std::min(best, *std::max_element(took.begin(), took.end()));
  }
  volatile uint64_t keep = 0;
  for (uint64_t s : sink) keep = keep ^ s;
  (void)keep;
  return double(share) * threads / best / 1e9;
}

double PeakRssMb() {
  rusage usage{};
  getrusage(RUSAGE_SELF, &usage);
  return double(usage.ru_maxrss) / 1024.0;  // ru_maxrss is KiB on Linux
}

}  // namespace relight::bench
