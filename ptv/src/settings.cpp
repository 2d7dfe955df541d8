#include "chutelab/ptv/settings.h"

#include <fmt/format.h>

#include <algorithm>
#include <cmath>
#include <cstdint>

#include "chutelab/core/error.h"

namespace chutelab::ptv {

namespace {

// Share of particles with an overlapping image (another within 2 px in some camera) above which
// one matching pass loses too many of them and the iterative reconstruction is chosen. At 0.005
// ppp (17 % overlapping) bench/RESULTS.md (issue 14) measures the reconstruction at 0.993-0.997
// yield against 0.992 for one pass; at 0.008 ppp where the particles are (26 %, issue 35's
// sequence) 0.989 against 0.952; a sparse 0.001 ppp (4 %) keeps one pass and its speed.
constexpr double kOverlapShareForIpr = 0.1;
constexpr int kDensityTilePx = 32;
// A band is widened to 1 px when it would admit a false candidate in fewer than one band in
// four: the wider band then costs almost no ambiguity and holds imperfect calibrations
// (MyPTV's real frames need 1 px).
constexpr double kSparseFalsePerBand = 0.25;

// Triplet residual accepted: this many times the probe's median residual, at least kMinResidualPx
// (Defaults.IssueSequence measures the position tail with and without).
constexpr double kResidualPerMedian = 10, kMinResidualPx = 0.1;

std::string Round(double v) { return fmt::format("{:.3g}", v); }

}  // namespace

double SceneMeasurement::FalseCandidatesPerPx() const {
  return std::max(0.0, band_candidates - triplets_per_particle) / probe_band_px;
}

std::string SceneMeasurement::BriefReport() const {
  return fmt::format(
      "{} sample frames: background {:.1f} counts, noise {:.2f}, {:.5f} particles/px over the "
      "frame, {:.5f} where the particles are ({:.1f} % with an overlapping image), {:.1f} % "
      "clipped peaks, median peak {:.0f}; probe band {:.1f} px: {:.2f} candidates per band "
      "({:.3f} false per px of band), triplet residual median {:.3f} px; calibration RMS {:.3f} "
      "px",
      frames, background_counts, noise_counts, ppp, local_ppp, 100 * overlap_share,
      100 * clipped_share, median_peak_counts, probe_band_px, band_candidates,
      FalseCandidatesPerPx(), residual_median_px, calibration_rms_px);
}

void MeasureLevels(std::span<const cv::Mat> frames, Polarity polarity, SceneMeasurement* m) {
  std::vector<double> medians, noises;
  for (const cv::Mat& f : frames) {
    if (f.empty()) continue;
    const int bins = f.depth() == CV_8U ? 256 : 65536;
    std::vector<std::int64_t> hist(bins, 0);
    std::int64_t n = 0;
    for (int r = 0; r < f.rows; ++r) {
      if (f.depth() == CV_8U) {
        const std::uint8_t* row = f.ptr<std::uint8_t>(r);
        for (int c = 0; c < f.cols; ++c) ++hist[row[c]];
      } else {
        const std::uint16_t* row = f.ptr<std::uint16_t>(r);
        for (int c = 0; c < f.cols; ++c) ++hist[row[c]];
      }
      n += f.cols;
    }
    auto quantile = [&](double q) {
      const std::int64_t want = static_cast<std::int64_t>(q * static_cast<double>(n));
      std::int64_t seen = 0;
      for (int v = 0; v < bins; ++v) {
        seen += hist[v];
        if (seen > want) return static_cast<double>(v);
      }
      return static_cast<double>(bins - 1);
    };
    const double median = quantile(0.5);
    // The particles sit on the bright (dark) side; the other side of the histogram is noise.
    const double spread =
        polarity == Polarity::kBright ? median - quantile(0.1587) : quantile(0.8413) - median;
    medians.push_back(median);
    noises.push_back(std::max(spread, 0.5));  // 8-bit noise below 1 count rounds away
  }
  if (medians.empty()) return;
  std::nth_element(medians.begin(), medians.begin() + medians.size() / 2, medians.end());
  std::nth_element(noises.begin(), noises.begin() + noises.size() / 2, noises.end());
  m->background_counts = medians[medians.size() / 2];
  m->noise_counts = noises[noises.size() / 2];
}

void MeasureDetections(std::span<const std::array<std::vector<Particle2D>, 3>> detected,
                       cv::Size size, SceneMeasurement* m) {
  std::int64_t count = 0, clipped = 0;
  std::vector<float> peaks;
  for (const auto& frame : detected) {
    for (const auto& camera : frame) {
      for (const Particle2D& p : camera) {
        ++count;
        clipped += p.clipped;
        peaks.push_back(p.peak);
      }
    }
  }
  m->frames = static_cast<int>(detected.size());
  const double pixels = 3.0 * static_cast<double>(detected.size()) * size.area();
  m->ppp = pixels > 0 ? static_cast<double>(count) / pixels : 0;
  // Where the particles are: a particle's tile mates, n (n - 1) over n (a Poisson tile of mean
  // lambda gives lambda), per tile area. Edge tiles are cut by the image: their true area.
  const int tiles_x = (size.width + kDensityTilePx - 1) / kDensityTilePx;
  const int tiles_y = (size.height + kDensityTilePx - 1) / kDensityTilePx;
  double mates = 0, weight = 0;
  std::vector<int> tiles;
  for (const auto& frame : detected) {
    for (const auto& camera : frame) {
      tiles.assign(static_cast<std::size_t>(tiles_x) * tiles_y, 0);
      for (const Particle2D& p : camera) {
        const int tx = std::clamp(static_cast<int>(p.x) / kDensityTilePx, 0, tiles_x - 1);
        const int ty = std::clamp(static_cast<int>(p.y) / kDensityTilePx, 0, tiles_y - 1);
        ++tiles[static_cast<std::size_t>(ty) * tiles_x + tx];
      }
      for (int ty = 0; ty < tiles_y; ++ty) {
        for (int tx = 0; tx < tiles_x; ++tx) {
          const double n = tiles[static_cast<std::size_t>(ty) * tiles_x + tx];
          if (n == 0) continue;
          const double area =
              static_cast<double>(std::min(kDensityTilePx, size.width - tx * kDensityTilePx)) *
              std::min(kDensityTilePx, size.height - ty * kDensityTilePx);
          mates += n * (n - 1) / area;
          weight += n;
        }
      }
    }
  }
  m->local_ppp = weight > 0 ? mates / weight : 0;
  m->overlap_share = 1 - std::exp(-3 * M_PI * 4 * m->local_ppp);
  m->clipped_share = count > 0 ? static_cast<double>(clipped) / count : 0;
  if (!peaks.empty()) {
    std::nth_element(peaks.begin(), peaks.begin() + peaks.size() / 2, peaks.end());
    m->median_peak_counts = peaks[peaks.size() / 2];
  }
}

void MeasureMatching(std::span<const calibration::CameraModel* const> cameras,
                     std::span<const std::array<std::vector<Particle2D>, 3>> detected,
                     SceneMeasurement* m) {
  m->calibration_rms_px = 0;
  for (const calibration::CameraModel* c : cameras) {
    m->calibration_rms_px = std::max(m->calibration_rms_px, c->statistics().rms_px);
  }
  CorrespondenceOptions probe;
  probe.tolerance_px = m->probe_band_px;
  probe.max_residual_px = 0.75 * m->probe_band_px;
  probe.keep_pairs = false;
  const Matcher matcher({cameras.begin(), cameras.end()}, probe);
  CorrespondenceStats stats;
  std::vector<double> residuals;
  std::int64_t first_camera = 0;
  for (const auto& frame : detected) {
    first_camera += static_cast<std::int64_t>(frame[0].size());
    for (const Match3D& match : matcher.Match(frame, &stats))
      residuals.push_back(match.residual_px);
  }
  m->band_candidates = stats.MeanBandCandidates();
  m->triplets_per_particle =
      first_camera > 0 ? static_cast<double>(stats.triplets) / first_camera : 0;
  m->residual_median_px = -1;
  if (!residuals.empty()) {
    std::nth_element(residuals.begin(), residuals.begin() + residuals.size() / 2, residuals.end());
    m->residual_median_px = residuals[residuals.size() / 2];
  }
}

std::vector<ChosenSetting> ChooseDetection(const SceneMeasurement& m,
                                           const std::set<std::string>& given,
                                           bool background_images, DetectionOptions* o) {
  std::vector<ChosenSetting> log;
  if (!background_images && m.background_counts >= 0 &&
      !given.count("detection.background_level")) {
    o->background_level = m.background_counts;
    log.push_back({"detection.background_level", Round(o->background_level),
                   "median pixel of the sample frames"});
  }
  if (!given.count("detection.threshold") && m.background_counts >= 0) {
    // 6 noise sigmas keep noise peaks out (about 1e-9 per pixel); a tenth of the typical peak
    // keeps the flanks of bright neighbours from making peaks of their own.
    const double by_noise = 6 * m.noise_counts, by_peak = 0.1 * m.median_peak_counts;
    o->threshold = std::max({by_noise, by_peak, 3.0});
    log.push_back({"detection.threshold", Round(o->threshold),
                   fmt::format("max(6 x noise {:.2f}, 0.1 x median peak {:.0f}, 3) counts",
                               m.noise_counts, m.median_peak_counts)});
  }
  return log;
}

void ChooseMatching(const SceneMeasurement& m, const std::set<std::string>& given,
                    CorrespondenceOptions* o, std::vector<ChosenSetting>* log) {
  const double false_per_px = m.FalseCandidatesPerPx();
  if (!given.count("correspondence.tolerance_px")) {
    // The band the centres and the calibration need: the true candidate lies within a few
    // residuals of the curve.
    const double need = std::max({0.5, 4 * m.residual_median_px, 3 * m.calibration_rms_px});
    double band = need;
    std::string why =
        fmt::format("max(0.5, 4 x triplet residual median {:.3f}, 3 x calibration RMS {:.3f}) px",
                    m.residual_median_px, m.calibration_rms_px);
    if (false_per_px * 1.0 <= kSparseFalsePerBand && band < 1.0) {
      band = 1.0;
      why += fmt::format(", widened to 1 px: sparse ({:.3f} false candidates per 1 px band)",
                         false_per_px);
    }
    band = std::min(band, 2.0);
    o->tolerance_px = std::round(band * 20) / 20;
    log->push_back({"correspondence.tolerance_px", Round(o->tolerance_px), why});
    if (!given.count("correspondence.max_residual_px")) {
      // A correct triplet's residual is set by the centre noise (chi with 3 degrees of freedom:
      // its 1e-4 quantile is about 3 x its median); one built on a merged or wrong image is off
      // by a fraction of a pixel. 10 x the median (at least 0.1 px and 3 x the calibration RMS)
      // keeps the first and cuts the second: they come back as pairs of their clean images.
      const double by_data = std::max(
          {kMinResidualPx, kResidualPerMedian * m.residual_median_px, 3 * m.calibration_rms_px});
      o->max_residual_px = std::min(0.8 * o->tolerance_px, by_data);
      log->push_back({"correspondence.max_residual_px", Round(o->max_residual_px),
                      fmt::format("min(0.8 x the band, max(0.1, 10 x triplet residual median "
                                  "{:.3f}, 3 x calibration RMS {:.3f})) px",
                                  m.residual_median_px, m.calibration_rms_px)});
    }
  }
  if (!given.count("correspondence.ipr_passes")) {
    // Clipped peaks do not refuse it: its particle models are fitted on the unclipped flanks.
    const bool dense = m.overlap_share >= kOverlapShareForIpr;
    o->ipr_passes = dense ? 4 : 0;
    log->push_back(
        {"correspondence.ipr_passes", std::to_string(o->ipr_passes),
         fmt::format("{:.1f} % of the particles with an overlapping image {} {:.0f} % ({:.4f} "
                     "particles/px where they are, {:.4f} over the frame)",
                     100 * m.overlap_share, dense ? ">=" : "<", 100 * kOverlapShareForIpr,
                     m.local_ppp, m.ppp)});
  }
  if (!given.count("correspondence.keep_pairs")) {
    o->keep_pairs = true;
    // One pass: a pair must be unambiguous in its band. With iterative reconstruction (dense
    // seeding) its own pair ghost control applies; unique pairs would lose 4 % of the yield.
    o->pairs_unique_in_band = o->ipr_passes == 0;
    log->push_back(
        {"correspondence.keep_pairs", "true",
         o->pairs_unique_in_band
             ? fmt::format("pairs_unique_in_band: a pair only when it is the sole candidate in "
                           "its band ({:.3f} false candidates per px of band)",
                           false_per_px)
             : "with the iterative reconstruction's pair ghost control"});
  }
}

}  // namespace chutelab::ptv
