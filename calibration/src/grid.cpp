// Plate-grid matching (markers, then a lattice grown outwards with local affine predictions)
// and 3-D target matching (project, match, refit).
#include "chutelab/calibration/grid.h"

#include <fmt/format.h>
#include <Eigen/Dense>

#include <algorithm>
#include <cmath>
#include <deque>
#include <map>

#include "chutelab/calibration/pinhole_fit.h"
#include "chutelab/core/config.h"
#include "chutelab/core/error.h"
#include "fit_internal.h"

namespace chutelab::calibration {

Eigen::Vector2d PlateDescription::World(int row, int col) const {
  return reference_world + pitch_m * Eigen::Vector2d(col - reference_col, row - reference_row);
}

bool PlateDescription::IsValid(std::string* why) const {
  auto fail = [&](const std::string& text) {
    if (why) *why = text;
    return false;
  };
  if (rows < 2 || cols < 2) return fail("rows, cols: need at least 2 of each");
  if (!(pitch_m > 0)) return fail("pitch_m: must be > 0");
  if (!(dot_diameter_m > 0 && dot_diameter_m < pitch_m)) {
    return fail("dot_diameter_m: must be > 0 and smaller than pitch_m");
  }
  if (markers.empty() || markers.size() > 4) return fail("markers: give one to four marker dots");
  for (std::size_t i = 0; i < markers.size(); ++i) {
    const auto& m = markers[i];
    if (m.row < 0 || m.row >= rows || m.col < 0 || m.col >= cols) {
      return fail(fmt::format("markers[{}]: row/col outside the plate", i));
    }
    if (!(m.diameter_m > dot_diameter_m && m.diameter_m < pitch_m)) {
      return fail(fmt::format(
          "markers[{}].diameter_m: must be larger than dot_diameter_m and smaller than pitch_m",
          i));
    }
  }
  return true;
}

PlateDescription LoadPlateDescription(const std::string& yaml_path) {
  const Config config = Config::Load(yaml_path);
  const ConfigNode root = config.Root();
  PlateDescription plate;
  root.Require("rows", &plate.rows);
  root.Require("cols", &plate.cols);
  root.Require("pitch_m", &plate.pitch_m);
  root.Require("dot_diameter_m", &plate.dot_diameter_m);
  root.GetEnum("polarity", &plate.polarity, kDotPolarityNames);
  root.Get("viewed_from_positive_z", &plate.viewed_from_positive_z);
  const ConfigNode reference = root.Child("reference");
  reference.Get("row", &plate.reference_row);
  reference.Get("col", &plate.reference_col);
  reference.Get("X", &plate.reference_world.x());
  reference.Get("Y", &plate.reference_world.y());
  for (const ConfigNode& node : root.ChildList("markers")) {
    PlateMarker marker;
    node.Require("row", &marker.row);
    node.Require("col", &marker.col);
    node.Require("diameter_m", &marker.diameter_m);
    plate.markers.push_back(marker);
  }
  config.CheckUnknownKeys();
  std::string why;
  if (!plate.IsValid(&why)) throw InputError(yaml_path + ": " + why);
  return plate;
}

bool GridMatchOptions::IsValid(std::string* why) const {
  if (!(match_tolerance > 0 && match_tolerance < 0.5)) {
    if (why) *why = "grid.match_tolerance: must be in (0, 0.5)";
    return false;
  }
  if (!(marker_size_ratio > 1)) {
    if (why) *why = "grid.marker_size_ratio: must be > 1";
    return false;
  }
  return true;
}

bool TargetMatchOptions::IsValid(std::string* why) const {
  if (!(match_tolerance_px >= 0) || iterations < 1) {
    if (why) *why = "target: match_tolerance_px must be >= 0 and iterations >= 1";
    return false;
  }
  return true;
}

namespace {

double Median(std::vector<double> v) {
  if (v.empty()) return 0;
  auto middle = v.begin() + v.size() / 2;
  std::nth_element(v.begin(), middle, v.end());
  return *middle;
}

std::vector<double> NearestNeighbourDistances(const std::vector<Dot>& dots) {
  std::vector<double> d(dots.size(), 1e300);
  for (std::size_t i = 0; i < dots.size(); ++i) {
    for (std::size_t j = 0; j < dots.size(); ++j) {
      if (i != j) d[i] = std::min(d[i], (dots[i].centre - dots[j].centre).norm());
    }
  }
  return d;
}

int Nearest(const std::vector<Dot>& dots, const Eigen::Vector2d& p, double* distance) {
  int best = -1;
  double best_d = 1e300;
  for (std::size_t i = 0; i < dots.size(); ++i) {
    const double d = (dots[i].centre - p).squaredNorm();
    if (d < best_d) {
      best_d = d;
      best = static_cast<int>(i);
    }
  }
  *distance = std::sqrt(best_d);
  return best;
}

struct Growth {
  std::map<std::pair<int, int>, int> assigned;  // (row, col) -> dot
  std::vector<int> dot_node;                    // dot -> index in order, -1 if free
};

// Grows the lattice from dot `seed` at (row, col) with image basis vectors e_col, e_row.
Growth Grow(const std::vector<Dot>& dots, const PlateDescription& plate, int seed, int row, int col,
            const Eigen::Vector2d& e_col, const Eigen::Vector2d& e_row, double tolerance) {
  Growth g;
  g.dot_node.assign(dots.size(), -1);
  g.assigned[{row, col}] = seed;
  g.dot_node[seed] = 1;
  const int offsets[4][2] = {{0, 1}, {0, -1}, {1, 0}, {-1, 0}};
  for (int round = 0; round < 200; ++round) {
    // Frontier: free nodes next to an assigned one.
    std::vector<std::pair<int, int>> frontier;
    for (const auto& [node, dot] : g.assigned) {
      for (const auto& o : offsets) {
        const std::pair<int, int> n{node.first + o[0], node.second + o[1]};
        if (n.first < 0 || n.first >= plate.rows || n.second < 0 || n.second >= plate.cols) {
          continue;
        }
        if (!g.assigned.count(n)) frontier.push_back(n);
      }
    }
    std::sort(frontier.begin(), frontier.end());
    frontier.erase(std::unique(frontier.begin(), frontier.end()), frontier.end());
    int added = 0;
    for (const auto& node : frontier) {
      // Local affine map (row, col) -> pixel from assigned nodes within 2 steps.
      std::vector<std::pair<Eigen::Vector2d, Eigen::Vector2d>> near;
      for (int dr = -2; dr <= 2; ++dr) {
        for (int dc = -2; dc <= 2; ++dc) {
          auto it = g.assigned.find({node.first + dr, node.second + dc});
          if (it != g.assigned.end()) {
            near.push_back({Eigen::Vector2d(dc, dr), dots[it->second].centre});
          }
        }
      }
      Eigen::Vector2d prediction;
      double spacing = std::min(e_col.norm(), e_row.norm());
      bool have_affine = false;
      if (near.size() >= 3) {
        Eigen::MatrixXd a(near.size(), 3);
        Eigen::MatrixXd b(near.size(), 2);
        for (std::size_t i = 0; i < near.size(); ++i) {
          a.row(i) << near[i].first.x(), near[i].first.y(), 1;
          b.row(i) = near[i].second.transpose();
        }
        Eigen::JacobiSVD<Eigen::MatrixXd> svd(a, Eigen::ComputeThinU | Eigen::ComputeThinV);
        if (svd.singularValues()[2] > 1e-6 * svd.singularValues()[0]) {
          const Eigen::MatrixXd m = svd.solve(b);  // 3 x 2
          prediction = m.row(2).transpose();
          spacing = std::min(m.row(0).norm(), m.row(1).norm());
          have_affine = true;
        }
      }
      if (!have_affine) {
        // From the nearest assigned neighbour and the start basis.
        const auto& [offset, pixel] = near.front();
        prediction = pixel - offset.x() * e_col - offset.y() * e_row;
      }
      double distance = 0;
      const int dot = Nearest(dots, prediction, &distance);
      if (dot < 0 || distance > tolerance * spacing || g.dot_node[dot] >= 0) continue;
      g.assigned[node] = dot;
      g.dot_node[dot] = 1;
      ++added;
    }
    if (added == 0) break;
  }
  return g;
}

}  // namespace

std::vector<GridMatch> MatchPlateGrid(const std::vector<Dot>& dots, const PlateDescription& plate,
                                      const GridMatchOptions& options, GridMatchSummary* summary) {
  std::string why;
  if (!options.IsValid(&why)) throw InputError(why);
  if (!plate.IsValid(&why)) throw InputError("plate: " + why);
  if (dots.size() < 4) {
    throw InputError(fmt::format("grid matching: only {} dots detected", dots.size()));
  }
  std::vector<double> diameters;
  for (const auto& d : dots) diameters.push_back(d.diameter_px);
  const double median_diameter = Median(diameters);
  std::vector<int> marker_candidates;
  for (std::size_t i = 0; i < dots.size(); ++i) {
    if (dots[i].diameter_px > options.marker_size_ratio * median_diameter) {
      marker_candidates.push_back(static_cast<int>(i));
    }
  }
  std::sort(marker_candidates.begin(), marker_candidates.end(),
            [&](int a, int b) { return dots[a].diameter_px > dots[b].diameter_px; });
  const std::size_t marker_count = plate.markers.size();
  if (marker_candidates.size() < marker_count) {
    throw InputError(fmt::format(
        "grid matching: found {} marker dot(s) (diameter > {:.2f} x the median {:.1f} px), the "
        "plate has {}",
        marker_candidates.size(), options.marker_size_ratio, median_diameter, marker_count));
  }
  marker_candidates.resize(std::min(marker_candidates.size(), marker_count + 2));

  const double spacing = Median(NearestNeighbourDistances(dots));
  // Hypotheses: which candidate is marker 0 (and marker 1), and the lattice orientation.
  // A symmetric marker set (e.g. two identical markers) leaves a 180-degree ambiguity: both
  // lattices put the markers on markers and match every dot unless the plate's edge is in view
  // (then the wrong one runs off the plate and scores lower). Equal scores are decided by the
  // single-marker convention: the plate's columns run along image +x (the larger x component
  // of the column step wins), so every plane of a camera gets the same orientation.
  struct Best {
    Growth growth;
    int score = -1;
    double column_x = -2;  // x component of the unit column step
  } best;
  int tied_orientations = 0;
  const double sign = plate.viewed_from_positive_z ? -1.0 : 1.0;  // det[e_col e_row]
  for (int first : marker_candidates) {
    // Basis from the nearest neighbours of the first marker.
    std::vector<Eigen::Vector2d> neighbours;
    for (std::size_t j = 0; j < dots.size(); ++j) {
      const Eigen::Vector2d v = dots[j].centre - dots[first].centre;
      if (static_cast<int>(j) != first && v.norm() < 1.6 * spacing) neighbours.push_back(v);
    }
    if (neighbours.size() < 2) continue;
    std::sort(neighbours.begin(), neighbours.end(),
              [](const auto& a, const auto& b) { return a.norm() < b.norm(); });
    const Eigen::Vector2d a = neighbours[0];
    Eigen::Vector2d b = neighbours[1];
    double best_cross = 0;
    for (const auto& v : neighbours) {
      const double cross = std::abs(a.x() * v.y() - a.y() * v.x()) / (a.norm() * v.norm());
      if (cross > best_cross) {
        best_cross = cross;
        b = v;
      }
    }
    if (best_cross < 0.5) continue;
    for (const Eigen::Vector2d& e_col : {a, Eigen::Vector2d(-a), b, Eigen::Vector2d(-b)}) {
      const Eigen::Vector2d other = (e_col == a || e_col == -a) ? b : a;
      const double det = e_col.x() * other.y() - e_col.y() * other.x();
      const Eigen::Vector2d e_row = det * sign > 0 ? other : Eigen::Vector2d(-other);
      if (marker_count == 1 && e_col.x() < std::abs(e_col.y())) {
        continue;  // one marker: columns run along image +x (within 45 degrees)
      }
      const PlateMarker& m0 = plate.markers[0];
      Growth growth =
          Grow(dots, plate, first, m0.row, m0.col, e_col, e_row, options.match_tolerance);
      // Every marker must sit on a marker candidate.
      bool markers_ok = true;
      for (const PlateMarker& m : plate.markers) {
        auto it = growth.assigned.find({m.row, m.col});
        markers_ok = markers_ok && it != growth.assigned.end() &&
                     std::find(marker_candidates.begin(), marker_candidates.end(), it->second) !=
                         marker_candidates.end();
      }
      const int score = markers_ok ? static_cast<int>(growth.assigned.size()) : -1;
      const double column_x = e_col.normalized().x();
      if (score >= 0 && score == best.score && growth.assigned != best.growth.assigned) {
        ++tied_orientations;
      }
      if (score > best.score || (score >= 0 && score == best.score && column_x > best.column_x)) {
        if (score > best.score) tied_orientations = 0;
        best.score = score;
        best.column_x = column_x;
        best.growth = std::move(growth);
      }
    }
  }
  if (best.score < 0) {
    throw InputError(
        "grid matching: no lattice orientation puts the plate's marker dots on the detected "
        "markers; check markers, rows/cols and viewed_from_positive_z in the plate file, and "
        "whether the image is mirrored (a camera's flip setting, a mirror in the light path)");
  }
  std::vector<GridMatch> matches;
  for (const auto& [node, dot] : best.growth.assigned)
    matches.push_back({node.first, node.second, dot});
  if (summary) {
    summary->detected = static_cast<int>(dots.size());
    summary->matched = static_cast<int>(matches.size());
    summary->markers_found = static_cast<int>(std::min(marker_candidates.size(), marker_count));
    summary->unmatched = summary->detected - summary->matched;
    summary->orientation_by_convention = tied_orientations > 0;
  }
  return matches;
}

namespace {

// Affine camera pixel = A [X Y Z 1]^T (or [X Y 1] for coplanar points).
class AffineCamera : public CameraModel {
 public:
  explicit AffineCamera(const Eigen::Matrix<double, 2, 4>& a) : a_(a) {}
  Eigen::Vector2d Project(const Eigen::Vector3d& w) const override {
    return a_.leftCols<3>() * w + a_.col(3);
  }
  Eigen::Matrix<double, 2, 3> ProjectJacobian(const Eigen::Vector3d&) const override {
    return a_.leftCols<3>();
  }
  std::string Kind() const override { return "affine"; }
  std::unique_ptr<CameraModel> Clone() const override {
    return std::make_unique<AffineCamera>(*this);
  }

