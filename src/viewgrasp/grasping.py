"""Antipodal grasp regions on a fused cloud, and the gripper checks of seed III-A / IV-F.

The seed's rule (III-A, IV-F): down-sample the object cloud on a voxel grid, estimate surface
normals, and call two points a grasp region when the angle between their normals plus the angle
between one normal and the line joining them is at least 300 deg (both ideally 180 deg), and the
points are no further apart than the gripper opens. Then "look to see if we can reach the point
and if there would be any collisions": here a gripper pose is sought whose palm and finger boxes
stay above the table and contain no cloud point.

Hand frame (Franka Panda ``panda_hand``): z = approach (palm towards fingertips), y = closing
direction (the fingers move along +-y), x = y x z. The grasp frame is the hand frame moved
``grasp_target_z_m`` along z (``panda_grasptarget``); its origin is the midpoint of the contacts.
"""

from __future__ import annotations

import functools
import math
import xml.etree.ElementTree as ET
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Protocol, runtime_checkable

import numpy as np
import numpy.typing as npt
from scipy.spatial import cKDTree

from ._errors import ConfigError, PerceptionError
from ._o3d import o3d
from .fusion import FusedCloud, voxel_keys
from .geometry import make_pose, matrix_to_quat_wxyz

FloatArray = npt.NDArray[np.float64]

#: Fewer valid points than this and a detector returns no grasp (no normals can be trusted).
MIN_POINTS = 10
_WORLD_UP = np.array([0.0, 0.0, 1.0])


def _check_positive(owner: str, **values: float) -> None:
    for name, value in values.items():
        if not (isinstance(value, int | float) and math.isfinite(value) and value > 0):
            raise ConfigError(f"{owner}.{name} must be a finite number > 0, got {value!r}")


