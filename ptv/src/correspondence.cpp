#include "chutelab/ptv/correspondence.h"

#include <fmt/format.h>
#include <Eigen/Geometry>

#include <algorithm>
#include <array>
#include <cmath>
#include <iterator>
#include <limits>
#include <numbers>

#include "chutelab/core/error.h"
#include "point_grid.h"

namespace chutelab::ptv {

using calibration::CalibratedVolume;
using calibration::CameraModel;

bool CorrespondenceOptions::IsValid(std::string* why) const {
  auto fail = [why](const std::string& message) {
    if (why) *why = message;
    return false;
  };
  if (!(tolerance_px > 0 && tolerance_px <= 20)) {
    return fail(fmt::format("tolerance_px = {}: must be in (0, 20]", tolerance_px));
  }
  if (!(max_residual_px > 0)) {
    return fail(fmt::format("max_residual_px = {}: must be > 0", max_residual_px));
  }
  if (line_samples < 2 || line_samples > 200) {
    return fail(fmt::format("line_samples = {}: must be in [2, 200]", line_samples));
  }
  if (!(hidden_radius_px >= 0)) {
    return fail(fmt::format("hidden_radius_px = {}: must be >= 0", hidden_radius_px));
  }
  if (!(min_pair_angle_deg >= 0 && min_pair_angle_deg < 90)) {
    return fail(fmt::format("min_pair_angle_deg = {}: must be in [0, 90)", min_pair_angle_deg));
  }
  if (!(volume_margin_m >= 0)) {
    return fail(fmt::format("volume_margin_m = {}: must be >= 0", volume_margin_m));
  }
  if (ipr_passes < 0 || ipr_passes > 10) {
    return fail(fmt::format("ipr_passes = {}: must be in [0, 10]", ipr_passes));
  }
  if (!(particle_sigma_px == 0 || (particle_sigma_px >= 0.2 && particle_sigma_px <= 10))) {
    return fail(fmt::format("particle_sigma_px = {}: must be 0 (estimate) or in [0.2, 10]",
                            particle_sigma_px));
  }
  if (!(ipr_first_residual_scale > 0 && ipr_first_residual_scale <= 1)) {
    return fail(
        fmt::format("ipr_first_residual_scale = {}: must be in (0, 1]", ipr_first_residual_scale));
  }
  if (ipr_pairs_from_pass < 1 || ipr_pairs_from_pass > 10) {
    return fail(fmt::format("ipr_pairs_from_pass = {}: must be in [1, 10]", ipr_pairs_from_pass));
  }
  if (!(ipr_prune_overlap_px >= 0 && ipr_prune_overlap_px <= 5)) {
    return fail(fmt::format("ipr_prune_overlap_px = {}: must be in [0, 5]", ipr_prune_overlap_px));
  }
  if (!(ipr_fragment_reach_px >= 0 && ipr_fragment_reach_px <= 5)) {
    return fail(
        fmt::format("ipr_fragment_reach_px = {}: must be in [0, 5]", ipr_fragment_reach_px));
  }
  if (!(ipr_fragment_intensity >= 0 && ipr_fragment_intensity <= 1)) {
    return fail(
        fmt::format("ipr_fragment_intensity = {}: must be in [0, 1]", ipr_fragment_intensity));
  }
  if (!(ipr_min_pair_intensity >= 0 && ipr_min_pair_intensity < 1)) {
    return fail(
        fmt::format("ipr_min_pair_intensity = {}: must be in [0, 1)", ipr_min_pair_intensity));
  }
  return true;
}

namespace {

// Viewing direction of a camera at a world point: the null space of d(pixel)/d(world).
Eigen::Vector3d ViewDirection(const CameraModel& camera, const Eigen::Vector3d& world) {
  const Eigen::Matrix<double, 2, 3> j = camera.ProjectJacobian(world);
  const Eigen::Vector3d d = j.row(0).transpose().cross(j.row(1).transpose());
  const double n = d.norm();
  return n > 0 ? Eigen::Vector3d(d / n) : Eigen::Vector3d::Zero();
}

double AngleDeg(const Eigen::Vector3d& a, const Eigen::Vector3d& b) {
  const double c = std::clamp(std::abs(a.dot(b)), 0.0, 1.0);
  return std::acos(c) * 180.0 / std::numbers::pi;
}

bool InsideImage(const CameraModel& camera, const Eigen::Vector2d& px, double margin) {
  const cv::Size s = camera.image_size();
  return px.x() >= -0.5 + margin && px.y() >= -0.5 + margin && px.x() <= s.width - 0.5 - margin &&
         px.y() <= s.height - 0.5 - margin;
}

// Distance from q to segment ab and the parameter t in [0, 1] of the nearest point.
double SegmentDistance(const Eigen::Vector2d& q, const Eigen::Vector2d& a, const Eigen::Vector2d& b,
                       double* t) {
  const Eigen::Vector2d ab = b - a;
  const double len2 = ab.squaredNorm();
  double s = len2 > 0 ? (q - a).dot(ab) / len2 : 0.0;
  s = std::clamp(s, 0.0, 1.0);
  *t = s;
  return (a + s * ab - q).norm();
}

struct Candidate {
  double cost;
  std::array<int, 3> particle;
  Eigen::Vector3d world;
  bool behind_bead = false;  // a pair whose third image is explained only as behind a bead
  bool operator<(const Candidate& o) const {
    if (cost != o.cost) return cost < o.cost;
    return particle < o.particle;
  }
};

// A projected line of sight: the exact 3-D samples and their images in one other camera.
struct EpipolarCurve {
  std::vector<Eigen::Vector3d> world;
  std::vector<Eigen::Vector2d> image;
};

// Image particles binned in a dense grid of 4 px cells (compressed rows), for walking along
// epipolar curves: each query touches only the few cells around a point.
class ImageGrid {
 public:
  void Build(const std::vector<Eigen::Vector2d>& points, cv::Size size) {
    cols_ = std::max(1, (size.width + kCell - 1) / kCell + 2);
    rows_ = std::max(1, (size.height + kCell - 1) / kCell + 2);
    start_.assign(static_cast<std::size_t>(cols_) * rows_ + 1, 0);
    cell_of_.resize(points.size());
    for (std::size_t i = 0; i < points.size(); ++i) {
      cell_of_[i] = CellIndex(points[i]);
      ++start_[cell_of_[i] + 1];
    }
    for (std::size_t c = 1; c < start_.size(); ++c) start_[c] += start_[c - 1];
    index_.resize(points.size());
    std::vector<int> fill(start_.begin(), start_.end() - 1);
    for (std::size_t i = 0; i < points.size(); ++i)
      index_[fill[cell_of_[i]]++] = static_cast<int>(i);
  }
  // Calls visit(index) for the particles in cells overlapping the square centre +- r.
  template <class Visit>
  void ForEachNear(const Eigen::Vector2d& centre, double r, Visit&& visit) const {
    const int x0 = Clamp(Cell(centre.x() - r), cols_), x1 = Clamp(Cell(centre.x() + r), cols_);
    const int y0 = Clamp(Cell(centre.y() - r), rows_), y1 = Clamp(Cell(centre.y() + r), rows_);
    for (int y = y0; y <= y1; ++y) {
      for (int x = x0; x <= x1; ++x) {
        const int c = y * cols_ + x;
        for (int k = start_[c]; k < start_[c + 1]; ++k) visit(index_[k]);
      }
    }
  }

