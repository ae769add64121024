"""The seed's state machine (Fig. 3): one episode from INIT to DONE or FAILED.

States: INIT, GOHOME, GRAB_POINTCLOUD, SEGMENT, FUSE, CHECK_GRASPQUALITY, planner-specific states
(COMPUTE_PCA for the PCA planner), COMPUTE_NEXTACTION, GOTONEXTPOSE, DONE, and FAILED with a
reason: ``view_limit``, ``object_lost``, ``planner_gave_up``, ``unreachable``, ``settle_failed``
(the spawned object fell off or through the table), or ``error`` for an unexpected exception,
whose traceback goes into the record. Every state entered is recorded with
its start and duration.
"""

from __future__ import annotations

import enum
import time
import traceback
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import trimesh
from threadpoolctl import threadpool_limits

from ._errors import ViewgraspError
from ._version import __version__, source_digest
from .episode import EpisodeConfig, EpisodeResult, StopReason, Transition, ViewRecord
from .explorer import Explorer, ExplorerStep
from .geometry import look_at
from .grasp.base import GraspDetector
from .grasp.registry import make_detector
from .perception.segmentation import SegmentationConfig
from .perception.self_filter import SelfFilterConfig
from .planners import ViewSphere, make_planner
from .robot import HOME_POSITION_WORLD, CameraMotion, MotionResult, make_motion
from .sensor import DepthFrame, DepthNoise
from .sim.depth_camera import D435_DEPTH_UNIT_M, DepthCamera
from .sim.objects import file_digest, place_object, resolve_object
from .sim.occlusion import occlusion_stats
from .sim.physics import on_grid, with_shape
from .sim.raycast import RenderScene
from .workspace import OBJECT_XY_WORLD, TableSpec

#: Settling outcomes after which the episode goes on (``not_at_rest``: still moving slowly when
#: the settling time ran out; it is recorded). Others (fell off, fell through, no collision
#: shape) end the episode as FAILED(settle_failed).
SETTLE_USABLE = ("rest", "not_at_rest")


class State(enum.Enum):
    INIT = "INIT"
    GOHOME = "GOHOME"
    GRAB_POINTCLOUD = "GRAB_POINTCLOUD"
    SEGMENT = "SEGMENT"
    FUSE = "FUSE"
    CHECK_GRASPQUALITY = "CHECK_GRASPQUALITY"
    COMPUTE_NEXTACTION = "COMPUTE_NEXTACTION"
    GOTONEXTPOSE = "GOTONEXTPOSE"
    DONE = "DONE"
    FAILED = "FAILED"


@dataclass
class _Recorder:
    t0: float = field(default_factory=time.perf_counter)
    transitions: list[Transition] = field(default_factory=list)

    def record(self, state: str, view: int, start: float, note: str = "") -> float:
        end = time.perf_counter()
        self.transitions.append(
            Transition(state, view, (start - self.t0) * 1e3, (end - start) * 1e3, note)
        )
        return (end - start) * 1e3


ViewCallback = Callable[[ViewRecord], None]
#: ``on_step(frame, step, explorer)``: the frame the explorer got, its answer, and the explorer.
StepCallback = Callable[[DepthFrame, ExplorerStep, Explorer], None]
#: ``factory(table, obstacles_world, seed) -> CameraMotion`` (see ``run_episode``).
MotionFactory = Callable[[TableSpec | None, list[trimesh.Trimesh], int], CameraMotion]


