"""Volumetric information gain: the next-best-view policy of active_grasp (Breyer et al. 2022).

After Breyer, Ott, Sleiman, Nieto and Siegwart, "Closed-loop Next-Best-View Planning for
Target-Driven Grasping", IROS 2022 (``ethz-asl/active_grasp``, ``nbv.py``), on viewgrasp's map:

- **Candidates**: 16 views on the view sphere about the centre of the fused cloud's bounding box,
  at polar angles ``polar_deg`` = 15 and 30 deg from the vertical, every 45 deg of azimuth,
  looking at that centre; a candidate within ``revisit_deg`` of a view already taken is dropped
  (the original keeps them), and so is one below ``ViewSphere.min_height_m``.
- **Gain** of a candidate: rays through the pixels of a camera with the sensor's intrinsics
  divided by ``downsample`` (10: 64 x 48 rays), limited to the box's image, are marched through
  the map in steps of sqrt(3) voxels; a ray stops where it crosses a seen surface (the distance
  changes sign between two seen samples). The gain counts the distinct voxels inside the box that
  rays reach before stopping and that lie just behind a seen surface (seen, distance in
  (-truncation, 0)): the rear side of the surface, reached through unknown space. A view that
  would look at the object's unseen back scores high; one that looks at seen surfaces scores 0.
- **Or the occlusion-aware gain** (``gain="occlusion_aware"``, ``info_gain_oa``), the first of
  the volumetric gains compared by Delmerico, Isler, Rebecq and Scaramuzza, "A comparison of
  volumetric information gain metrics for active 3D object reconstruction", Autonomous Robots
  2018: along the same rays, every sample inside the box adds its voxel's entropy [bits] times
  the probability that the ray gets there, the product of (1 - P(occupied)) over the samples
  before it, from where the ray enters the map's cube (unknown space between the camera and
  the box hides the box). The TSDF has no occupancy probabilities, so each state gets one:
  unknown 0.5 (1 bit), seen occupied 0.97 (``p_occupied``, OctoMap's upper clamping bound) and
  seen free 0.03 (``p_free``, the same confidence). OctoMap's lower bound, 0.12, lets 0.88^n of
  a ray through n seen free samples, and the 25-30 samples between the top of the 0.4 m cube
  and a 10 cm object on the table leave 2-4 % of it: the gain then counts free space near the
  cube's edge more than the box (with 0.12, in ``tests/test_planners.py``, an all-free box
  scored 1.6 times the same box unknown). Unknown space the rays reach first counts most;
  behind a seen surface almost nothing is reached. Samples are sqrt(3) voxels apart, so no
  voxel is counted twice along one ray (it can be along two).
- **Utility** = gain / sum(gains) - ``cost_weight`` x cost / sum(costs), cost = the camera's
  straight-line travel to the candidate [m]. active_grasp's released code uses a constant cost
  (``cost_weight`` 0 here gives the same choice); the default 1 weighs travel as much as gain.

The planner never asks the robot: an unreachable candidate is the motion layer's business (the
arm moves to the nearest reachable view of the same point and records the fallback).
"""

from __future__ import annotations

import functools
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any, ClassVar

import numpy as np
import numpy.typing as npt

from .._errors import ConfigError
from .._validate import require
from ..geometry import look_at
from ..perception.volume import FREE, OCCUPIED, OUTSIDE, UNKNOWN, VoxelGrid
from ..sensor import CameraIntrinsics
from .base import (
    ExplorationState,
    PlannerDecision,
    ViewSphere,
    away_from_visited,
    missing_input,
    sphere_direction,
    views_taken,
)

FloatArray = npt.NDArray[np.float64]


@dataclass(frozen=True)
class _Rays:
    """The samples of a gain camera's rays through the map (see ``_march``): (rays x steps,)
    world coordinates axis by axis, their padded voxel keys, and the grid's shape."""

    columns: list[FloatArray]
    keys: npt.NDArray[np.int64]
    shape: tuple[int, int]

    def in_box(
        self, samples: npt.NDArray[np.intp], box_min_world: FloatArray, box_max_world: FloatArray
    ) -> npt.NDArray[np.bool_]:
        """Whether each of the (flat) ``samples`` lies inside the box."""
        inside = np.ones(len(samples), dtype=bool)
        for axis in range(3):
            p = self.columns[axis][samples]
            inside &= (p >= box_min_world[axis]) & (p <= box_max_world[axis])
        return inside


