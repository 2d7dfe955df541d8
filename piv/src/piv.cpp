#include "chutelab/piv/piv.h"

#include <fmt/format.h>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstring>
#include <future>
#include <mutex>
#include <optional>

#include "chutelab/core/error.h"
#include "chutelab/core/image.h"

namespace chutelab::piv {
namespace {

using Clock = std::chrono::steady_clock;

// The initial search's field is used when at least kSearchShare of its valid vectors are beyond
// kSearchFraction of the first window. Up to a third of the window the first pass alone is
// accurate (a uniform 12 px shift with 32 px windows: RMS < 0.02 px, no outliers), so pairs such
// as openpiv_test2 (median 8 px) do not pay for a deformed first pass.
// On small images the coarse grid has few windows, and two stray vectors would already be 5 %:
// at least kSearchMinVectors must agree.
constexpr double kSearchShare = 0.05;
constexpr int kSearchMinVectors = 4;
constexpr double kSearchFraction = 1.0 / 3.0;
double SecondsSince(Clock::time_point start) {
  return std::chrono::duration<double>(Clock::now() - start).count();
}

struct Grid {
  int nx = 0, ny = 0, window = 0, step = 0;
  double x0 = 0.0, y0 = 0.0;  // centre of the first window
};

int StepOf(const PassOptions& pass) {
  return std::max(1, static_cast<int>(std::lround(pass.window * (1.0 - pass.overlap))));
}

Grid MakeGrid(int width, int height, const PassOptions& pass, std::size_t index) {
  Grid grid;
  grid.window = pass.window;
  grid.step = StepOf(pass);
  if (width < pass.window || height < pass.window) {
    throw InputError(
        fmt::format("image {}x{} px is smaller than the window of piv.passes[{}].window = {}",
                    width, height, index, pass.window));
  }
  grid.nx = (width - pass.window) / grid.step + 1;
  grid.ny = (height - pass.window) / grid.step + 1;
  // Image coordinates: pixel centres at integers, so a window over pixels [s, s + w) is centred
  // at s + (w - 1) / 2.
  grid.x0 = grid.y0 = 0.5 * (pass.window - 1);
  return grid;
}

// Float image buffers kept between pairs (at most kMaxBuffers, any sizes: a pair holds 8 of its
// size and 2 of half its size for the initial search, and ProcessPairs runs a pair per thread).
// Freed multi-megabyte buffers go back to the system, and touching a fresh one costs a page fault
// per 4 KiB page: about a tenth of the time of a megapixel pair.
class BufferPool {
 public:
  static BufferPool& Instance() {
    static BufferPool pool;
    return pool;
  }
  // A CV_32FC1 buffer of this size (contents undefined).
  cv::Mat Take(int rows, int cols) {
    {
      std::lock_guard<std::mutex> lock(mutex_);
      for (auto it = free_.begin(); it != free_.end(); ++it) {
        if (it->rows == rows && it->cols == cols) {
          cv::Mat buffer = *it;
          free_.erase(it);
          return buffer;
        }
      }
    }
    return cv::Mat(rows, cols, CV_32FC1);
  }
  // Keeps `buffer` for reuse if nobody else holds it.
  void Give(cv::Mat&& buffer) {
    if (buffer.empty() || buffer.type() != CV_32FC1 || buffer.u == nullptr ||
        buffer.u->refcount != 1 || !buffer.isContinuous()) {
      return;
    }
    std::lock_guard<std::mutex> lock(mutex_);
    if (free_.size() >= kMaxBuffers) free_.erase(free_.begin());
    free_.push_back(std::move(buffer));
  }

