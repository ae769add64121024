"""An episode as a Rerun recording: one step per view on the ``view`` timeline.

    viewgrasp show EPISODE.json --rerun OUT.rrd          (pip install 'viewgrasp[rerun]')
    rerun OUT.rrd                                       (the viewer, native or --web-viewer)

Entities (world frame, z up, metres):

- ``world/object``: the true object at rest (static; drawn after the episode, never shown to
  the explorer);
- ``world/camera``: the camera's pose and pinhole (Rerun draws the frustum), with
  ``world/camera/depth``, the depth image the explorer got (millimetres);
- ``world/camera_path``: the camera's path so far, ``world/views`` its positions;
- ``world/segmented``: the object points the view's segmentation kept; ``world/fused``: the
  fused cloud after the view, ``world/new_points`` what this view added to it;
- ``world/map/occupied`` and ``world/map/unknown``: the centres of the map's occupied voxels
  and of its unknown ones (every second voxel per axis) as the detector was handed them;
- ``world/arm``: the Panda's link meshes at the view (``view_records[k].motion.q_rad``);
- ``world/next_target``: the planner's next camera position; ``world/candidates``: the views it
  chose among, labelled with their scores (``info_gain``'s gains, ``heuristic3d``'s counts);
- ``world/grasp``: at the last view, the Panda hand's palm and fingers at the grasp (green when
  it held on the true object, red when a check failed, grey when it was not checked; the
  next target and the candidates are cleared at a view that has none).

The depth images and maps come from :func:`~viewgrasp.viz.replay.replay`, which refuses a
record that does not replay.
"""

from __future__ import annotations

import os
from pathlib import Path
from typing import Any

import numpy as np

from .._errors import ViewgraspError
from ..episode import EpisodeResult
from ..geometry import matrix_to_quat_wxyz
from ..grasp.gripper import GripperSpec
from ..perception.volume import OCCUPIED, UNKNOWN
from .replay import ReplayedView, replay, replayed_cloud
from .style import grasp_rgb

__all__ = ["ENTITIES", "export_rerun"]

#: Entities every step logs (``world/arm`` with the arm, ``world/map/*`` once the object is
#: seen, ``world/next_target`` while the episode goes on, ``world/grasp`` at a grasp).
ENTITIES = (
    "world/camera", "world/camera/depth", "world/camera_path", "world/views", "world/fused",
    "world/new_points", "world/segmented",
)  # fmt: skip


def export_rerun(
    result: EpisodeResult,
    cloud: dict[str, np.ndarray] | None,
    out: str | os.PathLike[str],
) -> Path:
    """Write ``result`` (with its fused cloud ``cloud``: ``points_world``, ``view_ids``) to
    ``out`` as a Rerun recording (.rrd); returns the path.

    Raises:
        ViewgraspError: ``rerun-sdk`` is not installed, or the episode does not replay.
        ConfigError: the episode has no views.
    """
    try:
        import rerun as rr
    except ImportError:
        raise ViewgraspError(
            "the Rerun export needs rerun-sdk: pip install 'viewgrasp[rerun]'"
        ) from None
    views = replay(result)
    if cloud is None:  # no .cloud.npz: the replay rebuilt it
        cloud = replayed_cloud(views)
    path = Path(out)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(path.name + ".part")
    # One id per record (two episodes opened together are two recordings, not one merged).
    rec = rr.RecordingStream("viewgrasp", recording_id=_recording_id(result))
    try:
        rec.save(str(tmp))
    except RuntimeError as exc:  # rerun-sdk's file sink says so when it cannot write
        raise ViewgraspError(f"cannot write the Rerun recording '{out}': {exc}") from None
    rec.log("world", rr.ViewCoordinates.RIGHT_HAND_Z_UP, static=True)
    _log_object(rec, rr, result)
    arm = _arm(result)
    pts = ids = None
    if cloud is not None:
        pts, ids = np.asarray(cloud["points_world"]), np.asarray(cloud["view_ids"])
    for k, view in enumerate(views):
        record = result.view_records[k]
        rec.set_time("view", sequence=record.view)
        T = view.T_world_cam
        rec.log("world/camera", rr.Transform3D(translation=T[:3, 3], mat3x3=T[:3, :3]))
        h, w = view.depth_m.shape
        rec.log(
            "world/camera",
            rr.Pinhole(
                image_from_camera=view.K, resolution=[w, h], camera_xyz=rr.ViewCoordinates.RDF
            ),
        )
        mm = np.round(np.nan_to_num(view.depth_m.astype(np.float64)) * 1000.0).astype(np.uint16)
        rec.log("world/camera/depth", rr.DepthImage(mm, meter=1000.0))
        eyes = np.array([v.T_world_cam[:3, 3] for v in views[: k + 1]])
        rec.log("world/camera_path", rr.LineStrips3D([eyes], colors=[[50, 130, 255]]))
        rec.log("world/views", rr.Points3D(eyes, radii=0.01, colors=[[50, 130, 255]]))
        if pts is not None and ids is not None:  # the cloud's view ids count from 0
            rec.log("world/fused", rr.Points3D(pts[ids <= k], radii=0.002))
            new = rr.Points3D(pts[ids == k], radii=0.003, colors=[[255, 160, 0]])
            rec.log("world/new_points", new)
        else:
            rec.log("world/fused", rr.Points3D(np.zeros((0, 3))))
            rec.log("world/new_points", rr.Points3D(np.zeros((0, 3))))
        if view.segmented_world is not None:
            seg = rr.Points3D(view.segmented_world, radii=0.0025, colors=[[60, 200, 90]])
            rec.log("world/segmented", seg)
        else:
            rec.log("world/segmented", rr.Clear(recursive=False))
        _log_map(rec, rr, view)
        if arm is not None:
            _log_arm(rec, rr, arm, record.motion.get("q_rad"))
        _log_candidates(rec, rr, record.planner)
        target = record.planner.get("target_world")
        if target is not None and k < len(views) - 1:
            rec.log("world/next_target", rr.Points3D([target], radii=0.015, colors=[[255, 120, 0]]))
        else:  # Rerun shows an entity's latest value: an earlier view's target goes
            rec.log("world/next_target", rr.Clear(recursive=False))
        if k == len(views) - 1 and result.grasp is not None:
            _log_grasp(rec, rr, result)
    rec.flush()
    del rec
    tmp.replace(path)
    return path


