#!/usr/bin/env bash
# The command against the engine in one sitting (issue 13): `chutelab piv` on 20 pairs of
# ../shared/piv_ref/openpiv_test2 with --threads 2, whole process (hyperfine), alternated with
# the in-process benchmark (piv_speed, default preset, 2 threads).
#   bench/piv/command_speed.sh [rounds]     (default 3; run on a quiet machine)
set -euo pipefail
root="$(cd "$(dirname "$0")/../.." && pwd)"
rounds="${1:-3}"
dir="$root/../shared/piv_ref/openpiv_test2"
out="$(mktemp -d)"
trap 'rm -rf "$out"' EXIT
pairs=""
for _ in $(seq 20); do pairs="$pairs $dir/2image_00.tif $dir/2image_01.tif"; done
echo "# $(date -u '+%Y-%m-%d %H:%M UTC'), $(nproc) cores, load:$(uptime | sed 's/.*load average://')"
for round in $(seq "$rounds"); do
  engine_ms=$("$root/build/bench/piv/piv_speed" --benchmark_filter='preset:0/threads:2' \
    --benchmark_min_time=2 --benchmark_format=csv 2>/dev/null |
    awk -F, '/PivPair/ {print $3}')
  hyperfine --style none --runs 5 --warmup 1 --export-json "$out/h.json" \
    "$root/build/apps/chutelab -q piv $pairs --out $out/f.h5 --threads 2" > /dev/null
  command_s=$(python3 -c "import json; print(json.load(open('$out/h.json'))['results'][0]['mean'])")
  python3 - "$engine_ms" "$command_s" "$round" <<'PY'
import sys
engine_ms, command_s, round_ = float(sys.argv[1]), float(sys.argv[2]), sys.argv[3]
engine = 1000.0 / engine_ms
command = 20.0 / command_s
print(f"round {round_}: piv_speed {engine_ms:.1f} ms/pair = {engine:.2f} pairs/s; "
      f"chutelab piv 20 pairs {command_s:.3f} s = {command:.2f} pairs/s; "
      f"ratio {command / engine:.2f}")
PY
done
echo "# load after:$(uptime | sed 's/.*load average://')"
