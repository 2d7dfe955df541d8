#include "chutelab/ptv/beads.h"

#include <fmt/format.h>

#include <Eigen/Eigenvalues>
#include <Eigen/LU>
#include <algorithm>
#include <array>
#include <cmath>
#include <ctime>
#include <numeric>
#include <opencv2/imgproc.hpp>
#if defined(__SSE2__)
#include <emmintrin.h>
#endif

#include "chutelab/core/error.h"

namespace chutelab::ptv {
namespace {

constexpr double kDegree = M_PI / 180;

// The calling thread's CPU time (s): stage times that other threads' work does not inflate.
double ThreadCpuSeconds() {
  timespec t{};
  clock_gettime(CLOCK_THREAD_CPUTIME_ID, &t);
  return static_cast<double>(t.tv_sec) + 1e-9 * static_cast<double>(t.tv_nsec);
}

double Median(std::vector<double> values) {
  if (values.empty()) return 0;
  const auto middle = values.begin() + static_cast<std::ptrdiff_t>(values.size() / 2);
  std::nth_element(values.begin(), middle, values.end());
  return *middle;
}

// Median and 1.4826 x the median absolute deviation: a Gaussian's sigma, robust to outliers.
std::pair<double, double> MedianAndSigma(std::vector<double> values) {
  const double median = Median(values);
  for (double& v : values) v = std::abs(v - median);
  return {median, 1.4826 * Median(std::move(values))};
}

double FullScale(const cv::Mat& image) { return image.depth() == CV_16U ? 65535.0 : 255.0; }

// The colours the tracer signal must not see, as orthonormal vectors: the bulk colour, and white
// (highlights, a grey wall) unless the bulk is within 8 degrees of it. A near-grey bulk leaves
// white alone: the plane of two nearly equal colours points anywhere, and could take most of the
// tracer's colour with it (clear glass is 1-2 degrees off white).
std::vector<Eigen::Vector3d> NeutralPlane(const Eigen::Vector3d& bulk) {
  const Eigen::Vector3d white = Eigen::Vector3d::Constant(1 / std::sqrt(3.0));
  std::vector<Eigen::Vector3d> basis{bulk};
  const Eigen::Vector3d rest = white - white.dot(bulk) * bulk;
  if (rest.norm() > std::sin(8 * kDegree)) basis.push_back(rest.normalized());
  return basis;
}

Eigen::Vector3d OffPlane(const Eigen::Vector3d& colour, const std::vector<Eigen::Vector3d>& plane) {
  Eigen::Vector3d off = colour;
  for (const Eigen::Vector3d& e : plane) off -= colour.dot(e) * e;
  return off;
}

void Finish(BeadColours* colours) {
  const std::vector<Eigen::Vector3d> plane = NeutralPlane(colours->bulk);
  const Eigen::Vector3d off = OffPlane(colours->tracer, plane);
  if (off.norm() < std::sin(0.5 * kDegree)) {
    throw InputError(
        fmt::format("tracer colour {} is within half a degree of the bulk colour (or of white); "
                    "the tracers cannot be told apart by colour",
                    colours->Describe()));
  }
  colours->axis = off.normalized();
  colours->contrast = colours->axis.dot(colours->tracer);
  const Eigen::Vector3d bulk_off =
      colours->bulk - colours->bulk.dot(colours->tracer) * colours->tracer;
  colours->bulk_axis = bulk_off.normalized();
  colours->bulk_contrast = colours->bulk_axis.dot(colours->bulk);
}

}  // namespace

std::string BeadColours::Describe() const {
  // RGB as a user writes it, BGR inside.
  std::string line = fmt::format(
      "bulk rgb ({:.3f}, {:.3f}, {:.3f}), tracer rgb ({:.3f}, {:.3f}, {:.3f}), contrast {:.3f} "
      "({:.1f} deg off bulk and white)",
      bulk.z(), bulk.y(), bulk.x(), tracer.z(), tracer.y(), tracer.x(), contrast,
      std::asin(std::clamp(contrast, 0.0, 1.0)) / kDegree);
  if (pixels_fitted > 0) {
    line += fmt::format(", tracers {:.1f} % of {} coloured pixels", 100 * tracer_pixel_share,
                        pixels_fitted);
  }
  return line;
}

bool BeadColourOptions::IsValid(std::string* why) const {
  if (!(min_brightness >= 0 && min_brightness < 1)) {
    *why = "min_brightness must be in [0, 1)";
    return false;
  }
  if (!(min_angle_deg > 0 && min_angle_deg < 45)) {
    *why = "min_angle_deg must be in (0, 45)";
    return false;
  }
  return true;
}

BeadColours BeadColoursFromRgb(const Eigen::Vector3d& bulk_rgb, const Eigen::Vector3d& tracer_rgb) {
  if (!(bulk_rgb.minCoeff() >= 0 && tracer_rgb.minCoeff() >= 0 && bulk_rgb.norm() > 0 &&
        tracer_rgb.norm() > 0)) {
    throw InputError("bead colours must be non-negative RGB triplets, not black");
  }
  BeadColours colours;
  colours.bulk = Eigen::Vector3d(bulk_rgb.z(), bulk_rgb.y(), bulk_rgb.x()).normalized();
  colours.tracer = Eigen::Vector3d(tracer_rgb.z(), tracer_rgb.y(), tracer_rgb.x()).normalized();
  Finish(&colours);
  return colours;
}

BeadColours FitBeadColours(std::span<const cv::Mat> frames, const BeadColourOptions& options) {
  std::string why;
  if (!options.IsValid(&why)) throw InputError("bead colours: " + why);
  if (frames.empty()) throw InputError("bead colours: no frames");
  // Unit colours of the pixels bright enough to carry one, at most ~4e5 of them.
  std::vector<Eigen::Vector3d> colours;
  std::size_t total = 0;
  for (const cv::Mat& frame : frames) {
    if (frame.channels() != 3 || (frame.depth() != CV_8U && frame.depth() != CV_16U)) {
      throw InputError("bead colours: the frames must be 8- or 16-bit colour images");
    }
    total += frame.total();
  }
  const std::size_t stride = std::max<std::size_t>(1, total / 400000);
  std::size_t index = 0;
  for (const cv::Mat& frame : frames) {
    cv::Mat bgr;
    frame.convertTo(bgr, CV_64FC3, 1.0 / FullScale(frame));
    for (int row = 0; row < bgr.rows; ++row) {
      const auto* pixel = bgr.ptr<cv::Vec3d>(row);
      for (int col = 0; col < bgr.cols; ++col, ++index) {
        if (index % stride != 0) continue;
        const Eigen::Vector3d c(pixel[col][0], pixel[col][1], pixel[col][2]);
        if (c.sum() / 3 < options.min_brightness) continue;
        colours.push_back(c.normalized());
      }
    }
  }
  if (colours.size() < 100) {
    throw InputError(fmt::format(
        "bead colours: only {} pixels are brighter than min_brightness {} of full scale",
        colours.size(), options.min_brightness));
  }
  BeadColours fit;
  fit.pixels_fitted = static_cast<std::int64_t>(colours.size());
  // The bulk: the dominant colour, the per-channel median.
  for (int ch = 0; ch < 3; ++ch) {
    std::vector<double> channel(colours.size());
    for (std::size_t i = 0; i < colours.size(); ++i) channel[i] = colours[i][ch];
    fit.bulk[ch] = Median(std::move(channel));
  }
  fit.bulk.normalize();
  const std::vector<Eigen::Vector3d> plane = NeutralPlane(fit.bulk);
  std::vector<Eigen::Vector3d> off(colours.size());
  std::vector<double> distance(colours.size());
  for (std::size_t i = 0; i < colours.size(); ++i) {
    off[i] = OffPlane(colours[i], plane);
    distance[i] = off[i].norm();
  }
  const auto [median, sigma] = MedianAndSigma(distance);
  const double threshold = std::max(std::sin(options.min_angle_deg * kDegree), median + 6 * sigma);
  // The off-plane direction the far pixels share (their principal axis), signed toward them.
  Eigen::Matrix3d scatter = Eigen::Matrix3d::Zero();
  Eigen::Vector3d sum = Eigen::Vector3d::Zero();
  int far = 0;
  for (std::size_t i = 0; i < colours.size(); ++i) {
    if (distance[i] <= threshold) continue;
    scatter += off[i] * off[i].transpose();
    sum += off[i];
    ++far;
  }
  if (far < 20) {
    throw InputError(fmt::format(
        "bead colours: no second colour in the frames (bulk rgb ({:.3f}, {:.3f}, {:.3f}); {} of "
        "{} pixels lie {:.1f} deg or more off it); give the colours instead",
        fit.bulk.z(), fit.bulk.y(), fit.bulk.x(), far, colours.size(),
        std::asin(std::min(threshold, 1.0)) / kDegree));
  }
  const Eigen::SelfAdjointEigenSolver<Eigen::Matrix3d> eigen(scatter);
  Eigen::Vector3d direction = eigen.eigenvectors().col(2);
  if (direction.dot(sum) < 0) direction = -direction;
  std::vector<double> beyond;
  for (std::size_t i = 0; i < colours.size(); ++i) {
    const double along = off[i].dot(direction);
    if (along > threshold) beyond.push_back(along);
  }
  const int tracers = static_cast<int>(beyond.size());
  // The tracer's own colour: its most saturated half (the rest mixes with neighbours at the
  // outline and with white in the highlights).
  const double saturated = Median(beyond);
  Eigen::Vector3d tracer = Eigen::Vector3d::Zero();
  for (std::size_t i = 0; i < colours.size(); ++i) {
    if (off[i].dot(direction) >= saturated) tracer += colours[i];
  }
  fit.tracer = tracer.normalized();
  fit.tracer_pixel_share = static_cast<double>(tracers) / static_cast<double>(colours.size());
  // Noise alone puts a few pixels past the threshold in scattered directions: a second colour
  // needs a share of the pixels (a tenth of a percent: one 6 px tracer in a megapixel) and must
  // itself lie past the threshold.
  const double tracer_off = OffPlane(fit.tracer, plane).norm();
  if (static_cast<std::size_t>(tracers) < std::max<std::size_t>(50, colours.size() / 1000) ||
      tracer_off <= threshold) {
    throw InputError(fmt::format(
        "bead colours: no second colour in the frames (bulk rgb ({:.3f}, {:.3f}, {:.3f}); {} of "
        "{} coloured pixels lie {:.1f} deg or more off it, their mean {:.1f} deg); give the "
        "colours instead",
        fit.bulk.z(), fit.bulk.y(), fit.bulk.x(), tracers, colours.size(),
        std::asin(std::min(threshold, 1.0)) / kDegree,
        std::asin(std::min(tracer_off, 1.0)) / kDegree));
  }
  Finish(&fit);
  return fit;
}

namespace {

// The 8-bit tracer signal by a table per channel (a third of the time of converting to float and
// transforming): a pixel's signal is table[0][b] + table[1][g] + table[2][r].
using SignalTables = std::array<std::array<float, 256>, 3>;
SignalTables SignalTablesOf(const BeadColours& colours) {
  SignalTables table;
  for (int c = 0; c < 3; ++c) {
    for (int v = 0; v < 256; ++v) table[c][v] = static_cast<float>(colours.axis[c] * v);
  }
  return table;
}
void SignalRow(const SignalTables& table, const std::uint8_t* in, int cols, float* out) {
  for (int col = 0; col < cols; ++col, in += 3) {
    out[col] = table[0][in[0]] + table[1][in[1]] + table[2][in[2]];
  }
}

}  // namespace

cv::Mat TracerSignal(const cv::Mat& bgr, const BeadColours& colours) {
  if (bgr.channels() != 3 || (bgr.depth() != CV_8U && bgr.depth() != CV_16U)) {
    throw InputError("tracer signal: an 8- or 16-bit colour image is needed");
  }
  const Eigen::Vector3d& w = colours.axis;
  cv::Mat signal;
  if (bgr.depth() == CV_16U) {
    const cv::Matx13f weights(static_cast<float>(w.x()), static_cast<float>(w.y()),
                              static_cast<float>(w.z()));
    cv::Mat as_float;
    bgr.convertTo(as_float, CV_32FC3);
    cv::transform(as_float, signal, weights);
    return signal;
  }
  const SignalTables table = SignalTablesOf(colours);
  signal.create(bgr.size(), CV_32F);
  for (int row = 0; row < bgr.rows; ++row) {
    SignalRow(table, bgr.ptr<std::uint8_t>(row), bgr.cols, signal.ptr<float>(row));
  }
  return signal;
}

// ---------------------------------------------------------------------------------------------
// Tracer images

bool BeadDetectionOptions::IsValid(std::string* why) const {
  auto fail = [&](const std::string& message) {
    *why = message;
    return false;
  };
  if (!(edge_snr > 0) || !(blob_snr > 0)) return fail("edge_snr and blob_snr must be > 0");
  if (min_radius_px < 0 || max_radius_px < 0 ||
      (max_radius_px > 0 && max_radius_px < min_radius_px)) {
    return fail("min_radius_px <= max_radius_px, both >= 0 (0: from the frame)");
  }
  if (!(min_arc_share > 0 && min_arc_share <= 1)) return fail("min_arc_share must be in (0, 1]");
  if (!(inlier_px > 0)) return fail("inlier_px must be > 0");
  return true;
}

namespace {

struct EdgePoint {
  Eigen::Vector2d at;
  Eigen::Vector2d uphill;  // unit gradient: toward the brighter (tracer) side
};

// The four pixels around (x, y), clamped into the image, and the weights between them.
struct Corners {
  int x0, y0, x1, y1;
  double fx, fy;
  // `value(row, col)` returns a double or an Eigen vector (evaluated here, not an expression).
  template <class Value>
  auto Blend(const Value& value) const -> decltype(value(0, 0)) {
    const decltype(value(0, 0)) top = (1 - fx) * value(y0, x0) + fx * value(y0, x1);
    const decltype(value(0, 0)) bottom = (1 - fx) * value(y1, x0) + fx * value(y1, x1);
    return (1 - fy) * top + fy * bottom;
  }
};
Corners CornersOf(const cv::Mat& image, double x, double y) {
  x = std::clamp(x, 0.0, image.cols - 1.0);
  y = std::clamp(y, 0.0, image.rows - 1.0);
  Corners c;
  c.x0 = std::min(static_cast<int>(x), std::max(0, image.cols - 2));
  c.y0 = std::min(static_cast<int>(y), std::max(0, image.rows - 2));
  c.x1 = std::min(c.x0 + 1, image.cols - 1);
  c.y1 = std::min(c.y0 + 1, image.rows - 1);
  c.fx = x - c.x0;
  c.fy = y - c.y0;
  return c;
}

float Bilinear(const cv::Mat& image, double x, double y) {
  if (x >= 0 && y >= 0 && x < image.cols - 1 && y < image.rows - 1) {  // inside: no clamping
    const int x0 = static_cast<int>(x), y0 = static_cast<int>(y);
    const double fx = x - x0, fy = y - y0;
    const float* top = image.ptr<float>(y0) + x0;
    const float* bottom = image.ptr<float>(y0 + 1) + x0;
    return static_cast<float>((1 - fy) * ((1 - fx) * top[0] + fx * top[1]) +
                              fy * ((1 - fx) * bottom[0] + fx * bottom[1]));
  }
  return static_cast<float>(CornersOf(image, x, y).Blend([&](int row, int col) {
    return static_cast<double>(image.at<float>(row, col));
  }));
}

// A lit sphere darkens steeply toward its limb: the surface turns away from the light as
// sqrt(depth inside the outline), so the pixel the outline halves is darker than half the pixels
// inside it, and a threshold at half of them, or the gradient's maximum, lands up to 0.7 px
// inside the outline. Inside, a pixel centred `d` px in from the outline reads A + b m(d), m the
// pixel's mean of sqrt(depth); two samples inside (at 1 and 2 px) give A and b, hence what the
// halved pixel reads, 0.5 background + 0.5 A + b (2/3) 0.5^1.5, and the outline is where the
// profile along the gradient crosses that. Started at the gradient's maximum `at`, twice.
// The signal at from + t[k] uphill for k < count (Bilinear's values as doubles); two samples at
// a time (SSE2, Bilinear's operations in its order) where both lie inside the image.
void Profile(const cv::Mat& signal, const Eigen::Vector2d& from, const Eigen::Vector2d& uphill,
             const double* t, int count, double* out) {
  int k = 0;
#if defined(__SSE2__)
  const __m128d ex = _mm_set1_pd(from.x()), ey = _mm_set1_pd(from.y());
  const __m128d ux = _mm_set1_pd(uphill.x()), uy = _mm_set1_pd(uphill.y());
  const __m128d zero = _mm_setzero_pd(), one = _mm_set1_pd(1.0);
  const __m128d x_end = _mm_set1_pd(signal.cols - 1), y_end = _mm_set1_pd(signal.rows - 1);
  for (; k + 2 <= count; k += 2) {
    const __m128d step = _mm_loadu_pd(t + k);
    const __m128d x = _mm_add_pd(ex, _mm_mul_pd(step, ux));
    const __m128d y = _mm_add_pd(ey, _mm_mul_pd(step, uy));
    const __m128d inside = _mm_and_pd(_mm_and_pd(_mm_cmpge_pd(x, zero), _mm_cmpge_pd(y, zero)),
                                      _mm_and_pd(_mm_cmplt_pd(x, x_end), _mm_cmplt_pd(y, y_end)));
    if (_mm_movemask_pd(inside) != 3) {
      out[k] = Bilinear(signal, from.x() + t[k] * uphill.x(), from.y() + t[k] * uphill.y());
      out[k + 1] =
          Bilinear(signal, from.x() + t[k + 1] * uphill.x(), from.y() + t[k + 1] * uphill.y());
      continue;
    }
    const __m128i x0 = _mm_cvttpd_epi32(x), y0 = _mm_cvttpd_epi32(y);
    const __m128d fx = _mm_sub_pd(x, _mm_cvtepi32_pd(x0)), fy = _mm_sub_pd(y, _mm_cvtepi32_pd(y0));
    const int xa = _mm_cvtsi128_si32(x0), xb = _mm_cvtsi128_si32(_mm_shuffle_epi32(x0, 1));
    const int ya = _mm_cvtsi128_si32(y0), yb = _mm_cvtsi128_si32(_mm_shuffle_epi32(y0, 1));
    const float* top_a = signal.ptr<float>(ya) + xa;
    const float* bottom_a = signal.ptr<float>(ya + 1) + xa;
    const float* top_b = signal.ptr<float>(yb) + xb;
    const float* bottom_b = signal.ptr<float>(yb + 1) + xb;
    const __m128d t0 = _mm_set_pd(top_b[0], top_a[0]), t1 = _mm_set_pd(top_b[1], top_a[1]);
    const __m128d b0 = _mm_set_pd(bottom_b[0], bottom_a[0]);
    const __m128d b1 = _mm_set_pd(bottom_b[1], bottom_a[1]);
    const __m128d gx = _mm_sub_pd(one, fx), gy = _mm_sub_pd(one, fy);
    const __m128d top = _mm_add_pd(_mm_mul_pd(gx, t0), _mm_mul_pd(fx, t1));
    const __m128d bottom = _mm_add_pd(_mm_mul_pd(gx, b0), _mm_mul_pd(fx, b1));
    const __m128d value = _mm_add_pd(_mm_mul_pd(gy, top), _mm_mul_pd(fy, bottom));
    _mm_storeu_pd(out + k, _mm_cvtps_pd(_mm_cvtpd_ps(value)));  // as a float, as Bilinear gives
  }
#endif
  for (; k < count; ++k) {
    out[k] = Bilinear(signal, from.x() + t[k] * uphill.x(), from.y() + t[k] * uphill.y());
  }
}

// A lit sphere darkens steeply toward its limb: the surface turns away from the light as
// sqrt(depth inside the outline), so the pixel the outline halves is darker than half the pixels
// inside it, and a threshold at half of them, or the gradient's maximum, lands up to 0.7 px
// inside the outline. Inside, a pixel centred `d` px in from the outline reads A + b m(d), m the
// pixel's mean of sqrt(depth); two samples inside (at 1 and 2 px) give A and b, hence what the
// halved pixel reads, 0.5 background + 0.5 A + b (2/3) 0.5^1.5, and the outline is where the
// profile along the gradient crosses that. Started at the gradient's maximum `at`, twice.
Eigen::Vector2d OutlineCrossing(const cv::Mat& signal, const Eigen::Vector2d& at,
                                const Eigen::Vector2d& uphill) {
  auto power = [](double x) { return x * std::sqrt(x); };  // x^1.5
  static const double m1 = (2.0 / 3.0) * (power(1.5) - power(0.5));
  static const double m2 = (2.0 / 3.0) * (power(2.5) - power(1.5));
  static const double m_half = (2.0 / 3.0) * power(0.5);
  // The samples along the gradient: inside at 1 and 2 px, outside at -1.5, then the steps of the
  // crossing search, over [-1.5, 1] (first pass) and [-0.5, 0.5] (second).
  static constexpr std::array<double, 14> kFirst = {1,    2,     -1.5, -1.5, -1.25, -1,   -0.75,
                                                    -0.5, -0.25, 0,    0.25, 0.5,   0.75, 1};
  static constexpr std::array<double, 8> kSecond = {1, 2, -1.5, -0.5, -0.25, 0, 0.25, 0.5};
  std::array<double, 14> samples;
  Eigen::Vector2d edge = at;
  for (int pass = 0; pass < 2; ++pass) {
    const double* t = pass == 0 ? kFirst.data() : kSecond.data();
    const int count = pass == 0 ? 14 : 8;
    Profile(signal, edge, uphill, t, count, samples.data());
    const double s1 = samples[0], s2 = samples[1], outside = samples[2];
    const double b = std::max(0.0, (s2 - s1) / (m2 - m1));
    const double limb = s1 - b * m1;
    const double level = 0.5 * outside + 0.5 * limb + b * m_half;
    // The crossing nearest the start, in 0.25 px steps (the profile is nearly linear within a
    // step), then within half a pixel of the first answer.
    double best = 0, best_distance = 1e9;
    double previous = samples[3] - level;
    for (int k = 4; k < count; ++k) {
      const double current = samples[static_cast<std::size_t>(k)] - level;
      if ((previous <= 0 && current > 0) || (previous >= 0 && current < 0)) {
        const double crossing = t[k] - 0.25 * current / (current - previous);
        if (std::abs(crossing) < best_distance) {
          best_distance = std::abs(crossing);
          best = crossing;
        }
      }
      previous = current;
    }
    edge += best * uphill;
  }
  return edge;
}

// The BGR pixel at (x, y), interpolated, in counts.
Eigen::Vector3d BilinearBgr(const cv::Mat& bgr, double x, double y) {
  if (bgr.depth() == CV_8U && x >= 0 && y >= 0 && x < bgr.cols - 1 && y < bgr.rows - 1) {
    const int x0 = static_cast<int>(x), y0 = static_cast<int>(y);
    const double fx = x - x0, fy = y - y0;
    const std::uint8_t* top = bgr.ptr<std::uint8_t>(y0) + 3 * x0;
    const std::uint8_t* bottom = bgr.ptr<std::uint8_t>(y0 + 1) + 3 * x0;
    Eigen::Vector3d v;
    for (int c = 0; c < 3; ++c) {
      v[c] = (1 - fy) * ((1 - fx) * top[c] + fx * top[c + 3]) +
             fy * ((1 - fx) * bottom[c] + fx * bottom[c + 3]);
    }
    return v;
  }
  return CornersOf(bgr, x, y).Blend([&](int row, int col) {
    if (bgr.depth() == CV_16U) {
      const cv::Vec3w v = bgr.at<cv::Vec3w>(row, col);
      return Eigen::Vector3d(v[0], v[1], v[2]);
    }
    const cv::Vec3b v = bgr.at<cv::Vec3b>(row, col);
    return Eigen::Vector3d(v[0], v[1], v[2]);
  });
}

// A row's stretch of tracer signal above the blob level: pixels [begin, end) of `row`.
struct Run {
  int row = 0, begin = 0, end = 0;
};

// The blobs of tracer signal (8-connected pixels above a level) as runs, labelled 1..count in
// the order cv::connectedComponentsWithStats gives them (its 2 x 2 block scans: by the first
// block, in raster order of blocks, that holds a pixel of the blob), so that the circle search's
// seeds and the order of the tracer images do not depend on how the blobs were found. Runs need
// no label image: a frame's blobs cover a few percent of it, and labelling the whole image was
// most of this step's time.
class Blobs {
 public:
  // Appends `row`'s runs of `values` above `level`; rows come in order, from 0.
  void AddRow(const float* values, int cols, float level) {
    const std::size_t previous = row_first_;
    const std::size_t previous_end = raster_.size();
    row_first_ = previous_end;
#if defined(__SSE2__)
    const __m128 above = _mm_set1_ps(level);
#endif
    for (int col = 0; col < cols;) {
#if defined(__SSE2__)
      // Most of a frame is below the level: four pixels a test.
      if (col + 4 <= cols &&
          _mm_movemask_ps(_mm_cmpgt_ps(_mm_loadu_ps(values + col), above)) == 0) {
        col += 4;
        continue;
      }
#endif
      if (!(values[col] > level)) {
        ++col;
        continue;
      }
      Run run{row_, col, col + 1};
      while (run.end < cols && values[run.end] > level) ++run.end;
      col = run.end + 1;
      raster_.push_back(run);
      parent_.push_back(static_cast<int>(parent_.size()));
    }
    // 8-connected to the previous row's runs that reach a column within one of this run's.
    std::size_t j = previous;
    for (std::size_t i = previous_end; i < raster_.size(); ++i) {
      while (j < previous_end && raster_[j].end < raster_[i].begin) ++j;
      for (std::size_t k = j; k < previous_end && raster_[k].begin <= raster_[i].end; ++k) {
        Union(static_cast<int>(i), static_cast<int>(k));
      }
    }
    ++row_;
  }

