// Internal to the recordings (recordings.cpp, dem_recording.cpp).
#pragma once

#include <string>

namespace chutelab::synth::internal {

// A folder inside an output folder the caller has claimed; IoError naming it if it cannot be.
void MakeFolder(const std::string& path);

}  // namespace chutelab::synth::internal
