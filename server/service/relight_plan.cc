#include "server/service/relight_plan.h"

#include <algorithm>
#include <bit>
#include <cmath>
#include <cstring>
#include <map>
#include <string>

#include "server/common/check.h"
#include "server/engine/parallel.h"
#include "server/service/combine.h"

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

std::string OutOfRange(const char* what, int k, uint32_t patch, int n) {
  return std::string(what) + " entry " + std::to_string(k) + ": patch " + std::to_string(patch) +
         " out of range (" + std::to_string(n) + " patches)";
}

std::size_t Index(int patch) { return static_cast<std::size_t>(patch); }

Status PlanDense(const ServedScene& s, const v1::DenseEmission& dense, RelightPlan* plan) {
  const std::size_t stride = 3 * Index(s.num_patches());
  const auto& rgb = dense.rgb();
  if (static_cast<std::size_t>(rgb.size()) != stride) {
    return InvalidArgumentError("dense emission has " + std::to_string(rgb.size()) +
                                " values, expected " + std::to_string(stride) + " (3 per patch, " +
                                std::to_string(s.num_patches()) + " patches)");
  }
  plan->emission = std::span<const float>(rgb.data(), stride);
  for (std::size_t v = 0; v < stride; ++v) {
    if (!ValidScale(plan->emission[v])) {
      return InvalidArgumentError("dense emission of patch " + std::to_string(v / 3) + "." +
                                  kChannel[v % 3] + " = " + std::to_string(plan->emission[v]) +
                                  " must be non-negative and finite");
    }
  }
  return OkStatus();
}

Status PlanSparse(const ServedScene& s, const v1::SparseEmission& sp, RelightPlan* plan) {
  const int n = s.num_patches();
  if (sp.rgb_size() != 3 * sp.patches_size()) {
    return InvalidArgumentError("sparse emission has " + std::to_string(sp.patches_size()) +
                                " patches but " + std::to_string(sp.rgb_size()) +
                                " values (expected 3 per patch)");
  }
  std::vector<float>& e = plan->built_emission;
  e.assign(3 * Index(n), 0.0f);
  for (int k = 0; k < sp.patches_size(); ++k) {
    const uint32_t p = sp.patches(k);
    if (p >= static_cast<uint32_t>(n)) {
      return InvalidArgumentError(OutOfRange("sparse emission", k, p, n));
    }
    for (int c = 0; c < 3; ++c) {
      const float v = sp.rgb(3 * k + c);
      if (!ValidScale(v)) {
        return InvalidArgumentError("sparse emission entry " + std::to_string(k) + " (patch " +
                                    std::to_string(p) + ")." + kChannel[c] + " = " +
                                    std::to_string(v) + " must be non-negative and finite");
      }
      e[3 * static_cast<std::size_t>(p) + static_cast<std::size_t>(c)] = v;
    }
  }
  plan->emission = e;
  return OkStatus();
}

// Index of `name` in the sorted `names`, or -1.
int IndexOf(const std::vector<std::string>& names, const std::string& name) {
  auto it = std::lower_bound(names.begin(), names.end(), name);
  return it != names.end() && *it == name ? static_cast<int>(it - names.begin()) : -1;
}

engine::Rgb Times(const engine::Rgb& a, const engine::Rgb& b) {
  return {a[0] * b[0], a[1] * b[1], a[2] * b[2]};
}

// Every luminaire at its nominal output.
void AllLuminairesOn(const ServedLayout* layout, RelightPlan* plan) {
  if (layout == nullptr) return;
  for (const ServedLuminaire& l : layout->luminaires) plan->luminaire_scales.push_back(l.nominal());
}

