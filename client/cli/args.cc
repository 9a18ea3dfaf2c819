#include "client/cli/args.h"

#include <algorithm>
#include <cerrno>
#include <cmath>
#include <cstdlib>

namespace relight::cli {

std::string Args::Get(const std::string& name, const std::string& fallback) const {
  auto it = values_.find(name);
  return it == values_.end() || it->second.empty() ? fallback : it->second.back();
}

const std::vector<std::string>& Args::GetAll(const std::string& name) const {
  static const std::vector<std::string> kNone;
  auto it = values_.find(name);
  return it == values_.end() ? kNone : it->second;
}

StatusOr<double> Args::GetDouble(const std::string& name, double fallback, double min,
                                 double max) const {
  if (!Has(name)) return fallback;
  const std::string text = Get(name);
  const std::optional<double> v = ParseDouble(text);
  if (!v || *v < min || *v > max) {
    return InvalidArgumentError("--" + name + "=" + text + ": expected a number in [" +
                                std::to_string(min) + ", " + std::to_string(max) + "]");
  }
  return *v;
}

StatusOr<int> Args::GetInt(const std::string& name, int fallback, int min, int max) const {
  if (!Has(name)) return fallback;
  const std::string text = Get(name);
  const std::optional<long> v = ParseInteger(text);
  if (!v || *v < min || *v > max) {
    return InvalidArgumentError("--" + name + "=" + text + ": expected an integer in [" +
                                std::to_string(min) + ", " + std::to_string(max) + "]");
  }
  return static_cast<int>(*v);
}

std::optional<double> ParseDouble(const std::string& text) {
  char* end = nullptr;
  errno = 0;
  const double v = std::strtod(text.c_str(), &end);
  if (text.empty() || end != text.c_str() + text.size() || errno != 0 || !std::isfinite(v))
    return std::nullopt;
  return v;
}

std::optional<float> ParseFloat(const std::string& text) {
  char* end = nullptr;
  errno = 0;
  const float v = std::strtof(text.c_str(), &end);
  if (text.empty() || end != text.c_str() + text.size() || errno != 0 || !std::isfinite(v))
    return std::nullopt;
  return v;
}

std::optional<long> ParseInteger(const std::string& text) {
  char* end = nullptr;
  errno = 0;
  const long v = std::strtol(text.c_str(), &end, 10);
  if (text.empty() || end != text.c_str() + text.size() || errno != 0) return std::nullopt;
  return v;
}

std::vector<std::string> SplitCommas(const std::string& text) {
  std::vector<std::string> out(1);
  for (char c : text) {
    if (c == ',') {
      out.emplace_back();
    } else {
      out.back() += c;
    }
  }
  return out;
}

std::string Trim(const std::string& text) {
  const std::size_t b = text.find_first_not_of(" \t\r");
  if (b == std::string::npos) return "";
  return text.substr(b, text.find_last_not_of(" \t\r") - b + 1);
}

StatusOr<Args> ParseArgs(const std::vector<std::string>& argv, const std::vector<FlagSpec>& specs) {
  Args args;
  bool flags_done = false;
  for (std::size_t i = 0; i < argv.size(); ++i) {
    const std::string& a = argv[i];
    if (flags_done || a == "-" || a.empty() || a[0] != '-') {
      args.positional.push_back(a);
      continue;
    }
    if (a == "--") {
      flags_done = true;
      continue;
    }
    std::string name, value;
    bool has_value = false;
    if (a.rfind("--", 0) == 0) {
      name = a.substr(2);
      if (auto eq = name.find('='); eq != std::string::npos) {
        value = name.substr(eq + 1);
        name.resize(eq);
        has_value = true;
      }
    } else if (a.size() == 2) {
      auto it = std::find_if(specs.begin(), specs.end(),
                             [&](const FlagSpec& s) { return s.alias == a[1]; });
      if (it == specs.end()) return InvalidArgumentError("unknown option " + a);
      name = it->name;
    } else {
      return InvalidArgumentError("unknown option " + a + " (long options start with --)");
    }
    auto spec =
        std::find_if(specs.begin(), specs.end(), [&](const FlagSpec& s) { return s.name == name; });
    if (spec == specs.end()) return InvalidArgumentError("unknown option --" + name);
    if (spec->value_name.empty()) {
      if (has_value) return InvalidArgumentError("--" + name + " takes no value");
      value.assign(1, '1');  // (not = "1": GCC 12 -O3 -Wrestrict false positive)
    } else if (!has_value) {
      if (i + 1 >= argv.size())
        return InvalidArgumentError("--" + name + " needs a value (" + spec->value_name + ")");
      value = argv[++i];
    }
    auto& slot = args.values_[name];
    if (!spec->repeated && !slot.empty()) return InvalidArgumentError("--" + name + " given twice");
    slot.push_back(value);
  }
  return args;
}

std::string FlagHelp(const std::vector<FlagSpec>& specs) {
  std::vector<std::string> left;
  std::size_t width = 0;
  for (const FlagSpec& s : specs) {
    std::string l = "  ";
    l += s.alias != 0 ? std::string("-") + s.alias + ", " : "    ";
    l += "--" + s.name;
    if (!s.value_name.empty()) l += " " + s.value_name;
    width = std::max(width, l.size());
    left.push_back(l);
  }
  std::string out;
  for (std::size_t i = 0; i < specs.size(); ++i) {
    out += left[i] + std::string(width + 2 - left[i].size(), ' ') + specs[i].help;
    if (specs[i].repeated) out += " (repeatable)";
    out += "\n";
  }
  return out;
}

}  // namespace relight::cli
