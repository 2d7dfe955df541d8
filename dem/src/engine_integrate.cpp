// Integration: the kicks (plain and in the rotating frame), the fused kick-and-drift kernels,
// the checks after the drift (finiteness, leaving particles, list validity) and Step.
#include <immintrin.h>
#include <omp.h>

#include <Eigen/Geometry>

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <cstring>
#include <limits>
#include <string>
#include <vector>

#include "chutelab/core/error.h"
#include "engine_impl.h"

namespace chutelab::dem {

using internal::Fmt;

namespace {

// One kick of h in the rotating frame, on scalars (the kernels inline it): with b = h Omega and
// b_s = h Omega / 2, the implicit midpoint rule gives v' + b x v' = v - b x v + h a (Coriolis)
// and w' + b_s x w' = w - b_s x w + h T / I (Coriolis torque), each solved by the Cayley form
// x' = (c + (b . c) b - b x c) / (1 + b^2). a = g + |Omega|^2 r - (Omega . r) Omega + F / m, the
// last two the centrifugal term about the axis.
struct FrameKick {
  double h = 0;
  double gx = 0, gy = 0, gz = 0, ox = 0, oy = 0, oz = 0, o2 = 0;
  double bx = 0, by = 0, bz = 0, inv_b = 1, sx = 0, sy = 0, sz = 0, inv_s = 1;
  double ax = 0, ay = 0, az = 0;  // a point of the axis
  // Without force the kick is linear: v' = M v + K r + k (r the position), w' = S w.
  double M[9] = {1, 0, 0, 0, 1, 0, 0, 0, 1}, K[9] = {}, k[3] = {};
  double S[9] = {1, 0, 0, 0, 1, 0, 0, 0, 1};

  FrameKick() = default;
  FrameKick(const EngineOptions& opt, double step) : h(step) {
    gx = opt.gravity.x();
    gy = opt.gravity.y();
    gz = opt.gravity.z();
    ox = opt.frame_omega.x();
    oy = opt.frame_omega.y();
    oz = opt.frame_omega.z();
    o2 = ox * ox + oy * oy + oz * oz;
    bx = h * ox;
    by = h * oy;
    bz = h * oz;
    inv_b = 1 / (1 + bx * bx + by * by + bz * bz);
    sx = 0.5 * bx;
    sy = 0.5 * by;
    sz = 0.5 * bz;
    inv_s = 1 / (1 + sx * sx + sy * sy + sz * sz);
    ax = opt.axis_point.x();
    ay = opt.axis_point.y();
    az = opt.axis_point.z();
    // The Cayley solve as a matrix: C c = (c + (b . c) b - b x c) / (1 + b^2).
    auto cayley = [](const Eigen::Vector3d& bb) {
      Eigen::Matrix3d skew;
      skew << 0, -bb.z(), bb.y(), bb.z(), 0, -bb.x(), -bb.y(), bb.x(), 0;
      const Eigen::Matrix3d c =
          (Eigen::Matrix3d::Identity() + bb * bb.transpose() - skew) / (1 + bb.squaredNorm());
      return std::pair<Eigen::Matrix3d, Eigen::Matrix3d>(c, Eigen::Matrix3d::Identity() - skew);
    };
    const Eigen::Vector3d omega = opt.frame_omega;
    const auto [c, minus_b] = cayley(h * omega);
    const Eigen::Matrix3d a =
        omega.squaredNorm() * Eigen::Matrix3d::Identity() - omega * omega.transpose();
    const Eigen::Matrix3d m = c * minus_b;
    const Eigen::Matrix3d kr = h * c * a;
    const Eigen::Vector3d k0 = h * c * (opt.gravity - a * opt.axis_point);
    const auto [cs, minus_s] = cayley(0.5 * h * omega);
    const Eigen::Matrix3d spin = cs * minus_s;
    for (int row = 0; row < 3; ++row) {
      for (int col = 0; col < 3; ++col) {
        M[3 * row + col] = m(row, col);
        K[3 * row + col] = kr(row, col);
        S[3 * row + col] = spin(row, col);
      }
      k[row] = k0[row];
    }
  }
  // The kick of a particle without force (the same map as Apply with zero force, rounded
  // differently; the kernels use this one for every such particle).
  // T is double, or V4 in the AVX2 kernels: the same operations in the same order per lane.
  template <class T>
  [[gnu::always_inline]] void ApplyFree(const T& x, const T& y, const T& z, T& vx, T& vy, T& vz,
                                        T& wx, T& wy, T& wz) const {
    const T ux = M[0] * vx + M[1] * vy + M[2] * vz + (K[0] * x + K[1] * y + K[2] * z) + k[0];
    const T uy = M[3] * vx + M[4] * vy + M[5] * vz + (K[3] * x + K[4] * y + K[5] * z) + k[1];
    const T uz = M[6] * vx + M[7] * vy + M[8] * vz + (K[6] * x + K[7] * y + K[8] * z) + k[2];
    vx = ux;
    vy = uy;
    vz = uz;
    const T qx = S[0] * wx + S[1] * wy + S[2] * wz;
    const T qy = S[3] * wx + S[4] * wy + S[5] * wz;
    const T qz = S[6] * wx + S[7] * wy + S[8] * wz;
    wx = qx;
    wy = qy;
    wz = qz;
  }
  // f = F / m and t = h T / I (zeros without force: adding them changes no bit).
  template <class T>
  [[gnu::always_inline]] void Apply(const T& x, const T& y, const T& z, T& vx, T& vy, T& vz, T& wx,
                                    T& wy, T& wz, const T& fx, const T& fy, const T& fz,
                                    const T& tx, const T& ty, const T& tz) const {
    const T rx = x - ax, ry = y - ay, rz = z - az;
    const T od = ox * rx + oy * ry + oz * rz;
    const T accx = gx + (o2 * rx - od * ox) + fx;
    const T accy = gy + (o2 * ry - od * oy) + fy;
    const T accz = gz + (o2 * rz - od * oz) + fz;
    const T cx = vx - (by * vz - bz * vy) + h * accx;
    const T cy = vy - (bz * vx - bx * vz) + h * accy;
    const T cz = vz - (bx * vy - by * vx) + h * accz;
    const T bc = bx * cx + by * cy + bz * cz;
    vx = (cx + bc * bx - (by * cz - bz * cy)) * inv_b;
    vy = (cy + bc * by - (bz * cx - bx * cz)) * inv_b;
    vz = (cz + bc * bz - (bx * cy - by * cx)) * inv_b;
    const T dx = wx - (sy * wz - sz * wy) + tx;
    const T dy = wy - (sz * wx - sx * wz) + ty;
    const T dz = wz - (sx * wy - sy * wx) + tz;
    const T sd = sx * dx + sy * dy + sz * dz;
    wx = (dx + sd * sx - (sy * dz - sz * dy)) * inv_s;
    wy = (dy + sd * sy - (sz * dx - sx * dz)) * inv_s;
    wz = (dz + sd * sz - (sx * dy - sy * dx)) * inv_s;
  }
};

// One kick of h for particle i: v += h (F/m + g + frame terms), w += h T/I (with the Coriolis
// terms by the implicit midpoint rule). Shared by the separate kick and the fused kick-drift pass
// so that both give the same bits.
struct Kicker {
  double h = 0, gx = 0, gy = 0, gz = 0;
  bool rotating = false;
  FrameKick frame;
  double *VX, *VY, *VZ, *WX, *WY, *WZ;
  const double *FX, *FY, *FZ, *TX, *TY, *TZ, *IM, *II, *X, *Y, *Z;

