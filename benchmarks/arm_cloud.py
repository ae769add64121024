"""Does the arm leak into the cloud, and how far does it travel? The report grid, arm against free.

    .venv/bin/python benchmarks/arm_cloud.py [--arm runs/report_bench] [--free runs/free_s0]

Reads two benchmark folders of the same grid (``benchmarks/report_grids.py`` writes both: the
camera on the Panda, and the free camera) and prints, per robot and planner:

- the share of fused points farther than ``--far-m`` (1 cm) from the true mesh at its rest
  pose, over every episode's final cloud (the self filter's leaks, and any other outlier: the
  free camera's share is the floor the arm's is compared with);
- per episode after the home view (the moves between views, GOHOME left out): the camera's
  path [m] and its angle about the view sphere's centre [deg], the joint path [rad] and the
  execution time [s] (the arm only), means over the episodes.

Truth is read after the episodes, never during one.
"""

from __future__ import annotations

import argparse
import statistics
import sys
from collections import defaultdict
from pathlib import Path


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--arm", default="runs/report_bench")
    parser.add_argument("--free", default="runs/free_s0")
    parser.add_argument("--far-m", type=float, default=0.01)
    args = parser.parse_args()
    import numpy as np

    from viewgrasp.episode import read_episode
    from viewgrasp.truth.geometric import TrueObject
    from viewgrasp.truth.verify import rest_placement

    print(f"{'robot':<7}{'planner':<9}{'episodes':>9}{'points':>10}{'far':>7}{'far %':>8}"
          f"{'cam m':>8}{'cam deg':>9}{'joint rad':>10}{'exec s':>8}")  # fmt: skip
    for robot, folder in (("panda", args.arm), ("free", args.free)):
        records = sorted((Path(folder) / "episodes").glob("*.json"))
        if not records:
            print(f"{folder}: no episode records (run benchmarks/report_grids.py)", file=sys.stderr)
            return 2
        stats: dict[str, dict[str, list[float]]] = defaultdict(lambda: defaultdict(list))
        for path in records:
            result = read_episode(path)
            s = stats[result.config.planner]
            cloud_path = path.with_name(path.name.removesuffix(".json") + ".cloud.npz")
            if cloud_path.exists():
                points = np.load(cloud_path)["points_world"]
                truth = TrueObject(rest_placement(result).mesh_world, num_samples=0)
                distance = truth.surface_distance_m(points)
                s["points"].append(len(points))
                s["far"].append(int(np.count_nonzero(distance > args.far_m)))
            moves = [v.motion or {} for v in result.view_records[1:]]
            moves = [m for m in moves if m.get("status") == "reached"]
            for key in ("camera_path_m", "camera_path_deg", "joint_path_rad", "execution_s"):
                s[key].append(sum(float(m.get(key, 0.0)) for m in moves))
        for planner, s in sorted(stats.items()):
            points, far = int(sum(s["points"])), int(sum(s["far"]))
            arm = robot == "panda"
            print(
                f"{robot:<7}{planner:<9}{len(s['camera_path_m']):>9}{points:>10}{far:>7}"
                f"{100 * far / max(points, 1):>8.3f}"
                f"{statistics.fmean(s['camera_path_m']):>8.2f}"
                f"{statistics.fmean(s['camera_path_deg']):>9.0f}"
                + (f"{statistics.fmean(s['joint_path_rad']):>10.1f}" if arm else f"{'-':>10}")
                + (f"{statistics.fmean(s['execution_s']):>8.1f}" if arm else f"{'-':>8}")
            )
    return 0


if __name__ == "__main__":
    sys.exit(main())
