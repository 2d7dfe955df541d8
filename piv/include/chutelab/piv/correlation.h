// FFT cross-correlation of interrogation windows (FFTW, single precision) and the sub-pixel
// peak fit.
//
// Plans are made once per window size (under a lock: FFTW's planner is not thread-safe) and
// shared; each thread correlates with its own CorrelationWorkspace, so any number of threads may
// correlate at once, and a window's result never depends on which thread computed it.
#pragma once

#include <cstdint>
#include <memory>
#include <string>

#include "chutelab/core/config.h"

namespace chutelab::piv {

enum class Subpixel { kGaussian, kParabolic, kCentroid };
inline constexpr EnumNames<Subpixel, 3> kSubpixelNames{{{"gaussian", Subpixel::kGaussian},
                                                        {"parabolic", Subpixel::kParabolic},
                                                        {"centroid", Subpixel::kCentroid}}};

// How a peak was located.
enum class PeakStatus : std::uint8_t {
  kOk,         // sub-pixel fit as asked
  kFallback,   // Gaussian fit impossible (a value <= 0): 3-point parabolic fit used instead
  kNoTexture,  // a window has no contrast (uniform, black or saturated): no peak
};

struct Peak {
  double dx = 0.0, dy = 0.0;  // displacement of window b relative to window a, px
  double peak_ratio = 0.0;    // highest to second-highest peak (capped at kMaxPeakRatio)
  PeakStatus status = PeakStatus::kNoTexture;
};
inline constexpr double kMaxPeakRatio = 1000.0;

// A square window of `size` px; buffers belong to one thread.
class CorrelationWorkspace {
 public:
  explicit CorrelationWorkspace(int size);
  ~CorrelationWorkspace();
  CorrelationWorkspace(const CorrelationWorkspace&) = delete;
  CorrelationWorkspace& operator=(const CorrelationWorkspace&) = delete;

  int size() const { return size_; }
  // Row-major size x size inputs; fill them, then call Correlate.
  float* window_a() { return a_; }
  float* window_b() { return b_; }
  // Optional weights (1 = flow, 0 = masked pixel); nullptr = every pixel counts.
  // Correlates window_a with window_b: means removed (over weighted pixels), masked pixels zeroed,
  // circular FFT correlation. If `normalised`, the plane is divided by n * std_a * std_b so the
  // peak is a correlation coefficient. Returns false when a window has no contrast.
  bool Correlate(bool normalised, const float* weights = nullptr);
  // The correlation plane of the last Correlate: size x size, zero shift at index 0 (circular).
  const float* plane() const { return plane_; }

  struct Plans;  // FFTW plans shared by every workspace of this size

 private:
  int size_;
  std::shared_ptr<const Plans> plans_;
  float* a_ = nullptr;
  float* b_ = nullptr;
  float* plane_ = nullptr;
  void* spectrum_a_ = nullptr;  // fftwf_complex*
  void* spectrum_b_ = nullptr;
};

// Locates the highest peak of a circular correlation plane (zero shift at index 0) with a 3-point
// fit per axis: Gaussian (falls back to parabolic when a value is <= 0), parabolic, or a 3x3
// centroid. The peak ratio compares the highest value to the highest one outside the 5x5
// neighbourhood of the peak.
Peak FindPeak(const float* plane, int size, Subpixel method);

}  // namespace chutelab::piv
