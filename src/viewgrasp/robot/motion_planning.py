"""Collision-free joint-space paths for the Panda (OMPL), their dense re-check and their timing.

A move first tries the straight joint-space segment, checked densely; when that is blocked,
OMPL plans (RRTConnect by default) within the report's MoveIt budget: 10 s a planning attempt,
3 attempts. The straight segment first is what pybullet-planning's ``plan_joint_motion`` does;
in this uncluttered scene it is the answer to most moves, it is deterministic and it takes a few
milliseconds. OMPL's sampling is seeded per query, from the query itself (the camera's start and
goal positions on a ``SEED_GRID_M`` grid), so a planned path is the same in every run and every
process, whatever was planned before it. Every path, planned or straight, is re-checked at
``recheck_step_rad`` before it is executed; executed means the arm is set kinematically along
it. Execution time follows the Panda's velocity and acceleration limits (trapezoidal profile,
joints synchronised, stopping at each waypoint: an upper bound on what a time-optimal
parameterisation would take).
"""

from __future__ import annotations

import itertools
import math
import time
import zlib
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Final, Literal

import numpy as np
import numpy.typing as npt

from .._errors import ConfigError
from .._validate import require
from .panda_model import (
    LOWER_LIMITS_RAD,
    MAX_ACCELERATION_RAD_S2,
    MAX_VELOCITY_RAD_S,
    NUM_ARM_JOINTS,
    UPPER_LIMITS_RAD,
    PandaModel,
)

FloatArray = npt.NDArray[np.float64]
#: OMPL geometric planners that can be chosen by name.
OMPL_PLANNERS: Final = ("RRTConnect", "RRT", "RRTstar", "BITstar", "PRM")
#: OMPL's seed comes from the camera's start and goal positions rounded to this grid [m].
SEED_GRID_M: Final = 1e-3
PlanStatus = Literal[
    "ok", "start_in_collision", "goal_in_collision", "timeout", "path_in_collision"
]


@dataclass(frozen=True)
class MotionPlanningConfig:
    """Joint-space planning settings.

    Attributes:
        planner: OMPL geometric planner (``OMPL_PLANNERS``).
        planning_time_s: time allowed for one planning attempt (MoveIt's default in the
            report: 10 s), [s].
        attempts: planning attempts before giving up (report: 3).
        checking_resolution: OMPL's motion-validation step as a fraction of the state space's
            extent (0.002 of the Panda's ~13 rad: 0.026 rad).
        recheck_step_rad: largest joint step of the dense re-check before executing, [rad]
            (0.005 rad moves the hand by at most ~5 mm).
        simplify: shorten an OMPL path (vertex reduction and shortcuts) before re-checking it.
        try_direct: try the straight joint-space segment before planning.
    """

    planner: str = "RRTConnect"
    planning_time_s: float = 10.0
    attempts: int = 3
    checking_resolution: float = 0.002
    recheck_step_rad: float = 0.005
    simplify: bool = True
    try_direct: bool = True

    def __post_init__(self) -> None:
        require(
            self,
            positive=("planning_time_s", "checking_resolution", "recheck_step_rad"),
            integers=(("attempts", 1),),
        )
        if self.planner not in OMPL_PLANNERS:
            raise ConfigError(
                f"unknown OMPL planner '{self.planner}'; valid: {', '.join(OMPL_PLANNERS)}"
            )
        if self.checking_resolution >= 0.5:
            raise ConfigError(
                f"checking_resolution is a fraction of the space extent, < 0.5, got"
                f" {self.checking_resolution}"
            )


@dataclass(frozen=True)
class PlanResult:
    """A joint-space path, or why there is none.

    Attributes:
        status: ``ok`` or the failure.
        path_rad: (N, 7) waypoints from start to goal (empty unless ok).
        method: ``direct`` (the straight segment), the OMPL planner's name, or ``none``.
        attempts: OMPL attempts made (0 when the straight segment was free).
        planning_s: wall time spent, re-check included, [s].
        detail: what collided or timed out.
    """

    status: PlanStatus
    path_rad: FloatArray = field(default_factory=lambda: np.zeros((0, NUM_ARM_JOINTS)))
    method: str = "none"
    attempts: int = 0
    planning_s: float = 0.0
    detail: str = ""

    @property
    def ok(self) -> bool:
        return self.status == "ok"