@dataclass(frozen=True)
class GripperSpec:
    """Sizes of a parallel-jaw gripper as boxes in its hand frame, [m].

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
    """

    max_opening_m: float = 0.08
    finger_width_m: float = 0.021
    finger_thickness_m: float = 0.0264
    finger_length_m: float = 0.0538
    finger_base_z_m: float = 0.0584
    palm_half_extents_m: tuple[float, float, float] = (0.0316, 0.104, 0.046)
    palm_center_z_m: float = 0.02
    grasp_target_z_m: float = 0.105

    def __post_init__(self) -> None:
        _check_positive(
            "GripperSpec",
            max_opening_m=self.max_opening_m,
            finger_width_m=self.finger_width_m,
            finger_thickness_m=self.finger_thickness_m,
            finger_length_m=self.finger_length_m,
            finger_base_z_m=self.finger_base_z_m,
            grasp_target_z_m=self.grasp_target_z_m,
        )
        half = tuple(self.palm_half_extents_m)
        if len(half) != 3:
            raise ConfigError(f"GripperSpec.palm_half_extents_m needs 3 values, got {half!r}")
        _check_positive(
            "GripperSpec", **{f"palm_half_extents_m[{i}]": v for i, v in enumerate(half)}
        )
        object.__setattr__(self, "palm_half_extents_m", tuple(float(v) for v in half))
        if not math.isfinite(self.palm_center_z_m):
            raise ConfigError(
                f"GripperSpec.palm_center_z_m must be finite, got {self.palm_center_z_m}"
            )
        tip = self.finger_base_z_m + self.finger_length_m
        if not self.finger_base_z_m < self.grasp_target_z_m <= tip:
            raise ConfigError(
                f"GripperSpec.grasp_target_z_m ({self.grasp_target_z_m}) must lie between the"
                f" finger base ({self.finger_base_z_m}) and the fingertips ({tip})"
            )

    @classmethod
    @functools.cache
    def panda(cls) -> GripperSpec:
        """The Franka Panda hand, measured from pybullet_data's ``franka_panda`` collision meshes.

        Finger boxes are the bounds of ``meshes/collision/finger.obj``; the finger joint origin and
        the 0-0.04 m joint limit (per finger) come from ``panda.urdf``; the palm box is the
        bounds of ``hand.obj`` made symmetric about the hand z axis (it covers the mesh).
        """
        import pybullet_data
        import trimesh

        root = Path(pybullet_data.getDataPath()) / "franka_panda"
        urdf = ET.parse(root / "panda.urdf").getroot()

        def joint(name: str) -> ET.Element:
            found = urdf.find(f"joint[@name='{name}']")
            if found is None:  # pragma: no cover - the file ships with pybullet
                raise ConfigError(f"joint {name!r} not found in {root / 'panda.urdf'}")
            return found

        def origin_z(j: ET.Element) -> float:
            origin = j.find("origin")
            xyz = origin.get("xyz", "0 0 0") if origin is not None else "0 0 0"
            return float(xyz.split()[2])

        finger_joint = joint("panda_finger_joint1")
        limit = finger_joint.find("limit")
        upper = float(limit.get("upper", "0.04")) if limit is not None else 0.04
        lo_f, hi_f = trimesh.load(root / "meshes/collision/finger.obj", force="mesh").bounds
        lo_h, hi_h = trimesh.load(root / "meshes/collision/hand.obj", force="mesh").bounds
        return cls(
            max_opening_m=2.0 * upper,
            finger_width_m=float(hi_f[0] - lo_f[0]),
            finger_thickness_m=float(hi_f[1]),
            finger_length_m=float(hi_f[2]),
            finger_base_z_m=origin_z(finger_joint),
            palm_half_extents_m=(
                float(max(-lo_h[0], hi_h[0])),
                float(max(-lo_h[1], hi_h[1])),
                float(hi_h[2] - lo_h[2]) / 2.0,
            ),
            palm_center_z_m=float(hi_h[2] + lo_h[2]) / 2.0,
            grasp_target_z_m=origin_z(joint("panda_grasptarget_hand")),
        )

    def boxes_hand(self, opening_m: float) -> tuple[FloatArray, FloatArray]:
        """Palm, left and right finger boxes at ``opening_m``, hand frame.

        Returns:
            centers (3, 3) and half extents (3, 3), rows palm / left (+y) / right (-y), [m].
        """
        t, half_len = self.finger_thickness_m, self.finger_length_m / 2.0
        fy = opening_m / 2.0 + t / 2.0
        fz = self.finger_base_z_m + half_len
        centers = np.array([[0.0, 0.0, self.palm_center_z_m], [0.0, fy, fz], [0.0, -fy, fz]])
        finger_half = [self.finger_width_m / 2.0, t / 2.0, half_len]
        halves = np.array([self.palm_half_extents_m, finger_half, finger_half])
        return centers, halves


def _box_corners(centers: FloatArray, halves: FloatArray) -> FloatArray:
    """(8 * B, 3) corners of B axis-aligned boxes."""
    signs = np.array([[sx, sy, sz] for sx in (-1, 1) for sy in (-1, 1) for sz in (-1, 1)], float)
    return (centers[:, None, :] + signs[None, :, :] * halves[:, None, :]).reshape(-1, 3)


