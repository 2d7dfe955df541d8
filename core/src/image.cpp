#include "chutelab/core/image.h"

#include <fmt/format.h>
#include <glob.h>

#include <algorithm>
#include <cctype>
#include <filesystem>
#include <opencv2/imgcodecs.hpp>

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

}  // namespace

cv::Mat ReadImage(const std::string& path) {
  CheckReadable(path);
  cv::Mat raw;
  try {
    raw = cv::imread(path, cv::IMREAD_UNCHANGED | cv::IMREAD_ANYDEPTH);
  } catch (const cv::Exception& e) {
    throw InputError(fmt::format("{}: cannot decode image: {}", path, e.msg));
  }
  if (raw.empty()) throw InputError(path + ": cannot decode image (corrupt or unknown format)");
  return ToSingleChannel(raw, path);
}

std::vector<cv::Mat> ReadImagePages(const std::string& path) {
  CheckReadable(path);
  std::vector<cv::Mat> raw;
  bool ok = false;
  try {
    ok = cv::imreadmulti(path, raw, cv::IMREAD_UNCHANGED | cv::IMREAD_ANYDEPTH);
  } catch (const cv::Exception& e) {
    throw InputError(fmt::format("{}: cannot decode image: {}", path, e.msg));
  }
  if (!ok || raw.empty()) throw InputError(path + ": cannot decode image pages");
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

ImageSequence ImageSequence::FromPattern(const std::string& pattern) {
  ImageSequence sequence;
  sequence.pattern_ = pattern;
  if (pattern.find('%') != std::string::npos) {
    // printf pattern: start at 0 or 1 (whichever exists; else the lowest of the first 10000)
    // and stop at the first gap.
    auto name = [&](int index) {
      char buffer[4096];
      std::snprintf(buffer, sizeof buffer, pattern.c_str(), index);
      return std::string(buffer);
    };
    int first = -1;
    for (int index = 0; index < 10000 && first < 0; ++index) {
      if (std::filesystem::exists(name(index))) first = index;
    }
    if (first < 0) throw InputError(pattern + ": no file matches this pattern");
    for (int index = first; std::filesystem::exists(name(index)); ++index) {
      sequence.files_.push_back(name(index));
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