 private:
  static constexpr std::size_t kMaxBuffers = 32;
  std::mutex mutex_;
  std::vector<cv::Mat> free_;
};

cv::Mat ToFloat(const cv::Mat& image) {
  cv::Mat out = BufferPool::Instance().Take(image.rows, image.cols);
  image.convertTo(out, CV_32FC1);
  return out;
}

// A predictor for the next correlation: the field with invalid nodes filled from their
// neighbours (so the deformation is smooth everywhere), zero if nothing valid exists.
// Separable low-pass [-1 4 10 4 -1] / 16 over the nodes: response 1 at zero wavenumber with a
// flat top (0.75 at half the Nyquist wavenumber, where 1-2-1 has 0.5) and 0 at the Nyquist one,
// the checkerboard mode that iterative deformation would amplify. Beyond the edges the ghost
// nodes are point reflections (u[-k] = 2 u[0] - u[k]) so linear fields pass unchanged.
void SmoothNodes(int nx, int ny, std::vector<double>* u, std::vector<double>* v) {
  static constexpr double kTaps[5] = {-1.0 / 16, 4.0 / 16, 10.0 / 16, 4.0 / 16, -1.0 / 16};
  auto smooth_line = [](double* values, int n, std::ptrdiff_t stride, std::vector<double>* tmp) {
    if (n < 3) return;
    auto at = [&](int i) {
      if (i < 0) return 2.0 * values[0] - values[std::min(-i, n - 1) * stride];
      if (i > n - 1) {
        return 2.0 * values[(n - 1) * stride] - values[std::max(2 * (n - 1) - i, 0) * stride];
      }
      return values[i * stride];
    };
    tmp->resize(n);
    for (int i = 0; i < n; ++i) {
      double sum = 0.0;
      for (int k = -2; k <= 2; ++k) sum += kTaps[k + 2] * at(i + k);
      (*tmp)[i] = sum;
    }
    for (int i = 0; i < n; ++i) values[i * stride] = (*tmp)[i];
  };
  std::vector<double> tmp;
  for (std::vector<double>* values : {u, v}) {
    for (int j = 0; j < ny; ++j) {
      smooth_line(values->data() + static_cast<std::size_t>(j) * nx, nx, 1, &tmp);
    }
    for (int i = 0; i < nx; ++i) smooth_line(values->data() + i, ny, nx, &tmp);
  }
}

// Smoothing the predictor (Schrijer & Scarano 2008, Exp. Fluids 45:927) keeps iterative
// deformation stable: the output is predictor(node) + residual, so the per-window random error
// is not fed back and amplified at the grid's shortest wavelengths.
GridField PredictorFrom(const NodeField& nodes, const Grid& grid, bool smooth) {
  GridField field;
  field.nx = nodes.nx;
  field.ny = nodes.ny;
  field.x0 = grid.x0;
  field.y0 = grid.y0;
  field.step = grid.step;
  field.u = nodes.u;
  field.v = nodes.v;
  std::vector<std::uint8_t> known(nodes.flag.size());
  bool any = false;
  for (std::size_t k = 0; k < known.size(); ++k) {
    known[k] = nodes.flag[k] != kInvalid;
    any = any || known[k];
  }
  if (!any) {
    std::fill(field.u.begin(), field.u.end(), 0.0);
    std::fill(field.v.begin(), field.v.end(), 0.0);
    return field;
  }
  for (bool progress = true; progress;) {  // fill invalid nodes
    progress = false;
    std::vector<std::uint8_t> next = known;
    for (int j = 0; j < nodes.ny; ++j) {
      for (int i = 0; i < nodes.nx; ++i) {
        const std::size_t k = static_cast<std::size_t>(j) * nodes.nx + i;
        if (known[k]) continue;
        double su = 0.0, sv = 0.0;
        int m = 0;
        for (int dj = -1; dj <= 1; ++dj) {
          for (int di = -1; di <= 1; ++di) {
            const int ii = i + di, jj = j + dj;
            if (ii < 0 || jj < 0 || ii >= nodes.nx || jj >= nodes.ny) continue;
            const std::size_t q = static_cast<std::size_t>(jj) * nodes.nx + ii;
            if (!known[q]) continue;
            // Continued linearly from the next known node beyond q, where there is one.
            const int i2 = ii + di, j2 = jj + dj;
            const std::size_t q2 = static_cast<std::size_t>(j2) * nodes.nx + i2;
            if (i2 >= 0 && j2 >= 0 && i2 < nodes.nx && j2 < nodes.ny && known[q2]) {
              su += 2.0 * field.u[q] - field.u[q2];
              sv += 2.0 * field.v[q] - field.v[q2];
            } else {
              su += field.u[q];
              sv += field.v[q];
            }
            ++m;
          }
        }
        if (m == 0) continue;
        field.u[k] = su / m;
        field.v[k] = sv / m;
        next[k] = 1;
        progress = true;
      }
    }
    known.swap(next);
  }
  if (smooth) SmoothNodes(field.nx, field.ny, &field.u, &field.v);
  return field;
}

// The random error of a field: the robust spread (1.4826 x the median absolute value) of both
// components of the field minus its smoothed self, over valid nodes. Smooth flow passes the
// low-pass almost unchanged, so what is left is mostly the window-to-window noise.
double NoiseLevel(const NodeField& nodes) {
  std::vector<double> u = nodes.u, v = nodes.v;
  SmoothNodes(nodes.nx, nodes.ny, &u, &v);
  std::vector<double> high;
  for (std::size_t k = 0; k < u.size(); ++k) {
    if (nodes.flag[k] != kValid) continue;
    high.push_back(std::abs(nodes.u[k] - u[k]));
    high.push_back(std::abs(nodes.v[k] - v[k]));
  }
  if (high.empty()) return 0.0;
  std::nth_element(high.begin(), high.begin() + high.size() / 2, high.end());
  return 1.4826 * high[high.size() / 2];
}

// Vectors of a deformed iteration that validation rejected: the mean of their neighbours plus
// the predictor's own difference between the node and the same mean of its neighbours. The
// neighbours' mean alone misses the curvature (a fraction of the second difference: 0.3 px at
// the crests of a 2 px sine of 160 px wavelength on a 16 px grid), which the smoothed previous
// field carries (response 0.99 at 10 nodes per wavelength); the neighbours carry this
// iteration's level. Windows without texture (`measured` kReplaced) keep the plain mean.
void CorrectReplacedByPredictor(const std::vector<std::uint8_t>& measured, NodeField* nodes) {
  bool any = false;
  for (std::size_t k = 0; k < nodes->u.size(); ++k) {
    any = any || (nodes->flag[k] == kReplaced && measured[k] == kValid);
  }
  if (!any) return;
  NodeField shape;
  shape.nx = nodes->nx;
  shape.ny = nodes->ny;
  shape.u = nodes->predictor_u;
  shape.v = nodes->predictor_v;
  shape.peak_ratio.assign(nodes->u.size(), 1.0f);
  shape.flag = nodes->flag;
  // The same fill of the same nodes from the same neighbours, applied to the predictor.
  ValidationOptions fill;
  fill.median_test = false;
  fill.min_peak_ratio = 0.0;
  ValidateAndReplace(fill, &shape);
  for (std::size_t k = 0; k < nodes->u.size(); ++k) {
    if (nodes->flag[k] != kReplaced || measured[k] != kValid) continue;
    nodes->u[k] += nodes->predictor_u[k] - shape.u[k];
    nodes->v[k] += nodes->predictor_v[k] - shape.v[k];
  }
}

// Per-vector convergence of the last pass (PivOptions::freeze_within_noise). `previous` is the
// last pass's previous iteration, `frozen` the vectors already kept. At the second iteration
// decides whether the pass is converging (its RMS update is at least the noise level of the
// previous field) or only moving within the noise; in the latter case, from then on every vector
// whose update is below the noise level keeps its previous value. Returns the vectors kept.
int FreezeWithinNoise(const NodeField& previous, bool decide, bool* within_noise,
                      std::vector<std::uint8_t>* frozen, NodeField* nodes, double* noise_px) {
  const double noise = NoiseLevel(previous);
  *noise_px = noise;
  if (decide) {
    double sum = 0.0;
    int count = 0;
    for (std::size_t k = 0; k < nodes->u.size(); ++k) {
      if (previous.flag[k] != kValid || nodes->flag[k] != kValid) continue;
      const double du = nodes->u[k] - previous.u[k], dv = nodes->v[k] - previous.v[k];
      sum += du * du + dv * dv;
      ++count;
    }
    *within_noise = count > 0 && std::sqrt(sum / count) < noise;
  }
  if (!*within_noise) return 0;
  frozen->resize(nodes->u.size(), 0);
  int kept = 0;
  for (std::size_t k = 0; k < nodes->u.size(); ++k) {
    const double du = nodes->u[k] - previous.u[k], dv = nodes->v[k] - previous.v[k];
    if ((*frozen)[k] || (previous.flag[k] == kValid && std::hypot(du, dv) < noise)) {
      (*frozen)[k] = 1;
      nodes->u[k] = previous.u[k];
      nodes->v[k] = previous.v[k];
      nodes->flag[k] = previous.flag[k];
      ++kept;
    }
  }
  return kept;
}

// One pair's images in the forms the passes need.
struct PreparedPair {
  cv::Mat a, b;                             // float
  std::optional<InterpolatedImage> ia, ib;  // for deformation, made on first use
  cv::Mat deformed_a, deformed_b;

