// Process-wide settings every subcommand shares: logging and the thread count.
#pragma once

#include <string>

namespace chutelab {

enum class LogLevel { kQuiet, kNormal, kVerbose };
// spdlog to stderr; kQuiet keeps warnings and errors only.
void InitLogging(LogLevel level);

// Sets the OpenMP thread count for every parallel stage; 0 = all cores. Throws InputError
// above MaxThreadCount() (libgomp crashes on 100000 threads, and 20000 thrash the machine).
void SetThreadCount(int threads);
// 4 x the cores: the most threads a run may ask for.
int MaxThreadCount();
int ThreadCount();

}  // namespace chutelab
