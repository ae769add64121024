"""A Gymnasium environment: choose where the camera looks next, rewarded by grasps that hold.

    import gymnasium as gym
    import viewgrasp.gym  # registers the environment   (pip install 'viewgrasp[gym]')

    env = gym.make("viewgrasp/NextBestView-v1", objects="ycb-other", robot="panda")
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
- **observation** (``Dict``): ``map``, the explorer's map as (3, 16, 16, 16) shares: of each
  cell's voxels, the share unknown, free and occupied (channels 0, 1, 2; they sum to 1; all
  unknown before the object is seen), so that the unseen space behind a surface shows beside
  it; ``camera``, the camera's position about the map's centre [m] (before the map exists,
  about the workspace box's centre) and its orientation as its x and z (optical) axes in the
  world frame, 9 numbers (two columns of the rotation: continuous, where a quaternion flips
  sign as a camera looking down turns); ``grasp_quality``, the detector's best quality at this
  view in [0, 1] (0: no grasp; the report's rule: its angle / 360 deg). Only what the camera
  saw: the truth check runs once the episode ends, never inside an observation. (``-v0``, with
  a 16^3 map of one state per cell and a quaternion, is gone: its map hid the unknown space
  behind any occupied voxel.)
- **reward**: -1 per step, and ``hold_bonus`` (10) when the stop decision's grasp holds on the
  true object (verified on the true mesh and lifted in physics); ``info["holds"]`` tells.
- **end**: ``terminated`` when the explorer stops (a grasp, or the object lost); ``truncated`` at
  ``max_views`` views (10, the report's limit) or as many steps. An episode that ends at its
  home view, in ``reset`` (a grasp there, or ``max_views=1``), ends at the first step, with its
  truth check and bonus and no view's cost; stepping an ended episode is an error (reset it).
- **reset options**: ``{"object": name, "pose": p}`` picks the object (one of ``objects``) or
  the spawn pose (one of ``poses``) instead of drawing them, for evaluating a policy on a grid.
- **render**: ``render_mode="rgb_array"`` returns the last depth image as an (H, W, 3) uint8
  picture (near bright, no return black).
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any, Final, SupportsFloat

import gymnasium
import numpy as np
import numpy.typing as npt
from gymnasium import spaces

from ._errors import ConfigError, MeshError, UnknownObjectError
from ._validate import is_integer, is_number
from .bench.grid import parse_objects
from .explorer import Explorer, ExplorerStep
from .geometry import look_at
from .grasp.registry import DEFAULT_DETECTOR, make_detector
from .perception.volume import FREE, OCCUPIED, UNKNOWN
from .planners.base import ExplorationState, PlannerDecision, ViewSphere
from .planners.heuristic3d import COMPASS, Heuristic3DPlanner
from .robot import HOME_POSITION_WORLD, CameraMotion, make_motion
from .robot.registry import ROBOTS
from .sim.depth_camera import DepthCamera
from .sim.objects import PlacedObject, place_object, resolve_object
from .sim.physics import on_grid
from .sim.raycast import RenderScene
from .sim.settle import rested, settle
from .truth.verify import grasp_holds
from .workspace import OBJECT_XY_WORLD

__all__ = ["ENV_ID", "NextBestViewEnv"]

ENV_ID: Final = "viewgrasp/NextBestView-v1"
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

    #: ``render_fps``: the depth camera's frame rate (a rendering is the last view's image).
    metadata = {"render_modes": ["rgb_array"], "render_fps": 30}  # noqa: RUF012 (gymnasium's)

    def __init__(
        self,
        objects: str | Sequence[str] = "ycb-other",
        *,
        poses: Sequence[int] = tuple(range(10)),
        robot: str = "panda",
        detector: str = DEFAULT_DETECTOR,
        max_views: int = 10,
        hold_bonus: float = 10.0,
        render_mode: str | None = None,
    ) -> None:
        if not isinstance(objects, str):  # a list of names: joined as the CLI would take them
            if not all(isinstance(o, str) for o in objects):
                raise ConfigError(
                    f"objects must be names or a comma-separated string, got {objects!r}"
                )
            objects = ",".join(objects)
        try:  # a ConfigError (a ValueError) as every other bad setting, not a KeyError
            self.objects = parse_objects(objects)
        except (UnknownObjectError, MeshError) as exc:
            raise ConfigError(str(exc)) from None
        integers = not isinstance(poses, str | bytes) and all(is_integer(p) for p in poses)
        if not integers or not len(poses):
            raise ConfigError(f"poses must be a non-empty list of spawn poses 0-9, got {poses!r}")
        self.poses = tuple(int(p) for p in poses)
        for p in self.poses:
            place_object(resolve_object(self.objects[0]), p)  # ConfigError for a bad pose
        if robot not in ROBOTS:
            raise ConfigError(f"unknown robot {robot!r}; valid: {', '.join(ROBOTS)}")
        make_detector(detector)  # an unknown detector fails here, not at the first reset
        if not is_integer(max_views) or max_views < 1:
            raise ConfigError(f"max_views must be an integer >= 1, got {max_views!r}")
        if not (is_number(hold_bonus) and np.isfinite(hold_bonus)):
            raise ConfigError(f"hold_bonus must be a finite number, got {hold_bonus!r}")
        if render_mode is not None and render_mode not in self.metadata["render_modes"]:
            raise ConfigError(
                f"render_mode {render_mode!r} is not supported; valid: None or 'rgb_array'"
            )
        self.render_mode = render_mode
        self.robot, self.detector_name = robot, detector
        self.max_views, self.hold_bonus = int(max_views), float(hold_bonus)
        self.sphere = ViewSphere()
        self.action_space = spaces.Discrete(len(COMPASS))
        self.observation_space = spaces.Dict(  # type: ignore[assignment]
            {
                "map": spaces.Box(0.0, 1.0, (3, *(MAP_CELLS,) * 3), dtype=np.float32),
                "camera": spaces.Box(
                    np.array([-CAMERA_RANGE_M] * 3 + [-1.0] * 6, dtype=np.float32),
                    np.array([CAMERA_RANGE_M] * 3 + [1.0] * 6, dtype=np.float32),
                    dtype=np.float32,
                ),
                "grasp_quality": spaces.Box(0.0, 1.0, (1,), dtype=np.float32),
            }
        )
        self._moves = Heuristic3DPlanner(sphere=self.sphere)
        self._motion: CameraMotion | None = None
        self._camera = DepthCamera()
        self._last: ExplorerStep | None = None  # None before the first reset
        self._over = False  # the last step returned terminated or truncated
        self._depth_m: npt.NDArray[np.float32] | None = None

    # -- gymnasium ---------------------------------------------------------------------------
    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[dict[str, np.ndarray], dict[str, Any]]:
        super().reset(seed=seed)
        chosen = self._options(options)
        self._close_motion()
        rng = self.np_random
        name = self.objects[int(rng.integers(len(self.objects)))]
        pose = self.poses[int(rng.integers(len(self.poses)))]
        episode_seed = int(rng.integers(2**31))
        name, pose = chosen.get("object", name), chosen.get("pose", pose)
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
            depth_noise=self._camera.noise, rng=self._rng, empty_frames="count",
        )  # fmt: skip
        self._steps = 0
        spawn = np.array([OBJECT_XY_WORLD[0], OBJECT_XY_WORLD[1], 0.0])
        home = look_at(np.array(HOME_POSITION_WORLD), spawn)
        moved = self._motion.move_to(home, look_at_world=spawn)
        self._T = moved.on_grid().T_world_cam
        step = self._observe()
        info = {"object": name, "pose": pose, "seed": episode_seed, "settle": settled.status}
        self._last = step
        self._over = False
        return self._obs(step), {**info, **self._step_info(step)}

    def step(
        self, action: np.int64 | int
    ) -> tuple[dict[str, np.ndarray], SupportsFloat, bool, bool, dict[str, Any]]:
        index = self._action_index(action)
        if self._last is None or self._motion is None:
            raise RuntimeError("call reset() before step() (and after close())")
        if self._over:
            raise RuntimeError("the episode is over (terminated or truncated); call reset()")
        if self._last.stop_reason is not None:  # over at the home view, in reset: end it now
            return self._end(self._last, 0.0, {**self._step_info(self._last), "move": "none"})
        self._steps += 1
        move_note = self._move(index)
        step = self._observe() if move_note == "moved" else self._last
        self._last = step
        return self._end(step, -1.0, {**self._step_info(step), "move": move_note})

    def render(self) -> npt.NDArray[np.uint8] | None:
        """The last depth image as an (H, W, 3) uint8 picture (``render_mode="rgb_array"``)."""
        if self.render_mode is None:
            return None
        if self._depth_m is None:
            raise RuntimeError("nothing to render before reset()")
        depth = np.nan_to_num(self._depth_m.astype(np.float64), nan=0.0)
        seen = depth > 0
        picture = np.zeros((*depth.shape, 3), dtype=np.uint8)
        if seen.any():
            near, far = np.percentile(depth[seen], [1, 99])
            shade = 1.0 - np.clip((depth - near) / max(far - near, 1e-6), 0.0, 1.0)
            picture[seen] = (40 + 215 * shade[seen, None]).astype(np.uint8)
        return picture

    def close(self) -> None:
        self._close_motion()
        super().close()

    def __getstate__(self) -> dict[str, Any]:
        """The environment pickles and deep-copies (tree search, checkpoints) and goes on as
        the original; with the arm, the copy builds its own PyBullet world and OMPL planner
        (``PandaCamera.__getstate__``)."""
        return self.__dict__.copy()

    # -- the episode --------------------------------------------------------------------------
    def _action_index(self, action: object) -> int:
        """A compass move's index; anything else (a float, a bool, a string, NaN) refused."""
        value = action.item() if isinstance(action, np.ndarray) and action.ndim == 0 else action
        n = len(COMPASS)
        if not is_integer(value) or not 0 <= int(value) < n:
            raise ValueError(
                f"action must be an integer 0-{n - 1} (compass moves), got {action!r}"
            )
        return int(value)

    def _options(self, options: dict[str, Any] | None) -> dict[str, Any]:
        """reset's options: an object of ``objects`` and a pose of ``poses`` (module doc)."""
        if options is None:
            return {}
        unknown = set(options) - {"object", "pose"}
        if unknown:
            raise ValueError(f"unknown reset options {sorted(unknown)}; valid: object, pose")
        chosen = dict(options)
        if "object" in chosen:
            try:
                name = parse_objects(str(chosen["object"]))
            except (UnknownObjectError, MeshError):
                name = ()
            if len(name) != 1 or name[0] not in self.objects:
                raise ValueError(
                    f"reset option object {chosen['object']!r} is not one of this"
                    f" environment's objects {list(self.objects)}"
                )
            chosen["object"] = name[0]
        pose = chosen.get("pose")
        if "pose" in chosen and (not is_integer(pose) or pose not in self.poses):
            raise ValueError(
                f"reset option pose {chosen['pose']!r} is not one of {list(self.poses)}"
            )
        return chosen

    def _end(
        self, step: ExplorerStep, reward: float, info: dict[str, Any]
    ) -> tuple[dict[str, np.ndarray], SupportsFloat, bool, bool, dict[str, Any]]:
        """The step's reward and end flags: the hold bonus when the explorer stopped on a grasp
        that holds; the view limit (or as many steps) truncates."""
        terminated = step.stop_reason is not None and step.stop_reason != "view_limit"
        truncated = not terminated and (
            step.stop_reason == "view_limit" or self._steps >= self.max_views
        )
        if terminated and step.grasp is not None:
            holds = self._holds(step)
            info["holds"] = holds
            reward += self.hold_bonus if holds else 0.0
        self._over = terminated or truncated
        return self._obs(step), reward, terminated, truncated, info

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
        depth = frame.depth_m if mask is None else np.where(mask, 0.0, frame.depth_m)
        self._depth_m = np.asarray(depth, dtype=np.float32)
        return self._explorer.observe(frame.depth_m, K, frame.T_world_cam, robot_mask=mask)

    def _holds(self, step: ExplorerStep) -> bool:
        """The truth check, once the episode is over: the true mesh, then the lift."""
        assert step.grasp is not None
        return grasp_holds(self._placed, step.grasp, seed=self._seed)

    def _obs(self, step: ExplorerStep) -> dict[str, np.ndarray]:
        volume = self._explorer.volume
        shares = np.zeros((3, *(MAP_CELLS,) * 3), dtype=np.float32)
        shares[UNKNOWN] = 1.0
        seg = self._explorer.segmentation  # the workspace box: known without the object
        center = (np.asarray(seg.workspace_min_world) + np.asarray(seg.workspace_max_world)) / 2
        if volume is not None:
            grid = volume.grid()
            shares = _shares(grid.states, MAP_CELLS)
            center = grid.origin_world + grid.voxel_m * grid.resolution / 2.0
        R = self._T[:3, :3]
        offset = np.clip(self._T[:3, 3] - center, -CAMERA_RANGE_M, CAMERA_RANGE_M)
        camera = np.array([*offset, *R[:, 0], *R[:, 2]], dtype=np.float32)
        best = step.grasp
        quality = 0.0 if best is None else float(best.quality_deg)
        if self.detector_name == "report":  # its quality is the 300 deg rule's angle
            quality /= 360.0
        return {
            "map": shares,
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


def _shares(states: npt.NDArray[np.int8], cells: int) -> npt.NDArray[np.float32]:
    """(R, R, R) voxel states to (3, cells, cells, cells): of each cell's voxels, the share in
    each state (indexed by ``UNKNOWN``, ``FREE``, ``OCCUPIED``)."""
    r = states.shape[0] // cells
    blocks = states[: r * cells, : r * cells, : r * cells].reshape(cells, r, cells, r, cells, r)
    out = np.empty((3, cells, cells, cells), dtype=np.float32)
    for state in (UNKNOWN, FREE, OCCUPIED):
        out[state] = (blocks == state).mean(axis=(1, 3, 5))
    return out


if ENV_ID not in gymnasium.registry:
    gymnasium.register(id=ENV_ID, entry_point="viewgrasp.gym:NextBestViewEnv")
