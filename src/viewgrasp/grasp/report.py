"""The report's grasp detector: antipodal regions on a fused cloud and the gripper checks of seed
III-A / IV-F (``--detector report``).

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
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np
import numpy.typing as npt

from .._errors import ConfigError
from .._validate import is_number, require
from ..geometry import make_pose
from ..perception.fusion import FusedCloud, normal_bins, voxel_keys
from ..perception.volume import VoxelGrid
from .base import MIN_POINTS, TABLE_ONLY_FACTOR, Grasp, downsample_cloud
from .gripper import (
    GripperSpec,
    _any_point_in_boxes,
    box_corners,
)

FloatArray = npt.NDArray[np.float64]


IndexArray = npt.NDArray[np.intp]


_DOWN = np.array([0.0, 0.0, -1.0])




@dataclass(frozen=True)
class ReportDetectorConfig:
    """Settings of :class:`ReportDetector`; lengths in [m], angles in [deg].

    Attributes:
        leaf_m: voxel edge of the grasp cloud. The seed uses 0.01 m; 0.005 m keeps a 2 cm knife
            handle at 3-4 voxels across, so its two sides get distinct points and normals.
        quality_threshold_deg: the seed's 300 deg; quality is at most 360.
        min_width_m: contacts closer than this are not a grasp. 0: the two faces of a thin wall
            (told apart by their normals) can be pinched, as a bowl's rim is.
        width_margin_m: contacts must be at most ``max_opening - width_margin_m`` apart.
        finger_clearance_m: free space on each side of the object when closing:
            opening = min(width + 2 * clearance, max opening).
        candidate_cell_m: only the best pair per cell of this edge (of the contacts' midpoint)
            and per closing-axis direction bin is tried, so the tried pairs spread out.
        max_candidates: at most this many pairs are checked against the cloud (pairs that only
            fail on the table, e.g. contacts just above it, are not counted).
        max_grasps: stop once this many collision-free grasps are found.
        num_approaches: approach directions tried per pair, evenly about the closing axis.
        table_z_m: table top height, world z.
        thin_max_view_angle_deg: a thin-wall pair needs each face seen within this angle of
            its normal (see :meth:`ReportDetector.candidates`).
        table_clearance_m: gripper boxes must stay this far above the table. The Panda fingertips
            reach 7 mm past the grasp target, so 2 mm still lets it pinch a knife lying flat.
    """

    leaf_m: float = 0.005
    quality_threshold_deg: float = 300.0
    min_width_m: float = 0.0
    width_margin_m: float = 0.002
    finger_clearance_m: float = 0.01
    candidate_cell_m: float = 0.01
    max_candidates: int = 50
    max_grasps: int = 5
    num_approaches: int = 16
    table_z_m: float = 0.0
    table_clearance_m: float = 0.002
    thin_max_view_angle_deg: float = 70.0

    def __post_init__(self) -> None:
        require(
            self,
            positive=("leaf_m", "candidate_cell_m"),
            nonnegative=(
                "min_width_m",
                "width_margin_m",
                "finger_clearance_m",
                "table_clearance_m",
            ),
            finite=("table_z_m",),
            integers=(
                *(("max_candidates", 1), ("max_grasps", 1), ("num_approaches", 1)),
            ),
        )
        if not (is_number(self.thin_max_view_angle_deg) and 0 < self.thin_max_view_angle_deg <= 90):
            raise ConfigError(
                "ReportDetectorConfig.thin_max_view_angle_deg must be in (0, 90], got"
                f" {self.thin_max_view_angle_deg!r}"
            )
        if not (is_number(self.quality_threshold_deg) and 0 < self.quality_threshold_deg <= 360):
            raise ConfigError(
                "ReportDetectorConfig.quality_threshold_deg must be in (0, 360] (the seed uses"
                f" 300), got {self.quality_threshold_deg!r}"
            )




def _cross(a: FloatArray, b: FloatArray) -> FloatArray:
    """Row-wise cross product of (..., 3) arrays (np.cross costs ~40 us a call)."""
    a0, a1, a2 = a[..., 0], a[..., 1], a[..., 2]
    b0, b1, b2 = b[..., 0], b[..., 1], b[..., 2]
    return np.stack([a1 * b2 - a2 * b1, a2 * b0 - a0 * b2, a0 * b1 - a1 * b0], axis=-1)


def _fold_deg(cos: FloatArray) -> FloatArray:
    """Angle in [deg] of each cosine, folded to [90, 180] (0 and 180 both count as aligned)."""
    return np.degrees(np.arccos(-np.abs(np.clip(cos, -1.0, 1.0))))


@functools.cache
def _approach_turns(k: int) -> tuple[FloatArray, FloatArray]:
    """cos and sin of k turns about the closing axis: 0, +s, -s, +2s, ... (s = 360 / k deg)."""
    steps = np.array([0] + [sign * m for m in range(1, k // 2 + 1) for sign in (1, -1)])[:k]
    return np.cos(steps * 2.0 * np.pi / k), np.sin(steps * 2.0 * np.pi / k)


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

    Pairs are not enumerated. The cloud is reduced to one centroid per ``leaf_m`` voxel; from
    each centroid p a ray p - t n is sampled every leaf up to the largest width, and the centroid
    of the voxel a sample falls in (if any) is a partner of p. Pairs are scored exactly and only
    the best per ``candidate_cell_m`` cell is tried.

    Each tried pair, best quality first, gets ``num_approaches`` approach directions about its
    closing axis, nearest to "from the mean camera position towards the object" first (from
    above when that is along the closing axis). The first pose whose box corners all clear the
    table and whose boxes hold no point is kept: approaches are screened on the voxel centroids
    (a centroid in a box rejects the pose), then confirmed against every fused point exactly as
    :func:`gripper_collides` does, so every returned pose passes it.

    Walls thinner than a voxel (the YCB bowl's is ~1 mm): each voxel keeps one centroid per
    normal bin, so the two faces stay apart, and for pairs closer than a leaf the closing line is
    taken from the normals (n_b - n_a) instead of the noise-dominated line joining the points.

    Limits: as the grasp target sits at the contacts' midpoint,
    objects lying flat lower than ~1.5-2 cm put the fingertips (7 mm past it) into the table.
    """

    config: ReportDetectorConfig = field(default_factory=ReportDetectorConfig)
    gripper: GripperSpec = field(default_factory=GripperSpec)
    name: str = "report"

    def candidates(
        self,
        points_world: FloatArray,
        normals_world: FloatArray,
        viewpoints_world: FloatArray | None = None,
    ) -> tuple[IndexArray, IndexArray, FloatArray]:
        """All grasp-region pairs on a down-sampled cloud with outward unit normals.

        Args:
            points_world: (N, 3) points, at most one per ``leaf_m`` voxel, world frame, [m].
            normals_world: (N, 3) outward unit normals.
            viewpoints_world: (N, 3) camera each point was seen from. Pairs closer than a leaf
                count only when each face was seen from its own side within
                ``thin_max_view_angle_deg`` of its normal (two faces seen from one camera can
                only be a silhouette with noisy normals); without viewpoints they never count.

        Returns:
            (K,) indices a, (K,) indices b and (K,) quality [deg], by quality descending.
        """
        cfg, n = self.config, len(points_world)
        max_width = self.gripper.max_opening_m - cfg.width_margin_m
        if n < 2 or max_width < cfg.min_width_m:
            return np.zeros(0, np.intp), np.zeros(0, np.intp), np.zeros(0)
        bins = normal_bins(normals_world)
        keys = voxel_keys(points_world, cfg.leaf_m, bins)
        order = np.argsort(keys, kind="stable")
        sorted_keys = keys[order]
        ts = np.arange(0.0, max_width + cfg.leaf_m, cfg.leaf_m)
        ts = ts[ts + cfg.leaf_m >= cfg.min_width_m]
        samples = points_world[:, None, :] - ts[None, :, None] * normals_world[:, None, :]
        # A partner faces the other way: look it up in the opposite normal bin (b ^ 1).
        sample_keys = voxel_keys(samples.reshape(-1, 3), cfg.leaf_m, np.repeat(bins ^ 1, len(ts)))
        pos = np.minimum(np.searchsorted(sorted_keys, sample_keys), n - 1)
        hit = sorted_keys[pos] == sample_keys
        i, j = np.flatnonzero(hit) // len(ts), order[pos[hit]]
        pair_keys = np.unique(np.minimum(i, j) * n + np.maximum(i, j))
        a, b = pair_keys // n, pair_keys % n
        a, b = a[a != b], b[a != b]
        d = points_world[b] - points_world[a]
        width = np.linalg.norm(d, axis=1)
        # The two faces of a wall thinner than a voxel: their points are closer than the noise,
        # so the line joining them says nothing; the closing line is taken from the normals.
        thin = width < cfg.leaf_m
        axis = d / np.maximum(width, 1e-12)[:, None]
        from_normals = normals_world[b] - normals_world[a]
        from_normals /= np.maximum(np.linalg.norm(from_normals, axis=1, keepdims=True), 1e-12)
        axis[thin] = from_normals[thin]
        if viewpoints_world is None:
            seen_face_on = np.zeros(len(a), dtype=bool)
        else:
            cos_max = math.cos(math.radians(cfg.thin_max_view_angle_deg))

            def face_on(k: IndexArray) -> npt.NDArray[np.bool_]:
                to_cam = viewpoints_world[k] - points_world[k]
                cos = np.einsum("ij,ij->i", normals_world[k], to_cam)
                return cos >= cos_max * np.linalg.norm(to_cam, axis=1)

            seen_face_on = face_on(a) & face_on(b)
        thin_ok = ~thin | seen_face_on
        cos_a = np.einsum("ij,ij->i", normals_world[a], axis)
        cos_b = np.einsum("ij,ij->i", normals_world[b], axis)
        # Orient each pair so n_a . d <= 0; the facing test is then n_a . d < 0 < n_b . d.
        flip = cos_a > 0
        a, b = np.where(flip, b, a), np.where(flip, a, b)
        cos_a, cos_b = np.where(flip, -cos_b, cos_a), np.where(flip, -cos_a, cos_b)
        cos_ab = np.einsum("ij,ij->i", normals_world[a], normals_world[b])
        quality = np.degrees(np.arccos(np.clip(cos_ab, -1.0, 1.0))) + np.minimum(
            _fold_deg(cos_a), _fold_deg(cos_b)
        )
        keep = (width >= cfg.min_width_m) & (width <= max_width) & (cos_a < 0) & (cos_b > 0)
        keep &= thin_ok  # symmetric in a and b, so the flip above does not matter
        keep &= quality >= cfg.quality_threshold_deg
        a, b, quality = a[keep], b[keep], quality[keep]
        best = np.argsort(-quality, kind="stable")
        return a[best], b[best], quality[best]

    def spread(self, points_world: FloatArray, a: IndexArray, b: IndexArray) -> IndexArray:
        """Positions (ascending) of the first pair per midpoint cell and closing-axis bin."""
        axis = points_world[b] - points_world[a]
        axis /= np.linalg.norm(axis, axis=1, keepdims=True)
        major = axis[np.arange(len(axis)), np.abs(axis).argmax(axis=1)]
        axis *= np.where(major < 0, -1.0, 1.0)[:, None]  # d and -d are one closing axis
        cell = voxel_keys((points_world[a] + points_world[b]) / 2.0, self.config.candidate_cell_m)
        bins = np.round(axis * 2.0).astype(np.int64) + 2  # 5 bins per component
        _, first = np.unique(cell * 125 + bins @ np.array([25, 5, 1]), return_index=True)
        return np.sort(first)

    def approaches(self, closing_world: FloatArray, preferred_world: FloatArray) -> FloatArray:
        """(num_approaches, 3) unit approach directions perpendicular to ``closing_world``.

        The first is ``preferred_world`` projected perpendicular to the (unit) closing axis
        (straight down when that projection vanishes); the rest turn away from it about the
        closing axis in steps of 360 / num_approaches deg, alternately each way, nearest first.
        """
        y = closing_world
        z0 = preferred_world - np.dot(preferred_world, y) * y
        if np.linalg.norm(z0) < 1e-3 * np.linalg.norm(preferred_world):
            z0 = _DOWN - np.dot(_DOWN, y) * y
        if np.linalg.norm(z0) < 1e-3:  # closing axis vertical: approach along any horizontal
            z0 = _cross(y, np.array([1.0, 0.0, 0.0] if abs(y[0]) < 0.9 else [0.0, 1.0, 0.0]))
        z0 = z0 / np.linalg.norm(z0)
        cos, sin = _approach_turns(self.config.num_approaches)
        return cos[:, None] * z0 + sin[:, None] * _cross(y, z0)

    def detect(self, cloud: FusedCloud, volume: VoxelGrid | None = None) -> list[Grasp]:
        """Collision-free grasps on the fused cloud, best quality first (see the class doc).

        Non-finite points are dropped; fewer than ``MIN_POINTS`` points give ``[]``. The map
        ``volume`` is not used: this is the report's rule as written, which checks collisions
        against the points seen so far only.
        """
        cfg, grip = self.config, self.gripper
        pts = np.asarray(cloud.points_world, dtype=np.float64).reshape(-1, 3)
        vps = np.asarray(cloud.viewpoints_world, dtype=np.float64).reshape(-1, 3)
        nrm = np.asarray(cloud.normals_world, dtype=np.float64).reshape(-1, 3)
        if vps.shape != pts.shape or nrm.shape != pts.shape:
            return []
        ok = np.all(np.isfinite(np.hstack([pts, vps, nrm])), axis=1)
        pts, vps, nrm = pts[ok], vps[ok], nrm[ok]
        if len(pts) < MIN_POINTS:
            return []
        down, normals, down_vps, voxel_of = downsample_cloud(pts, nrm, vps, cfg.leaf_m)
        if len(down) < MIN_POINTS:
            return []
        a_idx, b_idx, quality = self.candidates(down, normals, down_vps)
        tried = self.spread(down, a_idx, b_idx)[: TABLE_ONLY_FACTOR * cfg.max_candidates]
        mean_vp = vps.mean(axis=0)
        grasps: list[Grasp] = []
        checked = 0
        for a, b, q in zip(a_idx[tried], b_idx[tried], quality[tried], strict=True):
            width = float(np.linalg.norm(down[b] - down[a]))
            opening = min(width + 2.0 * cfg.finger_clearance_m, grip.max_opening_m)
            closing = down[b] - down[a] if width >= cfg.leaf_m else normals[b] - normals[a]
            T, screened = self.first_clear_pose(
                down[a],
                down[b],
                closing / np.linalg.norm(closing),
                opening,
                mean_vp,
                down,
                pts,
                voxel_of,
            )
            checked += screened
            if T is not None:
                values = (down[a], down[b], normals[a], normals[b], width, float(q), T, opening)
                grasps.append(Grasp(*values, grasp_target_z_m=grip.grasp_target_z_m))
            if len(grasps) >= cfg.max_grasps or checked >= cfg.max_candidates:
                break
        return grasps

    def first_clear_pose(
        self,
        pa: FloatArray,
        pb: FloatArray,
        closing_world: FloatArray,
        opening_m: float,
        mean_viewpoint_world: FloatArray,
        centroids_world: FloatArray,
        points_world: FloatArray,
        voxel_of: IndexArray,
        accept: Callable[[FloatArray], bool] | None = None,
        back_m: float = 0.0,
    ) -> tuple[FloatArray | None, bool]:
        """The first ``T_world_grasp`` among the ordered approaches that collides with nothing
        (and that ``accept`` takes, when given), and whether any approach cleared the table (so
        the cloud had to be checked). ``back_m`` > 0 holds the hand that far back along the
        approach from the contacts' midpoint (the pose's origin, the grasp target, is there):
        the contacts then lie nearer the fingertips.

        Exact against every point of ``points_world`` (N, 3), but fast: a point lies within
        ``leaf_m * sqrt(3)`` of its voxel's centroid (``centroids_world[voxel_of]``), so only the
        points of voxels whose centroid is inside a box grown by that much can be inside the box.
        """
        cfg = self.config
        mid = (pa + pb) / 2.0
        y = closing_world
        zs = self.approaches(y, mid - mean_viewpoint_world)
        xs = _cross(y, zs)
        centers, halves = self.gripper.boxes_grasp(opening_m)
        if back_m:  # the same boxes about the midpoint as those about the held-back target
            centers = centers - np.array([0.0, 0.0, back_m])
        corners = box_corners(centers, halves)
        # World z of every corner for every approach; row 2 of R is (x_z, y_z, z_z).
        corner_z = np.outer(xs[:, 2], corners[:, 0]) + np.outer(zs[:, 2], corners[:, 2])
        corner_z += mid[2] + y[2] * corners[:, 1]
        above = np.flatnonzero(corner_z.min(axis=1) >= cfg.table_z_m + cfg.table_clearance_m)
        if not len(above):
            return None, False
        # Screen every approach at once on the centroids: y (the closing axis) is shared by all
        # approaches, only x and z turn. float32 halves the memory traffic (exact to ~1e-8 m).
        rel = (centroids_world - mid).astype(np.float32)
        qy = rel @ y.astype(np.float32)
        qxz = rel @ np.vstack([xs[above], zs[above]]).T.astype(np.float32)  # (M, 2A): x, then z
        n_above = len(above)
        c32, h32 = centers.astype(np.float32), halves.astype(np.float32)
        hit = np.zeros(n_above, dtype=bool)
        for c, h in zip(c32, h32, strict=True):
            q = qxz[np.abs(qy - c[1]) <= h[1]]
            inside = np.abs(q[:, :n_above] - c[0]) <= h[0]
            hit |= (inside & (np.abs(q[:, n_above:] - c[2]) <= h[2])).any(axis=0)
        grown = h32 + np.float32(cfg.leaf_m * math.sqrt(3.0) + 1e-6)
        for col in np.flatnonzero(~hit):
            R = np.column_stack([xs[above[col]], y, zs[above[col]]])
            q = np.column_stack([qxz[:, col], qy, qxz[:, n_above + col]])
            near = np.zeros(len(q), dtype=bool)
            for c, g in zip(c32, grown, strict=True):
                near |= np.all(np.abs(q - c) <= g, axis=1)
            if near.any():
                close = points_world[near[voxel_of]] - mid
                if _any_point_in_boxes(close @ R, centers, halves):
                    continue
            pose = make_pose(R, mid - back_m * R[:, 2] if back_m else mid)
            if accept is None or accept(pose):
                return pose, True
        return None, True

