#include "chutelab/piv/correlation.h"

#include <fftw3.h>

#include <algorithm>
#include <cmath>
#include <cstring>
#include <map>
#include <mutex>

#include "chutelab/core/error.h"

namespace chutelab::piv {

// Forward plans for both windows and one inverse plan; executed with the new-array interface on
// each workspace's own (fftwf_malloc-aligned) buffers.
struct CorrelationWorkspace::Plans {
  fftwf_plan forward = nullptr;
  fftwf_plan inverse = nullptr;
  ~Plans() {
    if (forward) fftwf_destroy_plan(forward);
    if (inverse) fftwf_destroy_plan(inverse);
  }
};

namespace {

std::mutex& PlannerMutex() {
  static std::mutex mutex;
  return mutex;
}

// FFTW_ESTIMATE: the planner's choice must not depend on timing, or results would vary from run
// to run in the last bits.
std::shared_ptr<const CorrelationWorkspace::Plans> PlansFor(int size) {
  static std::map<int, std::shared_ptr<const CorrelationWorkspace::Plans>> cache;
  std::lock_guard<std::mutex> lock(PlannerMutex());
  auto it = cache.find(size);
  if (it != cache.end()) return it->second;
  auto plans = std::make_shared<CorrelationWorkspace::Plans>();
  const std::size_t n = static_cast<std::size_t>(size) * size;
  const std::size_t nc = static_cast<std::size_t>(size) * (size / 2 + 1);
  float* real = fftwf_alloc_real(n);
  fftwf_complex* spectrum = fftwf_alloc_complex(nc);
  plans->forward = fftwf_plan_dft_r2c_2d(size, size, real, spectrum, FFTW_ESTIMATE);
  plans->inverse = fftwf_plan_dft_c2r_2d(size, size, spectrum, real, FFTW_ESTIMATE);
  fftwf_free(real);
  fftwf_free(spectrum);
  CHUTELAB_CHECK(plans->forward && plans->inverse, "FFTW plan for window " + std::to_string(size));
  cache.emplace(size, plans);
  return plans;
}

}  // namespace

CorrelationWorkspace::CorrelationWorkspace(int size) : size_(size) {
  CHUTELAB_CHECK(size >= 4, "window size " + std::to_string(size));
  plans_ = PlansFor(size);
  const std::size_t n = static_cast<std::size_t>(size) * size;
  const std::size_t nc = static_cast<std::size_t>(size) * (size / 2 + 1);
  a_ = fftwf_alloc_real(n);
  b_ = fftwf_alloc_real(n);
  plane_ = fftwf_alloc_real(n);
  spectrum_a_ = fftwf_alloc_complex(nc);
  spectrum_b_ = fftwf_alloc_complex(nc);
  std::fill(a_, a_ + n, 0.0f);
  std::fill(b_, b_ + n, 0.0f);
}

CorrelationWorkspace::~CorrelationWorkspace() {
  fftwf_free(a_);
  fftwf_free(b_);
  fftwf_free(plane_);
  fftwf_free(spectrum_a_);
  fftwf_free(spectrum_b_);
}

namespace {

// Sums in kParts interleaved partial sums (vectorised; the order is fixed, so the result does
// not depend on the thread).
constexpr int kParts = 8;

template <class Parts>
double Total(const Parts& part) {
  double total = 0.0;
  for (int l = 0; l < kParts; ++l) total += part[l];
  return total;
}

// Four floats: one SSE register, as the baseline build has (GCC keeps wider generic vectors on
// the stack there). Partial sums 0-3 and 4-7 are two of them.
using Quad = float __attribute__((vector_size(16)));

// Removes the (weighted) mean, zeroes masked pixels; returns the sum of squares left. Element i
// goes to partial sum i % kParts (whole groups of kParts as two Quads, the rest one by one).
double Centre(float* w, std::size_t n, const float* weights) {
  const std::size_t whole = n - n % kParts;
  Quad sum_lo = {}, sum_hi = {}, count_lo = {}, count_hi = {};
  Quad m_lo = Quad{} + 1.0f, m_hi = m_lo, lo, hi;
  for (std::size_t i = 0; i < whole; i += kParts) {
    if (weights) {
      std::memcpy(&m_lo, weights + i, sizeof m_lo);
      std::memcpy(&m_hi, weights + i + 4, sizeof m_hi);
    }
    std::memcpy(&lo, w + i, sizeof lo);
    std::memcpy(&hi, w + i + 4, sizeof hi);
    sum_lo += m_lo * lo;
    sum_hi += m_hi * hi;
    count_lo += m_lo;
    count_hi += m_hi;
  }
  float sum[kParts], count[kParts];
  std::memcpy(sum, &sum_lo, sizeof sum_lo);
  std::memcpy(sum + 4, &sum_hi, sizeof sum_hi);
  std::memcpy(count, &count_lo, sizeof count_lo);
  std::memcpy(count + 4, &count_hi, sizeof count_hi);
  for (std::size_t i = whole; i < n; ++i) {
    const float weight = weights ? weights[i] : 1.0f;
    sum[i - whole] += weight * w[i];
    count[i - whole] += weight;
  }
  const double total_count = Total(count);
  if (total_count <= 0.0) return 0.0;
  const float mean = static_cast<float>(Total(sum) / total_count);
  Quad energy_lo = {}, energy_hi = {};
  for (std::size_t i = 0; i < whole; i += kParts) {
    std::memcpy(&lo, w + i, sizeof lo);
    std::memcpy(&hi, w + i + 4, sizeof hi);
    lo -= mean;
    hi -= mean;
    if (weights) {
      std::memcpy(&m_lo, weights + i, sizeof m_lo);
      std::memcpy(&m_hi, weights + i + 4, sizeof m_hi);
      lo *= m_lo;
      hi *= m_hi;
    }
    std::memcpy(w + i, &lo, sizeof lo);
    std::memcpy(w + i + 4, &hi, sizeof hi);
    energy_lo += lo * lo;
    energy_hi += hi * hi;
  }
  float energy[kParts];
  std::memcpy(energy, &energy_lo, sizeof energy_lo);
  std::memcpy(energy + 4, &energy_hi, sizeof energy_hi);
  for (std::size_t i = whole; i < n; ++i) {
    float centred = w[i] - mean;
    if (weights) centred *= weights[i];
    w[i] = centred;
    energy[i - whole] += centred * centred;
  }
  return Total(energy);
}

// The largest of n >= 1 values (exact in any order, so taken in kParts lanes).
float MaxOf(const float* values, int n) {
  float highest = values[0];
  int k = 0;
  if (n >= kParts) {
    float part[kParts];
    for (int l = 0; l < kParts; ++l) part[l] = values[l];
    for (k = kParts; k + kParts <= n; k += kParts) {
      for (int l = 0; l < kParts; ++l) part[l] = values[k + l] > part[l] ? values[k + l] : part[l];
    }
    for (int l = 0; l < kParts; ++l) highest = part[l] > highest ? part[l] : highest;
  }
  for (; k < n; ++k) highest = values[k] > highest ? values[k] : highest;
  return highest;
}

}  // namespace

bool CorrelationWorkspace::Correlate(bool normalised, const float* weights) {
  const std::size_t n = static_cast<std::size_t>(size_) * size_;
  const double energy_a = Centre(a_, n, weights);
  const double energy_b = Centre(b_, n, weights);
  // Below this the window is flat to float rounding: no texture to correlate.
  const double floor = 1e-6 * static_cast<double>(n);
  if (!(energy_a > floor) || !(energy_b > floor)) return false;
  auto* fa = static_cast<fftwf_complex*>(spectrum_a_);
  auto* fb = static_cast<fftwf_complex*>(spectrum_b_);
  fftwf_execute_dft_r2c(plans_->forward, a_, fa);
  fftwf_execute_dft_r2c(plans_->forward, b_, fb);
  const std::size_t nc = static_cast<std::size_t>(size_) * (size_ / 2 + 1);
  // R(s) = sum_x a(x) b(x + s)  <=>  spectrum conj(A) B. The 1/n of the inverse transform and the
  // optional normalisation are folded into one scale.
  const double scale = normalised ? 1.0 / (static_cast<double>(n) * std::sqrt(energy_a * energy_b))
                                  : 1.0 / (static_cast<double>(n) * static_cast<double>(n));
  const float s = static_cast<float>(scale);
  for (std::size_t k = 0; k < nc; ++k) {
    const float re = fa[k][0] * fb[k][0] + fa[k][1] * fb[k][1];
    const float im = fa[k][0] * fb[k][1] - fa[k][1] * fb[k][0];
    fb[k][0] = re * s;
    fb[k][1] = im * s;
  }
  fftwf_execute_dft_c2r(plans_->inverse, fb, plane_);
  return true;
}

namespace {

// 3-point fits: offset of the extremum from the centre sample, in (-0.5, 0.5) for a true peak.
double GaussianOffset(double left, double centre, double right) {
  const double l = std::log(left), c = std::log(centre), r = std::log(right);
  const double denominator = 2.0 * (l - 2.0 * c + r);
  return denominator < 0.0 ? (l - r) / denominator : 0.0;
}

double ParabolicOffset(double left, double centre, double right) {
  const double denominator = 2.0 * (left - 2.0 * centre + right);
  return denominator < 0.0 ? (left - right) / denominator : 0.0;
}

}  // namespace

Peak FindPeak(const float* plane, int size, Subpixel method) {
  Peak peak;
  const int n = size * size;
  // The first index of the maximum: the maximum, then where it first occurs.
  const float highest = MaxOf(plane, n);
  int best = 0;
  while (best < n - 1 && !(plane[best] == highest)) ++best;
  const int py = best / size, px = best % size;
  auto at = [&](int y, int x) {
    return static_cast<double>(plane[((y + size) % size) * size + (x + size) % size]);
  };
  const double c = at(py, px);
  if (!(c > 0.0) || !std::isfinite(c)) return peak;  // flat plane: no texture
  const double l = at(py, px - 1), r = at(py, px + 1);
  const double u = at(py - 1, px), d = at(py + 1, px);
  double ox = 0.0, oy = 0.0;
  peak.status = PeakStatus::kOk;
  switch (method) {
    case Subpixel::kGaussian:
      if (l > 0.0 && r > 0.0 && u > 0.0 && d > 0.0) {
        ox = GaussianOffset(l, c, r);
        oy = GaussianOffset(u, c, d);
      } else {
        ox = ParabolicOffset(l, c, r);
        oy = ParabolicOffset(u, c, d);
        peak.status = PeakStatus::kFallback;
      }
      break;
    case Subpixel::kParabolic:
      ox = ParabolicOffset(l, c, r);
      oy = ParabolicOffset(u, c, d);
      break;
    case Subpixel::kCentroid: {
      double sum = 0.0, sx = 0.0, sy = 0.0;
      for (int j = -1; j <= 1; ++j) {
        for (int i = -1; i <= 1; ++i) {
          const double value = std::max(0.0, at(py + j, px + i));
          sum += value;
          sx += i * value;
          sy += j * value;
        }
      }
      ox = sx / sum;
      oy = sy / sum;
      break;
    }
  }
  ox = std::clamp(ox, -0.5, 0.5);
  oy = std::clamp(oy, -0.5, 0.5);
  // Circular plane: index k stands for shift k below size/2 and k - size above.
  const int sx = px < size / 2 ? px : px - size;
  const int sy = py < size / 2 ? py : py - size;
  peak.dx = sx + ox;
  peak.dy = sy + oy;
  // The highest value outside the 5x5 neighbourhood of the peak (circular distances).
  float second = 0.0f;
  for (int y = 0; y < size; ++y) {
    int ddy = std::abs(y - py);
    ddy = std::min(ddy, size - ddy);
    const float* row = plane + static_cast<std::size_t>(y) * size;
    if (ddy > 2) {
      const float row_max = MaxOf(row, size);
      second = row_max > second ? row_max : second;
      continue;
    }
    for (int x = 0; x < size; ++x) {
      int ddx = std::abs(x - px);
      ddx = std::min(ddx, size - ddx);
      if (ddx > 2) second = row[x] > second ? row[x] : second;
    }
  }
  peak.peak_ratio = second > c / kMaxPeakRatio ? c / second : kMaxPeakRatio;
  return peak;
}

}  // namespace chutelab::piv
