#!/usr/bin/python3
"""Single-sphere oblique wall impacts in LIGGGHTS 3.8 (the tangential law chutelab must match).

One 3 mm glass sphere (density 2550) hits the primitive plane z = 0 at speed v and angle a from
the wall normal, without spin or gravity. All angles run in one LIGGGHTS process (one sphere
per angle, 1 cm apart, so they never meet). Prints a CSV:
    angle_deg,mu,e_n,beta,energy_ratio
e_n = -(normal velocity after)/(before); beta = -(contact-point tangential velocity after)/(before),
contact point at -R n (v_t + omega x (-R n)); energy_ratio = (translational + rotational) after /
before. Coefficients are absolute (N/m, kg/s) as chutelab uses them; LIGGGHTS gets them through
hooke/stiffness with absolute_damping on (gamman_abs/gammat_abs) and limitForce on.

Usage:
  oblique.py [--mu 0.22[,0.5]] [--angles 5,15,...] [--dt 2.5e-7 | --coarse] [--v 1]
             [--k-n 7e4] [--k-t 22488.6] [--eta-n ETA] [--eta-t ETA] [--t-end 1e-3]
             [--out FILE] [--liggghts /usr/bin/liggghts] [--keep DIR]
  --coarse is --dt 2.5e-6 (the paper's step). Defaults: the paper's particle-wall coefficients.
"""
import argparse
import datetime
import math
import os
import shutil
import subprocess
import sys
import tempfile

D, RHO = 3e-3, 2550.0
MASS = RHO * math.pi / 6 * D**3
DEFAULTS = dict(k_n=7.0e4, k_t=22488.6, eta_n=854.429 * MASS, eta_t=8885.64 * MASS)
ANGLES = "5,15,25,35,45,55,65,76,85"
SPACING = 0.01  # m between the spheres of one run


def liggghts_input(angles, v, mu, k_n, k_t, eta_n, eta_t, dt, t_end):
    """The LIGGGHTS input text for one friction coefficient, one sphere per angle."""
    n = len(angles)
    r = D / 2
    steps = int(round(t_end / dt))
    pair = lambda a, b: " ".join(f"{x:.10g}" for x in (a, b, b, b))  # 2x2 matrix: 1-1 1-2 2-1 2-2
    lines = [
        "units si", "atom_style granular", "atom_modify map array", "boundary f f f",
        "newton off", "communicate single vel yes",
        f"region box block -0.01 {SPACING * n + 0.01} -0.01 0.01 -0.002 0.01 units box",
        "create_box 2 box",
        "neighbor 2e-4 bin", "neigh_modify delay 0",
        f"fix m1 all property/global kn peratomtypepair 2 {pair(k_n, k_n)}",
        f"fix m2 all property/global kt peratomtypepair 2 {pair(k_t, k_t)}",
        f"fix m3 all property/global gamman_abs peratomtypepair 2 {pair(eta_n, eta_n)}",
        f"fix m4 all property/global gammat_abs peratomtypepair 2 {pair(eta_t, eta_t)}",
        f"fix m5 all property/global coefficientFriction peratomtypepair 2 {pair(mu, mu)}",
        "pair_style gran model hooke/stiffness tangential history absolute_damping on limitForce on",
        "pair_coeff * *",
        "fix wall all wall/gran model hooke/stiffness tangential history primitive type 2 zplane 0.0 "
        "absolute_damping on limitForce on",
    ]
    for i, a in enumerate(angles):
        x = SPACING * i
        lines.append(f"create_atoms 1 single {x} 0.0 {r + 1e-5:.10g} units box")
    lines += [f"set group all diameter {D}", f"set group all density {RHO}"]
    for i, a in enumerate(angles):
        th = math.radians(a)
        lines.append(f"group g{i} id {i + 1}")
        lines.append(f"velocity g{i} set {v * math.sin(th):.17g} 0.0 {-v * math.cos(th):.17g} units box")
    lines += [
        "fix integ all nve/sphere", f"timestep {dt:.10g}",
        "thermo_style custom step atoms", f"thermo {steps}",
        f"dump out all custom {steps} final.dump id mass radius vx vy vz omegax omegay omegaz",
        "dump_modify out sort id format \"%d %.17g %.17g %.17g %.17g %.17g %.17g %.17g %.17g\"",
        f"run {steps}",
    ]
    return "\n".join(lines) + "\n"


def last_snapshot(path, count):
    """Rows {id: [mass, radius, vx, vy, vz, wx, wy, wz]} of the last snapshot of a dump file."""
    with open(path) as f:
        text = f.read().split("ITEM: TIMESTEP")[-1].splitlines()
    start = next(i for i, l in enumerate(text) if l.startswith("ITEM: ATOMS")) + 1
    rows = {int(l.split()[0]): [float(x) for x in l.split()[1:]] for l in text[start:] if l.strip()}
    if len(rows) != count:
        sys.exit(f"oblique.py: {path}: expected {count} spheres in the last snapshot, found {len(rows)}")
    return rows


