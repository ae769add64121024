"""The PNG snapshot of an episode (matplotlib 3D): the scene of ``viz.episode_scene``, whole
and close up, for reports and READMEs where the interactive page cannot go."""

from __future__ import annotations

import html
import os
from pathlib import Path

import numpy as np
from matplotlib.figure import Figure

from .._errors import ViewgraspError
from .episode_scene import (
    ARM_RGB,
    BOX_QUADS,
    FRUSTUM_EDGES,
    MESH_RGB,
    EpisodeScene,
    episode_scene,
    framing,
    header,
    sphere_segments,
    table_segments,
)
from .style import grasp_rgb, grasp_verdict


def episode_snapshot_figure(scene: EpisodeScene) -> Figure:
    """A matplotlib figure of ``scene``: the whole scene (left) and a close-up (right)."""
    from mpl_toolkits.mplot3d.art3d import Line3DCollection, Poly3DCollection

    r = scene.result
    fig = Figure(figsize=(13.0, 6.2), layout="constrained")
    title, _ = header(scene)
    verdict = {None: "not checked", True: "yes", False: "no"}
    hand = grasp_rgb(r.grasp_verified, r.grasp_lifted)
    held = grasp_verdict(r.grasp_verified, r.grasp_lifted)
    fig.suptitle(
        f"{html.unescape(title)}: {r.outcome} after {r.views} view(s);"
        f" grasp verified: {verdict[r.grasp_verified]}, lifted: {verdict[r.grasp_lifted]}",
        fontsize=11,
    )
    K = len(scene.camera_positions)
    sphere = sphere_segments(scene.sphere_center, scene.sphere_radius_m)
    missing = [
        n for n, v in (("mesh", scene.mesh_vertices), ("cloud", scene.cloud_points)) if v is None
    ]
    close = "close-up: true mesh, fused cloud by view, gripper"
    if missing:
        close += f" (no {' or '.join(missing)}: see the page's notes)"
    panels = (("whole scene: cameras and frusta on the view sphere", "all"), (close, "object"))
    frames = framing(scene)
    for i, (name, frame_key) in enumerate(panels):
        ax = fig.add_subplot(1, 2, i + 1, projection="3d")
        if i == 0 and scene.arm_vertices is not None and scene.arm_faces is not None:
            arm = scene.arm_vertices[scene.arm_faces]
            ax.add_collection3d(
                Poly3DCollection(arm, facecolors=(*ARM_RGB, 0.35), edgecolors="none")
            )
        if i == 0:
            ax.add_collection3d(Line3DCollection(sphere, colors="#b8cce4", linewidths=0.4))
            table = table_segments(scene.sphere_center, scene.sphere_radius_m + 0.1)
            ax.add_collection3d(Line3DCollection(table, colors="0.85", linewidths=0.4))
        if scene.mesh_vertices is not None and scene.mesh_faces is not None:
            tris = scene.mesh_vertices[scene.mesh_faces]
            ax.add_collection3d(
                Poly3DCollection(tris, facecolors=(*MESH_RGB, 0.3), edgecolors="none")
            )
        if scene.cloud_points is not None and scene.cloud_view_ids is not None:
            p = scene.cloud_points
            c = scene.colors[np.clip(scene.cloud_view_ids, 0, len(scene.colors) - 1)]
            ax.scatter(p[:, 0], p[:, 1], p[:, 2], c=c, s=0.6 if i == 0 else 1.5, depthshade=False)
        if K and i == 0:
            segs = scene.frusta[:, FRUSTUM_EDGES].reshape(-1, 2, 3)
            cols = np.repeat(scene.colors[:K], len(FRUSTUM_EDGES), axis=0)
            ax.add_collection3d(Line3DCollection(segs, colors=cols, linewidths=1.0))
            cp = scene.camera_positions
            ax.plot(cp[:, 0], cp[:, 1], cp[:, 2], color="0.2", linewidth=1.0)
            ax.scatter(cp[:, 0], cp[:, 1], cp[:, 2], c=scene.colors[:K], s=18, depthshade=False)
            for k, q in enumerate(cp, start=1):
                # Over everything: mplot3d draws its depth-sorted collections (the arm, the
                # frusta) above artists of the default zorder, so a label behind the arm was lost.
                ax.text(q[0], q[1], q[2] + 0.02, str(k), fontsize=8, zorder=1000)
        if scene.gripper_boxes is not None and scene.contacts is not None:
            faces = [box[BOX_QUADS] for box in scene.gripper_boxes]
            ax.add_collection3d(
                Poly3DCollection(
                    np.concatenate(faces),
                    facecolors=(*hand, 0.55),
                    edgecolors=(0.1, 0.1, 0.1, 0.6),
                    linewidths=0.3,
                )
            )
            q = scene.contacts
            # Over the hand and the cloud, which mplot3d's depth sort drew over them.
            # (A line with markers: mplot3d sorts scatters with the collections, lines not.)
            ax.plot(
                q[:, 0], q[:, 1], q[:, 2], color="#d62728", linewidth=2.0, marker="o",
                markersize=5, zorder=1000,
            )  # fmt: skip
        bound = frames[frame_key]
        c, rad = np.asarray(bound["center"]), 0.75 * float(bound["radius"])
        for setter, j in ((ax.set_xlim, 0), (ax.set_ylim, 1), (ax.set_zlim, 2)):
            setter(c[j] - rad, c[j] + rad)
        ax.set_box_aspect((1, 1, 1))
        ax.view_init(elev=22, azim=-65)
        ax.set_xlabel("x (m)")
        ax.set_ylabel("y (m)")
        ax.set_zlabel("z (m)")
        ax.tick_params(labelsize=7)
        ax.set_title(name, fontsize=10)
    if K:
        from matplotlib.lines import Line2D

        handles = [
            Line2D([], [], marker="o", linestyle="", color=scene.colors[k], label=f"view {k + 1}")
            for k in range(K)
        ]
        handles.append(Line2D([], [], color="#d62728", linewidth=2, label="grasp closing line"))
        if scene.gripper_boxes is not None:
            label = f"hand: {held}"
            square = Line2D([], [], color=hand, label=label, marker="s", linestyle="")
            handles.append(square)
        fig.legend(
            handles=handles, loc="outside lower center", ncols=min(len(handles), 11), fontsize=8
        )
    return fig


def write_episode_snapshot(
    episode_json: str | os.PathLike[str], out_png: str | os.PathLike[str] | None = None
) -> Path:
    """Write a PNG of the same scene (matplotlib 3D: whole scene and a close-up); returns it.

    Args:
        episode_json: the episode file.
        out_png: where to write (default: ``<stem>.png`` beside the JSON).
    """
    scene = episode_scene(episode_json, max_triangles=5_000, max_points=8_000)
    out = Path(out_png) if out_png is not None else Path(episode_json).with_suffix(".png")
    fig = episode_snapshot_figure(scene)
    try:
        out.parent.mkdir(parents=True, exist_ok=True)
        fig.savefig(out, dpi=110)
    except OSError as exc:
        raise ViewgraspError(f"cannot write '{out}': {exc.strerror}") from None
    return out

