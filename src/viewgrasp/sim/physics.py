"""A PyBullet world with the table: its configuration, the object's body, one DIRECT client per use.

A thin wrapper taking (4, 4) poses; each use has its own DIRECT client, closed in ``finally``, so
the same inputs give bit-identical results. World: z up, [m], table top z = 0, table mu = 1
(Bullet multiplies coefficients: the object's are object-table's). Used by the settling and by
the lift test.
"""

from __future__ import annotations

import contextlib
import dataclasses
import math
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Any, overload

import numpy as np
import numpy.typing as npt
import trimesh

from .._errors import ConfigError, MeshError
from .._pybullet import pybullet
from .._validate import is_number, require, require_float_fields
from ..geometry import (
    compose_poses,
    invert_pose,
    make_pose,
    matrix_to_quat_wxyz,
    quat_wxyz_to_matrix,
    symmetric_eig3,
    transform_points,
)
from .collision_shape import (
    DEFAULT_SHAPE,
    SHAPES,
    CollisionShape,
    check_shape,
    collision_shape,
    hulls_mesh,
    vhacd_options,
)
from .objects import PlacedObject, load_mesh

FloatArray = npt.NDArray[np.float64]




@dataclass(frozen=True)
class PhysicsConfig:
    """The world and the settling rule, [s], [m], [kg], [m/s], [rad/s]. Mass: density x hull
    volume, clipped (hulls are solid: a mug comes out heavy); the settling uses it for every
    object, the lift test only where YCB publishes none (``sim/masses.py``). Drop: the spawn
    pose turned by ``drop_tilt_deg`` about a horizontal axis through the centre of mass,
    heading drawn from the seed (an object on an edge falls to one side), lowest hull point
    ``drop_height_m`` up. Rest:
    mean speeds (pose change / time) over a ``rest_duration_s`` window under threshold; Bullet's
    instantaneous ones jitter above them on a resting box (0.02 rad/s while it turned 0.01 deg/s,
    measured). Fell off: centre of mass off the table or below ``fell_off_z_m``; fell through:
    lowest hull point under ``fell_through_z_m``. Bullet's 1 mm margin left resting meshes 1 mm
    up (measured), hence ``collision_margin_m``. Grids: the drop pose handed to Bullet and the rest
    pose it returns can be rounded (``geometry.quantise_pose``) to ``drop_pose_step_*``
    (``on_grid``: 1 um, 1 urad, physically nothing) and ``rest_pose_step_*`` (0.1 mm, 0.1 mrad:
    what a scan of the scene could tell); 0 leaves them off. The drop grid makes Bullet's input
    the same bits on machines whose BLAS differs; the rest grid stops the last-bit differences
    that contact dynamics grows (up to 8e-6 rad between two OpenBLAS kernels on the report's
    objects, measured) from reaching the images."""

    timestep_s: float = 1.0 / 240.0
    gravity_m_s2: float = 9.81
    density_kg_m3: float = 400.0
    min_mass_kg: float = 0.05
    max_mass_kg: float = 1.5
    lateral_friction: float = 0.5  # object's mu (object-table, object-finger)
    spinning_friction_m: float = 1e-3  # torsional friction, [m] (torque / normal force)
    rolling_friction_m: float = 1e-3  # [m]; stops a tipped can from rolling on
    table_friction: float = 1.0  # the table's mu, multiplies the object's
    collision_margin_m: float = 1e-4
    settle_max_time_s: float = 4.0
    rest_linear_m_s: float = 1e-3
    rest_angular_rad_s: float = 1e-2
    rest_duration_s: float = 0.25
    drop_height_m: float = 0.005
    drop_tilt_deg: float = 0.5
    drop_pose_step_m: float = 0.0  # the drop pose handed to Bullet on a grid; 0: off
    drop_pose_step_rad: float = 0.0
    rest_pose_step_m: float = 0.0  # the rest pose Bullet returns on a grid; 0: off
    rest_pose_step_rad: float = 0.0
    table_x_range_m: tuple[float, float] = (-0.3, 0.9)  # as camera.TableSpec
    table_y_range_m: tuple[float, float] = (-0.6, 0.6)
    table_thickness_m: float = 0.02  # a static box whose top is z = 0
    fell_off_z_m: float = -0.05
    fell_through_z_m: float = -0.01
    vhacd_resolution: int = 100_000  # see collision_shape
    #: V-HACD's concavity and vertices a hull (None: its defaults, 0.0025 and 64); finer
    #: shapes lie closer to the mesh (``benchmarks/lift_shape.py`` measures how close).
    vhacd_concavity: float | None = None
    vhacd_max_vertices_per_hull: int | None = None
    cache_dir: Path | None = None  # None: $VIEWGRASP_CACHE/vhacd or ~/.cache/viewgrasp/vhacd

    def __post_init__(self) -> None:
        positive: tuple[str, ...] = ("timestep_s", "density_kg_m3", "min_mass_kg", "max_mass_kg")
        positive += ("settle_max_time_s", "rest_linear_m_s", "rest_angular_rad_s")
        require_float_fields(self, (*positive, "table_thickness_m"))
        steps = ("drop_pose_step_m", "drop_pose_step_rad", "rest_pose_step_m", "rest_pose_step_rad")
        for name in steps:
            value = getattr(self, name)
            if not (is_number(value) and 0 <= value <= 1e-2):
                raise ConfigError(f"PhysicsConfig.{name} is in [0, 0.01] (0: off), got {value!r}")
        require(self, integers=(("vhacd_resolution", 10_000),))
        names = ("PhysicsConfig.vhacd_concavity", "PhysicsConfig.vhacd_max_vertices_per_hull")
        vhacd_options(self.vhacd_concavity, self.vhacd_max_vertices_per_hull, names=names)
        if self.min_mass_kg > self.max_mass_kg:
            raise ConfigError("PhysicsConfig.min_mass_kg must not exceed max_mass_kg")
        (x0, x1), (y0, y1) = self.table_x_range_m, self.table_y_range_m
        if not (math.isfinite(x0 + x1 + y0 + y1) and x0 < x1 and y0 < y1):
            raise ConfigError("PhysicsConfig.table_x/y_range_m must be (low, high), low < high")


