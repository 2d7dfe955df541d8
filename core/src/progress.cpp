#include "chutelab/core/progress.h"

#include <fmt/format.h>
#include <spdlog/spdlog.h>
#include <unistd.h>

#include <cstdio>

#include "chutelab/core/error.h"
#include "chutelab/core/output.h"

namespace chutelab {

void ReportProgress(const ProgressCallback& callback, const ProgressEvent& event) {
  if (StopRequested() || (callback && !callback(event))) throw Cancelled();
}

ProgressPrinter::ProgressPrinter(bool terminal, std::chrono::seconds log_interval)
    : terminal_(terminal),
      log_interval_(log_interval),
      start_(std::chrono::steady_clock::now()),
      last_(start_ - std::chrono::hours(1)) {}

ProgressPrinter::ProgressPrinter() : ProgressPrinter(isatty(STDERR_FILENO) != 0) {}

ProgressPrinter::~ProgressPrinter() { Finish(); }

ProgressCallback ProgressPrinter::Callback() {
  return [this](const ProgressEvent& event) { return OnEvent(event); };
}

bool ProgressPrinter::OnEvent(const ProgressEvent& event) {
  const auto now = std::chrono::steady_clock::now();
  const bool new_stage = event.stage != last_stage_;
  const bool finished = event.total > 0 && event.done >= event.total;
  const auto min_gap = terminal_
                           ? std::chrono::milliseconds(100)
                           : std::chrono::duration_cast<std::chrono::milliseconds>(log_interval_);
  if (!new_stage && !finished && now - last_ < min_gap) return true;
  last_ = now;
  last_stage_ = std::string(event.stage);
  const double elapsed = std::chrono::duration<double>(now - start_).count();
  std::string text;
  if (event.total > 0) {
    const double fraction = static_cast<double>(event.done) / static_cast<double>(event.total);
    text =
        fmt::format("{}: {}/{} ({:.0f} %)", event.stage, event.done, event.total, 100 * fraction);
    if (fraction > 0.02 && fraction < 1) {
      text += fmt::format(", {:.0f} s left", elapsed * (1 - fraction) / fraction);
    }
  } else {
    text = fmt::format("{}: {}", event.stage, event.done);
  }
  if (!event.detail.empty()) text += fmt::format(", {}", event.detail);
  if (terminal_) {
    std::fprintf(stderr, "\r\033[K%s", text.c_str());
    line_open_ = true;
    if (finished) Finish();
  } else {
    spdlog::info("{} [{:.1f} s]", text, elapsed);
  }
  return true;
}

void ProgressPrinter::Finish() {
  if (line_open_) {
    std::fprintf(stderr, "\n");
    line_open_ = false;
  }
}

}  // namespace chutelab