def densify(path_rad: FloatArray, step_rad: float) -> FloatArray:
    """(M, 7) the path with waypoints inserted so no joint moves more than ``step_rad``."""
    path = np.asarray(path_rad, dtype=np.float64)
    if len(path) < 2:
        return path.copy()
    out = [path[:1]]
    for a, b in itertools.pairwise(path):
        n = max(1, math.ceil(float(np.max(np.abs(b - a))) / step_rad))
        out.append(a + (b - a) * (np.arange(1, n + 1)[:, None] / n))
    return np.vstack(out)


def first_collision(model: PandaModel, path_rad: FloatArray, step_rad: float) -> int | None:
    """Index into ``densify(path_rad, step_rad)`` of the first configuration in collision or
    outside the joint limits, or None when the whole path is free."""
    for i, q in enumerate(densify(path_rad, step_rad)):
        if not model.within_limits(q) or model.in_collision(q):
            return i
    return None


def joint_path_length_rad(path_rad: FloatArray) -> float:
    """Sum over segments of the Euclidean joint-space distance, [rad]."""
    path = np.asarray(path_rad, dtype=np.float64)
    return float(np.sum(np.linalg.norm(np.diff(path, axis=0), axis=1))) if len(path) > 1 else 0.0


def _trapezoid_s(distance: FloatArray, v_max: FloatArray, a_max: FloatArray) -> FloatArray:
    """Rest-to-rest time over ``distance`` with velocity and acceleration limits, [s]."""
    d = np.abs(distance)
    t_ramp = v_max / a_max
    d_ramp = v_max * t_ramp  # distance of accelerating to v_max and back
    return np.where(d >= d_ramp, d / v_max + t_ramp, 2.0 * np.sqrt(d / a_max))


def execution_time_s(path_rad: FloatArray) -> float:
    """Time to run the path at the Panda's limits, stopping at each waypoint, [s]."""
    path = np.asarray(path_rad, dtype=np.float64)
    total = 0.0
    for a, b in itertools.pairwise(path):
        total += float(np.max(_trapezoid_s(b - a, MAX_VELOCITY_RAD_S, MAX_ACCELERATION_RAD_S2)))
    return total


def _validity_checker(model: PandaModel, counter: list[int]) -> Callable[[object], bool]:
    """OMPL's state validity callback. A closure over the model, not a bound method of the
    planner: OMPL keeps the callback in C++, where Python's garbage collector cannot see a
    planner -> setup -> callback -> planner cycle, so it would never be freed (and nanobind
    reports it as leaked at exit)."""

    def valid(state: object) -> bool:
        counter[0] += 1
        q = np.array([state[i] for i in range(NUM_ARM_JOINTS)], dtype=np.float64)  # type: ignore[index]
        return not model.in_collision(q)

    return valid