  // Without force and torque (has_force 0) the kick is gravity only, the same bits as with
  // zero forces: v + h g + h 0 = v + h g, w + h 0 = w.
  void Plain(int i, bool with_force) const {
    double vx = VX[i] + h * gx, vy = VY[i] + h * gy, vz = VZ[i] + h * gz;
    if (with_force) {
      const double im = IM[i], ii = II[i];
      vx += h * FX[i] * im;
      vy += h * FY[i] * im;
      vz += h * FZ[i] * im;
      WX[i] += h * TX[i] * ii;
      WY[i] += h * TY[i] * ii;
      WZ[i] += h * TZ[i] * ii;
    }
    VX[i] = vx;
    VY[i] = vy;
    VZ[i] = vz;
  }
  // The kick of a particle with a force (those without take the frame kernels).
  void Rotating(int i) const {
    const double im = IM[i], hi = h * II[i];
    frame.Apply(X[i], Y[i], Z[i], VX[i], VY[i], VZ[i], WX[i], WY[i], WZ[i], FX[i] * im, FY[i] * im,
                FZ[i] * im, hi * TX[i], hi * TY[i], hi * TZ[i]);
  }
};

}  // namespace

namespace {
Kicker MakeKicker(const EngineOptions& opt, double h, std::vector<double>& vx,
                  std::vector<double>& vy, std::vector<double>& vz, std::vector<double>& wx,
                  std::vector<double>& wy, std::vector<double>& wz, const std::vector<double>& fx,
                  const std::vector<double>& fy, const std::vector<double>& fz,
                  const std::vector<double>& tx, const std::vector<double>& ty,
                  const std::vector<double>& tz, const std::vector<double>& inv_mass,
                  const std::vector<double>& inv_inertia, const std::vector<double>& x,
                  const std::vector<double>& y, const std::vector<double>& z) {
  Kicker k;
  k.h = h;
  k.gx = opt.gravity.x();
  k.gy = opt.gravity.y();
  k.gz = opt.gravity.z();
  k.rotating = opt.frame_omega.squaredNorm() > 0;
  k.frame = FrameKick(opt, h);
  k.VX = vx.data();
  k.VY = vy.data();
  k.VZ = vz.data();
  k.WX = wx.data();
  k.WY = wy.data();
  k.WZ = wz.data();
  k.FX = fx.data();
  k.FY = fy.data();
  k.FZ = fz.data();
  k.TX = tx.data();
  k.TY = ty.data();
  k.TZ = tz.data();
  k.IM = inv_mass.data();
  k.II = inv_inertia.data();
  k.X = x.data();
  k.Y = y.data();
  k.Z = z.data();
  return k;
}
}  // namespace

void Engine::Impl::ThrowNonFinite() {
  // The lowest id over the ranks, so that every rank reports the same particle.
  double first = std::numeric_limits<double>::infinity();
  for (int i = 0; i < own_end; ++i) {
    if (!std::isfinite(x[i] + y[i] + z[i] + vx[i] + vy[i] + vz[i] + wx[i] + wy[i] + wz[i])) {
      first = std::min(first, static_cast<double>(id[i]));
    }
  }
  first = ranks.Min(first);
  CHUTELAB_CHECK(std::isfinite(first), "non-finite state reported but not found");
  throw InputError("dem: particle id " + std::to_string(static_cast<std::int64_t>(first)) +
                   " has a non-finite position, velocity or spin at step " + std::to_string(step) +
                   " (t = " + Fmt(time) +
                   " s); the time step is probably too large for the stiffness");
}

namespace {

// The arrays and constants of the kick-and-drift kernels (Kicks, below).
struct GravityDrift {
  double *X, *Y, *Z, *UX, *UY, *UZ, *WX, *WY, *WZ;
  const std::uint8_t* HF;
  double dt;
  double hg[3], hg2[3], drift[3], lo[3], hi[3];
  bool check_z;
  FrameKick frame;  // for the frame kernels
  // Up to four removal half-spaces (the others never hold a particle): (r - point) . normal > 0.
  double sink_point[4][3] = {}, sink_normal[4][3] = {};
  int sinks = 0;  // how many of the four are sinks (the AVX2 kernel skips the others)
  // The forces, for the AVX2 kernel that also kicks the particles with a force.
  const double *FX, *FY, *FZ, *TX, *TY, *TZ, *IM, *II;
};

struct DriftMaxima {
  double v2 = 0, u2 = 0;  // speed, and speed relative to the drift
  double finite_sum = 0;  // non-finite if any position or velocity is
  double leaving = 0;     // particles out of the box
  void Merge(const DriftMaxima& o) {
    v2 = std::max(v2, o.v2);
    u2 = std::max(u2, o.u2);
    finite_sum += o.finite_sum;
    leaving += o.leaving;
  }
};

// The kicks of the particles without force (has_force 0; the others were kicked already) over
// [begin, end): gravity only (kFrame false: v + h g, kKicks = 1 and the second kick in hg2), or
// kKicks kicks in the rotating frame (FrameKick::ApplyFree); then, with kDrift, the drift of
// all and the checks: speeds, finiteness, and the particles outside the box or, in the frame
// kernel, beyond up to four sinks. Kick (the closing half kick of velocity Verlet) uses the same
// kernels, so a particle's kicks are the same bits however the steps are split into Step calls.
template <bool kFrame, int kKicks, bool kDrift>
[[gnu::always_inline]] inline DriftMaxima Kicks(const GravityDrift& g, int begin, int end) {
  double* __restrict X = g.X;
  double* __restrict Y = g.Y;
  double* __restrict Z = g.Z;
  double* __restrict UX = g.UX;
  double* __restrict UY = g.UY;
  double* __restrict UZ = g.UZ;
  double* __restrict WX = g.WX;
  double* __restrict WY = g.WY;
  double* __restrict WZ = g.WZ;
  const std::uint8_t* __restrict HF = g.HF;
  const FrameKick kick = g.frame;
  const double dt = g.dt;
  const double hgx = g.hg[0], hgy = g.hg[1], hgz = g.hg[2];
  const double hgx2 = g.hg2[0], hgy2 = g.hg2[1], hgz2 = g.hg2[2];
  const double drift_x = g.drift[0], drift_y = g.drift[1], drift_z = g.drift[2];
  const double lox = g.lo[0], loy = g.lo[1], loz = g.lo[2];
  const double hix = g.hi[0], hiy = g.hi[1], hiz = g.hi[2];
  const double check_z = g.check_z ? 1.0 : 0.0;
  double max_v2 = 0, max_u2 = 0, finite_sum = 0, leaving = 0;
#pragma omp simd reduction(max : max_v2, max_u2) reduction(+ : finite_sum, leaving)
  for (int i = begin; i < end; ++i) {
    const double x = X[i], y = Y[i], z = Z[i];
    double vx = UX[i], vy = UY[i], vz = UZ[i];
    const bool done = HF[i] != 0;
    double spin = 0;
    if constexpr (kFrame) {
      double wx = WX[i], wy = WY[i], wz = WZ[i];
      double kvx = vx, kvy = vy, kvz = vz, kwx = wx, kwy = wy, kwz = wz;
      for (int n = 0; n < kKicks; ++n) kick.ApplyFree(x, y, z, kvx, kvy, kvz, kwx, kwy, kwz);
      vx = done ? vx : kvx;
      vy = done ? vy : kvy;
      vz = done ? vz : kvz;
      wx = done ? wx : kwx;
      wy = done ? wy : kwy;
      wz = done ? wz : kwz;
      WX[i] = wx;
      WY[i] = wy;
      WZ[i] = wz;
      spin = wx + wy + wz;
    } else {
      double gx = vx + hgx, gy = vy + hgy, gz = vz + hgz;
      gx += hgx2;
      gy += hgy2;
      gz += hgz2;
      vx = done ? vx : gx;
      vy = done ? vy : gy;
      vz = done ? vz : gz;
    }
    UX[i] = vx;
    UY[i] = vy;
    UZ[i] = vz;
    if constexpr (kDrift) {
      const double px = x + dt * vx, py = y + dt * vy, pz = z + dt * vz;
      X[i] = px;
      Y[i] = py;
      Z[i] = pz;
      finite_sum += px + py + pz + vx + vy + vz + spin;
      max_v2 = std::max(max_v2, vx * vx + vy * vy + vz * vz);
      const double rx = vx - drift_x, ry = vy - drift_y, rz = vz - drift_z;
      max_u2 = std::max(max_u2, rx * rx + ry * ry + rz * rz);
      const double out_xy = (px < lox) | (px >= hix) | (py < loy) | (py >= hiy) ? 1.0 : 0.0;
      const double out_z = (pz < loz) | (pz >= hiz) ? check_z : 0.0;
      double out = std::max(out_xy, out_z);
      if constexpr (kFrame) {
        for (int s = 0; s < 4; ++s) {
          const double* q = g.sink_point[s];
          const double* n = g.sink_normal[s];
          const double beyond = (px - q[0]) * n[0] + (py - q[1]) * n[1] + (pz - q[2]) * n[2];
          out = std::max(out, beyond > 0 ? 1.0 : 0.0);
        }
      }
      leaving += out;  // each particle outside once
    } else {
      finite_sum += vx + vy + vz + spin;
    }
  }
  DriftMaxima m;
  m.v2 = max_v2;
  m.u2 = max_u2;
  m.finite_sum = finite_sum;
  m.leaving = leaving;
  return m;
}

// The instances, each with a clone for AVX2 machines chosen at run time.
#define CHUTELAB_DEM_KERNEL(name, frame, kicks, drift)                          \
  __attribute__((target_clones("arch=x86-64-v3", "default"))) DriftMaxima name( \
      const GravityDrift& g, int begin, int end) {                              \
    return Kicks<frame, kicks, drift>(g, begin, end);                           \
  }
CHUTELAB_DEM_KERNEL(GravityKickAndDrift, false, 1, true)
CHUTELAB_DEM_KERNEL(FrameKicksAndDrift1, true, 1, true)
CHUTELAB_DEM_KERNEL(FrameKicksAndDrift2, true, 2, true)
CHUTELAB_DEM_KERNEL(FrameKickOnly, true, 1, false)
#undef CHUTELAB_DEM_KERNEL

// Four doubles (a ymm register in the AVX2 kernel), and a lane mask of a comparison.
typedef double V4 __attribute__((vector_size(32)));
typedef std::int64_t M4 __attribute__((vector_size(32)));

[[gnu::always_inline]] __attribute__((target("avx2"))) inline V4 Load4(const double* p) {
  V4 v;
  std::memcpy(&v, p, sizeof v);
  return v;
}

[[gnu::always_inline]] __attribute__((target("avx2"))) inline void Store4(double* p, const V4& v) {
  std::memcpy(p, &v, sizeof v);
}

// The frame kernels (Kicks<true, kKicks, kDrift>) on four particles at a time with AVX2: each
// lane does the scalar kernel's operations in its order (FrameKick's templates on V4, the
// selects as blends), so the bits are the same. With kForce the particles with a force get their
// kicks here too, FrameKick::Apply as Kicker::Rotating gives them, instead of before the kernel
// (a particle's kicks read and write only its own values, so the order between particles does
// not matter). Returns the end of the particles done, a multiple of four from begin; the caller
// does the rest with the scalar kernel and merges the maxima into m.
template <int kKicks, bool kDrift, bool kForce>
__attribute__((target("avx2"))) int FrameKicksAvx2(const GravityDrift& g, int begin, int end,
                                                   DriftMaxima& m) {
  double* __restrict X = g.X;
  double* __restrict Y = g.Y;
  double* __restrict Z = g.Z;
  double* __restrict UX = g.UX;
  double* __restrict UY = g.UY;
  double* __restrict UZ = g.UZ;
  double* __restrict WX = g.WX;
  double* __restrict WY = g.WY;
  double* __restrict WZ = g.WZ;
  const std::uint8_t* __restrict HF = g.HF;
  const FrameKick& kick = g.frame;
  const double dt = g.dt, h = g.frame.h;
  const V4 one = {1, 1, 1, 1}, zero = {0, 0, 0, 0};
  const V4 check_z = g.check_z ? one : zero;
  V4 max_v2 = zero, max_u2 = zero, finite_sum = zero, leaving = zero;
  int i = begin;
  for (; i + 4 <= end; i += 4) {
    const V4 x = Load4(X + i), y = Load4(Y + i), z = Load4(Z + i);
    V4 vx = Load4(UX + i), vy = Load4(UY + i), vz = Load4(UZ + i);
    V4 wx = Load4(WX + i), wy = Load4(WY + i), wz = Load4(WZ + i);
    std::uint32_t flags;
    std::memcpy(&flags, HF + i, sizeof flags);
    const V4 has_force = _mm256_cvtepi32_pd(_mm_cvtepu8_epi32(_mm_cvtsi32_si128(flags)));
    const M4 done = has_force != zero;
    // Each kick only where a lane keeps it (a dense bed has runs of particles with a force).
    const int with_force = _mm256_movemask_pd(_mm256_castsi256_pd((__m256i)done));
    V4 kvx = vx, kvy = vy, kvz = vz, kwx = wx, kwy = wy, kwz = wz;
    if (with_force != 15) {
      for (int n = 0; n < kKicks; ++n) kick.ApplyFree(x, y, z, kvx, kvy, kvz, kwx, kwy, kwz);
    }
    if (kForce && with_force != 0) {
      // Kicker::Rotating's arguments: F / m and (h / I) T.
      const V4 im = Load4(g.IM + i), hi = h * Load4(g.II + i);
      const V4 fx = Load4(g.FX + i) * im, fy = Load4(g.FY + i) * im, fz = Load4(g.FZ + i) * im;
      const V4 tx = hi * Load4(g.TX + i), ty = hi * Load4(g.TY + i), tz = hi * Load4(g.TZ + i);
      for (int n = 0; n < kKicks; ++n) {
        kick.Apply(x, y, z, vx, vy, vz, wx, wy, wz, fx, fy, fz, tx, ty, tz);
      }
    }
    vx = done ? vx : kvx;
    vy = done ? vy : kvy;
    vz = done ? vz : kvz;
    wx = done ? wx : kwx;
    wy = done ? wy : kwy;
    wz = done ? wz : kwz;
    Store4(WX + i, wx);
    Store4(WY + i, wy);
    Store4(WZ + i, wz);
    Store4(UX + i, vx);
    Store4(UY + i, vy);
    Store4(UZ + i, vz);
    const V4 spin = wx + wy + wz;
    if constexpr (kDrift) {
      const V4 px = x + dt * vx, py = y + dt * vy, pz = z + dt * vz;
      Store4(X + i, px);
      Store4(Y + i, py);
      Store4(Z + i, pz);
      finite_sum += px + py + pz + vx + vy + vz + spin;
      const V4 v2 = vx * vx + vy * vy + vz * vz;
      max_v2 = max_v2 < v2 ? v2 : max_v2;  // std::max(max_v2, v2)
      const V4 rx = vx - g.drift[0], ry = vy - g.drift[1], rz = vz - g.drift[2];
      const V4 u2 = rx * rx + ry * ry + rz * rz;
      max_u2 = max_u2 < u2 ? u2 : max_u2;
      const V4 out_xy =
          (px < g.lo[0]) | (px >= g.hi[0]) | (py < g.lo[1]) | (py >= g.hi[1]) ? one : zero;
      const V4 out_z = (pz < g.lo[2]) | (pz >= g.hi[2]) ? check_z : zero;
      V4 out = out_xy < out_z ? out_z : out_xy;  // std::max(out_xy, out_z)
      for (int s = 0; s < g.sinks; ++s) {
        const double* q = g.sink_point[s];
        const double* n = g.sink_normal[s];
        const V4 beyond = (px - q[0]) * n[0] + (py - q[1]) * n[1] + (pz - q[2]) * n[2];
        out = beyond > 0 ? one : out;  // std::max(out, beyond > 0 ? 1.0 : 0.0)
      }
      leaving += out;
    } else {
      finite_sum += vx + vy + vz + spin;
    }
  }
  // The lanes' sums and maxima (the sums count particles or only test finiteness, so their
  // order does not matter).
  DriftMaxima lanes;
  for (int l = 0; l < 4; ++l) {
    lanes.v2 = std::max(lanes.v2, max_v2[l]);
    lanes.u2 = std::max(lanes.u2, max_u2[l]);
    lanes.finite_sum += finite_sum[l];
    lanes.leaving += leaving[l];
  }
  m.Merge(lanes);
  return i;
}

// The kernels' arrays and constants for `kicks` kicks of h and the drift of this step.
GravityDrift MakeDrift(Engine::Impl& d, const Kicker& kicker, int kicks, double h) {
  GravityDrift g;
  g.X = d.x.data();
  g.Y = d.y.data();
  g.Z = d.z.data();
  g.UX = d.vx.data();
  g.UY = d.vy.data();
  g.UZ = d.vz.data();
  g.WX = d.wx.data();
  g.WY = d.wy.data();
  g.WZ = d.wz.data();
  g.HF = d.has_force.data();
  g.dt = d.opt.dt;
  for (int k = 0; k < 3; ++k) {
    const double hg = kicker.h * Eigen::Vector3d(kicker.gx, kicker.gy, kicker.gz)[k];
    g.hg[k] = hg;
    // The second kick adds h g again, or an exact zero (the same bits, and no branch).
    g.hg2[k] = kicks == 2 ? hg : 0.0;
    g.drift[k] = d.drift_velocity[k];
    g.lo[k] = d.opt.box_lo[k];
    g.hi[k] = d.opt.box_hi[k];
  }
  g.check_z = !d.opt.periodic_z;
  g.frame = FrameKick(d.opt, h);
  g.sinks = static_cast<int>(std::min<std::size_t>(4, d.sinks.size()));
  for (int s = 0; s < g.sinks; ++s) {
    for (int k = 0; k < 3; ++k) {
      g.sink_point[s][k] = d.sinks[s].point[k];
      g.sink_normal[s][k] = d.sinks[s].normal[k];
    }
  }
  g.FX = d.fx.data();
  g.FY = d.fy.data();
  g.FZ = d.fz.data();
  g.TX = d.tx.data();
  g.TY = d.ty.data();
  g.TZ = d.tz.data();
  g.IM = d.inv_mass.data();
  g.II = d.inv_inertia.data();
  return g;
}

}  // namespace

void Engine::Impl::Kick(double h) {
  // The same kicks as KickDriftAndCheck gives each particle (see FrameKicks).
  const Kicker k = MakeKicker(opt, h, vx, vy, vz, wx, wy, wz, fx, fy, fz, tx, ty, tz, inv_mass,
                              inv_inertia, x, y, z);
  const std::uint8_t* HF = has_force.data();
  Partition();
  const int np = static_cast<int>(parts.size());
  const bool gravity_only = !k.rotating && sinks.empty();
  const GravityDrift g = MakeDrift(*this, k, 1, h);
  static const bool avx2 = __builtin_cpu_supports("avx2");
#pragma omp parallel num_threads(np)
  for (int p = omp_get_thread_num(); p < np; p += omp_get_num_threads()) {
    const int begin = part_begin[p], end = part_begin[p + 1];
    if (gravity_only) {
      for (int i = begin; i < end; ++i) k.Plain(i, HF[i] != 0);
      continue;
    }
    if (zero_all) {
      for (int i = begin; i < end; ++i) k.rotating ? k.Rotating(i) : k.Plain(i, true);
    } else {
      for (const int i : parts[p].dirty) k.rotating ? k.Rotating(i) : k.Plain(i, true);
    }
    DriftMaxima unused;
    const int rest = avx2 ? FrameKicksAvx2<1, false, false>(g, begin, end, unused) : begin;
    FrameKickOnly(g, rest, end);
  }
}

void Engine::Impl::KickDriftAndCheck(int kicks, double h) {
  const double start = omp_get_wtime();
  const int count = static_cast<int>(n());
  const double dt = opt.dt;
  const Kicker kicker = MakeKicker(opt, h, vx, vy, vz, wx, wy, wz, fx, fy, fz, tx, ty, tz, inv_mass,
                                   inv_inertia, x, y, z);
  const double* X = x.data();
  const double* Y = y.data();
  const double* Z = z.data();
  const double* WX = wx.data();
  const double* WY = wy.data();
  const double* WZ = wz.data();
  const int nsink = static_cast<int>(sinks.size());
  const Sink* SK = sinks.data();
  const Eigen::Vector3d lo = opt.box_lo, hi = opt.box_hi;
  const bool rotating = kicker.rotating;
  // Displacement from the drifting reference; speed, and speed relative to the drift.
  double max_v2 = 0, max_u2 = 0;
  int bad = 0;
  std::int64_t leaving = 0;
  Partition();
  const int np = static_cast<int>(parts.size());
  const GravityDrift g = MakeDrift(*this, kicker, kicks, h);
  // Without rotation or sinks: the gravity-only kernel. Otherwise the frame kernel, and the sinks
  // checked after it. Either way the particles with a force (in the dirty lists) get their kicks
  // first, and the kernel leaves them as they are; except that in the rotating frame with AVX2
  // the vector kernel kicks them itself (has_force marks the dirty lists' particles; after a
  // rebuild, when every particle may hold a force, the scalar kicks as before): in the paper's
  // bed the scalar kicks, scattered by the list, took 18 % of a step against the kernel's 26 %
  // (issue 30; bench/RESULTS.md). A non-finite value anywhere makes the sum non-finite.
  const bool gravity_only = !rotating && nsink == 0;
  static const bool avx2 = __builtin_cpu_supports("avx2");
  const bool fused = avx2 && rotating && !zero_all;
  const std::uint8_t* HF = has_force.data();
  DriftMaxima m;
#pragma omp parallel num_threads(np)
  {
    const int t = omp_get_thread_num(), nt = omp_get_num_threads();
    DriftMaxima mine;
    for (int k = t; k < np; k += nt) {
      const double part_start = omp_get_wtime();
      const int begin = part_begin[k], end = part_begin[k + 1];
      double spins = 0;  // without rotation, spins change only with a torque
      auto kick = [&](int i) {
        for (int m_kick = 0; m_kick < kicks; ++m_kick) {
          rotating ? kicker.Rotating(i) : kicker.Plain(i, true);
        }
        spins += WX[i] + WY[i] + WZ[i];
      };
      if (zero_all) {
        for (int i = begin; i < end; ++i) kick(i);  // every particle may hold a force
      } else if (!fused) {
        for (const int i : parts[k].dirty) kick(i);
      }
      if (gravity_only) {
        mine.Merge(GravityKickAndDrift(g, begin, end));
      } else {
        DriftMaxima part;
        int rest = begin;  // the particles from here take the scalar kernel
        if (avx2) {
          if (fused) {
            rest = kicks == 2 ? FrameKicksAvx2<2, true, true>(g, begin, end, part)
                              : FrameKicksAvx2<1, true, true>(g, begin, end, part);
            for (int i = rest; i < end; ++i) {
              if (HF[i]) kick(i);  // the scalar kernel leaves these to the kicks before it
            }
          } else {
            rest = kicks == 2 ? FrameKicksAvx2<2, true, false>(g, begin, end, part)
                              : FrameKicksAvx2<1, true, false>(g, begin, end, part);
          }
        }
        part.Merge(kicks == 2 ? FrameKicksAndDrift2(g, rest, end)
                              : FrameKicksAndDrift1(g, rest, end));
        if (nsink > 4) {
          // The kernel checks four sinks: count again with all of them (each particle once).
          part.leaving = 0;
          for (int i = begin; i < end; ++i) {
            const Eigen::Vector3d r(X[i], Y[i], Z[i]);
            bool out = r.x() < lo.x() || r.x() >= hi.x() || r.y() < lo.y() || r.y() >= hi.y() ||
                       (!opt.periodic_z && (r.z() < lo.z() || r.z() >= hi.z()));
            for (int s = 0; s < nsink && !out; ++s) {
              out = (r - SK[s].point).dot(SK[s].normal) > 0;
            }
            part.leaving += out ? 1.0 : 0.0;
          }
        }
        mine.Merge(part);
      }
      mine.finite_sum += spins;
      parts[k].busy += omp_get_wtime() - part_start;
    }
#pragma omp critical
    m.Merge(mine);
  }
  rank_busy += omp_get_wtime() - start;
  max_v2 = m.v2;
  max_u2 = m.u2;
  leaving = std::llround(m.leaving);
  if (!std::isfinite(m.finite_sum)) bad = 1;
  if (distributed()) {
    // One trade: the maxima, the leavers (exact in a double) and the finiteness, with the
    // ghosts' new state for the next force evaluation.
    const std::array<double, 4> all =
        TradeGhostsAndMaxima({max_v2, max_u2, static_cast<double>(leaving), bad ? 1.0 : 0.0});
    max_v2 = all[0];
    max_u2 = all[1];
    leaving = std::llround(all[2]);
    bad = all[3] > 0;
  }
  stats.max_speed = std::sqrt(max_v2);
  time += dt;
  ++step;
  stats.seconds.integrate += omp_get_wtime() - start;
  if (bad) ThrowNonFinite();
  // Those counted already stay outside (they move on); more outside means new ones left. A
  // crowd of leavers is removed at once, the others at the next rebuild or at the end of Step.
  if (leaving > pending_gone) {
    MarkLeaving();
    const std::int64_t all = distributed() ? total : count;
    if (pending_gone > std::max<std::int64_t>(64, all / 32)) need_rebuild = true;
  }
  const double half_skin = 0.5 * opt.skin;
  moved_since_active += dt * std::sqrt(max_u2);
  moved_since_walls += dt * std::sqrt(max_v2);
  moved_since_rebuild += dt * std::sqrt(max_v2);
  deviation_bound += dt * std::sqrt(max_u2);
  if (deviation_bound > half_skin) {
    deviation_bound = MaxDeviation();
    if (deviation_bound > half_skin) need_rebuild = true;
  }
  // Positions are wrapped into a periodic box at rebuilds: one at least every ten skins.
  if (opt.periodic_z && moved_since_rebuild > 10 * opt.skin) need_rebuild = true;
  if (need_rebuild) Rebuild();
}

double Engine::Impl::MaxDeviation() const {
  // The reference positions drift with drift_velocity from the rebuild.
  const double tau = static_cast<double>(step - rebuild_step) * opt.dt;
  const double sx = drift_velocity.x() * tau, sy = drift_velocity.y() * tau,
               sz = drift_velocity.z() * tau;
  const int begin = 0, end = own_end;
  const double* X = x.data();
  const double* Y = y.data();
  const double* Z = z.data();
  const double* X0 = x0.data();
  const double* Y0 = y0.data();
  const double* Z0 = z0.data();
  double max_d2 = 0;
#pragma omp parallel for simd schedule(static) if (end - begin > opt.parallel_min_particles) \
    reduction(max                                                                            \
              : max_d2)
  for (int i = begin; i < end; ++i) {
    const double dx = X[i] - (X0[i] + sx), dy = Y[i] - (Y0[i] + sy), dz = Z[i] - (Z0[i] + sz);
    max_d2 = std::max(max_d2, dx * dx + dy * dy + dz * dz);
  }
  return std::sqrt(ranks.Max(max_d2));
}

void Engine::Impl::MarkLeaving() {
  // Each rank lists its leavers (sink, or -1 for escaped, and mass); the counts take them in
  // the order of one process, so the sums are its bits.
  const Eigen::Vector3d lo = opt.box_lo, hi = opt.box_hi;
  std::vector<double> left;
  for (int i = 0; i < own_end; ++i) {
    if (gone[i]) continue;
    const Eigen::Vector3d r(x[i], y[i], z[i]);
    bool out = r.x() < lo.x() || r.x() >= hi.x() || r.y() < lo.y() || r.y() >= hi.y();
    if (!opt.periodic_z) out = out || r.z() < lo.z() || r.z() >= hi.z();
    // A particle is marked the step after it crosses a sink, microns past it and inside the
    // box; one already outside the box was thrown there in one step (a blown-up contact):
    // escaped, whatever sink plane it also passed.
    int sink = -1;
    for (std::size_t k = 0; k < sinks.size() && sink < 0 && !out; ++k) {
      if ((r - sinks[k].point).dot(sinks[k].normal) > 0) sink = static_cast<int>(k);
    }
    if (sink < 0 && !out) continue;
    left.push_back(sink);
    left.push_back(mass[i]);
    gone[i] = 1;
  }
  left = ranks.Gather(left, /*everywhere=*/true);
  for (std::size_t k = 0; k + 1 < left.size(); k += 2) {
    const int sink = static_cast<int>(left[k]);
    if (sink >= 0) {
      ++sink_counts[sink].particles;
      sink_counts[sink].mass += left[k + 1];
    } else {
      ++stats.escaped;
    }
    ++pending_gone;
  }
}

void Engine::Impl::RemoveGone() {
  // History of the surviving pairs is carried by ids through the rebuild that follows.
  const std::size_t count = n();
  const std::vector<std::uint8_t> drop = gone;  // gone is compacted with the others
  ForEachPerParticleArray([&](auto& v, std::size_t stride) {
    std::size_t k = 0;
    for (std::size_t i = 0; i < count; ++i) {
      if (drop[i]) continue;
      if (k != i) std::copy_n(v.begin() + i * stride, stride, v.begin() + k * stride);
      ++k;
    }
    v.resize(k * stride);
  });
  pending_gone = 0;
  own_end = static_cast<int>(n());
}

void Engine::Step(std::int64_t steps) {
  auto& d = *impl_;
  if (steps <= 0) return;
  const double dt = d.opt.dt;
  if (d.opt.integrator == Integrator::kSymplecticEuler) {
    for (std::int64_t s = 0; s < steps; ++s) {
      if (d.need_rebuild) d.Rebuild();
      d.ComputeForces();
      d.KickDriftAndCheck(1, dt);
      ++d.stats.steps;
    }
    if (d.pending_gone > 0) d.Rebuild();  // between calls, no particle that left remains
    return;
  }
  // Velocity Verlet: the closing half kick of a step and the opening one of the next use the
  // same forces, so they run in one pass with the drift (the same operations as kick, kick,
  // drift). A Step() call ends with its closing half kick, so the state between calls is the same
  // whatever the split.
  if (d.need_rebuild) d.Rebuild();
  if (!d.forces_valid) d.ComputeForces();
  for (std::int64_t s = 0; s < steps; ++s) {
    d.KickDriftAndCheck(s == 0 ? 1 : 2, 0.5 * dt);
    d.ComputeForces();
    ++d.stats.steps;
  }
  d.Kick(0.5 * dt);
  if (d.pending_gone > 0) d.Rebuild();  // between calls, no particle that left remains
}

}  // namespace chutelab::dem
