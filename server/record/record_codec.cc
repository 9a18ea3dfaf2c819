#include "server/record/record_codec.h"

#include <algorithm>
#include <bit>
#include <cmath>
#include <cstring>
#include <limits>
#include <map>
#include <new>
#include <set>

#include "relight/internal/stored.pb.h"
#include "server/record/legacy_factor_format.h"

namespace relight::record {
namespace {

using storage::StreamKind;
using storage::StreamOf;
using storage::StreamRef;

// The raw streams are the engine's memory as it is; the formats are
// little-endian, which every platform relight targets is.
static_assert(std::endian::native == std::endian::little);

constexpr std::string_view kSceneRole = "scene";
constexpr std::string_view kPatchesRole = "patches";
// FactorSummary::kind labels; the same values as the legacy metadata's
// scalar field and the schema 3 `scalar` column, so migration keeps them.
constexpr int kKindFloat = 1;
constexpr int kKindDouble = 2;
// The "factor/meta" stream opens with the magic and the format version
// (u32), in every format, so a reader knows the layout before parsing it.
constexpr std::size_t kMetaHeaderBytes = sizeof legacy::kFactorMagic + 4;

template <typename T>
const std::vector<engine::ChannelSystem<T>>& SystemsOf(const engine::RadiositySystem& s) {
  if constexpr (std::is_same_v<T, float>) {
    return *s.float_systems();
  } else {
    return *s.double_systems();
  }
}

// The parts of `system` but its large arrays (which go to `streams`,
// referenced in place), in the neutral metadata struct both formats encode.
template <typename T>
void CollectParts(const engine::RadiositySystem& system, legacy::FactorMeta* meta,
                  std::vector<StreamRef>* streams) {
  const engine::AssemblyReport& report = system.report();
  const std::vector<engine::ChannelSystem<T>>& systems = SystemsOf<T>(system);
  for (std::size_t k = 0; k < systems.size(); ++k) {
    const engine::ChannelSystem<T>& cs = systems[k];
    legacy::FactorMetaEntry e;
    e.n = static_cast<int32_t>(cs.active.size());
    e.num_passive = static_cast<int32_t>(cs.passive.size());
    e.layout = legacy::kLayoutRfpTransrNUploL;
    for (int c = 0; c < engine::kNumChannels; ++c) {
      if (report.channel_factor[static_cast<std::size_t>(c)] == static_cast<int>(k)) {
        e.channel_mask |= 1u << c;
      }
    }
    e.active = cs.active;
    e.passive = cs.passive;
    e.sqrt_d_bytes.assign(reinterpret_cast<const char*>(cs.sqrt_d.data()),
                          cs.sqrt_d.size() * sizeof(T));
    e.rfp_bytes = cs.factor.data().size_bytes();
    e.coupling_bytes = cs.passive_coupling.size_bytes();
    meta->factors.push_back(std::move(e));
    streams->push_back(StreamOf(legacy::RfpRole(static_cast<int>(k)), StreamKind::kFactor,
                                cs.factor.data().data(), cs.factor.data().size_bytes()));
    streams->push_back(StreamOf(legacy::CouplingRole(static_cast<int>(k)), StreamKind::kFactor,
                                cs.passive_coupling.data(), cs.passive_coupling.size_bytes()));
  }
}

legacy::FactorMeta MetaOf(const engine::RadiositySystem& system, std::vector<StreamRef>* streams) {
  legacy::FactorMeta meta;
  const bool is_float = system.scalar() == engine::Scalar::kFloat;
  meta.scalar = is_float ? legacy::kScalarFloat32 : legacy::kScalarFloat64;
  meta.num_patches = system.num_patches();
  meta.report = system.report();
  if (is_float) {
    CollectParts<float>(system, &meta, streams);
  } else {
    CollectParts<double>(system, &meta, streams);
  }
  return meta;
}

storage::FactorSummary SummaryOf(const engine::RadiositySystem& system, uint32_t format) {
  return {format, system.num_patches(),
          system.scalar() == engine::Scalar::kFloat ? kKindFloat : kKindDouble};
}

Status CheckResponses(const engine::RadiositySystem& system,
                      std::span<const EmitterResponse> responses) {
  const std::size_t want = static_cast<std::size_t>(system.num_patches()) * 3;
  for (const EmitterResponse& r : responses) {
    if (r.radiosity.size() != want) {
      return InvalidArgumentError("emitter response " + r.name + " has " +
                                  std::to_string(r.radiosity.size()) + " values, expected " +
                                  std::to_string(want));
    }
  }
  return OkStatus();
}

std::string EncodeMeta(const legacy::FactorMeta& m, std::span<const EmitterResponse> responses) {
  internal::StoredFactorMeta pb;
  pb.set_scalar(m.scalar);
  pb.set_num_patches(m.num_patches);
  internal::StoredAssemblyReport* r = pb.mutable_report();
  r->set_rows_rescaled(m.report.rows_rescaled);
  r->set_max_row_excess(m.report.max_row_excess);
  r->set_max_excess_patch(m.report.max_excess_patch);
  for (int c : m.report.channel_factor) r->add_channel_factor(c);
  r->set_assembly_s(m.report.assembly_s);
  r->set_factor_s(m.report.factor_s);
  for (const legacy::FactorMetaEntry& e : m.factors) {
    internal::StoredChannelFactor* f = pb.add_factors();
    f->set_n(e.n);
    f->set_num_passive(e.num_passive);
    f->set_layout(e.layout);
    f->set_channel_mask(e.channel_mask);
    f->mutable_active()->Add(e.active.begin(), e.active.end());
    f->mutable_passive()->Add(e.passive.begin(), e.passive.end());
    f->set_sqrt_d(e.sqrt_d_bytes);
    f->set_rfp_bytes(e.rfp_bytes);
    f->set_coupling_bytes(e.coupling_bytes);
  }
  for (const EmitterResponse& resp : responses) pb.mutable_responses()->add_group_names(resp.name);
  std::string out(legacy::kFactorMagic, sizeof legacy::kFactorMagic);
  const uint32_t version = kFactorFormat;
  out.append(reinterpret_cast<const char*>(&version), sizeof version);
  pb.AppendToString(&out);
  return out;
}

// The neutral struct from a format-3 metadata stream (header checked).
StatusOr<legacy::FactorMeta> DecodeMeta(std::string_view bytes,
                                        std::vector<std::string>* response_names) {
  internal::StoredFactorMeta pb;
  if (!pb.ParseFromArray(bytes.data() + kMetaHeaderBytes,
                         static_cast<int>(bytes.size() - kMetaHeaderBytes))) {
    return DataLossError("factor metadata does not parse");
  }
  legacy::FactorMeta m;
  m.format_version = kFactorFormat;
  m.scalar = pb.scalar();
  m.num_patches = pb.num_patches();
  const internal::StoredAssemblyReport& r = pb.report();
  if (r.channel_factor_size() != engine::kNumChannels) {
    return DataLossError("factor metadata has " + std::to_string(r.channel_factor_size()) +
                         " channels");
  }
  m.report.rows_rescaled = r.rows_rescaled();
  m.report.max_row_excess = r.max_row_excess();
  m.report.max_excess_patch = r.max_excess_patch();
  for (int c = 0; c < engine::kNumChannels; ++c) {
    m.report.channel_factor[static_cast<std::size_t>(c)] = r.channel_factor(c);
  }
  m.report.assembly_s = r.assembly_s();
  m.report.factor_s = r.factor_s();
  m.report.num_factors = pb.factors_size();
  for (const internal::StoredChannelFactor& f : pb.factors()) {
    legacy::FactorMetaEntry e;
    e.n = f.n();
    e.num_passive = f.num_passive();
    e.layout = f.layout();
    e.channel_mask = f.channel_mask();
    e.active.assign(f.active().begin(), f.active().end());
    e.passive.assign(f.passive().begin(), f.passive().end());
    e.sqrt_d_bytes = f.sqrt_d();
    e.rfp_bytes = f.rfp_bytes();
    e.coupling_bytes = f.coupling_bytes();
    m.factors.push_back(std::move(e));
  }
  response_names->assign(pb.responses().group_names().begin(), pb.responses().group_names().end());
  return m;
}

bool IsLargeRole(std::string_view role) {
  return role.starts_with("factor/") && (role.ends_with("/rfp") || role.ends_with("/coupling"));
}

// Receives the factor half's streams from storage: the large arrays into
// HugeBuffers of the factor's scalar type, the response floats into one
// vector, everything else (the metadata, a legacy responses list) into
// strings; then rebuilds the system from them.
class FactorReader final : public storage::FactorSink {
 public:
  Status Begin(const storage::SceneInfo& info) override {
    format_ = info.factor_format;
    kind_ = info.factor_kind;
    num_patches_ = info.num_patches;
    if (format_ != kFactorFormat && format_ != kFactorFormatLegacy) {
      return Status(StatusCode::kUnimplemented, "factor format version " + std::to_string(format_) +
                                                    " (this binary reads " +
                                                    std::to_string(kFactorFormatLegacy) + " and " +
                                                    std::to_string(kFactorFormat) + ")");
    }
    if (kind_ != kKindFloat && kind_ != kKindDouble) {
      return DataLossError("unknown factor scalar kind " + std::to_string(kind_));
    }
    return OkStatus();
  }

