// Bed height from PTV track density (Shirsath et al. 2015): the chute volume is divided into
// cells, the number of distinct tracks crossing each cell is counted, and the height of maximum
// density is taken per (z, x) column, then smoothed along z with a Gaussian and averaged over
// width bands (the centreline band by default).
//
//   TrackDensity density(options);
//   for (const auto& track : tracks) density.AddTrack(positions_of(track));
//   BedHeightMap bed = density.Compute();
#pragma once

#include <Eigen/Core>

#include <array>
#include <cstdint>
#include <span>
#include <string>
#include <utility>
#include <vector>

#include "chutelab/core/config.h"
#include "chutelab/core/hdf5.h"

namespace chutelab::ptv {

// How a column's density profile becomes a height. kMaxDensity is the paper's: the centre of
// the densest cell. kHalfMaxEdge interpolates where the density, going up from the densest
// cell, falls to half of its maximum: the upper edge of the flowing layer, free of the
// half-cell bias of a partly filled top cell. kSolidFraction is the DEM's definition measured
// on the tracks: every track point (one per frame) spreads a sphere of particle_diameter_m over
// the cells of its column by exact slice volumes, and the height is where that profile, scanned
// from the top, first reaches half of its maximum. Tracks mark bead centres, so the two
// density estimators sit about a radius below the solid's surface; this one does not.
// kTopCentres is for cameras that see only a bed's top layers (bead recordings): that maximum
// lies in layers they do not see, so the height is instead the fixed point h = mean of the track
// points within top_window_d diameters of h, plus surface_step_d diameters. The step is the
// rig's: how far the half-solid surface lies above the centres it sees
// (bench/ptv/bed_sampling.py measures it on a render of the rig).
enum class HeightEstimator { kMaxDensity, kHalfMaxEdge, kSolidFraction, kTopCentres };
inline constexpr EnumNames<HeightEstimator, 4> kHeightEstimatorNames{
    {{"max_density", HeightEstimator::kMaxDensity},
     {"half_max_edge", HeightEstimator::kHalfMaxEdge},
     {"solid_fraction", HeightEstimator::kSolidFraction},
     {"top_centres", HeightEstimator::kTopCentres}}};

// The chute frame from the tracks' world frame: each chute axis is a signed world axis, then
// `offset_m` (chute metres) is added: chute[k] = sign[k] * world[axis[k]] + offset_m[k].
// PTV cameras calibrated on the dot plate give plate-frame tracks (X = chute x, Y = -chute z,
// Z = chute y; core/frames.h); read them with  chute_from_world: {x: X, y: Z, z: -Y}  (YAML;
// offset_m optional; the older key world_to_chute is still read).
// Default: identity (tracks already in the chute frame).
struct ChuteFromWorld {
  std::array<int, 3> axis{0, 1, 2};     // world axis (0 = X, 1 = Y, 2 = Z) of chute x, y, z
  std::array<double, 3> sign{1, 1, 1};  // +1 or -1
  Eigen::Vector3d offset_m = Eigen::Vector3d::Zero();
  Eigen::Vector3d Apply(const Eigen::Vector3d& world) const {
    return {sign[0] * world[axis[0]] + offset_m.x(), sign[1] * world[axis[1]] + offset_m.y(),
            sign[2] * world[axis[2]] + offset_m.z()};
  }
  // A permutation with signs +-1 and a finite offset.
  bool IsValid(std::string* why) const;
};

struct BedHeightOptions {
  // Track positions are mapped to the chute frame with this before binning.
  ChuteFromWorld chute_from_world;
  // Cell grid in the chute frame (m): z streamwise, x spanwise, y normal to the chute axis.
  std::array<double, 2> z_range_m{0.0, 1.0};
  int z_cells = 250;
  std::array<double, 2> x_range_m{-0.035, 0.035};
  int x_cells = 28;
  std::array<double, 2> y_range_m{0.0, 0.05};
  int y_cells = 100;
  double smoothing_sigma_m = 0.008;   // Gaussian along z; 0 = none
  double band_centre_m = 0.0;         // x of the width band averaged into the profile
  double band_width_m = 0.005;        // centreline band of 0.5 cm
  double max_fill_gap_m = 0.01;       // columns between valid ones this close: interpolated
  int min_tracks_per_column = 3;      // fewer tracks in the densest cell: no height there
  double particle_diameter_m = 3e-3;  // kSolidFraction, kTopCentres: the beads' diameter
  double top_window_d = 1;            // kTopCentres: half-width of the window, in diameters
  double surface_step_d = 0.31;       // kTopCentres: the paper rig's step (bench/RESULTS.md)
  // kTopCentres: only track points seen by at least this many cameras enter the window (0 = all;
  // in a bed a point seen by two of three cameras is often a tracer deeper down, partly hidden).
  int top_min_cameras = 0;
  HeightEstimator estimator = HeightEstimator::kHalfMaxEdge;  // measured: see bench/ptv

