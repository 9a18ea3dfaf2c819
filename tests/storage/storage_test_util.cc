#include "tests/storage/storage_test_util.h"

#include <xxhash.h>

#include <cstdio>
#include <cstring>
#include <filesystem>
#include <random>
#include <stdexcept>

#include "tests/support/synthetic_system.h"

namespace relight::storage::testing {

template <typename T>
engine::RadiositySystem FabricatedSystem(int num_patches, int num_passive, int num_factors,
                                         uint64_t seed) {
  std::mt19937_64 rng(seed);
  engine::AssemblyReport report;
  report.num_factors = num_factors;
  for (int c = 0; c < engine::kNumChannels; ++c) {
    report.channel_factor[static_cast<std::size_t>(c)] = std::min(c, num_factors - 1);
  }
  report.rows_rescaled = static_cast<int>(seed % 7);
  report.max_row_excess = 1e-6 * static_cast<double>(seed % 13);
  report.max_excess_patch = report.rows_rescaled > 0 ? 0 : -1;
  report.assembly_s = 0.25;
  report.factor_s = 0.5;
  std::vector<engine::ChannelSystem<T>> systems;
  const int na = num_patches - num_passive;
  for (int k = 0; k < num_factors; ++k) {
    engine::ChannelSystem<T> cs;
    for (int i = 0; i < na; ++i) cs.active.push_back(i);
    for (int i = na; i < num_patches; ++i) cs.passive.push_back(i);
    std::uniform_real_distribution<T> pos(T(0.5), T(2));
    for (int i = 0; i < na; ++i) cs.sqrt_d.push_back(pos(rng));
    cs.passive_coupling = engine::HugeBuffer<T>(static_cast<std::size_t>(na) * num_passive);
    for (std::size_t i = 0; i < cs.passive_coupling.size(); ++i) cs.passive_coupling[i] = pos(rng);
    engine::HugeBuffer<T> rfp(engine::RfpCholesky<T>::PackedSize(na));
    // Raw random bits, 64 at a time: every byte pattern (NaNs included) must
    // survive the round trip.
    uint64_t* words = reinterpret_cast<uint64_t*>(rfp.data());
    const std::size_t nwords = rfp.size_bytes() / 8;
    for (std::size_t i = 0; i < nwords; ++i) words[i] = rng();
    for (std::size_t b = nwords * 8; b < rfp.size_bytes(); ++b) {
      reinterpret_cast<unsigned char*>(rfp.data())[b] = static_cast<unsigned char>(rng());
    }
    cs.factor = std::move(engine::RfpCholesky<T>::FromRfpArray(na, true, std::move(rfp)).value());
    systems.push_back(std::move(cs));
  }
  return std::move(
      engine::RadiositySystem::FromParts<T>(num_patches, std::move(report), std::move(systems))
          .value());
}

template engine::RadiositySystem FabricatedSystem<float>(int, int, int, uint64_t);
template engine::RadiositySystem FabricatedSystem<double>(int, int, int, uint64_t);

engine::RadiositySystem RealSystem(int n, engine::Scalar scalar, uint64_t seed) {
  relight::testing::SyntheticOptions o;
  o.num_patches = n;
  o.rho_min = 0.2;
  o.rho_max = 0.9;
  o.zero_rho_fraction = 0.1;  // passive patches: a non-empty coupling
  o.seed = seed;
  const relight::testing::SyntheticSystem sys = relight::testing::MakeSyntheticSystem(o);
  return std::move(engine::RadiositySystem::Build(sys.input(), {.scalar = scalar}).value());
}

SceneRecord MakeRecord(const std::string& key, std::size_t scene_bytes, std::size_t patch_bytes,
                       uint64_t seed) {
  std::mt19937_64 rng(seed);
  SceneRecord r;
  r.key = key;
  r.name = "scene " + key;
  r.scene_blob.resize(scene_bytes);
  r.patch_blob.resize(patch_bytes);
  for (char& c : r.scene_blob) c = static_cast<char>(rng());
  for (char& c : r.patch_blob) c = static_cast<char>(rng());
  return r;
}

Status PutRecord(SceneStore& store, const SceneRecord& r) {
  const StreamRef streams[] = {StreamOf("scene", StreamKind::kScene, r.scene_blob),
                               StreamOf("patches", StreamKind::kPatches, r.patch_blob)};
  return store.PutScene(r.key, r.name, streams);
}

StatusOr<StoredRecord> GetRecord(SceneStore& store, std::string_view key) {
  RELIGHT_ASSIGN_OR_RETURN(StoredScene s, store.GetScene(key));
  auto scene = s.streams.find("scene");
  auto patches = s.streams.find("patches");
  if (scene == s.streams.end() || patches == s.streams.end()) {
    return DataLossError("record lacks a stream");
  }
  return StoredRecord{std::move(s.info), std::move(scene->second), std::move(patches->second)};
}

namespace {

// memcmp of two ranges of `bytes` bytes; empty ranges (maybe null) are equal.
bool SameBytes(const void* a, const void* b, std::size_t bytes) {
  return bytes == 0 || std::memcmp(a, b, bytes) == 0;
}

template <typename T>
bool SameSystems(const std::vector<engine::ChannelSystem<T>>& a,
                 const std::vector<engine::ChannelSystem<T>>& b, std::string* why) {
  if (a.size() != b.size()) return *why = "factor count", false;
  for (std::size_t k = 0; k < a.size(); ++k) {
    const std::string f = "factor " + std::to_string(k) + ": ";
    if (a[k].active != b[k].active) return *why = f + "active list", false;
    if (a[k].passive != b[k].passive) return *why = f + "passive list", false;
    if (a[k].sqrt_d.size() != b[k].sqrt_d.size() ||
        !SameBytes(a[k].sqrt_d.data(), b[k].sqrt_d.data(), a[k].sqrt_d.size() * sizeof(T))) {
      return *why = f + "sqrt_d", false;
    }
    if (a[k].passive_coupling.size() != b[k].passive_coupling.size() ||
        !SameBytes(a[k].passive_coupling.data(), b[k].passive_coupling.data(),
                   a[k].passive_coupling.size_bytes())) {
      return *why = f + "passive coupling", false;
    }
    const auto& fa = a[k].factor;
    const auto& fb = b[k].factor;
    if (fa.n() != fb.n() || fa.factored() != fb.factored() ||
        fa.data().size() != fb.data().size() ||
        !SameBytes(fa.data().data(), fb.data().data(), fa.data().size_bytes())) {
      return *why = f + "RFP factor array", false;
    }
  }
  return true;
}

}  // namespace

bool SameSystem(const engine::RadiositySystem& a, const engine::RadiositySystem& b,
                std::string* why) {
  if (a.num_patches() != b.num_patches()) return *why = "num_patches", false;
  if (a.scalar() != b.scalar()) return *why = "scalar", false;
  const engine::AssemblyReport &ra = a.report(), &rb = b.report();
  if (ra.num_factors != rb.num_factors || ra.channel_factor != rb.channel_factor ||
      ra.rows_rescaled != rb.rows_rescaled || ra.max_row_excess != rb.max_row_excess ||
      ra.max_excess_patch != rb.max_excess_patch ||
      ra.factor_active_patches != rb.factor_active_patches) {
    return *why = "assembly report", false;
  }
  return a.scalar() == engine::Scalar::kFloat
             ? SameSystems(*a.float_systems(), *b.float_systems(), why)
             : SameSystems(*a.double_systems(), *b.double_systems(), why);
}

uint64_t SystemFingerprint(const engine::RadiositySystem& s) {
  XXH3_state_t* st = XXH3_createState();
  XXH3_64bits_reset(st);
  auto add = [&](const auto& systems) {
    for (const auto& cs : systems) {
      XXH3_64bits_update(st, cs.active.data(), cs.active.size() * 4);
      XXH3_64bits_update(st, cs.sqrt_d.data(), cs.sqrt_d.size() * sizeof(cs.sqrt_d[0]));
      XXH3_64bits_update(st, cs.passive_coupling.data(), cs.passive_coupling.size_bytes());
      XXH3_64bits_update(st, cs.factor.data().data(), cs.factor.data().size_bytes());
    }
  };
  if (s.scalar() == engine::Scalar::kFloat) {
    add(*s.float_systems());
  } else {
    add(*s.double_systems());
  }
  const uint64_t h = XXH3_64bits_digest(st);
  XXH3_freeState(st);
  return h;
}

}  // namespace relight::storage::testing