  StatusOr<void*> Allocate(std::string_view role, StreamKind kind, uint64_t size) override {
    (void)kind;
    try {
      if (IsLargeRole(role)) {
        return kind_ == kKindDouble ? AllocateLarge(&f64_, role, size)
                                    : AllocateLarge(&f32_, role, size);
      }
      if (format_ == kFactorFormat && role == legacy::kResponsesRole) {
        if (size % sizeof(float) != 0) return DataLossError("responses stream has a partial float");
        response_floats_.resize(size / sizeof(float));
        has_response_floats_ = true;
        return NonNull(response_floats_.data());
      }
      std::string& s = small_[std::string(role)];
      s.resize(size);
      return NonNull(s.data());
    } catch (const std::bad_alloc&) {
      return ResourceExhaustedError("out of memory for stream " + std::string(role) + " (" +
                                    std::to_string(size) + " bytes)");
    }
  }

  // After a successful read: the system and responses, or DATA_LOSS naming
  // the inconsistency, or UNIMPLEMENTED for a metadata format not read here.
  StatusOr<StoredFactor> Finish() {
    auto meta_it = small_.find(legacy::kMetaRole);
    if (meta_it == small_.end()) return DataLossError("factor has no metadata stream");
    const std::string& bytes = meta_it->second;
    if (bytes.size() < kMetaHeaderBytes ||
        std::memcmp(bytes.data(), legacy::kFactorMagic, sizeof legacy::kFactorMagic) != 0) {
      return DataLossError("factor metadata: bad magic");
    }
    uint32_t version = 0;
    std::memcpy(&version, bytes.data() + sizeof legacy::kFactorMagic, sizeof version);
    const bool readable =
        format_ == kFactorFormat ? version == kFactorFormat : version == 1 || version == 2;
    if (!readable) {
      return Status(StatusCode::kUnimplemented,
                    "factor metadata format version " + std::to_string(version));
    }
    std::vector<std::string> names;
    legacy::FactorMeta meta;
    if (format_ == kFactorFormat) {
      RELIGHT_ASSIGN_OR_RETURN(meta, DecodeMeta(bytes, &names));
    } else {
      RELIGHT_ASSIGN_OR_RETURN(meta, legacy::DecodeFactorMeta(bytes, version));
    }
    const uint32_t want_scalar =
        kind_ == kKindDouble ? legacy::kScalarFloat64 : legacy::kScalarFloat32;
    if (meta.scalar != want_scalar || meta.num_patches != num_patches_) {
      return DataLossError("factor metadata disagrees with the scene row (scalar or patch count)");
    }
    return kind_ == kKindDouble ? Assemble<double>(std::move(meta), names, &f64_)
                                : Assemble<float>(std::move(meta), names, &f32_);
  }

