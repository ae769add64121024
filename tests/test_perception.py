"""perception/segmentation.py: segmenting an object from one depth frame, voxel grid, clustering."""

from __future__ import annotations

import math

import numpy as np
import pytest
import trimesh

from viewgrasp import ConfigError
from viewgrasp.geometry import look_at, make_pose
from viewgrasp.perception.segmentation import (
    SegmentationConfig,
    fit_table_plane,
    largest_cluster,
    segment,
    voxel_downsample,
)
from viewgrasp.robot import HOME_POSITION_WORLD
from viewgrasp.sensor import CameraIntrinsics, DepthFrame, DepthNoise
from viewgrasp.sim.depth_camera import DepthCamera
from viewgrasp.sim.objects import place_object, resolve_object
from viewgrasp.sim.raycast import RenderScene

NO_NOISE = DepthNoise("none")
CUBE_EDGE = 0.05
CUBE_CENTER = (0.3, 0.0, CUBE_EDGE / 2)
# From here the whole cube (top and the -x face) is one cluster; from the home pose the
# grazing -x face is sampled more sparsely than the clustering radius.
CUBE_EYE = (0.1, 0.0, 0.45)


@pytest.fixture(scope="module")
def cube_frame() -> DepthFrame:
    """A noise-free frame of a 5 cm cube standing on the table at (0.3, 0)."""
    cube = trimesh.creation.box(extents=(CUBE_EDGE,) * 3)
    cube.apply_translation(CUBE_CENTER)
    cam = DepthCamera(noise=NO_NOISE, depth_unit_m=0.0)
    return cam.render(
        RenderScene([cube]), look_at(CUBE_EYE, CUBE_CENTER), rng=np.random.default_rng(0)
    )


def assert_inside_cube(points: np.ndarray, tol: float) -> None:
    lo = np.array(CUBE_CENTER) - CUBE_EDGE / 2 - tol
    hi = np.array(CUBE_CENTER) + CUBE_EDGE / 2 + tol
    assert np.all((points >= lo) & (points <= hi)), (points.min(axis=0), points.max(axis=0))


def test_cube_on_the_table_segments_into_one_cluster_inside_the_cube(
    cube_frame: DepthFrame,
) -> None:
    seg = segment(cube_frame, noise=NO_NOISE, rng=np.random.default_rng(0))
    assert seg.status == "ok"
    assert seg.num_clusters == 1
    assert len(seg.points_world) > 100
    # A voxel centroid lies within the cube up to the voxel edge (4 mm).
    assert_inside_cube(seg.points_world, tol=0.004)
    # Nothing of the table: every point is above the 2 mm table band.
    assert seg.points_world[:, 2].min() > 0.002
    # Both the top face and the face toward the camera are in the cloud.
    assert np.any(seg.points_world[:, 2] > CUBE_EDGE - 0.002)
    assert np.any(seg.points_world[:, 0] < CUBE_CENTER[0] - CUBE_EDGE / 2 + 0.002)
    # The fitted table is z = 0.
    assert seg.plane_world is not None
    a, b, c, d = seg.plane_world
    np.testing.assert_allclose([a, b, c, d], [0.0, 0.0, 1.0, 0.0], atol=1e-6)
    assert seg.num_table > 0.9 * seg.num_pixels_valid
    assert seg.num_pixels_nonfinite == 0


def test_cube_normals_are_unit_and_face_the_camera(cube_frame: DepthFrame) -> None:
    seg = segment(cube_frame, noise=NO_NOISE, rng=np.random.default_rng(0))
    pts, normals = seg.points_world, seg.normals_world
    assert normals.shape == pts.shape
    np.testing.assert_allclose(np.linalg.norm(normals, axis=1), 1.0, atol=1e-9)
    assert np.all(np.einsum("ij,ij->i", normals, np.array(CUBE_EYE) - pts) > 0)
    # Away from the edges, the top face points up and the near face points along -x.
    half = CUBE_EDGE / 2
    inner = np.all(np.abs(pts[:, :2] - CUBE_CENTER[:2]) < half - 0.012, axis=1)
    top = inner & (pts[:, 2] > CUBE_EDGE - 0.002)
    assert top.sum() > 20
    assert np.all(normals[top] @ [0.0, 0.0, 1.0] > 0.99)
    side = (pts[:, 0] < CUBE_CENTER[0] - half + 0.002) & (np.abs(pts[:, 1]) < half - 0.012)
    side &= (pts[:, 2] > 0.014) & (pts[:, 2] < CUBE_EDGE - 0.014)
    assert side.sum() > 5
    assert np.all(normals[side] @ [-1.0, 0.0, 0.0] > 0.99)


