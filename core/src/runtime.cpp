#include "chutelab/core/runtime.h"

#include <omp.h>
#include <spdlog/sinks/stdout_color_sinks.h>
#include <spdlog/spdlog.h>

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

void SetThreadCount(int threads) {
  omp_set_num_threads(threads > 0 ? threads : omp_get_num_procs());
}

int ThreadCount() { return omp_get_max_threads(); }

const char* Version() { return CHUTELAB_VERSION; }

}  // namespace chutelab
