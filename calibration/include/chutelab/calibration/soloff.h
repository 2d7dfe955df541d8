// The Soloff polynomial camera model (Soloff, Adrian & Liu 1997, Meas. Sci. Technol. 8:1441):
// per image axis a polynomial in the normalised world coordinates, of order `x` in X, `y` in Y,
// `z` in Z and total degree at most max(x, y, z). The default 3-3-2 has the standard 19 terms.
#pragma once

#include <Eigen/Core>

#include <array>
#include <memory>
#include <string>
#include <vector>

#include "chutelab/calibration/camera_model.h"

namespace chutelab::calibration {

struct SoloffOrders {
  int x = 3;
  int y = 3;
  int z = 2;
  bool IsValid(std::string* why) const;  // each order in 0..5, x and y >= 1
  int MaxDegree() const { return std::max(x, std::max(y, z)); }
  std::string ToString() const;  // "3-3-2"
};

// Exponents (i, j, k) of X^i Y^j Z^k, in a fixed order: total degree first, then i, then j.
std::vector<std::array<int, 3>> SoloffTerms(const SoloffOrders& orders);

class SoloffModel : public CameraModel {
 public:
  // world_centre/world_scale: normalised = (world - centre) / scale, per axis (scale > 0).
  // coefficients_x/y: one per term of SoloffTerms(orders), in px.
  SoloffModel(const SoloffOrders& orders, const Eigen::Vector3d& world_centre,
              const Eigen::Vector3d& world_scale, const Eigen::VectorXd& coefficients_x,
              const Eigen::VectorXd& coefficients_y);

  Eigen::Vector2d Project(const Eigen::Vector3d& world) const override;
  Eigen::Matrix<double, 2, 3> ProjectJacobian(const Eigen::Vector3d& world) const override;
  Eigen::Vector2d ProjectWithJacobian(const Eigen::Vector3d& world,
                                      Eigen::Matrix<double, 2, 3>* jacobian) const override;
  std::string Kind() const override { return "soloff"; }
  std::unique_ptr<CameraModel> Clone() const override;

  const SoloffOrders& orders() const { return orders_; }
  const Eigen::Vector3d& world_centre() const { return world_centre_; }
  const Eigen::Vector3d& world_scale() const { return world_scale_; }
  const Eigen::VectorXd& coefficients_x() const { return coefficients_x_; }
  const Eigen::VectorXd& coefficients_y() const { return coefficients_y_; }
  int term_count() const { return static_cast<int>(terms_.size()); }

  // The monomials of the normalised coordinates of `world`, one per term (the design row).
  void DesignRow(const Eigen::Vector3d& world, double* row) const;

 private:
  SoloffOrders orders_;
  Eigen::Vector3d world_centre_, world_scale_;
  Eigen::VectorXd coefficients_x_, coefficients_y_;
  std::vector<std::array<int, 3>> terms_;
  // Unrolled evaluation for common orders (null otherwise): the monomials are computed once and
  // shared between the value and the three derivatives. `jacobian` (normalised coordinates, px)
  // may be null.
  using FixedEvaluator = Eigen::Vector2d (*)(const double* cx, const double* cy,
                                             const Eigen::Vector3d& normalised,
                                             double (*jacobian)[3]);
  FixedEvaluator fixed_value_ = nullptr;
  FixedEvaluator fixed_jacobian_ = nullptr;
};

}  // namespace chutelab::calibration
