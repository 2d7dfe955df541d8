// Fuzz target: a Phantom .cine (its header, offsets table and images).
#include "recording.h"

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  chutelab::fuzz::ReadRecording(chutelab::fuzz::WriteScratch("rec.cine", data, size));
  return 0;
}
