#include "server/service/served_layout.h"

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <map>
#include <set>

#include "server/common/check.h"

namespace relight::service {
namespace {

using Clock = std::chrono::steady_clock;

double Seconds(Clock::duration d) { return std::chrono::duration<double>(d).count(); }

std::string Num(double v) {
  char buf[32];
  std::snprintf(buf, sizeof buf, "%.9g", v);
  return buf;
}

Status CheckFinite(double v, const std::string& where, const char* field) {
  if (!std::isfinite(v)) return InvalidArgumentError(where + ": " + field + " is not finite");
  return OkStatus();
}

Status CheckVec(const v1::Vec3& v, const std::string& where, const char* field) {
  const std::string f = field;
  RELIGHT_RETURN_IF_ERROR(CheckFinite(v.x(), where, (f + ".x").c_str()));
  RELIGHT_RETURN_IF_ERROR(CheckFinite(v.y(), where, (f + ".y").c_str()));
  return CheckFinite(v.z(), where, (f + ".z").c_str());
}

}  // namespace

int ServedLayout::Find(const std::string& name) const {
  auto it = std::lower_bound(
      luminaires.begin(), luminaires.end(), name,
      [](const ServedLuminaire& l, const std::string& n) { return l.spec.name() < n; });
  return it != luminaires.end() && it->spec.name() == name
             ? static_cast<int>(it - luminaires.begin())
             : -1;
}

std::size_t ServedLayout::resident_bytes() const {
  std::size_t bytes = 0;
  for (const ServedLuminaire& l : luminaires) {
    if (l.response) bytes += l.response->bytes();
    bytes += static_cast<std::size_t>(l.spec.ByteSizeLong());
  }
  return bytes;
}

StatusOr<ServedLuminaire> ResolveLuminaire(const v1::Luminaire& spec, int index,
                                           const LayoutLimits& limits) {
  const std::string where = "luminaires[" + std::to_string(index) + "] \"" + spec.name() + "\"";
  if (spec.name().empty()) return InvalidArgumentError(where + ": name is empty");
  if (spec.name().size() > 256) return InvalidArgumentError(where + ": name is over 256 bytes");
  ServedLuminaire l;
  l.spec = spec;
  l.circuit = spec.circuit().empty() ? spec.name() : spec.circuit();
  const v1::Photometry& ph = spec.photometry();
  const std::string file = ph.file_name().empty() ? where : where + " (" + ph.file_name() + ")";
  auto too_big = [&](std::size_t size) {
    return InvalidArgumentError(where + ": photometry: the file has " + std::to_string(size) +
                                " bytes, more than the limit of " +
                                std::to_string(limits.max_photometry_bytes));
  };
  switch (ph.source_case()) {
    case v1::Photometry::kIes: {
      if (ph.ies().size() > limits.max_photometry_bytes) return too_big(ph.ies().size());
      RELIGHT_ASSIGN_OR_RETURN(engine::Photometry p, engine::Photometry::ParseIes(ph.ies(), file));
      l.photometry = std::make_shared<const engine::Photometry>(std::move(p));
      break;
    }
    case v1::Photometry::kEulumdat: {
      if (ph.eulumdat().size() > limits.max_photometry_bytes) {
        return too_big(ph.eulumdat().size());
      }
      RELIGHT_ASSIGN_OR_RETURN(engine::Photometry p,
                               engine::Photometry::ParseEulumdat(ph.eulumdat(), file));
      l.photometry = std::make_shared<const engine::Photometry>(std::move(p));
      break;
    }
    case v1::Photometry::kIsotropicLm:
      if (!(ph.isotropic_lm() >= 0) || !std::isfinite(ph.isotropic_lm())) {
        return InvalidArgumentError(where + ": photometry.isotropic_lm = " +
                                    Num(ph.isotropic_lm()) + " must be non-negative and finite");
      }
      l.photometry = std::make_shared<const engine::Photometry>(
          engine::Photometry::Isotropic(ph.isotropic_lm()));
      break;
    case v1::Photometry::SOURCE_NOT_SET:
      return InvalidArgumentError(where +
                                  ": photometry is missing (ies, eulumdat or isotropic_lm)");
  }
  RELIGHT_RETURN_IF_ERROR(CheckVec(spec.position_m(), where, "position_m"));
  RELIGHT_RETURN_IF_ERROR(CheckVec(spec.aim(), where, "aim"));
  RELIGHT_RETURN_IF_ERROR(CheckFinite(spec.spin_deg(), where, "spin_deg"));
  l.pose.position_m = {spec.position_m().x(), spec.position_m().y(), spec.position_m().z()};
  const Vec3 aim{spec.aim().x(), spec.aim().y(), spec.aim().z()};
  l.pose.aim = Length(aim) > 0 ? Normalize(aim) : Vec3{0, 0, -1};
  l.pose.spin_deg = spec.spin_deg();
  if (spec.has_multiplier()) {
    if (!(spec.multiplier() >= 0) || !std::isfinite(spec.multiplier())) {
      return InvalidArgumentError(where + ": multiplier = " + Num(spec.multiplier()) +
                                  " must be non-negative and finite");
    }
    l.multiplier = spec.multiplier();
  }
  if (spec.has_color()) {
    const float c[3] = {spec.color().r(), spec.color().g(), spec.color().b()};
    for (int k = 0; k < 3; ++k) {
      if (!(c[k] >= 0) || !std::isfinite(c[k])) {
        return InvalidArgumentError(where + ": color." + "rgb"[k] + " = " + Num(c[k]) +
                                    " must be non-negative and finite");
      }
      l.color[static_cast<std::size_t>(k)] = c[k];
    }
  }
  return l;
}

bool SameResponses(const ServedLuminaire& a, const ServedLuminaire& b) {
  const v1::Photometry &pa = a.spec.photometry(), &pb = b.spec.photometry();
  if (pa.source_case() != pb.source_case()) return false;
  switch (pa.source_case()) {
    case v1::Photometry::kIes:
      if (pa.ies() != pb.ies()) return false;
      break;
    case v1::Photometry::kEulumdat:
      if (pa.eulumdat() != pb.eulumdat()) return false;
      break;
    case v1::Photometry::kIsotropicLm:
      if (pa.isotropic_lm() != pb.isotropic_lm()) return false;
      break;
    case v1::Photometry::SOURCE_NOT_SET:
      break;
  }
  return a.pose.position_m == b.pose.position_m && a.pose.aim == b.pose.aim &&
         a.pose.spin_deg == b.pose.spin_deg;
}

namespace {

// rho .* direct, n x 3.
std::vector<float> FirstBounce(const ServedScene& scene, std::span<const float> direct) {
  std::vector<float> e(3 * direct.size());
  for (std::size_t i = 0; i < direct.size(); ++i) {
    for (std::size_t c = 0; c < 3; ++c) e[3 * i + c] = scene.patch_rho[i][c] * direct[i];
  }
  return e;
}

}  // namespace

std::shared_ptr<const LuminaireResponse> MakeLuminaireResponse(const ServedScene& scene,
                                                               std::vector<float> direct,
                                                               std::vector<float> radiosity) {
  const std::size_t n = static_cast<std::size_t>(scene.num_patches());
  CHECK_EQ(direct.size(), n);
  CHECK_EQ(radiosity.size(), 3 * n);
  auto r = std::make_shared<LuminaireResponse>();
  const std::vector<float> emission = FirstBounce(scene, direct);
  r->incident.resize(3 * n);
  scene.system->IncidentFromPatches(scene.patch_area, scene.patch_rho, emission, radiosity,
                                    r->incident);
  r->direct_rgb.resize(3 * n);
  for (std::size_t i = 0; i < n; ++i) {
    r->direct_flux_lm += scene.patch_area[i] * direct[i];
    for (std::size_t c = 0; c < 3; ++c) {
      r->direct_rgb[3 * i + c] = direct[i];
      r->incident[3 * i + c] += direct[i];
    }
  }
  r->direct = std::move(direct);
  r->radiosity = std::move(radiosity);
  return r;
}

Status ComputeResponses(const ServedScene& scene, const engine::EmbreeScene& occluders,
                        std::span<ServedLuminaire* const> todo, LayoutEditReport* report) {
  if (todo.empty()) return OkStatus();
  const std::size_t stride = 3 * static_cast<std::size_t>(scene.num_patches());
  std::vector<std::vector<float>> direct;
  std::vector<float> emission;
  emission.reserve(stride * todo.size());
  auto t0 = Clock::now();
  for (const ServedLuminaire* l : todo) {
    engine::DirectStats stats;
    RELIGHT_ASSIGN_OR_RETURN(std::vector<float> d,
                             engine::DirectIlluminance(occluders, scene.mesh, *l->photometry,
                                                       l->pose, 1.0, {}, {}, &stats));
    report->shadow_rays += stats.shadow_rays;
    const std::vector<float> e = FirstBounce(scene, d);
    emission.insert(emission.end(), e.begin(), e.end());
    direct.push_back(std::move(d));
  }
  report->direct_s += Seconds(Clock::now() - t0);
  t0 = Clock::now();
  // One multi-right-hand-side solve for all of them.
  std::vector<float> radiosity(emission.size());
  RELIGHT_RETURN_IF_ERROR(
      scene.system->SolveBatch(static_cast<int>(todo.size()), emission, radiosity));
  for (std::size_t k = 0; k < todo.size(); ++k) {
    const auto first = radiosity.begin() + static_cast<std::ptrdiff_t>(k * stride);
    todo[k]->response = MakeLuminaireResponse(
        scene, std::move(direct[k]),
        std::vector<float>(first, first + static_cast<std::ptrdiff_t>(stride)));
  }
  report->solve_s += Seconds(Clock::now() - t0);
  report->recomputed += static_cast<uint32_t>(todo.size());
  return OkStatus();
}

StatusOr<std::shared_ptr<ServedLayout>> EditLayout(const ServedLayout* current,
                                                   const v1::UpdateLayoutRequest& request,
                                                   const LayoutLimits& limits,
                                                   std::vector<std::size_t>* todo,
                                                   LayoutEditReport* report) {
  const uint64_t version = current != nullptr ? current->version : 0;
  if (request.expected_version() != 0 && request.expected_version() != version) {
    return AbortedError("the layout is at version " + std::to_string(version) + ", not " +
                        std::to_string(request.expected_version()) + " as expected");
  }
  if (request.replace() && request.remove_size() > 0) {
    return InvalidArgumentError(
        "remove cannot be combined with replace (replace gives the "
        "whole layout)");
  }
  std::map<std::string, ServedLuminaire> next;
  if (!request.replace() && current != nullptr) {
    for (const ServedLuminaire& l : current->luminaires) next.emplace(l.spec.name(), l);
  }
  std::set<std::string> given;
  for (int i = 0; i < request.luminaires_size(); ++i) {
    RELIGHT_ASSIGN_OR_RETURN(ServedLuminaire l, ResolveLuminaire(request.luminaires(i), i, limits));
    const std::string name = l.spec.name();
    if (!given.insert(name).second) {
      return InvalidArgumentError("luminaires[" + std::to_string(i) + "] \"" + name +
                                  "\": name is given twice");
    }
    next.insert_or_assign(name, std::move(l));
  }
  for (int i = 0; i < request.remove_size(); ++i) {
    const std::string& name = request.remove(i);
    if (given.count(name) > 0) {
      return InvalidArgumentError("remove[" + std::to_string(i) + "] \"" + name +
                                  "\" is also in luminaires");
    }
    if (next.erase(name) == 0) {
      return NotFoundError("remove[" + std::to_string(i) + "]: luminaire \"" + name +
                           "\" is not in the layout (version " + std::to_string(version) + ")");
    }
  }
  if (next.size() > static_cast<std::size_t>(limits.max_luminaires)) {
    return InvalidArgumentError("the layout would have " + std::to_string(next.size()) +
                                " luminaires, more than the limit of " +
                                std::to_string(limits.max_luminaires));
  }
  auto layout = std::make_shared<ServedLayout>();
  layout->version = version + 1;
  todo->clear();
  for (auto& [name, l] : next) {
    if (!l.response && current != nullptr) {  // given in this request: reuse if unchanged
      const int old = current->Find(name);
      if (old >= 0 && SameResponses(current->luminaires[static_cast<std::size_t>(old)], l)) {
        l.response = current->luminaires[static_cast<std::size_t>(old)].response;
      }
    }
    if (l.response) {
      ++report->reused;
    } else {
      todo->push_back(layout->luminaires.size());
    }
    layout->luminaires.push_back(std::move(l));
  }
  DeriveCircuits(layout.get());
  return layout;
}

void DeriveCircuits(ServedLayout* layout) {
  std::set<std::string> names;
  for (const ServedLuminaire& l : layout->luminaires) names.insert(l.circuit);
  layout->circuits.assign(names.begin(), names.end());
  layout->circuit_of.clear();
  for (const ServedLuminaire& l : layout->luminaires) {
    layout->circuit_of.push_back(static_cast<int>(
        std::lower_bound(layout->circuits.begin(), layout->circuits.end(), l.circuit) -
        layout->circuits.begin()));
  }
}

v1::LayoutStatus ToLayoutStatus(const std::string& scene_id, const ServedLayout* layout,
                                bool include_photometry) {
  v1::LayoutStatus s;
  s.set_scene_id(scene_id);
  if (layout == nullptr) return s;
  s.set_version(layout->version);
  for (const ServedLuminaire& l : layout->luminaires) {
    v1::LuminaireStatus* ls = s.add_luminaires();
    *ls->mutable_luminaire() = l.spec;
    if (!include_photometry) {
      v1::Photometry* ph = ls->mutable_luminaire()->mutable_photometry();
      if (ph->has_ies()) ph->clear_ies();
      if (ph->has_eulumdat()) ph->clear_eulumdat();
    }
    // Photometric figures are Y: the multiplier times the colour's Y (1 for
    // white).
    const engine::Photometry& p = *l.photometry;
    const double y =
        l.multiplier * (0.2126 * l.color[0] + 0.7152 * l.color[1] + 0.0722 * l.color[2]);
    ls->set_flux_lm(p.flux_lm() * y);
    const double stated = p.table().stated_lumens;
    ls->set_stated_lm(stated < 0 ? -1 : stated * y);
    ls->set_max_intensity_cd(p.max_intensity_cd() * y);
    ls->set_format(p.table().format);
    if (l.response) ls->set_direct_flux_lm(l.response->direct_flux_lm * y);
  }
  for (const std::string& c : layout->circuits) s.add_circuits(c);
  return s;
}

}  // namespace relight::service
