// The paper's kind of PTV recording from a DEM run (issue 29): dem.run.view frames rendered by
// `render dem`'s bead part (every bead a shaded sphere, tracers blue), and the tracer beads
// found in those images where the truth says the cameras see them.
#include <gtest/gtest.h>

#include <cmath>
#include <filesystem>
#include <map>

#include "chutelab/core/config.h"
#include "chutelab/core/error.h"
#include "chutelab/core/image.h"
#include "chutelab/core/text_table.h"
#include "chutelab/dem/scene.h"
#include "chutelab/ptv/beads.h"
#include "chutelab/ptv/pipeline.h"
#include "chutelab/synth/recordings.h"
#include "chutelab/synth/rig.h"
#include "ptv_test_util.h"

namespace chutelab {
namespace {

TEST(BeadRecording, RenderDemDrawsEveryBeadAndTheTracersAreFoundWhereTheTruthSeesThem) {
  Config scene_config = Config::FromString(R"(
dem:
  chute: {z_start: -0.05, z_outlet: 0.03}
  stiffness: {max_overlap: 0.02, impact_speed: 2.0, steps_per_contact: 20}
  feed: {mass_rate: 0.4, x_min: -0.012, x_max: 0.012, y_min: 0.002, y_max: 0.014, z: -0.045,
         velocity: [0, 0, 1.2], tracer_fraction: 0.2}
  run: {end_time: 0.08, average_time: 0.01, snapshot_interval: 0,
        view: {interval: 0.0005, duration: 0.0015, box_min: [-0.035, 0, -0.03],
               box_max: [0.035, 0.035, 0.03]}}
  fields: {nx: 28, ny: 20, nz: 20}
)");
  const auto tmp = std::filesystem::temp_directory_path() / "chutelab_bead_recording";
  std::filesystem::remove_all(tmp);
  std::filesystem::create_directories(tmp);
  const std::string run = (tmp / "run.h5").string();
  dem::RunScene(dem::SceneOptions::FromConfig(scene_config.Root().Child("dem")), run);
  const std::string rig = std::string(CHUTELAB_SOURCE_DIR) + "/data_samples/rigs/ptv_rig.yaml";
  Config render = Config::FromString(
      "render_dem:\n  piv: {enabled: false}\n  ptv: {enabled: "
      "false}\n  beads: {enabled: true, frames: 3, rig: " +
      rig + "}\n");
  const std::string out = (tmp / "out").string();
  synth::RecordDem(synth::DemRecordingOptions::FromConfig(render.Root().Child("render_dem")), run,
                   out);
  const auto cameras = synth::LoadRig(out + "/beads/rig.yaml");
  ASSERT_EQ(cameras.size(), 3u);
  const NumericTable truth = ReadNumericTable(out + "/beads/truth_tracks.csv", 9);
  ASSERT_FALSE(truth.rows.empty());
  const synth::SceneRenderOptions look = synth::DemBeadRecordingOptions().render;
  const ptv::BeadColours colours = ptv::BeadColoursFromRgb(look.bead_rgb, look.tracer_rgb);
  int well_seen = 0, found = 0, blue = 0;
  double error_sq = 0;
  for (int f = 0; f < 3; ++f) {
    for (std::size_t c = 0; c < 3; ++c) {
      const cv::Mat image = ReadImageKeepingColour(out + "/beads/" + cameras[c].camera.name +
                                                   "/0000" + std::to_string(f) + ".png");
      ASSERT_EQ(image.type(), CV_8UC3);
      ASSERT_EQ(image.size(), cameras[c].camera.image_size);
      const auto beads = ptv::DetectTracerBeads(image, colours, {});
      for (const auto& row : truth.rows) {
        if (static_cast<int>(row[1]) != f || row[6 + c] < 0.5) continue;
        const Eigen::Vector2d pixel = cameras[c].camera.Project({row[2], row[3], row[4]});
        if (pixel.x() < 15 || pixel.y() < 15 || pixel.x() > image.cols - 15 ||
            pixel.y() > image.rows - 15) {
          continue;
        }
        ++well_seen;
        // The pixel at a well-seen tracer's centre is the tracer's blue (unless its highlight).
        const cv::Vec3b bgr = image.at<cv::Vec3b>(static_cast<int>(std::lround(pixel.y())),
                                                  static_cast<int>(std::lround(pixel.x())));
        blue += bgr[0] > bgr[2] + 30 ? 1 : 0;
        double nearest = 1e9;
        for (const auto& bead : beads) nearest = std::min(nearest, (bead.centre - pixel).norm());
        if (nearest < 2) {
          ++found;
          error_sq += nearest * nearest;
        }
      }
    }
  }
  std::printf("%d well-seen tracer images, %d blue at their centre, %d found, RMS %.3f px\n",
              well_seen, blue, found, std::sqrt(error_sq / std::max(found, 1)));
  ASSERT_GT(well_seen, 20);
  EXPECT_GE(blue, 0.9 * well_seen);
  EXPECT_GE(found, 0.9 * well_seen);
  EXPECT_LE(std::sqrt(error_sq / found), 0.5);
  // The PTV job in bead mode on the three frames: sphere centres of the tracers the truth says
  // at least two cameras see half of, against the DEM's centres (plate frame, Z = chute y: the
  // bed's normal). Cameras: Soloff models fitted to exact projections of the rig.
  std::vector<std::unique_ptr<calibration::CameraModel>> models;
  std::vector<ptv::PtvCamera> ptv_cameras(3);
  for (std::size_t c = 0; c < 3; ++c) {
    models.push_back(
        ptv::testing::FitModel(cameras[c].camera, {-0.03, -0.03, -0.002}, {0.03, 0.03, 0.03}));
    ptv_cameras[c].file = cameras[c].camera.name;
    ptv_cameras[c].model = models.back().get();
    ptv_cameras[c].frames =
        ImageSequence::FromPattern(out + "/beads/" + cameras[c].camera.name + "/%05d.png");
  }
  ptv::PtvOptions options;
  options.beads.enabled = true;
  options.correspondence.tolerance_px = 1.5;
  options.correspondence.max_residual_px = 1.5;
  options.tracking.dt_s = 0.0005;
  options.tracking.min_length_frames = 2;
  options.correspondence.keep_pairs = true;
  options.correspondence.pairs_unique_in_band = true;  // the bead defaults of `chutelab ptv`
  options.correspondence.hidden_radius_px = 12;
  struct Collect : ptv::TrackSink {
    std::vector<ptv::FrameParticle> particles;
    void AddTrack(const ptv::Track&) override {}
    void AddParticles(const std::vector<ptv::FrameParticle>& p) override {
      particles.insert(particles.end(), p.begin(), p.end());
    }
  } sink;
  const ptv::PtvSummary summary = ptv::RunPtv(ptv_cameras, options, &sink);
  std::printf("ptv beads: %s\n  colours %s\n", summary.BriefReport().c_str(),
              summary.bead_colours.c_str());
  const double d = 3e-3;
  int truth3d = 0, found3d = 0;
  double sq = 0, bias_z = 0;
  for (const auto& row : truth.rows) {
    int seen = 0;
    for (int c = 0; c < 3; ++c) seen += row[6 + c] >= 0.5 ? 1 : 0;
    if (seen < 2) continue;
    ++truth3d;
    const Eigen::Vector3d centre(row[2], row[3], row[4]);
    double nearest = 1e9;
    Eigen::Vector3d error = Eigen::Vector3d::Zero();
    for (const auto& p : sink.particles) {
      if (p.frame != static_cast<std::int64_t>(row[1])) continue;
      const double distance = (p.world - centre).norm();
      if (distance < nearest) {
        nearest = distance;
        error = p.world - centre;
      }
    }
    if (nearest > 0.5 * d) continue;
    ++found3d;
    sq += error.squaredNorm();
    bias_z += error.z();
  }
  int ghosts = 0;
  for (const auto& p : sink.particles) {
    bool on_tracer = false;
    for (const auto& row : truth.rows) {
      on_tracer =
          on_tracer || (static_cast<std::int64_t>(row[1]) == p.frame &&
                        (p.world - Eigen::Vector3d(row[2], row[3], row[4])).norm() < 0.5 * d);
    }
    ghosts += on_tracer ? 0 : 1;
  }
  const double rms = std::sqrt(sq / std::max(found3d, 1));
  std::printf(
      "3-D: %d tracers half seen by two cameras or more, %d found, %zu points, %d ghosts; "
      "RMS %.3f mm (%.3f d), bias along the bed normal %+.3f mm (%+.3f d)\n",
      truth3d, found3d, sink.particles.size(), ghosts, 1e3 * rms, rms / d,
      1e3 * bias_z / std::max(found3d, 1), bias_z / std::max(found3d, 1) / d);
  ASSERT_GT(truth3d, 30);
  EXPECT_GE(found3d, 0.95 * truth3d);
  EXPECT_LE(ghosts, 0.01 * static_cast<double>(sink.particles.size()) + 1);
  EXPECT_LE(rms, 0.05 * d);
  EXPECT_LE(std::abs(bias_z / found3d), 0.02 * d);

  // A run without views/ is refused by name.
  const std::string plain = (tmp / "plain.h5").string();
  Config plain_config = Config::FromString(R"(
dem:
  chute: {z_start: -0.05, z_outlet: 0.03}
  stiffness: {max_overlap: 0.02, impact_speed: 2.0, steps_per_contact: 20}
  feed: {mass_rate: 0.2, tracer_fraction: 0.2}
  run: {end_time: 0.005, average_time: 0.002, snapshot_interval: 0}
  fields: {nx: 28, ny: 20, nz: 20}
)");
  dem::RunScene(dem::SceneOptions::FromConfig(plain_config.Root().Child("dem")), plain);
  EXPECT_THROW(
      synth::RecordDem(synth::DemRecordingOptions::FromConfig(render.Root().Child("render_dem")),
                       plain, (tmp / "out2").string()),
      InputError);
}

}  // namespace
}  // namespace chutelab
