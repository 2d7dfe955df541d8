// chutelab info FILE: what an HDF5 product holds.
#include <cstdio>

#include "chutelab/core/hdf5.h"
#include "command.h"

namespace {

void Setup(CLI::App* command) {
  static std::string path;
  command->add_option("file", path, "HDF5 product written by chutelab")->required();
  command->callback([] { std::fputs(chutelab::DescribeH5(path).c_str(), stdout); });
}

}  // namespace

CHUTELAB_COMMAND("info", "print what an HDF5 product holds: kind, datasets, settings", Setup);
