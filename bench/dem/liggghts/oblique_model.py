#!/usr/bin/python3
"""Pure-Python reference of LIGGGHTS 3.8's hooke/stiffness + tangential history wall contact.

Integrates one sphere hitting the plane z = 0 (no gravity) with velocity Verlet as LIGGGHTS's
nve/sphere does (half kick, drift, force at the half-step velocities, half kick), and the
contact law as LIGGGHTS applies it:
  delta = R - z, cr = R - delta/2 (lever arm of both the slip velocity and the torque)
  F_n = max(0, k_n delta - eta_n v_n)                          (limitForce on)
  v_s = v_t - cr * (omega x n) ... i.e. v + omega x (-cr n), tangential part
  s  += v_s dt, then s -= (s.n) n                               (increment, then project)
  F_t = -k_t s;  if k_t|s| > mu F_n: F_t *= mu F_n/(k_t|s|), s = -F_t/k_t  (no damping)
                 else:               F_t -= eta_t v_s
  torque = (-cr n) x F_t; shear history cleared when the contact opens.
Prints the same CSV as oblique.py (angle_deg,mu,e_n,beta,energy_ratio). Variants for the
sensitivity study: --lever R (torque/slip at R instead of cr), --cap total (Coulomb test on the
total k_t s + eta_t v_s, as LAMMPS does), --no-limit (attractive F_n allowed), --integrator
euler (symplectic Euler, force at the start of the step, as chutelab integrates).

Usage: oblique_model.py [--mu 0.22,0.5] [--angles 5,15,...] [--dt 2.5e-7] [--v 1]
                        [--k-n ..] [--k-t ..] [--eta-n ..] [--eta-t ..] [--t-end 1e-3]
                        [--lever cr|R] [--cap spring|total] [--no-limit] [--integrator verlet|euler]
                        [--compare FILE.csv]
--compare prints, per row of an oblique.py CSV, the differences in e_n and beta (and fails
with status 3 when |d beta| > 0.002).
"""
import argparse
import math
import sys

D, RHO = 3e-3, 2550.0
MASS = RHO * math.pi / 6 * D**3
DEFAULTS = dict(k_n=7.0e4, k_t=22488.6, eta_n=854.429 * MASS, eta_t=8885.64 * MASS)


def impact(angle_deg, v, mu, k_n, k_t, eta_n, eta_t, dt, t_end, lever="cr", cap="spring", limit=True,
           integrator="verlet"):
    """(e_n, beta, energy_ratio) for one impact; motion in the x-z plane, spin about y."""
    R, m = D / 2, MASS
    inertia = 0.4 * m * R * R
    th = math.radians(angle_deg)
    x, z = 0.0, R + 1e-5
    vx, vz, wy = v * math.sin(th), -v * math.cos(th), 0.0
    s = 0.0  # shear history (x component; the normal is always e_z)
    fx = fz = ty = 0.0

    def forces(z, vx, vz, wy, s):
        delta = R - z
        if delta <= 0:
            return 0.0, 0.0, 0.0, 0.0  # contact open: history cleared
        cr = R - 0.5 * delta if lever == "cr" else R
        fn = k_n * delta - eta_n * vz
        if limit and fn < 0:
            fn = 0.0
        vs = vx - cr * wy  # contact-point slip velocity, x component
        s += vs * dt       # (projection onto the tangent plane is trivial for a flat wall)
        ft = -k_t * s
        test = abs(ft) if cap == "spring" else abs(ft - eta_t * vs)
        if test > mu * abs(fn):
            if cap == "spring":
                ft = math.copysign(mu * abs(fn), ft) if s != 0 else 0.0
                s = -ft / k_t
            else:  # LAMMPS: cap the total force, spring re-set from it
                ftot = ft - eta_t * vs
                ft = mu * abs(fn) * ftot / abs(ftot)
                s = -(ft + eta_t * vs) / k_t
        else:
            ft -= eta_t * vs
        return ft, fn, -cr * ft, s  # torque_y = (-cr e_z x F_t e_x)_y = -cr F_t

    for _ in range(int(round(t_end / dt))):
        if integrator == "euler":  # symplectic Euler: force at x(t), v(t); kick, then drift
            fx, fz, ty, s = forces(z, vx, vz, wy, s)
            vx += dt * fx / m
            vz += dt * fz / m
            wy += dt * ty / inertia
            x += dt * vx
            z += dt * vz
            continue
        vx += 0.5 * dt * fx / m
        vz += 0.5 * dt * fz / m
        wy += 0.5 * dt * ty / inertia
        x += dt * vx
        z += dt * vz
        fx, fz, ty, s = forces(z, vx, vz, wy, s)
        vx += 0.5 * dt * fx / m
        vz += 0.5 * dt * fz / m
        wy += 0.5 * dt * ty / inertia
    if z < R:
        sys.exit(f"oblique_model.py: the sphere at {angle_deg} deg is still on the wall; raise --t-end")
    vt0, vn0 = v * math.sin(th), -v * math.cos(th)
    beta = -(vx - R * wy) / vt0 if vt0 != 0 else float("nan")
    e_ratio = (0.5 * m * (vx * vx + vz * vz) + 0.5 * inertia * wy * wy) / (0.5 * m * v * v)
    return -vz / vn0, beta, e_ratio