  // Hands every buffer back to the pool.
  void Recycle() {
    BufferPool& pool = BufferPool::Instance();
    pool.Give(std::move(a));
    pool.Give(std::move(b));
    if (ia) pool.Give(ia->Release());
    if (ib) pool.Give(ib->Release());
    ia.reset();
    ib.reset();
    pool.Give(std::move(deformed_a));
    pool.Give(std::move(deformed_b));
  }
};

// The one source of a Processor's pairs, single pairs and ensembles alike (a sequence's pairs are
// single pairs): pair 0, read first, fixes the geometry every other pair must share; a single
// pair stays in memory as float images; an ensemble's pairs are read again at every iteration,
// the next one on another thread while this one is correlated (the loader is never called by
// two threads at once).
class PairSource {
 public:
  PairSource(std::size_t count, const PairLoader& load) : count_(count), load_(load) {}
  ~PairSource() { Recycle(); }
  PairSource(const PairSource&) = delete;
  PairSource& operator=(const PairSource&) = delete;

  // Reads and checks pair 0 (with the mask, if any); `prepare_s` receives the seconds spent
  // converting a single pair.
  void Start(const cv::Mat& mask, double* prepare_s) {
    cv::Mat a, b;
    load_(0, &a, &b);
    CheckPairInput(a, "image A", b, "image B", mask);
    width_ = a.cols;
    height_ = a.rows;
    depth_ = a.depth();
    if (count_ == 1) {
      const auto start = Clock::now();
      single_.emplace();
      single_->a = ToFloat(a);
      single_->b = ToFloat(b);
      *prepare_s += SecondsSince(start);
    }
  }
  std::size_t count() const { return count_; }
  int width() const { return width_; }
  int height() const { return height_; }
  int depth() const { return depth_; }
  // The single pair (count 1), kept for every pass; null for an ensemble.
  PreparedPair* single() { return single_ ? &*single_ : nullptr; }

  // Pair k of an ensemble as float images (reusing the buffers of *a and *b), checked against
  // pair 0.
  void ReadFloat(std::size_t k, cv::Mat* a, cv::Mat* b) {
    cv::Mat ra, rb;
    Load(k, &ra, &rb);
    CheckPairInput(ra, fmt::format("pair {} image A", k), rb, fmt::format("pair {} image B", k));
    if (ra.cols != width_ || ra.rows != height_ || ra.depth() != depth_) {
      throw InputError(fmt::format("pair {}: size or bit depth differs from pair 0", k));
    }
    ra.convertTo(*a, CV_32FC1);
    rb.convertTo(*b, CV_32FC1);
  }

