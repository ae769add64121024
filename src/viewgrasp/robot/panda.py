"""The Panda arm as a ``CameraMotion``: IK, planning, fallbacks for unreachable views, motion cost.

A move to a target camera pose goes: inverse kinematics with restarts (seeded by the current
configuration first, so the arm moves little), a collision-free goal configuration, a joint path
(the straight segment or OMPL), a dense re-check, then kinematic execution along the path.

When the target cannot be reached (no IK solution, the goal in collision, no path in the
budget), the fallbacks are tried in this order, and the first that works is used and recorded:

1. ``roll``: the same viewpoint and optical axis, the camera rolled about that axis
   (``roll_steps_deg``); the image turns but sees the same surface.
2. ``sphere``: the nearest views of the same point on the same sphere: rings of
   ``sphere_azimuths`` viewpoints at ``sphere_offsets_deg`` from the target, nearest ring first,
   none below ``min_height_m``.
3. ``radius``: the target's direction on a smaller sphere (``radius_scales``), which the report
   tried when MoveIt found no plan.

If none works the move fails and the episode ends FAILED(unreachable). Fallbacks 2-3 need the
point the target looks at (``look_at_world``); without it only the roll is tried. All planning
calls of one move share one budget, ``attempts`` x ``planning_time_s`` (MoveIt's 3 x 10 s).

A view the arm can reach but would block with its own links (``PandaModel.view_blocked``: a
link across the line of sight to ``look_at_world``) is set aside like an unreachable one, and
the fallbacks are searched for a clear view; the first blocked view is taken when none is clear
(``avoid_blocked_views``; ``benchmarks/self_occlusion.py`` measures what it changes).
"""

from __future__ import annotations

import math
from collections import Counter
from collections.abc import Iterator, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import trimesh

from .._errors import ConfigError
from .._validate import is_number, require
from ..geometry import look_at, make_pose, perpendicular, rotate_about_axis, unit
from ..workspace import TableSpec
from .base import FloatArray, MotionResult
from .motion_planning import (
    JointPlanner,
    MotionPlanningConfig,
    densify,
    execution_time_s,
    joint_path_length_rad,
)
from .panda_model import IKConfig, PandaModel

_COST_STEP_RAD = 0.02  # joint step at which the camera path is measured, [rad]


@dataclass(frozen=True)
class PandaConfig:
    """The arm's motion settings and fallbacks (see the module docstring).

    Attributes:
        ik: inverse kinematics settings.
        planning: joint planning settings (OMPL planner, budget, re-check step).
        finger_opening_m: each finger's opening while exploring, 0-0.04 m.
        clearance_m: distance kept from the table and the object, [m].
        roll_steps_deg: camera rolls tried about the optical axis, [deg].
        sphere_offsets_deg: angular distances of the rings of nearby views, [deg].
        sphere_azimuths: viewpoints per ring.
        radius_scales: factors (< 1) of the target's distance tried along its direction.
        min_height_m: lowest fallback viewpoint above the table, [m].
        avoid_blocked_views: when the arm at a view's IK solution crosses the line of sight
            to the view's centre (``PandaModel.view_blocked``), go on to the fallback views for
            one where it does not; the blocked view is used when none is clear.
        fingers_in_camera_frame: give the renderer the fingers in the camera's frame
            (``mounted_meshes_cam``), cast once per camera, instead of in the world frame at
            every view with the other links. The fingers fill the lower part of the image and
            are rigid in the camera's frame while exploring; cast at the arm's reported pose (up to
            0.1 mm off the on-grid camera pose) their silhouettes moved by a fraction of a pixel
            from view to view. Off: with the other links, for fingers that move.
    """

    ik: IKConfig = field(default_factory=IKConfig)
    planning: MotionPlanningConfig = field(default_factory=MotionPlanningConfig)
    finger_opening_m: float = 0.04
    clearance_m: float = 0.005
    roll_steps_deg: tuple[float, ...] = (90.0, -90.0, 180.0)
    sphere_offsets_deg: tuple[float, ...] = (5.0, 10.0, 15.0, 20.0, 30.0, 45.0)
    sphere_azimuths: int = 8
    radius_scales: tuple[float, ...] = (0.9, 0.8)
    min_height_m: float = 0.10
    avoid_blocked_views: bool = True
    fingers_in_camera_frame: bool = True

    def __post_init__(self) -> None:
        for name in ("roll_steps_deg", "sphere_offsets_deg", "radius_scales"):
            values = tuple(getattr(self, name))
            if not all(is_number(v) for v in values):
                raise ConfigError(f"PandaConfig.{name} must hold finite numbers, got {values!r}")
            object.__setattr__(self, name, tuple(float(v) for v in values))
        if not all(0 < v < 180 for v in self.sphere_offsets_deg):
            raise ConfigError(
                f"PandaConfig.sphere_offsets_deg must be in (0, 180), got {self.sphere_offsets_deg}"
            )
        if not all(0 < v < 1 for v in self.radius_scales):
            raise ConfigError(
                f"PandaConfig.radius_scales must be in (0, 1), got {self.radius_scales}"
            )
        require(
            self,
            finite=("min_height_m", "clearance_m"),
            integers=(("sphere_azimuths", 1),),
        )


