// A rig of true cameras described in YAML, in the chute frame (metres):
//
//   cameras:
//     - name: cam1
//       image_size: [512, 512]
//       focal_px: 1400
//       eye: [0.05, 0.20, 0.10]
//       target: [0.0, 0.015, 0.0]
//       up: [0, 0, -1]            # world direction that appears "up" in the image
//       distortion: {k1: -0.05, k2: 0, k3: 0, p1: 0, p2: 0}
#pragma once

#include <string>
#include <vector>

#include "chutelab/core/config.h"
#include "chutelab/synth/camera.h"

namespace chutelab::synth {

struct RigCamera {
  PinholeCamera camera;
  Eigen::Vector3d eye = Eigen::Vector3d(0, 0.3, 0);
  Eigen::Vector3d target = Eigen::Vector3d::Zero();
  Eigen::Vector3d up = Eigen::Vector3d(0, 0, -1);
  double focal_px = 1000;
};

// Reads `cameras:` from `node`; throws InputError naming the key for a bad entry.
std::vector<RigCamera> ReadRig(const ConfigNode& node);
std::vector<RigCamera> LoadRig(const std::string& path);
void SaveRig(const std::vector<RigCamera>& rig, const std::string& path);

}  // namespace chutelab::synth
