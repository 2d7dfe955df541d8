#include "chutelab/ptv/detection.h"

#include <fmt/format.h>

#include <emmintrin.h>

#include <algorithm>
#include <cmath>
#include <cstdint>

#include "chutelab/core/error.h"

namespace chutelab::ptv {

bool DetectionOptions::IsValid(std::string* why) const {
  auto fail = [why](const std::string& message) {
    if (why) *why = message;
    return false;
  };
  if (!(threshold > 0)) return fail(fmt::format("threshold = {}: must be > 0", threshold));
  if (min_area_px < 1) return fail(fmt::format("min_area_px = {}: must be >= 1", min_area_px));
  if (max_area_px < min_area_px || max_area_px > 25) {
    return fail(fmt::format("max_area_px = {}: must be in [min_area_px, 25]", max_area_px));
  }
  if (!std::isfinite(background_level)) return fail("background_level: must be finite");
  return true;
}

namespace {

// Signal = counts above background, with the sign of the polarity; never negative.
template <class T, bool kDark, bool kHasBackground>
struct SignalView {
  const cv::Mat& image;
  const cv::Mat& background;
  float level;
  int rows, cols;

  float operator()(int r, int c) const {
    if (r < 0 || c < 0 || r >= rows || c >= cols) return 0.f;
    const float v = static_cast<float>(image.ptr<T>(r)[c]);
    const float b = kHasBackground ? static_cast<float>(background.ptr<T>(r)[c]) : level;
    const float s = kDark ? b - v : v - b;
    return s > 0.f ? s : 0.f;
  }
};

// Offset of the vertex of the parabola through ln(a), ln(b), ln(c) at -1, 0, 1: the exact centre of
// a sampled Gaussian. Falls back to the three-point centroid when a value is not positive.
inline float GaussianOffset(float a, float b, float c) {
  if (a > 0.f && b > 0.f && c > 0.f) {
    const float la = std::log(a), lb = std::log(b), lc = std::log(c);
    const float den = la - 2.f * lb + lc;
    if (den < 0.f) {
      const float d = 0.5f * (la - lc) / den;
      if (std::abs(d) < 1.f) return d;
    }
  }
  const float sum = a + b + c;
  return sum > 0.f ? (c - a) / sum : 0.f;
}

template <class T, bool kDark, bool kHasBackground>
void DetectImpl(const cv::Mat& image, const cv::Mat& background, const cv::Mat& mask,
                const DetectionOptions& options, std::vector<Particle2D>* found) {
  const int rows = image.rows, cols = image.cols;
  const SignalView<T, kDark, kHasBackground> s{
      image, background, static_cast<float>(options.background_level), rows, cols};
  const float threshold = static_cast<float>(options.threshold);
  const int border = options.reject_border_peaks ? 1 : 0;
  // Conservative 8-bit constants for the block skip: a block is skipped only if no pixel's
  // signal exceeds floor(threshold) (so none exceeds threshold).
  // The constant level is rounded towards a larger signal (down for bright, up for dark).
  const double level =
      kDark ? std::ceil(options.background_level) : std::floor(options.background_level);
  const bool simd = kHasBackground || (level >= 0 && level <= 255);
  const int level_int = std::clamp(static_cast<int>(level), 0, 255);
  const int thr_int = std::clamp(static_cast<int>(std::floor(threshold)), 0, 255);
  [[maybe_unused]] const __m128i level16 = _mm_set1_epi8(static_cast<char>(level_int));
  [[maybe_unused]] const __m128i threshold16 = _mm_set1_epi8(static_cast<char>(thr_int));
  for (int r = border; r < rows - border; ++r) {
    const T* row = image.ptr<T>(r);
    const T* brow = kHasBackground ? background.ptr<T>(r) : nullptr;
    const std::uint8_t* mrow = mask.empty() ? nullptr : mask.ptr<std::uint8_t>(r);
    for (int c = border; c < cols - border; ++c) {
      if constexpr (std::is_same_v<T, std::uint8_t>) {
        // Skip 16 pixels at a time when none exceeds the threshold (SSE2, saturating).
        if (simd && ((c & 15) == 0 || c == border)) {
          while (c + 16 <= cols - border) {
            const __m128i v16 = _mm_loadu_si128(reinterpret_cast<const __m128i*>(row + c));
            const __m128i b16 = kHasBackground
                                    ? _mm_loadu_si128(reinterpret_cast<const __m128i*>(brow + c))
                                    : level16;
            const __m128i diff = kDark ? _mm_subs_epu8(b16, v16) : _mm_subs_epu8(v16, b16);
            const __m128i over = _mm_subs_epu8(diff, threshold16);
            if (_mm_movemask_epi8(_mm_cmpeq_epi8(over, _mm_setzero_si128())) != 0xFFFF) break;
            c += 16;
          }
          if (c >= cols - border) break;
        }
      }
      const float v = static_cast<float>(row[c]);
      const float b = kHasBackground ? static_cast<float>(brow[c])
                                     : static_cast<float>(options.background_level);
      const float centre = kDark ? b - v : v - b;
      if (centre <= threshold) continue;
      if (mrow && mrow[c] == 0) continue;
      // Local maximum; ties on a plateau go to the first pixel in raster order.
      const float n00 = s(r - 1, c - 1), n01 = s(r - 1, c), n02 = s(r - 1, c + 1);
      const float n10 = s(r, c - 1), n12 = s(r, c + 1);
      const float n20 = s(r + 1, c - 1), n21 = s(r + 1, c), n22 = s(r + 1, c + 1);
      if (!(centre > n00 && centre > n01 && centre > n02 && centre > n10 && centre >= n12 &&
            centre >= n20 && centre >= n21 && centre >= n22)) {
        continue;
      }
      int area = 0;
      for (int dr = -2; dr <= 2; ++dr) {
        for (int dc = -2; dc <= 2; ++dc) area += s(r + dr, c + dc) > threshold ? 1 : 0;
      }
      if (area < options.min_area_px || area > options.max_area_px) continue;

      Particle2D p;
      p.peak = centre;
      p.intensity = centre + n00 + n01 + n02 + n10 + n12 + n20 + n21 + n22;
      p.area_px = area;
      float dx = 0.f, dy = 0.f;
      switch (options.subpixel) {
        case Subpixel::kGaussian3:
          dx = GaussianOffset(n10, centre, n12);
          dy = GaussianOffset(n01, centre, n21);
          break;
        case Subpixel::kCentroid3:
          dx = (n02 + n12 + n22 - n00 - n10 - n20) / p.intensity;
          dy = (n20 + n21 + n22 - n00 - n01 - n02) / p.intensity;
          break;
        case Subpixel::kCentroid5: {
          float sum = 0.f, sx = 0.f, sy = 0.f;
          for (int dr = -2; dr <= 2; ++dr) {
            for (int dc = -2; dc <= 2; ++dc) {
              const float w = s(r + dr, c + dc);
              sum += w;
              sx += w * static_cast<float>(dc);
              sy += w * static_cast<float>(dr);
            }
          }
          dx = sx / sum;
          dy = sy / sum;
          break;
        }
      }
      p.x = static_cast<float>(c) + dx;
      p.y = static_cast<float>(r) + dy;
      found->push_back(p);
    }
  }
}

template <class T>
void Dispatch(const cv::Mat& image, const cv::Mat& background, const cv::Mat& mask,
              const DetectionOptions& options, std::vector<Particle2D>* found) {
  const bool dark = options.polarity == Polarity::kDark;
  const bool has_bg = !background.empty();
  if (dark && has_bg) DetectImpl<T, true, true>(image, background, mask, options, found);
  if (dark && !has_bg) DetectImpl<T, true, false>(image, background, mask, options, found);
  if (!dark && has_bg) DetectImpl<T, false, true>(image, background, mask, options, found);
  if (!dark && !has_bg) DetectImpl<T, false, false>(image, background, mask, options, found);
}

}  // namespace

void DetectParticles(const cv::Mat& image, const DetectionOptions& options,
                     const cv::Mat& background, const cv::Mat& mask,
                     std::vector<Particle2D>* found) {
  std::string why;
  if (!options.IsValid(&why)) throw InputError("ptv.detection." + why);
  if (image.empty()) throw InputError("particle detection: empty image");
  if (image.type() != CV_8UC1 && image.type() != CV_16UC1) {
    throw InputError("particle detection: image must be 8- or 16-bit single channel");
  }
  if (!background.empty() &&
      (background.size() != image.size() || background.type() != image.type())) {
    throw InputError(fmt::format(
        "particle detection: background {}x{} does not match the image {}x{} (size and type)",
        background.cols, background.rows, image.cols, image.rows));
  }
  if (!mask.empty() && (mask.size() != image.size() || mask.type() != CV_8UC1)) {
    throw InputError(
        fmt::format("particle detection: ROI mask {}x{} must be 8-bit and match the image {}x{}",
                    mask.cols, mask.rows, image.cols, image.rows));
  }
  found->clear();
  if (image.depth() == CV_8U) {
    Dispatch<std::uint8_t>(image, background, mask, options, found);
  } else {
    Dispatch<std::uint16_t>(image, background, mask, options, found);
  }
}

std::vector<Particle2D> DetectParticles(const cv::Mat& image, const DetectionOptions& options,
                                        const cv::Mat& background, const cv::Mat& mask) {
  std::vector<Particle2D> found;
  DetectParticles(image, options, background, mask, &found);
  return found;
}

float SignalAt(const cv::Mat& image, const cv::Mat& background, const DetectionOptions& options,
               double x, double y) {
  const int c = static_cast<int>(std::lround(x)), r = static_cast<int>(std::lround(y));
  if (r < 0 || c < 0 || r >= image.rows || c >= image.cols) return 0.f;
  auto at = [r, c](const cv::Mat& m) {
    return m.depth() == CV_8U ? static_cast<float>(m.ptr<std::uint8_t>(r)[c])
                              : static_cast<float>(m.ptr<std::uint16_t>(r)[c]);
  };
  const float v = at(image);
  const float b =
      background.empty() ? static_cast<float>(options.background_level) : at(background);
  const float s = options.polarity == Polarity::kDark ? b - v : v - b;
  return s > 0.f ? s : 0.f;
}

cv::Mat EstimateBackground(const std::vector<cv::Mat>& frames, BackgroundMethod method,
                           Polarity polarity) {
  if (method == BackgroundMethod::kNone) return {};
  if (frames.empty()) throw InputError("background estimate: no frames");
  for (std::size_t i = 1; i < frames.size(); ++i) {
    if (frames[i].size() != frames[0].size() || frames[i].type() != frames[0].type()) {
      throw InputError(fmt::format("background estimate: frame {} differs in size or type", i));
    }
  }
  cv::Mat result = frames[0].clone();
  if (method == BackgroundMethod::kMinimum) {
    for (std::size_t i = 1; i < frames.size(); ++i) {
      if (polarity == Polarity::kBright) {
        cv::min(result, frames[i], result);
      } else {
        cv::max(result, frames[i], result);
      }
    }
    return result;
  }
  // Median per pixel: copy the stack column, nth_element.
  const std::size_t n = frames.size();
  std::vector<float> column(n);
  const int rows = result.rows, cols = result.cols;
  for (int r = 0; r < rows; ++r) {
    for (int c = 0; c < cols; ++c) {
      for (std::size_t i = 0; i < n; ++i) {
        column[i] = frames[i].depth() == CV_8U
                        ? static_cast<float>(frames[i].ptr<std::uint8_t>(r)[c])
                        : static_cast<float>(frames[i].ptr<std::uint16_t>(r)[c]);
      }
      std::nth_element(column.begin(), column.begin() + n / 2, column.end());
      const float m = column[n / 2];
      if (result.depth() == CV_8U) {
        result.ptr<std::uint8_t>(r)[c] = static_cast<std::uint8_t>(m);
      } else {
        result.ptr<std::uint16_t>(r)[c] = static_cast<std::uint16_t>(m);
      }
    }
  }
  return result;
}

}  // namespace chutelab::ptv
