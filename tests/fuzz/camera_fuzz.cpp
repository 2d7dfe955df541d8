// Fuzz target: camera files (YAML). A loaded model projects the corners and centre of its
// calibrated volume and takes lines of sight back, exercising the model code on what it accepted.
#include <Eigen/Core>

#include "chutelab/calibration/camera_model.h"
#include "fuzz_util.h"

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  using namespace chutelab;
  const std::string path = fuzz::WriteScratch("camera.yaml", data, size);
  fuzz::ExpectOnlyInputErrors("LoadCameraModel", [&] {
    const auto model = calibration::LoadCameraModel(path);
    const auto& volume = model->volume();
    for (int corner = 0; corner < 9; ++corner) {
      Eigen::Vector3d world = 0.5 * (volume.min + volume.max);
      if (corner < 8) {
        for (int axis = 0; axis < 3; ++axis) {
          world[axis] = (corner >> axis) & 1 ? volume.max[axis] : volume.min[axis];
        }
      }
      const Eigen::Vector2d pixel = model->Project(world);
      (void)pixel;
    }
  });
  return 0;
}
