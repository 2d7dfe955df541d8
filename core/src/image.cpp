#include "chutelab/core/image.h"

#include <fmt/format.h>
#include <glob.h>
#include <unistd.h>

#include <algorithm>
#include <cctype>
#include <cstring>
#include <filesystem>
#include <limits>
#include <mutex>
#include <opencv2/core/utils/logger.hpp>
#include <opencv2/imgcodecs.hpp>
#include <sstream>

#include "chutelab/core/error.h"
#include "chutelab/core/output.h"

namespace chutelab {
namespace {

std::string DepthName(int depth) {
  switch (depth) {
    case CV_8U:
      return "8-bit unsigned";
    case CV_8S:
      return "8-bit signed";
    case CV_16U:
      return "16-bit unsigned";
    case CV_16S:
      return "16-bit signed";
    case CV_32S:
      return "32-bit integer";
    case CV_32F:
      return "32-bit float";
    case CV_64F:
      return "64-bit float";
    default:
      return "unknown depth";
  }
}

// Accepts 1 channel, or 3/4 channels whose colour channels are equal (grey stored as RGB or a
// grey palette); anything else is a colour image, which PIV and PTV must not silently average.
cv::Mat ToSingleChannel(const cv::Mat& raw, const std::string& path) {
  if (raw.depth() != CV_8U && raw.depth() != CV_16U) {
    throw InputError(fmt::format("{}: {} images are not supported (8- or 16-bit unsigned only)",
                                 path, DepthName(raw.depth())));
  }
  if (raw.channels() == 1) return raw;
  if (raw.channels() != 3 && raw.channels() != 4) {
    throw InputError(
        fmt::format("{}: {} channels; expected a single-channel image", path, raw.channels()));
  }
  std::vector<cv::Mat> planes;
  cv::split(raw, planes);
  if (cv::countNonZero(planes[0] != planes[1]) != 0 ||
      cv::countNonZero(planes[0] != planes[2]) != 0) {
    throw InputError(path + ": colour image; convert it to a single grey channel first");
  }
  return planes[0];
}

void CheckReadable(const std::string& path) {
  if (!std::filesystem::exists(path)) throw InputError(path + ": image file not found");
  if (std::filesystem::is_directory(path)) throw InputError(path + ": is a folder, not an image");
}

// libpng and libjpeg print their errors and warnings straight to stderr ("libpng error: Read
// Error") before OpenCV returns an empty image, and OpenCV logs its own warnings there too. A
// bad image must give one line naming the file, so decoding runs with fd 2 sent to a temporary
// file (one decode at a time: fd 2 is process-wide). What the libraries said is returned; any
// other line written meanwhile (another thread's log) is passed on to stderr.
std::mutex decode_mutex;

template <class Decode>
std::string DecodeCapturingStderr(Decode&& decode) {
  static std::once_flag quiet_opencv;
  std::call_once(quiet_opencv,
                 [] { cv::utils::logging::setLogLevel(cv::utils::logging::LOG_LEVEL_ERROR); });
  const std::lock_guard<std::mutex> lock(decode_mutex);
  std::fflush(stderr);
  std::FILE* capture = std::tmpfile();
  const int saved = capture ? dup(STDERR_FILENO) : -1;
  if (saved < 0 || dup2(fileno(capture), STDERR_FILENO) < 0) {  // cannot capture: decode anyway
    if (saved >= 0) close(saved);
    if (capture) std::fclose(capture);
    decode();
    return {};
  }
  struct Restore {
    int saved;
    ~Restore() {
      std::fflush(stderr);
      dup2(saved, STDERR_FILENO);
      close(saved);
    }
  };
  std::string text;
  {
    const Restore restore{saved};
    decode();
  }
  std::rewind(capture);
  char buffer[4096];
  std::size_t n;
  while ((n = std::fread(buffer, 1, sizeof buffer, capture)) > 0 && text.size() < (1 << 16)) {
    text.append(buffer, n);
  }
  std::fclose(capture);
  std::istringstream lines(text);
  std::string line, library;
  while (std::getline(lines, line)) {
    // Our own log lines (spdlog's "[info] ...") from another thread are passed on; the rest is
    // what the decoders said (libpng, libjpeg, OpenCV's "imread_(...): can't read header").
    bool ours = false;
    for (const char* level : {"[info]", "[warning]", "[error]", "[debug]", "[critical]"}) {
      ours = ours || line.find(level) < 12;  // after a colour code on a terminal
    }
    if (ours) {
      std::fprintf(stderr, "%s\n", line.c_str());
    } else if (library.empty() && !line.empty()) {
      library = line.substr(0, 200);
    }
  }
  return library;
}

// "x.png: cannot decode image (libpng error: Read Error)".
std::string DecodeFailure(const std::string& path, const std::string& library_message,
                          const char* what) {
  return fmt::format("{}: {}{}", path, what,
                     library_message.empty() ? "" : " (" + library_message + ")");
}

// OpenCV allocates the pixels a PNG header claims (up to 2^30) before it reads them, so a
// 100-byte file can ask for 2 GB. Deflate packs at most ~1032 bytes into one, so a header that
// claims more than 2000 pixels per byte of file is refused before decoding.
void CheckPngHeader(const std::string& path) {
  std::FILE* file = std::fopen(path.c_str(), "rb");
  if (file == nullptr) throw InputError(path + ": cannot open image file");
  unsigned char header[24] = {};
  const std::size_t n = std::fread(header, 1, sizeof header, file);
  std::fclose(file);
  static const unsigned char kSignature[8] = {0x89, 'P', 'N', 'G', '\r', '\n', 0x1a, '\n'};
  if (n < sizeof header || std::memcmp(header, kSignature, 8) != 0) return;  // not a PNG
  auto be32 = [&](int at) {
    return (std::uint32_t{header[at]} << 24) | (std::uint32_t{header[at + 1]} << 16) |
           (std::uint32_t{header[at + 2]} << 8) | std::uint32_t{header[at + 3]};
  };
  const double pixels = static_cast<double>(be32(16)) * be32(20);
  const double bytes = static_cast<double>(std::filesystem::file_size(path));
  if (pixels > 2000 * bytes) {
    throw InputError(
        fmt::format("{}: the PNG header claims {}x{} px, more than the file's {} "
                    "bytes can hold (corrupt)",
                    path, be32(16), be32(20), bytes));
  }
}

}  // namespace

cv::Mat ReadImage(const std::string& path) {
  CheckReadable(path);
  CheckPngHeader(path);
  cv::Mat raw;
  std::string error;
  const std::string library = DecodeCapturingStderr([&] {
    try {
      raw = cv::imread(path, cv::IMREAD_UNCHANGED | cv::IMREAD_ANYDEPTH);
    } catch (const cv::Exception& e) {
      error = e.msg;
    }
  });
  if (!error.empty()) throw InputError(fmt::format("{}: cannot decode image: {}", path, error));
  if (raw.empty()) {
    throw InputError(
        DecodeFailure(path, library, "cannot decode image (corrupt or unknown format)"));
  }
  return ToSingleChannel(raw, path);
}

std::vector<cv::Mat> ReadImagePages(const std::string& path) {
  CheckReadable(path);
  CheckPngHeader(path);
  std::vector<cv::Mat> raw;
  bool ok = false;
  std::string error;
  const std::string library = DecodeCapturingStderr([&] {
    try {
      ok = cv::imreadmulti(path, raw, cv::IMREAD_UNCHANGED | cv::IMREAD_ANYDEPTH);
    } catch (const cv::Exception& e) {
      error = e.msg;
    }
  });
  if (!error.empty()) throw InputError(fmt::format("{}: cannot decode image: {}", path, error));
  if (!ok || raw.empty())
    throw InputError(DecodeFailure(path, library, "cannot decode image pages"));
  std::vector<cv::Mat> pages;
  for (std::size_t i = 0; i < raw.size(); ++i) {
    pages.push_back(ToSingleChannel(raw[i], fmt::format("{} (page {})", path, i)));
  }
  return pages;
}

namespace {
void CheckWritable(const std::string& path, const cv::Mat& image) {
  if (image.empty()) throw InputError(path + ": refusing to write an empty image");
  if (image.channels() != 1 || (image.depth() != CV_8U && image.depth() != CV_16U)) {
    throw InputError(
        fmt::format("{}: only 8- or 16-bit single-channel images can be written", path));
  }
  std::string ext = std::filesystem::path(path).extension().string();
  std::transform(ext.begin(), ext.end(), ext.begin(),
                 [](unsigned char c) { return std::tolower(c); });
  if (ext == ".bmp" && image.depth() == CV_16U) {
    throw InputError(path + ": BMP cannot hold 16-bit images; use PNG or TIFF");
  }
}
}  // namespace

void WriteImage(const std::string& path, const cv::Mat& image) {
  CheckWritable(path, image);
  AtomicFile target(path);
  bool ok = false;
  try {
    ok = cv::imwrite(target.temp_path(), image);
  } catch (const cv::Exception& e) {
    throw IoError(fmt::format("{}: cannot write image: {}", path, e.msg));
  }
  if (!ok) throw IoError(path + ": cannot write image (unknown extension or unwritable folder)");
  target.Commit();
}

void WriteMultipageTiff(const std::string& path, const std::vector<cv::Mat>& pages) {
  if (pages.empty()) throw InputError(path + ": no pages to write");
  for (const auto& page : pages) CheckWritable(path, page);
  AtomicFile target(path);
  bool ok = false;
  try {
    ok = cv::imwritemulti(target.temp_path(), pages);
  } catch (const cv::Exception& e) {
    throw IoError(fmt::format("{}: cannot write image: {}", path, e.msg));
  }
  if (!ok) throw IoError(path + ": cannot write multipage TIFF");
  target.Commit();
}

void CheckSameGeometry(const cv::Mat& a, const std::string& a_name, const cv::Mat& b,
                       const std::string& b_name) {
  if (a.size() != b.size()) {
    throw InputError(fmt::format("{}: size {}x{} differs from {} ({}x{})", b_name, b.cols, b.rows,
                                 a_name, a.cols, a.rows));
  }
  if (a.depth() != b.depth()) {
    throw InputError(fmt::format("{}: {} differs from {} ({})", b_name, DepthName(b.depth()),
                                 a_name, DepthName(a.depth())));
  }
}

bool NaturalLess(const std::string& a, const std::string& b) {
  std::size_t i = 0, j = 0;
  while (i < a.size() && j < b.size()) {
    if (std::isdigit(static_cast<unsigned char>(a[i])) &&
        std::isdigit(static_cast<unsigned char>(b[j]))) {
      std::size_t i_end = i, j_end = j;
      while (i_end < a.size() && std::isdigit(static_cast<unsigned char>(a[i_end]))) ++i_end;
      while (j_end < b.size() && std::isdigit(static_cast<unsigned char>(b[j_end]))) ++j_end;
      // Compare numbers by value: strip leading zeros, then length, then digits.
      std::size_t i0 = i, j0 = j;
      while (i0 + 1 < i_end && a[i0] == '0') ++i0;
      while (j0 + 1 < j_end && b[j0] == '0') ++j0;
      if (i_end - i0 != j_end - j0) return i_end - i0 < j_end - j0;
      const int c = a.compare(i0, i_end - i0, b, j0, j_end - j0);
      if (c != 0) return c < 0;
      if (i_end - i != j_end - j) return i_end - i > j_end - j;  // more zeros first
      i = i_end;
      j = j_end;
    } else {
      if (a[i] != b[j]) return a[i] < b[j];
      ++i;
      ++j;
    }
  }
  return a.size() - i < b.size() - j;
}

namespace {

// A frame-number pattern: text, one integer field (%d, %5d, %05d) and text; "%%" is a literal
// '%'. The user's string is never a printf format (a "%s" or "%n" in a folder name must not
// crash). Returns false when there is no integer field (the pattern is then a glob or a name).
struct FramePattern {
  std::string before, after;
  int width = 0;
  bool zero_pad = false;