def run_episode(
    config: EpisodeConfig,
    *,
    on_view: ViewCallback | None = None,
    camera: DepthCamera | None = None,
    motion: CameraMotion | None = None,
    segmentation: SegmentationConfig | None = None,
    detector: GraspDetector | None = None,
    motion_factory: MotionFactory | None = None,
    on_step: StepCallback | None = None,
) -> EpisodeResult:
    """Run one episode of the seed's method and return its record.

    Bad configuration (unknown object or planner, broken mesh) raises a ``ViewgraspError`` before
    the episode starts; everything that goes wrong during the episode ends it as FAILED with a
    reason instead.

    Args:
        config: object, pose, planner, limits and seed.
        on_view: called with each view's record as soon as the view is processed.
        on_step: called after each view with the depth frame the explorer got, its answer
            (segmentation, grasps, next view) and the explorer itself (its fused cloud and map
            after the view), for pictures of what the explorer saw; it must not change them.
        camera: the depth camera (RealSense-D435-like, with noise unless ``config.noise`` is off).
        motion: camera motion instead of ``config.robot``'s (built for the object at rest, and
            closed at the end, when not given).
        segmentation: segmentation parameters.
        detector: a grasp detector instance instead of ``config.detector``'s.
        motion_factory: builds the camera motion for the scene once the object is at rest,
            ``factory(table, obstacles_world, seed)`` (default: ``make_motion`` for
            ``config.robot``); the episode closes what it builds.
    """
    # One BLAS thread: a benchmark already runs one episode per core, and a BLAS call split
    # over threads is one more thing that may differ between machines.
    with threadpool_limits(limits=1, user_api="blas"):
        return _run_episode(
            config, on_view, camera, motion, segmentation, detector, motion_factory, on_step
        )


def _run_episode(
    config: EpisodeConfig,
    on_view: ViewCallback | None,
    camera: DepthCamera | None,
    motion: CameraMotion | None,
    segmentation: SegmentationConfig | None,
    detector: GraspDetector | None,
    motion_factory: MotionFactory | None,
    on_step: StepCallback | None = None,
) -> EpisodeResult:
    rec = _Recorder()
    start = time.perf_counter()
    spec = resolve_object(config.object, scale=config.scale)
    placed = place_object(spec, config.pose)
    sphere = ViewSphere(radius_m=config.radius_m, step_deg=config.step_deg)
    planner = make_planner(config.planner, sphere=sphere, seed=config.seed)
    detector = detector or make_detector(config.detector)
    cam = camera or DepthCamera(
        noise=DepthNoise("d400" if config.noise else "none"),
        depth_unit_m=D435_DEPTH_UNIT_M if config.quantise else 0.0,
    )
    seg_cfg = segmentation or SegmentationConfig()
    rng = np.random.default_rng(config.seed)
    spawned = placed
    settle_info: dict[str, Any] = {}
    settled_ok = True
    if config.settle:
        from .sim.settle import rested, settle

        physics = on_grid() if config.quantise else None  # None: the float settling
        physics = with_shape(physics, config.physics_shape)
        settled = settle(placed, seed=config.seed, config=physics)
        settle_info = settled.to_dict()
        settled_ok = settled.status in SETTLE_USABLE
        if settled_ok:
            placed = rested(placed, settled)
    scene = RenderScene([placed.mesh_world])
    own_motion = motion is None
    if motion is None:
        try:
            if motion_factory is not None:
                motion = motion_factory(scene.table, [placed.mesh_world], config.seed)
            else:
                motion = make_motion(
                    config.robot,
                    table=scene.table,
                    obstacles_world=[placed.mesh_world],
                    seed=config.seed,
                )
        except Exception as exc:
            if settled_ok:  # with --no-settle a flat mesh gets here: say what, not a traceback
                raise ViewgraspError(
                    f"cannot build the {config.robot} robot around '{spec.name}': its mesh gives"
                    f" the arm no convex obstacle ({type(exc).__name__}: {exc}); is it flat?"
                    " (settled, a flat mesh ends settle_failed; --robot free has no arm)"
                ) from exc
            # An object that cannot settle (a flat mesh) may give the arm no collision body
            # either: its episode ends settle_failed below, recorded, with no robot.
            motion = None
    rec.record(State.INIT.value, 0, start, settle_info.get("status", "static"))

    views: list[ViewRecord] = []
    outcome: dict[str, Any] = {"reason": "error", "detail": "", "grasp": None}
    try:
        if not settled_ok:
            rec.record(State.FAILED.value, 0, time.perf_counter(), "settle_failed")
            detail = f"settling: {settle_info.get('status')}: {settle_info.get('reason', '')}"
            outcome = {"reason": "settle_failed", "detail": detail, "grasp": None}
        else:
            assert motion is not None  # built above for a settled object
            explorer = Explorer(
                planner,
                detector,
                max_views=config.max_views,
                segmentation=seg_cfg,
                depth_noise=cam.noise,
                rng=rng,
                stable_views=config.stable_views,
                empty_frames="count",  # the simulated camera looked there: a view of nothing
            )
            outcome = _explore(
                config, explorer, cam, motion, scene, rng, rec, views, on_view, on_step
            )
    except Exception as exc:  # an episode must end in a record, never in a traceback
        outcome = {
            "reason": "error",
            "detail": f"{type(exc).__name__}: {exc}\n{traceback.format_exc()}",
            "grasp": None,
        }
        rec.record(State.FAILED.value, len(views), time.perf_counter(), "error")
    finally:
        # No robot (settle_failed): its summary's common keys, nothing moved.
        if motion is None:
            motion_summary = {"robot": config.robot, "moves": 0, "unreachable": 0}
            motion_summary.update(camera_path_m=0.0, camera_path_deg=0.0)
        else:
            motion_summary = motion.summary()
        if own_motion and motion is not None:
            close = getattr(motion, "close", None)
            if close is not None:
                close()
    ext = placed.mesh_world.extents
    return EpisodeResult(
        config=config,
        object_name=spec.name,
        object_source=spec.source,
        object_path=str(spec.path),
        object_sha256=file_digest(spec.path) if spec.source == "file" else None,
        object_extents_m=(float(ext[0]), float(ext[1]), float(ext[2])),
        spawn_quat_wxyz=placed.spawn_quat_wxyz,
        spawn_position_world=spawned.rest_position_world,
        rest_quat_wxyz=placed.rest_quat_wxyz,
        rest_position_world=placed.rest_position_world,
        success=outcome["reason"] == "grasp_found",
        views=len(views),
        stop_reason=outcome["reason"],
        stop_detail=outcome["detail"],
        grasp=outcome["grasp"],
        fused=outcome.get("fused"),
        view_records=tuple(views),
        transitions=tuple(rec.transitions),
        wall_time_s=time.perf_counter() - start,
        versions=_versions(),
        settle=settle_info,
        motion=motion_summary,
        occlusion=_occlusion_summary(views),
    )


