"""perception/self_filter.py and sim/occlusion.py: the arm's pixels out of a depth frame, and
how much the arm hides."""

from __future__ import annotations

import math

import numpy as np
import pytest
import trimesh
from scipy.spatial import Delaunay

from viewgrasp import ConfigError
from viewgrasp._o3d import o3d
from viewgrasp.geometry import invert_pose, look_at, transform_points
from viewgrasp.perception.segmentation import segment
from viewgrasp.perception.self_filter import SelfFilterConfig, filter_robot_pixels
from viewgrasp.sensor import CameraIntrinsics, DepthFrame, DepthNoise
from viewgrasp.sim.depth_camera import DepthCamera
from viewgrasp.sim.occlusion import OcclusionStats, occlusion_stats
from viewgrasp.sim.raycast import RenderScene

NO_NOISE = DepthNoise("none")
F_PX = 385.0  # the default intrinsics' focal length


def box(lo: tuple[float, float, float], hi: tuple[float, float, float]) -> trimesh.Trimesh:
    """An axis-aligned box mesh between two corners, world frame, [m]."""
    lo_, hi_ = np.asarray(lo), np.asarray(hi)
    mesh = trimesh.creation.box(extents=hi_ - lo_)
    mesh.apply_translation((lo_ + hi_) / 2)
    return mesh


def distance_to_surface(mesh: trimesh.Trimesh, points: np.ndarray) -> np.ndarray:
    """(N,) unsigned distance of each point to the mesh surface, [m]."""
    scene = o3d.t.geometry.RaycastingScene()
    scene.add_triangles(
        o3d.core.Tensor(np.asarray(mesh.vertices, dtype=np.float32)),
        o3d.core.Tensor(np.asarray(mesh.faces, dtype=np.uint32)),
    )
    return scene.compute_distance(o3d.core.Tensor(points.astype(np.float32))).numpy()


def silhouette_px(
    mesh: trimesh.Trimesh, T_world_cam: np.ndarray, intr: CameraIntrinsics
) -> np.ndarray:
    """(H, W) True where a pixel's ray passes inside a convex mesh in front of the camera: the
    pixel centre lies in the convex hull of the projected vertices (no ray casting)."""
    pc = transform_points(invert_pose(T_world_cam), mesh.vertices)
    assert np.all(pc[:, 2] > 0)
    uv = np.stack(
        [
            intr.fx_px * pc[:, 0] / pc[:, 2] + intr.cx_px,
            intr.fy_px * pc[:, 1] / pc[:, 2] + intr.cy_px,
        ],
        axis=1,
    )
    u, v = np.meshgrid(np.arange(intr.width_px), np.arange(intr.height_px))
    pixels = np.stack([u.reshape(-1), v.reshape(-1)], axis=1)
    return (Delaunay(uv).find_simplex(pixels) >= 0).reshape(u.shape)


def square_px(edge_m: float, depth_m: float) -> float:
    """Pixel area of a square of edge ``edge_m`` facing the camera at ``depth_m``."""
    return (edge_m / depth_m * F_PX) ** 2


# A 10.4 cm cube on the table seen straight down from 0.6 m: its top at depth 0.496 m. (Sizes
# chosen so that no edge projects exactly onto a pixel centre.)
CUBE = box((0.248, -0.052, 0.0), (0.352, 0.052, 0.104))
CAMERA_H = 0.6
T_DOWN = look_at([0.3, 0.0, CAMERA_H], [0.3, 0.0, 0.0])
INTR = CameraIntrinsics()


# --- the arm in front of the object --------------------------------------------------------------