Status PlanGroups(const ServedScene& s, const ServedLayout* layout, const v1::GroupEmission& ge,
                  RelightPlan* plan) {
  std::vector<engine::Rgb> scales(s.group_names.size(), engine::Rgb{0, 0, 0});
  const std::size_t num_circuits = layout != nullptr ? layout->circuits.size() : 0;
  std::vector<engine::Rgb> circuit(num_circuits, engine::Rgb{0, 0, 0});
  for (const auto& [name, rgb] : ge.scales()) {
    const int g = IndexOf(s.group_names, name);
    const int c = layout != nullptr ? IndexOf(layout->circuits, name) : -1;
    if (g < 0 && c < 0) {
      // (The wording without a layout is what it was before circuits.)
      return NotFoundError(
          std::string(layout != nullptr ? "emitter group or circuit \"" : "emitter group \"") +
          name + "\" is not in scene " + s.id);
    }
    RELIGHT_RETURN_IF_ERROR(CheckRgb(rgb, "scale of group \"" + name + "\""));
    const engine::Rgb k{rgb.r(), rgb.g(), rgb.b()};
    if (g >= 0) scales[static_cast<std::size_t>(g)] = k;
    if (c >= 0) circuit[static_cast<std::size_t>(c)] = k;
  }
  if (layout != nullptr && (!ge.scales().empty() || !ge.luminaires().empty())) {
    std::vector<engine::Rgb> level(layout->luminaires.size());
    for (std::size_t l = 0; l < level.size(); ++l) {
      level[l] = circuit[static_cast<std::size_t>(layout->circuit_of[l])];
    }
    for (const auto& [name, rgb] : ge.luminaires()) {
      const int l = layout->Find(name);
      if (l < 0) {
        return NotFoundError("luminaire \"" + name + "\" is not in the layout of scene " + s.id +
                             " (version " + std::to_string(layout->version) + ")");
      }
      RELIGHT_RETURN_IF_ERROR(CheckRgb(rgb, "level of luminaire \"" + name + "\""));
      level[static_cast<std::size_t>(l)] = {rgb.r(), rgb.g(), rgb.b()};
    }
    bool any = false;
    for (std::size_t l = 0; l < level.size(); ++l) {
      level[l] = Times(level[l], layout->luminaires[l].nominal());
      any = any || level[l][0] > 0 || level[l][1] > 0 || level[l][2] > 0;
    }
    if (any) plan->luminaire_scales = std::move(level);
  } else if (!ge.luminaires().empty()) {
    return NotFoundError("luminaire \"" + ge.luminaires().begin()->first + "\" is not in scene " +
                         s.id + " (it has no luminaire layout)");
  }
  if (ge.surface_overrides().empty()) {
    plan->path = RelightPlan::Path::kGroupResponses;
    plan->group_scales = std::move(scales);
    return OkStatus();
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
    if (it == s.surfaces.end()) {
      return NotFoundError("surface \"" + name + "\" is not in scene " + s.id);
    }
    surface_override[static_cast<std::size_t>(it - s.surfaces.begin())] = &rgb;
  }
  std::vector<float>& e = plan->built_emission;
  e.assign(3 * Index(s.num_patches()), 0.0f);
  for (int p = 0; p < s.num_patches(); ++p) {
    const auto surf = static_cast<std::size_t>(s.mesh.patches[Index(p)].surface);
    const int g = s.surface_group[surf];
    for (std::size_t c = 0; c < 3; ++c) {
      float v = 0;
      if (surface_override[surf] != nullptr) {
        v = (*surface_override[surf])[c];
      } else if (g >= 0) {
        v = s.own_emission[3 * Index(p) + c] * scales[static_cast<std::size_t>(g)][c];
      }
      e[3 * Index(p) + c] = v;
    }
  }
  plan->emission = e;
  return OkStatus();
}

void PlanOwn(const ServedScene& s, const ServedLayout* layout, RelightPlan* plan) {
  AllLuminairesOn(layout, plan);
  // Every group at scale 1 is the scene's own emission exactly when no
  // surface emits outside a group; then the group responses answer it (with
  // no group at all when nothing emits: a scene lit by luminaires only).
  bool all_grouped = true;
  for (std::size_t i = 0; i < s.surfaces.size(); ++i) {
    const engine::Rgb& e = s.surfaces[i].emission_w_m2;
    if (s.surface_group[i] < 0 && (e[0] > 0 || e[1] > 0 || e[2] > 0)) all_grouped = false;
  }
  if (all_grouped && s.group_responses.size() == s.group_names.size()) {
    plan->path = RelightPlan::Path::kGroupResponses;
    plan->group_scales.assign(s.group_names.size(), engine::Rgb{1, 1, 1});
  } else {
    plan->emission = s.own_emission;
  }
}

}  // namespace