  // Labels the blobs once every row is in; `cols` is the image's width.
  void Finish(int cols) {
    const int block_cols = (cols + 1) / 2 + 1;
    std::vector<long> key(raster_.size(), -1);  // per root: the blob's first 2 x 2 block
    for (std::size_t i = 0; i < raster_.size(); ++i) {
      const int root = Find(static_cast<int>(i));
      parent_[i] = root;
      const long block = static_cast<long>(raster_[i].row / 2) * block_cols + raster_[i].begin / 2;
      long& k = key[static_cast<std::size_t>(root)];
      if (k < 0 || block < k) k = block;
    }
    std::vector<int> roots;
    for (std::size_t i = 0; i < raster_.size(); ++i) {
      if (parent_[i] == static_cast<int>(i)) roots.push_back(static_cast<int>(i));
    }
    std::sort(roots.begin(), roots.end(), [&](int a, int b) {
      return key[static_cast<std::size_t>(a)] < key[static_cast<std::size_t>(b)];
    });
    count_ = static_cast<int>(roots.size());
    std::vector<int> label_of_root(raster_.size(), 0);
    for (std::size_t n = 0; n < roots.size(); ++n) {
      label_of_root[static_cast<std::size_t>(roots[n])] = static_cast<int>(n) + 1;
    }
    // Each label's runs, in raster order, and its box and area.
    first_.assign(static_cast<std::size_t>(count_) + 2, 0);
    for (std::size_t i = 0; i < raster_.size(); ++i) {
      ++first_[static_cast<std::size_t>(label_of_root[static_cast<std::size_t>(parent_[i])]) + 1];
    }
    std::partial_sum(first_.begin(), first_.end(), first_.begin());
    runs_.resize(raster_.size());
    std::vector<int> next(first_.begin(), first_.end() - 1);
    box_.assign(static_cast<std::size_t>(count_) + 1, cv::Rect());
    area_.assign(static_cast<std::size_t>(count_) + 1, 0);
    std::vector<cv::Point> low(box_.size(), cv::Point(cols, row_)), high(box_.size());
    for (std::size_t i = 0; i < raster_.size(); ++i) {
      const std::size_t label =
          static_cast<std::size_t>(label_of_root[static_cast<std::size_t>(parent_[i])]);
      const Run& run = raster_[i];
      runs_[static_cast<std::size_t>(next[label]++)] = run;
      area_[label] += run.end - run.begin;
      low[label] = cv::Point(std::min(low[label].x, run.begin), std::min(low[label].y, run.row));
      high[label] =
          cv::Point(std::max(high[label].x, run.end), std::max(high[label].y, run.row + 1));
    }
    for (std::size_t label = 1; label < box_.size(); ++label) {
      box_[label] = cv::Rect(low[label], high[label]);
    }
  }

