#include "chutelab/synth/rig.h"

#include <fmt/format.h>
#include <yaml-cpp/yaml.h>

#include <Eigen/Geometry>

#include "chutelab/core/error.h"
#include "chutelab/core/limits.h"
#include "chutelab/core/output.h"

namespace chutelab::synth {
std::vector<RigCamera> ReadRig(const ConfigNode& node) {
  std::vector<RigCamera> rig;
  const auto entries = node.ChildList("cameras");
  if (entries.empty()) node.Fail("cameras", "must list at least one camera");
  for (const ConfigNode& entry : entries) {
    RigCamera rc;
    std::string name = fmt::format("cam{}", rig.size() + 1);
    entry.Get("name", &name);
    // The name becomes each camera's folder under --out.
    if (const std::string problem = PathComponentProblem(name); !problem.empty()) {
      entry.Fail("name", fmt::format("'{}' {} (it names the camera's folder)", name, problem));
    }
    for (const RigCamera& other : rig) {
      if (other.camera.name == name) entry.Fail("name", "'" + name + "' names two cameras");
    }
    std::vector<int> size = {1024, 1024};
    entry.Get("image_size", &size);
    if (size.size() != 2 || size[0] <= 0 || size[1] <= 0) {
      entry.Fail("image_size", "must be [width, height] in pixels, both > 0");
    }
    // Checked before any image of this size is allocated (a few float planes per camera).
    if (const std::string problem =
            SizeProblem(static_cast<double>(size[0]) * size[1], 4 * sizeof(float));
        !problem.empty()) {
      entry.Fail("image_size", problem);
    }
    entry.Require("focal_px", &rc.focal_px);
    if (rc.focal_px <= 0) entry.Fail("focal_px", "must be > 0");
    entry.Require("eye", &rc.eye);
    entry.Require("target", &rc.target);
    entry.Get("up", &rc.up);
    const Eigen::Vector3d view = rc.target - rc.eye;
    if (view.norm() <= 0) entry.Fail("target", "must differ from eye");
    if (view.normalized().cross(rc.up).norm() < 1e-6)
      entry.Fail("up", "must not be parallel to the view");
    rc.camera = PinholeCamera::LookAt(rc.eye, rc.target, rc.up, rc.focal_px, {size[0], size[1]});
    rc.camera.name = name;
    const ConfigNode distortion = entry.Child("distortion");
    distortion.Get("k1", &rc.camera.k1);
    distortion.Get("k2", &rc.camera.k2);
    distortion.Get("k3", &rc.camera.k3);
    distortion.Get("p1", &rc.camera.p1);
    distortion.Get("p2", &rc.camera.p2);
    rig.push_back(rc);
  }
  return rig;
}

std::vector<RigCamera> LoadRig(const std::string& path) {
  const Config config = Config::Load(path);
  auto rig = ReadRig(config.Root());
  config.CheckUnknownKeys();
  return rig;
}

void SaveRig(const std::vector<RigCamera>& rig, const std::string& path) {
  YAML::Emitter out;
  out << YAML::BeginMap << YAML::Key << "cameras" << YAML::Value << YAML::BeginSeq;
  for (const RigCamera& rc : rig) {
    const PinholeCamera& c = rc.camera;
    auto vec = [&](const Eigen::Vector3d& v) {
      out << YAML::Flow << YAML::BeginSeq << v.x() << v.y() << v.z() << YAML::EndSeq;
    };
    out << YAML::BeginMap;
    out << YAML::Key << "name" << YAML::Value << c.name;
    out << YAML::Key << "image_size" << YAML::Value << YAML::Flow << YAML::BeginSeq
        << c.image_size.width << c.image_size.height << YAML::EndSeq;
    out << YAML::Key << "focal_px" << YAML::Value << rc.focal_px;
    out << YAML::Key << "eye" << YAML::Value;
    vec(rc.eye);
    out << YAML::Key << "target" << YAML::Value;
    vec(rc.target);
    out << YAML::Key << "up" << YAML::Value;
    vec(rc.up);
    out << YAML::Key << "distortion" << YAML::Value << YAML::Flow << YAML::BeginMap << YAML::Key
        << "k1" << YAML::Value << c.k1 << YAML::Key << "k2" << YAML::Value << c.k2 << YAML::Key
        << "k3" << YAML::Value << c.k3 << YAML::Key << "p1" << YAML::Value << c.p1 << YAML::Key
        << "p2" << YAML::Value << c.p2 << YAML::EndMap;
    out << YAML::EndMap;
  }
  out << YAML::EndSeq << YAML::EndMap;
  WriteFileAtomically(
      path,
      std::string("# camera rig (chute frame, metres) written by chutelab\n") + out.c_str() + "\n");
}

}  // namespace chutelab::synth