StatusOr<RelightPlan> PlanRelight(const ServedScene& s, const ServedLayout* layout,
                                  const v1::RelightRequest& req, const ServedCalculations* calcs) {
  RelightPlan plan;
  plan.layout = layout;
  if (calcs != nullptr) CHECK_EQ(calcs->layout_version, layout != nullptr ? layout->version : 0);
  for (int k = 0; k < req.calculations_size(); ++k) {
    const ServedCalcObject* o = calcs != nullptr ? calcs->Find(req.calculations(k)) : nullptr;
    if (o == nullptr) {
      return NotFoundError("calculations[" + std::to_string(k) + "]: calculation object \"" +
                           req.calculations(k) + "\" is not in scene " + s.id);
    }
    plan.calculations.push_back(o);
  }
  plan.calculations_rgb = req.calculations_rgb();
  switch (req.emission_case()) {
    case v1::RelightRequest::kDense:
      RELIGHT_RETURN_IF_ERROR(PlanDense(s, req.dense(), &plan));
      break;
    case v1::RelightRequest::kSparse:
      RELIGHT_RETURN_IF_ERROR(PlanSparse(s, req.sparse(), &plan));
      break;
    case v1::RelightRequest::kGroups:
      RELIGHT_RETURN_IF_ERROR(PlanGroups(s, layout, req.groups(), &plan));
      break;
    case v1::RelightRequest::kOwn:
      PlanOwn(s, layout, &plan);
      break;
    case v1::RelightRequest::EMISSION_NOT_SET:
      return InvalidArgumentError("request " + std::to_string(req.request_id()) +
                                  " has no emission (dense, sparse, groups or own)");
  }
  const int n = s.num_patches();
  for (int k = 0; k < req.patch_subset_size(); ++k) {
    if (req.patch_subset(k) >= static_cast<uint32_t>(n)) {
      return InvalidArgumentError(OutOfRange("patch_subset", k, req.patch_subset(k), n));
    }
  }
  plan.patch_subset = std::span<const uint32_t>(req.patch_subset().data(),
                                                static_cast<std::size_t>(req.patch_subset_size()));
  plan.float_le_bytes = req.encoding() == v1::FLOAT_LE_BYTES;
  plan.per_vertex = req.per_vertex();
  plan.incident = req.incident();
  return plan;
}

std::span<float> RadiosityOutput(const RelightPlan& plan, const ServedScene& s,
                                 v1::RelightResponse* response, std::vector<float>* scratch) {
  const std::size_t values = 3 * Index(s.num_patches());
  if (!plan.patch_subset.empty()) {
    scratch->resize(values);
    return *scratch;
  }
  if (plan.float_le_bytes) {
    static_assert(std::endian::native == std::endian::little,
                  "relight targets little-endian hosts");
    std::string* bytes = response->mutable_radiosity_le();
    bytes->resize(values * sizeof(float));
    // The string's buffer is the float array the client receives.
    return std::span<float>(reinterpret_cast<float*>(bytes->data()), values);
  }
  auto* floats = response->mutable_radiosity();
  floats->Resize(static_cast<int>(values), 0.0f);
  return std::span<float>(floats->mutable_data(), values);
}

