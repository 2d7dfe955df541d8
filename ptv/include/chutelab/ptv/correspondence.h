// Three-camera correspondence. For each particle of the first camera its line of sight (Newton
// points through the calibrated volume, from chutelab_calibration) is projected into the other
// cameras: the projected polyline is the epipolar curve of the polynomial model. Particles
// within `tolerance_px` of the curve in the second camera fix a depth on the line, whose
// projection into the third camera must land near a third particle. Each candidate triplet is
// triangulated in image space (calibration::Triangulate); its RMS reprojection residual is its
// cost. Candidates are accepted globally in order of cost with each image particle used at most
// once. Optionally, particles left over are matched in pairs seen by two cameras only; a pair is
// kept only if its absence from the third camera is explained (outside that image or its ROI
// mask, or hidden under a particle image there, or in a bed of beads behind a bead there), which
// keeps pair ghosts rare.
#pragma once

#include <Eigen/Core>
#include <opencv2/core.hpp>

#include <array>
#include <cstdint>
#include <span>
#include <string>
#include <vector>

#include "chutelab/calibration/camera_model.h"
#include "chutelab/ptv/detection.h"

namespace chutelab::ptv {

struct CorrespondenceOptions {
  double tolerance_px = 0.5;     // half-width of the epipolar band and of the third-camera match
  double max_residual_px = 0.4;  // triangulated RMS reprojection residual accepted
  int line_samples = 6;          // Newton points per line of sight
  bool keep_pairs = false;       // also reconstruct particles seen by two cameras only
  // A pair is kept only if each of its two images is the other's only free candidate within the
  // band (the pair is unambiguous), besides its absence from the third camera being explained.
  // The settings chosen from the data turn it on for one-pass matching (sparse seeding); dense
  // seeding relies on the iterative reconstruction's ghost control instead (bench/RESULTS.md).
  bool pairs_unique_in_band = false;
  // Without images: a pair's third-camera projection within this of a detected particle counts as
  // hidden. With images: the projection must fall on a pixel above the detection threshold.
  double hidden_radius_px = 1.5;
  // Pairs whose lines of sight meet at a smaller angle are too poorly conditioned in depth.
  double min_pair_angle_deg = 10;
  // Relaxes "each image particle used once" for merged images: after triplets and pairs, a
  // particle seen alone in one camera may share the (already used) detections of the other two,
  // each shared at most once. Off by default; see bench/RESULTS.md for its yield and ghosts.
  bool share_merged_images = false;
  // Accepted points must lie in the calibrated volume grown by this margin (m).
  double volume_margin_m = 0.0;
  // Iterative reconstruction (the IPR idea of Wieneke 2013; needs the images): after the
  // triplets, the images of the reconstructed particles (Gaussians of the measured size at their
  // reprojections, amplitudes fitted to the frame) are subtracted, particles are detected again
  // in the residual, and triplets (and pairs, if asked) are matched among those; repeated up to
  // `ipr_passes` times. Shared images, if asked, are matched in one last pass. 0 = off.
  int ipr_passes = 0;
  // Gaussian radius of the particle images for the subtraction (px); 0 = estimated per camera
  // and frame from the curvature of the detected peaks (median).
  double particle_sigma_px = 0;
  // Ghost control with iterative reconstruction (no effect without it):
  // - the first matching accepts triplets up to this fraction of max_residual_px only; the
  //   passes that follow find the rest in the residuals, with fewer wrong triplets in the way;
  double ipr_first_residual_scale = 0.5;
  // - with keep_pairs, pairs are matched from this pass on, after the triplets of the earlier
  //   passes are settled (1 = in every pass);
  int ipr_pairs_from_pass = 2;
  // - after the last pass, a particle each of whose images (in the cameras it was matched in)
  //   lies within this distance of another reconstructed particle's image is removed: its
  //   images are explained by the others (px; 0 = off);
  double ipr_prune_overlap_px = 1.0;
  // - after the last pass, a particle found in a residual (a pair or a triplet) is removed if its
  //   intensity in one of its cameras is below this fraction of the median intensity of isolated
  //   particles there
  //   (intensities: integrated counts from a joint non-negative fit of the particles' images,
  //   Gaussians at their reprojections, to the original frame; 0 = off).
  double ipr_min_pair_intensity = 0.25;
  // - after the last pass, a pair found in a residual whose images, in both of its cameras, lie
  //   within ipr_fragment_reach_px of the images of one other reconstructed particle is removed
  //   if, in both, its light is below ipr_fragment_intensity x that particle's: both fitted
  //   jointly to the frame, the other's model with its radius and centre free to take back what
  //   an imperfect subtraction left around it (a ring or crescent that detection finds about
  //   1.7 px from the image, matched in two cameras). A particle of its own keeps its peak
  //   (px, fraction; either 0 = off).
  double ipr_fragment_reach_px = 2.5;
  double ipr_fragment_intensity = 0.7;

