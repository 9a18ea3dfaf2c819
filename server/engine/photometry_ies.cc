// IES LM-63 (1986, 1991, 1995, 2002, 2019): the header line, keyword lines,
// TILT, then a stream of numbers that may be split over lines at will. The
// file's horizontal symmetry is expanded here (photometry.h: tables are
// stored whole). docs/photometry.md describes what is read and how.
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

using photometry_parse::kMaxAngles;
using photometry_parse::Quote;
using photometry_parse::Trim;

constexpr double kFeetToMetres = 0.3048;

// The numbers after the TILT= line: separated by blanks, commas or line
// breaks. Each one is read for a named field, so every message says where
// and what: "<where>: line N: <field>: <what is wrong>".
class NumberStream {
 public:
  NumberStream(std::string_view text, std::size_t pos, int line, std::string where)
      : text_(text), pos_(pos), line_(line), where_(std::move(where)) {}

  Status Error(const std::string& field, const std::string& what) const {
    return ErrorAt(token_line_, field, what);
  }
  Status ErrorAt(int line, const std::string& field, const std::string& what) const {
    return InvalidArgumentError(where_ + ": line " + std::to_string(line) + ": " + field + ": " +
                                what);
  }
  // The line of the number read last.
  int line() const { return token_line_; }

  // The next finite number.
  StatusOr<double> Next(const std::string& field) {
    while (pos_ < text_.size() && IsSeparator(text_[pos_])) {
      if (text_[pos_] == '\n') ++line_;
      ++pos_;
    }
    token_line_ = line_;
    if (pos_ >= text_.size()) {
      // The file's last line, not the empty one after its final line break.
      if (!text_.empty() && text_.back() == '\n' && token_line_ > 1) --token_line_;
      return Error(field, "missing (the file ends)");
    }
    const std::size_t start = pos_;
    while (pos_ < text_.size() && !IsSeparator(text_[pos_])) ++pos_;
    const std::string_view token = text_.substr(start, pos_ - start);
    double v = 0;
    if (!photometry_parse::ParseNumber(token, v)) {
      return Error(field, Quote(token) + " is not a number");
    }
    if (!std::isfinite(v)) return Error(field, Quote(token) + " is not finite");
    return v;
  }
  // The next number, which must be a whole number in [lo, hi].
  StatusOr<int> NextInt(const std::string& field, int lo, int hi) {
    RELIGHT_ASSIGN_OR_RETURN(const double v, Next(field));
    if (v != std::floor(v) || v < lo || v > hi) {
      return Error(field, Number(v) + " is not a whole number in [" + std::to_string(lo) + ", " +
                              std::to_string(hi) + "]");
    }
    return static_cast<int>(v);
  }
  // The next number, which must be > 0.
  StatusOr<double> NextPositive(const std::string& field) {
    RELIGHT_ASSIGN_OR_RETURN(const double v, Next(field));
    if (!(v > 0)) return Error(field, Number(v) + " is not positive");
    return v;
  }

  static std::string Number(double v) {
    std::string s = std::to_string(v);
    // to_string prints six decimals; "90.000000" reads worse than "90".
    while (s.find('.') != std::string::npos && (s.back() == '0' || s.back() == '.')) {
      const bool dot = s.back() == '.';
      s.pop_back();
      if (dot) break;
    }
    return s;
  }

 private:
  static bool IsSeparator(char c) {
    return c == ' ' || c == '\t' || c == '\r' || c == '\n' || c == ',' || c == '\f' || c == '\v';
  }

  std::string_view text_;
  std::size_t pos_;
  int line_;
  int token_line_ = 0;
  std::string where_;
};

// `count` angles for `field`, strictly ascending, each within [lo, hi]; the
// line of each goes to `lines` (range checks after the symmetry is known
// name the offending angle's line).
StatusOr<std::vector<double>> ReadAngles(NumberStream& in, int count, const std::string& field,
                                         double lo, double hi, std::vector<int>& lines) {
  std::vector<double> a;
  lines.clear();
  for (int k = 0; k < count; ++k) {
    const std::string name = field + " " + std::to_string(k + 1);
    RELIGHT_ASSIGN_OR_RETURN(const double v, in.Next(name));
    lines.push_back(in.line());
    if (v < lo || v > hi) {
      return in.Error(name, NumberStream::Number(v) + " is outside [" + NumberStream::Number(lo) +
                                ", " + NumberStream::Number(hi) + "]");
    }
    if (!a.empty() && !(v > a.back())) {
      return in.Error(name, NumberStream::Number(v) + " does not ascend from " +
                                NumberStream::Number(a.back()));
    }
    a.push_back(v);
  }
  return a;
}