def test_plate_in_front_of_the_cube_is_seen_and_hides_what_it_covers() -> None:
    # A 4 cm plate (the arm) hovering above the cube: its top at depth 0.295 m.
    plate = box((0.28, -0.02, 0.295), (0.32, 0.02, 0.305))
    cam = DepthCamera(noise=NO_NOISE)
    frame, layers = cam.render_layers(
        RenderScene([CUBE]), T_DOWN, rng=np.random.default_rng(0), occluders=[plate]
    )
    robot = layers.robot_depth_m
    arm = np.isfinite(robot) & (robot <= layers.nearest_depth_m()) & frame.valid_mask()
    expected_arm = silhouette_px(plate, T_DOWN, INTR)
    expected_cube = silhouette_px(CUBE, T_DOWN, INTR)
    np.testing.assert_array_equal(arm, expected_arm)
    assert arm.sum() == pytest.approx(square_px(0.04, 0.295), rel=0.03)  # 52.2 px square
    np.testing.assert_allclose(frame.depth_m[arm], 0.295, atol=1e-5)
    # Behind every arm pixel lies the cube's top, which the frame does not show.
    np.testing.assert_allclose(layers.object_depth_m[arm], 0.496, atol=1e-5)
    # Elsewhere the cube's top is seen as before.
    np.testing.assert_array_equal(
        np.isclose(frame.depth_m, 0.496, atol=1e-5), expected_cube & ~expected_arm
    )

    stats = occlusion_stats(layers, cam.intrinsics)
    assert stats.robot_pixels == expected_arm.sum()  # all of the plate returns depth here
    assert stats.object_pixels == expected_cube.sum()
    assert stats.object_pixels == pytest.approx(square_px(0.104, 0.496), rel=0.03)
    assert stats.object_pixels_hidden == stats.robot_pixels  # the plate lies inside the cube
    assert stats.hidden_fraction == pytest.approx(
        square_px(0.04, 0.295) / square_px(0.104, 0.496), rel=0.05
    )
    assert stats.hidden_fraction == stats.object_pixels_hidden / stats.object_pixels

    filtered, removed = filter_robot_pixels(frame, robot)
    assert removed == stats.robot_pixels
    assert not np.any(filtered.valid_mask() & arm)
    np.testing.assert_array_equal(filtered.depth_m[~arm], frame.depth_m[~arm])


def test_arm_beside_the_object_hides_nothing() -> None:
    # Off the optical axis the plate's inner side face is seen too: the silhouette counts it.
    plate = box((0.40, -0.02, 0.295), (0.44, 0.02, 0.305))
    cam = DepthCamera(noise=NO_NOISE)
    _, layers = cam.render_layers(
        RenderScene([CUBE]), T_DOWN, rng=np.random.default_rng(0), occluders=[plate]
    )
    stats = occlusion_stats(layers, cam.intrinsics)
    assert stats.robot_pixels == silhouette_px(plate, T_DOWN, INTR).sum()
    assert stats.robot_pixels > square_px(0.04, 0.295)
    assert stats.object_pixels == silhouette_px(CUBE, T_DOWN, INTR).sum()
    assert stats.object_pixels_hidden == 0
    assert stats.hidden_fraction == 0.0


def test_arm_closer_than_min_range_returns_nothing_and_hides_the_object() -> None:
    # A 1 cm plate 10 cm in front of the camera (min range 0.175 m), over the cube.
    plate = box((0.2952, -0.0048, 0.495), (0.3048, 0.0048, 0.5))
    cam = DepthCamera(noise=NO_NOISE)
    assert cam.intrinsics.min_range_m > CAMERA_H - 0.5
    scene = RenderScene([CUBE])
    frame, layers = cam.render_layers(
        scene, T_DOWN, rng=np.random.default_rng(0), occluders=[plate]
    )
    without = cam.render(scene, T_DOWN, rng=np.random.default_rng(0))
    robot = np.isfinite(layers.robot_depth_m)
    np.testing.assert_array_equal(robot, silhouette_px(plate, T_DOWN, INTR))
    np.testing.assert_allclose(layers.robot_depth_m[robot], 0.1, atol=1e-5)
    assert np.all(frame.depth_m[robot] == 0.0)  # no return, like a finger in front of a D435
    np.testing.assert_allclose(without.depth_m[robot], 0.496, atol=1e-5)  # the cube was there
    np.testing.assert_array_equal(frame.depth_m[~robot], without.depth_m[~robot])

    stats = occlusion_stats(layers, cam.intrinsics)
    assert stats.robot_pixels == robot.sum()
    assert stats.object_pixels_hidden == robot.sum()
    assert stats.object_pixels == silhouette_px(CUBE, T_DOWN, INTR).sum()
    # Those pixels hold no depth, so there is nothing left for the filter to remove.
    _, removed = filter_robot_pixels(frame, layers.robot_depth_m)
    assert removed == 0