  // Waits for a read-ahead nobody asked for and hands the single pair's buffers back.
  void Recycle() {
    if (ahead_.valid()) {
      try {
        ahead_.get();
      } catch (...) {
      }
    }
    if (single_) single_->Recycle();
    single_.reset();
  }

  // Starts reading pair k on another thread (ensembles only, one at a time). The read-ahead of
  // pair 0 after the last pair serves the next iteration; after the last iteration it is waited
  // for and dropped.
  void ReadAhead(std::size_t k) {
    if (single_ || ahead_.valid()) return;
    ahead_index_ = k;
    ahead_ = std::async(std::launch::async, [this, k] {
      std::pair<cv::Mat, cv::Mat> pair;
      load_(k, &pair.first, &pair.second);
      return pair;
    });
  }

 private:
  // Pair k from the loader, or from the read-ahead if it holds pair k.
  void Load(std::size_t k, cv::Mat* a, cv::Mat* b) {
    if (ahead_.valid()) {
      const std::size_t index = ahead_index_;
      std::pair<cv::Mat, cv::Mat> pair = ahead_.get();  // rethrows the loader's error
      if (index == k) {
        *a = std::move(pair.first);
        *b = std::move(pair.second);
        return;
      }
    }
    load_(k, a, b);
  }

  std::size_t count_;
  const PairLoader& load_;
  int width_ = 0, height_ = 0, depth_ = 0;
  std::optional<PreparedPair> single_;
  std::future<std::pair<cv::Mat, cv::Mat>> ahead_;
  std::size_t ahead_index_ = 0;
};

// One row of a window pair: a and b where a was recorded (not NaN), else 0, and the weights
// (the mask's, or 1; 0 where not recorded). True if a weight is 0. Four pixels at a time.
bool CopyWindowRow(const float* ra, const float* rb, const float* rm, int w, float* wa, float* wb,
                   float* ww) {
  using Quad = float __attribute__((vector_size(16)));
  using Mask = int __attribute__((vector_size(16)));
  const Quad zero = {}, one = zero + 1.0f;
  Mask any_zero = {};
  int c = 0;
  for (; c + 4 <= w; c += 4) {
    Quad a, b, m = one;
    std::memcpy(&a, ra + c, sizeof a);
    std::memcpy(&b, rb + c, sizeof b);
    if (rm) std::memcpy(&m, rm + c, sizeof m);
    const Mask recorded = a == a;  // not NaN
    const Quad weight = recorded ? m : zero;
    a = recorded ? a : zero;
    b = recorded ? b : zero;
    std::memcpy(wa + c, &a, sizeof a);
    std::memcpy(wb + c, &b, sizeof b);
    std::memcpy(ww + c, &weight, sizeof weight);
    any_zero |= weight == zero;
  }
  bool partial = any_zero[0] || any_zero[1] || any_zero[2] || any_zero[3];
  for (; c < w; ++c) {
    const bool recorded = ra[c] == ra[c];
    const float weight = recorded ? (rm ? rm[c] : 1.0f) : 0.0f;
    wa[c] = recorded ? ra[c] : 0.0f;
    wb[c] = recorded ? rb[c] : 0.0f;
    ww[c] = weight;
    partial = partial || weight == 0.0f;
  }
  return partial;
}

class Processor {
 public:
  Processor(std::size_t pair_count, const PairLoader& load, const PivOptions& options,
            const cv::Mat& mask, PivSummary* summary, const ProgressCallback& progress)
      : source_(pair_count, load), options_(options), summary_(summary), progress_(progress) {
    std::string why;
    if (!options.IsValid(&why)) throw InputError("piv." + why);
    if (pair_count == 0) throw InputError("piv: no image pairs to process");
    source_.Start(mask, &seconds_.prepare);
    width_ = source_.width();
    height_ = source_.height();
    depth_ = source_.depth();
    if (!mask.empty()) {
      mask_ = cv::Mat(mask.size(), CV_32FC1);
      for (int r = 0; r < mask.rows; ++r) {
        for (int c = 0; c < mask.cols; ++c) {
          double value = 0;
          switch (mask.depth()) {
            case CV_8U:
              value = mask.at<std::uint8_t>(r, c);
              break;
            case CV_16U:
              value = mask.at<std::uint16_t>(r, c);
              break;
            default:
              value = mask.at<std::uint8_t>(r, c);
              break;
          }
          mask_.at<float>(r, c) = value != 0 ? 1.0f : 0.0f;
        }
      }
    }
  }

  ~Processor() {
    source_.Recycle();
    scratch_.Recycle();
    BufferPool::Instance().Give(std::move(du_));
    BufferPool::Instance().Give(std::move(dv_));
  }
  Processor(const Processor&) = delete;
  Processor& operator=(const Processor&) = delete;

