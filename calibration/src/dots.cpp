// Dot detection: background normalisation, threshold, blob checks, sub-pixel centres.
#include "chutelab/calibration/dots.h"

#include <fmt/format.h>
#include <Eigen/Dense>

#include <algorithm>
#include <cmath>
#include <numbers>
#include <opencv2/imgproc.hpp>

#include "chutelab/core/error.h"
#include "dots_internal.h"

namespace chutelab::calibration {

bool DotDetectionOptions::IsValid(std::string* why) const {
  auto fail = [&](const std::string& text) {
    if (why) *why = "detection." + text;
    return false;
  };
  if (!(min_diameter_px >= 1)) return fail("min_diameter_px: must be >= 1");
  if (!(max_diameter_px > min_diameter_px))
    return fail("max_diameter_px: must be > min_diameter_px");
  if (!(max_aspect_ratio >= 1)) return fail("max_aspect_ratio: must be >= 1");
  if (!(min_fill > 0 && max_fill > min_fill)) return fail("min_fill/max_fill: need 0 < min < max");
  if (!(min_relative_diameter >= 0 && max_relative_diameter > min_relative_diameter)) {
    return fail("min_relative_diameter/max_relative_diameter: need 0 <= min < max");
  }
  if (!(max_shape_mismatch > 0)) return fail("max_shape_mismatch: must be > 0");
  if (border_margin_px < 0) return fail("border_margin_px: must be >= 0");
  if (!(threshold >= 0 && threshold < 1)) return fail("threshold: must be in [0, 1)");
  return true;
}

void ReadDotDetectionOptions(const ConfigNode& node, DotDetectionOptions* options) {
  node.GetEnum("polarity", &options->polarity, kDotPolarityNames);
  node.GetEnum("centre", &options->centre, kDotCentreNames);
  node.Get("min_diameter_px", &options->min_diameter_px);
  node.Get("max_diameter_px", &options->max_diameter_px);
  node.Get("max_aspect_ratio", &options->max_aspect_ratio);
  node.Get("min_fill", &options->min_fill);
  node.Get("max_fill", &options->max_fill);
  node.Get("min_relative_diameter", &options->min_relative_diameter);
  node.Get("max_relative_diameter", &options->max_relative_diameter);
  node.Get("max_shape_mismatch", &options->max_shape_mismatch);
  node.Get("border_margin_px", &options->border_margin_px);
  node.Get("threshold", &options->threshold);
  std::string why;
  if (!options->IsValid(&why)) throw InputError(node.SourceFor(why) + ": " + why);
}

namespace {

// Block maximum (or minimum) over factor x factor tiles: a fast, dot-preserving reduction.
cv::Mat Pool(const cv::Mat& image, int factor, bool maximum) {
  const int rows = (image.rows + factor - 1) / factor, cols = (image.cols + factor - 1) / factor;
  cv::Mat out(rows, cols, CV_32F, cv::Scalar(maximum ? -1e30 : 1e30));
  for (int y = 0; y < image.rows; ++y) {
    const float* in = image.ptr<float>(y);
    float* o = out.ptr<float>(y / factor);
    for (int x = 0; x < image.cols; ++x) {
      float& v = o[x / factor];
      v = maximum ? std::max(v, in[x]) : std::min(v, in[x]);
    }
  }
  return out;
}

cv::Mat Smooth(const cv::Mat& small, int k, cv::Size full) {
  cv::Mat out;
  cv::GaussianBlur(small, out, {0, 0}, 0.5 * k);
  cv::resize(out, out, full, 0, 0, cv::INTER_LINEAR);
  return out;
}

// Normalised contrast: 0 on the plate, ~1 at the dots' peak, independent of illumination.
// Background: a grey closing (dark dots) or opening (bright dots) wider than any dot; the dot
// contrast d = |image - background| is then divided by its local peak envelope, so vignetting
// and uneven light cancel. Both are computed on a block-pooled image for speed.
cv::Mat NormalisedContrast(const cv::Mat& image, const DotDetectionOptions& options) {
  cv::Mat plate;
  image.convertTo(plate, CV_32F);
  const bool dark = options.polarity == DotPolarity::kDark;
  const double kernel_px = 1.5 * options.max_diameter_px;
  const int factor = std::max(1, static_cast<int>(kernel_px / 12));
  const int k = std::max(3, static_cast<int>(std::ceil(kernel_px / factor)) | 1);
  const cv::Mat element = cv::getStructuringElement(cv::MORPH_RECT, {k, k});
  cv::Mat small = Pool(plate, factor, dark);
  cv::Mat background;
  cv::morphologyEx(small, background, dark ? cv::MORPH_CLOSE : cv::MORPH_OPEN, element);
  background = Smooth(background, k, plate.size());
  cv::Mat contrast = dark ? background - plate : plate - background;
  cv::Mat envelope;
  cv::dilate(Pool(contrast, factor, true), envelope, element);
  envelope = Smooth(envelope, k, plate.size());
  double max_envelope = 0;
  cv::minMaxLoc(envelope, nullptr, &max_envelope);
  cv::max(envelope, std::max(1e-6, 0.1 * max_envelope), envelope);
  cv::divide(contrast, envelope, contrast);
  return contrast;
}

}  // namespace

namespace internal {

Window Clamp(const Window& w, const cv::Mat& image) {
  return {std::max(0, w.x0), std::max(0, w.y0), std::min(image.cols, w.x1),
          std::min(image.rows, w.y1)};
}

// Median of the contrast in an annulus (radii in px) around `centre`: the local background.
double LocalBackground(const cv::Mat& contrast, const Eigen::Vector2d& centre, double inner,
                       double outer) {
  const Window w =
      Clamp({static_cast<int>(centre.x() - outer) - 1, static_cast<int>(centre.y() - outer) - 1,
             static_cast<int>(centre.x() + outer) + 2, static_cast<int>(centre.y() + outer) + 2},
            contrast);
  std::vector<float> values;
  for (int y = w.y0; y < w.y1; ++y) {
    const float* row = contrast.ptr<float>(y);
    for (int x = w.x0; x < w.x1; ++x) {
      const double r = std::hypot(x - centre.x(), y - centre.y());
      if (r >= inner && r <= outer) values.push_back(row[x]);
    }
  }
  if (values.empty()) return 0;
  auto middle = values.begin() + values.size() / 2;
  std::nth_element(values.begin(), middle, values.end());
  return *middle;
}

// Intensity-weighted centroid of (contrast - background) inside the ellipse `shape` (moment
// covariance, grown by `margin` px), re-centred twice so the window is symmetric.
Eigen::Vector2d Centroid(const cv::Mat& contrast, Eigen::Vector2d centre,
                         const Eigen::Matrix2d& shape, double margin, double background) {
  Eigen::SelfAdjointEigenSolver<Eigen::Matrix2d> eigen(shape);
  // Semi-axes of the uniform ellipse with this covariance: 2 sqrt(lambda), plus the margin.
  const Eigen::Vector2d axes = (2 * eigen.eigenvalues().cwiseMax(0).cwiseSqrt()).array() + margin;
  const Eigen::Matrix2d v = eigen.eigenvectors();
  const double reach = axes.maxCoeff() + 1;
  for (int pass = 0; pass < 3; ++pass) {
    const Window w = Clamp({static_cast<int>(std::floor(centre.x() - reach)),
                            static_cast<int>(std::floor(centre.y() - reach)),
                            static_cast<int>(std::ceil(centre.x() + reach)) + 1,
                            static_cast<int>(std::ceil(centre.y() + reach)) + 1},
                           contrast);
    double sum = 0, sx = 0, sy = 0;
    for (int y = w.y0; y < w.y1; ++y) {
      const float* row = contrast.ptr<float>(y);
      for (int x = w.x0; x < w.x1; ++x) {
        const Eigen::Vector2d d = v.transpose() * Eigen::Vector2d(x - centre.x(), y - centre.y());
        if ((d.array() / axes.array()).square().sum() > 1) continue;
        const double weight = row[x] - background;
        sum += weight;
        sx += weight * x;
        sy += weight * y;
      }
    }
    if (!(sum > 0)) break;
    centre = {sx / sum, sy / sum};
  }
  return centre;
}

// Least-squares fit of background + amplitude * exp(-q/2), q = d^T P d with P the inverse
// covariance, by Levenberg-Marquardt on the pixels of a window around the dot.
Eigen::Vector2d GaussianCentre(const cv::Mat& contrast, const Eigen::Vector2d& start,
                               const Eigen::Matrix2d& shape, double margin, double background,
                               double peak) {
  // A flat-topped dot is matched best by a Gaussian of similar second moments.
  const Eigen::Matrix2d inverse = shape.inverse();
  Eigen::Matrix<double, 7, 1> p;
  p << start.x(), start.y(), inverse(0, 0), inverse(0, 1), inverse(1, 1), peak - background,
      background;
  Eigen::SelfAdjointEigenSolver<Eigen::Matrix2d> eigen(shape);
  const double reach = 2 * std::sqrt(eigen.eigenvalues().maxCoeff()) + margin + 1;
  const Window w = Clamp({static_cast<int>(std::floor(start.x() - reach)),
                          static_cast<int>(std::floor(start.y() - reach)),
                          static_cast<int>(std::ceil(start.x() + reach)) + 1,
                          static_cast<int>(std::ceil(start.y() + reach)) + 1},
                         contrast);
  using Vector7 = Eigen::Matrix<double, 7, 1>;
  using Matrix7 = Eigen::Matrix<double, 7, 7>;
  // One pass over the window gives the cost and, when asked, the normal equations (J^T J in its
  // lower half, which is all the LDLT reads): one exp per pixel and trial.
  auto evaluate = [&](const Vector7& q, Matrix7* jtj, Vector7* jtr) {
    double cost = 0;
    if (jtj) jtj->setZero();
    if (jtr) jtr->setZero();
    for (int y = w.y0; y < w.y1; ++y) {
      const float* row = contrast.ptr<float>(y);
      for (int x = w.x0; x < w.x1; ++x) {
        const double dx = x - q[0], dy = y - q[1];
        const double quad = q[2] * dx * dx + 2 * q[3] * dx * dy + q[4] * dy * dy;
        const double e = std::exp(-0.5 * quad);
        const double r = q[6] + q[5] * e - row[x];
        cost += r * r;
        if (jtj) {
          Vector7 j;
          const double ae = q[5] * e;
          j << ae * (q[2] * dx + q[3] * dy), ae * (q[3] * dx + q[4] * dy), -0.5 * ae * dx * dx,
              -ae * dx * dy, -0.5 * ae * dy * dy, e, 1;
          for (int a = 0; a < 7; ++a) {
            for (int b = 0; b <= a; ++b) (*jtj)(a, b) += j[a] * j[b];
          }
          *jtr += j * r;
        }
      }
    }
    return cost;
  };
  double lambda = 1e-3;
  Matrix7 jtj, trial_jtj;
  Vector7 jtr, trial_jtr;
  double cost = evaluate(p, &jtj, &jtr);
  for (int iteration = 0; iteration < 50; ++iteration) {
    Matrix7 damped = jtj;
    damped.diagonal() *= 1 + lambda;
    const Vector7 step = damped.ldlt().solve(-jtr);
    if (!step.allFinite()) break;
    const Vector7 trial = p + step;
    // Most trials are accepted, so their normal equations are formed in the same pass.
    const double trial_cost = evaluate(trial, &trial_jtj, &trial_jtr);
    if (trial_cost < cost) {
      p = trial;
      cost = trial_cost;
      jtj = trial_jtj;
      jtr = trial_jtr;
      lambda = std::max(1e-9, lambda * 0.3);
      // 1e-4 px is 80 times below the best centre error measured (0.008 px); converging to
      // 1e-7 px cost 40 % of a plate's detection and changed no figure in the fourth digit.
      if (step.head<2>().norm() < 1e-4) break;
    } else {
      lambda *= 10;
      if (lambda > 1e8) break;
    }
  }
  const Eigen::Vector2d centre = p.head<2>();
  // A fit that wandered off (bad shape, neighbour in the window) keeps the start.
  if (!centre.allFinite() || (centre - start).norm() > 0.5 * reach) return start;
  return centre;
}

}  // namespace internal

DotPolarity DetectPolarity(const cv::Mat& image) {
  if (image.empty() || image.channels() != 1 ||
      (image.depth() != CV_8U && image.depth() != CV_16U)) {
    throw InputError("dot detection: the image must be 8- or 16-bit single channel");
  }
  cv::Mat plate, local;
  image.convertTo(plate, CV_32F);
  cv::blur(plate, plate, {3, 3});
  cv::blur(plate, local, {31, 31});
  plate -= local;
  std::vector<float> values(plate.begin<float>(), plate.end<float>());
  const std::size_t n = values.size();
  auto at = [&](double q) {
    auto it = values.begin() + static_cast<std::ptrdiff_t>(q * (n - 1));
    std::nth_element(values.begin(), it, values.end());
    return static_cast<double>(*it);
  };
  const double median = at(0.5), high = at(0.999), low = at(0.001);
  return high - median >= median - low ? DotPolarity::kBright : DotPolarity::kDark;
}

using internal::Centroid;
using internal::GaussianCentre;
using internal::LocalBackground;

std::vector<Dot> DetectDots(const cv::Mat& image, const DotDetectionOptions& options,
                            DotDetectionSummary* summary) {
  if (image.empty() || image.channels() != 1 ||
      (image.depth() != CV_8U && image.depth() != CV_16U)) {
    throw InputError("dot detection: the image must be 8- or 16-bit single channel");
  }
  std::string why;
  if (!options.IsValid(&why)) throw InputError(why);
  DotDetectionOptions resolved = options;
  if (resolved.polarity == DotPolarity::kAuto) resolved.polarity = DetectPolarity(image);
  const cv::Mat contrast = NormalisedContrast(image, resolved);

  double threshold = options.threshold;
  if (threshold <= 0) {
    cv::Mat scaled;
    contrast.convertTo(scaled, CV_8U, 255.0);  // saturates outside [0, 1]
    threshold = cv::threshold(scaled, scaled, 0, 255, cv::THRESH_BINARY | cv::THRESH_OTSU) / 255.0;
    threshold = std::clamp(threshold, 0.1, 0.9);
  }
  cv::Mat mask = contrast > threshold;
  cv::Mat labels, stats, centroids;
  const int count = cv::connectedComponentsWithStats(mask, labels, stats, centroids, 8, CV_32S);

  DotDetectionSummary local;
  local.threshold = threshold;
  local.blobs = count - 1;
  std::vector<Dot> dots;
  const double min_area = std::numbers::pi / 4 * options.min_diameter_px * options.min_diameter_px;
  const double max_area = std::numbers::pi / 4 * options.max_diameter_px * options.max_diameter_px;
  for (int label = 1; label < count; ++label) {
    const int x0 = stats.at<int>(label, cv::CC_STAT_LEFT);
    const int y0 = stats.at<int>(label, cv::CC_STAT_TOP);
    const int width = stats.at<int>(label, cv::CC_STAT_WIDTH);
    const int height = stats.at<int>(label, cv::CC_STAT_HEIGHT);
    const int area = stats.at<int>(label, cv::CC_STAT_AREA);
    const int margin = options.border_margin_px;
    if (x0 <= margin || y0 <= margin || x0 + width >= image.cols - margin ||
        y0 + height >= image.rows - margin) {
      ++local.dropped_border;
      continue;
    }
    if (area < min_area || area > max_area) {
      ++local.dropped_size;
      continue;
    }
    // Second moments of the blob.
    double sx = 0, sy = 0, sxx = 0, sxy = 0, syy = 0, peak = 0;
    for (int y = y0; y < y0 + height; ++y) {
      const int* row = labels.ptr<int>(y);
      const float* c = contrast.ptr<float>(y);
      for (int x = x0; x < x0 + width; ++x) {
        if (row[x] != label) continue;
        sx += x;
        sy += y;
        sxx += double(x) * x;
        sxy += double(x) * y;
        syy += double(y) * y;
        peak = std::max(peak, double(c[x]));
      }
    }
    const Eigen::Vector2d mean(sx / area, sy / area);
    Eigen::Matrix2d shape;
    shape << sxx / area - mean.x() * mean.x(), sxy / area - mean.x() * mean.y(),
        sxy / area - mean.x() * mean.y(), syy / area - mean.y() * mean.y();
    // Pixel quantisation adds 1/12 px^2 to each variance of a uniform blob.
    Eigen::SelfAdjointEigenSolver<Eigen::Matrix2d> eigen(shape);
    const Eigen::Vector2d lambda = eigen.eigenvalues().cwiseMax(1e-6);
    const double aspect = std::sqrt(lambda[1] / lambda[0]);
    const double fill = area / (4 * std::numbers::pi * std::sqrt(lambda[0] * lambda[1]));
    if (aspect > options.max_aspect_ratio || fill < options.min_fill || fill > options.max_fill) {
      ++local.dropped_shape;
      continue;
    }
    {
      // Symmetric difference between the blob and its moment ellipse.
      const Eigen::Matrix2d inverse = (4 * shape).inverse();
      int mismatch = 0;
      const int pad = 2;
      for (int y = std::max(0, y0 - pad); y < std::min(image.rows, y0 + height + pad); ++y) {
        const int* row = labels.ptr<int>(y);
        for (int x = std::max(0, x0 - pad); x < std::min(image.cols, x0 + width + pad); ++x) {
          const Eigen::Vector2d d(x - mean.x(), y - mean.y());
          const bool in_ellipse = d.dot(inverse * d) <= 1;
          if (in_ellipse != (row[x] == label)) ++mismatch;
        }
      }
      if (mismatch > options.max_shape_mismatch * area) {
        ++local.dropped_shape;
        continue;
      }
    }
    Dot dot;
    dot.diameter_px = 2 * std::sqrt(area / std::numbers::pi);
    dot.aspect_ratio = aspect;
    dot.contrast = peak;
    // The window reaches past the blur of the dot edge.
    const double window_margin = std::max(2.0, 0.25 * dot.diameter_px);
    const double radius = 0.5 * dot.diameter_px * std::sqrt(aspect);
    const double background =
        LocalBackground(contrast, mean, radius + window_margin + 1, radius + window_margin + 4);
    if (options.centre == DotCentre::kGaussian) {
      dot.centre = GaussianCentre(contrast, mean, shape, window_margin, background, peak);
    } else {
      dot.centre = Centroid(contrast, mean, shape, window_margin, background);
    }
    dots.push_back(dot);
  }
  // Size relative to the typical dot.
  if (!dots.empty()) {
    std::vector<double> diameters;
    for (const auto& d : dots) diameters.push_back(d.diameter_px);
    auto middle = diameters.begin() + diameters.size() / 2;
    std::nth_element(diameters.begin(), middle, diameters.end());
    const double median = *middle;
    const auto end = std::remove_if(dots.begin(), dots.end(), [&](const Dot& d) {
      return d.diameter_px < options.min_relative_diameter * median ||
             d.diameter_px > options.max_relative_diameter * median;
    });
    local.dropped_relative_size = static_cast<int>(dots.end() - end);
    dots.erase(end, dots.end());
  }
  if (summary) *summary = local;
  return dots;
}

}  // namespace chutelab::calibration