@overload
def with_shape(config: PhysicsConfig, shape: str) -> PhysicsConfig: ...
@overload
def with_shape(config: None, shape: str) -> PhysicsConfig | None: ...
def with_shape(config: PhysicsConfig | None, shape: str) -> PhysicsConfig | None:
    """``config`` (None: the default settings) simulating objects with the collision shape
    ``shape`` (``collision_shape.SHAPES``); the default shape returns ``config`` as given."""
    if check_shape(shape) == DEFAULT_SHAPE:
        return config
    resolution, concavity, vertices = SHAPES[shape]
    return dataclasses.replace(
        config or PhysicsConfig(),
        vhacd_resolution=resolution,
        vhacd_concavity=concavity,
        vhacd_max_vertices_per_hull=vertices,
    )


def on_grid(config: PhysicsConfig | None = None) -> PhysicsConfig:
    """``config`` (default settings when None) with the pose grids that make settling come out
    the same across machines (#12): the drop pose on 1 um / 1 urad, the rest pose on 0.1 mm /
    0.1 mrad."""
    return dataclasses.replace(
        config or PhysicsConfig(),
        drop_pose_step_m=1e-6,
        drop_pose_step_rad=1e-6,
        rest_pose_step_m=1e-4,
        rest_pose_step_rad=1e-4,
    )


def pb_quat(R: npt.ArrayLike) -> tuple[float, float, float, float]:
    w, x, y, z = matrix_to_quat_wxyz(R)
    return (x, y, z, w)


