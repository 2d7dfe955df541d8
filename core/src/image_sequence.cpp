// Frame sequences: a frame-number pattern or a glob, sorted naturally (see image.h).
#include <fmt/format.h>
#include <glob.h>
#include <spdlog/spdlog.h>

#include <algorithm>
#include <cctype>
#include <cmath>
#include <filesystem>
#include <memory>
#include <optional>
#include <string>
#include <vector>

#include "chutelab/core/camera_files.h"
#include "chutelab/core/error.h"
#include "chutelab/core/image.h"

namespace chutelab {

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

// A missing frame must not end the sequence silently (10 frames used of 48): the folder is
// listed for frames of the pattern after `last`; any is exit 2 naming the missing one.
void CheckNoLaterFrames(const std::string& pattern, const FramePattern& frame_pattern, int last) {
  if (frame_pattern.after.find('/') != std::string::npos) return;  // the field names a folder
  const std::filesystem::path before(frame_pattern.before);
  const std::string prefix = before.filename().string();
  const std::filesystem::path folder =
      frame_pattern.before.empty() || frame_pattern.before.back() == '/' ? before
                                                                         : before.parent_path();
  const std::string& suffix = frame_pattern.after;
  std::error_code error;
  std::filesystem::directory_iterator it(folder.empty() ? "." : folder, error);
  if (error) return;
  int later = 0;
  int next = -1;
  for (const auto& entry : it) {
    const std::string name = entry.path().filename().string();
    if (name.size() <= prefix.size() + suffix.size() || name.rfind(prefix, 0) != 0 ||
        name.compare(name.size() - suffix.size(), suffix.size(), suffix) != 0) {
      continue;
    }
    const std::string digits =
        name.substr(prefix.size(), name.size() - prefix.size() - suffix.size());
    std::size_t i = 0;
    while (i < digits.size() && digits[i] == ' ') ++i;  // "%5d" pads with spaces
    if (i == digits.size() || digits.size() - i > 9 ||
        !std::all_of(digits.begin() + i, digits.end(),
                     [](char c) { return std::isdigit(static_cast<unsigned char>(c)); })) {
      continue;
    }
    const int index = std::stoi(digits.substr(i));
    // Only names the pattern writes (its width and padding) are its frames.
    if (index <= last ||
        std::filesystem::path(frame_pattern.Name(index)).filename().string() != name) {
      continue;
    }
    ++later;
    if (next < 0 || index < next) next = index;
  }
  if (later > 0) {
    throw InputError(fmt::format(
        "{}: frame {} ({}) is missing, but {} later frame(s) follow from {} on; fill the gap, or "
        "give a glob (e.g. '{}*{}') to take the frames that exist",
        pattern, last + 1, frame_pattern.Name(last + 1), later, frame_pattern.Name(next),
        frame_pattern.before, frame_pattern.after));
  }
}

}  // namespace

