"""The 3D heuristic of Natarajan, Brown and Calli (2021): look where the fingers would go.

After "Aiding Grasp Synthesis for Novel Objects Using Heuristic-Based and Data-Driven Active
Vision Methods", Frontiers in Robotics and AI 2021 (``galenbr/2021ActiveVision``,
``3DheuristicPolicyService.cpp``), on viewgrasp's map:

- **Useful unknown space**: the map's unknown voxels (1 cm above the table) inside a box of
  ``finger_box_m`` = 16 x 3 x 3 cm about any seen surface point, its long side along the point's
  normal: where a finger closing on that point would have to pass. Seen points are the fused
  cloud on a ``leaf_m`` grid (1 cm: the boxes are 3 cm wide, so they still cover every voxel a
  denser cloud's would), useful voxels at most ``max_useful`` = 500 (spread evenly; the
  original scores at most ~1000 points per move).
- **Moves**: the 8 compass moves of ``step_deg`` = 20 deg on the view sphere about the fused
  centroid (up, down and sideways in polar angle and azimuth, and the four diagonals); a move
  below ``ViewSphere.min_height_m`` or within ``revisit_deg`` of a view already taken is
  dropped.
- **Score** of a move: how many useful voxels would become visible from there: the segment
  from the camera to the voxel crosses no seen surface (occupied voxel) and no other unknown
  voxel, sampled every voxel. The best move wins (ties: the first in compass order, up first).
  With no useful voxel left the heuristic walks sideways (azimuth +20 deg) as its fallback.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field

import numpy as np
import numpy.typing as npt

from .._errors import ConfigError
from .._validate import require
from ..geometry import look_at
from ..perception.fusion import voxel_keys
from ..perception.volume import OCCUPIED, UNKNOWN, VoxelGrid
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

#: Compass moves (polar, azimuth) in steps: up (towards the pole) first, then clockwise.
COMPASS: tuple[tuple[int, int], ...] = ((-1, 0), (-1, 1), (0, 1), (1, 1), (1, 0), (1, -1))
COMPASS += ((0, -1), (-1, -1))


def useful_unknown(
    volume: VoxelGrid,
    points_world: FloatArray,
    normals_world: FloatArray,
    box_m: tuple[float, float, float],
    *,
    min_z_m: float,
) -> FloatArray:
    """(K, 3) centres of unknown voxels within a finger box (long side ``box_m[0]`` along the
    normal, ``box_m[1]``, ``box_m[2]`` across) about any of the (N, 3) points, above
    ``min_z_m``. Each box is sampled on a lattice of voxel spacing (faster than a radius search
    over the unknown voxels: a 16 cm box holds a few hundred voxels, its bounding ball ~9000)."""
    if not len(points_world):
        return np.zeros((0, 3))
    step = volume.voxel_m

    def offsets(size: float) -> FloatArray:
        k = max(1, int(np.floor(size / 2.0 / step)))
        return np.arange(-k, k + 1, dtype=np.float64) * step

    along, across_u, across_v = offsets(box_m[0]), offsets(box_m[1]), offsets(box_m[2])
    n = normals_world
    helper = np.where(np.abs(n[:, :1]) < 0.9, [[1.0, 0.0, 0.0]], [[0.0, 1.0, 0.0]])
    u = np.cross(n, helper)
    u /= np.maximum(np.linalg.norm(u, axis=1, keepdims=True), 1e-12)
    v = np.cross(n, u)
    # Marked on the map's grid with a one-voxel border (where every outside sample falls).
    in_a_box = np.zeros(int(np.prod(volume.padded_shape)), dtype=bool)
    # A few points at a time, so the samples stay in the cache. Each sample is
    # ((p + a n) + b u) + c v, summed in that order, one world axis at a time (contiguous
    # columns for ``padded_keys_xyz``); the terms are broadcast along the lattice axes (a
    # slowest), so each product is computed once per point and offset, not per sample.
    per_point = len(along) * len(across_u) * len(across_v)
    chunk = max(1, 8_192 // per_point)
    for s in range(0, len(points_world), chunk):
        sl = slice(s, s + chunk)
        columns = []
        for axis in range(3):
            rows = along[None, :] * n[sl, None, axis] + points_world[sl, None, axis]  # (P, A)
            rows_u = rows[:, :, None] + across_u[None, None, :] * u[sl, None, None, axis]
            cv = across_v[None, :] * v[sl, None, axis]  # (P, C)
            columns.append(rows_u[:, :, :, None] + cv[:, None, None, :])  # (P, A, B, C)
        in_a_box[volume.padded_keys_xyz(*columns, overwrite=True).reshape(-1)] = True
    in_a_box &= volume.padded_states() == UNKNOWN  # (the border is OUTSIDE)
    centers = volume.padded_centers_world(in_a_box)
    return np.asarray(centers[centers[:, 2] >= min_z_m], dtype=np.float64)


def padded_blocking(volume: VoxelGrid) -> npt.NDArray[np.bool_]:
    """Flat over the map's padded grid (``padded_keys``): whether a voxel blocks a view
    (occupied or unknown; the border outside the cube does not)."""
    states = volume.padded_states()
    return np.asarray((states == OCCUPIED) | (states == UNKNOWN))


def visible_count(
    volume: VoxelGrid,
    eye_world: FloatArray,
    targets_world: FloatArray,
    blocking: npt.NDArray[np.bool_] | None = None,
) -> int:
    """How many of the (K, 3) voxel centres a camera at ``eye_world`` would see: the segment to
    each crosses no occupied and no other unknown voxel (its own voxel and the one before it
    excepted, sampled once per voxel). ``blocking``: ``padded_blocking(volume)``, when a caller
    counts for several cameras."""
    if not len(targets_world):
        return 0
    step = volume.voxel_m
    length = np.linalg.norm(targets_world - eye_world, axis=1)
    # Outside the map's cube nothing blocks: start where the first segment enters it.
    lo = volume.origin_world
    hi = lo + np.array(volume.states.shape) * step
    dirs = (targets_world - eye_world) / np.maximum(length[:, None], 1e-12)
    with np.errstate(divide="ignore", invalid="ignore"):
        t1, t2 = (lo - eye_world) / dirs, (hi - eye_world) / dirs
    enter = np.nan_to_num(np.minimum(t1, t2), nan=-np.inf).max(axis=1)
    start = max(float(enter.min()), 0.0)
    n = max(int(np.ceil((length.max() - start) / step)), 1)
    # Sample every voxel along each segment; stop 1.5 voxels short of the target.
    s = start + np.arange(n)[None, :] * step  # (1, n) distances from the eye
    valid = s < (length[:, None] - 1.5 * step)
    columns = [eye_world[axis] + dirs[:, None, axis] * s for axis in range(3)]  # (K, n) each
    if blocking is None:
        blocking = padded_blocking(volume)
    blocked = valid & blocking[volume.padded_keys_xyz(*columns, overwrite=True)]
    return int(np.count_nonzero(~blocked.any(axis=1)))


@dataclass
class Heuristic3DPlanner:
    """Natarajan, Brown and Calli's 3D heuristic: the compass move that reveals most of the
    unknown space where fingers would go (module doc)."""

    sphere: ViewSphere = field(default_factory=ViewSphere)
    step_deg: float = 20.0
    finger_box_m: tuple[float, float, float] = (0.16, 0.03, 0.03)
    leaf_m: float = 0.01
    max_useful: int = 500
    revisit_deg: float = 10.0
    name: str = "heuristic3d"

    def __post_init__(self) -> None:
        if not 0 < self.step_deg < 90:
            raise ConfigError(f"step_deg must be in (0, 90) deg, got {self.step_deg}")
        if len(self.finger_box_m) != 3 or not all(v > 0 for v in self.finger_box_m):
            raise ConfigError(f"finger_box_m needs 3 sizes > 0 m, got {self.finger_box_m!r}")
        require(
            self,
            positive=("leaf_m",),
            nonnegative=("revisit_deg",),
            integers=(("max_useful", 1),),
        )

    def moves(self, eye_world: FloatArray, center_world: FloatArray) -> FloatArray:
        """(8, 3) camera positions of the compass moves from ``eye_world``, in ``COMPASS``
        order, on the view sphere about ``center_world`` (a move over the pole comes down on
        the other side)."""
        rel = eye_world - center_world
        r = self.sphere.radius_m
        polar = np.arccos(np.clip(rel[2] / max(np.linalg.norm(rel), 1e-12), -1.0, 1.0))
        azimuth = np.arctan2(rel[1], rel[0])
        step = np.radians(self.step_deg)
        out = []
        for dp, da in COMPASS:
            p, a = polar + dp * step, azimuth + da * step
            if p < 0:
                p, a = -p, a + np.pi
            out.append(center_world + r * sphere_direction(p, a))
        return np.array(out)

    def next_view(self, state: ExplorationState) -> PlannerDecision:
        if (missing := missing_input(state, needs_map=True)) is not None:
            return missing
        assert state.volume is not None
        t0 = time.perf_counter()
        all_pts = np.asarray(state.fused.points_world, dtype=np.float64)
        all_nrm = np.asarray(state.fused.normals_world, dtype=np.float64)
        # One seen point per leaf cell (the first), with its normal.
        # (voxel_keys sort as the (x, y, z) cell rows do: the same points in the same order as
        # a unique over the rows, at a tenth of its time.)
        _, first = np.unique(voxel_keys(all_pts, self.leaf_m), return_index=True)
        pts, nrm = all_pts[first], all_nrm[first]
        nrm = nrm / np.maximum(np.linalg.norm(nrm, axis=1, keepdims=True), 1e-12)
        center = all_pts.mean(axis=0)
        useful = useful_unknown(state.volume, pts, nrm, self.finger_box_m, min_z_m=0.01)
        if len(useful) > self.max_useful:
            useful = useful[np.linspace(0, len(useful) - 1, self.max_useful).astype(int)]
        eye = state.T_world_cam[:3, 3]
        moves = self.moves(eye, center)
        ok = moves[:, 2] >= self.sphere.min_height_m
        ok &= away_from_visited(moves, center, views_taken(state), self.revisit_deg)
        if not ok.any():
            return PlannerDecision(None, "every compass move was taken or is too low")
        volume = state.volume
        blocking = padded_blocking(volume)
        scores = np.array(
            [
                visible_count(volume, m, useful, blocking) if k else -1
                for m, k in zip(moves, ok, strict=True)
            ]
        )
        best = int(np.argmax(scores))
        fallback = ""
        if scores[best] <= 0:
            sideways = COMPASS.index((0, 1))
            best = sideways if ok[sideways] else int(np.flatnonzero(ok)[0])
            fallback = "no useful unknown space visible: the sideways move"
        target = moves[best]
        info = {
            "useful_voxels": len(useful),
            "scores": [int(s) for s in scores],
            "candidates_world": [[round(float(c), 5) for c in m] for m in moves],
            "move": list(COMPASS[best]),
            "target_world": target.tolist(),
        }
        if fallback:
            info["fallback"] = fallback
        ms = (time.perf_counter() - t0) * 1e3
        return PlannerDecision(
            look_at(target, center), stages_ms={"COMPUTE_HEURISTIC": ms}, info=info,
            look_at_world=center,
        )  # fmt: skip
