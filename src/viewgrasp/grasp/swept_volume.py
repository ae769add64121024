"""Does the map let the hand through? The volume a grasp sweeps, tested against a ``VoxelGrid``.

A grasp is executed as the lift test and a real Panda do it: the open hand starts
``pregrasp_distance_m`` back along its approach (hand -z), moves in to the grasp pose, and the
fingers close from ``opening_m`` onto the contacts. Everything that moves must pass through space
the camera has seen to be empty:

- **approach**: the palm and both open fingers, swept from the pre-grasp pose to the grasp pose
  (each box stretched along -z by the pre-grasp distance);
- **closing**: the gap each finger pad crosses, from its open position in to
  ``gap_start_m`` short of its contact.

That the contacts lie on the seen surface with support across the pads, and that the width is
the object's thickness there, the detector checks on the fused cloud (its pad patches), which
holds the surface to the sensor's noise. The map is not asked about them: its signed distance is
projective (measured along each camera ray, as every TSDF fused from depth images), so near a
surface seen at a grazing angle it reads several mm off, and a 2 mm wall (a cup's rim) lies
inside one voxel. Measured on YCB objects the detector found pads on, such contact tests
rejected most grasps for those reasons. What the map adds is the space the hand moves through,
which the cloud cannot tell: a finger on the far side of a box seen from one side is in space
never seen, so the thin pair across a box edge that the cloud alone accepts fails here.

The tests read the map's signed distance between voxel centres (``VoxelGrid.sdf_at``,
trilinear), not only the state of the voxel a point falls in: the fingers open 1 cm wider than
the object on each side, less than two 6.25 mm voxels, so a voxel-state test alone would call
the finger's own clearance occupied. A swept sample is **blocked** where the distance to the
observed surface is below ``clearance_m`` (or it lies behind the surface), and **unknown** where
its voxel was never seen: observed surface and unknown space both count against the swept
volume, so a finger may not go where the camera has not looked. ``max_unknown_fraction`` of the
samples may be unknown, a tolerance for single missed voxels at silhouettes; 0 is the strict
rule. Points outside the map's cube count as free (the cube holds the object; a contact outside
it fails the contact test). Samples are spaced one voxel apart on the fingers and the closing
gaps, and ``palm_spacing_voxels`` voxels apart on the palm, whose box is large.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Final, Literal

import numpy as np
import numpy.typing as npt

from .._errors import ConfigError
from .._validate import require
from ..perception.volume import VoxelGrid
from .gripper import GripperSpec

FloatArray = npt.NDArray[np.float64]
MapReason = Literal["ok", "approach_blocked", "approach_unknown"]
MAP_REASONS: Final = ("ok", "approach_blocked", "approach_unknown")


@dataclass(frozen=True)
class SweptVolumeConfig:
    """How a grasp is tested against the map ([m]; see the module doc).

    Attributes:
        pregrasp_distance_m: how far back along the approach the open hand starts.
        gap_start_m: the closing gap is tested from the open finger in to this far from the
            contact.
        clearance_m: a swept sample closer than this to the observed surface is blocked.
        max_unknown_fraction: share of the swept samples that may be unknown, in [0, 1].
        palm_spacing_voxels: sample spacing on the palm, in voxels (> 0).
    """

    pregrasp_distance_m: float = 0.10
    gap_start_m: float = 0.006
    clearance_m: float = 0.001
    max_unknown_fraction: float = 0.0
    palm_spacing_voxels: float = 2.0

    def __post_init__(self) -> None:
        require(
            self,
            positive=("gap_start_m",),
            nonnegative=("pregrasp_distance_m", "max_unknown_fraction", "clearance_m"),
        )
        if self.max_unknown_fraction > 1:
            raise ConfigError(
                f"SweptVolumeConfig.max_unknown_fraction must be in [0, 1], got"
                f" {self.max_unknown_fraction}"
            )
        require(self, positive=("palm_spacing_voxels",))


def _grid_in_box(lo: FloatArray, hi: FloatArray, spacing_m: float) -> FloatArray:
    """(K, 3) points of a grid with at most ``spacing_m`` between neighbours, corners included."""
    axes = []
    for a, b in zip(lo, hi, strict=True):
        n = max(2, math.ceil((b - a) / spacing_m) + 1)
        axes.append(np.linspace(a, b, n))
    return np.stack(np.meshgrid(*axes, indexing="ij"), axis=-1).reshape(-1, 3)


class SweptVolume:
    """Sample points of the swept volume of a gripper, in the grasp frame, cached by width and
    opening in 1 mm bins (the samples of a bin are built at its rounded width and opening)."""

    def __init__(self, gripper: GripperSpec, config: SweptVolumeConfig, voxel_m: float) -> None:
        self.gripper, self.config, self.voxel_m = gripper, config, voxel_m
        self._cache: dict[tuple[int, int], tuple[FloatArray, FloatArray]] = {}

    def samples(self, width_m: float, opening_m: float) -> tuple[FloatArray, FloatArray]:
        """(approach samples, closing-gap samples), each (K, 3) in the grasp frame."""
        key = (round(width_m / 1e-3), round(opening_m / 1e-3))  # 1 mm bins
        if key not in self._cache:
            self._cache[key] = self._build(key[0] * 1e-3, key[1] * 1e-3)
        return self._cache[key]

    def _build(self, width_m: float, opening_m: float) -> tuple[FloatArray, FloatArray]:
        cfg, v = self.config, self.voxel_m
        centers, halves = self.gripper.boxes_grasp(opening_m)
        back = np.array([0.0, 0.0, cfg.pregrasp_distance_m])
        swept = []
        for k, (c, h) in enumerate(zip(centers, halves, strict=True)):
            spacing = v * (cfg.palm_spacing_voxels if k == 0 else 1.0)
            swept.append(_grid_in_box(c - h - back, c + h, spacing))
        gaps = []
        inner, outer = width_m / 2.0 + cfg.gap_start_m, opening_m / 2.0
        if outer > inner:
            fx = self.gripper.finger_width_m / 2.0
            z0 = self.gripper.finger_base_z_m - self.gripper.grasp_target_z_m
            z1 = z0 + self.gripper.finger_length_m
            for sign in (1.0, -1.0):
                lo = np.array([-fx, min(sign * inner, sign * outer), z0])
                hi = np.array([fx, max(sign * inner, sign * outer), z1])
                gaps.append(_grid_in_box(lo, hi, v))
        gap = np.vstack(gaps) if gaps else np.zeros((0, 3))
        return np.vstack(swept), gap


def check_in_map(
    T_world_grasp: FloatArray,
    width_m: float,
    opening_m: float,
    volume: VoxelGrid,
    swept: SweptVolume,
    *,
    table_z_m: float | None = None,
) -> MapReason:
    """Why the map rejects this grasp's swept volume, or ``"ok"`` (see the module doc).

    Args:
        T_world_grasp: (4, 4) grasp pose (y closing, z approach, origin between the contacts).
        width_m, opening_m: contact distance and the fingers' opening before closing, [m].
        volume: the map's voxel states.
        swept: the gripper's swept-volume samples.
        table_z_m: samples less than ``2 clearance_m`` above this height are left to the
            detector's own table test (the map sees the table as a surface too).
    """
    _, sdf = _swept_sdf(T_world_grasp, width_m, opening_m, volume, swept, table_z_m)
    unknown = np.isnan(sdf)
    if np.any(sdf[~unknown] < swept.config.clearance_m):
        return "approach_blocked"
    if np.count_nonzero(unknown) > swept.config.max_unknown_fraction * len(sdf):
        return "approach_unknown"
    return "ok"


def unknown_in_swept(
    T_world_grasp: FloatArray,
    width_m: float,
    opening_m: float,
    volume: VoxelGrid,
    swept: SweptVolume,
    *,
    table_z_m: float | None = None,
) -> FloatArray | None:
    """(K, 3) swept samples of this grasp in unknown space, world frame [m] (what a view
    would have to show before the map can decide the grasp), or None when the map already
    rejects it on observed surface (``approach_blocked``). Arguments as for
    :func:`check_in_map`."""
    moving, sdf = _swept_sdf(T_world_grasp, width_m, opening_m, volume, swept, table_z_m)
    unknown = np.isnan(sdf)
    if np.any(sdf[~unknown] < swept.config.clearance_m):
        return None
    return moving[unknown]


def _swept_sdf(
    T_world_grasp: FloatArray,
    width_m: float,
    opening_m: float,
    volume: VoxelGrid,
    swept: SweptVolume,
    table_z_m: float | None,
) -> tuple[FloatArray, FloatArray]:
    """(K, 3) swept samples in the world frame (those near the table left out) and (K,) the
    map's signed distance at each."""
    R, t = T_world_grasp[:3, :3], T_world_grasp[:3, 3]
    approach, gap = swept.samples(width_m, opening_m)
    moving = np.vstack([approach, gap]) @ R.T + t
    if table_z_m is not None:
        moving = moving[moving[:, 2] >= table_z_m + 2.0 * swept.config.clearance_m]
    return moving, volume.sdf_at(moving)
