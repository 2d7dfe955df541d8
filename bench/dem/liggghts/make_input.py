#!/usr/bin/python3
"""Write chutelab's rotating-chute scene as a LIGGGHTS 3.8 run (the DEM peer), and run it.

Input: a chutelab scene YAML (derived by `chutelab dem describe`, which this script runs, so
both codes take every number from the same derivation), or the JSON that command writes.
Output folder:
  chute.stl     lower half (y <= R) of the cylinder of radius R about (0, R, z), z_start..z_outlet,
                normals toward the axis
  in.chute      the LIGGGHTS input: units si, boundary f f f with the box cut at the outlet plane
                and at the rims |x| = R + d/2 (what crosses them is lost), mesh wall + primitive
                plane at z_start, hooke/stiffness + tangential history with absolute damping,
                gravity, Coriolis and centrifugal forces (fix addforce, when rpm != 0), the feed,
                a dump of the last average_time seconds every sample_interval
  schedule.in   the run: `run` chunks up to each slab insertion (include slab.in) and dump start
  slab.in       one slab: create_atoms at the slab positions, diameter/density/velocity, and
                `delete_atoms overlap` of new particles that touch older ones (ids kept)
Frame: chutelab's chute frame (x across, y up from the lowest line, z down the axis).

Usage:
  make_input.py scene.yaml|scene.json OUTDIR [--set dem.key=value ...] [--chutelab EXE]
                [--end-time T] [--dump-all] [--binary] [--n-around 128]
                [--n-along 40] [--thermo-interval 0.01] [--run] [--np 2] [--liggghts EXE]
--state RUN.h5 starts from the last snapshot of a chutelab run (state.data, read_data) at its
time instead of an empty chute; --end-time is then the duration to run.
--run runs `nice -n 10 liggghts -in in.chute` in OUTDIR (--np N: mpirun --allow-run-as-root -np N)
and prints the particle count over time, the mass lost (outlet + rims), loop time and
particle-steps/s from log.liggghts.
"""
import argparse
import json
import math
import os
import re
import subprocess
import sys


def need(obj, path):
    """obj[path...] or a clear error naming the missing key."""
    node = obj
    for k in path.split("."):
        if not isinstance(node, dict) or k not in node:
            sys.exit(f"make_input.py: scene JSON: missing key '{path}'")
        node = node[k]
    return node


def write_stl(path, R, z0, z1, n_around, n_along):
    """Lower half cylinder about (0, R, z): points (R sin p, R - R cos p, z), p in [-90, 90] deg."""
    def pt(i, k):
        p = -math.pi / 2 + math.pi * i / n_around
        return (R * math.sin(p), R - R * math.cos(p), z0 + (z1 - z0) * k / n_along)

    with open(path, "w") as f:
        f.write("solid chute\n")
        for i in range(n_around):
            for k in range(n_along):
                a, b, c, d = pt(i, k), pt(i + 1, k), pt(i + 1, k + 1), pt(i, k + 1)
                for tri in ((a, b, c), (a, c, d)):
                    mid = [sum(v[j] for v in tri) / 3 for j in range(3)]
                    n = (-mid[0], R - mid[1], 0.0)  # toward the axis
                    m = math.hypot(n[0], n[1])
                    f.write(f"facet normal {n[0] / m:.9g} {n[1] / m:.9g} 0\n outer loop\n")
                    # vertex order follows the normal (right hand), whichever way the loop runs
                    u = [tri[1][j] - tri[0][j] for j in range(3)]
                    w = [tri[2][j] - tri[0][j] for j in range(3)]
                    cz = (u[1] * w[2] - u[2] * w[1]) * n[0] + (u[2] * w[0] - u[0] * w[2]) * n[1]
                    for v in (tri if cz > 0 else (tri[0], tri[2], tri[1])):
                        f.write(f"  vertex {v[0]:.9g} {v[1]:.9g} {v[2]:.9g}\n")
                    f.write(" endloop\nendfacet\n")
        f.write("endsolid chute\n")
    return 2 * n_around * n_along


