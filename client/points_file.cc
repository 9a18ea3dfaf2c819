#include "client/points_file.h"

#include <xxhash.h>

#include <array>
#include <bit>
#include <cerrno>
#include <charconv>
#include <cmath>
#include <cstdio>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <sstream>
#include <string_view>
#include <vector>

namespace relight::client {
namespace {

constexpr std::array<const char*, 6> kColumns = {"x", "y", "z", "nx", "ny", "nz"};

// A normal's length may differ from 1 by this much (it is then normalized).
constexpr double kUnitTolerance = 0.01;

bool IsBlank(char c) { return c == ' ' || c == '\t' || c == '\r'; }

std::string_view Trim(std::string_view s) {
  while (!s.empty() && IsBlank(s.front())) s.remove_prefix(1);
  while (!s.empty() && IsBlank(s.back())) s.remove_suffix(1);
  return s;
}

std::vector<std::string_view> Split(std::string_view line) {
  std::vector<std::string_view> out;
  std::size_t start = 0;
  while (true) {
    const std::size_t comma = line.find(',', start);
    out.push_back(
        Trim(line.substr(start, comma == std::string_view::npos ? line.npos : comma - start)));
    if (comma == std::string_view::npos) return out;
    start = comma + 1;
  }
}

std::string Quoted(std::string_view s) { return "\"" + std::string(s) + "\""; }

std::string Format(double v) {
  char buf[32];
  std::snprintf(buf, sizeof buf, "%.6g", v);
  return buf;
}

class PointsParser {
 public:
  explicit PointsParser(const std::string& file_name) : file_(file_name) {}

  StatusOr<v1::PointSet> Parse(std::string_view text) {
    if (text.substr(0, 3) == "\xEF\xBB\xBF") text.remove_prefix(3);
    bool have_header = false;
    int header_line = 0;
    std::size_t start = 0;
    for (int number = 1; start <= text.size(); ++number) {
      std::size_t end = text.find('\n', start);
      if (end == std::string_view::npos) end = text.size();
      const std::string_view line = text.substr(start, end - start);
      start = end + 1;
      line_ = number;
      const std::string_view trimmed = Trim(line);
      if (trimmed.empty() || trimmed.front() == '#') continue;
      const std::vector<std::string_view> fields = Split(line);
      if (!have_header) {
        RELIGHT_RETURN_IF_ERROR(ParseHeader(fields));
        have_header = true;
        header_line = number;
        continue;
      }
      RELIGHT_RETURN_IF_ERROR(ParseRow(fields));
    }
    if (!have_header) {
      line_ = 1;
      return Error("x", "no header line (expected x,y,z,nx,ny,nz)");
    }
    if (points_.positions_m().empty()) {
      line_ = header_line;
      return Error("x", "no points after the header (expected one line x,y,z,nx,ny,nz per point)");
    }
    return std::move(points_);
  }

 private:
  Status Error(const std::string& column, const std::string& what) const {
    return InvalidArgumentError(file_ + ": line " + std::to_string(line_) + ": column " + column +
                                ": " + what);
  }

  Status ParseHeader(const std::vector<std::string_view>& fields) {
    std::array<int, kColumns.size()> line_of{};
    order_.clear();
    for (std::size_t k = 0; k < fields.size(); ++k) {
      const std::string_view f = fields[k];
      if (f.empty()) return Error(std::to_string(k + 1), "empty column name in the header");
      std::size_t c = 0;
      while (c < kColumns.size() && f != kColumns[c]) ++c;
      if (c == kColumns.size()) {
        return Error(std::string(f), "unknown column (the columns are x, y, z, nx, ny, nz)");
      }
      if (line_of[c] != 0) return Error(std::string(f), "repeated in the header");
      line_of[c] = 1;
      order_.push_back(c);
    }
    for (std::size_t c = 0; c < kColumns.size(); ++c) {
      if (line_of[c] == 0) return Error(kColumns[c], "missing from the header (required)");
    }
    return OkStatus();
  }

