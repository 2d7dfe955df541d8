#!/usr/bin/env bash
# LIGGGHTS beside `chutelab dem` on the small rotating scene cut at z = 0.1 m (0.05 s, 16 rpm,
# ~2 s of LIGGGHTS): bench/dem/liggghts/make_input.py writes its input from `chutelab dem
# describe`, LIGGGHTS runs it, `chutelab dem import` reads its binary dump back. The two codes
# must have fed the same particles and agree on their mean velocity (the Coriolis drift across
# the chute among them); the import must refuse the dump without its column names or in the
# wrong frame. Without liggghts: a failure under CI, a skip (77) elsewhere.
#   liggghts_small_test.sh CHUTELAB SOURCE_DIR WORK_DIR
set -euo pipefail
chutelab=$1; source_dir=$2; work=$3
if ! command -v liggghts >/dev/null; then
  echo "liggghts (Debian package liggghts) missing"
  [ -n "${CI:-}" ] && exit 1
  exit 77
fi
rm -rf "$work"; mkdir -p "$work"; cd "$work"
scene=$source_dir/data_samples/scenes/small.yaml
cut=(--set dem.chute.z_outlet=0.1 --set dem.run.end_time=0.05 --set dem.run.average_time=0.02)
columns='import.binary_columns=[id, type, radius, mass, x, y, z, vx, vy, vz, omegax, omegay, omegaz]'
/usr/bin/python3 "$source_dir/bench/dem/liggghts/make_input.py" "$scene" liggghts "${cut[@]}" \
  --chutelab "$chutelab" --binary --run > make_input.log
"$chutelab" -q dem import --config "$scene" "${cut[@]}" --set "$columns" --out liggghts.h5 \
  liggghts/dump.chute.bin
"$chutelab" -q dem --config "$scene" "${cut[@]}" --out chutelab.h5
# Refusals on the real dump: no column names; the wrong frame (x and y swapped: the bed on a side).
if "$chutelab" -q dem import --config "$scene" "${cut[@]}" --out bad.h5 liggghts/dump.chute.bin \
  2> no_names.txt; then echo "a binary dump without column names was accepted"; exit 1; fi
grep -q "import.binary_columns" no_names.txt
if "$chutelab" -q dem import --config "$scene" "${cut[@]}" --set "$columns" \
  --set 'import.axes=[y, -x, z]' --out bad.h5 liggghts/dump.chute.bin 2> frame.txt; then
  echo "a dump in the wrong frame was accepted"; exit 1; fi
grep -q "above its rims" frame.txt
/usr/bin/python3 - <<'PY'
import sys
import h5py
import numpy as np

def last(path):
    h = h5py.File(path, "r")
    g = h["snapshots"][sorted(h["snapshots"])[-1]]
    return g.attrs["time"], g["velocity"][()], h["fields/surface_samples"][()]

t_l, v_l, n_l = last("liggghts.h5")
t_c, v_c, n_c = last("chutelab.h5")
ml, mc = v_l.mean(axis=0), v_c.mean(axis=0)
print(f"t = {t_l:.5f} / {t_c:.5f} s; particles {len(v_l)} / {len(v_c)}; mean v LIGGGHTS "
      f"{ml.round(4)}, chutelab {mc.round(4)} m/s; surface columns {int((n_l > 0).sum())} / "
      f"{int((n_c > 0).sum())}")
ok = len(v_l) == len(v_c) and len(v_c) > 300
ok &= abs(ml[0] - mc[0]) <= 0.003 and mc[0] < -0.03  # the Coriolis drift, same sign and size
ok &= abs(ml[2] - mc[2]) <= 0.01
ok &= abs(int((n_l > 0).sum()) - int((n_c > 0).sum())) <= 10
sys.exit(0 if ok else 1)
PY
