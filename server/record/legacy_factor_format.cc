#include "server/record/legacy_factor_format.h"

#include <xxhash.h>

#include <bit>
#include <cstring>

namespace relight::record::legacy {
namespace {

// The format is little-endian, which every platform relight targets is; a
// big-endian port would need byte swaps here.
static_assert(std::endian::native == std::endian::little);

class Writer {
 public:
  template <typename V>
  void Put(V v) {
    static_assert(std::is_trivially_copyable_v<V>);
    out_.append(reinterpret_cast<const char*>(&v), sizeof v);
  }
  void Bytes(const void* p, std::size_t n) {
    if (n > 0) out_.append(static_cast<const char*>(p), n);  // p may be null when n == 0
  }
  std::string& out() { return out_; }

 private:
  std::string out_;
};

class Reader {
 public:
  explicit Reader(std::string_view in) : in_(in) {}
  template <typename V>
  bool Get(V* v) {
    if (in_.size() - pos_ < sizeof(V)) return false;
    std::memcpy(v, in_.data() + pos_, sizeof(V));
    pos_ += sizeof(V);
    return true;
  }
  bool Bytes(std::size_t n, std::string* out) {
    if (in_.size() - pos_ < n) return false;
    out->assign(in_.data() + pos_, n);
    pos_ += n;
    return true;
  }
  template <typename V>
  bool Array(std::size_t count, std::vector<V>* out) {
    if ((in_.size() - pos_) / sizeof(V) < count) return false;
    out->resize(count);
    if (count > 0) std::memcpy(out->data(), in_.data() + pos_, count * sizeof(V));
    pos_ += count * sizeof(V);
    return true;
  }
  std::size_t pos() const { return pos_; }

