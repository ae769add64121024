"""A feasibility bound: does a holding grasp exist at all for this gripper, object and rest pose?

The explorer sees only what its views show; this bound is allowed to cheat. The object is
settled as in an episode, then seen from the whole upper view sphere (a free camera at
``radius_m`` about the true object's centre: the top, and rings at ``elevations_deg`` with
``azimuths`` views each), every frame fused into the cloud and the map as the explorer would.
The default detector (without its seat, width and load checks, which decide when to stop rather
than what exists; the referee checks every grasp on the true mesh and in the lift) then runs on
that complete observation, and each of its best grasps is checked by the referee (the geometric
check on the true mesh and the lift test). The pose is **feasible** when one of them holds. An
infeasible pose is one no planner could solve with this detector and gripper (the object too
wide for the 8 cm opening, too flat on the table, too
small), so holding success is reported over all episodes and over feasible ones.

It is a bound for the detector, not for the planner: the camera reaches every view (no arm), and
a detector that misses a grasp on the complete observation would miss it in an episode too.
"""

from __future__ import annotations

import dataclasses
import time
from dataclasses import asdict, dataclass
from typing import Any

import numpy as np
import trimesh

from .._validate import require
from ..explorer import Explorer
from ..geometry import look_at, quantise_pose
from ..grasp.antipodal import AntipodalDetector
from ..grasp.base import GraspDetector
from ..grasp.registry import DEFAULT_DETECTOR, antipodal_config
from ..planners.base import ExplorationState, PlannerDecision
from ..robot.base import POSE_STEP_M, POSE_STEP_RAD
from ..sim.collision_shape import DEFAULT_SHAPE
from ..sim.depth_camera import D435_DEPTH_UNIT_M, DepthCamera
from ..sim.objects import ObjectSpec, PlacedObject, place_object, resolve_object
from ..sim.physics import on_grid, with_shape
from ..sim.raycast import RenderScene
from ..sim.settle import rested, settle
from .geometric import GeometricCheckConfig, TrueObject, check_grasp
from .lift import lift_test
from .verify import default_geometric_config


@dataclass(frozen=True)
class FeasibilityConfig:
    """Where the complete observation is taken from, and how many grasps are checked.

    Attributes:
        radius_m: view-sphere radius about the true object's centre, [m].
        elevations_deg: ring elevations above the horizontal, [deg] (plus one view from above).
        azimuths: views per ring.
        max_grasps_checked: the detector's best grasps checked by the referee; the default
            detector is asked for this many (its own limit is 5 per view, which made the bound
            miss poses where an episode's grasp held: 52 of 730 with 5).
        quantise: settle, see and place the views as an episode does (``EpisodeConfig``).
    """

    radius_m: float = 0.5
    elevations_deg: tuple[float, ...] = (25.0, 50.0, 75.0)
    azimuths: int = 8
    max_grasps_checked: int = 20
    quantise: bool = True

    def __post_init__(self) -> None:
        require(
            self, positive=("radius_m",), integers=(("azimuths", 1), ("max_grasps_checked", 1))
        )


@dataclass(frozen=True)
class FeasibilityResult:
    """One object and pose: ``feasible`` when one of the ``checked`` grasps ``holding`` held.

    Attributes:
        object, pose, seed: what was checked.
        feasible: a checked grasp verified on the true mesh and lifted.
        views: frames of the complete observation; ``fused_points`` in its cloud.
        checked: grasps the referee checked; ``holding`` how many of them held.
        reasons: per checked grasp, ``verified_reason/lifted_reason``.
        settle_status: the settling's outcome (no check when the object did not come to rest).
        wall_time_s: [s].
    """

    object: str
    pose: int
    seed: int
    feasible: bool
    views: int
    fused_points: int
    checked: int
    holding: int
    reasons: tuple[str, ...] = ()
    settle_status: str = ""
    wall_time_s: float = 0.0

    def to_dict(self) -> dict[str, Any]:
        out = asdict(self)
        out["reasons"] = list(self.reasons)
        return out


def settled_object(
    object_name: str,
    pose: int,
    seed: int,
    *,
    quantise: bool = True,
    scale: float = 1.0,
    physics_shape: str = DEFAULT_SHAPE,
) -> tuple[ObjectSpec, PlacedObject | None, str]:
    """The catalogue object (or mesh file, times ``scale``) at a spawn pose, settled on the
    table as an episode settles it (``quantise`` and ``physics_shape``: as ``EpisodeConfig``'s):
    (its spec, the placement at rest or None when settling gave nothing usable, the status)."""
    spec = resolve_object(object_name, scale=scale)
    placed = place_object(spec, pose)
    physics = with_shape(on_grid() if quantise else None, physics_shape)
    settled = settle(placed, seed=seed, config=physics)
    if settled.status not in ("rest", "not_at_rest"):
        return spec, None, settled.status
    return spec, rested(placed, settled), settled.status


