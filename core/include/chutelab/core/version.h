#pragma once

namespace chutelab {
// Set by CMake from the project version.
const char* Version();
}  // namespace chutelab
