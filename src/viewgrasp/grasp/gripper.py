"""The Franka Panda gripper as boxes, and the collision test of a gripper pose (seed IV-F).

Hand frame (``panda_hand``): z = approach (palm towards fingertips), y = closing direction (the
fingers move along +-y), x = y x z. The grasp frame is the hand frame moved ``grasp_target_z_m``
along z (``panda_grasptarget``); its origin is the midpoint of the contacts. Box sizes come from
the collision meshes of ``pybullet_data``'s ``franka_panda/panda.urdf``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

from .._errors import ConfigError
from .._validate import is_number, require

FloatArray = npt.NDArray[np.float64]

#: Signs of the 8 corners of a box about its centre, indexed 4 ix + 2 iy + iz.
BOX_CORNER_SIGNS = np.array([[x, y, z] for x in (-1, 1) for y in (-1, 1) for z in (-1, 1)], float)


@dataclass(frozen=True)
class GripperSpec:
    """Sizes of a parallel-jaw gripper as boxes in its hand frame, [m]. Defaults: Panda.

    The defaults are the one source of the Panda's dimensions, to 0.1 mm: the finger boxes are
    the bounds of ``meshes/collision/finger.obj``; the finger joint origin, its 0-0.04 m limit
    (per finger) and the grasp target come from ``panda.urdf``; the palm box is the bounds of
    ``hand.obj`` made symmetric about the hand z axis (it covers it).

    Attributes:
        max_opening_m: largest distance between the finger pads.
        finger_width_m: finger pad extent along hand x.
        finger_thickness_m: finger extent along the closing axis (hand y), outward of its pad.
        finger_length_m: finger extent along the approach (hand z).
        finger_base_z_m: hand z where the fingers start (the finger joints' origin).
        palm_half_extents_m: (x, y, z) half sizes of the box bounding the hand, centred on the
            hand z axis.
        palm_center_z_m: hand z of that box's centre.
        grasp_target_z_m: hand z of the grasp target, between the finger pads.
        pad_width_m: along hand x, and pad_length_m: along hand z, of the flat face of a finger
            that defines the opening (the vertices of ``finger.obj`` on its inner plane); the pad
            ends at the fingertip. The rest of the finger is set back (1.5 mm or more).
    """

    max_opening_m: float = 0.08
    finger_width_m: float = 0.021
    finger_thickness_m: float = 0.0264
    finger_length_m: float = 0.0538
    finger_base_z_m: float = 0.0584
    palm_half_extents_m: tuple[float, float, float] = (0.0316, 0.104, 0.046)
    palm_center_z_m: float = 0.02
    grasp_target_z_m: float = 0.105
    pad_width_m: float = 0.0174
    pad_length_m: float = 0.0177

    def __post_init__(self) -> None:
        require(
            self,
            positive=(
                *("max_opening_m", "finger_width_m", "finger_thickness_m", "finger_length_m"),
                *("finger_base_z_m", "grasp_target_z_m", "pad_width_m", "pad_length_m"),
            ),
            finite=("palm_center_z_m",),
        )
        half = tuple(self.palm_half_extents_m)
        if len(half) != 3 or not all(is_number(v) and v > 0 for v in half):
            raise ConfigError(f"GripperSpec.palm_half_extents_m needs 3 numbers > 0, got {half!r}")
        object.__setattr__(self, "palm_half_extents_m", tuple(float(v) for v in half))
        tip = self.finger_base_z_m + self.finger_length_m
        if self.pad_width_m > self.finger_width_m or self.pad_length_m > self.finger_length_m:
            raise ConfigError(
                f"GripperSpec pads ({self.pad_width_m} x {self.pad_length_m}) must fit on the"
                f" finger ({self.finger_width_m} x {self.finger_length_m})"
            )
        if not self.finger_base_z_m < self.grasp_target_z_m <= tip:
            raise ConfigError(
                f"GripperSpec.grasp_target_z_m ({self.grasp_target_z_m}) must lie between the"
                f" finger base ({self.finger_base_z_m}) and the fingertips ({tip})"
            )

    @classmethod
    def panda(cls) -> GripperSpec:
        """The Franka Panda hand: the defaults (``tests/test_gripper.py`` checks them against
        the collision meshes and joints of pybullet_data's ``franka_panda`` files)."""
        return cls()

    @property
    def fingertip_z_grasp_m(self) -> float:
        """Grasp-frame z of the fingertips, where the pads end, [m]."""
        return self.finger_base_z_m + self.finger_length_m - self.grasp_target_z_m

    def tips_clear_back_m(self, room_m: float) -> float:
        """How far the hand is held back along its approach, to the next 0.1 mm, so that from
        straight above the fingertips stay clear of a surface ``room_m`` below the contacts
        (0 when they already do), [m]."""
        return math.ceil(max(0.0, self.fingertip_z_grasp_m - room_m) * 1e4) / 1e4

    def pad_grid_grasp(self, opening_m: float, n: int = 7) -> tuple[FloatArray, FloatArray]:
        """(n * n, 3) points on the left (+y) and right (-y) finger pads at ``opening_m``,
        in the grasp frame: an n x n grid over each pad face, edges included, [m]."""
        tip = self.fingertip_z_grasp_m
        xs = np.linspace(-self.pad_width_m / 2.0, self.pad_width_m / 2.0, n)
        zs = np.linspace(tip - self.pad_length_m, tip, n)
        gx, gz = (g.ravel() for g in np.meshgrid(xs, zs, indexing="ij"))
        y = np.full_like(gx, opening_m / 2.0)
        return np.column_stack([gx, y, gz]), np.column_stack([gx, -y, gz])

    def boxes_grasp(self, opening_m: float) -> tuple[FloatArray, FloatArray]:
        """Palm, left and right finger boxes at ``opening_m``, in the grasp frame.

        Returns:
            centers (3, 3) and half extents (3, 3), rows palm / left (+y) / right (-y), [m].
        """
        t, half_len = self.finger_thickness_m, self.finger_length_m / 2.0
        fy = opening_m / 2.0 + t / 2.0
        fz = self.finger_base_z_m + half_len - self.grasp_target_z_m
        pz = self.palm_center_z_m - self.grasp_target_z_m
        centers = np.array([[0.0, 0.0, pz], [0.0, fy, fz], [0.0, -fy, fz]])
        finger_half = [self.finger_width_m / 2.0, t / 2.0, half_len]
        return centers, np.array([self.palm_half_extents_m, finger_half, finger_half])


def _any_point_in_boxes(points: FloatArray, centers: FloatArray, halves: FloatArray) -> bool:
    """Whether any of (N, 3) points lies inside (or on) any of the boxes, same frame."""
    return any(
        bool(np.all(np.abs(points - c) <= h, axis=1).any())
        for c, h in zip(centers, halves, strict=True)
    )


def gripper_collides(
    T_world_grasp: npt.ArrayLike,
    *,
    opening_m: float,
    gripper: GripperSpec,
    points_world: npt.ArrayLike,
    table_z_m: float = 0.0,
    table_clearance_m: float = 0.0,
) -> str | None:
    """Why the gripper at this pose would collide, or ``None`` when it is clear.

    Args:
        T_world_grasp: (4, 4) grasp pose (origin at the grasp target, axes as the hand frame).
        opening_m: distance between the finger pads, [m], in (0, ``gripper.max_opening_m``].
        gripper: box model of the gripper.
        points_world: (N, 3) obstacle points (the fused cloud), world frame, [m].
        table_z_m: height of the table top, world z, [m].
        table_clearance_m: how far above the table every box corner must stay, [m].

    Returns:
        ``"table"`` when a corner of the palm or a finger box is below ``table_z_m +
        table_clearance_m``; ``"cloud"`` when a point lies inside (or on) the palm or a finger
        box; ``None`` otherwise.
    """
    T = np.asarray(T_world_grasp, dtype=np.float64)
    if T.shape != (4, 4) or not np.all(np.isfinite(T)):
        raise ConfigError(f"T_world_grasp must be a finite (4, 4) matrix, got shape {T.shape}")
    if not 0 < opening_m <= gripper.max_opening_m + 1e-12:
        raise ConfigError(f"opening_m must be in (0, {gripper.max_opening_m}], got {opening_m}")
    centers, halves = gripper.boxes_grasp(opening_m)
    corners = box_corners(centers, halves)
    if (corners @ T[2, :3] + T[2, 3]).min() < table_z_m + table_clearance_m:
        return "table"
    pts = np.asarray(points_world, dtype=np.float64).reshape(-1, 3)
    if _any_point_in_boxes((pts - T[:3, 3]) @ T[:3, :3], centers, halves):
        return "cloud"
    return None


def patch_lines(points_a: FloatArray, points_b: FloatArray) -> FloatArray:
    """(K, 3) unit lines from each of (A, 3) points of one pad's contact patch to each of (B, 3)
    of the other's (a-major order; coincident pairs left out): the lines two patch contacts can
    squeeze along, for the seat tests' ``seat_line = "best"``."""
    lines = (points_b[None, :, :] - points_a[:, None, :]).reshape(-1, 3)
    lengths = np.linalg.norm(lines, axis=1)
    ok = lengths > 1e-12
    return np.asarray(lines[ok] / lengths[ok, None])


def box_corners(centers: FloatArray, halves: FloatArray) -> FloatArray:
    """(8 B, 3) corners of B axis-aligned boxes given by (B, 3) centres and half extents, box by
    box, corners in ``BOX_CORNER_SIGNS`` order (frame of the inputs)."""
    return (centers[:, None, :] + BOX_CORNER_SIGNS[None] * halves[:, None, :]).reshape(-1, 3)