def view_poses(center_world: np.ndarray, config: FeasibilityConfig) -> list[np.ndarray]:
    """(4, 4) camera poses of the complete observation: above, then each ring, looking at the
    centre; none below 5 cm above the table."""
    c = np.asarray(center_world, dtype=np.float64)
    poses = [look_at(c + np.array([1e-3, 0.0, config.radius_m]), c)]
    for elevation in config.elevations_deg:
        e = np.radians(elevation)
        for k in range(config.azimuths):
            a = 2 * np.pi * k / config.azimuths
            ring = np.array([np.cos(e) * np.cos(a), np.cos(e) * np.sin(a), np.sin(e)])
            eye = c + config.radius_m * ring
            if eye[2] >= 0.05:
                poses.append(look_at(eye, c))
    return poses


def check_feasible(
    object_name: str,
    pose: int,
    *,
    seed: int = 0,
    config: FeasibilityConfig | None = None,
    detector_name: str = DEFAULT_DETECTOR,
    geometric: GeometricCheckConfig | None = None,
) -> FeasibilityResult:
    """The feasibility bound of one object and spawn pose (see the module doc), from the
    grasps the antipodal detector ``detector_name`` finds without its stop checks
    (``bound_detector``), judged by the referee with ``geometric`` (its default when None)."""
    start = time.perf_counter()
    cfg = config or FeasibilityConfig()
    spec, at_rest, status = settled_object(object_name, pose, seed, quantise=cfg.quantise)
    if at_rest is None:
        return FeasibilityResult(
            spec.name, pose, seed, False, 0, 0, 0, 0, (), status, time.perf_counter() - start
        )
    placed = at_rest
    explorer = complete_observation(placed.mesh_world, seed=seed, config=cfg)
    grid = explorer.volume.grid() if explorer.volume is not None else None
    chosen = bound_detector(detector_name, cfg.max_grasps_checked)
    grasps = chosen.detect(explorer.fused, grid)[: cfg.max_grasps_checked]
    truth = TrueObject(placed.mesh_world, seed=seed)
    reasons, holding = [], 0
    for grasp in grasps:
        check = check_grasp(grasp, truth, config=geometric or default_geometric_config())
        lifted = lift_test(placed, grasp, seed=seed)
        holding += int(check.ok and lifted.lifted)
        reasons.append(f"{check.reason}/{lifted.reason}")
        if check.ok and lifted.lifted:
            break
    return FeasibilityResult(
        spec.name, pose, seed, holding > 0, explorer.views, len(explorer.fused), len(reasons),
        holding, tuple(reasons), status, time.perf_counter() - start,
    )  # fmt: skip


def complete_observation(
    mesh_world: trimesh.Trimesh, *, seed: int, config: FeasibilityConfig | None = None
) -> Explorer:
    """The explorer after seeing ``mesh_world`` from every view of ``view_poses`` about its
    bounding box's centre (depth unit and camera poses on the grid of an episode with
    ``config.quantise``; depth noise drawn from ``seed``), each frame fused into its cloud and
    map; no planner or detector acts."""
    cfg = config or FeasibilityConfig()
    unit = D435_DEPTH_UNIT_M if cfg.quantise else 0.0
    scene, camera = RenderScene([mesh_world]), DepthCamera(depth_unit_m=unit)
    rng = np.random.default_rng(seed)
    explorer = Explorer(
        planner=_Stay(), detector=_Collect(), max_views=10_000, depth_noise=camera.noise,
        rng=rng, empty_frames="count",
    )
    poses = view_poses(mesh_world.bounding_box.centroid, cfg)
    if cfg.quantise:
        poses = [quantise_pose(T, step_m=POSE_STEP_M, step_rad=POSE_STEP_RAD) for T in poses]
    for T in poses:
        frame = camera.render(scene, T, rng=rng)
        explorer.observe(frame.depth_m, camera.intrinsics.K, frame.T_world_cam)
        if explorer.stop_reason is not None:
            break
    return explorer


class _Collect:
    """A detector that finds nothing, so the explorer fuses every view of the observation."""

    name = "collect"

    def detect(self, cloud: Any, volume: Any = None) -> list[Any]:
        return []


class _Stay:
    """A planner that never gives up (the views come from ``view_poses``, not from it)."""

    name = "stay"

    def next_view(self, state: ExplorationState) -> PlannerDecision:
        return PlannerDecision(state.T_world_cam)


def bound_detector(name: str, max_grasps: int) -> GraspDetector:
    """The antipodal detector ``name`` with room for ``max_grasps`` grasps (and candidates to
    match), without the checks that decide its stop rather than what exists (the seat on the
    seen points, the narrowest width, the load): the bound asks which grasps exist, and the
    referee checks each on the true mesh and in the lift anyway.

    Raises:
        ConfigError: ``name`` is not an antipodal detector's (``registry.antipodal_config``).
    """
    base = antipodal_config(name)
    return AntipodalDetector(
        dataclasses.replace(
            base,
            max_grasps=max_grasps,
            max_candidates=max(base.max_candidates, 4 * max_grasps),
            check_seat=False,
            min_width_m=0.0,
            check_load=False,
        ),
        name=f"{name} (bound)",
    )
