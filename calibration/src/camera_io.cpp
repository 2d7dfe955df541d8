// Camera files (YAML): see docs/formats.md.
#include <yaml-cpp/yaml.h>

#include <Eigen/LU>  // determinant
#include <chrono>
#include <cmath>
#include <ctime>
#include <optional>

#include "chutelab/calibration/camera_model.h"
#include "chutelab/calibration/pinhole.h"
#include "chutelab/calibration/soloff.h"
#include "chutelab/core/config.h"
#include "chutelab/core/error.h"
#include "chutelab/core/limits.h"
#include "chutelab/core/output.h"
#include "chutelab/core/version.h"

namespace chutelab::calibration {
namespace {

template <class Vector>
void EmitVector(YAML::Emitter& out, const Vector& v) {
  out << YAML::Flow << YAML::BeginSeq;
  for (Eigen::Index i = 0; i < v.size(); ++i) out << v[i];
  out << YAML::EndSeq;
}

void EmitStatistics(YAML::Emitter& out, const FitStatistics& s) {
  out << YAML::Key << "fit" << YAML::Value << YAML::BeginMap;
  out << YAML::Key << "point_count" << YAML::Value << s.point_count;
  out << YAML::Key << "outlier_count" << YAML::Value << s.outlier_count;
  out << YAML::Key << "rms_px" << YAML::Value << s.rms_px;
  out << YAML::Key << "max_px" << YAML::Value << s.max_px;
  out << YAML::Key << "condition_number" << YAML::Value << s.condition_number;
  out << YAML::Key << "planes" << YAML::Value << YAML::BeginSeq;
  for (const PlaneResiduals& plane : s.planes) {
    out << YAML::Flow << YAML::BeginMap;
    out << YAML::Key << "z_m" << YAML::Value << plane.z_m;
    out << YAML::Key << "count" << YAML::Value << plane.count;
    out << YAML::Key << "rms_px" << YAML::Value << plane.rms_px;
    out << YAML::Key << "max_px" << YAML::Value << plane.max_px;
    out << YAML::EndMap;
  }
  out << YAML::EndSeq << YAML::EndMap;
}

std::vector<double> GetVector(const ConfigNode& node, std::string_view key, std::size_t size) {
  std::vector<double> values;
  node.Require(key, &values);
  if (size != 0 && values.size() != size) {
    node.Fail(
        key, "must have " + std::to_string(size) + " values, got " + std::to_string(values.size()));
  }
  return values;
}

Eigen::Vector3d GetVector3(const ConfigNode& node, std::string_view key) {
  Eigen::Vector3d value = Eigen::Vector3d::Zero();
  node.Require(key, &value);
  return value;
}

}  // namespace

std::string CameraModelToYaml(const CameraModel& model, const Provenance* provenance) {
  YAML::Emitter out;
  out.SetDoublePrecision(17);
  out << YAML::BeginMap;
  out << YAML::Key << "name" << YAML::Value << model.name();
  out << YAML::Key << "kind" << YAML::Value << model.Kind();
  out << YAML::Key << "image_size" << YAML::Value << YAML::Flow << YAML::BeginSeq
      << model.image_size().width << model.image_size().height << YAML::EndSeq;
  out << YAML::Key << "world_unit" << YAML::Value << "m";
  if (const auto* soloff = dynamic_cast<const SoloffModel*>(&model)) {
    out << YAML::Key << "soloff" << YAML::Value << YAML::BeginMap;
    out << YAML::Key << "orders" << YAML::Value << YAML::Flow << YAML::BeginSeq
        << soloff->orders().x << soloff->orders().y << soloff->orders().z << YAML::EndSeq;
    out << YAML::Key << "world_centre" << YAML::Value;
    EmitVector(out, soloff->world_centre());
    out << YAML::Key << "world_scale" << YAML::Value;
    EmitVector(out, soloff->world_scale());
    out << YAML::Key << "coefficients_x" << YAML::Value;
    EmitVector(out, soloff->coefficients_x());
    out << YAML::Key << "coefficients_y" << YAML::Value;
    EmitVector(out, soloff->coefficients_y());
    out << YAML::EndMap;
  } else if (const auto* pinhole = dynamic_cast<const PinholeModel*>(&model)) {
    const PinholeParameters& p = pinhole->parameters();
    out << YAML::Key << "pinhole" << YAML::Value << YAML::BeginMap;
    for (const auto& [key, value] : {std::pair<const char*, double>{"fx", p.fx},
                                     {"fy", p.fy},
                                     {"cx", p.cx},
                                     {"cy", p.cy},
                                     {"k1", p.k1},
                                     {"k2", p.k2},
                                     {"k3", p.k3},
                                     {"p1", p.p1},
                                     {"p2", p.p2}}) {
      out << YAML::Key << key << YAML::Value << value;
    }
    Eigen::Matrix<double, 9, 1> r;
    for (int i = 0; i < 3; ++i) {
      for (int j = 0; j < 3; ++j) r[3 * i + j] = p.rotation_camera_from_world(i, j);
    }
    out << YAML::Key << "rotation_camera_from_world" << YAML::Value;
    EmitVector(out, r);
    out << YAML::Key << "translation_camera_from_world" << YAML::Value;
    EmitVector(out, p.translation_camera_from_world);
    out << YAML::EndMap;
  } else {
    throw InternalError("SaveCameraModel: unknown model kind " + model.Kind());
  }
  out << YAML::Key << "volume" << YAML::Value << YAML::BeginMap;
  out << YAML::Key << "min" << YAML::Value;
  EmitVector(out, model.volume().min);
  out << YAML::Key << "max" << YAML::Value;
  EmitVector(out, model.volume().max);
  out << YAML::EndMap;
  EmitStatistics(out, model.statistics());
  if (provenance) {
    const auto now = std::chrono::system_clock::to_time_t(std::chrono::system_clock::now());
    std::tm utc{};
    gmtime_r(&now, &utc);
    char stamp[32];
    std::strftime(stamp, sizeof stamp, "%Y-%m-%dT%H:%M:%SZ", &utc);
    out << YAML::Key << "provenance" << YAML::Value << YAML::BeginMap;
    out << YAML::Key << "kind" << YAML::Value << provenance->kind;
    out << YAML::Key << "program" << YAML::Value << "chutelab";
    out << YAML::Key << "program_version" << YAML::Value << Version();
    out << YAML::Key << "created" << YAML::Value << std::string(stamp);
    out << YAML::Key << "inputs" << YAML::Value << YAML::BeginSeq;
    for (const auto& input : provenance->inputs) out << input;
    out << YAML::EndSeq;
    out << YAML::Key << "config" << YAML::Value << YAML::Literal << provenance->config_yaml;
    out << YAML::EndMap;
  }
  out << YAML::EndMap;
  return std::string(out.c_str()) + "\n";
}

namespace {
void WriteText(const std::string& text, const std::string& yaml_path) {
  WriteFileAtomically(yaml_path, "# chutelab camera model (docs/formats.md)\n" + text);
}
}  // namespace

void SaveCameraModel(const CameraModel& model, const std::string& yaml_path) {
  WriteText(CameraModelToYaml(model), yaml_path);
}

void SaveCameraModel(const CameraModel& model, const std::string& yaml_path,
                     const Provenance& provenance) {
  WriteText(CameraModelToYaml(model, &provenance), yaml_path);
}

namespace {

// A camera file's `provenance` block (program, version and time are those of its writing).
std::optional<Provenance> ReadProvenance(const ConfigNode& root) {
  if (!root.Has("provenance")) return std::nullopt;
  const ConfigNode node = root.Child("provenance");
  Provenance provenance;
  std::string text;
  for (const char* key : {"program", "program_version", "created"}) node.Get(key, &text);
  node.Get("kind", &provenance.kind);
  node.Get("config", &provenance.config_yaml);
  node.Get("inputs", &provenance.inputs);
  return provenance;
}

}  // namespace

std::unique_ptr<CameraModel> LoadCameraModel(const std::string& yaml_path) {
  const Config config = Config::Load(yaml_path);
  const ConfigNode root = config.Root();
  std::string name = "cam", kind, world_unit = "m";
  root.Get("name", &name);
  root.Require("kind", &kind);
  root.Get("world_unit", &world_unit);
  if (world_unit != "m") root.Fail("world_unit", "must be m (camera files are in metres)");
  const auto size = GetVector(root, "image_size", 2);
  // [0, 0]: the camera claims no size (fitted from points alone); users take the frames' size.
  const bool unclaimed = size[0] == 0 && size[1] == 0;
  for (const double side : size) {
    if (!unclaimed && (!IsFiniteInRange(side, 1, 1e6) || side != std::floor(side))) {
      root.Fail("image_size",
                "must be two whole numbers of pixels in [1, 1e6], or [0, 0] for a camera that "
                "claims no size");
    }
  }

  std::unique_ptr<CameraModel> model;
  if (kind == "soloff") {
    const ConfigNode node = root.Child("soloff");
    const auto orders_list = GetVector(node, "orders", 3);
    for (const double order : orders_list) {
      if (!IsFiniteInRange(order, 0, 5) || order != std::floor(order)) {
        node.Fail("orders", "must be three whole numbers in [0, 5]");
      }
    }
    SoloffOrders orders{static_cast<int>(orders_list[0]), static_cast<int>(orders_list[1]),
                        static_cast<int>(orders_list[2])};
    std::string why;
    if (!orders.IsValid(&why)) node.Fail("orders", why);
    const std::size_t terms = SoloffTerms(orders).size();
    const Eigen::Vector3d centre = GetVector3(node, "world_centre");
    const Eigen::Vector3d scale = GetVector3(node, "world_scale");
    if (!(scale.array() > 0).all()) node.Fail("world_scale", "must be positive");
    const auto cx = GetVector(node, "coefficients_x", terms);
    const auto cy = GetVector(node, "coefficients_y", terms);
    model = std::make_unique<SoloffModel>(orders, centre, scale,
                                          Eigen::Map<const Eigen::VectorXd>(cx.data(), cx.size()),
                                          Eigen::Map<const Eigen::VectorXd>(cy.data(), cy.size()));
  } else if (kind == "pinhole") {
    const ConfigNode node = root.Child("pinhole");
    PinholeParameters p;
    // Focal lengths in pixels: a zero or negative one projects nothing (0 tracks, exit 0).
    node.Require("fx", &p.fx);
    node.Require("fy", &p.fy);
    for (const auto& [key, focal] : {std::pair<const char*, double>{"fx", p.fx}, {"fy", p.fy}}) {
      if (const std::string problem = RangeProblem(focal, 1e-3, 1e9); !problem.empty()) {
        node.Fail(key, problem);
      }
    }
    node.Require("cx", &p.cx);
    node.Require("cy", &p.cy);
    // Distortion of normalised coordinates: beyond these no lens maps its field of view one to
    // one, and k1 = 1e300 projects to inf.
    node.GetInRange("k1", &p.k1, -1e3, 1e3);
    node.GetInRange("k2", &p.k2, -1e3, 1e3);
    node.GetInRange("k3", &p.k3, -1e3, 1e3);
    node.GetInRange("p1", &p.p1, -10, 10);
    node.GetInRange("p2", &p.p2, -10, 10);
    const auto r = GetVector(node, "rotation_camera_from_world", 9);
    for (int i = 0; i < 3; ++i) {
      for (int j = 0; j < 3; ++j) p.rotation_camera_from_world(i, j) = r[3 * i + j];
    }
    const double orthogonality =
        (p.rotation_camera_from_world * p.rotation_camera_from_world.transpose() -
         Eigen::Matrix3d::Identity())
            .norm();
    if (orthogonality > 1e-6) node.Fail("rotation_camera_from_world", "is not a rotation");
    if (p.rotation_camera_from_world.determinant() < 0) {
      node.Fail("rotation_camera_from_world",
                "is a reflection (determinant -1), not a rotation: the camera would be mirrored");
    }
    p.translation_camera_from_world = GetVector3(node, "translation_camera_from_world");
    model = std::make_unique<PinholeModel>(p);
  } else {
    root.Fail("kind", "unknown model '" + kind + "'; valid: soloff, pinhole");
  }
  model->set_name(name);
  model->set_image_size(cv::Size(static_cast<int>(size[0]), static_cast<int>(size[1])));

  const ConfigNode volume_node = root.Child("volume");
  CalibratedVolume volume;
  volume.min = GetVector3(volume_node, "min");
  volume.max = GetVector3(volume_node, "max");
  if (!(volume.max.array() >= volume.min.array()).all()) {
    volume_node.Fail("max", "must be >= volume.min on every axis");
  }
  model->set_volume(volume);

  FitStatistics statistics;
  const ConfigNode fit = root.Child("fit");
  fit.Get("point_count", &statistics.point_count);
  fit.Get("outlier_count", &statistics.outlier_count);
  fit.Get("rms_px", &statistics.rms_px);
  fit.Get("max_px", &statistics.max_px);
  fit.Get("condition_number", &statistics.condition_number);
  for (const ConfigNode& plane_node : fit.ChildList("planes")) {
    PlaneResiduals plane;
    plane_node.Get("z_m", &plane.z_m);
    plane_node.Get("count", &plane.count);
    plane_node.Get("rms_px", &plane.rms_px);
    plane_node.Get("max_px", &plane.max_px);
    statistics.planes.push_back(plane);
  }
  model->set_statistics(statistics);
  ReadProvenance(root);  // informative only
  config.CheckUnknownKeys();
  return model;
}

std::optional<Provenance> LoadCameraProvenance(const std::string& yaml_path) {
  const Config config = Config::Load(yaml_path);
  return ReadProvenance(config.Root());
}

}  // namespace chutelab::calibration
