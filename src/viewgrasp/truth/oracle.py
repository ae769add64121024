"""A lower bound on views: the fewest views after which the default detector's stop holds.

Not a planner: it is allowed to know the true object. For one object, pose and seed it settles
the object as an episode does, takes the home view with the arm, and then searches sequences
of views from a fixed candidate set for the shortest one after which the explorer's stop
decision (the default detector's first grasp, as in an episode) **holds**: verified on the true
mesh and lifted (the referee, :mod:`~viewgrasp.truth.geometric` and :mod:`~viewgrasp.truth.lift`).

- **Candidates**: ``azimuths`` views on the view sphere (``radius_m``) at ``polar_deg`` from the
  vertical, about the centre of the home view's fused bounding box, as the information-gain
  planners place theirs (8 at 30 deg: the MER lab's breadth-first search also used 8
  directions). Each is reached by the arm from the home pose; an unreachable one is dropped and
  a fallback view the arm takes instead is used as it lands.
- **Search**: exhaustive to depth two (every candidate, then every ordered pair), greedy beyond
  (the sequence with the most fused points so far grows by the candidate that holds, or else by
  the one that adds most points), up to ``max_views``. A sequence whose stop grasp fails the
  referee ends there: the explorer would have stopped on it.
- **Frames** are rendered once per candidate, with the arm in the pose that reached it from
  home, and replayed into a fresh explorer per sequence. An episode reaches a view along its
  own path, so its arm pose (and so its occlusion) can differ slightly: the bound is exact for
  this candidate set and these frames, not for every path.
- **Last resort**: the replayed explorer has no view limit and its planner never runs out, so a
  detector's last resort (``grasp.base.LastResort``, asked only when an exploration would end
  without a grasp) is never asked; an episode that held on it lowers the bound as a witness.

``views`` is None when no sequence held (the home view stopped on a grasp that failed, or no
sequence within ``max_views`` held). Benchmarks add the planners' own paths as witnesses (an
episode that held in fewer views lowers the bound for its pose), so the bound is never above
any planner on the same episodes. Given the witnesses first, the search needs to look only for
sequences shorter than the best of them (``max_views`` = its views - 1: branch and bound); the
least of the two is then the same as after the full search, because the search tries sequences
in order of length and a shorter one it finds is found the same way under the cap.
"""

from __future__ import annotations

import copy
import time
from dataclasses import asdict, dataclass, field
from typing import Any

import numpy as np

from .._validate import require
from ..explorer import Explorer
from ..geometry import look_at
from ..grasp.base import Grasp
from ..grasp.registry import DEFAULT_DETECTOR, check_detector_name, make_detector
from ..planners.base import sphere_direction
from ..robot import HOME_POSITION_WORLD, CameraMotion, MotionResult, make_motion
from ..sensor import DepthNoise
from ..sim.depth_camera import D435_DEPTH_UNIT_M, DepthCamera
from ..sim.objects import PlacedObject
from ..sim.raycast import RenderScene
from ..workspace import OBJECT_XY_WORLD
from .feasibility import _Collect, _Stay, settled_object
from .geometric import TrueObject
from .verify import grasp_holds

FloatArray = np.ndarray
#: A rendered frame: depth [m], camera pose, robot pixel mask (None without an arm).
_Frame = tuple[np.ndarray, np.ndarray, np.ndarray | None]


@dataclass(frozen=True)
class OracleConfig:
    """The oracle's candidate views and search depth.

    Attributes:
        radius_m: view-sphere radius, [m] (the planners' default).
        polar_deg: polar angle of the candidate ring from the vertical, [deg].
        azimuths: candidates on the ring.
        max_views: longest sequence, home view included (the benchmark's view limit).
        robot: ``panda`` (the arm reaches each candidate) or ``free``.
        quantise: settle, see and move as an episode does (``EpisodeConfig.quantise``).
        detector: whose stop the bound is for (a name of ``viewgrasp.grasp.registry``): the
            planners' episodes' detector.
    """

    radius_m: float = 0.5
    polar_deg: float = 30.0
    azimuths: int = 8
    max_views: int = 10
    robot: str = "panda"
    quantise: bool = True
    detector: str = DEFAULT_DETECTOR

    def __post_init__(self) -> None:
        require(
            self,
            positive=("radius_m",),
            integers=(("azimuths", 1), ("max_views", 1)),
        )
        check_detector_name(self.detector)


