// The scene progress display of `relight upload --wait`, `watch` and
// `demo`, on standard error: on a terminal one line redrawn in place
// ("FORM_FACTORS [#########-----------]  45%  ETA 3 s"); otherwise (a log, a
// pipe) one line per stage change and per 10% of progress.
#pragma once

#include <cstdio>
#include <string>

#include "relight/v1/relight.pb.h"

namespace relight::cli {

class ProgressBar {
 public:
  explicit ProgressBar(std::FILE* out);
  ~ProgressBar();
  void Update(const v1::SceneStatus& status);
  // Ends the display (a newline on a terminal).
  void Done();

 private:
  std::FILE* out_;
  bool tty_;
  bool open_line_ = false;
  int last_state_ = -1;
  int last_decile_ = -1;
};

// "READY", "FACTORING 45%", "FAILED: why" and so on, for status lines.
std::string StateText(const v1::SceneStatus& status);

}  // namespace relight::cli
