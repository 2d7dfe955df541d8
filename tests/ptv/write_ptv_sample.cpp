// Writes the small three-camera sample of ptv_sample.h into argv[1] for the command-line test.
#include <cstdio>

#include "ptv_sample.h"

int main(int argc, char** argv) {
  if (argc != 2) {
    std::fprintf(stderr, "usage: write_ptv_sample DIR\n");
    return 2;
  }
  chutelab::ptv::testing::WriteSample(argv[1], 24, 150);
  return 0;
}