 private:
  template <typename T>
  StatusOr<void*> AllocateLarge(std::map<std::string, engine::HugeBuffer<T>, std::less<>>* into,
                                std::string_view role, uint64_t size) {
    if (size % sizeof(T) != 0) {
      return DataLossError("stream " + std::string(role) + " has a partial scalar");
    }
    engine::HugeBuffer<T>& b = (*into)[std::string(role)];
    b = engine::HugeBuffer<T>(size / sizeof(T));
    return NonNull(b.data());
  }

  // Empty destinations (size 0) still need an address.
  void* NonNull(void* p) { return p != nullptr ? p : &empty_; }

  template <typename T>
  StatusOr<StoredFactor> Assemble(legacy::FactorMeta meta, const std::vector<std::string>& names,
                                  std::map<std::string, engine::HugeBuffer<T>, std::less<>>* big) {
    std::vector<engine::ChannelSystem<T>> systems;
    std::size_t used_big = 0;
    for (std::size_t k = 0; k < meta.factors.size(); ++k) {
      legacy::FactorMetaEntry& e = meta.factors[k];
      const std::string where = "factor " + std::to_string(k) + ": ";
      if (e.layout != legacy::kLayoutRfpTransrNUploL) {
        return DataLossError(where + "unknown layout " + std::to_string(e.layout));
      }
      const auto n = static_cast<std::size_t>(e.n);
      if (e.n < 0 || e.num_passive < 0 || e.active.size() != n ||
          e.passive.size() != static_cast<std::size_t>(e.num_passive) ||
          e.sqrt_d_bytes.size() != n * sizeof(T)) {
        return DataLossError(where + "lists do not match its order");
      }
      if (e.rfp_bytes != engine::RfpCholesky<T>::PackedSize(e.n) * sizeof(T) ||
          e.coupling_bytes != n * static_cast<uint64_t>(e.num_passive) * sizeof(T)) {
        return DataLossError(where + "array sizes do not match its order");
      }
      auto take = [&](const std::string& role, uint64_t bytes) -> StatusOr<engine::HugeBuffer<T>> {
        auto it = big->find(role);
        if (it == big->end()) return DataLossError("stream " + role + " is missing");
        if (it->second.size_bytes() != bytes) {
          return DataLossError("stream " + role + " does not match the factor metadata");
        }
        ++used_big;
        return std::move(it->second);
      };
      engine::ChannelSystem<T> cs;
      cs.active = std::move(e.active);
      cs.passive = std::move(e.passive);
      cs.sqrt_d.resize(n);
      if (n > 0) std::memcpy(cs.sqrt_d.data(), e.sqrt_d_bytes.data(), e.sqrt_d_bytes.size());
      RELIGHT_ASSIGN_OR_RETURN(engine::HugeBuffer<T> rfp,
                               take(legacy::RfpRole(static_cast<int>(k)), e.rfp_bytes));
      RELIGHT_ASSIGN_OR_RETURN(cs.passive_coupling,
                               take(legacy::CouplingRole(static_cast<int>(k)), e.coupling_bytes));
      StatusOr<engine::RfpCholesky<T>> f =
          engine::RfpCholesky<T>::FromRfpArray(e.n, /*factored=*/true, std::move(rfp));
      if (!f.ok()) return DataLossError(f.status().message());
      cs.factor = std::move(f).value();
      systems.push_back(std::move(cs));
    }
    if (used_big != big->size()) return DataLossError("factor has streams its metadata lacks");

    std::vector<EmitterResponse> responses;
    std::size_t used_small = 1;  // the metadata
    if (format_ == kFactorFormat) {
      const std::size_t stride = static_cast<std::size_t>(num_patches_) * 3;
      if (has_response_floats_ != !names.empty() ||
          response_floats_.size() != stride * names.size()) {
        return DataLossError("responses stream does not match the responses index");
      }
      for (std::size_t g = 0; g < names.size(); ++g) {
        const auto first = response_floats_.begin() + static_cast<std::ptrdiff_t>(g * stride);
        responses.push_back(
            {names[g], std::vector<float>(first, first + static_cast<std::ptrdiff_t>(stride))});
      }
    } else if (auto it = small_.find(legacy::kResponsesRole); it != small_.end()) {
      ++used_small;
      RELIGHT_ASSIGN_OR_RETURN(std::vector<legacy::Response> list,
                               legacy::DecodeResponses(it->second, num_patches_));
      for (legacy::Response& r : list) {
        responses.push_back({std::move(r.name), std::move(r.radiosity)});
      }
    }
    if (used_small != small_.size()) return DataLossError("factor has streams its metadata lacks");
    RELIGHT_ASSIGN_OR_RETURN(engine::RadiositySystem system,
                             engine::RadiositySystem::FromParts<T>(
                                 num_patches_, std::move(meta.report), std::move(systems)));
    return StoredFactor{std::move(system), std::move(responses)};
  }