// The version from the first line: "IESNA:LM-63-2002", "IES:LM-63-2019",
// "IESNA91"; 0 when the line is no IES header (a 1986 file starts with its
// keyword text directly), -1 when it is one of an unknown version.
int HeaderYear(std::string_view line) {
  if (line == "IESNA91") return 1991;
  std::string_view rest;
  if (line.starts_with("IESNA:")) {
    rest = line.substr(6);
  } else if (line.starts_with("IES:")) {
    rest = line.substr(4);
  } else {
    return line.starts_with("IESNA") ? -1 : 0;
  }
  rest = Trim(rest);
  if (!rest.starts_with("LM-63-") || rest.size() != 10) return -1;
  int year = 0;
  for (char c : rest.substr(6)) {
    if (c < '0' || c > '9') return -1;
    year = year * 10 + (c - '0');
  }
  return year >= 1986 ? year : -1;
}

// Mirrors plane-major `cd` (nh profiles of nv values) about V = 0: the file
// stored V in [0, 90] and the distribution is symmetric about the
// horizontal plane.
void MirrorTypeBVertical(PhotometricTable& t) {
  const std::vector<double> v = t.angles_deg, cd = t.cd;
  const std::size_t nv = v.size(), nh = t.planes_deg.size();
  t.angles_deg.clear();
  for (std::size_t a = nv; a-- > 1;) t.angles_deg.push_back(-v[a]);
  t.angles_deg.insert(t.angles_deg.end(), v.begin(), v.end());
  t.cd.clear();
  for (std::size_t h = 0; h < nh; ++h) {
    for (std::size_t a = nv; a-- > 1;) t.cd.push_back(cd[h * nv + a]);
    t.cd.insert(t.cd.end(), cd.begin() + static_cast<std::ptrdiff_t>(h * nv),
                cd.begin() + static_cast<std::ptrdiff_t>((h + 1) * nv));
  }
}

// Mirrors the H planes about H = 0 (the file stored H in [0, 180]).
void MirrorTypeBHorizontal(PhotometricTable& t) {
  const std::vector<double> h = t.planes_deg, cd = t.cd;
  const std::size_t nv = t.angles_deg.size(), nh = h.size();
  t.planes_deg.clear();
  t.cd.clear();
  for (std::size_t p = nh; p-- > 1;) {
    t.planes_deg.push_back(-h[p]);
    t.cd.insert(t.cd.end(), cd.begin() + static_cast<std::ptrdiff_t>(p * nv),
                cd.begin() + static_cast<std::ptrdiff_t>((p + 1) * nv));
  }
  t.planes_deg.insert(t.planes_deg.end(), h.begin(), h.end());
  t.cd.insert(t.cd.end(), cd.begin(), cd.end());
}

}  // namespace

