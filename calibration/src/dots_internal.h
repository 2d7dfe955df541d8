// Dot-centre helpers shared by the plate detector (dots.cpp) and the model-guided target
// detector (target.cpp); not part of the API.
#pragma once

#include <Eigen/Core>
#include <opencv2/core.hpp>

namespace chutelab::calibration::internal {

struct Window {
  int x0, y0, x1, y1;  // inclusive-exclusive
};
Window Clamp(const Window& w, const cv::Mat& image);

// Median of a CV_32F image in an annulus (radii in px) around `centre`: the local background.
double LocalBackground(const cv::Mat& contrast, const Eigen::Vector2d& centre, double inner,
                       double outer);

// Intensity-weighted centroid of (contrast - background) inside the ellipse `shape` (moment
// covariance, grown by `margin` px).
Eigen::Vector2d Centroid(const cv::Mat& contrast, Eigen::Vector2d centre,
                         const Eigen::Matrix2d& shape, double margin, double background);

// Least-squares fit of an elliptical Gaussian plus background to a CV_32F image around `start`
// (shape: the dot's second-moment covariance); returns `start` if the fit wanders off.
Eigen::Vector2d GaussianCentre(const cv::Mat& contrast, const Eigen::Vector2d& start,
                               const Eigen::Matrix2d& shape, double margin, double background,
                               double peak);

}  // namespace chutelab::calibration::internal