def test_cube_with_noise_still_segments(cube_frame: DepthFrame) -> None:
    cube = trimesh.creation.box(extents=(CUBE_EDGE,) * 3)
    cube.apply_translation(CUBE_CENTER)
    cam = DepthCamera()
    frame = cam.render(
        RenderScene([cube]), look_at(CUBE_EYE, CUBE_CENTER), rng=np.random.default_rng(0)
    )
    seg = segment(frame, noise=cam.noise, rng=np.random.default_rng(0))
    assert seg.status == "ok"
    # Depth noise at ~0.5 m is ~1 mm, so 3 sigma + the voxel edge bounds the spread.
    assert_inside_cube(seg.points_world, tol=0.008)


def test_segmentation_is_reproducible_for_a_seed(cube_frame: DepthFrame) -> None:
    a = segment(cube_frame, noise=NO_NOISE, rng=np.random.default_rng(3))
    b = segment(cube_frame, noise=NO_NOISE, rng=np.random.default_rng(3))
    np.testing.assert_array_equal(a.points_world, b.points_world)


def test_all_nan_depth_is_no_depth_without_raising() -> None:
    intr = CameraIntrinsics()
    frame = DepthFrame(
        np.full((intr.height_px, intr.width_px), np.nan, dtype=np.float32),
        intr,
        look_at(HOME_POSITION_WORLD, CUBE_CENTER),
    )
    seg = segment(frame, rng=np.random.default_rng(0))
    assert seg.status == "no_depth"
    assert seg.points_world.shape == (0, 3)
    assert seg.normals_world.shape == (0, 3)
    assert seg.num_pixels_valid == 0
    assert seg.num_pixels_nonfinite == intr.width_px * intr.height_px
    assert seg.plane_world is None


def test_all_zero_depth_is_no_depth() -> None:
    intr = CameraIntrinsics()
    frame = DepthFrame(np.zeros((480, 640), dtype=np.float32), intr, np.eye(4))
    seg = segment(frame, rng=np.random.default_rng(0))
    assert seg.status == "no_depth"
    assert seg.num_pixels_nonfinite == 0


def test_half_nonfinite_image_still_segments_and_counts_them(cube_frame: DepthFrame) -> None:
    depth = cube_frame.depth_m.copy()
    # Every odd row: NaN in even columns, +inf and -inf alternating in odd columns.
    depth[1::2, 0::2] = np.nan
    depth[1::2, 1::4] = np.inf
    depth[1::2, 3::4] = -np.inf
    frame = DepthFrame(depth, cube_frame.intrinsics, cube_frame.T_world_cam)
    seg = segment(frame, noise=NO_NOISE, rng=np.random.default_rng(0))
    assert seg.num_pixels_nonfinite == 240 * 640
    assert seg.num_pixels_valid == int(np.count_nonzero(cube_frame.valid_mask()[0::2]))
    assert seg.status == "ok"
    assert len(seg.points_world) > 50
    assert np.all(np.isfinite(seg.points_world))
    assert_inside_cube(seg.points_world, tol=0.004)


def test_segment_does_not_mutate_the_frame(cube_frame: DepthFrame) -> None:
    before = cube_frame.depth_m.copy()
    segment(cube_frame, noise=NO_NOISE, rng=np.random.default_rng(0))
    np.testing.assert_array_equal(cube_frame.depth_m, before)


@pytest.mark.parametrize("noise", ["none", "d400"])
def test_table_alone_is_no_object(noise: str) -> None:
    cam = DepthCamera(noise=DepthNoise(noise))  # type: ignore[arg-type]
    frame = cam.render(
        RenderScene([]), look_at(HOME_POSITION_WORLD, (0.3, 0.0, 0.0)), rng=np.random.default_rng(0)
    )
    seg = segment(frame, noise=cam.noise, rng=np.random.default_rng(0))
    assert seg.status == "no_object"
    assert seg.points_world.shape == (0, 3)
    assert seg.plane_world is not None


def test_looking_away_from_the_workspace_is_empty_workspace() -> None:
    # Straight down from 0.2 m at the table corner: the image covers x in [-0.37, -0.03],
    # y in [0.375, 0.625], all outside the pass-through box (|y - 0| <= 0.35).
    cam = DepthCamera(noise=NO_NOISE, depth_unit_m=0.0)
    frame = cam.render(
        RenderScene([]), look_at((-0.2, 0.5, 0.2), (-0.2, 0.5, 0.0)), rng=np.random.default_rng(0)
    )
    assert frame.valid_mask().any()
    seg = segment(frame, noise=NO_NOISE, rng=np.random.default_rng(0))
    assert seg.status == "empty_workspace"
    assert seg.points_world.shape == (0, 3)


