#include "client/cli/calculations.h"

#include <algorithm>
#include <array>
#include <charconv>
#include <cstdio>
#include <ostream>

#include "client/cli/args.h"
#include "client/cli/results.h"

namespace relight::cli {
namespace {

template <typename T>
std::string Shortest(T v) {
  char buf[64];
  const auto [end, ec] = std::to_chars(buf, buf + sizeof buf, v);
  if (ec != std::errc()) return "nan";
  return std::string(buf, end);
}

std::string G(double v) {
  char buf[64];
  std::snprintf(buf, sizeof buf, "%g", v + 0.0);  // + 0.0: -0 reads as 0
  return buf;
}

std::string Xyz(const v1::Vec3& v) { return G(v.x()) + "," + G(v.y()) + "," + G(v.z()); }

const char* AxisName(v1::UpAxis up) {
  switch (up) {
    case v1::UP_Y:
      return "y";
    case v1::UP_X:
      return "x";
    default:
      return "z";
  }
}

std::string Place(const v1::CalcObject& o) {
  switch (o.shape_case()) {
    case v1::CalcObject::kWorkplane: {
      const v1::WorkPlane& w = o.workplane();
      std::string area;
      if (w.area().empty()) {
        area = "scene";
      } else if (w.polygon()) {
        area = "polygon:" + std::to_string(w.area_size() / 2);
      } else if (w.area_size() == 4) {
        // Plan coordinates back into the order --area takes.
        const bool swap = w.up() == v1::UP_Y;
        const double a0 = w.area(0), b0 = w.area(1), a1 = w.area(2), b1 = w.area(3);
        area = swap ? G(b0) + "," + G(a0) + "," + G(b1) + "," + G(a1)
                    : G(a0) + "," + G(b0) + "," + G(a1) + "," + G(b1);
      } else {
        area = "?";
      }
      return std::string(AxisName(w.up())) + "=" + G(w.height_m()) + ":" + area;
    }
    case v1::CalcObject::kPlane:
      return "origin=" + Xyz(o.plane().origin_m()) + ":u=" + Xyz(o.plane().u_m()) +
             ":v=" + Xyz(o.plane().v_m());
    case v1::CalcObject::kSurface:
      return o.surface().surface() +
             ":offset=" + G(o.surface().has_offset_m() ? o.surface().offset_m() : 0.005);
    default:
      return "-";
  }
}

const char* Kind(const v1::CalcObject& o) {
  switch (o.shape_case()) {
    case v1::CalcObject::kPoints:
      return "points";
    case v1::CalcObject::kWorkplane:
      return "workplane";
    case v1::CalcObject::kPlane:
      return "plane";
    case v1::CalcObject::kSurface:
      return "surface";
    default:
      return "-";
  }
}

}  // namespace

std::string StatsLine(const v1::IlluminanceStats& s) {
  char buf[160];
  std::snprintf(buf, sizeof buf, "Em=%.6g Emin=%.6g Emax=%.6g U0=%.6g", s.em(), s.emin(), s.emax(),
                s.u0());
  return buf;
}

Status CheckCalcResult(const v1::CalcResult& r, const std::string& name, int num_points, bool rgb) {
  const std::string what = "the server's result for " + name + ": ";
  if (r.name() != name) return DataLossError(what + "it is named \"" + r.name() + "\"");
  const auto n = static_cast<std::size_t>(num_points);
  auto sizes_ok = [&](std::size_t size, std::size_t per_point) { return size == per_point * n; };
  if (!sizes_ok(static_cast<std::size_t>(r.lux_size()), 1) ||
      !sizes_ok(static_cast<std::size_t>(r.lux_direct_size()), 1) ||
      !sizes_ok(static_cast<std::size_t>(r.e_size()), rgb ? 3 : 0)) {
    return DataLossError(what + std::to_string(r.lux_size()) + " lux, " +
                         std::to_string(r.lux_direct_size()) + " lux_direct and " +
                         std::to_string(r.e_size()) + " e values for " + std::to_string(n) +
                         " points");
  }
  return OkStatus();
}

Status WriteIlluminanceCsv(const std::string& path, std::span<const double> positions_m,
                           const v1::CalcResult& r) {
  const auto n = static_cast<std::size_t>(r.lux_size());
  if (positions_m.size() != 3 * n) {
    return InternalError(std::to_string(positions_m.size()) + " coordinates for " +
                         std::to_string(n) + " illuminance values");
  }
  return WriteFileAtomically(path, [&](std::ostream& out) {
    out << kIlluminanceCsvHeader << '\n';
    for (std::size_t k = 0; k < n; ++k) {
      const int i = static_cast<int>(k);
      const float e = r.lux(i), direct = r.lux_direct(i);
      const float indirect = std::max(0.0f, e - direct);
      out << Shortest(positions_m[3 * k]) << ',' << Shortest(positions_m[3 * k + 1]) << ','
          << Shortest(positions_m[3 * k + 2]) << ',' << Shortest(direct) << ','
          << Shortest(indirect) << ',' << Shortest(e);
      for (int c = 0; c < 3; ++c) out << ',' << Shortest(r.e(3 * i + c));
      out << '\n';
    }
  });
}

StatusOr<std::vector<double>> ParseArea(const std::string& text, v1::UpAxis up) {
  const std::vector<std::string> parts = SplitCommas(text);
  std::array<double, 4> v{};
  bool ok = parts.size() == 4;
  for (std::size_t k = 0; ok && k < 4; ++k) {
    const std::optional<double> x = ParseDouble(Trim(parts[k]));
    ok = x.has_value();
    if (ok) v[k] = *x;
  }
  const char* axes =
      up == v1::UP_Y ? "X0,Z0,X1,Z1" : (up == v1::UP_X ? "Y0,Z0,Y1,Z1" : "X0,Y0,X1,Y1");
  if (!ok) {
    return InvalidArgumentError("--area " + text + ": expected " + axes + " (metres)");
  }
  if (!(v[0] < v[2]) || !(v[1] < v[3])) {
    return InvalidArgumentError("--area " + text + ": expected " + axes +
                                " with the first corner below the second on both axes");
  }
  if (up == v1::UP_Y) return std::vector<double>{v[1], v[0], v[3], v[2]};  // plan (z, x)
  return std::vector<double>(v.begin(), v.end());
}

StatusOr<v1::UpAxis> ParseWorkPlaneUp(const std::string& text) {
  if (text == "z" || text == "+z") return v1::UP_Z;
  if (text == "y" || text == "+y") return v1::UP_Y;
  if (text == "x" || text == "+x") return v1::UP_X;
  return InvalidArgumentError("--up " + text + ": expected x, y or z (a work plane faces up)");
}

StatusOr<std::string> GridAddLine(const v1::CalculationsStatus& status, const std::string& name,
                                  double elapsed_ms) {
  const auto it =
      std::find_if(status.objects().begin(), status.objects().end(),
                   [&](const v1::CalcObjectStatus& o) { return o.object().name() == name; });
  if (it == status.objects().end()) {
    return NotFoundError("the server's answer has no calculation object " + name);
  }
  const v1::CalcObjectStatus& o = *it;
  char buf[512];
  std::snprintf(buf, sizeof buf,
                "grid %s: %u points, %u x %u cells of %g x %g m (spacing %g m, %g m^2) in %.1f ms "
                "(server: gather %.3f s, direct %.3f s, %llu pairs, %u patches seen)",
                name.c_str(), o.num_points(), o.nu(), o.nv(), o.cell_u_m(), o.cell_v_m(),
                o.spacing_m(), o.area_m2(), elapsed_ms, o.gather_s(), o.direct_s(),
                static_cast<unsigned long long>(o.pairs()), o.patches_seen());
  return std::string(buf);
}

std::string CalculationsTable(const v1::CalculationsStatus& status) {
  constexpr std::size_t kColumns = 7;
  using Row = std::array<std::string, kColumns>;
  constexpr std::array<bool, kColumns> kRight = {false, false, true, true, true, false, false};
  std::vector<Row> rows = {{"NAME", "KIND", "POINTS", "SPACING_M", "AREA_M2", "CELLS", "PLACE"}};
  for (const v1::CalcObjectStatus& s : status.objects()) {
    const v1::CalcObject& o = s.object();
    const bool points = o.shape_case() == v1::CalcObject::kPoints;
    rows.push_back({o.name(), Kind(o), std::to_string(s.num_points()),
                    points ? "-" : G(s.spacing_m()), points ? "-" : G(s.area_m2()),
                    points ? "-" : std::to_string(s.nu()) + "x" + std::to_string(s.nv()),
                    Place(o)});
  }
  return AlignedTable(rows, kRight);
}

}  // namespace relight::cli