def matrix(pp, pw, key):
    """2x2 per-type-pair values: type 1 particle, type 2 wall."""
    return " ".join(f"{x:.10g}" for x in (pp[key], pw[key], pw[key], pw[key]))


def frame_forces(omega, axis):
    """fix addforce for -2 m W x v - m W x (W x (r - r_axis)), written as LIGGGHTS atom variables
    linear in x and v: F = m (M (r - r_axis) - 2 [W]x v), M = |W|^2 I - W W^T (short formulas:
    LIGGGHTS re-parses atom variables every step)."""
    w2 = sum(o * o for o in omega)
    cross = [[0, -omega[2], omega[1]], [omega[2], 0, -omega[0]], [-omega[1], omega[0], 0]]
    lines = []
    for i, c in enumerate("xyz"):
        m_row = [(w2 if i == j else 0.0) - omega[i] * omega[j] for j in range(3)]
        const = -sum(m_row[j] * axis[j] for j in range(3))
        terms = [f"{const:.15g}"] if const != 0 else []
        terms += [f"({m_row[j]:.15g})*{'xyz'[j]}" for j in range(3) if m_row[j] != 0]
        terms += [f"({-2 * cross[i][j]:.15g})*v{'xyz'[j]}" for j in range(3) if cross[i][j] != 0]
        lines.append(f'variable f{c} atom "mass*({"+".join(terms) or "0"})"')
    lines.append("fix frame all addforce v_fx v_fy v_fz")
    return lines


def feed_schedule(dt, end_time, period, dump_start, start_step=0):
    """[(steps, action)] chunks from start_step; action 'slab' (insert after the chunk) or 'dump'
    or 'end'. Slabs at the first step where the owed mass reaches a slab (t = k * period), as
    chutelab."""
    end = int(round(end_time / dt))
    events = [(int(math.ceil(k * period / dt - 1e-9)), "slab") for k in range(1, int(end_time / period) + 1)]
    events = [e for e in events if start_step < e[0] < end]
    if start_step < dump_start < end:
        events.append((dump_start, "dump"))
    events.sort()
    out, now = [], start_step
    for step, what in events:
        out.append((step - now, what))
        now = step
    out.append((end - now, "end"))
    return out


def write_state(run_path, scene, path):
    """The last snapshot of a chutelab dem_run as a LIGGGHTS data file (atom_style granular:
    id type diameter density x y z; Velocities id vx vy vz wx wy wz, the spin made relative to
    the chute as LIGGGHTS integrates it). Returns the snapshot's time."""
    import h5py
    import numpy as np

    with h5py.File(run_path, "r") as f:
        names = sorted(f["snapshots"], key=lambda n: f["snapshots"][n].attrs["time"])
        if not names:
            sys.exit(f"make_input.py: {run_path}: no snapshot")
        g = f["snapshots"][names[-1]]
        t = float(g.attrs["time"])
        x, v, w = g["position"][()], g["velocity"][()], g["omega"][()] - np.asarray(scene["frame_omega"])
        r, ids = g["radius"][()], g["id"][()]
    d, rho = need(scene, "particle.diameter"), need(scene, "particle.density")
    lo, hi, R = need(scene, "box.lo"), need(scene, "box.hi"), need(scene, "chute.radius")
    xr = R + d / 2
    with open(path, "w") as out:
        out.write(f"chutelab {run_path} at t = {t:.9g} s\n\n{len(ids)} atoms\n2 atom types\n\n")
        out.write(f"{-xr:.10g} {xr:.10g} xlo xhi\n{lo[1]:.10g} {hi[1]:.10g} ylo yhi\n"
                  f"{lo[2]:.10g} {need(scene, 'chute.z_outlet'):.10g} zlo zhi\n\nAtoms\n\n")
        for k in range(len(ids)):
            out.write(f"{ids[k]} 1 {2 * r[k]:.17g} {rho:.10g} {x[k, 0]:.17g} {x[k, 1]:.17g} {x[k, 2]:.17g}\n")
        out.write("\nVelocities\n\n")
        for k in range(len(ids)):
            out.write(f"{ids[k]} {v[k, 0]:.17g} {v[k, 1]:.17g} {v[k, 2]:.17g} "
                      f"{w[k, 0]:.17g} {w[k, 1]:.17g} {w[k, 2]:.17g}\n")
    return t


