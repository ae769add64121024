"""Per-view latency of each pipeline stage, on one core, for the report's objects.

Usage: python benchmarks/latency.py [--poses 0,4] [--views 10] [--cores 1]

Runs PCA episodes that never stop at a grasp (the detector runs and its answer is discarded), so
every episode fuses the full number of views, and prints the median time per view of each stage
(render, segment, fuse, grasp check, next view) and of the total, per object and overall.
Pinning to one core uses ``os.sched_setaffinity`` and single-threaded Open3D ray casting.
"""

from __future__ import annotations

import argparse
import os
import statistics
import sys


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--poses", default="0,4", help="spawn poses, comma separated (0,4)")
    parser.add_argument("--views", type=int, default=10, help="views per episode (10)")
    parser.add_argument("--cores", type=int, default=1, help="cores to pin to (1)")
    parser.add_argument("--objects", default="bowl,pitcher,mug,knife,sugar_box")
    args = parser.parse_args()
    for var in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
        os.environ[var] = str(args.cores)
    if hasattr(os, "sched_setaffinity"):
        os.sched_setaffinity(0, set(sorted(os.sched_getaffinity(0))[: args.cores]))

    from viewgrasp import DepthCamera, EpisodeConfig
    from viewgrasp.grasping import ReportDetector
    from viewgrasp.state_machine import run_episode

    class NeverStop:
        """Runs the real detector (so it is timed) and reports no grasp."""

        name = "report-never-stop"

        def __init__(self) -> None:
            self.inner = ReportDetector()

        def detect(self, cloud):  # type: ignore[no-untyped-def]
            self.inner.detect(cloud)
            return []

    stages = ("render", "segment", "fuse", "grasp", "next_view", "total")
    print(
        f"cores available {os.cpu_count()}, pinned to {args.cores}; views per episode {args.views}"
    )
    header = f"{'object':<10}" + "".join(f"{s:>11}" for s in stages) + f"{'fused pts':>11}"
    print("median ms per view")
    print(header)
    every: dict[str, list[float]] = {s: [] for s in stages}
    camera = DepthCamera(nthreads=args.cores)
    for name in args.objects.split(","):
        per: dict[str, list[float]] = {s: [] for s in stages}
        fused: list[int] = []
        for pose in (int(p) for p in args.poses.split(",")):
            config = EpisodeConfig(object=name, pose=pose, planner="pca", max_views=args.views)
            result = run_episode(config, camera=camera, detector=NeverStop())
            for record in result.view_records:
                for s in stages:
                    if s in record.timings_ms:
                        per[s].append(record.timings_ms[s])
                fused.append(record.fused_points)
        for s in stages:
            every[s] += per[s]
        row = "".join(
            f"{statistics.median(per[s]) if per[s] else float('nan'):11.1f}" for s in stages
        )
        print(f"{name:<10}{row}{max(fused):>11}", flush=True)
    row = "".join(f"{statistics.median(every[s]):11.1f}" for s in stages)
    print(f"{'all':<10}{row}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
