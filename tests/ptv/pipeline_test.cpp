#include "chutelab/ptv/pipeline.h"

#include <gtest/gtest.h>
#include <algorithm>

#include <filesystem>
#include <fstream>
#include <map>

#include "chutelab/core/error.h"
#include "chutelab/ptv/tracks_io.h"
#include "ptv_sample.h"

namespace chutelab::ptv {
namespace {

namespace fs = std::filesystem;
using testing::Sample;

std::string TempDir(const std::string& name) {
  return (fs::temp_directory_path() / ("chutelab_ptv_" + name)).string();
}

struct Loaded {
  std::vector<std::unique_ptr<calibration::CameraModel>> models;
  std::vector<PtvCamera> cameras;
};

Loaded Load(const std::string& dir, int cameras = 3) {
  Loaded l;
  for (int c = 0; c < cameras; ++c) {
    const std::string file = dir + "/cam" + std::to_string(c + 1) + ".yaml";
    l.models.push_back(calibration::LoadCameraModel(file));
    PtvCamera cam;
    cam.file = file;
    cam.model = l.models.back().get();
    cam.frames = ImageSequence::FromPattern(dir + "/cam" + std::to_string(c + 1) + "/%05d.tif");
    l.cameras.push_back(std::move(cam));
  }
  return l;
}

PtvOptions SampleOptions() {
  PtvOptions o;
  o.detection.background_level = 10;
  o.correspondence.keep_pairs = true;
  o.chunk_frames = 8;
  return o;
}

// Streams a written sample through RunPtv and the HDF5/CSV writer, then scores the tracks
// against the truth: the issue's >= 95 % of true tracks longer than 10 frames recovered over
// >= 90 % of their length, <= 1 % wrong links.
TEST(Pipeline, StreamsFilesToTracksMatchingTheTruth) {
  const std::string dir = TempDir("stream");
  const Sample sample = testing::WriteSample(dir, 30, 250);
  Loaded in = Load(dir);
  const std::string out = dir + "/tracks.h5", csv = dir + "/tracks.csv";
  PtvSummary summary;
  int progress_calls = 0;
  {
    TrackWriter writer(out, csv);
    summary = RunPtv(in.cameras, SampleOptions(), &writer, [&](const ProgressEvent& e) {
      ++progress_calls;
      EXPECT_EQ(e.total, 30);
      return true;
    });
    writer.Finish(Provenance{"ptv_tracks", "ptv: {}\n", {"cam1.yaml"}}, 1.0 / 2000);
  }
  EXPECT_EQ(progress_calls, 4);  // chunks of 8 frames
  EXPECT_EQ(summary.frames, 30);
  std::printf("%s\n", summary.BriefReport().c_str());
  const TrackSet set = ReadTracks(out);
  ASSERT_FALSE(set.ranges.empty());
  // Truth id of every reconstructed point: the truth particle within 0.3 mm at that frame.
  std::map<std::int64_t, int> best_cover;
  std::int64_t links = 0, wrong = 0;
  for (const auto& [begin, end] : set.ranges) {
    std::map<std::int64_t, int> count;
    std::int64_t prev = -2;
    for (std::size_t i = begin; i < end; ++i) {
      const synth::FrameTruth now = synth::TruthAtFrame(sample.truth, set.frame[i]);
      std::int64_t id = -1;
      double best = 3e-4;
      for (std::size_t k = 0; k < now.ids.size(); ++k) {
        const double d = (now.positions[k] - Eigen::Vector3d(set.x[i], set.y[i], set.z[i])).norm();
        if (d < best) {
          best = d;
          id = now.ids[k];
        }
      }
      if (id >= 0) ++count[id];
      if (i > begin) {
        ++links;
        if (id < 0 || id != prev) ++wrong;
      }
      prev = id;
    }
    for (const auto& [id, n] : count) best_cover[id] = std::max(best_cover[id], n);
  }
  int truth_points = 0;
  for (const auto& t : sample.truth) truth_points += static_cast<int>(t.positions.size());
  std::printf("truth points %d, reconstructed %lld, in tracks %zu\n", truth_points,
              static_cast<long long>(summary.particles_3d), set.id.size());
  int long_truth = 0, recovered = 0;
  for (const auto& t : sample.truth) {
    if (t.positions.size() <= 10) continue;
    ++long_truth;
    recovered += best_cover[t.id] >= 0.9 * t.positions.size();
  }
  const double completeness = static_cast<double>(recovered) / long_truth;
  const double wrong_links = static_cast<double>(wrong) / links;
  std::printf("images -> tracks: %d long true tracks, completeness %.4f, wrong links %.5f\n",
              long_truth, completeness, wrong_links);
  EXPECT_GT(long_truth, 50);
  EXPECT_GE(completeness, 0.95);
  EXPECT_LE(wrong_links, 0.01);
  // CSV: the contract's header and one row per track point.
  std::ifstream in_csv(csv);
  std::string header;
  std::getline(in_csv, header);
  EXPECT_EQ(header, "id,frame,X,Y,Z");
  std::size_t rows = 0;
  for (std::string line; std::getline(in_csv, line);) ++rows;
  EXPECT_EQ(rows, set.id.size());
  H5File file = H5File::OpenReadOnly(out);
  EXPECT_EQ(file.GetStringAttribute("/", "kind"), "ptv_tracks");
  for (const char* name : {"tracks/U", "tracks/AX", "tracks/residual_px", "tracks/cameras",
                           "particles/X", "particles/cameras"}) {
    EXPECT_TRUE(file.Exists(name)) << name;
  }
  // Each track point's camera count is its particle's (2 for a pair, 3 for a triplet).
  ASSERT_EQ(set.cameras.size(), set.id.size());
  EXPECT_TRUE(std::all_of(set.cameras.begin(), set.cameras.end(),
                          [](std::int32_t c) { return c == 2 || c == 3; }));
  fs::remove_all(dir);
}

TEST(Pipeline, EmptyFramesAndTracksLeavingTheVolume) {
  // Frames 8-10 are blank; tracers leave the calibrated volume through its faces.
  const std::string dir = TempDir("empty");
  const Sample sample = testing::WriteSample(dir, 20, 150, {8, 10});
  Loaded in = Load(dir);
  TrackWriter writer(dir + "/t.h5", "");
  const PtvSummary summary = RunPtv(in.cameras, SampleOptions(), &writer);
  writer.Finish(Provenance{"ptv_tracks", "", {}}, 1.0 / 2000);
  const TrackSet set = ReadTracks(dir + "/t.h5");
  ASSERT_FALSE(set.id.empty());
  const auto& volume = in.models[0]->volume();
  for (std::size_t i = 0; i < set.id.size(); ++i) {
    EXPECT_TRUE(set.frame[i] < 8 || set.frame[i] > 10);
    EXPECT_TRUE(volume.Contains({set.x[i], set.y[i], set.z[i]}, 1e-9));
  }
  EXPECT_GT(summary.tracking.tracks_kept, 20);
  fs::remove_all(dir);
}

TEST(Pipeline, MismatchedMissingAndCorruptFramesAreNamed) {
  const std::string dir = TempDir("bad");
  testing::WriteSample(dir, 6, 40);
  {
    // Frame 3 of camera 2 is missing, frames 4 and 5 are there: the gap is named as the
    // sequence is read (issue 31), not taken as its end.
    fs::rename(dir + "/cam2/00003.tif", dir + "/cam2_00003.tif");
    try {
      Load(dir);
      FAIL();
    } catch (const InputError& e) {
      const std::string what = e.what();
      EXPECT_NE(what.find("frame 3"), std::string::npos) << what;
      EXPECT_NE(what.find("cam2/00003.tif"), std::string::npos) << what;
    }
    fs::rename(dir + "/cam2_00003.tif", dir + "/cam2/00003.tif");
  }
  {
    // Camera 2 ends a frame early: the cameras' frame counts differ.
    fs::rename(dir + "/cam2/00005.tif", dir + "/cam2_00005.tif");
    Loaded in = Load(dir);
    try {
      RunPtv(in.cameras, SampleOptions(), nullptr);
      FAIL();
    } catch (const InputError& e) {
      const std::string what = e.what();
      EXPECT_NE(what.find("frame 5"), std::string::npos) << what;
      EXPECT_NE(what.find("camera 2"), std::string::npos) << what;
    }
    fs::rename(dir + "/cam2_00005.tif", dir + "/cam2/00005.tif");
  }
  {
    std::ofstream(dir + "/cam3/00004.tif", std::ios::binary) << "not a tiff at all";
    Loaded in = Load(dir);
    try {
      RunPtv(in.cameras, SampleOptions(), nullptr);
      FAIL();
    } catch (const InputError& e) {
      const std::string what = e.what();
      EXPECT_NE(what.find("cam3/00004.tif"), std::string::npos) << what;
      EXPECT_NE(what.find("frame 4"), std::string::npos) << what;
    }
  }
  {
    Loaded in = Load(dir);
    in.cameras.pop_back();
    EXPECT_THROW(RunPtv(in.cameras, SampleOptions(), nullptr), InputError);
  }
  PtvOptions bad = SampleOptions();
  bad.tracking.dt_s = -1;
  std::string why;
  EXPECT_FALSE(bad.IsValid(&why));
  EXPECT_EQ(why.rfind("tracking.dt_s", 0), 0u) << why;
  fs::remove_all(dir);
}

// Issue 31, item 10: camera files in another order than their frame folders matched 77 of 2191
// particles with exit 0. Now the order that pairs them is named; the right order runs.
TEST(Pipeline, CameraFilesInAnotherOrderThanTheFramesAreNamed) {
  const std::string dir = TempDir("order");
  testing::WriteSample(dir, 6, 150);
  Loaded in = Load(dir);
  std::swap(in.cameras[1].model, in.cameras[2].model);
  std::swap(in.cameras[1].file, in.cameras[2].file);
  try {
    RunPtv(in.cameras, SampleOptions(), nullptr);
    FAIL() << "swapped cameras ran";
  } catch (const InputError& e) {
    const std::string what = e.what();
    EXPECT_NE(what.find("do not pair with the frame folders"), std::string::npos) << what;
    EXPECT_NE(what.find("camera 2's on " + dir + "/cam2.yaml"), std::string::npos) << what;
  }
  Loaded right = Load(dir);
  const PtvSummary summary = RunPtv(right.cameras, SampleOptions(), nullptr);
  EXPECT_GT(summary.particles_3d, 6 * 100);
  fs::remove_all(dir);
}

// Issue 31, row 11: a plate image flipped top to bottom (a camera's flip setting, a mirror in the
// light path) calibrates to a camera mirrored in Y with the same residuals, and a plate whose
// markers are mirror-symmetric (the bundled one) cannot tell. The frames can: the run warns.
TEST(Pipeline, ACameraCalibratedFromAMirroredPlateImageIsWarnedOf) {
  const std::string dir = TempDir("mirrored");
  const testing::Sample sample = testing::WriteSample(dir, 6, 150);
  Loaded in = Load(dir);
  const synth::PinholeCamera& truth = sample.rig.truth[1];
  const Eigen::Vector3d margin = Eigen::Vector3d::Constant(0.002);
  std::vector<calibration::CalibrationPoint> points =
      testing::GridPoints(truth, testing::kSampleLo - margin, testing::kSampleHi + margin);
  for (auto& p : points) {  // the flipped image's dots, labelled with the plate's rows reversed
    p.pixel.y() = truth.image_size.height - 1 - p.pixel.y();
    p.world.y() = -p.world.y();
  }
  calibration::SoloffFitOptions fit;
  fit.robust.loss = calibration::RobustLoss::kNone;
  in.models[1] = calibration::FitSoloff(points, truth.image_size, fit);
  in.cameras[1].model = in.models[1].get();
  EXPECT_LE(in.cameras[1].model->statistics().rms_px, 0.01);  // as good a fit as the true one
  const PtvSummary mirrored = RunPtv(in.cameras, SampleOptions(), nullptr);
  ASSERT_EQ(mirrored.warnings.size(), 1u) << mirrored.particles_3d;
  EXPECT_NE(mirrored.warnings[0].find("do not fit these frames"), std::string::npos)
      << mirrored.warnings[0];
  EXPECT_NE(mirrored.warnings[0].find("mirrored"), std::string::npos) << mirrored.warnings[0];
  const Loaded right = Load(dir);
  EXPECT_TRUE(RunPtv(right.cameras, SampleOptions(), nullptr).warnings.empty());
  fs::remove_all(dir);
}

TEST(Pipeline, ConfigReadsEveryOptionAndRejectsBadValues) {
  Config config = Config::FromString(
      "ptv:\n  correspondence: {tolerance_px: 0.7, keep_pairs: true, ipr_passes: 2,\n"
      "    particle_sigma_px: 0.6, share_merged_images: true, ipr_fragment_reach_px: 2,\n"
      "    ipr_fragment_intensity: 0.5}\n"
      "  detection: {joint_fit_px: 3.5, split_merged: false}\n"
      "  tracking: {criterion: nearest_neighbour, dt_s: 0.001}\n  chunk_frames: 4\n");
  PtvOptions o;
  ReadPtvOptions(config.Root().Child("ptv"), &o);
  EXPECT_NO_THROW(config.CheckUnknownKeys());
  EXPECT_DOUBLE_EQ(o.correspondence.tolerance_px, 0.7);
  EXPECT_TRUE(o.correspondence.keep_pairs);
  EXPECT_EQ(o.correspondence.ipr_passes, 2);
  EXPECT_DOUBLE_EQ(o.correspondence.particle_sigma_px, 0.6);
  EXPECT_TRUE(o.correspondence.share_merged_images);
  EXPECT_DOUBLE_EQ(o.correspondence.ipr_fragment_reach_px, 2);
  EXPECT_DOUBLE_EQ(o.correspondence.ipr_fragment_intensity, 0.5);
  EXPECT_EQ(o.tracking.criterion, LinkCriterion::kNearestNeighbour);
  EXPECT_EQ(o.chunk_frames, 4);
  EXPECT_DOUBLE_EQ(o.detection.joint_fit_px, 3.5);
  EXPECT_FALSE(o.detection.split_merged);
  EXPECT_NE(config.EffectiveYaml().find("max_speed_m_s"), std::string::npos);
  Config typo = Config::FromString("ptv:\n  tracking: {max_sped_m_s: 3}\n", "run.yaml");
  PtvOptions o2;
  ReadPtvOptions(typo.Root().Child("ptv"), &o2);
  EXPECT_THROW(typo.CheckUnknownKeys(), InputError);
  Config bad = Config::FromString("ptv:\n  tracking: {max_gap_frames: 99}\n", "run.yaml");
  PtvOptions o3;
  try {
    ReadPtvOptions(bad.Root().Child("ptv"), &o3);
    FAIL();
  } catch (const InputError& e) {
    EXPECT_NE(std::string(e.what()).find("max_gap_frames"), std::string::npos) << e.what();
  }
  Config far = Config::FromString("ptv:\n  detection: {joint_fit_px: 9}\n", "run.yaml");
  PtvOptions o4;
  try {
    ReadPtvOptions(far.Root().Child("ptv"), &o4);
    FAIL();
  } catch (const InputError& e) {
    EXPECT_NE(std::string(e.what()).find("joint_fit_px"), std::string::npos) << e.what();
  }
}

}  // namespace
}  // namespace chutelab::ptv