def _explore(
    config: EpisodeConfig,
    explorer: Explorer,
    cam: DepthCamera,
    motion: CameraMotion,
    scene: RenderScene,
    rng: np.random.Generator,
    rec: _Recorder,
    views: list[ViewRecord],
    on_view: ViewCallback | None,
    on_step: StepCallback | None = None,
) -> dict[str, Any]:
    """The simulator feeding the explorer: render where the camera is, observe, move on."""

    def fail(reason: StopReason, detail: str) -> dict[str, Any]:
        rec.record(State.FAILED.value, len(views), time.perf_counter(), reason)
        return {"reason": reason, "detail": detail, "grasp": None}

    t = time.perf_counter()
    spawn_place = np.array([OBJECT_XY_WORLD[0], OBJECT_XY_WORLD[1], 0.0])
    home = look_at(np.array(HOME_POSITION_WORLD), spawn_place)
    moved = motion.move_to(home, look_at_world=spawn_place)
    if config.quantise:
        moved = moved.on_grid()
    rec.record(State.GOHOME.value, 0, t, _move_note(moved))
    if not moved.reached:
        return fail("unreachable", f"home pose not reachable: {moved.reason}")
    T_world_cam = moved.T_world_cam
    move_info = moved.info
    filter_cfg = SelfFilterConfig()
    K = cam.intrinsics.K
    cam.mounted_cast(motion.mounted_meshes_cam())  # set-up work, not the first view's
    for view in range(1, config.max_views + 1):
        t = time.perf_counter()
        frame, layers, robot_mask = cam.render_with_robot(
            scene, T_world_cam, rng=rng, robot_meshes=motion.body_meshes_world(),
            self_filter=filter_cfg, mounted_meshes_cam=motion.mounted_meshes_cam(),
        )  # fmt: skip
        occlusion: dict[str, Any] = {}
        if layers is not None and robot_mask is not None:
            occlusion = {
                **occlusion_stats(layers, cam.intrinsics).to_dict(),
                "self_filtered_pixels": int(np.count_nonzero(robot_mask)),
            }
        render_ms = rec.record(State.GRAB_POINTCLOUD.value, view, t)
        step = explorer.observe(frame.depth_m, K, frame.T_world_cam, robot_mask=robot_mask)
        for s in step.stages:
            rec.transitions.append(
                Transition(s.state, view, (s.start_s - rec.t0) * 1e3, s.duration_ms, s.note)
            )
        robot_ms = layers.robot_ms if layers is not None else None
        record = _view_record(T_world_cam, step, render_ms, move_info, occlusion, robot_ms)
        views.append(record)
        if on_view is not None:
            on_view(record)
        if on_step is not None:
            on_step(frame, step, explorer)
        if step.stop_reason is not None:
            grasp = step.grasp.to_dict() if step.grasp is not None else None
            return {
                "reason": step.stop_reason,
                "detail": step.stop_detail,
                "grasp": grasp,
                "fused": explorer.fused,
            }
        assert step.next_T_world_cam is not None
        t = time.perf_counter()
        moved = motion.move_to(step.next_T_world_cam, look_at_world=step.next_look_at_world)
        if config.quantise:
            moved = moved.on_grid()
        rec.record(State.GOTONEXTPOSE.value, view, t, _move_note(moved))
        if not moved.reached:
            return {**fail("unreachable", moved.reason), "fused": explorer.fused}
        T_world_cam = moved.T_world_cam
        move_info = moved.info
    raise AssertionError("unreachable: the explorer stops at the view limit")


