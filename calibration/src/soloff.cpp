#include "chutelab/calibration/soloff.h"

#include <algorithm>
#include <utility>

#include "chutelab/core/error.h"

namespace chutelab::calibration {

bool SoloffOrders::IsValid(std::string* why) const {
  auto fail = [&](const std::string& text) {
    if (why) *why = text;
    return false;
  };
  if (x < 1 || x > 5) return fail("orders.x = " + std::to_string(x) + ": must be in 1..5");
  if (y < 1 || y > 5) return fail("orders.y = " + std::to_string(y) + ": must be in 1..5");
  if (z < 0 || z > 5) return fail("orders.z = " + std::to_string(z) + ": must be in 0..5");
  return true;
}

std::string SoloffOrders::ToString() const {
  return std::to_string(x) + "-" + std::to_string(y) + "-" + std::to_string(z);
}

std::vector<std::array<int, 3>> SoloffTerms(const SoloffOrders& orders) {
  std::vector<std::array<int, 3>> terms;
  const int max_degree = orders.MaxDegree();
  for (int degree = 0; degree <= max_degree; ++degree) {
    for (int i = degree; i >= 0; --i) {
      for (int j = degree - i; j >= 0; --j) {
        const int k = degree - i - j;
        if (i <= orders.x && j <= orders.y && k <= orders.z) terms.push_back({i, j, k});
      }
    }
  }
  return terms;
}

namespace {

// Compile-time Soloff terms for orders (X, Y, Z), in the order of SoloffTerms.
template <int X, int Y, int Z>
struct FixedTerms {
  static constexpr int kDegree = std::max(X, std::max(Y, Z));
  static constexpr int Count() {
    int n = 0;
    for (int degree = 0; degree <= kDegree; ++degree) {
      for (int i = degree; i >= 0; --i) {
        for (int j = degree - i; j >= 0; --j) {
          const int k = degree - i - j;
          if (i <= X && j <= Y && k <= Z) ++n;
        }
      }
    }
    return n;
  }
  static constexpr int kCount = Count();
  static constexpr std::array<std::array<int, 3>, kCount> Make() {
    std::array<std::array<int, 3>, kCount> terms{};
    int n = 0;
    for (int degree = 0; degree <= kDegree; ++degree) {
      for (int i = degree; i >= 0; --i) {
        for (int j = degree - i; j >= 0; --j) {
          const int k = degree - i - j;
          if (i <= X && j <= Y && k <= Z) terms[n++] = {i, j, k};
        }
      }
    }
    return terms;
  }
  static constexpr std::array<std::array<int, 3>, kCount> kTerms = Make();
};

struct Accumulator {
  double u = 0, v = 0;
  double du[3] = {0, 0, 0}, dv[3] = {0, 0, 0};
};

// Adds term T: its monomial to the value and its derivatives (only those that are not zero).
template <class Terms, std::size_t T, bool kJacobian, int D>
inline void AddTerm(const double (&p)[3][D + 1], const double* cx, const double* cy,
                    Accumulator& a) {
  constexpr int i = Terms::kTerms[T][0], j = Terms::kTerms[T][1], k = Terms::kTerms[T][2];
  const double yz = p[1][j] * p[2][k];
  const double m = p[0][i] * yz;
  a.u += cx[T] * m;
  a.v += cy[T] * m;
  if constexpr (kJacobian) {
    if constexpr (i > 0) {
      const double mx = i * p[0][i - 1] * yz;
      a.du[0] += cx[T] * mx;
      a.dv[0] += cy[T] * mx;
    }
    if constexpr (j > 0) {
      const double my = j * p[0][i] * p[1][j - 1] * p[2][k];
      a.du[1] += cx[T] * my;
      a.dv[1] += cy[T] * my;
    }
    if constexpr (k > 0) {
      const double mz = k * p[0][i] * p[1][j] * p[2][k - 1];
      a.du[2] += cx[T] * mz;
      a.dv[2] += cy[T] * mz;
    }
  }
}

template <int X, int Y, int Z, bool kJacobian>
Eigen::Vector2d EvaluateFixed(const double* cx, const double* cy, const Eigen::Vector3d& n,
                              double (*jacobian)[3]) {
  using Terms = FixedTerms<X, Y, Z>;
  constexpr int D = Terms::kDegree;
  double p[3][D + 1];
  for (int axis = 0; axis < 3; ++axis) {
    p[axis][0] = 1;
    for (int q = 1; q <= D; ++q) p[axis][q] = p[axis][q - 1] * n[axis];
  }
  Accumulator a;
  [&]<std::size_t... T>(std::index_sequence<T...>) {
    (AddTerm<Terms, T, kJacobian, D>(p, cx, cy, a), ...);
  }
  (std::make_index_sequence<Terms::kCount>{});
  if constexpr (kJacobian) {
    for (int axis = 0; axis < 3; ++axis) {
      jacobian[0][axis] = a.du[axis];
      jacobian[1][axis] = a.dv[axis];
    }
  }
  return {a.u, a.v};
}

template <int X, int Y, int Z>
bool Pick(const SoloffOrders& o,
          Eigen::Vector2d (**value)(const double*, const double*, const Eigen::Vector3d&,
                                    double (*)[3]),
          Eigen::Vector2d (**jacobian)(const double*, const double*, const Eigen::Vector3d&,
                                       double (*)[3])) {
  if (o.x != X || o.y != Y || o.z != Z) return false;
  *value = &EvaluateFixed<X, Y, Z, false>;
  *jacobian = &EvaluateFixed<X, Y, Z, true>;
  return true;
}

}  // namespace

SoloffModel::SoloffModel(const SoloffOrders& orders, const Eigen::Vector3d& world_centre,
                         const Eigen::Vector3d& world_scale, const Eigen::VectorXd& coefficients_x,
                         const Eigen::VectorXd& coefficients_y)
    : orders_(orders),
      world_centre_(world_centre),
      world_scale_(world_scale),
      coefficients_x_(coefficients_x),
      coefficients_y_(coefficients_y),
      terms_(SoloffTerms(orders)) {
  std::string why;
  CHUTELAB_CHECK(orders.IsValid(&why), why);
  CHUTELAB_CHECK(coefficients_x.size() == static_cast<Eigen::Index>(terms_.size()) &&
                     coefficients_y.size() == static_cast<Eigen::Index>(terms_.size()),
                 "Soloff coefficient count");
  CHUTELAB_CHECK((world_scale.array() > 0).all(), "Soloff world_scale must be positive");
  // The default and the auto-selection candidates' orders.
  (void)(Pick<3, 3, 2>(orders, &fixed_value_, &fixed_jacobian_) ||
         Pick<2, 2, 1>(orders, &fixed_value_, &fixed_jacobian_) ||
         Pick<2, 2, 2>(orders, &fixed_value_, &fixed_jacobian_) ||
         Pick<3, 3, 1>(orders, &fixed_value_, &fixed_jacobian_) ||
         Pick<3, 3, 3>(orders, &fixed_value_, &fixed_jacobian_));
}

std::unique_ptr<CameraModel> SoloffModel::Clone() const {
  return std::make_unique<SoloffModel>(*this);
}

namespace {
constexpr int kMaxOrder = 6;
}

void SoloffModel::DesignRow(const Eigen::Vector3d& world, double* row) const {
  const Eigen::Vector3d n = (world - world_centre_).cwiseQuotient(world_scale_);
  double powers[3][kMaxOrder + 1];
  for (int axis = 0; axis < 3; ++axis) {
    powers[axis][0] = 1;
    for (int p = 1; p <= kMaxOrder; ++p) powers[axis][p] = powers[axis][p - 1] * n[axis];
  }
  for (std::size_t t = 0; t < terms_.size(); ++t) {
    const auto& e = terms_[t];
    row[t] = powers[0][e[0]] * powers[1][e[1]] * powers[2][e[2]];
  }
}

Eigen::Vector2d SoloffModel::Project(const Eigen::Vector3d& world) const {
  const Eigen::Vector3d n = (world - world_centre_).cwiseQuotient(world_scale_);
  if (fixed_value_) {
    return fixed_value_(coefficients_x_.data(), coefficients_y_.data(), n, nullptr);
  }
  double powers[3][kMaxOrder + 1];
  for (int axis = 0; axis < 3; ++axis) {
    powers[axis][0] = 1;
    for (int p = 1; p <= kMaxOrder; ++p) powers[axis][p] = powers[axis][p - 1] * n[axis];
  }
  double u = 0, v = 0;
  for (std::size_t t = 0; t < terms_.size(); ++t) {
    const auto& e = terms_[t];
    const double m = powers[0][e[0]] * powers[1][e[1]] * powers[2][e[2]];
    u += coefficients_x_[t] * m;
    v += coefficients_y_[t] * m;
  }
  return {u, v};
}

Eigen::Vector2d SoloffModel::ProjectWithJacobian(const Eigen::Vector3d& world,
                                                 Eigen::Matrix<double, 2, 3>* jacobian) const {
  const Eigen::Vector3d n = (world - world_centre_).cwiseQuotient(world_scale_);
  if (fixed_jacobian_) {
    double d[2][3];
    const Eigen::Vector2d value =
        fixed_jacobian_(coefficients_x_.data(), coefficients_y_.data(), n, d);
    if (jacobian) {
      for (int axis = 0; axis < 3; ++axis) {
        (*jacobian)(0, axis) = d[0][axis] / world_scale_[axis];
        (*jacobian)(1, axis) = d[1][axis] / world_scale_[axis];
      }
    }
    return value;
  }
  // powers[axis][p + 1] = n^p; powers[axis][0] = 0 so that p * n^(p-1) needs no branch.
  double powers[3][kMaxOrder + 2];
  const int top = orders_.MaxDegree() + 1;
  for (int axis = 0; axis < 3; ++axis) {
    powers[axis][0] = 0;
    powers[axis][1] = 1;
    for (int p = 2; p <= top; ++p) powers[axis][p] = powers[axis][p - 1] * n[axis];
  }
  double u = 0, v = 0;
  double du[3] = {0, 0, 0}, dv[3] = {0, 0, 0};
  for (std::size_t t = 0; t < terms_.size(); ++t) {
    const int i = terms_[t][0], j = terms_[t][1], k = terms_[t][2];
    const double px = powers[0][i + 1], py = powers[1][j + 1], pz = powers[2][k + 1];
    const double m = px * py * pz;
    const double mx = i * powers[0][i] * py * pz;
    const double my = j * px * powers[1][j] * pz;
    const double mz = k * px * py * powers[2][k];
    const double cu = coefficients_x_[t], cv = coefficients_y_[t];
    u += cu * m;
    v += cv * m;
    du[0] += cu * mx;
    du[1] += cu * my;
    du[2] += cu * mz;
    dv[0] += cv * mx;
    dv[1] += cv * my;
    dv[2] += cv * mz;
  }
  if (jacobian) {
    for (int axis = 0; axis < 3; ++axis) {
      (*jacobian)(0, axis) = du[axis] / world_scale_[axis];
      (*jacobian)(1, axis) = dv[axis] / world_scale_[axis];
    }
  }
  return {u, v};
}

Eigen::Matrix<double, 2, 3> SoloffModel::ProjectJacobian(const Eigen::Vector3d& world) const {
  Eigen::Matrix<double, 2, 3> jacobian;
  ProjectWithJacobian(world, &jacobian);
  return jacobian;
}

}  // namespace chutelab::calibration
