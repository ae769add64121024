"""The lift test of a grasp (after the episode): a free-floating Panda hand closes on the true
object, lifts it and holds it.
"""

from __future__ import annotations

import time
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import numpy.typing as npt
import pybullet_data

from .._errors import ConfigError
from .._pybullet import pybullet
from .._validate import is_number, require_float_fields
from ..geometry import invert_pose, make_pose, quantise_pose, transform_points
from ..grasp.base import Grasp
from ..grasp.gripper import GripperSpec
from ..sim.collision_shape import DEFAULT_SHAPE, check_shape
from ..sim.masses import known_mass_kg
from ..sim.objects import PlacedObject
from ..sim.physics import (
    PhysicsConfig,
    PhysicsWorld,
    object_collision_shape,
    pb_quat,
    physics_world,
    with_shape,
)

FloatArray = npt.NDArray[np.float64]


#: Stiffness [N/m] and damping [N s/m] of the finger coupling (see ``_Gripper.step``).
_MIMIC_N_M, _MIMIC_N_S_M = 1000.0, 10.0


@dataclass(frozen=True)
class LiftConfig:
    """The lift test (:func:`lift_test`), [m], [s], [N].

    Contact: pad mu 1 (panda.urdf) x the object's 0.5 = 0.5, the geometric check's mu (about
    that of hard plastic or rubber-coated fingertips on cardboard, painted metal and plastic).
    Squeeze: each finger pushes with up to ``finger_force_n`` = 30 N. Two fingers carry
    2 x 0.5 x 30 N = 30 N of friction, twice what the heaviest YCB object needs at the shake's
    peak (the 1.131 kg bleach bottle: 1.131 x (9.81 + 3.2) = 14.7 N), so a grasp fails by torque
    (held off its centre of mass), by its seat or by where the fingers meet the object, not by
    weight; it is within the Franka Hand's rated 70 N continuous force. Not 70 N: at 70 N and
    PyBullet's 240 Hz step the contact solver throws light objects out of the grip
    (``benchmarks/lift_force.py``, 16 grasps of the default detector: the 68 g apple, 29 g
    lemon and 49 g pear dropped or slipped in 6 that all held with a 960 Hz step and at 30 N
    and 240 Hz; 30 N at 240 Hz agreed with the 960 Hz step in all 16).
    Mass: YCB's published one where it exists (:mod:`viewgrasp.sim.masses`), else the hull
    estimate of ``physics``. Light objects: PyBullet's contact solver squeezes an object of a
    few grams out of the 30 N grip (the 5.2 g dice and the 6.2 g sponge slip or are missed on
    grasps that lift them as soon as they weigh 30-50 g; at 960 Hz the dice still slips;
    ``benchmarks/light_lift.py``): an object whose published mass is less than ``min_mass_kg``
    (50 g, the floor of the hull estimate, ``physics.min_mass_kg``) is lifted as if it weighed
    that, a harder test of the same grasp (more weight and gravity torque for the pads to hold;
    README, "Light objects in the lift"). 0 keeps the published mass, as before 2026-12-24.
    Disturbance: after the hold the hand shakes: along world x, then y, then z it moves
    ``shake_distance_m`` out and back in ``shake_period_s`` (a raised cosine: peak acceleration
    ``shake_distance_m / 2 * (2 pi / shake_period_s)^2`` = 3.2 m/s^2, 0.32 g, by default; the
    Panda's Cartesian limit is 13 m/s^2), then holds ``settle_after_shake_s``. The object must
    still be up and between the fingers after it.
    Hand pose: the grasp pose the hand is sent to is taken on a ``hand_pose_step_m`` /
    ``hand_pose_step_rad`` grid (0.1 mm / 0.1 mrad, the Panda's repeatability; 0: off), so that
    the last bits of the detector's arithmetic, which follow the CPU's BLAS kernel, do not reach
    the contact dynamics (#12)."""

    physics: PhysicsConfig = field(default_factory=PhysicsConfig)
    gripper: GripperSpec = field(default_factory=GripperSpec)
    pregrasp_distance_m: float = 0.10  # back along the approach axis (hand -z)
    approach_time_s: float = 0.5
    settle_time_s: float = 0.1  # the object alone on the table before the hand moves
    finger_force_n: float = 30.0
    close_speed_m_s: float = 0.1  # each finger
    max_close_time_s: float = 1.0  # or until both fingers are still for 0.05 s
    lift_height_m: float = 0.10  # along world +z
    lift_time_s: float = 0.5
    hold_time_s: float = 1.0
    min_rise_m: float = 0.08  # of the object's centre of mass
    hand_max_force_n: float = 100.0  # of the constraint that moves the hand
    finger_friction: float = 1.0
    finger_spinning_friction_m: float = 0.01  # pad patch, [m] (panda.urdf: 0.1)
    start_clearance_m: float = 0.001  # least pre-grasp distance to the object and the table
    reach_tolerance_m: float = 0.005  # largest hand position error after the approach
    push_tolerance_m: float = 0.02  # an object moved more than this before the lift was pushed
    use_published_mass: bool = True
    # Lighter objects lifted as if they weighed this (0: off); the hull estimate's own floor.
    min_mass_kg: float = PhysicsConfig.min_mass_kg
    shake_distance_m: float = 0.04  # 0 turns the shake off
    shake_period_s: float = 0.5
    settle_after_shake_s: float = 0.25
    hand_pose_step_m: float = 1e-4
    hand_pose_step_rad: float = 1e-4

    def __post_init__(self) -> None:
        positive = ("approach_time_s", "finger_force_n", "close_speed_m_s", "max_close_time_s")
        extra = ("lift_time_s", "hand_max_force_n", "reach_tolerance_m", "shake_period_s")
        require_float_fields(self, (*positive, *extra))
        if not (is_number(self.min_mass_kg) and 0 <= self.min_mass_kg <= 1.0):
            raise ConfigError(
                f"LiftConfig.min_mass_kg is in [0, 1] kg (0: off), got {self.min_mass_kg!r}"
            )
        for name in ("hand_pose_step_m", "hand_pose_step_rad"):
            value = getattr(self, name)
            if not (is_number(value) and 0 <= value <= 1e-2):
                raise ConfigError(f"LiftConfig.{name} is in [0, 0.01] (0: off), got {value!r}")

    @property
    def shake_peak_acceleration_m_s2(self) -> float:
        """Largest acceleration of the shake, [m/s^2]."""
        return self.shake_distance_m / 2.0 * (2.0 * np.pi / self.shake_period_s) ** 2