@pytest.mark.parametrize(("h", "intr"), [(0.25, INTR), (0.6, CameraIntrinsics(max_range_m=0.45))])
def test_object_out_of_the_camera_range_is_not_an_object_pixel(
    h: float, intr: CameraIntrinsics
) -> None:
    # The cube's top is at 0.146 m (inside the 0.175 m minimum range) or 0.496 m (beyond a
    # 0.45 m maximum range): the camera could not see it even with the arm absent.
    T = look_at([0.3, 0.0, h], [0.3, 0.0, 0.0])
    cam = DepthCamera(intrinsics=intr, noise=NO_NOISE)
    frame, layers = cam.render_layers(RenderScene([CUBE]), T, rng=np.random.default_rng(0))
    cube = np.isfinite(layers.object_depth_m)
    assert cube.sum() > 5000
    assert not frame.valid_mask()[cube].any()  # indeed, no depth there
    stats = occlusion_stats(layers, intr)
    assert stats.object_pixels == 0
    assert stats.hidden_fraction == 0.0


def test_surfaces_under_the_table_are_neither_arm_nor_object() -> None:
    # Cube and plate below the table top z = 0: they are in their own layers, but the table
    # hides them from the camera.
    under_cube = box((0.25, -0.05, -0.2), (0.35, 0.05, -0.1))
    under_plate = box((0.28, -0.02, -0.05), (0.32, 0.02, -0.04))
    cam = DepthCamera(noise=NO_NOISE)
    frame, layers = cam.render_layers(
        RenderScene([under_cube]), T_DOWN, rng=np.random.default_rng(0), occluders=[under_plate]
    )
    assert np.isfinite(layers.object_depth_m).sum() > 1000
    assert np.isfinite(layers.robot_depth_m).sum() > 500
    np.testing.assert_allclose(frame.depth_m, CAMERA_H, atol=1e-5)  # only the table is seen
    assert occlusion_stats(layers, cam.intrinsics) == OcclusionStats(0, 0, 0, 0.0)


# --- filter, then segment ------------------------------------------------------------------------

# A 5 cm cube seen obliquely with a gripper finger standing 8 mm in front of it: unfiltered, the
# finger's points join the cube's cluster.
SMALL_CUBE = box((0.275, -0.025, 0.0), (0.325, 0.025, 0.05))
FINGER = box((0.259, -0.01, 0.005), (0.267, 0.01, 0.09))
OBLIQUE_EYE = (0.1, 0.0, 0.45)


def test_filtered_segmentation_keeps_the_object_and_drops_the_finger() -> None:
    cam = DepthCamera()  # with the D400 noise
    T = look_at(OBLIQUE_EYE, (0.3, 0.0, 0.025))
    frame, layers = cam.render_layers(
        RenderScene([SMALL_CUBE]), T, rng=np.random.default_rng(0), occluders=[FINGER]
    )
    stats = occlusion_stats(layers, cam.intrinsics)
    assert stats.robot_pixels > 300
    assert 0.05 < stats.hidden_fraction < 0.5  # the finger hides part of the cube's near face

    raw = segment(frame, noise=cam.noise, rng=np.random.default_rng(0))
    assert raw.status == "ok"
    # Without the filter the finger is part of the "object": the test below can fail.
    assert np.count_nonzero(distance_to_surface(FINGER, raw.points_world) < 0.005) > 50

    filtered, removed = filter_robot_pixels(frame, layers.robot_depth_m)
    assert removed == stats.robot_pixels
    seg = segment(filtered, noise=cam.noise, rng=np.random.default_rng(0))
    assert seg.status == "ok"
    assert len(seg.points_world) > 200
    assert distance_to_surface(FINGER, seg.points_world).min() > 0.005
    # Every point is the cube's (a voxel centroid, with ~0.5 mm noise), and the cube's
    # visible top and near face are there.
    assert distance_to_surface(SMALL_CUBE, seg.points_world).max() < 0.004
    assert np.any(seg.points_world[:, 2] > 0.048)
    assert np.any(seg.points_world[:, 0] < 0.277)


