// Calibration speed (issue 4): calibrating one camera from four 2-megapixel plate images
// (target < 2 s) and three-camera triangulation (target >= 1e6 points/s/core).
// Figures: bench/RESULTS.md.
#include <benchmark/benchmark.h>

#include <filesystem>
#include <random>

#include "chutelab/calibration/fit.h"
#include "chutelab/calibration/pipeline.h"
#include "chutelab/core/image.h"
#include "chutelab/synth/dot_plate.h"

namespace {

using namespace chutelab;
using namespace chutelab::calibration;

// A 1632 x 1224 (2.0 MP) camera 25 degrees off the plate normal with distortion.
synth::PinholeCamera TwoMegapixelCamera() {
  auto camera = synth::MakeThreeCameraRig(Eigen::Vector3d::Zero(), 0.5, 5000, {1632, 1224})[0];
  camera.k1 = -0.2;
  camera.k2 = 0.1;
  return camera;
}

const PipelineInput& PlateSet() {
  static const PipelineInput input = [] {
    const auto dir = std::filesystem::temp_directory_path() / "chutelab_cal_bench";
    std::filesystem::create_directories(dir);
    PipelineInput in;
    in.plate_path = (dir / "plate.yaml").string();
    FILE* f = std::fopen(in.plate_path.c_str(), "w");
    std::fputs(
        "rows: 21\ncols: 21\npitch_m: 0.005\ndot_diameter_m: 0.0012\npolarity: dark\n"
        "reference: {row: 0, col: 0, X: -0.05, Y: -0.05}\nmarkers:\n"
        "  - {row: 10, col: 10, diameter_m: 0.0024}\n  - {row: 10, col: 12, diameter_m: 0.0024}\n",
        f);
    std::fclose(f);
    synth::DotPlateRender render;
    render.noise = 0.01;
    render.vignetting = 0.3;
    for (int level = 0; level < 4; ++level) {
      const double z = -0.015 + 0.01 * level;
      const auto rendered = synth::RenderDotPlate(TwoMegapixelCamera(), {}, z, render);
      const std::string path = (dir / ("plate_" + std::to_string(level) + ".png")).string();
      WriteImage(path, rendered.image);
      in.plate_images.push_back({z, path, {}});
    }
    return in;
  }();
  return input;
}

// Whole `chutelab calibrate --plate` work: read 4 images, detect, match, fit (and select).
// Time: wall clock; CPU: all threads of the process (OMP_NUM_THREADS=1 for one core).
void BM_CalibrateFourTwoMegapixelPlates(benchmark::State& state) {
  const PipelineInput& input = PlateSet();
  PipelineOptions options;
  options.calibrate.model = static_cast<ModelChoice>(state.range(0));
  std::size_t points = 0;
  for (auto _ : state) {
    const PipelineResult result = RunCalibration(input, options);
    points = result.points.size();
    benchmark::DoNotOptimize(result.calibration.model.get());
  }
  state.SetLabel(std::string(EnumToString(kModelChoiceNames, options.calibrate.model)) + ", " +
                 std::to_string(points) + " dots");
}
BENCHMARK(BM_CalibrateFourTwoMegapixelPlates)
    ->Arg(static_cast<int>(ModelChoice::kSoloff))
    ->Arg(static_cast<int>(ModelChoice::kPinhole))
    ->Arg(static_cast<int>(ModelChoice::kAuto))
    ->Unit(benchmark::kMillisecond)
    ->MeasureProcessCPUTime()  // the plates and the model fits run on OpenMP threads
    ->UseRealTime()
    ->Iterations(3);

// Dot detection alone on one 2-MP image.
void BM_DetectDotsTwoMegapixel(benchmark::State& state) {
  const cv::Mat image = ReadImage(PlateSet().plate_images[0].path);
  DotDetectionOptions options;
  options.centre = static_cast<DotCentre>(state.range(0));
  for (auto _ : state) benchmark::DoNotOptimize(DetectDots(image, options).size());
  state.SetLabel(std::string(EnumToString(kDotCentreNames, options.centre)));
}
BENCHMARK(BM_DetectDotsTwoMegapixel)
    ->Arg(static_cast<int>(DotCentre::kCentroid))
    ->Arg(static_cast<int>(DotCentre::kGaussian))
    ->Unit(benchmark::kMillisecond);

// Three Soloff 3-3-2 cameras, triangulating points spread over the volume (single thread).
void BM_TriangulateThreeCameras(benchmark::State& state) {
  auto rig = synth::MakeThreeCameraRig(Eigen::Vector3d::Zero(), 0.5, 4000, {1024, 1024});
  std::vector<std::unique_ptr<CameraModel>> models;
  std::vector<const CameraModel*> cameras;
  for (auto& camera : rig) {
    camera.k1 = -0.2;
    std::vector<CalibrationPoint> points;
    for (int level = 0; level < 4; ++level) {
      for (int i = -10; i <= 10; ++i) {
        for (int j = -10; j <= 10; ++j) {
          const Eigen::Vector3d w(0.005 * i, 0.005 * j, -0.015 + 0.01 * level);
          if (camera.Sees(w, 5)) points.push_back({camera.Project(w), w});
        }
      }
    }
    models.push_back(FitSoloff(points, camera.image_size, {}));
    cameras.push_back(models.back().get());
  }
  std::mt19937 rng(1);
  std::uniform_real_distribution<double> u(-0.9, 0.9);
  std::vector<std::array<Eigen::Vector2d, 3>> observations(4096);
  for (auto& o : observations) {
    const Eigen::Vector3d w(0.05 * u(rng), 0.05 * u(rng), 0.015 * u(rng));
    for (int c = 0; c < 3; ++c) o[c] = rig[c].Project(w);
  }
  std::size_t i = 0;
  for (auto _ : state) {
    const auto& o = observations[i++ & 4095];
    benchmark::DoNotOptimize(Triangulate(cameras, o).world);
  }
  state.SetItemsProcessed(state.iterations());
}
BENCHMARK(BM_TriangulateThreeCameras);

}  // namespace

BENCHMARK_MAIN();