class JointPlanner:
    """Plans for one ``PandaModel`` (its table and obstacles) with OMPL."""

    def __init__(self, model: PandaModel, config: MotionPlanningConfig | None = None) -> None:
        from ompl import base as ob
        from ompl import geometric as og
        from ompl import util as ou

        ou.setLogLevel(ou.LOG_WARN)
        self.model = model
        self.config = config or MotionPlanningConfig()
        self._ob, self._og = ob, og
        self._space = ob.RealVectorStateSpace(NUM_ARM_JOINTS)
        bounds = ob.RealVectorBounds(NUM_ARM_JOINTS)
        for i in range(NUM_ARM_JOINTS):
            bounds.setLow(i, float(LOWER_LIMITS_RAD[i]))
            bounds.setHigh(i, float(UPPER_LIMITS_RAD[i]))
        self._space.setBounds(bounds)
        self._setup = og.SimpleSetup(self._space)
        self._checks = [0]
        self._setup.setStateValidityChecker(_validity_checker(model, self._checks))
        self._si = self._setup.getSpaceInformation()
        self._si.setStateValidityCheckingResolution(self.config.checking_resolution)
        # The first setup runs the state space's sanity checks, which draw samples (and so
        # seeds); done here, every query after sees the same seed sequence.
        self._si.setup()
        self._ou = ou

    @property
    def checks(self) -> int:
        """State validity checks OMPL has asked for so far."""
        return self._checks[0]

    def _state(self, q: FloatArray) -> object:
        state = self._space.allocState()
        for i in range(NUM_ARM_JOINTS):
            state[i] = float(q[i])
        return state

    def plan(
        self, q_start_rad: FloatArray, q_goal_rad: FloatArray, *, budget_s: float | None = None
    ) -> PlanResult:
        """A re-checked collision-free path from start to goal, within ``budget_s`` (default:
        ``attempts`` x ``planning_time_s``). Never raises for an infeasible query."""
        cfg = self.config
        t0 = time.perf_counter()
        budget = cfg.attempts * cfg.planning_time_s if budget_s is None else budget_s
        q0 = self.model.check_q(q_start_rad)
        q1 = self.model.check_q(q_goal_rad)

        def done(status: PlanStatus, **kw: object) -> PlanResult:
            self.model.set_q(self.model.q_rad)  # leave the model where it stands
            return PlanResult(status, planning_s=time.perf_counter() - t0, **kw)  # type: ignore[arg-type]

        for label, q in (("start", q0), ("goal", q1)):
            if not self.model.within_limits(q) or self.model.in_collision(q):
                what = ", ".join(self.model.collisions(q)) or "outside the joint limits"
                return done(f"{label}_in_collision", detail=what)  # type: ignore[arg-type]
        direct = np.vstack([q0, q1])
        if cfg.try_direct and first_collision(self.model, direct, cfg.recheck_step_rad) is None:
            return done("ok", path_rad=direct, method="direct")
        attempts = 0
        detail = ""
        while attempts < cfg.attempts:
            remaining = budget - (time.perf_counter() - t0)
            if remaining <= 0.0:
                break
            attempts += 1
            path = self._ompl(q0, q1, min(cfg.planning_time_s, remaining), attempts)
            if path is None:
                detail = f"{cfg.planner} found no path in attempt {attempts}"
                continue
            bad = first_collision(self.model, path, cfg.recheck_step_rad)
            if bad is None:
                return done("ok", path_rad=path, method=cfg.planner, attempts=attempts)
            detail = f"the planned path collides at re-check waypoint {bad}"
        status: PlanStatus = "path_in_collision" if detail.startswith("the planned") else "timeout"
        detail = detail or "no planning time left"
        return done(status, method=cfg.planner, attempts=attempts, detail=detail)

    def _reseed(self, q0: FloatArray, q1: FloatArray, attempt: int) -> None:
        """Seed OMPL from the query, and give it a new planner (a planner may hold its own RNG).

        OMPL has one process-wide generator of seeds, which each new RNG (a sampler's, a path
        simplifier's) draws from; reseeding it logs an error once RNGs exist, which is silenced
        here: reseeding is the point, and each RNG this query uses is created after it."""
        ou = self._ou
        # The query as where the camera goes, on a 1 mm grid: start and goal computed on
        # another machine differ in their last bits (IK through other BLAS kernels), and the
        # seven joints also by drift along the arm's redundant (null-space) direction, which
        # leaves the camera where it is; a seed from the joint angles' bits gave another path
        # there (12 of the report grid's 100 episodes under a non-FMA OpenBLAS).
        ends = [self.model.camera_pose(q)[:3, 3] for q in (q0, q1)]
        cells = np.round(np.concatenate(ends) / SEED_GRID_M).astype(np.int64)
        seed = zlib.crc32(np.r_[cells, attempt].astype(np.int64).tobytes()) or 1
        level = ou.getLogLevel()
        ou.setLogLevel(ou.LOG_NONE)
        ou.RNG.setSeed(seed)
        ou.setLogLevel(level)
        self._setup.setPlanner(getattr(self._og, self.config.planner)(self._si))

    def _ompl(
        self, q0: FloatArray, q1: FloatArray, time_s: float, attempt: int
    ) -> FloatArray | None:
        setup = self._setup
        setup.clear()
        self._reseed(q0, q1, attempt)
        setup.setStartAndGoalStates(self._state(q0), self._state(q1))
        solved = setup.solve(time_s)
        if not solved or not setup.haveExactSolutionPath():
            return None
        path = setup.getSolutionPath()
        if self.config.simplify:
            simplifier = self._og.PathSimplifier(self._si)
            simplifier.reduceVertices(path)
            simplifier.partialShortcutPath(path)
        states = [path.getState(i) for i in range(path.getStateCount())]
        return np.array([[s[j] for j in range(NUM_ARM_JOINTS)] for s in states], dtype=np.float64)
