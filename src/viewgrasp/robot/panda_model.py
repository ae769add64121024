"""The Franka Panda as a kinematic and collision model (PyBullet, DIRECT, no GUI, no server).

Model: pybullet_data's ``franka_panda/panda.urdf``, fixed base at the world origin (the world
frame is the robot base frame, DESIGN.md). The URDF's joint limits are wider than the real
robot's, so the real ones (``LOWER_LIMITS_RAD``, ``UPPER_LIMITS_RAD``, Franka's datasheet) bound
everything: inverse kinematics, the planner's state space and every check.

Camera mount: the depth camera's optical frame *is* the ``panda_hand`` frame (identity
transform), as in the report ("depth sensor at the end effector with identity transformation").
``panda_hand`` rather than the flange ``panda_link8``: its z axis is the gripper's approach axis
and its y axis the fingers' closing axis, so the camera looks where the gripper would approach,
and image axes match the grasp frame of ``gripper.py``. ``panda_link8`` differs by -45 deg about z.

Collision checks: the arm's URDF collision meshes against a box table, the obstacle meshes (the
object, as static triangle meshes) and itself. Pairs that overlap in every configuration
(``panda_link7`` and ``panda_hand``: the hand is bolted onto the flange) and parent-child links
are not checked, as MoveIt's SRDF disables them. Obstacles get a clearance margin; the base
link stands on the table and is not checked against it.

Rendering: ``body_meshes_world`` gives the collision meshes of the links a camera mounted on the
hand can see (``panda_link0``..``panda_link6`` and the fingers), not the hand itself (the camera
sits in it) nor ``panda_link7`` (behind the mount).
"""

from __future__ import annotations

import contextlib
import functools
import math
import time
import xml.etree.ElementTree as ET
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Final

import numpy as np
import numpy.typing as npt
import pybullet_data
import trimesh
from scipy.spatial.transform import Rotation

from .._errors import ConfigError, MeshError
from .._pybullet import pybullet
from .._validate import require
from ..geometry import (
    CLOSED_OUTWARD,
    FLAT_THICKNESS_M,
    invert_pose,
    is_closed_outward,
    make_pose,
    matrix_to_quat_wxyz,
    perpendicular,
    thickness_m,
)
from ..workspace import TableSpec

FloatArray = npt.NDArray[np.float64]

#: Real joint limits of the Panda arm (Franka datasheet), [rad]; the URDF's are wider.
LOWER_LIMITS_RAD: Final = np.array([-2.8973, -1.7628, -2.8973, -3.0718, -2.8973, -0.0175, -2.8973])
UPPER_LIMITS_RAD: Final = np.array([2.8973, 1.7628, 2.8973, -0.0698, 2.8973, 3.7525, 2.8973])
#: Joint velocity and acceleration limits (Franka datasheet), [rad/s], [rad/s^2].
MAX_VELOCITY_RAD_S: Final = np.array([2.175, 2.175, 2.175, 2.175, 2.61, 2.61, 2.61])
MAX_ACCELERATION_RAD_S2: Final = np.array([15.0, 7.5, 10.0, 12.5, 15.0, 20.0, 20.0])
#: The "ready" configuration of Franka's examples and MoveIt's panda config, [rad].
READY_Q_RAD: Final = np.array(
    [0.0, -math.pi / 4, 0.0, -3 * math.pi / 4, 0.0, math.pi / 2, math.pi / 4]
)
NUM_ARM_JOINTS: Final = 7
_ARM_JOINT_INDICES: Final = list(range(NUM_ARM_JOINTS))

