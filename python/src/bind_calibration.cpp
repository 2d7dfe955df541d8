// chutelab.calibrate, calibrate_plates, Camera, triangulate: camera models as `chutelab
// calibrate` and `chutelab camera` make and use them.
#include <pybind11/stl.h>

#include <fmt/format.h>
#include <fmt/ranges.h>

#include <cmath>
#include <memory>
#include <optional>
#include <string>
#include <utility>
#include <vector>

#include "bindings.h"
#include "camera.h"
#include "chutelab/calibration/camera_model.h"
#include "chutelab/calibration/pipeline.h"
#include "chutelab/calibration/soloff.h"
#include "chutelab/core/error.h"
#include "convert.h"

namespace chutelab::python {

namespace {

using calibration::CalibrationPoint;
using calibration::CameraModel;

// An (N, columns) float64 array (a single row may be given as a 1-D array) with finite values.
py::array_t<double> Rows(const py::object& object, py::ssize_t columns, const std::string& name) {
  auto rows = py::array_t<double, py::array::c_style | py::array::forcecast>::ensure(object);
  if (!rows) throw InputError(name + ": an array of numbers is needed");
  if (rows.ndim() == 1 && rows.shape(0) == columns) rows = rows.reshape({py::ssize_t{1}, columns});
  if (rows.ndim() != 2 || rows.shape(1) != columns) {
    std::vector<py::ssize_t> shape(rows.shape(), rows.shape() + rows.ndim());
    throw InputError(fmt::format("{}: an (N, {}) array is needed, this one has shape ({})", name,
                                 columns, fmt::join(shape, ", ")));
  }
  const double* data = rows.data();
  for (py::ssize_t i = 0; i < rows.size(); ++i) {
    if (!std::isfinite(data[i])) {
      throw InputError(fmt::format("{}: row {} is not finite", name, i / columns));
    }
  }
  return rows;
}

// The `calibration` section from keyword arguments, read as the command reads it; `model` and
// `image_size` as the command's --model and --image-size.
struct CalibrationSetup {
  calibration::PipelineOptions options;
  std::string name = "cam";
};
CalibrationSetup SetupFrom(py::kwargs kwargs, const std::string& model,
                           const std::optional<std::vector<int>>& image_size) {
  py::dict section(kwargs);
  section["model"] = model;
  if (image_size) section["image_size"] = *image_size;
  const Config config = ConfigFromKwargs("calibration", section);
  const ConfigNode node = config.Root().Child("calibration");
  CalibrationSetup setup;
  calibration::ReadPipelineOptions(node, &setup.options);
  node.Get("name", &setup.name);
  config.CheckUnknownKeys();
  return setup;
}

Camera Fitted(calibration::PipelineResult&& result, const std::string& name) {
  result.calibration.model->set_name(name);
  Camera camera;
  camera.model = std::move(result.calibration.model);
  camera.fit = std::make_shared<calibration::PipelineResult>(std::move(result));
  return camera;
}

// `chutelab calibrate --points`, with the rows as arrays: the same skip of pixels marked -1, the
// same unit check and the same fit.
Camera CalibratePoints(const py::object& uv, const py::object& xyz, const std::string& model,
                       const std::optional<std::vector<int>>& image_size,
                       const py::object& progress, const py::kwargs& kwargs) {
  const CalibrationSetup setup = SetupFrom(kwargs, model, image_size);
  const auto pixels = Rows(uv, 2, "points_uv"), world = Rows(xyz, 3, "points_xyz");
  if (pixels.shape(0) != world.shape(0)) {
    throw InputError(fmt::format("points_uv has {} rows but points_xyz has {}", pixels.shape(0),
                                 world.shape(0)));
  }
  const double unit = calibration::MetresPer(setup.options.world_unit);
  calibration::PipelineResult result;
  std::vector<Eigen::Vector3d> positions;
  for (py::ssize_t i = 0; i < pixels.shape(0); ++i) {
    if (pixels.at(i, 0) < -0.5 || pixels.at(i, 1) < -0.5) continue;
    result.points.push_back(
        {{pixels.at(i, 0), pixels.at(i, 1)},
         unit * Eigen::Vector3d(world.at(i, 0), world.at(i, 1), world.at(i, 2))});
    positions.push_back(result.points.back().world);
  }
  if (result.points.empty()) throw InputError("points_uv: no calibration points");
  calibration::CheckWorldUnit(calibration::MedianDotSpacing(positions), setup.options.world_unit,
                              "points_xyz");
  cv::Size size(setup.options.image_size[0], setup.options.image_size[1]);
  if (size.area() == 0) size = {0, 0};  // unknown: the camera file claims no size
  const ProgressCallback report = PythonProgress(progress);
  result.calibration = WithoutGil(
      [&] { return calibration::Calibrate(result.points, size, setup.options.calibrate, report); });
  return Fitted(std::move(result), setup.name);
}

// `chutelab calibrate --plate P --image Z=IMAGE ...`: images in the order of the dict.
Camera CalibratePlates(const std::string& plate, const py::dict& images, const std::string& model,
                       const std::optional<std::vector<int>>& image_size,
                       const py::object& progress, const py::kwargs& kwargs) {
  const CalibrationSetup setup = SetupFrom(kwargs, model, image_size);
  if (images.empty()) throw InputError("calibrate_plates: give at least one image {Z: image}");
  calibration::PipelineInput input;
  input.plate_path = plate;
  std::vector<py::array> arrays;  // kept alive while their views are used
  for (const auto& [key, value] : images) {
    calibration::PlateImage image;
    image.z_m = key.cast<double>();
    if (py::isinstance<py::str>(value)) {
      image.path = value.cast<std::string>();
    } else {
      image.path = fmt::format("images[{}]", image.z_m);
      arrays.push_back(value.cast<py::array>());
      image.image = ImageView(arrays.back(), image.path);
    }
    input.plate_images.push_back(std::move(image));
  }
  const ProgressCallback report = PythonProgress(progress);
  calibration::PipelineResult result =
      WithoutGil([&] { return calibration::RunCalibration(input, setup.options, report); });
  return Fitted(std::move(result), setup.name);
}

std::string ModelName(const Camera& camera) {
  if (camera.fit) return camera.fit->calibration.summary.model;
  if (const auto* soloff = dynamic_cast<const calibration::SoloffModel*>(camera.model.get())) {
    return "soloff " + soloff->orders().ToString();
  }
  return camera.model->Kind();
}

py::dict FitDict(const calibration::FitStatistics& s) {
  py::list planes;
  for (const auto& p : s.planes) {
    py::dict plane;
    plane["z_m"] = p.z_m;
    plane["count"] = p.count;
    plane["rms_px"] = p.rms_px;
    plane["max_px"] = p.max_px;
    planes.append(plane);
  }
  py::dict d;
  d["point_count"] = s.point_count;
  d["outlier_count"] = s.outlier_count;
  d["rms_px"] = s.rms_px;
  d["max_px"] = s.max_px;
  d["condition_number"] = s.condition_number;
  d["planes"] = planes;
  return d;
}

// What the calibration did (None for a camera read from a file).
py::object SummaryOf(const Camera& camera) {
  if (!camera.fit) return py::none();
  const calibration::PipelineResult& fit = *camera.fit;
  py::list selection;
  for (const auto& row : fit.calibration.selection) {
    py::dict r;
    r["model"] = row.model;
    r["parameter_count"] = row.parameter_count;
    r["fit_rms_px"] = row.fit_rms_px;
    r["held_out_rms_px"] = row.held_out_rms_px;
    r["note"] = row.note;
    selection.append(r);
  }
  const auto& summary = fit.calibration.summary;
  py::dict d;
  d["model"] = summary.model;
  d["report"] = summary.BriefReport();
  d["selection"] = selection;
  d["selection_reason"] = fit.calibration.selection_reason;
  d["validation_scheme"] = fit.calibration.validation_scheme;
  d["rejection_rounds"] = summary.rejection_rounds;
  d["termination"] = summary.termination;
  d["outlier_threshold_px"] = summary.outlier_threshold_px;
  d["log"] = fit.log;
  return d;
}

// The points the fit used (metres) and which of them it kept.
py::object PointsOf(const Camera& camera) {
  if (!camera.fit) return py::none();
  const auto& points = camera.fit->points;
  const auto& inlier = camera.fit->calibration.summary.inlier;
  const py::ssize_t n = static_cast<py::ssize_t>(points.size());
  py::array_t<double> uv({n, py::ssize_t{2}}), xyz({n, py::ssize_t{3}});
  py::array_t<bool> kept(n);
  for (py::ssize_t i = 0; i < n; ++i) {
    for (int k = 0; k < 2; ++k) uv.mutable_at(i, k) = points[i].pixel[k];
    for (int k = 0; k < 3; ++k) xyz.mutable_at(i, k) = points[i].world[k];
    kept.mutable_at(i) = i < static_cast<py::ssize_t>(inlier.size()) && inlier[i];
  }
  py::dict d;
  d["uv"] = uv;
  d["xyz"] = xyz;
  d["inlier"] = kept;
  return d;
}

py::array_t<double> Project(const Camera& camera, const py::object& xyz) {
  const auto world = Rows(xyz, 3, "xyz");
  const py::ssize_t n = world.shape(0);
  py::array_t<double> uv({n, py::ssize_t{2}});
  const double* w = world.data();
  double* out = uv.mutable_data();
  for (py::ssize_t i = 0; i < n; ++i) {
    const Eigen::Vector2d p = camera.model->Project({w[3 * i], w[3 * i + 1], w[3 * i + 2]});
    out[2 * i] = p.x();
    out[2 * i + 1] = p.y();
  }
  return uv;
}

py::tuple LineOfSight(const Camera& camera, const py::object& uv_object) {
  const auto uv = Rows(uv_object, 2, "uv");
  const py::ssize_t n = uv.shape(0);
  py::array_t<double> origins({n, py::ssize_t{3}}), directions({n, py::ssize_t{3}});
  py::array_t<bool> converged(n);
  const double* p = uv.data();
  double* o = origins.mutable_data();
  double* d = directions.mutable_data();
  bool* ok = converged.mutable_data();
  WithoutGil([&] {
    for (py::ssize_t i = 0; i < n; ++i) {
      const auto ray = calibration::ComputeLineOfSight(*camera.model, {p[2 * i], p[2 * i + 1]});
      for (int k = 0; k < 3; ++k) {
        o[3 * i + k] = ray.point[k];
        d[3 * i + k] = ray.direction[k];
      }
      ok[i] = ray.converged;
    }
    return 0;
  });
  return py::make_tuple(origins, directions, converged);
}

// `chutelab camera triangulate`: one row per point, x y of every camera.
py::tuple Triangulate(const py::list& cameras_in, const py::list& uv_in) {
  const std::vector<Camera> cameras = CamerasFrom(cameras_in, "cameras");
  if (cameras.size() < 2) throw InputError("triangulate: give at least two cameras");
  if (uv_in.size() != cameras.size()) {
    throw InputError(fmt::format("triangulate: {} cameras but {} arrays of image points",
                                 cameras.size(), uv_in.size()));
  }
  std::vector<py::array_t<double>> uv;
  for (std::size_t c = 0; c < cameras.size(); ++c) {
    uv.push_back(Rows(uv_in[c], 2, fmt::format("uv[{}]", c)));
    if (uv[c].shape(0) != uv[0].shape(0)) {
      throw InputError(
          fmt::format("uv[{}] has {} rows but uv[0] has {}", c, uv[c].shape(0), uv[0].shape(0)));
    }
  }
  std::vector<const CameraModel*> models;
  for (const Camera& camera : cameras) models.push_back(camera.model.get());
  const py::ssize_t n = uv[0].shape(0);
  py::array_t<double> xyz({n, py::ssize_t{3}}), residual(n);
  py::array_t<bool> converged(n), inside(n);
  double* w = xyz.mutable_data();
  WithoutGil([&] {
    std::vector<Eigen::Vector2d> pixels(cameras.size());
    for (py::ssize_t i = 0; i < n; ++i) {
      for (std::size_t c = 0; c < cameras.size(); ++c) pixels[c] = {uv[c].at(i, 0), uv[c].at(i, 1)};
      const calibration::TriangulatedPoint p = calibration::Triangulate(models, pixels);
      for (int k = 0; k < 3; ++k) w[3 * i + k] = p.world[k];
      residual.mutable_at(i) = p.rms_residual_px;
      converged.mutable_at(i) = p.converged;
      inside.mutable_at(i) = p.inside_volume;
    }
    return 0;
  });
  return py::make_tuple(xyz, residual, converged, inside);
}

}  // namespace

std::vector<Camera> CamerasFrom(const py::list& cameras, const std::string& name) {
  std::vector<Camera> out;
  for (std::size_t c = 0; c < cameras.size(); ++c) {
    if (py::isinstance<py::str>(cameras[c])) {
      out.push_back({calibration::LoadCameraModel(cameras[c].cast<std::string>()), nullptr, {}});
    } else if (py::isinstance<Camera>(cameras[c])) {
      out.push_back(cameras[c].cast<Camera>());
    } else {
      throw InputError(fmt::format("{}[{}]: a chutelab.Camera or a camera file path", name, c));
    }
  }
  return out;
}

void BindCalibration(py::module_& m) {
  py::class_<Camera>(m, "Camera",
                     "A camera model: world (m) -> image (px); Soloff polynomial or pinhole. From "
                     "calibrate(), calibrate_plates() or Camera.load(path).")
      .def_static(
          "load",
          [](const std::string& path) {
            return Camera{calibration::LoadCameraModel(path), nullptr,
                          calibration::LoadCameraProvenance(path)};
          },
          py::arg("path"), "Reads a camera file (YAML), checked as every command reads it.")
      .def(
          "save",
          [](const Camera& c, const std::string& path) {
            if (c.provenance) {
              calibration::SaveCameraModel(*c.model, path, *c.provenance);
            } else {
              calibration::SaveCameraModel(*c.model, path);
            }
          },
          py::arg("path"),
          "Writes the camera file (YAML, as `chutelab calibrate`); a loaded file keeps its "
          "provenance (kind, inputs, config), a fitted camera has none.")
      .def("to_yaml", [](const Camera& c) { return calibration::CameraModelToYaml(*c.model); })
      .def("project", &Project, py::arg("xyz"), "World points (N, 3) in m -> pixels (N, 2).")
      .def("line_of_sight", &LineOfSight, py::arg("uv"),
           "Pixels (N, 2) -> (points (N, 3) on the lines inside the calibrated volume, unit "
           "directions (N, 3), converged (N,) bool).")
      .def_property(
          "name", [](const Camera& c) { return c.model->name(); },
          [](Camera& c, std::string name) { c.model->set_name(std::move(name)); })
      .def_property_readonly("kind", [](const Camera& c) { return c.model->Kind(); })
      .def_property_readonly("model", &ModelName, "'soloff 3-3-2', 'pinhole k1', ...")
      .def_property_readonly("image_size",
                             [](const Camera& c) {
                               return py::make_tuple(c.model->image_size().width,
                                                     c.model->image_size().height);
                             })
      .def_property_readonly("volume",
                             [](const Camera& c) {
                               const auto& v = c.model->volume();
                               return py::make_tuple(py::array_t<double>(3, v.min.data()),
                                                     py::array_t<double>(3, v.max.data()));
                             })
      .def_property_readonly("rms_px", [](const Camera& c) { return c.model->statistics().rms_px; })
      .def_property_readonly(
          "fit", [](const Camera& c) { return FitDict(c.model->statistics()); },
          "The fit statistics of the camera file (rms_px, planes, ...).")
      .def_property_readonly("summary", &SummaryOf,
                             "What the calibration did: model selection, report, log; None for "
                             "a camera read from a file.")
      .def_property_readonly("points", &PointsOf,
                             "The fitted points: uv (px), xyz (m), inlier; None for a camera file.")
      .def("__repr__", [](const Camera& c) {
        return fmt::format("<chutelab.Camera '{}' {}, {}x{} px, rms {:.3f} px>", c.model->name(),
                           ModelName(c), c.model->image_size().width, c.model->image_size().height,
                           c.model->statistics().rms_px);
      });

  m.def("calibrate", &CalibratePoints, py::arg("points_uv"), py::arg("points_xyz"), py::kw_only(),
        py::arg("model") = "auto", py::arg("image_size") = py::none(),
        py::arg("progress") = py::none(),
        "A camera from calibration points, as `chutelab calibrate --points`: points_uv (N, 2) "
        "px, points_xyz (N, 3) in calibration.world_unit (m). model 'auto', 'soloff' or "
        "'pinhole'; image_size (width, height). Other keyword arguments are the `calibration:` "
        "keys of docs/cli.md (name='cam1', robust={'loss': 'cauchy'}, ...).");
  m.def("calibrate_plates", &CalibratePlates, py::arg("plate"), py::arg("images"), py::kw_only(),
        py::arg("model") = "auto", py::arg("image_size") = py::none(),
        py::arg("progress") = py::none(),
        "A camera from dot-plate images, as `chutelab calibrate --plate P --image Z=IMAGE`: "
        "plate the plate file (YAML), images {Z in m: path or 2-D uint8/uint16 array} in "
        "order. Other keyword arguments as for calibrate().");
  m.def("triangulate", &Triangulate, py::arg("cameras"), py::arg("uv"),
        "As `chutelab camera triangulate`: cameras (Camera or file path, >= 2) and per camera "
        "pixels (N, 2) -> (xyz (N, 3) m, residual_px (N,), converged (N,), inside_volume (N,)).");
}

}  // namespace chutelab::python