def _march(
    volume: VoxelGrid,
    T_world_cam: FloatArray,
    intrinsics: CameraIntrinsics,
    box_min_world: FloatArray,
    box_max_world: FloatArray,
    downsample: int,
    *,
    from_cube: bool = False,
) -> _Rays | None:
    """Rays through the pixels of the box's image of a camera at ``T_world_cam`` (a pinhole with
    ``intrinsics`` divided by ``downsample``), sampled every sqrt(3) voxels from just before the
    box's nearest corner (``from_cube``: from where the map's cube begins, so that what lies
    between the camera and the box is sampled too) to its farthest; None when the box reaches
    behind the camera."""
    R, eye = T_world_cam[:3, :3], T_world_cam[:3, 3]
    corners = np.where(_CORNER_IS_MAX, box_max_world, box_min_world)  # (8, 3) world frame
    in_cam = (corners - eye) @ R  # (8, 3) camera frame
    if np.any(in_cam[:, 2] <= 1e-6):
        return None  # no sensible image bounds
    f = np.array([intrinsics.fx_px, intrinsics.fy_px]) / downsample
    c = np.array([intrinsics.cx_px, intrinsics.cy_px]) / downsample
    uv = f * in_cam[:, :2] / in_cam[:, 2:3] + c
    (u0, v0), (u1, v1) = np.floor(uv.min(axis=0)), np.ceil(uv.max(axis=0))
    # The pixels' rays row by row (v, then u within a row), (x', y', 1) from the column and
    # row tables: the same numbers as from a meshgrid of the pixels, without its copies.
    across = (np.arange(u0, u1 + 1) - c[0]) / f[0]
    down = (np.arange(v0, v1 + 1) - c[1]) / f[1]
    grid = np.empty((len(down), len(across), 3))
    grid[:, :, 0], grid[:, :, 1], grid[:, :, 2] = across, down[:, None], 1.0
    rays_cam = grid.reshape(-1, 3)
    dirs = (rays_cam / np.linalg.norm(rays_cam, axis=1, keepdims=True)) @ R.T  # world, unit
    step = np.sqrt(3.0) * volume.voxel_m
    # Only the part of each ray inside the box can count; march from where it enters the
    # map's cube region around the box to the box's far corner.
    corner_distances = np.linalg.norm(corners - eye, axis=1)
    near = max(float(corner_distances.min()) - step, 0.0)
    if from_cube:
        cube_lo = volume.origin_world
        cube_hi = cube_lo + volume.voxel_m * np.array(volume.states.shape)
        gap = np.maximum(np.maximum(cube_lo - eye, eye - cube_hi), 0.0)
        near = min(near, float(np.linalg.norm(gap)))
    far = float(corner_distances.max())
    t = np.arange(near, far + step, step)
    # The samples' world coordinates axis by axis, (rays x steps,) each: direction times
    # distance, plus the eye, in place.
    columns = []
    for axis in range(3):
        column = np.multiply.outer(dirs[:, axis], t)
        column += eye[axis]
        columns.append(column.reshape(-1))
    return _Rays(columns, volume.padded_keys_xyz(*columns), (len(dirs), len(t)))


def rear_side_gain(
    volume: VoxelGrid,
    T_world_cam: FloatArray,
    intrinsics: CameraIntrinsics,
    box_min_world: FloatArray,
    box_max_world: FloatArray,
    *,
    downsample: int = 10,
) -> int:
    """Distinct rear-side voxels inside the box that rays of a camera at ``T_world_cam`` reach
    (module doc). The camera is a pinhole with ``intrinsics`` divided by ``downsample``."""
    rays = _march(volume, T_world_cam, intrinsics, box_min_world, box_max_world, downsample)
    if rays is None:
        return 0
    keys = rays.keys
    sdf = volume.sdf_nearest_keys(keys).reshape(rays.shape)  # NaN: unseen or outside
    steps = rays.shape[1]
    finite = np.isfinite(sdf)
    crossing = np.zeros(sdf.shape, dtype=bool)
    crossing[:, 1:] = finite[:, :-1] & finite[:, 1:] & (sdf[:, :-1] * sdf[:, 1:] < 0)
    stop = np.where(crossing.any(axis=1), np.argmax(crossing, axis=1), steps)
    before = np.arange(steps)[None, :] < stop[:, None]
    # Rear-side samples first (few), then the box test on those only: the same samples as
    # testing the box everywhere, at a fraction of the cost.
    (rear,) = np.nonzero((before & finite & (sdf < 0)).reshape(-1))
    if not len(rear):
        return 0
    hit = rear[rays.in_box(rear, box_min_world, box_max_world)]  # finite sdf: inside the cube
    if not len(hit):
        return 0
    return len(np.unique(keys[hit]))