class PhysicsWorld:
    """One DIRECT client with gravity and the table; poses in and out are (4, 4) matrices."""

    def __init__(self, cid: int, cfg: PhysicsConfig) -> None:
        self.cfg, self.c = cfg, {"physicsClientId": cid}
        pybullet.setGravity(0.0, 0.0, -cfg.gravity_m_s2, **self.c)
        pybullet.setTimeStep(cfg.timestep_s, **self.c)
        (x0, x1), (y0, y1), t = cfg.table_x_range_m, cfg.table_y_range_m, cfg.table_thickness_m
        half = [(x1 - x0) / 2.0, (y1 - y0) / 2.0, t / 2.0]
        box = pybullet.createCollisionShape(pybullet.GEOM_BOX, halfExtents=half, **self.c)
        center = [(x0 + x1) / 2.0, (y0 + y1) / 2.0, -t / 2.0]
        self.table = pybullet.createMultiBody(0.0, box, basePosition=center, **self.c)
        pybullet.changeDynamics(self.table, -1, lateralFriction=cfg.table_friction, **self.c)

    def add_object(
        self, shape: CollisionShape, T_world_obj: FloatArray, *, mass_kg: float | None = None
    ) -> tuple[int, FloatArray]:
        """The object's body and ``T_obj_body`` (PyBullet's body frame: principal, at the COM).
        Mass ``mass_kg`` (spread uniformly over the hulls), or the config's hull estimate."""
        cfg = self.cfg
        whole = hulls_mesh(shape.hulls_obj)
        mass = hull_mass_kg(whole, cfg) if mass_kg is None else float(mass_kg)
        if not mass > 0:
            raise ConfigError(f"an object's mass must be > 0 kg, got {mass_kg!r}")
        whole.density = mass / float(whole.volume)
        # The principal axes in Python floats (``symmetric_eig3``), not LAPACK's ``eigh``: its
        # last bits follow OpenBLAS's kernel for the CPU (1 ulp between SkylakeX and Haswell for
        # the lemon), and Bullet's contacts grew that into rest poses 1e-4 rad apart (#12).
        moments, axes = symmetric_eig3(whole.moment_inertia)
        T_obj_body = make_pose(axes, whole.center_mass)
        T_body_obj, T = invert_pose(T_obj_body), compose_poses(T_world_obj, T_obj_body)
        frame = {"collisionFramePosition": T_body_obj[:3, 3].tolist()}
        frame["collisionFrameOrientation"] = pb_quat(T_body_obj[:3, :3])
        mesh, name = pybullet.GEOM_MESH, str(shape.path)
        col = pybullet.createCollisionShape(mesh, fileName=name, **frame, **self.c)
        where = {"basePosition": T[:3, 3].tolist(), "baseOrientation": pb_quat(T[:3, :3])}
        uid = int(pybullet.createMultiBody(mass, col, **where, **self.c))
        dyn: dict[str, Any] = {"localInertiaDiagonal": [max(float(m), 1e-9) for m in moments]}
        dyn |= {"lateralFriction": cfg.lateral_friction, "rollingFriction": cfg.rolling_friction_m}
        dyn |= {"spinningFriction": cfg.spinning_friction_m}
        dyn |= {"collisionMargin": cfg.collision_margin_m}
        pybullet.changeDynamics(uid, -1, **dyn, **self.c)
        return uid, T_obj_body

    def pose(self, uid: int) -> FloatArray:  # (4, 4) world pose of a body's base frame
        p, q = pybullet.getBasePositionAndOrientation(uid, **self.c)
        return make_pose(quat_wxyz_to_matrix((q[3], q[0], q[1], q[2])), p)


def hull_mass_kg(hulls: trimesh.Trimesh, cfg: PhysicsConfig) -> float:
    """The mass estimate from solid collision hulls: density x volume, clipped, [kg]."""
    return float(np.clip(cfg.density_kg_m3 * hulls.volume, cfg.min_mass_kg, cfg.max_mass_kg))


@contextlib.contextmanager
def physics_world(cfg: PhysicsConfig) -> Iterator[PhysicsWorld]:
    cid = pybullet.connect(pybullet.DIRECT)
    try:
        yield PhysicsWorld(cid, cfg)
    finally:
        pybullet.disconnect(cid)


def mesh_in_object_frame(placed: PlacedObject) -> trimesh.Trimesh:
    """The mesh in its own frame: the spec's (so cache keys do not depend on the pose), else
    ``mesh_world`` moved back and rounded to 1 nm."""
    T = invert_pose(placed.T_world_obj)
    back = transform_points(T, placed.mesh_world.vertices)
    with contextlib.suppress(MeshError, OSError):
        mesh = load_mesh(placed.spec)
        if mesh.vertices.shape == back.shape and np.allclose(mesh.vertices, back, atol=1e-6):
            return mesh
    return trimesh.Trimesh(np.round(back, 9), placed.mesh_world.faces, process=False)


def object_collision_shape(placed: PlacedObject, cfg: PhysicsConfig) -> CollisionShape | str:
    """The object's collision shape, or why there is none."""
    try:
        return collision_shape(
            mesh_in_object_frame(placed),
            cache_dir=cfg.cache_dir,
            resolution=cfg.vhacd_resolution,
            concavity=cfg.vhacd_concavity,
            max_vertices_per_hull=cfg.vhacd_max_vertices_per_hull,
        )
    except MeshError as exc:
        return str(exc)