def test_knife_from_home_with_noise() -> None:
    placed = place_object(resolve_object("knife"), 0)
    cam = DepthCamera()
    frame = cam.render(
        RenderScene([placed.mesh_world]),
        look_at(HOME_POSITION_WORLD, placed.center_world),
        rng=np.random.default_rng(0),
    )
    seg = segment(frame, noise=cam.noise, rng=np.random.default_rng(0))
    assert seg.status == "ok"
    assert len(seg.points_world) >= 50
    lo, hi = placed.mesh_world.bounds
    inside = np.all((seg.points_world >= lo - 0.005) & (seg.points_world <= hi + 0.005), axis=1)
    assert inside.mean() > 0.9
    # The 21 cm knife is seen along most of its length.
    span = np.ptp(seg.points_world, axis=0)
    assert span[0] > 0.15


# --- a tilted table -------------------------------------------------------------------------------


def tilted_table_frame(
    tilt_deg: float, noise: DepthNoise = NO_NOISE
) -> tuple[DepthFrame, np.ndarray]:
    """A home view of a 1 x 1 m slab whose top is the plane through (0.3, 0, 0)
    turned ``tilt_deg`` about y, with a 5 cm cube standing on it at that point (no z = 0
    table). Returns the frame and T_world_top (z = the top's normal)."""
    c, s = math.cos(math.radians(tilt_deg)), math.sin(math.radians(tilt_deg))
    T = make_pose(np.array([[c, 0.0, s], [0.0, 1.0, 0.0], [-s, 0.0, c]]), [0.3, 0.0, 0.0])
    slab = trimesh.creation.box(extents=(1.0, 1.0, 0.01))
    slab.apply_translation([0.0, 0.0, -0.005])
    cube = trimesh.creation.box(extents=(CUBE_EDGE,) * 3)
    cube.apply_translation([0.0, 0.0, CUBE_EDGE / 2])
    for mesh in (slab, cube):
        mesh.apply_transform(T)
    frame = DepthCamera(noise=noise).render(
        RenderScene([slab, cube], table=None),
        look_at(HOME_POSITION_WORLD, (0.3, 0.0, 0.0)),
        rng=np.random.default_rng(0),
    )
    return frame, T


def plane_tilt_error_deg(plane: tuple[float, float, float, float], normal: np.ndarray) -> float:
    return math.degrees(math.acos(min(1.0, abs(float(np.dot(plane[:3], normal))))))


@pytest.mark.parametrize("noise", ["none", "d400"])
def test_a_table_tilted_10_deg_is_fitted_and_the_cube_segmented(noise: str) -> None:
    model = DepthNoise(noise)  # type: ignore[arg-type]
    frame, T = tilted_table_frame(10.0, model)
    plane = fit_table_plane(frame.points_world(), SegmentationConfig(), np.random.default_rng(0))
    assert plane is not None
    assert plane_tilt_error_deg(plane, T[:3, 2]) < 0.5
    assert plane[2] > 0  # the normal points up
    assert abs(float(np.dot(plane[:3], T[:3, 3])) + plane[3]) < 1e-3  # through (0.3, 0, 0)
    seg = segment(frame, noise=model, rng=np.random.default_rng(0))
    assert seg.status == "ok" and seg.num_clusters == 1
    assert seg.plane_world is not None
    assert plane_tilt_error_deg(seg.plane_world, T[:3, 2]) < 0.5
    assert seg.num_table > 0.9 * seg.num_pixels_valid
    # What is left is the cube, in the tilted table's frame: a voxel edge (4 mm) of slack, plus
    # 3 sigma of the depth noise at the ~0.95 m range (3.8 mm).
    local = (seg.points_world - T[:3, 3]) @ T[:3, :3]
    half, tol = CUBE_EDGE / 2, 0.004 + 3 * float(model.sigma_m(0.95, 385.0))
    assert np.all(np.abs(local[:, :2]) <= half + tol)
    assert np.all((local[:, 2] > 0.002) & (local[:, 2] <= CUBE_EDGE + tol))
    assert np.any(local[:, 2] > CUBE_EDGE - 0.002)  # its top face is there


