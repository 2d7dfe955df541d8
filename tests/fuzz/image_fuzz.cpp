// Fuzz target: the image reader (PNG, TIFF, BMP... whatever the bytes are) and multipage TIFF.
// A decoded image must be what ReadImage promises: 8- or 16-bit, one channel, not empty.
#include <opencv2/core.hpp>

#include "chutelab/core/image.h"
#include "fuzz_util.h"

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  using namespace chutelab;
  const std::string path = fuzz::WriteScratch("input.img", data, size);
  fuzz::ExpectOnlyInputErrors("ReadImage", [&] {
    const cv::Mat image = ReadImage(path);
    if (image.empty() || image.channels() != 1 ||
        (image.depth() != CV_8U && image.depth() != CV_16U)) {
      fuzz::Finding("ReadImage returned an image it should have refused");
    }
  });
  fuzz::ExpectOnlyInputErrors("ReadImagePages", [&] {
    for (const cv::Mat& page : ReadImagePages(path)) {
      if (page.empty() || page.channels() != 1) fuzz::Finding("ReadImagePages: a bad page");
    }
  });
  return 0;
}