  std::string Name(int index) const {
    std::string digits = std::to_string(index);
    if (static_cast<int>(digits.size()) < width) {
      digits.insert(0, static_cast<std::size_t>(width) - digits.size(), zero_pad ? '0' : ' ');
    }
    return before + digits + after;
  }
};

bool ParseFramePattern(const std::string& pattern, FramePattern* out) {
  FramePattern parsed;
  std::string* text = &parsed.before;
  bool found = false;
  for (std::size_t i = 0; i < pattern.size(); ++i) {
    if (pattern[i] != '%') {
      *text += pattern[i];
      continue;
    }
    if (i + 1 < pattern.size() && pattern[i + 1] == '%') {
      *text += '%';
      ++i;
      continue;
    }
    // %[0][width]d
    std::size_t j = i + 1;
    const bool zero = j < pattern.size() && pattern[j] == '0';
    if (zero) ++j;
    int width = 0;
    while (j < pattern.size() && std::isdigit(static_cast<unsigned char>(pattern[j])) &&
           width < 100) {
      width = 10 * width + (pattern[j] - '0');
      ++j;
    }
    if (j < pattern.size() && pattern[j] == 'd' && width <= 32) {
      if (found) {
        throw InputError(pattern + ": more than one frame-number field (%d) in the pattern");
      }
      found = true;
      parsed.zero_pad = zero;
      parsed.width = width;
      text = &parsed.after;
      i = j;
    } else {
      *text += '%';  // any other '%' is part of a name
    }
  }
  if (found) *out = std::move(parsed);
  return found;
}

}  // namespace

ImageSequence ImageSequence::FromPattern(const std::string& pattern) {
  ImageSequence sequence;
  sequence.pattern_ = pattern;
  FramePattern frame_pattern;
  if (ParseFramePattern(pattern, &frame_pattern)) {
    // Start at 0 or 1 (whichever exists; else the lowest of the first 10000) and stop at the
    // first gap.
    auto exists = [&](int index) {
      std::error_code error;
      return std::filesystem::exists(frame_pattern.Name(index), error);
    };
    int first = -1;
    for (int index = 0; index < 10000 && first < 0; ++index) {
      if (exists(index)) first = index;
    }
    if (first < 0) throw InputError(pattern + ": no file matches this pattern");
    for (int index = first; index < std::numeric_limits<int>::max() && exists(index); ++index) {
      sequence.files_.push_back(frame_pattern.Name(index));
    }
    return sequence;
  }
  glob_t result{};
  const int status = glob(pattern.c_str(), 0, nullptr, &result);
  if (status == 0) {
    for (std::size_t i = 0; i < result.gl_pathc; ++i)
      sequence.files_.emplace_back(result.gl_pathv[i]);
  }
  globfree(&result);
  if (sequence.files_.empty()) throw InputError(pattern + ": no file matches this pattern");
  std::sort(sequence.files_.begin(), sequence.files_.end(), NaturalLess);
  return sequence;
}

ImageSequence ImageSequence::FromFiles(std::vector<std::string> files) {
  ImageSequence sequence;
  sequence.files_ = std::move(files);
  return sequence;
}

cv::Mat ImageSequence::Read(std::size_t index) const {
  if (index >= files_.size()) {
    throw InputError(fmt::format("{}: frame {} requested, the sequence has {}",
                                 pattern_.empty() ? "sequence" : pattern_, index, files_.size()));
  }
  cv::Mat image = ReadImage(files_[index]);
  if (depth_ < 0) {
    size_ = image.size();
    depth_ = image.depth();
  } else if (image.size() != size_ || image.depth() != depth_) {
    throw InputError(
        fmt::format("{} (frame {}): {}x{} {}-bit differs from the sequence's {}x{} {}-bit",
                    files_[index], index, image.cols, image.rows, image.depth() == CV_8U ? 8 : 16,
                    size_.width, size_.height, depth_ == CV_8U ? 8 : 16));
  }
  return image;
}

}  // namespace chutelab
