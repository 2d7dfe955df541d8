// The recordings of `chutelab render`: each an options struct read from its config section
// (defaults written in place) and a function that writes the images and their exact truth into
// an output folder the caller has claimed.
//
//   AnalyticPivOptions options = AnalyticPivOptions::FromConfig(config.Root().Child("render_piv"));
//   config.CheckUnknownKeys();
//   RecordAnalyticPiv(options, "out/");
#pragma once

#include <Eigen/Core>

#include <string>
#include <vector>

#include "chutelab/core/config.h"
#include "chutelab/synth/dem_render.h"
#include "chutelab/synth/dot_plate.h"
#include "chutelab/synth/particle_images.h"
#include "chutelab/synth/rig.h"
#include "chutelab/synth/scene_renderer.h"
#include "chutelab/synth/tracers.h"

namespace chutelab::synth {

// The rig's world frame: the chute frame, or the dot plate's (core/frames.h), in which
// `chutelab calibrate` fits the cameras.
enum class WorldFrame { kChute, kPlate };
inline constexpr EnumNames<WorldFrame, 2> kWorldFrameNames{
    {{"chute", WorldFrame::kChute}, {"plate", WorldFrame::kPlate}}};
Eigen::Vector3d WorldFromChute(const Eigen::Vector3d& chute, WorldFrame world);

enum class SurfaceKind { kGranular, kParticles };
inline constexpr EnumNames<SurfaceKind, 2> kSurfaceKindNames{
    {{"granular", SurfaceKind::kGranular}, {"particles", SurfaceKind::kParticles}}};

// `render_piv`: image pairs of an analytic flow, frames frame_NNNNN.png (pair k = 2k, 2k+1) and
// truth.csv (x, y, u, v every truth_step_px).
struct AnalyticPivOptions {
  SurfaceKind kind = SurfaceKind::kGranular;
  int pairs = 4;
  double truth_step_px = 8;
  AnalyticFlow flow;  // default: 3 px per pair downstream, 0.5 across, a gentle shear
  ParticleImageOptions particles;
  GranularSurfaceOptions granular;
  int seed = 1;  // pair k uses seed + k
  AnalyticPivOptions();
  static AnalyticPivOptions FromConfig(const ConfigNode& node);
};
void RecordAnalyticPiv(const AnalyticPivOptions& options, const std::string& out);

// `render_tracers`: a chute-like stream seen by every camera of a rig.
struct TracerRecordingOptions {
  ChuteStreamOptions flow;
  TracerSetOptions set;
  TracerImageOptions image;
  WorldFrame world = WorldFrame::kChute;
  static TracerRecordingOptions FromConfig(const ConfigNode& node);
};
void RecordTracers(const TracerRecordingOptions& options, const std::vector<RigCamera>& rig,
                   const std::string& out);

// Reads sigma_px, peak, background, noise_std, bit_depth of an `image` section.
void ReadTracerImageOptions(const ConfigNode& node, TracerImageOptions* image);

// One tracer sequence for every camera of a rig: <out>/<camera>/NNNNN.png and
// <out>/<camera>_truth_pixels.csv (frame, id, x, y, visible). Frame f's noise seed is
// f * 7919 + camera index.
void WriteTracerSequence(const std::vector<RigCamera>& rig, const std::vector<FrameTruth>& frames,
                         const TracerImageOptions& image, const std::string& out);

// `render_plates`: dot plates at several heights for every camera, truth_dots.csv, plate.yaml
// (as `chutelab calibrate --plate` reads it) and heights.txt.
struct PlateRecordingOptions {
  DotPlateGeometry plate;
  std::vector<double> heights_m = {0.0, 0.01, 0.02, 0.03};
  DotPlateRender render;
  static PlateRecordingOptions FromConfig(const ConfigNode& node);
};
void RecordPlates(const PlateRecordingOptions& options, const std::vector<RigCamera>& rig,
                  const std::string& out);
// The plate description (docs/formats.md), written with yaml-cpp.
void WritePlateYaml(const DotPlateGeometry& plate, const std::string& path);

// `render_dem`: a DEM run as the lab records it (see dem_render.h).
struct DemPivRecordingOptions {
  bool enabled = true;
  int pairs = 24;
  double dt_s = 2e-3;
  double first_time_s = -1;  // < 0: the last `pairs` snapshots
  double surface_y_m = -1;   // < 0: median DEM bed height near the centreline
  SurfaceGridOptions grid;
  SceneRenderOptions render;
  std::string rig;   // optional: its first camera replaces the default one
  RigCamera camera;  // default: 1 m above the centreline at z = 0, looking down, 640 x 160 px
  DemPivRecordingOptions();
};
struct DemPtvRecordingOptions {
  bool enabled = true;
  std::string rig;  // required when enabled
  WorldFrame world = WorldFrame::kPlate;
  double plate_z_m = 0;  // chute z of the plate frame's origin: the station the cameras watch
  int frames = 300;
  double first_time_s = -1;  // < 0: the last `frames` tracer frames
  double margin_px = 3;      // in_volume: seen by every camera this far inside the image
  TracerImageOptions image;
};
// Every bead as the paper's lab films it: the frames of dem.run.view rendered by the PTV cameras
// as shaded spheres in colour, tracers in their own colour (SceneRenderer, colour on).
struct DemBeadRecordingOptions {
  bool enabled = false;  // needs a run with views/ (dem.run.view)
  std::string rig;       // required when enabled: the PTV cameras
  WorldFrame world = WorldFrame::kPlate;
  double plate_z_m = 0;  // as in DemPtvRecordingOptions
  int frames = 200;      // the first `frames` view frames
  // Which beads are the coloured ones: 0 = the run's tracers (tracers/); else every
  // round(1 / tracer_fraction)-th id, the DEM's own rule (tracers move as the bulk does, so the
  // choice is the render's: a run made with few tracers can be filmed with more).
  double tracer_fraction = 0;
  SceneRenderOptions render;  // light_towards and the wall in the chute frame
  DemBeadRecordingOptions();
};
struct DemRecordingOptions {
  DemPivRecordingOptions piv;
  DemPtvRecordingOptions ptv;
  DemBeadRecordingOptions beads;
  static DemRecordingOptions FromConfig(const ConfigNode& node);
};
// Writes <out>/piv, <out>/ptv and <out>/beads from the run file `run_path`; returns a line per
// part for the log.
std::vector<std::string> RecordDem(const DemRecordingOptions& options, const std::string& run_path,
                                   const std::string& out);

}  // namespace chutelab::synth