@dataclass(frozen=True)
class LiftResult:
    """The outcome of :func:`lift_test`: ``reason`` ``"lifted"``, ``"gripper_starts_in_collision"``,
    ``"approach_blocked"`` (hand stopped short), ``"pushed_away"``, ``"missed"`` (not both fingers
    on it), ``"slipped"`` (not up after the hold), ``"dropped_in_shake"`` (up after the hold, not
    after the shake) or ``"shape_failed"``; [m], [s]; ``seed`` as passed (nothing random).
    ``object_rise_m`` is measured at the end (after the shake); ``mass_kg`` is the mass
    simulated (the published one, or ``LiftConfig.min_mass_kg`` when that is more; None: the
    hull estimate)."""

    lifted: bool
    reason: str
    detail: str
    object_rise_m: float
    finger_gap_m: float
    sim_time_s: float
    wall_time_s: float
    seed: int
    mass_kg: float | None = None

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready fields."""
        return asdict(self)


class _Gripper:
    """A free-floating Panda hand (pybullet_data's ``franka_panda`` collision meshes, masses),
    moved by a fixed constraint; fingers: links 0 (+y) and 1 (-y), q = a pad's distance to y=0."""

    def __init__(
        self, sim: PhysicsWorld, cfg: LiftConfig, T_world_hand: FloatArray, q_m: float
    ) -> None:
        self.sim, self.cfg, c = sim, cfg, sim.c
        # The hand's orientation, as PyBullet's quaternion, by the bytes of its rotation matrix:
        # the moves keep one orientation, and converting it at every step (scipy's Rotation)
        # took 40 % of a lift (cProfile, 2026-12-24); the same matrix gives the same bits.
        self._quats: dict[bytes, tuple[float, float, float, float]] = {}
        root = Path(pybullet_data.getDataPath()) / "franka_panda/meshes/collision"
        mesh = {"shapeType": pybullet.GEOM_MESH, **c}
        hand = pybullet.createCollisionShape(fileName=str(root / "hand.obj"), **mesh)
        turn = {"collisionFrameOrientation": (0.0, 0.0, 1.0, 0.0)}  # right finger: 180 deg
        name = str(root / "finger.obj")
        fingers = [pybullet.createCollisionShape(fileName=name, **mesh, **e) for e in ({}, turn)]
        p, q = T_world_hand[:3, 3].tolist(), pb_quat(T_world_hand[:3, :3])
        zero, one, axes = [0.0, 0.0, 0.0], [0.0, 0.0, 0.0, 1.0], [[0, 1, 0], [0, -1, 0]]
        links = {"linkMasses": [0.1, 0.1], "linkCollisionShapeIndices": fingers}
        links |= {"linkVisualShapeIndices": [-1, -1], "linkParentIndices": [0, 0]}
        links |= {"linkOrientations": [one] * 2, "linkInertialFrameOrientations": [one] * 2}
        links |= {"linkPositions": [[0.0, 0.0, cfg.gripper.finger_base_z_m]] * 2}
        links |= {"linkInertialFramePositions": [zero] * 2, "linkJointAxis": axes}
        links |= {"linkJointTypes": [pybullet.JOINT_PRISMATIC] * 2}
        self.uid = pybullet.createMultiBody(0.81, hand, -1, p, q, **links, **c)
        pads = {"lateralFriction": cfg.finger_friction, **c}
        pads |= {"spinningFriction": cfg.finger_spinning_friction_m}
        for link in (-1, 0, 1):
            # Two calls: PyBullet 3.2.7 writes a link's friction to the base (link -1) when
            # collisionMargin comes in the same call (measured with getDynamicsInfo), so the
            # fingers kept Bullet's default mu 0.5 whatever finger_friction said.
            pybullet.changeDynamics(self.uid, link, **pads)
            pybullet.changeDynamics(
                self.uid, link, collisionMargin=cfg.physics.collision_margin_m, **c
            )
        for link in (0, 1):
            pybullet.changeDynamics(self.uid, link, localInertiaDiagonal=[1e-5] * 3, **c)
            pybullet.resetJointState(self.uid, link, q_m, **c)
        fixed = (-1, -1, -1, pybullet.JOINT_FIXED, zero, zero, p)
        self.constraint = pybullet.createConstraint(self.uid, *fixed, childFrameOrientation=q, **c)
        self.move_to(T_world_hand)
        self.drive(q_m)

    def move_to(self, T_world_hand: FloatArray) -> None:
        """Pull the hand towards this pose (it follows within a few steps)."""
        R = np.ascontiguousarray(T_world_hand[:3, :3], dtype=np.float64)
        key = R.tobytes()
        if key not in self._quats:
            self._quats[key] = pb_quat(R)
        pose = {"jointChildPivot": T_world_hand[:3, 3].tolist()}
        pose["jointChildFrameOrientation"] = self._quats[key]
        force = self.cfg.hand_max_force_n
        pybullet.changeConstraint(self.constraint, **pose, maxForce=force, **self.sim.c)

    def drive(self, q_m: float) -> None:
        """Both fingers towards ``q_m`` (a position, so that an empty grip stops at 0)."""
        cfg, mode = self.cfg, pybullet.POSITION_CONTROL
        motor = {"force": cfg.finger_force_n, "maxVelocity": cfg.close_speed_m_s, **self.sim.c}
        for link in (0, 1):
            pybullet.setJointMotorControl2(self.uid, link, mode, targetPosition=q_m, **motor)

    def joints(self) -> tuple[FloatArray, FloatArray]:  # (2,) finger positions, velocities
        states = pybullet.getJointStates(self.uid, [0, 1], **self.sim.c)
        return np.array([s[0] for s in states]), np.array([s[1] for s in states])

    def touching(self, other: int) -> bool:  # both fingers
        return all(pybullet.getContactPoints(self.uid, other, k, -1, **self.sim.c) for k in (0, 1))

    def step(self) -> None:
        """One step with the fingers coupled (the Panda's share one drive; PyBullet ignores
        ``<mimic>``): free, a squeezed object drifted 1.5 cm/s and a ``JOINT_GEAR`` gave way
        (measured), so a damped spring on (q_left - q_right) / 2 pushes both to the middle."""
        (q0, q1), (v0, v1) = self.joints()
        push = _MIMIC_N_M * (q0 - q1) / 2.0 + _MIMIC_N_S_M * (v0 - v1) / 2.0
        force, frame = (-push * self.sim.pose(self.uid)[:3, 1]).tolist(), pybullet.WORLD_FRAME
        for link in (0, 1):
            at = pybullet.getLinkState(self.uid, link, **self.sim.c)[0]
            pybullet.applyExternalForce(self.uid, link, force, at, frame, **self.sim.c)
        pybullet.stepSimulation(**self.sim.c)


def lift_config_for(physics_shape: str) -> LiftConfig | None:
    """The lift's settings with the collision shape ``physics_shape`` (``EpisodeConfig``'s);
    None for the default shape: the lift's defaults."""
    if check_shape(physics_shape) == DEFAULT_SHAPE:
        return None
    return LiftConfig(physics=with_shape(PhysicsConfig(), physics_shape))


def lift_test(
    placed_rest: PlacedObject, grasp: Grasp, *, seed: int, config: LiftConfig | None = None
) -> LiftResult:
    """Lift the object at ``placed_rest.T_world_obj`` with a free-floating Panda gripper: fingers
    open to ``grasp.opening_m``, the hand starts ``pregrasp_distance_m`` back along its approach
    (hand -z) from ``grasp.T_world_hand`` (over if in contact), moves in, closes until still,
    rises ``lift_height_m`` along world +z, holds, and shakes (see :class:`LiftConfig`).
    Lifted: the hand reached the grasp pose and, after the shake, the centre of mass is
    ``min_rise_m`` up and both fingers touch it or its centre is between them.
    """
    start, cfg = time.perf_counter(), config or LiftConfig()
    dt = cfg.physics.timestep_s
    mass = known_mass_kg(placed_rest.spec) if cfg.use_published_mass else None
    if mass is not None and mass < cfg.min_mass_kg:
        mass = cfg.min_mass_kg  # the solver throws lighter objects out of the grip

    def result(reason: str, detail: str, rise: float = 0, gap: float = 0, n: int = 0) -> LiftResult:
        wall, t = time.perf_counter() - start, n * dt
        return LiftResult(
            reason == "lifted", reason, detail, float(rise), float(gap), t, wall, seed, mass
        )

    shape = object_collision_shape(placed_rest, cfg.physics)
    if isinstance(shape, str):
        return result("shape_failed", shape)
    T_hand = np.array(grasp.T_world_hand, dtype=np.float64)
    if cfg.hand_pose_step_m > 0 and cfg.hand_pose_step_rad > 0:
        T_hand = quantise_pose(T_hand, step_m=cfg.hand_pose_step_m, step_rad=cfg.hand_pose_step_rad)
    R_hand, p_hand = T_hand[:3, :3], T_hand[:3, 3]
    p_pre = p_hand - cfg.pregrasp_distance_m * R_hand[:, 2]
    times = (cfg.settle_time_s, cfg.approach_time_s, cfg.max_close_time_s, cfg.lift_time_s)
    n_settle, n_approach, n_close, n_lift = (max(1, round(t / dt)) for t in times)
    n_hold, n_still = round(cfg.hold_time_s / dt), max(1, round(0.05 / dt))
    n_period, n_after = max(1, round(cfg.shake_period_s / dt)), round(cfg.settle_after_shake_s / dt)
    with physics_world(cfg.physics) as sim:
        T_obj = np.array(placed_rest.T_world_obj, dtype=np.float64)
        obj, _ = sim.add_object(shape, T_obj, mass_kg=mass)
        opening = min(grasp.opening_m, cfg.gripper.max_opening_m)
        grip = _Gripper(sim, cfg, make_pose(R_hand, p_pre), opening / 2.0)
        for other, name in ((obj, "object"), (sim.table, "table")):
            reach = cfg.start_clearance_m + 0.01
            points = pybullet.getClosestPoints(grip.uid, other, reach, **sim.c)
            gap = min((float(p[8]) for p in points), default=reach)
            if gap < cfg.start_clearance_m:
                detail = f"at the pre-grasp pose the gripper is {gap * 1e3:.1f} mm from the {name}"
                return result("gripper_starts_in_collision", detail)
        for _ in range(n_settle):
            grip.step()
        com0 = sim.pose(obj)[:3, 3]
        for i in range(1, n_approach + 1):
            grip.move_to(make_pose(R_hand, p_pre + i / n_approach * (p_hand - p_pre)))
            grip.step()
        for _ in range(n_still):  # the hand lags its moving target by a few mm: let it arrive
            grip.step()
        # Blocked or not is decided before the fingers close: once they grip, the hand's
        # constraint can drag the object along to the target and hide a palm on its top.
        reach_error = float(np.linalg.norm(sim.pose(grip.uid)[:3, 3] - p_hand))
        grip.drive(0.0)
        still = i = 0
        while i < n_close and still < n_still:
            grip.step()
            i += 1
            q, qd = grip.joints()
            still = still + 1 if np.all(np.abs(qd) < 1e-3) or np.all(q < 1e-4) else 0
        n = n_settle + n_approach + n_still + i + n_lift + n_hold
        held = grip.touching(obj)
        pushed = float(np.linalg.norm((sim.pose(obj)[:3, 3] - com0)[:2]))
        p_up = p_hand + np.array([0.0, 0.0, cfg.lift_height_m])
        for i in range(1, n_lift + n_hold + 1):
            grip.move_to(make_pose(R_hand, p_hand + min(i / n_lift, 1.0) * (p_up - p_hand)))
            grip.step()
        rise_hold, up_hold = _still_held(sim, grip, obj, cfg, com0)
        if cfg.shake_distance_m > 0 and up_hold:
            n += 3 * n_period + n_after
            for axis in np.eye(3):
                for i in range(1, n_period + 1):
                    out = (1.0 - np.cos(2.0 * np.pi * i / n_period)) / 2.0 * cfg.shake_distance_m
                    grip.move_to(make_pose(R_hand, p_up + out * axis))
                    grip.step()
            for _ in range(n_after):
                grip.step()
        rise, up = _still_held(sim, grip, obj, cfg, com0)
        gap_end = float(grip.joints()[0].sum())
    detail = f"rise {rise * 1e3:.1f} mm (before the shake {rise_hold * 1e3:.1f} mm), finger gap"
    detail += f" {gap_end * 1e3:.1f} mm, object pushed {pushed * 1e3:.1f} mm, hand"
    detail += f" {reach_error * 1e3:.1f} mm off after the approach"
    if reach_error > cfg.reach_tolerance_m:
        reason = "approach_blocked"
    elif up:
        reason = "lifted"
    elif up_hold:
        reason = "dropped_in_shake"
    elif not held:
        reason = "pushed_away" if pushed > cfg.push_tolerance_m else "missed"
    else:
        reason = "slipped"
    return result(reason, detail, rise, gap_end, n)


def _still_held(
    sim: PhysicsWorld, grip: _Gripper, obj: int, cfg: LiftConfig, com0: FloatArray
) -> tuple[float, bool]:
    """The rise of the object's centre of mass [m], and whether it is up (``min_rise_m``) and
    held: both fingers touch it or its centre of mass is between the pads."""
    q, _ = grip.joints()
    com = sim.pose(obj)[:3, 3]
    p = transform_points(invert_pose(sim.pose(grip.uid)), com)[0]
    g = cfg.gripper
    in_gap = -q[1] <= p[1] <= q[0] and abs(p[0]) <= g.finger_width_m / 2.0
    in_gap = in_gap and g.finger_base_z_m <= p[2] <= g.finger_base_z_m + g.finger_length_m
    rise = float(com[2] - com0[2])
    return rise, rise >= cfg.min_rise_m and (grip.touching(obj) or bool(in_gap))