@dataclass(frozen=True)
class OracleResult:
    """The bound for one object, pose and seed.

    Attributes:
        object, pose, seed: what was searched.
        views: fewest views (home included) after which the stop held, or None.
        sequence: the candidate indices after the home view of that shortest sequence.
        sequences: sequences replayed; ``referee_checks``: stop grasps the referee judged.
        candidates: candidate views the arm reached.
        reason: ``held``, ``home_stop_failed`` (the home view stopped on a grasp that did not
            hold), ``none_held`` or why the search did not run (settling, unreachable home).
        wall_time_s: [s].
    """

    object: str
    pose: int
    seed: int
    views: int | None
    sequence: tuple[int, ...] = ()
    sequences: int = 0
    referee_checks: int = 0
    candidates: int = 0
    reason: str = ""
    wall_time_s: float = 0.0

    def to_dict(self) -> dict[str, Any]:
        out = asdict(self)
        out["sequence"] = list(self.sequence)
        return out


@dataclass
class _Search:
    """Replays frame sequences and remembers what each gave."""

    placed: PlacedObject
    frames: list[_Frame]  # depth, camera pose, robot mask
    noise: DepthNoise
    K: np.ndarray  # (3, 3) the camera's intrinsics
    seed: int
    truth: TrueObject
    detector: str
    results: dict[tuple[int, ...], tuple[str, int]] = field(default_factory=dict)
    referee_checks: int = 0
    # The explorer after each open sequence: a longer sequence continues a copy of its
    # prefix's (the same state a replay from the home frame reaches, one frame instead of all).
    _explorers: dict[tuple[int, ...], Explorer] = field(default_factory=dict)

    def run(self, sequence: tuple[int, ...]) -> tuple[str, int]:
        """(outcome, fused points) after the home frame and the candidate frames of
        ``sequence``: ``held`` / ``failed`` (the stop grasp did not hold: a dead end) /
        ``open`` (no stop yet)."""
        if sequence in self.results:
            return self.results[sequence]
        if sequence:
            prefix = sequence[:-1]
            if self.run(prefix)[0] != "open":
                return self.results[prefix]
            explorer = copy.deepcopy(self._explorers[prefix])
            frame = self.frames[1 + sequence[-1]]
        else:
            explorer = Explorer(
                _Stay(),
                make_detector(self.detector),
                max_views=10_000,
                depth_noise=self.noise,
                rng=np.random.default_rng(self.seed),
                empty_frames="count",
            )
            frame = self.frames[0]
        depth, T, mask = frame
        step = explorer.observe(depth, self.K, T, robot_mask=mask)
        if step.grasp is None:
            outcome = "open"
            self._explorers[sequence] = explorer
        else:
            outcome = "held" if self._holds(step.grasp) else "failed"
        self.results[sequence] = (outcome, len(explorer.fused))
        return self.results[sequence]

    def _holds(self, grasp: Grasp) -> bool:
        self.referee_checks += 1
        return grasp_holds(self.placed, grasp, seed=self.seed, truth=self.truth)