  PivField Run() {
    std::optional<GridField> predictor;
    if (options_.initial_search) predictor = InitialSearch();
    NodeField nodes;
    Grid grid;
    bool converged = false;
    for (std::size_t p = 0; p < options_.passes.size(); ++p) {
      const PassOptions& pass = options_.passes[p];
      const bool last_pass = p + 1 == options_.passes.size();
      grid = MakeGrid(width_, height_, pass, p);
      const std::vector<std::uint8_t> masked = MaskedWindows(grid);
      PassReport report;
      report.window = grid.window;
      report.step = grid.step;
      report.nx = grid.nx;
      report.ny = grid.ny;
      NodeField previous;  // the last pass's previous iteration
      std::vector<std::uint8_t> frozen;
      bool within_noise = false;
      for (int iteration = 0; iteration < pass.iterations; ++iteration) {
        ReportProgress(progress_,
                       {fmt::format("piv pass {}", p + 1), iteration, pass.iterations, ""});
        const std::optional<GridField> used = predictor;
        nodes = Correlate(grid, masked, used ? &*used : nullptr, &report);
        const auto start = Clock::now();
        const std::vector<std::uint8_t> measured = nodes.flag;  // kReplaced: no texture
        if (used) {
          nodes.predictor_u.resize(nodes.u.size());
          nodes.predictor_v.resize(nodes.u.size());
          for (int j = 0; j < grid.ny; ++j) {
            for (int i = 0; i < grid.nx; ++i) {
              const std::size_t k = static_cast<std::size_t>(j) * grid.nx + i;
              used->At(grid.x0 + i * grid.step, grid.y0 + j * grid.step, &nodes.predictor_u[k],
                       &nodes.predictor_v[k]);
            }
          }
        }
        report.validation = ValidateAndReplace(options_.validation, &nodes);
        if (used) CorrectReplacedByPredictor(measured, &nodes);
        if (last_pass && options_.freeze_within_noise && iteration > 0) {
          report.frozen = FreezeWithinNoise(previous, iteration == 1, &within_noise, &frozen,
                                            &nodes, &report.noise_px);
        }
        if (last_pass && options_.freeze_within_noise) previous = nodes;
        // The change this iteration made (RMS over vectors that passed validation): the residual
        // the windows saw.
        double sum = 0.0;
        int count = 0;
        for (int j = 0; j < grid.ny; ++j) {
          for (int i = 0; i < grid.nx; ++i) {
            const std::size_t k = static_cast<std::size_t>(j) * grid.nx + i;
            if (nodes.flag[k] != kValid) continue;
            double pu = 0.0, pv = 0.0;
            if (used) used->At(grid.x0 + i * grid.step, grid.y0 + j * grid.step, &pu, &pv);
            sum += (nodes.u[k] - pu) * (nodes.u[k] - pu) + (nodes.v[k] - pv) * (nodes.v[k] - pv);
            ++count;
          }
        }
        report.last_update_px = count ? std::sqrt(sum / count) : 0.0;
        predictor = PredictorFrom(nodes, grid, options_.smooth_predictor);
        seconds_.validate += SecondsSince(start);
        report.iterations = iteration + 1;
        if (last_pass && used && report.last_update_px < options_.tolerance_px) {
          converged = true;
          break;
        }
      }
      if (summary_) summary_->passes.push_back(report);
    }
    if (summary_) {
      summary_->converged = converged;
      summary_->seconds = seconds_;
    }
    PivField field;
    field.nx = grid.nx;
    field.ny = grid.ny;
    field.window = grid.window;
    field.step = grid.step;
    for (int i = 0; i < grid.nx; ++i) field.x.push_back(grid.x0 + i * grid.step);
    for (int j = 0; j < grid.ny; ++j) field.y.push_back(grid.y0 + j * grid.step);
    const std::size_t n = nodes.u.size();
    field.u.resize(n);
    field.v.resize(n);
    for (std::size_t k = 0; k < n; ++k) {
      field.u[k] = static_cast<float>(nodes.u[k]);
      field.v[k] = static_cast<float>(nodes.v[k]);
    }
    field.peak_ratio = nodes.peak_ratio;
    field.flag = nodes.flag;
    return field;
  }

 private:
  // Float images of pair k.
  void FloatPair(std::size_t k, cv::Mat* a, cv::Mat* b) {
    if (const PreparedPair* single = source_.single()) {
      *a = single->a;
      *b = single->b;
      return;
    }
    source_.ReadFloat(k, a, b);
  }

  // 2x2 block sums of a float image made from 8-bit samples (exact in 16 bits), or block means
  // of 16-bit samples, as a 16-bit image of half the size.
  cv::Mat Downsample(const cv::Mat& image) const {
    const int w = image.cols / 2, h = image.rows / 2;
    cv::Mat out(h, w, CV_16UC1);
    const float scale = depth_ == CV_8U ? 1.0f : 0.25f;
#pragma omp parallel for schedule(static)
    for (int r = 0; r < h; ++r) {
      const float* p0 = image.ptr<float>(2 * r);
      const float* p1 = image.ptr<float>(2 * r + 1);
      auto* q = out.ptr<std::uint16_t>(r);
      for (int c = 0; c < w; ++c) {
        const float sum = p0[2 * c] + p0[2 * c + 1] + p1[2 * c] + p1[2 * c + 1];
        q[c] = static_cast<std::uint16_t>(std::lround(std::min(65535.0f, scale * sum)));
      }
    }
    return out;
  }

