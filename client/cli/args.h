// A small command-line parser for the relight CLI: `--flag VALUE`,
// `--flag=VALUE`, boolean `--flag`, repeatable flags, one-letter aliases
// (`-o`), and positional arguments. Unknown flags and missing values are
// usage errors that name the flag.
#pragma once

#include <map>
#include <optional>
#include <string>
#include <vector>

#include "server/common/status.h"

namespace relight::cli {

struct FlagSpec {
  std::string name;        // without the leading "--"
  std::string value_name;  // "" for a boolean flag
  std::string help;
  char alias = 0;  // one-letter alias ('o' for -o), 0 for none
  bool repeated = false;
};

class Args {
 public:
  bool Has(const std::string& name) const { return values_.count(name) != 0; }
  // The last value given, or `fallback`.
  std::string Get(const std::string& name, const std::string& fallback = "") const;
  const std::vector<std::string>& GetAll(const std::string& name) const;
  // INVALID_ARGUMENT naming the flag if the value is not a number (in range).
  StatusOr<double> GetDouble(const std::string& name, double fallback, double min,
                             double max) const;
  StatusOr<int> GetInt(const std::string& name, int fallback, int min, int max) const;

  std::vector<std::string> positional;

 private:
  friend StatusOr<Args> ParseArgs(const std::vector<std::string>& argv,
                                  const std::vector<FlagSpec>& specs);
  std::map<std::string, std::vector<std::string>> values_;
};

// Parses argv (without the program and subcommand names). "--" ends flags.
StatusOr<Args> ParseArgs(const std::vector<std::string>& argv, const std::vector<FlagSpec>& specs);

// The flags as help text, one per line, aligned.
std::string FlagHelp(const std::vector<FlagSpec>& specs);

// Number parsing for flag values and CSV fields, one rule everywhere: the
// whole token (leading blanks allowed, as strtod allows them; nothing
// after), finite, in range of the type (no ERANGE, so no overflow or
// underflow). Callers trim trailing blanks themselves where a format allows
// them.
std::optional<double> ParseDouble(const std::string& text);
std::optional<float> ParseFloat(const std::string& text);
std::optional<long> ParseInteger(const std::string& text);

// "a,b,,c," -> {"a", "b", "", "c", ""}: empty fields are kept, so a stray
// comma is an error for the caller, not silently dropped.
std::vector<std::string> SplitCommas(const std::string& text);

// Without surrounding blanks (spaces, tabs, carriage returns).
std::string Trim(const std::string& text);

}  // namespace relight::cli
