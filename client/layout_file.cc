#include "client/layout_file.h"

#include <array>
#include <cctype>
#include <cerrno>
#include <charconv>
#include <cmath>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <limits>
#include <map>
#include <optional>
#include <sstream>
#include <string_view>

namespace relight::client {
namespace {

enum Column {
  kName,
  kCircuit,
  kPhotometry,
  kX,
  kY,
  kZ,
  kAimX,
  kAimY,
  kAimZ,
  kSpin,
  kMultiplier,
  kR,
  kG,
  kB,
  kNumColumns
};

constexpr std::array<const char*, kNumColumns> kColumnNames = {
    "name",  "circuit", "photometry", "x",          "y", "z", "aim_x",
    "aim_y", "aim_z",   "spin_deg",   "multiplier", "r", "g", "b"};

constexpr std::array<Column, 5> kRequired = {kName, kPhotometry, kX, kY, kZ};

// Columns that come as a set.
using ColumnSet = std::array<Column, 3>;
constexpr ColumnSet kAim = {kAimX, kAimY, kAimZ};
constexpr ColumnSet kRgb = {kR, kG, kB};
using OptionalTriple = std::optional<std::array<double, 3>>;

bool IsBlank(char c) { return c == ' ' || c == '\t' || c == '\r'; }

std::string_view Trim(std::string_view s) {
  while (!s.empty() && IsBlank(s.front())) s.remove_prefix(1);
  while (!s.empty() && IsBlank(s.back())) s.remove_suffix(1);
  return s;
}

std::string Lower(std::string_view s) {
  std::string out(s);
  for (char& c : out) c = static_cast<char>(std::tolower(static_cast<unsigned char>(c)));
  return out;
}

// One CSV line into fields: unquoted fields are trimmed; a quoted field is
// taken verbatim ("" is one quote), with blanks allowed around the quotes.
// On a malformed line, `error` says what and `error_field` is its 0-based
// index.
std::vector<std::string> SplitFields(std::string_view line, std::string* error,
                                     std::size_t* error_field) {
  std::vector<std::string> fields;
  std::size_t i = 0;
  while (true) {
    while (i < line.size() && IsBlank(line[i])) ++i;
    std::string field;
    if (i < line.size() && line[i] == '"') {
      ++i;
      bool closed = false;
      while (i < line.size()) {
        if (line[i] == '"') {
          if (i + 1 < line.size() && line[i + 1] == '"') {
            field += '"';
            i += 2;
            continue;
          }
          ++i;
          closed = true;
          break;
        }
        field += line[i++];
      }
      if (!closed) {
        *error = "unterminated quote";
        *error_field = fields.size();
        return {};
      }
      while (i < line.size() && IsBlank(line[i])) ++i;
      if (i < line.size() && line[i] != ',') {
        *error = "text after the closing quote";
        *error_field = fields.size();
        return {};
      }
    } else {
      const std::size_t start = i;
      while (i < line.size() && line[i] != ',') ++i;
      field = std::string(Trim(line.substr(start, i - start)));
    }
    fields.push_back(std::move(field));
    if (i >= line.size()) return fields;
    ++i;  // the comma
  }
}

// A decimal number as the whole field (a leading '+' allowed), through
// from_chars: locale-independent, unlike strtod.
enum class NumberError { kNone, kNotANumber, kNotFinite, kOutOfRange };

NumberError ParseNumber(std::string_view t, double* out) {
  if (!t.empty() && t.front() == '+') t.remove_prefix(1);
  if (t.empty()) return NumberError::kNotANumber;
  double v = 0;
  const auto [end, ec] = std::from_chars(t.data(), t.data() + t.size(), v);
  if (end != t.data() + t.size()) return NumberError::kNotANumber;
  if (ec == std::errc::result_out_of_range) return NumberError::kOutOfRange;
  if (ec != std::errc()) return NumberError::kNotANumber;
  if (!std::isfinite(v)) return NumberError::kNotFinite;
  *out = v;
  return NumberError::kNone;
}

StatusOr<std::string> ReadDiskFile(const std::string& path) {
  std::error_code ec;
  if (std::filesystem::is_directory(path, ec)) return NotFoundError("is a directory");
  std::ifstream in(path, std::ios::binary);
  if (!in) return NotFoundError(std::strerror(errno));
  std::ostringstream text;
  text << in.rdbuf();
  if (in.bad()) return NotFoundError(std::strerror(errno));
  return text.str();
}

class LayoutParser {
 public:
  LayoutParser(const std::string& layout_name, const std::string& base_dir,
               const PhotometryReader& read, Vec3 up)
      : layout_name_(layout_name), base_dir_(base_dir), read_(read), up_(up) {}

