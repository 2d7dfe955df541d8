#include "chutelab/ptv/detection.h"

#include <fmt/format.h>

#include <emmintrin.h>

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <limits>
#include <span>

#include <Eigen/Cholesky>
#include <Eigen/Core>

#include "chutelab/core/error.h"

namespace chutelab::ptv {

bool DetectionOptions::IsValid(std::string* why) const {
  auto fail = [why](const std::string& message) {
    if (why) *why = message;
    return false;
  };
  if (!(threshold > 0)) return fail(fmt::format("threshold = {}: must be > 0", threshold));
  if (min_area_px < 1) return fail(fmt::format("min_area_px = {}: must be >= 1", min_area_px));
  if (max_area_px < min_area_px || max_area_px > 25) {
    return fail(fmt::format("max_area_px = {}: must be in [min_area_px, 25]", max_area_px));
  }
  if (!std::isfinite(background_level)) return fail("background_level: must be finite");
  if (!(joint_fit_px >= 0 && joint_fit_px <= 8)) {
    return fail(fmt::format("joint_fit_px = {}: must be in [0, 8] (0 = off)", joint_fit_px));
  }
  if (!(saturation_level >= 0 && saturation_level <= 65535)) {
    return fail(fmt::format("saturation_level = {}: must be in [0, 65535] (0 = full scale)",
                            saturation_level));
  }
  return true;
}

namespace {

// Signal = counts above background, with the sign of the polarity; never negative.
template <class T, bool kDark, bool kHasBackground>
struct SignalView {
  const cv::Mat& image;
  const cv::Mat& background;
  float level;
  int rows, cols;

