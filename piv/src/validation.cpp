#include "chutelab/piv/validation.h"

#include <fmt/format.h>

#include <algorithm>
#include <cmath>
#include <utility>

namespace chutelab::piv {
namespace {

// Median of a small array (modified in place).
double Median(double* values, int n) {
  std::sort(values, values + n);
  return n % 2 ? values[n / 2] : 0.5 * (values[n / 2 - 1] + values[n / 2]);
}

constexpr std::uint8_t kRejected = 3;  // working state during validation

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
        if (std::hypot(residual_u, residual_v) > options.median_threshold) median_reject[k] = 1;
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
