// The contact kernels: the forces of the listed pairs in contact and of the wall contacts.
#include <immintrin.h>

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <vector>

#include "engine_impl.h"

namespace chutelab::dem {

using internal::ActivePair;
using internal::Coef;
using internal::NearestImage;
using internal::SquaredDistance4;
using internal::WallContact;

namespace {

// The LIGGGHTS law (TangentialModel::kHistorySpringCap) for the advanced spring (sx, sy, sz):
// sticking while k_t |s| <= mu f_n, with the dashpot; sliding beyond, at mu f_n along the spring
// and without the dashpot, the spring shortened to match. Writes the spring into s, the force
// into f.
[[gnu::always_inline]] inline void SpringCappedForce(const Coef& c, double eta_t, double fn,
                                                     const double vt[3], double sx, double sy,
                                                     double sz, double s[3], double f[3]) {
  const double spring2 = c.k_t * c.k_t * (sx * sx + sy * sy + sz * sz);
  const double cap = c.mu * fn;
  if (spring2 > cap * cap) {
    const double scale = cap / std::sqrt(spring2);
    sx *= scale;
    sy *= scale;
    sz *= scale;
    f[0] = -c.k_t * sx;
    f[1] = -c.k_t * sy;
    f[2] = -c.k_t * sz;
  } else {
    f[0] = -c.k_t * sx - eta_t * vt[0];
    f[1] = -c.k_t * sy - eta_t * vt[1];
    f[2] = -c.k_t * sz - eta_t * vt[2];
  }
  s[0] = sx;
  s[1] = sy;
  s[2] = sz;
}

// The tangential spring of one contact (particle-particle and particle-wall alike): turned with
// the contact plane keeping its length, advanced by the slip v_t dt, and, while sliding,
// shortened so that k_t |s| + eta_t v_t matches the Coulomb cap mu f_n (or, with
// c.spring_cap, as SpringCappedForce). Returns the tangential force; `s` is updated in place and
// `old2` receives |s|^2 before the step (energy tally).
[[gnu::always_inline]] inline void TangentialSpring(const Coef& c, double eta_t, double fn,
                                                    const double n[3], const double vt[3],
                                                    double dt, double s[3], double f[3],
                                                    double* old2) {
  double sx = s[0], sy = s[1], sz = s[2];
  *old2 = sx * sx + sy * sy + sz * sz;
  if (*old2 > 0) {
    const double sn = sx * n[0] + sy * n[1] + sz * n[2];
    sx -= sn * n[0];
    sy -= sn * n[1];
    sz -= sn * n[2];
    const double new2 = sx * sx + sy * sy + sz * sz;
    if (new2 > 0) {
      const double scale = std::sqrt(*old2 / new2);
      sx *= scale;
      sy *= scale;
      sz *= scale;
    }
  }
  sx += vt[0] * dt;
  sy += vt[1] * dt;
  sz += vt[2] * dt;
  if (c.spring_cap) {
    SpringCappedForce(c, eta_t, fn, vt, sx, sy, sz, s, f);
    return;
  }
  double ftx = -c.k_t * sx - eta_t * vt[0];
  double fty = -c.k_t * sy - eta_t * vt[1];
  double ftz = -c.k_t * sz - eta_t * vt[2];
  const double ft2 = ftx * ftx + fty * fty + ftz * ftz;
  const double cap = c.mu * fn;
  if (ft2 > cap * cap) {
    // Sliding: cap the force and shorten the spring to match it.
    const double scale = cap / std::sqrt(ft2);
    ftx *= scale;
    fty *= scale;
    ftz *= scale;
    const double inv_k = 1.0 / c.k_t;
    sx = -(ftx + eta_t * vt[0]) * inv_k;
    sy = -(fty + eta_t * vt[1]) * inv_k;
    sz = -(ftz + eta_t * vt[2]) * inv_k;
  }
  s[0] = sx;
  s[1] = sy;
  s[2] = sz;
  f[0] = ftx;
  f[1] = fty;
  f[2] = ftz;
}

// The energy one contact's tangential force dissipates over the step (energy tally): its work on
// the slip at the mid-step velocities (vt advanced by e, the relative velocity change over half
// a step, and ew, that of r w), less the change of the spring energy (s now, old2 = |s|^2 before).
[[gnu::always_inline]] inline double TangentialDissipation(double k_t, const double n[3],
                                                           const double vt[3], const double e[3],
                                                           const double ew[3], const double ft[3],
                                                           const double s[3], double old2,
                                                           double dt) {
  const double nx = n[0], ny = n[1], nz = n[2];
  const double dn = e[0] * nx + e[1] * ny + e[2] * nz;
  const double ux = vt[0] + e[0] - dn * nx - (ew[1] * nz - ew[2] * ny);
  const double uy = vt[1] + e[1] - dn * ny - (ew[2] * nx - ew[0] * nz);
  const double uz = vt[2] + e[2] - dn * nz - (ew[0] * ny - ew[1] * nx);
  return -(ft[0] * ux + ft[1] * uy + ft[2] * uz) * dt -
         0.5 * k_t * (s[0] * s[0] + s[1] * s[1] + s[2] * s[2] - old2);
}

// The contact test of the pair walk: which active pairs touch (r2 < rs^2 as the force kernel
// decides it, NaN included) and which of those apart still hold a contact (TOUCH).
struct PairTest {
  const double *X, *Y, *Z, *R;
  const std::uint8_t* TOUCH;
  double len_z, half_z;
  int* hit;    // indices in the active list, ascending
  int* ended;  // the same
  int nhit = 0, nended = 0;
};

// One pair, branch-free (the outcome is not predictable: about one pair in fourteen touches).
template <bool kPeriodic>
[[gnu::always_inline]] inline void TestPair(PairTest& t, const ActivePair& q, int a) {
  const int i = q.i, j = q.j;
  const double dx = t.X[i] - t.X[j], dy = t.Y[i] - t.Y[j];
  double dz = t.Z[i] - t.Z[j];
  if constexpr (kPeriodic) dz = NearestImage(dz, t.len_z, t.half_z);
  const double r2 = dx * dx + dy * dy + dz * dz;
  const double rs = t.R[i] + t.R[j];
  const bool apart = r2 >= rs * rs;
  t.hit[t.nhit] = a;
  t.nhit += !apart;
  t.ended[t.nended] = a;
  t.nended += apart & (t.TOUCH[q.p] != 0);
}

// For each 4-bit set of lanes, the lanes in it in ascending order (the rest unused).
alignas(16) const __m128i kLanes[16] = {
    _mm_setr_epi32(0, 0, 0, 0), _mm_setr_epi32(0, 0, 0, 0), _mm_setr_epi32(1, 0, 0, 0),
    _mm_setr_epi32(0, 1, 0, 0), _mm_setr_epi32(2, 0, 0, 0), _mm_setr_epi32(0, 2, 0, 0),
    _mm_setr_epi32(1, 2, 0, 0), _mm_setr_epi32(0, 1, 2, 0), _mm_setr_epi32(3, 0, 0, 0),
    _mm_setr_epi32(0, 3, 0, 0), _mm_setr_epi32(1, 3, 0, 0), _mm_setr_epi32(0, 1, 3, 0),
    _mm_setr_epi32(2, 3, 0, 0), _mm_setr_epi32(0, 2, 3, 0), _mm_setr_epi32(1, 2, 3, 0),
    _mm_setr_epi32(0, 1, 2, 3)};

// The same on four pairs at a time, with the same operations per lane (so the same outcome);
// returns the pairs done (a multiple of four). The particles' values are loaded lane by lane. A
// packed x, y, z, r record per particle, copied after the drift, made this pass a little faster
// but the copy cost the drift as much.
template <bool kPeriodic>
__attribute__((target("avx2"))) int TestPairsAvx2(PairTest& t, const ActivePair* __restrict ACT,
                                                  int count) {
  const double* __restrict X = t.X;
  const double* __restrict Y = t.Y;
  const double* __restrict Z = t.Z;
  const double* __restrict R = t.R;
  const std::uint8_t* __restrict TOUCH = t.TOUCH;
  int* __restrict hit = t.hit;
  int nhit = t.nhit;
  int a = 0;
  for (; a + 4 <= count; a += 4) {
    const ActivePair &q0 = ACT[a], &q1 = ACT[a + 1], &q2 = ACT[a + 2], &q3 = ACT[a + 3];
#define CHUTELAB_LANES(V, k) _mm256_set_pd(V[q3.k], V[q2.k], V[q1.k], V[q0.k])
    const __m256d dx = _mm256_sub_pd(CHUTELAB_LANES(X, i), CHUTELAB_LANES(X, j));
    const __m256d dy = _mm256_sub_pd(CHUTELAB_LANES(Y, i), CHUTELAB_LANES(Y, j));
    __m256d dz = _mm256_sub_pd(CHUTELAB_LANES(Z, i), CHUTELAB_LANES(Z, j));
    const __m256d rs = _mm256_add_pd(CHUTELAB_LANES(R, i), CHUTELAB_LANES(R, j));
#undef CHUTELAB_LANES
    __m256d r2;
    SquaredDistance4<kPeriodic>(dx, dy, dz, t.len_z, t.half_z, r2);
    const int apart = _mm256_movemask_pd(_mm256_cmp_pd(r2, _mm256_mul_pd(rs, rs), _CMP_GE_OQ));
    // The lanes in contact, in order, in one store (the list has room for three more).
    const int in = ~apart & 15;
    _mm_storeu_si128(reinterpret_cast<__m128i*>(hit + nhit),
                     _mm_add_epi32(_mm_set1_epi32(a), kLanes[in]));
    nhit += __builtin_popcount(in);
    const int touch = (TOUCH[q0.p] != 0) | (TOUCH[q1.p] != 0) << 1 | (TOUCH[q2.p] != 0) << 2 |
                      (TOUCH[q3.p] != 0) << 3;
    if (const int end = apart & touch) {  // rare
      for (int l = 0; l < 4; ++l) {
        if ((end >> l) & 1) t.ended[t.nended++] = a + l;
      }
    }
  }
  t.nhit = nhit;
  return a;
}

// The contact forces of the listed contacts, four at a time (AVX2): the law of PairForces without
// the energy tally, with a tangential spring and the Coulomb cap on the force (not
// kHistorySpringCap). Each lane does the scalar kernel's operations in its order, the branches
// as selects (a lane computes both sides and keeps the one the scalar kernel takes), so the bits
// are the same. Returns the contacts done (a multiple of four); the caller does the rest.
struct ContactArgs {
  const double *X, *Y, *Z, *R, *VX, *VY, *VZ, *WX, *WY, *WZ, *M;
  double* S;
  std::uint8_t* TOUCH;
  const ActivePair* ACT;
  const int* HIT;
  int nhit, part_end;
  double len_z, half_z, dt, ox, oy, oz;
  Coef c;
};

template <bool kPeriodic, class Contact>
__attribute__((target("avx2"))) int ContactsAvx2(const ContactArgs& g,
                                                 std::vector<Contact>& contacts,
                                                 std::vector<int>& cross, double& max_overlap) {
  const double* __restrict X = g.X;
  const double* __restrict Y = g.Y;
  const double* __restrict Z = g.Z;
  const double* __restrict R = g.R;
  const double* __restrict VX = g.VX;
  const double* __restrict VY = g.VY;
  const double* __restrict VZ = g.VZ;
  const double* __restrict WX = g.WX;
  const double* __restrict WY = g.WY;
  const double* __restrict WZ = g.WZ;
  const double* __restrict M = g.M;
  double* __restrict S = g.S;
  const __m256d one = _mm256_set1_pd(1.0), zero = _mm256_setzero_pd();
  const __m256d sign = _mm256_set1_pd(-0.0);
  const __m256d k_n = _mm256_set1_pd(g.c.k_n), c_n = _mm256_set1_pd(g.c.c_n);
  const __m256d c_t = _mm256_set1_pd(g.c.c_t), mu = _mm256_set1_pd(g.c.mu);
  const __m256d minus_k_t = _mm256_set1_pd(-g.c.k_t), inv_k = _mm256_set1_pd(1.0 / g.c.k_t);
  const __m256d dt = _mm256_set1_pd(g.dt);
  const __m256d ox = _mm256_set1_pd(g.ox), oy = _mm256_set1_pd(g.oy), oz = _mm256_set1_pd(g.oz);
  // The lanes' results, read back one contact at a time in order.
  alignas(32) double out[10][4];
  int q = 0;
  for (; q + 4 <= g.nhit; q += 4) {
    const ActivePair& a0 = g.ACT[g.HIT[q]];
    const ActivePair& a1 = g.ACT[g.HIT[q + 1]];
    const ActivePair& a2 = g.ACT[g.HIT[q + 2]];
    const ActivePair& a3 = g.ACT[g.HIT[q + 3]];
#define CHUTELAB_LANES(V, k) _mm256_set_pd(V[a3.k], V[a2.k], V[a1.k], V[a0.k])
#define CHUTELAB_S(k) \
  _mm256_set_pd(S[3 * a3.p + k], S[3 * a2.p + k], S[3 * a1.p + k], S[3 * a0.p + k])
    const __m256d ri = CHUTELAB_LANES(R, i), rj = CHUTELAB_LANES(R, j);
    const __m256d dx = _mm256_sub_pd(CHUTELAB_LANES(X, i), CHUTELAB_LANES(X, j));
    const __m256d dy = _mm256_sub_pd(CHUTELAB_LANES(Y, i), CHUTELAB_LANES(Y, j));
    __m256d dz = _mm256_sub_pd(CHUTELAB_LANES(Z, i), CHUTELAB_LANES(Z, j));
    __m256d r2;
    SquaredDistance4<kPeriodic>(dx, dy, dz, g.len_z, g.half_z, r2);
    const __m256d rs = _mm256_add_pd(ri, rj);
    const __m256d r = _mm256_sqrt_pd(r2);
    const __m256d inv_r = _mm256_div_pd(one, r);
    const __m256d nx = _mm256_mul_pd(dx, inv_r), ny = _mm256_mul_pd(dy, inv_r),
                  nz = _mm256_mul_pd(dz, inv_r);
    const __m256d delta = _mm256_sub_pd(rs, r);
    const __m256d rvx = _mm256_sub_pd(CHUTELAB_LANES(VX, i), CHUTELAB_LANES(VX, j));
    const __m256d rvy = _mm256_sub_pd(CHUTELAB_LANES(VY, i), CHUTELAB_LANES(VY, j));
    const __m256d rvz = _mm256_sub_pd(CHUTELAB_LANES(VZ, i), CHUTELAB_LANES(VZ, j));
    const __m256d vn = _mm256_add_pd(_mm256_add_pd(_mm256_mul_pd(rvx, nx), _mm256_mul_pd(rvy, ny)),
                                     _mm256_mul_pd(rvz, nz));
    const __m256d mi = CHUTELAB_LANES(M, i), mj = CHUTELAB_LANES(M, j);
    const __m256d sqrt_m =
        _mm256_sqrt_pd(_mm256_div_pd(_mm256_mul_pd(mi, mj), _mm256_add_pd(mi, mj)));
    const __m256d fn_spring = _mm256_mul_pd(k_n, delta);
    __m256d fn = _mm256_sub_pd(fn_spring, _mm256_mul_pd(_mm256_mul_pd(c_n, sqrt_m), vn));
    fn = _mm256_blendv_pd(fn, zero, _mm256_cmp_pd(fn, zero, _CMP_LT_OQ));  // never attractive
    // slip of the contact points: v_rel - v_n n - (r_i w_i + r_j w_j) x n
    const __m256d swx = _mm256_add_pd(_mm256_mul_pd(ri, _mm256_sub_pd(CHUTELAB_LANES(WX, i), ox)),
                                      _mm256_mul_pd(rj, _mm256_sub_pd(CHUTELAB_LANES(WX, j), ox)));
    const __m256d swy = _mm256_add_pd(_mm256_mul_pd(ri, _mm256_sub_pd(CHUTELAB_LANES(WY, i), oy)),
                                      _mm256_mul_pd(rj, _mm256_sub_pd(CHUTELAB_LANES(WY, j), oy)));
    const __m256d swz = _mm256_add_pd(_mm256_mul_pd(ri, _mm256_sub_pd(CHUTELAB_LANES(WZ, i), oz)),
                                      _mm256_mul_pd(rj, _mm256_sub_pd(CHUTELAB_LANES(WZ, j), oz)));
    const __m256d vtx =
        _mm256_sub_pd(_mm256_sub_pd(rvx, _mm256_mul_pd(vn, nx)),
                      _mm256_sub_pd(_mm256_mul_pd(swy, nz), _mm256_mul_pd(swz, ny)));
    const __m256d vty =
        _mm256_sub_pd(_mm256_sub_pd(rvy, _mm256_mul_pd(vn, ny)),
                      _mm256_sub_pd(_mm256_mul_pd(swz, nx), _mm256_mul_pd(swx, nz)));
    const __m256d vtz =
        _mm256_sub_pd(_mm256_sub_pd(rvz, _mm256_mul_pd(vn, nz)),
                      _mm256_sub_pd(_mm256_mul_pd(swx, ny), _mm256_mul_pd(swy, nx)));
    // TangentialSpring: the spring turned with the contact plane keeping its length.
    __m256d sx = CHUTELAB_S(0), sy = CHUTELAB_S(1), sz = CHUTELAB_S(2);
#undef CHUTELAB_S
#undef CHUTELAB_LANES
    const __m256d old2 = _mm256_add_pd(_mm256_add_pd(_mm256_mul_pd(sx, sx), _mm256_mul_pd(sy, sy)),
                                       _mm256_mul_pd(sz, sz));
    {
      const __m256d sn = _mm256_add_pd(_mm256_add_pd(_mm256_mul_pd(sx, nx), _mm256_mul_pd(sy, ny)),
                                       _mm256_mul_pd(sz, nz));
      const __m256d px = _mm256_sub_pd(sx, _mm256_mul_pd(sn, nx));
      const __m256d py = _mm256_sub_pd(sy, _mm256_mul_pd(sn, ny));
      const __m256d pz = _mm256_sub_pd(sz, _mm256_mul_pd(sn, nz));
      const __m256d new2 = _mm256_add_pd(
          _mm256_add_pd(_mm256_mul_pd(px, px), _mm256_mul_pd(py, py)), _mm256_mul_pd(pz, pz));
      const __m256d scale = _mm256_sqrt_pd(_mm256_div_pd(old2, new2));
      const __m256d had = _mm256_cmp_pd(old2, zero, _CMP_GT_OQ);
      const __m256d turned = _mm256_cmp_pd(new2, zero, _CMP_GT_OQ);
      sx = _mm256_blendv_pd(sx, _mm256_blendv_pd(px, _mm256_mul_pd(px, scale), turned), had);
      sy = _mm256_blendv_pd(sy, _mm256_blendv_pd(py, _mm256_mul_pd(py, scale), turned), had);
      sz = _mm256_blendv_pd(sz, _mm256_blendv_pd(pz, _mm256_mul_pd(pz, scale), turned), had);
    }
    sx = _mm256_add_pd(sx, _mm256_mul_pd(vtx, dt));
    sy = _mm256_add_pd(sy, _mm256_mul_pd(vty, dt));
    sz = _mm256_add_pd(sz, _mm256_mul_pd(vtz, dt));
    const __m256d eta_t = _mm256_mul_pd(c_t, sqrt_m);
    __m256d ftx = _mm256_sub_pd(_mm256_mul_pd(minus_k_t, sx), _mm256_mul_pd(eta_t, vtx));
    __m256d fty = _mm256_sub_pd(_mm256_mul_pd(minus_k_t, sy), _mm256_mul_pd(eta_t, vty));
    __m256d ftz = _mm256_sub_pd(_mm256_mul_pd(minus_k_t, sz), _mm256_mul_pd(eta_t, vtz));
    {
      const __m256d ft2 = _mm256_add_pd(
          _mm256_add_pd(_mm256_mul_pd(ftx, ftx), _mm256_mul_pd(fty, fty)), _mm256_mul_pd(ftz, ftz));
      const __m256d cap = _mm256_mul_pd(mu, fn);
      const __m256d sliding = _mm256_cmp_pd(ft2, _mm256_mul_pd(cap, cap), _CMP_GT_OQ);
      // Sliding: cap the force and shorten the spring to match it.
      const __m256d scale = _mm256_div_pd(cap, _mm256_sqrt_pd(ft2));
      const __m256d cx = _mm256_mul_pd(ftx, scale), cy = _mm256_mul_pd(fty, scale),
                    cz = _mm256_mul_pd(ftz, scale);
      const __m256d qx =
          _mm256_mul_pd(_mm256_xor_pd(_mm256_add_pd(cx, _mm256_mul_pd(eta_t, vtx)), sign), inv_k);
      const __m256d qy =
          _mm256_mul_pd(_mm256_xor_pd(_mm256_add_pd(cy, _mm256_mul_pd(eta_t, vty)), sign), inv_k);
      const __m256d qz =
          _mm256_mul_pd(_mm256_xor_pd(_mm256_add_pd(cz, _mm256_mul_pd(eta_t, vtz)), sign), inv_k);
      ftx = _mm256_blendv_pd(ftx, cx, sliding);
      fty = _mm256_blendv_pd(fty, cy, sliding);
      ftz = _mm256_blendv_pd(ftz, cz, sliding);
      sx = _mm256_blendv_pd(sx, qx, sliding);
      sy = _mm256_blendv_pd(sy, qy, sliding);
      sz = _mm256_blendv_pd(sz, qz, sliding);
    }
    _mm256_store_pd(out[0], _mm256_add_pd(_mm256_mul_pd(fn, nx), ftx));
    _mm256_store_pd(out[1], _mm256_add_pd(_mm256_mul_pd(fn, ny), fty));
    _mm256_store_pd(out[2], _mm256_add_pd(_mm256_mul_pd(fn, nz), ftz));
    _mm256_store_pd(out[3], _mm256_sub_pd(_mm256_mul_pd(ny, ftz), _mm256_mul_pd(nz, fty)));
    _mm256_store_pd(out[4], _mm256_sub_pd(_mm256_mul_pd(nz, ftx), _mm256_mul_pd(nx, ftz)));
    _mm256_store_pd(out[5], _mm256_sub_pd(_mm256_mul_pd(nx, fty), _mm256_mul_pd(ny, ftx)));
    _mm256_store_pd(out[6], sx);
    _mm256_store_pd(out[7], sy);
    _mm256_store_pd(out[8], sz);
    _mm256_store_pd(out[9], delta);
    const ActivePair* lane[4] = {&a0, &a1, &a2, &a3};
    for (int l = 0; l < 4; ++l) {
      const int p = lane[l]->p, j = lane[l]->j;
      S[3 * p] = out[6][l];
      S[3 * p + 1] = out[7][l];
      S[3 * p + 2] = out[8][l];
      g.TOUCH[p] = 1;
      if (j >= g.part_end) cross.push_back(static_cast<int>(contacts.size()));
      contacts.push_back(
          {lane[l]->i, j, {out[0][l], out[1][l], out[2][l]}, {out[3][l], out[4][l], out[5][l]}, 0});
      if (out[9][l] > max_overlap) max_overlap = out[9][l];
    }
  }
  return q;
}

}  // namespace

template <bool kPeriodic, bool kTrack>
void Engine::Impl::PairForces(int k, std::int64_t& contacts_out, double& max_overlap_out) {
  const double dt = opt.dt;
  const double len_z = opt.box_hi.z() - opt.box_lo.z(), half_z = 0.5 * len_z;
  const double ox = opt.frame_omega.x(), oy = opt.frame_omega.y(), oz = opt.frame_omega.z();
  const Coef c_pp = pp;
  const double* __restrict X = x.data();
  const double* __restrict Y = y.data();
  const double* __restrict Z = z.data();
  const double* __restrict VX = vx.data();
  const double* __restrict VY = vy.data();
  const double* __restrict VZ = vz.data();
  const double* __restrict WX = wx.data();
  const double* __restrict WY = wy.data();
  const double* __restrict WZ = wz.data();
  const double* __restrict R = rad.data();
  const double* __restrict M = mass.data();
  double* __restrict S = shear.data();
  std::uint8_t* __restrict TOUCH = touching.data();
  double* ENDED = kTrack ? ended.data() : nullptr;
  const double* FXP = fx.data();  // still the previous step's forces here
  const double* FYP = fy.data();
  const double* FZP = fz.data();
  const double* TXP = tx.data();
  const double* TYP = ty.data();
  const double* TZP = tz.data();
  const double* IMP = inv_mass.data();
  const double* IIP = inv_inertia.data();
  std::int64_t contacts = 0;
  double max_overlap = 0;

  // The part lists its pairs in contact, with their forces, in pair order, and apart those
  // whose second particle a later part owns (j > i, so never an earlier one).
  Part& part = parts[k];
  part.contacts.clear();
  part.cross.clear();
  const int part_end = part_begin[k + 1];
  const int nactive = part.active_count;
  const ActivePair* __restrict ACT = part.active.data();
  // Two passes: the contact test of every active pair, then the forces of those in contact and
  // the end of the contacts that ended, in pair order as before. As one loop, the branch on the
  // test was mispredicted at most contacts, and the test could not use vectors.
  part.hits.resize(static_cast<std::size_t>(nactive) + 3);  // TestPairsAvx2 stores four
  part.ended.resize(static_cast<std::size_t>(nactive));
  PairTest test{X, Y, Z, R, TOUCH, len_z, half_z, part.hits.data(), part.ended.data()};
  static const bool avx2 = __builtin_cpu_supports("avx2");
  int a = avx2 ? TestPairsAvx2<kPeriodic>(test, ACT, nactive) : 0;
  for (; a < nactive; ++a) TestPair<kPeriodic>(test, ACT[a], a);
  for (int e = 0; e < test.nended; ++e) {
    const int p = ACT[test.ended[e]].p;
    TOUCH[p] = 0;
    if constexpr (kTrack) {
      ENDED[ACT[test.ended[e]].i] +=
          0.5 * c_pp.k_t *
          (S[3 * p] * S[3 * p] + S[3 * p + 1] * S[3 * p + 1] + S[3 * p + 2] * S[3 * p + 2]);
    }
    S[3 * p] = S[3 * p + 1] = S[3 * p + 2] = 0;
  }
  const int nhit = test.nhit;
  const int* __restrict HIT = test.hit;
  int first = 0;
  if constexpr (!kTrack) {
    if (avx2 && c_pp.tangential && !c_pp.spring_cap) {
      const ContactArgs g{X,     Y,   Z,   R,    VX,       VY,    VZ,     WX, WY, WZ, M,  S,
                          TOUCH, ACT, HIT, nhit, part_end, len_z, half_z, dt, ox, oy, oz, c_pp};
      first = ContactsAvx2<kPeriodic>(g, part.contacts, part.cross, max_overlap);
      contacts += first;
    }
  }
  {
    {
      for (int q = first; q < nhit; ++q) {
        const ActivePair& pair = ACT[HIT[q]];
        const int p = pair.p, i = pair.i, j = pair.j;
        const double xi = X[i], yi = Y[i], zi = Z[i], ri = R[i];
        const double dx = xi - X[j], dy = yi - Y[j];
        double dz = zi - Z[j];
        if constexpr (kPeriodic) {
          dz = NearestImage(dz, len_z, half_z);
        }
        const double r2 = dx * dx + dy * dy + dz * dz;
        const double rs = ri + R[j];
        // n points from j to i; the force stored is the force on i.
        const double r = std::sqrt(r2);
        const double inv_r = 1.0 / r;
        const double n3[3] = {dx * inv_r, dy * inv_r, dz * inv_r};
        const double nx = n3[0], ny = n3[1], nz = n3[2];
        const double delta = rs - r;
        const double rvx = VX[i] - VX[j], rvy = VY[i] - VY[j], rvz = VZ[i] - VZ[j];
        const double vn = rvx * nx + rvy * ny + rvz * nz;
        const double mi = M[i], mj = M[j];
        const double sqrt_m = std::sqrt(mi * mj / (mi + mj));
        const double fn_spring = c_pp.k_n * delta;
        double fn = fn_spring - c_pp.c_n * sqrt_m * vn;
        if (fn < 0) fn = 0;  // never attractive
        double fxp = fn * nx, fyp = fn * ny, fzp = fn * nz;
        double cx = 0, cy = 0, cz = 0;
        // The tally of dissipated energy uses the velocities half a step on (from the previous
        // step's forces): the force acts over the step around that time, so the balance closes to
        // second order in dt.
        double ex = 0, ey = 0, ez = 0, ewx = 0, ewy = 0, ewz = 0;
        if constexpr (kTrack) {
          const double h = 0.5 * dt;
          ex = h * (FXP[i] * IMP[i] - FXP[j] * IMP[j]);
          ey = h * (FYP[i] * IMP[i] - FYP[j] * IMP[j]);
          ez = h * (FZP[i] * IMP[i] - FZP[j] * IMP[j]);
          ewx = h * (ri * TXP[i] * IIP[i] + R[j] * TXP[j] * IIP[j]);
          ewy = h * (ri * TYP[i] * IIP[i] + R[j] * TYP[j] * IIP[j]);
          ewz = h * (ri * TZP[i] * IIP[i] + R[j] * TZP[j] * IIP[j]);
        }
        double diss_p = 0;
        if constexpr (kTrack) {
          const double vn_e = vn + ex * nx + ey * ny + ez * nz;
          diss_p = -(fn - fn_spring) * vn_e * dt;
        }
        if (c_pp.tangential) {
          const double rj = R[j];
          const double swx = ri * (WX[i] - ox) + rj * (WX[j] - ox);
          const double swy = ri * (WY[i] - oy) + rj * (WY[j] - oy);
          const double swz = ri * (WZ[i] - oz) + rj * (WZ[j] - oz);
          // slip of the contact points: v_rel - v_n n - (r_i w_i + r_j w_j) x n
          const double vt[3] = {rvx - vn * nx - (swy * nz - swz * ny),
                                rvy - vn * ny - (swz * nx - swx * nz),
                                rvz - vn * nz - (swx * ny - swy * nx)};
          double ft[3], old2;
          double* s = &S[3 * p];
          TangentialSpring(c_pp, c_pp.c_t * sqrt_m, fn, n3, vt, dt, s, ft, &old2);
          if constexpr (kTrack) {
            const double e[3] = {ex, ey, ez}, ew[3] = {ewx, ewy, ewz};
            diss_p += TangentialDissipation(c_pp.k_t, n3, vt, e, ew, ft, s, old2, dt);
          }
          fxp += ft[0];
          fyp += ft[1];
          fzp += ft[2];
          cx = ny * ft[2] - nz * ft[1];
          cy = nz * ft[0] - nx * ft[2];
          cz = nx * ft[1] - ny * ft[0];
        }
        TOUCH[p] = 1;
        if (j >= part_end) part.cross.push_back(static_cast<int>(part.contacts.size()));
        part.contacts.push_back({i, j, {fxp, fyp, fzp}, {cx, cy, cz}, diss_p});
        ++contacts;
        if (delta > max_overlap) max_overlap = delta;
      }
    }
  }
  contacts_out += contacts;
  max_overlap_out = std::max(max_overlap_out, max_overlap);
}

template void Engine::Impl::PairForces<false, false>(int, std::int64_t&, double&);
template void Engine::Impl::PairForces<false, true>(int, std::int64_t&, double&);
template void Engine::Impl::PairForces<true, false>(int, std::int64_t&, double&);
template void Engine::Impl::PairForces<true, true>(int, std::int64_t&, double&);

void Engine::Impl::WallForces(int k, std::int64_t& wall_contacts_out, double& max_overlap_out) {
  // Only the part's candidates; the results go to wall_buf (force, torque, dissipated energy
  // per candidate) because the energy tally still reads the previous forces.
  const int nwall = static_cast<int>(walls.size());
  const double dt = opt.dt;
  const double ox = opt.frame_omega.x(), oy = opt.frame_omega.y(), oz = opt.frame_omega.z();
  const bool track = opt.track_energy;
  const Coef c_pw = pw;
  std::int64_t wall_contacts = 0;
  double max_overlap = 0;
  for (int c = parts[k].cand_begin; c < parts[k].cand_end; ++c) {
    const int i = wall_cand[c];
    double f0 = 0, f1 = 0, f2 = 0, t0 = 0, t1 = 0, t2 = 0, d = 0;
    const double ri = rad[i];
    for (int w = 0; w < nwall; ++w) {
      double n3[3], gap = 0;  // n from the wall to the centre
      const bool hit = WallContact(walls[w], x[i], y[i], z[i], ri, n3, &gap);
      const double nx = n3[0], ny = n3[1], nz = n3[2];
      double* s = &wall_shear[(static_cast<std::size_t>(i) * nwall + w) * 3];
      std::uint8_t& touch = wall_touch[static_cast<std::size_t>(i) * nwall + w];
      if (!hit) {
        if (touch) {
          touch = 0;
          if (track) d += 0.5 * c_pw.k_t * (s[0] * s[0] + s[1] * s[1] + s[2] * s[2]);
          s[0] = s[1] = s[2] = 0;
        }
        continue;
      }
      touch = 1;
      ++wall_contacts;
      const double delta = ri - gap;
      if (delta > max_overlap) max_overlap = delta;
      const double vxi = vx[i], vyi = vy[i], vzi = vz[i];
      const double vn = vxi * nx + vyi * ny + vzi * nz;
      const double sqrt_m = std::sqrt(mass[i]);
      const double fn_spring = c_pw.k_n * delta;
      double fn = fn_spring - c_pw.c_n * sqrt_m * vn;
      if (fn < 0) fn = 0;
      f0 += fn * nx;
      f1 += fn * ny;
      f2 += fn * nz;
      double ex = 0, ey = 0, ez = 0, ewx = 0, ewy = 0, ewz = 0;
      if (track) {
        const double h = 0.5 * dt;
        ex = h * (fx[i] * inv_mass[i] + opt.gravity.x());
        ey = h * (fy[i] * inv_mass[i] + opt.gravity.y());
        ez = h * (fz[i] * inv_mass[i] + opt.gravity.z());
        ewx = h * ri * tx[i] * inv_inertia[i];
        ewy = h * ri * ty[i] * inv_inertia[i];
        ewz = h * ri * tz[i] * inv_inertia[i];
        d += -(fn - fn_spring) * (vn + ex * nx + ey * ny + ez * nz) * dt;
      }
      if (!c_pw.tangential) continue;
      const double swx = ri * (wx[i] - ox), swy = ri * (wy[i] - oy), swz = ri * (wz[i] - oz);
      const double vt[3] = {vxi - vn * nx - (swy * nz - swz * ny),
                            vyi - vn * ny - (swz * nx - swx * nz),
                            vzi - vn * nz - (swx * ny - swy * nx)};
      double ft[3], old2;
      TangentialSpring(c_pw, c_pw.c_t * sqrt_m, fn, n3, vt, dt, s, ft, &old2);
      if (track) {
        const double e[3] = {ex, ey, ez}, ew[3] = {ewx, ewy, ewz};
        d += TangentialDissipation(c_pw.k_t, n3, vt, e, ew, ft, s, old2, dt);
      }
      f0 += ft[0];
      f1 += ft[1];
      f2 += ft[2];
      // torque = (-r n) x F_t
      t0 += -ri * (ny * ft[2] - nz * ft[1]);
      t1 += -ri * (nz * ft[0] - nx * ft[2]);
      t2 += -ri * (nx * ft[1] - ny * ft[0]);
    }
    double* b = &wall_buf[7 * static_cast<std::size_t>(c)];
    b[0] = f0;
    b[1] = f1;
    b[2] = f2;
    b[3] = t0;
    b[4] = t1;
    b[5] = t2;
    b[6] = d;
  }
  wall_contacts_out += wall_contacts;
  max_overlap_out = std::max(max_overlap_out, max_overlap);
}

}  // namespace chutelab::dem
