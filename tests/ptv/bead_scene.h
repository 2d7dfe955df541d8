// A packed bed of 3 mm glass beads with blue tracers among them, as the paper's lab films it:
// shared by the bead tests (beads_test.cpp) and the bead benchmark (bench/ptv).
#pragma once

#include <Eigen/Core>

#include <cmath>
#include <cstdint>
#include <random>
#include <vector>

#include "chutelab/synth/scene_renderer.h"

namespace chutelab::ptv::testing {

inline constexpr double kBeadDiameter = 3e-3;

// Close-packed layers (hexagonal, ABC stacking) of 3 mm beads over |x|, |y| <= half_width_m,
// jittered; the top layer keeps `top_fill` of its sites, so its beads stand free and hide the
// layer below in part. Z up: the bed's surface normal. `top_z` receives the top layer's centre.
inline std::vector<synth::Sphere> PackedBed(double tracer_share, double top_fill,
                                            double half_width_m, int layers, std::uint32_t seed,
                                            double* top_z) {
  std::mt19937 rng(seed);
  std::uniform_real_distribution<double> unit(0, 1);
  std::normal_distribution<double> jitter(0, 0.05e-3);
  const double radius = 0.5 * kBeadDiameter;
  const double pitch = kBeadDiameter * 1.02;
  const double row_pitch = pitch * std::sqrt(3.0) / 2;
  const double layer_pitch = pitch * std::sqrt(2.0 / 3.0);
  const int sites = static_cast<int>(std::ceil(half_width_m / row_pitch)) + 1;
  std::vector<synth::Sphere> beads;
  for (int layer = 0; layer < layers; ++layer) {
    const Eigen::Vector2d shift = (layer % 3) * Eigen::Vector2d(0.5 * pitch, row_pitch / 3);
    for (int row = -sites; row <= sites; ++row) {
      for (int col = -sites; col <= sites; ++col) {
        const Eigen::Vector2d xy =
            shift +
            Eigen::Vector2d(col * pitch + (row % 2 != 0 ? 0.5 * pitch : 0), row * row_pitch);
        if (std::abs(xy.x()) > half_width_m || std::abs(xy.y()) > half_width_m) continue;
        if (layer == layers - 1 && unit(rng) > top_fill) continue;
        synth::Sphere bead;
        bead.centre = {xy.x() + jitter(rng), xy.y() + jitter(rng),
                       radius + layer * layer_pitch + jitter(rng)};
        bead.radius = radius;
        bead.tracer = unit(rng) < tracer_share;
        bead.id = static_cast<std::int64_t>(beads.size());
        beads.push_back(bead);
      }
    }
  }
  *top_z = radius + (layers - 1) * layer_pitch;
  return beads;
}

// One directional light from above plus ambient, clear beads, the paper's blue tracers, 1 %
// sensor noise, 8-bit colour.
inline synth::SceneRenderOptions LabLook() {
  synth::SceneRenderOptions look;
  look.colour = true;
  look.wall.enabled = false;
  look.light_towards = Eigen::Vector3d(0.3, -0.2, 1.0);  // from above, Z up
  look.bead_rgb = {0.7, 0.72, 0.75};                     // clear glass, a little cool
  look.tracer_rgb = {0.15, 0.3, 0.9};                    // the paper's blue beads
  look.supersample = 3;
  look.noise_sigma = 0.01;
  look.full_scale = 1.2;
  return look;
}

}  // namespace chutelab::ptv::testing
