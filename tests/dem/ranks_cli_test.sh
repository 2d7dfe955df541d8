#!/usr/bin/env bash
# `mpirun -np 2 chutelab dem` writes the bits of one process: the small rotating scene (feed,
# outlet, 16 rpm) on 1 process and on 2 ranks (1 and 2 threads each) gives the same run file,
# every dataset; a checkpoint written by 2 ranks restarts on 1 and ends in the same state; ranks
# given different settings are refused.
#   ranks_cli_test.sh CHUTELAB MPIEXEC SCENE WORK_DIR
set -euo pipefail
chutelab=$1; mpiexec=$2; scene=$3; work=$4
rm -rf "$work"; mkdir -p "$work"; cd "$work"
run=(dem --config "$scene" --set dem.run.snapshot_interval=0.05)
"$chutelab" -q "${run[@]}" --threads 1 --out one.h5
"$mpiexec" -n 2 --oversubscribe "$chutelab" -q "${run[@]}" --threads 1 --out two.h5
"$mpiexec" -n 2 --oversubscribe "$chutelab" -q "${run[@]}" --threads 2 --out two_threads.h5
# The checkpoint at 0.15 s from 2 ranks, continued to the end on 1.
"$mpiexec" -n 2 --oversubscribe "$chutelab" -q "${run[@]}" --threads 1 --out half.h5 \
  --set dem.run.end_time=0.15 --set dem.run.checkpoint_interval=0.15
"$chutelab" -q "${run[@]}" --threads 1 --out restarted.h5 --restart half.h5.checkpoint.h5
# An MPMD launch whose ranks were given different settings is refused by every rank, and
# writes nothing (rank 0 would record its own physics for a run made with both).
if "$mpiexec" --oversubscribe -n 1 "$chutelab" -q "${run[@]}" --threads 1 --out mpmd.h5 : \
    -n 1 "$chutelab" -q "${run[@]}" --threads 1 --set dem.rpm=8 --out mpmd.h5 2>mpmd.log; then
  echo "an MPMD launch with two configurations was accepted"; exit 1
fi
grep -q "not given the same configuration" mpmd.log || { cat mpmd.log; exit 1; }
[ ! -e mpmd.h5 ] || { echo "the refused MPMD launch wrote mpmd.h5"; exit 1; }
/usr/bin/python3 - <<'PY'
import sys
import h5py
import numpy as np

def same(a, b, names, b_names=None):
    bad = []
    for name, other in zip(names, b_names or names):
        x, y = a[name][()], b[other][()]
        if x.shape != y.shape or x.tobytes() != y.tobytes():
            bad.append(name)
    return bad

one = h5py.File("one.h5", "r")
datasets = []
one.visititems(lambda n, o: datasets.append(n) if isinstance(o, h5py.Dataset) else None)
failed = False
for other in ["two.h5", "two_threads.h5"]:
    bad = same(one, h5py.File(other, "r"), datasets)
    print(f"{other}: {len(datasets) - len(bad)} of {len(datasets)} datasets bit-identical")
    failed |= bool(bad) or len(datasets) < 20
    if bad: print("  differ:", bad[:10])
# The last snapshots (the restarted run numbers its own from 0).
restarted = h5py.File("restarted.h5", "r")
last, last_r = (sorted(f["snapshots"].keys())[-1] for f in (one, restarted))
final = [f"snapshots/{last}/{k}" for k in one[f"snapshots/{last}"].keys()]
final_r = [f"snapshots/{last_r}/{k}" for k in one[f"snapshots/{last}"].keys()]
fields = [f"fields/{k}" for k in one["fields"].keys() if isinstance(one[f"fields/{k}"], h5py.Dataset)]
bad = same(one, restarted, final + fields, final_r + fields)
print(f"restarted.h5 (2-rank checkpoint, 1 process): {len(final + fields) - len(bad)} of "
      f"{len(final + fields)} final-snapshot and field datasets bit-identical")
failed |= bool(bad)
if bad: print("  differ:", bad[:10])
sys.exit(1 if failed else 0)
PY
