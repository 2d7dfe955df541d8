// Process-wide settings every subcommand shares: logging and the thread count.
#pragma once

#include <string>

namespace chutelab {

enum class LogLevel { kQuiet, kNormal, kVerbose };
// spdlog to stderr; kQuiet keeps warnings and errors only.
void InitLogging(LogLevel level);

// Sets the OpenMP thread count for every parallel stage; 0 = all cores.
void SetThreadCount(int threads);
int ThreadCount();

}  // namespace chutelab