  uint32_t format_ = 0;
  int kind_ = 0;
  int num_patches_ = 0;
  std::map<std::string, engine::HugeBuffer<float>, std::less<>> f32_;
  std::map<std::string, engine::HugeBuffer<double>, std::less<>> f64_;
  std::map<std::string, std::string, std::less<>> small_;
  std::vector<float> response_floats_;
  bool has_response_floats_ = false;
  char empty_ = 0;
};

}  // namespace

Status PutScene(storage::SceneStore& store, std::string_view key, const UploadedScene& scene,
                const engine::Mesh& mesh) {
  const std::string scene_bytes = scene.stored.SerializeAsString();
  const std::string mesh_bytes = MeshToStored(mesh).SerializeAsString();
  const StreamRef streams[] = {
      StreamOf(std::string(kSceneRole), StreamKind::kScene, scene_bytes),
      StreamOf(std::string(kPatchesRole), StreamKind::kPatches, mesh_bytes)};
  return store.PutScene(key, scene.name, streams);
}

StatusOr<StoredSceneRecord> GetScene(storage::SceneStore& store, std::string_view key,
                                     const UploadLimits& limits) {
  RELIGHT_ASSIGN_OR_RETURN(storage::StoredScene stored, store.GetScene(key));
  // Storage read it intact, but it is not a scene this binary can use: drop
  // it, as storage drops damaged records, so it is never tried again.
  auto unusable = [&](const std::string& why) {
    const Status st = DataLossError("stored scene " + std::string(key) + " " + why);
    (void)store.DropRecord(key, st);  // best effort: the caller gets DATA_LOSS either way
    return st.WithContext("dropped; upload it again");
  };
  auto scene_it = stored.streams.find(kSceneRole);
  auto mesh_it = stored.streams.find(kPatchesRole);
  if (scene_it == stored.streams.end() || mesh_it == stored.streams.end()) {
    return unusable("lacks its scene or patches stream");
  }
  internal::StoredScene scene_pb;
  internal::StoredMesh mesh_pb;
  if (!scene_pb.ParseFromString(scene_it->second) || !mesh_pb.ParseFromString(mesh_it->second)) {
    return unusable("does not parse");
  }
  if (scene_pb.format_version() != kStoredSceneVersion) {
    return unusable("has format version " + std::to_string(scene_pb.format_version()));
  }
  StoredSceneRecord out;
  out.info = std::move(stored.info);
  // Validation against this server's limits: not dropped when it fails, the
  // record may be fine for a server with other limits.
  RELIGHT_ASSIGN_OR_RETURN(out.scene, SceneFromStored(scene_pb, limits));
  StatusOr<engine::Mesh> mesh =
      MeshFromStored(mesh_pb, static_cast<int>(out.scene.scene.surfaces.size()));
  if (!mesh.ok()) return unusable(mesh.status().message());
  out.mesh = std::move(mesh).value();
  return out;
}

Status PutFactor(storage::SceneStore& store, std::string_view key,
                 const engine::RadiositySystem& system,
                 std::span<const EmitterResponse> responses) {
  RELIGHT_RETURN_IF_ERROR(CheckResponses(system, responses));
  std::vector<StreamRef> streams;
  const std::string meta = EncodeMeta(MetaOf(system, &streams), responses);
  streams.push_back(StreamOf(std::string(legacy::kMetaRole), StreamKind::kFactor, meta));
  std::vector<float> floats;  // a few n x 3 arrays: small next to the factor
  if (!responses.empty()) {
    floats.reserve(responses.size() * responses[0].radiosity.size());
    for (const EmitterResponse& r : responses) {
      floats.insert(floats.end(), r.radiosity.begin(), r.radiosity.end());
    }
    streams.push_back(StreamOf(std::string(legacy::kResponsesRole), StreamKind::kResponses,
                               floats.data(), floats.size() * sizeof(float)));
  }
  return store.PutFactor(key, SummaryOf(system, kFactorFormat), streams);
}

Status PutLegacyFactorForTesting(storage::SceneStore& store, std::string_view key,
                                 const engine::RadiositySystem& system,
                                 std::span<const EmitterResponse> responses) {
  RELIGHT_RETURN_IF_ERROR(CheckResponses(system, responses));
  std::vector<StreamRef> streams;
  const std::string meta = legacy::EncodeFactorMeta(MetaOf(system, &streams));
  streams.push_back(StreamOf(std::string(legacy::kMetaRole), StreamKind::kFactor, meta));
  std::string list;
  if (!responses.empty()) {
    std::vector<legacy::Response> copy;
    for (const EmitterResponse& r : responses) copy.push_back({r.name, r.radiosity});
    list = legacy::EncodeResponses(copy);
    streams.push_back(StreamOf(std::string(legacy::kResponsesRole), StreamKind::kResponses, list));
  }
  return store.PutFactor(key, SummaryOf(system, kFactorFormatLegacy), streams);
}

StatusOr<StoredFactor> GetFactor(storage::SceneStore& store, std::string_view key) {
  FactorReader reader;
  const Status read = store.GetFactor(key, reader);
  StatusOr<StoredFactor> out = read.ok() ? reader.Finish() : StatusOr<StoredFactor>(read);
  if (out.ok()) return out;
  const Status& why = out.status();
  const std::string what = "factor of scene " + std::string(key);
  if (why.code() == StatusCode::kUnimplemented) {  // another format: a cache miss
    (void)store.DropFactor(key, why);              // best effort: it reads as a miss either way
    return NotFoundError(what + " is in an unsupported format (" + why.message() +
                         "); dropped, refactor it");
  }
  if (why.code() == StatusCode::kDataLoss && read.ok()) {  // intact bytes, inconsistent parts
    (void)store.DropFactor(key, why);
    return why.WithContext(what + " (dropped; refactor it)");
  }
  return why;  // storage's own DATA_LOSS has dropped the factor already
}

engine::Scalar ScalarOf(const storage::SceneInfo& info) {
  return info.factor_kind == kKindDouble ? engine::Scalar::kDouble : engine::Scalar::kFloat;
}

uint64_t ResidentFactorBytes(const engine::RadiositySystem& system) {
  uint64_t bytes = 0;
  for (int k = 0; k < system.report().num_factors; ++k) bytes += system.factor_bytes(k);
  return bytes;
}

namespace {
constexpr std::string_view kLayoutMetaRole = "layout/meta";
constexpr std::string_view kLayoutResponsesRole = "layout/responses";
}  // namespace

Status PutLayout(storage::SceneStore& store, std::string_view key, uint64_t version,
                 int num_patches, std::span<const LuminaireRecordRef> luminaires) {
  const std::size_t n = static_cast<std::size_t>(num_patches);
  internal::StoredLayout meta;
  meta.set_format_version(kLayoutFormat);
  meta.set_version(version);
  meta.set_num_patches(num_patches);
  std::vector<float> responses;
  responses.reserve(luminaires.size() * 4 * n);
  for (std::size_t k = 0; k < luminaires.size(); ++k) {
    const LuminaireRecordRef& l = luminaires[k];
    if (l.direct.size() != n || l.radiosity.size() != 3 * n) {
      return InvalidArgumentError("luminaire " + std::to_string(k) + " has " +
                                  std::to_string(l.direct.size()) + " direct and " +
                                  std::to_string(l.radiosity.size()) + " radiosity values for " +
                                  std::to_string(n) + " patches");
    }
    *meta.add_luminaires() = *l.spec;
    responses.insert(responses.end(), l.direct.begin(), l.direct.end());
    responses.insert(responses.end(), l.radiosity.begin(), l.radiosity.end());
  }
  const std::string meta_bytes = meta.SerializeAsString();
  const StreamRef streams[] = {
      StreamOf(std::string(kLayoutMetaRole), StreamKind::kResource, meta_bytes),
      StreamOf(std::string(kLayoutResponsesRole), StreamKind::kResource, responses.data(),
               responses.size() * sizeof(float))};
  return store.PutResource(key, kLayoutResource, storage::ResourceSummary{kLayoutFormat, version},
                           streams);
}

StatusOr<StoredLayout> GetLayout(storage::SceneStore& store, std::string_view key,
                                 int num_patches) {
  RELIGHT_ASSIGN_OR_RETURN(storage::StoredResource stored, store.GetResource(key, kLayoutResource));
  auto drop = [&](const Status& why) {
    (void)store.DropResource(key, kLayoutResource, why);  // best effort: the error is returned
    return why;
  };
  if (stored.summary.format_version != kLayoutFormat) {
    return drop(NotFoundError("stored layout of " + std::string(key) + " has format " +
                              std::to_string(stored.summary.format_version) +
                              ", this binary reads " + std::to_string(kLayoutFormat)));
  }
  auto unusable = [&](const std::string& what) {
    return drop(DataLossError("stored layout of " + std::string(key) + " " + what));
  };
  auto meta_it = stored.streams.find(kLayoutMetaRole);
  auto resp_it = stored.streams.find(kLayoutResponsesRole);
  if (meta_it == stored.streams.end() || resp_it == stored.streams.end()) {
    return unusable("lacks its meta or responses stream");
  }
  internal::StoredLayout meta;
  if (!meta.ParseFromString(meta_it->second)) return unusable("does not parse");
  if (meta.version() != stored.summary.version || meta.num_patches() != num_patches) {
    return unusable("is version " + std::to_string(meta.version()) + " of " +
                    std::to_string(meta.num_patches()) + " patches; the row says version " +
                    std::to_string(stored.summary.version) + ", the scene has " +
                    std::to_string(num_patches));
  }
  const std::size_t n = static_cast<std::size_t>(num_patches);
  const std::size_t per = 4 * n;
  const std::string& bytes = resp_it->second;
  if (bytes.size() != per * sizeof(float) * static_cast<std::size_t>(meta.luminaires_size())) {
    return unusable("has " + std::to_string(bytes.size()) + " response bytes for " +
                    std::to_string(meta.luminaires_size()) + " luminaires");
  }
  StoredLayout out;
  out.version = meta.version();
  for (int k = 0; k < meta.luminaires_size(); ++k) {
    StoredLuminaire l;
    l.spec = std::move(*meta.mutable_luminaires(k));
    const char* at = bytes.data() + static_cast<std::size_t>(k) * per * sizeof(float);
    l.direct.resize(n);
    l.radiosity.resize(3 * n);
    std::memcpy(l.direct.data(), at, n * sizeof(float));
    std::memcpy(l.radiosity.data(), at + n * sizeof(float), 3 * n * sizeof(float));
    out.luminaires.push_back(std::move(l));
  }
  return out;
}

namespace {

constexpr std::string_view kCalcPrefix = "calc/";
constexpr std::string_view kCalcMetaRole = "calc/meta";
constexpr std::string_view kCalcFactorsRole = "calc/factors";

bool IsFinite(double v) { return std::isfinite(v); }

// What is inconsistent in a calculation object's parts, or "" if nothing:
// the checks PutCalcObject refuses and GetCalcObject drops for.
std::string CalcInconsistency(const engine::CalcGrid& grid, std::span<const int32_t> columns,
                              std::size_t num_factors, int num_patches) {
  const std::size_t m = grid.points.size();
  if (grid.area_m2.size() != m) {
    return "has " + std::to_string(grid.area_m2.size()) + " areas for " + std::to_string(m) +
           " points";
  }
  if (!grid.cell.empty() && grid.cell.size() != m) {
    return "has " + std::to_string(grid.cell.size()) + " cells for " + std::to_string(m) +
           " points";
  }
  if (grid.nu < 0 || grid.nv < 0) return "has a negative cell count";
  for (std::size_t k = 0; k < columns.size(); ++k) {
    if (columns[k] < 0 || columns[k] >= num_patches) {
      return "has column " + std::to_string(columns[k]) + " outside the " +
             std::to_string(num_patches) + " patches";
    }
    if (k > 0 && columns[k] <= columns[k - 1]) {
      return "has columns not in ascending order (" + std::to_string(columns[k - 1]) + ", " +
             std::to_string(columns[k]) + ")";
    }
  }
  if (num_factors != static_cast<uint64_t>(m) * columns.size()) {
    return "has " + std::to_string(num_factors) + " factors for " + std::to_string(m) +
           " points x " + std::to_string(columns.size()) + " columns";
  }
  for (std::size_t i = 0; i < m; ++i) {
    const engine::CalcPoint& p = grid.points[i];
    if (!relight::IsFinite(p.position_m) || !relight::IsFinite(p.normal) ||
        !IsFinite(grid.area_m2[i]) || grid.area_m2[i] < 0) {
      return "has a non-finite point, normal or area (point " + std::to_string(i) + ")";
    }
    if (std::abs(Length(p.normal) - 1) > 1e-6) {
      return "has a normal that is not unit (point " + std::to_string(i) + ", length " +
             std::to_string(Length(p.normal)) + ")";
    }
  }
  if (!IsFinite(grid.spacing_m) || !IsFinite(grid.cell_u_m) || !IsFinite(grid.cell_v_m) ||
      !relight::IsFinite(grid.origin_m) || !relight::IsFinite(grid.u_dir) ||
      !relight::IsFinite(grid.v_dir)) {
    return "has a non-finite spacing or frame";
  }
  return "";
}

void AddVec(google::protobuf::RepeatedField<double>* to, Vec3 v) {
  to->Add(v.x);
  to->Add(v.y);
  to->Add(v.z);
}

Vec3 VecAt(const google::protobuf::RepeatedField<double>& from, int i) {
  return {from[i], from[i + 1], from[i + 2]};
}

// Receives a calculation object's streams: the factors straight into the
// record's vector, the meta into a string; then checks and decodes them.
class CalcObjectReader final : public storage::ResourceSink {
 public:
  Status Begin(const storage::SceneInfo& info, const storage::ResourceSummary& summary) override {
    (void)info;
    format_ = summary.format_version;
    if (format_ != kCalcObjectFormat) {
      return Status(StatusCode::kUnimplemented,
                    "calculation object format version " + std::to_string(format_) +
                        " (this binary reads " + std::to_string(kCalcObjectFormat) + ")");
    }
    return OkStatus();
  }

