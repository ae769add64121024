"""A Gymnasium environment: choose where the camera looks next, rewarded by grasps that hold.

    import gymnasium as gym
    import viewgrasp.gym  # registers the environment   (pip install 'viewgrasp[gym]')

    env = gym.make("viewgrasp/NextBestView-v0", objects="ycb-other", robot="panda")
    obs, info = env.reset(seed=0)
    obs, reward, terminated, truncated, info = env.step(env.action_space.sample())

The episode is the simulated one of ``viewgrasp run`` (settled object, D435 depth with noise,
the camera on the Panda or free, the default detector and stop rule), with the planner replaced
by the policy:

- **reset**: an object and spawn pose drawn from ``objects`` with the environment's generator,
  settled; the camera goes home and takes the first view.
- **action**: ``Discrete(8)``, the MER lab's compass moves (Natarajan, Brown and Calli 2021) of
  20 deg on the 0.5 m view sphere about the fused cloud's centroid, in the order of
  ``planners.heuristic3d.COMPASS`` (up, up-right, right, down-right, down, down-left, left,
  up-left). A move below the sphere's lowest height or that the arm cannot reach takes no view
  (``info["move"]`` says why) and costs its step.
- **observation** (``Dict``): ``map``, the explorer's map downsampled to 16^3 cells (0 unknown,
  1 free, 2 occupied: a cell is occupied when any of its voxels is, free when all are, else
  unknown; all unknown before the object is seen); ``camera``, the camera's position about the
  map's centre [m] and its orientation (quaternion w, x, y, z); ``grasp_quality``, the detector's
  best quality at this view in [0, 1] (0: no grasp; the report's rule: its angle / 360 deg).
  Only what the camera saw: the truth check runs once the episode ends, never inside an
  observation.
- **reward**: -1 per step, and ``hold_bonus`` (10) when the stop decision's grasp holds on the
  true object (verified on the true mesh and lifted in physics); ``info["holds"]`` tells.
- **end**: ``terminated`` when the explorer stops (a grasp, or the object lost); ``truncated`` at
  ``max_views`` views (10, the report's limit) or as many steps.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any, Final, SupportsFloat

import gymnasium
import numpy as np
import numpy.typing as npt
from gymnasium import spaces

from ._errors import ConfigError
from .bench.grid import parse_objects
from .explorer import Explorer, ExplorerStep
from .geometry import look_at, matrix_to_quat_wxyz
from .grasp.registry import DEFAULT_DETECTOR
from .perception.volume import FREE, OCCUPIED, UNKNOWN
from .planners.base import ExplorationState, PlannerDecision, ViewSphere
from .planners.heuristic3d import COMPASS, Heuristic3DPlanner
from .robot import HOME_POSITION_WORLD, CameraMotion, make_motion
from .sim.depth_camera import DepthCamera
from .sim.objects import PlacedObject, place_object, resolve_object
from .sim.physics import on_grid
from .sim.raycast import RenderScene
from .sim.settle import rested, settle
from .truth.verify import grasp_holds
from .workspace import OBJECT_XY_WORLD

__all__ = ["ENV_ID", "NextBestViewEnv"]

ENV_ID: Final = "viewgrasp/NextBestView-v0"
MAP_CELLS: Final = 16
#: The camera's position in the observation is about the map's centre, clipped to this, [m].
CAMERA_RANGE_M: Final = 2.0


class _Stay:
    """The explorer's planner here: the policy chooses the next view, so it stays put."""

    name = "policy"

    def next_view(self, state: ExplorationState) -> PlannerDecision:
        return PlannerDecision(state.T_world_cam)