  float operator()(int r, int c) const {
    if (r < 0 || c < 0 || r >= rows || c >= cols) return 0.f;
    const float v = static_cast<float>(image.ptr<T>(r)[c]);
    const float b = kHasBackground ? static_cast<float>(background.ptr<T>(r)[c]) : level;
    const float s = kDark ? b - v : v - b;
    return s > 0.f ? s : 0.f;
  }
};

// Offset of the vertex of the parabola through ln(a), ln(b), ln(c) at -1, 0, 1: the exact centre of
// a sampled Gaussian. Falls back to the three-point centroid when a value is not positive.
inline float GaussianOffset(float a, float b, float c) {
  if (a > 0.f && b > 0.f && c > 0.f) {
    const float la = std::log(a), lb = std::log(b), lc = std::log(c);
    const float den = la - 2.f * lb + lc;
    if (den < 0.f) {
      const float d = 0.5f * (la - lc) / den;
      if (std::abs(d) < 1.f) return d;
    }
  }
  const float sum = a + b + c;
  return sum > 0.f ? (c - a) / sum : 0.f;
}

// Centre of a clipped blob around the peak pixel (r, c), written to (*x, *y). `signal(r, c)` is
// the signal, `clipped(r, c)` tells a saturated pixel. The 5x5 window is first centred on the
// signal-weighted centroid (the peak pixel is the raster-first pixel of the flat top, not its
// middle). Returns false if no estimate (fit failed and centroid undefined).
template <class Signal, class Clipped>
bool ClippedCentre(const Signal& signal, const Clipped& clipped, int r, int c, ClippedSubpixel kind,
                   float rise_margin, float* x, float* y) {
  constexpr int kReach = 2, kSide = 2 * kReach + 1;
  auto centroid = [&](int rc, int cc, double* cx, double* cy, double* sum) {
    double sx = 0, sy = 0;
    *sum = 0;
    for (int dr = -kReach; dr <= kReach; ++dr) {
      for (int dc = -kReach; dc <= kReach; ++dc) {
        const double w = signal(rc + dr, cc + dc);
        *sum += w;
        sx += w * dc;
        sy += w * dr;
      }
    }
    if (!(*sum > 0)) return false;
    *cx = cc + sx / *sum;
    *cy = rc + sy / *sum;
    return true;
  };
  double cx = 0, cy = 0, sum = 0;
  if (!centroid(r, c, &cx, &cy, &sum)) return false;
  // Re-centre once on the nearest pixel, then measure there.
  const int rc = static_cast<int>(std::lround(cy)), cc = static_cast<int>(std::lround(cx));
  if (!centroid(rc, cc, &cx, &cy, &sum)) return false;
  if (kind == ClippedSubpixel::kBlobCentroid) {
    *x = static_cast<float>(cx);
    *y = static_cast<float>(cy);
    return true;
  }
  // Gauss-Newton (Levenberg-damped) fit of s = A Ex(x) Ey(y), E the pixel-integrated unit
  // Gaussian of centre x0 and radius sx (likewise in y), to the unclipped pixels of the window:
  // parameters (A, x0, y0, sx, sy). The clipped pixels carry no information on the centre.
  float v[kSide][kSide];
  bool use[kSide][kSide];
  int n_use = 0;
  for (int i = 0; i < kSide; ++i) {
    for (int j = 0; j < kSide; ++j) {
      v[i][j] = signal(rc - kReach + i, cc - kReach + j);
      use[i][j] = !clipped(rc - kReach + i, cc - kReach + j);
    }
  }
  // A pixel brighter than its neighbour towards the centre (by more than the margin) belongs
  // to a neighbouring image: left out, so touching images do not pull the centre.
  for (int i = 0; i < kSide; ++i) {
    for (int j = 0; j < kSide; ++j) {
      const int di = i - kReach, dj = j - kReach;
      if (di == 0 && dj == 0) continue;
      const int ii = i - (di > 0) + (di < 0), jj = j - (dj > 0) + (dj < 0);
      if (v[i][j] > v[ii][jj] + rise_margin) use[i][j] = false;
      n_use += use[i][j];
    }
  }
  double p[5] = {2.0 * sum, cx - cc, cy - rc, 0.8, 0.8};  // offsets relative to (cc, rc)
  auto profile = [](double x0, double sigma, double* e, double* de_dx0, double* de_ds) {
    constexpr double kInvSqrt2 = 0.70710678118654752, kInvSqrtPi = 0.56418958354775628;
    const double k = kInvSqrt2 / sigma;
    for (int i = 0; i < kSide; ++i) {
      const double up = (i - kReach - x0 + 0.5) * k, um = (i - kReach - x0 - 0.5) * k;
      const double gp = std::exp(-up * up), gm = std::exp(-um * um);
      e[i] = 0.5 * (std::erf(up) - std::erf(um));
      de_dx0[i] = -kInvSqrtPi * k * (gp - gm);
      de_ds[i] = -kInvSqrtPi / sigma * (up * gp - um * gm);
    }
  };
  if (n_use < 8) return false;
  double lambda = 1e-3, cost = -1;
  for (int iter = 0; iter < 12; ++iter) {
    double ex[kSide], dex[kSide], dsx[kSide], ey[kSide], dey[kSide], dsy[kSide];
    profile(p[1], p[3], ex, dex, dsx);
    profile(p[2], p[4], ey, dey, dsy);
    Eigen::Matrix<double, 5, 5> jtj = Eigen::Matrix<double, 5, 5>::Zero();
    Eigen::Matrix<double, 5, 1> jtr = Eigen::Matrix<double, 5, 1>::Zero();
    double now = 0;
    for (int i = 0; i < kSide; ++i) {
      for (int j = 0; j < kSide; ++j) {
        if (!use[i][j]) continue;
        const double model = p[0] * ex[j] * ey[i];
        const double res = v[i][j] - model;
        Eigen::Matrix<double, 5, 1> g;
        g << ex[j] * ey[i], p[0] * dex[j] * ey[i], p[0] * ex[j] * dey[i], p[0] * dsx[j] * ey[i],
            p[0] * ex[j] * dsy[i];
        jtj.selfadjointView<Eigen::Lower>().rankUpdate(g);
        jtr += g * res;
        now += res * res;
      }
    }
    if (cost >= 0 && now > cost) {
      // The last step went uphill: undo half of it and damp harder.
      lambda *= 10;
    } else {
      lambda = std::max(1e-6, lambda * 0.3);
    }
    cost = now;
    Eigen::Matrix<double, 5, 5> a = jtj.selfadjointView<Eigen::Lower>();
    a.diagonal() *= 1 + lambda;
    const Eigen::Matrix<double, 5, 1> step = a.ldlt().solve(jtr);
    if (!step.allFinite()) break;
    for (int k = 0; k < 5; ++k) p[k] += step[k];
    p[3] = std::clamp(p[3], 0.3, 3.0);
    p[4] = std::clamp(p[4], 0.3, 3.0);
    if (std::abs(step[1]) < 1e-4 && std::abs(step[2]) < 1e-4) break;
  }
  if (!(std::abs(p[1]) <= 1.5 && std::abs(p[2]) <= 1.5 && p[0] > 0)) {
    *x = static_cast<float>(cx);  // the fit ran away: the centroid is still unbiased
    *y = static_cast<float>(cy);
    return true;
  }
  *x = static_cast<float>(cc + p[1]);
  *y = static_cast<float>(rc + p[2]);
  return true;
}

// Joint fit of k touching images (issue 14, item 2): s = sum_m A_m Ex(x; x_m, sx) Ey(y; y_m, sy),
// E the pixel-integrated unit Gaussian, fitted to the unclipped pixels within 2 px (Chebyshev)
// of any peak pixel of the group; parameters (A_m, x_m, y_m) per image and the radii (sx, sy)
// shared (one optics). Levenberg-Marquardt from the single-image centres. The centres are
// written back only when the fit is sound: every centre within 1 px of its start, amplitudes
// positive, no two centres closer than 0.5 px (that is one image, not two); returns whether.
constexpr int kMaxJoint = 4;

template <class Signal, class Clipped>
bool JointFit(const Signal& signal, const Clipped& clipped, int rows, int cols,
              std::span<Particle2D* const> group, double* amplitudes = nullptr) {
  constexpr int kBox = 24, kMaxPar = 3 * kMaxJoint + 2;
  const int k = static_cast<int>(group.size());
  const int n_par = 3 * k + 2;
  int r0 = rows, r1 = -1, c0 = cols, c1 = -1;
  for (const Particle2D* p : group) {
    const int pc = static_cast<int>(std::lround(p->x)), pr = static_cast<int>(std::lround(p->y));
    r0 = std::min(r0, pr - 2);
    r1 = std::max(r1, pr + 2);
    c0 = std::min(c0, pc - 2);
    c1 = std::max(c1, pc + 2);
  }
  r0 = std::max(r0, 0);
  c0 = std::max(c0, 0);
  r1 = std::min(r1, rows - 1);
  c1 = std::min(c1, cols - 1);
  const int h = r1 - r0 + 1, w = c1 - c0 + 1;
  if (h <= 0 || w <= 0 || h > kBox || w > kBox) return false;
  struct Pixel {
    int i, j;  // row and column in the box
    float v;
  };
  std::array<Pixel, kBox * kBox> px;
  int n_px = 0;
  for (int i = 0; i < h; ++i) {
    for (int j = 0; j < w; ++j) {
      const int r = r0 + i, c = c0 + j;
      bool near = false;
      for (const Particle2D* p : group) {
        near =
            near || (std::abs(r - std::lround(p->y)) <= 2 && std::abs(c - std::lround(p->x)) <= 2);
      }
      if (!near || clipped(r, c)) continue;
      px[n_px++] = {i, j, signal(r, c)};
    }
  }
  if (n_px < 2 * n_par) return false;
  // Parameters: A_m, x_m, y_m (box coordinates) for m < k, then sx, sy.
  double p[kMaxPar], start[kMaxPar];
  for (int m = 0; m < k; ++m) {
    p[3 * m] = 0;
    p[3 * m + 1] = group[m]->x - c0;
    p[3 * m + 2] = group[m]->y - r0;
  }
  // Starting radius from the log-curvature across the first group member's peak (a sampled
  // Gaussian's ln has second difference -1 / sigma^2), else 0.8 px.
  double sigma0 = 0.8;
  {
    const int pc = static_cast<int>(std::lround(group[0]->x));
    const int pr = static_cast<int>(std::lround(group[0]->y));
    const double a = signal(pr, pc - 1), b = signal(pr, pc), c = signal(pr, pc + 1);
    if (a > 0 && b > 0 && c > 0 && !clipped(pr, pc)) {
      const double den = std::log(a) - 2 * std::log(b) + std::log(c);
      if (den < 0) sigma0 = std::clamp(std::sqrt(-1 / den), 0.4, 2.0);
    }
  }
  p[3 * k] = p[3 * k + 1] = sigma0;
  double ex[kMaxJoint][kBox], dex[kMaxJoint][kBox], dsx[kMaxJoint][kBox];
  double ey[kMaxJoint][kBox], dey[kMaxJoint][kBox], dsy[kMaxJoint][kBox];
  auto profile = [](int n, double x0, double sigma, double* e, double* de_dx0, double* de_ds) {
    constexpr double kInvSqrt2 = 0.70710678118654752, kInvSqrtPi = 0.56418958354775628;
    const double q = kInvSqrt2 / sigma;
    // Pixel i spans the edges i -+ 0.5: each edge's erf and exp serve two pixels.
    double um = (-x0 - 0.5) * q, gm = std::exp(-um * um), fm = std::erf(um);
    for (int i = 0; i < n; ++i) {
      const double up = um + q, gp = std::exp(-up * up), fp = std::erf(up);
      e[i] = 0.5 * (fp - fm);
      de_dx0[i] = -kInvSqrtPi * q * (gp - gm);
      de_ds[i] = -kInvSqrtPi / sigma * (up * gp - um * gm);
      um = up;
      gm = gp;
      fm = fp;
    }
  };
  auto profiles = [&](const double* q) {
    for (int m = 0; m < k; ++m) {
      profile(w, q[3 * m + 1], q[3 * k], ex[m], dex[m], dsx[m]);
      profile(h, q[3 * m + 2], q[3 * k + 1], ey[m], dey[m], dsy[m]);
    }
  };
  auto cost_of = [&](const double* q) {
    profiles(q);
    double sum = 0;
    for (int n = 0; n < n_px; ++n) {
      double model = 0;
      for (int m = 0; m < k; ++m) model += q[3 * m] * ex[m][px[n].j] * ey[m][px[n].i];
      const double res = px[n].v - model;
      sum += res * res;
    }
    return sum;
  };
  using Mat = Eigen::Matrix<double, Eigen::Dynamic, Eigen::Dynamic, 0, kMaxPar, kMaxPar>;
  using Vec = Eigen::Matrix<double, Eigen::Dynamic, 1, 0, kMaxPar, 1>;
  {
    // Amplitudes: linear least squares at the starting centres and radii.
    profiles(p);
    Mat gtg = Mat::Zero(k, k);
    Vec gtv = Vec::Zero(k);
    for (int n = 0; n < n_px; ++n) {
      double g[kMaxJoint];
      for (int m = 0; m < k; ++m) g[m] = ex[m][px[n].j] * ey[m][px[n].i];
      for (int a = 0; a < k; ++a) {
        gtv[a] += g[a] * px[n].v;
        for (int b = 0; b < k; ++b) gtg(a, b) += g[a] * g[b];
      }
    }
    const Vec a = gtg.ldlt().solve(gtv);
    for (int m = 0; m < k; ++m) {
      if (!std::isfinite(a[m]) || !(a[m] > 0)) return false;
      p[3 * m] = a[m];
    }
  }
  std::copy(p, p + n_par, start);
  double cost = cost_of(p), lambda = 1e-3;
  bool fresh = true;  // ex..dsy hold the profiles at p (cost_of(p) was the last evaluation)
  for (int iter = 0; iter < 20; ++iter) {
    if (!fresh) profiles(p);
    Mat jtj = Mat::Zero(n_par, n_par);
    Vec jtr = Vec::Zero(n_par);
    for (int n = 0; n < n_px; ++n) {
      double g[kMaxPar] = {};
      double model = 0;
      const int i = px[n].i, j = px[n].j;
      for (int m = 0; m < k; ++m) {
        const double a = p[3 * m];
        model += a * ex[m][j] * ey[m][i];
        g[3 * m] = ex[m][j] * ey[m][i];
        g[3 * m + 1] = a * dex[m][j] * ey[m][i];
        g[3 * m + 2] = a * ex[m][j] * dey[m][i];
        g[3 * k] += a * dsx[m][j] * ey[m][i];
        g[3 * k + 1] += a * ex[m][j] * dsy[m][i];
      }
      const double res = px[n].v - model;
      for (int a = 0; a < n_par; ++a) {
        jtr[a] += g[a] * res;
        for (int b = 0; b <= a; ++b) jtj(a, b) += g[a] * g[b];
      }
    }
    for (int a = 0; a < n_par; ++a) {
      for (int b = 0; b < a; ++b) jtj(b, a) = jtj(a, b);
    }
    bool better = false;
    double trial[kMaxPar];
    for (int attempt = 0; attempt < 6 && !better; ++attempt) {
      Mat a = jtj;
      a.diagonal() *= 1 + lambda;
      const Vec step = a.ldlt().solve(jtr);
      if (!step.allFinite()) return false;
      for (int q = 0; q < n_par; ++q) trial[q] = p[q] + step[q];
      trial[3 * k] = std::clamp(trial[3 * k], 0.3, 3.0);
      trial[3 * k + 1] = std::clamp(trial[3 * k + 1], 0.3, 3.0);
      const double now = cost_of(trial);
      fresh = now < cost;
      if (now < cost) {
        better = true;
        double moved = 0;
        for (int m = 0; m < k; ++m) {
          moved = std::max({moved, std::abs(trial[3 * m + 1] - p[3 * m + 1]),
                            std::abs(trial[3 * m + 2] - p[3 * m + 2])});
        }
        std::copy(trial, trial + n_par, p);
        cost = now;
        lambda = std::max(1e-7, lambda * 0.3);
        if (moved < 1e-3) iter = 1000;  // converged (1e-3 px: far below the noise)
      } else {
        lambda *= 10;
      }
    }
    if (!better) break;
  }
  for (int m = 0; m < k; ++m) {
    if (!(p[3 * m] > 0) || std::abs(p[3 * m + 1] - start[3 * m + 1]) > 1.0 ||
        std::abs(p[3 * m + 2] - start[3 * m + 2]) > 1.0) {
      return false;
    }
    for (int q = 0; q < m; ++q) {
      if (std::hypot(p[3 * m + 1] - p[3 * q + 1], p[3 * m + 2] - p[3 * q + 2]) < 0.5) return false;
    }
  }
  for (int m = 0; m < k; ++m) {
    group[m]->x = static_cast<float>(c0 + p[3 * m + 1]);
    group[m]->y = static_cast<float>(r0 + p[3 * m + 2]);
    if (amplitudes) amplitudes[m] = p[3 * m];
  }
  return true;
}

// Merged images (issue 14, item 2): two particles closer than about 2 px make one blob with one
// maximum. Such a blob is elongated (the difference of the principal second moments of its
// 5x5 window, lambda1 - lambda2, is d^2 / 4 for two equal images d apart) and carries about
// twice the light of one image. A motion-blur streak is elongated too (L^2 / 12 for a streak of
// length L) but carries the light of one image, so it is not split. A blob that is both is
// fitted as two images from centres +- sqrt(lambda1 - lambda2) along its major axis, and split
// if that fit is sound and both images carry at least a fifth of the blob's light.
// DetectionCentres.MergedPairsAndStreaks measures both sides.
constexpr double kSplitElongationPx2 = 0.2;  // lambda1 - lambda2: d = 0.9 px for equal images
constexpr double kSplitLight = 1.5;          // x the median 5x5 signal of the frame's blobs
constexpr float kSplitNeighbourPx = 4.f;     // another maximum this near: not a merged blob

template <class Signal, class Clipped>
void SplitMerged(const Signal& signal, const Clipped& clipped, int rows, int cols,
                 std::vector<Particle2D>* found) {
  const std::size_t n = found->size();
  if (n < 3) return;  // no median to judge the light by
  // The window's light, centroid and principal moments.
  struct Shape {
    double sum = 0, cx = 0, cy = 0, elongation = 0, ux = 1, uy = 0;
  };
  auto shape_of = [&](const Particle2D& p) {
    const int r = static_cast<int>(std::lround(p.y)), c = static_cast<int>(std::lround(p.x));
    double sum = 0, sx = 0, sy = 0, sxx = 0, syy = 0, sxy = 0;
    for (int dr = -2; dr <= 2; ++dr) {
      for (int dc = -2; dc <= 2; ++dc) {
        const double w = signal(r + dr, c + dc);
        sum += w;
        sx += w * dc;
        sy += w * dr;
        sxx += w * dc * dc;
        syy += w * dr * dr;
        sxy += w * dc * dr;
      }
    }
    Shape sh;
    sh.sum = sum;
    if (!(sum > 0)) return sh;
    const double mx = sx / sum, my = sy / sum;
    const double cxx = sxx / sum - mx * mx, cyy = syy / sum - my * my, cxy = sxy / sum - mx * my;
    const double half = 0.5 * (cxx - cyy);
    sh.cx = c + mx;
    sh.cy = r + my;
    sh.elongation = 2 * std::sqrt(half * half + cxy * cxy);
    const double angle = 0.5 * std::atan2(2 * cxy, cxx - cyy);
    sh.ux = std::cos(angle);
    sh.uy = std::sin(angle);
    return sh;
  };
  // Typical light: the median 5x5 signal of a sample of at most about 64 blobs. Only blobs whose
  // 3x3 light exceeds the median 3x3 light by a fifth are looked at further (a merged pair at
  // 1-2 px has 1.6-2 x), which keeps the pass cheap.
  thread_local std::vector<double> sums;
  thread_local std::vector<float> light;
  sums.clear();
  light.resize(n);
  const std::size_t stride = std::max<std::size_t>(1, n / 64);
  for (std::size_t i = 0; i < n; ++i) {
    light[i] = (*found)[i].intensity;
    if (i % stride == 0) sums.push_back(shape_of((*found)[i]).sum);
  }
  std::nth_element(sums.begin(), sums.begin() + sums.size() / 2, sums.end());
  const double typical = sums[sums.size() / 2];
  std::nth_element(light.begin(), light.begin() + n / 2, light.end());
  const float light_floor = 1.2f * light[n / 2];
  thread_local std::vector<Particle2D> out;
  out.clear();
  bool any = false;
  for (std::size_t i = 0; i < n; ++i) {
    out.push_back((*found)[i]);
    // (Clipped blobs: the flat top caps the 3x3 light of a merged pair; the 5x5 test decides.)
    if (!((*found)[i].intensity > light_floor) && !(*found)[i].clipped) continue;
    const Shape sh = shape_of((*found)[i]);
    if (!(sh.elongation > kSplitElongationPx2 && sh.sum > kSplitLight * typical)) continue;
    // A blob with a second maximum nearby is two images already (fitted jointly later).
    const Particle2D& me = (*found)[i];
    bool neighbour = false;
    for (std::size_t j = i; j-- > 0 && me.y - (*found)[j].y < kSplitNeighbourPx + 2.f;) {
      neighbour =
          neighbour || std::hypot(me.x - (*found)[j].x, me.y - (*found)[j].y) < kSplitNeighbourPx;
    }
    for (std::size_t j = i + 1; j < n && (*found)[j].y - me.y < kSplitNeighbourPx + 2.f; ++j) {
      neighbour =
          neighbour || std::hypot(me.x - (*found)[j].x, me.y - (*found)[j].y) < kSplitNeighbourPx;
    }
    if (neighbour) continue;
    const double h = std::sqrt(sh.elongation);
    std::array<Particle2D, 2> two{(*found)[i], (*found)[i]};
    two[0].x = static_cast<float>(sh.cx + h * sh.ux);
    two[0].y = static_cast<float>(sh.cy + h * sh.uy);
    two[1].x = static_cast<float>(sh.cx - h * sh.ux);
    two[1].y = static_cast<float>(sh.cy - h * sh.uy);
    std::array<Particle2D*, 2> group{&two[0], &two[1]};
    double amplitude[2];
    if (!JointFit(signal, clipped, rows, cols, group, amplitude)) continue;
    if (std::min(amplitude[0], amplitude[1]) < 0.2 * (amplitude[0] + amplitude[1])) continue;
    for (Particle2D& q : two) {
      q.split = true;
      q.peak = static_cast<float>(
          signal(static_cast<int>(std::lround(q.y)), static_cast<int>(std::lround(q.x))));
    }
    out.back() = two[0];
    out.push_back(two[1]);
    any = true;
  }
  if (any) found->swap(out);
}

// Groups the particles whose centres lie within `reach` of each other (transitively) and fits
// each group of 2..kMaxJoint jointly. `found` is in raster order of the peaks.
template <class Signal, class Clipped>
void FitTouching(const Signal& signal, const Clipped& clipped, int rows, int cols, float reach,
                 std::vector<Particle2D>* found) {
  const int n = static_cast<int>(found->size());
  thread_local std::vector<int> parent;
  parent.resize(n);
  for (int i = 0; i < n; ++i) parent[i] = i;
  auto root = [&](int i) {
    while (parent[i] != i) i = parent[i] = parent[parent[i]];
    return i;
  };
  bool any = false;
  const float r2 = reach * reach;
  for (int i = 0; i < n; ++i) {
    const Particle2D& a = (*found)[i];
    // Peak rows are sorted; a centre is within 2 px of its peak row (a clipped flat top's).
    for (int j = i + 1; j < n && (*found)[j].y - a.y <= reach + 4.f; ++j) {
      const Particle2D& b = (*found)[j];
      const float dx = b.x - a.x, dy = b.y - a.y;
      if (dx * dx + dy * dy >= r2) continue;
      parent[root(j)] = root(i);
      any = true;
    }
  }
  if (!any) return;
  thread_local std::vector<std::pair<int, int>> by_root;  // (root, index)
  by_root.clear();
  for (int i = 0; i < n; ++i) by_root.emplace_back(root(i), i);
  std::sort(by_root.begin(), by_root.end());
  for (std::size_t s = 0; s < by_root.size();) {
    std::size_t e = s + 1;
    while (e < by_root.size() && by_root[e].first == by_root[s].first) ++e;
    const std::size_t size = e - s;
    if (size >= 2 && size <= static_cast<std::size_t>(kMaxJoint)) {
      std::array<Particle2D*, kMaxJoint> group;
      for (std::size_t m = 0; m < size; ++m) group[m] = &(*found)[by_root[s + m].second];
      JointFit(signal, clipped, rows, cols, std::span<Particle2D* const>(group.data(), size));
    }
    s = e;
  }
}

template <class T, bool kDark, bool kHasBackground>
void DetectImpl(const cv::Mat& image, const cv::Mat& background, const cv::Mat& mask,
                const DetectionOptions& options, std::vector<Particle2D>* found) {
  const int rows = image.rows, cols = image.cols;
  const SignalView<T, kDark, kHasBackground> s{
      image, background, static_cast<float>(options.background_level), rows, cols};
  const float threshold = static_cast<float>(options.threshold);
  const int border = options.reject_border_peaks ? 1 : 0;
  // Conservative 8-bit constants for the block skip: a block is skipped only if no pixel's
  // signal exceeds floor(threshold) (so none exceeds threshold).
  // The constant level is rounded towards a larger signal (down for bright, up for dark).
  const double level =
      kDark ? std::ceil(options.background_level) : std::floor(options.background_level);
  const bool simd = kHasBackground || (level >= 0 && level <= 255);
  const int level_int = std::clamp(static_cast<int>(level), 0, 255);
  const int thr_int = std::clamp(static_cast<int>(std::floor(threshold)), 0, 255);
  [[maybe_unused]] const __m128i level16 = _mm_set1_epi8(static_cast<char>(level_int));
  [[maybe_unused]] const __m128i threshold16 = _mm_set1_epi8(static_cast<char>(thr_int));
  // Bright particles clip at the saturation level, dark ones at 0.
  const float full_scale = static_cast<float>(std::numeric_limits<T>::max());
  const float saturation = options.saturation_level > 0
                               ? std::min(full_scale, static_cast<float>(options.saturation_level))
                               : full_scale;
  auto is_clipped = [&](int r, int c) {
    if (r < 0 || c < 0 || r >= rows || c >= cols) return false;
    const float v = static_cast<float>(image.ptr<T>(r)[c]);
    return kDark ? v <= 0.f : v >= saturation;
  };
  const bool clipped_fit = options.clipped_subpixel != ClippedSubpixel::kSame;
  for (int r = border; r < rows - border; ++r) {
    const T* row = image.ptr<T>(r);
    const T* brow = kHasBackground ? background.ptr<T>(r) : nullptr;
    const std::uint8_t* mrow = mask.empty() ? nullptr : mask.ptr<std::uint8_t>(r);
    for (int c = border; c < cols - border; ++c) {
      if constexpr (std::is_same_v<T, std::uint8_t>) {
        // Skip 16 pixels at a time when none exceeds the threshold (SSE2, saturating).
        if (simd && ((c & 15) == 0 || c == border)) {
          while (c + 16 <= cols - border) {
            const __m128i v16 = _mm_loadu_si128(reinterpret_cast<const __m128i*>(row + c));
            const __m128i b16 = kHasBackground
                                    ? _mm_loadu_si128(reinterpret_cast<const __m128i*>(brow + c))
                                    : level16;
            const __m128i diff = kDark ? _mm_subs_epu8(b16, v16) : _mm_subs_epu8(v16, b16);
            const __m128i over = _mm_subs_epu8(diff, threshold16);
            if (_mm_movemask_epi8(_mm_cmpeq_epi8(over, _mm_setzero_si128())) != 0xFFFF) break;
            c += 16;
          }
          if (c >= cols - border) break;
        }
      }
      const float v = static_cast<float>(row[c]);
      const float b = kHasBackground ? static_cast<float>(brow[c])
                                     : static_cast<float>(options.background_level);
      const float centre = kDark ? b - v : v - b;
      if (centre <= threshold) continue;
      if (mrow && mrow[c] == 0) continue;
      // Local maximum; ties on a plateau go to the first pixel in raster order.
      const float n00 = s(r - 1, c - 1), n01 = s(r - 1, c), n02 = s(r - 1, c + 1);
      const float n10 = s(r, c - 1), n12 = s(r, c + 1);
      const float n20 = s(r + 1, c - 1), n21 = s(r + 1, c), n22 = s(r + 1, c + 1);
      if (!(centre > n00 && centre > n01 && centre > n02 && centre > n10 && centre >= n12 &&
            centre >= n20 && centre >= n21 && centre >= n22)) {
        continue;
      }
      int area = 0;
      for (int dr = -2; dr <= 2; ++dr) {
        for (int dc = -2; dc <= 2; ++dc) area += s(r + dr, c + dc) > threshold ? 1 : 0;
      }
      if (area < options.min_area_px || area > options.max_area_px) continue;

      Particle2D p;
      p.peak = centre;
      p.intensity = centre + n00 + n01 + n02 + n10 + n12 + n20 + n21 + n22;
      p.area_px = area;
      p.clipped = kDark ? v <= 0.f : v >= saturation;
      if (p.clipped && clipped_fit) {
        float x = 0, y = 0;
        // Rise margin: half the threshold (about 3 noise sigmas with the chosen threshold).
        if (ClippedCentre(s, is_clipped, r, c, options.clipped_subpixel, 0.5f * threshold, &x,
                          &y)) {
          // A flat top can have more than one raster-first pixel (a V-shaped plateau): one
          // particle per clipped blob.
          bool twin = false;
          for (auto q = found->rbegin(); q != found->rend() && q->y > y - 3.f && !twin; ++q) {
            twin = q->clipped && std::abs(q->x - x) < 1.5f && std::abs(q->y - y) < 1.5f;
          }
          if (twin) continue;
          p.x = x;
          p.y = y;
          found->push_back(p);
          continue;
        }
      }
      float dx = 0.f, dy = 0.f;
      switch (options.subpixel) {
        case Subpixel::kGaussian3:
          dx = GaussianOffset(n10, centre, n12);
          dy = GaussianOffset(n01, centre, n21);
          break;
        case Subpixel::kCentroid3:
          dx = (n02 + n12 + n22 - n00 - n10 - n20) / p.intensity;
          dy = (n20 + n21 + n22 - n00 - n01 - n02) / p.intensity;
          break;
        case Subpixel::kCentroid5: {
          float sum = 0.f, sx = 0.f, sy = 0.f;
          for (int dr = -2; dr <= 2; ++dr) {
            for (int dc = -2; dc <= 2; ++dc) {
              const float w = s(r + dr, c + dc);
              sum += w;
              sx += w * static_cast<float>(dc);
              sy += w * static_cast<float>(dr);
            }
          }
          dx = sx / sum;
          dy = sy / sum;
          break;
        }
      }
      p.x = static_cast<float>(c) + dx;
      p.y = static_cast<float>(r) + dy;
      found->push_back(p);
    }
  }
  if (options.split_merged) SplitMerged(s, is_clipped, rows, cols, found);
  if (options.joint_fit_px > 0 && found->size() > 1) {
    FitTouching(s, is_clipped, rows, cols, static_cast<float>(options.joint_fit_px), found);
  }
}

float PixelAt(const cv::Mat& m, int r, int c) {
  switch (m.depth()) {
    case CV_8U:
      return m.ptr<std::uint8_t>(r)[c];
    case CV_16U:
      return m.ptr<std::uint16_t>(r)[c];
    default:
      return m.ptr<float>(r)[c];
  }
}

template <class T>
void Dispatch(const cv::Mat& image, const cv::Mat& background, const cv::Mat& mask,
              const DetectionOptions& options, std::vector<Particle2D>* found) {
  const bool dark = options.polarity == Polarity::kDark;
  const bool has_bg = !background.empty();
  if (dark && has_bg) DetectImpl<T, true, true>(image, background, mask, options, found);
  if (dark && !has_bg) DetectImpl<T, true, false>(image, background, mask, options, found);
  if (!dark && has_bg) DetectImpl<T, false, true>(image, background, mask, options, found);
  if (!dark && !has_bg) DetectImpl<T, false, false>(image, background, mask, options, found);
}

}  // namespace

void DetectParticles(const cv::Mat& image, const DetectionOptions& options,
                     const cv::Mat& background, const cv::Mat& mask,
                     std::vector<Particle2D>* found) {
  std::string why;
  if (!options.IsValid(&why)) throw InputError("ptv.detection." + why);
  if (image.empty()) throw InputError("particle detection: empty image");
  if (image.type() != CV_8UC1 && image.type() != CV_16UC1 && image.type() != CV_32FC1) {
    throw InputError("particle detection: image must be 8-bit, 16-bit or float single channel");
  }
  for (const cv::Mat* m : {&image, &background}) {
    if (m->depth() == CV_32F && !m->empty() && !cv::checkRange(*m)) {
      throw InputError("particle detection: a float image must be finite (NaN or infinity found)");
    }
  }
  if (!background.empty() &&
      (background.size() != image.size() || background.type() != image.type())) {
    throw InputError(fmt::format(
        "particle detection: background {}x{} does not match the image {}x{} (size and type)",
        background.cols, background.rows, image.cols, image.rows));
  }
  if (!mask.empty() && (mask.size() != image.size() || mask.type() != CV_8UC1)) {
    throw InputError(
        fmt::format("particle detection: ROI mask {}x{} must be 8-bit and match the image {}x{}",
                    mask.cols, mask.rows, image.cols, image.rows));
  }
  found->clear();
  if (image.depth() == CV_8U) {
    Dispatch<std::uint8_t>(image, background, mask, options, found);
  } else if (image.depth() == CV_16U) {
    Dispatch<std::uint16_t>(image, background, mask, options, found);
  } else {
    Dispatch<float>(image, background, mask, options, found);
  }
}

std::vector<Particle2D> DetectParticles(const cv::Mat& image, const DetectionOptions& options,
                                        const cv::Mat& background, const cv::Mat& mask) {
  std::vector<Particle2D> found;
  DetectParticles(image, options, background, mask, &found);
  return found;
}

float SignalAt(const cv::Mat& image, const cv::Mat& background, const DetectionOptions& options,
               double x, double y) {
  const int c = static_cast<int>(std::lround(x)), r = static_cast<int>(std::lround(y));
  if (r < 0 || c < 0 || r >= image.rows || c >= image.cols) return 0.f;
  const float v = PixelAt(image, r, c);
  const float b =
      background.empty() ? static_cast<float>(options.background_level) : PixelAt(background, r, c);
  const float s = options.polarity == Polarity::kDark ? b - v : v - b;
  return s > 0.f ? s : 0.f;
}

bool IsClipped(const cv::Mat& image, const DetectionOptions& options, int x, int y) {
  if (y < 0 || x < 0 || y >= image.rows || x >= image.cols) return false;
  const double v = PixelAt(image, y, x);
  if (options.polarity == Polarity::kDark) return v <= 0;
  // A float image has no full scale: it clips only at a stated saturation_level.
  const double full_scale = image.depth() == CV_8U    ? 255
                            : image.depth() == CV_16U ? 65535
                                                      : std::numeric_limits<float>::max();
  const double saturation =
      options.saturation_level > 0 ? std::min(full_scale, options.saturation_level) : full_scale;
  return v >= saturation;
}

cv::Mat EstimateBackground(const std::vector<cv::Mat>& frames, BackgroundMethod method,
                           Polarity polarity) {
  if (method == BackgroundMethod::kNone) return {};
  if (frames.empty()) throw InputError("background estimate: no frames");
  for (std::size_t i = 1; i < frames.size(); ++i) {
    if (frames[i].size() != frames[0].size() || frames[i].type() != frames[0].type()) {
      throw InputError(fmt::format("background estimate: frame {} differs in size or type", i));
    }
  }
  cv::Mat result = frames[0].clone();
  if (method == BackgroundMethod::kMinimum) {
    for (std::size_t i = 1; i < frames.size(); ++i) {
      if (polarity == Polarity::kBright) {
        cv::min(result, frames[i], result);
      } else {
        cv::max(result, frames[i], result);
      }
    }
    return result;
  }
  // Median per pixel: copy the stack column, nth_element.
  const std::size_t n = frames.size();
  std::vector<float> column(n);
  const int rows = result.rows, cols = result.cols;
  for (int r = 0; r < rows; ++r) {
    for (int c = 0; c < cols; ++c) {
      for (std::size_t i = 0; i < n; ++i) {
        column[i] = frames[i].depth() == CV_8U
                        ? static_cast<float>(frames[i].ptr<std::uint8_t>(r)[c])
                        : static_cast<float>(frames[i].ptr<std::uint16_t>(r)[c]);
      }
      std::nth_element(column.begin(), column.begin() + n / 2, column.end());
      const float m = column[n / 2];
      if (result.depth() == CV_8U) {
        result.ptr<std::uint8_t>(r)[c] = static_cast<std::uint8_t>(m);
      } else {
        result.ptr<std::uint16_t>(r)[c] = static_cast<std::uint16_t>(m);
      }
    }
  }
  return result;
}

}  // namespace chutelab::ptv
