// Shared by the fuzz targets (libFuzzer's LLVMFuzzerTestOneInput entry): a scratch folder per
// process, a reader of typed values from the input bytes, and the rule every target enforces:
// bad input may throw InputError (exit 2 in the CLI) and nothing else.
#pragma once

#include <unistd.h>

#include <cmath>
#include <cstdint>
#include <cstdio>
#include <cstdlib>
#include <exception>
#include <filesystem>
#include <fstream>
#include <limits>
#include <string>

#include "chutelab/core/error.h"

namespace chutelab::fuzz {

// A folder of this process's own (fuzzers may run in parallel).
inline const std::filesystem::path& ScratchDir() {
  static const std::filesystem::path dir = [] {
    const char* base = std::getenv("TMPDIR");
    std::filesystem::path d =
        std::filesystem::path(base ? base : "/tmp") / ("chutelab_fuzz_" + std::to_string(getpid()));
    std::filesystem::create_directories(d);
    return d;
  }();
  return dir;
}

inline std::string WriteScratch(const std::string& name, const std::uint8_t* data,
                                std::size_t size) {
  const std::string path = (ScratchDir() / name).string();
  std::ofstream out(path, std::ios::binary | std::ios::trunc);
  out.write(reinterpret_cast<const char*>(data), static_cast<std::streamsize>(size));
  return path;
}

// A finding: print it and abort, so libFuzzer (or ctest's smoke driver) reports the input.
[[noreturn]] inline void Finding(const std::string& what) {
  std::fprintf(stderr, "fuzz finding: %s\n", what.c_str());
  std::abort();
}

// Runs `body`; InputError is the expected outcome of bad input, anything else is a finding.
template <class Body>
void ExpectOnlyInputErrors(const char* target, Body&& body) {
  try {
    body();
  } catch (const InputError&) {
  } catch (const std::exception& e) {
    Finding(std::string(target) + ": not an InputError: " + e.what());
  }
}

// Typed values taken from the front of the input; zeros once it is used up.
class Bytes {
 public:
  Bytes(const std::uint8_t* data, std::size_t size) : data_(data), size_(size) {}
  bool empty() const { return offset_ >= size_; }
  std::uint8_t Byte() { return offset_ < size_ ? data_[offset_++] : 0; }
  std::uint32_t Below(std::uint32_t n) {  // in [0, n)
    std::uint32_t v = Byte();
    v = (v << 8) | Byte();
    return n == 0 ? 0 : v % n;
  }
  bool Chance(int in_256) { return Byte() < in_256; }
  // Mostly `usual`; sometimes a value that breaks things (NaN, infinities, huge, zero, negative).
  double Number(double usual) {
    switch (Byte() % 16) {
      case 0:
        return std::numeric_limits<double>::quiet_NaN();
      case 1:
        return std::numeric_limits<double>::infinity();
      case 2:
        return -std::numeric_limits<double>::infinity();
      case 3:
        return 1e300;
      case 4:
        return 0;
      case 5:
        return -usual;
      case 6:
        return usual * (1 + Below(1000));
      case 7:
        return 5e-324;
      default:
        return usual;
    }
  }

 private:
  const std::uint8_t* data_;
  std::size_t size_;
  std::size_t offset_ = 0;
};

}  // namespace chutelab::fuzz
