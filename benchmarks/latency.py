"""Per-view latency of each pipeline stage, on one core, for the report's objects.

Usage: python benchmarks/latency.py [--poses 0,4] [--views 10] [--cores 1]
    [--detector antipodal2|report|...] [--robot panda|free] [--fingers-in-world-frame]

Runs PCA episodes that never stop at a grasp (the detector runs and its answer is discarded), so
every episode fuses the full number of views, and prints the median time per view of each stage
(render, segment, fuse, map integration, grasp check, next view) and of the total, per object
and overall (overall also the 90th percentile, the slow views, and the mean), and the median
first view (its total: what a user waits for after the arm reaches home). ``self_filter`` is the
part of the render that is the robot's own model depth and pixel mask; ``on_robot`` is what a
real robot computes per frame, its camera giving the image: the total less the simulated camera's
render, its self filter kept (self_filter + segment + fuse + map + grasp + next_view).
``--fingers-in-world-frame`` casts the arm's fingers with the other links at every view instead
of once in the camera's frame (``PandaConfig.fingers_in_camera_frame`` off).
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
    parser.add_argument(
        "--detector", default=None, help="grasp detector (the default of run and benchmark)"
    )
    parser.add_argument("--robot", default="panda", help="panda or free (panda)")
    parser.add_argument(
        "--fingers-in-world-frame",
        action="store_true",
        help="the arm's fingers cast with the other links at every view (PandaConfig)",
    )
    args = parser.parse_args()
    for var in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
        os.environ[var] = str(args.cores)
    if hasattr(os, "sched_setaffinity"):
        os.sched_setaffinity(0, set(sorted(os.sched_getaffinity(0))[: args.cores]))

    from viewgrasp import DepthCamera, EpisodeConfig
    from viewgrasp.grasp.registry import DEFAULT_DETECTOR, make_detector
    from viewgrasp.robot.panda import PandaCamera, PandaConfig
    from viewgrasp.state_machine import run_episode

    args.detector = args.detector or DEFAULT_DETECTOR

    def motion_factory(table, obstacles, seed):  # type: ignore[no-untyped-def]
        config = PandaConfig(fingers_in_camera_frame=False)
        return PandaCamera(table=table, obstacles_world=obstacles, config=config, seed=seed)

    factory = motion_factory if args.fingers_in_world_frame and args.robot == "panda" else None

    class NeverStop:
        """Runs the real detector (so it is timed) and reports no grasp."""

        name = "never-stop"

        def __init__(self) -> None:
            self.inner = make_detector(args.detector)

        def detect(self, cloud, volume=None):  # type: ignore[no-untyped-def]
            self.inner.detect(cloud, volume)
            return []

    stages = (
        *("render", "self_filter", "segment", "fuse", "map", "grasp", "map+grasp", "next_view"),
        *("total", "on_robot", "move"),
    )
    print(
        f"cores available {os.cpu_count()}, pinned to {args.cores}; views per episode {args.views};"
        f" detector {args.detector}; robot {args.robot}"
        f"{' (fingers cast in the world frame)' if factory else ''} (move: IK + planning of the"
        " move that reached the view, not in total)"
    )
    header = f"{'object':<10}" + "".join(f"{s:>12}" for s in stages) + f"{'fused pts':>12}"
    print("median ms per view")
    print(header)
    every: dict[str, list[float]] = {s: [] for s in stages}
    first_views: list[float] = []
    first_on_robot: list[float] = []
    camera = DepthCamera(nthreads=args.cores)
    for name in args.objects.split(","):
        per: dict[str, list[float]] = {s: [] for s in stages}
        fused: list[int] = []
        for pose in (int(p) for p in args.poses.split(",")):
            config = EpisodeConfig(
                object=name, pose=pose, planner="pca", max_views=args.views, robot=args.robot
            )
            result = run_episode(
                config, camera=camera, detector=NeverStop(), motion_factory=factory
            )
            first = result.view_records[0].timings_ms
            first_views.append(first["total"])
            first_on_robot.append(_on_robot_ms(first))
            for record in result.view_records:
                for s in stages:
                    if s in record.timings_ms:
                        per[s].append(record.timings_ms[s])
                ms = record.timings_ms
                if "map" in ms and "grasp" in ms:
                    per["map+grasp"].append(ms["map"] + ms["grasp"])
                per["on_robot"].append(_on_robot_ms(ms))
                if "ik_ms" in record.motion:
                    per["move"].append(record.motion["ik_ms"] + record.motion["planning_ms"])
                fused.append(record.fused_points)
        for s in stages:
            every[s] += per[s]
        row = "".join(
            f"{statistics.median(per[s]) if per[s] else float('nan'):12.1f}" for s in stages
        )
        print(f"{name:<10}{row}{max(fused):>12}", flush=True)
    summaries = (("all", statistics.median), ("all p90", _p90), ("all mean", statistics.mean))
    for label, stat in summaries:
        row = "".join(f"{stat(every[s]) if every[s] else float('nan'):12.1f}" for s in stages)
        print(f"{label:<10}{row}")
    print(
        f"first view: median {statistics.median(first_views):.1f} ms over {len(first_views)}"
        f" (on_robot {statistics.median(first_on_robot):.1f} ms)"
    )
    compare_variants(camera)
    return 0


def _p90(values: list[float]) -> float:
    """The 90th percentile of the values (numpy's linear interpolation)."""
    import numpy as np

    return float(np.percentile(values, 90))


def _on_robot_ms(timings_ms: dict[str, float]) -> float:
    """A view's compute on a real robot: the total less the render, its self filter kept."""
    return timings_ms["total"] - timings_ms["render"] + timings_ms.get("self_filter", 0.0)


def _median_ms(fn, repeats: int = 7) -> float:  # type: ignore[no-untyped-def]
    import time

    fn()
    times = []
    for _ in range(repeats):
        t = time.perf_counter()
        fn()
        times.append((time.perf_counter() - t) * 1e3)
    return statistics.median(times)


def compare_variants(camera) -> None:  # type: ignore[no-untyped-def]
    """Ours against the straightforward variants, same frames, same run, as ratios."""
    import numpy as np

    from viewgrasp._o3d import o3d
    from viewgrasp.geometry import look_at
    from viewgrasp.perception.segmentation import SegmentationConfig, segment
    from viewgrasp.sim.objects import place_object, resolve_object
    from viewgrasp.sim.raycast import RenderScene

    placed = place_object(resolve_object("pitcher"), 0)
    scene = RenderScene([placed.mesh_world])
    T = look_at(np.array([0.14, 0.0, 0.94]), placed.center_world)
    rng = np.random.default_rng(0)
    frame = camera.render(scene, T, rng=rng)
    cfg = SegmentationConfig()

    def render_all_rays() -> None:
        # Every pixel's ray cast against the object mesh (no bounding-box window).
        scene._pixel_window = lambda *_: (slice(0, 480), slice(0, 640))  # type: ignore[method-assign]
        try:
            camera.render(scene, T, rng=rng)
        finally:
            del scene._pixel_window

    def open3d_pipeline() -> None:
        # The report's order with Open3D on the whole image: crop, voxel, plane, DBSCAN, normals.
        pcd = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(frame.points_world()))
        box = o3d.geometry.AxisAlignedBoundingBox(cfg.workspace_min_world, cfg.workspace_max_world)
        pcd = pcd.crop(box).voxel_down_sample(cfg.voxel_leaf_m)
        _, inliers = pcd.segment_plane(0.006, 3, 200)
        pcd = pcd.select_by_index(inliers, invert=True)
        labels = np.asarray(pcd.cluster_dbscan(eps=cfg.cluster_eps_m, min_points=3))
        if (labels >= 0).any():
            pcd = pcd.select_by_index(
                np.flatnonzero(labels == np.bincount(labels[labels >= 0]).argmax())
            )
        pcd.estimate_normals(o3d.geometry.KDTreeSearchParamHybrid(radius=0.012, max_nn=20))

    ours_render = _median_ms(lambda: camera.render(scene, T, rng=rng))
    all_render = _median_ms(render_all_rays)
    ours_seg = _median_ms(lambda: segment(frame, config=cfg, rng=rng))
    o3d_seg = _median_ms(open3d_pipeline)
    print("\nvariants on one pitcher frame (median ms, same run)")
    print(
        f"render: windowed cast {ours_render:.1f}, all rays {all_render:.1f}, "
        f"ratio {all_render / ours_render:.2f}x"
    )
    print(
        f"segment: ours {ours_seg:.1f}, plain Open3D pipeline {o3d_seg:.1f}, "
        f"ratio {o3d_seg / ours_seg:.2f}x"
    )


if __name__ == "__main__":
    sys.exit(main())