def oracle_views(
    object_name: str, pose: int, *, seed: int = 0, config: OracleConfig | None = None
) -> OracleResult:
    """The bound of one object, pose and seed (see the module doc)."""
    start = time.perf_counter()
    cfg = config or OracleConfig()
    spec, at_rest, status = settled_object(object_name, pose, seed, quantise=cfg.quantise)
    if at_rest is None:
        return OracleResult(spec.name, pose, seed, None, reason=f"settle_{status}")
    placed = at_rest
    scene = RenderScene([placed.mesh_world])
    camera = DepthCamera(depth_unit_m=D435_DEPTH_UNIT_M if cfg.quantise else 0.0)

    def on_grid(moved: MotionResult) -> MotionResult:
        return moved.on_grid() if cfg.quantise else moved

    obstacles = [placed.mesh_world]
    motion = make_motion(cfg.robot, table=scene.table, obstacles_world=obstacles, seed=seed)
    rng = np.random.default_rng(seed)
    try:
        spawn_place = np.array([OBJECT_XY_WORLD[0], OBJECT_XY_WORLD[1], 0.0])
        home = look_at(np.array(HOME_POSITION_WORLD), spawn_place)
        moved = on_grid(motion.move_to(home, look_at_world=spawn_place))
        if not moved.reached:
            return OracleResult(spec.name, pose, seed, None, reason="home_unreachable")
        frames = [_render(camera, scene, motion, moved.T_world_cam, rng)]
        truth = TrueObject(placed.mesh_world, seed=seed)
        K = camera.intrinsics.K
        search = _Search(placed, frames, camera.noise, K, seed, truth, cfg.detector)
        home_outcome, _ = search.run(())
        if home_outcome != "open":
            views = 1 if home_outcome == "held" else None
            reason = "held" if views else "home_stop_failed"
            return _result(spec.name, pose, seed, views, (), search, 0, reason, start)
        if cfg.max_views == 1:  # nothing beyond the home view to search
            return _result(spec.name, pose, seed, None, (), search, 0, "none_held", start)
        fused = _home_cloud(frames[0], camera, seed)
        lo, hi = fused.min(axis=0), fused.max(axis=0)
        center = (lo + hi) / 2.0
        for k in range(cfg.azimuths):
            d = sphere_direction(np.radians(cfg.polar_deg), 2 * np.pi * k / cfg.azimuths)
            target = look_at(center + cfg.radius_m * d, center)
            motion.move_to(home, look_at_world=spawn_place)
            reached = on_grid(motion.move_to(target, look_at_world=center))
            if reached.reached:
                frames.append(_render(camera, scene, motion, reached.T_world_cam, rng))
    finally:
        close = getattr(motion, "close", None)
        if close is not None:
            close()
    n = len(frames) - 1
    best = _search(search, n, cfg.max_views)
    if best is None:
        return _result(spec.name, pose, seed, None, (), search, n, "none_held", start)
    return _result(spec.name, pose, seed, 1 + len(best), best, search, n, "held", start)


def _search(search: _Search, n: int, max_views: int) -> tuple[int, ...] | None:
    """The shortest held sequence of candidate indices: exhaustive to depth two, then greedy."""
    frontier: list[tuple[int, ...]] = [()]
    for depth in range(1, max_views):
        grown = []
        for prefix in frontier:
            for c in range(n):
                if c in prefix:
                    continue
                seq = (*prefix, c)
                outcome, _ = search.run(seq)
                if outcome == "held":
                    return seq
                if outcome == "open":
                    grown.append(seq)
        if not grown:
            return None
        if depth >= 2:  # greedy beyond depth two: keep the sequence that has seen most
            grown = [max(grown, key=lambda s: search.run(s)[1])]
        frontier = grown
    return None


def _render(
    camera: DepthCamera,
    scene: RenderScene,
    motion: CameraMotion,
    T_world_cam: np.ndarray,
    rng: np.random.Generator,
) -> _Frame:
    """(depth, camera pose, robot mask) of a frame with the arm in view, as an episode takes."""
    frame, _, mask = camera.render_with_robot(
        scene,
        T_world_cam,
        rng=rng,
        robot_meshes=motion.body_meshes_world(),
        mounted_meshes_cam=motion.mounted_meshes_cam(),
    )
    return frame.depth_m, frame.T_world_cam, mask


def _home_cloud(frame: _Frame, camera: DepthCamera, seed: int) -> FloatArray:
    """The fused cloud of the home frame alone (what the planners place candidates about)."""
    rng = np.random.default_rng(seed)
    explorer = Explorer(
        _Stay(), _Collect(), max_views=2, depth_noise=camera.noise, rng=rng, empty_frames="count"
    )
    depth, T, mask = frame
    explorer.observe(depth, camera.intrinsics.K, T, robot_mask=mask)
    return np.asarray(explorer.fused.points_world, dtype=np.float64)


def _result(
    name: str,
    pose: int,
    seed: int,
    views: int | None,
    sequence: tuple[int, ...],
    search: _Search,
    candidates: int,
    reason: str,
    start: float,
) -> OracleResult:
    return OracleResult(
        name, pose, seed, views, tuple(int(c) for c in sequence), len(search.results),
        search.referee_checks, candidates, reason, time.perf_counter() - start,
    )  # fmt: skip