  StatusOr<std::vector<v1::Luminaire>> Parse(std::string_view text) {
    if (text.substr(0, 3) == "\xEF\xBB\xBF") text.remove_prefix(3);
    bool have_header = false;
    std::size_t start = 0;
    for (int number = 1; start <= text.size(); ++number) {
      std::size_t end = text.find('\n', start);
      if (end == std::string_view::npos) end = text.size();
      const std::string_view line = text.substr(start, end - start);
      start = end + 1;
      line_ = number;
      const std::string_view trimmed = Trim(line);
      if (trimmed.empty() || trimmed.front() == '#') continue;
      std::string error;
      std::size_t error_field = 0;
      std::vector<std::string> fields = SplitFields(line, &error, &error_field);
      if (!error.empty()) return Error(FieldLabel(error_field, have_header), error);
      if (!have_header) {
        RELIGHT_RETURN_IF_ERROR(ParseHeader(fields));
        have_header = true;
        continue;
      }
      RELIGHT_RETURN_IF_ERROR(ParseRow(fields));
    }
    if (!have_header) {
      line_ = 1;
      return Error("name",
                   "no header line (expected a line of column names such as "
                   "name,photometry,x,y,z)");
    }
    return std::move(luminaires_);
  }

 private:
  Status Error(const std::string& column, const std::string& what) const {
    return InvalidArgumentError(layout_name_ + ": line " + std::to_string(line_) + ": column " +
                                column + ": " + what);
  }

  // The header's name for field `index`, or its 1-based number.
  std::string FieldLabel(std::size_t index, bool have_header) const {
    if (have_header && index < header_.size()) return kColumnNames[header_[index]];
    return std::to_string(index + 1);
  }

  Status ParseHeader(const std::vector<std::string>& fields) {
    for (std::size_t k = 0; k < fields.size(); ++k) {
      const std::string& f = fields[k];
      if (f.empty()) return Error(std::to_string(k + 1), "empty column name in the header");
      std::size_t c = 0;
      while (c < kNumColumns && f != kColumnNames[c]) ++c;
      if (c == kNumColumns) {
        std::string all;
        for (const char* n : kColumnNames) all += std::string(all.empty() ? "" : ", ") + n;
        return Error(f, "unknown column (the columns are " + all + ")");
      }
      if (index_[c] >= 0) return Error(f, "given twice in the header");
      index_[c] = static_cast<int>(k);
      header_.push_back(static_cast<Column>(c));
    }
    for (Column c : kRequired) {
      if (index_[c] < 0) return Error(kColumnNames[c], "missing from the header (required)");
    }
    for (const auto& set :
         {std::array<Column, 3>{kAimX, kAimY, kAimZ}, std::array<Column, 3>{kR, kG, kB}}) {
      const bool any = index_[set[0]] >= 0 || index_[set[1]] >= 0 || index_[set[2]] >= 0;
      for (Column c : set) {
        if (any && index_[c] < 0) {
          return Error(kColumnNames[c], std::string("missing from the header (") +
                                            kColumnNames[set[0]] + ", " + kColumnNames[set[1]] +
                                            " and " + kColumnNames[set[2]] + " go together)");
        }
      }
    }
    return OkStatus();
  }

  // The field of column c ("" when the header has no such column).
  const std::string& Field(const std::vector<std::string>& fields, Column c) const {
    static const std::string kEmpty;
    return index_[c] < 0 ? kEmpty : fields[static_cast<std::size_t>(index_[c])];
  }