class NextBestViewEnv(gymnasium.Env[dict[str, np.ndarray], np.int64]):
    """See the module doc. ``objects``: as ``viewgrasp benchmark --objects`` (``report``,
    ``ycb``, ``ycb-other`` or names, comma-separated or a list); ``poses``: spawn poses to
    draw from (0-9)."""

    metadata = {"render_modes": []}  # noqa: RUF012 (gymnasium.Env's own attribute)

    def __init__(
        self,
        objects: str | Sequence[str] = "ycb-other",
        *,
        poses: tuple[int, ...] = tuple(range(10)),
        robot: str = "panda",
        detector: str = DEFAULT_DETECTOR,
        max_views: int = 10,
        hold_bonus: float = 10.0,
    ) -> None:
        if not isinstance(objects, str):  # a list of names: joined as the CLI would take them
            if not all(isinstance(o, str) for o in objects):
                raise ConfigError(
                    f"objects must be names or a comma-separated string, got {objects!r}"
                )
            objects = ",".join(objects)
        self.objects = parse_objects(objects)
        self.poses = tuple(int(p) for p in poses)
        for p in self.poses:
            place_object(resolve_object(self.objects[0]), p)  # ConfigError for a bad pose
        self.robot, self.detector_name = robot, detector
        self.max_views, self.hold_bonus = int(max_views), float(hold_bonus)
        self.sphere = ViewSphere()
        self.action_space = spaces.Discrete(len(COMPASS))
        self.observation_space = spaces.Dict(  # type: ignore[assignment]
            {
                "map": spaces.Box(0, 2, (MAP_CELLS,) * 3, dtype=np.int8),
                "camera": spaces.Box(
                    np.array([-CAMERA_RANGE_M] * 3 + [-1.0] * 4, dtype=np.float32),
                    np.array([CAMERA_RANGE_M] * 3 + [1.0] * 4, dtype=np.float32),
                    dtype=np.float32,
                ),
                "grasp_quality": spaces.Box(0.0, 1.0, (1,), dtype=np.float32),
            }
        )
        self._moves = Heuristic3DPlanner(sphere=self.sphere)
        self._motion: CameraMotion | None = None
        self._camera = DepthCamera()

    # -- gymnasium ---------------------------------------------------------------------------
    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[dict[str, np.ndarray], dict[str, Any]]:
        super().reset(seed=seed)
        self._close_motion()
        rng = self.np_random
        name = self.objects[int(rng.integers(len(self.objects)))]
        pose = self.poses[int(rng.integers(len(self.poses)))]
        episode_seed = int(rng.integers(2**31))
        placed = place_object(resolve_object(name), pose)
        settled = settle(placed, seed=episode_seed, config=on_grid())
        if settled.status in ("rest", "not_at_rest"):
            placed = rested(placed, settled)
        self._placed: PlacedObject = placed
        self._seed = episode_seed
        self._rng = np.random.default_rng(episode_seed)
        self._scene = RenderScene([placed.mesh_world])
        self._motion = make_motion(
            self.robot, table=self._scene.table, obstacles_world=[placed.mesh_world],
            seed=episode_seed,
        )  # fmt: skip
        self._explorer = Explorer(
            _Stay(), self.detector_name, max_views=self.max_views,
            depth_noise=self._camera.noise, rng=self._rng,
        )  # fmt: skip
        self._steps = 0
        spawn = np.array([OBJECT_XY_WORLD[0], OBJECT_XY_WORLD[1], 0.0])
        home = look_at(np.array(HOME_POSITION_WORLD), spawn)
        moved = self._motion.move_to(home, look_at_world=spawn)
        self._T = moved.on_grid().T_world_cam
        step = self._observe()
        info = {"object": name, "pose": pose, "seed": episode_seed, "settle": settled.status}
        self._last = step
        return self._obs(step), {**info, **self._step_info(step)}

    def step(
        self, action: np.int64 | int
    ) -> tuple[dict[str, np.ndarray], SupportsFloat, bool, bool, dict[str, Any]]:
        if not self.action_space.contains(np.int64(action)):
            raise ValueError(
                f"action must be one of 0-{len(COMPASS) - 1} (compass moves), got {action!r}"
            )
        if self._last.stop_reason is not None:  # already over (e.g. a grasp at the home view)
            return self._obs(self._last), 0.0, True, False, self._step_info(self._last)
        self._steps += 1
        reward = -1.0
        move_note = self._move(int(action))
        step = self._observe() if move_note == "moved" else self._last
        self._last = step
        info = {**self._step_info(step), "move": move_note}
        terminated = step.stop_reason is not None and step.stop_reason != "view_limit"
        truncated = not terminated and (
            step.stop_reason == "view_limit" or self._steps >= self.max_views
        )
        if terminated and step.grasp is not None:
            holds = self._holds(step)
            info["holds"] = holds
            reward += self.hold_bonus if holds else 0.0
        return self._obs(step), reward, terminated, truncated, info

    def close(self) -> None:
        self._close_motion()
        super().close()

    # -- the episode --------------------------------------------------------------------------
    def _move(self, action: int) -> str:
        fused = self._explorer.fused
        if len(fused.points_world) == 0:
            return "no object seen yet: nothing to move about"
        center = np.asarray(fused.points_world, dtype=np.float64).mean(axis=0)
        eye = self._moves.moves(self._T[:3, 3], center)[action]
        if eye[2] < self.sphere.min_height_m:
            return f"below the view sphere's lowest height ({self.sphere.min_height_m} m)"
        assert self._motion is not None
        moved = self._motion.move_to(look_at(eye, center), look_at_world=center)
        if not moved.reached:
            return f"unreachable: {moved.reason}"
        self._T = moved.on_grid().T_world_cam
        return "moved"

    def _observe(self) -> ExplorerStep:
        assert self._motion is not None
        frame, _, mask = self._camera.render_with_robot(
            self._scene,
            self._T,
            rng=self._rng,
            robot_meshes=self._motion.body_meshes_world(),
            mounted_meshes_cam=self._motion.mounted_meshes_cam(),
        )
        K = self._camera.intrinsics.K
        return self._explorer.observe(frame.depth_m, K, frame.T_world_cam, robot_mask=mask)

    def _holds(self, step: ExplorerStep) -> bool:
        """The truth check, once the episode is over: the true mesh, then the lift."""
        assert step.grasp is not None
        return grasp_holds(self._placed, step.grasp, seed=self._seed)

    def _obs(self, step: ExplorerStep) -> dict[str, np.ndarray]:
        volume = self._explorer.volume
        cells = np.full((MAP_CELLS,) * 3, UNKNOWN, dtype=np.int8)
        center = np.zeros(3)
        if volume is not None:
            grid = volume.grid()
            cells = _downsample(grid.states, MAP_CELLS)
            center = grid.origin_world + grid.voxel_m * grid.resolution / 2.0
        w, x, y, z = matrix_to_quat_wxyz(self._T[:3, :3])
        offset = np.clip(self._T[:3, 3] - center, -CAMERA_RANGE_M, CAMERA_RANGE_M)
        camera = np.array([*offset, w, x, y, z], dtype=np.float32)
        best = step.grasp
        quality = 0.0 if best is None else float(best.quality_deg)
        if self.detector_name == "report":  # its quality is the 300 deg rule's angle
            quality /= 360.0
        return {
            "map": cells,
            "camera": camera,
            "grasp_quality": np.array([np.clip(quality, 0.0, 1.0)], dtype=np.float32),
        }

    def _step_info(self, step: ExplorerStep) -> dict[str, Any]:
        return {"views": self._explorer.views, "stop_reason": step.stop_reason}

    def _close_motion(self) -> None:
        close = getattr(self._motion, "close", None)
        if close is not None:
            close()
        self._motion = None


def _downsample(states: npt.NDArray[np.int8], cells: int) -> npt.NDArray[np.int8]:
    """(R, R, R) voxel states to (cells,) * 3: occupied if any, free if all, else unknown."""
    r = states.shape[0] // cells
    blocks = states[: r * cells, : r * cells, : r * cells].reshape(cells, r, cells, r, cells, r)
    occupied = (blocks == OCCUPIED).any(axis=(1, 3, 5))
    free = (blocks == FREE).all(axis=(1, 3, 5))
    out = np.full((cells,) * 3, UNKNOWN, dtype=np.int8)
    out[free] = FREE
    out[occupied] = OCCUPIED
    return out


if ENV_ID not in gymnasium.registry:
    gymnasium.register(id=ENV_ID, entry_point="viewgrasp.gym:NextBestViewEnv")