@dataclass(frozen=True)
class _Candidate:
    T_world_cam: FloatArray
    fallback: str  # exact, roll, sphere, radius


def _roll(T: FloatArray, angle_deg: float) -> FloatArray:
    a = math.radians(angle_deg)
    Rz = np.array([[math.cos(a), -math.sin(a), 0.0], [math.sin(a), math.cos(a), 0.0], [0, 0, 1]])
    return make_pose(T[:3, :3] @ Rz, T[:3, 3])


class PandaCamera:
    """The depth camera on a Panda's hand, moved by IK and joint-space planning.

    Args:
        table: the support plane (avoided).
        obstacles_world: meshes the arm must avoid, world frame. The episode passes the true
            object: the planning scene holds the world the simulator knows, as a MoveIt
            planning scene with the object added would (the explorer itself never sees it).
        config: motion settings and fallbacks.
        seed: seeds the IK restarts.
    """

    name = "panda"

    def __init__(
        self,
        *,
        table: TableSpec | None = None,
        obstacles_world: Sequence[trimesh.Trimesh] = (),
        config: PandaConfig | None = None,
        seed: int = 0,
    ) -> None:
        self.config = config or PandaConfig()
        self.model = PandaModel(
            table=table,
            obstacles_world=obstacles_world,
            finger_opening_m=self.config.finger_opening_m,
            clearance_m=self.config.clearance_m,
        )
        self.planner = JointPlanner(self.model, self.config.planning)
        self._rng = np.random.default_rng(seed)
        self._totals: Counter[str] = Counter()
        self._fallbacks: Counter[str] = Counter()
        self._sums: dict[str, float] = {}
        #: (N, 7) the joint path of the last executed move, [rad] (empty before the first).
        self.last_path_rad = np.zeros((0, 7))

    def close(self) -> None:
        self.model.close()

    def __getstate__(self) -> dict[str, Any]:
        """A pickle or copy without the OMPL planner, which cannot be pickled: it is built
        again for the model's copy (its queries are seeded from themselves, so the copy plans
        as this one would)."""
        state = self.__dict__.copy()
        del state["planner"]
        return state

    def __setstate__(self, state: dict[str, Any]) -> None:
        self.__dict__.update(state)
        self.planner = JointPlanner(self.model, self.config.planning)

    def body_meshes_world(self) -> Sequence[trimesh.Trimesh]:
        return self.model.body_meshes_world(mounted=not self.config.fingers_in_camera_frame)

    def mounted_meshes_cam(self) -> Sequence[trimesh.Trimesh]:
        return self.model.mounted_meshes_cam() if self.config.fingers_in_camera_frame else ()

    # -- candidates ---------------------------------------------------------------------------
    def _candidates(self, T: FloatArray, centre: FloatArray | None) -> Iterator[_Candidate]:
        cfg = self.config
        yield _Candidate(T, "exact")
        for angle in cfg.roll_steps_deg:
            yield _Candidate(_roll(T, angle), "roll")
        if centre is None:
            return
        eye = T[:3, 3]
        radius = float(np.linalg.norm(eye - centre))
        if radius < 1e-6:
            return
        d = unit(eye - centre)
        tilt_axis = perpendicular(d)  # tilt d about it, then spin about d for the ring
        for offset in cfg.sphere_offsets_deg:
            tilted = rotate_about_axis(
                d, axis=tilt_axis, angle_rad=math.radians(offset), center=np.zeros(3)
            )
            for k in range(cfg.sphere_azimuths):
                spin = 2 * math.pi * k / cfg.sphere_azimuths
                direction = rotate_about_axis(tilted, axis=d, angle_rad=spin, center=np.zeros(3))
                point = centre + radius * direction
                if point[2] >= cfg.min_height_m:
                    yield _Candidate(look_at(point, centre), "sphere")
        for scale in cfg.radius_scales:
            yield _Candidate(look_at(centre + scale * radius * d, centre), "radius")

    # -- moving -------------------------------------------------------------------------------
    def move_to(
        self, T_world_cam_target: FloatArray, *, look_at_world: FloatArray | None = None
    ) -> MotionResult:
        """Reach the target or the first working fallback; never raises for an unreachable
        target (see the module docstring)."""
        T_target = np.asarray(T_world_cam_target, dtype=np.float64)
        centre = None if look_at_world is None else np.asarray(look_at_world, dtype=np.float64)
        if T_target.shape != (4, 4) or not np.all(np.isfinite(T_target)):
            raise ConfigError(f"a camera target is a finite (4, 4) pose, got {T_target!r}")
        cfg = self.config.planning
        budget_s = cfg.attempts * cfg.planning_time_s
        q_start = self.model.q_rad
        info: dict[str, Any] = {
            "candidates_tried": 0,
            "ik_ms": 0.0,
            "planning_ms": 0.0,
            "planning_attempts": 0,
        }
        failures: Counter[str] = Counter()
        planned_s = 0.0
        check_view = self.config.avoid_blocked_views and centre is not None
        start_blocked = self.model.in_collision(q_start)
        self.model.set_q(q_start)
        deferred: list[tuple[_Candidate, FloatArray]] = []  # reachable, the arm in the view

        def attempt(cand: _Candidate, q_goal: FloatArray, blocked: bool) -> MotionResult | None:
            nonlocal planned_s
            plan = self.planner.plan(q_start, q_goal, budget_s=budget_s - planned_s)
            planned_s += plan.planning_s
            info["planning_ms"] += plan.planning_s * 1e3
            info["planning_attempts"] += plan.attempts
            if not plan.ok:
                failures[f"planning: {plan.status}"] += 1
                return None
            if check_view:
                info["view_blocked"] = blocked
            return self._execute(plan.path_rad, cand, T_target, centre, info, plan.method)

        for cand in self._candidates(T_target, centre):
            if start_blocked or planned_s >= budget_s:
                break
            info["candidates_tried"] += 1
            ik = self.model.solve_ik(
                cand.T_world_cam,
                rng=self._rng,
                seeds_rad=[q_start],
                config=self.config.ik,
            )
            info["ik_ms"] += ik.time_ms
            if ik.q_rad is None:
                failures["no IK solution" if ik.in_collision == 0 else "IK goal in collision"] += 1
                continue
            if check_view and centre is not None and self.model.view_blocked(ik.q_rad, centre):
                failures["the arm in the line of sight"] += 1
                deferred.append((cand, ik.q_rad))
                continue
            if (moved := attempt(cand, ik.q_rad, False)) is not None:
                return moved
        for cand, q_goal in deferred:  # no clear view anywhere near: take the nearest one
            if start_blocked or planned_s >= budget_s:
                break
            if (moved := attempt(cand, q_goal, True)) is not None:
                return moved
        if start_blocked:
            reason = "start state in collision: " + ", ".join(self.model.collisions(q_start))
            self.model.set_q(q_start)
        elif planned_s >= budget_s:
            reason = f"planning budget of {budget_s:g} s used up"
        else:
            reason = "no reachable view near the target"
        if failures:
            reason += " (" + ", ".join(f"{k} x{v}" for k, v in failures.most_common()) + ")"
        self._totals["unreachable"] += 1
        self._add(info)
        info.update(status="unreachable", failures=dict(failures))
        return MotionResult(False, self.model.camera_pose(), reason, _rounded(info))

    def _execute(
        self,
        path: FloatArray,
        cand: _Candidate,
        T_target: FloatArray,
        centre: FloatArray | None,
        info: dict[str, Any],
        method: str,
    ) -> MotionResult:
        positions = np.array(
            [self.model.camera_pose(q)[:3, 3] for q in densify(path, _COST_STEP_RAD)]
        )
        self.model.set_q(path[-1])
        self.last_path_rad = path.copy()
        T_reached = self.model.camera_pose()
        steps = np.diff(positions, axis=0)
        info.update(
            status="reached",
            fallback=cand.fallback,
            method=method,
            joint_path_rad=joint_path_length_rad(path),
            camera_path_m=float(np.sum(np.linalg.norm(steps, axis=1))),
            execution_s=execution_time_s(path),
            waypoints=len(path),
            q_rad=[round(float(v), 6) for v in path[-1]],
            target_offset_m=float(np.linalg.norm(T_reached[:3, 3] - T_target[:3, 3])),
        )
        if centre is not None:
            rays = positions - centre
            rays /= np.maximum(np.linalg.norm(rays, axis=1, keepdims=True), 1e-12)
            cosines = np.clip(np.sum(rays[:-1] * rays[1:], axis=1), -1.0, 1.0)
            info["camera_path_deg"] = float(np.degrees(np.sum(np.arccos(cosines))))
            info["target_offset_deg"] = float(
                np.degrees(np.arccos(np.clip(rays[-1] @ unit(T_target[:3, 3] - centre), -1, 1)))
            )
        self._totals["moves"] += 1
        self._totals[f"method_{'direct' if method == 'direct' else 'ompl'}"] += 1
        self._fallbacks[cand.fallback] += 1
        self._add(info)
        return MotionResult(True, T_reached, "", _rounded(info))

    def _add(self, info: dict[str, Any]) -> None:
        for key in (
            "ik_ms",
            "planning_ms",
            "joint_path_rad",
            "camera_path_m",
            "camera_path_deg",
            "execution_s",
        ):
            if key in info:
                self._sums[key] = self._sums.get(key, 0.0) + float(info[key])

    def summary(self) -> dict[str, Any]:
        """Totals over the episode's moves (GOHOME included), JSON-ready."""
        sums = {k: round(v, 4) for k, v in self._sums.items()}
        return {
            "robot": self.name,
            "moves": self._totals["moves"],
            "unreachable": self._totals["unreachable"],
            "direct_paths": self._totals["method_direct"],
            "planned_paths": self._totals["method_ompl"],
            "fallbacks": {k: self._fallbacks[k] for k in ("exact", "roll", "sphere", "radius")},
            "joint_path_rad": sums.get("joint_path_rad", 0.0),
            "camera_path_m": sums.get("camera_path_m", 0.0),
            "camera_path_deg": sums.get("camera_path_deg", 0.0),
            "ik_s": round(sums.get("ik_ms", 0.0) / 1e3, 4),
            "planning_s": round(sums.get("planning_ms", 0.0) / 1e3, 4),
            "execution_s": sums.get("execution_s", 0.0),
            **self.model.info(),
        }


def _rounded(info: dict[str, Any]) -> dict[str, Any]:
    return {k: round(v, 5) if isinstance(v, float) else v for k, v in info.items()}