 private:
  static constexpr int kCell = 4;
  // Cell 0 and the last hold everything outside the image (clamped).
  static int Cell(double v) { return static_cast<int>(std::floor(v / kCell)) + 1; }
  static int Clamp(int c, int n) { return std::clamp(c, 0, n - 1); }
  int CellIndex(const Eigen::Vector2d& p) const {
    return Clamp(Cell(p.y()), rows_) * cols_ + Clamp(Cell(p.x()), cols_);
  }
  int cols_ = 1, rows_ = 1;
  std::vector<int> start_, index_, cell_of_;
};

// Particles of `grid` within `tolerance` of the curve, with the 3-D point on the line of sight
// at their depth. Best (closest) hit per particle.
void CurveHits(const EpipolarCurve& curve, const ImageGrid& grid,
               const std::vector<Eigen::Vector2d>& points, double tolerance,
               const std::vector<char>* excluded,
               std::vector<std::pair<int, Eigen::Vector3d>>* hits) {
  hits->clear();
  thread_local std::vector<std::pair<int, double>> best;  // (particle, distance) per hit
  best.clear();
  constexpr double kStep = 3.0;  // px between queries along a segment
  for (std::size_t s = 0; s + 1 < curve.image.size(); ++s) {
    const Eigen::Vector2d& a = curve.image[s];
    const Eigen::Vector2d& b = curve.image[s + 1];
    const int steps = std::max(1, static_cast<int>(std::ceil((b - a).norm() / kStep)));
    const double reach = 0.5 * kStep + tolerance;
    for (int k = 0; k <= steps; ++k) {
      grid.ForEachNear(a + (b - a) * (static_cast<double>(k) / steps), reach, [&](int j) {
        if (excluded && (*excluded)[j]) return;
        double t = 0;
        const double d = SegmentDistance(points[j], a, b, &t);
        if (d > tolerance) return;
        const Eigen::Vector3d world = curve.world[s] + t * (curve.world[s + 1] - curve.world[s]);
        for (std::size_t h = 0; h < best.size(); ++h) {
          if (best[h].first == j) {
            if (d < best[h].second) {
              best[h].second = d;
              (*hits)[h].second = world;
            }
            return;
          }
        }
        best.emplace_back(j, d);
        hits->emplace_back(j, world);
      });
    }
  }
}

}  // namespace

CalibratedVolume CheckRig(std::span<const CameraModel* const> cameras,
                          std::span<const std::string> names) {
  CHUTELAB_CHECK(cameras.size() == names.size(), "one name per camera");
  if (cameras.empty()) throw InputError("ptv: no cameras");
  CalibratedVolume common = cameras[0]->volume();
  for (std::size_t c = 1; c < cameras.size(); ++c) {
    const CalibratedVolume& v = cameras[c]->volume();
    common.min = common.min.cwiseMax(v.min);
    common.max = common.max.cwiseMin(v.max);
    if ((common.max - common.min).minCoeff() <= 0) {
      throw InputError(fmt::format(
          "{}: its calibrated volume does not overlap that of {} (camera files from different "
          "rigs?)",
          names[c], names[0]));
    }
  }
  const Eigen::Vector3d centre = common.Centre();
  for (std::size_t c = 0; c < cameras.size(); ++c) {
    const Eigen::Vector2d px = cameras[c]->Project(centre);
    if (!px.allFinite() || !InsideImage(*cameras[c], px, 0)) {
      throw InputError(fmt::format(
          "{}: the centre of the common calibrated volume ({:.4f}, {:.4f}, {:.4f}) m projects "
          "outside its image (camera files from different rigs?)",
          names[c], centre.x(), centre.y(), centre.z()));
    }
  }
  // Lines of sight must cross at a useful angle for at least one pair of cameras.
  double best = 0;
  std::vector<Eigen::Vector3d> dirs;
  for (const CameraModel* cam : cameras) dirs.push_back(ViewDirection(*cam, centre));
  for (std::size_t a = 0; a < dirs.size(); ++a) {
    for (std::size_t b = a + 1; b < dirs.size(); ++b)
      best = std::max(best, AngleDeg(dirs[a], dirs[b]));
  }
  if (cameras.size() >= 2 && best < 5.0) {
    throw InputError(fmt::format(
        "{}: lines of sight of all cameras are nearly parallel (largest angle {:.1f} deg < 5 deg); "
        "depth cannot be resolved",
        names[0], best));
  }
  return common;
}

Matcher::Matcher(std::vector<const CameraModel*> cameras, CorrespondenceOptions options,
                 std::vector<cv::Mat> masks)
    : cameras_(std::move(cameras)), options_(options), masks_(std::move(masks)) {
  std::string why;
  if (!options_.IsValid(&why)) throw InputError("ptv.correspondence." + why);
  if (cameras_.size() != 3) {
    throw InputError(fmt::format("ptv: three cameras are needed, got {}", cameras_.size()));
  }
  if (!masks_.empty() && masks_.size() != cameras_.size()) {
    throw InputError("ptv: one ROI mask per camera (or none)");
  }
  std::vector<std::string> names;
  for (const CameraModel* cam : cameras_) names.push_back(cam->name());
  common_volume_ = CheckRig(cameras_, names);
}

namespace {

// Greedy acceptance, lowest cost first: a candidate is taken when every detection it names is
// still `available(camera, index)`, and `take(camera, index)` then claims them. All three
// stages of a matching (triplets, pairs, shared images) accept this way; they differ only in
// what a detection being free means.
template <class Available, class Take>
std::int64_t AcceptGreedy(std::vector<Candidate>* candidates, int camera_count,
                          Available&& available, Take&& take, std::vector<Match3D>* matches) {
  std::sort(candidates->begin(), candidates->end());
  std::int64_t accepted = 0;
  for (const Candidate& cand : *candidates) {
    const auto& p = cand.particle;
    bool free = true;
    for (int c = 0; c < 3; ++c) free = free && (p[c] < 0 || available(c, p[c]));
    if (!free) continue;
    for (int c = 0; c < 3; ++c) {
      if (p[c] >= 0) take(c, p[c]);
    }
    matches->push_back(
        {cand.world, static_cast<float>(cand.cost), p, camera_count, 0, cand.behind_bead});
    ++accepted;
  }
  return accepted;
}

// One frame's detections as the matching stages search them, with the rig they are matched on.
class FrameSearch {
 public:
  FrameSearch(const std::vector<const CameraModel*>& cameras, const CorrespondenceOptions& options,
              const std::vector<cv::Mat>& masks, const CalibratedVolume& volume,
              std::span<const std::vector<Particle2D>> particles, CorrespondenceStats* stats)
      : cameras_(cameras),
        all_{cameras[0], cameras[1], cameras[2]},
        options_(options),
        masks_(masks),
        volume_(volume),
        stats_(*stats) {
    for (int c = 0; c < 3; ++c) {
      pts_[c].resize(particles[c].size());
      for (std::size_t i = 0; i < pts_[c].size(); ++i) {
        pts_[c][i] = Eigen::Vector2d(particles[c][i].x, particles[c][i].y);
      }
      grids_[c].Build(pts_[c], 4.0);
      image_grids_[c].Build(pts_[c], cameras_[c]->image_size());
    }
  }
  std::size_t size(int camera) const { return pts_[camera].size(); }

  // Triplets within `max_residual_px`.
  std::vector<Candidate> Triplets(double max_residual_px);
  // Pairs of two cameras whose absence from the third is explained (see PairAbsence), among
  // the detections not `used`.
  std::vector<Candidate> Pairs(const std::array<std::vector<char>, 3>& used,
                               std::span<const ForegroundView> images);
  // Triplets of a detection not `used` in one camera with detections of which at least one is
  // used in the other two (merged images).
  std::vector<Candidate> MergedTriplets(const std::array<std::vector<char>, 3>& used);

 private:
  // The line of sight of `px` in camera `from`, projected into camera `to`.
  bool MakeCurve(int from, const Eigen::Vector2d& px, int to, EpipolarCurve* curve) const;
  bool Inside(const calibration::TriangulatedPoint& tp) const {
    return tp.converged && tp.world.allFinite() &&
           volume_.Contains(tp.world, options_.volume_margin_m);
  }
  // Why is a pair missing from the third camera? Outside its image or mask, or hidden under
  // another particle image; or, in a bed, behind a bead (which the caller checks against the
  // bed); otherwise it is most likely a ghost.
  enum class Absence { kUnexplained, kExplained, kBehindBead };
  Absence PairAbsence(int third, const Eigen::Vector3d& world,
                      std::span<const ForegroundView> images) const;

