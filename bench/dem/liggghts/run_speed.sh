#!/usr/bin/env bash
# LIGGGHTS and `chutelab dem` as whole processes on the paper's chute at steady state, from the
# same dense bed, alternating, N rounds: LIGGGHTS on 1 and 2 ranks from the last snapshot of a
# chutelab run (make_input.py --state), chutelab on 1 and 2 threads and 2 ranks from that run's
# checkpoint (--restart), each for DURATION s simulated with the feed and the outlet working.
# Prints one line per run: wall seconds of the whole process, particle-steps/s (particles at the
# start x steps / wall), and for LIGGGHTS its own loop time.
#   run_speed.sh CHUTELAB RUN.h5 CHECKPOINT.h5 WORK_DIR [N] [DURATION] [--set ...]
# RUN.h5 and CHECKPOINT.h5 come from one run of scenes/shirsath2015.yaml; the --set arguments
# (after the first six) repeat that run's settings (the restart refuses other physics); SCENE=
# another scene file.
set -euo pipefail
chutelab=$1; run=$2; checkpoint=$3; work=$4; n=${5:-2}; duration=${6:-0.02}
shift 6 || shift $#
here=$(cd "$(dirname "$0")" && pwd)
scene=${SCENE:-$here/../../../data_samples/scenes/shirsath2015.yaml}
mkdir -p "$work"; cd "$work"
sets=("$@")
particles=$(/usr/bin/python3 -c "import h5py,sys; f=h5py.File(sys.argv[1]); s=sorted(f['snapshots'], key=lambda n: f['snapshots'][n].attrs['time'])[-1]; print(len(f['snapshots'][s]['id']))" "$run")
t0=$(/usr/bin/python3 -c "import h5py,sys; print(h5py.File(sys.argv[1])['state'].attrs['time'])" "$checkpoint")
dt=$(/usr/bin/python3 -c "import h5py,sys; print(h5py.File(sys.argv[1]).attrs['dt'])" "$run")
steps=$(/usr/bin/python3 -c "print(round($duration / $dt))")
end=$(/usr/bin/python3 -c "print($t0 + $duration)")
"$here/make_input.py" "$scene" liggghts --chutelab "$chutelab" "${sets[@]}" --state "$run" \
  --end-time "$duration" --no-dump > /dev/null
wall() { /usr/bin/time -f %e "$@" 2>&1 >/dev/null | tail -1; }
ligg() {  # RANKS ROUND
  (cd liggghts && rm -f log.liggghts)
  local w
  if [ "$1" = 1 ]; then
    w=$(cd liggghts && wall liggghts -in in.chute -echo none)
  else
    w=$(cd liggghts && wall mpirun --allow-run-as-root -np "$1" liggghts -in in.chute -echo none)
  fi
  local loop
  loop=$(awk '/^Loop time/{s += $4} END {print s}' liggghts/log.liggghts)
  echo "liggghts ranks=$1 round=$2 wall=$w loop=$loop psteps=$(/usr/bin/python3 -c "print(f'{$particles*$steps/$w:.3g}')")"
}
ours() {  # threads|ranks COUNT ROUND
  rm -f ours.h5 ours.h5.*
  local cmd=("$chutelab" -q dem --config "$scene" "${sets[@]}" --restart "$checkpoint" --out ours.h5
             --set "dem.run.end_time=$end" --set dem.run.checkpoint_interval=0) w
  if [ "$1" = ranks ]; then
    w=$(OMPI_ALLOW_RUN_AS_ROOT=1 OMPI_ALLOW_RUN_AS_ROOT_CONFIRM=1 wall mpirun -np "$2" "${cmd[@]}" --threads 1)
  else
    w=$(wall "${cmd[@]}" --threads "$2")
  fi
  echo "chutelab $1=$2 round=$3 wall=$w psteps=$(/usr/bin/python3 -c "print(f'{$particles*$steps/$w:.3g}')")"
}
for k in $(seq 1 "$n"); do
  ligg 1 "$k"; ours threads 1 "$k"
  ligg 2 "$k"; ours threads 2 "$k"; ours ranks 2 "$k"
done