  int count() const { return count_; }
  const cv::Rect& box(int label) const { return box_[static_cast<std::size_t>(label)]; }
  int area(int label) const { return area_[static_cast<std::size_t>(label)]; }
  std::span<const Run> runs(int label) const {
    return std::span<const Run>(runs_.data() + first_[static_cast<std::size_t>(label)],
                                runs_.data() + first_[static_cast<std::size_t>(label) + 1]);
  }

 private:
  int Find(int i) {
    while (parent_[static_cast<std::size_t>(i)] != i) {
      parent_[static_cast<std::size_t>(i)] =
          parent_[static_cast<std::size_t>(parent_[static_cast<std::size_t>(i)])];
      i = parent_[static_cast<std::size_t>(i)];
    }
    return i;
  }
  void Union(int a, int b) {
    a = Find(a);
    b = Find(b);
    if (a < b) parent_[static_cast<std::size_t>(b)] = a;
    if (b < a) parent_[static_cast<std::size_t>(a)] = b;
  }

  int row_ = 0;
  std::size_t row_first_ = 0;  // the previous row's first run in raster_
  std::vector<Run> raster_;    // every run, in raster order
  std::vector<int> parent_;    // union-find over raster_
  int count_ = 0;
  std::vector<Run> runs_;  // by label
  std::vector<int> first_;
  std::vector<cv::Rect> box_;
  std::vector<int> area_;
};

// The signal's gradient (Sobel / 8; pixels outside the box are used, the image's border
// replicated) and its magnitude over a blob's box, and the box's pixels within 2 px of the blob.
// Written out rather than through cv::Sobel and cv::dilate: a frame has hundreds of small boxes,
// and the calls' own cost (allocation, dispatch) was most of this step's. Four pixels at a time
// (SSE2, the same operations in the same order as one at a time) where the box's columns need
// no border.
struct BoxGradient {
  int width = 0;
  std::vector<float> gx, gy, magnitude;
  std::vector<std::uint8_t> near;
  std::vector<int> columns;