  bool IsValid(std::string* why) const;
};

struct BedHeightMap {
  BedHeightOptions options;
  std::vector<double> z, x, y;  // cell centres (m)
  // Distinct tracks per cell, [z][x][y] row-major.
  std::vector<std::int32_t> density;
  // Height per column from the estimator (m) [z][x]; valid[i] = 0 where the column
  // had too few tracks (height then NaN and excluded from smoothing and profiles), 2 where
  // `height` is interpolated across x (max_fill_gap_m; raw_height NaN).
  std::vector<double> raw_height;
  std::vector<double> height;  // raw_height smoothed along z
  std::vector<std::uint8_t> valid;
  // Band profile: height averaged over the columns whose centres lie in the band, per z.
  std::vector<double> profile;
  std::vector<std::uint8_t> profile_valid;
  std::int64_t tracks = 0;

  std::int32_t Density(int iz, int ix, int iy) const {
    return density[(static_cast<std::size_t>(iz) * x.size() + ix) * y.size() + iy];
  }
};

class TrackDensity {
 public:
  explicit TrackDensity(BedHeightOptions options);  // InputError if invalid
  // One track's positions (world frame, see BedHeightOptions::chute_from_world) in frame order;
  // every cell a segment passes through counts once.
  // `cameras`: per position, the cameras that saw it (needed when top_min_cameras > 0).
  void AddTrack(std::span<const Eigen::Vector3d> positions,
                std::span<const std::int32_t> cameras = {});
  BedHeightMap Compute() const;
  // The same density turned into heights by another estimator.
  void set_estimator(HeightEstimator estimator) { options_.estimator = estimator; }

 private:
  int CellIndex(const Eigen::Vector3d& p) const;  // -1 outside the grid
  BedHeightOptions options_;
  std::vector<std::int32_t> density_;
  std::vector<double> volume_;  // sphere volume of every track point, [z][x][y] (m^3)
  // Every track point's height (chute y) and track number, per [z][x] column (kTopCentres only).
  std::vector<std::vector<std::pair<float, std::int32_t>>> points_;
  std::vector<int> scratch_;
  std::vector<Eigen::Vector3d> chute_;  // the current track in the chute frame
  std::int64_t tracks_ = 0;
};

// Reads the `bedheight` section (ranges as two-element lists), recording defaults.
void ReadBedHeightOptions(const ConfigNode& node, BedHeightOptions* options);

// The bed height of tracks held as position columns with the [begin, end) range of each track
// (as TrackSet holds them) and, if known, each point's camera count: every track through one
// TrackDensity. InputError if `options` are invalid, or ask for camera counts not given.
BedHeightMap BedHeightOfTracks(const BedHeightOptions& options, std::span<const double> x,
                               std::span<const double> y, std::span<const double> z,
                               std::span<const std::pair<std::size_t, std::size_t>> ranges,
                               std::span<const std::int32_t> cameras = {});

// The bed-height product (docs/formats.md) and, if `csv_path` is not empty, the centreline
// band profile as `z,height` rows (valid z cells only).
void WriteBedHeight(const BedHeightMap& map, const std::string& h5_path,
                    const std::string& csv_path, const Provenance& provenance);

// Reads the product back: z, x, height, valid (heights that are not finite count as invalid),
// y when present; InputError naming the file and the dataset, or if no column is valid.
BedHeightMap ReadBedHeight(const H5File& file);

}  // namespace chutelab::ptv
