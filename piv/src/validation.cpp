#include "chutelab/piv/validation.h"

#include <fmt/format.h>

#include <algorithm>
#include <cmath>
#include <limits>
#include <utility>

namespace chutelab::piv {
namespace {

// Median of a small array (modified in place).
double Median(double* values, int n) {
  std::sort(values, values + n);
  return n % 2 ? values[n / 2] : 0.5 * (values[n / 2 - 1] + values[n / 2]);
}

constexpr std::uint8_t kRejected = 3;  // working state during validation

std::size_t Index(int nx, int i, int j) { return static_cast<std::size_t>(j) * nx + i; }

// The prediction of node (i, j) from its neighbours, per component: the median of the means of
// the opposite pairs (left-right, up-down, both diagonals) whose nodes are both valid. Exact for
// a linear field; one bad neighbour moves it at most to the next pair's mean. False without a
// valid pair.
bool PairPrediction(const std::vector<double>& u, const std::vector<double>& v,
                    const std::vector<std::uint8_t>& flag, int nx, int ny, int i, int j, double* pu,
                    double* pv) {
  double mu[4], mv[4];
  int m = 0;
  for (const auto& [di, dj] :
       {std::pair{1, 0}, std::pair{0, 1}, std::pair{1, 1}, std::pair{1, -1}}) {
    const int i0 = i - di, j0 = j - dj, i1 = i + di, j1 = j + dj;
    if (std::min({i0, j0, i1, j1}) < 0 || std::max(i0, i1) >= nx || std::max(j0, j1) >= ny) {
      continue;
    }
    const std::size_t q0 = Index(nx, i0, j0), q1 = Index(nx, i1, j1);
    if (flag[q0] != kValid || flag[q1] != kValid) continue;
    mu[m] = 0.5 * (u[q0] + u[q1]);
    mv[m] = 0.5 * (v[q0] + v[q1]);
    ++m;
  }
  if (m == 0) return false;
  *pu = Median(mu, m);
  *pv = Median(mv, m);
  return true;
}

// For the gradient-aware test: each valid node's misfit to its pair prediction, less the
// predictor's misfit at the same node (what the predictor's own curvature explains); NaN where
// there is no prediction.
void PairMisfits(const NodeField& field, std::vector<double>* eu, std::vector<double>* ev) {
  const int nx = field.nx, ny = field.ny;
  const bool predictor = field.predictor_u.size() == field.u.size();
  eu->assign(field.u.size(), std::numeric_limits<double>::quiet_NaN());
  ev->assign(field.u.size(), std::numeric_limits<double>::quiet_NaN());
  for (int j = 0; j < ny; ++j) {
    for (int i = 0; i < nx; ++i) {
      const std::size_t k = Index(nx, i, j);
      double pu = 0.0, pv = 0.0;
      if (field.flag[k] != kValid ||
          !PairPrediction(field.u, field.v, field.flag, nx, ny, i, j, &pu, &pv)) {
        continue;
      }
      (*eu)[k] = field.u[k] - pu;
      (*ev)[k] = field.v[k] - pv;
      if (predictor) {
        PairPrediction(field.predictor_u, field.predictor_v, field.flag, nx, ny, i, j, &pu, &pv);
        (*eu)[k] -= field.predictor_u[k] - pu;
        (*ev)[k] -= field.predictor_v[k] - pv;
      }
    }
  }
}

// The field's typical misfit (per component, the median over nodes with a prediction): above
// median_epsilon the grid under-resolves the flow, and a replacement from neighbours would be
// worse than a well-correlated measurement. Field-wide, so a cluster of bad vectors (a patch
// without texture) does not make its own neighbourhood look under-resolved.
bool UnderResolved(const ValidationOptions& options, std::vector<double> eu,
                   std::vector<double> ev) {
  auto typical = [](std::vector<double>& e) {
    std::erase_if(e, [](double x) { return std::isnan(x); });
    for (double& x : e) x = std::abs(x);
    if (e.empty()) return 0.0;
    std::nth_element(e.begin(), e.begin() + e.size() / 2, e.end());
    return e[e.size() / 2];
  };
  return std::hypot(typical(eu), typical(ev)) > options.median_epsilon;
}

// Whether the gradient-aware test keeps node (i, j), which the median test rejected, in a field
// that UnderResolved: a strong peak whose misfit is within keep_max_residual times its
// neighbours'.
bool KeptAsUnderResolved(const ValidationOptions& options, const NodeField& field,
                         const std::vector<double>& eu, const std::vector<double>& ev, int i,
                         int j) {
  const std::size_t k = Index(field.nx, i, j);
  if (!(field.peak_ratio[k] >= options.keep_peak_ratio) || std::isnan(eu[k])) return false;
  double su[8], sv[8];
  int m = 0;
  for (int dj = -1; dj <= 1; ++dj) {
    for (int di = -1; di <= 1; ++di) {
      const int ii = i + di, jj = j + dj;
      if ((!di && !dj) || ii < 0 || jj < 0 || ii >= field.nx || jj >= field.ny) continue;
      const std::size_t q = Index(field.nx, ii, jj);
      if (std::isnan(eu[q])) continue;
      su[m] = std::abs(eu[q]);
      sv[m] = std::abs(ev[q]);
      ++m;
    }
  }
  if (m < 2) return false;
  const double spread_u = Median(su, m), spread_v = Median(sv, m);
  const double residual = std::hypot(std::abs(eu[k]) / (spread_u + options.median_epsilon),
                                     std::abs(ev[k]) / (spread_v + options.median_epsilon));
  return residual <= options.keep_max_residual;
}

}  // namespace

bool ValidationOptions::IsValid(std::string* why) const {
  auto fail = [&](const std::string& text) {
    if (why) *why = text;
    return false;
  };
  if (!(median_threshold > 0))
    return fail(fmt::format("validation.median_threshold = {}: must be > 0", median_threshold));
  if (!(median_epsilon >= 0))
    return fail(fmt::format("validation.median_epsilon = {}: must be >= 0", median_epsilon));
  if (!(min_peak_ratio >= 0))
    return fail(fmt::format("validation.min_peak_ratio = {}: must be >= 0", min_peak_ratio));
  if (!(keep_peak_ratio >= 1))
    return fail(fmt::format("validation.keep_peak_ratio = {}: must be >= 1", keep_peak_ratio));
  if (!(keep_max_residual > 0))
    return fail(fmt::format("validation.keep_max_residual = {}: must be > 0", keep_max_residual));
  if (replace_iterations < 0)
    return fail(
        fmt::format("validation.replace_iterations = {}: must be >= 0", replace_iterations));
  return true;
}

ValidationCounts ValidateAndReplace(const ValidationOptions& options, NodeField* field) {
  ValidationCounts counts;
  const int nx = field->nx, ny = field->ny;
  const std::size_t n = static_cast<std::size_t>(nx) * ny;
  auto& flag = field->flag;
  // On input kReplaced marks nodes already known to be bad (no texture): replace them too.
  for (auto& f : flag) {
    if (f == kReplaced) f = kRejected;
  }
  const bool u_limits = options.u_min < options.u_max;
  const bool v_limits = options.v_min < options.v_max;
  for (std::size_t k = 0; k < n; ++k) {
    if (flag[k] != kValid) continue;
    bool reject = field->peak_ratio[k] < options.min_peak_ratio;
    if (u_limits && (field->u[k] < options.u_min || field->u[k] > options.u_max)) reject = true;
    if (v_limits && (field->v[k] < options.v_min || field->v[k] > options.v_max)) reject = true;
    if (reject) flag[k] = kRejected;
  }
  if (options.median_test) {
    // Decide on the field as it is (all tests read the same input), then mark.
    std::vector<std::uint8_t> median_reject(n, 0);
    std::vector<double> eu, ev;
    if (options.gradient_aware) PairMisfits(*field, &eu, &ev);
    const bool under_resolved = options.gradient_aware && UnderResolved(options, eu, ev);
    for (int j = 0; j < ny; ++j) {
      for (int i = 0; i < nx; ++i) {
        const std::size_t k = static_cast<std::size_t>(j) * nx + i;
        if (flag[k] != kValid) continue;
        // Neighbours: the 3x3 ring; on the grid's border only the neighbours along the border,
        // since a one-sided ring would flag every vector of a steady gradient normal to it.
        const bool on_column_border = i == 0 || i == nx - 1;
        const bool on_row_border = j == 0 || j == ny - 1;
        double nu[8], nv[8];
        int m = 0;
        for (int dj = -1; dj <= 1; ++dj) {
          for (int di = -1; di <= 1; ++di) {
            if (!di && !dj) continue;
            if ((on_column_border || on_row_border) &&
                !((on_column_border && di == 0) || (on_row_border && dj == 0))) {
              continue;  // on a border (or corner): only neighbours along it
            }
            const int ii = i + di, jj = j + dj;
            if (ii < 0 || jj < 0 || ii >= nx || jj >= ny) continue;
            const std::size_t q = static_cast<std::size_t>(jj) * nx + ii;
            if (flag[q] != kValid) continue;
            nu[m] = field->u[q];
            nv[m] = field->v[q];
            ++m;
          }
        }
        if (m < 2) continue;  // too few neighbours to judge
        double ru[8], rv[8];
        const double mu = Median(nu, m), mv = Median(nv, m);
        for (int q = 0; q < m; ++q) {
          ru[q] = std::abs(nu[q] - mu);
          rv[q] = std::abs(nv[q] - mv);
        }
        const double residual_u =
            std::abs(field->u[k] - mu) / (Median(ru, m) + options.median_epsilon);
        const double residual_v =
            std::abs(field->v[k] - mv) / (Median(rv, m) + options.median_epsilon);
        if (std::hypot(residual_u, residual_v) > options.median_threshold &&
            !(under_resolved && KeptAsUnderResolved(options, *field, eu, ev, i, j))) {
          median_reject[k] = 1;
        }
      }
    }
    for (std::size_t k = 0; k < n; ++k) {
      if (median_reject[k]) flag[k] = kRejected;
    }
  }
  for (std::size_t k = 0; k < n; ++k) {
    if (flag[k] == kRejected) ++counts.rejected;
  }
  // Replacement: each sweep fills rejected nodes that have valid or already-filled neighbours
  // with their mean; values filled in one sweep are used from the next one (order-independent).
  for (int sweep = 0; sweep < options.replace_iterations; ++sweep) {
    std::vector<std::size_t> filled;
    std::vector<double> fu, fv;
    for (int j = 0; j < ny; ++j) {
      for (int i = 0; i < nx; ++i) {
        const std::size_t k = static_cast<std::size_t>(j) * nx + i;
        if (flag[k] != kRejected) continue;
        // Opposite pairs of neighbours first (their mean is exact for a linear field), else
        // every usable neighbour.
        auto usable = [&](int ii, int jj) {
          if (ii < 0 || jj < 0 || ii >= nx || jj >= ny) return false;
          const std::uint8_t f = flag[static_cast<std::size_t>(jj) * nx + ii];
          return f == kValid || f == kReplaced;
        };
        auto at = [&](const std::vector<double>& values, int ii, int jj) {
          return values[static_cast<std::size_t>(jj) * nx + ii];
        };
        double su = 0.0, sv = 0.0;
        int m = 0;
        for (const auto& [di, dj] :
             {std::pair{1, 0}, std::pair{0, 1}, std::pair{1, 1}, std::pair{1, -1}}) {
          if (!usable(i + di, j + dj) || !usable(i - di, j - dj)) continue;
          su += 0.5 * (at(field->u, i + di, j + dj) + at(field->u, i - di, j - dj));
          sv += 0.5 * (at(field->v, i + di, j + dj) + at(field->v, i - di, j - dj));
          ++m;
        }
        if (m == 0) {
          for (int dj = -1; dj <= 1; ++dj) {
            for (int di = -1; di <= 1; ++di) {
              if ((!di && !dj) || !usable(i + di, j + dj)) continue;
              su += at(field->u, i + di, j + dj);
              sv += at(field->v, i + di, j + dj);
              ++m;
            }
          }
        }
        if (m == 0) continue;
        filled.push_back(k);
        fu.push_back(su / m);
        fv.push_back(sv / m);
      }
    }
    if (filled.empty()) break;
    for (std::size_t q = 0; q < filled.size(); ++q) {
      field->u[filled[q]] = fu[q];
      field->v[filled[q]] = fv[q];
      flag[filled[q]] = kReplaced;
      ++counts.replaced;
    }
  }
  for (std::size_t k = 0; k < n; ++k) {
    if (flag[k] == kRejected) {
      flag[k] = kInvalid;
      field->u[k] = 0.0;
      field->v[k] = 0.0;
      ++counts.unfilled;
    }
  }
  return counts;
}

}  // namespace chutelab::piv
