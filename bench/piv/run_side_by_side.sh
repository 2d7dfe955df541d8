#!/usr/bin/env bash
# chutelab beside openpiv-python on the same rendered pairs (bench/piv/piv_side_by_side.cpp).
#   bench/piv/run_side_by_side.sh [OUTDIR]      (after scripts/install-deps --bench and a build)
set -euo pipefail
root="$(cd "$(dirname "$0")/../.." && pwd)"
out="${1:-$root/build/bench/piv/side_by_side}"
peer="$root/../shared/peers/openpiv-python"
[ -f "$peer/run_windef.py" ] || { echo "run_side_by_side: no openpiv-python in $peer" >&2; exit 2; }
# openpiv-python asks importlib for its own version: a metadata stub beside the sources.
meta="$out/meta"
mkdir -p "$meta/OpenPIV-0.25.4.dist-info"
printf 'Metadata-Version: 2.1\nName: OpenPIV\nVersion: 0.25.4\n' \
  > "$meta/OpenPIV-0.25.4.dist-info/METADATA"
echo "# $(date -u '+%Y-%m-%d %H:%M UTC'), $(nproc) cores, load:$(uptime | sed 's/.*load average://')"
PYTHONPATH="$meta" OMP_NUM_THREADS=1 "$root/build/bench/piv/piv_side_by_side" "$out" "$peer" 1
