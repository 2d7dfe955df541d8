// A main for the fuzz targets in the normal (g++) build: runs LLVMFuzzerTestOneInput on every
// file of the folders and files given, and on simple mutations of each (cut at a random length,
// bytes overwritten; a fixed seed, so a failure replays), so the suite's smoke test exercises the
// targets in seconds. `--mutations N` per seed (default 16). Each input is timed: one slower than
// 10 s is a hang, as under libFuzzer's -timeout=10. clang's -fsanitize=fuzzer brings its own main.
#include <algorithm>
#include <chrono>
#include <csignal>
#include <cstdint>
#include <cstdio>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <iterator>
#include <random>
#include <string>
#include <vector>

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size);

namespace {
// Which input was running when a target aborted or crashed (seed file, mutation number).
char current[4096] = "";
void Report(int signal) {
  std::fprintf(stderr, "fuzz driver: signal %d on %s\n", signal, current);
  std::signal(signal, SIG_DFL);
  std::raise(signal);
}
}  // namespace

int main(int argc, char** argv) {
  namespace fs = std::filesystem;
  int mutations = 16;
  std::vector<fs::path> files;
  for (int i = 1; i < argc; ++i) {
    if (std::strcmp(argv[i], "--mutations") == 0 && i + 1 < argc) {
      mutations = std::atoi(argv[++i]);
    } else if (fs::is_directory(argv[i])) {
      for (const auto& entry : fs::recursive_directory_iterator(argv[i])) {
        if (entry.is_regular_file()) files.push_back(entry.path());
      }
    } else if (fs::is_regular_file(argv[i])) {
      files.emplace_back(argv[i]);
    } else {
      std::fprintf(stderr, "fuzz driver: %s: no such file or folder\n", argv[i]);
      return 2;
    }
  }
  if (files.empty()) {
    std::fprintf(stderr, "fuzz driver: no seed inputs\n");
    return 2;
  }
  std::sort(files.begin(), files.end());
  for (int signal : {SIGABRT, SIGSEGV, SIGBUS, SIGFPE, SIGILL}) std::signal(signal, Report);
  std::mt19937 rng(16);
  std::size_t runs = 0;
  // libFuzzer's -timeout=10: an input slower than that is a hang (a finding).
  double slowest_s = 0;
  std::string slowest;
  auto run = [&](const std::vector<std::uint8_t>& input) {
    const auto start = std::chrono::steady_clock::now();
    LLVMFuzzerTestOneInput(input.data(), input.size());
    const double s =
        std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
    if (s > slowest_s) {
      slowest_s = s;
      slowest = current;
    }
    ++runs;
  };
  for (const auto& file : files) {
    std::ifstream in(file, std::ios::binary);
    const std::vector<std::uint8_t> seed((std::istreambuf_iterator<char>(in)),
                                         std::istreambuf_iterator<char>());
    std::snprintf(current, sizeof current, "%s (as is)", file.c_str());
    run(seed);
    for (int m = 0; m < mutations; ++m) {
      std::vector<std::uint8_t> input = seed;
      if (m % 4 == 0 && !input.empty()) {
        input.resize(rng() % input.size());  // truncated
      } else {
        const int edits = 1 + m % 8;
        for (int e = 0; e < edits && !input.empty(); ++e) {
          input[rng() % input.size()] = static_cast<std::uint8_t>(rng());
        }
      }
      std::snprintf(current, sizeof current, "%s (mutation %d)", file.c_str(), m);
      run(input);
    }
  }
  if (slowest_s > 10) {
    std::fprintf(stderr, "fuzz driver: hang: %s took %.1f s (limit 10 s)\n", slowest.c_str(),
                 slowest_s);
    return 1;
  }
  std::printf("fuzz driver: %zu inputs from %zu seeds, no finding; slowest %.3f s (%s)\n", runs,
              files.size(), slowest_s, slowest.c_str());
  return 0;
}
