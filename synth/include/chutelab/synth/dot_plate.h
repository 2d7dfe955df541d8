// Synthetic dot-plate images with the exact image position of every dot: a plate of circular
// dots in a world plane Z = const, seen by a PinholeCamera (oblique view, lens distortion),
// with defocus blur, noise, vignetting, uneven illumination, dust and reflections.
//
// Each dot is rendered as the exact projection of its circle (a dense boundary polygon through
// the distorted camera) with 16x16 supersampled area coverage, so the rendered image is known
// to well below 0.01 px.
#pragma once

#include <Eigen/Core>
#include <opencv2/core.hpp>

#include <vector>

#include "chutelab/synth/camera.h"

namespace chutelab::synth {

struct DotPlateMarker {
  int row = 0, col = 0;
  double diameter_m = 0;
};

// Dot (row, col) at world (origin + pitch (col, row), z): X along columns, Y along rows.
struct DotPlateGeometry {
  int rows = 21, cols = 21;
  double pitch_m = 0.005;
  double dot_diameter_m = 0.0012;
  Eigen::Vector2d origin = {-0.05, -0.05};  // world X, Y of dot (0, 0), metres
  std::vector<DotPlateMarker> markers = {{10, 10, 0.0024}, {10, 12, 0.0024}};
  Eigen::Vector3d World(int row, int col, double z_m) const;
  double DiameterOf(int row, int col) const;
};

struct DotPlateRender {
  bool dark_dots = true;       // dark dots on a bright plate
  double plate_level = 0.75;   // plate brightness, fraction of full scale
  double dot_level = 0.15;     // dot brightness, fraction of full scale
  double blur_sigma_px = 0.8;  // defocus (Gaussian)
  double noise = 0.0;          // Gaussian noise sigma, fraction of full scale
  double vignetting = 0.0;     // brightness falls by this fraction at the image corners
  double gradient = 0.0;       // extra left-to-right illumination change, fraction
  int dust_specks = 0;         // small irregular dark specks between dots
  int reflections = 0;         // bright elongated streaks
  int bit_depth = 8;           // 8 or 16
  unsigned seed = 1;
};

struct RenderedDot {
  int row = 0, col = 0;
  Eigen::Vector3d world = Eigen::Vector3d::Zero();
  Eigen::Vector2d image = Eigen::Vector2d::Zero();     // exact projection of the dot centre
  Eigen::Vector2d centroid = Eigen::Vector2d::Zero();  // area centroid of the imaged dot
  bool marker = false;
  bool visible = false;  // wholly inside the image, 3 px from the border
};

struct DotPlateImage {
  cv::Mat image;  // CV_8UC1 or CV_16UC1
  std::vector<RenderedDot> dots;
};

DotPlateImage RenderDotPlate(const PinholeCamera& camera, const DotPlateGeometry& plate, double z_m,
                             const DotPlateRender& render = {});

}  // namespace chutelab::synth
