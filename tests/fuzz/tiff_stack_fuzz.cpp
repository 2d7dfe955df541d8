// Fuzz target: a TIFF as a stack of frames (pages found by their directories, BigTIFF, ImageJ's
// stack in one directory and its frame interval).
#include "recording.h"

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  chutelab::fuzz::ReadRecording(chutelab::fuzz::WriteScratch("stack.tif", data, size));
  return 0;
}
