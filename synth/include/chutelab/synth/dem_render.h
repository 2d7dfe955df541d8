// DEM runs as the lab's cameras record them (`chutelab render dem`): the pieces that turn a DEM
// run file (DESIGN.md: snapshots/NNNNNN/{position, velocity, radius, id}, tracers/, fields/)
// into PIV image pairs of the bed surface and 3-camera tracer sequences, with their truth.
//
//   const dem::RunInfo run = dem::ReadRunInfo(file);
//   std::vector<Sphere> beads = SpheresOf(dem::ReadSnapshot(file, run.snapshots[k].name));
//   ChuteFromImage map = FitChuteFromImage(piv_camera, surface_y_m);
//   PivPair pair = RenderPivPair(renderer, beads, dt_s, 2 * k);
//   SurfaceTruth truth(piv_camera.image_size, {16, 16});  truth.Add(pair, dt_s);
//
// PIV pairs are made from one snapshot at the pair's midpoint: image A shows every bead at
// p - v dt/2, image B at p + v dt/2 (the snapshot velocities). The true DEM path differs from
// that straight line by at most |a| dt^2 / 8 at either frame, a the bead's acceleration
// (collisions included); `chutelab render dem` reports that deviation measured on the DEM's
// tracer samples when they are written at a rate finer than dt.
#pragma once

#include <Eigen/Core>
#include <opencv2/core.hpp>

#include <cstdint>
#include <span>
#include <string>
#include <vector>

#include "chutelab/dem/run_file.h"
#include "chutelab/synth/camera.h"
#include "chutelab/synth/scene_renderer.h"

namespace chutelab::synth {

// All particles of a DEM snapshot (dem::ReadSnapshot) as spheres, tracer flags unset.
std::vector<Sphere> SpheresOf(const dem::Snapshot& snapshot);

// The affine map from image coordinates (x_px, y_px; origin at the centre of the top-left pixel,
// x right, y down) to chute (z, x) in metres on the plane y = surface_y_m:
//   z = a x_px + b y_px + c,  x = d x_px + e y_px + f
// fitted by least squares to the exact back-projection of a pixel grid. Exact for an
// undistorted camera looking along -y; `rms_m` says how far from affine the view is.
struct ChuteFromImage {
  Eigen::Vector3d z_row = Eigen::Vector3d::Zero();  // (a, b, c)
  Eigen::Vector3d x_row = Eigen::Vector3d::Zero();  // (d, e, f)
  double px_per_m = 0;                              // 1 / sqrt(|ae - bd|)
  double surface_y_m = 0;
  double rms_m = 0;  // residual of the affine fit over the image
  // Chute (z, x) displacement (m) of an image displacement (px).
  Eigen::Vector2d ChuteDisplacement(double dx_px, double dy_px) const;
};
ChuteFromImage FitChuteFromImage(const PinholeCamera& camera, double surface_y_m);

// Where a ray through `pixel` meets the plane y = y_m (chute frame).
Eigen::Vector3d BackProjectToPlaneY(const PinholeCamera& camera, const Eigen::Vector2d& pixel,
                                    double y_m);

struct PivPairParticle {
  std::int64_t id = 0;
  Eigen::Vector2d pixel_a = Eigen::Vector2d::Zero();   // projected centre in image A
  Eigen::Vector2d pixel_b = Eigen::Vector2d::Zero();   // and in image B
  Eigen::Vector3d velocity = Eigen::Vector3d::Zero();  // m/s, chute frame
  int visible_pixels = 0;                              // fewer of the two frames
};

struct PivPair {
  cv::Mat a, b;
  std::vector<PivPairParticle> visible;  // beads seen in both frames
};

// Renders a pair centred on the snapshot `beads` (see the header comment); frame noise seeds
// are `noise_seed` and `noise_seed + 1`.
PivPair RenderPivPair(const SceneRenderer& renderer, std::span<const Sphere> beads, double dt_s,
                      std::uint64_t noise_seed);

// The PIV grid: square windows of `window_px`, centres at (window_px - 1) / 2 + k step_px, as
// the last pass of `chutelab piv` places them (16 px without overlap in the paper's scheme).
struct SurfaceGridOptions {
  int window_px = 16;
  int step_px = 16;
};

struct SurfaceTruthNode {
  double x_px = 0, y_px = 0;  // window centre
  double u_px = 0, v_px = 0;  // mean image displacement per pair of the visible beads
  Eigen::Vector3d velocity = Eigen::Vector3d::Zero();  // mean DEM velocity of those beads, m/s
  double weight = 0;       // visible pixels summed over the beads and pairs
  std::int64_t beads = 0;  // bead sightings (a bead seen in n pairs counts n times)
};

// Accumulates, per PIV window, the displacement of the beads actually visible there: each bead
// counts in the window holding its midpoint pixel, weighted by its visible pixels.
class SurfaceTruth {
 public:
  SurfaceTruth(cv::Size image_size, SurfaceGridOptions grid);
  void Add(const PivPair& pair);
  // Per node, valid where weight > 0 (others have weight 0 and zero values).
  std::vector<SurfaceTruthNode> Nodes() const;
  int nx() const { return nx_; }
  int ny() const { return ny_; }

 private:
  SurfaceGridOptions grid_;
  int nx_ = 0, ny_ = 0;
  std::vector<double> sum_w_, sum_u_, sum_v_;
  std::vector<Eigen::Vector3d> sum_vel_;
  std::vector<std::int64_t> count_;
};

}  // namespace chutelab::synth
