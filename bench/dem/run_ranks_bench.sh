#!/bin/bash
# The issue-19 sitting on the dem_bench scene, N rounds, alternating: LAMMPS on 2 MPI ranks,
# chutelab on 2 ranks x 1 thread, chutelab on 1 rank x 2 threads (same warm-up and timed steps).
# Prints one line per run; particle-steps/s are of the whole timed run (wall clock).
#   run_ranks_bench.sh BUILD_DIR WORK_DIR [N]
set -euo pipefail
build=$1; work=$2; n=${3:-3}
bench=$(cd "$(dirname "$0")/../../../shared/dem_bench" && pwd)  # ../shared beside the clone
mkdir -p "$work"; cd "$work"
cp -f "$bench/in.chute_lammps" .
[ -f chute_init.data ] || gzip -dc "$bench/chute_init.data.gz" > chute_init.data
export OMPI_ALLOW_RUN_AS_ROOT=1 OMPI_ALLOW_RUN_AS_ROOT_CONFIRM=1
particles=14060
for k in $(seq 1 "$n"); do
  mpirun --bind-to core -np 2 lmp -in in.chute_lammps -var warm 2000 -var nrun 5000 \
    -log lmp2_$k.log > /dev/null
  loop=$(grep "for 5000 steps" lmp2_$k.log | awk '{print $4}')
  ke=$(awk '/^ +7000 /{print $3, $5}' lmp2_$k.log)
  echo "lammps ranks=2 run=$k loop=$loop psteps=$(python3 -c "print(f'{$particles*5000/$loop:.4g}')") ke_vz=$ke"
  OMP_NUM_THREADS=1 mpirun --bind-to core -np 2 "$build/bench/dem/dem_peer_check" chute_init.data 1 |
    sed "s/^/chutelab run=$k /"
  OMP_NUM_THREADS=2 OMP_PROC_BIND=true "$build/bench/dem/dem_peer_check" chute_init.data 2 |
    sed "s/^/chutelab run=$k /"
done