  StatusOr<void*> Allocate(std::string_view role, uint64_t size) override {
    try {
      if (role == kCalcFactorsRole) {
        if (size % sizeof(float) != 0) return DataLossError("factors stream has a partial float");
        // Value-initialized (one pass of zeros), then read over in place.
        out_.factors.resize(size / sizeof(float));
        has_factors_ = true;
        return NonNull(out_.factors.data());
      }
      std::string& s = small_[std::string(role)];
      s.resize(size);
      return NonNull(s.data());
    } catch (const std::bad_alloc&) {
      return ResourceExhaustedError("out of memory for stream " + std::string(role) + " (" +
                                    std::to_string(size) + " bytes)");
    }
  }

  // After a successful read: the record, or DATA_LOSS naming what is wrong.
  StatusOr<CalcObjectRecord> Finish(std::string_view name, int num_patches) {
    auto meta_it = small_.find(kCalcMetaRole);
    if (meta_it == small_.end() || !has_factors_) {
      return DataLossError("lacks its meta or factors stream");
    }
    if (small_.size() != 1) return DataLossError("has streams its meta does not describe");
    internal::StoredCalcObject meta;
    if (!meta.ParseFromString(meta_it->second)) return DataLossError("meta does not parse");
    if (meta.format_version() != format_) {
      return DataLossError("meta is of format " + std::to_string(meta.format_version()) +
                           ", its row says " + std::to_string(format_));
    }
    if (meta.object().name() != name) {
      return DataLossError("meta names object \"" + meta.object().name() + "\"");
    }
    if (meta.num_patches() != num_patches) {
      return DataLossError("is of " + std::to_string(meta.num_patches()) +
                           " patches, the scene has " + std::to_string(num_patches));
    }
    const int n3 = meta.positions_m_size();
    const int m = n3 / 3;
    if (n3 % 3 != 0 || meta.normals_size() != n3 || meta.areas_m2_size() != m ||
        (meta.cells_size() != 0 && meta.cells_size() != m) || meta.frame_size() != 9) {
      return DataLossError(
          "has " + std::to_string(n3) + " position, " + std::to_string(meta.normals_size()) +
          " normal, " + std::to_string(meta.areas_m2_size()) + " area, " +
          std::to_string(meta.cells_size()) + " cell and " + std::to_string(meta.frame_size()) +
          " frame values (3, 3, 1, 0 or 1 per point, and 9)");
    }
    if (meta.factors_bytes() != out_.factors.size() * sizeof(float)) {
      return DataLossError("factors stream has " +
                           std::to_string(out_.factors.size() * sizeof(float)) +
                           " bytes, its meta says " + std::to_string(meta.factors_bytes()));
    }
    if (meta.nu() > static_cast<uint32_t>(std::numeric_limits<int>::max()) ||
        meta.nv() > static_cast<uint32_t>(std::numeric_limits<int>::max())) {
      return DataLossError("has a cell count out of range");
    }
    engine::CalcGrid& g = out_.grid;
    g.points.resize(static_cast<std::size_t>(m));
    for (int i = 0; i < m; ++i) {
      g.points[static_cast<std::size_t>(i)] = {VecAt(meta.positions_m(), 3 * i),
                                               VecAt(meta.normals(), 3 * i)};
    }
    g.area_m2.assign(meta.areas_m2().begin(), meta.areas_m2().end());
    g.cell.assign(meta.cells().begin(), meta.cells().end());
    g.nu = static_cast<int>(meta.nu());
    g.nv = static_cast<int>(meta.nv());
    g.spacing_m = meta.spacing_m();
    g.cell_u_m = meta.cell_u_m();
    g.cell_v_m = meta.cell_v_m();
    g.origin_m = VecAt(meta.frame(), 0);
    g.u_dir = VecAt(meta.frame(), 3);
    g.v_dir = VecAt(meta.frame(), 6);
    out_.columns.assign(meta.columns().begin(), meta.columns().end());
    if (const std::string why =
            CalcInconsistency(g, out_.columns, out_.factors.size(), num_patches);
        !why.empty()) {
      return DataLossError(why);
    }
    out_.object = std::move(*meta.mutable_object());
    return std::move(out_);
  }

