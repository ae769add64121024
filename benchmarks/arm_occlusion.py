"""Draw what the arm does to the picture: docs/arm_occlusion.png.

Runs one episode with the camera on the Panda twice (default: the pitcher at pose 5, PCA, seed
0), once taking the first IK solution of every planned view and once avoiding views the arm
blocks (``PandaConfig.avoid_blocked_views``, the default), and redraws from the records (each
view's joint angles are in ``view_records[k].motion.q_rad``) the home view and, for each run, the
view where the arm hid the most: with the first IK solution the camera ends up looking down past
its own forearm, the report's Fig. 13. Per view: the depth image the camera returned; what each
pixel is (object seen, object hidden by the arm, arm with a depth return, arm too close to return
depth, table); and the segmented object cloud after the self filter, with the arm's link meshes,
seen from the side.

    python benchmarks/arm_occlusion.py [--object pitcher] [--pose 5] [--planner pca] [--out PNG]
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np
from matplotlib.colors import ListedColormap
from matplotlib.figure import Figure

from viewgrasp import DepthCamera, EpisodeConfig, RenderScene
from viewgrasp.perception.segmentation import segment
from viewgrasp.perception.self_filter import filter_robot_pixels
from viewgrasp.robot.panda import PandaCamera, PandaConfig
from viewgrasp.robot.panda_model import PandaModel
from viewgrasp.sim.occlusion import occlusion_stats
from viewgrasp.state_machine import run_episode
from viewgrasp.truth.verify import rest_placement

CLASSES = ("nothing", "table", "object seen", "object hidden by the arm", "arm (depth)",
           "arm (too close, no depth)")  # fmt: skip
COLOURS = ("#ffffff", "#d9d9d9", "#2ca02c", "#d62728", "#1f77b4", "#9ecae1")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--object", default="pitcher")
    parser.add_argument("--pose", type=int, default=5)
    parser.add_argument("--planner", default="pca")
    parser.add_argument("--out", type=Path, default=Path("docs/arm_occlusion.png"))
    args = parser.parse_args()
    config = EpisodeConfig(
        object=args.object, pose=args.pose, planner=args.planner, robot="panda", detector="report"
    )
    runs = {}
    for avoid in (False, True):
        panda = PandaConfig(avoid_blocked_views=avoid)

        def factory(table, obstacles, seed, panda=panda):  # type: ignore[no-untyped-def]
            return PandaCamera(table=table, obstacles_world=obstacles, config=panda, seed=seed)

        runs[avoid] = result = run_episode(config, motion_factory=factory)
        print(
            f"{result.object_name} pose {args.pose} {args.planner}, avoid_blocked_views={avoid}:"
            f" {result.outcome}, {result.views} views"
        )
    picks = [("home view", runs[False], 0)]
    for avoid, label in ((False, "first IK solution"), (True, "avoiding blocked views")):
        hidden = [v.occlusion.get("hidden_fraction", 0.0) for v in runs[avoid].view_records]
        picks.append((label, runs[avoid], int(np.argmax(hidden))))
    placed = rest_placement(runs[False])
    scene = RenderScene([placed.mesh_world])
    model = PandaModel(table=scene.table, obstacles_world=[placed.mesh_world])
    camera = DepthCamera()
    fig = Figure(figsize=(15, 4.4 * len(picks)), layout="constrained")
    grid = fig.subplots(len(picks), 3)
    for row, (label, result, index) in zip(grid, picks, strict=True):
        record = result.view_records[index]
        model.set_q(record.motion["q_rad"])
        T = np.array(record.T_world_cam)
        body = model.body_meshes_world()
        frame, layers = camera.render_layers(scene, T, rng=np.random.default_rng(0), occluders=body)
        stats = occlusion_stats(layers, camera.intrinsics)
        filtered, removed = filter_robot_pixels(frame, layers.robot_depth_m)
        seg = segment(filtered, noise=camera.noise, rng=np.random.default_rng(0))
        depth = np.where(frame.depth_m > 0, frame.depth_m, np.nan)
        image = row[0].imshow(depth, cmap="viridis")
        fig.colorbar(image, ax=row[0], label="depth returned [m] (white: none)", shrink=0.8)
        row[0].set_title(f"{label}: view {record.view}")
        robot = layers.robot_depth_m
        nearest = np.minimum(layers.object_depth_m, layers.table_depth_m)
        arm = np.isfinite(robot) & (robot < nearest)
        classes = np.zeros(depth.shape, dtype=int)
        classes[np.isfinite(layers.table_depth_m)] = 1
        obj = np.isfinite(layers.object_depth_m) & (layers.object_depth_m <= layers.table_depth_m)
        classes[obj] = 2
        classes[obj & arm] = 3
        classes[arm & ~obj & (frame.depth_m > 0)] = 4
        classes[arm & ~obj & (frame.depth_m == 0)] = 5
        row[1].imshow(classes, cmap=ListedColormap(COLOURS), vmin=-0.5, vmax=len(CLASSES) - 0.5)
        row[1].set_title(
            f"arm hides {stats.hidden_fraction:.0%} of the object; self filter removed {removed} px"
        )
        for name, colour in zip(CLASSES[1:], COLOURS[1:], strict=True):
            row[1].plot([], [], "s", color=colour, label=name)
        row[1].legend(fontsize=7, loc="lower right", framealpha=0.9)
        ax3 = row[2]
        for mesh in body:
            v = np.asarray(mesh.vertices)
            ax3.scatter(v[:, 0], v[:, 2], s=0.3, color="#1f77b4", alpha=0.3)
        p = seg.points_world
        ax3.scatter(p[:, 0], p[:, 2], s=0.5, color="#2ca02c", label=f"object cloud ({len(p)} pts)")
        ax3.plot(*T[[0, 2], 3], "k^", label="camera")
        ax3.plot([-0.3, 0.9], [0, 0], color="0.6")
        ax3.set_aspect("equal")
        ax3.set_xlabel("x [m]")
        ax3.set_ylabel("z [m]")
        ax3.set_title("cloud after the filter (green), arm (blue)")
        ax3.legend(fontsize=7, loc="upper right")
        for ax in row[:2]:
            ax.set_xticks([])
            ax.set_yticks([])
        print(
            f"{label}, view {record.view}: arm pixels {stats.robot_pixels}, object pixels"
            f" {stats.object_pixels}, hidden {stats.object_pixels_hidden}, removed {removed},"
            f" segmented {len(p)}"
        )
    model.close()
    args.out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(args.out, dpi=110)
    print(f"written {args.out}")


if __name__ == "__main__":
    main()
