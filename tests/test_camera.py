"""camera.py: intrinsics, ray-cast depth on known geometry, the D400 noise model."""

from __future__ import annotations

import math

import numpy as np
import pytest
import trimesh

from viewgrasp import ConfigError
from viewgrasp.camera import (
    CameraIntrinsics,
    DepthCamera,
    DepthFrame,
    DepthNoise,
    RenderScene,
    TableSpec,
)
from viewgrasp.geometry import look_at

NO_NOISE = DepthNoise("none")


def down_pose(h: float) -> np.ndarray:
    """Camera at (0.3, 0, h) looking straight down at (0.3, 0, 0)."""
    return look_at([0.3, 0.0, h], [0.3, 0.0, 0.0])


@pytest.fixture(scope="module")
def table_only() -> RenderScene:
    return RenderScene([], table=TableSpec())


# --- intrinsics ----------------------------------------------------------------------------------


def test_default_intrinsics_are_a_d435_depth_stream() -> None:
    intr = CameraIntrinsics.realsense_d435()
    assert (intr.width_px, intr.height_px) == (640, 480)
    expected_K = np.array([[385.0, 0.0, 319.5], [0.0, 385.0, 239.5], [0.0, 0.0, 1.0]])
    np.testing.assert_allclose(intr.K, expected_K)
    h, v = intr.fov_deg
    assert h == pytest.approx(2 * math.degrees(math.atan(320 / 385)), abs=1e-9)
    assert v == pytest.approx(2 * math.degrees(math.atan(240 / 385)), abs=1e-9)
    assert h == pytest.approx(79.5, abs=0.1)
    assert v == pytest.approx(63.9, abs=0.1)


@pytest.mark.parametrize(
    "kwargs",
    [
        {"width_px": 0},
        {"height_px": 1},
        {"fx_px": 0.0},
        {"fy_px": -385.0},
        {"fx_px": float("nan")},
        {"min_range_m": -0.1},
        {"min_range_m": 3.0, "max_range_m": 1.0},
        {"min_range_m": 1.0, "max_range_m": 1.0},
        {"max_range_m": float("nan")},
    ],
)
def test_intrinsics_reject_bad_values(kwargs: dict[str, float]) -> None:
    with pytest.raises(ConfigError):
        CameraIntrinsics(**kwargs)  # type: ignore[arg-type]


def test_intrinsics_reject_fractional_image_size() -> None:
    with pytest.raises(ConfigError):
        CameraIntrinsics(width_px=640.5)  # type: ignore[arg-type]


# --- depth on known geometry ---------------------------------------------------------------------


@pytest.mark.parametrize("h", [0.3, 0.6])
def test_table_seen_straight_down_has_depth_h_everywhere(table_only: RenderScene, h: float) -> None:
    cam = DepthCamera(noise=NO_NOISE)
    frame = cam.render(table_only, down_pose(h), rng=np.random.default_rng(0))
    assert frame.depth_m.shape == (480, 640)
    assert frame.depth_m.dtype == np.float32
    # At these heights the whole image lies on the 1.2 x 1.2 m table.
    assert frame.valid_mask().all()
    np.testing.assert_allclose(frame.depth_m, h, atol=1e-5)
    pts = frame.points_world()
    assert pts.shape == (640 * 480, 3)
    np.testing.assert_allclose(pts[:, 2], 0.0, atol=1e-5)


def test_table_edges_bound_the_valid_pixels(table_only: RenderScene) -> None:
    # From 1.5 m the image overhangs the table; a pixel (u, v) hits the world point
    # x = 0.3 + 1.5 (u - 319.5) / 385, y = -1.5 (v - 239.5) / 385 (camera y = world -y).
    h = 1.5
    frame = DepthCamera(noise=NO_NOISE).render(
        table_only, down_pose(h), rng=np.random.default_rng(0)
    )
    u, v = np.meshgrid(np.arange(640), np.arange(480))
    x = 0.3 + h * (u - 319.5) / 385.0
    y = -h * (v - 239.5) / 385.0
    expected = (x >= -0.3) & (x <= 0.9) & (y >= -0.6) & (y <= 0.6)
    np.testing.assert_array_equal(frame.valid_mask(), expected)
    assert int(expected.sum()) == 308 * 308
    np.testing.assert_allclose(frame.depth_m[expected], h, atol=1e-5)
    assert np.all(frame.depth_m[~expected] == 0.0)  # no return is 0, as a RealSense reports
    np.testing.assert_allclose(frame.points_world()[:, 2], 0.0, atol=1e-5)


def test_table_closer_than_min_range_gives_no_return(table_only: RenderScene) -> None:
    frame = DepthCamera(noise=NO_NOISE).render(
        table_only, down_pose(0.15), rng=np.random.default_rng(0)
    )
    assert not frame.valid_mask().any()
    assert frame.points_world().shape == (0, 3)


def test_cast_depth_without_table_or_meshes_is_inf() -> None:
    depth = RenderScene([], table=None).cast_depth(down_pose(0.5), CameraIntrinsics())
    assert depth.shape == (480, 640)
    assert np.all(np.isinf(depth))