  // The initial search (see PivOptions::initial_search): a predictor for the first pass, or none.
  std::optional<GridField> InitialSearch() {
    const PassOptions& first = options_.passes[0];
    if (width_ / 2 < first.window || height_ / 2 < first.window) return std::nullopt;
    const auto start = Clock::now();
    PivOptions coarse = options_;
    coarse.passes = {{first.window, 0.0, 1}};
    // The coarse level runs its own search on images halved again, and so on while the images
    // hold a window: each level holds about twice the displacement of the one above it
    // (a 35 px shift with 32 px windows needs two) at a quarter of its cost.
    cv::Mat small_mask;
    if (!mask_.empty()) {  // a half-resolution pixel is flow if all four of its pixels are
      small_mask = cv::Mat(height_ / 2, width_ / 2, CV_8UC1);
      for (int r = 0; r < small_mask.rows; ++r) {
        const float* m0 = mask_.ptr<float>(2 * r);
        const float* m1 = mask_.ptr<float>(2 * r + 1);
        for (int c = 0; c < small_mask.cols; ++c) {
          const bool flow =
              m0[2 * c] > 0 && m0[2 * c + 1] > 0 && m1[2 * c] > 0 && m1[2 * c + 1] > 0;
          small_mask.at<std::uint8_t>(r, c) = flow ? 255 : 0;
        }
      }
    }
    const PairLoader load = [&](std::size_t k, cv::Mat* a, cv::Mat* b) {
      cv::Mat fa, fb;
      FloatPair(k, &fa, &fb);
      *a = Downsample(fa);
      *b = Downsample(fb);
    };
    PivSummary coarse_summary;
    const PivField field =
        Processor(source_.count(), load, coarse, small_mask, &coarse_summary, {}).Run();
    // Back to full-resolution pixels: a half-resolution window starting at s covers pixels
    // [2 s, 2 s + 2 w), centred at 2 s + w - 1/2; displacements double.
    Grid grid;
    grid.nx = field.nx;
    grid.ny = field.ny;
    grid.window = 2 * field.window;
    grid.step = 2 * field.step;
    grid.x0 = grid.y0 = field.window - 0.5;
    NodeField nodes;
    nodes.nx = field.nx;
    nodes.ny = field.ny;
    nodes.flag = field.flag;
    nodes.peak_ratio = field.peak_ratio;
    // Needed when a fair share of the vectors that passed validation are beyond a third of the
    // first window; a few outliers (low-texture corners) are not a reason.
    const double limit = kSearchFraction * first.window;
    double largest = 0.0;
    int valid = 0, beyond = 0;
    for (std::size_t k = 0; k < field.size(); ++k) {
      nodes.u.push_back(2.0 * field.u[k]);
      nodes.v.push_back(2.0 * field.v[k]);
      if (field.flag[k] != kValid) continue;
      const double length = std::hypot(nodes.u[k], nodes.v[k]);
      largest = std::max(largest, length);
      ++valid;
      beyond += length > limit;
    }
    const double share = valid ? static_cast<double>(beyond) / valid : 0.0;
    std::optional<GridField> predictor;
    if (share >= kSearchShare && beyond >= kSearchMinVectors) {
      predictor = PredictorFrom(nodes, grid, options_.smooth_predictor);
    }
    seconds_.search += SecondsSince(start);
    if (summary_) {
      summary_->search_run = true;
      summary_->search_used = predictor.has_value();
      summary_->search_levels = predictor ? 1 + coarse_summary.search_levels : 0;
      summary_->search_max_px = largest;
      summary_->search_share = share;
    }
    return predictor;
  }

  // 1 for windows with too little flow area.
  std::vector<std::uint8_t> MaskedWindows(const Grid& grid) const {
    std::vector<std::uint8_t> masked(static_cast<std::size_t>(grid.nx) * grid.ny, 0);
    if (mask_.empty()) return masked;
    const double area = static_cast<double>(grid.window) * grid.window;
    for (int j = 0; j < grid.ny; ++j) {
      for (int i = 0; i < grid.nx; ++i) {
        const cv::Rect rect(i * grid.step, j * grid.step, grid.window, grid.window);
        const double flow = cv::sum(mask_(rect))[0];
        masked[static_cast<std::size_t>(j) * grid.nx + i] =
            flow < options_.min_mask_fraction * area || flow <= 0.0;
      }
    }
    return masked;
  }