def _any_point_in_boxes(points: FloatArray, centers: FloatArray, halves: FloatArray) -> bool:
    """Whether any of (N, 3) points lies inside (or on) any of the boxes, same frame."""
    inside = np.all(np.abs(points[:, None, :] - centers[None, :, :]) <= halves[None], axis=2)
    return bool(inside.any())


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
        table_clearance_m``; ``"cloud"`` when a point lies inside the palm or a finger box;
        ``None`` otherwise.
    """
    T = np.asarray(T_world_grasp, dtype=np.float64)
    if T.shape != (4, 4) or not np.all(np.isfinite(T)):
        raise ConfigError(f"T_world_grasp must be a finite (4, 4) matrix, got shape {T.shape}")
    if not 0 < opening_m <= gripper.max_opening_m + 1e-12:
        raise ConfigError(f"opening_m must be in (0, {gripper.max_opening_m}], got {opening_m}")
    centers, halves = gripper.boxes_hand(opening_m)
    centers = centers - np.array([0.0, 0.0, gripper.grasp_target_z_m])  # grasp frame
    corners_world = _box_corners(centers, halves) @ T[:3, :3].T + T[:3, 3]
    if corners_world[:, 2].min() < table_z_m + table_clearance_m:
        return "table"
    pts = np.asarray(points_world, dtype=np.float64).reshape(-1, 3)
    if len(pts) and _any_point_in_boxes((pts - T[:3, 3]) @ T[:3, :3], centers, halves):
        return "cloud"
    return None


def _vec3(name: str, value: npt.ArrayLike) -> FloatArray:
    a = np.array(value, dtype=np.float64)
    if a.shape != (3,) or not np.all(np.isfinite(a)):
        raise ConfigError(f"Grasp.{name} must be 3 finite numbers, got {value!r}")
    a.setflags(write=False)
    return a


@dataclass(frozen=True, eq=False)
class Grasp:
    """A two-finger grasp: contacts on the object and a collision-free gripper pose.

    Arrays are copied and read-only. Equality is identity (arrays have no single truth value).

    Attributes:
        contact_a_world: (3,) contact of the right finger (-y side), world frame, [m].
        contact_b_world: (3,) contact of the left finger (+y side), world frame, [m].
        normal_a_world: (3,) outward unit surface normal at contact a.
        normal_b_world: (3,) outward unit surface normal at contact b.
        width_m: distance between the contacts, [m].
        quality_deg: the seed's quality, angle between normals + folded alignment, [deg] (<= 360).
        T_world_grasp: (4, 4) grasp pose; origin at the contacts' midpoint, y along b - a,
            z = approach, x = y x z.
        opening_m: finger opening the collision check used, [m].
        grasp_target_z_m: hand z of the grasp target (``GripperSpec.grasp_target_z_m``), [m].
    """

    contact_a_world: FloatArray
    contact_b_world: FloatArray
    normal_a_world: FloatArray
    normal_b_world: FloatArray
    width_m: float
    quality_deg: float
    T_world_grasp: FloatArray
    opening_m: float
    grasp_target_z_m: float = 0.105

    def __post_init__(self) -> None:
        for name in ("contact_a_world", "contact_b_world", "normal_a_world", "normal_b_world"):
            object.__setattr__(self, name, _vec3(name, getattr(self, name)))
        for name in ("normal_a_world", "normal_b_world"):
            if abs(float(np.linalg.norm(getattr(self, name))) - 1.0) > 1e-6:
                raise ConfigError(f"Grasp.{name} must be a unit vector, got {getattr(self, name)}")
        T = np.array(self.T_world_grasp, dtype=np.float64)
        if T.shape != (4, 4) or not np.all(np.isfinite(T)):
            raise ConfigError(f"Grasp.T_world_grasp must be a finite (4, 4) matrix, got {T.shape}")
        R = T[:3, :3]
        if not np.allclose(R.T @ R, np.eye(3), atol=1e-6) or np.linalg.det(R) < 0:
            raise ConfigError("Grasp.T_world_grasp must hold a rotation (orthonormal, det +1)")
        if not np.allclose(T[3], [0.0, 0.0, 0.0, 1.0]):
            raise ConfigError("Grasp.T_world_grasp's last row must be (0, 0, 0, 1)")
        T.setflags(write=False)
        object.__setattr__(self, "T_world_grasp", T)
        for name in ("width_m", "quality_deg", "opening_m", "grasp_target_z_m"):
            value = float(getattr(self, name))
            if not math.isfinite(value) or value < 0:
                raise ConfigError(f"Grasp.{name} must be finite and >= 0, got {value}")
            object.__setattr__(self, name, value)

    @property
    def T_world_hand(self) -> FloatArray:
        """(4, 4) pose of the hand (``panda_hand``): the grasp pose moved back along approach."""
        return self.T_world_grasp @ make_pose(np.eye(3), [0.0, 0.0, -self.grasp_target_z_m])

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready plain lists and floats; the pose also as position + ``quat_wxyz``."""
        return {
            "contact_a_world": self.contact_a_world.tolist(),
            "contact_b_world": self.contact_b_world.tolist(),
            "normal_a_world": self.normal_a_world.tolist(),
            "normal_b_world": self.normal_b_world.tolist(),
            "width_m": self.width_m,
            "quality_deg": self.quality_deg,
            "opening_m": self.opening_m,
            "grasp_target_z_m": self.grasp_target_z_m,
            "T_world_grasp": self.T_world_grasp.tolist(),
            "position_world": self.T_world_grasp[:3, 3].tolist(),
            "quat_wxyz": list(matrix_to_quat_wxyz(self.T_world_grasp[:3, :3])),
        }

    @classmethod
    def from_dict(cls, data: dict[str, Any]) -> Grasp:
        """Inverse of :meth:`to_dict` (the pose is read from ``T_world_grasp``)."""
        try:
            return cls(
                **{
                    k: data[k]
                    for k in (
                        "contact_a_world",
                        "contact_b_world",
                        "normal_a_world",
                        "normal_b_world",
                        "width_m",
                        "quality_deg",
                        "T_world_grasp",
                        "opening_m",
                    )
                },
                grasp_target_z_m=data.get("grasp_target_z_m", 0.105),
            )
        except KeyError as exc:
            raise ConfigError(f"a grasp record lacks the field {exc.args[0]!r}") from None