@pytest.mark.parametrize("d", [0.3, 0.75])
def test_box_face_at_known_distance(d: float) -> None:
    # A 40 cm cube whose -x face is the plane x = 0.1; the camera looks along +x from 0.1 - d.
    box = trimesh.creation.box(extents=(0.4, 0.4, 0.4))
    box.apply_translation((0.3, 0.0, 0.2))
    eye = np.array([0.1 - d, 0.0, 0.2])
    frame = DepthCamera(noise=NO_NOISE).render(
        RenderScene([box], table=None), look_at(eye, [0.3, 0.0, 0.2]), rng=np.random.default_rng(0)
    )
    assert frame.depth_m[240, 320] == pytest.approx(d, abs=1e-5)
    assert frame.depth_m[239, 319] == pytest.approx(d, abs=1e-5)
    # The face spans +-0.2 m about the optical axis: every pixel seeing it has depth d.
    hits = frame.valid_mask()
    np.testing.assert_allclose(frame.depth_m[hits], d, atol=1e-5)
    np.testing.assert_allclose(frame.points_world()[:, 0], 0.1, atol=1e-5)


def test_box_top_on_the_table_seen_from_above() -> None:
    box = trimesh.creation.box(extents=(0.1, 0.1, 0.1))
    box.apply_translation((0.3, 0.0, 0.05))
    h = 0.6
    frame = DepthCamera(noise=NO_NOISE).render(
        RenderScene([box]), down_pose(h), rng=np.random.default_rng(0)
    )
    assert frame.depth_m[240, 320] == pytest.approx(h - 0.1, abs=1e-5)
    assert frame.depth_m[0, 0] == pytest.approx(h, abs=1e-5)  # table around the box
    z = frame.points_world()[:, 2]
    on_top = np.isclose(z, 0.1, atol=1e-5)
    on_table = np.isclose(z, 0.0, atol=1e-5)
    assert np.all(on_top | on_table)  # the side faces are hidden from straight above
    # The top face covers 0.1 m / 0.5 m * 385 px = 77 px square (rays through integer pixels).
    assert abs(int(on_top.sum()) - 77 * 77) <= 2 * 78


# --- noise ---------------------------------------------------------------------------------------


def test_d400_sigma_at_half_a_metre() -> None:
    expected = 0.5**2 * 0.08 / (385 * 0.05)
    assert DepthNoise().sigma_m(0.5, 385.0) == pytest.approx(expected, rel=1e-12)
    assert expected == pytest.approx(1.039e-3, abs=1e-6)
    np.testing.assert_array_equal(NO_NOISE.sigma_m([0.5, 1.0], 385.0), [0.0, 0.0])


def test_noise_has_the_model_sigma(table_only: RenderScene) -> None:
    h = 0.5
    frame = DepthCamera().render(table_only, down_pose(h), rng=np.random.default_rng(0))
    err = frame.depth_m.astype(np.float64) - h
    assert abs(err.mean()) < 2e-5
    assert err.std() == pytest.approx(DepthNoise().sigma_m(h, 385.0), rel=0.02)


def test_noise_is_reproducible_for_a_seed(table_only: RenderScene) -> None:
    cam = DepthCamera()
    a = cam.render(table_only, down_pose(0.5), rng=np.random.default_rng(7)).depth_m
    b = cam.render(table_only, down_pose(0.5), rng=np.random.default_rng(7)).depth_m
    c = cam.render(table_only, down_pose(0.5), rng=np.random.default_rng(8)).depth_m
    np.testing.assert_array_equal(a, b)
    assert not np.array_equal(a, c)


@pytest.mark.parametrize("kwargs", [{"model": "kinect"}, {"subpixel": -0.1}, {"baseline_m": 0.0}])
def test_noise_rejects_bad_values(kwargs: dict[str, object]) -> None:
    with pytest.raises(ConfigError):
        DepthNoise(**kwargs)  # type: ignore[arg-type]


# --- frames --------------------------------------------------------------------------------------


def test_depth_frame_back_projects_through_integer_pixels() -> None:
    intr = CameraIntrinsics(width_px=4, height_px=2, fx_px=2.0, fy_px=2.0, cx_px=1.5, cy_px=0.5)
    depth = np.array([[1.0, 0.0, np.nan, 2.0], [np.inf, -1.0, 1.0, 1.0]], dtype=np.float32)
    frame = DepthFrame(depth, intr, np.eye(4))
    np.testing.assert_array_equal(
        frame.valid_mask(), [[True, False, False, True], [False, False, True, True]]
    )
    np.testing.assert_allclose(
        frame.points_cam(),
        [[-0.75, -0.25, 1.0], [1.5, -0.5, 2.0], [0.25, 0.25, 1.0], [0.75, 0.25, 1.0]],
    )


def test_render_does_not_keep_a_reference_to_the_pose(table_only: RenderScene) -> None:
    T = down_pose(0.5)
    frame = DepthCamera(noise=NO_NOISE).render(table_only, T, rng=np.random.default_rng(0))
    T[0, 3] = 99.0
    assert frame.T_world_cam[0, 3] == pytest.approx(0.3)
