// A fresh directory for a test's files (real SQLite databases, fixtures,
// outputs): made with mkdtemp under $TMPDIR (default /tmp), removed
// recursively on destruction. Shared by every test folder.
#pragma once

#include <string>

namespace relight::testing {

class TempDir {
 public:
  TempDir();  // throws std::runtime_error if mkdtemp fails
  ~TempDir();
  TempDir(const TempDir&) = delete;
  TempDir& operator=(const TempDir&) = delete;
  const std::string& path() const { return path_; }
  std::string File(const std::string& name) const { return path_ + "/" + name; }
  // Writes `text` to File(name) and returns that path.
  std::string Write(const std::string& name, const std::string& text) const;

 private:
  std::string path_;
};

}  // namespace relight::testing