  const std::vector<const CameraModel*>& cameras_;
  const std::array<const CameraModel*, 3> all_;
  const CorrespondenceOptions& options_;
  const std::vector<cv::Mat>& masks_;
  const CalibratedVolume& volume_;
  CorrespondenceStats& stats_;
  std::array<std::vector<Eigen::Vector2d>, 3> pts_;
  std::array<internal::PointGrid<2>, 3> grids_;
  std::array<ImageGrid, 3> image_grids_;
  EpipolarCurve curve_, back_;
  std::vector<std::pair<int, Eigen::Vector3d>> hits_, back_hits_;
};

bool FrameSearch::MakeCurve(int from, const Eigen::Vector2d& px, int to,
                            EpipolarCurve* curve) const {
  const calibration::LineOfSight los = calibration::ComputeLineOfSight(
      *cameras_[from], px, options_.line_samples, options_.volume_margin_m);
  curve->world.clear();
  curve->image.clear();
  if (!los.converged || los.samples.size() < 2) return false;
  for (const Eigen::Vector3d& w : los.samples) {
    const Eigen::Vector2d q = cameras_[to]->Project(w);
    if (!q.allFinite()) continue;
    curve->world.push_back(w);
    curve->image.push_back(q);
  }
  return curve->image.size() >= 2;
}

std::vector<Candidate> FrameSearch::Triplets(double max_residual_px) {
  const double tol = options_.tolerance_px;
  std::vector<Candidate> candidates;
  for (std::size_t i = 0; i < pts_[0].size(); ++i) {
    if (!MakeCurve(0, pts_[0][i], 1, &curve_)) continue;
    CurveHits(curve_, image_grids_[1], pts_[1], tol, nullptr, &hits_);
    ++stats_.band_curves;
    stats_.band_hits += static_cast<std::int64_t>(hits_.size());
    for (const auto& hit : hits_) {
      const int j = hit.first;  // not a structured binding: the lambda captures it (clang 14)
      const Eigen::Vector2d q = cameras_[2]->Project(hit.second);
      if (!q.allFinite()) continue;
      grids_[2].ForEachWithin(q, 2.0 * tol, [&](int k, double) {
        const std::array<Eigen::Vector2d, 3> px{pts_[0][i], pts_[1][j], pts_[2][k]};
        const calibration::TriangulatedPoint tp = calibration::Triangulate(all_, px);
        ++stats_.triplet_candidates;
        if (!Inside(tp) || !(tp.rms_residual_px <= max_residual_px)) return;
        candidates.push_back({tp.rms_residual_px, {static_cast<int>(i), j, k}, tp.world});
      });
    }
  }
  return candidates;
}

FrameSearch::Absence FrameSearch::PairAbsence(int third, const Eigen::Vector3d& world,
                                              std::span<const ForegroundView> images) const {
  const Eigen::Vector2d q = cameras_[third]->Project(world);
  if (!q.allFinite() || !InsideImage(*cameras_[third], q, 1.0)) return Absence::kExplained;
  const int qx = static_cast<int>(std::lround(q.x())), qy = static_cast<int>(std::lround(q.y()));
  if (!masks_.empty() && !masks_[third].empty() && masks_[third].at<std::uint8_t>(qy, qx) == 0) {
    return Absence::kExplained;
  }
  const ForegroundView* v = images.empty() ? nullptr : &images[third];
  if (v != nullptr && v->image) {
    const cv::Mat none;
    return SignalAt(*v->image, v->background ? *v->background : none, *v->detection, q.x(), q.y()) >
                   v->detection->threshold
               ? Absence::kExplained
               : Absence::kUnexplained;
  }
  if (grids_[third].Nearest(q, options_.hidden_radius_px) >= 0) return Absence::kExplained;
  if (v != nullptr && v->opaque != nullptr && qx < v->opaque->cols && qy < v->opaque->rows) {
    const cv::Mat& bgr = *v->opaque;
    const cv::Scalar pixel = bgr.depth() == CV_16U ? cv::Scalar(bgr.at<cv::Vec3w>(qy, qx))
                                                   : cv::Scalar(bgr.at<cv::Vec3b>(qy, qx));
    if ((pixel[0] + pixel[1] + pixel[2]) / 3 >= v->opaque_level) return Absence::kBehindBead;
  }
  return Absence::kUnexplained;
}

std::vector<Candidate> FrameSearch::Pairs(const std::array<std::vector<char>, 3>& used,
                                          std::span<const ForegroundView> images) {
  const double tol = options_.tolerance_px;
  std::vector<Candidate> candidates;
  const std::array<std::array<int, 3>, 3> combos{{{0, 1, 2}, {0, 2, 1}, {1, 2, 0}}};
  for (const auto& [a, b, third] : combos) {
    const std::array<const CameraModel*, 2> two{cameras_[a], cameras_[b]};
    for (std::size_t i = 0; i < pts_[a].size(); ++i) {
      if (used[a][i]) continue;
      if (!MakeCurve(a, pts_[a][i], b, &curve_)) continue;
      CurveHits(curve_, image_grids_[b], pts_[b], tol, &used[b], &hits_);
      if (options_.pairs_unique_in_band && hits_.size() != 1) continue;
      for (const auto& [j, world_guess] : hits_) {
        const std::array<Eigen::Vector2d, 2> px{pts_[a][i], pts_[b][j]};
        const calibration::TriangulatedPoint tp = calibration::Triangulate(two, px);
        ++stats_.pair_candidates;
        if (!Inside(tp) || !(tp.rms_residual_px <= options_.max_residual_px)) continue;
        if (AngleDeg(ViewDirection(*cameras_[a], tp.world), ViewDirection(*cameras_[b], tp.world)) <
            options_.min_pair_angle_deg) {
          continue;
        }
        const Absence absence = PairAbsence(third, tp.world, images);
        if (absence == Absence::kUnexplained) continue;
        if (options_.pairs_unique_in_band) {
          // And the other way: i must be the only free candidate in the band of j.
          if (!MakeCurve(b, pts_[b][j], a, &back_)) continue;
          CurveHits(back_, image_grids_[a], pts_[a], tol, &used[a], &back_hits_);
          if (back_hits_.size() != 1 || back_hits_[0].first != static_cast<int>(i)) continue;
        }
        std::array<int, 3> p{-1, -1, -1};
        p[a] = static_cast<int>(i);
        p[b] = j;
        candidates.push_back({tp.rms_residual_px, p, tp.world, absence == Absence::kBehindBead});
      }
    }
  }
  return candidates;
}

std::vector<Candidate> FrameSearch::MergedTriplets(const std::array<std::vector<char>, 3>& used) {
  const double tol = options_.tolerance_px;
  std::vector<Candidate> candidates;
  for (int a = 0; a < 3; ++a) {
    const int b = (a + 1) % 3, c3 = (a + 2) % 3;
    for (std::size_t i = 0; i < pts_[a].size(); ++i) {
      if (used[a][i]) continue;
      if (!MakeCurve(a, pts_[a][i], b, &curve_)) continue;
      CurveHits(curve_, image_grids_[b], pts_[b], tol, nullptr, &hits_);
      for (const auto& hit : hits_) {
        const int j = hit.first;  // captured below, so not a structured binding
        const Eigen::Vector2d q = cameras_[c3]->Project(hit.second);
        if (!q.allFinite()) continue;
        grids_[c3].ForEachWithin(q, 2.0 * tol, [&](int k, double) {
          if (!used[b][j] && !used[c3][k]) return;  // not a merged case
          std::array<Eigen::Vector2d, 3> px;
          px[a] = pts_[a][i];
          px[b] = pts_[b][j];
          px[c3] = pts_[c3][k];
          const calibration::TriangulatedPoint tp = calibration::Triangulate(all_, px);
          if (!Inside(tp) || !(tp.rms_residual_px <= options_.max_residual_px)) return;
          std::array<int, 3> p{-1, -1, -1};
          p[a] = static_cast<int>(i);
          p[b] = j;
          p[c3] = k;
          candidates.push_back({tp.rms_residual_px, p, tp.world});
        });
      }
    }
  }
  return candidates;
}

}  // namespace

std::vector<Match3D> Matcher::MatchOnce(std::span<const std::vector<Particle2D>> particles,
                                        CorrespondenceStats* stats,
                                        std::span<const ForegroundView> images, bool keep_pairs,
                                        bool share_merged_images, double max_residual_px) const {
  CorrespondenceStats local;
  FrameSearch search(cameras_, options_, masks_, common_volume_, particles, &local);
  std::array<std::vector<char>, 3> used;
  for (int c = 0; c < 3; ++c) used[c].assign(search.size(c), 0);
  auto is_free = [&](int c, int i) { return !used[c][i]; };
  auto take = [&](int c, int i) { used[c][i] = 1; };
  std::vector<Match3D> matches;
  std::vector<Candidate> candidates = search.Triplets(max_residual_px);
  local.triplets = AcceptGreedy(&candidates, 3, is_free, take, &matches);
  if (keep_pairs) {
    candidates = search.Pairs(used, images);
    local.pairs += AcceptGreedy(&candidates, 2, is_free, take, &matches);
  }
  if (share_merged_images) {
    // Particles seen cleanly in one camera whose images merged with a neighbour's in the other
    // two: those two detections are already used, and may be shared by a second particle.
    std::array<std::vector<char>, 3> shared, fresh;
    for (int c = 0; c < 3; ++c) {
      shared[c].assign(search.size(c), 0);
      fresh[c].assign(search.size(c), 0);
    }
    candidates = search.MergedTriplets(used);
    // A used detection may be shared once; a free one is taken.
    auto shareable = [&](int c, int i) {
      return used[c][i] ? !shared[c][i] && !fresh[c][i] : true;
    };
    auto share = [&](int c, int i) {
      if (used[c][i]) {
        shared[c][i] = 1;
      } else {
        used[c][i] = 1;
        fresh[c][i] = 1;
      }
    };
    local.shared += AcceptGreedy(&candidates, 3, shareable, share, &matches);
  }
  if (stats) stats->Add(local);
  return matches;
}

namespace {

// Median Gaussian radius of the detected peaks: ln(signal) across a sampled Gaussian peak has
// second difference -1 / sigma^2 per axis. Clipped peaks tell it from their flanks instead: two
// unclipped pixels on one side of the centre x0, at d1 and d2, differ in ln(signal) by
// ((d2 - x0)^2 - (d1 - x0)^2) / (2 sigma^2). 0 if too few peaks can tell.
double EstimateSigma(const ForegroundView& view, std::span<const Particle2D> particles) {
  const cv::Mat none;
  const cv::Mat& background = view.background ? *view.background : none;
  auto at = [&](int c, int r) { return SignalAt(*view.image, background, *view.detection, c, r); };
  auto clipped = [&](int c, int r) { return IsClipped(*view.image, *view.detection, c, r); };
  std::vector<double> sigmas, flanks;
  for (const Particle2D& p : particles) {
    const int c = static_cast<int>(std::lround(p.x)), r = static_cast<int>(std::lround(p.y));
    if (!clipped(c, r) && !clipped(c - 1, r) && !clipped(c + 1, r) && !clipped(c, r - 1) &&
        !clipped(c, r + 1)) {
      const float b = at(c, r), a = at(c - 1, r), e = at(c + 1, r), u = at(c, r - 1),
                  d = at(c, r + 1);
      if (!(a > 0 && b > 0 && e > 0 && u > 0 && d > 0)) continue;
      const double dx = std::log(a) - 2.0 * std::log(b) + std::log(e);
      const double dy = std::log(u) - 2.0 * std::log(b) + std::log(d);
      if (dx < 0 && dy < 0) sigmas.push_back(std::sqrt(-2.0 / (dx + dy)));
      continue;
    }
    if (sigmas.size() >= 5) continue;  // the unclipped estimate will do
    for (int axis = 0; axis < 2; ++axis) {
      const double x0 = axis == 0 ? p.x - c : p.y - r;
      for (int side : {-1, 1}) {
        const int c1 = axis == 0 ? c + side : c, r1 = axis == 0 ? r : r + side;
        const int c2 = axis == 0 ? c + 2 * side : c, r2 = axis == 0 ? r : r + 2 * side;
        if (clipped(c1, r1) || clipped(c2, r2)) continue;
        const float s1 = at(c1, r1), s2 = at(c2, r2);
        if (!(s2 > 0 && s1 > s2)) continue;
        const double d1 = side - x0, d2 = 2 * side - x0;
        const double sq = (d2 * d2 - d1 * d1) / (2 * (std::log(s1) - std::log(s2)));
        if (sq > 0) flanks.push_back(std::sqrt(sq));
      }
    }
  }
  std::vector<double>& use = sigmas.size() >= 5 ? sigmas : flanks;
  if (use.size() < 5) return 0;
  auto middle = use.begin() + use.size() / 2;
  std::nth_element(use.begin(), middle, use.end());
  // The samples are pixel integrals: a Gaussian of radius s sampled so has about s^2 + 1/12 px^2,
  // and the models are pixel-integrated (issue 35's clipped sequence: ghosts 0.57 -> 0.47 %).
  return std::sqrt(std::max(0.09, *middle * *middle - 1.0 / 12));
}

// Pixel-integrated unit Gaussian of radius sigma centred at x0, over the kSide pixels at
// integer positions first, first + 1, ...: e[k], and its derivatives in x0 and in sigma.
template <int kSide>
void PixelProfile(int first, double x0, double sigma, double* e, double* de_dx0, double* de_ds) {
  const double s = std::sqrt(2.0) * sigma, norm = std::sqrt(std::numbers::pi);
  for (int k = 0; k < kSide; ++k) {
    const double up = (first + k - x0 + 0.5) / s, um = (first + k - x0 - 0.5) / s;
    const double gp = std::exp(-up * up), gm = std::exp(-um * um);
    e[k] = 0.5 * (std::erf(up) - std::erf(um));
    de_dx0[k] = -(gp - gm) / (norm * s);
    de_ds[k] = -(up * gp - um * gm) / (norm * sigma);
  }
}

// A true particle's projection lies within the accepted triplet residual (about 0.1 px) of its
// image; a fit that moves it further is pulled by a neighbour's image (or fits a ghost onto a
// real particle), and the projected centre is kept. Issue 35's clipped sequence: 1 px loses
// 0.3 % of the unclipped run's yield, 0.1 px 0.25 % of the clipped one's, 0.25 px neither.
constexpr double kMaxRefitShiftPx = 0.25;
// The radius fitted per particle stays within this factor of the frame's median either way.
constexpr double kRadiusRange = 1.6;
// Another detection within this of a particle's image: its radius is not fitted.
constexpr double kCrowdedPx = 3.0;

// The model of one particle image fitted to the frame around (cx, cy) on the pixels within 2 px:
// its amplitude, its radius if `fit_radius`, and its centre if `fit_centre` (where the 3x3 around
// it holds clipped pixels; those carry no information and are left out). Pixels brighter than
// their neighbour towards the centre (by `rise_margin`) belong to another image and are left
// out as well. Starts from `amplitude` (0: the linear fit on the flanks) at `at` with radius
// `sigma`, and returns that start if the fit fails.
struct ParticleFit {
  double amplitude = 0, sigma = 0;
  Eigen::Vector2d centre = Eigen::Vector2d::Zero();
};

template <class Signal, class Clipped>
ParticleFit FitParticleImage(const Signal& signal, const Clipped& clipped, int cx, int cy,
                             const Eigen::Vector2d& at, double sigma, double amplitude,
                             bool fit_centre, bool fit_radius, double rise_margin) {
  constexpr int kFit = 2, kSide = 2 * kFit + 1;
  ParticleFit start{amplitude, sigma, at};
  double v[kSide][kSide];
  bool use[kSide][kSide];
  for (int i = 0; i < kSide; ++i) {
    for (int j = 0; j < kSide; ++j) v[i][j] = signal(cx + j - kFit, cy + i - kFit);
  }
  int n_use = 0;
  for (int i = 0; i < kSide; ++i) {
    for (int j = 0; j < kSide; ++j) {
      const int ii = i - (i > kFit) + (i < kFit), jj = j - (j > kFit) + (j < kFit);
      use[i][j] = !clipped(cx + j - kFit, cy + i - kFit) &&
                  ((i == kFit && j == kFit) || v[i][j] <= v[ii][jj] + rise_margin);
      n_use += use[i][j];
    }
  }
  if (n_use < 6) return start;
  // Parameters: amplitude, radius, then the centre's x and y; those not fitted keep their start.
  if (!fit_centre && !fit_radius) return start;
  const std::array<bool, 4> free = {true, fit_radius, fit_centre, fit_centre};
  Eigen::Vector4d p(amplitude, sigma, at.x(), at.y());
  if (!(p[0] > 0)) {  // a clipped core: the linear amplitude on the flanks first
    double sg = 0, gg = 0, e[kSide], ex[kSide], es[kSide], f[kSide], fx[kSide], fs[kSide];
    PixelProfile<kSide>(cx - kFit, at.x(), sigma, e, ex, es);
    PixelProfile<kSide>(cy - kFit, at.y(), sigma, f, fx, fs);
    for (int i = 0; i < kSide; ++i) {
      for (int j = 0; j < kSide; ++j) {
        if (!use[i][j]) continue;
        sg += v[i][j] * e[j] * f[i];
        gg += e[j] * f[i] * e[j] * f[i];
      }
    }
    if (!(gg > 0 && sg > 0)) return start;
    p[0] = sg / gg;
  }
  for (int iter = 0; iter < 6; ++iter) {
    double ex[kSide], dex[kSide], dsx[kSide], ey[kSide], dey[kSide], dsy[kSide];
    PixelProfile<kSide>(cx - kFit, p[2], p[1], ex, dex, dsx);
    PixelProfile<kSide>(cy - kFit, p[3], p[1], ey, dey, dsy);
    Eigen::Matrix4d jtj = Eigen::Matrix4d::Zero();
    Eigen::Vector4d jtr = Eigen::Vector4d::Zero();
    for (int i = 0; i < kSide; ++i) {
      for (int j = 0; j < kSide; ++j) {
        if (!use[i][j]) continue;
        const Eigen::Vector4d d(ex[j] * ey[i], p[0] * (dsx[j] * ey[i] + ex[j] * dsy[i]),
                                p[0] * dex[j] * ey[i], p[0] * ex[j] * dey[i]);
        jtj += d * d.transpose();
        jtr += d * (v[i][j] - p[0] * ex[j] * ey[i]);
      }
    }
    for (int k = 0; k < 4; ++k) {  // a fixed parameter: its row and column out of the system
      if (free[k]) continue;
      jtj.row(k).setZero();
      jtj.col(k).setZero();
      jtj(k, k) = 1;
      jtr[k] = 0;
    }
    const Eigen::Vector4d step = jtj.ldlt().solve(jtr);
    if (!step.allFinite()) return start;
    p += step;
    p[1] = std::clamp(p[1], sigma / kRadiusRange, sigma * kRadiusRange);
    if (step.norm() < 1e-3 * std::max(1.0, std::abs(p[0])) + 1e-4) break;
  }
  const Eigen::Vector2d centre = p.tail<2>();
  if (!(p.allFinite() && p[0] > 0 && (centre - at).norm() <= kMaxRefitShiftPx)) return start;
  return {p[0], p[1], centre};
}

// Removes from `residual` (a copy of the view's frame) the model of one particle image at `at`
// (FitParticleImage, from the median radius sigma and the least-squares amplitude over the 3x3
// pixels around the centre). The residual keeps the frame's type and polarity, so detection
// reads it as it read the frame; the model clears the clipped pixels it covers. Fitting the
// radius per particle (with the faint check on triplets) takes issue 35's independently rendered
// sequence (radii 0.6-0.95 px) from 6.3 to 0.9 % ghosts: a median radius leaves rings that
// detection finds in every camera.
template <class T>
void SubtractParticle(const ForegroundView& view, const Eigen::Vector2d& at, double sigma,
                      bool fit_radius, cv::Mat* residual) {
  const int cx = static_cast<int>(std::lround(at.x())), cy = static_cast<int>(std::lround(at.y()));
  constexpr int kReach = 3, kSide = 2 * kReach + 1;
  const cv::Mat& image = *view.image;
  if (!(cx >= -kReach && cy >= -kReach && cx < image.cols + kReach && cy < image.rows + kReach)) {
    return;
  }
  const cv::Mat none;
  const cv::Mat& background = view.background ? *view.background : none;
  auto signal = [&](int c, int r) { return SignalAt(image, background, *view.detection, c, r); };
  auto clipped = [&](int c, int r) { return IsClipped(image, *view.detection, c, r); };
  double gx[kSide], gy[kSide], unused[kSide];
  PixelProfile<kSide>(cx - kReach, at.x(), sigma, gx, unused, unused);
  PixelProfile<kSide>(cy - kReach, at.y(), sigma, gy, unused, unused);
  bool any_clipped = false;
  double sg = 0, gg = 0;
  for (int dr = -1; dr <= 1; ++dr) {
    for (int dc = -1; dc <= 1; ++dc) {
      const double g = gx[dc + kReach] * gy[dr + kReach];
      sg += signal(cx + dc, cy + dr) * g;
      gg += g * g;
      any_clipped = any_clipped || clipped(cx + dc, cy + dr);
    }
  }
  const double linear = gg > 0 ? std::max(0.0, sg / gg) : 0;
  const ParticleFit fit =
      FitParticleImage(signal, clipped, cx, cy, at, sigma, any_clipped ? 0.0 : linear, any_clipped,
                       fit_radius, 0.5 * view.detection->threshold);
  // A clipped core whose fit failed keeps the 3x3 amplitude: a subtraction in doubt removes too
  // little rather than a neighbour (the flank amplitude there: ghosts 0.47 -> 0.60 %).
  const double amplitude = fit.amplitude > 0 ? fit.amplitude : linear;
  if (!(amplitude > 0)) return;
  PixelProfile<kSide>(cx - kReach, fit.centre.x(), fit.sigma, gx, unused, unused);
  PixelProfile<kSide>(cy - kReach, fit.centre.y(), fit.sigma, gy, unused, unused);
  const double sign = view.detection->polarity == Polarity::kDark ? 1.0 : -1.0;
  constexpr double kMax = std::numeric_limits<T>::max();
  for (int dr = -kReach; dr <= kReach; ++dr) {
    const int r = cy + dr;
    if (r < 0 || r >= residual->rows) continue;
    T* row = residual->ptr<T>(r);
    for (int dc = -kReach; dc <= kReach; ++dc) {
      const int c = cx + dc;
      if (c < 0 || c >= residual->cols) continue;
      const double v = row[c] + sign * amplitude * gx[dc + kReach] * gy[dr + kReach];
      row[c] = static_cast<T>(std::clamp(std::round(v), 0.0, kMax));
    }
  }
}

// Joint intensity fit in one camera: the frame's signal around the particles is modelled as the
// sum of pixel-integrated Gaussians of radius sigma centred at `at`, with non-negative integrated
// intensities, found by projected coordinate descent (a fixed number of sweeps) over the
// unclipped pixels. Particles with use[m] == 0, or whose centre falls outside the image, get 0.
void FitIntensities(const ForegroundView& view, std::span<const Eigen::Vector2d> at,
                    std::span<const char> use, double sigma, std::vector<float>* intensity) {
  constexpr int kReach = 3, kSide = 2 * kReach + 1, kArea = kSide * kSide;
  const cv::Mat& image = *view.image;
  const cv::Mat none;
  const cv::Mat& background = view.background ? *view.background : none;
  intensity->assign(at.size(), 0);
  struct Footprint {
    int index, x0, y0;
    float gg;
    std::array<float, kArea> g;
  };
  std::vector<Footprint> foot;
  const double s = std::sqrt(2.0) * sigma;
  for (std::size_t m = 0; m < at.size(); ++m) {
    if (!use[m] || !at[m].allFinite()) continue;
    const int cx = static_cast<int>(std::lround(at[m].x()));
    const int cy = static_cast<int>(std::lround(at[m].y()));
    if (cx < 0 || cy < 0 || cx >= image.cols || cy >= image.rows) continue;
    Footprint f{static_cast<int>(m), cx - kReach, cy - kReach, 0, {}};
    double gx[kSide], gy[kSide];
    for (int k = 0; k < kSide; ++k) {
      const double ox = f.x0 + k - at[m].x(), oy = f.y0 + k - at[m].y();
      gx[k] = 0.5 * (std::erf((ox + 0.5) / s) - std::erf((ox - 0.5) / s));
      gy[k] = 0.5 * (std::erf((oy + 0.5) / s) - std::erf((oy - 0.5) / s));
    }
    double gg = 0;
    for (int r = 0; r < kSide; ++r) {
      for (int c = 0; c < kSide; ++c) {
        const int x = f.x0 + c, y = f.y0 + r;
        // A clipped pixel says nothing of the intensity.
        const bool in = x >= 0 && y >= 0 && x < image.cols && y < image.rows &&
                        !IsClipped(image, *view.detection, x, y);
        const double g = in ? gx[c] * gy[r] : 0.0;
        f.g[r * kSide + c] = static_cast<float>(g);
        gg += g * g;
      }
    }
    f.gg = static_cast<float>(gg);
    if (gg > 0) foot.push_back(f);
  }
  if (foot.empty()) return;
  // Residual signal over the footprints, padded by kReach; NaN = not read from the frame yet.
  // The buffer is kept per thread and only the footprints are reset afterwards.
  thread_local cv::Mat residual;
  const cv::Size padded(image.cols + 2 * kReach, image.rows + 2 * kReach);
  if (residual.size() != padded) {
    residual.create(padded, CV_32F);
    residual.setTo(cv::Scalar(std::numeric_limits<float>::quiet_NaN()));
  }
  auto row_at = [&](int x, int y) { return residual.ptr<float>(y + kReach) + x + kReach; };
  for (const Footprint& f : foot) {
    for (int r = 0; r < kSide; ++r) {
      float* row = row_at(f.x0, f.y0 + r);
      for (int c = 0; c < kSide; ++c) {
        if (std::isnan(row[c])) {
          row[c] = SignalAt(image, background, *view.detection, f.x0 + c, f.y0 + r);
        }
      }
    }
  }
  // Sweeps until no intensity changes by more than 0.1 % (isolated particles: after the second).
  constexpr int kMaxSweeps = 12;
  for (int sweep = 0; sweep < kMaxSweeps; ++sweep) {
    bool changed = false;
    for (const Footprint& f : foot) {
      double gr = 0;
      for (int r = 0; r < kSide; ++r) {
        const float* row = row_at(f.x0, f.y0 + r);
        for (int c = 0; c < kSide; ++c) gr += f.g[r * kSide + c] * row[c];
      }
      float& a = (*intensity)[f.index];
      const float now = std::max(0.0f, static_cast<float>(a + gr / f.gg));
      const float d = now - a;
      if (std::abs(d) <= 1e-3f * std::max(a, now)) continue;
      changed = true;
      a = now;
      for (int r = 0; r < kSide; ++r) {
        float* row = row_at(f.x0, f.y0 + r);
        for (int c = 0; c < kSide; ++c) row[c] -= d * f.g[r * kSide + c];
      }
    }
    if (!changed) break;
  }
  for (const Footprint& f : foot) {
    for (int r = 0; r < kSide; ++r) {
      float* row = row_at(f.x0, f.y0 + r);
      std::fill(row, row + kSide, std::numeric_limits<float>::quiet_NaN());
    }
  }
}

// How near (px) another particle's image must be for its light to reach a particle's: the joint
// intensity fits of the prune (fragments and faint particles) take in what lies within it.
constexpr double kNear = 7.0;

// The light of a suspected fragment at `at[m]` beside the particle at `at[k]` in one camera, as a
// share of that particle's. The frame's signal over the unclipped pixels of a window around both
// images, less the fitted models of the other particles in `around` (`intensity`, radius sigma),
// is fitted by the two particles' models with non-negative intensities: m's of radius sigma at
// its projection, k's adjusted as the subtraction could have got it wrong, its radius within
// kRadiusRange of sigma and its centre within kMaxRefitShiftPx of its projection (the best of a
// grid). A fragment is the light an imperfect subtraction left around k (a ring or a crescent),
// which k's adjusted model takes back; a particle of its own keeps its peak. Returns m's
// intensity over k's at the best fit (infinity if k gets none).
double FragmentShare(const ForegroundView& view, std::span<const Eigen::Vector2d> at,
                     std::span<const float> intensity, std::span<const int> around, int k, int m,
                     double sigma) {
  constexpr int kMargin = 3, kMaxSide = 16;
  constexpr double kInfinity = std::numeric_limits<double>::infinity();
  const cv::Mat& image = *view.image;
  const Eigen::Vector2d& pk = at[k];
  const Eigen::Vector2d& pm = at[m];
  const int x0 = std::max(0, static_cast<int>(std::floor(std::min(pk.x(), pm.x()))) - kMargin);
  const int y0 = std::max(0, static_cast<int>(std::floor(std::min(pk.y(), pm.y()))) - kMargin);
  const int x1 =
      std::min(image.cols - 1, static_cast<int>(std::ceil(std::max(pk.x(), pm.x()))) + kMargin);
  const int y1 =
      std::min(image.rows - 1, static_cast<int>(std::ceil(std::max(pk.y(), pm.y()))) + kMargin);
  const int w = x1 - x0 + 1, h = y1 - y0 + 1;
  if (w <= 0 || h <= 0 || w > kMaxSide || h > kMaxSide) return kInfinity;
  const cv::Mat none;
  const cv::Mat& background = view.background ? *view.background : none;
  double v[kMaxSide][kMaxSide];
  bool use[kMaxSide][kMaxSide];
  for (int r = 0; r < h; ++r) {
    for (int c = 0; c < w; ++c) {
      use[r][c] = !IsClipped(image, *view.detection, x0 + c, y0 + r);
      v[r][c] = SignalAt(image, background, *view.detection, x0 + c, y0 + r);
    }
  }
  double ex[kMaxSide], ey[kMaxSide], unused[kMaxSide];
  for (int o : around) {
    if (o == k || o == m || !(intensity[o] > 0) || !at[o].allFinite()) continue;
    PixelProfile<kMaxSide>(x0, at[o].x(), sigma, ex, unused, unused);
    PixelProfile<kMaxSide>(y0, at[o].y(), sigma, ey, unused, unused);
    for (int r = 0; r < h; ++r) {
      for (int c = 0; c < w; ++c) v[r][c] -= intensity[o] * ex[c] * ey[r];
    }
  }
  double mx[kMaxSide], my[kMaxSide];
  PixelProfile<kMaxSide>(x0, pm.x(), sigma, mx, unused, unused);
  PixelProfile<kMaxSide>(y0, pm.y(), sigma, my, unused, unused);
  double mm = 0, vm = 0;
  for (int r = 0; r < h; ++r) {
    for (int c = 0; c < w; ++c) {
      if (!use[r][c]) continue;
      const double g = mx[c] * my[r];
      mm += g * g;
      vm += g * v[r][c];
    }
  }
  if (!(mm > 0)) return kInfinity;
  // k's model: radii from sigma / kRadiusRange to sigma * kRadiusRange evenly in log, centre
  // offsets -1, -1/2, 0, 1/2, 1 x kMaxRefitShiftPx along each axis.
  constexpr int kRadii = 9, kShifts = 5;
  double kx[kShifts][kRadii][kMaxSide], ky[kShifts][kRadii][kMaxSide];
  for (int t = 0; t < kShifts; ++t) {
    const double d = kMaxRefitShiftPx * (2.0 * t / (kShifts - 1) - 1.0);
    for (int i = 0; i < kRadii; ++i) {
      const double s = sigma * std::pow(kRadiusRange, 2.0 * i / (kRadii - 1) - 1.0);
      PixelProfile<kMaxSide>(x0, pk.x() + d, s, kx[t][i], unused, unused);
      PixelProfile<kMaxSide>(y0, pk.y() + d, s, ky[t][i], unused, unused);
    }
  }
  double best_gain = -kInfinity, best_share = kInfinity;
  for (int sx = 0; sx < kShifts; ++sx) {
    for (int sy = 0; sy < kShifts; ++sy) {
      for (int i = 0; i < kRadii; ++i) {
        const double* gx = kx[sx][i];
        const double* gy = ky[sy][i];
        double kk = 0, km = 0, vk = 0;
        for (int r = 0; r < h; ++r) {
          for (int c = 0; c < w; ++c) {
            if (!use[r][c]) continue;
            const double g = gx[c] * gy[r];
            kk += g * g;
            km += g * mx[c] * my[r];
            vk += g * v[r][c];
          }
        }
        if (!(kk > 0)) continue;
        // Least squares in (a_k, a_m) >= 0; the residual sum of squares is |v|^2 - gain.
        const double det = kk * mm - km * km;
        double a_k = det > 0 ? (vk * mm - vm * km) / det : -1;
        double a_m = det > 0 ? (vm * kk - vk * km) / det : -1;
        if (!(a_k >= 0 && a_m >= 0)) {  // one at zero: the better of the two single fits
          const double only_k = std::max(0.0, vk / kk), only_m = std::max(0.0, vm / mm);
          const bool k_better = only_k * vk >= only_m * vm;
          a_k = k_better ? only_k : 0;
          a_m = k_better ? 0 : only_m;
        }
        const double gain =
            2 * (a_k * vk + a_m * vm) - a_k * a_k * kk - 2 * a_k * a_m * km - a_m * a_m * mm;
        if (gain > best_gain) {
          best_gain = gain;
          best_share = a_k > 0 ? a_m / a_k : kInfinity;
        }
      }
    }
  }
  return best_share;
}

// Marks in `ghost` the fragments of ipr_fragment_reach_px / ipr_fragment_intensity: pairs found
// in a residual whose images, in both of their cameras, lie within reach of the images of one
// other particle k not marked, and whose light is below the given share of k's in both
// (FragmentShare). Matches are judged in index order; a fragment found is no longer a k.
void MarkFragments(const CorrespondenceOptions& options, std::span<const ForegroundView> images,
                   const std::array<double, 3>& sigma, const std::vector<std::array<char, 3>>& seen,
                   const std::array<std::vector<Eigen::Vector2d>, 3>& at,
                   const std::array<internal::PointGrid<2>, 3>& grids,
                   const std::vector<Match3D>& matches, std::vector<char>* ghost) {
  const double reach = options.ipr_fragment_reach_px, share = options.ipr_fragment_intensity;
  if (!(reach > 0 && share > 0)) return;
  const std::size_t n = matches.size();
  struct Suspect {
    std::size_t m;
    std::vector<int> near;  // particles within reach of m's images in both of its cameras
  };
  std::vector<Suspect> suspects;
  std::vector<int> here, both;
  for (std::size_t m = 0; m < n; ++m) {
    if (matches[m].pass == 0 || matches[m].camera_count != 2 || (*ghost)[m]) continue;
    std::vector<int> near;
    bool first = true;
    for (int c = 0; c < 3; ++c) {
      if (!seen[m][c]) continue;
      here.clear();
      if (at[c][m].allFinite()) {
        grids[c].ForEachWithin(at[c][m], reach, [&](int k, double) {
          if (static_cast<std::size_t>(k) != m && !(*ghost)[k]) here.push_back(k);
        });
      }
      std::sort(here.begin(), here.end());
      if (first) {
        near = here;
        first = false;
      } else {
        both.clear();
        std::set_intersection(near.begin(), near.end(), here.begin(), here.end(),
                              std::back_inserter(both));
        near = both;
      }
    }
    if (!near.empty()) suspects.push_back({m, std::move(near)});
  }
  if (suspects.empty()) return;
  // The other particles' intensities, fitted jointly as in the faint check.
  std::vector<char> use(n);
  std::array<std::vector<float>, 3> fitted;
  for (int c = 0; c < 3; ++c) {
    std::fill(use.begin(), use.end(), 0);
    bool any = false;
    for (const Suspect& f : suspects) {
      if (!seen[f.m][c]) continue;
      any = true;
      grids[c].ForEachWithin(at[c][f.m], 2 * kNear, [&](int k, double) { use[k] = seen[k][c]; });
      for (int k : f.near) use[k] = 1;  // its light is there if it is a particle
    }
    if (any) FitIntensities(images[c], at[c], use, sigma[c], &fitted[c]);
  }
  std::vector<int> around;
  for (const Suspect& f : suspects) {
    for (int k : f.near) {
      if ((*ghost)[k]) continue;
      bool fainter = true;
      for (int c = 0; c < 3 && fainter; ++c) {
        if (!seen[f.m][c]) continue;
        around.clear();
        const Eigen::Vector2d mid = 0.5 * (at[c][f.m] + at[c][k]);
        grids[c].ForEachWithin(mid, 0.5 * (at[c][f.m] - at[c][k]).norm() + kNear,
                               [&](int o, double) { around.push_back(o); });
        fainter = FragmentShare(images[c], at[c], fitted[c], around, k, static_cast<int>(f.m),
                                sigma[c]) < share;
      }
      if (fainter) {
        (*ghost)[f.m] = 1;
        break;
      }
    }
  }
}

// Removes the matches marked in `ghost`, counting them as pruned.
void RemoveMarked(const std::vector<char>& ghost, std::vector<Match3D>* matches,
                  CorrespondenceStats* stats) {
  std::vector<Match3D> kept;
  kept.reserve(matches->size());
  for (std::size_t m = 0; m < matches->size(); ++m) {
    if (ghost[m]) {
      ++stats->pruned;
    } else {
      kept.push_back((*matches)[m]);
    }
  }
  *matches = std::move(kept);
}

}  // namespace

void Matcher::Prune(std::span<const ForegroundView> images, const std::array<double, 3>& sigma,
                    const std::vector<std::array<char, 3>>& seen, std::vector<Match3D>* matches,
                    CorrespondenceStats* stats) const {
  const std::size_t n = matches->size();
  std::array<std::vector<Eigen::Vector2d>, 3> at;
  std::array<internal::PointGrid<2>, 3> grids;
  for (int c = 0; c < 3; ++c) {
    at[c].resize(n);
    for (std::size_t m = 0; m < n; ++m) at[c][m] = cameras_[c]->Project((*matches)[m].world);
    grids[c].Build(at[c], 4.0);
  }
  std::vector<char> ghost(n, 0);
  // Overlap: every image of the particle (in the cameras it was matched in) lies within
  // ipr_prune_overlap_px of another reconstructed particle's image. All are judged on the same
  // set, before any is removed.
  const double r = options_.ipr_prune_overlap_px;
  if (r > 0) {
    for (std::size_t m = 0; m < n; ++m) {
      bool covered = true;
      for (int c = 0; c < 3 && covered; ++c) {
        if (!seen[m][c]) continue;
        bool near = false;
        if (at[c][m].allFinite()) {
          grids[c].ForEachWithin(
              at[c][m], r, [&](int k, double) { near = near || static_cast<std::size_t>(k) != m; });
        }
        covered = near;
      }
      ghost[m] = covered;
    }
  }
  // Fragments: residual pairs beside one particle, by their light against its (MarkFragments).
  MarkFragments(options_, images, sigma, seen, at, grids, *matches, &ghost);
  // Faint particles from the residuals, pairs and triplets: intensities fitted jointly with every
  // particle whose image is near (kNear px), against the typical intensity of isolated particles
  // (no other image within kNear px; a sample of at most about 100 per camera). Triplets too:
  // the fragments of an imperfect subtraction around a bright image meet in all three cameras.
  const double low = options_.ipr_min_pair_intensity;
  std::vector<std::size_t> faint_candidates;
  for (std::size_t m = 0; m < n; ++m) {
    if (low > 0 && (*matches)[m].pass > 0 && !ghost[m]) {
      faint_candidates.push_back(m);
    }
  }
  if (faint_candidates.empty()) {
    if (r > 0) RemoveMarked(ghost, matches, stats);
    return;
  }
  std::vector<char> use(n), isolated(n);
  std::vector<float> fitted;
  for (int c = 0; c < 3; ++c) {
    std::fill(use.begin(), use.end(), 0);
    std::size_t n_isolated = 0;
    for (std::size_t m = 0; m < n; ++m) {
      bool alone = at[c][m].allFinite();
      if (alone) {
        grids[c].ForEachWithin(at[c][m], kNear, [&](int k, double) {
          alone = alone && static_cast<std::size_t>(k) == m;
        });
      }
      isolated[m] = alone && seen[m][c];
      n_isolated += isolated[m];
    }
    const std::size_t stride = std::max<std::size_t>(1, n_isolated / 100);
    std::size_t k_isolated = 0;
    for (std::size_t m = 0; m < n; ++m) {
      if (isolated[m] && k_isolated++ % stride == 0) use[m] = 1;
    }
    bool any = false;
    for (std::size_t m : faint_candidates) {
      if (!seen[m][c] || !at[c][m].allFinite()) continue;
      any = true;
      // The candidate's neighbours and theirs: everything whose image can touch theirs.
      grids[c].ForEachWithin(at[c][m], 2 * kNear, [&](int k, double) { use[k] = seen[k][c]; });
    }
    if (!any) continue;
    FitIntensities(images[c], at[c], use, sigma[c], &fitted);
    std::vector<float> typical;
    k_isolated = 0;
    for (std::size_t m = 0; m < n; ++m) {
      if (isolated[m] && k_isolated++ % stride == 0 && fitted[m] > 0) typical.push_back(fitted[m]);
    }
    if (typical.empty()) continue;
    auto middle = typical.begin() + typical.size() / 2;
    std::nth_element(typical.begin(), middle, typical.end());
    for (std::size_t m : faint_candidates) {
      if (seen[m][c] && fitted[m] < low * *middle) ghost[m] = 1;
    }
  }
  RemoveMarked(ghost, matches, stats);
}

std::vector<Match3D> Matcher::Match(std::span<const std::vector<Particle2D>> particles,
                                    CorrespondenceStats* stats,
                                    std::span<const ForegroundView> images) const {
  if (!images.empty() && images.size() != 3) {
    throw InputError("ptv: one image per camera (or none) for the pair check");
  }
  if (particles.size() != 3) throw InputError("ptv: particles of three cameras are needed");
  bool have_images = !images.empty();
  for (const ForegroundView& v : images) {
    have_images = have_images && v.image && !v.image->empty() && v.detection;
  }
  if (options_.ipr_passes == 0 || !have_images) {
    return MatchOnce(particles, stats, images, options_.keep_pairs, options_.share_merged_images,
                     options_.max_residual_px);
  }
  CorrespondenceStats local;
  std::vector<Match3D> matches =
      MatchOnce(particles, &local, images, false, false,
                options_.max_residual_px * options_.ipr_first_residual_scale);
  // Cameras each match was matched in.
  std::vector<std::array<char, 3>> seen;
  seen.assign(matches.size(), {1, 1, 1});
  // Residual frames: copies of the frames with the reconstructed particles' images removed.
  std::array<cv::Mat, 3> residual;
  std::array<double, 3> sigma{};
  for (int c = 0; c < 3; ++c) {
    residual[c] = images[c].image->clone();
    sigma[c] = options_.particle_sigma_px > 0 ? options_.particle_sigma_px
                                              : EstimateSigma(images[c], particles[c]);
    if (!(sigma[c] > 0)) sigma[c] = 0.7;
  }
  std::array<std::vector<Particle2D>, 3> found;
  std::size_t subtracted = 0;
  // Passes 1..ipr_passes: triplets, and pairs if asked (from ipr_pairs_from_pass on), among the
  // residual detections; then one more pass for shared images, if asked. Stops early when a pass
  // that may match pairs finds nothing new.
  const int last = options_.ipr_passes + (options_.share_merged_images ? 1 : 0);
  // The frame's detections per camera: a particle with another within kCrowdedPx keeps the
  // median radius (its own fit would take in the neighbour's light).
  std::array<std::vector<Eigen::Vector2d>, 3> detected_at;  // the grids point into these
  std::array<internal::PointGrid<2>, 3> detected;
  for (int c = 0; c < 3; ++c) {
    detected_at[c].reserve(particles[c].size());
    for (const Particle2D& p : particles[c]) detected_at[c].emplace_back(p.x, p.y);
    detected[c].Build(detected_at[c], 4.0);
  }
  for (int pass = 1; pass <= last; ++pass) {
    for (int c = 0; c < 3; ++c) {
      for (std::size_t m = subtracted; m < matches.size(); ++m) {
        const Eigen::Vector2d q = cameras_[c]->Project(matches[m].world);
        int near = 0;
        if (q.allFinite()) detected[c].ForEachWithin(q, kCrowdedPx, [&](int, double) { ++near; });
        const bool fit_radius = near <= 1;
        if (residual[c].depth() == CV_8U) {
          SubtractParticle<std::uint8_t>(images[c], q, sigma[c], fit_radius, &residual[c]);
        } else {
          SubtractParticle<std::uint16_t>(images[c], q, sigma[c], fit_radius, &residual[c]);
        }
      }
      const cv::Mat none;
      DetectParticles(residual[c], *images[c].detection,
                      images[c].background ? *images[c].background : none,
                      masks_.empty() ? cv::Mat() : masks_[c], &found[c]);
    }
    subtracted = matches.size();
    const bool share_pass = pass > options_.ipr_passes;
    const bool pairs_now = options_.keep_pairs && pass >= options_.ipr_pairs_from_pass;
    // `images` (the frames, not the residuals) for the pair check: a pair missing from the third
    // camera's residual is explained by a bright pixel in its frame (a particle image there).
    std::vector<Match3D> more = MatchOnce(found, &local, images, pairs_now && !share_pass,
                                          share_pass, options_.max_residual_px);
    for (Match3D& m : more) {
      seen.push_back({m.particle[0] >= 0, m.particle[1] >= 0, m.particle[2] >= 0});
      m.particle = {-1, -1, -1};
      m.pass = pass;
      matches.push_back(m);
    }
    local.residual += static_cast<std::int64_t>(more.size());
    const bool last_kind = pairs_now || !options_.keep_pairs;
    if (more.empty() && !share_pass && last_kind) pass = options_.ipr_passes;  // go to the end
  }
  Prune(images, sigma, seen, &matches, &local);
  if (stats) stats->Add(local);
  return matches;
}

}  // namespace chutelab::ptv
