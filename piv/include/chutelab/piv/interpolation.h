// Image interpolation for window deformation, and the dense predictor field.
#pragma once

#include <opencv2/core.hpp>

#include <vector>

#include "chutelab/core/config.h"

namespace chutelab::piv {

enum class Interpolation { kBilinear, kBspline3, kBspline5, kBspline7 };
inline constexpr EnumNames<Interpolation, 4> kInterpolationNames{
    {{"bilinear", Interpolation::kBilinear},
     {"bspline3", Interpolation::kBspline3},
     {"bspline5", Interpolation::kBspline5},
     {"bspline7", Interpolation::kBspline7}}};

// An image prepared for interpolation at arbitrary points: for B-splines the interpolating
// coefficients (Unser, Aldroubi & Eden 1993, recursive prefilter with mirror boundaries), for
// bilinear the samples themselves. Points outside the image read the mirrored image.
class InterpolatedImage {
 public:
  InterpolatedImage() = default;
  // `image`: CV_32FC1.
  InterpolatedImage(const cv::Mat& image, Interpolation method);
  // The same, writing the coefficients into `storage` if it is a CV_32FC1 buffer of the image's
  // size that nobody else holds (so buffers can be reused between pairs).
  InterpolatedImage(const cv::Mat& image, Interpolation method, cv::Mat storage);
  // Hands the coefficient buffer over; the object is empty afterwards.
  cv::Mat Release() { return std::move(coefficients_); }

  Interpolation method() const { return method_; }
  int width() const { return coefficients_.cols; }
  int height() const { return coefficients_.rows; }
  float At(double x, double y) const;
  // The interpolation coefficients (B-spline) or samples (bilinear), CV_32FC1.
  const cv::Mat& coefficients() const { return coefficients_; }

 private:
  Interpolation method_ = Interpolation::kBspline3;
  cv::Mat coefficients_;  // CV_32FC1
};

// A vector field on a regular grid of nodes (x0 + i * step, y0 + j * step), interpolated
// smoothly anywhere: cubic convolution (Keys 1981, a = -0.5; interpolating, C1) in grid index
// space, continued linearly beyond the outermost nodes.
struct GridField {
  int nx = 0, ny = 0;
  double x0 = 0.0, y0 = 0.0, step = 1.0;
  std::vector<double> u, v;  // [j * nx + i]

  // Displacement at (x, y) in px.
  void At(double x, double y, double* u_out, double* v_out) const;
  // The field at every pixel of a width x height image (CV_32FC1 each).
  void Densify(int width, int height, cv::Mat* u_out, cv::Mat* v_out) const;
};

// Symmetric deformation: a_out(p) = a(p - d(p)/2), b_out(p) = b(p + d(p)/2) for every pixel p in
// rows [row0, row1) (other rows are left as they are). d = (du, dv) per pixel. Where either
// sample point falls outside the image both outputs are NaN: nothing was recorded there, and
// the correlation leaves such pixels out.
void DeformPair(const InterpolatedImage& a, const InterpolatedImage& b, const cv::Mat& du,
                const cv::Mat& dv, int row0, int row1, cv::Mat* a_out, cv::Mat* b_out);

}  // namespace chutelab::piv