 private:
  void* NonNull(void* p) { return p != nullptr ? p : &empty_; }

  uint32_t format_ = 0;
  CalcObjectRecord out_;
  bool has_factors_ = false;
  std::map<std::string, std::string, std::less<>> small_;
  char empty_ = 0;
};

}  // namespace

std::string CalcObjectResource(std::string_view object_name) {
  return std::string(kCalcPrefix) + std::string(object_name);
}

Status PutCalcObject(storage::SceneStore& store, std::string_view key, int num_patches,
                     const CalcObjectRecord& record) {
  const std::string& name = record.object.name();
  const engine::CalcGrid& g = record.grid;
  if (const std::string why =
          CalcInconsistency(g, record.columns, record.factors.size(), num_patches);
      !why.empty()) {
    return InvalidArgumentError("calculation object " + name + " " + why);
  }
  internal::StoredCalcObject meta;
  meta.set_format_version(kCalcObjectFormat);
  meta.set_num_patches(num_patches);
  *meta.mutable_object() = record.object;
  meta.mutable_positions_m()->Reserve(static_cast<int>(3 * g.points.size()));
  meta.mutable_normals()->Reserve(static_cast<int>(3 * g.points.size()));
  for (const engine::CalcPoint& p : g.points) {
    AddVec(meta.mutable_positions_m(), p.position_m);
    AddVec(meta.mutable_normals(), p.normal);
  }
  meta.mutable_areas_m2()->Add(g.area_m2.begin(), g.area_m2.end());
  meta.mutable_cells()->Add(g.cell.begin(), g.cell.end());
  meta.set_nu(static_cast<uint32_t>(g.nu));
  meta.set_nv(static_cast<uint32_t>(g.nv));
  meta.set_spacing_m(g.spacing_m);
  meta.set_cell_u_m(g.cell_u_m);
  meta.set_cell_v_m(g.cell_v_m);
  AddVec(meta.mutable_frame(), g.origin_m);
  AddVec(meta.mutable_frame(), g.u_dir);
  AddVec(meta.mutable_frame(), g.v_dir);
  meta.mutable_columns()->Add(record.columns.begin(), record.columns.end());
  meta.set_factors_bytes(record.factors.size() * sizeof(float));
  const std::string meta_bytes = meta.SerializeAsString();
  const StreamRef streams[] = {
      StreamOf(std::string(kCalcMetaRole), StreamKind::kResource, meta_bytes),
      StreamOf(std::string(kCalcFactorsRole), StreamKind::kResource, record.factors.data(),
               record.factors.size() * sizeof(float))};
  return store.PutResource(key, CalcObjectResource(name),
                           storage::ResourceSummary{kCalcObjectFormat, kCalcObjectVersion},
                           streams);
}

StatusOr<CalcObjectRecord> GetCalcObject(storage::SceneStore& store, std::string_view key,
                                         std::string_view object_name, int num_patches) {
  const std::string resource = CalcObjectResource(object_name);
  CalcObjectReader reader;
  const Status read = store.GetResource(key, resource, reader);
  StatusOr<CalcObjectRecord> out =
      read.ok() ? reader.Finish(object_name, num_patches) : StatusOr<CalcObjectRecord>(read);
  if (out.ok()) return out;
  const Status& why = out.status();
  const std::string what =
      "calculation object " + std::string(object_name) + " of scene " + std::string(key);
  if (why.code() == StatusCode::kUnimplemented) {  // another format: a cache miss
    (void)store.DropResource(key, resource, why);  // best effort: a miss either way
    return NotFoundError(what + " is in an unsupported format (" + why.message() +
                         "); dropped, compute it again");
  }
  if (why.code() == StatusCode::kDataLoss && read.ok()) {  // intact bytes, inconsistent parts
    const Status st = DataLossError("stored " + what + " " + why.message());
    (void)store.DropResource(key, resource, st);
    return st.WithContext("dropped; compute it again");
  }
  // Storage's own DATA_LOSS (damage, or the reader's in Allocate) has dropped
  // the object already.
  return why.code() == StatusCode::kDataLoss ? why.WithContext(what) : why;
}

StatusOr<std::vector<std::string>> ListCalcObjects(storage::SceneStore& store,
                                                   std::string_view key) {
  RELIGHT_ASSIGN_OR_RETURN(const std::vector<storage::ResourceInfo> resources,
                           store.ListResources(key));
  std::vector<std::string> out;
  for (const storage::ResourceInfo& r : resources) {
    if (r.name.starts_with(kCalcPrefix)) out.push_back(r.name.substr(kCalcPrefix.size()));
  }
  std::sort(out.begin(), out.end());  // already by name; kept sorted whatever the store does
  return out;
}

Status DeleteCalcObject(storage::SceneStore& store, std::string_view key,
                        std::string_view object_name) {
  return store.DeleteResource(key, CalcObjectResource(object_name));
}

}  // namespace relight::record