def make(scene, outdir, a):
    dt, R = need(scene, "dt"), need(scene, "chute.radius")
    d, rho = need(scene, "particle.diameter"), need(scene, "particle.density")
    z0, z1 = need(scene, "chute.z_start"), need(scene, "chute.z_outlet")
    end_time = a.end_time if a.end_time is not None else need(scene, "end_time")
    pp, pw = need(scene, "contact.particle_particle"), need(scene, "contact.particle_wall")
    laws = {c.get("tangential", "history") for c in (pp, pw)}
    if laws - {"history", "history_spring_cap"}:
        sys.exit(f"make_input.py: tangential {sorted(laws)} has no LIGGGHTS counterpart here")
    if "history" in laws:
        print("make_input.py: note: LIGGGHTS has only its own cap (chutelab's "
              "tangential: history_spring_cap); chutelab's default 'history' caps the total "
              "force (docs/physics.md)", file=sys.stderr)
    lo, hi = need(scene, "box.lo"), need(scene, "box.hi")
    g = need(scene, "gravity")
    gmag = math.sqrt(sum(x * x for x in g))
    feed = need(scene, "feed")
    run = need(scene, "run")
    os.makedirs(outdir, exist_ok=True)
    nfacets = write_stl(os.path.join(outdir, "chute.stl"), R, z0, z1, a.n_around, a.n_along)

    start_step = 0
    if a.state:
        t0 = write_state(a.state, scene, os.path.join(outdir, "state.data"))
        start_step = int(round(t0 / dt))
        if a.end_time is not None:
            end_time = t0 + a.end_time  # a duration after the state's time
    sample = max(1, int(round(run["sample_interval"] / dt)))
    end_step = int(round(end_time / dt))
    dump_start = 0 if a.dump_all else max(0, end_step - int(round(run["average_time"] / dt)))
    if a.no_dump:
        dump_start = end_step + 1  # never
    dump_file = "dump.chute.bin" if a.binary else "dump.chute"
    thermo = max(1, int(round(a.thermo_interval / dt)))
    xr = R + d / 2
    L = [
        f"# chutelab scene as LIGGGHTS input (make_input.py; {nfacets}-facet chute.stl)",
        "units si", "atom_style granular", "atom_modify map array sort 0 0", "boundary f f f",
        "newton off", "communicate single vel yes", "processors 1 1 *",
    ]
    if a.state:
        L += ["read_data state.data", f"reset_timestep {start_step}"]
    else:
        L += [f"region box block {-xr:.10g} {xr:.10g} {lo[1]:.10g} {hi[1]:.10g} {lo[2]:.10g} "
              f"{z1:.10g} units box", "create_box 2 box"]
    L += [
        f"neighbor {need(scene, 'skin'):.10g} bin", "neigh_modify delay 0",
        f"fix m1 all property/global kn peratomtypepair 2 {matrix(pp, pw, 'k_n')}",
        f"fix m2 all property/global kt peratomtypepair 2 {matrix(pp, pw, 'k_t')}",
        f"fix m3 all property/global gamman_abs peratomtypepair 2 {matrix(pp, pw, 'eta_n')}",
        f"fix m4 all property/global gammat_abs peratomtypepair 2 {matrix(pp, pw, 'eta_t')}",
        f"fix m5 all property/global coefficientFriction peratomtypepair 2 {matrix(pp, pw, 'mu')}",
        "pair_style gran model hooke/stiffness tangential history absolute_damping on limitForce on",
        "pair_coeff * *",
        f"timestep {dt:.12g}",
        "fix cad all mesh/surface file chute.stl type 2",
        "fix wall all wall/gran model hooke/stiffness tangential history mesh n_meshes 1 meshes cad "
        "absolute_damping on limitForce on",
        "fix top all wall/gran model hooke/stiffness tangential history primitive type 2 "
        f"zplane {z0:.10g} absolute_damping on limitForce on",
        f"fix grav all gravity {gmag:.10g} vector {g[0] / gmag:.12g} {g[1] / gmag:.12g} {g[2] / gmag:.12g}",
    ]
    if need(scene, "rpm") != 0:
        L += frame_forces(need(scene, "frame_omega"), need(scene, "axis_point"))
    L += [
        "fix integ all nve/sphere",
        "variable t equal step*dt",
        "thermo_style custom step v_t atoms ke cpu",
        f"thermo {thermo}", "thermo_modify norm no lost ignore",
        "variable dumpcmd string "
        f"\"dump out all custom {sample} {dump_file} id type radius mass x y z vx vy vz omegax omegay omegaz\"",
    ]
    if dump_start <= start_step:
        L.append("${dumpcmd}")
    L += ["include schedule.in"]
    with open(os.path.join(outdir, "in.chute"), "w") as f:
        f.write("\n".join(L) + "\n")

    v = feed["velocity"]
    S = ["# one feed slab (ids continue from the largest so far; overlapping new ones deleted)",
         "group old type 1"]
    S += [f"create_atoms 1 single {p[0]:.10g} {p[1]:.10g} {p[2]:.10g} units box" for p in feed["slab"]]
    S += ["group new subtract all old",
          f"set group new diameter {d:.10g}", f"set group new density {rho:.10g}",
          f"velocity new set {v[0]:.10g} {v[1]:.10g} {v[2]:.10g} units box",
          f"delete_atoms overlap {d * 0.999:.10g} new old compress no",
          "group new delete", "group old delete"]
    with open(os.path.join(outdir, "slab.in"), "w") as f:
        f.write("\n".join(S) + "\n")

    chunks = feed_schedule(dt, end_time, feed["slab_period"], dump_start, start_step) \
        if feed["mass_rate"] > 0 else [(end_step - start_step, "end")]
    with open(os.path.join(outdir, "schedule.in"), "w") as f:
        f.write(f"# {len(chunks)} chunks; slab every {feed['slab_period']:.6g} s "
                f"({len(feed['slab'])} spheres, {feed['slab_mass']:.6g} kg); dt {dt:.6g}\n")
        for steps, what in chunks:
            if steps > 0:
                f.write(f"run {steps} post no\n")
            f.write({"slab": "include slab.in\n", "dump": "${dumpcmd}\n", "end": ""}[what])
    return chunks