namespace {

bool IsZero(const engine::Rgb& k) { return k[0] == 0 && k[1] == 0 && k[2] == 0; }

// The photometric value Y of a linear Rec. 709 triple.
float Luma(const float* v) { return 0.2126f * v[0] + 0.7152f * v[1] + 0.0722f * v[2]; }

// out += k .* in over n x 3 values (combine.h).
void AddScaled(std::span<float> out, const std::vector<float>& in, const engine::Rgb& k) {
  CHECK_EQ(in.size(), out.size());
  service::AddScaled(out.data(), in.data(), out.size() / 3, k);
}

void AddLuminaireRadiosity(const RelightPlan& plan, std::span<float> b) {
  for (std::size_t l = 0; l < plan.luminaire_scales.size(); ++l) {
    if (IsZero(plan.luminaire_scales[l])) continue;
    AddScaled(b, plan.layout->luminaires[l].response->radiosity, plan.luminaire_scales[l]);
  }
}

// The incident illuminance, total and direct (n x 3 each), of the plan's
// answer; `radiosity` as FinishRadiosity receives it.
void Incident(const RelightPlan& plan, const ServedScene& s, std::span<const float> radiosity,
              std::vector<float>* total, std::vector<float>* direct) {
  const std::size_t values = 3 * Index(s.num_patches());
  total->assign(values, 0.0f);
  direct->assign(values, 0.0f);
  if (plan.path == RelightPlan::Path::kTriangularSolve) {
    s.system->IncidentFromPatches(s.patch_area, s.patch_rho, plan.emission, radiosity, *total);
  } else {
    for (std::size_t g = 0; g < plan.group_scales.size(); ++g) {
      if (!IsZero(plan.group_scales[g]))
        AddScaled(*total, s.group_incident[g], plan.group_scales[g]);
    }
  }
  for (std::size_t l = 0; l < plan.luminaire_scales.size(); ++l) {
    const engine::Rgb& k = plan.luminaire_scales[l];
    if (IsZero(k)) continue;
    const LuminaireResponse& r = *plan.layout->luminaires[l].response;
    AddScaled(*direct, r.direct_rgb, k);
    AddScaled(*total, r.incident, k);
  }
}

// Appends `values` (n x 3) to the response as RGB triples and their Y, in
// the plan's patch order.
void AppendIncident(const RelightPlan& plan, const std::vector<float>& values,
                    google::protobuf::RepeatedField<float>* rgb,
                    google::protobuf::RepeatedField<float>* y) {
  const std::size_t count =
      plan.patch_subset.empty() ? values.size() / 3 : plan.patch_subset.size();
  rgb->Resize(static_cast<int>(3 * count), 0.0f);
  y->Resize(static_cast<int>(count), 0.0f);
  float* out = rgb->mutable_data();
  float* lum = y->mutable_data();
  for (std::size_t k = 0; k < count; ++k) {
    const std::size_t p = plan.patch_subset.empty() ? k : plan.patch_subset[k];
    const float* v = values.data() + 3 * p;
    out[3 * k] = v[0];
    out[3 * k + 1] = v[1];
    out[3 * k + 2] = v[2];
    lum[k] = Luma(v);
  }
}

}  // namespace

void CombineGroupResponses(const RelightPlan& plan, const ServedScene& s, std::span<float> b) {
  CHECK(plan.path == RelightPlan::Path::kGroupResponses);
  CHECK_EQ(plan.group_scales.size(), s.group_responses.size());
  CHECK_EQ(b.size(), 3 * Index(s.num_patches()));
  // The first term sets b (no zeroing pass over the 96 KB of an 8000-patch
  // answer and no re-read of it); the rest add to it. Groups, then
  // luminaires, as the solve path's FinishRadiosity adds them.
  bool set = false;
  auto add = [&](const std::vector<float>& r, const engine::Rgb& k) {
    if (IsZero(k)) return;
    CHECK_EQ(r.size(), b.size());
    if (set) {
      service::AddScaled(b.data(), r.data(), b.size() / 3, k);
    } else {
      service::SetScaled(b.data(), r.data(), b.size() / 3, k);
      set = true;
    }
  };
  for (std::size_t g = 0; g < plan.group_scales.size(); ++g) {
    add(s.group_responses[g], plan.group_scales[g]);
  }
  for (std::size_t l = 0; l < plan.luminaire_scales.size(); ++l) {
    add(plan.layout->luminaires[l].response->radiosity, plan.luminaire_scales[l]);
  }
  if (!set) std::fill(b.begin(), b.end(), 0.0f);
}