def _recording_id(result: EpisodeResult) -> str:
    """The episode's key and settings, and a digest of its record: a rerun of it with other
    code or checks is another recording."""
    import hashlib
    import json

    c = result.config
    digest = hashlib.sha256(json.dumps(result.to_dict(), sort_keys=True).encode()).hexdigest()
    return (
        f"{result.object_name} pose {c.pose} {c.planner} seed {c.seed} {c.robot} {c.detector}"
        f" {digest[:12]}"
    )


def _log_object(rec: Any, rr: Any, result: EpisodeResult) -> None:
    from ..truth.verify import rest_placement

    mesh = rest_placement(result).mesh_world
    rec.log(
        "world/object",
        rr.Mesh3D(
            vertex_positions=np.asarray(mesh.vertices, dtype=np.float32),
            triangle_indices=np.asarray(mesh.faces, dtype=np.uint32),
            albedo_factor=[0.8, 0.8, 0.8, 0.5],
        ),
        static=True,
    )


def _log_map(rec: Any, rr: Any, view: ReplayedView) -> None:
    grid = view.grid
    if grid is None:
        return
    rec.log(
        "world/map/occupied",
        rr.Points3D(grid.centers_world(grid.states == OCCUPIED), radii=grid.voxel_m / 2,
                    colors=[[200, 60, 60]]),
    )  # fmt: skip
    unknown = grid.states == UNKNOWN
    sparse = np.zeros_like(unknown)
    sparse[::2, ::2, ::2] = unknown[::2, ::2, ::2]
    rec.log(
        "world/map/unknown",
        rr.Points3D(grid.centers_world(sparse), radii=grid.voxel_m / 4, colors=[[150, 150, 150]]),
    )


def _arm(result: EpisodeResult) -> Any:
    """The Panda model to pose at each view's joints (None for the free camera)."""
    if result.config.robot != "panda":
        return None
    from ..robot.panda_model import PandaModel

    return PandaModel()


def _log_arm(rec: Any, rr: Any, arm: Any, q_rad: Any) -> None:
    if q_rad is None:
        return
    arm.set_q(np.asarray(q_rad, dtype=np.float64))
    for i, mesh in enumerate(arm.body_meshes_world(whole_arm=True)):
        rec.log(
            f"world/arm/link{i}",
            rr.Mesh3D(
                vertex_positions=np.asarray(mesh.vertices, dtype=np.float32),
                triangle_indices=np.asarray(mesh.faces, dtype=np.uint32),
                albedo_factor=[0.9, 0.9, 0.95, 1.0],
            ),
        )


def _log_candidates(rec: Any, rr: Any, info: dict[str, Any]) -> None:
    """The planner's candidate views with their scores (info_gain's gains, heuristic3d's
    counts), for the planners that record them."""
    where = info.get("candidates_world")
    scores = info.get("gains", info.get("scores"))
    if not where or scores is None or len(scores) != len(where):
        rec.log("world/candidates", rr.Clear(recursive=False))  # none this view
        return
    labels = [str(s) for s in scores]
    points = rr.Points3D(where, radii=0.01, labels=labels, colors=[[120, 200, 255]])
    rec.log("world/candidates", points)


def _log_grasp(rec: Any, rr: Any, result: EpisodeResult) -> None:
    assert result.grasp is not None
    T = np.asarray(result.grasp["T_world_grasp"], dtype=np.float64)
    centers, halves = GripperSpec().boxes_grasp(float(result.grasp["opening_m"]))
    w, x, y, z = matrix_to_quat_wxyz(T[:3, :3])
    rgb = [round(255 * c) for c in grasp_rgb(result.grasp_verified, result.grasp_lifted)]
    rec.log(
        "world/grasp",
        rr.Boxes3D(
            centers=centers @ T[:3, :3].T + T[:3, 3],
            half_sizes=halves,
            quaternions=[rr.Quaternion(xyzw=[x, y, z, w])] * len(centers),
            colors=[rgb],
        ),
    )
