// chutelab info FILE: what an HDF5 product holds, what a camera recording (.cine, .mraw,
// multi-page TIFF) is, or that a file is one image.
#include <fmt/format.h>

#include <cstdio>
#include <cstring>
#include <fstream>

#include "chutelab/core/camera_files.h"
#include "chutelab/core/error.h"
#include "chutelab/core/hdf5.h"
#include "chutelab/core/image.h"
#include "command.h"

namespace {

bool StartsLikeHdf5(const std::string& path) {
  std::ifstream in(path, std::ios::binary);
  char magic[8] = {};
  return in.read(magic, 8) && std::memcmp(magic, "\x89HDF\r\n\x1a\n", 8) == 0;
}

void Setup(CLI::App* command) {
  static std::string path;
  command
      ->add_option("file", path, "HDF5 product written by chutelab, a camera recording or an image")
      ->required();
  command->callback([] {
    if (const auto container = chutelab::OpenContainer(path)) {
      std::fputs(chutelab::DescribeContainer(*container).c_str(), stdout);
      return;
    }
    if (!StartsLikeHdf5(path)) {  // an image, or the image reader's message naming the formats
      cv::Mat image;
      try {
        image = chutelab::ReadImageKeepingColour(path);
      } catch (const chutelab::InputError& error) {
        throw chutelab::InputError(fmt::format(
            "{}: not a chutelab product (HDF5), a camera recording or an image; as an image: {}",
            path, error.what()));
      }
      std::fputs(
          fmt::format("{}: one image, {} x {} px, {}-bit, {}\n", path, image.cols, image.rows,
                      image.depth() == CV_8U ? 8 : 16, image.channels() == 1 ? "grey" : "colour")
              .c_str(),
          stdout);
      return;
    }
    std::fputs(chutelab::DescribeH5(path).c_str(), stdout);
  });
}

}  // namespace

CHUTELAB_COMMAND("info",
                 "print what an HDF5 product holds (kind, datasets, settings) or what a camera "
                 "recording is (.cine, .mraw, multi-page TIFF: frames, size, depth, rate)",
                 Setup);
