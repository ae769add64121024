"""A friction-cone antipodal grasp detector with smoothed normals and contact-patch support.

Beyond the report's 300 deg rule (:class:`~viewgrasp.grasping.ReportDetector`), which scores two
single points by their normals, this detector asks what a parallel-jaw gripper with flat pads
needs to lift the object:

1. **Smoothed normals.** The fused per-view normals are re-estimated by PCA over a neighbourhood
   (``smooth_radius_m``, 1.5 cm) larger than the sensor noise, among neighbours whose normal is
   within ``smooth_max_angle_deg`` of the point's own (so the two faces of a thin wall, and the
   faces meeting at a box edge, are not blended), and kept facing the camera that saw the point.
2. **Friction cone.** Both contact normals lie within ``atan(mu)`` of the closing line, facing
   away from each other along it (Coulomb friction, ``mu = 0.5``: 26.6 deg).
3. **Contact-patch support.** Each finger pad is a disc of radius ``pad_radius_m`` perpendicular
   to the closing line, centred on the contact. The cloud points facing that finger, inside the
   disc and within ``pad_depth_m`` of the contact along the closing line, form the patch. A patch
   must cover at least ``min_pad_coverage`` of the pad (share of the pad's cells holding a point;
   cells are ``pad_cell_spacings`` times the cloud's point spacing, at least ``pad_cell_m``),
   hold at least ``min_patch_in_cone`` of its points' normals inside the friction cone, have its
   mean normal inside the cone and a depth spread (standard deviation along the closing line) of
   at most ``max_patch_depth_std_m``. Each contact is then moved along the closing line
   to its patch's mean depth, which averages the position noise out of the width.
4. **Quality** in [0, 1], a weighted mean of five terms in [0, 1] (see
   :class:`AntipodalDetectorConfig` for the weights)::

       cone     = 1 - max(theta_a, theta_b) / atan(mu)     theta: patch mean normal vs closing line
       coverage = min(coverage_a, coverage_b)               share of pad cells holding a point
       flatness = 1 - max(std_a, std_b) / max_patch_depth_std_m
       width    = clip((max_opening - width_margin - width) / width_score_span_m, 0, 1)
       centre   = 1 / (1 + (r / centre_scale_m) ** 2)       r: cloud centroid to closing line

   The cloud centroid stands in for the centre of mass: a closing line far from it leaves a
   gravity torque about the closing axis that the pads' friction must hold. Grasps are returned
   by quality, best first, and ``Grasp.quality_deg`` holds this quality (a number in [0, 1], not
   an angle; the field keeps its name for the report detector's sake).
5. **Collision-free pose**: the report detector's search, by composition (its ``approaches`` and
   first-clear-pose search on the same voxel grid), so every returned pose passes
   :func:`~viewgrasp.gripper.gripper_collides`.

Candidate pairs come from the report detector's ray march along each voxel centroid's inward
(smoothed) normal, never from all pairs; pairs closer than a leaf (a thin wall such as a bowl's
rim) take their closing line from the normals, as there. Only the best pair per midpoint cell and
closing-axis bin, at most ``max_patch_candidates`` of them, ranked by the quality they would have
with perfect patches, gets its patches measured, so the cost grows with the cloud's surface, not
with its square. On one core of these machines: ~10 ms for a 6k-point fused box, 17-25 ms for
5-6k-point fused pitcher clouds of an episode, where the collision search costs as much as in
the report detector.

Limits: pairs are proposed along one contact's normal, so a pair whose only antipodal closing
line is a bisector between two tilted faces (each up to atan(mu) off it) is not proposed; with
flat pads such a wedge is held on a pad edge only. A patch is judged on the points seen so far:
an unseen far side shows no patch and gives no grasp, which is the point of the patch test.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
import numpy.typing as npt
from scipy import sparse
from scipy.spatial import cKDTree

from ._errors import ConfigError
from ._validate import is_number, require
from .fusion import FusedCloud
from .grasping import (
    _TABLE_ONLY_FACTOR,
    MIN_POINTS,
    Grasp,
    ReportDetector,
    ReportDetectorConfig,
    _downsample,
)
from .gripper import GripperSpec

__all__ = [
    "AntipodalCandidates",
    "AntipodalDetector",
    "AntipodalDetectorConfig",
    "smooth_normals",
]

FloatArray = npt.NDArray[np.float64]
IndexArray = npt.NDArray[np.intp]

#: Neighbourhoods whose middle PCA eigenvalue is below this share of the largest are lines (a
#: strip one voxel wide), whose PCA normal is undefined: the mean normal is used there instead.
_LINE_EIGEN_RATIO = 0.05
#: PCA needs at least this many neighbours (the point included).
_MIN_PCA_NEIGHBOURS = 5
#: A patch point's outward normal must make less than ~78 deg with the direction to its finger
#: (cos > 0.2): surface seen edge-on by the pad (a face meeting the contact's at an edge) is not
#: part of the patch.
_PATCH_MIN_FACING = 0.2
_WEIGHT_NAMES = ("weight_cone", "weight_coverage", "weight_flatness", "weight_width")
_WEIGHTS = (*_WEIGHT_NAMES, "weight_centre")


@dataclass(frozen=True)
class AntipodalDetectorConfig:
    """Settings of :class:`AntipodalDetector`; lengths in [m], angles in [deg].

    Attributes:
        friction_coef: Coulomb friction coefficient mu of pad and object; cone half-angle
            atan(mu) (26.6 deg at 0.5).
        leaf_m: voxel edge of the grasp cloud (pair search, smoothing, collision screening).
        smooth_radius_m: neighbourhood radius of the smoothed normals (larger than the noise).
        smooth_max_angle_deg: neighbours whose fused normal is further than this from the
            point's own are left out of its neighbourhood (other faces, the far side of a wall).
        pad_radius_m: radius of the disc standing for a finger pad (~2 cm x 2 cm pad).
        pad_depth_m: patch points lie within this of the contact along the closing line.
        pad_cell_m: smallest edge of the cells the pad is divided into to measure coverage.
        pad_cell_spacings: the cells are at least this many point spacings wide, so a fully seen
            face leaves no cell empty; the spacing is estimated as ``leaf_m / sqrt(mean points
            per leaf voxel)`` (~4 mm for the 4 mm fused clouds of an episode).
        min_pad_coverage: least share of pad cells holding a patch point, in [0, 1]. A contact
            on a rim or next to an edge covers about half the disc.
        min_patch_in_cone: least share of a patch's points whose normal is in the cone, [0, 1].
            Defaults (0.5, 0.8): on the report's grid (5 objects x 10 poses x 2 planners, one
            run of the physics lift test as it stood) they found 46 grasps of which 27 lifted,
            against 60 / 25 with (0.35, 0.6), 62 / 24 with (0.25, 0.5) and 68 / 23 for the
            report's rule; re-check once the lift test is settled.
        max_patch_depth_std_m: largest depth spread (std along the closing line) of a patch.
        min_width_m: contacts closer than this are not a grasp (0: thin walls can be pinched).
        width_margin_m: contacts must be at most ``max_opening - width_margin_m`` apart.
        width_score_span_m: the width term rises from 0 at the widest allowed grasp to 1 at this
            much narrower.
        centre_scale_m: distance from the cloud centroid to the closing line at which the
            centre term is 1/2.
        weight_cone, weight_coverage, weight_flatness, weight_width, weight_centre: weights of
            the quality terms (>= 0, not all 0); the quality divides by their sum.
        finger_clearance_m: free space on each side of the object when closing:
            opening = min(width + 2 * clearance, max opening).
        candidate_cell_m: only the best pair per cell of this edge (of the contacts' midpoint)
            and per closing-axis direction bin gets its patches measured.
        max_patch_candidates: at most this many pairs get their patches measured.
        max_candidates: at most this many pairs are checked against the cloud for collisions
            (pairs that only fail on the table are not counted).
        max_grasps: stop once this many collision-free grasps are found.
        num_approaches: approach directions tried per pair, evenly about the closing axis.
        table_z_m: table top height, world z.
        table_clearance_m: gripper boxes must stay this far above the table.
        thin_max_view_angle_deg: a pair closer than a leaf (a thin wall) needs each face seen
            within this angle of its normal (as for the report detector).
    """

    friction_coef: float = 0.5
    leaf_m: float = 0.005
    smooth_radius_m: float = 0.015
    smooth_max_angle_deg: float = 60.0
    pad_radius_m: float = 0.01
    pad_depth_m: float = 0.004
    pad_cell_m: float = 0.0025
    pad_cell_spacings: float = 1.5
    min_pad_coverage: float = 0.5
    min_patch_in_cone: float = 0.8
    max_patch_depth_std_m: float = 0.003
    min_width_m: float = 0.0
    width_margin_m: float = 0.002
    width_score_span_m: float = 0.02
    centre_scale_m: float = 0.05
    weight_cone: float = 0.3
    weight_coverage: float = 0.25
    weight_flatness: float = 0.15
    weight_width: float = 0.1
    weight_centre: float = 0.2
    finger_clearance_m: float = 0.01
    candidate_cell_m: float = 0.01
    max_patch_candidates: int = 64
    max_candidates: int = 50
    max_grasps: int = 5
    num_approaches: int = 16
    table_z_m: float = 0.0
    table_clearance_m: float = 0.002
    thin_max_view_angle_deg: float = 70.0

    def __post_init__(self) -> None:
        require(
            self,
            positive=(
                *("friction_coef", "leaf_m", "smooth_radius_m", "pad_radius_m", "pad_depth_m"),
                *("pad_cell_m", "pad_cell_spacings", "max_patch_depth_std_m"),
                *("width_score_span_m",),
                *("centre_scale_m", "candidate_cell_m"),
            ),
            nonnegative=(
                *("min_width_m", "width_margin_m", "finger_clearance_m", "table_clearance_m"),
                *_WEIGHTS,
            ),
            finite=("table_z_m",),
            integers=(
                *(("max_patch_candidates", 1), ("max_candidates", 1)),
                *(("max_grasps", 1), ("num_approaches", 1)),
            ),
        )
        for name in ("min_pad_coverage", "min_patch_in_cone"):
            value = getattr(self, name)
            if not (is_number(value) and 0 <= value <= 1):
                raise ConfigError(
                    f"AntipodalDetectorConfig.{name} must be in [0, 1], got {value!r}"
                )
        for name, low, high in (
            ("smooth_max_angle_deg", 0.0, 180.0),
            ("thin_max_view_angle_deg", 0.0, 90.0),
        ):
            value = getattr(self, name)
            if not (is_number(value) and low < value <= high):
                raise ConfigError(
                    f"AntipodalDetectorConfig.{name} must be in ({low:g}, {high:g}], got {value!r}"
                )
        if sum(getattr(self, w) for w in _WEIGHTS) <= 0:
            raise ConfigError(
                f"AntipodalDetectorConfig weights ({', '.join(_WEIGHTS)}) must not all be 0"
            )

    @property
    def cone_half_angle_deg(self) -> float:
        """Half-angle of the friction cone, atan(mu), [deg]."""
        return math.degrees(math.atan(self.friction_coef))


def smooth_normals(
    points_world: npt.ArrayLike,
    normals_world: npt.ArrayLike,
    *,
    radius_m: float,
    max_angle_deg: float = 60.0,
) -> FloatArray:
    """Normals re-estimated by PCA over a wide neighbourhood, keeping each one's orientation.

    The neighbourhood of point i is every point within ``radius_m`` whose given normal is within
    ``max_angle_deg`` of point i's; its covariance's least eigenvector is the new normal, flipped
    to agree with the given one (which faces the camera that saw the point). Where that
    neighbourhood is too small (fewer than 5 points) or a line (a strip one point wide), the
    mean of the neighbours' given normals is used instead. Inputs are not modified.

    Args:
        points_world: (N, 3) finite points, world frame, [m].
        normals_world: (N, 3) unit normals, oriented (e.g. towards the camera).
        radius_m: neighbourhood radius, [m].
        max_angle_deg: largest angle between the normals of two neighbours, [deg].

    Returns:
        (N, 3) float64 unit normals, each with a positive dot product with the given one.
    """
    if not (is_number(radius_m) and radius_m > 0):
        raise ConfigError(f"smooth_normals: radius_m must be a number > 0, got {radius_m!r}")
    if not (is_number(max_angle_deg) and 0 < max_angle_deg <= 180):
        raise ConfigError(
            f"smooth_normals: max_angle_deg must be in (0, 180], got {max_angle_deg!r}"
        )
    pts = np.asarray(points_world, dtype=np.float64).reshape(-1, 3)
    nrm = np.asarray(normals_world, dtype=np.float64).reshape(-1, 3)
    if nrm.shape != pts.shape:
        raise ConfigError(f"smooth_normals: normals {nrm.shape} do not match points {pts.shape}")
    n = len(pts)
    if n == 0:
        return np.zeros((0, 3))
    tree = cKDTree(pts, balanced_tree=False, compact_nodes=False)  # builds ~3x faster
    pairs = tree.query_pairs(float(radius_m), output_type="ndarray").reshape(-1, 2)
    i, j = pairs[:, 0], pairs[:, 1]
    nrm_t = np.ascontiguousarray(nrm.T)
    keep = _gather_dot(nrm_t, i, nrm_t, j) >= math.cos(math.radians(max_angle_deg))
    i, j = i[keep], j[keep]
    # Neighbourhood sums as one sparse product: adjacency (with the point itself) times the
    # per-point features 1, p, p p^T (6 terms) and n. Coordinates are taken about the cloud's
    # centroid, so the covariance E[p p^T] - E[p] E[p]^T loses no precision in float64.
    rows = np.concatenate([i, j, np.arange(n)])
    cols = np.concatenate([j, i, np.arange(n)])
    adjacency = sparse.coo_matrix((np.ones(len(rows)), (rows, cols)), shape=(n, n))
    p = pts - pts.mean(axis=0)
    upper = [(0, 0), (0, 1), (0, 2), (1, 1), (1, 2), (2, 2)]
    features = np.column_stack([np.ones(n), p, *(p[:, r] * p[:, c] for r, c in upper), nrm])
    sums = adjacency @ features
    count = sums[:, 0]
    mean_p = sums[:, 1:4] / count[:, None]
    cov = np.empty((n, 3, 3))
    for col, (r, c) in enumerate(upper, start=4):
        cov[:, r, c] = sums[:, col] / count - mean_p[:, r] * mean_p[:, c]
        cov[:, c, r] = cov[:, r, c]
    eigval, pca = _smallest_eigvec_sym3(cov)
    mean_normal = sums[:, 10:13]
    line = (count < _MIN_PCA_NEIGHBOURS) | (eigval[:, 1] < _LINE_EIGEN_RATIO * eigval[:, 2])
    out = np.where(line[:, None], mean_normal, pca)
    out *= np.where(np.einsum("ij,ij->i", out, nrm) < 0, -1.0, 1.0)[:, None]
    norm = np.linalg.norm(out, axis=1, keepdims=True)
    return np.where(norm > 1e-12, out / np.maximum(norm, 1e-12), nrm)


def _gather_dot(a_t: FloatArray, ia: IndexArray, b_t: FloatArray, ib: IndexArray) -> FloatArray:
    """(K,) row-wise dot products ``a[ia] . b[ib]`` of arrays given transposed, (3, N) and
    (3, M): gathering one coordinate at a time is ~4x faster than gathering (K, 3) rows."""
    return a_t[0][ia] * b_t[0][ib] + a_t[1][ia] * b_t[1][ib] + a_t[2][ia] * b_t[2][ib]


def _smallest_eigvec_sym3(cov: FloatArray) -> tuple[FloatArray, FloatArray]:
    """Eigenvalues (N, 3), ascending, and the unit eigenvector of the smallest, of (N, 3, 3)
    symmetric matrices, in closed form (Smith 1961; ~6x faster than ``np.linalg.eigh`` here).

    The eigenvector is the largest cross product of two rows of ``C - l_min I``; it is the zero
    vector where the smallest eigenvalue is repeated (the caller treats those as lines).
    """
    a00, a11, a22 = cov[:, 0, 0], cov[:, 1, 1], cov[:, 2, 2]
    a01, a02, a12 = cov[:, 0, 1], cov[:, 0, 2], cov[:, 1, 2]
    q = (a00 + a11 + a22) / 3.0
    p1 = a01**2 + a02**2 + a12**2
    p = np.sqrt(np.maximum(((a00 - q) ** 2 + (a11 - q) ** 2 + (a22 - q) ** 2 + 2.0 * p1) / 6.0, 0))
    safe = np.where(p > 0, p, 1.0)
    b00, b11, b22 = (a00 - q) / safe, (a11 - q) / safe, (a22 - q) / safe
    b01, b02, b12 = a01 / safe, a02 / safe, a12 / safe
    det = b00 * (b11 * b22 - b12**2) - b01 * (b01 * b22 - b12 * b02) + b02 * (b01 * b12 - b11 * b02)
    phi = np.arccos(np.clip(det / 2.0, -1.0, 1.0)) / 3.0
    high = q + 2.0 * p * np.cos(phi)
    low = q + 2.0 * p * np.cos(phi + 2.0 * np.pi / 3.0)
    eigval = np.stack([low, 3.0 * q - high - low, high], axis=1)
    m = cov - low[:, None, None] * np.eye(3)
    crosses = np.stack(
        [np.cross(m[:, 0], m[:, 1]), np.cross(m[:, 0], m[:, 2]), np.cross(m[:, 1], m[:, 2])],
        axis=1,
    )
    norms = np.linalg.norm(crosses, axis=2)
    best = norms.argmax(axis=1)
    rows = np.arange(len(cov))
    vec = crosses[rows, best] / np.maximum(norms[rows, best], 1e-300)[:, None]
    vec[norms[rows, best] <= 1e-12 * np.maximum(high, 1e-300) ** 2] = 0.0
    return eigval, vec


@dataclass(frozen=True, eq=False)
class AntipodalCandidates:
    """Pairs that pass the cone and patch tests, before the collision search, best first.

    All arrays have K rows; contacts are moved to their patch's mean depth.

    Attributes:
        contact_a_world, contact_b_world: (K, 3) contacts, world frame, [m]; b - a is the
            closing line (``closing_world``).
        normal_a_world, normal_b_world: (K, 3) outward unit mean normals of the patches.
        closing_world: (K, 3) unit closing direction from a to b.
        width_m: (K,) distance between the contacts along the closing line, [m].
        cone_angle_deg: (K, 2) angle of each patch's mean normal from the closing line, [deg].
        coverage: (K, 2) share of each pad's cells holding a patch point.
        in_cone: (K, 2) share of each patch's points whose normal is inside the cone.
        depth_std_m: (K, 2) depth spread of each patch along the closing line, [m].
        patch_points: (K, 2) number of cloud points in each patch.
        centre_offset_m: (K,) distance from the cloud centroid to the closing line, [m].
        terms: (K, 5) quality terms cone, coverage, flatness, width, centre, each in [0, 1].
        quality: (K,) weighted mean of the terms, in [0, 1], descending.
    """

    contact_a_world: FloatArray
    contact_b_world: FloatArray
    normal_a_world: FloatArray
    normal_b_world: FloatArray
    closing_world: FloatArray
    width_m: FloatArray
    cone_angle_deg: FloatArray
    coverage: FloatArray
    in_cone: FloatArray
    depth_std_m: FloatArray
    patch_points: npt.NDArray[np.int64]
    centre_offset_m: FloatArray
    terms: FloatArray
    quality: FloatArray

    def __len__(self) -> int:
        return len(self.quality)


@dataclass(frozen=True)
class _Prepared:
    points: FloatArray  # (N, 3) finite fused points
    viewpoints: FloatArray  # (N, 3)
    down: FloatArray  # (M, 3) voxel centroids
    down_viewpoints: FloatArray  # (M, 3)
    smooth: FloatArray  # (M, 3) smoothed normals of the centroids
    voxel_of: IndexArray  # (N,) centroid of each point
    spacing_m: float  # typical distance between neighbouring fused points


def _empty_candidates() -> AntipodalCandidates:
    z3, z1, z2 = np.zeros((0, 3)), np.zeros(0), np.zeros((0, 2))
    return AntipodalCandidates(
        *(z3, z3, z3, z3, z3, z1, z2, z2, z2, z2),
        np.zeros((0, 2), dtype=np.int64),
        z1,
        np.zeros((0, 5)),
        z1,
    )


@dataclass(frozen=True)
class AntipodalDetector:
    """Antipodal grasps under a friction cone, supported by finger-pad patches (module doc).

    ``detect`` returns collision-free grasps by quality, best first; ``Grasp.quality_deg``
    holds the quality in [0, 1] (not an angle) and the normals are the patches' mean normals.
    ``candidates`` gives every pair that passes the cone and patch tests with its measures.
    """

    config: AntipodalDetectorConfig = field(default_factory=AntipodalDetectorConfig)
    gripper: GripperSpec = field(default_factory=GripperSpec)
    name: str = "antipodal"
    _report: ReportDetector = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        cfg = self.config
        # The report detector's pair search keeps pairs with angle(n_a, n_b) + worse alignment
        # >= threshold; two normals within a of the line score >= 360 - 3a, so this threshold
        # only drops pairs the cone test would drop (less 0.5 deg for rounding).
        threshold = max(1.0, 360.0 - 3.0 * cfg.cone_half_angle_deg - 0.5)
        report_cfg = ReportDetectorConfig(
            leaf_m=cfg.leaf_m,
            quality_threshold_deg=threshold,
            min_width_m=cfg.min_width_m,
            width_margin_m=cfg.width_margin_m,
            finger_clearance_m=cfg.finger_clearance_m,
            candidate_cell_m=cfg.candidate_cell_m,
            max_candidates=cfg.max_candidates,
            max_grasps=cfg.max_grasps,
            num_approaches=cfg.num_approaches,
            table_z_m=cfg.table_z_m,
            table_clearance_m=cfg.table_clearance_m,
            thin_max_view_angle_deg=cfg.thin_max_view_angle_deg,
        )
        object.__setattr__(self, "_report", ReportDetector(report_cfg, self.gripper))

    def _prepare(self, cloud: FusedCloud) -> _Prepared | None:
        pts = np.asarray(cloud.points_world, dtype=np.float64).reshape(-1, 3)
        vps = np.asarray(cloud.viewpoints_world, dtype=np.float64).reshape(-1, 3)
        nrm = np.asarray(cloud.normals_world, dtype=np.float64).reshape(-1, 3)
        if vps.shape != pts.shape or nrm.shape != pts.shape:
            return None
        ok = np.all(np.isfinite(np.hstack([pts, vps, nrm])), axis=1)
        ok &= np.linalg.norm(nrm, axis=1) > 1e-9
        pts, vps, nrm = pts[ok], vps[ok], nrm[ok]
        if len(pts) < MIN_POINTS:
            return None
        down, normals, down_vps, voxel_of = _downsample(pts, nrm, vps, self.config.leaf_m)
        if len(down) < MIN_POINTS:
            return None
        smooth = smooth_normals(
            down,
            normals,
            radius_m=self.config.smooth_radius_m,
            max_angle_deg=self.config.smooth_max_angle_deg,
        )
        # A surface crossing a voxel of edge l holds ~(l / h)^2 points spaced h apart.
        spacing = self.config.leaf_m / math.sqrt(len(pts) / len(down))
        return _Prepared(pts, vps, down, down_vps, smooth, voxel_of, spacing)

    def candidates(self, cloud: FusedCloud) -> AntipodalCandidates:
        """Pairs passing the friction-cone and patch tests, by quality (no collision check).

        Non-finite points are dropped; fewer than ``MIN_POINTS`` points give no candidate.
        """
        prep = self._prepare(cloud)
        return _empty_candidates() if prep is None else self._evaluate(prep)

    def detect(self, cloud: FusedCloud) -> list[Grasp]:
        """Collision-free grasps on the fused cloud, best quality first (see the module doc).

        Non-finite points are dropped; fewer than ``MIN_POINTS`` points give ``[]``.
        """
        prep = self._prepare(cloud)
        if prep is None:
            return []
        cand = self._evaluate(prep)
        cfg, grip = self.config, self.gripper
        mean_vp = prep.viewpoints.mean(axis=0)
        grasps: list[Grasp] = []
        checked = 0
        for k in range(min(len(cand), _TABLE_ONLY_FACTOR * cfg.max_candidates)):
            pa, pb = cand.contact_a_world[k], cand.contact_b_world[k]
            width = float(cand.width_m[k])
            opening = min(width + 2.0 * cfg.finger_clearance_m, grip.max_opening_m)
            T, screened = self._report._first_clear_pose(
                pa,
                pb,
                cand.closing_world[k],
                opening,
                mean_vp,
                prep.down,
                prep.points,
                prep.voxel_of,
            )
            checked += screened
            if T is not None:
                na, nb = cand.normal_a_world[k], cand.normal_b_world[k]
                q = float(cand.quality[k])
                values = (pa, pb, na, nb, width, q, T, opening)
                grasps.append(Grasp(*values, grasp_target_z_m=grip.grasp_target_z_m))
            if len(grasps) >= cfg.max_grasps or checked >= cfg.max_candidates:
                break
        return grasps

    def _pairs(self, prep: _Prepared) -> tuple[IndexArray, IndexArray, FloatArray]:
        """Pairs whose smoothed contact normals are in the cone, one per cell and axis bin, at
        most ``max_patch_candidates``: (K,) a, (K,) b and (K, 3) unit closing directions a -> b,
        by their quality with perfect patches (coverage and flatness 1) descending, which
        bounds their quality from above unless the patches' mean normals beat the contacts'."""
        cfg = self.config
        down, smooth = prep.down, prep.smooth
        a, b, _ = self._report.candidates(down, smooth, prep.down_viewpoints)
        d = down[b] - down[a]
        width = np.linalg.norm(d, axis=1)
        axis = d / np.maximum(width, 1e-12)[:, None]
        thin = width < cfg.leaf_m  # as the report detector: the line from the normals
        from_normals = smooth[b] - smooth[a]
        from_normals /= np.maximum(np.linalg.norm(from_normals, axis=1, keepdims=True), 1e-12)
        axis[thin] = from_normals[thin]
        cos_a = -np.einsum("ij,ij->i", smooth[a], axis)
        cos_b = np.einsum("ij,ij->i", smooth[b], axis)
        worst_deg = np.degrees(np.arccos(np.clip(np.minimum(cos_a, cos_b), -1.0, 1.0)))
        keep = (worst_deg <= cfg.cone_half_angle_deg) & (width > 0)
        a, b, axis = a[keep], b[keep], axis[keep]
        if not len(a):
            return a, b, axis
        ones = np.ones(len(a))
        upper = self._quality(
            cone_deg=worst_deg[keep],
            coverage=ones,
            depth_std_m=0.0 * ones,
            width_m=width[keep],
            offset_m=_line_distance(prep.points.mean(axis=0), down[a], axis),
        )[1]
        order = np.argsort(-upper, kind="stable")
        a, b, axis = a[order], b[order], axis[order]
        spread = self._report._spread(down, a, b)[: cfg.max_patch_candidates]
        return a[spread], b[spread], axis[spread]

    def _quality(
        self,
        *,
        cone_deg: FloatArray,
        coverage: FloatArray,
        depth_std_m: FloatArray,
        width_m: FloatArray,
        offset_m: FloatArray,
    ) -> tuple[FloatArray, FloatArray]:
        """(K, 5) terms cone, coverage, flatness, width, centre in [0, 1] and (K,) quality."""
        cfg = self.config
        max_width = self.gripper.max_opening_m - cfg.width_margin_m
        terms = np.stack(
            [
                1.0 - cone_deg / cfg.cone_half_angle_deg,
                coverage,
                1.0 - depth_std_m / cfg.max_patch_depth_std_m,
                (max_width - width_m) / cfg.width_score_span_m,
                1.0 / (1.0 + (offset_m / cfg.centre_scale_m) ** 2),
            ],
            axis=1,
        )
        terms = np.clip(terms, 0.0, 1.0)
        weights = np.array([getattr(cfg, w) for w in _WEIGHTS])
        return terms, terms @ (weights / weights.sum())

    def _evaluate(self, prep: _Prepared) -> AntipodalCandidates:
        cfg, grip = self.config, self.gripper
        a, b, y = self._pairs(prep)
        k = len(a)
        if k == 0:
            return _empty_candidates()
        # Query 2q is the pad on contact a (inward +y), 2q + 1 the pad on b (inward -y).
        centres = np.empty((2 * k, 3))
        centres[0::2], centres[1::2] = prep.down[a], prep.down[b]
        inward = np.empty((2 * k, 3))
        inward[0::2], inward[1::2] = y, -y
        patch = _patches(
            centres,
            inward,
            prep.points,
            prep.smooth[prep.voxel_of],
            radius_m=cfg.pad_radius_m,
            depth_m=cfg.pad_depth_m,
            cell_m=max(cfg.pad_cell_m, cfg.pad_cell_spacings * prep.spacing_m),
            cos_cone=math.cos(math.radians(cfg.cone_half_angle_deg)),
        )
        count, coverage, in_cone, std, mean_s, mean_n = patch
        outward_cos = -np.einsum("ij,ij->i", mean_n, inward)
        angle = np.degrees(np.arccos(np.clip(outward_cos, -1.0, 1.0)))
        ok = (count > 0) & (coverage >= cfg.min_pad_coverage) & (in_cone >= cfg.min_patch_in_cone)
        ok &= (std <= cfg.max_patch_depth_std_m) & (angle <= cfg.cone_half_angle_deg)
        contacts = centres + inward * mean_s[:, None]
        pa, pb = contacts[0::2], contacts[1::2]
        width = np.einsum("ij,ij->i", pb - pa, y)  # both contacts moved along y only
        max_width = grip.max_opening_m - cfg.width_margin_m
        pair_ok = ok[0::2] & ok[1::2] & (width >= cfg.min_width_m) & (width <= max_width)
        # Thin walls: the contacts may pass each other by noise; the width is then 0.
        width = np.maximum(width, 0.0)
        offset = _line_distance(prep.points.mean(axis=0), pa, y)

        def per_pair(v: FloatArray) -> FloatArray:
            return np.stack([v[0::2], v[1::2]], axis=1)

        angles, coverages, stds = per_pair(angle), per_pair(coverage), per_pair(std)
        terms, quality = self._quality(
            cone_deg=angles.max(axis=1),
            coverage=coverages.min(axis=1),
            depth_std_m=stds.max(axis=1),
            width_m=width,
            offset_m=offset,
        )
        sel = np.flatnonzero(pair_ok)
        sel = sel[np.argsort(-quality[sel], kind="stable")]
        return AntipodalCandidates(
            contact_a_world=pa[sel],
            contact_b_world=pb[sel],
            normal_a_world=mean_n[0::2][sel],
            normal_b_world=mean_n[1::2][sel],
            closing_world=y[sel],
            width_m=width[sel],
            cone_angle_deg=angles[sel],
            coverage=coverages[sel],
            in_cone=per_pair(in_cone)[sel],
            depth_std_m=stds[sel],
            patch_points=np.stack([count[0::2], count[1::2]], axis=1)[sel].astype(np.int64),
            centre_offset_m=offset[sel],
            terms=terms[sel],
            quality=quality[sel],
        )


def _line_distance(point: FloatArray, on_line: FloatArray, direction: FloatArray) -> FloatArray:
    """(K,) distance of one (3,) point from K lines through (K, 3) points along unit (K, 3)."""
    rel = point - on_line
    along = np.einsum("ij,ij->i", rel, direction)
    return np.linalg.norm(rel - along[:, None] * direction, axis=1)


def _patches(
    centres: FloatArray,
    inward: FloatArray,
    points: FloatArray,
    normals: FloatArray,
    *,
    radius_m: float,
    depth_m: float,
    cell_m: float,
    cos_cone: float,
) -> tuple[npt.NDArray[np.int64], FloatArray, FloatArray, FloatArray, FloatArray, FloatArray]:
    """Measure the pad patch at each of Q contacts.

    Args:
        centres: (Q, 3) contacts, [m].
        inward: (Q, 3) unit closing direction of the finger at each contact (into the object).
        points: (N, 3) cloud points; normals: (N, 3) their outward unit normals.

    Returns:
        (Q,) per patch: point count, coverage (share of the pad's cells holding a point), share
        of normals in the cone about -inward, depth std [m], mean depth [m] along ``inward``, and
        (Q, 3) unit mean outward normal (the zero vector for an empty patch).
    """
    q = len(centres)
    # Unbalanced trees build ~3x faster and answer these queries as fast.
    near = cKDTree(centres, balanced_tree=False, compact_nodes=False).sparse_distance_matrix(
        cKDTree(points, balanced_tree=False, compact_nodes=False),
        math.hypot(radius_m, depth_m),
        output_type="ndarray",
    )
    qi, pj = near["i"].astype(np.intp), near["j"].astype(np.intp)
    # Coordinates of each (contact, point) pair in the pad frame: depth s along ``inward``,
    # then u, v across the pad (see below); one coordinate gathered at a time (_gather_dot).
    pts_t, nrm_t, k_t = (np.ascontiguousarray(a.T) for a in (points, normals, inward))
    s = _gather_dot(pts_t, pj, k_t, qi) - np.einsum("ij,ij->i", centres, inward)[qi]
    lateral_sq = near["v"] ** 2 - s * s
    facing = -_gather_dot(nrm_t, pj, k_t, qi)
    m = (facing > _PATCH_MIN_FACING) & (lateral_sq <= radius_m * radius_m) & (np.abs(s) <= depth_m)
    qi, pj, s, facing = qi[m], pj[m], s[m], facing[m]
    count = np.bincount(qi, minlength=q).astype(np.int64)
    denom = np.maximum(count, 1).astype(np.float64)
    in_cone: FloatArray = np.bincount(qi, (facing >= cos_cone).astype(np.float64), q) / denom
    mean_s: FloatArray = np.bincount(qi, s, q) / denom
    var = np.bincount(qi, s * s, q) / denom - mean_s**2
    std: FloatArray = np.sqrt(np.maximum(var, 0.0))
    mean_n: FloatArray = np.stack(
        [np.bincount(qi, nrm_t[c][pj], q).astype(np.float64) for c in range(3)], axis=1
    )
    mean_n /= np.maximum(np.linalg.norm(mean_n, axis=1, keepdims=True), 1e-12)
    # Pad axes: u is world z made perpendicular to the closing line (x when that is vertical),
    # so the cells of a pad on an upright face run along and across the face.
    up = np.where(np.abs(inward[:, 2:3]) > 0.9, [[1.0, 0.0, 0.0]], [[0.0, 0.0, 1.0]])
    u = up - np.einsum("ij,ij->i", up, inward)[:, None] * inward
    u /= np.linalg.norm(u, axis=1, keepdims=True)
    v = np.cross(inward, u)
    pu = (
        _gather_dot(pts_t, pj, np.ascontiguousarray(u.T), qi)
        - np.einsum("ij,ij->i", centres, u)[qi]
    )
    pv = (
        _gather_dot(pts_t, pj, np.ascontiguousarray(v.T), qi)
        - np.einsum("ij,ij->i", centres, v)[qi]
    )
    # A grid of cells x cells centred on the contact; the cells whose centre is in the disc count.
    cells = max(1, math.ceil(2.0 * radius_m / cell_m - 1e-9))
    half = cells * cell_m / 2.0
    cu = np.clip(np.floor((pu + half) / cell_m), 0, cells - 1)
    cv = np.clip(np.floor((pv + half) / cell_m), 0, cells - 1)
    centre_uv = (np.arange(cells) + 0.5) * cell_m - half
    valid = np.hypot(centre_uv[:, None], centre_uv[None, :]) <= radius_m
    if not valid.any():
        valid[:] = True  # one cell larger than the disc
    cu, cv = cu.astype(np.intp), cv.astype(np.intp)
    in_valid = valid[cu, cv]
    occupied = np.zeros(q * cells * cells, dtype=bool)
    occupied[qi[in_valid] * cells * cells + cu[in_valid] * cells + cv[in_valid]] = True
    coverage: FloatArray = occupied.reshape(q, -1).sum(axis=1) / float(valid.sum())
    return count, coverage, in_cone, std, mean_s, mean_n
