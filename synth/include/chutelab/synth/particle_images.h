// Synthetic PIV image pairs with exact ground truth: pixel-integrated Gaussian tracer particles
// and densely packed shaded beads (the chute's granular surface), displaced by analytic flows.
//
//   AnalyticFlow flow = AnalyticFlow::LambOseen(128, 128, /*peak_px=*/4, /*core_radius_px=*/40);
//   ParticleImageOptions options;  // 256x256, d = 2.5 px, 0.05 ppp, 8-bit
//   ImagePair pair = RenderParticlePair(options, flow);
//   Eigen::Vector2d truth = flow.Displacement(x, y);   // px per pair at the midpoint (x, y)
//
// Coordinates are image coordinates (origin at the centre of the top-left pixel, x right, y
// down). Each particle is placed at a random midpoint m and drawn at m - f(m)/2 in image A and
// m + f(m)/2 in image B, so f evaluated at a point is the exact displacement of a particle whose
// midpoint is there: the quantity a symmetric (central-difference) PIV estimator measures.
#pragma once

#include <Eigen/Core>
#include <opencv2/core.hpp>

#include <cstdint>
#include <string>
#include <vector>

#include "chutelab/core/config.h"

namespace chutelab::synth {

enum class FlowKind { kUniform, kShear, kSinusoid, kLambOseen, kTurbulent };
inline constexpr EnumNames<FlowKind, 5> kFlowKindNames{{{"uniform", FlowKind::kUniform},
                                                        {"shear", FlowKind::kShear},
                                                        {"sinusoid", FlowKind::kSinusoid},
                                                        {"lamb_oseen", FlowKind::kLambOseen},
                                                        {"turbulent", FlowKind::kTurbulent}}};

// One Fourier mode of a turbulent field's streamfunction: amplitude * cos(k . x + phase).
struct FlowMode {
  Eigen::Vector2d k = Eigen::Vector2d::Zero();  // rad/px
  double amplitude = 0.0;                       // px^2
  double phase = 0.0;
};

// A displacement field in px per pair.
struct AnalyticFlow {
  FlowKind kind = FlowKind::kUniform;
  double u_px = 0.0, v_px = 0.0;  // uniform part, added to every kind
  // kShear: u += rate * (y - y0_px)  (rate in px/px)
  double shear_rate = 0.0;
  // kSinusoid: u += amplitude * sin(2 pi y / wavelength), v += amplitude * sin(2 pi x / wavelength)
  double amplitude_px = 0.0, wavelength_px = 64.0;
  // kLambOseen: azimuthal displacement u_theta(r) = peak_px * (1 + 1/(2a)) * (r0 / r) *
  // (1 - exp(-a r^2 / r0^2)), a = 1.25643 so that its maximum, peak_px, is reached at r = r0.
  double peak_px = 0.0, core_radius_px = 40.0;
  double x0_px = 0.0, y0_px = 0.0;  // centre of the shear or vortex
  // kTurbulent: u += d psi / dy, v += -d psi / dx (divergence-free) for the streamfunction
  // psi = sum of `modes`, which Turbulent() draws with random phases from the 2-D turbulence
  // spectrum E(k) ~ k^4 / (1 + k^2 / k0^2)^3.5 (k^-3 above its peak) over k0 / 8 .. 8 k0, k0
  // set so that the field's RMS gradient (the square root of the sum of the four components'
  // mean squares) is rms_gradient while its RMS displacement magnitude is rms_px.
  double rms_px = 1.5, rms_gradient = 0.15;
  std::uint64_t turbulence_seed = 1;
  std::vector<FlowMode> modes;

  static AnalyticFlow Uniform(double u_px, double v_px);
  static AnalyticFlow Shear(double rate, double y0_px);
  static AnalyticFlow Sinusoid(double amplitude_px, double wavelength_px);
  static AnalyticFlow LambOseen(double x0_px, double y0_px, double peak_px, double core_radius_px);
  static AnalyticFlow Turbulent(double rms_px, double rms_gradient, std::uint64_t seed,
                                int mode_count = 256);

  Eigen::Vector2d Displacement(double x_px, double y_px) const;
};

enum class SheetProfile { kTopHat, kGaussian };
inline constexpr EnumNames<SheetProfile, 2> kSheetProfileNames{
    {{"top_hat", SheetProfile::kTopHat}, {"gaussian", SheetProfile::kGaussian}}};

struct ParticleImageOptions {
  int width = 256, height = 256;
  double diameter_px = 2.5;      // e^-2 diameter of the Gaussian image (d = 4 sigma)
  double density_ppp = 0.05;     // particles per pixel (in the sheet, image A)
  double peak_intensity = 0.7;   // peak of an in-focus particle, fraction of full scale
  double diameter_spread = 0.0;  // relative standard deviation of the diameter
  SheetProfile sheet = SheetProfile::kTopHat;  // intensity across the light sheet
  // Fraction of image A's particles that leave the sheet before image B (replaced in B by as
  // many new particles, so the density stays the same).
  double out_of_plane_loss = 0.0;
  double background = 0.0;  // fraction of full scale
  double noise_std = 0.0;   // Gaussian noise, as a fraction of peak_intensity
  int bit_depth = 8;        // 8, 12 (stored in 16-bit) or 16
  std::uint64_t seed = 1;

  bool IsValid(std::string* why) const;
};

struct ImagePair {
  cv::Mat a, b;  // CV_8UC1 or CV_16UC1
};

// Throws InputError if the options are invalid.
ImagePair RenderParticlePair(const ParticleImageOptions& options, const AnalyticFlow& flow);

// Densely packed spheres seen from above, lit from one side: each bead is shaded (Lambert) with a
// specular highlight; touching beads hide each other by depth. Diameters are uniform in
// [diameter_min_px, diameter_max_px]. Beads move with the flow like particles do (midpoint rule).
struct GranularSurfaceOptions {
  int width = 256, height = 256;
  double diameter_min_px = 6.0, diameter_max_px = 6.0;  // 4-20 px in the lab
  double packing_fraction = 0.80;  // projected area fraction covered by beads (before overlap)
  double ambient = 0.15, diffuse = 0.55, specular = 0.3;  // fractions of full scale
  double shininess = 30.0;                                // Phong exponent of the highlight
  Eigen::Vector3d light{0.4, -0.3, 1.0};  // direction towards the light (x right, y down, z up)
  double gap_intensity = 0.05;            // the dark interstices between beads
  double noise_std = 0.0;                 // fraction of full scale
  int supersample = 3;                    // sub-samples per pixel and axis (area integration)
  int bit_depth = 8;
  std::uint64_t seed = 1;

  bool IsValid(std::string* why) const;
};

ImagePair RenderGranularSurfacePair(const GranularSurfaceOptions& options,
                                    const AnalyticFlow& flow);

}  // namespace chutelab::synth
