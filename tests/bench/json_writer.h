// A minimal JSON writer for relight-bench's --json output: objects, arrays,
// numbers, strings. Keys are emitted in insertion order so diffs between runs
// stay readable. Not a general-purpose library: no parsing, no escaping
// beyond what benchmark labels need (quotes, backslashes, control bytes).
#pragma once

#include <cmath>
#include <cstdio>
#include <map>
#include <memory>
#include <string>
#include <utility>
#include <variant>
#include <vector>

namespace relight::bench {

class Json {
 public:
  Json() : value_(Object{}) {}
  static Json Array() {
    Json j;
    j.value_ = List{};
    return j;
  }
  Json(double v) : value_(v) {}                    // NOLINT: implicit by design
  Json(int v) : value_(double(v)) {}               // NOLINT
  Json(long v) : value_(double(v)) {}              // NOLINT
  Json(std::size_t v) : value_(double(v)) {}       // NOLINT
  Json(bool v) : value_(v) {}                      // NOLINT
  Json(std::string v) : value_(std::move(v)) {}    // NOLINT
  Json(const char* v) : value_(std::string(v)) {}  // NOLINT

  // Object member (appended; replaces an existing key in place).
  Json& Set(const std::string& key, Json v) {
    auto& obj = std::get<Object>(value_);
    for (auto& kv : obj) {
      if (kv.first == key) {
        *kv.second = std::move(v);
        return *kv.second;
      }
    }
    obj.emplace_back(key, std::make_shared<Json>(std::move(v)));
    return *obj.back().second;
  }
  Json& Push(Json v) {
    auto& list = std::get<List>(value_);
    list.push_back(std::make_shared<Json>(std::move(v)));
    return *list.back();
  }

  std::string Dump(int indent = 0) const {
    std::string out;
    DumpTo(out, indent);
    return out;
  }

 private:
  using Object = std::vector<std::pair<std::string, std::shared_ptr<Json>>>;
  using List = std::vector<std::shared_ptr<Json>>;

  static void Quote(std::string& out, const std::string& s) {
    out += '"';
    for (char c : s) {
      if (c == '"' || c == '\\') {
        out += '\\';
        out += c;
      } else if (static_cast<unsigned char>(c) < 0x20) {
        char buf[8];
        std::snprintf(buf, sizeof buf, "\\u%04x", c);
        out += buf;
      } else {
        out += c;
      }
    }
    out += '"';
  }

  void DumpTo(std::string& out, int indent) const {
    const std::string pad(static_cast<std::size_t>(indent + 2), ' ');
    const std::string end_pad(static_cast<std::size_t>(indent), ' ');
    if (const auto* d = std::get_if<double>(&value_)) {
      if (!std::isfinite(*d)) {
        out += "null";
      } else {
        char buf[32];
        std::snprintf(buf, sizeof buf, "%.6g", *d);
        out += buf;
      }
    } else if (const auto* b = std::get_if<bool>(&value_)) {
      out += *b ? "true" : "false";
    } else if (const auto* s = std::get_if<std::string>(&value_)) {
      Quote(out, *s);
    } else if (const auto* o = std::get_if<Object>(&value_)) {
      out += "{\n";
      for (std::size_t i = 0; i < o->size(); ++i) {
        out += pad;
        Quote(out, (*o)[i].first);
        out += ": ";
        (*o)[i].second->DumpTo(out, indent + 2);
        out += i + 1 < o->size() ? ",\n" : "\n";
      }
      out += end_pad + "}";
    } else if (const auto* l = std::get_if<List>(&value_)) {
      out += "[\n";
      for (std::size_t i = 0; i < l->size(); ++i) {
        out += pad;
        (*l)[i]->DumpTo(out, indent + 2);
        out += i + 1 < l->size() ? ",\n" : "\n";
      }
      out += end_pad + "]";
    }
  }

  std::variant<double, bool, std::string, Object, List> value_;
};

}  // namespace relight::bench
