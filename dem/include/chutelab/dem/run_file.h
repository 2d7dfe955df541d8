// The DEM run file (docs/formats.md, kind `dem_run`): its one reader and one writer. RunScene
// writes through these; `compare`, `synth`, the apps and the tests read through them.
//
//   const H5File file = H5File::OpenReadOnly("run.h5");
//   const RunInfo info = ReadRunInfo(file);        // the scene's rate and axis, the snapshots
//   const RunFields fields = ReadRunFields(file);  // averaged grids, checked
//   const Snapshot last = ReadSnapshot(file, info.snapshots.back().name);
#pragma once

#include <Eigen/Core>

#include <array>
#include <cstdint>
#include <string>
#include <utility>
#include <vector>

#include "chutelab/core/hdf5.h"

namespace chutelab::dem {

// The averaged fields (`fields/`). Cells [z][y][x], columns [z][x]; SI units.
struct RunFields {
  std::vector<double> x, y, z;  // cell centres, m
  // [z][y][x]; empty when read from a file without them.
  std::vector<double> solid_fraction, velocity_x, velocity_y, velocity_z;
  std::vector<double> surface_velocity_z, surface_velocity_x, surface_samples;  // [z][x]
  // Temporal spread over the samples (core/columns.h per sample); empty when the file has none.
  std::vector<double> surface_velocity_z_std, surface_velocity_x_std;
  std::vector<double> bed_height;  // [z][x], m; valid where bed_height_valid
  std::vector<std::uint8_t> bed_height_valid;
  std::vector<double> bed_height_std, bed_height_samples;  // empty when the file has none
  std::int64_t samples = 0;                                // averaging samples
  double average_from = 0, average_to = 0;                 // s
  std::size_t columns() const { return x.size() * z.size(); }
};

// The named double fields of `fields/`, one list for the writer and the Python module:
// CellFields [z][y][x], ColumnFields [z][x]. `Fields` is RunFields or const RunFields.
template <class Fields>
auto CellFields(Fields& f) {
  return std::array{std::pair{"solid_fraction", &f.solid_fraction},
                    std::pair{"velocity_x", &f.velocity_x}, std::pair{"velocity_y", &f.velocity_y},
                    std::pair{"velocity_z", &f.velocity_z}};
}
template <class Fields>
auto ColumnFields(Fields& f) {
  return std::array{std::pair{"surface_velocity_z", &f.surface_velocity_z},
                    std::pair{"surface_velocity_x", &f.surface_velocity_x},
                    std::pair{"surface_velocity_z_std", &f.surface_velocity_z_std},
                    std::pair{"surface_velocity_x_std", &f.surface_velocity_x_std},
                    std::pair{"bed_height", &f.bed_height},
                    std::pair{"bed_height_std", &f.bed_height_std},
                    std::pair{"bed_height_samples", &f.bed_height_samples},
                    std::pair{"surface_samples", &f.surface_samples}};
}

struct SnapshotInfo {
  std::string name;  // group under snapshots/
  double time_s = 0;
  std::int64_t particles = 0;
};

// One snapshot's particles as parallel arrays (vectors as rows of three), chute frame.
struct Snapshot {
  double time_s = 0;
  std::vector<double> position, velocity, omega;  // [n][3]: m, m/s (rotating frame), rad/s
  std::vector<double> radius;                     // m
  std::vector<std::int64_t> id;
  std::size_t size() const { return radius.size(); }
};

// Tracer states at the DEM's tracer rate, sorted by id then frame (the PTV track layout).
struct RunTracers {
  std::vector<std::int64_t> id, frame;
  std::vector<double> time_s;
  std::vector<Eigen::Vector3d> position;  // chute frame, m
};

// What the run was: from its config attribute and its snapshot list.
struct RunInfo {
  std::string config_yaml;  // the effective configuration ("" for a library run without one)
  // From config_yaml when it holds dem.rpm and dem.chute.z_axis (scene_known), else unknown.
  bool scene_known = false;
  double rpm = 0, z_axis_m = 0, radius_m = 0.035;
  std::vector<SnapshotInfo> snapshots;  // in time order
  std::vector<SnapshotInfo> views;      // frames of dem.run.view (under views/), in time order
};

// InputError naming the file (and the dataset or key) for anything missing or broken.
RunInfo ReadRunInfo(const H5File& file);
RunFields ReadRunFields(const H5File& file);
// A snapshot, or with `root` "views" a view frame (no omega: read as zeros).
Snapshot ReadSnapshot(const H5File& file, const std::string& name,
                      const std::string& root = "snapshots");
RunTracers ReadRunTracers(const H5File& file);  // empty without tracers/

// Writers of the same layout. WriteRunFields leaves out the arrays that are empty.
void WriteRunFields(H5File& file, const RunFields& fields);
// Under `root`/name (view frames: "views", without omega).
void WriteSnapshot(H5File& file, const std::string& name, const Snapshot& snapshot,
                   const std::string& root = "snapshots", bool with_omega = true);
void WriteRunTracers(H5File& file, const RunTracers& tracers);

}  // namespace chutelab::dem
