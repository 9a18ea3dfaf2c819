#include "server/service/served_scene.h"

#include <algorithm>
#include <map>

namespace relight::service {

std::size_t ServedScene::resident_bytes() const {
  std::size_t bytes = system ? static_cast<std::size_t>(record::ResidentFactorBytes(*system)) : 0;
  for (const auto& r : group_responses) bytes += r.size() * sizeof(float);
  for (const auto& r : group_incident) bytes += r.size() * sizeof(float);
  bytes += patch_area.size() * sizeof(double) + patch_rho.size() * sizeof(engine::Rgb);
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
  s->patch_area.resize(static_cast<std::size_t>(n));
  s->patch_rho.resize(static_cast<std::size_t>(n));
  for (int p = 0; p < n; ++p) {
    const engine::Patch& patch = s->mesh.patches[static_cast<std::size_t>(p)];
    const engine::Surface& surf = s->surfaces[static_cast<std::size_t>(patch.surface)];
    std::copy(surf.emission_w_m2.begin(), surf.emission_w_m2.end(),
              s->own_emission.begin() + 3 * p);
    s->patch_area[static_cast<std::size_t>(p)] = patch.area_m2;
    s->patch_rho[static_cast<std::size_t>(p)] = surf.reflectance;
  }
}

namespace {

// Fills group_incident from the group responses (see ServedScene).
void DeriveGroupIncident(ServedScene* s) {
  const std::vector<float> e = GroupEmissions(*s);
  const std::size_t stride = s->own_emission.size();
  s->group_incident.clear();
  for (std::size_t g = 0; g < s->group_responses.size(); ++g) {
    std::vector<float> h(stride);
    s->system->IncidentFromPatches(s->patch_area, s->patch_rho,
                                   std::span<const float>(e.data() + g * stride, stride),
                                   s->group_responses[g], h);
    s->group_incident.push_back(std::move(h));
  }
}

// ServedScene::energy_balance. When every emitting surface is in a group,
// the own emission is the sum of the groups' and its incident light the sum
// of group_incident: no solve. Otherwise one solve of the own emission.
Status DeriveEnergyBalance(ServedScene* s) {
  const std::size_t stride = s->own_emission.size();
  bool emits = false, ungrouped = false;
  for (int p = 0; p < s->num_patches(); ++p) {
    const int surface = s->mesh.patches[static_cast<std::size_t>(p)].surface;
    for (int c = 0; c < 3; ++c) {
      if (s->own_emission[3 * static_cast<std::size_t>(p) + c] > 0) {
        emits = true;
        ungrouped = ungrouped || s->surface_group[static_cast<std::size_t>(surface)] < 0;
      }
    }
  }
  if (!emits) {
    s->energy_balance.reset();
    return OkStatus();
  }
  std::vector<float> h(stride, 0.0f);
  if (ungrouped) {
    std::vector<float> b(stride);
    RELIGHT_RETURN_IF_ERROR(s->system->Solve(s->own_emission, b));
    s->system->IncidentFromPatches(s->patch_area, s->patch_rho, s->own_emission, b, h);
  } else {
    for (const std::vector<float>& g : s->group_incident) {
      for (std::size_t k = 0; k < stride; ++k) h[k] += g[k];
    }
  }
  s->energy_balance = engine::AbsorbedOverEmitted(s->patch_area, s->patch_rho, s->own_emission, h);
  return OkStatus();
}

}  // namespace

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
    DeriveGroupIncident(served.get());
    RELIGHT_RETURN_IF_ERROR(DeriveEnergyBalance(served.get()));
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
  DeriveGroupIncident(served.get());
  RELIGHT_RETURN_IF_ERROR(DeriveEnergyBalance(served.get()));
  return std::shared_ptr<const ServedScene>(std::move(served));
}

std::vector<float> GroupEmissions(const ServedScene& s) {
  const std::size_t stride = s.own_emission.size();
  std::vector<float> out(stride * s.group_names.size(), 0.0f);
  for (int p = 0; p < s.num_patches(); ++p) {
    const int g = s.surface_group[static_cast<std::size_t>(
        s.mesh.patches[static_cast<std::size_t>(p)].surface)];
    if (g < 0) continue;
    for (int c = 0; c < 3; ++c) {
      out[static_cast<std::size_t>(g) * stride + 3 * static_cast<std::size_t>(p) + c] =
          s.own_emission[3 * static_cast<std::size_t>(p) + c];
    }
  }
  return out;
}

v1::PatchChunk MakePatchChunk(const ServedScene& s, int first, int count) {
  v1::PatchChunk chunk;
  chunk.set_first_patch(static_cast<uint32_t>(first));
  chunk.set_count(static_cast<uint32_t>(count));
  chunk.set_total_patches(static_cast<uint32_t>(s.num_patches()));
  for (int i = first; i < first + count; ++i) {
    const engine::Patch& p = s.mesh.patches[static_cast<std::size_t>(i)];
    for (const Vec3& c : p.corners_m) {
      chunk.add_corners(static_cast<float>(c.x));
      chunk.add_corners(static_cast<float>(c.y));
      chunk.add_corners(static_cast<float>(c.z));
    }
    for (double v : {p.normal.x, p.normal.y, p.normal.z}) chunk.add_normals(static_cast<float>(v));
    for (double v : {p.centroid_m.x, p.centroid_m.y, p.centroid_m.z})
      chunk.add_centroids(static_cast<float>(v));
    chunk.add_areas_m2(static_cast<float>(p.area_m2));
    chunk.add_surface_ids(static_cast<uint32_t>(p.surface));
  }
  if (first == 0) {
    for (const Vec3& v : s.mesh.vertices_m) {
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
