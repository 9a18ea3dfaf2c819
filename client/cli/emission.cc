#include "client/cli/emission.h"

#include <cerrno>
#include <cstring>
#include <fstream>
#include <optional>
#include <string>
#include <vector>

#include "client/cli/args.h"

namespace relight::cli {

StatusOr<v1::Rgb> ParseRgb(const std::string& text, const std::string& what) {
  const std::vector<std::string> parts = SplitCommas(text);
  float v[3];
  bool ok = parts.size() == 1 || parts.size() == 3;
  for (std::size_t k = 0; ok && k < parts.size(); ++k) {
    const std::optional<float> x = ParseFloat(Trim(parts[k]));
    ok = x && *x >= 0;
    if (ok) v[k] = *x;
  }
  if (!ok) {
    return InvalidArgumentError(what + " \"" + text +
                                "\": expected S or R,G,B with non-negative finite numbers");
  }
  if (parts.size() == 1) v[1] = v[2] = v[0];
  v1::Rgb rgb;
  rgb.set_r(v[0]);
  rgb.set_g(v[1]);
  rgb.set_b(v[2]);
  return rgb;
}

namespace {

// "NAME=LEVEL" or "NAME=R,G,B" from `flag` (e.g. "--group") into scales.
Status AddLevel(const std::string& flag, const std::string& text, v1::GroupEmission* g) {
  const auto eq = text.find('=');
  if (eq == std::string::npos || eq == 0) {
    return InvalidArgumentError(flag + " " + text + ": expected NAME=" +
                                (flag == "--circuit" ? "LEVEL" : "SCALE") + " or NAME=R,G,B");
  }
  const std::string name = text.substr(0, eq);
  if (g->scales().count(name) != 0) {
    return InvalidArgumentError(
        flag + " " + name +
        " given twice (--group and --circuit share one namespace: a level dims both)");
  }
  RELIGHT_ASSIGN_OR_RETURN(v1::Rgb rgb, ParseRgb(text.substr(eq + 1), flag + " " + name));
  (*g->mutable_scales())[name] = rgb;
  return OkStatus();
}

}  // namespace

Status SetEmission(const std::vector<std::string>& groups, const std::string& csv, int num_patches,
                   v1::RelightRequest* request) {
  return SetEmission(EmissionChoice{groups, {}, csv}, num_patches, request);
}

Status SetEmission(const EmissionChoice& choice, int num_patches, v1::RelightRequest* request) {
  const std::string& csv = choice.csv;
  const bool levels = !choice.groups.empty() || !choice.circuits.empty();
  if (levels && !csv.empty()) {
    return InvalidArgumentError(std::string(choice.groups.empty() ? "--circuit" : "--group") +
                                " and --emission cannot be combined (use one or the other)");
  }
  if (levels) {
    v1::GroupEmission* g = request->mutable_groups();
    for (const std::string& flag : choice.groups) {
      RELIGHT_RETURN_IF_ERROR(AddLevel("--group", flag, g));
    }
    for (const std::string& flag : choice.circuits) {
      RELIGHT_RETURN_IF_ERROR(AddLevel("--circuit", flag, g));
    }
    return OkStatus();
  }
  if (csv.empty()) {
    request->mutable_own();
    return OkStatus();
  }
  std::ifstream in(csv);
  if (!in) return NotFoundError("cannot read emission file " + csv + ": " + std::strerror(errno));
  std::vector<float> rgb(3 * static_cast<std::size_t>(num_patches), 0.0f);
  std::vector<int> line_of(static_cast<std::size_t>(num_patches), 0);
  std::string line;
  bool seen_data = false;
  for (int number = 1; std::getline(in, line); ++number) {
    if (auto hash = line.find('#'); hash != std::string::npos) line.resize(hash);
    if (line.find_first_not_of(" \t\r") == std::string::npos) continue;
    const std::string where = csv + ":" + std::to_string(number) + ": ";
    std::vector<std::string> cols = SplitCommas(line);
    for (std::string& c : cols) c = Trim(c);
    if (!seen_data && cols.size() == 4 && !ParseFloat(cols[0])) {  // a header such as "patch,r,g,b"
      seen_data = true;
      continue;
    }
    seen_data = true;
    float v[4];
    bool ok = cols.size() == 4;
    for (std::size_t k = 0; ok && k < 4; ++k) {
      const std::optional<float> x = ParseFloat(cols[k]);
      ok = x.has_value();
      if (ok) v[k] = *x;
    }
    if (!ok) {
      return InvalidArgumentError(where + "expected \"patch,r,g,b\" (4 numbers), got \"" + line +
                                  "\"");
    }
    // The index as an integer: a float would round indices above 2^24.
    const std::optional<long> index = ParseInteger(cols[0]);
    if (!index || *index < 0 || *index >= num_patches) {
      return InvalidArgumentError(
          where + "patch " + cols[0] + " is not a patch index (the scene has " +
          std::to_string(num_patches) + " patches, 0.." + std::to_string(num_patches - 1) + ")");
    }
    const auto p = static_cast<std::size_t>(*index);
    if (line_of[p] != 0) {
      return InvalidArgumentError(where + "patch " + std::to_string(p) + " already set on line " +
                                  std::to_string(line_of[p]));
    }
    line_of[p] = number;
    for (int c = 0; c < 3; ++c) {
      if (v[c + 1] < 0) {
        return InvalidArgumentError(where + "patch " + std::to_string(p) + ": emission " +
                                    cols[static_cast<std::size_t>(c) + 1] +
                                    " must be non-negative");
      }
      rgb[3 * p + static_cast<std::size_t>(c)] = v[c + 1];
    }
  }
  request->mutable_dense()->mutable_rgb()->Add(rgb.begin(), rgb.end());
  return OkStatus();
}

}  // namespace relight::cli
