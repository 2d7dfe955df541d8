#include "chutelab/piv/sequence.h"

#include <fmt/format.h>
#include <omp.h>

#include <algorithm>
#include <condition_variable>
#include <exception>
#include <filesystem>
#include <map>
#include <memory>
#include <mutex>
#include <thread>

#include "chutelab/core/camera_files.h"
#include "chutelab/core/error.h"
#include "chutelab/core/image.h"

namespace chutelab::piv {

std::vector<std::pair<std::size_t, std::size_t>> MakePairs(std::size_t frames, Pairing pairing,
                                                           long first, long last) {
  const long count = static_cast<long>(frames);
  if (last < 0) last = count - 1;
  if (first < 0 || first >= count || last >= count || last <= first) {
    throw InputError(fmt::format(
        "frame range [{}, {}] must hold at least two of the sequence's {} frames (0-based)", first,
        last, count));
  }
  std::vector<std::pair<std::size_t, std::size_t>> pairs;
  const long stride = pairing == Pairing::kAb ? 2 : 1;
  for (long f = first; f + 1 <= last; f += stride) {
    pairs.emplace_back(static_cast<std::size_t>(f), static_cast<std::size_t>(f + 1));
  }
  return pairs;
}

std::vector<std::pair<std::string, std::string>> PairFiles(const std::vector<std::string>& images,
                                                           const std::string& pattern,
                                                           Pairing pairing, long first, long last,
                                                           FrameSplit split) {
  std::vector<std::pair<std::string, std::string>> pairs;
  if (split != FrameSplit::kNone) {
    if (pairing == Pairing::kSliding) {
      throw InputError(
          "piv: sliding pairs (piv.sequence.pairing) do not apply to double-frame images "
          "(piv.frame_split): each image is one pair");
    }
    std::vector<std::string> names = images;
    if (!pattern.empty()) {
      if (!images.empty()) {
        throw InputError("piv: give either image files or --sequence, not both");
      }
      const ImageSequence sequence = ImageSequence::FromPattern(pattern);
      const long count = static_cast<long>(sequence.size());
      if (last < 0) last = count - 1;
      if (first < 0 || first > last || last >= count) {
        throw InputError(fmt::format(
            "frame range [{}, {}] must hold at least one of the sequence's {} double frames "
            "(0-based)",
            first, last, count));
      }
      for (long f = first; f <= last; ++f)
        names.push_back(sequence.path(static_cast<std::size_t>(f)));
    }
    if (names.empty()) throw InputError("piv: give double-frame images, or --sequence");
    for (const std::string& name : names) pairs.emplace_back(name + "[A]", name + "[B]");
    return pairs;
  }
  if (!pattern.empty()) {
    if (!images.empty()) throw InputError("piv: give either image files or --sequence, not both");
    const ImageSequence sequence = ImageSequence::FromPattern(pattern);
    for (const auto& [a, b] : MakePairs(sequence.size(), pairing, first, last)) {
      pairs.emplace_back(sequence.path(a), sequence.path(b));
    }
    return pairs;
  }
  if (images.size() < 2 || images.size() % 2 != 0) {
    throw InputError(
        "piv: give image pairs as A B [A2 B2 ...] (an even number of files), or --sequence");
  }
  for (std::size_t k = 0; k + 1 < images.size(); k += 2)
    pairs.emplace_back(images[k], images[k + 1]);
  return pairs;
}

namespace {

// "NAME[A]" -> NAME and 0, "NAME[B]" -> NAME and 1.
std::pair<std::string, int> HalfOf(const std::string& name) {
  CHUTELAB_CHECK(name.size() > 3 && (name.ends_with("[A]") || name.ends_with("[B]")),
                 "a double-frame half's name");
  return {name.substr(0, name.size() - 3), name.ends_with("[B]") ? 1 : 0};
}

cv::Mat Half(const cv::Mat& image, int half, FrameSplit split, const std::string& name) {
  const bool vertical = split == FrameSplit::kVertical;
  const int across = vertical ? image.rows : image.cols;
  if (across % 2 != 0 || across < 2) {
    throw InputError(fmt::format(
        "{}: a double-frame image split {} must have an even {} ({} px): frames A and B are "
        "its halves",
        name, vertical ? "vertically" : "horizontally", vertical ? "height" : "width", across));
  }
  const int size = across / 2;
  const cv::Rect box = vertical ? cv::Rect(0, half * size, image.cols, size)
                                : cv::Rect(half * size, 0, size, image.rows);
  return image(box).clone();
}

}  // namespace

PairLoader ReadPairFiles(std::vector<std::pair<std::string, std::string>> files, cv::Mat mask,
                         std::string mask_name, const PivOptions& options, FrameSplit split) {
  const int window = options.passes.empty() ? 0 : options.passes.front().window;
  if (split != FrameSplit::kNone) {
    for (auto& [a, b] : files) {
      // Each image's halves: the names as PairFiles wrote them.
      if (HalfOf(a).first != HalfOf(b).first) {
        throw InputError("piv: the two halves of a double-frame pair name different images");
      }
    }
  }
  // Frames of a container ("rec.cine[frame 3]", from PairFiles) are read from it, its header
  // read once here; the map is only read by the loader's threads.
  using Containers = std::map<std::string, std::shared_ptr<const ContainerInfo>>;
  auto containers = std::make_shared<Containers>();
  for (const auto& pair : files) {
    for (const std::string* named : {&pair.first, &pair.second}) {
      const std::string base = split != FrameSplit::kNone ? HalfOf(*named).first : *named;
      const std::string* name = &base;
      std::error_code error;
      const auto frame = ParseFrameName(*name);
      if (!frame || std::filesystem::exists(*name, error) || containers->count(frame->first)) {
        continue;
      }
      if (auto info = OpenContainer(frame->first)) {
        (*containers)[frame->first] = std::make_shared<const ContainerInfo>(std::move(*info));
      }
    }
  }
  auto read = [containers](const std::string& name) {
    if (!containers->empty()) {
      if (const auto frame = ParseFrameName(name)) {
        if (const auto it = containers->find(frame->first); it != containers->end()) {
          return ReadContainerFrame(*it->second, frame->second);
        }
      }
    }
    return ReadImage(name);
  };
  return [files = std::move(files), mask = std::move(mask), mask_name = std::move(mask_name),
          window, read, split](std::size_t k, cv::Mat* a, cv::Mat* b) {
    const auto& [a_name, b_name] = files.at(k);
    if (split != FrameSplit::kNone) {
      const std::string image_name = HalfOf(a_name).first;
      const cv::Mat both = read(image_name);  // read once, split in two
      *a = Half(both, 0, split, image_name);
      *b = Half(both, 1, split, image_name);
    } else {
      *a = read(a_name);
      *b = read(b_name);
    }
    CheckPairInput(*a, a_name, *b, b_name, mask, mask_name);
    // The engine refuses an image smaller than its first window without knowing the file.
    if (a->cols < window || a->rows < window) {
      throw InputError(
          fmt::format("{}: image {}x{} px is smaller than the window of piv.passes[0].window = {}",
                      a_name, a->cols, a->rows, window));
    }
  };
}

namespace {

struct Result {
  bool done = false;
  PivField field;
  PivSummary summary;
  std::exception_ptr error;
};

// Workers take the next pair while fewer than `window` results wait for the sink.
class PairWorkers {
 public:
  PairWorkers(std::size_t pair_count, const PairLoader& load, const PivOptions& options,
              const cv::Mat& mask, int workers, int inner_threads)
      : load_(load), options_(options), mask_(mask), results_(pair_count) {
    window_ = 2 * static_cast<std::size_t>(workers);
    for (int w = 0; w < workers; ++w) {
      threads_.emplace_back([this, inner_threads] { Work(inner_threads); });
    }
  }
  ~PairWorkers() {
    {
      std::lock_guard<std::mutex> lock(mutex_);
      stop_ = true;
    }
    space_.notify_all();
    for (std::thread& t : threads_) t.join();
  }
  PairWorkers(const PairWorkers&) = delete;
  PairWorkers& operator=(const PairWorkers&) = delete;