 private:
  Eigen::Matrix<double, 2, 4> a_;
};

}  // namespace

namespace internal {

std::unique_ptr<CameraModel> FitAffine(std::span<const CalibrationPoint> points) {
  const int n = static_cast<int>(points.size());
  Eigen::MatrixXd a(n, 4), b(n, 2);
  for (int i = 0; i < n; ++i) {
    a.row(i) << points[i].world.transpose(), 1;
    b.row(i) = points[i].pixel.transpose();
  }
  Eigen::JacobiSVD<Eigen::MatrixXd> svd(a, Eigen::ComputeThinU | Eigen::ComputeThinV);
  Eigen::Matrix<double, 2, 4> m = Eigen::Matrix<double, 2, 4>::Zero();
  if (svd.singularValues()[3] > 1e-9 * svd.singularValues()[0]) {
    m = svd.solve(b).transpose();
  } else {  // coplanar: fit X, Y only
    Eigen::MatrixXd a3(n, 3);
    for (int i = 0; i < n; ++i) a3.row(i) << points[i].world.x(), points[i].world.y(), 1;
    const Eigen::MatrixXd s = a3.jacobiSvd(Eigen::ComputeThinU | Eigen::ComputeThinV).solve(b);
    m.col(0) = s.row(0).transpose();
    m.col(1) = s.row(1).transpose();
    m.col(3) = s.row(2).transpose();
  }
  return std::make_unique<AffineCamera>(m);
}

}  // namespace internal

using internal::FitAffine;

std::vector<CalibrationPoint> MatchTarget(const std::vector<Dot>& dots,
                                          const std::vector<Eigen::Vector3d>& target,
                                          const std::vector<CalibrationPoint>& start,
                                          cv::Size image_size, const TargetMatchOptions& options,
                                          TargetMatchSummary* summary) {
  std::string why;
  if (!options.IsValid(&why)) throw InputError(why);
  if (start.size() < 4) {
    throw InputError(
        fmt::format("target matching: need at least 4 start points, got {}", start.size()));
  }
  if (dots.size() < 4) throw InputError("target matching: fewer than 4 dots detected");
  std::unique_ptr<CameraModel> model = FitAffine(start);
  std::vector<CalibrationPoint> matched;
  std::vector<int> dot_of_target;
  double final_rms = 0;
  for (int iteration = 0; iteration < options.iterations + 3; ++iteration) {
    // Nearest dot to every projected target point; a dot claimed twice goes to the nearer.
    dot_of_target.assign(target.size(), -1);
    std::vector<double> claim(dots.size(), 1e300);
    std::vector<int> owner(dots.size(), -1);
    // Tolerance from the spacing of the projected target (detections may include noise).
    std::vector<Dot> projected(target.size());
    for (std::size_t t = 0; t < target.size(); ++t) projected[t].centre = model->Project(target[t]);
    const double tolerance = options.match_tolerance_px > 0
                                 ? options.match_tolerance_px
                                 : 0.3 * Median(NearestNeighbourDistances(projected));
    const double tol = iteration == 0 ? 1.5 * tolerance : tolerance;
    for (std::size_t t = 0; t < target.size(); ++t) {
      const Eigen::Vector2d p = projected[t].centre;
      if (!p.allFinite()) continue;
      double distance = 0;
      const int dot = Nearest(dots, p, &distance);
      if (dot < 0 || distance > tol || distance >= claim[dot]) continue;
      if (owner[dot] >= 0) dot_of_target[owner[dot]] = -1;
      claim[dot] = distance;
      owner[dot] = static_cast<int>(t);
      dot_of_target[t] = dot;
    }
    std::vector<CalibrationPoint> next;
    for (std::size_t t = 0; t < target.size(); ++t) {
      if (dot_of_target[t] >= 0) next.push_back({dots[dot_of_target[t]].centre, target[t]});
    }
    const bool stable = next.size() == matched.size() && iteration > 2;
    matched = std::move(next);
    if (stable) break;
    // Next model: as flexible as the matches allow.
    const PinholeFitOptions fit = internal::MatchingPinholeOptions(matched.size(), 15, 40);
    try {
      CalibrationSummary s;
      auto next_model = FitPinhole(matched, image_size, fit, &s);
      final_rms = s.statistics.rms_px;
      model = std::move(next_model);
    } catch (const InputError&) {
      if (matched.size() >= 4) model = FitAffine(matched);
    }
  }
  if (summary) {
    summary->target_dots = static_cast<int>(target.size());
    summary->detected = static_cast<int>(dots.size());
    summary->start_points = static_cast<int>(start.size());
    summary->matched = static_cast<int>(matched.size());
    summary->rms_px = final_rms;
  }
  return matched;
}

}  // namespace chutelab::calibration
