"""Settling: the spawned object falls onto the table in PyBullet and comes to rest before the
first view.
"""

from __future__ import annotations

import math
import time
from dataclasses import asdict, dataclass, field
from typing import Any, Literal

import numpy as np
import numpy.typing as npt
import trimesh
from scipy.spatial.transform import Rotation

from .._pybullet import pybullet
from ..geometry import (
    compose_poses,
    invert_pose,
    make_pose,
    matrix_to_quat_wxyz,
    quantise_pose,
    transform_points,
    vector_norm,
)
from .objects import PlacedObject
from .physics import (
    PhysicsConfig,
    mesh_in_object_frame,
    object_collision_shape,
    pb_quat,
    physics_world,
)

FloatArray = npt.NDArray[np.float64]


SettleStatus = Literal["rest", "not_at_rest", "fell_off", "fell_through", "shape_failed"]


@dataclass(frozen=True, eq=False)
class SettleResult:
    """Where a spawned object came to rest: ``status`` (``"not_at_rest"``: time ran out, usable;
    ``"shape_failed"``: pose = spawn pose), ``T_world_obj_rest`` (4, 4) mesh to world, [m], also
    as ``rest_quat_wxyz`` and ``rest_position_world``, times [s], ``clearance_m``: world z of the
    mesh's lowest vertex at the end (~0.1 mm at rest); ``collision_shape`` or ``"none"``."""

    status: SettleStatus
    reason: str
    T_world_obj_rest: FloatArray
    settle_time_s: float
    wall_time_s: float
    collision_shape: str
    mass_kg: float
    clearance_m: float
    seed: int
    rest_quat_wxyz: tuple[float, float, float, float] = field(init=False)
    rest_position_world: tuple[float, float, float] = field(init=False)

    def __post_init__(self) -> None:
        T = self.T_world_obj_rest
        object.__setattr__(self, "rest_quat_wxyz", matrix_to_quat_wxyz(T[:3, :3]))
        object.__setattr__(self, "rest_position_world", tuple(float(v) for v in T[:3, 3]))

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready fields."""
        return asdict(self) | {"T_world_obj_rest": self.T_world_obj_rest.tolist()}


def _trace_of_product(A: npt.NDArray[np.float64], B: npt.NDArray[np.float64]) -> float:
    """trace(A^T B) of two (3, 3) matrices, summed in Python floats in a fixed order (no BLAS:
    the rest test compares it with a threshold, so its bits must not follow the CPU, #12)."""
    return sum(float(A[i, j]) * float(B[i, j]) for i in range(3) for j in range(3))


def settle(placed: PlacedObject, *, seed: int, config: PhysicsConfig | None = None) -> SettleResult:
    """Drop the object from ``placed.T_world_obj`` (perturbed by the seed: :class:`PhysicsConfig`)
    and simulate until it rests or time runs out; failures are recorded, never raised."""
    start, cfg = time.perf_counter(), config or PhysicsConfig()
    spawn = np.array(placed.T_world_obj, dtype=np.float64)
    shape = object_collision_shape(placed, cfg)
    if isinstance(shape, str):
        wall = time.perf_counter() - start
        return SettleResult("shape_failed", shape, spawn, 0.0, wall, "none", 0.0, 0.0, seed)
    points_obj, dt = np.vstack(shape.hulls_obj), cfg.timestep_s
    (x0, x1), (y0, y1) = cfg.table_x_range_m, cfg.table_y_range_m
    steps, rest_steps = round(cfg.settle_max_time_s / dt), max(1, round(cfg.rest_duration_s / dt))
    status: SettleStatus = "not_at_rest"
    n, lin, cos = 0, 0.0, 1.0
    cos_rest = math.cos(min(math.pi, cfg.rest_angular_rad_s * rest_steps * dt))
    with physics_world(cfg) as sim:
        uid, T_obj_body = sim.add_object(shape, spawn)
        heading = np.random.default_rng(seed).uniform(0.0, 2.0 * math.pi)
        axis = np.array([math.cos(heading), math.sin(heading), 0.0])
        com = transform_points(spawn, T_obj_body[:3, 3])[0]
        # The tilt about the axis through the centre of mass, without BLAS (#12).
        tilt = Rotation.from_rotvec(math.radians(cfg.drop_tilt_deg) * axis).as_matrix()
        T0 = compose_poses(make_pose(tilt, com), make_pose(np.eye(3), -com))
        T0 = compose_poses(T0, spawn)
        T0[2, 3] += cfg.drop_height_m - float(transform_points(T0, points_obj)[:, 2].min())
        T_ref = compose_poses(T0, T_obj_body)
        if cfg.drop_pose_step_m > 0 and cfg.drop_pose_step_rad > 0:
            T_ref = quantise_pose(
                T_ref, step_m=cfg.drop_pose_step_m, step_rad=cfg.drop_pose_step_rad
            )
        pybullet.resetBasePositionAndOrientation(uid, T_ref[:3, 3], pb_quat(T_ref[:3, :3]), **sim.c)
        T_body_obj, mass = invert_pose(T_obj_body), pybullet.getDynamicsInfo(uid, -1, **sim.c)[0]
        while n < steps and status == "not_at_rest":
            pybullet.stepSimulation(**sim.c)
            n += 1
            if n % rest_steps == 0:  # mean speeds over the window
                T_body, window = sim.pose(uid), rest_steps * dt
                cos = (_trace_of_product(T_ref[:3, :3], T_body[:3, :3]) - 1.0) / 2.0
                lin = vector_norm(T_body[:3, 3] - T_ref[:3, 3]) / window
                T_ref = T_body
                # Turned less than rest_angular_rad_s x window <=> cos above its cosine: no acos
                # in the test (glibc's acos differs in its last bit between its FMA and SSE2
                # paths, and that moved rest poses, #12); the angle is for the message only.
                if lin < cfg.rest_linear_m_s and cos > cos_rest:
                    status = "rest"
            elif n % 12 == 0:  # every 0.05 s at the default step
                T_body = sim.pose(uid)
                T, (cx, cy, cz) = compose_poses(T_body, T_body_obj), T_body[:3, 3]
                inside = x0 <= cx <= x1 and y0 <= cy <= y1 and cz >= cfg.fell_off_z_m
                if not (np.all(np.isfinite(T)) and inside):
                    status = "fell_off"
                elif transform_points(T, points_obj)[:, 2].min() < cfg.fell_through_z_m:
                    status = "fell_through"
        T_body = sim.pose(uid)
    T_rest = compose_poses(T_body, T_body_obj)
    on_grid = cfg.rest_pose_step_m > 0 and cfg.rest_pose_step_rad > 0
    if on_grid and np.all(np.isfinite(T_rest)):  # a body that fell off can come back as NaN
        T_rest = quantise_pose(T_rest, step_m=cfg.rest_pose_step_m, step_rad=cfg.rest_pose_step_rad)
    t, (cx, cy, cz) = n * dt, T_body[:3, 3]
    ang = math.acos(min(1.0, max(-1.0, cos))) / (rest_steps * dt)
    where = f"after {t:.2f} s, centre of mass at ({cx:.3f}, {cy:.3f}, {cz:.3f}) m"
    reason = {
        "rest": f"at rest after {t:.2f} s",
        "not_at_rest": f"still moving after {t:.2f} s (mean {lin:.2g} m/s, {ang:.2g} rad/s)",
        "fell_off": f"left the table {where}",
        "fell_through": f"sank under the table top {where}",
    }[status]
    if shape.kind == "convex_hull":
        reason += "; the collision shape is the convex hull (V-HACD gave no hull)"
    vertices = np.asarray(mesh_in_object_frame(placed).vertices)
    clearance = float(transform_points(T_rest, vertices)[:, 2].min())
    wall = time.perf_counter() - start
    return SettleResult(status, reason, T_rest, t, wall, shape.kind, mass, clearance, seed)


def rested(placed: PlacedObject, result: SettleResult) -> PlacedObject:
    """A new ``PlacedObject`` like ``placed`` but at ``result.T_world_obj_rest``."""
    T = np.array(result.T_world_obj_rest, dtype=np.float64)
    move = compose_poses(T, invert_pose(placed.T_world_obj))
    vertices = transform_points(move, placed.mesh_world.vertices)
    mesh = trimesh.Trimesh(vertices, np.array(placed.mesh_world.faces), process=False)
    return PlacedObject(placed.spec, placed.pose_index, placed.spawn_quat_wxyz, T, mesh)