namespace {

// One calculation object's illuminance for the plan's answer, `radiosity`
// the final n x 3 (luminaires included).
Status AnswerCalculation(const RelightPlan& plan, const ServedCalcObject& o,
                         std::span<const float> radiosity, v1::CalcResult* out) {
  const CalcGeometry& g = *o.geometry;
  const std::size_t m = static_cast<std::size_t>(g.num_points());
  out->set_name(g.spec().name());
  // RGB into the response when asked for, else into scratch for the Y.
  thread_local std::vector<float> scratch_e, scratch_ed;
  float* pe = nullptr;
  float* ped = nullptr;
  if (plan.calculations_rgb) {
    out->mutable_e()->Resize(static_cast<int>(3 * m), 0.0f);
    out->mutable_e_direct()->Resize(static_cast<int>(3 * m), 0.0f);
    pe = out->mutable_e()->mutable_data();
    ped = out->mutable_e_direct()->mutable_data();
  } else {
    scratch_e.assign(3 * m, 0.0f);
    scratch_ed.assign(3 * m, 0.0f);
    pe = scratch_e.data();
    ped = scratch_ed.data();
  }
  const std::span<float> e(pe, 3 * m);
  const std::span<float> ed(ped, 3 * m);
  const bool combined = plan.path == RelightPlan::Path::kGroupResponses;
  if (!combined) {
    // E = F [B | E_own] over the seen columns: one streaming gather, width
    // 6. B here already holds the luminaires' radiosity; their direct light
    // follows.
    const std::size_t k = g.columns().size();
    thread_local std::vector<float> values, gathered;
    values.resize(6 * k);
    gathered.resize(6 * m);
    for (std::size_t r = 0; r < k; ++r) {
      const std::size_t j = 3 * static_cast<std::size_t>(g.columns()[r]);
      std::memcpy(&values[6 * r], &radiosity[j], 3 * sizeof(float));
      std::memcpy(&values[6 * r + 3], &plan.emission[j], 3 * sizeof(float));
    }
    RELIGHT_RETURN_IF_ERROR(
        engine::GatherInto(g.factors(), g.num_points(), static_cast<int>(k), values, 6, gathered));
    for (std::size_t i = 0; i < m; ++i) {
      std::memcpy(&e[3 * i], &gathered[6 * i], 3 * sizeof(float));
      std::memcpy(&ed[3 * i], &gathered[6 * i + 3], 3 * sizeof(float));
    }
  }
  // The groups' and luminaires' point responses, a block of points at a
  // time so the block's sums stay in L1 while every response streams past:
  // on the group path the whole response; on the solve path the
  // luminaires' radiosity is in B already, so only their direct light.
  // Blocks go to every core (engine::RunOnAllCores): a grid's responses are
  // megabytes, and one core's share of the memory bandwidth bounds the pass.
  constexpr std::size_t kBlock = 512;
  const int blocks = static_cast<int>((m + kBlock - 1) / kBlock);
  engine::RunOnAllCores(blocks, [&](int block) {
    const std::size_t b0 = static_cast<std::size_t>(block) * kBlock;
    const std::size_t nb = std::min(kBlock, m - b0);
    float* eb = e.data() + 3 * b0;
    float* edb = ed.data() + 3 * b0;
    for (std::size_t q = 0; combined && q < plan.group_scales.size(); ++q) {
      if (IsZero(plan.group_scales[q])) continue;
      service::AddScaled(eb, g.group_total[q].data() + 3 * b0, nb, plan.group_scales[q]);
      service::AddScaled(edb, g.group_direct[q].data() + 3 * b0, nb, plan.group_scales[q]);
    }
    for (std::size_t l = 0; l < plan.luminaire_scales.size(); ++l) {
      const engine::Rgb& k = plan.luminaire_scales[l];
      if (IsZero(k)) continue;
      const PointResponse& r = *o.luminaires[l];
      if (combined && r.total_grey.empty()) {
        service::AddScaled(eb, r.total.data() + 3 * b0, nb, k);
      } else if (combined) {
        AddScaledWhite(eb, r.total_grey.data() + b0, nb, k);
      } else {
        AddScaledWhite(eb, r.direct.data() + b0, nb, k);
      }
      AddScaledWhite(edb, r.direct.data() + b0, nb, k);
    }
  });
  out->mutable_lux()->Resize(static_cast<int>(m), 0.0f);
  out->mutable_lux_direct()->Resize(static_cast<int>(m), 0.0f);
  float* lux = out->mutable_lux()->mutable_data();
  float* lux_direct = out->mutable_lux_direct()->mutable_data();
  for (std::size_t i = 0; i < m; ++i) {
    lux[i] = Luma(&e[3 * i]);
    lux_direct[i] = Luma(&ed[3 * i]);
  }
  StatusOr<engine::IlluminanceStats> st =
      engine::ComputeIlluminanceStats(std::span<const float>(lux, m), g.weight);
  if (!st.ok()) {
    return InvalidArgumentError("calculation object \"" + g.spec().name() +
                                "\": the illuminance overflows (" + st.status().message() + ")");
  }
  v1::IlluminanceStats* stats = out->mutable_stats();
  stats->set_em(st->em);
  stats->set_emin(st->emin);
  stats->set_emax(st->emax);
  stats->set_u0(st->u0);
  stats->set_emin_over_emax(st->emin_over_emax);
  double area = 0;
  for (double a : g.grid().area_m2) area += a;
  stats->set_area_m2(area);
  return OkStatus();
}

}  // namespace

