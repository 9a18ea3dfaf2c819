#include "server/service/served_scene.h"

#include <algorithm>
#include <bit>
#include <cmath>
#include <cstring>
#include <map>

namespace relight::service {
namespace {

constexpr const char* kChannel[3] = {"r", "g", "b"};

bool ValidScale(float v) { return v >= 0.0f && std::isfinite(v); }

Status CheckRgb(const v1::Rgb& c, const std::string& what) {
  const float v[3] = {c.r(), c.g(), c.b()};
  for (int k = 0; k < 3; ++k) {
    if (!ValidScale(v[k])) {
      return InvalidArgumentError(what + "." + kChannel[k] + " = " + std::to_string(v[k]) +
                                  " must be non-negative and finite");
    }
  }
  return OkStatus();
}

}  // namespace

std::size_t ServedScene::resident_bytes() const {
  std::size_t bytes = system ? static_cast<std::size_t>(record::ResidentFactorBytes(*system)) : 0;
  for (const auto& r : group_responses) bytes += r.size() * sizeof(float);
  bytes += mesh.patches.size() * sizeof(engine::Patch) + own_emission.size() * sizeof(float);
  return bytes;
}


void DeriveEmitters(ServedScene* s) {
  std::map<std::string, int> groups;
  for (const engine::Surface& surf : s->surfaces) {
    if (!surf.emitter_group.empty()) groups.emplace(surf.emitter_group, 0);
  }
  s->group_names.clear();
  for (auto& [name, index] : groups) {
    index = static_cast<int>(s->group_names.size());
    s->group_names.push_back(name);
  }
  s->surface_group.assign(s->surfaces.size(), -1);
  for (std::size_t i = 0; i < s->surfaces.size(); ++i) {
    const std::string& g = s->surfaces[i].emitter_group;
    if (!g.empty()) s->surface_group[i] = groups.at(g);
  }
  const int n = s->num_patches();
  s->own_emission.assign(static_cast<std::size_t>(n) * 3, 0.0f);
  for (int p = 0; p < n; ++p) {
    const engine::Rgb& e = s->surfaces[static_cast<std::size_t>(s->mesh.patches[static_cast<std::size_t>(p)].surface)].emission_w_m2;
    std::copy(e.begin(), e.end(), s->own_emission.begin() + 3 * p);
  }
}

StatusOr<std::shared_ptr<const ServedScene>> BuildServedScene(
    std::string id, std::string name, std::vector<engine::Surface> surfaces, engine::Mesh mesh,
    std::shared_ptr<const engine::RadiositySystem> system,
    std::optional<std::vector<record::EmitterResponse>> stored_responses) {
  if (mesh.num_patches() != system->num_patches()) {
    return DataLossError("scene " + id + ": mesh has " + std::to_string(mesh.num_patches()) +
                         " patches, factor " + std::to_string(system->num_patches()));
  }
  auto served = std::make_shared<ServedScene>();
  served->id = std::move(id);
  served->name = std::move(name);
  served->system = std::move(system);
  served->mesh = std::move(mesh);
  served->surfaces = std::move(surfaces);
  DeriveEmitters(served.get());
  const int groups = static_cast<int>(served->group_names.size());
  if (!stored_responses) {
    if (groups > 0) {  // one multi-RHS solve for every group's response
      const std::vector<float> e = GroupEmissions(*served);
      std::vector<float> b(e.size());
      RELIGHT_RETURN_IF_ERROR(served->system->SolveBatch(groups, e, b));
      const std::size_t stride = served->own_emission.size();
      for (int g = 0; g < groups; ++g) {
        const auto first = b.begin() + static_cast<std::ptrdiff_t>(g * stride);
        served->group_responses.emplace_back(first, first + static_cast<std::ptrdiff_t>(stride));
      }
    }
    return std::shared_ptr<const ServedScene>(std::move(served));
  }
  served->group_responses.resize(served->group_names.size());
  for (record::EmitterResponse& r : *stored_responses) {
    auto it = std::lower_bound(served->group_names.begin(), served->group_names.end(), r.name);
    if (it != served->group_names.end() && *it == r.name) {
      served->group_responses[static_cast<std::size_t>(it - served->group_names.begin())] =
          std::move(r.radiosity);
    }
  }
  for (std::size_t g = 0; g < served->group_names.size(); ++g) {
    if (served->group_responses[g].size() != served->own_emission.size()) {
      return DataLossError("scene " + served->id + ": stored response of group " +
                           served->group_names[g] + " is missing or of the wrong size");
    }
  }
  return std::shared_ptr<const ServedScene>(std::move(served));
}

std::vector<float> GroupEmissions(const ServedScene& s) {
  const std::size_t stride = s.own_emission.size();
  std::vector<float> out(stride * s.group_names.size(), 0.0f);
  for (int p = 0; p < s.num_patches(); ++p) {
    const int g = s.surface_group[static_cast<std::size_t>(s.mesh.patches[static_cast<std::size_t>(p)].surface)];
    if (g < 0) continue;
    for (int c = 0; c < 3; ++c) {
      out[static_cast<std::size_t>(g) * stride + 3 * static_cast<std::size_t>(p) + c] =
          s.own_emission[3 * static_cast<std::size_t>(p) + c];
    }
  }
  return out;
}

StatusOr<EmissionPlan> PlanEmission(const ServedScene& s, const v1::RelightRequest& req) {
  const int n = s.num_patches();
  const std::size_t stride = 3 * static_cast<std::size_t>(n);
  EmissionPlan plan;
  switch (req.emission_case()) {
    case v1::RelightRequest::kDense: {
      const auto& rgb = req.dense().rgb();
      if (static_cast<std::size_t>(rgb.size()) != stride) {
        return InvalidArgumentError("dense emission has " + std::to_string(rgb.size()) +
                                    " values, expected " + std::to_string(stride) + " (3 per patch, " +
                                    std::to_string(n) + " patches)");
      }
      plan.dense.assign(rgb.begin(), rgb.end());
      for (std::size_t v = 0; v < stride; ++v) {
        if (!ValidScale(plan.dense[v])) {
          return InvalidArgumentError("dense emission of patch " + std::to_string(v / 3) + "." +
                                      kChannel[v % 3] + " = " + std::to_string(plan.dense[v]) +
                                      " must be non-negative and finite");
        }
      }
      return plan;
    }
    case v1::RelightRequest::kSparse: {
      const auto& sp = req.sparse();
      if (sp.rgb_size() != 3 * sp.patches_size()) {
        return InvalidArgumentError("sparse emission has " + std::to_string(sp.patches_size()) +
                                    " patches but " + std::to_string(sp.rgb_size()) +
                                    " values (expected 3 per patch)");
      }
      plan.dense.assign(stride, 0.0f);
      for (int k = 0; k < sp.patches_size(); ++k) {
        const uint32_t p = sp.patches(k);
        if (p >= static_cast<uint32_t>(n)) {
          return InvalidArgumentError("sparse emission entry " + std::to_string(k) + ": patch " +
                                      std::to_string(p) + " out of range (" + std::to_string(n) +
                                      " patches)");
        }
        for (int c = 0; c < 3; ++c) {
          const float v = sp.rgb(3 * k + c);
          if (!ValidScale(v)) {
            return InvalidArgumentError("sparse emission entry " + std::to_string(k) + " (patch " +
                                        std::to_string(p) + ")." + kChannel[c] + " = " +
                                        std::to_string(v) + " must be non-negative and finite");
          }
          plan.dense[3 * static_cast<std::size_t>(p) + c] = v;
        }
      }
      return plan;
    }
    case v1::RelightRequest::kGroups: {
      const v1::GroupEmission& ge = req.groups();
      std::vector<engine::Rgb> scales(s.group_names.size(), engine::Rgb{0, 0, 0});
      for (const auto& [name, rgb] : ge.scales()) {
        auto it = std::lower_bound(s.group_names.begin(), s.group_names.end(), name);
        if (it == s.group_names.end() || *it != name) {
          return NotFoundError("emitter group \"" + name + "\" is not in scene " + s.id);
        }
        RELIGHT_RETURN_IF_ERROR(CheckRgb(rgb, "scale of group \"" + name + "\""));
        scales[static_cast<std::size_t>(it - s.group_names.begin())] = {rgb.r(), rgb.g(), rgb.b()};
      }
      if (ge.surface_overrides().empty()) {
        plan.group_fast_path = true;
        plan.group_scales = std::move(scales);
        return plan;
      }
      // Overrides: build the dense emission and take the full solve path.
      std::map<std::string, engine::Rgb> overrides;
      for (const auto& [name, rgb] : ge.surface_overrides()) {
        RELIGHT_RETURN_IF_ERROR(CheckRgb(rgb, "override of surface \"" + name + "\""));
        overrides[name] = {rgb.r(), rgb.g(), rgb.b()};
      }
      std::vector<const engine::Rgb*> surface_override(s.surfaces.size(), nullptr);
      for (const auto& [name, rgb] : overrides) {
        auto it = std::find_if(s.surfaces.begin(), s.surfaces.end(),
                               [&want = name](const engine::Surface& x) { return x.name == want; });
        if (it == s.surfaces.end()) return NotFoundError("surface \"" + name + "\" is not in scene " + s.id);
        surface_override[static_cast<std::size_t>(it - s.surfaces.begin())] = &rgb;
      }
      plan.dense.assign(stride, 0.0f);
      for (int p = 0; p < n; ++p) {
        const auto surf = static_cast<std::size_t>(s.mesh.patches[static_cast<std::size_t>(p)].surface);
        const int g = s.surface_group[surf];
        for (int c = 0; c < 3; ++c) {
          float v = 0;
          if (surface_override[surf] != nullptr) {
            v = (*surface_override[surf])[static_cast<std::size_t>(c)];
          } else if (g >= 0) {
            v = s.own_emission[3 * static_cast<std::size_t>(p) + c] * scales[static_cast<std::size_t>(g)][static_cast<std::size_t>(c)];
          }
          plan.dense[3 * static_cast<std::size_t>(p) + c] = v;
        }
      }
      return plan;
    }
    case v1::RelightRequest::kOwn: {
      // Every group at scale 1 is the scene's own emission exactly when no
      // surface emits outside a group; then the group responses answer it.
      bool all_grouped = !s.group_names.empty();
      for (std::size_t i = 0; i < s.surfaces.size(); ++i) {
        const engine::Rgb& e = s.surfaces[i].emission_w_m2;
        if (s.surface_group[i] < 0 && (e[0] > 0 || e[1] > 0 || e[2] > 0)) all_grouped = false;
      }
      if (all_grouped && s.group_responses.size() == s.group_names.size()) {
        plan.group_fast_path = true;
        plan.group_scales.assign(s.group_names.size(), engine::Rgb{1, 1, 1});
      } else {
        plan.dense = s.own_emission;
      }
      return plan;
    }
    case v1::RelightRequest::EMISSION_NOT_SET: break;
  }
  return InvalidArgumentError("request " + std::to_string(req.request_id()) +
                              " has no emission (dense, sparse, groups or own)");
}

std::vector<float> CombineGroupResponses(const ServedScene& s, const EmissionPlan& plan) {
  const std::size_t stride = 3 * static_cast<std::size_t>(s.num_patches());
  std::vector<float> b(stride, 0.0f);
  for (std::size_t g = 0; g < plan.group_scales.size(); ++g) {
    const engine::Rgb& k = plan.group_scales[g];
    if (k[0] == 0 && k[1] == 0 && k[2] == 0) continue;
    const float* r = s.group_responses[g].data();
    for (std::size_t v = 0; v < stride; v += 3) {
      b[v] += k[0] * r[v];
      b[v + 1] += k[1] * r[v + 1];
      b[v + 2] += k[2] * r[v + 2];
    }
  }
  return b;
}

Status FillResponse(const ServedScene& s, const v1::RelightRequest& req,
                    std::span<const float> radiosity, v1::RelightResponse* resp) {
  const int n = s.num_patches();
  std::vector<float> subset;
  std::span<const float> out = radiosity;
  if (!req.patch_subset().empty()) {
    subset.reserve(3 * static_cast<std::size_t>(req.patch_subset_size()));
    for (int k = 0; k < req.patch_subset_size(); ++k) {
      const uint32_t p = req.patch_subset(k);
      if (p >= static_cast<uint32_t>(n)) {
        return InvalidArgumentError("patch_subset entry " + std::to_string(k) + ": patch " +
                                    std::to_string(p) + " out of range (" + std::to_string(n) +
                                    " patches)");
      }
      subset.insert(subset.end(), radiosity.begin() + 3 * p, radiosity.begin() + 3 * p + 3);
    }
    out = subset;
  }
  resp->set_num_patches(static_cast<uint32_t>(out.size() / 3));
  if (req.encoding() == v1::FLOAT_LE_BYTES) {
    static_assert(std::endian::native == std::endian::little, "relight targets little-endian hosts");
    resp->set_radiosity_le(reinterpret_cast<const char*>(out.data()), out.size() * sizeof(float));
  } else {
    resp->mutable_radiosity()->Add(out.begin(), out.end());
  }
  if (req.per_vertex()) {
    const std::vector<float> v = engine::PatchToVertexValues(s.mesh, radiosity, 3);
    resp->mutable_vertex_radiosity()->Add(v.begin(), v.end());
  }
  return OkStatus();
}

v1::PatchChunk MakePatchChunk(const ServedScene& s, int first, int count) {
  v1::PatchChunk chunk;
  chunk.set_first_patch(static_cast<uint32_t>(first));
  chunk.set_count(static_cast<uint32_t>(count));
  chunk.set_total_patches(static_cast<uint32_t>(s.num_patches()));
  for (int i = first; i < first + count; ++i) {
    const engine::Patch& p = s.mesh.patches[static_cast<std::size_t>(i)];
    for (const engine::Vec3& c : p.corners_m) {
      chunk.add_corners(static_cast<float>(c.x));
      chunk.add_corners(static_cast<float>(c.y));
      chunk.add_corners(static_cast<float>(c.z));
    }
    for (double v : {p.normal.x, p.normal.y, p.normal.z}) chunk.add_normals(static_cast<float>(v));
    for (double v : {p.centroid_m.x, p.centroid_m.y, p.centroid_m.z}) chunk.add_centroids(static_cast<float>(v));
    chunk.add_areas_m2(static_cast<float>(p.area_m2));
    chunk.add_surface_ids(static_cast<uint32_t>(p.surface));
  }
  if (first == 0) {
    for (const engine::Vec3& v : s.mesh.vertices_m) {
      for (double x : {v.x, v.y, v.z}) chunk.add_vertex_positions(static_cast<float>(x));
    }
    for (const engine::Patch& p : s.mesh.patches) {
      for (int32_t v : p.vertex) chunk.add_patch_vertices(static_cast<uint32_t>(v));
    }
    for (const engine::Surface& surf : s.surfaces) chunk.add_surface_names(surf.name);
  }
  return chunk;
}

}  // namespace relight::service