def summarize(log_path, mass):
    """Particle count over time, mass lost, loop time and particle-steps/s from log.liggghts."""
    text = open(log_path).read()
    loops = [(float(t), int(s), int(n)) for t, s, n in
             re.findall(r"Loop time of ([\d.eE+-]+) on \d+ procs for (\d+) steps with (\d+) atoms", text)]
    rows, lost, prev_end = [], 0, None
    # each run block: thermo header ... rows ... Loop time
    for block in re.split(r"\n\s*Step ", text)[1:]:
        vals = [l.split() for l in block.splitlines()[1:] if re.match(r"^\s*\d+\s+[\d.eE+-]+\s+\d+", l)]
        if not vals:
            continue
        n_start, n_end = int(vals[0][2]), int(vals[-1][2])
        lost += n_start - n_end
        rows += [(float(x[1]), int(x[2])) for x in vals]
    loop = sum(x[0] for x in loops)
    psteps = sum(x[1] * x[2] for x in loops)  # atoms at the end of each run x its steps
    return rows, lost, loop, psteps, sum(x[1] for x in loops)


def main():
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("scene")
    p.add_argument("outdir")
    p.add_argument("--set", action="append", default=[], help="chutelab override, e.g. dem.rpm=16")
    p.add_argument("--chutelab", default=os.path.join(os.path.dirname(os.path.abspath(__file__)),
                                                      "../../../build/apps/chutelab"))
    p.add_argument("--end-time", type=float,
                   help="override end_time, s (with --state: the duration after the state)")
    p.add_argument("--state", help="start from the last snapshot of this chutelab dem_run")
    p.add_argument("--no-dump", action="store_true", help="no dump (speed runs)")
    p.add_argument("--dump-all", action="store_true", help="dump the whole run, not the last average_time")
    p.add_argument("--binary", action="store_true", help="binary dump (dump.chute.bin)")
    p.add_argument("--n-around", type=int, default=128)
    p.add_argument("--n-along", type=int, default=40)
    p.add_argument("--thermo-interval", type=float, default=0.01, help="s between thermo lines")
    p.add_argument("--run", action="store_true", help="run liggghts in OUTDIR")
    p.add_argument("--np", type=int, default=1)
    p.add_argument("--liggghts", default="/usr/bin/liggghts")
    a = p.parse_args()
    try:
        if a.scene.endswith((".yaml", ".yml")):
            cmd = [a.chutelab, "dem", "describe", "--config", a.scene]
            for s in a.set:
                cmd += ["--set", s]
            res = subprocess.run(cmd, capture_output=True, text=True)
            if res.returncode != 0:
                sys.exit(f"make_input.py: {' '.join(cmd)} failed: {res.stderr.strip()}")
            scene = json.loads(res.stdout)
        else:
            if a.set:
                sys.exit("make_input.py: --set needs a scene YAML, not a JSON")
            scene = json.load(open(a.scene))
    except (OSError, json.JSONDecodeError) as e:
        sys.exit(f"make_input.py: {a.scene}: {e}")
    if scene.get("kind") != "dem_scene":
        sys.exit(f"make_input.py: {a.scene}: not a dem_scene JSON (kind = {scene.get('kind')!r})")
    chunks = make(scene, a.outdir, a)
    print(f"make_input.py: wrote {a.outdir}/in.chute, chute.stl, slab.in, schedule.in ({len(chunks)} chunks)")
    if not a.run:
        return
    # not "-screen none": LIGGGHTS 3.8 then crashes in the STL reader (fprintf to a null screen)
    cmd = ["nice", "-n", "10", a.liggghts, "-in", "in.chute", "-echo", "none"]
    if a.np > 1:
        cmd = ["nice", "-n", "10", "mpirun", "--allow-run-as-root", "-np", str(a.np)] + cmd[3:]
    with open(os.path.join(a.outdir, "screen.liggghts"), "w") as screen:
        res = subprocess.run(cmd, cwd=a.outdir, stdout=screen, stderr=subprocess.STDOUT)
    log = os.path.join(a.outdir, "log.liggghts")
    if res.returncode != 0:
        tail = open(log).read()[-1500:] if os.path.exists(log) else ""
        sys.exit(f"make_input.py: liggghts failed (exit {res.returncode}); end of {log}:\n{tail}")
    rows, lost, loop, psteps, steps = summarize(log, scene["particle"]["mass"])
    step_t = max(1, len(rows) // 15)
    print("time_s,particles")
    for t, n in rows[::step_t] + rows[-1:]:
        print(f"{t:.4f},{n}")
    print(f"lost (outlet + rims): {lost} particles = {lost * scene['particle']['mass']:.5g} kg")
    print(f"loop time {loop:.1f} s for {steps} steps; {psteps / max(loop, 1e-9):.3g} particle-steps/s")


if __name__ == "__main__":
    main()
