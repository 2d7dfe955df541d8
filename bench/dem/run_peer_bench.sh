#!/bin/bash
# Alternates LAMMPS gran/hooke/history and chutelab's dem_peer_check on the dem_bench scene, in
# the same sitting, N times each; prints one line per run. Usage:
#   run_peer_bench.sh BUILD_DIR WORK_DIR [N] [threads]
# WORK_DIR receives in.chute_lammps and the unpacked chute_init.data.
set -euo pipefail
build=$1; work=$2; n=${3:-3}; threads=${4:-1}
bench=$(cd "$(dirname "$0")/../../../shared/dem_bench" && pwd)  # ../shared beside the clone
mkdir -p "$work"; cd "$work"
cp -f "$bench/in.chute_lammps" .
[ -f chute_init.data ] || gzip -dc "$bench/chute_init.data.gz" > chute_init.data
particles=14060
for k in $(seq 1 "$n"); do
  if [ "$threads" = 1 ]; then
    OMP_NUM_THREADS=1 lmp -in in.chute_lammps -var warm 2000 -var nrun 5000 -log lmp_$k.log > /dev/null
  else
    mpirun --allow-run-as-root --bind-to core -np "$threads" lmp -in in.chute_lammps \
      -var warm 2000 -var nrun 5000 -log lmp_$k.log > /dev/null
  fi
  loop=$(grep "for 5000 steps" lmp_$k.log | awk '{print $4}')
  # %CPU of the timed run (per MPI task): CPU seconds = loop * %CPU / 100 (with -np 2 this is
  # per task, so cpu_psteps is then per core).
  pcpu=$(grep "CPU use" lmp_$k.log | tail -1 | awk '{print $1}' | tr -d %)
  ke=$(awk '/^ +7000 /{print $3, $5}' lmp_$k.log)
  echo "lammps threads=$threads run=$k loop=$loop psteps=$(python3 -c "print(f'{$particles*5000/$loop:.4g}')") cpu=$(python3 -c "print(f'{$loop*$pcpu/100:.3f}')") cpu_psteps=$(python3 -c "print(f'{$particles*5000/($loop*$pcpu/100):.4g}')") ke_vz=$ke"
  OMP_NUM_THREADS=$threads OMP_PROC_BIND=true "$build/bench/dem/dem_peer_check" chute_init.data "$threads" |
    sed "s/^/chutelab run=$k /"
done
