#!/usr/bin/env python3
"""The cost of calling PIV from Python (issue 18): chutelab.piv on the 1-MP pair of
../shared/piv_ref/openpiv_test2 from NumPy arrays, against the in-process C++ benchmark
(piv_speed, default preset, 2 threads), alternated in one sitting.

    PYTHONPATH=build/python /usr/bin/python3 bench/python/piv_overhead.py [rounds] [build]
"""
import json
import os
import pathlib
import statistics
import subprocess
import sys
import time

import chutelab

root = pathlib.Path(__file__).resolve().parents[2]
rounds = int(sys.argv[1]) if len(sys.argv) > 1 else 3
build = pathlib.Path(sys.argv[2]) if len(sys.argv) > 2 else root / "build"
pair = root.parent / "shared" / "piv_ref" / "openpiv_test2"
a = chutelab.read_image(str(pair / "2image_00.tif"))
b = chutelab.read_image(str(pair / "2image_01.tif"))
chutelab.set_threads(2)
chutelab.piv(a, b)  # warm-up: buffers, FFT plans


def python_ms(seconds=4.0):
    times = []
    end = time.perf_counter() + seconds
    while time.perf_counter() < end:
        t0 = time.perf_counter()
        chutelab.piv(a, b)
        times.append(time.perf_counter() - t0)
    return 1000 * statistics.median(times), len(times)


def engine_ms():
    out = subprocess.run(
        [str(build / "bench" / "piv" / "piv_speed"), "--benchmark_filter=preset:0/threads:2",
         "--benchmark_min_time=4", "--benchmark_format=json"],
        capture_output=True, text=True, check=True).stdout
    return json.loads(out)["benchmarks"][0]["real_time"]


print(f"# {time.strftime('%Y-%m-%d %H:%M UTC', time.gmtime())}, {os.cpu_count()} cores, "
      f"{a.shape[1]}x{a.shape[0]} {a.dtype}, load {os.getloadavg()[0]:.2f}")
for r in range(rounds):
    engine = engine_ms()
    python, n = python_ms()
    print(f"round {r + 1}: piv_speed {engine:.1f} ms/pair; chutelab.piv {python:.1f} ms/pair "
          f"(median of {n}); python / engine = {python / engine:.3f}")