# --- the filter rule -----------------------------------------------------------------------------


def tiny_frame(depth: list[list[float]]) -> DepthFrame:
    intr = CameraIntrinsics(width_px=4, height_px=2, fx_px=2.0, fy_px=2.0, cx_px=1.5, cy_px=0.5)
    return DepthFrame(np.array(depth, dtype=np.float32), intr, np.eye(4))


def test_filter_drops_pixels_at_or_behind_the_padded_model_surface() -> None:
    inf, nan = math.inf, math.nan
    frame = tiny_frame([[0.50, 0.489, 0.491, 0.0], [inf, 0.80, 0.30, nan]])
    model = np.array([[0.5, 0.5, 0.5, 0.5], [0.5, inf, nan, 0.5]], dtype=np.float32)
    filtered, removed = filter_robot_pixels(frame, model, SelfFilterConfig(padding_m=0.01))
    # On the model surface: robot. 11 mm in front: kept (an object in front of the arm).
    # 9 mm in front: within the padding, robot. No return (0, inf, NaN): not counted, left as
    # it was. No model (inf, NaN): kept.
    np.testing.assert_array_equal(
        filtered.depth_m,
        np.array([[0.0, 0.489, 0.0, 0.0], [inf, 0.80, 0.30, nan]], dtype=np.float32),
    )
    assert removed == 2
    _, removed_unpadded = filter_robot_pixels(frame, model, SelfFilterConfig(padding_m=0.0))
    assert removed_unpadded == 1


def test_filter_returns_a_copy_and_leaves_the_frame_alone() -> None:
    frame = tiny_frame([[0.5] * 4] * 2)
    before = frame.depth_m.copy()
    filtered, removed = filter_robot_pixels(frame, np.full((2, 4), 0.5, dtype=np.float32))
    assert removed == 8
    assert not filtered.valid_mask().any()
    np.testing.assert_array_equal(frame.depth_m, before)
    assert filtered.T_world_cam is not frame.T_world_cam
    np.testing.assert_array_equal(filtered.T_world_cam, frame.T_world_cam)
    assert filtered.intrinsics == frame.intrinsics


# --- bad input -----------------------------------------------------------------------------------


@pytest.mark.parametrize("padding", [math.nan, -0.001, math.inf, True])
def test_padding_must_be_a_finite_number_at_least_zero(padding: float) -> None:
    with pytest.raises(ConfigError, match=r"padding_m must be a number >= 0"):
        SelfFilterConfig(padding_m=padding)


def test_robot_depth_of_the_wrong_shape_names_both_shapes() -> None:
    frame = tiny_frame([[0.5] * 4] * 2)
    with pytest.raises(ConfigError, match=r"\(4, 2\).*\(2, 4\)"):
        filter_robot_pixels(frame, np.ones((4, 2), dtype=np.float32))


def test_occlusion_stats_rejects_layers_of_another_camera() -> None:
    cam = DepthCamera(noise=NO_NOISE)
    _, layers = cam.render_layers(RenderScene([CUBE]), T_DOWN, rng=np.random.default_rng(0))
    with pytest.raises(ConfigError, match=r"\(480, 640\).*\(240, 320\)"):
        occlusion_stats(layers, CameraIntrinsics(width_px=320, height_px=240))


def test_occlusion_stats_without_object_or_arm_is_all_zero() -> None:
    cam = DepthCamera(noise=NO_NOISE)
    _, layers = cam.render_layers(RenderScene([]), T_DOWN, rng=np.random.default_rng(0))
    stats = occlusion_stats(layers, cam.intrinsics)
    assert stats == OcclusionStats(0, 0, 0, 0.0)
    assert stats.to_dict() == {
        "robot_pixels": 0,
        "object_pixels": 0,
        "object_pixels_hidden": 0,
        "hidden_fraction": 0.0,
    }
