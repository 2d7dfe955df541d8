#!/usr/bin/env bash
# Issue 29's bound case: the paper's chute at 16 rpm filmed as the lab films it, every bead in
# view and 5 % of them blue, by the three PTV cameras of rigs/ptv_rig.yaml (plate at the station
# z = 0.4 m) for 200 frames at 2000 fps; then `chutelab ptv` in bead mode (and the blob-centroid
# baseline), `chutelab bedheight`, and bench/ptv/beads_paper_score.py against the DEM truth.
#
#   bench/ptv/beads_paper.sh CHECKPOINT [DIR]
#
# CHECKPOINT: a `chutelab dem` checkpoint of a steady 16 rpm run of scenes/shirsath2015.yaml; the
# run continues from it with its own configuration for 0.104 s, writing dem.run.view frames of
# the station over 0.1 s from the first field sample (201 frames) and averaging its fields over
# the same span (the bed-height truth). Each step is
# skipped when its output exists. Time (2026-12-24, 2 cores): see bench/RESULTS.md.
set -euo pipefail
root=$(cd "$(dirname "$0")/../.." && pwd)
chutelab=${CHUTELAB:-$root/build/apps/chutelab}
python=/usr/bin/python3
[ -x "$chutelab" ] || { echo "beads_paper: $chutelab not found; run scripts/build" >&2; exit 2; }
[ $# -ge 1 ] && [ -f "$1" ] || { echo "usage: beads_paper.sh CHECKPOINT [DIR]" >&2; exit 2; }
checkpoint=$(cd "$(dirname "$1")" && pwd)/$(basename "$1")
out=${2:-$root/../out/beads_paper}
mkdir -p "$out"
out=$(cd "$out" && pwd)
cd "$root/data_samples"  # rigs/ and plates/ are named relative to here
timed() {  # NAME COMMAND...: the command's wall time into $out/NAME.seconds
  local name=$1 start=$SECONDS
  shift
  "$@"
  echo "$((SECONDS - start))" >"$out/$name.seconds"
}

# 1. The DEM: 0.104 s more from the checkpoint, view frames of the station every 0.5 ms.
if [ ! -f "$out/run.h5" ]; then
  "$python" - "$checkpoint" "$out/scene.yaml" <<'EOF'
import sys, h5py
f = h5py.File(sys.argv[1], "r")
config = f.attrs["config"]
open(sys.argv[2], "w").write(config.decode() if isinstance(config, bytes) else config)
print(f["state"].attrs["time"], file=open(sys.argv[2] + ".time", "w"))
EOF
  t0=$(cat "$out/scene.yaml.time")
  end=$("$python" -c "print($t0 + 0.104)")
  timed dem "$chutelab" -q dem --config "$out/scene.yaml" --restart "$checkpoint" \
    --out "$out/run.part.h5" --set "dem.run.end_time=$end" --set dem.run.average_time=0.102 \
    --set dem.run.stop_when_steady=false --set dem.run.snapshot_interval=0 \
    --set dem.run.checkpoint_interval=0 --set dem.run.view.interval=0.0005 \
    --set dem.run.view.duration=0.1 --set "dem.run.view.box_min=[-0.04, 0, 0.35]" \
    --set "dem.run.view.box_max=[0.04, 0.04, 0.45]"
  mv "$out/run.part.h5" "$out/run.h5"
fi

# 2. The recording: every bead, 5 % of them tracers (every 20th id).
if [ ! -f "$out/render/beads/sequence.yaml" ]; then
  cat >"$out/render.yaml" <<'EOF'
render_dem:
  piv: {enabled: false}
  ptv: {enabled: false}
  beads: {enabled: true, rig: rigs/ptv_rig.yaml, world: plate, plate_z_m: 0.4, frames: 200,
          tracer_fraction: 0.05}
EOF
  timed render "$chutelab" -q render dem --config "$out/render.yaml" --run "$out/run.h5" \
    --out "$out/render"
fi

# 3. The cameras, calibrated on the bundled dot plates of the same rig.
if [ ! -f "$out/cameras/cam3.yaml" ]; then
  mkdir -p "$out/cameras"
  for cam in cam1 cam2 cam3; do
    images=()
    while read -r z file; do images+=(--image "$z=plates/$cam/$file"); done <plates/heights.txt
    "$chutelab" -q calibrate --plate plates/plate.yaml "${images[@]}" --out "$out/cameras/$cam.yaml"
  done
fi

# 4. PTV in bead mode, and the blob-centroid baseline on the same frames. The plates stand at 0
# to 30 mm and the 16 rpm bed heaps to the rim (35 mm): a 6 mm volume margin. The bed height on
# the DEM's columns (28 across the chute's 70 mm): the surface slopes 0.6 across at 16 rpm, and
# a column's half-maximum height depends on its width (bench/RESULTS.md).
for mode in sphere blob; do
  if [ ! -f "$out/tracks_$mode.h5" ]; then
    cat >"$out/ptv_$mode.yaml" <<EOF
ptv:
  beads: {enabled: true, diameter_m: 0.003, blob_centroids: $([ $mode = blob ] && echo true || echo false)}
  correspondence: {volume_margin_m: 0.006}
  tracking: {dt_s: 0.0005, min_length_frames: 5}
EOF
    frames=()
    for cam in cam1 cam2 cam3; do
      frames+=(--camera "$out/cameras/$cam.yaml" --frames "$out/render/beads/$cam/%05d.png")
    done
    timed "ptv_$mode" "$chutelab" ptv --config "$out/ptv_$mode.yaml" "${frames[@]}" \
      --out "$out/tracks_$mode.h5" 2>"$out/ptv_$mode.log"
    tail -2 "$out/ptv_$mode.log"
  fi
  "$chutelab" -q bedheight --config paper/bedheight.yaml --set bedheight.x_cells=28 \
    --set "bedheight.y_range_m=[0, 0.035]" --tracks "$out/tracks_$mode.h5" \
    --out "$out/bed_$mode.h5"
done

# 5. The scores against the truth.
"$python" "$root/bench/ptv/beads_paper_score.py" "$out"
