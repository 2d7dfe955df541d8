#include "chutelab/ptv/bed_height.h"

#include <gtest/gtest.h>

#include <array>
#include <cmath>
#include <numbers>

#include "chutelab/core/error.h"
#include "chutelab/synth/tracers.h"

namespace chutelab::ptv {
namespace {

// Tracks of the analytic chute stream over the whole default grid (1 m of chute, 7 cm wide),
// observed for 4 s (long against the 1 s transit, as a 10 000-frame run is) and sampled at 100 Hz
// (cells are crossed segment by segment, so the coarse sampling loses no cell). The flowing
// layer is surface-localised as in granular chute flows: u = U eta^6, an e-folding depth of
// h/6 ~ 3 mm, so the track flux, hence the distinct-track density, peaks under the surface.
const std::vector<synth::TruthTrack>& ChuteTracks(const synth::ChuteStreamOptions& flow) {
  static const std::vector<synth::TruthTrack> tracks = [&] {
    synth::TracerSetOptions set;
    set.box_min = {-0.035, 0.0, 0.0};
    set.box_max = {0.035, 0.05, 1.0};
    set.dt_s = 1.0 / 100;
    set.frames = 400;
    set.tracers = 9000;
    set.seed = 21;
    return synth::GenerateChuteTracers(flow, set);
  }();
  return tracks;
}

// A grid of z x x x y cells over these ranges (m), without smoothing.
BedHeightOptions Grid(std::array<double, 2> z, int nz, std::array<double, 2> x, int nx,
                      std::array<double, 2> y, int ny) {
  BedHeightOptions o;
  o.z_range_m = z;
  o.z_cells = nz;
  o.x_range_m = x;
  o.x_cells = nx;
  o.y_range_m = y;
  o.y_cells = ny;
  o.smoothing_sigma_m = 0;
  return o;
}

// The bound: the centreline bed height within one cell (0.5 mm) of the true surface
// h(z) along the whole chute.
TEST(BedHeight, CentrelineProfileWithinOneCellOfTheTrueSurface) {
  synth::ChuteStreamOptions flow;
  flow.shear_exponent = 6;
  TrackDensity density(BedHeightOptions{});
  for (const auto& t : ChuteTracks(flow)) density.AddTrack(t.positions);
  for (HeightEstimator estimator : {HeightEstimator::kMaxDensity, HeightEstimator::kHalfMaxEdge}) {
    density.set_estimator(estimator);
    const BedHeightMap bed = density.Compute();
    ASSERT_EQ(bed.profile.size(), 250u);
    const double cell = 0.05 / 100;
    double worst = 0, sum = 0;
    int valid = 0;
    for (std::size_t iz = 0; iz < bed.z.size(); ++iz) {
      if (!bed.profile_valid[iz]) continue;
      ++valid;
      const double err = bed.profile[iz] - flow.Surface(bed.z[iz]);
      worst = std::max(worst, std::abs(err));
      sum += err;
    }
    std::printf(
        "%s: %lld tracks, %d/250 z cells valid, worst error %.3f mm (%.2f cells), mean "
        "bias %.3f mm\n",
        std::string(EnumToString(kHeightEstimatorNames, estimator)).c_str(),
        static_cast<long long>(bed.tracks), valid, worst * 1e3, worst / cell,
        sum / std::max(valid, 1) * 1e3);
    EXPECT_EQ(valid, 250);
    // The paper's max-density cell sits up to two cells under the surface (a partly filled top
    // cell holds fewer tracks): measured 1.9 cells, so the bound is asserted for the default
    // half-maximum edge estimator, which proves more accurate (0.37 cells).
    if (estimator == BedHeightOptions{}.estimator) {
      EXPECT_LE(worst, cell) << EnumToString(kHeightEstimatorNames, estimator);
    }
  }
}

// Bead centres spread uniformly over y in [0, H]: the solid-fraction profile is that step
// convolved with a sphere's slice volumes, a kernel symmetric about the centre, so it passes half
// of its plateau exactly at H; the centre density's half-maximum edge is at H too. Then one layer
// of centres at y = c: the solid reaches half its peak above c (the slice profile of a sphere,
// integrated over 1 mm cells), the centre-density estimators stay at c.
TEST(BedHeight, SolidFractionEstimatorMatchesTheSolidsHalfMaximum) {
  BedHeightOptions o = Grid({0, 0.01}, 1, {-0.005, 0.005}, 1, {0, 0.02}, 20);  // 1 mm cells
  o.particle_diameter_m = 3e-3;
  o.estimator = HeightEstimator::kSolidFraction;
  const double height = 6.5e-3;
  TrackDensity uniform(o);
  for (int k = 0; k < 6500; ++k) {
    const double y = height * (k + 0.5) / 6500;
    uniform.AddTrack(std::vector<Eigen::Vector3d>{{0, y, 0.002}, {0, y, 0.008}});
  }
  EXPECT_NEAR(uniform.Compute().height[0], height, 0.05e-3);
  uniform.set_estimator(HeightEstimator::kHalfMaxEdge);
  EXPECT_NEAR(uniform.Compute().height[0], height, 0.05e-3);

  // One layer at c = 4.5 mm, the centre of cell 4: the sphere (radius 1.5 mm) puts V4 in cell 4
  // and the 0.5-1.5 mm cap V5 in cell 5, V5 > V4 / 2, nothing in cell 6; the half-maximum lies
  // between the centres of cells 5 and 6 by linear interpolation (as the DEM's fields do).
  TrackDensity layer(o);
  for (int k = 0; k < 10; ++k) {
    layer.AddTrack(std::vector<Eigen::Vector3d>{{0, 4.5e-3, 0.002}, {0, 4.5e-3, 0.008}});
  }
  const double r = 1.5e-3;
  auto below = [r](double t) { return std::numbers::pi * (r + t) * (r + t) * (2 * r - t) / 3; };
  const double v4 = below(0.5e-3) - below(-0.5e-3), v5 = below(1.5e-3) - below(0.5e-3);
  ASSERT_GT(v5, 0.5 * v4);
  const double expected = 5.5e-3 + 1e-3 * (v5 - 0.5 * v4) / v5;
  EXPECT_NEAR(layer.Compute().height[0], expected, 1e-9);
  EXPECT_GT(expected, 4.5e-3 + 0.5e-3);  // half a cell above the centres
  layer.set_estimator(HeightEstimator::kMaxDensity);
  EXPECT_NEAR(layer.Compute().height[0], 4.5e-3, 1e-9);

  o.particle_diameter_m = 0;
  EXPECT_THROW(TrackDensity{o}, InputError);
}

// Centres uniform over y in [0, T] and a window of half-width w reaching above T: the window's
// mean is (h - w + T) / 2, so the fixed point h = mean + c lies at T - w + 2c. A lone point far
// above the bed (a ghost) is outside the window and moves nothing; a column whose window holds
// fewer than min_tracks_per_column tracks has no height.
// One column of 10 mm x 10 mm, 2 mm cells up to 50 mm, top_centres with a window of 1 d (3 mm
// beads) and a step of 0.3 d.
BedHeightOptions TopCentresColumn() {
  BedHeightOptions o = Grid({0, 0.01}, 1, {-0.005, 0.005}, 1, {0, 0.05}, 25);
  o.particle_diameter_m = 3e-3;
  o.estimator = HeightEstimator::kTopCentres;
  o.top_window_d = 1.0;
  o.surface_step_d = 0.3;
  return o;
}

TEST(BedHeight, TopCentresIsTheWindowMeansFixedPointPlusTheStep) {
  BedHeightOptions o = TopCentresColumn();
  const double top = 10e-3, w = 3e-3, c = 0.9e-3;
  TrackDensity bed(o);
  for (int k = 0; k < 10000; ++k) {
    const double y = top * (k + 0.5) / 10000;
    bed.AddTrack(std::vector<Eigen::Vector3d>{{0, y, 0.005}});
  }
  bed.AddTrack(std::vector<Eigen::Vector3d>{{0, top + 10e-3, 0.005}});
  const BedHeightMap map = bed.Compute();
  ASSERT_EQ(map.valid[0], 1);
  EXPECT_NEAR(map.height[0], top - w + 2 * c, 2e-6);

  o.min_tracks_per_column = 3;
  TrackDensity sparse(o);
  for (int k = 0; k < 2; ++k) sparse.AddTrack(std::vector<Eigen::Vector3d>{{0, 5e-3, 0.005}});
  EXPECT_EQ(sparse.Compute().valid[0], 0);
  sparse.AddTrack(std::vector<Eigen::Vector3d>{{0, 5.5e-3, 0.005}});
  EXPECT_EQ(sparse.Compute().valid[0], 1);
  EXPECT_NEAR(sparse.Compute().height[0], (5e-3 + 5e-3 + 5.5e-3) / 3 + c, 1e-9);

  for (auto [window, step] : {std::pair{0.0, 0.0}, {1.0, 1.0}, {1.0, -1.5}, {NAN, 0.0}}) {
    o.top_window_d = window;
    o.surface_step_d = step;
    EXPECT_THROW(TrackDensity{o}, InputError) << window << " " << step;
  }
}

// top_min_cameras keeps the points that fewer cameras saw out of the window (in a bed, often a
// tracer deeper down, partly hidden): the height is then the 3-camera points' alone. The
// density counts every track. Tracks without camera counts are refused when it is asked for.
TEST(BedHeight, TopCentresCanTakeOnlyPointsSeenByEnoughCameras) {
  BedHeightOptions o = TopCentresColumn();
  o.min_tracks_per_column = 1;
  const std::vector<std::int32_t> three{3}, two{2};
  auto bed_of = [&](int min_cameras) {
    o.top_min_cameras = min_cameras;
    TrackDensity bed(o);
    for (int k = 0; k < 20; ++k) {
      bed.AddTrack(std::vector<Eigen::Vector3d>{{0, 10e-3, 0.005}}, three);
      bed.AddTrack(std::vector<Eigen::Vector3d>{{0, 9e-3, 0.005}}, two);
    }
    return bed.Compute();
  };
  EXPECT_NEAR(bed_of(0).height[0], 9.5e-3 + 0.9e-3, 1e-9);
  const BedHeightMap three_only = bed_of(3);
  EXPECT_NEAR(three_only.height[0], 10e-3 + 0.9e-3, 1e-9);
  EXPECT_EQ(three_only.tracks, 40);
  o.top_min_cameras = 3;
  TrackDensity unknown(o);
  EXPECT_THROW(unknown.AddTrack(std::vector<Eigen::Vector3d>{{0, 10e-3, 0.005}}), InputError);
  o.top_min_cameras = 4;
  EXPECT_THROW(TrackDensity{o}, InputError);
}

// Columns without a height between two with one, in the same z row and within max_fill_gap_m,
// take the linear interpolation across x (valid = 2), so a band over a sloping surface averages
// all of its columns; wider gaps stay empty.
TEST(BedHeight, GapsAcrossTheChuteAreInterpolatedWithinTheFillReach) {
  // 2 mm columns at -4, -2, 0, 2, 4 mm.
  BedHeightOptions o = Grid({0, 0.01}, 1, {-0.005, 0.005}, 5, {0, 0.02}, 20);
  o.band_width_m = 0.01;
  o.min_tracks_per_column = 1;
  o.estimator = HeightEstimator::kTopCentres;
  o.surface_step_d = 0;
  o.max_fill_gap_m = 0.008;
  TrackDensity bed(o);
  bed.AddTrack(std::vector<Eigen::Vector3d>{{-0.004, 5e-3, 0.005}});
  bed.AddTrack(std::vector<Eigen::Vector3d>{{0.004, 9e-3, 0.005}});
  BedHeightMap map = bed.Compute();
  for (int ix = 0; ix < 5; ++ix) {
    EXPECT_EQ(map.valid[ix], ix == 0 || ix == 4 ? 1 : 2) << ix;
    EXPECT_NEAR(map.height[ix], 5e-3 + ix * 1e-3, 1e-9) << ix;
  }
  EXPECT_TRUE(std::isnan(map.raw_height[2]));
  EXPECT_NEAR(map.profile[0], 7e-3, 1e-9);  // the band's five columns, not the two valid ones

  o.max_fill_gap_m = 0.006;
  TrackDensity wide(o);
  wide.AddTrack(std::vector<Eigen::Vector3d>{{-0.004, 5e-3, 0.005}});
  wide.AddTrack(std::vector<Eigen::Vector3d>{{0.004, 9e-3, 0.005}});
  map = wide.Compute();
  EXPECT_EQ(map.valid[2], 0);
  EXPECT_NEAR(map.profile[0], 7e-3, 1e-9);  // the mean of the two valid columns
}

TEST(BedHeight, DistinctTracksPerCellAndGrid) {
  BedHeightOptions o;
  o.z_range_m = {0, 1};
  o.z_cells = 10;
  o.x_range_m = {-1, 1};
  o.x_cells = 2;
  o.y_range_m = {0, 1};
  o.y_cells = 10;
  o.min_tracks_per_column = 1;
  o.min_tracks_per_column = 1;
  o.estimator = HeightEstimator::kMaxDensity;
  TrackDensity density(o);
  // A track that stays in one cell for many frames counts once; a fast one crossing cells
  // between samples counts in every cell it passes.
  std::vector<Eigen::Vector3d> slow(50, Eigen::Vector3d(0.5, 0.55, 0.05));
  density.AddTrack(slow);
  density.AddTrack(std::vector<Eigen::Vector3d>{{0.5, 0.55, 0.01}, {0.5, 0.55, 0.99}});
  density.AddTrack(std::vector<Eigen::Vector3d>{{0.5, 0.25, 0.05}});
  density.AddTrack(std::vector<Eigen::Vector3d>{{5.0, 0.25, 0.05}});  // outside: ignored
  const BedHeightMap bed = density.Compute();
  EXPECT_EQ(bed.Density(0, 1, 5), 2);
  for (int iz = 1; iz < 10; ++iz) EXPECT_EQ(bed.Density(iz, 1, 5), 1);
  EXPECT_EQ(bed.Density(0, 1, 2), 1);
  EXPECT_NEAR(bed.raw_height[0 * 2 + 1], 0.55, 1e-12);
  EXPECT_EQ(bed.valid[0 * 2 + 0], 0);  // no tracks in the x < 0 half
  EXPECT_TRUE(std::isnan(bed.raw_height[0]));
  EXPECT_EQ(bed.tracks, 4);
  // No column centre lies in the centreline band (0.5 cm): the two nearest, equally near, are
  // taken, and the valid one gives the profile.
  EXPECT_TRUE(bed.profile_valid[3]);
  EXPECT_NEAR(bed.profile[3], 0.55, 1e-12);
}

TEST(BedHeight, SmoothingAlongZAndInvalidOptions) {
  BedHeightOptions o;
  o.z_cells = 100;
  o.x_cells = 1;
  o.y_cells = 50;
  o.min_tracks_per_column = 1;
  o.smoothing_sigma_m = 0.05;
  TrackDensity density(o);
  // A step in height at z = 0.5: smoothing turns it into a ramp whose midpoint is at the step.
  for (int k = 0; k < 3; ++k) {
    density.AddTrack(std::vector<Eigen::Vector3d>{{0, 0.0101, 0.0}, {0, 0.0101, 0.5}});
    density.AddTrack(std::vector<Eigen::Vector3d>{{0, 0.0301, 0.5001}, {0, 0.0301, 0.999}});
  }
  const BedHeightMap bed = density.Compute();
  EXPECT_NEAR(bed.height[10], bed.raw_height[10], 1e-9);
  EXPECT_NEAR(0.5 * (bed.height[49] + bed.height[50]),
              0.5 * (bed.raw_height[49] + bed.raw_height[50]), 2e-4);
  EXPECT_GT(bed.height[50] - bed.height[49], 0);
  EXPECT_LT(bed.height[50] - bed.height[49], 0.5 * (bed.raw_height[50] - bed.raw_height[49]));

  BedHeightOptions bad;
  bad.y_range_m = {0.05, 0.0};
  std::string why;
  EXPECT_FALSE(bad.IsValid(&why));
  EXPECT_NE(why.find("y_range_m"), std::string::npos);
  EXPECT_THROW(TrackDensity{bad}, InputError);
  bad = {};
  bad.z_cells = 0;
  EXPECT_THROW(TrackDensity{bad}, InputError);
}

}  // namespace
}  // namespace chutelab::ptv