  // A number in column c; nullopt for an empty field.
  StatusOr<std::optional<double>> Number(const std::vector<std::string>& fields, Column c) const {
    const std::string& f = Field(fields, c);
    if (f.empty()) return std::optional<double>();
    double v = 0;
    switch (ParseNumber(f, &v)) {
      case NumberError::kNone:
        return std::optional<double>(v);
      case NumberError::kNotFinite:
        return Error(kColumnNames[c], f + " is not finite");
      case NumberError::kOutOfRange:
        return Error(kColumnNames[c], f + " is out of range");
      case NumberError::kNotANumber:
        break;
    }
    return Error(kColumnNames[c], "\"" + f + "\" is not a number");
  }

  StatusOr<double> RequiredNumber(const std::vector<std::string>& fields, Column c) const {
    RELIGHT_ASSIGN_OR_RETURN(std::optional<double> v, Number(fields, c));
    if (!v) return Error(kColumnNames[c], "empty (a number is required)");
    return *v;
  }

  // Three columns given together: all empty is nullopt, some empty an error.
  StatusOr<OptionalTriple> Triple(const std::vector<std::string>& fields,
                                  const ColumnSet& set) const {
    std::array<std::optional<double>, 3> v;
    for (std::size_t k = 0; k < 3; ++k) {
      RELIGHT_ASSIGN_OR_RETURN(v[k], Number(fields, set[k]));
    }
    if (!v[0] && !v[1] && !v[2]) return OptionalTriple();
    for (std::size_t k = 0; k < 3; ++k) {
      if (!v[k]) {
        return Error(kColumnNames[set[k]], std::string("empty while the others of ") +
                                               kColumnNames[set[0]] + ", " + kColumnNames[set[1]] +
                                               ", " + kColumnNames[set[2]] +
                                               " are set (give all three or none)");
      }
    }
    return OptionalTriple({*v[0], *v[1], *v[2]});
  }

  Status ParsePhotometry(const std::string& f, v1::Photometry* p) {
    static constexpr std::string_view kIsotropic = "isotropic:";
    if (f.empty()) {
      return Error("photometry", "empty (expected FILE.ies, FILE.ldt or isotropic:LUMENS)");
    }
    if (Lower(f.substr(0, kIsotropic.size())) == kIsotropic) {
      const std::string lumens(Trim(std::string_view(f).substr(kIsotropic.size())));
      double v = 0;
      if (ParseNumber(lumens, &v) != NumberError::kNone || v < 0) {
        return Error("photometry", "\"" + f +
                                       "\": expected isotropic:LUMENS with a finite, "
                                       "non-negative flux in lm");
      }
      p->set_isotropic_lm(v);
      return OkStatus();
    }
    const std::string ext = Lower(std::filesystem::path(f).extension().string());
    if (ext != ".ies" && ext != ".ldt") {
      return Error("photometry", "\"" + f + "\": unknown format \"" + ext +
                                     "\" (expected FILE.ies, FILE.ldt or isotropic:LUMENS)");
    }
    const std::filesystem::path given(f);
    const std::string path = given.is_relative() && !base_dir_.empty()
                                 ? (std::filesystem::path(base_dir_) / given).string()
                                 : f;
    auto it = texts_.find(path);
    if (it == texts_.end()) {
      StatusOr<std::string> text = read_(path);
      if (!text.ok())
        return Error("photometry", "cannot read " + path + ": " + text.status().message());
      it = texts_.emplace(path, std::move(*text)).first;
    }
    if (ext == ".ies")
      p->set_ies(it->second);
    else
      p->set_eulumdat(it->second);
    p->set_file_name(f);
    return OkStatus();
  }