Status FinishRadiosity(const RelightPlan& plan, const ServedScene& s, std::span<float> radiosity,
                       v1::RelightResponse* response) {
  CHECK_EQ(radiosity.size(), 3 * Index(s.num_patches()));
  if (plan.layout != nullptr) response->set_layout_version(plan.layout->version);
  if (plan.incident) {
    // Per-thread scratch: a request's incident light is n x 3 twice, and
    // fresh pages cost more than the combination.
    thread_local std::vector<float> total, direct;
    Incident(plan, s, radiosity, &total, &direct);
    AppendIncident(plan, total, response->mutable_incident(), response->mutable_incident_lux());
    AppendIncident(plan, direct, response->mutable_incident_direct(),
                   response->mutable_incident_lux_direct());
  }
  if (plan.path == RelightPlan::Path::kTriangularSolve) AddLuminaireRadiosity(plan, radiosity);
  for (const ServedCalcObject* o : plan.calculations) {
    RELIGHT_RETURN_IF_ERROR(AnswerCalculation(plan, *o, radiosity, response->add_calculations()));
  }
  if (plan.patch_subset.empty()) {
    response->set_num_patches(static_cast<uint32_t>(s.num_patches()));
  } else {
    const std::size_t values = 3 * plan.patch_subset.size();
    float* out = nullptr;
    if (plan.float_le_bytes) {
      std::string* bytes = response->mutable_radiosity_le();
      bytes->resize(values * sizeof(float));
      out = reinterpret_cast<float*>(bytes->data());
    } else {
      response->mutable_radiosity()->Resize(static_cast<int>(values), 0.0f);
      out = response->mutable_radiosity()->mutable_data();
    }
    for (std::size_t k = 0; k < plan.patch_subset.size(); ++k) {
      std::memcpy(out + 3 * k, radiosity.data() + 3 * std::size_t{plan.patch_subset[k]},
                  3 * sizeof(float));
    }
    response->set_num_patches(static_cast<uint32_t>(plan.patch_subset.size()));
  }
  if (plan.per_vertex) {
    const std::vector<float> v = engine::PatchToVertexValues(s.mesh, radiosity, 3);
    response->mutable_vertex_radiosity()->Add(v.begin(), v.end());
  }
  return OkStatus();
}

}  // namespace relight::service