_URDF: Final = "franka_panda/panda.urdf"
_HAND_LINK: Final = 8  # panda_hand
_FINGER_JOINTS: Final = (9, 10)
_LINK7: Final = 6
_HAND_LINKS: Final = (7, 8, 9, 10, 11)  # link8, hand, fingers, grasp target
_FINGERTIP_Z_M: Final = 0.12  # just past the fingertips (0.112 m along the hand z)
#: Links a hand-mounted camera can see (PyBullet link index; -1 is the base, panda_link0).
_RENDER_LINKS: Final = (-1, 0, 1, 2, 3, 4, 5, 9, 10)
#: Every link with a collision mesh (adds ``panda_link7`` and ``panda_hand``), for pictures.
_ALL_LINKS: Final = (-1, 0, 1, 2, 3, 4, 5, 6, 8, 9, 10)
#: Render links rigid in the camera's frame while exploring: the fingers (they do not move).
_MOUNTED_LINKS: Final = (9, 10)


@dataclass(frozen=True)
class IKConfig:
    """Inverse kinematics by damped least squares, restarted from several seeds.

    Attributes:
        restarts: random seeds tried (uniform in the joint limits) after the given seeds.
        max_iterations: damped least-squares iterations per seed.
        tolerance_m: position error accepted, [m].
        tolerance_deg: orientation error accepted, [deg].
        damping: Levenberg-Marquardt damping of the normal equations.
        polish_tolerance: once within the tolerances, iterate on until both errors are below
            this [m and rad] (or ``polish_iterations`` more): a solution that stops just inside
            the tolerance lands wherever the last bits of the arithmetic put the iteration that
            crossed it, and another machine's camera was then 0.3-2.5 mm elsewhere by the next
            view (``benchmarks/variants.py``, ``openblas-sandybridge``, the bowl at pose 2).
            PyBullet's link poses are single precision (float32 values), so the error floor is
            a few 1e-8; 2e-7 is a few of their steps at the arm's reach.
        polish_iterations: at most this many iterations after converging.
    """

    restarts: int = 6
    max_iterations: int = 40
    tolerance_m: float = 1e-4
    tolerance_deg: float = 0.05
    damping: float = 1e-4
    polish_tolerance: float = 2e-7
    polish_iterations: int = 8

    def __post_init__(self) -> None:
        require(
            self,
            positive=("tolerance_m", "tolerance_deg", "damping", "polish_tolerance"),
            integers=(("restarts", 0), ("max_iterations", 1), ("polish_iterations", 0)),
        )


@dataclass(frozen=True)
class IKResult:
    """An IK answer: the configuration, or None when no seed converged to a valid one.

    Attributes:
        q_rad: (7,) joint angles, or None.
        error_m, error_deg: pose error of ``q_rad`` (of the best non-converged try when None).
        seeds_tried: seeds started.
        in_collision: converged seeds whose configuration was in collision.
        time_ms: wall time.
    """

    q_rad: FloatArray | None
    error_m: float
    error_deg: float
    seeds_tried: int
    in_collision: int
    time_ms: float


@functools.cache
def _urdf_collision_meshes() -> dict[int, trimesh.Trimesh]:
    """Collision meshes of the links in their link frames, keyed by PyBullet index, each with
    ``metadata[CLOSED_OUTWARD]`` (all are closed but panda_link6's, which is not watertight)."""
    root = Path(pybullet_data.getDataPath()) / "franka_panda"
    links = [link for link in ET.parse(root / "panda.urdf").getroot().iter("link")]
    out: dict[int, trimesh.Trimesh] = {}
    for index in _ALL_LINKS:
        element = links[index + 1]  # URDF link order = base, then joint order
        collision = element.find("collision")
        assert collision is not None, element.get("name")
        mesh_el = collision.find("geometry/mesh")
        assert mesh_el is not None
        path = root / mesh_el.get("filename", "").replace("package://", "")
        mesh = trimesh.load(path, force="mesh", process=False)
        assert isinstance(mesh, trimesh.Trimesh), path
        origin = collision.find("origin")
        if origin is not None:
            xyz = [float(v) for v in origin.get("xyz", "0 0 0").split()]
            rpy = [float(v) for v in origin.get("rpy", "0 0 0").split()]
            mesh.apply_transform(make_pose(Rotation.from_euler("xyz", rpy).as_matrix(), xyz))
        mesh.metadata[CLOSED_OUTWARD] = is_closed_outward(mesh)
        out[index] = mesh
    return out


