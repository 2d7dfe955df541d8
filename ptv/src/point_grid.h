// A uniform grid over points for fixed-radius neighbour queries (2-D or 3-D). Built once per
// frame from a sorted array of (cell, index) pairs, so it allocates nothing per query.
#pragma once

#include <Eigen/Core>

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <utility>
#include <vector>

namespace chutelab::ptv::internal {

template <int kDim>
class PointGrid {
 public:
  using Vec = Eigen::Matrix<double, kDim, 1>;

  // `cell` > 0: the grid spacing; queries of any radius work, best near the spacing.
  void Build(const std::vector<Vec>& points, double cell) {
    cell_ = cell;
    points_ = &points;
    entries_.clear();
    entries_.reserve(points.size());
    for (std::size_t i = 0; i < points.size(); ++i) {
      entries_.emplace_back(Key(CellOf(points[i])), static_cast<int>(i));
    }
    std::sort(entries_.begin(), entries_.end());
  }

  // Calls visit(index, squared_distance) for every point within `radius` of `centre`.
  template <class Visit>
  void ForEachWithin(const Vec& centre, double radius, Visit&& visit) const {
    if (entries_.empty()) return;
    const double r2 = radius * radius;
    Eigen::Matrix<std::int64_t, kDim, 1> lo, hi;
    for (int d = 0; d < kDim; ++d) {
      lo[d] = static_cast<std::int64_t>(std::floor((centre[d] - radius) / cell_));
      hi[d] = static_cast<std::int64_t>(std::floor((centre[d] + radius) / cell_));
    }
    Eigen::Matrix<std::int64_t, kDim, 1> c = lo;
    while (true) {
      const std::uint64_t key = Key(c);
      auto it = std::lower_bound(entries_.begin(), entries_.end(),
                                 std::pair<std::uint64_t, int>(key, -1));
      for (; it != entries_.end() && it->first == key; ++it) {
        const double d2 = ((*points_)[it->second] - centre).squaredNorm();
        if (d2 <= r2) visit(it->second, d2);
      }
      int d = 0;
      for (; d < kDim; ++d) {
        if (++c[d] <= hi[d]) break;
        c[d] = lo[d];
      }
      if (d == kDim) break;
    }
  }

  // Index of the nearest point within `radius`, or -1; *distance set if found.
  int Nearest(const Vec& centre, double radius, double* distance = nullptr) const {
    int best = -1;
    double best_d2 = radius * radius;
    ForEachWithin(centre, radius, [&](int i, double d2) {
      if (d2 < best_d2 || (d2 == best_d2 && best < 0)) {
        best = i;
        best_d2 = d2;
      }
    });
    if (best >= 0 && distance) *distance = std::sqrt(best_d2);
    return best;
  }

 private:
  Eigen::Matrix<std::int64_t, kDim, 1> CellOf(const Vec& p) const {
    Eigen::Matrix<std::int64_t, kDim, 1> c;
    for (int d = 0; d < kDim; ++d) c[d] = static_cast<std::int64_t>(std::floor(p[d] / cell_));
    return c;
  }
  static std::uint64_t Key(const Eigen::Matrix<std::int64_t, kDim, 1>& c) {
    // 21 bits per axis (wrapping), mixed so neighbouring cells rarely collide; a collision only
    // costs a distance check.
    std::uint64_t key = 0;
    for (int d = 0; d < kDim; ++d) {
      key = key * 0x9E3779B97F4A7C15ull + (static_cast<std::uint64_t>(c[d]) & 0x1FFFFFull);
    }
    return key;
  }

  double cell_ = 1;
  const std::vector<Vec>* points_ = nullptr;
  std::vector<std::pair<std::uint64_t, int>> entries_;
};

}  // namespace chutelab::ptv::internal
