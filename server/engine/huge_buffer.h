// HugeBuffer<T>: a move-only, uninitialised array for the large dense buffers
// of the engine (factors, couplings, right-hand-side blocks).
//
// Why not std::vector: first touch of fresh memory in 4 KiB pages is slow on
// the virtual machines relight targets, so a factor-sized buffer would spend
// longer in page faults than in the solves that use it (docs/performance.md,
// "First touch of fresh memory"). The buffer is 2 MiB aligned and advised with
// MADV_HUGEPAGE, which makes first touch an order of magnitude faster and
// cuts TLB misses of the bandwidth-bound solves. Elements are not
// initialised: every user writes the whole buffer before reading it.
// Not thread-safe for concurrent mutation; const access from many threads is.
#pragma once

#include <sys/mman.h>

#include <cstddef>
#include <cstdlib>
#include <new>
#include <span>
#include <type_traits>
#include <utility>

namespace relight::engine {

template <typename T>
class HugeBuffer {
  static_assert(std::is_trivially_copyable_v<T> && std::is_trivially_destructible_v<T>);

 public:
  static constexpr std::size_t kAlignment = std::size_t{2} << 20;

  HugeBuffer() = default;
  // Allocates `size` elements; throws std::bad_alloc when memory is exhausted
  // (like std::vector, so callers can map it to RESOURCE_EXHAUSTED).
  explicit HugeBuffer(std::size_t size) : size_(size) {
    if (size == 0) return;
    const std::size_t bytes = RoundedBytes(size);
    data_ = static_cast<T*>(std::aligned_alloc(kAlignment, bytes));
    if (data_ == nullptr) throw std::bad_alloc();
    // Advisory only: failure (no THP on this kernel) costs speed, not results.
    (void)madvise(data_, bytes, MADV_HUGEPAGE);
  }
  ~HugeBuffer() { std::free(data_); }

  HugeBuffer(HugeBuffer&& other) noexcept
      : data_(std::exchange(other.data_, nullptr)), size_(std::exchange(other.size_, 0)) {}
  HugeBuffer& operator=(HugeBuffer&& other) noexcept {
    if (this != &other) {
      std::free(data_);
      data_ = std::exchange(other.data_, nullptr);
      size_ = std::exchange(other.size_, 0);
    }
    return *this;
  }
  HugeBuffer(const HugeBuffer&) = delete;
  HugeBuffer& operator=(const HugeBuffer&) = delete;

  T* data() { return data_; }
  const T* data() const { return data_; }
  std::size_t size() const { return size_; }
  std::size_t size_bytes() const { return size_ * sizeof(T); }
  bool empty() const { return size_ == 0; }
  T& operator[](std::size_t i) { return data_[i]; }
  const T& operator[](std::size_t i) const { return data_[i]; }
  std::span<T> span() { return {data_, size_}; }
  std::span<const T> span() const { return {data_, size_}; }

 private:
  static std::size_t RoundedBytes(std::size_t size) {
    const std::size_t bytes = size * sizeof(T);
    return (bytes + kAlignment - 1) / kAlignment * kAlignment;
  }

  T* data_ = nullptr;
  std::size_t size_ = 0;
};

}  // namespace relight::engine