  template <class T>
  const T* Row(const std::vector<T>& plane, int row) const {
    return plane.data() + static_cast<std::size_t>(row) * static_cast<std::size_t>(width);
  }

  void Compute(const cv::Mat& signal, std::span<const Run> runs, const cv::Rect& box) {
    width = box.width;
    const std::size_t size = static_cast<std::size_t>(box.width) * box.height;
    gx.resize(size);
    gy.resize(size);
    magnitude.resize(size);
    columns.resize(static_cast<std::size_t>(box.width) + 2);
    for (int col = -1; col <= box.width; ++col) {
      columns[static_cast<std::size_t>(col + 1)] = std::clamp(box.x + col, 0, signal.cols - 1);
    }
    // Columns box.x - 1 .. box.x + box.width inside the image: four at a time up to there.
    const bool inside = box.x >= 1 && box.x + box.width + 1 <= signal.cols;
    for (int row = 0; row < box.height; ++row) {
      const int y = box.y + row;
      const float* r0 = signal.ptr<float>(std::max(y - 1, 0));
      const float* r1 = signal.ptr<float>(y);
      const float* r2 = signal.ptr<float>(std::min(y + 1, signal.rows - 1));
      const std::size_t at = static_cast<std::size_t>(row) * box.width;
      int col = 0;
#if defined(__SSE2__)
      if (inside) {
        const __m128 eighth = _mm_set1_ps(0.125f), two = _mm_set1_ps(2.0f);
        for (; col + 4 <= box.width; col += 4) {
          const int x = box.x + col;
          const __m128 a0 = _mm_loadu_ps(r0 + x - 1), b0 = _mm_loadu_ps(r0 + x),
                       c0 = _mm_loadu_ps(r0 + x + 1);
          const __m128 a1 = _mm_loadu_ps(r1 + x - 1), c1 = _mm_loadu_ps(r1 + x + 1);
          const __m128 a2 = _mm_loadu_ps(r2 + x - 1), b2 = _mm_loadu_ps(r2 + x),
                       c2 = _mm_loadu_ps(r2 + x + 1);
          const __m128 dx = _mm_mul_ps(
              eighth,
              _mm_add_ps(_mm_add_ps(_mm_sub_ps(c0, a0), _mm_mul_ps(two, _mm_sub_ps(c1, a1))),
                         _mm_sub_ps(c2, a2)));
          const __m128 dy = _mm_mul_ps(
              eighth,
              _mm_add_ps(_mm_add_ps(_mm_sub_ps(a2, a0), _mm_mul_ps(two, _mm_sub_ps(b2, b0))),
                         _mm_sub_ps(c2, c0)));
          _mm_storeu_ps(gx.data() + at + col, dx);
          _mm_storeu_ps(gy.data() + at + col, dy);
          _mm_storeu_ps(magnitude.data() + at + col,
                        _mm_sqrt_ps(_mm_add_ps(_mm_mul_ps(dx, dx), _mm_mul_ps(dy, dy))));
        }
      }
#endif
      for (; col < box.width; ++col) {
        const int left = columns[static_cast<std::size_t>(col)];
        const int centre = columns[static_cast<std::size_t>(col + 1)];
        const int right = columns[static_cast<std::size_t>(col + 2)];
        const float dx =
            0.125f * ((r0[right] - r0[left]) + 2 * (r1[right] - r1[left]) + (r2[right] - r2[left]));
        const float dy = 0.125f * ((r2[left] - r0[left]) + 2 * (r2[centre] - r0[centre]) +
                                   (r2[right] - r0[right]));
        gx[at + col] = dx;
        gy[at + col] = dy;
        magnitude[at + col] = std::sqrt(dx * dx + dy * dy);
      }
    }
    // Within 2 px (a 5 x 5 square) of a blob pixel: each run grown by 2 px every way.
    near.assign(size, 0);
    for (const Run& run : runs) {
      const int begin = std::max(0, run.begin - 2 - box.x);
      const int end = std::min(box.width, run.end + 2 - box.x);
      for (int r = std::max(0, run.row - 2 - box.y);
           r <= std::min(box.height - 1, run.row + 2 - box.y); ++r) {
        std::uint8_t* at = near.data() + static_cast<std::size_t>(r) * box.width;
        std::fill(at + begin, at + end, std::uint8_t{1});
      }
    }
  }
};

struct Circle {
  Eigen::Vector2d centre = Eigen::Vector2d::Zero();
  double radius = 0;
};

bool CircleThrough(const Eigen::Vector2d& a, const Eigen::Vector2d& b, const Eigen::Vector2d& c,
                   Circle* circle) {
  const Eigen::Vector2d ab = b - a, ac = c - a;
  const double d = 2 * (ab.x() * ac.y() - ab.y() * ac.x());
  if (std::abs(d) < 1e-9) return false;
  const double ab2 = ab.squaredNorm(), ac2 = ac.squaredNorm();
  const Eigen::Vector2d offset((ac.y() * ab2 - ab.y() * ac2) / d,
                               (ab.x() * ac2 - ac.x() * ab2) / d);
  circle->centre = a + offset;
  circle->radius = offset.norm();
  return true;
}

// An outline point of the circle: on it (within `tolerance`), and brighter toward its centre.
// Most points tested lie well off the band: their squared distance against the band's squared
// edges, widened by a billionth, rejects them without the square root, with the same answer.
class OnCircle {
 public:
  OnCircle(const Circle& circle, double tolerance)
      : circle_(circle),
        tolerance_(tolerance),
        outer2_(Square((circle.radius + tolerance) * (1 + 1e-9))),
        inner2_(circle.radius > tolerance ? Square((circle.radius - tolerance) * (1 - 1e-9)) : 0) {}

