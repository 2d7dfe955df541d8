// Model-guided detection of a 3-D target's dots: polarity and dot size from the start points, a
// background-normalised matched-filter contrast, and a search grown outward over the target.
#include "chutelab/calibration/target.h"

#include <fmt/format.h>
#include <Eigen/Dense>

#include <algorithm>
#include <cmath>
#include <map>
#include <numbers>
#include <opencv2/imgproc.hpp>

#include "chutelab/calibration/pinhole_fit.h"
#include "chutelab/core/error.h"
#include "dots_internal.h"
#include "fit_internal.h"

namespace chutelab::calibration {

bool TargetImageOptions::IsValid(std::string* why) const {
  auto fail = [&](const std::string& text) {
    if (why) *why = "target." + text;
    return false;
  };
  if (!(min_snr > 0)) return fail("min_snr: must be > 0");
  if (!(search_radius > 0 && search_radius < 0.5))
    return fail("search_radius: must be in (0, 0.5)");
  if (!(min_relative_diameter > 0 && max_relative_diameter > min_relative_diameter)) {
    return fail("min_relative_diameter/max_relative_diameter: need 0 < min < max");
  }
  if (!(max_aspect_ratio >= 1)) return fail("max_aspect_ratio: must be >= 1");
  if (!(residual_sigma > 0)) return fail("residual_sigma: must be > 0");
  if (!(max_residual_pitch > 0 && max_residual_pitch < 0.5)) {
    return fail("max_residual_pitch: must be in (0, 0.5)");
  }
  if (border_margin_px < 0) return fail("border_margin_px: must be >= 0");
  return true;
}

void TargetImageOptions::Read(const ConfigNode& node) {
  node.Get("min_snr", &min_snr);
  node.Get("search_radius", &search_radius);
  node.Get("min_relative_diameter", &min_relative_diameter);
  node.Get("max_relative_diameter", &max_relative_diameter);
  node.Get("max_aspect_ratio", &max_aspect_ratio);
  node.Get("residual_sigma", &residual_sigma);
  node.Get("max_residual_pitch", &max_residual_pitch);
  node.Get("border_margin_px", &border_margin_px);
  std::string why;
  if (!IsValid(&why)) throw InputError(node.source() + ": " + why);
}

std::string TargetImageSummary::BriefReport() const {
  std::map<std::string, int> by_rule;
  for (const auto& r : rejected) ++by_rule[r.rule.substr(0, r.rule.find(':'))];
  std::string refused;
  for (const auto& [rule, count] : by_rule) {
    refused += fmt::format("{}{} {}", refused.empty() ? "" : ", ", count, rule);
  }
  return fmt::format(
      "{} of {} target dots found ({} dots, {}, dot diameter {:.1f} px at the start points, "
      "noise {:.2f}); matching model {} RMS {:.3f} px after {} rounds; refused: {}",
      accepted, target_dots, std::string(EnumToString(kDotPolarityNames, polarity)),
      polarity_found ? "polarity found from the start points" : "polarity as set",
      start_diameter_px, noise, model, rms_px, rounds, refused.empty() ? "none" : refused);
}

namespace {

double Median(std::vector<double> v) {
  if (v.empty()) return 0;
  auto middle = v.begin() + v.size() / 2;
  std::nth_element(v.begin(), middle, v.end());
  return *middle;
}

int Odd(double x) { return std::max(3, static_cast<int>(std::lround(x)) | 1); }

// The image seen through a dot-sized matched filter: mean over a box of about the dot's
// diameter minus the mean over the ring around it (a step in the plate's brightness, a panel
// edge, cancels to first order), in units of the noise of that difference.
struct ContrastMap {
  cv::Mat plate;   // CV_32F, dots positive (polarity applied)
  cv::Mat smooth;  // 3x3 mean of plate
  cv::Mat ring;    // mean of the ring around each pixel: the local background
  cv::Mat snr;     // (box mean - ring mean) / its noise standard deviation
  double noise = 0;
};

ContrastMap MakeContrastMap(const cv::Mat& image, bool bright, double diameter, double pitch_px) {
  ContrastMap map;
  image.convertTo(map.plate, CV_32F, bright ? 1.0 : -1.0);
  const int a = Odd(diameter);
  const int b = a + 2 * std::max(2, static_cast<int>(std::lround(0.5 * diameter)));
  cv::Mat box_a, box_b;
  cv::blur(map.plate, box_a, {a, a}, {-1, -1}, cv::BORDER_REFLECT);
  cv::blur(map.plate, box_b, {b, b}, {-1, -1}, cv::BORDER_REFLECT);
  const double na = double(a) * a, nb = double(b) * b;
  map.ring = (box_b * nb - box_a * na) / (nb - na);
  // Pixel noise from the high-pass residual (image - 3x3 mean), whose variance is 8/9 of the
  // pixel variance for white noise, averaged over about two dot pitches.
  cv::blur(map.plate, map.smooth, {3, 3}, {-1, -1}, cv::BORDER_REFLECT);
  cv::Mat high = map.plate - map.smooth;
  cv::Mat variance;
  const int w = Odd(std::max(15.0, 2 * pitch_px));
  cv::blur(high.mul(high), variance, {w, w}, {-1, -1}, cv::BORDER_REFLECT);
  cv::Mat sigma;
  cv::sqrt(variance * (9.0 / 8.0), sigma);
  cv::max(sigma, 1e-3, sigma);
  const double scale = std::sqrt(1.0 / na + 1.0 / (nb - na));
  cv::divide(box_a - map.ring, sigma * scale, map.snr);
  std::vector<float> s(sigma.begin<float>(), sigma.end<float>());
  auto middle = s.begin() + s.size() / 2;
  std::nth_element(s.begin(), middle, s.end());
  map.noise = *middle;
  return map;
}

// The brightest and darkest excursions from the median in a window, in robust sigmas: which
// way the dot at a start point goes.
double BrightMinusDark(const cv::Mat& image, const Eigen::Vector2d& p, double radius) {
  const internal::Window w =
      internal::Clamp({static_cast<int>(p.x() - radius), static_cast<int>(p.y() - radius),
                       static_cast<int>(p.x() + radius) + 1, static_cast<int>(p.y() + radius) + 1},
                      image);
  if (w.x1 - w.x0 < 3 || w.y1 - w.y0 < 3) return 0;
  cv::Mat patch;
  image(cv::Rect(w.x0, w.y0, w.x1 - w.x0, w.y1 - w.y0)).convertTo(patch, CV_32F);
  cv::blur(patch, patch, {3, 3});
  std::vector<double> v(patch.begin<float>(), patch.end<float>());
  const double median = Median(v);
  double lo = 1e300, hi = -1e300;
  for (double x : v) {
    lo = std::min(lo, x);
    hi = std::max(hi, x);
  }
  return (hi - median) - (median - lo);
}

// What was found in a search window.
struct Found {
  bool ok = false;
  Eigen::Vector2d centre = Eigen::Vector2d::Zero();
  double snr = 0;
  double diameter = 0;
  std::string rule;
};

// The strongest contrast peak within `radius` of `predicted`; its blob (pixels above half its
// amplitude over the ring background, connected to the peak) gives its size and shape, and an
// elliptical Gaussian fit its centre.
Found FindDot(const ContrastMap& map, const Eigen::Vector2d& predicted, double radius,
              double start_diameter, const TargetImageOptions& options) {
  Found found;
  const cv::Mat& snr = map.snr;
  const int margin = options.border_margin_px + static_cast<int>(std::ceil(start_diameter));
  if (!(predicted.x() >= margin && predicted.y() >= margin &&
        predicted.x() <= snr.cols - 1 - margin && predicted.y() <= snr.rows - 1 - margin)) {
    found.rule = "outside the image";
    return found;
  }
  const internal::Window w =
      internal::Clamp({static_cast<int>(std::floor(predicted.x() - radius)),
                       static_cast<int>(std::floor(predicted.y() - radius)),
                       static_cast<int>(std::ceil(predicted.x() + radius)) + 1,
                       static_cast<int>(std::ceil(predicted.y() + radius)) + 1},
                      snr);
  int px = -1, py = -1;
  float best = -1e30f;
  for (int y = w.y0; y < w.y1; ++y) {
    const float* row = snr.ptr<float>(y);
    for (int x = w.x0; x < w.x1; ++x) {
      if (std::hypot(x - predicted.x(), y - predicted.y()) > radius) continue;
      if (row[x] > best) {
        best = row[x];
        px = x;
        py = y;
      }
    }
  }
  found.snr = best;
  if (px < 0 || best < options.min_snr) {
    found.rule = fmt::format("no dot: best contrast {:.1f} < SNR {:g}", best, options.min_snr);
    return found;
  }
  // Blob at half amplitude, grown from the peak inside the window.
  const double background = map.ring.at<float>(py, px);
  const double peak = map.smooth.at<float>(py, px);
  const double level = background + 0.5 * (peak - background);
  const int reach = static_cast<int>(std::ceil(options.max_relative_diameter * start_diameter));
  const internal::Window b =
      internal::Clamp({px - reach, py - reach, px + reach + 1, py + reach + 1}, snr);
  const int bw = b.x1 - b.x0, bh = b.y1 - b.y0;
  std::vector<char> in(static_cast<std::size_t>(bw) * bh, 0);
  std::vector<std::pair<int, int>> stack = {{px, py}};
  in[(py - b.y0) * bw + (px - b.x0)] = 1;
  double n = 0, sx = 0, sy = 0, sxx = 0, sxy = 0, syy = 0;
  bool touches = false;
  while (!stack.empty()) {
    const auto [x, y] = stack.back();
    stack.pop_back();
    n += 1;
    sx += x;
    sy += y;
    sxx += double(x) * x;
    sxy += double(x) * y;
    syy += double(y) * y;
    for (int dy = -1; dy <= 1; ++dy) {
      for (int dx = -1; dx <= 1; ++dx) {
        const int qx = x + dx, qy = y + dy;
        if (qx < b.x0 || qy < b.y0 || qx >= b.x1 || qy >= b.y1) {
          touches = true;
          continue;
        }
        char& flag = in[(qy - b.y0) * bw + (qx - b.x0)];
        if (flag || map.smooth.at<float>(qy, qx) <= level) continue;
        flag = 1;
        stack.push_back({qx, qy});
      }
    }
  }
  const Eigen::Vector2d mean(sx / n, sy / n);
  Eigen::Matrix2d shape;
  shape << sxx / n - mean.x() * mean.x(), sxy / n - mean.x() * mean.y(),
      sxy / n - mean.x() * mean.y(), syy / n - mean.y() * mean.y();
  shape += Eigen::Matrix2d::Identity() / 12.0;  // a one-pixel blob still has a size
  Eigen::SelfAdjointEigenSolver<Eigen::Matrix2d> eigen(shape);
  const Eigen::Vector2d lambda = eigen.eigenvalues().cwiseMax(1e-6);
  // The 3x3 smoothing widens a dot of diameter d to about d + 2 px at half amplitude.
  found.diameter = std::max(1.0, 2 * std::sqrt(n / std::numbers::pi) - 1.0);
  const double aspect = std::sqrt(lambda[1] / lambda[0]);
  if (touches || found.diameter > options.max_relative_diameter * start_diameter) {
    found.rule = fmt::format("size: blob {:.1f} px > {:g} x the start dots' {:.1f} px",
                             touches ? 2.0 * reach : found.diameter, options.max_relative_diameter,
                             start_diameter);
    return found;
  }
  if (found.diameter < options.min_relative_diameter * start_diameter) {
    found.rule = fmt::format("size: blob {:.1f} px < {:g} x the start dots' {:.1f} px",
                             found.diameter, options.min_relative_diameter, start_diameter);
    return found;
  }
  if (aspect > options.max_aspect_ratio) {
    found.rule = fmt::format("shape: aspect ratio {:.1f} > {:g}", aspect, options.max_aspect_ratio);
    return found;
  }
  // The centre: the contrast-weighted centroid over a round window of the measured size plus
  // 2 px, started at the matched-filter peak (sub-pixel by a parabola), on the image clipped at
  // the dot's plateau (the median over its half-amplitude blob): a glint on the dot (a saturated
  // spot on one side, common on real targets) then weighs no more than the rest of the dot.
  // Measured on the MyPTV rig (reprojection RMS over MyPTV's dots, cams 1-3): this centroid
  // 0.217, 0.254, 0.259 px; margins 1 / 2.5 px: 0.29-0.32 / 0.24-0.29 px; the elliptical
  // Gaussian fit on the clipped image 0.235, 0.338, 0.267 px; on the raw image, glints pull
  // the centres by up to 2 px.
  Eigen::Vector2d peak_at(px, py);
  if (px > 0 && py > 0 && px + 1 < snr.cols && py + 1 < snr.rows) {
    auto vertex = [](double l, double c, double r) {
      const double d = l - 2 * c + r;
      return d < 0 ? std::clamp(0.5 * (l - r) / d, -0.5, 0.5) : 0.0;
    };
    peak_at += Eigen::Vector2d(vertex(snr.at<float>(py, px - 1), best, snr.at<float>(py, px + 1)),
                               vertex(snr.at<float>(py - 1, px), best, snr.at<float>(py + 1, px)));
  }
  std::vector<double> blob_values;
  for (int y = b.y0; y < b.y1; ++y) {
    for (int x = b.x0; x < b.x1; ++x) {
      if (in[(y - b.y0) * bw + (x - b.x0)]) blob_values.push_back(map.plate.at<float>(y, x));
    }
  }
  const double plateau = std::max(level, Median(blob_values));
  cv::Mat patch;
  cv::min(map.plate(cv::Rect(b.x0, b.y0, bw, bh)), plateau, patch);
  const Eigen::Vector2d origin(b.x0, b.y0);
  const double d = std::clamp(found.diameter, 0.7 * start_diameter, 1.5 * start_diameter);
  const Eigen::Matrix2d round = Eigen::Matrix2d::Identity() * (d * d / 16);
  found.centre = origin + internal::Centroid(patch, peak_at - origin, round, 2.0, background);
  (void)mean;
  if ((found.centre - predicted).norm() > radius) {
    found.rule = fmt::format("too far: {:.1f} px from the prediction > {:.1f} px",
                             (found.centre - predicted).norm(), radius);
    return found;
  }
  found.ok = true;
  return found;
}

// The matching model for n accepted dots: as flexible as they allow.
std::unique_ptr<CameraModel> FitMatchingModel(const std::vector<CalibrationPoint>& points,
                                              cv::Size image_size, std::string* name) {
  if (points.size() >= 12) {
    const PinholeFitOptions fit = internal::MatchingPinholeOptions(points.size(), 30, 60);
    try {
      auto model = FitPinhole(points, image_size, fit, nullptr);
      *name = "pinhole " + fit.distortion.ToString();
      return model;
    } catch (const InputError&) {
      // too few dots or planes for a pinhole yet: the affine camera below
    }
  }
  *name = "affine";
  return internal::FitAffine(points);
}

}  // namespace

std::vector<CalibrationPoint> DetectTargetDots(const cv::Mat& image,
                                               const std::vector<Eigen::Vector3d>& target,
                                               const std::vector<CalibrationPoint>& start,
                                               const TargetImageOptions& options,
                                               TargetImageSummary* summary) {
  if (image.empty() || image.channels() != 1 ||
      (image.depth() != CV_8U && image.depth() != CV_16U)) {
    throw InputError("target detection: the image must be 8- or 16-bit single channel");
  }
  std::string why;
  if (!options.IsValid(&why)) throw InputError(why);
  if (start.size() < 4) {
    throw InputError(
        fmt::format("target detection: need at least 4 start points, got {}", start.size()));
  }
  const int n = static_cast<int>(target.size());
  if (n < 4) throw InputError("target detection: the target has fewer than 4 dots");
  // World pitch per target dot: the distance to its nearest neighbour.
  std::vector<double> pitch_w(n, 1e300);
  for (int i = 0; i < n; ++i) {
    for (int j = 0; j < n; ++j) {
      if (i != j) pitch_w[i] = std::min(pitch_w[i], (target[i] - target[j]).norm());
    }
  }
  const double median_pitch = Median(pitch_w);
  // Each start point must be a target dot.
  std::vector<int> start_dot(start.size(), -1);
  for (std::size_t s = 0; s < start.size(); ++s) {
    double best = 1e300;
    for (int i = 0; i < n; ++i) {
      const double d = (target[i] - start[s].world).norm();
      if (d < best) {
        best = d;
        start_dot[s] = i;
      }
    }
    if (best > 0.05 * median_pitch) {
      throw InputError(fmt::format(
          "start point {} (world {:.6g} {:.6g} {:.6g} m) is not a target dot: the nearest is "
          "{:.3g} "
          "m away (dot pitch {:.3g} m); the start and target files must use the same unit",
          s + 1, start[s].world.x(), start[s].world.y(), start[s].world.z(), best, median_pitch));
    }
  }
  std::unique_ptr<CameraModel> model = internal::FitAffine(start);
  auto local_pitch_px = [&](int t, const CameraModel& m) {
    // Projected distance to the nearest target dot, along any direction: the Jacobian's smaller
    // singular value times the world pitch bounds it from below.
    const Eigen::Matrix<double, 2, 3> j = m.ProjectJacobian(target[t]);
    const Eigen::JacobiSVD<Eigen::Matrix<double, 2, 3>> svd(j);
    const double along = svd.singularValues()[1] * pitch_w[t];
    return along > 0 ? along : svd.singularValues()[0] * pitch_w[t];
  };

  // Polarity and dot size from the start points.
  TargetImageSummary local;
  local.target_dots = n;
  local.start_points = static_cast<int>(start.size());
  int bright_votes = 0, dark_votes = 0;
  for (std::size_t s = 0; s < start.size(); ++s) {
    const double score =
        BrightMinusDark(image, start[s].pixel, 0.35 * local_pitch_px(start_dot[s], *model));
    if (score > 0) ++bright_votes;
    if (score < 0) ++dark_votes;
  }
  const DotPolarity seen = bright_votes >= dark_votes ? DotPolarity::kBright : DotPolarity::kDark;
  DotPolarity polarity = options.polarity;
  if (polarity == DotPolarity::kAuto) {
    polarity = seen;
    local.polarity_found = true;
  } else if (polarity != seen &&
             std::max(bright_votes, dark_votes) >= 2 * std::min(bright_votes, dark_votes) + 2) {
    throw InputError(fmt::format(
        "calibration.detection.polarity = {}, but the dots at {} of the {} start points are {}: "
        "set calibration.detection.polarity={} (or auto)",
        std::string(EnumToString(kDotPolarityNames, polarity)), std::max(bright_votes, dark_votes),
        start.size(), std::string(EnumToString(kDotPolarityNames, seen)),
        std::string(EnumToString(kDotPolarityNames, seen))));
  }
  local.polarity = polarity;
  const bool bright = polarity == DotPolarity::kBright;
  // Dot diameter at the start points, measured with a provisional filter of a quarter pitch.
  double pitch_px_start = 0;
  {
    std::vector<double> p;
    for (std::size_t s = 0; s < start.size(); ++s)
      p.push_back(local_pitch_px(start_dot[s], *model));
    pitch_px_start = Median(p);
  }
  TargetImageOptions loose = options;
  loose.min_relative_diameter = 1e-3;
  loose.max_relative_diameter = 0.4 * pitch_px_start / std::max(1.0, 0.25 * pitch_px_start);
  double start_diameter = 0.25 * pitch_px_start;
  {
    const ContrastMap provisional = MakeContrastMap(image, bright, start_diameter, pitch_px_start);
    std::vector<double> diameters;
    for (std::size_t s = 0; s < start.size(); ++s) {
      const Found f =
          FindDot(provisional, start[s].pixel, 0.35 * pitch_px_start, start_diameter, loose);
      if (f.ok) diameters.push_back(f.diameter);
    }
    if (diameters.size() < 4) {
      throw InputError(fmt::format(
          "target detection: only {} of the {} start points have a {} dot within {:.0f} px; check "
          "the start file's pixels and calibration.detection.polarity",
          diameters.size(), start.size(), std::string(EnumToString(kDotPolarityNames, polarity)),
          0.35 * pitch_px_start));
    }
    start_diameter = std::max(1.5, Median(diameters));
  }
  local.start_diameter_px = start_diameter;
  const ContrastMap map = MakeContrastMap(image, bright, start_diameter, pitch_px_start);
  local.noise = map.noise;

  // Growth: accepted dots, and for the others the last thing the search found.
  std::vector<Found> state(n);
  std::vector<char> accepted(n, 0);
  for (std::size_t s = 0; s < start.size(); ++s) {
    const int t = start_dot[s];
    const Found f = FindDot(map, start[s].pixel, 0.35 * pitch_px_start, start_diameter, options);
    state[t] = f;
    accepted[t] = f.ok;
  }
  auto accepted_points = [&] {
    std::vector<CalibrationPoint> points;
    for (int t = 0; t < n; ++t) {
      if (accepted[t]) points.push_back({state[t].centre, target[t]});
    }
    return points;
  };
  {
    const auto points = accepted_points();
    if (points.size() < 4) {
      throw InputError(
          fmt::format("target detection: only {} of the {} start points have a dot nearby",
                      points.size(), start.size()));
    }
    model = internal::FitAffine(points);
  }
  double max_span = 0;
  for (int i = 0; i < n; ++i) max_span = std::max(max_span, (target[i] - target[0]).norm());
  std::string model_name = "affine";
  double reach = 0;
  for (int round = 1; round <= 200; ++round) {
    reach += 1.5 * median_pitch;
    int added = 0;
    std::vector<int> frontier;
    for (int t = 0; t < n; ++t) {
      if (accepted[t]) continue;
      double nearest = 1e300;
      for (int u = 0; u < n; ++u) {
        if (accepted[u]) nearest = std::min(nearest, (target[t] - target[u]).norm());
      }
      if (nearest <= reach) frontier.push_back(t);
    }
    for (int t : frontier) {
      const Eigen::Vector2d predicted = model->Project(target[t]);
      if (!predicted.allFinite()) {
        state[t].rule = "outside the image";
        continue;
      }
      Found f = FindDot(map, predicted, options.search_radius * local_pitch_px(t, *model),
                        start_diameter, options);
      if (f.ok) {
        // A dot already taken by another target dot (a prediction a pitch off) is refused.
        for (int u = 0; u < n; ++u) {
          if (accepted[u] && (state[u].centre - f.centre).norm() < 0.5 * start_diameter) {
            f.ok = false;
            f.rule = fmt::format("claimed: the dot found is target dot {}'s", u + 1);
            break;
          }
        }
      }
      state[t] = f;
      if (f.ok) {
        accepted[t] = 1;
        ++added;
      }
    }
    local.rounds = round;
    if (added > 0) model = FitMatchingModel(accepted_points(), image.size(), &model_name);
    if (added == 0 && reach > max_span + 2 * median_pitch) break;
  }
  // Accepted dots far off the final model were taken from the wrong place.
  for (int pass = 0; pass < 2; ++pass) {
    std::vector<double> residuals;
    for (int t = 0; t < n; ++t) {
      if (accepted[t]) residuals.push_back((model->Project(target[t]) - state[t].centre).norm());
    }
    const double sigma = 1.4826 * Median(residuals);
    bool dropped = false;
    for (int t = 0; t < n; ++t) {
      if (!accepted[t]) continue;
      const double r = (model->Project(target[t]) - state[t].centre).norm();
      const double limit = std::max(options.residual_sigma * sigma,
                                    options.max_residual_pitch * local_pitch_px(t, *model));
      if (r > limit) {
        accepted[t] = 0;
        state[t].rule =
            fmt::format("residual: {:.2f} px from the matching model > {:.2f} px", r, limit);
        dropped = true;
      }
    }
    if (!dropped) break;
    model = FitMatchingModel(accepted_points(), image.size(), &model_name);
  }
  std::vector<CalibrationPoint> points = accepted_points();
  double sum_sq = 0;
  for (const auto& p : points) sum_sq += (model->Project(p.world) - p.pixel).squaredNorm();
  local.accepted = static_cast<int>(points.size());
  local.rms_px = points.empty() ? 0 : std::sqrt(sum_sq / points.size());
  local.model = model_name;
  for (int t = 0; t < n; ++t) {
    if (accepted[t]) continue;
    TargetDotRejection r;
    r.target_index = t;
    r.world = target[t];
    r.predicted = model->Project(target[t]);
    r.snr = state[t].snr;
    r.residual_px = state[t].diameter > 0 ? (state[t].centre - r.predicted).norm() : -1;
    r.rule = state[t].rule.empty() ? "not reached from the start points" : state[t].rule;
    local.rejected.push_back(r);
  }
  if (summary) *summary = std::move(local);
  return points;
}

}  // namespace chutelab::calibration
