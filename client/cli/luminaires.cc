#include "client/cli/luminaires.h"

#include <algorithm>
#include <array>
#include <cstdio>
#include <vector>

#include "client/cli/results.h"

namespace relight::cli {
namespace {

std::string Format(const char* format, double v) {
  char buf[64];
  std::snprintf(buf, sizeof buf, format, v);
  return buf;
}

// %g keeps positions short (1.5, not 1.500000) and exact enough to find a
// luminaire by. Adding 0.0 turns -0 into 0: an aim of (-0, -1, -0) reads
// as 0,-1,0.
std::string Xyz(double x, double y, double z) {
  return Format("%g", x + 0.0) + "," + Format("%g", y + 0.0) + "," + Format("%g", z + 0.0);
}

std::string PhotometryText(const v1::Photometry& p) {
  if (!p.file_name().empty()) return p.file_name();
  if (p.source_case() == v1::Photometry::kIsotropicLm)
    return "isotropic:" + Format("%g", p.isotropic_lm());
  return "-";
}

}  // namespace

std::string LayoutUpdateLine(const v1::LayoutStatus& s, double elapsed_ms) {
  char buf[256];
  std::snprintf(buf, sizeof buf,
                "layout v%llu: %d luminaires (%u recomputed, %u reused) in %.1f ms (server: direct "
                "%.1f ms, solves %.1f ms)",
                static_cast<unsigned long long>(s.version()), s.luminaires_size(), s.recomputed(),
                s.reused(), elapsed_ms, 1e3 * s.direct_s(), 1e3 * s.solve_s());
  return buf;
}

std::string LayoutTable(const v1::LayoutStatus& s) {
  constexpr std::size_t kColumns = 11;
  using Row = std::array<std::string, kColumns>;
  // Numbers are right-aligned, text left.
  constexpr std::array<bool, kColumns> kRight = {false, false, false, false, false, false,
                                                 true,  true,  false, true,  true};
  std::vector<Row> rows = {{"NAME", "CIRCUIT", "PHOTOMETRY", "FORMAT", "POSITION_M", "AIM",
                            "SPIN_DEG", "MULT", "COLOR", "FLUX_LM", "DIRECT_LM"}};
  double total_lm = 0;
  for (const v1::LuminaireStatus& ls : s.luminaires()) {
    const v1::Luminaire& l = ls.luminaire();
    const bool aimed = l.has_aim() && (l.aim().x() != 0 || l.aim().y() != 0 || l.aim().z() != 0);
    const v1::Rgb& c = l.color();
    rows.push_back({l.name(), l.circuit().empty() ? l.name() : l.circuit(),
                    PhotometryText(l.photometry()), ls.format().empty() ? "-" : ls.format(),
                    Xyz(l.position_m().x(), l.position_m().y(), l.position_m().z()),
                    aimed ? Xyz(l.aim().x(), l.aim().y(), l.aim().z()) : "0,0,-1",
                    Format("%g", l.spin_deg()),
                    Format("%g", l.has_multiplier() ? l.multiplier() : 1),
                    l.has_color() ? Xyz(c.r(), c.g(), c.b()) : "1,1,1",
                    Format("%.1f", ls.flux_lm()), Format("%.1f", ls.direct_flux_lm())});
    total_lm += ls.flux_lm();
  }
  std::string out = AlignedTable(rows, kRight);
  char last[128];
  std::snprintf(last, sizeof last, "layout v%llu: %d luminaires, total flux %.1f lm\n",
                static_cast<unsigned long long>(s.version()), s.luminaires_size(), total_lm);
  return out + last;
}

}  // namespace relight::cli
