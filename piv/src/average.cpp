#include "chutelab/piv/average.h"

#include <fmt/format.h>

#include <cmath>

#include "chutelab/core/error.h"

namespace chutelab::piv {

void FieldAccumulator::Add(const PivField& field) {
  if (fields_ == 0) {
    nx_ = field.nx;
    ny_ = field.ny;
    const std::size_t n = field.size();
    mean_u_.assign(n, 0.0);
    mean_v_.assign(n, 0.0);
    m2_u_.assign(n, 0.0);
    m2_v_.assign(n, 0.0);
    count_.assign(n, 0);
  } else if (field.nx != nx_ || field.ny != ny_) {
    throw InputError(fmt::format("averaging: field of {}x{} nodes differs from the first ({}x{})",
                                 field.nx, field.ny, nx_, ny_));
  }
  ++fields_;
  for (std::size_t k = 0; k < field.size(); ++k) {
    const bool use = field.flag[k] == kValid || (include_replaced_ && field.flag[k] == kReplaced);
    if (!use) continue;
    const double n = ++count_[k];
    const double du = field.u[k] - mean_u_[k];
    const double dv = field.v[k] - mean_v_[k];
    mean_u_[k] += du / n;
    mean_v_[k] += dv / n;
    m2_u_[k] += du * (field.u[k] - mean_u_[k]);
    m2_v_[k] += dv * (field.v[k] - mean_v_[k]);
  }
}

FieldAverage FieldAccumulator::Result() const {
  FieldAverage average;
  average.nx = nx_;
  average.ny = ny_;
  const std::size_t n = count_.size();
  average.mean_u.resize(n);
  average.mean_v.resize(n);
  average.std_u.resize(n);
  average.std_v.resize(n);
  average.count = count_;
  for (std::size_t k = 0; k < n; ++k) {
    average.mean_u[k] = static_cast<float>(mean_u_[k]);
    average.mean_v[k] = static_cast<float>(mean_v_[k]);
    const double dof = count_[k] - 1.0;
    average.std_u[k] = dof > 0 ? static_cast<float>(std::sqrt(m2_u_[k] / dof)) : 0.0f;
    average.std_v[k] = dof > 0 ? static_cast<float>(std::sqrt(m2_v_[k] / dof)) : 0.0f;
  }
  return average;
}

FieldAverage EnsembleAverage(const PivField& field, std::size_t pairs) {
  FieldAverage average;
  average.nx = field.nx;
  average.ny = field.ny;
  average.mean_u = field.u;
  average.mean_v = field.v;
  average.std_u.assign(field.size(), 0.0f);
  average.std_v.assign(field.size(), 0.0f);
  average.count.resize(field.size());
  for (std::size_t k = 0; k < field.size(); ++k) {
    average.count[k] = field.flag[k] == kValid ? static_cast<std::int32_t>(pairs) : 0;
  }
  return average;
}

PivField MeanField(const PivField& grid, const FieldAverage& average) {
  PivField mean = grid;
  mean.u = average.mean_u;
  mean.v = average.mean_v;
  for (std::size_t k = 0; k < mean.size(); ++k) {
    mean.flag[k] = average.count[k] > 0 ? kValid : kInvalid;
  }
  return mean;
}

}  // namespace chutelab::piv
