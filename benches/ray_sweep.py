"""`sip_py.sweep` on a local Ray runtime beside `sip sweep`, on the same grid, in one run (issue 19).

    .venv/bin/python benches/ray_sweep.py [--seeds 10] [--cpus 2] [--sip target/release/sip]

Prints the study's throughput (runs/s, wall clock of the whole sweep, Ray's start not included)
for both, with one run per Tune trial and with 20, and the overhead: CPU-seconds of the sweep
per run beyond the native run's own wall time.
"""

from __future__ import annotations

import argparse
import statistics
import subprocess
import tempfile
import time

import ray

import sip_py


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--seeds", type=int, default=10)
    ap.add_argument("--cpus", type=int, default=2)
    ap.add_argument("--sip", default="target/release/sip")
    args = ap.parse_args()
    grid = dict(algos=["vpg"], lrs=[0.01, 0.03], gammas=[0.95, 0.99], seeds=args.seeds)
    with tempfile.TemporaryDirectory() as tmp:
        t = time.perf_counter()
        subprocess.run(
            [args.sip, "sweep", "--quiet", "--algos", "vpg", "--lrs", "0.01,0.03", "--gammas", "0.95,0.99",
             "--seeds", str(args.seeds), "--threads", str(args.cpus), "--out", f"{tmp}/native"],
            check=True, capture_output=True,
        )
        native = time.perf_counter() - t
        ray.init(num_cpus=args.cpus, include_dashboard=False, log_to_driver=False, configure_logging=False)
        results = {}
        for k in (1, 20):
            t = time.perf_counter()
            r = sip_py.sweep(**grid, out=f"{tmp}/ray{k}", name=f"k{k}", runs_per_trial=k)
            results[k] = (time.perf_counter() - t, r)
        ray.shutdown()
    runs = len(results[1][1]["rows"])
    native_run = statistics.median(row["wall_seconds"] for row in results[1][1]["rows"])
    print(f"| grid: VPG nominal, 2 lrs x 2 gammas x {args.seeds} seeds ({runs} runs) | wall | runs/s | CPU-seconds per run beyond the native run |")
    print("|---|---:|---:|---:|")
    print(f"| `sip sweep --threads {args.cpus}` | {native:.2f} s | {runs / native:.0f} | - |")
    for k, (wall, r) in results.items():
        assert len(r["rows"]) == runs and not r["interrupted"]
        extra = wall * args.cpus / runs - native_run
        print(f"| `sip_py.sweep`, local Ray ({args.cpus} CPUs), {k} run(s) per trial | {wall:.2f} s | {runs / wall:.1f} | {extra:.3f} s |")
    print(f"\nmedian native run: {native_run * 1e3:.1f} ms; Ray's start (ray.init) is not in the walls above")


if __name__ == "__main__":
    main()
