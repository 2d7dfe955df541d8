#include "chutelab/piv/interpolation.h"

#include <algorithm>
#include <array>
#include <cmath>
#include <cstring>
#include <limits>
#include <vector>

#include "chutelab/core/error.h"

namespace chutelab::piv {
namespace {

// Whole-sample mirror of index k into [0, n).
inline int Mirror(int k, int n) {
  if (n == 1) return 0;
  const int period = 2 * (n - 1);
  k = std::abs(k) % period;
  return k < n ? k : period - k;
}

// Recursive B-spline prefilter (Unser, Aldroubi & Eden 1993) with mirror boundaries
// (initialisation as in Thevenaz, Blu & Unser 2000), applied to `count` interleaved lines at
// once: element k of line l is at data[k * stride + l]. Rows are filtered with count = 1, and
// columns with count = width, so the vertical pass walks whole rows (cache-friendly, vectorised).
void PrefilterLines(float* data, int n, std::ptrdiff_t stride, int count, const double* poles,
                    int pole_count) {
  if (n == 1) return;
  double gain = 1.0;
  for (int p = 0; p < pole_count; ++p) gain *= (1.0 - poles[p]) * (1.0 - 1.0 / poles[p]);
  auto line = [&](int k) { return data + k * stride; };
  const float g = static_cast<float>(gain);
  for (int k = 0; k < n; ++k) {
    float* x = line(k);
    for (int l = 0; l < count; ++l) x[l] *= g;
  }
  std::vector<double> sum(count);
  for (int p = 0; p < pole_count; ++p) {
    const double z = poles[p];
    const float zf = static_cast<float>(z);
    // Causal initialisation: c[0] = sum_k z^k c[k] (mirror-symmetric extension), truncated where
    // z^k is negligible, exact for short lines.
    const int horizon = static_cast<int>(std::ceil(std::log(1e-9) / std::log(std::abs(z))));
    std::fill(sum.begin(), sum.end(), 0.0);
    if (horizon < n) {
      double zk = 1.0;
      for (int k = 0; k < horizon; ++k) {
        const float* x = line(k);
        for (int l = 0; l < count; ++l) sum[l] += zk * x[l];
        zk *= z;
      }
    } else {
      const double iz = 1.0 / z;
      double zn = z;
      double z2n = std::pow(z, n - 1);
      const float* first = line(0);
      const float* last = line(n - 1);
      for (int l = 0; l < count; ++l) sum[l] = first[l] + z2n * last[l];
      z2n *= z2n * iz;
      for (int k = 1; k <= n - 2; ++k) {
        const float* x = line(k);
        for (int l = 0; l < count; ++l) sum[l] += (zn + z2n) * x[l];
        zn *= z;
        z2n *= iz;
      }
      for (int l = 0; l < count; ++l) sum[l] /= (1.0 - zn * zn);
    }
    float* first = line(0);
    for (int l = 0; l < count; ++l) first[l] = static_cast<float>(sum[l]);
    for (int k = 1; k < n; ++k) {
      float* x = line(k);
      const float* prev = line(k - 1);
      for (int l = 0; l < count; ++l) x[l] += zf * prev[l];
    }
    // Anti-causal initialisation and recursion.
    const float end_scale = static_cast<float>(z / (z * z - 1.0));
    float* last = line(n - 1);
    const float* before = line(n - 2);
    for (int l = 0; l < count; ++l) last[l] = end_scale * (zf * before[l] + last[l]);
    for (int k = n - 2; k >= 0; --k) {
      float* x = line(k);
      const float* next = line(k + 1);
      for (int l = 0; l < count; ++l) x[l] = zf * (next[l] - x[l]);
    }
  }
}

cv::Mat Prefilter(const cv::Mat& image, const double* poles, int pole_count, cv::Mat out) {
  image.copyTo(out);
  const int w = out.cols, h = out.rows;
  const std::ptrdiff_t stride = static_cast<std::ptrdiff_t>(out.step1());
  // Rows in blocks of kBlock, interleaved into a buffer (a local transpose) so the recursion runs
  // over kBlock lines at once like the column pass; each line's arithmetic is the same as alone.
  constexpr int kBlock = 16;
  const int blocks = (h + kBlock - 1) / kBlock;
#pragma omp parallel
  {
    std::vector<float> buffer(static_cast<std::size_t>(w) * kBlock);
#pragma omp for schedule(static)
    for (int block = 0; block < blocks; ++block) {
      const int r0 = block * kBlock;
      const int count = std::min(kBlock, h - r0);
      for (int l = 0; l < count; ++l) {
        const float* row = out.ptr<float>(r0 + l);
        for (int k = 0; k < w; ++k) buffer[static_cast<std::size_t>(k) * count + l] = row[k];
      }
      PrefilterLines(buffer.data(), w, count, count, poles, pole_count);
      for (int l = 0; l < count; ++l) {
        float* row = out.ptr<float>(r0 + l);
        for (int k = 0; k < w; ++k) row[k] = buffer[static_cast<std::size_t>(k) * count + l];
      }
    }
  }
  // Columns in vertical strips, one strip per thread task.
  constexpr int kStrip = 64;
  const int strips = (w + kStrip - 1) / kStrip;
#pragma omp parallel for schedule(static)
  for (int s = 0; s < strips; ++s) {
    const int c0 = s * kStrip;
    PrefilterLines(out.ptr<float>(0) + c0, h, stride, std::min(kStrip, w - c0), poles, pole_count);
  }
  return out;
}

// Cubic B-spline weights for samples i-1 .. i+2, t = x - i in [0, 1).
inline void Bspline3Weights(double t, double* w) {
  const double t2 = t * t, t3 = t2 * t;
  const double s = 1.0 - t;
  w[0] = s * s * s / 6.0;
  w[1] = 2.0 / 3.0 - t2 + 0.5 * t3;
  w[2] = 1.0 / 6.0 + 0.5 * (t + t2 - t3);
  w[3] = t3 / 6.0;
}

// Quintic B-spline weights for samples i-2 .. i+3, t = x - i in [0, 1) (Thevenaz et al. 2000).
template <class T>
inline void Bspline5Weights(T t, T* weight) {
  T w = t;
  T w2 = w * w;
  weight[5] = (T(1.0) / T(120.0)) * w * w2 * w2;
  w2 -= w;
  const T w4 = w2 * w2;
  w -= T(0.5);
  const T t_ = w2 * (w2 - T(3.0));
  weight[0] = (T(1.0) / T(24.0)) * (T(1.0) / T(5.0) + w2 + w4) - weight[5];
  T t0 = (T(1.0) / T(24.0)) * (w2 * (w2 - T(5.0)) + T(46.0) / T(5.0));
  T t1 = (-T(1.0) / T(12.0)) * w * (t_ + T(4.0));
  weight[2] = t0 + t1;
  weight[3] = t0 - t1;
  t0 = (T(1.0) / T(16.0)) * (T(9.0) / T(5.0) - t_);
  t1 = (T(1.0) / T(24.0)) * w * (w4 - w2 - T(5.0));
  weight[1] = t0 + t1;
  weight[4] = t0 - t1;
}

// Septic B-spline weights for samples i-3 .. i+4, t = x - i in [0, 1): polynomials in t (rows:
// powers of t) expanded from beta7(x) = 1/7! sum_j (-1)^j C(8, j) (x + 4 - j)_+^7.
constexpr float kBspline7Polynomial[8][8] = {
    {1.f / 5040, 1.f / 42, 397.f / 1680, 151.f / 315, 397.f / 1680, 1.f / 42, 1.f / 5040, 0},
    {-1.f / 720, -7.f / 90, -49.f / 144, 0, 49.f / 144, 7.f / 90, 1.f / 720, 0},
    {1.f / 240, 1.f / 10, 1.f / 16, -1.f / 3, 1.f / 16, 1.f / 10, 1.f / 240, 0},
    {-1.f / 144, -1.f / 18, 19.f / 144, 0, -19.f / 144, 1.f / 18, 1.f / 144, 0},
    {1.f / 144, 0, -1.f / 16, 1.f / 9, -1.f / 16, 0, 1.f / 144, 0},
    {-1.f / 240, 1.f / 60, -1.f / 48, 0, 1.f / 48, -1.f / 60, 1.f / 240, 0},
    {1.f / 720, -1.f / 120, 1.f / 48, -1.f / 36, 1.f / 48, -1.f / 120, 1.f / 720, 0},
    {-1.f / 5040, 1.f / 720, -1.f / 240, 1.f / 144, -1.f / 144, 1.f / 240, -1.f / 720, 1.f / 5040}};

inline void Bspline7Weights(float t, float* weight) {
  for (int k = 0; k < 8; ++k) {
    float w = kBspline7Polynomial[7][k];
    for (int p = 6; p >= 0; --p) w = w * t + kBspline7Polynomial[p][k];
    weight[k] = w;
  }
}

// Weights for kTaps samples starting at floor(x) - (kTaps - 1) / 2, t = x - floor(x).
template <int kTaps>
inline void Weights(float t, float* w) {
  if constexpr (kTaps == 2) {
    w[0] = 1.0f - t;
    w[1] = t;
  } else if constexpr (kTaps == 4) {
    const float t2 = t * t, t3 = t2 * t, s = 1.0f - t;
    w[0] = s * s * s * (1.0f / 6.0f);
    w[1] = 2.0f / 3.0f - t2 + 0.5f * t3;
    w[2] = 1.0f / 6.0f + 0.5f * (t + t2 - t3);
    w[3] = t3 * (1.0f / 6.0f);
  } else if constexpr (kTaps == 6) {
    Bspline5Weights<float>(t, w);
  } else {
    static_assert(kTaps == 8);
    Bspline7Weights(t, w);
  }
}

template <int kTaps>
inline float Evaluate(const cv::Mat& c, double x, double y) {
  const int w = c.cols, h = c.rows;
  const double fx = std::floor(x), fy = std::floor(y);
  const int ix = static_cast<int>(fx), iy = static_cast<int>(fy);
  float wx[kTaps], wy[kTaps];
  Weights<kTaps>(static_cast<float>(x - fx), wx);
  Weights<kTaps>(static_cast<float>(y - fy), wy);
  constexpr int kBefore = (kTaps - 1) / 2;  // samples before i: 0, 1, 2
  const int x0 = ix - kBefore, y0 = iy - kBefore;
  float sum = 0.0f;
  if (x0 >= 0 && y0 >= 0 && x0 + kTaps <= w && y0 + kTaps <= h) {
    const std::size_t stride = c.step1();
    const float* base = c.ptr<float>(y0) + x0;
    for (int j = 0; j < kTaps; ++j) {
      const float* row = base + j * stride;
      float line = 0.0f;
      for (int i = 0; i < kTaps; ++i) line += wx[i] * row[i];
      sum += wy[j] * line;
    }
  } else {
    int cols[kTaps];
    for (int i = 0; i < kTaps; ++i) cols[i] = Mirror(x0 + i, w);
    for (int j = 0; j < kTaps; ++j) {
      const float* row = c.ptr<float>(Mirror(y0 + j, h));
      float line = 0.0f;
      for (int i = 0; i < kTaps; ++i) line += wx[i] * row[cols[i]];
      sum += wy[j] * line;
    }
  }
  return sum;
}

}  // namespace

InterpolatedImage::InterpolatedImage(const cv::Mat& image, Interpolation method)
    : InterpolatedImage(image, method, cv::Mat()) {}

InterpolatedImage::InterpolatedImage(const cv::Mat& image, Interpolation method, cv::Mat storage)
    : method_(method) {
  CHUTELAB_CHECK(image.type() == CV_32FC1 && !image.empty(), "float image expected");
  const bool reusable = storage.size() == image.size() && storage.type() == CV_32FC1 &&
                        storage.u != nullptr && storage.u->refcount == 1;
  if (!reusable) storage = cv::Mat();
  static constexpr double kCubicPoles[] = {-0.267949192431122706};  // sqrt(3) - 2
  static constexpr double kQuinticPoles[] = {-0.430575347099973791, -0.0430962882032647};
  static constexpr double kSepticPoles[] = {-0.535280430796438165, -0.122554615192326691,
                                            -0.00914869480960827693};
  switch (method) {
    case Interpolation::kBilinear:
      image.copyTo(storage);
      coefficients_ = storage;
      break;
    case Interpolation::kBspline3:
      coefficients_ = Prefilter(image, kCubicPoles, 1, storage);
      break;
    case Interpolation::kBspline5:
      coefficients_ = Prefilter(image, kQuinticPoles, 2, storage);
      break;
    case Interpolation::kBspline7:
      coefficients_ = Prefilter(image, kSepticPoles, 3, storage);
      break;
  }
}

float InterpolatedImage::At(double x, double y) const {
  switch (method_) {
    case Interpolation::kBilinear:
      return Evaluate<2>(coefficients_, x, y);
    case Interpolation::kBspline3:
      return Evaluate<4>(coefficients_, x, y);
    case Interpolation::kBspline5:
      return Evaluate<6>(coefficients_, x, y);
    case Interpolation::kBspline7:
      return Evaluate<8>(coefficients_, x, y);
  }
  return 0.0f;
}

namespace {

// Keys cubic convolution weights (a = -0.5) for nodes i-1 .. i+2 at fraction t.
inline void KeysWeights(double t, double* w) {
  const double t2 = t * t, t3 = t2 * t;
  w[0] = -0.5 * t3 + t2 - 0.5 * t;
  w[1] = 1.5 * t3 - 2.5 * t2 + 1.0;
  w[2] = -1.5 * t3 + 2.0 * t2 + 0.5 * t;
  w[3] = 0.5 * t3 - 0.5 * t2;
}

// Node indices and weights along one axis for coordinate `s` (in node units). Beyond the end
// nodes the field continues linearly (ghost node u[-1] = 2 u[0] - u[1]), so linear fields are
// reproduced up to the image border, where the outermost windows need them.
inline void AxisStencil(double s, int n, int* index, double* weight) {
  for (int k = 0; k < 4; ++k) {
    index[k] = 0;
    weight[k] = 0.0;
  }
  if (n == 1) {
    weight[0] = 1.0;
    return;
  }
  if (s <= 0.0 || s >= n - 1.0) {  // linear extrapolation from the two end nodes
    const bool low = s <= 0.0;
    const int i0 = low ? 0 : n - 1, i1 = low ? 1 : n - 2;
    const double t = low ? -s : s - (n - 1.0);  // distance beyond the end node
    index[0] = i0;
    weight[0] = 1.0 + t;
    index[1] = i1;
    weight[1] = -t;
    return;
  }
  const int i = std::min(static_cast<int>(std::floor(s)), n - 2);
  double w[4];
  KeysWeights(s - i, w);
  int used = 0;
  auto add = [&](int node, double value) {
    for (int k = 0; k < used; ++k) {
      if (index[k] == node) {
        weight[k] += value;
        return;
      }
    }
    index[used] = node;
    weight[used] = value;
    ++used;
  };
  for (int k = 0; k < 4; ++k) {
    const int node = i - 1 + k;
    if (node < 0) {  // ghost 2 u[0] - u[1]
      add(0, 2.0 * w[k]);
      add(1, -w[k]);
    } else if (node > n - 1) {  // ghost 2 u[n-1] - u[n-2]
      add(n - 1, 2.0 * w[k]);
      add(n - 2, -w[k]);
    } else {
      add(node, w[k]);
    }
  }
}

}  // namespace

void GridField::At(double x, double y, double* u_out, double* v_out) const {
  CHUTELAB_CHECK(nx > 0 && ny > 0, "empty grid field");
  int ix[4], iy[4];
  double wx[4], wy[4];
  AxisStencil((x - x0) / step, nx, ix, wx);
  AxisStencil((y - y0) / step, ny, iy, wy);
  double su = 0.0, sv = 0.0;
  for (int j = 0; j < 4; ++j) {
    double lu = 0.0, lv = 0.0;
    for (int i = 0; i < 4; ++i) {
      const std::size_t k = static_cast<std::size_t>(iy[j]) * nx + ix[i];
      lu += wx[i] * u[k];
      lv += wx[i] * v[k];
    }
    su += wy[j] * lu;
    sv += wy[j] * lv;
  }
  *u_out = su;
  *v_out = sv;
}

void GridField::Densify(int width, int height, cv::Mat* u_out, cv::Mat* v_out) const {
  CHUTELAB_CHECK(nx > 0 && ny > 0, "empty grid field");
  // Along x for every node row, then along y for every pixel row.
  std::vector<double> row_u(static_cast<std::size_t>(ny) * width);
  std::vector<double> row_v(row_u.size());
#pragma omp parallel for schedule(static)
  for (int c = 0; c < width; ++c) {
    int ix[4];
    double wx[4];
    AxisStencil((c - x0) / step, nx, ix, wx);
    for (int j = 0; j < ny; ++j) {
      double lu = 0.0, lv = 0.0;
      for (int i = 0; i < 4; ++i) {
        const std::size_t k = static_cast<std::size_t>(j) * nx + ix[i];
        lu += wx[i] * u[k];
        lv += wx[i] * v[k];
      }
      row_u[static_cast<std::size_t>(j) * width + c] = lu;
      row_v[static_cast<std::size_t>(j) * width + c] = lv;
    }
  }
  u_out->create(height, width, CV_32FC1);
  v_out->create(height, width, CV_32FC1);
#pragma omp parallel for schedule(static)
  for (int r = 0; r < height; ++r) {
    int iy[4];
    double wy[4];
    AxisStencil((r - y0) / step, ny, iy, wy);
    float* pu = u_out->ptr<float>(r);
    float* pv = v_out->ptr<float>(r);
    for (int c = 0; c < width; ++c) {
      double su = 0.0, sv = 0.0;
      for (int j = 0; j < 4; ++j) {
        const std::size_t k = static_cast<std::size_t>(iy[j]) * width + c;
        su += wy[j] * row_u[k];
        sv += wy[j] * row_v[k];
      }
      pu[c] = static_cast<float>(su);
      pv[c] = static_cast<float>(sv);
    }
  }
}

namespace {

// Bilinear: the generic point evaluation. Built for x86-64-v3 (AVX2, FMA) as well as the
// baseline; the loader picks what the CPU has ("arch=haswell" would test for that Intel model
// and pick the baseline on every AMD CPU).
__attribute__((target_clones("arch=x86-64-v3", "default"))) void DeformRowsBilinear(
    const cv::Mat& ca, const cv::Mat& cb, const cv::Mat& du, const cv::Mat& dv, int row0, int row1,
    cv::Mat* a_out, cv::Mat* b_out) {
  const int width = ca.cols;
  const double max_x = width - 1.0, max_y = ca.rows - 1.0;
#pragma omp parallel for schedule(static)
  for (int r = row0; r < row1; ++r) {
    const float* pu = du.ptr<float>(r);
    const float* pv = dv.ptr<float>(r);
    float* pa = a_out->ptr<float>(r);
    float* pb = b_out->ptr<float>(r);
    for (int c = 0; c < width; ++c) {
      const double hx = 0.5 * pu[c], hy = 0.5 * pv[c];
      const double ax = c - hx, ay = r - hy, bx = c + hx, by = r + hy;
      if (ax < 0 || ay < 0 || bx < 0 || by < 0 || ax > max_x || bx > max_x || ay > max_y ||
          by > max_y) {
        pa[c] = pb[c] = std::numeric_limits<float>::quiet_NaN();  // nothing recorded there
        continue;
      }
      pa[c] = Evaluate<2>(ca, ax, ay);
      pb[c] = Evaluate<2>(cb, bx, by);
    }
  }
}

// 8 floats; an unaligned load of one row of taps.
using Lanes = float __attribute__((vector_size(32)));
using Quad = float __attribute__((vector_size(16)));

// B-spline weights as polynomials in t = x - floor(x): WeightPolynomial<kTaps>::kC[p][k] is the
// coefficient of t^p in the weight of tap k (samples floor(x) - (kTaps - 1) / 2 + k), lanes
// beyond kTaps zero. Expanded from the piecewise B-spline; evaluated by Horner's rule on all
// taps at once.
template <int kTaps>
struct WeightPolynomial;
template <>
struct WeightPolynomial<4> {
  static constexpr int kDegree = 3;
  static constexpr float kC[4][8] = {{1.f / 6, 2.f / 3, 1.f / 6, 0, 0, 0, 0, 0},
                                     {-1.f / 2, 0, 1.f / 2, 0, 0, 0, 0, 0},
                                     {1.f / 2, -1, 1.f / 2, 0, 0, 0, 0, 0},
                                     {-1.f / 6, 1.f / 2, -1.f / 2, 1.f / 6, 0, 0, 0, 0}};
};
template <>
struct WeightPolynomial<6> {
  static constexpr int kDegree = 5;
  static constexpr float kC[6][8] = {
      {1.f / 120, 13.f / 60, 11.f / 20, 13.f / 60, 1.f / 120, 0, 0, 0},
      {-1.f / 24, -5.f / 12, 0, 5.f / 12, 1.f / 24, 0, 0, 0},
      {1.f / 12, 1.f / 6, -1.f / 2, 1.f / 6, 1.f / 12, 0, 0, 0},
      {-1.f / 12, 1.f / 6, 0, -1.f / 6, 1.f / 12, 0, 0, 0},
      {1.f / 24, -1.f / 6, 1.f / 4, -1.f / 6, 1.f / 24, 0, 0, 0},
      {-1.f / 120, 1.f / 24, -1.f / 12, 1.f / 12, -1.f / 24, 1.f / 120, 0, 0}};
};

template <>
struct WeightPolynomial<8> {
  static constexpr int kDegree = 7;
  static constexpr const float (&kC)[8][8] = kBspline7Polynomial;
};

// The coefficient image at pixel (c, r) shifted by the small offset (ox, oy): the fraction is
// taken from the offset alone, so no precision is lost to the pixel index. Inside the image
// each of the kTaps rows is one 8-lane load (lanes beyond kTaps weigh 0); near the border the
// indices are mirrored.
template <int kTaps>
inline float Sample(const float* coefficients, int w, int h, std::size_t stride, int c, int r,
                    float ox, float oy) {
  using P = WeightPolynomial<kTaps>;
  constexpr int kBefore = (kTaps - 1) / 2;
  const float fx = std::floor(ox), fy = std::floor(oy);
  const float tx = ox - fx, ty = oy - fy;
  Lanes wx, wy;
  std::memcpy(&wx, P::kC[P::kDegree], sizeof wx);
  wy = wx;
  for (int p = P::kDegree - 1; p >= 0; --p) {
    Lanes coefficient;
    std::memcpy(&coefficient, P::kC[p], sizeof coefficient);
    wx = wx * tx + coefficient;
    wy = wy * ty + coefficient;
  }
  const int x0 = c + static_cast<int>(fx) - kBefore, y0 = r + static_cast<int>(fy) - kBefore;
  if (x0 >= 0 && y0 >= 0 && x0 + 8 <= w && y0 + kTaps <= h) {
    const float* base = coefficients + static_cast<std::size_t>(y0) * stride + x0;
    // Two partial sums and a tree reduction keep the dependency chains short.
    Lanes even = {0, 0, 0, 0, 0, 0, 0, 0}, odd = even;
    for (int j = 0; j < kTaps; j += 2) {
      Lanes row0, row1;
      std::memcpy(&row0, base + j * stride, sizeof row0);
      std::memcpy(&row1, base + (j + 1) * stride, sizeof row1);
      even += wy[j] * row0;
      odd += wy[j + 1] * row1;
    }
    const Lanes sum = (even + odd) * wx;  // lanes beyond kTaps are 0
    const Quad quad = __builtin_shufflevector(sum, sum, 0, 1, 2, 3) +
                      __builtin_shufflevector(sum, sum, 4, 5, 6, 7);
    const Quad pair = quad + __builtin_shufflevector(quad, quad, 2, 3, 0, 1);
    return pair[0] + pair[1];
  }
  int cols[kTaps];
  for (int i = 0; i < kTaps; ++i) cols[i] = Mirror(x0 + i, w);
  float total = 0.0f;
  for (int j = 0; j < kTaps; ++j) {
    const float* row = coefficients + static_cast<std::size_t>(Mirror(y0 + j, h)) * stride;
    float line = 0.0f;
    for (int i = 0; i < kTaps; ++i) line += wx[i] * row[cols[i]];
    total += wy[j] * line;
  }
  return total;
}

// B-splines: the weights of each sample by Horner's rule on 8 lanes, then one separable 8-lane
// evaluation; no per-pixel memory traffic besides the taps.
template <int kTaps>
__attribute__((target_clones("arch=x86-64-v3", "default"))) void DeformRowsBspline(
    const cv::Mat& ca, const cv::Mat& cb, const cv::Mat& du, const cv::Mat& dv, int row0, int row1,
    cv::Mat* a_out, cv::Mat* b_out) {
  const int width = ca.cols, height = ca.rows;
  const float max_x = width - 1.0f, max_y = height - 1.0f;
  CHUTELAB_CHECK(ca.step1() == cb.step1(), "coefficient images of the same layout expected");
  const std::size_t stride = ca.step1();
  const float* data_a = ca.ptr<float>(0);
  const float* data_b = cb.ptr<float>(0);
#pragma omp parallel for schedule(static)
  for (int r = row0; r < row1; ++r) {
    const float* pu = du.ptr<float>(r);
    const float* pv = dv.ptr<float>(r);
    float* pa = a_out->ptr<float>(r);
    float* pb = b_out->ptr<float>(r);
    const float fr = static_cast<float>(r);
    for (int c = 0; c < width; ++c) {
      const float hx = 0.5f * pu[c], hy = 0.5f * pv[c];
      const float fc = static_cast<float>(c);
      const float ax = fc - hx, ay = fr - hy, bx = fc + hx, by = fr + hy;
      if (!(ax >= 0 && ay >= 0 && bx >= 0 && by >= 0 && ax <= max_x && bx <= max_x && ay <= max_y &&
            by <= max_y)) {
        pa[c] = pb[c] = std::numeric_limits<float>::quiet_NaN();  // nothing recorded there
        continue;
      }
      pa[c] = Sample<kTaps>(data_a, width, height, stride, c, r, -hx, -hy);
      pb[c] = Sample<kTaps>(data_b, width, height, stride, c, r, hx, hy);
    }
  }
}

}  // namespace

void DeformPair(const InterpolatedImage& a, const InterpolatedImage& b, const cv::Mat& du,
                const cv::Mat& dv, int row0, int row1, cv::Mat* a_out, cv::Mat* b_out) {
  CHUTELAB_CHECK(a.method() == b.method() && a.width() == b.width() && a.height() == b.height(),
                 "deformed images must match");
  const cv::Size size(a.width(), a.height());
  if (a_out->size() != size || a_out->type() != CV_32FC1) a_out->create(size, CV_32FC1);
  if (b_out->size() != size || b_out->type() != CV_32FC1) b_out->create(size, CV_32FC1);
  switch (a.method()) {
    case Interpolation::kBilinear:
      DeformRowsBilinear(a.coefficients(), b.coefficients(), du, dv, row0, row1, a_out, b_out);
      break;
    case Interpolation::kBspline3:
      DeformRowsBspline<4>(a.coefficients(), b.coefficients(), du, dv, row0, row1, a_out, b_out);
      break;
    case Interpolation::kBspline5:
      DeformRowsBspline<6>(a.coefficients(), b.coefficients(), du, dv, row0, row1, a_out, b_out);
      break;
    case Interpolation::kBspline7:
      DeformRowsBspline<8>(a.coefficients(), b.coefficients(), du, dv, row0, row1, a_out, b_out);
      break;
  }
}

}  // namespace chutelab::piv
