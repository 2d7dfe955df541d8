// chutelab.Camera, shared by the calibration and PTV bindings.
#pragma once

#include <pybind11/pybind11.h>

#include <memory>
#include <optional>
#include <string>
#include <vector>

#include "chutelab/calibration/camera_model.h"
#include "chutelab/calibration/pipeline.h"

namespace chutelab::python {

// A camera model and, when Python fitted it, what the calibration did (copies share both).
struct Camera {
  std::shared_ptr<calibration::CameraModel> model;
  std::shared_ptr<const calibration::PipelineResult> fit;  // null for a camera file
  std::optional<Provenance> provenance;  // a loaded file's, kept when it is saved again
};

// Each item a chutelab.Camera or a camera file path (read by LoadCameraModel).
std::vector<Camera> CamerasFrom(const pybind11::list& cameras, const std::string& name);

}  // namespace chutelab::python