  // Loads (or reuses) pair k, deformed by the predictor if there is one.
  void Images(std::size_t k, const GridField* predictor, const cv::Mat& du, const cv::Mat& dv,
              int rows, const cv::Mat** a, const cv::Mat** b) {
    PreparedPair* pair = source_.single();
    if (!pair) {
      const auto start = Clock::now();
      source_.ReadFloat(k, &scratch_.a, &scratch_.b);  // reuses the buffers of the previous pair
      if (scratch_.ia) BufferPool::Instance().Give(scratch_.ia->Release());
      if (scratch_.ib) BufferPool::Instance().Give(scratch_.ib->Release());
      scratch_.ia.reset();
      scratch_.ib.reset();
      seconds_.prepare += SecondsSince(start);
      pair = &scratch_;
    }
    if (!predictor) {
      *a = &pair->a;
      *b = &pair->b;
      return;
    }
    BufferPool& pool = BufferPool::Instance();
    if (!pair->ia) {
      const auto start = Clock::now();
      pair->ia.emplace(pair->a, options_.interpolation, pool.Take(height_, width_));
      pair->ib.emplace(pair->b, options_.interpolation, pool.Take(height_, width_));
      seconds_.prepare += SecondsSince(start);
    }
    if (pair->deformed_a.empty()) pair->deformed_a = pool.Take(height_, width_);
    if (pair->deformed_b.empty()) pair->deformed_b = pool.Take(height_, width_);
    const auto start = Clock::now();
    DeformPair(*pair->ia, *pair->ib, du, dv, 0, rows, &pair->deformed_a, &pair->deformed_b);
    seconds_.deform += SecondsSince(start);
    *a = &pair->deformed_a;
    *b = &pair->deformed_b;
  }

  NodeField Correlate(const Grid& grid, const std::vector<std::uint8_t>& masked,
                      const GridField* predictor, PassReport* report) {
    const int w = grid.window;
    const std::size_t windows = static_cast<std::size_t>(grid.nx) * grid.ny;
    const std::size_t plane_size = static_cast<std::size_t>(w) * w;
    const int rows = (grid.ny - 1) * grid.step + w;
    cv::Mat& du = du_;
    cv::Mat& dv = dv_;
    if (predictor) {
      const auto start = Clock::now();
      if (du.empty()) du = BufferPool::Instance().Take(height_, width_);
      if (dv.empty()) dv = BufferPool::Instance().Take(height_, width_);
      predictor->Densify(width_, height_, &du, &dv);
      seconds_.predictor += SecondsSince(start);
    }
    const std::size_t pair_count = source_.count();
    const bool ensemble = pair_count > 1;
    std::vector<float> planes(ensemble ? windows * plane_size : 0, 0.0f);
    std::vector<int> contributions(windows, 0);
    std::vector<Peak> peaks(windows);
    for (std::size_t k = 0; k < pair_count; ++k) {
      const cv::Mat* a = nullptr;
      const cv::Mat* b = nullptr;
      Images(k, predictor, du, dv, rows, &a, &b);
      source_.ReadAhead((k + 1) % pair_count);
      const auto start = Clock::now();
#pragma omp parallel
      {
        CorrelationWorkspace workspace(w);
        std::vector<float> weights(plane_size);
#pragma omp for schedule(static)
        for (std::size_t q = 0; q < windows; ++q) {
          if (masked[q]) continue;
          const int i = static_cast<int>(q % grid.nx), j = static_cast<int>(q / grid.nx);
          const int x = i * grid.step, y = j * grid.step;
          // Weights: 0 for masked pixels and for pixels the deformation took from outside the
          // images (NaN), which then enter neither window.
          bool partial = false;
          for (int r = 0; r < w; ++r) {
            const float* ra = a->ptr<float>(y + r) + x;
            const float* rb = b->ptr<float>(y + r) + x;
            const float* rm = mask_.empty() ? nullptr : mask_.ptr<float>(y + r) + x;
            float* wa = workspace.window_a() + static_cast<std::size_t>(r) * w;
            float* wb = workspace.window_b() + static_cast<std::size_t>(r) * w;
            float* ww = weights.data() + static_cast<std::size_t>(r) * w;
            partial |= CopyWindowRow(ra, rb, rm, w, wa, wb, ww);
          }
          if (!workspace.Correlate(options_.normalised, partial ? weights.data() : nullptr)) {
            continue;
          }
          ++contributions[q];
          if (ensemble) {
            float* plane = planes.data() + q * plane_size;
            const float* add = workspace.plane();
            for (std::size_t e = 0; e < plane_size; ++e) plane[e] += add[e];
          } else {
            peaks[q] = FindPeak(workspace.plane(), w, options_.subpixel);
          }
        }
      }
      seconds_.correlate += SecondsSince(start);
    }
    const auto start = Clock::now();
    if (ensemble) {
#pragma omp parallel for schedule(static)
      for (std::size_t q = 0; q < windows; ++q) {
        if (contributions[q] > 0) {
          peaks[q] = FindPeak(planes.data() + q * plane_size, w, options_.subpixel);
        }
      }
    }
    NodeField nodes;
    nodes.nx = grid.nx;
    nodes.ny = grid.ny;
    nodes.u.assign(windows, 0.0);
    nodes.v.assign(windows, 0.0);
    nodes.peak_ratio.assign(windows, 0.0f);
    nodes.flag.assign(windows, kValid);
    report->no_texture = 0;
    report->fallback = 0;
    for (std::size_t q = 0; q < windows; ++q) {
      const int i = static_cast<int>(q % grid.nx), j = static_cast<int>(q / grid.nx);
      double pu = 0.0, pv = 0.0;
      if (predictor) predictor->At(grid.x0 + i * grid.step, grid.y0 + j * grid.step, &pu, &pv);
      if (masked[q]) {
        nodes.flag[q] = kInvalid;
        continue;
      }
      const Peak& peak = peaks[q];
      if (contributions[q] == 0 || peak.status == PeakStatus::kNoTexture) {
        // No texture: a candidate for replacement from its neighbours (peak ratio 0 fails the
        // peak-ratio test; without that test it is rejected here).
        ++report->no_texture;
        nodes.u[q] = pu;
        nodes.v[q] = pv;
        nodes.peak_ratio[q] = 0.0f;
        nodes.flag[q] = kReplaced;  // to be replaced by validation
        continue;
      }
      if (peak.status == PeakStatus::kFallback) ++report->fallback;
      nodes.u[q] = pu + peak.dx;
      nodes.v[q] = pv + peak.dy;
      nodes.peak_ratio[q] = static_cast<float>(peak.peak_ratio);
    }
    seconds_.correlate += SecondsSince(start);
    return nodes;
  }