def _view_record(
    T_world_cam: np.ndarray,
    step: ExplorerStep,
    render_ms: float,
    motion_info: dict[str, Any],
    occlusion: dict[str, Any],
    robot_ms: float | None = None,
) -> ViewRecord:
    timings = {"render": render_ms, **step.timings_ms}
    timings["total"] = sum(timings.values())
    if robot_ms is not None:
        # Part of the render (not added to the total): the robot's own model depth and pixels,
        # the one piece of the render a real robot computes (its self filter).
        timings["self_filter"] = robot_ms
    x, y, z = (float(c) for c in T_world_cam[:3, 3])
    best = step.grasp
    return ViewRecord(
        view=step.view,
        T_world_cam=T_world_cam.tolist(),
        camera_position_world=(x, y, z),
        points_seen=step.points_seen,
        fused_points=step.fused_points,
        segmentation_status=step.segmentation.status,
        pixels_nonfinite=step.segmentation.num_pixels_nonfinite,
        num_grasps=len(step.grasps),
        best_quality_deg=float(best.quality_deg) if best is not None else None,
        timings_ms={k: round(v, 3) for k, v in timings.items()},
        planner=step.planner_info,
        motion=motion_info,
        occlusion=occlusion,
        volume=step.volume,
    )


def _move_note(moved: MotionResult) -> str:
    """A move's transition note: the fallback it used, or why it failed."""
    return str(moved.info.get("fallback", "")) if moved.reached else moved.reason


def _occlusion_summary(views: list[ViewRecord]) -> dict[str, Any]:
    """How often and how much the robot hid the object over the episode's views (empty for a
    camera with no body)."""
    stats = [v.occlusion for v in views if v.occlusion]
    if not stats:
        return {}
    hidden = [float(s["hidden_fraction"]) for s in stats]
    return {
        "views": len(stats),
        "views_with_robot": sum(1 for s in stats if s["robot_pixels"] > 0),
        "views_occluded": sum(1 for s in stats if s["object_pixels_hidden"] > 0),
        "max_hidden_fraction": round(max(hidden), 4),
        "mean_hidden_fraction": round(float(np.mean(hidden)), 4),
        "self_filtered_pixels": int(sum(s["self_filtered_pixels"] for s in stats)),
    }


def _versions() -> dict[str, str]:
    """The library versions, the BLAS libraries with the kernel they chose for this CPU, and
    the kernel and machine: what a last-bit difference between two machines can come from."""
    import platform

    import open3d
    import scipy
    import trimesh
    from threadpoolctl import threadpool_info

    blas = sorted(
        {
            f"{p.get('internal_api')} {p.get('version')} {p.get('architecture', '?')}"
            f" ({p.get('prefix')}, {p.get('num_threads')} threads)"
            for p in threadpool_info()
            if p.get("user_api") == "blas"
        }
    )
    return {
        "viewgrasp": __version__,
        "source": source_digest(),
        "numpy": np.__version__,
        "scipy": scipy.__version__,
        "open3d": open3d.__version__,
        "trimesh": trimesh.__version__,
        "blas": "; ".join(blas),
        "kernel": f"{platform.system()} {platform.release()}",
        "machine": platform.machine(),
        "python": platform.python_version(),
    }
