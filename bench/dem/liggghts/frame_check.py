#!/usr/bin/python3
"""A free sphere in the rotating chute frame: LIGGGHTS (fix gravity + fix addforce, as
make_input.py writes them) against the closed form.

With gravity along the rotation axis (the lab vertical), the motion is a free-fall parabola in
the lab frame: q_lab(t) = q0 + (v0 + W x q0) t + g t^2 / 2 (q measured from the axis point, the
frames coinciding at t = 0), and the chute-frame position is q_lab rotated by -|W| t about W.
Prints the largest position and velocity errors over the run, and the spin: LIGGGHTS has no
-I W x omega torque, so omega (relative to the chute) stays what it was; chutelab's precesses.

Usage: frame_check.py [--rpm 16] [--dt 2.5e-6] [--steps 400] [--liggghts /usr/bin/liggghts] [--keep DIR]
"""
import argparse
import math
import os
import subprocess
import sys
import tempfile

import numpy as np

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
from make_input import frame_forces  # noqa: E402  the same addforce lines as the chute input

TH = math.radians(25)
UP = np.array([0.0, math.cos(TH), -math.sin(TH)])
AXIS = np.array([0.0, 0.0, -0.035])
R0, V0, W0 = np.array([0.01, 0.02, 0.05]), np.array([0.1, 0.2, 1.0]), np.array([30.0, -20.0, 10.0])


def rotate(v, axis, angle):
    """Rodrigues: v rotated by angle about the unit vector axis."""
    return (v * math.cos(angle) + np.cross(axis, v) * math.sin(angle)
            + axis * np.dot(axis, v) * (1 - math.cos(angle)))


def closed_form(t, omega, g):
    w = np.linalg.norm(omega)
    q0 = R0 - AXIS
    u0 = V0 + np.cross(omega, q0)
    q_lab = q0 + u0 * t + 0.5 * g * t * t
    v_lab = u0 + g * t
    if w == 0:
        return q_lab + AXIS, v_lab
    e = omega / w
    q = rotate(q_lab, e, -w * t)
    return q + AXIS, rotate(v_lab, e, -w * t) - np.cross(omega, q)


def main():
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--rpm", type=float, default=16)
    p.add_argument("--dt", type=float, default=2.5e-6)
    p.add_argument("--steps", type=int, default=400)
    p.add_argument("--liggghts", default="/usr/bin/liggghts")
    p.add_argument("--keep")
    a = p.parse_args()
    omega = a.rpm * 2 * math.pi / 60 * UP
    g = -9.81 * UP
    every = max(1, a.steps // 20)
    lines = ["units si", "atom_style granular", "atom_modify map array", "boundary f f f", "newton off",
             "communicate single vel yes", "region box block -0.1 0.1 -0.1 0.1 -0.1 0.2 units box",
             "create_box 1 box", "neighbor 3e-4 bin",
             "fix m1 all property/global kn peratomtypepair 1 7e4",
             "fix m2 all property/global kt peratomtypepair 1 2e4",
             "fix m3 all property/global gamman_abs peratomtypepair 1 0.03",
             "fix m4 all property/global gammat_abs peratomtypepair 1 0.3",
             "fix m5 all property/global coefficientFriction peratomtypepair 1 0.2",
             "pair_style gran model hooke/stiffness tangential history absolute_damping on", "pair_coeff * *",
             f"create_atoms 1 single {R0[0]} {R0[1]} {R0[2]} units box",
             "set group all diameter 0.003", "set group all density 2550",
             f"velocity all set {V0[0]} {V0[1]} {V0[2]} units box",
             f"set group all omegax {W0[0]} omegay {W0[1]} omegaz {W0[2]}",
             f"fix grav all gravity 9.81 vector {-UP[0]:.17g} {-UP[1]:.17g} {-UP[2]:.17g}"]
    if a.rpm != 0:
        lines += frame_forces(omega, AXIS)
    lines += ["fix integ all nve/sphere", f"timestep {a.dt:.17g}",
              f"dump d all custom {every} traj.dump id x y z vx vy vz omegax omegay omegaz",
              'dump_modify d format "%d %.17g %.17g %.17g %.17g %.17g %.17g %.17g %.17g %.17g"',
              f"run {a.steps}"]
    work = a.keep or tempfile.mkdtemp(prefix="frame_check.")
    os.makedirs(work, exist_ok=True)
    open(os.path.join(work, "in.frame"), "w").write("\n".join(lines) + "\n")
    res = subprocess.run(["nice", "-n", "10", a.liggghts, "-in", "in.frame", "-log", "log.frame", "-echo", "none"],
                         cwd=work, capture_output=True, text=True)
    if res.returncode != 0:
        sys.exit(f"frame_check.py: liggghts failed (exit {res.returncode}) in {work}:\n{res.stdout[-1500:]}")
    blocks = open(os.path.join(work, "traj.dump")).read().split("ITEM: TIMESTEP")[1:]
    ex = ev = 0.0
    for b in blocks:
        ls = b.split("\n")
        step = int(ls[1])
        vals = np.array([float(x) for x in ls[9].split()[1:]])
        r, v = closed_form(step * a.dt, omega, g)
        ex, ev = max(ex, np.linalg.norm(vals[:3] - r)), max(ev, np.linalg.norm(vals[3:6] - v))
        w_end = vals[6:9]
    print(f"rpm {a.rpm:g}, dt {a.dt:g}, {a.steps} steps ({a.steps * a.dt:g} s): max |x - x_exact| = {ex:.3g} m, "
          f"max |v - v_exact| = {ev:.3g} m/s")
    print(f"omega start {W0.tolist()}, end {w_end.tolist()} (unchanged: no -I W x omega torque in LIGGGHTS)")


if __name__ == "__main__":
    main()
