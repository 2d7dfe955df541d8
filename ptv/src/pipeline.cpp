#include "chutelab/ptv/pipeline.h"

#include <fmt/format.h>
#include <omp.h>

#include <algorithm>
#include <chrono>
#include <exception>
#include <filesystem>
#include <limits>

#include "chutelab/core/error.h"

namespace chutelab::ptv {

bool BackgroundOptions::IsValid(std::string* why) const {
  if (frames < 1) {
    if (why) *why = fmt::format("frames = {}: must be >= 1", frames);
    return false;
  }
  return true;
}

bool BeadPtvOptions::IsValid(std::string* why) const {
  std::string inner;
  if (!(diameter_m > 0 && diameter_m < 1)) {
    if (why) *why = fmt::format("diameter_m = {}: must be in (0, 1) m", diameter_m);
    return false;
  }
  if (!(max_pair_depth_d >= 0)) {
    if (why) *why = fmt::format("max_pair_depth_d = {}: must be >= 0 (0 = off)", max_pair_depth_d);
    return false;
  }
  if ((bulk_rgb.minCoeff() < 0) != (tracer_rgb.minCoeff() < 0)) {
    if (why) *why = "bulk_rgb and tracer_rgb: give both or neither (fitted to the frames)";
    return false;
  }
  if (!colours.IsValid(&inner) || !detection.IsValid(&inner)) {
    if (why) *why = inner;
    return false;
  }
  return true;
}

bool PtvOptions::IsValid(std::string* why) const {
  std::string inner;
  auto fail = [&](const char* section) {
    if (why) *why = std::string(section) + "." + inner;
    return false;
  };
  if (!detection.IsValid(&inner)) return fail("detection");
  if (!background.IsValid(&inner)) return fail("background");
  if (!correspondence.IsValid(&inner)) return fail("correspondence");
  if (!tracking.IsValid(&inner)) return fail("tracking");
  if (!beads.IsValid(&inner)) return fail("beads");
  if (beads.enabled && correspondence.ipr_passes > 0) {
    if (why)
      *why = "correspondence.ipr_passes: iterative reconstruction is for grey frames (beads)";
    return false;
  }
  if (auto_sample_frames < 1 || auto_sample_frames > 100) {
    if (why) *why = fmt::format("auto_sample_frames = {}: must be in [1, 100]", auto_sample_frames);
    return false;
  }
  if (chunk_frames < 1 || chunk_frames > 4096) {
    if (why) *why = fmt::format("chunk_frames = {}: must be in [1, 4096]", chunk_frames);
    return false;
  }
  return true;
}

void ReadPtvOptions(const ConfigNode& node, PtvOptions* o) {
  // The keys the user wrote, so the settings chosen from the data leave them alone.
  auto note = [o](const ConfigNode& section, const char* name, const char* key) {
    if (section.Has(key)) o->given.insert(std::string(name) + "." + key);
  };
  for (const char* key : {"threshold", "background_level"})
    note(node.Child("detection"), "detection", key);
  for (const char* key :
       {"tolerance_px", "max_residual_px", "keep_pairs", "ipr_passes", "hidden_radius_px"}) {
    note(node.Child("correspondence"), "correspondence", key);
  }
  o->auto_settings = true;
  node.Get("auto_settings", &o->auto_settings);
  node.Get("auto_sample_frames", &o->auto_sample_frames);
  const ConfigNode d = node.Child("detection");
  d.GetEnum("polarity", &o->detection.polarity, kPolarityNames);
  d.Get("threshold", &o->detection.threshold);
  d.Get("min_area_px", &o->detection.min_area_px);
  d.Get("max_area_px", &o->detection.max_area_px);
  d.GetEnum("subpixel", &o->detection.subpixel, kSubpixelNames);
  d.GetEnum("clipped_subpixel", &o->detection.clipped_subpixel, kClippedSubpixelNames);
  d.Get("saturation_level", &o->detection.saturation_level);
  d.Get("reject_border_peaks", &o->detection.reject_border_peaks);
  d.Get("background_level", &o->detection.background_level);
  d.Get("joint_fit_px", &o->detection.joint_fit_px);
  d.Get("split_merged", &o->detection.split_merged);
  const ConfigNode b = node.Child("background");
  b.GetEnum("method", &o->background.method, kBackgroundMethodNames);
  b.Get("frames", &o->background.frames);
  const ConfigNode c = node.Child("correspondence");
  c.Get("tolerance_px", &o->correspondence.tolerance_px);
  c.Get("max_residual_px", &o->correspondence.max_residual_px);
  c.Get("line_samples", &o->correspondence.line_samples);
  c.Get("keep_pairs", &o->correspondence.keep_pairs);
  c.Get("pairs_unique_in_band", &o->correspondence.pairs_unique_in_band);
  c.Get("hidden_radius_px", &o->correspondence.hidden_radius_px);
  c.Get("min_pair_angle_deg", &o->correspondence.min_pair_angle_deg);
  c.Get("volume_margin_m", &o->correspondence.volume_margin_m);
  c.Get("share_merged_images", &o->correspondence.share_merged_images);
  c.Get("ipr_passes", &o->correspondence.ipr_passes);
  c.Get("particle_sigma_px", &o->correspondence.particle_sigma_px);
  c.Get("ipr_first_residual_scale", &o->correspondence.ipr_first_residual_scale);
  c.Get("ipr_pairs_from_pass", &o->correspondence.ipr_pairs_from_pass);
  c.Get("ipr_prune_overlap_px", &o->correspondence.ipr_prune_overlap_px);
  c.Get("ipr_min_pair_intensity", &o->correspondence.ipr_min_pair_intensity);
  c.Get("ipr_fragment_reach_px", &o->correspondence.ipr_fragment_reach_px);
  c.Get("ipr_fragment_intensity", &o->correspondence.ipr_fragment_intensity);
  const ConfigNode t = node.Child("tracking");
  t.Get("dt_s", &o->tracking.dt_s);
  t.Get("max_speed_m_s", &o->tracking.max_speed_m_s);
  t.Get("prediction_radius_m", &o->tracking.prediction_radius_m);
  t.GetEnum("criterion", &o->tracking.criterion, kLinkCriterionNames);
  t.Get("max_gap_frames", &o->tracking.max_gap_frames);
  t.Get("min_length_frames", &o->tracking.min_length_frames);
  t.Get("smoothing_half_window", &o->tracking.smoothing_half_window);
  node.Get("chunk_frames", &o->chunk_frames);
  const ConfigNode beads = node.Child("beads");
  beads.Get("enabled", &o->beads.enabled);
  beads.Get("diameter_m", &o->beads.diameter_m);
  beads.Get("bulk_rgb", &o->beads.bulk_rgb);
  beads.Get("tracer_rgb", &o->beads.tracer_rgb);
  beads.GetEnum("bayer", &o->beads.bayer, kBayerPatternNames);
  beads.Get("blob_centroids", &o->beads.blob_centroids);
  beads.Get("max_pair_depth_d", &o->beads.max_pair_depth_d);
  beads.Get("min_brightness", &o->beads.colours.min_brightness);
  beads.Get("min_angle_deg", &o->beads.colours.min_angle_deg);
  const ConfigNode found = beads.Child("detection");
  found.Get("edge_snr", &o->beads.detection.edge_snr);
  found.Get("blob_snr", &o->beads.detection.blob_snr);
  found.Get("min_radius_px", &o->beads.detection.min_radius_px);
  found.Get("max_radius_px", &o->beads.detection.max_radius_px);
  found.Get("min_arc_share", &o->beads.detection.min_arc_share);
  found.Get("inlier_px", &o->beads.detection.inlier_px);
  if (o->beads.enabled) {
    // Circle centres triangulate within about a pixel, not the tenth of one of grey spots.
    if (!o->given.count("correspondence.tolerance_px")) o->correspondence.tolerance_px = 1.5;
    if (!o->given.count("correspondence.max_residual_px")) {
      o->correspondence.max_residual_px = 1.5;
    }
    // A tracer half hidden in one camera behind a tracer in front is matched in the other two.
    if (!o->given.count("correspondence.keep_pairs")) o->correspondence.keep_pairs = true;
    // In a bed a pair's third image is nearly always behind a bead, so the pair check explains
    // almost every pair: a pair only when unambiguous (issue 29's bound case in
    // bench/RESULTS.md: fewer ghosts, as many tracers found).
    if (!o->given.count("correspondence.pairs_unique_in_band")) {
      o->correspondence.pairs_unique_in_band = true;
    }
  }
  std::string why;
  if (!o->IsValid(&why)) node.Fail(why.substr(0, why.find(' ')), why.substr(why.find(' ') + 1));
}

std::string PtvSummary::BriefReport() const {
  const std::string dropped =
      pairs_below_surface > 0
          ? fmt::format(", {} more pairs off the bed surface dropped", pairs_below_surface)
          : std::string();

  return fmt::format(
      "{} frames; 2-D particles per camera {} / {} / {}; {} 3-D particles ({} triplets, {} "
      "pairs{}); {}; time {:.2f} s (read+detect {:.2f}, match {:.2f}, track {:.2f})",
      frames, particles_2d[0], particles_2d[1], particles_2d[2], particles_3d,
      correspondence.triplets, correspondence.pairs - pairs_below_surface, dropped,
      tracking.BriefReport(), total_s, read_detect_s, match_s, track_s);
}

namespace {

using Clock = std::chrono::steady_clock;
double Seconds(Clock::time_point a, Clock::time_point b) {
  return std::chrono::duration<double>(b - a).count();
}

// Runs body(i) for i in [0, n) over OpenMP threads; rethrows the error of the lowest failing i,
// so the message does not depend on the thread count.
template <class Body>
void ParallelFor(int n, Body&& body) {
  std::vector<std::exception_ptr> errors(n);
#pragma omp parallel for schedule(dynamic, 1)
  for (int i = 0; i < n; ++i) {
    try {
      body(i);
    } catch (...) {
      errors[i] = std::current_exception();
    }
  }
  for (auto& e : errors) {
    if (e) std::rethrow_exception(e);
  }
}

// A camera's frames are files or, from the Python module, images in memory.
std::size_t FrameCount(const PtvCamera& cam) {
  return cam.images.empty() ? cam.frames.size() : cam.images.size();
}
std::string FrameName(const PtvCamera& cam, std::size_t frame) {
  return cam.images.empty() ? cam.frames.path(frame) : fmt::format("{} frame {}", cam.file, frame);
}
std::string SequenceName(const PtvCamera& cam) {
  return cam.images.empty() ? cam.frames.pattern() : cam.file + " frames";
}

cv::Mat ReadFrame(const PtvCamera& cam, int camera_index, std::size_t frame,
                  const BeadPtvOptions& beads) {
  cv::Mat image;
  try {
    image = cam.images.empty() ? cam.frames.Read(frame, beads.enabled) : cam.images.at(frame);
    if (beads.enabled && beads.bayer != BayerPattern::kNone) {
      image = Demosaic(image, beads.bayer, FrameName(cam, frame));
    }
    if (beads.enabled && image.channels() != 3) {
      throw InputError(FrameName(cam, frame) +
                       ": a grey frame; ptv.beads needs colour frames (or ptv.beads.bayer for "
                       "a mosaic)");
    }
  } catch (const InputError& e) {
    throw InputError(fmt::format("camera {} frame {}: {}", camera_index + 1, frame, e.what()));
  }
  const cv::Size expected = cam.model->image_size();
  if (expected.area() > 0 && image.size() != expected) {
    throw InputError(fmt::format("{}: frame {} is {}x{} px but camera file {} is for {}x{} px",
                                 FrameName(cam, frame), frame, image.cols, image.rows, cam.file,
                                 expected.width, expected.height));
  }
  return image;
}

// Settings chosen from a few frames spread over the sequence (settings.h).
void ChooseFromSample(std::span<const PtvCamera> cameras,
                      const std::vector<const calibration::CameraModel*>& models,
                      const std::array<cv::Mat, 3>& background, PtvOptions* options,
                      PtvSummary* summary) {
  const std::size_t total = FrameCount(cameras[0]);
  const std::size_t count = std::min<std::size_t>(options->auto_sample_frames, total);
  std::vector<std::array<cv::Mat, 3>> frames(count);
  ParallelFor(static_cast<int>(3 * count), [&](int task) {
    const int c = task % 3;
    const std::size_t k = static_cast<std::size_t>(task / 3);
    frames[k][c] = ReadFrame(cameras[c], c, (2 * k + 1) * total / (2 * count), {});
  });
  SceneMeasurement m;
  std::vector<cv::Mat> all;
  for (const auto& f : frames) all.insert(all.end(), f.begin(), f.end());
  const bool background_images = !background[0].empty();
  if (!background_images) MeasureLevels(all, options->detection.polarity, &m);
  std::vector<std::array<std::vector<Particle2D>, 3>> detected(count);
  auto detect = [&] {
    ParallelFor(static_cast<int>(3 * count), [&](int task) {
      const int c = task % 3;
      const std::size_t k = static_cast<std::size_t>(task / 3);
      DetectParticles(frames[k][c], options->detection, background[c], cameras[c].mask,
                      &detected[k][c]);
    });
    MeasureDetections(detected, frames[0][0].size(), &m);
  };
  // The threshold depends on the typical peak, which needs a first detection.
  ChooseDetection(m, options->given, background_images, &options->detection);
  detect();
  summary->chosen = ChooseDetection(m, options->given, background_images, &options->detection);
  detect();
  MeasureMatching(models, detected, &m);
  ChooseMatching(m, options->given, &options->correspondence, &summary->chosen);
  summary->measured = m;
}

// Camera files given in another order than their frame folders match next to nothing and give
// a run that looks normal (issue 31). On three frames spread over the sequence, the triplets
// found with the files as given are set against every other order of them; an order that
// matches more than twice as many (and at least 20) is a mistake named, not a run. When no order
// matches a tenth of the particles, the calibrations do not fit the frames: a warning (returned),
// since a camera calibrated from a mirrored plate image cannot be told by `calibrate` from a
// plate whose markers are mirror-symmetric (issue 31, row 11).
template <class Detect>
std::string CheckCameraOrder(std::span<const PtvCamera> cameras,
                             const std::vector<const calibration::CameraModel*>& models,
                             CorrespondenceOptions probe, Detect&& detect) {
  const std::size_t total = FrameCount(cameras[0]);
  const std::size_t count = std::min<std::size_t>(3, total);
  std::vector<std::array<std::vector<Particle2D>, 3>> sample(count);
  ParallelFor(static_cast<int>(3 * count), [&](int task) {
    const std::size_t k = static_cast<std::size_t>(task / 3);
    sample[k][task % 3] = detect(task % 3, (2 * k + 1) * total / (2 * count));
  });
  probe.keep_pairs = false;
  probe.ipr_passes = 0;
  std::array<int, 3> order{0, 1, 2}, best_order = order;
  std::int64_t as_given = 0, best = -1;
  do {
    const Matcher matcher({models[order[0]], models[order[1]], models[order[2]]}, probe);
    std::int64_t triplets = 0;
    for (const auto& frame : sample)
      triplets += static_cast<std::int64_t>(matcher.Match(frame).size());
    if (order == std::array<int, 3>{0, 1, 2}) as_given = triplets;
    if (triplets > best) {
      best = triplets;
      best_order = order;
    }
  } while (std::next_permutation(order.begin(), order.end()));
  std::int64_t detected = std::numeric_limits<std::int64_t>::max();  // the fewest of a camera
  for (int c = 0; c < 3; ++c) {
    std::int64_t n = 0;
    for (const auto& frame : sample) n += static_cast<std::int64_t>(frame[c].size());
    detected = std::min(detected, n);
  }
  if (best < 20 || 2 * as_given >= best) {
    if (detected < 60 || 10 * as_given >= detected) return {};
    return fmt::format(
        "on {} sample frames the cameras match {} triplets of the {} or more particles each "
        "detects: the camera files do not fit these frames (another rig, a camera moved since "
        "its calibration, or a plate image mirrored by a flip setting or a mirror in the light "
        "path; docs/formats.md, plate file)",
        count, as_given, detected);
  }
  throw InputError(fmt::format(
      "ptv: the camera files do not pair with the frame folders as given: on {} sample frames, "
      "{} triplets as given against {} with camera 1's frames on {}, camera 2's on {}, camera "
      "3's on {}; put the --camera files in the order of their --frames",
      count, as_given, best, cameras[best_order[0]].file, cameras[best_order[1]].file,
      cameras[best_order[2]].file));
}

// The image radius (px) of a sphere of `radius_m` nearest the camera and farthest from it within
// the volume grown by `margin_m`, at its eight corners and centre: sqrt(tr(J J^T) / 2) x radius,
// J the projection's Jacobian there.
std::pair<double, double> BeadImageRadii(const calibration::CameraModel& model,
                                         const calibration::CalibratedVolume& volume,
                                         double margin_m, double radius_m) {
  const Eigen::Vector3d lo = volume.min.array() - margin_m, hi = volume.max.array() + margin_m;
  double largest = 0, smallest = std::numeric_limits<double>::infinity();
  for (int corner = 0; corner <= 8; ++corner) {
    Eigen::Vector3d p = 0.5 * (lo + hi);
    if (corner < 8) {
      for (int axis = 0; axis < 3; ++axis) p[axis] = (corner >> axis) & 1 ? hi[axis] : lo[axis];
    }
    const Eigen::Matrix<double, 2, 3> j = model.ProjectJacobian(p);
    const double r = radius_m * std::sqrt(0.5 * (j * j.transpose()).trace());
    if (!std::isfinite(r)) continue;
    largest = std::max(largest, r);
    smallest = std::min(smallest, r);
  }
  if (!(largest > 0)) return {0.0, 0.0};
  return {largest, smallest};
}

}  // namespace

PtvSummary RunPtv(std::span<const PtvCamera> cameras, const PtvOptions& options_in,
                  TrackSink* writer, const ProgressCallback& progress) {
  const auto t_start = Clock::now();
  std::string why;
  if (!options_in.IsValid(&why)) throw InputError("ptv." + why);
  PtvOptions options = options_in;
  if (cameras.size() != 3) {
    throw InputError(fmt::format("ptv: three cameras are needed, got {}", cameras.size()));
  }
  for (std::size_t c = 0; c < 3; ++c) {
    if (!cameras[c].model) throw InputError(fmt::format("ptv: camera {} has no model", c + 1));
    if (FrameCount(cameras[c]) == 0) {
      throw InputError(fmt::format("camera {} ({}): no frames match '{}'", c + 1, cameras[c].file,
                                   SequenceName(cameras[c])));
    }
  }
  for (std::size_t c = 1; c < 3; ++c) {
    const std::size_t n0 = FrameCount(cameras[0]), nc = FrameCount(cameras[c]);
    if (n0 != nc) {
      const std::size_t shorter = n0 < nc ? 0 : c;
      const std::size_t longer = n0 < nc ? c : 0;
      const std::size_t missing = std::min(n0, nc);
      throw InputError(fmt::format(
          "frame {} ({}) of camera {} has no counterpart in camera {}: '{}' has {} frames, "
          "'{}' has {} (a missing or extra frame)",
          missing, FrameName(cameras[longer], missing), longer + 1, shorter + 1,
          SequenceName(cameras[shorter]), n0 < nc ? n0 : nc, SequenceName(cameras[longer]),
          n0 < nc ? nc : n0));
    }
  }
  std::vector<const calibration::CameraModel*> models;
  std::vector<cv::Mat> masks;
  bool any_mask = false;
  for (const PtvCamera& cam : cameras) {
    models.push_back(cam.model);
    masks.push_back(cam.mask);
    any_mask = any_mask || !cam.mask.empty();
  }
  std::vector<std::string> names;
  for (const PtvCamera& cam : cameras) names.push_back(cam.file);
  const calibration::CalibratedVolume volume = CheckRig(models, names);
  if (options.beads.enabled && !options.given.count("correspondence.hidden_radius_px")) {
    // A pair's missing third image is explained when a detected tracer image covers its
    // projection: within a bead's image radius (at the volume's centre, largest camera).
    double radius_px = 0;
    for (const calibration::CameraModel* model : models) {
      const Eigen::Matrix<double, 2, 3> j = model->ProjectJacobian(volume.Centre());
      radius_px = std::max(
          radius_px, 0.5 * options.beads.diameter_m * std::sqrt(0.5 * (j * j.transpose()).trace()));
    }
    options.correspondence.hidden_radius_px = radius_px;
  }
  const std::size_t total = FrameCount(cameras[0]);
  // Backgrounds from frames sampled evenly over the sequence.
  std::array<cv::Mat, 3> background;
  if (options.background.method != BackgroundMethod::kNone) {
    const std::size_t count = std::min<std::size_t>(options.background.frames, total);
    ParallelFor(3, [&](int c) {
      std::vector<cv::Mat> sample;
      for (std::size_t k = 0; k < count; ++k) {
        sample.push_back(ReadFrame(cameras[c], c, k * total / count, {}));
      }
      background[c] =
          EstimateBackground(sample, options.background.method, options.detection.polarity);
    });
  }

  PtvSummary summary;
  const bool beads = options.beads.enabled;
  BeadColours colours;
  // Bead mode: per camera, the detection with the tracer images' radius range measured once.
  std::array<BeadDetectionOptions, 3> bead_detection;
  if (beads) {
    const BeadPtvOptions& b = options.beads;
    // Frames spread over the sequence, every camera.
    const std::size_t count = std::min<std::size_t>(options.auto_sample_frames, total);
    std::vector<cv::Mat> sample(3 * count);
    ParallelFor(static_cast<int>(3 * count), [&](int task) {
      const std::size_t k = static_cast<std::size_t>(task / 3);
      sample[task] = ReadFrame(cameras[task % 3], task % 3, (2 * k + 1) * total / (2 * count), b);
    });
    colours = b.bulk_rgb.minCoeff() >= 0 ? BeadColoursFromRgb(b.bulk_rgb, b.tracer_rgb)
                                         : FitBeadColours(sample, b.colours);
    summary.bead_colours = colours.Describe();
    for (int c = 0; c < 3; ++c) {
      bead_detection[c] = b.detection;
      if (b.detection.max_radius_px > 0) continue;
      std::vector<double> radii;
      for (std::size_t k = 0; k < count; ++k) {
        BeadDetectionStats stats;
        DetectTracerBeads(sample[3 * k + c], colours, b.detection, &stats);
        if (stats.radius_px > 0) radii.push_back(stats.radius_px);
      }
      if (radii.empty()) continue;  // no tracer in the sample: every frame estimates its own
      std::sort(radii.begin(), radii.end());
      const double typical = radii[radii.size() / 2];
      // The sample's typical image within 15 %, and up to what a bead's image is nearest the
      // camera in the reconstruction volume: a heap against the chute's wall stands nearer the
      // cameras than the bed's middle, by more than 15 % of scale. (The far side is not widened:
      // beads there lie under others, and a smaller bound finds more false circles.)
      const auto [nearest, farthest] =
          BeadImageRadii(*models[static_cast<std::size_t>(c)], volume,
                         options.correspondence.volume_margin_m, 0.5 * b.diameter_m);
      bead_detection[c].min_radius_px = 0.85 * typical;
      bead_detection[c].max_radius_px = std::max(1.15 * typical, 1.1 * nearest);
      summary.bead_colours += fmt::format(
          "; camera {} tracer images {:.2f} px in radius ({:.2f}-{:.2f} over the volume), "
          "searched {:.2f}-{:.2f}",
          c + 1, typical, farthest, nearest, bead_detection[c].min_radius_px,
          bead_detection[c].max_radius_px);
    }
  } else if (options.auto_settings) {
    ChooseFromSample(cameras, models, background, &options, &summary);
    if (!options.IsValid(&why)) throw InputError("ptv (settings chosen from the data): " + why);
  }
  summary.used = options;
  // One camera's frame: its particles (bead mode: circle centres, or blob centroids, of the
  // tracer images, which `found` receives).
  auto detect = [&](int c, const cv::Mat& image, std::vector<Particle2D>* particles,
                    std::vector<BeadImage>* found) {
    if (!beads) {
      DetectParticles(image, options.detection, background[c], cameras[c].mask, particles);
      return;
    }
    *found = DetectTracerBeads(image, colours, bead_detection[c]);
    particles->clear();
    for (const BeadImage& bead : *found) {
      const Eigen::Vector2d& at = options.beads.blob_centroids ? bead.blob_centroid : bead.centre;
      Particle2D p;
      p.x = static_cast<float>(at.x());
      p.y = static_cast<float>(at.y());
      p.peak = p.intensity = bead.peak;
      p.area_px = static_cast<int>(M_PI * bead.radius_px * bead.radius_px);
      particles->push_back(p);
    }
  };
  const std::string cameras_warning =
      CheckCameraOrder(cameras, models, options.correspondence, [&](int c, std::size_t frame) {
        std::vector<Particle2D> particles;
        std::vector<BeadImage> found;
        detect(c, ReadFrame(cameras[c], c, frame, options.beads), &particles, &found);
        return particles;
      });
  if (!cameras_warning.empty()) summary.warnings.push_back("ptv: " + cameras_warning);
  const Matcher matcher(models, options.correspondence, any_mask ? masks : std::vector<cv::Mat>{});
  Tracker tracker(options.tracking);
  const std::size_t chunk = static_cast<std::size_t>(options.chunk_frames);
  std::vector<std::array<std::vector<Particle2D>, 3>> detected(chunk);
  std::vector<std::array<std::vector<BeadImage>, 3>> bead_images(beads ? chunk : 0);
  // Frames are kept for the chunk: the pair check looks at the third camera's pixels, and the
  // iterative reconstruction subtracts particle images from them.
  const bool keep_images =
      options.correspondence.keep_pairs || (!beads && options.correspondence.ipr_passes > 0);
  std::vector<std::array<cv::Mat, 3>> images(keep_images ? chunk : 0);
  std::vector<std::vector<Match3D>> matched(chunk);
  std::vector<CorrespondenceStats> stats(chunk);
  BedSurface surface(2 * options.beads.diameter_m);
  std::vector<Particle3D> frame_particles;
  std::vector<FrameParticle> out_particles;
  for (std::size_t first = 0; first < total; first += chunk) {
    const int n = static_cast<int>(std::min(chunk, total - first));
    const auto t0 = Clock::now();
    ParallelFor(3 * n, [&](int task) {
      const int c = task % 3;
      cv::Mat image = ReadFrame(cameras[c], c, first + task / 3, options.beads);
      detect(c, image, &detected[task / 3][c], beads ? &bead_images[task / 3][c] : nullptr);
      if (keep_images) images[task / 3][c] = std::move(image);
    });
    const auto t1 = Clock::now();
    ParallelFor(n, [&](int i) {
      stats[i] = {};
      if (keep_images) {
        std::array<ForegroundView, 3> views;
        for (int c = 0; c < 3; ++c) {
          if (beads) {  // a pair's third image may lie behind a bead of the bed
            views[c].opaque = &images[i][c];
            views[c].opaque_level = options.beads.colours.min_brightness *
                                    (images[i][c].depth() == CV_16U ? 65535.0 : 255.0);
          } else {
            views[c] = {&images[i][c], &background[c], &options.detection};
          }
        }
        matched[i] = matcher.Match(detected[i], &stats[i], views);
      } else {
        matched[i] = matcher.Match(detected[i], &stats[i]);
      }
      if (!beads || options.beads.blob_centroids) return;
      // Each point the centre of the sphere whose outlines the matched images show.
      for (Match3D& m : matched[i]) {
        std::vector<std::vector<Eigen::Vector2d>> outlines(3);
        for (int c = 0; c < 3; ++c) {
          if (m.particle[c] >= 0) {
            outlines[c] = bead_images[i][c][static_cast<std::size_t>(m.particle[c])].outline;
          }
        }
        const SphereFit sphere =
            FitSphereCentre(models, outlines, 0.5 * options.beads.diameter_m, m.world);
        if (sphere.converged) {
          m.world = sphere.centre;
          m.residual_px = static_cast<float>(sphere.rms_px);
        }
      }
    });
    if (beads && options.correspondence.keep_pairs && options.beads.max_pair_depth_d > 0) {
      // This chunk's triplets extend the bed surface; its pairs far below it are ghosts.
      for (int i = 0; i < n; ++i) {
        for (const Match3D& m : matched[i]) {
          if (m.camera_count == 3) surface.Add(m.world);
        }
      }
      const double depth = options.beads.max_pair_depth_d * options.beads.diameter_m;
      for (int i = 0; i < n; ++i) {
        // A pair explained only by a bead in the third camera needs the bed known there.
        const auto below = [&](const Match3D& m) {
          return m.camera_count == 2 &&
                 surface.RefusesPair(m.world, m.behind_bead, depth, options.beads.diameter_m);
        };
        const auto end = std::remove_if(matched[i].begin(), matched[i].end(), below);
        summary.pairs_below_surface += matched[i].end() - end;
        matched[i].erase(end, matched[i].end());
      }
    }
    const auto t2 = Clock::now();
    for (int i = 0; i < n; ++i) {
      const std::int64_t frame = static_cast<std::int64_t>(first) + i;
      for (int c = 0; c < 3; ++c) summary.particles_2d[c] += detected[i][c].size();
      summary.correspondence.Add(stats[i]);
      frame_particles.clear();
      out_particles.clear();
      for (const Match3D& m : matched[i]) {
        frame_particles.push_back({m.world, m.residual_px, m.camera_count});
        out_particles.push_back({frame, m.world, m.residual_px, m.camera_count});
      }
      summary.particles_3d += static_cast<std::int64_t>(frame_particles.size());
      tracker.AddFrame(frame, frame_particles);
      if (writer) {
        writer->AddParticles(out_particles);
        for (const Track& t : tracker.TakeFinished()) writer->AddTrack(t);
      } else {
        tracker.TakeFinished();
      }
    }
    const auto t3 = Clock::now();
    summary.read_detect_s += Seconds(t0, t1);
    summary.match_s += Seconds(t1, t2);
    summary.track_s += Seconds(t2, t3);
    summary.frames += n;
    const std::string detail = fmt::format("{} 3-D particles", summary.particles_3d);
    ReportProgress(progress, {"ptv", static_cast<std::int64_t>(first) + n,
                              static_cast<std::int64_t>(total), detail});
  }
  tracker.Finish();
  for (const Track& t : tracker.TakeFinished()) {
    if (writer) writer->AddTrack(t);
  }
  summary.tracking = tracker.summary();
  summary.total_s = Seconds(t_start, Clock::now());
  return summary;
}

}  // namespace chutelab::ptv
