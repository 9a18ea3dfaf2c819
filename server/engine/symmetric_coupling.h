// SymmetricCoupling: the symmetric patch coupling G = A F (G_ij = A_i F_ij,
// m^2), stored once per unordered pair.
//
// Layout: the lower triangle, row-major packed: row i holds G(i, 0..i) at
// offset i(i+1)/2, so a form-factor worker that owns row i writes one
// contiguous span. float: the geometric factors are accurate to 1e-4 at best,
// and the solver promotes to its own scalar type. n(n+1)/2 floats, e.g.
// 128 MB at n = 8000. Not thread-safe for writes to the same row; distinct
// rows may be written concurrently. Move-only.
#pragma once

#include <cstddef>
#include <cstring>
#include <span>

#include "server/engine/huge_buffer.h"

namespace relight::engine {

class SymmetricCoupling {
 public:
  SymmetricCoupling() = default;
  // An n x n coupling with every entry zero.
  explicit SymmetricCoupling(int n) : n_(n), data_(PackedSize(n)) {
    if (!data_.empty()) std::memset(data_.data(), 0, data_.size_bytes());
  }

  int n() const { return n_; }

  // REQUIRES: 0 <= j <= i < n.
  float& at(int i, int j) { return data_[RowOffset(i) + static_cast<std::size_t>(j)]; }
  float at(int i, int j) const { return data_[RowOffset(i) + static_cast<std::size_t>(j)]; }
  // G(i, j) for any order of i and j.
  float get(int i, int j) const { return i >= j ? at(i, j) : at(j, i); }

  // G(i, 0..i).
  std::span<float> row(int i) {
    return {data_.data() + RowOffset(i), static_cast<std::size_t>(i) + 1};
  }
  std::span<const float> row(int i) const {
    return {data_.data() + RowOffset(i), static_cast<std::size_t>(i) + 1};
  }

  std::span<const float> packed() const { return data_.span(); }
  std::span<float> packed() { return data_.span(); }
  std::size_t size_bytes() const { return data_.size_bytes(); }

  static constexpr std::size_t PackedSize(int n) {
    return static_cast<std::size_t>(n) * (static_cast<std::size_t>(n) + 1) / 2;
  }
  static constexpr std::size_t RowOffset(int i) {
    return static_cast<std::size_t>(i) * (static_cast<std::size_t>(i) + 1) / 2;
  }

 private:
  int n_ = 0;
  HugeBuffer<float> data_;
};

}  // namespace relight::engine
