// EULUMDAT (.ldt): one field per line in a fixed order (Stockmar 1990/1998),
// intensities in cd per 1000 lm of lamp flux for the C planes that the
// symmetry indicator leaves. docs/photometry.md lists the fields read.
#include <algorithm>
#include <cmath>
#include <cstddef>
#include <string>
#include <string_view>
#include <vector>

#include "server/engine/photometry.h"
#include "server/engine/photometry_parse.h"

namespace relight::engine {
namespace {

namespace pp = photometry_parse;

std::string Num(double v) {
  std::string s = std::to_string(v);
  // to_string prints six decimals; "90.000000" reads worse than "90".
  if (s.find('.') != std::string::npos) {
    while (s.back() == '0') s.pop_back();
    if (s.back() == '.') s.pop_back();
  }
  return s;
}

// The file line by line; each read names its field, so every message says
// "<where>: line N: <field>: <what is wrong>".
class LineReader {
 public:
  LineReader(std::string_view text, std::string where) : text_(text), where_(std::move(where)) {}

  Status Error(const std::string& field, const std::string& what) const {
    return ErrorAt(line_, field, what);
  }
  Status ErrorAt(int line, const std::string& field, const std::string& what) const {
    return InvalidArgumentError(where_ + ": line " + std::to_string(line) + ": " + field + ": " +
                                what);
  }
  int line() const { return line_; }

  StatusOr<std::string_view> Text(const std::string& field) {
    if (pos_ >= text_.size()) {
      ++line_;
      return Error(field, "missing (the file ends)");
    }
    const std::size_t nl = std::min(text_.find('\n', pos_), text_.size());
    const std::string_view line = pp::Trim(text_.substr(pos_, nl - pos_));
    pos_ = nl + 1;
    ++line_;
    return line;
  }
  // A finite number alone on its line; a decimal comma is read as a point
  // (files written with a German or French locale have them).
  StatusOr<double> Number(const std::string& field) {
    RELIGHT_ASSIGN_OR_RETURN(const std::string_view line, Text(field));
    std::string s(line);
    if (s.find('.') == std::string::npos) std::replace(s.begin(), s.end(), ',', '.');
    double v = 0;
    if (line.empty()) return Error(field, "empty line where a number belongs");
    if (!pp::ParseNumber(s, v)) return Error(field, pp::Quote(line) + " is not a number");
    if (!std::isfinite(v)) return Error(field, pp::Quote(line) + " is not finite");
    return v;
  }
  StatusOr<int> Int(const std::string& field, int lo, int hi) {
    RELIGHT_ASSIGN_OR_RETURN(const double v, Number(field));
    if (v != std::floor(v) || v < lo || v > hi) {
      return Error(field, Num(v) + " is not a whole number in [" + std::to_string(lo) + ", " +
                              std::to_string(hi) + "]");
    }
    return static_cast<int>(v);
  }

