// Recordings as high-speed cameras write them: a Phantom .cine, a Photron .mraw beside its
// .cihx or .cih header, or a multi-page TIFF (also an ImageJ stack in one directory, as ImageJ
// writes one past 4 GB; ImageJ's frame interval is its rate). Opening one reads and checks its
// header only; a frame is read from disk when asked for, so a recording larger than memory can be
// used.
#pragma once

#include <opencv2/core.hpp>

#include <cstdint>
#include <optional>
#include <string>
#include <utility>
#include <vector>

#include "chutelab/core/image.h"

namespace chutelab {

enum class ContainerFormat { kCine, kMraw, kTiffPages, kImageJStack };
std::string ToString(ContainerFormat format);

// What a container's header says, checked against the file's length, and where its frames are.
struct ContainerInfo {
  ContainerFormat format = ContainerFormat::kCine;
  std::string path;         // the file holding the pixels
  std::string header_path;  // the .cihx/.cih of a .mraw; else `path`
  std::size_t frames = 0;
  int width = 0, height = 0;
  int stored_bits = 0;     // bits a pixel takes in the file: 8, 10 or 12 (packed), 16
  int effective_bits = 0;  // bits the camera recorded (cine RealBPP, Photron EffectiveBit)
  bool packed = false;
  double frame_rate_hz = 0;  // 0 when the header gives none
  // Each frame's time from the trigger (s), where the file stamps every frame (a cine's
  // TIME_ONLY_BLOCK: the stamps' differences, the first frame at its number / rate); empty
  // otherwise (then frame number / rate).
  std::vector<double> frame_times_s;
  long long first_frame_number = 0;  // cine FirstImageNo, Photron Start Frame: 0 is the trigger
  BayerPattern bayer = BayerPattern::kNone;  // a one-channel mosaic when not kNone
  int cine_cfa = 0;                          // the cine's CFA code as stored

  // Layout. cine: each image's offset (its annotation block comes first); rows bottom-up when
  // unpacked. TIFF: each page's directory offset. mraw: frames follow each other from byte 0,
  // packed frames as one bit stream. ImageJ stack in one directory: one offset, the first
  // image's pixels; the others follow it, big-endian when `big_endian`.
  std::vector<std::uint64_t> image_offsets;
  bool bottom_up = false;
  bool big_endian = false;
  std::uint64_t file_size = 0;

  int cv_depth() const { return stored_bits <= 8 ? CV_8U : CV_16U; }
  std::uint64_t frame_bits() const {
    return static_cast<std::uint64_t>(width) * static_cast<std::uint64_t>(height) *
           static_cast<std::uint64_t>(stored_bits);
  }
  // "chart1.cine[frame 3]": how messages name one frame.
  std::string FrameName(std::size_t index) const;
};

// The container `path` is, or nullopt when it is none (a single image, a missing file, a name
// that is not a .cine, .mraw, .cih, .cihx or multi-page TIFF). A .cih/.cihx names the .mraw
// beside it. A damaged or truncated container throws InputError naming the file.
std::optional<ContainerInfo> OpenContainer(const std::string& path);

// Frame `index` (0-based) as CV_8UC1 or CV_16UC1, values as stored (10/12-bit in the low bits);
// `keep_colour` matters only for TIFF pages. Reads that frame only; safe from several threads.
cv::Mat ReadContainerFrame(const ContainerInfo& info, std::size_t index, bool keep_colour = false);

// "rec.cine[frame 3]" (FrameName's form) as the container's path and the frame's index; nullopt
// for any other name. Lets code that passes frames around by name read a container's frames.
std::optional<std::pair<std::string, std::size_t>> ParseFrameName(const std::string& name);

// A few lines for `chutelab info`: format, frames, size, bit depth, frame rate, time span.
std::string DescribeContainer(const ContainerInfo& info);
// "" when every interval between the frames' time stamps is within 1 % of 1 / rate (or there are
// no stamps); else how many are not and the first (a dropped or doubled frame).
std::string IrregularIntervals(const ContainerInfo& info);

// The layouts' pixel packing, public for tests: `count` values of `bits` bits (10, 12) from a
// big-endian bit stream starting `first_bit` bits into `bytes` (each value's high bit first).
void UnpackBigEndianBits(const std::uint8_t* bytes, std::size_t byte_count, std::uint64_t first_bit,
                         int bits, std::size_t count, std::uint16_t* out);

}  // namespace chutelab
