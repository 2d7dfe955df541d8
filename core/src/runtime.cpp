#include "chutelab/core/runtime.h"

#include <omp.h>
#include <spdlog/sinks/stdout_color_sinks.h>
#include <spdlog/spdlog.h>

#include <fmt/format.h>

#include "chutelab/core/error.h"
#include "chutelab/core/version.h"

namespace chutelab {

void InitLogging(LogLevel level) {
  auto logger = spdlog::stderr_color_mt("chutelab");
  logger->set_pattern("%^[%l]%$ %v");
  switch (level) {
    case LogLevel::kQuiet:
      logger->set_level(spdlog::level::warn);
      break;
    case LogLevel::kNormal:
      logger->set_level(spdlog::level::info);
      break;
    case LogLevel::kVerbose:
      logger->set_level(spdlog::level::debug);
      break;
  }
  spdlog::set_default_logger(logger);
}

int MaxThreadCount() { return 4 * omp_get_num_procs(); }

void SetThreadCount(int threads) {
  if (threads < 0 || threads > MaxThreadCount()) {
    throw InputError(
        fmt::format("--threads {}: must be in [0, {}] (0 = all cores; at most 4 x the "
                    "{} cores of this machine)",
                    threads, MaxThreadCount(), omp_get_num_procs()));
  }
  omp_set_num_threads(threads > 0 ? threads : omp_get_num_procs());
}

int ThreadCount() { return omp_get_max_threads(); }

const char* Version() { return CHUTELAB_VERSION; }

}  // namespace chutelab