def occlusion_aware_gain(
    volume: VoxelGrid,
    T_world_cam: FloatArray,
    intrinsics: CameraIntrinsics,
    box_min_world: FloatArray,
    box_max_world: FloatArray,
    *,
    downsample: int = 10,
    p_free: float = 0.03,
    p_occupied: float = 0.97,
) -> float:
    """The occlusion-aware volumetric information of Delmerico et al. 2018 [bits]: over the
    samples inside the box of every ray, the entropy of the sample's voxel weighted by the
    probability that the ray reaches it, the product of (1 - P(occupied)) over the samples
    before it from where the ray enters the map's cube (module doc). Unknown voxels have
    P = 0.5, free ones ``p_free``, occupied ones ``p_occupied``; outside the cube nothing
    occludes (P = 0)."""
    rays = _march(
        volume, T_world_cam, intrinsics, box_min_world, box_max_world, downsample, from_cube=True
    )
    if rays is None:
        return 0.0
    transmit_of, entropy_of = _occupancy_tables(p_free, p_occupied)
    state = volume.padded_states()[rays.keys]  # int8: OUTSIDE (-1) reads the tables' last
    transmit = transmit_of[state].reshape(rays.shape)
    reach = np.ones(rays.shape)
    np.cumprod(transmit[:, :-1], axis=1, out=reach[:, 1:])  # reached: nothing before it hit
    (counted,) = np.nonzero(state != OUTSIDE)  # every seen or unknown voxel has entropy > 0
    counted = counted[rays.in_box(counted, box_min_world, box_max_world)]
    return float(np.dot(reach.reshape(-1)[counted], entropy_of[state[counted]]))


@functools.lru_cache(maxsize=8)
def _occupancy_tables(p_free: float, p_occupied: float) -> tuple[FloatArray, FloatArray]:
    """Indexed by the state (UNKNOWN, FREE, OCCUPIED = 0, 1, 2, and OUTSIDE = -1 the last):
    the share of a ray that passes the voxel, 1 - P(occupied), and the voxel's entropy [bits];
    read-only (built once, not per candidate view)."""
    p = np.array([0.5, p_free, p_occupied, 0.0])
    assert (UNKNOWN, FREE, OCCUPIED, OUTSIDE) == (0, 1, 2, -1)
    with np.errstate(divide="ignore", invalid="ignore"):
        entropy = -(p * np.log2(p) + (1.0 - p) * np.log2(1.0 - p))
    entropy[OUTSIDE] = 0.0
    transmit = 1.0 - p
    for table in (transmit, entropy):
        table.setflags(write=False)
    return transmit, entropy


#: Which of a box's 8 corners take each axis's maximum, in ``itertools.product`` order (the
#: last axis alternating fastest).
_CORNER_IS_MAX = np.array([[(k >> 2) & 1, (k >> 1) & 1, k & 1] for k in range(8)], dtype=bool)


#: The gains ``InfoGainPlanner.gain`` names.
GAINS = ("rear_side", "occlusion_aware")