def run_liggghts(text, exe, workdir):
    with open(os.path.join(workdir, "in.oblique"), "w") as f:
        f.write(text)
    cmd = ["nice", "-n", "10", exe, "-in", "in.oblique", "-log", "log.oblique", "-echo", "none",
           "-screen", "none"]
    res = subprocess.run(cmd, cwd=workdir, capture_output=True, text=True)
    if res.returncode != 0 or not os.path.exists(os.path.join(workdir, "final.dump")):
        log = open(os.path.join(workdir, "log.oblique")).read()[-2000:] \
            if os.path.exists(os.path.join(workdir, "log.oblique")) else res.stdout + res.stderr
        sys.exit(f"oblique.py: liggghts failed (exit {res.returncode}) in {workdir}:\n{log}")


def impacts(angles, v, mu, exe, workdir, **coef):
    """[(angle, e_n, beta, energy_ratio)] for one mu."""
    run_liggghts(liggghts_input(angles, v, mu, **coef), exe, workdir)
    rows = last_snapshot(os.path.join(workdir, "final.dump"), len(angles))
    out = []
    for i, a in enumerate(angles):
        m, r, vx, vy, vz, wx, wy, wz = rows[i + 1]
        th = math.radians(a)
        vt0, vn0 = v * math.sin(th), -v * math.cos(th)
        e_n = -vz / vn0
        vcp = vx - r * wy  # v + omega x (-r e_z), x component; tangential motion stays along x
        beta = -vcp / vt0 if vt0 != 0 else float("nan")
        e_after = 0.5 * m * (vx**2 + vy**2 + vz**2) + 0.5 * 0.4 * m * r * r * (wx**2 + wy**2 + wz**2)
        out.append((a, e_n, beta, e_after / (0.5 * m * v * v)))
    return out


def version(exe):
    res = subprocess.run(["dpkg-query", "-W", "-f=${Version}", "liggghts"], capture_output=True, text=True)
    return "LIGGGHTS-PUBLIC 3.8 (Debian liggghts " + (res.stdout.strip() or "?") + ", " + exe + ")"


def main():
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--mu", default="0.22", help="one or more friction coefficients, comma separated")
    p.add_argument("--angles", default=ANGLES, help="degrees from the wall normal, comma separated")
    p.add_argument("--v", type=float, default=1.0, help="impact speed, m/s")
    p.add_argument("--k-n", type=float, default=DEFAULTS["k_n"])
    p.add_argument("--k-t", type=float, default=DEFAULTS["k_t"])
    p.add_argument("--eta-n", type=float, default=DEFAULTS["eta_n"], help="kg/s (absolute)")
    p.add_argument("--eta-t", type=float, default=DEFAULTS["eta_t"], help="kg/s (absolute)")
    p.add_argument("--dt", type=float, default=2.5e-7)
    p.add_argument("--coarse", action="store_true", help="dt = 2.5e-6 s")
    p.add_argument("--t-end", type=float, default=1e-3, help="simulated time, s")
    p.add_argument("--out", help="CSV file (default stdout)")
    p.add_argument("--liggghts", default="/usr/bin/liggghts")
    p.add_argument("--keep", help="run in this folder and keep the inputs, dumps and logs")
    a = p.parse_args()
    if a.coarse:
        a.dt = 2.5e-6
    if shutil.which(a.liggghts) is None:
        sys.exit(f"oblique.py: {a.liggghts}: LIGGGHTS executable not found (apt-get install liggghts)")
    try:
        angles = [float(x) for x in a.angles.split(",")]
        mus = [float(x) for x in a.mu.split(",")]
    except ValueError:
        sys.exit("oblique.py: --angles and --mu take comma-separated numbers")
    if any(not 0 <= x < 90 for x in angles):
        sys.exit("oblique.py: angles must be in [0, 90) degrees")
    coef = dict(k_n=a.k_n, k_t=a.k_t, eta_n=a.eta_n, eta_t=a.eta_t, dt=a.dt, t_end=a.t_end)
    rows = []
    for mu in mus:
        if a.keep:
            work = os.path.join(a.keep, f"mu{mu:g}")
            os.makedirs(work, exist_ok=True)
            rows += [(x[0], mu) + x[1:] for x in impacts(angles, a.v, mu, a.liggghts, work, **coef)]
        else:
            with tempfile.TemporaryDirectory() as work:
                rows += [(x[0], mu) + x[1:] for x in impacts(angles, a.v, mu, a.liggghts, work, **coef)]
    cmd = "oblique.py " + " ".join(sys.argv[1:])
    text = (f"# {version(a.liggghts)}, {datetime.date.today().isoformat()}: {cmd} "
            f"(k_n {a.k_n:g}, k_t {a.k_t:g}, eta_n {a.eta_n:.6g}, eta_t {a.eta_t:.6g}, dt {a.dt:g}, v {a.v:g})\n")
    text += "angle_deg,mu,e_n,beta,energy_ratio\n"
    text += "".join(f"{r[0]:g},{r[1]:g},{r[2]:.6f},{r[3]:.6f},{r[4]:.6f}\n" for r in rows)
    if a.out:
        with open(a.out, "w") as f:
            f.write(text)
    else:
        sys.stdout.write(text)


if __name__ == "__main__":
    main()