 private:
  std::string_view in_;
  std::size_t pos_ = 0;
};

std::size_t ScalarBytes(uint32_t scalar) { return scalar == kScalarFloat64 ? 8 : 4; }

}  // namespace

std::string RfpRole(int k) { return "factor/" + std::to_string(k) + "/rfp"; }
std::string CouplingRole(int k) { return "factor/" + std::to_string(k) + "/coupling"; }

std::string EncodeFactorMeta(const FactorMeta& meta) {
  Writer w;
  w.Bytes(kFactorMagic, sizeof kFactorMagic);
  w.Put<uint32_t>(kFactorFormatVersion);
  w.Put<uint32_t>(meta.scalar);
  w.Put<int32_t>(meta.num_patches);
  w.Put<int32_t>(static_cast<int32_t>(meta.factors.size()));
  for (int c : meta.report.channel_factor) w.Put<int32_t>(c);
  w.Put<int32_t>(meta.report.rows_rescaled);
  w.Put<double>(meta.report.max_row_excess);
  w.Put<int32_t>(meta.report.max_excess_patch);
  w.Put<double>(meta.report.assembly_s);
  w.Put<double>(meta.report.factor_s);
  for (const FactorMetaEntry& f : meta.factors) {
    w.Put<int32_t>(f.n);
    w.Put<int32_t>(f.num_passive);
    w.Put<uint32_t>(f.layout);
    w.Put<uint32_t>(f.channel_mask);
    w.Put<uint64_t>(f.rfp_bytes);
    w.Put<uint64_t>(f.rfp_xxh3);
    w.Put<uint64_t>(f.coupling_bytes);
    w.Put<uint64_t>(f.coupling_xxh3);
    w.Bytes(f.active.data(), f.active.size() * sizeof(int32_t));
    w.Bytes(f.passive.data(), f.passive.size() * sizeof(int32_t));
    w.Bytes(f.sqrt_d_bytes.data(), f.sqrt_d_bytes.size());
  }
  const uint64_t sum = XXH3_64bits(w.out().data(), w.out().size());
  w.Put<uint64_t>(sum);
  return std::move(w.out());
}

StatusOr<FactorMeta> DecodeFactorMeta(std::string_view bytes, uint32_t version) {
  auto bad = [](const std::string& what) { return DataLossError("factor metadata: " + what); };
  if (bytes.size() < sizeof kFactorMagic + 12 + 8) return bad("truncated");
  if (std::memcmp(bytes.data(), kFactorMagic, sizeof kFactorMagic) != 0) return bad("bad magic");
  uint64_t sum = 0;
  std::memcpy(&sum, bytes.data() + bytes.size() - 8, 8);
  if (XXH3_64bits(bytes.data(), bytes.size() - 8) != sum) return bad("checksum mismatch");
  Reader r(bytes.substr(0, bytes.size() - 8));
  std::string magic;
  FactorMeta m;
  int32_t num_factors = 0;
  (void)r.Bytes(sizeof kFactorMagic, &magic);
  if (!r.Get(&m.format_version)) return bad("truncated");
  if (m.format_version != version) {
    return Status(StatusCode::kUnimplemented, "factor format version " +
                                                  std::to_string(m.format_version) + " (expected " +
                                                  std::to_string(version) + ")");
  }
  bool ok = r.Get(&m.scalar) && r.Get(&m.num_patches) && r.Get(&num_factors);
  for (int& c : m.report.channel_factor) ok = ok && r.Get(&c);
  ok = ok && r.Get(&m.report.rows_rescaled) && r.Get(&m.report.max_row_excess) &&
       r.Get(&m.report.max_excess_patch) && r.Get(&m.report.assembly_s) &&
       r.Get(&m.report.factor_s);
  if (!ok) return bad("truncated header");
  if (m.scalar != kScalarFloat32 && m.scalar != kScalarFloat64) {
    return bad("unknown scalar type " + std::to_string(m.scalar));
  }
  if (m.num_patches < 0 || num_factors < 1 || num_factors > engine::kNumChannels) {
    return bad("bad counts");
  }
  m.report.num_factors = num_factors;
  for (int k = 0; k < num_factors; ++k) {
    FactorMetaEntry f;
    ok = r.Get(&f.n) && r.Get(&f.num_passive) && r.Get(&f.layout) && r.Get(&f.channel_mask) &&
         r.Get(&f.rfp_bytes) && r.Get(&f.rfp_xxh3) && r.Get(&f.coupling_bytes) &&
         r.Get(&f.coupling_xxh3);
    if (!ok || f.n < 0 || f.num_passive < 0) return bad("truncated factor entry");
    if (f.layout != kLayoutRfpTransrNUploL)
      return bad("unknown layout " + std::to_string(f.layout));
    ok = r.Array(static_cast<std::size_t>(f.n), &f.active) &&
         r.Array(static_cast<std::size_t>(f.num_passive), &f.passive) &&
         r.Bytes(static_cast<std::size_t>(f.n) * ScalarBytes(m.scalar), &f.sqrt_d_bytes);
    if (!ok) return bad("truncated factor arrays");
    m.factors.push_back(std::move(f));
  }
  if (r.pos() != bytes.size() - 8) return bad("trailing bytes");
  return m;
}

std::string EncodeResponses(const std::vector<Response>& responses) {
  std::string out;
  auto put = [&out](const void* p, std::size_t n) {
    if (n > 0) out.append(static_cast<const char*>(p), n);  // p may be null when n == 0
  };
  const auto count = static_cast<uint32_t>(responses.size());
  put(&count, 4);
  for (const Response& r : responses) {
    const auto len = static_cast<uint32_t>(r.name.size());
    const uint64_t floats = r.radiosity.size();
    put(&len, 4);
    put(r.name.data(), len);
    put(&floats, 8);
    put(r.radiosity.data(), floats * sizeof(float));
  }
  return out;
}

StatusOr<std::vector<Response>> DecodeResponses(std::string_view in, int num_patches) {
  std::size_t pos = 0;
  auto get = [&](void* p, std::size_t n) {
    if (in.size() - pos < n) return false;
    if (n > 0) std::memcpy(p, in.data() + pos, n);
    pos += n;
    return true;
  };
  auto bad = [] { return DataLossError("emitter responses: malformed record"); };
  uint32_t count = 0;
  if (!get(&count, 4)) return bad();
  std::vector<Response> out;
  for (uint32_t k = 0; k < count; ++k) {
    uint32_t len = 0;
    uint64_t floats = 0;
    Response r;
    if (!get(&len, 4) || in.size() - pos < len) return bad();
    r.name.assign(in.data() + pos, len);
    pos += len;
    if (!get(&floats, 8) || floats != static_cast<uint64_t>(num_patches) * 3 ||
        (in.size() - pos) / sizeof(float) < floats) {
      return bad();
    }
    r.radiosity.resize(floats);
    (void)get(r.radiosity.data(), floats * sizeof(float));
    out.push_back(std::move(r));
  }
  if (pos != in.size()) return bad();
  return out;
}

}  // namespace relight::record::legacy