def main():
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--mu", default="0.22,0.5")
    p.add_argument("--angles", default="5,15,25,35,45,55,65,76,85")
    p.add_argument("--v", type=float, default=1.0)
    p.add_argument("--k-n", type=float, default=DEFAULTS["k_n"])
    p.add_argument("--k-t", type=float, default=DEFAULTS["k_t"])
    p.add_argument("--eta-n", type=float, default=DEFAULTS["eta_n"])
    p.add_argument("--eta-t", type=float, default=DEFAULTS["eta_t"])
    p.add_argument("--dt", type=float, default=2.5e-7)
    p.add_argument("--t-end", type=float, default=1e-3)
    p.add_argument("--lever", choices=("cr", "R"), default="cr")
    p.add_argument("--cap", choices=("spring", "total"), default="spring")
    p.add_argument("--no-limit", action="store_true")
    p.add_argument("--integrator", choices=("verlet", "euler"), default="verlet",
                   help="velocity Verlet (LIGGGHTS) or symplectic Euler (chutelab)")
    p.add_argument("--compare", help="an oblique.py CSV to compare with (its mu and angles are used)")
    a = p.parse_args()
    coef = dict(k_n=a.k_n, k_t=a.k_t, eta_n=a.eta_n, eta_t=a.eta_t, dt=a.dt, t_end=a.t_end,
                lever=a.lever, cap=a.cap, limit=not a.no_limit, integrator=a.integrator)
    if a.compare:
        try:
            lines = [l for l in open(a.compare) if l.strip() and not l.startswith("#")][1:]
        except OSError as e:
            sys.exit(f"oblique_model.py: {a.compare}: {e.strerror}")
        worst = 0.0
        print("angle_deg,mu,e_n,beta,d_e_n,d_beta")
        for l in lines:
            ang, mu, en, beta = (float(x) for x in l.split(",")[:4])
            me, mb, _ = impact(ang, a.v, mu, **coef)
            worst = max(worst, abs(mb - beta)) if not math.isnan(beta) else worst
            print(f"{ang:g},{mu:g},{me:.6f},{mb:.6f},{me - en:+.2e},{mb - beta:+.2e}")
        print(f"# max |d beta| = {worst:.2e}")
        sys.exit(3 if worst > 0.002 else 0)
    print("angle_deg,mu,e_n,beta,energy_ratio")
    for mu in (float(x) for x in a.mu.split(",")):
        for ang in (float(x) for x in a.angles.split(",")):
            e_n, beta, er = impact(ang, a.v, mu, **coef)
            print(f"{ang:g},{mu:g},{e_n:.6f},{beta:.6f},{er:.6f}")


if __name__ == "__main__":
    main()