@dataclass
class InfoGainPlanner:
    """The active_grasp policy: the candidate view with the best gain-minus-cost utility.

    Attributes:
        sphere: the view sphere (radius, lowest height).
        polar_deg: polar angles of the candidate rings, from the vertical.
        azimuth_step_deg: azimuth between candidates of a ring.
        cost_weight: weight of the normalised travel cost (0: active_grasp's constant cost).
        downsample: the gain's camera has the sensor's resolution divided by this.
        box_margin_m: the fused cloud's bounding box grown by this on every side (the unseen
            rest of the object lies around what was seen).
        revisit_deg: candidates this close (seen from the centre) to a view taken are dropped.
        intrinsics: the depth camera's (the gain's rays come from them).
        gain: ``"rear_side"`` (active_grasp's) or ``"occlusion_aware"`` (Delmerico et al.'s
            entropy weighted by visibility, :func:`occlusion_aware_gain`).
        p_free, p_occupied: the occupancy the occlusion-aware gain gives a seen free and a seen
            occupied voxel (module doc).
    """

    sphere: ViewSphere = field(default_factory=ViewSphere)
    polar_deg: tuple[float, ...] = (15.0, 30.0)
    azimuth_step_deg: float = 45.0
    cost_weight: float = 1.0
    downsample: int = 10
    box_margin_m: float = 0.02
    revisit_deg: float = 10.0
    intrinsics: CameraIntrinsics = field(default_factory=CameraIntrinsics)
    gain: str = "rear_side"
    p_free: float = 0.03
    p_occupied: float = 0.97
    name: str = "info_gain"

    def __post_init__(self) -> None:
        if not all(0 <= p < 90 for p in self.polar_deg) or not self.polar_deg:
            raise ConfigError(f"polar_deg must be angles in [0, 90) deg, got {self.polar_deg!r}")
        if not 0 < self.azimuth_step_deg <= 360:
            raise ConfigError(f"azimuth_step_deg must be in (0, 360], got {self.azimuth_step_deg}")
        require(
            self,
            nonnegative=("cost_weight", "box_margin_m", "revisit_deg"),
            integers=(("downsample", 1),),
        )
        if self.gain not in GAINS:
            raise ConfigError(f"unknown gain {self.gain!r}; valid: {', '.join(GAINS)}")
        if not 0.0 < self.p_free < 0.5 < self.p_occupied < 1.0:
            raise ConfigError(
                "p_free and p_occupied must satisfy 0 < p_free < 0.5 < p_occupied < 1 (an"
                f" unknown voxel's 0.5 between them), got {self.p_free!r}, {self.p_occupied!r}"
            )

    def candidates(self, center_world: FloatArray) -> FloatArray:
        """(K, 3) candidate camera positions about ``center_world``, ring by ring."""
        out = []
        for polar in self.polar_deg:
            for azimuth in np.arange(0.0, 360.0 - 1e-9, self.azimuth_step_deg):
                d = sphere_direction(np.radians(polar), np.radians(azimuth))
                out.append(center_world + self.sphere.radius_m * d)
        return np.array(out)

    def next_view(self, state: ExplorationState) -> PlannerDecision:
        if (missing := missing_input(state, needs_map=True)) is not None:
            return missing
        assert state.volume is not None
        t0 = time.perf_counter()
        pts = np.asarray(state.fused.points_world, dtype=np.float64)
        lo, hi = pts.min(axis=0) - self.box_margin_m, pts.max(axis=0) + self.box_margin_m
        center = (lo + hi) / 2.0
        views = self.candidates(center)
        keep = views[:, 2] >= self.sphere.min_height_m
        keep &= away_from_visited(views, center, views_taken(state), self.revisit_deg)
        if not keep.any():
            return PlannerDecision(None, "every candidate view was taken or is too low")
        views = views[keep]
        poses = [look_at(v, center) for v in views]
        gains, extra = self.gains(state, poses, lo, hi)
        costs = np.linalg.norm(views - state.T_world_cam[:3, 3], axis=1)
        utility = gains / max(gains.sum(), 1e-12) - self.cost_weight * costs / max(
            costs.sum(), 1e-12
        )
        k = int(np.argmax(utility))
        ms = (time.perf_counter() - t0) * 1e3
        info = {
            **extra,
            "candidates": len(views),
            "gain": _recorded(gains[k]),
            "gains": [_recorded(g) for g in gains],
            "candidates_world": [[round(float(c), 5) for c in v] for v in views],
            "utility": float(utility[k]),
            "target_world": views[k].tolist(),
        }
        return PlannerDecision(
            poses[k], stages_ms={self.stage_name: ms}, info=info, look_at_world=center
        )

    #: The state the decision's compute time is recorded under.
    stage_name: ClassVar[str] = "COMPUTE_INFO_GAIN"

    def gains(
        self,
        state: ExplorationState,
        poses: list[FloatArray],
        box_min_world: FloatArray,
        box_max_world: FloatArray,
    ) -> tuple[FloatArray, dict[str, Any]]:
        """(K,) gain of each candidate pose and what kind of gain it is (for the record)."""
        assert state.volume is not None
        volume, intr, n = state.volume, self.intrinsics, self.downsample
        gain_of: Callable[..., float] = rear_side_gain
        if self.gain == "occlusion_aware":
            gain_of = functools.partial(
                occlusion_aware_gain, p_free=self.p_free, p_occupied=self.p_occupied
            )
        gains = [
            gain_of(volume, T, intr, box_min_world, box_max_world, downsample=n) for T in poses
        ]
        return np.array(gains, dtype=np.float64), {"gain_kind": self.gain}


def _recorded(gain: float) -> int | float:
    """A gain as the episode records it: voxel counts as integers, bits to 4 decimals."""
    return int(gain) if float(gain).is_integer() else round(float(gain), 4)
