#!/usr/bin/env python3
"""Cost per step of the DEM over MPI ranks (z slabs; each rank holds the next slab's first cell
layer as ghosts and sends the face forces back),
estimated for 1e6-1e8 particles from the figures measured on dem_bench (bench/RESULTS.md,
issue 19) and stated network assumptions. An estimate, not a measurement.

  ranks_cost_model.py [--per-core 4.8e7] [--latency 2e-6] [--bandwidth 1e10]
"""
import argparse

p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
# Measured here (dem_bench, 2-core EPYC VM, 2026-12-22): one thread's particle-steps/s (whole
# steps, rebuilds included), the thread efficiency of 2 threads (8.1e7 / (2 x 4.8e7)) and the
# bytes a ghost costs per step (x, v, w: 9 doubles). The moves at rebuilds (0.5 % of the
# particles per rebuild on dem_bench) are left out.
p.add_argument("--per-core", type=float, default=4.8e7)
p.add_argument("--thread-efficiency", type=float, default=0.85)
p.add_argument("--ghost-bytes", type=float, default=72.0)
# Assumed network (a cluster's InfiniBand): per-message latency and bandwidth.
p.add_argument("--latency", type=float, default=2e-6)
p.add_argument("--bandwidth", type=float, default=1e10)
p.add_argument("--cut", type=float, default=3.3e-3)  # cell layer: d + skin for 3 mm beads
p.add_argument("--dt", type=float, default=2.5e-6)
a = p.parse_args()

# (particles, chute length along the slabs): a lab chute, a long chute, a full-size transfer chute.
cases = [(1e6, 2.0), (1e7, 5.0), (1e8, 10.0)]
layouts = [(1, 1), (1, 32), (8, 32), (64, 32), (512, 32)]  # (ranks, threads per rank)
print(f"{'particles':>10} {'L m':>5} {'ranks x thr':>12} {'ghosts/rank':>12} {'compute ms':>11} "
      f"{'ghost ms':>9} {'sync ms':>8} {'step ms':>8} {'eff':>5} "
      f"{'h per sim s':>11}")
for n, length in cases:
    layer = n * a.cut / length  # particles per cell layer
    single = n / a.per_core
    for ranks, threads in layouts:
        if ranks > length / a.cut:
            continue  # slabs thinner than one cell layer
        owned = n / ranks
        cores = threads * (a.thread_efficiency if threads > 1 else 1.0)
        ghosts = 0 if ranks == 1 else layer
        compute = owned / (a.per_core * cores)
        # Two messages: the ghosts' state out, the face forces back (small beside it).
        ghost = 0 if ranks == 1 else 2 * a.latency + layer * a.ghost_bytes / a.bandwidth
        sync = 0 if ranks == 1 else 2 * a.latency * max(1, (ranks - 1).bit_length())
        step = compute + ghost + sync
        eff = single / (step * ranks * threads)
        hours = step / a.dt / 3600
        print(f"{n:10.0e} {length:5.1f} {ranks:>5} x {threads:<4} {ghosts:12.0f} {1e3*compute:11.3f} "
              f"{1e3*ghost:9.3f} {1e3*sync:8.3f} {1e3*step:8.3f} {eff:5.2f} "
              f"{hours:11.2f}")
