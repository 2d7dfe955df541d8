// chutelab info FILE: what an HDF5 product holds, or what a camera recording (.cine, .mraw,
// multi-page TIFF) is.
#include <cstdio>

#include "chutelab/core/camera_files.h"
#include "chutelab/core/hdf5.h"
#include "command.h"

namespace {

void Setup(CLI::App* command) {
  static std::string path;
  command->add_option("file", path, "HDF5 product written by chutelab, or a camera recording")
      ->required();
  command->callback([] {
    if (const auto container = chutelab::OpenContainer(path)) {
      std::fputs(chutelab::DescribeContainer(*container).c_str(), stdout);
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
