"""How far the antipodal detector's smoothed normals are from the true surface normals.

Usage: python benchmarks/normal_error.py [--objects ycb-other] [--poses 0-9] [--every 3]
    [--workers 2]

For every ``--every``-th object x pose of the grid, one fixed-path episode (the arm, seed 0)
runs to its end; on the last fused cloud the detector's voxel centroids and smoothed normals
(``AntipodalDetector``'s own preparation) are compared with the true mesh: the angle between
each smoothed normal and the normal of the closest true face (as axes: 0-90 deg), for centroids
within 3 mm of the true surface. Prints percentiles over all centroids. This is the error the
detector's friction cone has to leave room for (``AntipodalDetectorConfig.friction_coef``).
"""

from __future__ import annotations

import argparse
import sys

import numpy as np

from viewgrasp.bench.grid import worker_pool


def _angles(job: tuple[str, int]) -> list[float]:
    from viewgrasp import AntipodalDetector, EpisodeConfig
    from viewgrasp.state_machine import run_episode
    from viewgrasp.truth.geometric import TrueObject
    from viewgrasp.truth.verify import rest_placement

    name, pose = job
    clouds = []

    class Keep:
        name = "keep"

        def detect(self, cloud, volume=None):  # type: ignore[no-untyped-def]
            clouds.append(cloud)
            return []

    result = run_episode(EpisodeConfig(object=name, pose=pose, planner="fixed"), detector=Keep())
    if not clouds or result.rest_quat_wxyz is None:
        return []
    prep = AntipodalDetector()._prepare(clouds[-1])
    if prep is None:
        return []
    truth = TrueObject(rest_placement(result).mesh_world, num_samples=0)
    closest, faces = truth.closest_points(prep.down)
    near = np.linalg.norm(closest - prep.down, axis=1) <= 0.003
    cos = np.abs(np.einsum("ij,ij->i", truth.face_normals_world[faces[near]], prep.smooth[near]))
    return [float(a) for a in np.degrees(np.arccos(np.clip(cos, 0.0, 1.0)))]


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--objects", default="ycb-other")
    parser.add_argument("--poses", default="0-9")
    parser.add_argument("--every", type=int, default=3, help="every k-th object x pose (3)")
    parser.add_argument("--workers", type=int, default=2)
    args = parser.parse_args()
    from viewgrasp.bench.grid import parse_int_range, parse_objects

    poses = parse_int_range(args.poses, name="--poses", minimum=0)
    grid = [(o, p) for o in parse_objects(args.objects) for p in poses]
    jobs = grid[:: max(1, args.every)]
    angles: list[float] = []
    with worker_pool(args.workers) as pool:
        for i, got in enumerate(pool.map(_angles, jobs), 1):
            angles += got
            print(f"[{i}/{len(jobs)}] {jobs[i - 1][0]} pose {jobs[i - 1][1]}: {len(got)}",
                  file=sys.stderr, flush=True)  # fmt: skip
    a = np.asarray(angles)
    qs = (50, 75, 90, 95)
    print(
        f"smoothed normal vs true normal over {len(a)} centroids of {len(jobs)} episodes: "
        + ", ".join(f"p{q} {np.percentile(a, q):.1f} deg" for q in qs)
        + f"; share within 7.3 deg (atan 0.5 - atan 0.35): {np.mean(a <= 7.3):.0%}"
    )
    return 0


if __name__ == "__main__":
    sys.exit(main())
