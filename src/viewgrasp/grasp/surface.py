"""Local surface estimates on a fused cloud, for grasp detectors: PCA-smoothed normals and the
finger-pad contact patch at a contact (see ``antipodal`` for how the detector uses them)."""

from __future__ import annotations

import math

import numpy as np
import numpy.typing as npt
from scipy import sparse
from scipy.spatial import cKDTree

from .._errors import ConfigError
from .._validate import is_number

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
    keep = gather_dot(nrm_t, i, nrm_t, j) >= math.cos(math.radians(max_angle_deg))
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
    eigval, pca = smallest_eigvec_sym3(cov)
    mean_normal = sums[:, 10:13]
    line = (count < _MIN_PCA_NEIGHBOURS) | (eigval[:, 1] < _LINE_EIGEN_RATIO * eigval[:, 2])
    out = np.where(line[:, None], mean_normal, pca)
    out *= np.where(np.einsum("ij,ij->i", out, nrm) < 0, -1.0, 1.0)[:, None]
    norm = np.linalg.norm(out, axis=1, keepdims=True)
    return np.where(norm > 1e-12, out / np.maximum(norm, 1e-12), nrm)


def gather_dot(a_t: FloatArray, ia: IndexArray, b_t: FloatArray, ib: IndexArray) -> FloatArray:
    """(K,) row-wise dot products ``a[ia] . b[ib]`` of arrays given transposed, (3, N) and
    (3, M): gathering one coordinate at a time is ~4x faster than gathering (K, 3) rows."""
    return a_t[0][ia] * b_t[0][ib] + a_t[1][ia] * b_t[1][ib] + a_t[2][ia] * b_t[2][ib]


def smallest_eigvec_sym3(cov: FloatArray) -> tuple[FloatArray, FloatArray]:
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


def pad_patches(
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
    # then u, v across the pad (see below); one coordinate gathered at a time (gather_dot).
    pts_t, nrm_t, k_t = (np.ascontiguousarray(a.T) for a in (points, normals, inward))
    s = gather_dot(pts_t, pj, k_t, qi) - np.einsum("ij,ij->i", centres, inward)[qi]
    lateral_sq = near["v"] ** 2 - s * s
    facing = -gather_dot(nrm_t, pj, k_t, qi)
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
        gather_dot(pts_t, pj, np.ascontiguousarray(u.T), qi) - np.einsum("ij,ij->i", centres, u)[qi]
    )
    pv = (
        gather_dot(pts_t, pj, np.ascontiguousarray(v.T), qi) - np.einsum("ij,ij->i", centres, v)[qi]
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