  PairSource source_;
  const PivOptions& options_;
  PivSummary* summary_;
  const ProgressCallback& progress_;
  int width_ = 0, height_ = 0, depth_ = 0;
  cv::Mat mask_;          // float 0/1, empty = everything is flow
  PreparedPair scratch_;  // an ensemble's current pair
  StageSeconds seconds_;
  cv::Mat du_, dv_;  // dense predictor, reused between iterations
};

}  // namespace

std::string PivSummary::BriefReport() const {
  std::string text;
  for (std::size_t p = 0; p < passes.size(); ++p) {
    const PassReport& r = passes[p];
    text += fmt::format(
        "pass {}: {}x{} windows of {} px (step {}), {} iteration(s), last update {:.4f} px, "
        "{} rejected, {} replaced, {} without texture{}\n",
        p + 1, r.nx, r.ny, r.window, r.step, r.iterations, r.last_update_px, r.validation.rejected,
        r.validation.replaced, r.no_texture,
        r.frozen
            ? fmt::format(", {} kept (update within the noise, {:.4f} px)", r.frozen, r.noise_px)
            : "");
  }
  if (search_run) {
    text += fmt::format(
        "initial search: largest displacement {:.1f} px, {:.1f} % beyond a third of the first "
        "window: {}\n",
        search_max_px, 100.0 * search_share,
        search_used ? fmt::format("used as the first pass's predictor ({} level{}, images "
                                  "downsampled {}x)",
                                  search_levels, search_levels > 1 ? "s" : "", 1 << search_levels)
                    : "not needed");
  }
  text += fmt::format(
      "{}; {:.3f} s (search {:.3f}, prepare {:.3f}, predictor {:.3f}, deform {:.3f}, correlate "
      "{:.3f}, "
      "validate {:.3f})\n",
      converged ? "converged" : "stopped at the iteration limit", seconds.Total(), seconds.search,
      seconds.prepare, seconds.predictor, seconds.deform, seconds.correlate, seconds.validate);
  return text;
}

void CheckPairInput(const cv::Mat& a, const std::string& a_name, const cv::Mat& b,
                    const std::string& b_name, const cv::Mat& mask, const std::string& mask_name) {
  for (const auto& [image, name] : {std::pair{&a, &a_name}, std::pair{&b, &b_name}}) {
    if (image->empty()) throw InputError(*name + ": empty image");
    if (image->channels() != 1) {
      throw InputError(*name + ": colour image; PIV needs one grey channel");
    }
    if (image->depth() != CV_8U && image->depth() != CV_16U && image->depth() != CV_32F) {
      throw InputError(*name + ": only 8- or 16-bit unsigned or 32-bit float images are supported");
    }
    if (image->depth() == CV_32F && !cv::checkRange(*image)) {
      throw InputError(*name + ": a float image must be finite (NaN or infinity found)");
    }
  }
  CheckSameGeometry(a, a_name, b, b_name);
  if (!mask.empty()) {
    if (mask.channels() != 1 || (mask.depth() != CV_8U && mask.depth() != CV_16U)) {
      throw InputError(mask_name + ": a mask must be an 8- or 16-bit single-channel image");
    }
    if (mask.size() != a.size()) {
      throw InputError(fmt::format("{}: size {}x{} differs from the images ({}x{})", mask_name,
                                   mask.cols, mask.rows, a.cols, a.rows));
    }
  }
}

PivField ProcessPair(const cv::Mat& a, const cv::Mat& b, const PivOptions& options,
                     const cv::Mat& mask, PivSummary* summary, const ProgressCallback& progress) {
  const PairLoader load = [&](std::size_t, cv::Mat* out_a, cv::Mat* out_b) {
    *out_a = a;
    *out_b = b;
  };
  return Processor(1, load, options, mask, summary, progress).Run();
}

PivField ProcessEnsemble(std::size_t pair_count, const PairLoader& load, const PivOptions& options,
                         const cv::Mat& mask, PivSummary* summary,
                         const ProgressCallback& progress) {
  return Processor(pair_count, load, options, mask, summary, progress).Run();
}

}  // namespace chutelab::piv
