"""Segmentation of the object from one depth image (seed IV-C, IV-D).

Steps, all in the world frame: back-project the valid pixels; pass-through filter to the workspace
box; RANSAC fit of the table plane and removal of everything within the sensor's noise band of it;
voxel grid; Euclidean clustering, keeping the largest cluster as the object.

The seed voxelises before the plane fit. Voxelising the whole image is the costly step (most of
the image is table), so the plane is fitted by RANSAC on a fixed-size random sample of the
workspace points, refined by least squares on its inliers, and removed from all of them at once;
only the few points left above the table are voxelised and clustered. The filters are the seed's.

Leaf size: the seed's 0.02 m grid leaves a 2 cm knife one voxel wide and it is lost (its
"Challenges"); 0.004 m keeps five voxels across the knife's blade.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field

import numpy as np
import numpy.typing as npt
from scipy import ndimage

from .._errors import ConfigError, PerceptionError
from .._o3d import o3d
from .._validate import is_number, require
from ..geometry import transform_points
from ..sensor import DepthFrame, DepthNoise
from ..workspace import OBJECT_XY_WORLD
from .fusion import voxel_keys

FloatArray = npt.NDArray[np.float64]


@dataclass(frozen=True)
class SegmentationConfig:
    """Parameters of the segmentation (defaults for a table-top object at 0.3-1 m).

    Attributes:
        workspace_min_world, workspace_max_world: pass-through box corners, world frame, [m].
        voxel_leaf_m: voxel grid edge, [m].
        plane_sample_size: points drawn for the RANSAC plane fit.
        plane_ransac_threshold_m: RANSAC inlier distance, [m].
        plane_ransac_iterations: RANSAC iterations.
        plane_band_sigmas: points within this many depth-noise sigmas of the table plane (plus
            ``plane_band_min_m``) are table; points below the plane are dropped too.
        plane_band_min_m: the smallest half-width of the table band, [m].
        max_plane_tilt_deg: a fitted plane tilted more than this from horizontal is not the table.
        cluster_eps_m: Euclidean clustering neighbour distance, [m].
        min_cluster_points: clusters with fewer voxels are noise.
        normal_radius_m, normal_max_nn: neighbourhood of the per-view surface normals.
    """

    workspace_min_world: tuple[float, float, float] = (
        OBJECT_XY_WORLD[0] - 0.35,
        OBJECT_XY_WORLD[1] - 0.35,
        -0.05,
    )
    workspace_max_world: tuple[float, float, float] = (
        OBJECT_XY_WORLD[0] + 0.35,
        OBJECT_XY_WORLD[1] + 0.35,
        0.60,
    )
    voxel_leaf_m: float = 0.004
    plane_sample_size: int = 4000
    plane_ransac_threshold_m: float = 0.006
    plane_ransac_iterations: int = 200
    plane_band_sigmas: float = 3.0
    plane_band_min_m: float = 0.002
    max_plane_tilt_deg: float = 20.0
    cluster_eps_m: float = 0.012
    min_cluster_points: int = 10
    normal_radius_m: float = 0.012
    normal_max_nn: int = 20

    def __post_init__(self) -> None:
        lo, hi = np.asarray(self.workspace_min_world), np.asarray(self.workspace_max_world)
        if lo.shape != (3,) or hi.shape != (3,) or not np.all(lo < hi):
            raise ConfigError(f"workspace box needs min < max in x, y, z; got {lo} and {hi}")
        require(
            self,
            positive=(
                *("voxel_leaf_m", "plane_ransac_threshold_m", "cluster_eps_m"),
                *("normal_radius_m", "max_plane_tilt_deg"),
            ),
            nonnegative=("plane_band_sigmas", "plane_band_min_m"),
            integers=(
                *(("plane_sample_size", 3), ("plane_ransac_iterations", 1)),
                *(("min_cluster_points", 1), ("normal_max_nn", 3)),
            ),
        )
        if self.max_plane_tilt_deg > 90:
            raise ConfigError(
                "SegmentationConfig.max_plane_tilt_deg must be in (0, 90], got"
                f" {self.max_plane_tilt_deg!r}"
            )


@dataclass(frozen=True)
class SegmentationResult:
    """The object points of one view and what each filter kept.

    Attributes:
        points_world: (M, 3) object points after the voxel grid, world frame, [m].
        normals_world: (M, 3) their unit surface normals, facing the camera.
        num_pixels_valid: pixels with a finite positive depth.
        num_pixels_nonfinite: pixels holding NaN or inf.
        num_in_workspace: points above the table band inside the pass-through box.
        num_table: valid pixels removed as table.
        num_clusters: clusters found above the table.
        plane_world: (a, b, c, d) of the fitted table plane a x + b y + c z + d = 0, or None.
        status: ``"ok"`` or why nothing is left (``"no_depth"``, ``"empty_workspace"``,
            ``"no_object"``).
    """

    points_world: FloatArray
    normals_world: FloatArray
    num_pixels_valid: int
    num_pixels_nonfinite: int
    num_in_workspace: int
    num_table: int
    num_clusters: int
    plane_world: tuple[float, float, float, float] | None
    status: str = "ok"
    timings_ms: dict[str, float] = field(default_factory=dict)


def voxel_downsample(points: FloatArray, leaf_m: float) -> FloatArray:
    """(K, 3) centroid of the points in each occupied voxel of edge ``leaf_m``."""
    if len(points) == 0:
        return np.zeros((0, 3))
    _, inverse, counts = np.unique(
        voxel_keys(points, leaf_m), return_inverse=True, return_counts=True
    )
    sums = np.zeros((len(counts), 3))
    for axis in range(3):
        sums[:, axis] = np.bincount(inverse, weights=points[:, axis], minlength=len(counts))
    return sums / counts[:, None]


def fit_table_plane(
    points_world: FloatArray, config: SegmentationConfig, rng: np.random.Generator
) -> tuple[float, float, float, float] | None:
    """RANSAC plane on a random sample, refined by least squares; None if no horizontal plane.

    Our own RANSAC, all hypotheses scored at once with numpy and driven only by ``rng``:
    Open3D 0.20's ``segment_plane`` returned different planes for the same points and seed in
    about one call in ten (isl-org/Open3D#7270), which made episodes irreproducible; this one
    takes a few ms for 200 hypotheses, as Open3D's did.
    """
    if len(points_world) < 3:
        return None
    n = min(config.plane_sample_size, len(points_world))
    sample = points_world[rng.choice(len(points_world), size=n, replace=False)]
    triples = sample[rng.integers(0, n, size=(config.plane_ransac_iterations, 3))]
    normals = np.cross(triples[:, 1] - triples[:, 0], triples[:, 2] - triples[:, 0])
    lengths = np.linalg.norm(normals, axis=1)
    ok = lengths > 1e-12
    if not np.any(ok):
        return None
    normals = normals[ok] / lengths[ok, None]
    offsets = -np.einsum("ij,ij->i", normals, triples[ok, 0])
    # Every hypothesis's distances at once, in place: the same bits as the expression
    # |sample @ normals.T + offsets| and 2.5-3.5x faster than building its temporaries.
    distance = sample @ normals.T
    distance += offsets
    np.abs(distance, out=distance)
    inlier_counts = np.count_nonzero(distance <= config.plane_ransac_threshold_m, axis=0)
    best = int(np.argmax(inlier_counts))
    inliers = np.abs(sample @ normals[best] + offsets[best]) <= config.plane_ransac_threshold_m
    if np.count_nonzero(inliers) < 3:
        return None
    inl = sample[inliers]
    center = inl.mean(axis=0)
    normal = np.linalg.svd(inl - center, full_matrices=False)[2][2]
    if normal[2] < 0:
        normal = -normal
    if np.degrees(np.arccos(min(1.0, abs(normal[2])))) > config.max_plane_tilt_deg:
        return None
    a, b, c = (float(x) for x in normal)
    return (a, b, c, float(-normal @ center))


def largest_cluster(points: FloatArray, eps_m: float, min_points: int) -> tuple[FloatArray, int]:
    """The largest Euclidean cluster of (K, 3) points, and the number of clusters.

    Points are binned on a grid of edge ``eps_m`` and occupied cells joined with their 26
    neighbours (``scipy.ndimage.label``): points closer than ``eps_m`` always share a cluster,
    points farther than ``2 sqrt(3) eps_m`` never do. Measured on a 4k-point pitcher view, this
    takes ~1 ms where Open3D's DBSCAN at the same radius took ~13 ms.
    """
    if len(points) < min_points:
        return np.zeros((0, 3)), 0
    cells = np.floor(points / eps_m).astype(np.int64)
    cells -= cells.min(axis=0)
    grid = np.zeros(tuple(cells.max(axis=0) + 1), dtype=np.int32)
    grid[cells[:, 0], cells[:, 1], cells[:, 2]] = 1
    labels_grid, _ = ndimage.label(grid, structure=np.ones((3, 3, 3), dtype=np.int32))
    labels = labels_grid[cells[:, 0], cells[:, 1], cells[:, 2]]
    counts = np.bincount(labels)
    counts[0] = 0
    clusters = int(np.sum(counts >= min_points))
    if clusters == 0:
        return np.zeros((0, 3)), 0
    return points[labels == int(np.argmax(counts))], clusters


def segment(
    frame: DepthFrame,
    *,
    config: SegmentationConfig | None = None,
    noise: DepthNoise | None = None,
    rng: np.random.Generator,
) -> SegmentationResult:
    """The object's points in one depth frame (never raises on empty or non-finite images).

    The table plane is fitted on a random sample of the valid pixels that pass the pass-through
    filter; the height of every pixel above that plane is then computed in the camera frame in
    one pass (``z * (ray . n_cam) + offset``), and only the pixels above the table band are
    back-projected, pass-through filtered, voxelised and clustered. The result equals that of
    filtering every point, without transforming the whole image.

    Args:
        frame: the depth image and its camera pose.
        config: segmentation parameters (defaults when None).
        noise: the sensor's depth-noise model, which sets the width of the table band.
        rng: generator for the RANSAC sample.
    """
    cfg = config or SegmentationConfig()
    noise = noise or DepthNoise()
    timings: dict[str, float] = {}
    t0 = time.perf_counter()
    depth = frame.depth_m.reshape(-1)
    finite = np.isfinite(depth)
    nonfinite = int(depth.size - np.count_nonzero(finite))
    valid = finite & (depth > 0)
    valid_idx = np.flatnonzero(valid)
    counts: dict[str, object] = {"num_in_workspace": 0, "num_table": 0, "num_clusters": 0}
    plane: tuple[float, float, float, float] | None = None

    def result(
        points: FloatArray, status: str, normals: FloatArray | None = None
    ) -> SegmentationResult:
        timings["total"] = (time.perf_counter() - t0) * 1e3
        return SegmentationResult(
            points_world=points,
            normals_world=np.zeros((0, 3)) if normals is None else normals,
            num_pixels_valid=len(valid_idx),
            num_pixels_nonfinite=nonfinite,
            num_in_workspace=int(counts["num_in_workspace"]),  # type: ignore[call-overload]
            num_table=int(counts["num_table"]),  # type: ignore[call-overload]
            num_clusters=int(counts["num_clusters"]),  # type: ignore[call-overload]
            plane_world=plane,
            status=status,
            timings_ms=timings,
        )

    empty = np.zeros((0, 3))
    if len(valid_idx) == 0:
        return result(empty, "no_depth")
    intr, T = frame.intrinsics, frame.T_world_cam
    lo, hi = np.asarray(cfg.workspace_min_world), np.asarray(cfg.workspace_max_world)
    # The rays' x and y per image column and row, as ray_dirs_cam computes them (the same bits):
    # gathering from these two short tables is ~3x faster than from the (H*W, 3) ray table.
    ray_u = (np.arange(intr.width_px) - intr.cx_px) / intr.fx_px
    ray_v = (np.arange(intr.height_px) - intr.cy_px) / intr.fy_px

    def to_world(idx: npt.NDArray[np.intp]) -> FloatArray:
        """World points of the pixels ``idx`` (row-major): each ray times its depth."""
        z = depth[idx].astype(np.float64)
        row, col = np.divmod(idx, intr.width_px)
        return transform_points(T, np.column_stack([ray_u[col] * z, ray_v[row] * z, z]))

    def in_workspace(p: FloatArray) -> npt.NDArray[np.bool_]:
        inside = (p[:, 0] >= lo[0]) & (p[:, 0] <= hi[0])
        for i in (1, 2):
            inside &= (p[:, i] >= lo[i]) & (p[:, i] <= hi[i])
        return inside

    # Plane fit on a sample of the workspace points (3x oversampled: some fall outside the box;
    # drawn with replacement, which is cheaper and does not matter to RANSAC).
    drawn = valid_idx[rng.integers(0, len(valid_idx), size=3 * cfg.plane_sample_size)]
    sample = to_world(drawn)
    sample = sample[in_workspace(sample)]
    if len(sample) == 0:
        return result(empty, "empty_workspace")
    plane = fit_table_plane(sample, cfg, rng)
    timings["plane"] = (time.perf_counter() - t0) * 1e3
    t1 = time.perf_counter()
    if plane is not None:
        # Height above the plane of every pixel, in the camera frame: with the ray (u', v', 1)
        # and the plane normal n_cam, height = z (n_cam . ray) + offset, by broadcasting.
        n_world = np.asarray(plane[:3])
        n_cam = (T[:3, :3].T @ n_world).astype(np.float32)
        du = ((np.arange(intr.width_px) - intr.cx_px) / intr.fx_px).astype(np.float32)
        dv = ((np.arange(intr.height_px) - intr.cy_px) / intr.fy_px).astype(np.float32)
        ray_dot_n = (n_cam[0] * du)[None, :] + (n_cam[1] * dv + n_cam[2])[:, None]
        # In place where a temporary would be made: the same bits, fewer passes over the image.
        z = np.where(valid, depth, 0).astype(np.float32, copy=False).reshape(ray_dot_n.shape)
        height = z * ray_dot_n
        height += np.float32(n_world @ T[:3, 3] + plane[3])
        band = noise.sigma_m(z, intr.fx_px)
        band *= np.float32(cfg.plane_band_sigmas)
        band += np.float32(cfg.plane_band_min_m)
        above = (height > band).reshape(-1)
        above &= valid
        keep_idx = np.flatnonzero(above)
        counts["num_table"] = int(len(valid_idx) - len(keep_idx))
    else:
        keep_idx = valid_idx
    points = to_world(keep_idx)
    points = points[in_workspace(points)]
    counts["num_in_workspace"] = len(points)
    timings["passthrough"] = (time.perf_counter() - t1) * 1e3
    if len(points) == 0:
        return result(empty, "no_object")
    t2 = time.perf_counter()
    voxels = voxel_downsample(points, cfg.voxel_leaf_m)
    timings["voxel"] = (time.perf_counter() - t2) * 1e3
    t3 = time.perf_counter()
    obj, clusters = largest_cluster(voxels, cfg.cluster_eps_m, cfg.min_cluster_points)
    counts["num_clusters"] = clusters
    timings["cluster"] = (time.perf_counter() - t3) * 1e3
    if len(obj) == 0:
        return result(obj, "no_object")
    t4 = time.perf_counter()
    normals = estimate_normals(
        obj, T[:3, 3], radius_m=cfg.normal_radius_m, max_nn=cfg.normal_max_nn
    )
    timings["normals"] = (time.perf_counter() - t4) * 1e3
    return result(obj, "ok", normals)


#: |cos| between a normal and its ray below which the two ways it can face are a tie: a
#: neighbourhood along one image row or column of the 1 mm depth steps comes out within ~1e-8
#: of perpendicular, and by a different ~1e-8 on another machine (measured).
_FACING_TIE = 1e-6


def estimate_normals(
    points_world: npt.ArrayLike, viewpoints_world: npt.ArrayLike, *, radius_m: float, max_nn: int
) -> FloatArray:
    """Unit surface normals, each flipped to face the camera that saw its point.

    Open3D's PCA normals over a hybrid neighbourhood (``max_nn`` nearest within ``radius_m``);
    a normal n at p is flipped when ``dot(n, viewpoint - p) < 0``; a normal perpendicular to its
    ray (|cos| <= 1e-6) faces the way of its largest component. Inputs are not modified.

    Args:
        points_world: (N, 3) finite points, world frame, [m].
        viewpoints_world: (N, 3) camera position each point was seen from, or one (3,) camera
            for all, world frame, [m].
        radius_m: neighbourhood radius, [m].
        max_nn: at most this many neighbours (>= 3).

    Returns:
        (N, 3) float64 outward unit normals, world frame.
    """
    if not (is_number(radius_m) and radius_m > 0):
        raise ConfigError(f"estimate_normals: radius_m must be a number > 0, got {radius_m!r}")
    if isinstance(max_nn, bool) or not isinstance(max_nn, int | np.integer) or max_nn < 3:
        raise ConfigError(f"estimate_normals: max_nn must be an integer >= 3, got {max_nn!r}")
    pts = np.array(points_world, dtype=np.float64).reshape(-1, 3)
    vps = np.asarray(viewpoints_world, dtype=np.float64)
    if vps.shape == (3,):
        vps = np.broadcast_to(vps, pts.shape)
    if vps.shape != pts.shape:
        raise PerceptionError(f"need one viewpoint per point: {vps.shape} vs {pts.shape}")
    if not (np.all(np.isfinite(pts)) and np.all(np.isfinite(vps))):
        raise PerceptionError("points and viewpoints must be finite (drop NaN points first)")
    if len(pts) == 0:
        return np.zeros((0, 3))
    pcd = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(pts))
    param = o3d.geometry.KDTreeSearchParamHybrid(radius=float(radius_m), max_nn=int(max_nn))
    pcd.estimate_normals(search_param=param)
    normals = np.array(pcd.normals, dtype=np.float64)
    to_camera = vps - pts
    facing = np.einsum("ij,ij->i", normals, to_camera)
    # A neighbourhood that lies in one plane through the camera (one image column along a
    # silhouette) has a normal exactly perpendicular to the ray: which way it faces is then
    # decided by rounding, differently on machines whose BLAS differs (#12, measured on the
    # report's pitcher). Such ties face the way of their largest component instead.
    tie = np.abs(facing) <= _FACING_TIE * np.linalg.norm(to_camera, axis=1)
    major = normals[np.arange(len(normals)), np.abs(normals).argmax(axis=1)]
    normals[np.where(tie, major, facing) < 0] *= -1.0
    return normals