def test_a_plane_tilted_30_deg_is_not_the_table() -> None:
    frame, T = tilted_table_frame(30.0)
    points = frame.points_world()
    # 30 deg is more than max_plane_tilt_deg (20): no table, though the plane is found ...
    assert fit_table_plane(points, SegmentationConfig(), np.random.default_rng(0)) is None
    wider = SegmentationConfig(max_plane_tilt_deg=35.0)
    plane = fit_table_plane(points, wider, np.random.default_rng(0))
    assert plane is not None and plane_tilt_error_deg(plane, T[:3, 2]) < 0.5
    # ... so segment removes nothing as table, and the slab joins the cube in one big cluster.
    seg = segment(frame, noise=NO_NOISE, rng=np.random.default_rng(0))
    assert seg.plane_world is None
    assert seg.num_table == 0
    assert seg.status == "ok" and seg.num_clusters == 1
    local = (seg.points_world - T[:3, 3]) @ T[:3, :3]
    assert np.ptp(local[:, 0]) > 0.3 and np.ptp(local[:, 1]) > 0.3  # far wider than the cube
    assert np.mean(np.abs(local[:, 2]) < 0.002) > 0.9  # mostly the slab's top


# --- voxel grid and clustering -------------------------------------------------------------------


def test_voxel_downsample_of_a_grid_gives_one_centroid_per_voxel() -> None:
    leaf = 0.01
    idx = np.stack(np.meshgrid(*[np.arange(4)] * 3, indexing="ij"), -1).reshape(-1, 3)
    centers = (idx + 0.5) * leaf
    # Eight points at +-2 mm about each voxel centre.
    offsets = np.stack(np.meshgrid(*[[-0.002, 0.002]] * 3, indexing="ij"), -1).reshape(-1, 3)
    points = (centers[:, None, :] + offsets[None, :, :]).reshape(-1, 3)
    out = voxel_downsample(points, leaf)
    assert out.shape == (64, 3)
    order = np.lexsort(out.T[::-1])
    np.testing.assert_allclose(out[order], centers[np.lexsort(centers.T[::-1])], atol=1e-12)


def test_voxel_downsample_of_nothing() -> None:
    assert voxel_downsample(np.zeros((0, 3)), 0.01).shape == (0, 3)


def test_voxel_downsample_with_negative_coordinates() -> None:
    points = np.array([[-0.001, 0.0, 0.0], [0.001, 0.0, 0.0], [-0.009, 0.0, 0.0]])
    out = voxel_downsample(points, 0.01)
    assert out.shape == (2, 3)
    np.testing.assert_allclose(sorted(out[:, 0]), [-0.005, 0.001])


def test_largest_cluster_separates_two_boxes(box_grid) -> None:
    big = box_grid((0.05, 0.05, 0.05), center=(0.3, 0.0, 0.1), step_m=0.004)
    small = box_grid((0.03, 0.03, 0.03), center=(0.3, 0.1 + 0.04, 0.1), step_m=0.004)
    gap = small[:, 1].min() - big[:, 1].max()
    assert gap == pytest.approx(0.1, abs=1e-9)
    cluster, count = largest_cluster(np.vstack([small, big]), eps_m=0.012, min_points=10)
    assert count == 2
    assert len(cluster) == len(big)
    np.testing.assert_allclose(np.sort(cluster, axis=0), np.sort(big, axis=0))


def test_largest_cluster_ignores_small_clusters(box_grid) -> None:
    big = box_grid((0.05, 0.05, 0.05), step_m=0.004)
    speck = np.array([[0.3, 0.2, 0.1], [0.301, 0.2, 0.1]])
    cluster, count = largest_cluster(np.vstack([big, speck]), eps_m=0.012, min_points=10)
    assert count == 1
    assert len(cluster) == len(big)


def test_largest_cluster_of_too_few_points() -> None:
    cluster, count = largest_cluster(np.zeros((3, 3)), eps_m=0.01, min_points=10)
    assert cluster.shape == (0, 3)
    assert count == 0


@pytest.mark.parametrize(
    "kwargs",
    [
        {"voxel_leaf_m": 0.0},
        {"cluster_eps_m": -1.0},
        {"min_cluster_points": 0},
        {"plane_sample_size": 2},
        {"workspace_min_world": (1.0, 0.0, 0.0), "workspace_max_world": (0.0, 1.0, 1.0)},
    ],
)
def test_segmentation_config_rejects_bad_values(kwargs: dict[str, object]) -> None:
    with pytest.raises(ConfigError):
        SegmentationConfig(**kwargs)  # type: ignore[arg-type]