  // Waits for pair k (taken in order, once) and hands its result over.
  Result Take(std::size_t k) {
    std::unique_lock<std::mutex> lock(mutex_);
    done_.wait(lock, [&] { return results_[k].done; });
    Result result = std::move(results_[k]);
    results_[k] = Result();
    consumed_ = k + 1;
    if (result.error) stop_ = true;
    lock.unlock();
    space_.notify_all();
    return result;
  }

 private:
  void Work(int inner_threads) {
    omp_set_num_threads(inner_threads);  // this thread's OpenMP teams
    for (;;) {
      std::size_t k = 0;
      {
        std::unique_lock<std::mutex> lock(mutex_);
        space_.wait(
            lock, [&] { return stop_ || next_ >= results_.size() || next_ < consumed_ + window_; });
        if (stop_ || next_ >= results_.size()) return;
        k = next_++;
      }
      Result result;
      try {
        cv::Mat a, b;
        load_(k, &a, &b);
        result.field = ProcessPair(a, b, options_, mask_, &result.summary);
      } catch (...) {
        result.error = std::current_exception();
      }
      {
        std::lock_guard<std::mutex> lock(mutex_);
        result.done = true;
        // Pairs after a failure are not started (every pair before it already was).
        if (result.error) stop_ = true;
        results_[k] = std::move(result);
      }
      done_.notify_all();
    }
  }

  const PairLoader& load_;
  const PivOptions& options_;
  const cv::Mat& mask_;
  std::vector<Result> results_;
  std::size_t window_ = 2, next_ = 0, consumed_ = 0;
  bool stop_ = false;
  std::mutex mutex_;
  std::condition_variable space_, done_;
  std::vector<std::thread> threads_;
};

}  // namespace

void ProcessPairs(std::size_t pair_count, const PairLoader& load, const PivOptions& options,
                  const cv::Mat& mask, int threads, const FieldSink& sink,
                  const ProgressCallback& progress) {
  std::string why;
  if (!options.IsValid(&why)) throw InputError("piv." + why);
  CHUTELAB_CHECK(threads >= 1, "ProcessPairs needs at least one thread");
  const auto total = static_cast<std::int64_t>(pair_count);
  const int workers = static_cast<int>(std::min<std::size_t>(threads, pair_count));
  if (workers <= 1) {  // one pair at a time, all threads inside it
    for (std::size_t k = 0; k < pair_count; ++k) {
      cv::Mat a, b;
      load(k, &a, &b);
      PivSummary summary;
      PivField field = ProcessPair(a, b, options, mask, &summary);
      sink(k, std::move(field), summary);
      ReportProgress(progress, {"piv pairs", static_cast<std::int64_t>(k + 1), total, ""});
    }
    return;
  }
  PairWorkers pool(pair_count, load, options, mask, workers, std::max(1, threads / workers));
  for (std::size_t k = 0; k < pair_count; ++k) {
    Result result = pool.Take(k);
    if (result.error) std::rethrow_exception(result.error);
    sink(k, std::move(result.field), result.summary);
    ReportProgress(progress, {"piv pairs", static_cast<std::int64_t>(k + 1), total, ""});
  }
}

}  // namespace chutelab::piv