def _moved(mesh: trimesh.Trimesh, vertices: FloatArray) -> trimesh.Trimesh:
    """A link's mesh at new (N, 3) vertex positions (a rigid motion): its faces and its
    ``CLOSED_OUTWARD`` flag kept."""
    closed = {CLOSED_OUTWARD: mesh.metadata[CLOSED_OUTWARD]}
    return trimesh.Trimesh(vertices, mesh.faces, process=False, metadata=closed)


def _rotation_error(
    target_xyzw: tuple[float, float, float, float], now_xyzw: Sequence[float]
) -> tuple[float, float, float]:
    """The rotation vector [rad], world frame, that turns the orientation ``now`` into
    ``target`` (both unit quaternions, x, y, z, w): that of q_target * conj(q_now), the rotation
    R_target R_now^T, taken the short way (angle <= pi).

    In Python floats from the quaternions PyBullet returns: SciPy's ``Rotation`` on the matrices
    did the same and was ~40 % of a move's IK time (its object construction, every iteration).
    """
    x1, y1, z1, w1 = target_xyzw
    x2, y2, z2 = -float(now_xyzw[0]), -float(now_xyzw[1]), -float(now_xyzw[2])
    w2 = float(now_xyzw[3])
    w = w1 * w2 - x1 * x2 - y1 * y2 - z1 * z2
    x = w1 * x2 + x1 * w2 + y1 * z2 - z1 * y2
    y = w1 * y2 - x1 * z2 + y1 * w2 + z1 * x2
    z = w1 * z2 + x1 * y2 - y1 * x2 + z1 * w2
    if w < 0.0:
        w, x, y, z = -w, -x, -y, -z
    sin_half = math.sqrt(x * x + y * y + z * z)
    angle = 2.0 * math.atan2(sin_half, w)
    # angle / sin(angle / 2) -> 2 as the angle -> 0 (its series: 2 + angle^2 / 12).
    scale = angle / sin_half if sin_half > 1e-8 else 2.0 + angle * angle / 12.0
    return x * scale, y * scale, z * scale


