#include "chutelab/ptv/bed_height.h"

#include <fmt/format.h>

#include <algorithm>
#include <cmath>
#include <limits>

#include "chutelab/core/columns.h"
#include "chutelab/core/error.h"
#include "chutelab/core/output.h"
#include "chutelab/core/text_table.h"

namespace chutelab::ptv {

bool ChuteFromWorld::IsValid(std::string* why) const {
  std::array<int, 3> seen{0, 0, 0};
  for (int k = 0; k < 3; ++k) {
    if (axis[k] < 0 || axis[k] > 2 || std::abs(sign[k]) != 1) {
      if (why) *why = "chute_from_world: each of x, y, z must be X, Y or Z with an optional sign";
      return false;
    }
    ++seen[static_cast<std::size_t>(axis[k])];
  }
  if (seen != std::array<int, 3>{1, 1, 1}) {
    if (why) *why = "chute_from_world: x, y, z must use each world axis X, Y, Z once";
    return false;
  }
  if (!offset_m.allFinite()) {
    if (why) *why = "chute_from_world: offset_m must be finite";
    return false;
  }
  return true;
}

bool BedHeightOptions::IsValid(std::string* why) const {
  auto fail = [why](const std::string& message) {
    if (why) *why = message;
    return false;
  };
  const std::array<std::pair<const char*, const std::array<double, 2>*>, 3> ranges{
      {{"z_range_m", &z_range_m}, {"x_range_m", &x_range_m}, {"y_range_m", &y_range_m}}};
  for (const auto& [name, r] : ranges) {
    if (!std::isfinite((*r)[0]) || !std::isfinite((*r)[1]) || !((*r)[1] > (*r)[0])) {
      return fail(
          fmt::format("{} = [{}, {}]: must be finite with max > min", name, (*r)[0], (*r)[1]));
    }
  }
  if (z_cells < 1 || x_cells < 1 || y_cells < 1 ||
      static_cast<double>(z_cells) * x_cells * y_cells > 5e8) {
    return fail(
        fmt::format("z_cells, x_cells, y_cells = {}, {}, {}: must be >= 1 (and at most "
                    "5e8 cells in all)",
                    z_cells, x_cells, y_cells));
  }
  if (!(smoothing_sigma_m >= 0)) {
    return fail(fmt::format("smoothing_sigma_m = {}: must be >= 0", smoothing_sigma_m));
  }
  if (!(band_width_m > 0)) return fail(fmt::format("band_width_m = {}: must be > 0", band_width_m));
  if (!(max_fill_gap_m >= 0)) {
    return fail(fmt::format("max_fill_gap_m = {}: must be >= 0", max_fill_gap_m));
  }
  if (!(particle_diameter_m > 0) || !std::isfinite(particle_diameter_m)) {
    return fail(fmt::format("particle_diameter_m = {}: must be > 0", particle_diameter_m));
  }
  if (!(top_window_d > 0) || !std::isfinite(top_window_d)) {
    return fail(fmt::format("top_window_d = {}: must be > 0", top_window_d));
  }
  if (!(std::abs(surface_step_d) < top_window_d)) {
    return fail(fmt::format("surface_step_d = {}: must lie within +-top_window_d ({})",
                            surface_step_d, top_window_d));
  }
  if (top_min_cameras < 0 || top_min_cameras > 3) {
    return fail(
        fmt::format("top_min_cameras = {}: must be 0 (all points), 1, 2 or 3", top_min_cameras));
  }
  if (min_tracks_per_column < 1) {
    return fail(fmt::format("min_tracks_per_column = {}: must be >= 1", min_tracks_per_column));
  }
  if (!chute_from_world.IsValid(why)) return false;
  return true;
}

TrackDensity::TrackDensity(BedHeightOptions options) : options_(options) {
  std::string why;
  if (!options_.IsValid(&why)) throw InputError("bedheight." + why);
  const std::size_t cells =
      static_cast<std::size_t>(options_.z_cells) * options_.x_cells * options_.y_cells;
  density_.assign(cells, 0);
  volume_.assign(cells, 0.0);
  if (options_.estimator == HeightEstimator::kTopCentres) {
    points_.resize(static_cast<std::size_t>(options_.z_cells) * options_.x_cells);
  }
}

int TrackDensity::CellIndex(const Eigen::Vector3d& p) const {
  auto bin = [](double v, const std::array<double, 2>& r, int n) {
    const double f = (v - r[0]) / (r[1] - r[0]) * n;
    if (!(f >= 0) || f >= n) return -1;
    return static_cast<int>(f);
  };
  const int iz = bin(p.z(), options_.z_range_m, options_.z_cells);
  const int ix = bin(p.x(), options_.x_range_m, options_.x_cells);
  const int iy = bin(p.y(), options_.y_range_m, options_.y_cells);
  if (iz < 0 || ix < 0 || iy < 0) return -1;
  return (iz * options_.x_cells + ix) * options_.y_cells + iy;
}

void TrackDensity::AddTrack(std::span<const Eigen::Vector3d> world_positions,
                            std::span<const std::int32_t> cameras) {
  if (world_positions.empty()) return;
  const bool by_cameras = !points_.empty() && options_.top_min_cameras > 0;
  if (by_cameras && cameras.size() != world_positions.size()) {
    throw InputError(fmt::format(
        "bedheight.top_min_cameras = {}: the tracks carry no camera count per point (products "
        "of chutelab ptv before 2026-12-25 lack tracks/cameras); run ptv again or set it to 0",
        options_.top_min_cameras));
  }
  chute_.resize(world_positions.size());
  for (std::size_t i = 0; i < world_positions.size(); ++i) {
    chute_[i] = options_.chute_from_world.Apply(world_positions[i]);
  }
  const std::span<const Eigen::Vector3d> positions(chute_);
  scratch_.clear();
  const Eigen::Vector3d cell((options_.x_range_m[1] - options_.x_range_m[0]) / options_.x_cells,
                             (options_.y_range_m[1] - options_.y_range_m[0]) / options_.y_cells,
                             (options_.z_range_m[1] - options_.z_range_m[0]) / options_.z_cells);
  auto add = [&](const Eigen::Vector3d& p) {
    const int c = CellIndex(p);
    if (c >= 0) scratch_.push_back(c);
  };
  add(positions[0]);
  for (std::size_t i = 1; i < positions.size(); ++i) {
    // Sample the segment at a quarter of the smallest cell so no crossed cell is skipped
    // (except where a segment only clips a cell corner).
    const Eigen::Vector3d d = positions[i] - positions[i - 1];
    const double steps = (d.cwiseAbs().cwiseQuotient(cell)).maxCoeff() * 4.0;
    const int n = std::clamp(static_cast<int>(std::ceil(steps)), 1, 10000);
    for (int k = 1; k <= n; ++k) add(positions[i - 1] + d * (static_cast<double>(k) / n));
  }
  std::sort(scratch_.begin(), scratch_.end());
  scratch_.erase(std::unique(scratch_.begin(), scratch_.end()), scratch_.end());
  for (int c : scratch_) ++density_[c];
  ++tracks_;
  // Volume of each track point's sphere, slice by slice over the cells of its column (the DEM's
  // solid volume, core/columns.h).
  const double r = 0.5 * options_.particle_diameter_m;
  const double y0 = options_.y_range_m[0];
  const double dy = cell.y();
  for (std::size_t i = 0; i < positions.size(); ++i) {
    const Eigen::Vector3d& p = positions[i];
    Eigen::Vector3d in_column = p;
    in_column.y() = std::clamp(p.y(), y0 + 0.5 * dy, options_.y_range_m[1] - 0.5 * dy);
    const int c = CellIndex(in_column);
    if (c < 0 || p.y() + r < y0 || p.y() - r > options_.y_range_m[1]) continue;
    const int column = c - c % options_.y_cells;
    AddSphereSlices(p.y(), r, y0, dy, options_.y_cells, &volume_[column], 1);
    if (by_cameras && cameras[i] < options_.top_min_cameras) continue;
    if (!points_.empty() && p.y() >= y0 && p.y() < options_.y_range_m[1]) {
      points_[column / options_.y_cells].emplace_back(static_cast<float>(p.y()),
                                                      static_cast<std::int32_t>(tracks_));
    }
  }
}

namespace {

// kTopCentres on one column's points: the fixed point of h = mean of the heights within
// `window` of h, plus `step`, iterated (at most 100 times) from the column's upper tenth, clear
// of a slow tracer deep in the column; NaN if the window ends with fewer than `min_tracks`
// tracks in it.
double TopCentresHeight(std::vector<std::pair<float, std::int32_t>> points, double window,
                        double step, int min_tracks) {
  if (points.empty()) return std::numeric_limits<double>::quiet_NaN();
  std::sort(points.begin(), points.end());
  std::vector<double> sum(points.size() + 1, 0.0);
  for (std::size_t i = 0; i < points.size(); ++i) sum[i + 1] = sum[i] + points[i].first;
  auto at = [&](double y) {
    return static_cast<std::size_t>(
        std::lower_bound(points.begin(), points.end(), std::make_pair(static_cast<float>(y), -1)) -
        points.begin());
  };
  double h = points[points.size() * 9 / 10].first;
  std::size_t lo = 0, hi = 0;
  for (int iteration = 0; iteration < 100; ++iteration) {
    lo = at(h - window);
    hi = at(h + window);
    if (hi == lo) return std::numeric_limits<double>::quiet_NaN();
    const double next = (sum[hi] - sum[lo]) / static_cast<double>(hi - lo) + step;
    const bool settled = std::abs(next - h) < 1e-9;
    h = next;
    if (settled) break;
  }
  std::vector<std::int32_t> tracks;
  for (std::size_t i = lo; i < hi; ++i) tracks.push_back(points[i].second);
  std::sort(tracks.begin(), tracks.end());
  const auto distinct = std::unique(tracks.begin(), tracks.end()) - tracks.begin();
  return distinct >= min_tracks ? h : std::numeric_limits<double>::quiet_NaN();
}

}  // namespace

BedHeightMap TrackDensity::Compute() const {
  const auto& o = options_;
  BedHeightMap map;
  map.options = o;
  map.tracks = tracks_;
  map.density = density_;
  auto centres = [](const std::array<double, 2>& r, int n) {
    std::vector<double> c(n);
    for (int i = 0; i < n; ++i) c[i] = r[0] + (i + 0.5) * (r[1] - r[0]) / n;
    return c;
  };
  map.z = centres(o.z_range_m, o.z_cells);
  map.x = centres(o.x_range_m, o.x_cells);
  map.y = centres(o.y_range_m, o.y_cells);
  const std::size_t nz = o.z_cells, nx = o.x_cells, ny = o.y_cells;
  const double nan = std::numeric_limits<double>::quiet_NaN();
  map.raw_height.assign(nz * nx, nan);
  map.height.assign(nz * nx, nan);
  map.valid.assign(nz * nx, 0);
  for (std::size_t iz = 0; iz < nz; ++iz) {
    for (std::size_t ix = 0; ix < nx; ++ix) {
      if (o.estimator == HeightEstimator::kTopCentres) {
        const double d = o.particle_diameter_m;
        const double h = TopCentresHeight(points_[iz * nx + ix], o.top_window_d * d,
                                          o.surface_step_d * d, o.min_tracks_per_column);
        if (std::isfinite(h)) {
          map.raw_height[iz * nx + ix] = h;
          map.valid[iz * nx + ix] = 1;
        }
        continue;
      }
      const std::int32_t* col = &density_[(iz * nx + ix) * ny];
      // The highest cell of maximum density: ties go up, towards the free surface.
      std::size_t best = 0;
      for (std::size_t iy = 1; iy < ny; ++iy) {
        if (col[iy] >= col[best]) best = iy;
      }
      if (col[best] < o.min_tracks_per_column) continue;
      double h = map.y[best];
      if (o.estimator == HeightEstimator::kSolidFraction) {
        // Crossed by track segments but holding no track point: no height.
        const double dy = (o.y_range_m[1] - o.y_range_m[0]) / o.y_cells;
        if (!HalfMaximumHeight(&volume_[(iz * nx + ix) * ny], o.y_cells, 1, o.y_range_m[0], dy,
                               &h)) {
          continue;
        }
      }
      if (o.estimator == HeightEstimator::kHalfMaxEdge) {
        const double half = 0.5 * col[best];
        const double dy = (o.y_range_m[1] - o.y_range_m[0]) / o.y_cells;
        std::size_t k = best;
        while (k + 1 < ny && col[k + 1] > half) ++k;
        // Linear between the centres of cell k (above half) and k + 1 (at or below half); the
        // density of a cell is taken at its centre.
        const double upper = k + 1 < ny ? col[k + 1] : 0.0;
        h = map.y[k] + dy * (col[k] - half) / (col[k] - upper);
      }
      map.raw_height[iz * nx + ix] = h;
      map.valid[iz * nx + ix] = 1;
    }
  }
  // Gaussian along z over valid cells only (normalised convolution), truncated at 3 sigma.
  const double dz = (o.z_range_m[1] - o.z_range_m[0]) / o.z_cells;
  const double sigma_cells = o.smoothing_sigma_m / dz;
  const int reach = static_cast<int>(std::ceil(3.0 * sigma_cells));
  for (std::size_t ix = 0; ix < nx; ++ix) {
    for (std::size_t iz = 0; iz < nz; ++iz) {
      if (!map.valid[iz * nx + ix]) continue;
      if (sigma_cells <= 0) {
        map.height[iz * nx + ix] = map.raw_height[iz * nx + ix];
        continue;
      }
      double sum = 0, weight = 0;
      for (int k = -reach; k <= reach; ++k) {
        const long j = static_cast<long>(iz) + k;
        if (j < 0 || j >= static_cast<long>(nz) || !map.valid[j * nx + ix]) continue;
        const double w = std::exp(-0.5 * k * k / (sigma_cells * sigma_cells));
        sum += w * map.raw_height[j * nx + ix];
        weight += w;
      }
      map.height[iz * nx + ix] = sum / weight;
    }
  }
  // A column without a height between two with one in its z row, at most max_fill_gap_m apart,
  // takes their linear interpolation across x (valid = 2): on a surface that slopes across the
  // chute, a band averaged over only its valid columns leans toward them.
  for (std::size_t iz = 0; iz < nz && o.max_fill_gap_m > 0; ++iz) {
    std::size_t left = nx;
    for (std::size_t ix = 0; ix < nx; ++ix) {
      if (map.valid[iz * nx + ix] != 1) continue;
      if (left < nx && ix > left + 1 && map.x[ix] - map.x[left] <= o.max_fill_gap_m + 1e-12) {
        const double h0 = map.height[iz * nx + left], h1 = map.height[iz * nx + ix];
        for (std::size_t k = left + 1; k < ix; ++k) {
          const double t = (map.x[k] - map.x[left]) / (map.x[ix] - map.x[left]);
          map.height[iz * nx + k] = h0 + t * (h1 - h0);
          map.valid[iz * nx + k] = 2;
        }
      }
      left = ix;
    }
  }
  const std::vector<std::size_t> band = BandColumns(map.x, o.band_centre_m, o.band_width_m);
  map.profile.assign(nz, nan);
  map.profile_valid.assign(nz, 0);
  for (std::size_t iz = 0; iz < nz; ++iz) {
    double sum = 0;
    int count = 0;
    for (std::size_t ix : band) {
      if (!map.valid[iz * nx + ix]) continue;
      sum += map.height[iz * nx + ix];
      ++count;
    }
    if (count > 0) {
      map.profile[iz] = sum / count;
      map.profile_valid[iz] = 1;
    }
  }
  return map;
}

void ReadBedHeightOptions(const ConfigNode& node, BedHeightOptions* o) {
  auto range = [&](const char* key, std::array<double, 2>* r) {
    std::vector<double> v{(*r)[0], (*r)[1]};
    node.Get(key, &v);
    if (v.size() != 2) node.Fail(key, "must be a list of two numbers [min, max]");
    *r = {v[0], v[1]};
  };
  range("z_range_m", &o->z_range_m);
  node.Get("z_cells", &o->z_cells);
  range("x_range_m", &o->x_range_m);
  node.Get("x_cells", &o->x_cells);
  range("y_range_m", &o->y_range_m);
  node.Get("y_cells", &o->y_cells);
  node.Get("smoothing_sigma_m", &o->smoothing_sigma_m);
  node.Get("band_centre_m", &o->band_centre_m);
  node.Get("band_width_m", &o->band_width_m);
  node.Get("max_fill_gap_m", &o->max_fill_gap_m);
  node.Get("min_tracks_per_column", &o->min_tracks_per_column);
  node.Get("particle_diameter_m", &o->particle_diameter_m);
  node.Get("top_window_d", &o->top_window_d);
  node.Get("surface_step_d", &o->surface_step_d);
  node.Get("top_min_cameras", &o->top_min_cameras);
  node.GetEnum("estimator", &o->estimator, kHeightEstimatorNames);
  // world_to_chute is the key's older name, still read.
  const ConfigNode frame =
      node.Child(node.Has("world_to_chute") ? "world_to_chute" : "chute_from_world");
  const char* names[3] = {"x", "y", "z"};
  for (int k = 0; k < 3; ++k) {
    const char* axis_names[3] = {"X", "Y", "Z"};
    std::string signed_axis = o->chute_from_world.sign[k] < 0 ? "-" : "";
    signed_axis += axis_names[o->chute_from_world.axis[k]];
    frame.Get(names[k], &signed_axis);
    std::string axis = signed_axis;
    double sign = 1;
    if (!axis.empty() && (axis[0] == '-' || axis[0] == '+')) {
      sign = axis[0] == '-' ? -1 : 1;
      axis = axis.substr(1);
    }
    if (axis != "X" && axis != "Y" && axis != "Z") {
      frame.Fail(names[k], "'" + signed_axis + "': must be X, Y or Z, optionally signed (-Y)");
    }
    o->chute_from_world.axis[k] = axis[0] - 'X';
    o->chute_from_world.sign[k] = sign;
  }
  frame.Get("offset_m", &o->chute_from_world.offset_m);
  std::string why;
  if (!o->IsValid(&why)) {
    const std::size_t space = why.find(' ');
    node.Fail(why.substr(0, space), why.substr(space + 1));
  }
}

void WriteBedHeight(const BedHeightMap& map, const std::string& h5_path,
                    const std::string& csv_path, const Provenance& provenance) {
  AtomicFile target(h5_path);
  H5File file = H5File::Create(target.temp_path());
  WriteProvenance(file, provenance);
  const std::uint64_t nz = map.z.size(), nx = map.x.size(), ny = map.y.size();
  file.Write("z", map.z);
  file.Write("x", map.x);
  file.Write("y", map.y);
  file.Write("height", map.height, {nz, nx});
  file.Write("raw_height", map.raw_height, {nz, nx});
  file.Write("valid", map.valid, {nz, nx});
  file.Write("density", map.density, {nz, nx, ny});
  file.Write("profile", map.profile, {nz});
  file.Write("profile_valid", map.profile_valid, {nz});
  for (const char* name : {"height", "raw_height", "valid"}) {
    file.AttachScale(name, 0, "z");
    file.AttachScale(name, 1, "x");
  }
  file.AttachScale("density", 0, "z");
  file.AttachScale("density", 1, "x");
  file.AttachScale("density", 2, "y");
  file.AttachScale("profile", 0, "z");
  file.AttachScale("profile_valid", 0, "z");
  file.SetAttribute("/", "band_centre_m", map.options.band_centre_m);
  file.SetAttribute("/", "band_width_m", map.options.band_width_m);
  file.SetAttribute("/", "smoothing_sigma_m", map.options.smoothing_sigma_m);
  file.SetAttribute("/", "estimator",
                    std::string(EnumToString(kHeightEstimatorNames, map.options.estimator)));
  if (map.options.estimator == HeightEstimator::kTopCentres) {
    file.SetAttribute("/", "top_window_d", map.options.top_window_d);
    file.SetAttribute("/", "surface_step_d", map.options.surface_step_d);
    file.SetAttribute("/", "top_min_cameras",
                      static_cast<std::int64_t>(map.options.top_min_cameras));
  }
  file.SetAttribute("/", "track_count", map.tracks);
  file.Close();
  target.Commit();
  if (!csv_path.empty()) {  // after the product is complete
    std::vector<std::vector<double>> rows;
    for (std::size_t i = 0; i < map.z.size(); ++i) {
      if (map.profile_valid[i]) rows.push_back({map.z[i], map.profile[i]});
    }
    WriteCsv(csv_path, {"z", "height"}, rows);
  }
}

BedHeightMap BedHeightOfTracks(const BedHeightOptions& options, std::span<const double> x,
                               std::span<const double> y, std::span<const double> z,
                               std::span<const std::pair<std::size_t, std::size_t>> ranges,
                               std::span<const std::int32_t> cameras) {
  TrackDensity density(options);
  std::vector<Eigen::Vector3d> positions;
  for (const auto& [begin, end] : ranges) {
    positions.clear();
    for (std::size_t i = begin; i < end; ++i) positions.emplace_back(x[i], y[i], z[i]);
    density.AddTrack(positions, cameras.empty() ? cameras : cameras.subspan(begin, end - begin));
  }
  return density.Compute();
}

}  // namespace chutelab::ptv
