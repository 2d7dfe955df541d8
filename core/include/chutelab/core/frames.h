// Named maps between the frames of DESIGN.md (each named b_from_a).
#pragma once

#include <Eigen/Core>

namespace chutelab {

// The dot plate's frame, in which `chutelab calibrate` fits the PTV cameras (plate imaged at
// heights Z): X = chute x, Y = -chute z, Z = chute y. A proper rotation.
inline Eigen::Vector3d PlateFromChute(const Eigen::Vector3d& chute) {
  return {chute.x(), -chute.z(), chute.y()};
}
inline Eigen::Vector3d ChuteFromPlate(const Eigen::Vector3d& plate) {
  return {plate.x(), plate.z(), -plate.y()};
}

}  // namespace chutelab