class PandaModel:
    """Kinematics, IK and collision checks of one Panda in its own PyBullet client.

    Args:
        table: the support plane to avoid (None: no table).
        obstacles_world: static meshes to avoid, world frame (the object).
        finger_opening_m: each finger's opening, 0-0.04 m (fingers stay still while exploring).
        clearance_m: distance the arm keeps from the table and obstacles, [m].
    """

    def __init__(
        self,
        *,
        table: TableSpec | None = None,
        obstacles_world: Sequence[trimesh.Trimesh] = (),
        finger_opening_m: float = 0.04,
        clearance_m: float = 0.005,
    ) -> None:
        if not 0.0 <= finger_opening_m <= 0.04:
            raise ConfigError(f"finger_opening_m must be in [0, 0.04] m, got {finger_opening_m!r}")
        if not (math.isfinite(clearance_m) and clearance_m >= 0):
            raise ConfigError(f"clearance_m must be a number >= 0 m, got {clearance_m!r}")
        self.clearance_m = float(clearance_m)
        #: What builds this world again (``__setstate__``): PyBullet's bodies do not pickle.
        self._scene = (table, tuple(obstacles_world), float(finger_opening_m))
        # The link meshes the camera's renders cast, read now rather than in the first view.
        _urdf_collision_meshes()
        self._cid = int(pybullet.connect(pybullet.DIRECT))
        self._c = {"physicsClientId": self._cid}
        pybullet.setAdditionalSearchPath(pybullet_data.getDataPath(), **self._c)
        flags = pybullet.URDF_USE_SELF_COLLISION | pybullet.URDF_USE_SELF_COLLISION_EXCLUDE_PARENT
        self._robot = int(pybullet.loadURDF(_URDF, useFixedBase=True, flags=flags, **self._c))
        pybullet.setCollisionFilterPair(self._robot, self._robot, _LINK7, _HAND_LINK, 0, **self._c)
        for joint in _FINGER_JOINTS:
            pybullet.resetJointState(self._robot, joint, finger_opening_m, **self._c)
        # The fingers never move while exploring: their joint values, read once (Jacobians).
        self._finger_q = [
            float(pybullet.getJointState(self._robot, j, **self._c)[0]) for j in _FINGER_JOINTS
        ]
        self._obstacles: list[int] = []
        self._table: int | None = None
        if table is not None:
            self._table = self._add_table(table)
        for mesh in obstacles_world:
            self._obstacles.append(self._add_mesh(mesh))
        self._q = READY_Q_RAD.copy()
        self._set(self._q)
        self._mounted_cam: tuple[trimesh.Trimesh, ...] | None = None

    # -- bodies -------------------------------------------------------------------------------
    def _add_table(self, table: TableSpec) -> int:
        (x0, x1), (y0, y1) = table.x_range_m, table.y_range_m
        half = [(x1 - x0) / 2, (y1 - y0) / 2, 0.025]
        box = pybullet.createCollisionShape(pybullet.GEOM_BOX, halfExtents=half, **self._c)
        centre = [(x0 + x1) / 2, (y0 + y1) / 2, table.z_m - 0.025]
        return int(pybullet.createMultiBody(0.0, box, basePosition=centre, **self._c))

    def _add_mesh(self, mesh: trimesh.Trimesh) -> int:
        # The convex hull, not the triangle mesh: conservative, and measured on the pitcher a
        # check took 4 ms against its 16k-triangle concave mesh. A flat mesh has none (its
        # hull is a polygon: trimesh returns it degenerate where it can repair it, raises where
        # it cannot); said so, whichever trimesh does.
        vertices = np.asarray(mesh.vertices, dtype=np.float64)
        if len(vertices) < 3 or thickness_m(vertices) < FLAT_THICKNESS_M:
            raise MeshError(
                f"an obstacle mesh of {len(vertices)} vertices is flat (thinner than"
                f" {FLAT_THICKNESS_M} m): it has no convex hull to collide with"
            )
        hull = np.asarray(mesh.convex_hull.vertices, dtype=np.float64)
        shape = pybullet.createCollisionShape(pybullet.GEOM_MESH, vertices=hull.tolist(), **self._c)
        return int(pybullet.createMultiBody(0.0, shape, **self._c))

    def close(self) -> None:
        """Disconnect the PyBullet client (idempotent)."""
        if self._cid >= 0 and pybullet.isConnected(self._cid):
            pybullet.disconnect(self._cid)
        self._cid = -1

    def __del__(self) -> None:
        with contextlib.suppress(Exception):  # interpreter shutdown: pybullet may be gone
            self.close()

    def __getstate__(self) -> dict[str, Any]:
        """A pickle holds the scene and the joint angles; the copy builds its own PyBullet
        world (a new client) and stands where this one stands."""
        table, obstacles, opening = self._scene
        return {"table": table, "obstacles": obstacles, "opening": opening,
                "clearance_m": self.clearance_m, "q": self._q.copy()}  # fmt: skip

    def __setstate__(self, state: dict[str, Any]) -> None:
        self.__init__(  # type: ignore[misc]
            table=state["table"],
            obstacles_world=state["obstacles"],
            finger_opening_m=state["opening"],
            clearance_m=state["clearance_m"],
        )
        self.set_q(state["q"])

    # -- kinematics ---------------------------------------------------------------------------
    @property
    def q_rad(self) -> FloatArray:
        """(7,) the current joint angles (a copy)."""
        return self._q.copy()

    def set_q(self, q_rad: npt.ArrayLike) -> None:
        """Put the arm at ``q_rad`` (kinematically; no dynamics)."""
        q = self.check_q(q_rad)
        self._q = q
        self._set(q)

    def check_q(self, q_rad: npt.ArrayLike) -> FloatArray:
        """``q_rad`` as a (7,) float array; ConfigError when the shape is wrong or not finite."""
        q = np.asarray(q_rad, dtype=np.float64)
        if q.shape != (NUM_ARM_JOINTS,) or not np.all(np.isfinite(q)):
            raise ConfigError(f"a Panda configuration is 7 finite joint angles [rad], got {q!r}")
        return q

    def within_limits(self, q_rad: FloatArray, *, tol_rad: float = 1e-9) -> bool:
        """True when every joint is inside the real limits."""
        return bool(
            np.all(q_rad >= LOWER_LIMITS_RAD - tol_rad)
            and np.all(q_rad <= UPPER_LIMITS_RAD + tol_rad)
        )

    def _set(self, q: FloatArray) -> None:
        # One call for the seven joints: the same joint state as seven resetJointState calls
        # (positions, zero velocities; link poses compared bit for bit), 9x faster here, and
        # IK and the collision checks set the arm thousands of times a move.
        column = np.asarray(q, dtype=np.float64)[:NUM_ARM_JOINTS, None].tolist()
        pybullet.resetJointStatesMultiDof(self._robot, _ARM_JOINT_INDICES, column, **self._c)

    def _link_pose(self, link: int) -> FloatArray:
        if link < 0:
            pos, quat = pybullet.getBasePositionAndOrientation(self._robot, **self._c)
        else:
            state = pybullet.getLinkState(
                self._robot, link, computeForwardKinematics=True, **self._c
            )
            pos, quat = state[4], state[5]
        return make_pose(Rotation.from_quat(quat).as_matrix(), pos)

    def camera_pose(self, q_rad: npt.ArrayLike | None = None) -> FloatArray:
        """(4, 4) ``T_world_cam`` at ``q_rad`` (default: the current configuration)."""
        if q_rad is None:
            return self._link_pose(_HAND_LINK)
        self._set(self.check_q(q_rad))
        try:
            return self._link_pose(_HAND_LINK)
        finally:
            self._set(self._q)

    def _jacobian(self, q: FloatArray) -> FloatArray:
        """(6, 7) geometric Jacobian of the camera frame origin, world frame (set q first)."""
        full = [*q.tolist(), *self._finger_q]
        zeros = [0.0] * len(full)
        lin, ang = pybullet.calculateJacobian(
            self._robot, _HAND_LINK, [0.0, 0.0, 0.0], full, zeros, zeros, **self._c
        )
        return np.array([*lin, *ang])[:, :NUM_ARM_JOINTS]

    def _descend(
        self,
        seed: FloatArray,
        p_target: list[float],
        q_target: tuple[float, float, float, float],
        cfg: IKConfig,
    ) -> tuple[FloatArray, float, float]:
        """Damped least squares from ``seed`` to the camera at ``p_target`` [m], world frame,
        turned as the unit quaternion ``q_target`` (x, y, z, w), clipped to the joint limits.

        Written here rather than calling PyBullet's ``calculateInverseKinematics``: measured on
        the home pose, PyBullet's solver stops 6-200 mm off target (it has no joint-limit
        handling in its iterations), and SciPy's bounded ``least_squares`` took 20-130 ms a seed;
        this loop converges in 2-4 ms from a nearby seed.
        """
        q = np.clip(seed, LOWER_LIMITS_RAD, UPPER_LIMITS_RAD)
        # Rotation error weighted by 0.1 m: 1 deg counts like 1.7 mm.
        weights = np.array([1.0, 1.0, 1.0, 0.1, 0.1, 0.1])
        tol_rad = math.radians(cfg.tolerance_deg)
        err_m = err_rad = math.inf
        history: list[float] = []
        damping = cfg.damping * np.eye(NUM_ARM_JOINTS)
        polished = 0
        for _ in range(cfg.max_iterations + cfg.polish_iterations):
            self._set(q)
            state = pybullet.getLinkState(
                self._robot, _HAND_LINK, computeForwardKinematics=True, **self._c
            )
            dp = [t - float(v) for t, v in zip(p_target, state[4], strict=True)]
            dr = _rotation_error(q_target, state[5])
            err_m, err_rad = math.hypot(*dp), math.hypot(*dr)
            if err_m <= cfg.tolerance_m and err_rad <= tol_rad:
                # Converged: polish towards the exact solution, so that where the iterations
                # stop does not hang on the last bits of the arithmetic (module doc, #12).
                if max(err_m, err_rad) <= cfg.polish_tolerance or polished >= cfg.polish_iterations:
                    break
                polished += 1
            elif len(history) >= cfg.max_iterations:
                break
            else:
                history.append(err_m + 0.1 * err_rad)
                if len(history) > 8 and history[-1] > 0.99 * history[-9]:
                    break  # stuck (a joint limit or out of reach): the next seed is a better bet
            J = self._jacobian(q) * weights[:, None]
            e = np.array([*dp, *dr]) * weights
            dq = np.linalg.solve(J.T @ J + damping, J.T @ e)
            q = np.clip(q + dq, LOWER_LIMITS_RAD, UPPER_LIMITS_RAD)
        return q, err_m, math.degrees(err_rad)

    def solve_ik(
        self,
        T_world_cam_target: FloatArray,
        *,
        rng: np.random.Generator,
        seeds_rad: Sequence[FloatArray] = (),
        config: IKConfig | None = None,
        collision_free: bool = True,
    ) -> IKResult:
        """A configuration putting the camera at ``T_world_cam_target``.

        Tries ``seeds_rad`` first (for example the current configuration, so the arm moves
        little), then the ready configuration, then ``config.restarts`` random seeds; the first
        converged, collision-free (when ``collision_free``) configuration wins.
        """
        cfg = config or IKConfig()
        T_target = np.asarray(T_world_cam_target, dtype=np.float64)
        if T_target.shape != (4, 4) or not np.all(np.isfinite(T_target)):
            raise ConfigError(f"IK target must be a finite (4, 4) pose, got shape {T_target.shape}")
        t0 = time.perf_counter()
        seeds = [np.asarray(s, dtype=np.float64) for s in seeds_rad] + [READY_Q_RAD]
        seeds += [rng.uniform(LOWER_LIMITS_RAD, UPPER_LIMITS_RAD) for _ in range(cfg.restarts)]
        p_target = [float(v) for v in T_target[:3, 3]]  # position [m], quaternion x, y, z, w
        w, x, y, z = matrix_to_quat_wxyz(T_target[:3, :3])
        best = (math.inf, math.inf)
        in_collision = 0
        found: FloatArray | None = None
        tried = 0
        for seed in seeds:
            tried += 1
            q, err_m, err_deg = self._descend(seed, p_target, (x, y, z, w), cfg)
            if err_m <= cfg.tolerance_m and err_deg <= cfg.tolerance_deg:
                if collision_free and self.in_collision(q):
                    in_collision += 1
                    continue
                found, best = q, (err_m, err_deg)
                break
            if err_m + 0.1 * math.radians(err_deg) < best[0] + 0.1 * math.radians(best[1]):
                best = (err_m, err_deg)
        self._set(self._q)
        ms = (time.perf_counter() - t0) * 1e3
        return IKResult(found, best[0], best[1], tried, in_collision, ms)

    # -- collisions ---------------------------------------------------------------------------
    def in_collision(self, q_rad: FloatArray) -> bool:
        """True when the arm at ``q_rad`` touches itself, or comes closer than the clearance to
        the table or an obstacle. Leaves the model at ``q_rad``."""
        return bool(self.collisions(q_rad, first_only=True))

    def collisions(self, q_rad: FloatArray, *, first_only: bool = False) -> list[str]:
        """Names of the colliding pairs at ``q_rad`` (``"panda_link3-table"``)."""
        self._set(q_rad)
        out: list[str] = []
        pybullet.performCollisionDetection(**self._c)
        for contact in pybullet.getContactPoints(self._robot, self._robot, **self._c):
            out.append(f"{self._name(contact[3])}-{self._name(contact[4])}")
            if first_only:
                return out
        others: list[tuple[int, str]] = [(uid, "object") for uid in self._obstacles]
        if self._table is not None:
            others.append((self._table, "table"))
        for uid, label in others:
            near = pybullet.getClosestPoints(self._robot, uid, self.clearance_m, **self._c)
            for point in near:
                if label == "table" and point[3] == -1:
                    continue  # the base stands on the table
                out.append(f"{self._name(point[3])}-{label}")
                if first_only:
                    return out
        return out

    def _name(self, link: int) -> str:
        if link < 0:
            return "panda_link0"
        return str(pybullet.getJointInfo(self._robot, link, **self._c)[12].decode())

    def view_blocked(
        self, q_rad: FloatArray, look_at_world: npt.ArrayLike, *, radius_m: float = 0.08
    ) -> bool:
        """True when the arm's links at ``q_rad`` cross the camera's line of sight to
        ``look_at_world``: 9 rays (to the point and to 8 points on a circle of ``radius_m``
        about it, facing the camera) from just past the fingertips, tested against the links'
        collision shapes (PyBullet ``rayTestBatch``). The hand and fingers do not count (the
        camera looks past them by construction). Leaves the model at ``q_rad``."""
        self._set(q_rad)
        T = self._link_pose(_HAND_LINK)
        eye, target = T[:3, 3], np.asarray(look_at_world, dtype=np.float64)
        axis = target - eye
        distance = float(np.linalg.norm(axis))
        if distance <= _FINGERTIP_Z_M:
            return False
        axis /= distance
        u = perpendicular(axis)
        v = np.cross(axis, u)
        angles = np.linspace(0, 2 * math.pi, 8, endpoint=False)
        ends = [target] + [target + radius_m * (math.cos(a) * u + math.sin(a) * v) for a in angles]
        starts = [eye + _FINGERTIP_Z_M * (e - eye) / np.linalg.norm(e - eye) for e in ends]
        hits = pybullet.rayTestBatch(
            [list(map(float, p)) for p in starts], [list(map(float, e)) for e in ends], **self._c
        )
        return any(h[0] == self._robot and h[1] not in _HAND_LINKS for h in hits)

    # -- rendering ----------------------------------------------------------------------------
    def body_meshes_world(
        self, *, whole_arm: bool = False, mounted: bool = True
    ) -> list[trimesh.Trimesh]:
        """Collision meshes of the links a hand-mounted camera can see, at the current pose
        (``whole_arm``: every link, the hand included, for pictures; ``mounted=False``: without
        the links ``mounted_meshes_cam`` gives in the camera's frame)."""
        self._set(self._q)
        meshes = []
        links = _ALL_LINKS if whole_arm else _RENDER_LINKS
        for link, mesh in _urdf_collision_meshes().items():
            if link not in links or (not mounted and link in _MOUNTED_LINKS):
                continue
            T = self._link_pose(link)
            vertices = mesh.vertices @ T[:3, :3].T + T[:3, 3]
            meshes.append(_moved(mesh, vertices))
        return meshes

    def mounted_meshes_cam(self) -> tuple[trimesh.Trimesh, ...]:
        """Collision meshes of the render links rigid in the camera's frame (the open fingers,
        which stay still while exploring), in that frame: the same at every arm pose, so a
        camera can cast them once. Computed once per model."""
        if self._mounted_cam is None:
            T_cam_world = invert_pose(self._link_pose(_HAND_LINK))
            meshes = []
            for link in _MOUNTED_LINKS:
                T = T_cam_world @ self._link_pose(link)
                mesh = _urdf_collision_meshes()[link]
                vertices = mesh.vertices @ T[:3, :3].T + T[:3, 3]
                meshes.append(_moved(mesh, vertices))
            self._mounted_cam = tuple(meshes)
        return self._mounted_cam

    def info(self) -> dict[str, Any]:
        """Static facts for the episode record."""
        return {
            "urdf": _URDF,
            "camera_link": "panda_hand",
            "T_hand_cam": "identity",
            "clearance_m": self.clearance_m,
        }
