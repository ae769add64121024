"""The segmentation leaf on the knife: the report's 0.02 m grid against ours (0.004 m).

Usage: python benchmarks/knife_leaf.py [--pose 1] [--out docs/knife_leaf.png]

Renders the knife from the home view with ten noise seeds, segments each image at three voxel
leaves, runs the report's grasp detector on each cloud, prints per leaf the median number of
segmented points and in how many seeds a grasp was found, and draws seed 0 from above.
"""

from __future__ import annotations

import argparse
import sys

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np

from viewgrasp import DepthCamera, FusedCloud, ReportDetector, SegmentationConfig, segment
from viewgrasp.geometry import look_at
from viewgrasp.robot import HOME_POSITION_WORLD
from viewgrasp.sim.objects import place_object, resolve_object
from viewgrasp.sim.raycast import RenderScene
from viewgrasp.workspace import OBJECT_XY_WORLD

LEAVES_M = (0.02, 0.01, 0.004)


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--pose", type=int, default=1)
    parser.add_argument("--out", default="docs/knife_leaf.png")
    args = parser.parse_args()
    placed = place_object(resolve_object("knife"), args.pose)
    T_world_cam = look_at(np.array(HOME_POSITION_WORLD), np.array([*OBJECT_XY_WORLD, 0.0]))
    scene = RenderScene([placed.mesh_world])
    frames = [
        DepthCamera().render(scene, T_world_cam, rng=np.random.default_rng(s)) for s in range(10)
    ]
    truth = np.asarray(placed.mesh_world.vertices)
    fig, axes = plt.subplots(1, len(LEAVES_M), figsize=(4.2 * len(LEAVES_M), 4.4), sharey=True)
    print(f"knife, pose {args.pose}, home view, 10 noise seeds")
    print("  leaf    median points   seeds with a grasp")
    for ax, leaf in zip(axes, LEAVES_M, strict=True):
        config = SegmentationConfig(voxel_leaf_m=leaf, cluster_eps_m=max(0.012, 1.5 * leaf))
        counts, found = [], 0
        for seed, frame in enumerate(frames):
            seg = segment(frame, config=config, rng=np.random.default_rng(seed))
            cloud = FusedCloud(leaf_m=leaf).fuse(
                seg.points_world,
                normals_world=seg.normals_world,
                viewpoint_world=T_world_cam[:3, 3],
                view_id=0,
            )
            detected = ReportDetector().detect(cloud)
            counts.append(len(seg.points_world))
            found += bool(detected)
            if seed == 0:
                p, grasps = seg.points_world, detected
        print(f"  {leaf * 1000:4.0f} mm {np.median(counts):10.0f} {found:14d}/10")
        ax.scatter(truth[:, 0], truth[:, 1], s=0.2, c="0.85", label="true mesh vertices")
        ax.scatter(p[:, 0], p[:, 1], s=6, c=p[:, 2], cmap="viridis", label="segmented points")
        for g in grasps[:1]:
            ab = np.stack([g.contact_a_world, g.contact_b_world])
            ax.plot(ab[:, 0], ab[:, 1], "r-o", ms=4, label=f"grasp, {g.quality_deg:.0f} deg")
        ax.set_title(f"leaf {leaf * 1000:.0f} mm: {len(p)} points; grasp in {found}/10 seeds")
        ax.set_xlabel("x world (m)")
        ax.set_aspect("equal")
        ax.legend(loc="lower left", fontsize=7)
    axes[0].set_ylabel("y world (m)")
    fig.suptitle("Knife seen from the home view, segmented at three voxel leaves (top view)")
    fig.tight_layout()
    fig.savefig(args.out, dpi=90)
    print(f"written {args.out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