StatusOr<Photometry> Photometry::ParseIes(std::string_view text, std::string_view source_name) {
  const std::string where =
      source_name.empty() ? std::string("IES file") : std::string(source_name);
  auto error = [&](int line, const std::string& field, const std::string& what) {
    return InvalidArgumentError(where + ": line " + std::to_string(line) + ": " + field + ": " +
                                what);
  };
  if (text.starts_with("\xEF\xBB\xBF")) text.remove_prefix(3);  // a UTF-8 byte order mark

  PhotometricTable t;
  t.source_name = std::string(source_name);
  // Header and keyword lines, up to TILT=. Lines before TILT are free text in
  // every version (keywords since 1991), so nothing there is checked.
  int year = 1986;
  int line_no = 0;
  std::size_t pos = 0;
  std::string_view tilt;
  bool have_tilt = false;
  while (pos < text.size() && !have_tilt) {
    const std::size_t nl = std::min(text.find('\n', pos), text.size());
    const std::string_view line = Trim(text.substr(pos, nl - pos));
    pos = nl + 1;
    ++line_no;
    if (line_no == 1) {
      const int y = HeaderYear(line);
      if (y < 0) {
        return error(1, "header",
                     "unknown IES version " + Quote(line) +
                         " (IESNA:LM-63-1995, IESNA:LM-63-2002, IES:LM-63-2019 and IESNA91 are "
                         "read)");
      }
      if (y > 0) year = y;
    }
    if (line.starts_with("TILT")) {
      std::string_view rest = Trim(line.substr(4));
      if (!rest.starts_with("=")) return error(line_no, "TILT", "expected TILT=");
      tilt = Trim(rest.substr(1));
      have_tilt = true;
    }
  }
  if (!have_tilt) {
    return error(std::max(line_no, 1), "TILT",
                 "no TILT= line (the file ends before the photometric data)");
  }
  t.format = "IES LM-63-" + std::to_string(year);
  NumberStream in(text, std::min(pos, text.size()), line_no + 1, where);

  if (tilt == "INCLUDE") {
    // The lamp-to-luminaire geometry (1 to 3) is checked but not kept: the
    // factors are looked up by the pose's tilt from nadir alone
    // (Photometry::TiltFactor).
    RELIGHT_RETURN_IF_ERROR(in.NextInt("TILT lamp-to-luminaire geometry", 1, 3).status());
    RELIGHT_ASSIGN_OR_RETURN(const int n, in.NextInt("TILT number of angles", 1, kMaxAngles));
    std::vector<int> lines;
    RELIGHT_ASSIGN_OR_RETURN(t.tilt_deg, ReadAngles(in, n, "TILT angle", 0, 180, lines));
    for (int k = 0; k < n; ++k) {
      const std::string name = "TILT factor " + std::to_string(k + 1);
      RELIGHT_ASSIGN_OR_RETURN(const double f, in.Next(name));
      if (f < 0) return in.Error(name, NumberStream::Number(f) + " is negative");
      t.tilt_factor.push_back(f);
    }
  } else if (tilt != "NONE") {
    return error(line_no, "TILT",
                 "TILT=" + std::string(Quote(tilt)) +
                     " names a separate tilt file, which cannot be read here (use TILT=INCLUDE "
                     "with the data inline, or TILT=NONE)");
  }

  RELIGHT_ASSIGN_OR_RETURN(const int lamps, in.NextInt("number of lamps", 1, 1000000));
  RELIGHT_ASSIGN_OR_RETURN(const double lumens_per_lamp, in.Next("lumens per lamp"));
  const bool absolute = lumens_per_lamp == -1;
  if (!absolute && !(lumens_per_lamp > 0)) {
    return in.Error("lumens per lamp", NumberStream::Number(lumens_per_lamp) +
                                           " is neither positive nor -1 (absolute photometry)");
  }
  RELIGHT_ASSIGN_OR_RETURN(const double candela_multiplier, in.NextPositive("candela multiplier"));
  RELIGHT_ASSIGN_OR_RETURN(const int nv, in.NextInt("number of vertical angles", 1, kMaxAngles));
  RELIGHT_ASSIGN_OR_RETURN(const int nh, in.NextInt("number of horizontal angles", 1, kMaxAngles));
  RELIGHT_ASSIGN_OR_RETURN(const double type_number, in.Next("photometric type"));
  if (type_number == 3) return in.Error("photometric type", "type A photometry is not supported");
  if (type_number != 1 && type_number != 2) {
    return in.Error("photometric type",
                    NumberStream::Number(type_number) + " is not 1 (type C), 2 (B) or 3 (A)");
  }
  t.type = type_number == 1 ? PhotometricType::kC : PhotometricType::kB;
  RELIGHT_ASSIGN_OR_RETURN(const double units, in.Next("units type"));
  if (units != 1 && units != 2) {
    return in.Error("units type",
                    "unknown units type " + NumberStream::Number(units) + " (1 feet, 2 metres)");
  }
  const double to_m = units == 1 ? kFeetToMetres : 1.0;
  RELIGHT_ASSIGN_OR_RETURN(const double width, in.Next("width"));
  RELIGHT_ASSIGN_OR_RETURN(const double length, in.Next("length"));
  RELIGHT_ASSIGN_OR_RETURN(const double height, in.Next("height"));
  RELIGHT_ASSIGN_OR_RETURN(const double ballast_factor, in.NextPositive("ballast factor"));
  // The field after the ballast factor: up to LM-63-1995 the ballast-lamp
  // photometric factor, a multiplier like the ballast factor; 2002 reserved
  // it ("future use", 1); 2019 made it the file generation type (1.00001
  // ...), which is no multiplier. So it scales only the older files.
  const bool ballast_lamp = year <= 1995;
  double ballast_lamp_factor = 1;
  if (ballast_lamp) {
    RELIGHT_ASSIGN_OR_RETURN(ballast_lamp_factor,
                             in.NextPositive("ballast-lamp photometric factor"));
  } else {
    RELIGHT_RETURN_IF_ERROR(in.Next(year >= 2019 ? "file generation type" : "future use").status());
  }
  RELIGHT_RETURN_IF_ERROR(in.Next("input watts").status());

  const bool c = t.type == PhotometricType::kC;
  std::vector<int> v_lines, h_lines;
  RELIGHT_ASSIGN_OR_RETURN(
      t.angles_deg, ReadAngles(in, nv, "vertical angle", c ? 0 : -90, c ? 180 : 90, v_lines));
  RELIGHT_ASSIGN_OR_RETURN(
      t.planes_deg, ReadAngles(in, nh, "horizontal angle", c ? 0 : -180, c ? 360 : 180, h_lines));
  const double scale = candela_multiplier * ballast_factor * ballast_lamp_factor;
  t.cd.reserve(static_cast<std::size_t>(nv) * static_cast<std::size_t>(nh));
  for (int h = 0; h < nh; ++h) {
    for (int v = 0; v < nv; ++v) {
      const std::string name =
          "candela value (horizontal " +
          NumberStream::Number(t.planes_deg[static_cast<std::size_t>(h)]) + ", vertical " +
          NumberStream::Number(t.angles_deg[static_cast<std::size_t>(v)]) + ")";
      RELIGHT_ASSIGN_OR_RETURN(const double cd, in.Next(name));
      if (cd < 0) return in.Error(name, NumberStream::Number(cd) + " is negative");
      t.cd.push_back(cd * scale);
    }
  }
  // Anything after the last candela value is ignored (some writers append
  // blank lines or a checksum).

  const double h_first = t.planes_deg.front(), h_last = t.planes_deg.back();
  if (c) {
    namespace pp = photometry_parse;
    const std::vector<double> planes = t.planes_deg, cd = t.cd;
    const std::size_t na = t.angles_deg.size();
    if (nh == 1) {
      t.planes_deg = {0};  // rotationally symmetric, whatever the one angle says
    } else if (h_first == 0 && h_last == 90) {
      pp::ExpandCPlanes(planes, cd, na,
                        {pp::kSame, pp::kAboutC90C270, pp::kHalfTurn, pp::kAboutC0C180}, t);
    } else if (h_first == 0 && h_last == 180) {
      pp::ExpandCPlanes(planes, cd, na, {pp::kSame, pp::kAboutC0C180}, t);
    } else if (h_first == 90 && h_last == 270) {
      pp::ExpandCPlanes(planes, cd, na, {pp::kSame, pp::kAboutC90C270}, t);
    } else if (h_first == 0 && h_last > 180) {
      pp::ExpandCPlanes(planes, cd, na, {pp::kSame}, t);  // whole (360 may be left to the wrap)
    } else {
      return error(h_first != 0 && h_first != 90 ? h_lines.front() : h_lines.back(),
                   "horizontal angles",
                   "type C planes run " + NumberStream::Number(h_first) + " to " +
                       NumberStream::Number(h_last) +
                       "; LM-63 allows 0 (one plane), 0 to 90, 0 to 180, 90 to 270 or 0 to 360");
    }
  } else {
    if (nh == 1) {
      return error(h_lines.front(), "number of horizontal angles",
                   "type B needs at least two horizontal angles");
    }
    if (h_first == 0) {
      MirrorTypeBHorizontal(t);  // laterally symmetric: H -> -H
    } else if (!(h_first < 0)) {
      return error(h_lines.front(), "horizontal angle 1",
                   "type B planes start at -90 (or at 0 for a laterally symmetric file), not " +
                       NumberStream::Number(h_first));
    }
    if (t.angles_deg.front() == 0 && nv > 1) MirrorTypeBVertical(t);  // V -> -V
  }

  // LM-63-2002 shapes: negative width and length give a circle (or an
  // ellipse) of that diameter; other negative sizes are rounded shapes of
  // which only the extent is kept.
  t.opening.circular = width < 0 && length < 0;
  t.opening.length_m = std::abs(length) * to_m;
  t.opening.width_m = std::abs(width) * to_m;
  t.opening.height_m = std::abs(height) * to_m;
  t.stated_lumens = absolute ? -1 : lamps * lumens_per_lamp * scale;
  return FromTable(std::move(t));
}

}  // namespace relight::engine