  bool operator()(const EdgePoint& p) const {
    const Eigen::Vector2d inward = circle_.centre - p.at;
    const double distance2 = inward.squaredNorm();
    if (distance2 > outer2_ || distance2 < inner2_) return false;
    const double distance = std::sqrt(distance2);
    if (std::abs(distance - circle_.radius) > tolerance_ || distance <= 0) return false;
    return p.uphill.dot(inward) > 0.7 * distance;
  }

 private:
  static double Square(double x) { return x * x; }
  Circle circle_;
  double tolerance_, outer2_, inner2_;
};

// Geometric least squares (Gauss-Newton on centre and radius), from `circle`.
// `fixed_radius`: the centre only (a short arc fixes a centre well at a known radius, and a
// radius poorly).
void RefineCircle(const std::vector<EdgePoint>& points, const std::vector<int>& members,
                  Circle* circle, bool fixed_radius = false) {
  for (int iteration = 0; iteration < 10; ++iteration) {
    // Each point's row of the Jacobian is (ux, uy, -1): the normal equations' sums entry by
    // entry, the symmetric ones once.
    double xx = 0, xy = 0, x1 = 0, yy = 0, y1 = 0, ones = 0;
    Eigen::Vector3d rhs = Eigen::Vector3d::Zero();
    for (const int m : members) {
      const Eigen::Vector2d d = points[static_cast<std::size_t>(m)].at - circle->centre;
      const double distance = d.norm();
      if (distance <= 0) continue;
      const double ux = -d.x() / distance, uy = -d.y() / distance;
      const double residual = distance - circle->radius;
      xx += ux * ux;
      xy += ux * uy;
      x1 -= ux;
      yy += uy * uy;
      y1 -= uy;
      ones += 1;
      rhs.x() -= ux * residual;
      rhs.y() -= uy * residual;
      rhs.z() += residual;
    }
    Eigen::Matrix3d normal;
    normal << xx, xy, x1, xy, yy, y1, x1, y1, ones;
    Eigen::Vector3d step = Eigen::Vector3d::Zero();
    if (fixed_radius) {
      step.head<2>() = normal.topLeftCorner<2, 2>().ldlt().solve(rhs.head<2>());
    } else {
      step = normal.ldlt().solve(rhs);
    }
    if (!step.allFinite()) return;
    circle->centre += step.head<2>();
    circle->radius += step.z();
    if (step.norm() < 1e-6) return;
  }
}

// Circles one at a time in a blob's outline points, each by RANSAC over the points no earlier
// circle took, refined by least squares; those covering min_arc_share of their perimeter are
// appended to `found` (outline and circle; the blob centroid is the caller's).
// The circle search's buffers, kept over a frame's blobs (hundreds of calls; their allocations
// were a tenth of the search's time).
struct CircleSearch {
  std::vector<char> used, covered;
  std::vector<double> xs, ys;
  std::vector<std::uint8_t> close;
  std::vector<int> later, later_first, first, neighbours, next, free, inliers, best_members;
};

std::vector<Circle> FindCircles(const std::vector<EdgePoint>& points, double r_lo, double r_hi,
                                const BeadDetectionOptions& options, std::uint64_t seed,
                                CircleSearch* search, std::vector<BeadImage>* found) {
  const double typical_radius = 0.5 * (r_lo + r_hi);
  std::vector<Circle> circles;
  std::vector<char>& used = search->used;
  used.assign(points.size(), 0);
  cv::RNG rng(seed);
  // A circle needs outline points over min_arc_share of its perimeter, about one a pixel.
  const std::size_t least_points = std::max<std::size_t>(
      8, static_cast<std::size_t>(0.8 * options.min_arc_share * 2 * M_PI * r_lo));
  if (points.size() < least_points) return circles;
  // Each point's neighbours within a bead's diameter (neighbours[first[i]] to
  // neighbours[first[i + 1]]): samples are drawn among them (in a cluster of touching tracers
  // three points drawn anywhere rarely share one outline), and a circle through a point has its
  // outline points among them.
  // The pair test a row at a time over the coordinates apart (a loop the compiler vectorises),
  // then each pair (i < j) kept once, in order, in `later`.
  const std::size_t n = points.size();
  const double reach2 = 4 * r_hi * r_hi;
  std::vector<double>& xs = search->xs;
  std::vector<double>& ys = search->ys;
  xs.resize(n);
  ys.resize(n);
  for (std::size_t i = 0; i < n; ++i) {
    xs[i] = points[i].at.x();
    ys[i] = points[i].at.y();
  }
  std::vector<std::uint8_t>& close = search->close;
  close.resize(n);
  // Each i's j > i: later[later_first[i]] to later[later_first[i + 1]].
  std::vector<int>& later = search->later;
  std::vector<int>& later_first = search->later_first;
  std::vector<int>& first = search->first;
  later.clear();
  later_first.assign(n + 1, 0);
  first.assign(n + 1, 0);
  for (std::size_t i = 0; i < n; ++i) {
    const double x = xs[i], y = ys[i];
    for (std::size_t j = i + 1; j < n; ++j) {
      const double dx = x - xs[j], dy = y - ys[j];
      close[j] = dx * dx + dy * dy < reach2 ? 1 : 0;
    }
    for (std::size_t j = i + 1; j < n; ++j) {
      if (close[j] == 0) continue;
      later.push_back(static_cast<int>(j));
      ++first[j + 1];
    }
    later_first[i + 1] = static_cast<int>(later.size());
    first[i + 1] += later_first[i + 1] - later_first[i];
  }
  std::partial_sum(first.begin(), first.end(), first.begin());
  std::vector<int>& neighbours = search->neighbours;
  std::vector<int>& next = search->next;
  neighbours.resize(2 * later.size());
  next.assign(first.begin(), first.end() - 1);
  for (std::size_t i = 0; i < n; ++i) {  // each point's neighbours in increasing order
    for (int k = later_first[i]; k < later_first[i + 1]; ++k) {
      const int j = later[static_cast<std::size_t>(k)];
      neighbours[static_cast<std::size_t>(next[i]++)] = j;
      neighbours[static_cast<std::size_t>(next[static_cast<std::size_t>(j)]++)] =
          static_cast<int>(i);
    }
  }
  auto around_of = [&](int i) {
    return std::span<const int>(neighbours.data() + first[static_cast<std::size_t>(i)],
                                neighbours.data() + first[static_cast<std::size_t>(i) + 1]);
  };
  std::vector<int>& free = search->free;
  std::vector<int>& inliers = search->inliers;
  std::vector<int>& best_members = search->best_members;
  for (int round = 0; round < 8; ++round) {
    free.clear();
    for (std::size_t i = 0; i < points.size(); ++i) {
      if (!used[i]) free.push_back(static_cast<int>(i));
    }
    if (free.size() < least_points) break;
    Circle best;
    best_members.clear();
    // Trials until a sample of three outline points of the best circle so far would have been
    // drawn with 99 % odds (at least 20, at most 600 or five a free point: the last round of a
    // blob, on points no circle takes, ends there).
    const int most = std::min(600, 5 * static_cast<int>(free.size()));
    int trials = most;
    for (int trial = 0; trial < trials; ++trial) {
      const int a = free[rng.uniform(0, static_cast<int>(free.size()))];
      const std::span<const int> around = around_of(a);
      if (around.size() < 2) continue;
      const int b = around[rng.uniform(0, static_cast<int>(around.size()))];
      const int c = around[rng.uniform(0, static_cast<int>(around.size()))];
      if (b == c || used[static_cast<std::size_t>(b)] || used[static_cast<std::size_t>(c)])
        continue;
      Circle circle;
      if (!CircleThrough(points[a].at, points[b].at, points[c].at, &circle)) continue;
      if (circle.radius < r_lo || circle.radius > r_hi) continue;
      const OnCircle on_circle(circle, options.inlier_px);
      if (!on_circle(points[a]) || !on_circle(points[b]) || !on_circle(points[c])) {
        continue;
      }
      inliers.assign(1, a);
      int free_around = 0;
      for (const int i : around) {
        if (used[static_cast<std::size_t>(i)]) continue;
        ++free_around;
        if (on_circle(points[static_cast<std::size_t>(i)])) {
          inliers.push_back(i);
        }
      }
      if (inliers.size() > best_members.size()) {
        best = circle;
        best_members = inliers;
        // Samples are local: the odds are those of the point's neighbourhood.
        const double w = static_cast<double>(inliers.size()) / static_cast<double>(free_around + 1);
        trials =
            std::clamp(static_cast<int>(std::log(0.01) / std::log1p(-w * w * w)) + 1, 20, most);
      }
    }
    if (best_members.size() < least_points) break;
    for (int pass = 0; pass < 2; ++pass) {
      RefineCircle(points, best_members, &best);
      best_members.clear();
      const OnCircle on_best(best, options.inlier_px);
      for (const int i : free) {
        if (on_best(points[static_cast<std::size_t>(i)])) {
          best_members.push_back(i);
        }
      }
    }
    for (const int i : best_members) used[static_cast<std::size_t>(i)] = 1;
    // Perimeter covered: sectors of about 2 px that hold an outline point.
    auto arc_share = [&](const Circle& circle) {
      const int sectors = std::clamp(static_cast<int>(M_PI * circle.radius), 8, 64);
      std::vector<char>& covered = search->covered;
      covered.assign(static_cast<std::size_t>(sectors), 0);
      for (const int i : best_members) {
        const Eigen::Vector2d d = points[static_cast<std::size_t>(i)].at - circle.centre;
        const double turn = (std::atan2(d.y(), d.x()) + M_PI) / (2 * M_PI);
        covered[static_cast<std::size_t>(std::min(sectors - 1, static_cast<int>(turn * sectors)))] =
            1;
      }
      return std::accumulate(covered.begin(), covered.end(), 0.0) / sectors;
    };
    double share = arc_share(best);
    if (share < 0.5) {
      // Less than half the outline: the typical radius, the centre refitted to it.
      best.radius = typical_radius;
      RefineCircle(points, best_members, &best, /*fixed_radius=*/true);
      share = arc_share(best);
    }
    if (share < options.min_arc_share || best.radius < r_lo || best.radius > r_hi) continue;
    // The same bead again (outline points just outside the first circle's band).
    const bool repeat = std::any_of(circles.begin(), circles.end(), [&](const Circle& other) {
      return (other.centre - best.centre).norm() < 0.6 * std::min(other.radius, best.radius);
    });
    if (repeat) continue;
    circles.push_back(best);
    BeadImage bead;
    bead.centre = best.centre;
    bead.radius_px = best.radius;
    bead.arc_share = share;
    double sum2 = 0;
    bead.outline.reserve(best_members.size());
    for (const int i : best_members) {
      const EdgePoint& p = points[static_cast<std::size_t>(i)];
      bead.outline.push_back(p.at);
      sum2 += std::pow((p.at - best.centre).norm() - best.radius, 2);
    }
    bead.rms_px = std::sqrt(sum2 / static_cast<double>(best_members.size()));
    found->push_back(std::move(bead));
  }
  return circles;
}

}  // namespace

std::vector<BeadImage> DetectTracerBeads(const cv::Mat& bgr, const BeadColours& colours,
                                         const BeadDetectionOptions& options,
                                         BeadDetectionStats* stats) {
  std::string why;
  if (!options.IsValid(&why)) throw InputError("tracer beads: " + why);
  if (bgr.empty()) throw InputError("tracer beads: empty image");
  BeadDetectionStats local;
  BeadDetectionStats& s = stats != nullptr ? *stats : local;
  s = BeadDetectionStats();
  double clock = ThreadCpuSeconds();
  // Adds the CPU time since the last call to `stage`.
  const auto lap = [&clock](double* stage) {
    const double now = ThreadCpuSeconds();
    *stage += now - clock;
    clock = now;
  };
  // Noise: the robust spread of the signal over the frame, where bulk beads dominate; never
  // below a tenth of a count (a quantised, noise-free frame has a zero spread). 8-bit frames: the
  // sampled pixels' signal first, then the signal and its blobs in one pass over the frame.
  if (bgr.channels() != 3 || (bgr.depth() != CV_8U && bgr.depth() != CV_16U)) {
    throw InputError("tracer signal: an 8- or 16-bit colour image is needed");
  }
  const bool tables = bgr.depth() == CV_8U;
  const SignalTables table = SignalTablesOf(colours);
  // The 8-bit signal in a buffer the thread keeps: a fresh 4 MB image a frame was mapped and
  // zeroed page by page by the kernel.
  thread_local cv::Mat signal_buffer;
  cv::Mat signal;
  if (tables) {
    signal_buffer.create(bgr.size(), CV_32F);
    signal = signal_buffer;
  } else {
    signal = TracerSignal(bgr, colours);
  }
  std::vector<double> sample;
  sample.reserve(20001);
  const std::size_t stride = std::max<std::size_t>(1, signal.total() / 20000);
  for (std::size_t i = 0; i < signal.total(); i += stride) {
    const int row = static_cast<int>(i / static_cast<std::size_t>(signal.cols));
    const int col = static_cast<int>(i % static_cast<std::size_t>(signal.cols));
    float value = 0;
    if (tables) {
      SignalRow(table, bgr.ptr<std::uint8_t>(row) + 3 * col, 1, &value);
    } else {
      value = signal.at<float>(row, col);
    }
    sample.push_back(value);
  }
  s.noise = std::max(0.1, MedianAndSigma(std::move(sample)).second);

  // As `signal > blob_snr * noise` compares: against the level as a float.
  const float blob_level = static_cast<float>(options.blob_snr * s.noise);
  Blobs blobs;
  for (int row = 0; row < signal.rows; ++row) {
    float* values = signal.ptr<float>(row);
    if (tables) SignalRow(table, bgr.ptr<std::uint8_t>(row), bgr.cols, values);
    blobs.AddRow(values, signal.cols, blob_level);
  }
  blobs.Finish(signal.cols);
  const int label_count = blobs.count() + 1;
  s.blobs = label_count - 1;
  lap(&s.signal_s);
  if (s.blobs == 0) return {};

  // Sub-pixel outline points: maxima of the gradient magnitude along the gradient (Devernay's
  // parabola through the two neighbours on the dominant axis) within 2 px of a blob, each moved
  // onto the outline (OutlineCrossing). Computed in each blob's box only.
  const double edge_level = options.edge_snr * s.noise * std::sqrt(12.0 / 64);  // Sobel's gain
  std::vector<std::vector<EdgePoint>> edges(static_cast<std::size_t>(label_count));
  BoxGradient box_gradient;
  for (int label = 1; label < label_count; ++label) {
    const cv::Rect& blob_box = blobs.box(label);
    const cv::Rect box =
        cv::Rect(blob_box.x - 4, blob_box.y - 4, blob_box.width + 8, blob_box.height + 8) &
        cv::Rect(0, 0, signal.cols, signal.rows);
    box_gradient.Compute(signal, blobs.runs(label), box);
    for (int row = 1; row + 1 < box.height; ++row) {
      const float* m = box_gradient.Row(box_gradient.magnitude, row);
      const float* up = box_gradient.Row(box_gradient.magnitude, row - 1);
      const float* down = box_gradient.Row(box_gradient.magnitude, row + 1);
      const float* dx = box_gradient.Row(box_gradient.gx, row);
      const float* dy = box_gradient.Row(box_gradient.gy, row);
      const std::uint8_t* in_reach = box_gradient.Row(box_gradient.near, row);
      for (int col = 1; col + 1 < box.width; ++col) {
        if (in_reach[col] == 0 || m[col] < edge_level) continue;
        const bool horizontal = std::abs(dx[col]) >= std::abs(dy[col]);
        const float before = horizontal ? m[col - 1] : up[col];
        const float after = horizontal ? m[col + 1] : down[col];
        if (!(m[col] > before && m[col] >= after)) continue;
        const double curvature = before - 2.0 * m[col] + after;
        const double offset = curvature < 0 ? 0.5 * (before - after) / curvature : 0;
        EdgePoint p;
        p.at = Eigen::Vector2d(box.x + col, box.y + row) +
               (horizontal ? Eigen::Vector2d(offset, 0) : Eigen::Vector2d(0, offset));
        p.uphill = Eigen::Vector2d(dx[col], dy[col]) / m[col];
        // An outline has no tracer outside it: dark (a gap) or bulk-coloured there. Inside a
        // tracer, its shading (the terminator, the limb's darkening) makes edges with tracer on
        // both sides.
        const Eigen::Vector2d outside = p.at - 1.5 * p.uphill;
        const double tracer_out = Bilinear(signal, outside.x(), outside.y());
        if (tracer_out > 3 * s.noise &&
            BilinearBgr(bgr, outside.x(), outside.y()).dot(colours.bulk_axis) /
                    colours.bulk_contrast <
                tracer_out / colours.contrast) {
          continue;
        }
        p.at = OutlineCrossing(signal, p.at, p.uphill);
        edges[static_cast<std::size_t>(label)].push_back(p);
        ++s.edge_points;
      }
    }
  }

  lap(&s.edges_s);

  CircleSearch search;
  // Radius range: given, or from a first pass with a wide range over the largest blobs: the median
  // radius of the circles that show most of their outline.
  double r_lo = options.min_radius_px, r_hi = options.max_radius_px;
  s.radius_px = 0.5 * (r_lo + r_hi);
  if (r_hi <= 0) {
    std::vector<int> order(static_cast<std::size_t>(label_count - 1));
    std::iota(order.begin(), order.end(), 1);
    std::sort(order.begin(), order.end(),
              [&](int a, int b) { return blobs.area(a) > blobs.area(b); });
    order.resize(std::min<std::size_t>(order.size(), 40));
    BeadDetectionOptions wide = options;
    wide.min_arc_share = std::max(options.min_arc_share, 0.6);
    std::vector<BeadImage> trial;
    for (const int label : order) {
      FindCircles(edges[static_cast<std::size_t>(label)], 2, 30, wide,
                  static_cast<std::uint64_t>(label), &search, &trial);
    }
    std::vector<double> radii;
    for (const BeadImage& bead : trial) radii.push_back(bead.radius_px);
    if (radii.empty()) return {};
    s.radius_px = Median(std::move(radii));
    r_lo = 0.85 * s.radius_px;
    r_hi = 1.15 * s.radius_px;
  }

  std::vector<BeadImage> found;
  // Each blob's circles, found[first[label]] onward.
  std::vector<std::vector<Circle>> blob_circles(static_cast<std::size_t>(label_count));
  std::vector<std::size_t> first_bead(static_cast<std::size_t>(label_count), 0);
  for (int label = 1; label < label_count; ++label) {
    first_bead[static_cast<std::size_t>(label)] = found.size();
    blob_circles[static_cast<std::size_t>(label)] =
        FindCircles(edges[static_cast<std::size_t>(label)], r_lo, r_hi, options,
                    static_cast<std::uint64_t>(label), &search, &found);
    if (blob_circles[static_cast<std::size_t>(label)].empty()) ++s.rejected_blobs;
  }
  lap(&s.circles_s);
  for (int label = 1; label < label_count; ++label) {
    const std::vector<Circle>& circles = blob_circles[static_cast<std::size_t>(label)];
    if (circles.empty()) continue;
    // Each blob pixel goes to the circle it lies deepest in; the signal-weighted centroid of a
    // circle's pixels is the blob estimate.
    const std::size_t first = first_bead[static_cast<std::size_t>(label)];
    std::vector<Eigen::Vector3d> moments(circles.size(), Eigen::Vector3d::Zero());
    std::vector<float> peaks(circles.size(), 0);
    for (const Run& run : blobs.runs(label)) {
      const int row = run.row;
      const float* value = signal.ptr<float>(row);
      for (int col = run.begin; col < run.end; ++col) {
        std::size_t nearest = 0;
        double depth = -1e300;
        for (std::size_t k = 0; k < circles.size() && circles.size() > 1; ++k) {
          const double inside =
              circles[k].radius - (Eigen::Vector2d(col, row) - circles[k].centre).norm();
          if (inside > depth) {
            depth = inside;
            nearest = k;
          }
        }
        moments[nearest] += value[col] * Eigen::Vector3d(col, row, 1);
        peaks[nearest] = std::max(peaks[nearest], value[col]);
      }
    }
    for (std::size_t k = 0; k < circles.size(); ++k) {
      BeadImage& bead = found[first + k];
      bead.peak = peaks[k];
      bead.blob_centroid =
          moments[k].z() > 0 ? Eigen::Vector2d(moments[k].head<2>() / moments[k].z()) : bead.centre;
    }
  }
  lap(&s.centroids_s);
  return found;
}

// ---------------------------------------------------------------------------------------------
// Sphere centres

namespace {

// Outline points' distances (px) from the silhouettes of the sphere at `centre`, grown by
// `offset_px`.
bool SilhouetteResiduals(std::span<const calibration::CameraModel* const> cameras,
                         std::span<const std::vector<Eigen::Vector2d>> outlines, double radius_m,
                         const Eigen::Vector4d& parameters, Eigen::VectorXd* residuals) {
  const Eigen::Vector3d centre = parameters.head<3>();
  int at = 0;
  for (std::size_t c = 0; c < cameras.size(); ++c) {
    if (outlines[c].empty()) continue;
    Eigen::Matrix<double, 2, 3> jacobian;
    const Eigen::Vector2d projected = cameras[c]->ProjectWithJacobian(centre, &jacobian);
    const Eigen::Matrix2d inverse = (jacobian * jacobian.transpose()).inverse();
    if (!projected.allFinite() || !inverse.allFinite()) return false;
    const std::vector<Eigen::Vector2d>& outline = outlines[c];
    std::size_t k = 0;
#if defined(__SSE2__)
    // Two points at a time, the same operations as one at a time below (the square roots and
    // divisions are most of a fit's time).
    const __m128d px = _mm_set1_pd(projected.x()), py = _mm_set1_pd(projected.y());
    const __m128d i00 = _mm_set1_pd(inverse(0, 0)), i01 = _mm_set1_pd(inverse(0, 1));
    const __m128d i10 = _mm_set1_pd(inverse(1, 0)), i11 = _mm_set1_pd(inverse(1, 1));
    const __m128d radius = _mm_set1_pd(radius_m), offset = _mm_set1_pd(parameters[3]);
    const __m128d zero = _mm_setzero_pd(), one = _mm_set1_pd(1.0);
    for (; k + 2 <= outline.size(); k += 2) {
      const __m128d a = _mm_loadu_pd(outline[k].data()), b = _mm_loadu_pd(outline[k + 1].data());
      const __m128d dx = _mm_sub_pd(_mm_unpacklo_pd(a, b), px);
      const __m128d dy = _mm_sub_pd(_mm_unpackhi_pd(a, b), py);
      const __m128d distance = _mm_sqrt_pd(_mm_add_pd(_mm_mul_pd(dx, dx), _mm_mul_pd(dy, dy)));
      const __m128d away = _mm_cmpgt_pd(distance, zero);  // else u = (1, 0)
      const __m128d ux =
          _mm_or_pd(_mm_and_pd(away, _mm_div_pd(dx, distance)), _mm_andnot_pd(away, one));
      const __m128d uy = _mm_and_pd(away, _mm_div_pd(dy, distance));
      const __m128d vx = _mm_add_pd(_mm_mul_pd(i00, ux), _mm_mul_pd(i01, uy));
      const __m128d vy = _mm_add_pd(_mm_mul_pd(i10, ux), _mm_mul_pd(i11, uy));
      const __m128d quad = _mm_add_pd(_mm_mul_pd(ux, vx), _mm_mul_pd(uy, vy));
      const __m128d r =
          _mm_sub_pd(_mm_sub_pd(distance, _mm_div_pd(radius, _mm_sqrt_pd(quad))), offset);
      _mm_storeu_pd(residuals->data() + at, r);
      at += 2;
    }
#endif
    for (; k < outline.size(); ++k) {
      const Eigen::Vector2d d = outline[k] - projected;
      const double distance = d.norm();
      const Eigen::Vector2d u =
          distance > 0 ? Eigen::Vector2d(d / distance) : Eigen::Vector2d(1, 0);
      (*residuals)[at++] = distance - radius_m / std::sqrt(u.dot(inverse * u)) - parameters[3];
    }
  }
  return true;
}

}  // namespace

SphereFit FitSphereCentre(std::span<const calibration::CameraModel* const> cameras,
                          std::span<const std::vector<Eigen::Vector2d>> outlines, double radius_m,
                          const Eigen::Vector3d& start, double offset_px) {
  if (cameras.size() != outlines.size()) {
    throw InputError("sphere centre: one outline per camera is needed");
  }
  if (!(radius_m > 0)) throw InputError("sphere centre: the bead radius must be > 0");
  SphereFit fit;
  fit.centre = start;
  int views = 0;
  for (const auto& outline : outlines) {
    fit.points += static_cast<int>(outline.size());
    views += outline.empty() ? 0 : 1;
  }
  if (views == 0 || fit.points < 5) return fit;
  // Centre (m) and outline offset (px); the derivative steps in the same order.
  const bool fit_offset = std::isnan(offset_px);
  const int unknowns = fit_offset ? 4 : 3;
  Eigen::Vector4d parameters(start.x(), start.y(), start.z(), fit_offset ? 0 : offset_px);
  const Eigen::Vector4d steps(1e-6, 1e-6, 1e-6, 1e-3);
  Eigen::VectorXd residuals(fit.points), trial(fit.points), plus(fit.points);
  if (!SilhouetteResiduals(cameras, outlines, radius_m, parameters, &residuals)) return fit;
  double cost = residuals.squaredNorm();
  Eigen::MatrixXd jacobian = Eigen::MatrixXd::Zero(fit.points, 4);
  for (int iteration = 0; iteration < 20; ++iteration) {
    // Forward differences: at 1 um on a point 0.3 m away their error is a millionth of the
    // derivative, and they halve the cost of a fit.
    for (int k = 0; k < unknowns; ++k) {
      Eigen::Vector4d up = parameters;
      up[k] += steps[k];
      if (!SilhouetteResiduals(cameras, outlines, radius_m, up, &plus)) return fit;
      jacobian.col(k) = (plus - residuals) / steps[k];
    }
    const Eigen::MatrixXd used = jacobian.leftCols(unknowns);
    Eigen::Vector4d step = Eigen::Vector4d::Zero();
    step.head(unknowns) = -(used.transpose() * used).ldlt().solve(used.transpose() * residuals);
    if (!step.allFinite()) return fit;
    // Halve a step that does not lower the cost.
    double scale = 1;
    for (; scale > 1e-3; scale *= 0.5) {
      if (SilhouetteResiduals(cameras, outlines, radius_m, parameters + scale * step, &trial) &&
          trial.squaredNorm() <= cost) {
        break;
      }
    }
    if (scale <= 1e-3) {
      fit.converged = true;  // no step lowers the cost: at the minimum
      break;
    }
    parameters += scale * step;
    residuals = trial;
    cost = residuals.squaredNorm();
    if ((scale * step).head<3>().norm() < 1e-10) {
      fit.converged = true;
      break;
    }
  }
  fit.centre = parameters.head<3>();
  fit.offset_px = parameters[3];
  fit.rms_px = std::sqrt(cost / fit.points);
  if (fit.points > unknowns) {
    const Eigen::MatrixXd used = jacobian.leftCols(unknowns);
    const Eigen::MatrixXd covariance =
        (used.transpose() * used).inverse() * (cost / (fit.points - unknowns));
    fit.covariance = covariance.topLeftCorner<3, 3>();
  }
  return fit;
}

// ---------------------------------------------------------------------------------------------
// The bed's surface

BedSurface::BedSurface(double cell_m) : cell_m_(cell_m) {
  CHUTELAB_CHECK(cell_m > 0, "bed surface cells must have a positive size");
}

std::pair<long, long> BedSurface::Cell(double x, double y) const {
  return {std::lround(std::floor(x / cell_m_)), std::lround(std::floor(y / cell_m_))};
}

void BedSurface::Add(const Eigen::Vector3d& world) {
  if (world.allFinite()) heights_[Cell(world.x(), world.y())].push_back(world.z());
}

double BedSurface::HeightAt(double x, double y) const {
  if (!std::isfinite(x) || !std::isfinite(y)) return std::nan("");
  const auto it = heights_.find(Cell(x, y));
  if (it == heights_.end() || it->second.size() < 3) return std::nan("");
  return Median(it->second);
}

bool BedSurface::RefusesPair(const Eigen::Vector3d& world, bool behind_bead, double max_depth_m,
                             double diameter_m) const {
  const double height = HeightAt(world.x(), world.y());
  if (!std::isfinite(height)) return behind_bead;
  return world.z() < height - max_depth_m || (behind_bead && world.z() > height + diameter_m);
}

}  // namespace chutelab::ptv