  Status ParseRow(const std::vector<std::string_view>& fields) {
    if (fields.size() > order_.size()) {
      return Error(std::to_string(order_.size() + 1), std::to_string(fields.size()) +
                                                          " fields, the header has " +
                                                          std::to_string(order_.size()));
    }
    if (fields.size() < order_.size()) {
      return Error(kColumns[order_[fields.size()]], "missing: " + std::to_string(fields.size()) +
                                                        " fields, the header has " +
                                                        std::to_string(order_.size()));
    }
    std::array<double, kColumns.size()> v{};
    for (std::size_t k = 0; k < fields.size(); ++k) {
      const char* column = kColumns[order_[k]];
      std::string_view t = fields[k];
      if (t.empty()) return Error(column, "empty (expected a number)");
      if (t.front() == '+') t.remove_prefix(1);
      double x = 0;
      const auto [end, ec] = std::from_chars(t.data(), t.data() + t.size(), x);
      if (t.empty() || end != t.data() + t.size() || ec == std::errc::invalid_argument) {
        return Error(column, Quoted(fields[k]) + " is not a number");
      }
      if (ec == std::errc::result_out_of_range) {
        return Error(column, Quoted(fields[k]) + " is out of range");
      }
      if (!std::isfinite(x)) return Error(column, Quoted(fields[k]) + " is not finite");
      v[order_[k]] = x;
    }
    const double length = std::sqrt(v[3] * v[3] + v[4] * v[4] + v[5] * v[5]);
    if (length == 0) return Error("nx", "the normal is zero (expected a unit vector)");
    if (std::abs(length - 1) > kUnitTolerance) {
      return Error("nx", "the normal " + Format(v[3]) + "," + Format(v[4]) + "," + Format(v[5]) +
                             " has length " + Format(length) + " (expected a unit vector)");
    }
    for (int c = 0; c < 3; ++c) points_.add_positions_m(v[static_cast<std::size_t>(c)]);
    for (int c = 3; c < 6; ++c) points_.add_normals(v[static_cast<std::size_t>(c)] / length);
    return OkStatus();
  }

  const std::string& file_;
  int line_ = 0;
  std::vector<std::size_t> order_;  // column of each field
  v1::PointSet points_;
};

}  // namespace

StatusOr<v1::PointSet> ParsePointsText(const std::string& text, const std::string& file_name) {
  return PointsParser(file_name).Parse(text);
}

StatusOr<v1::PointSet> ReadPointsFile(const std::string& path) {
  std::error_code ec;
  if (std::filesystem::is_directory(path, ec)) {
    return NotFoundError("cannot read points file " + path + ": is a directory");
  }
  std::ifstream in(path, std::ios::binary);
  if (!in) return NotFoundError("cannot read points file " + path + ": " + std::strerror(errno));
  std::ostringstream text;
  text << in.rdbuf();
  if (in.bad()) {
    return NotFoundError("cannot read points file " + path + ": " + std::strerror(errno));
  }
  return ParsePointsText(text.str(), path);
}

std::string PointSetName(const v1::PointSet& points) {
  std::vector<unsigned char> bytes;
  auto put = [&](uint64_t v) {
    for (int k = 0; k < 8; ++k) bytes.push_back(static_cast<unsigned char>(v >> (8 * k)));
  };
  put(static_cast<uint64_t>(points.positions_m_size() / 3));
  for (double v : points.positions_m()) put(std::bit_cast<uint64_t>(v));
  for (double v : points.normals()) put(std::bit_cast<uint64_t>(v));
  const XXH64_hash_t h = XXH3_64bits(bytes.data(), bytes.size());
  char buf[32];
  std::snprintf(buf, sizeof buf, "points-%016llx", static_cast<unsigned long long>(h));
  return buf;
}

}  // namespace relight::client