  Status ParseRow(const std::vector<std::string>& fields) {
    if (fields.size() > header_.size()) {
      return Error(std::to_string(header_.size() + 1),
                   "beyond the header's " + std::to_string(header_.size()) + " columns");
    }
    if (fields.size() < header_.size()) {
      return Error(kColumnNames[header_[fields.size()]],
                   "missing (the line has " + std::to_string(fields.size()) + " of the header's " +
                       std::to_string(header_.size()) + " fields)");
    }
    v1::Luminaire l;
    const std::string& name = Field(fields, kName);
    if (name.empty()) return Error("name", "empty name");
    if (auto [it, added] = line_of_name_.emplace(name, line_); !added) {
      return Error("name", "\"" + name + "\" is already on line " + std::to_string(it->second));
    }
    l.set_name(name);
    l.set_circuit(Field(fields, kCircuit));
    RELIGHT_RETURN_IF_ERROR(ParsePhotometry(Field(fields, kPhotometry), l.mutable_photometry()));
    RELIGHT_ASSIGN_OR_RETURN(const double x, RequiredNumber(fields, kX));
    RELIGHT_ASSIGN_OR_RETURN(const double y, RequiredNumber(fields, kY));
    RELIGHT_ASSIGN_OR_RETURN(const double z, RequiredNumber(fields, kZ));
    l.mutable_position_m()->set_x(x);
    l.mutable_position_m()->set_y(y);
    l.mutable_position_m()->set_z(z);
    RELIGHT_ASSIGN_OR_RETURN(const OptionalTriple aim, Triple(fields, kAim));
    // (0, 0, 0) is the proto's "unset" too, which the server reads as
    // (0, 0, -1): straight down only when z is up, so the reader says -up.
    if (aim && ((*aim)[0] != 0 || (*aim)[1] != 0 || (*aim)[2] != 0)) {
      l.mutable_aim()->set_x((*aim)[0]);
      l.mutable_aim()->set_y((*aim)[1]);
      l.mutable_aim()->set_z((*aim)[2]);
    } else {
      // 0 - v, not -v: the zero components stay +0, not -0 (which tables
      // and JSON would print as "-0").
      l.mutable_aim()->set_x(0.0 - up_.x);
      l.mutable_aim()->set_y(0.0 - up_.y);
      l.mutable_aim()->set_z(0.0 - up_.z);
    }
    RELIGHT_ASSIGN_OR_RETURN(const std::optional<double> spin, Number(fields, kSpin));
    if (spin) l.set_spin_deg(*spin);
    RELIGHT_ASSIGN_OR_RETURN(const std::optional<double> multiplier, Number(fields, kMultiplier));
    if (multiplier) {
      if (*multiplier < 0) {
        return Error("multiplier", Field(fields, kMultiplier) + " is negative (expected >= 0)");
      }
      l.set_multiplier(*multiplier);
    }
    RELIGHT_ASSIGN_OR_RETURN(const OptionalTriple rgb, Triple(fields, kRgb));
    if (rgb) {
      for (std::size_t k = 0; k < 3; ++k) {
        const Column c = kRgb[k];
        if ((*rgb)[k] < 0) return Error(kColumnNames[c], Field(fields, c) + " is negative");
        if ((*rgb)[k] > std::numeric_limits<float>::max()) {
          return Error(kColumnNames[c], Field(fields, c) + " is out of range");
        }
      }
      l.mutable_color()->set_r(static_cast<float>((*rgb)[0]));
      l.mutable_color()->set_g(static_cast<float>((*rgb)[1]));
      l.mutable_color()->set_b(static_cast<float>((*rgb)[2]));
    }
    luminaires_.push_back(std::move(l));
    return OkStatus();
  }

  const std::string& layout_name_;
  const std::string& base_dir_;
  const PhotometryReader& read_;
  const Vec3 up_;
  int line_ = 0;
  std::array<int, kNumColumns> index_ = [] {
    std::array<int, kNumColumns> a;
    a.fill(-1);
    return a;
  }();
  std::vector<Column> header_;  // by field
  std::map<std::string, int> line_of_name_;
  std::map<std::string, std::string> texts_;  // photometric files read, by joined path
  std::vector<v1::Luminaire> luminaires_;
};

}  // namespace

StatusOr<std::vector<v1::Luminaire>> ParseLayoutText(const std::string& text,
                                                     const std::string& layout_name,
                                                     const std::string& base_dir,
                                                     const PhotometryReader& read, Vec3 up) {
  return LayoutParser(layout_name, base_dir, read, up).Parse(text);
}

StatusOr<std::vector<v1::Luminaire>> ReadLayoutFile(const std::string& path, Vec3 up) {
  StatusOr<std::string> text = ReadDiskFile(path);
  if (!text.ok())
    return NotFoundError("cannot read layout file " + path + ": " + text.status().message());
  return ParseLayoutText(*text, path, std::filesystem::path(path).parent_path().string(),
                         ReadDiskFile, up);
}

}  // namespace relight::client