def estimate_normals(
    points_world: npt.ArrayLike,
    viewpoints_world: npt.ArrayLike,
    *,
    radius_m: float,
    max_nn: int,
) -> FloatArray:
    """Unit surface normals, each flipped to face the camera that saw its point.

    Open3D's PCA normals over a hybrid neighbourhood (``max_nn`` nearest within ``radius_m``);
    a normal n at p is flipped when ``dot(n, viewpoint - p) < 0``. Inputs are not modified.

    Args:
        points_world: (N, 3) finite points, world frame, [m].
        viewpoints_world: (N, 3) camera position each point was seen from, world frame, [m].
        radius_m: neighbourhood radius, [m].
        max_nn: at most this many neighbours (>= 3).

    Returns:
        (N, 3) float64 outward unit normals, world frame.
    """
    _check_positive("estimate_normals", radius_m=radius_m)
    if isinstance(max_nn, bool) or not isinstance(max_nn, int | np.integer) or max_nn < 3:
        raise ConfigError(f"estimate_normals.max_nn must be an integer >= 3, got {max_nn!r}")
    pts = np.array(points_world, dtype=np.float64).reshape(-1, 3)
    vps = np.asarray(viewpoints_world, dtype=np.float64)
    if vps.shape != pts.shape:
        raise PerceptionError(f"need one viewpoint per point: {vps.shape} vs {pts.shape}")
    if not (np.all(np.isfinite(pts)) and np.all(np.isfinite(vps))):
        raise PerceptionError("points and viewpoints must be finite (drop NaN points first)")
    if len(pts) == 0:
        return np.zeros((0, 3))
    pcd = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(pts))
    pcd.estimate_normals(
        search_param=o3d.geometry.KDTreeSearchParamHybrid(
            radius=float(radius_m), max_nn=int(max_nn)
        )
    )
    normals = np.array(pcd.normals, dtype=np.float64)
    flip = np.einsum("ij,ij->i", normals, vps - pts) < 0
    normals[flip] *= -1.0
    return normals


@runtime_checkable
class GraspDetector(Protocol):
    """Finds grasps on a fused cloud; the state machine and benchmark use only this."""

    name: str

    def detect(self, cloud: FusedCloud) -> list[Grasp]:
        """Collision-free grasps, best first; ``[]`` when there is none (never raises for a
        small or empty cloud)."""
        ...