ImageSequence ImageSequence::FromPattern(const std::string& pattern) {
  ImageSequence sequence;
  sequence.pattern_ = pattern;
  // One recording file: its frames, named for messages ("rec.cine[frame 3]").
  if (std::optional<ContainerInfo> container = OpenContainer(pattern)) {
    sequence.container_ = std::make_shared<const ContainerInfo>(std::move(*container));
    return sequence;
  }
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
    int last = first;
    while (last < std::numeric_limits<int>::max() && exists(last + 1)) ++last;
    for (int index = first; index <= last; ++index) {
      sequence.files_.push_back(frame_pattern.Name(index));
    }
    CheckNoLaterFrames(pattern, frame_pattern, last);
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

std::size_t ImageSequence::size() const { return container_ ? container_->frames : files_.size(); }

std::string ImageSequence::path(std::size_t index) const {
  if (!container_) return files_.at(index);
  CHUTELAB_CHECK(index < container_->frames, "frame index within the recording");
  return container_->FrameName(index);
}

cv::Mat ImageSequence::Read(std::size_t index, bool keep_colour) const {
  if (index >= size()) {
    throw InputError(fmt::format("{}: frame {} requested, the sequence has {}",
                                 pattern_.empty() ? "sequence" : pattern_, index, size()));
  }
  cv::Mat image = container_    ? ReadContainerFrame(*container_, index, keep_colour)
                  : keep_colour ? ReadImageKeepingColour(files_[index])
                                : ReadImage(files_[index]);
  if (depth_ < 0) {
    size_ = image.size();
    depth_ = image.depth();
    channels_ = image.channels();
  } else if (image.channels() != channels_) {
    throw InputError(fmt::format("{} (frame {}): {} channel(s), the sequence's first frame has {}",
                                 path(index), index, image.channels(), channels_));
  } else if (image.size() != size_ || image.depth() != depth_) {
    throw InputError(
        fmt::format("{} (frame {}): {}x{} {}-bit differs from the sequence's {}x{} {}-bit",
                    path(index), index, image.cols, image.rows, image.depth() == CV_8U ? 8 : 16,
                    size_.width, size_.height, depth_ == CV_8U ? 8 : 16));
  }
  return image;
}

double ImageSequence::frame_rate_hz() const { return container_ ? container_->frame_rate_hz : 0.0; }

std::optional<double> ImageSequence::frame_time_s(std::size_t index) const {
  if (!container_ || index >= container_->frames) return std::nullopt;
  if (!container_->frame_times_s.empty()) return container_->frame_times_s[index];
  if (container_->frame_rate_hz <= 0) return std::nullopt;
  return static_cast<double>(container_->first_frame_number + static_cast<long long>(index)) /
         container_->frame_rate_hz;
}

FrameInterval ChooseFrameInterval(std::span<const ImageSequence* const> sequences,
                                  double configured_s, bool given, const std::string& key,
                                  bool force) {
  const ImageSequence* stating = nullptr;
  for (const ImageSequence* sequence : sequences) {
    if (sequence->frame_rate_hz() <= 0) continue;
    if (stating == nullptr) {
      stating = sequence;
    } else if (std::abs(sequence->frame_rate_hz() / stating->frame_rate_hz() - 1) > 1e-3) {
      throw InputError(
          fmt::format("{} is recorded at {:g} fps and {} at {:g} fps: the cameras "
                      "must share one frame rate",
                      stating->pattern(), stating->frame_rate_hz(), sequence->pattern(),
                      sequence->frame_rate_hz()));
    }
  }
  FrameInterval interval;
  if (stating == nullptr) {
    interval.seconds = given ? configured_s : 0;
    if (given) interval.source = key;
    return interval;
  }
  const double file_s = 1 / stating->frame_rate_hz();
  const std::string from_file =
      fmt::format("the frame rate of {} ({:g} fps)", stating->pattern(), stating->frame_rate_hz());
  // A dropped frame puts one pair twice as far apart as dt says.
  for (const ImageSequence* sequence : sequences) {
    if (sequence->container() == nullptr) continue;
    const std::string irregular = IrregularIntervals(*sequence->container());
    if (!irregular.empty()) spdlog::warn("{}: {}", sequence->pattern(), irregular);
  }
  if (!given) return {file_s, from_file};
  if (std::abs(configured_s / file_s - 1) > 1e-3 && !force) {
    throw InputError(
        fmt::format("{} = {:g} s disagrees with {}, 1/rate = {:g} s (by more than "
                    "0.1 %); leave {} unset to take the recording's, or force it",
                    key, configured_s, from_file, file_s, key));
  }
  return {configured_s, key + (std::abs(configured_s / file_s - 1) > 1e-3
                                   ? fmt::format(" (forced; {} gives {:g} s)", from_file, file_s)
                                   : fmt::format(" (agrees with {})", from_file))};
}

}  // namespace chutelab