 private:
  std::string_view text_;
  std::size_t pos_ = 0;
  int line_ = 0;
  std::string where_;
};

// `count` angles, strictly ascending in [lo, hi]; each one's line to `lines`.
StatusOr<std::vector<double>> ReadAngles(LineReader& in, int count, const std::string& field,
                                         double lo, double hi, std::vector<int>& lines) {
  std::vector<double> a;
  for (int k = 0; k < count; ++k) {
    const std::string name = field + " " + std::to_string(k + 1);
    RELIGHT_ASSIGN_OR_RETURN(const double v, in.Number(name));
    lines.push_back(in.line());
    if (v < lo || v > hi) {
      return in.Error(name, Num(v) + " is outside [" + Num(lo) + ", " + Num(hi) + "]");
    }
    if (!a.empty() && !(v > a.back())) {
      return in.Error(name, Num(v) + " does not ascend from " + Num(a.back()));
    }
    a.push_back(v);
  }
  return a;
}

}  // namespace

StatusOr<Photometry> Photometry::ParseEulumdat(std::string_view text,
                                               std::string_view source_name) {
  const std::string where =
      source_name.empty() ? std::string("EULUMDAT file") : std::string(source_name);
  if (text.starts_with("\xEF\xBB\xBF")) text.remove_prefix(3);  // a UTF-8 byte order mark
  LineReader in(text, where);
  PhotometricTable t;
  t.type = PhotometricType::kC;
  t.format = "EULUMDAT";
  t.source_name = std::string(source_name);

  RELIGHT_RETURN_IF_ERROR(in.Text("company identification").status());
  RELIGHT_RETURN_IF_ERROR(in.Int("Ityp (type indicator)", 0, 3).status());
  RELIGHT_ASSIGN_OR_RETURN(const int isym, in.Int("Isym (symmetry indicator)", 0, 4));
  RELIGHT_ASSIGN_OR_RETURN(const int mc, in.Int("Mc (number of C planes)", 1, pp::kMaxAngles));
  const int mc_line = in.line();
  if ((isym == 2 && mc % 2 != 0) || ((isym == 3 || isym == 4) && mc % 4 != 0)) {
    return in.Error("Mc (number of C planes)", std::to_string(mc) + " is not a multiple of " +
                                                   (isym == 2 ? "2" : "4") + ", as Isym " +
                                                   std::to_string(isym) + " needs");
  }
  RELIGHT_RETURN_IF_ERROR(in.Number("Dc (distance between C planes)").status());
  RELIGHT_ASSIGN_OR_RETURN(const int ng, in.Int("Ng (number of gamma angles)", 1, pp::kMaxAngles));
  RELIGHT_RETURN_IF_ERROR(in.Number("Dg (distance between gamma angles)").status());
  for (const char* field : {"measurement report number", "luminaire name", "luminaire number",
                            "file name", "date/user"}) {
    RELIGHT_RETURN_IF_ERROR(in.Text(field).status());
  }
  for (const char* field :
       {"luminaire length/diameter (mm)", "luminaire width (mm)", "luminaire height (mm)"}) {
    RELIGHT_RETURN_IF_ERROR(in.Number(field).status());
  }
  double area[6];  // luminous area: length/diameter, width, heights at C0, C90, C180, C270
  const char* area_fields[6] = {
      "luminous area length/diameter (mm)", "luminous area width (mm)",
      "luminous area height C0 (mm)",       "luminous area height C90 (mm)",
      "luminous area height C180 (mm)",     "luminous area height C270 (mm)"};
  for (int k = 0; k < 6; ++k) {
    RELIGHT_ASSIGN_OR_RETURN(area[k], in.Number(area_fields[k]));
    if (area[k] < 0) return in.Error(area_fields[k], Num(area[k]) + " is negative");
  }
  RELIGHT_RETURN_IF_ERROR(in.Number("DFF (downward flux fraction, %)").status());
  RELIGHT_RETURN_IF_ERROR(in.Number("LORL (light output ratio, %)").status());
  RELIGHT_ASSIGN_OR_RETURN(const double conversion, in.Number("conversion factor"));
  if (!(conversion > 0)) return in.Error("conversion factor", Num(conversion) + " is not positive");
  RELIGHT_RETURN_IF_ERROR(in.Number("tilt during measurement").status());
  // The spec leaves n open ("extendable on a company-specific basis"); 100
  // sets is far beyond any file seen.
  RELIGHT_ASSIGN_OR_RETURN(const int n, in.Int("n (number of lamp sets)", 1, 100));
  // The lamp block is field-major: n lines of each field in turn.
  bool absolute = false;
  for (int k = 1; k <= n; ++k) {
    RELIGHT_ASSIGN_OR_RETURN(const double lamps,
                             in.Number("number of lamps (set " + std::to_string(k) + ")"));
    // A negative count marks absolute photometry (the 2009 DIAL / Lighting
    // Analysts convention): the flux below is then the luminaire's own.
    if (k == 1 && lamps < 0) absolute = true;  // the first set is the one the intensities are for
  }
  for (int k = 1; k <= n; ++k) {
    RELIGHT_RETURN_IF_ERROR(in.Text("lamp type (set " + std::to_string(k) + ")").status());
  }
  double flux_lm = 0;
  for (int k = 1; k <= n; ++k) {
    const std::string field = "total luminous flux (set " + std::to_string(k) + ")";
    RELIGHT_ASSIGN_OR_RETURN(const double f, in.Number(field));
    if (f < 0) return in.Error(field, Num(f) + " is negative");
    // Further sets are alternative lampings of the same luminaire (the
    // spec's "standard sets"); the intensities are for the first.
    if (k == 1) flux_lm = f;
  }
  if (!(flux_lm > 0)) {
    return in.Error("total luminous flux (set 1)", "0 lm, so intensities in cd/klm mean nothing");
  }
  for (const char* field : {"colour appearance", "colour rendering"}) {
    for (int k = 1; k <= n; ++k) {
      RELIGHT_RETURN_IF_ERROR(
          in.Text(std::string(field) + " (set " + std::to_string(k) + ")").status());
    }
  }
  for (int k = 1; k <= n; ++k) {
    RELIGHT_RETURN_IF_ERROR(
        in.Number("wattage including ballast (set " + std::to_string(k) + ")").status());
  }
  for (int k = 1; k <= 10; ++k) {
    RELIGHT_RETURN_IF_ERROR(in.Number("direct ratio " + std::to_string(k)).status());
  }
  std::vector<int> c_lines, g_lines;
  RELIGHT_ASSIGN_OR_RETURN(const std::vector<double> c_angles,
                           ReadAngles(in, mc, "C angle", 0, 360, c_lines));
  RELIGHT_ASSIGN_OR_RETURN(t.angles_deg, ReadAngles(in, ng, "gamma angle", 0, 180, g_lines));

  // The stored planes, as indices into the C angles (Mc1..Mc2 of the spec):
  // Isym 3 keeps C270 through C0 to C90.
  const std::size_t m = static_cast<std::size_t>(mc);
  std::vector<std::size_t> stored;
  switch (isym) {
    case 0:
      for (std::size_t k = 0; k < m; ++k) stored.push_back(k);
      break;
    case 1:
      stored.push_back(0);
      break;
    case 2:
      for (std::size_t k = 0; k <= m / 2; ++k) stored.push_back(k);
      break;
    case 3:
      for (std::size_t k = 0; k <= m / 2; ++k) stored.push_back((3 * m / 4 + k) % m);
      break;
    default:
      for (std::size_t k = 0; k <= m / 4; ++k) stored.push_back(k);
      break;
  }
  // The symmetry planes must be where Isym says, or the mirror images would
  // land between the file's own planes.
  auto want = [&](std::size_t k, double angle) -> Status {
    if (k >= m) return in.ErrorAt(mc_line, "Mc (number of C planes)", "too few for Isym");
    if (c_angles[k] != angle) {
      return in.ErrorAt(c_lines[k], "C angle " + std::to_string(k + 1),
                        "Isym " + std::to_string(isym) + " needs C " + Num(angle) + " here, not " +
                            Num(c_angles[k]));
    }
    return OkStatus();
  };
  if (isym >= 2) RELIGHT_RETURN_IF_ERROR(want(0, 0));
  if (isym == 2) RELIGHT_RETURN_IF_ERROR(want(m / 2, 180));
  if (isym == 3 || isym == 4) RELIGHT_RETURN_IF_ERROR(want(m / 4, 90));
  if (isym == 3) RELIGHT_RETURN_IF_ERROR(want(3 * m / 4, 270));

  const double scale = flux_lm / 1000 * conversion;
  std::vector<double> planes, cd;
  cd.reserve(stored.size() * t.angles_deg.size());
  for (const std::size_t k : stored) {
    planes.push_back(c_angles[k]);
    for (const double g : t.angles_deg) {
      const std::string field = "intensity (C " + Num(c_angles[k]) + ", gamma " + Num(g) + ")";
      RELIGHT_ASSIGN_OR_RETURN(const double v, in.Number(field));
      if (v < 0) return in.Error(field, Num(v) + " is negative");
      cd.push_back(v * scale);
    }
  }
  const std::size_t na = t.angles_deg.size();
  switch (isym) {
    case 0:
      pp::ExpandCPlanes(planes, cd, na, {pp::kSame}, t);
      break;
    case 1:
      t.planes_deg = {0};
      t.cd = std::move(cd);
      break;
    case 2:
      pp::ExpandCPlanes(planes, cd, na, {pp::kSame, pp::kAboutC0C180}, t);
      break;
    case 3:
      pp::ExpandCPlanes(planes, cd, na, {pp::kSame, pp::kAboutC90C270}, t);
      break;
    default:
      pp::ExpandCPlanes(planes, cd, na,
                        {pp::kSame, pp::kAboutC90C270, pp::kHalfTurn, pp::kAboutC0C180}, t);
      break;
  }

  // Width 0: a circular area of diameter `length`.
  t.opening.length_m = area[0] / 1000;
  t.opening.circular = area[1] == 0 && area[0] > 0;
  t.opening.width_m = (t.opening.circular ? area[0] : area[1]) / 1000;
  t.opening.height_m = *std::max_element(area + 2, area + 6) / 1000;
  t.stated_lumens = absolute ? -1 : flux_lm;
  return FromTable(std::move(t));
}

}  // namespace relight::engine
