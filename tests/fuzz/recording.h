// Shared by the recording fuzz targets (cine, mraw, tiff_stack): a frame source opened from the
// fuzzed file and its frames read as `chutelab piv --sequence` would. A frame must be what the
// container's header promised (its size, one channel, 8 or 16 bits); never more than a few
// frames are read, so a header claiming 2^31 frames costs no more than one claiming two.
#pragma once

#include <opencv2/core.hpp>

#include <algorithm>
#include <string>

#include "chutelab/core/camera_files.h"
#include "chutelab/core/image.h"
#include "fuzz_util.h"

namespace chutelab::fuzz {

inline void ReadRecording(const std::string& path) {
  ExpectOnlyInputErrors("recording", [&] {
    const ImageSequence sequence = ImageSequence::FromPattern(path);
    const ContainerInfo* info = sequence.container();
    if (info == nullptr) return;  // not a container (a single image): the image target's job
    (void)DescribeContainer(*info);
    const std::size_t n = sequence.size();
    for (std::size_t index : {std::size_t{0}, n / 2, n - 1, n}) {
      if (n == 0 || index > n) break;
      if (index == n) {  // one past the end: refused
        try {
          sequence.Read(index);
          Finding("a frame past the end was read");
        } catch (const InputError&) {
        }
        break;
      }
      const cv::Mat frame = sequence.Read(index);
      if (frame.cols != info->width || frame.rows != info->height || frame.channels() != 1 ||
          (frame.depth() != CV_8U && frame.depth() != CV_16U)) {
        Finding("a frame that is not what the header promised");
      }
    }
  });
}

}  // namespace chutelab::fuzz