@dataclass(frozen=True)
class ReportDetectorConfig:
    """Settings of :class:`ReportDetector`; lengths in [m], angles in [deg].

    Attributes:
        leaf_m: voxel edge of the grasp cloud. The seed uses 0.01 m; 0.005 m keeps a 2 cm knife
            handle at 4+ voxels across, so its two sides get distinct points and normals.
        normal_radius_m: neighbourhood radius of the normals (about 3 leaves).
        normal_max_nn: at most this many neighbours per normal.
        quality_threshold_deg: the seed's 300 deg; quality is at most 360.
        min_width_m: contacts closer than this are one surface, not a grasp.
        width_margin_m: contacts must be at most ``max_opening - width_margin_m`` apart.
        finger_clearance_m: free space on each side of the object when closing:
            opening = min(width + 2 * clearance, max opening).
        max_candidates: best-quality pairs to try for a collision-free pose.
        num_approaches: approach directions tried per pair, evenly about the closing axis.
        table_z_m: table top height, world z.
        table_clearance_m: gripper boxes must stay this far above the table.
    """

    leaf_m: float = 0.005
    normal_radius_m: float = 0.015
    normal_max_nn: int = 30
    quality_threshold_deg: float = 300.0
    min_width_m: float = 0.005
    width_margin_m: float = 0.002
    finger_clearance_m: float = 0.01
    max_candidates: int = 50
    num_approaches: int = 16
    table_z_m: float = 0.0
    table_clearance_m: float = 0.005

    def __post_init__(self) -> None:
        _check_positive(
            "ReportDetectorConfig",
            leaf_m=self.leaf_m,
            normal_radius_m=self.normal_radius_m,
            min_width_m=self.min_width_m,
        )
        for name in ("width_margin_m", "finger_clearance_m", "table_clearance_m"):
            value = getattr(self, name)
            if not (isinstance(value, int | float) and math.isfinite(value) and value >= 0):
                raise ConfigError(
                    f"ReportDetectorConfig.{name} must be finite and >= 0, got {value!r}"
                )
        if not math.isfinite(self.table_z_m):
            raise ConfigError(
                f"ReportDetectorConfig.table_z_m must be finite, got {self.table_z_m}"
            )
        if not 0 < self.quality_threshold_deg <= 360:
            raise ConfigError(
                "ReportDetectorConfig.quality_threshold_deg must be in (0, 360] (the seed uses"
                f" 300), got {self.quality_threshold_deg}"
            )
        for name, low in (("normal_max_nn", 3), ("max_candidates", 1), ("num_approaches", 1)):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, int) or value < low:
                raise ConfigError(
                    f"ReportDetectorConfig.{name} must be an integer >= {low}, got {value!r}"
                )


def _downsample(
    points: FloatArray, viewpoints: FloatArray, leaf_m: float
) -> tuple[FloatArray, FloatArray]:
    """Voxel-grid centroids of points and of their viewpoints, (M, 3) each."""
    _, inverse, counts = np.unique(
        voxel_keys(points, leaf_m), return_inverse=True, return_counts=True
    )
    out = []
    for arr in (points, viewpoints):
        sums = np.stack([np.bincount(inverse, weights=arr[:, k]) for k in range(3)], axis=1)
        out.append(sums / counts[:, None])
    return out[0], out[1]


def _fold_deg(cos: FloatArray) -> FloatArray:
    """Angle in [deg] of each cosine, folded to [90, 180] (0 and 180 both count as aligned)."""
    return np.degrees(np.arccos(-np.abs(np.clip(cos, -1.0, 1.0))))


