// Synthetic 3D-PTV data with exact truth: analytic 3-D tracer trajectories (a sheared chute-like
// stream with a sideways drift under a free surface h(z), and a Lamb-Oseen vortex) and their
// images in synth::PinholeCamera rigs (pixel-integrated Gaussian spots, overlapping images,
// occlusion of farther tracers by nearer ones, background and noise).
//
//   TracerSetOptions set;  set.box_min = ...; set.tracers = 300; set.frames = 20;
//   std::vector<TruthTrack> truth = GenerateChuteTracers(ChuteStreamOptions{}, set);
//   FrameTruth now = TruthAtFrame(truth, 5);
//   RenderedFrame image = RenderTracerFrame(rig[0], now.positions, now.ids, TracerImageOptions{});
#pragma once

#include <Eigen/Core>
#include <opencv2/core.hpp>

#include <cstdint>
#include <span>
#include <vector>

#include "chutelab/synth/camera.h"

namespace chutelab::synth {

// Streamwise velocity u_z = U eta^n in a layer between the semicircular chute bottom
// y_b(x) = R - sqrt(R^2 - x^2) and the free surface h(z) = h0 + s z + A sin(2 pi z / L);
// eta in (0, 1] is the relative height in the layer, constant along a path, so tracers follow
// the surface profile. Sideways drift at w (m/s) across the chute.
struct ChuteStreamOptions {
  double radius_m = 0.035;
  double surface_height_m = 0.02;  // h0, at z = 0
  double surface_slope = -0.01;    // s, dh/dz
  double surface_amplitude_m = 0.002;
  double surface_wavelength_m = 0.25;
  double surface_speed_m_s = 1.0;  // U
  double shear_exponent = 1.0;     // n
  double drift_m_s = 0.03;         // w

  double Bottom(double x_m) const;
  double Surface(double z_m) const;
  // Position at time t of the tracer that was at (x0, eta, z0) at t = 0.
  Eigen::Vector3d Position(double x0_m, double eta, double z0_m, double t_s) const;
};

// Lamb-Oseen vortex about an axis parallel to world X through (y, z) = centre, with azimuthal
// speed peaking at `peak_speed_m_s` on r = core_radius_m, and an axial drift along X.
struct VortexOptions {
  double centre_y_m = 0.0, centre_z_m = 0.0;
  double core_radius_m = 0.008;
  double peak_speed_m_s = 0.5;
  double axial_speed_m_s = 0.05;
  double AngularSpeed(double r_m) const;  // rad/s
  Eigen::Vector3d Position(double x0_m, double r_m, double theta0, double t_s) const;
};

struct TracerSetOptions {
  Eigen::Vector3d box_min{-0.02, 0.0, -0.02};  // the measurement box (m); tracks live inside
  Eigen::Vector3d box_max{0.02, 0.03, 0.02};
  int tracers = 200;  // mean number inside the box per frame
  int frames = 20;
  double dt_s = 1.0 / 2000;
  std::uint64_t seed = 1;
};

struct TruthTrack {
  std::int64_t id = 0;
  std::int64_t first_frame = 0;
  std::vector<Eigen::Vector3d> positions;  // consecutive frames from first_frame
  std::int64_t last_frame() const {
    return first_frame + static_cast<std::int64_t>(positions.size()) - 1;
  }
};

// Tracks of tracers while they are inside the box; steady inflow, so the count per frame stays
// near `tracers`. Deterministic for a seed.
std::vector<TruthTrack> GenerateChuteTracers(const ChuteStreamOptions& flow,
                                             const TracerSetOptions& set);
std::vector<TruthTrack> GenerateVortexTracers(const VortexOptions& flow,
                                              const TracerSetOptions& set);

struct FrameTruth {
  std::vector<std::int64_t> ids;
  std::vector<Eigen::Vector3d> positions;
};
FrameTruth TruthAtFrame(std::span<const TruthTrack> tracks, std::int64_t frame);

struct TracerImageOptions {
  double sigma_px = 0.7;      // Gaussian image radius (e^-2 diameter = 4 sigma)
  double sigma_spread = 0.1;  // relative spread between tracers
  double peak = 160;          // counts at the centre of a pixel-centred image
  double peak_spread = 0.3;   // peaks uniform in peak * [1 - spread, 1]
  double background = 10;     // counts
  double noise_std = 2.0;     // counts, Gaussian
  // A tracer whose image centre lies within this of a nearer tracer's is hidden behind it.
  double occlusion_radius_px = 0.8;
  int bit_depth = 8;  // 8 or 16
  std::uint64_t seed = 7;
};

struct RenderedFrame {
  cv::Mat image;                       // CV_8UC1 or CV_16UC1, camera.image_size
  std::vector<Eigen::Vector2d> pixel;  // exact image position per tracer
  std::vector<std::uint8_t> visible;   // 1 if drawn: in front, inside the image, not occluded
};

// Tracer appearance (peak, size) follows its id, so it is the same in every frame and camera.
// `frame_seed` varies the noise.
RenderedFrame RenderTracerFrame(const PinholeCamera& camera,
                                std::span<const Eigen::Vector3d> positions,
                                std::span<const std::int64_t> ids,
                                const TracerImageOptions& options, std::uint64_t frame_seed = 0);

}  // namespace chutelab::synth
