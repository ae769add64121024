"""Benchmark throughput: the report's grid (5 objects x 10 poses x 2 planners, seed 0 = 100
episodes) run with 1 worker and with 2, episodes per second for each and the speed-up.

Usage: python benchmarks/throughput.py [--workers 1,2] [--max-views 10] [--no-settle]

Each run goes into a fresh temporary folder through ``viewgrasp.bench.grid.run_benchmark`` (the
same code as ``viewgrasp benchmark``), so the times include starting the worker processes,
writing the SQLite rows and the episode files, and the summary. Target: the grid in under two
minutes on a 2-core machine, near-linear speed-up. "cores busy" is the workers' CPU time over the
wall time: well below the worker count means other processes share the machine. The first
episode of each object builds its V-HACD collision shape unless it is cached
(``~/.cache/viewgrasp``); run twice for warm numbers.
"""

from __future__ import annotations

import argparse
import os
import resource
import sys
import tempfile
import time
from typing import Any

from viewgrasp.bench.grid import BenchmarkSettings, parse_int_range, parse_objects, run_benchmark


def _children_cpu_s() -> float:
    """CPU time of the finished child processes (the benchmark's workers), [s]."""
    usage = resource.getrusage(resource.RUSAGE_CHILDREN)
    return usage.ru_utime + usage.ru_stime


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--workers", default="1,2", help="worker counts to compare (1,2)")
    parser.add_argument("--max-views", type=int, default=10)
    parser.add_argument("--no-settle", action="store_true")
    parser.add_argument("--detector", default="report", help="grasp detector (report)")
    args = parser.parse_args()
    counts = parse_int_range(args.workers, name="--workers", minimum=1)
    settings = BenchmarkSettings(
        max_views=args.max_views, settle=not args.no_settle, detector=args.detector
    )
    grid: dict[str, Any] = {
        "objects": parse_objects("report"),
        "poses": tuple(range(10)),
        "planners": ("pca", "fixed"),
        "seeds": (0,),
    }
    total = len(grid["objects"]) * len(grid["poses"]) * len(grid["planners"])
    print(f"report grid: {total} episodes, {os.cpu_count()} cores, settings {settings.to_dict()}")
    rates: dict[int, float] = {}
    outcomes: dict[int, dict[str, tuple[Any, ...]]] = {}
    for workers in counts:
        with tempfile.TemporaryDirectory(prefix="viewgrasp-throughput-") as out:
            load, cpu0 = os.getloadavg()[0], _children_cpu_s()
            start = time.perf_counter()
            summary = run_benchmark(out, **grid, settings=settings, workers=workers, quiet=True)
            elapsed = time.perf_counter() - start
            cpu = _children_cpu_s() - cpu0
        rates[workers] = total / elapsed
        outcomes[workers] = {
            f"{r['object']} pose {r['pose']} {r['planner']}": (r["views"], r["stop_reason"])
            for r in summary.rows
        }
        per_planner = ", ".join(f"{g.planner} {g.successes}/{g.episodes}" for g in summary.planners)
        print(
            f"workers {workers}: {elapsed:6.1f} s, {rates[workers]:.2f} episodes/s;"
            f" worker CPU {cpu / total:.2f} s/episode, {cpu / elapsed:.2f} cores busy"
            f" (load before {load:.2f}); {per_planner}, errors"
            f" {sum(g.errors for g in summary.planners)}",
            flush=True,
        )
    base = counts[0]
    for workers in counts[1:]:
        print(
            f"speed-up {workers} vs {base} worker(s): {rates[workers] / rates[base]:.2f}x"
            f" (ideal {workers / base:.0f}x)"
        )
        differ = [k for k, v in outcomes[workers].items() if outcomes[base].get(k) != v]
        print(f"outcomes (views, stop reason) that differ from the first run: {len(differ)}")
        for key in differ:
            print(f"  {key}: {outcomes[base].get(key)} -> {outcomes[workers][key]}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
