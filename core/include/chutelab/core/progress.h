// Progress reporting: library code calls a ProgressCallback; the CLI renders it. Libraries
// never print.
#pragma once

#include <chrono>
#include <cstdint>
#include <functional>
#include <string>
#include <string_view>

namespace chutelab {

struct ProgressEvent {
  std::string_view stage;  // "piv pass 2", "dem", ...
  std::int64_t done = 0;
  std::int64_t total = 0;   // 0 when unknown
  std::string_view detail;  // optional: "t = 0.12 s, 14060 particles"
};

// Returns false to ask the work to stop (the library then throws chutelab::Cancelled).
using ProgressCallback = std::function<bool(const ProgressEvent&)>;

// Calls `callback` if set; throws Cancelled if it asks to stop.
void ReportProgress(const ProgressCallback& callback, const ProgressEvent& event);

// Renders progress for a person: one updating line on a terminal, or a log line at most every
// `log_interval` otherwise (so logs stay quiet).
class ProgressPrinter {
 public:
  explicit ProgressPrinter(bool terminal,
                           std::chrono::seconds log_interval = std::chrono::seconds(10));
  ProgressPrinter();  // terminal = stderr is a TTY
  ~ProgressPrinter();
  ProgressCallback Callback();
  void Finish();  // ends the updating line

 private:
  bool OnEvent(const ProgressEvent& event);
  bool terminal_;
  std::chrono::seconds log_interval_;
  std::chrono::steady_clock::time_point start_;
  std::chrono::steady_clock::time_point last_;
  std::string last_stage_;
  bool line_open_ = false;
};

}  // namespace chutelab
