#include "client/cli/progress.h"

#include <unistd.h>

#include <algorithm>
#include <cmath>

namespace relight::cli {

ProgressBar::ProgressBar(std::FILE* out) : out_(out), tty_(isatty(fileno(out)) != 0) {}

ProgressBar::~ProgressBar() { Done(); }

void ProgressBar::Update(const v1::SceneStatus& s) {
  const double progress = std::isfinite(s.progress()) ? std::clamp(s.progress(), 0.0, 1.0) : 0.0;
  const int decile = static_cast<int>(progress * 10);
  const bool terminal_state = s.state() == v1::READY || s.state() == v1::FAILED;
  if (!tty_ && s.state() == last_state_ && decile == last_decile_ && !terminal_state) return;
  if (!tty_ && terminal_state && s.state() == last_state_) return;
  last_state_ = s.state();
  last_decile_ = decile;
  constexpr int kWidth = 30;
  const int filled = static_cast<int>(std::lround(progress * kWidth));
  std::string bar(static_cast<std::size_t>(filled), '#');
  bar.append(static_cast<std::size_t>(kWidth - filled), '-');
  char eta[32] = "";
  if (s.state() != v1::READY && s.state() != v1::FAILED && s.eta_s() >= 0) {
    std::snprintf(eta, sizeof eta, "  ETA %.0f s", std::ceil(s.eta_s()));
  }
  std::fprintf(out_, "%s%-12s [%s] %3.0f%%%s%s", tty_ ? "\r" : "",
               v1::SceneState_Name(s.state()).c_str(), bar.c_str(), 100 * progress, eta,
               tty_ ? "\033[K" : "\n");
  std::fflush(out_);
  open_line_ = tty_;
}

void ProgressBar::Done() {
  if (open_line_) std::fputc('\n', out_);
  open_line_ = false;
  std::fflush(out_);
}

std::string StateText(const v1::SceneStatus& s) {
  std::string t = v1::SceneState_Name(s.state());
  if (s.state() == v1::FAILED) return t + ": " + s.failure();
  if (s.state() != v1::READY &&
      std::isfinite(
          s.progress())) {  // appended piecewise: GCC 12 -O3 -Wrestrict false positive otherwise
    t += ' ';
    t += std::to_string(static_cast<int>(std::lround(100 * s.progress())));
    t += '%';
  }
  return t;
}

}  // namespace relight::cli
