// Camera models: world (metres, chute frame) -> image (px), their YAML files, lines of sight and
// N-camera triangulation. This header is the contract PTV programs against.
//
//   auto cam = LoadCameraModel("cam1.yaml");
//   Eigen::Vector2d px = cam->Project({0.01, 0.02, 0.0});
//   LineOfSight ray = ComputeLineOfSight(*cam, px);
//   TriangulatedPoint p = Triangulate(cameras, pixels);
//
// Image coordinates everywhere: origin at the centre of the top-left pixel, x right, y down.
#pragma once

#include <Eigen/Core>
#include <opencv2/core.hpp>

#include <memory>
#include <optional>
#include <span>
#include <string>
#include <vector>

#include "chutelab/core/hdf5.h"  // Provenance

namespace chutelab::calibration {

// Axis-aligned box in world coordinates (metres).
struct CalibratedVolume {
  Eigen::Vector3d min = Eigen::Vector3d::Zero();
  Eigen::Vector3d max = Eigen::Vector3d::Zero();
  bool Contains(const Eigen::Vector3d& world, double margin_m = 0) const;
  Eigen::Vector3d Centre() const { return 0.5 * (min + max); }
  Eigen::Vector3d Extent() const { return max - min; }
};

// Reprojection residuals of the calibration points of one plate height (or one level of a 3-D
// target), in px.
struct PlaneResiduals {
  double z_m = 0;  // the plane's world Z
  int count = 0;
  double rms_px = 0;
  double max_px = 0;
};

// How well a model fits its calibration points; stored in the camera file.
struct FitStatistics {
  int point_count = 0;
  int outlier_count = 0;  // points rejected by the robust refinement
  double rms_px = 0;
  double max_px = 0;
  double condition_number = 0;  // of the normalised linear system (Soloff) or the Jacobian
  std::vector<PlaneResiduals> planes;
};

class CameraModel {
 public:
  virtual ~CameraModel() = default;
  // World (metres) -> image (px).
  virtual Eigen::Vector2d Project(const Eigen::Vector3d& world) const = 0;
  // d(pixel)/d(world), px per metre.
  virtual Eigen::Matrix<double, 2, 3> ProjectJacobian(const Eigen::Vector3d& world) const = 0;
  // Both at once (cheaper than two calls); the default calls the two above.
  virtual Eigen::Vector2d ProjectWithJacobian(const Eigen::Vector3d& world,
                                              Eigen::Matrix<double, 2, 3>* jacobian) const;
  virtual std::string Kind() const = 0;  // "soloff", "pinhole"
  virtual std::unique_ptr<CameraModel> Clone() const = 0;

  const std::string& name() const { return name_; }
  cv::Size image_size() const { return image_size_; }
  const CalibratedVolume& volume() const { return volume_; }
  const FitStatistics& statistics() const { return statistics_; }

  void set_name(std::string name) { name_ = std::move(name); }
  void set_image_size(cv::Size size) { image_size_ = size; }
  // Also refits the linear (projective) approximation used to start triangulation.
  void set_volume(const CalibratedVolume& volume);
  void set_statistics(FitStatistics statistics) { statistics_ = std::move(statistics); }

  // A 3x4 projective matrix fitted to Project over the volume (homogeneous pixel ~ P [w; 1]);
  // zero if none could be fitted. Starts triangulation near the answer.
  const Eigen::Matrix<double, 3, 4>& linear_approximation() const { return linear_; }

 protected:
  std::string name_ = "cam";
  cv::Size image_size_{0, 0};
  CalibratedVolume volume_;
  FitStatistics statistics_;
  Eigen::Matrix<double, 3, 4> linear_ = Eigen::Matrix<double, 3, 4>::Zero();
};

// Reads a camera file (docs/formats.md). InputError names the file and the key.
std::unique_ptr<CameraModel> LoadCameraModel(const std::string& yaml_path);
// The provenance block of a camera file (kind, inputs, config), if it has one: what a re-save
// keeps.
std::optional<Provenance> LoadCameraProvenance(const std::string& yaml_path);
// Writes a camera file; IoError if it cannot be written.
void SaveCameraModel(const CameraModel& model, const std::string& yaml_path);
// Also writes a `provenance` map (program, version, UTC time, effective config, inputs), as
// every chutelab product carries.
void SaveCameraModel(const CameraModel& model, const std::string& yaml_path,
                     const Provenance& provenance);
// The same YAML as text.
std::string CameraModelToYaml(const CameraModel& model, const Provenance* provenance = nullptr);

struct LineOfSight {
  Eigen::Vector3d point = Eigen::Vector3d::Zero();       // on the fitted line, inside the volume
  Eigen::Vector3d direction = Eigen::Vector3d::UnitZ();  // unit vector
  double max_deviation_m = 0;  // largest distance of the exact (Newton) points from the line
  std::vector<Eigen::Vector3d> samples;  // exact points at several depths across the volume
  bool converged = false;                // every Newton solve converged
};
// Newton-solved points at several depths through the calibrated volume, and the fitted line.
// The depth axis is the world axis most nearly along the viewing ray.
LineOfSight ComputeLineOfSight(const CameraModel& model, const Eigen::Vector2d& pixel);
// As above with `sample_count` depths (>= 2), over the depth range grown by `margin_m` at
// each end (particles beyond the heights the plate was imaged at, as PTV's volume margin).
LineOfSight ComputeLineOfSight(const CameraModel& model, const Eigen::Vector2d& pixel,
                               int sample_count, double margin_m = 0);

struct TriangulatedPoint {
  Eigen::Vector3d world = Eigen::Vector3d::Zero();
  double rms_residual_px = 0;  // image-space reprojection RMS over the cameras used
  Eigen::Matrix3d covariance = Eigen::Matrix3d::Zero();  // for unit (1 px) image noise
  bool inside_volume = false;  // inside every camera's calibrated volume (within 0.2 % of its
                               // diagonal: the calibration dots lie on the volume's faces)
  bool converged = false;
};
// N >= 2 cameras. Least-squares ray intersection start, then image-space Gauss-Newton.
TriangulatedPoint Triangulate(std::span<const CameraModel* const> cameras,
                              std::span<const Eigen::Vector2d> pixels);

}  // namespace chutelab::calibration