@dataclass(frozen=True)
class ReportDetector:
    """The seed's antipodal rule (III-A, IV-F) with a box-model collision check.

    Pairs (a, b), d = b - a, are grasp regions when ``min_width <= |d| <= max_opening - margin``,
    the outward normals face away from each other along d (``n_a . d < 0 < n_b . d``: a
    parallel-jaw gripper squeezes, so two inner walls of a bowl are not a grasp -- our reading of
    the seed, which only speaks of angles near 0 or 180 deg), and ``quality = angle(n_a, n_b) +
    alignment >= threshold``, where the alignment is the angle between a normal and d folded to
    [90, 180]; the seed uses "one of the normals", we take the worse of the two, so the score
    does not depend on the order of the pair.

    Pairs are not enumerated: from each point p a ray p - t n (t every leaf up to the opening)
    is sampled and the cloud's nearest point within one leaf of each sample is its partner.
    Each pair, best quality first (up to ``max_candidates``), is tried with ``num_approaches``
    approach directions about its closing axis, the one nearest to "from the cameras, towards
    the object" first; the first pose that passes :func:`gripper_collides` (against the whole
    fused cloud) is kept.
    """

    config: ReportDetectorConfig = field(default_factory=ReportDetectorConfig)
    gripper: GripperSpec = field(default_factory=GripperSpec)
    name: str = "report"

    def candidates(
        self, points_world: FloatArray, normals_world: FloatArray
    ) -> tuple[npt.NDArray[np.intp], npt.NDArray[np.intp], FloatArray]:
        """Grasp-region pairs on a (down-sampled) cloud with outward unit normals.

        Returns:
            (K,) indices a, (K,) indices b and (K,) quality [deg], sorted by quality descending.
        """
        cfg, n = self.config, len(points_world)
        max_width = self.gripper.max_opening_m - cfg.width_margin_m
        empty = np.zeros(0, dtype=np.intp)
        if n < 2 or max_width < cfg.min_width_m:
            return empty, empty, np.zeros(0)
        ts = np.arange(cfg.min_width_m, max_width + cfg.leaf_m, cfg.leaf_m)
        samples = points_world[:, None, :] - ts[None, :, None] * normals_world[:, None, :]
        tree = cKDTree(points_world)
        dist, idx = tree.query(samples.reshape(-1, 3), k=1, distance_upper_bound=cfg.leaf_m)
        hit = np.isfinite(dist)
        i = np.repeat(np.arange(n), len(ts))[hit]
        j = idx[hit]
        pair_keys = np.unique(np.minimum(i, j) * n + np.maximum(i, j))
        a, b = pair_keys // n, pair_keys % n
        a, b = a[a != b], b[a != b]
        d = points_world[b] - points_world[a]
        width = np.linalg.norm(d, axis=1)
        na, nb = normals_world[a], normals_world[b]
        cos_a = np.einsum("ij,ij->i", na, d) / np.maximum(width, 1e-12)
        cos_b = np.einsum("ij,ij->i", nb, d) / np.maximum(width, 1e-12)
        # The facing test is symmetric: swapping a and b negates d and swaps the normals.
        flip = cos_a > 0
        a, b = np.where(flip, b, a), np.where(flip, a, b)
        cos_a, cos_b = np.where(flip, -cos_b, cos_a), np.where(flip, -cos_a, cos_b)
        cos_ab = np.einsum("ij,ij->i", na, nb)
        quality = np.degrees(np.arccos(np.clip(cos_ab, -1.0, 1.0))) + np.minimum(
            _fold_deg(cos_a), _fold_deg(cos_b)
        )
        keep = (
            (width >= cfg.min_width_m)
            & (width <= max_width)
            & (cos_a < 0)
            & (cos_b > 0)
            & (quality >= cfg.quality_threshold_deg)
        )
        a, b, quality = a[keep], b[keep], quality[keep]
        order = np.argsort(-quality, kind="stable")
        return a[order], b[order], quality[order]

    def approaches(self, closing_world: FloatArray, preferred_world: FloatArray) -> FloatArray:
        """(num_approaches, 3) unit approach directions perpendicular to ``closing_world``.

        The first is ``preferred_world`` projected perpendicular to the closing axis (straight
        down when that projection vanishes); the rest turn away from it about the closing axis
        in steps of 360 / num_approaches deg, alternately each way, nearest first.
        """
        y = closing_world
        z0 = preferred_world - np.dot(preferred_world, y) * y
        if np.linalg.norm(z0) < 1e-6:
            z0 = -_WORLD_UP - np.dot(-_WORLD_UP, y) * y
        if np.linalg.norm(z0) < 1e-6:  # closing axis vertical: approach along any horizontal
            z0 = np.cross(y, [1.0, 0.0, 0.0] if abs(y[0]) < 0.9 else [0.0, 1.0, 0.0])
        z0 = z0 / np.linalg.norm(z0)
        k = self.config.num_approaches
        steps = np.array([0] + [s * m for m in range(1, k // 2 + 1) for s in (1, -1)])[:k]
        phi = steps * (2.0 * np.pi / k)
        x0 = np.cross(y, z0)
        return np.cos(phi)[:, None] * z0 + np.sin(phi)[:, None] * x0

    def detect(self, cloud: FusedCloud) -> list[Grasp]:
        """Collision-free grasps on the fused cloud, best quality first (see the class doc)."""
        cfg, grip = self.config, self.gripper
        pts = np.asarray(cloud.points_world, dtype=np.float64).reshape(-1, 3)
        vps = np.asarray(cloud.viewpoints_world, dtype=np.float64).reshape(-1, 3)
        if len(pts) < MIN_POINTS or vps.shape != pts.shape:
            return []
        ok = np.all(np.isfinite(pts), axis=1) & np.all(np.isfinite(vps), axis=1)
        pts, vps = pts[ok], vps[ok]
        if len(pts) < MIN_POINTS:
            return []
        down, down_vps = _downsample(pts, vps, cfg.leaf_m)
        if len(down) < MIN_POINTS:
            return []
        normals = estimate_normals(
            down, down_vps, radius_m=cfg.normal_radius_m, max_nn=cfg.normal_max_nn
        )
        a_idx, b_idx, quality = self.candidates(down, normals)
        mean_vp = vps.mean(axis=0)
        grasps: list[Grasp] = []
        top = slice(0, cfg.max_candidates)
        for a, b, q in zip(a_idx[top], b_idx[top], quality[top], strict=True):
            pa, pb = down[a], down[b]
            width = float(np.linalg.norm(pb - pa))
            opening = min(width + 2.0 * cfg.finger_clearance_m, grip.max_opening_m)
            T = self._first_clear_pose(pa, pb, opening, mean_vp, pts)
            if T is not None:
                grasps.append(
                    Grasp(
                        contact_a_world=pa,
                        contact_b_world=pb,
                        normal_a_world=normals[a],
                        normal_b_world=normals[b],
                        width_m=width,
                        quality_deg=float(q),
                        T_world_grasp=T,
                        opening_m=opening,
                        grasp_target_z_m=grip.grasp_target_z_m,
                    )
                )
        return grasps

    def _first_clear_pose(
        self,
        pa: FloatArray,
        pb: FloatArray,
        opening_m: float,
        mean_viewpoint_world: FloatArray,
        points_world: FloatArray,
    ) -> FloatArray | None:
        """The first ``T_world_grasp`` among the ordered approaches that collides with nothing."""
        cfg = self.config
        mid = (pa + pb) / 2.0
        y = (pb - pa) / np.linalg.norm(pb - pa)
        zs = self.approaches(y, mid - mean_viewpoint_world)
        xs = np.cross(y, zs)
        centers, halves = self.gripper.boxes_hand(opening_m)
        centers = centers - np.array([0.0, 0.0, self.gripper.grasp_target_z_m])
        corners = _box_corners(centers, halves)  # grasp frame
        # World z of every corner for every approach: R[2] = (x_z, y_z, z_z).
        corner_z = (
            mid[2]
            + xs[:, 2:3] * corners[None, :, 0]
            + y[2] * corners[None, :, 1]
            + zs[:, 2:3] * corners[None, :, 2]
        )
        above = corner_z.min(axis=1) >= cfg.table_z_m + cfg.table_clearance_m
        if not above.any():
            return None
        reach = float(np.linalg.norm(corners, axis=1).max())
        rel = points_world - mid
        rel = rel[np.einsum("ij,ij->i", rel, rel) <= reach * reach]
        for k in np.flatnonzero(above):
            R = np.column_stack([xs[k], y, zs[k]])
            if not len(rel) or not _any_point_in_boxes(rel @ R, centers, halves):
                return make_pose(R, mid)
        return None
