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
#include "chutelab/synth/recordings.h"
#include "chutelab/synth/rig.h"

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
  Config render = Config::FromString("render_dem:\n  piv: {enabled: false}\n  ptv: {enabled: "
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
      const cv::Mat image =
          ReadImageKeepingColour(out + "/beads/" + cameras[c].camera.name + "/0000" +
                                 std::to_string(f) + ".png");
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