  bool IsValid(std::string* why) const;
};

// A frame with what detection needs to tell particle pixels from background.
struct ForegroundView {
  const cv::Mat* image = nullptr;       // CV_8UC1 or CV_16UC1
  const cv::Mat* background = nullptr;  // same type, or null / empty
  const DetectionOptions* detection = nullptr;
  // A bed of beads (colour frames, CV_8UC3 or CV_16UC3): a pixel whose mean channel reaches
  // `opaque_level` (counts) shows a bead, which may hide a tracer behind it; a darker one is a
  // gap that hides nothing.
  const cv::Mat* opaque = nullptr;
  double opaque_level = 0;
};

struct Match3D {
  Eigen::Vector3d world = Eigen::Vector3d::Zero();  // m
  float residual_px = 0;                            // RMS reprojection residual
  // Index per camera into the particles given to Match, -1 if not used or if the image was only
  // found in an iterative-reconstruction residual (pass > 0).
  std::array<int, 3> particle{-1, -1, -1};
  int camera_count = 0;  // 3 for triplets, 2 for pairs
  int pass = 0;          // iterative-reconstruction pass that found it (0: the first matching)
  // A pair whose absence from the third camera is explained only by a bead there
  // (ForegroundView::opaque), which may lie behind the point as well as in front: the caller
  // checks it against the bed.
  bool behind_bead = false;
};

struct CorrespondenceStats {
  std::int64_t triplet_candidates = 0;
  std::int64_t triplets = 0;
  std::int64_t pair_candidates = 0;
  std::int64_t pairs = 0;
  std::int64_t shared = 0;    // triplets sharing a merged detection (share_merged_images)
  std::int64_t residual = 0;  // matches found in iterative-reconstruction residuals
  std::int64_t pruned = 0;    // iterative-reconstruction matches removed as ghosts at the end
  // Ambiguity of the first matching: camera-2 particles found within the band of camera-1
  // particles' epipolar curves, and the number of curves walked.
  std::int64_t band_hits = 0;
  std::int64_t band_curves = 0;
  double MeanBandCandidates() const {
    return band_curves > 0 ? static_cast<double>(band_hits) / band_curves : 0.0;
  }
  void Add(const CorrespondenceStats& o) {
    band_hits += o.band_hits;
    band_curves += o.band_curves;
    residual += o.residual;
    pruned += o.pruned;
    triplet_candidates += o.triplet_candidates;
    triplets += o.triplets;
    pair_candidates += o.pair_candidates;
    pairs += o.pairs;
    shared += o.shared;
  }
};

// Cameras are borrowed and must outlive the matcher. Exactly three cameras. Thread-safe: Match
// may be called concurrently on different frames.
class Matcher {
 public:
  // InputError if the options are invalid or there are not three cameras. ROI masks are
  // optional (empty = whole image), one per camera if given.
  Matcher(std::vector<const calibration::CameraModel*> cameras, CorrespondenceOptions options,
          std::vector<cv::Mat> masks = {});
  // One frame: detected particles per camera. `images` (optional, one per camera) are the frames
  // the particles came from; with them, a pair's absence from the third camera is explained by
  // a bright (above-threshold) pixel at its projection, i.e. a merged or hidden image.
  std::vector<Match3D> Match(std::span<const std::vector<Particle2D>> particles,
                             CorrespondenceStats* stats = nullptr,
                             std::span<const ForegroundView> images = {}) const;
  const CorrespondenceOptions& options() const { return options_; }

 private:
  // One matching: triplets, then pairs and shared images if asked; triplets accepted up to
  // `max_residual_px`.
  std::vector<Match3D> MatchOnce(std::span<const std::vector<Particle2D>> particles,
                                 CorrespondenceStats* stats, std::span<const ForegroundView> images,
                                 bool keep_pairs, bool share_merged_images,
                                 double max_residual_px) const;
  // After the last iterative-reconstruction pass: ghost pruning. `seen[m][c]`
  // tells whether match m was matched in camera c.
  void Prune(std::span<const ForegroundView> images, const std::array<double, 3>& sigma,
             const std::vector<std::array<char, 3>>& seen, std::vector<Match3D>* matches,
             CorrespondenceStats* stats) const;
  std::vector<const calibration::CameraModel*> cameras_;
  CorrespondenceOptions options_;
  std::vector<cv::Mat> masks_;
  calibration::CalibratedVolume common_volume_;
};

// Checks that the cameras form one rig: their calibrated volumes overlap, and the centre of the
// common volume projects inside every image. InputError naming `names[i]` otherwise.
calibration::CalibratedVolume CheckRig(std::span<const calibration::CameraModel* const> cameras,
                                       std::span<const std::string> names);

}  // namespace chutelab::ptv
