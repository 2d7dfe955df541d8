// Fuzz target: a Photron .mraw and its header. The input is the header's text, a NUL byte, then
// the .mraw's bytes; the header is a .cihx when its text starts with '<' (XML), else a .cih.
#include <algorithm>
#include <filesystem>

#include "recording.h"

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  using namespace chutelab::fuzz;
  const std::uint8_t* split = std::find(data, data + size, std::uint8_t{0});
  const std::size_t header = static_cast<std::size_t>(split - data);
  const bool xml = header > 0 && data[0] == '<';
  std::filesystem::remove(ScratchDir() / (xml ? "rec.cih" : "rec.cihx"));
  WriteScratch(xml ? "rec.cihx" : "rec.cih", data, header);
  const std::size_t rest = header < size ? header + 1 : size;
  ReadRecording(WriteScratch("rec.mraw", data + rest, size - rest));
  return 0;
}
