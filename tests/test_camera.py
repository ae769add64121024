"""sensor.py, sim/raycast.py, sim/depth_camera.py: intrinsics, ray-cast depth on known geometry,
the D400 noise model."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest
import trimesh

from viewgrasp import ConfigError
from viewgrasp._o3d import o3d
from viewgrasp.geometry import (
    CLOSED_OUTWARD,
    invert_pose,
    is_closed_outward,
    look_at,
    make_pose,
    transform_points,
)
from viewgrasp.sensor import CameraIntrinsics, DepthFrame, DepthNoise, ray_dirs_cam
from viewgrasp.sim.depth_camera import D435_DEPTH_UNIT_M, DepthCamera
from viewgrasp.sim.objects import place_object, resolve_object
from viewgrasp.sim.rasterize import rasterize_depth
from viewgrasp.sim.raycast import (
    OCCLUDER_NEAR_PLANE_M,
    RenderScene,
    _box_corners,
    _cast_pixels,
    _raycasting_scene,
    cast_occluders,
)
from viewgrasp.workspace import TableSpec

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
    cam = DepthCamera(noise=NO_NOISE, depth_unit_m=0.0)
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
    frame = DepthCamera(noise=NO_NOISE, depth_unit_m=0.0).render(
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
    frame = DepthCamera(noise=NO_NOISE, depth_unit_m=0.0).render(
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
    frame = DepthCamera(noise=NO_NOISE, depth_unit_m=0.0).render(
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
    frame = DepthCamera(noise=NO_NOISE, depth_unit_m=0.0).render(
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
    h = 0.5  # the noise model itself: depth as floats, not in the D435's 1 mm units
    cam = DepthCamera(depth_unit_m=0.0)
    frame = cam.render(table_only, down_pose(h), rng=np.random.default_rng(0))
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


def test_depth_in_the_d435_unit_is_whole_millimetres_within_half_a_millimetre(
    table_only: RenderScene,
) -> None:
    rng = np.random.default_rng(3)
    exact = DepthCamera(depth_unit_m=0.0).render(table_only, down_pose(0.5), rng=rng).depth_m
    rng = np.random.default_rng(3)
    cam = DepthCamera()
    assert cam.depth_unit_m == D435_DEPTH_UNIT_M
    mm = cam.render(table_only, down_pose(0.5), rng=rng).depth_m
    valid = exact > 0
    np.testing.assert_array_equal(mm > 0, valid)
    counts = mm[valid].astype(np.float64) / 1e-3
    np.testing.assert_allclose(counts, np.round(counts), atol=1e-3)
    assert np.max(np.abs(mm[valid] - exact[valid])) <= 0.5e-3 + 1e-6
    assert len(np.unique(mm[valid])) < len(np.unique(exact[valid]))


@pytest.mark.parametrize("unit", [-1e-3, 0.5, float("nan")])
def test_depth_unit_rejects_bad_values(unit: float) -> None:
    with pytest.raises(ConfigError, match="depth_unit_m"):
        DepthCamera(depth_unit_m=unit)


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


# --- occluders (the robot's links) ---------------------------------------------------------------


def _render_before_occluders(
    cam: DepthCamera, scene: RenderScene, T_world_cam: np.ndarray, rng: np.random.Generator
) -> np.ndarray:
    """The depth image as ``DepthCamera.render`` made it before occluders existed (a frozen copy
    of that code path: closed-form table, the meshes' bounding-box window, then the noise)."""
    intr = cam.intrinsics
    R, eye = T_world_cam[:3, :3], T_world_cam[:3, 3]
    H, W = intr.height_px, intr.width_px
    depth = np.full((H, W), np.inf, dtype=np.float32)
    assert scene.table is not None
    du = ((np.arange(W) - intr.cx_px) / intr.fx_px).astype(np.float32)
    dv = ((np.arange(H) - intr.cy_px) / intr.fy_px).astype(np.float32)

    def world_dir(axis: int) -> np.ndarray:
        r = R[axis].astype(np.float32)
        return (r[0] * du)[None, :] + (r[1] * dv + r[2])[:, None]

    with np.errstate(divide="ignore", invalid="ignore"):
        t = np.float32(scene.table.z_m - eye[2]) / world_dir(2)
        x = np.float32(eye[0]) + t * world_dir(0)
        y = np.float32(eye[1]) + t * world_dir(1)
    (x0, x1), (y0, y1) = scene.table.x_range_m, scene.table.y_range_m
    hit = (t > 0) & (x >= x0) & (x <= x1) & (y >= y0) & (y <= y1)
    depth[hit] = t[hit]
    flat = depth.reshape(-1)
    corners = np.vstack([_box_corners(m.bounds) for m in scene.meshes_world])
    pc = transform_points(invert_pose(T_world_cam), corners)
    if np.any(pc[:, 2] <= 1e-6):
        rows, cols = slice(0, H), slice(0, W)
    else:
        u = intr.fx_px * pc[:, 0] / pc[:, 2] + intr.cx_px
        v = intr.fy_px * pc[:, 1] / pc[:, 2] + intr.cy_px
        cols = slice(
            int(np.clip(np.floor(u.min()) - 1, 0, W)), int(np.clip(np.ceil(u.max()) + 2, 0, W))
        )
        rows = slice(
            int(np.clip(np.floor(v.min()) - 1, 0, H)), int(np.clip(np.ceil(v.max()) + 2, 0, H))
        )
    idx = (
        np.arange(rows.start, rows.stop)[:, None] * W + np.arange(cols.start, cols.stop)
    ).reshape(-1)
    d_world = ray_dirs_cam(intr)[idx] @ R.T
    rays = np.empty((len(idx), 6), dtype=np.float32)
    rays[:, :3] = eye
    rays[:, 3:] = d_world
    t_hit = scene._scene.cast_rays(o3d.core.Tensor(rays), nthreads=cam.nthreads)["t_hit"].numpy()
    flat[idx] = np.minimum(flat[idx], t_hit)
    valid = np.isfinite(depth) & (depth >= intr.min_range_m) & (depth <= intr.max_range_m)
    out = np.zeros(depth.shape, dtype=np.float32)
    z = depth[valid]
    sigma = cam.noise.sigma_m(z, intr.fx_px).astype(np.float32)
    out[valid] = z + rng.standard_normal(z.shape, dtype=np.float32) * sigma
    return out


@pytest.fixture(scope="module")
def mug_scene() -> RenderScene:
    return RenderScene([place_object(resolve_object("mug"), 2).mesh_world])


@pytest.mark.parametrize(
    ("eye", "target"),
    [
        ((0.3, 0.0, 0.8), (0.3, 0.0, 0.0)),  # from above
        ((0.0, 0.3, 0.35), (0.3, 0.0, 0.0)),  # oblique
        # Beside the mug looking away, its bounding box behind the camera: the full-image cast.
        ((0.36, 0.0, 0.078), (0.9, 0.0, 0.0)),
    ],
)
def test_render_without_occluders_is_bit_identical_to_before(
    mug_scene: RenderScene, eye: tuple[float, float, float], target: tuple[float, float, float]
) -> None:
    cam = DepthCamera(depth_unit_m=0.0)  # the float ray cast the reference re-implements
    T = look_at(eye, target)
    expected = _render_before_occluders(cam, mug_scene, T, np.random.default_rng(5))
    assert np.count_nonzero(expected) > 1000
    for frame in (
        cam.render(mug_scene, T, rng=np.random.default_rng(5)),
        cam.render(mug_scene, T, rng=np.random.default_rng(5), occluders=()),
        cam.render_layers(mug_scene, T, rng=np.random.default_rng(5))[0],
    ):
        np.testing.assert_array_equal(frame.depth_m, expected)


def test_render_layers_split_the_noise_free_depth(mug_scene: RenderScene) -> None:
    plate = trimesh.creation.box(extents=(0.03, 0.03, 0.005))
    plate.apply_translation((0.3, 0.0, 0.4))
    cam = DepthCamera(noise=NO_NOISE, depth_unit_m=0.0)
    T = down_pose(0.7)
    frame, layers = cam.render_layers(mug_scene, T, rng=np.random.default_rng(0), occluders=[plate])
    np.testing.assert_array_equal(
        frame.depth_m,
        cam.render(mug_scene, T, rng=np.random.default_rng(0), occluders=[plate]).depth_m,
    )
    # Scene meshes and table together are what cast_depth returns; the plate is its own layer.
    np.testing.assert_array_equal(
        np.minimum(layers.object_depth_m, layers.table_depth_m),
        mug_scene.cast_depth(T, cam.intrinsics),
    )
    assert np.isfinite(layers.object_depth_m).sum() > 1000
    assert np.all(np.isfinite(layers.table_depth_m))  # the table fills the image from 0.7 m
    robot = np.isfinite(layers.robot_depth_m)
    np.testing.assert_allclose(layers.robot_depth_m[robot], 0.7 - 0.4025, atol=1e-5)
    nearest = layers.nearest_depth_m()
    np.testing.assert_array_equal(frame.depth_m[frame.valid_mask()], nearest[frame.valid_mask()])


def box_in_camera_frame(
    T_world_cam: np.ndarray, lo_cam: tuple[float, ...], hi_cam: tuple[float, ...]
) -> trimesh.Trimesh:
    """A box given by its corners in the camera frame, as a world-frame mesh."""
    lo, hi = np.asarray(lo_cam), np.asarray(hi_cam)
    box = trimesh.creation.box(extents=hi - lo)
    box.apply_transform(T_world_cam @ make_pose(np.eye(3), (lo + hi) / 2))
    return box


@pytest.mark.parametrize("z_front_m", [-0.01, OCCLUDER_NEAR_PLANE_M / 2])
def test_occluder_wholly_behind_the_camera_casts_nothing(
    mug_scene: RenderScene, z_front_m: float
) -> None:
    cam = DepthCamera()
    T = down_pose(0.6)
    # A big box behind the camera (or reaching only into the ignored slab before the near
    # plane); a naive projection of its corners would cover the whole image.
    behind = box_in_camera_frame(T, (-0.5, -0.5, -0.4), (0.5, 0.5, z_front_m))
    idx, t_hit = cast_occluders([behind], T, cam.intrinsics)
    assert len(idx) == 0 and len(t_hit) == 0
    frame, layers = cam.render_layers(
        mug_scene, T, rng=np.random.default_rng(3), occluders=[behind]
    )
    assert np.all(np.isinf(layers.robot_depth_m))
    np.testing.assert_array_equal(
        frame.depth_m, cam.render(mug_scene, T, rng=np.random.default_rng(3)).depth_m
    )


def test_a_link_beside_the_camera_that_never_enters_the_image_casts_no_ray(
    mug_scene: RenderScene,
) -> None:
    # One mesh of two blocks: one behind the camera on its left, one in front far to its right,
    # outside the field of view. Its bounding box, clipped at the near plane, spans the whole
    # image; its triangles, clipped there, meet none of it.
    cam = DepthCamera(noise=NO_NOISE, depth_unit_m=0.0)
    intr = cam.intrinsics
    T = down_pose(0.6)
    link = trimesh.util.concatenate(
        [
            box_in_camera_frame(T, (-0.15, -0.05, -0.1), (-0.1, 0.05, -0.02)),
            box_in_camera_frame(T, (0.5, -0.05, 0.05), (0.55, 0.05, 0.2)),
        ]
    )
    vertices_cam = transform_points(invert_pose(T), np.asarray(link.vertices))
    assert vertices_cam[:, 2].min() < OCCLUDER_NEAR_PLANE_M < vertices_cam[:, 2].max()
    idx, t_hit = cast_occluders([link], T, intr)
    assert len(idx) == 0 and len(t_hit) == 0
    frame = cam.render(mug_scene, T, rng=np.random.default_rng(3), occluders=[link])
    np.testing.assert_array_equal(
        frame.depth_m, cam.render(mug_scene, T, rng=np.random.default_rng(3)).depth_m
    )


def test_occluder_straddling_the_near_plane_renders_where_visible() -> None:
    # A bar beside the camera, from 5 cm behind it to 40 cm in front, 5 to 15 cm to its right:
    # its inner face x_cam = 0.05 is seen at depth 0.05 / u' for u' = (u - cx) / fx >= 0.125.
    cam = DepthCamera(noise=NO_NOISE, depth_unit_m=0.0)
    intr = cam.intrinsics
    T = down_pose(0.6)
    bar = box_in_camera_frame(T, (0.05, -0.05, -0.05), (0.15, 0.05, 0.4))
    vertices_cam = transform_points(invert_pose(T), np.asarray(bar.vertices))
    assert vertices_cam[:, 2].min() < 0 < OCCLUDER_NEAR_PLANE_M < vertices_cam[:, 2].max()
    _, layers = cam.render_layers(
        RenderScene([], table=None), T, rng=np.random.default_rng(0), occluders=[bar]
    )
    # The same bar cast on every pixel of the image, from the camera centre.
    scene = o3d.t.geometry.RaycastingScene()
    scene.add_triangles(
        o3d.core.Tensor(np.asarray(bar.vertices, dtype=np.float32)),
        o3d.core.Tensor(np.asarray(bar.faces, dtype=np.uint32)),
    )
    rays = np.empty((intr.width_px * intr.height_px, 6), dtype=np.float32)
    rays[:, :3] = T[:3, 3]
    rays[:, 3:] = ray_dirs_cam(intr) @ T[:3, :3].T
    full = (
        scene.cast_rays(o3d.core.Tensor(rays))["t_hit"].numpy().reshape(layers.robot_depth_m.shape)
    )
    hit = np.isfinite(full)
    assert hit.sum() > 10_000
    assert full[hit].min() > OCCLUDER_NEAR_PLANE_M  # nothing visible in front of the near plane
    np.testing.assert_array_equal(np.isfinite(layers.robot_depth_m), hit)
    np.testing.assert_allclose(layers.robot_depth_m[hit], full[hit], rtol=1e-5)
    # And both are the analytic face.
    u = np.broadcast_to((np.arange(intr.width_px) - intr.cx_px) / intr.fx_px, hit.shape)
    np.testing.assert_allclose(full[hit], 0.05 / u[hit], rtol=1e-4)


def test_ray_directions_are_built_once_per_projection_and_read_only() -> None:
    intr = CameraIntrinsics(width_px=8, height_px=6, fx_px=5.0, fy_px=4.0, cx_px=3.5, cy_px=2.5)
    dirs = ray_dirs_cam(intr)
    # The same array again for equal intrinsics (the camera builds it before its first view).
    assert ray_dirs_cam(dataclasses.replace(intr)) is dirs
    assert not dirs.flags.writeable
    u, v = np.meshgrid(np.arange(8), np.arange(6))
    expected = np.stack([(u - 3.5) / 5.0, (v - 2.5) / 4.0, np.ones(u.shape)], axis=-1)
    np.testing.assert_array_equal(dirs, expected.reshape(-1, 3))
    other = ray_dirs_cam(dataclasses.replace(intr, cx_px=3.0))
    assert other is not dirs and other[0, 0] == -3.0 / 5.0


@pytest.mark.parametrize(
    ("change", "message"),
    [
        ({"fx_px": 0.0}, "focal lengths"),
        ({"fy_px": math.inf}, "focal lengths"),
        ({"cx_px": math.nan}, "principal point"),
        ({"cy_px": -math.inf}, "principal point"),
        ({"width_px": 1}, "at least 2x2"),
        ({"min_range_m": 4.0}, "min_range_m < max_range_m"),
    ],
)
def test_bad_intrinsics_are_refused_saying_what_is_valid(
    change: dict[str, float], message: str
) -> None:
    with pytest.raises(ConfigError, match=message):
        CameraIntrinsics(**change)  # type: ignore[arg-type]


def _occluder_meshes(
    rng: np.random.Generator,
    T_world_cam: np.ndarray,
    z_range_m: tuple[float, float] = (-0.02, 0.5),
    spread_m: float = 0.15,
) -> list[trimesh.Trimesh]:
    """Link-like meshes around the camera's view: a box, a capsule and a cylinder, marked closed
    (their back faces are skipped), and an open box (a face missing, so its back faces can be
    seen), centred at camera z in ``z_range_m``, some crossing the near plane, world frame."""
    shapes = [
        trimesh.creation.box(extents=(0.06, 0.05, 0.2)),
        trimesh.creation.capsule(height=0.15, radius=0.04, count=[12, 12]),
        trimesh.creation.cylinder(radius=0.03, height=0.3, sections=16),
    ]
    open_box = trimesh.creation.box(extents=(0.08, 0.08, 0.08))
    open_box.update_faces(np.arange(len(open_box.faces)) >= 2)  # one side missing
    shapes.append(open_box)
    meshes = []
    for shape in shapes:
        # Anywhere from just behind the camera to 0.5 m in front, mostly in the image.
        centre_cam = np.array(
            [rng.uniform(-spread_m, spread_m), rng.uniform(-0.7 * spread_m, 0.7 * spread_m), 0]
        )
        centre_cam[2] = rng.uniform(*z_range_m)
        R = trimesh.transformations.random_rotation_matrix(rng.random(3))[:3, :3]
        mesh = shape.copy()
        mesh.apply_transform(T_world_cam @ make_pose(R, centre_cam))
        mesh.metadata[CLOSED_OUTWARD] = is_closed_outward(mesh)
        meshes.append(mesh)
    assert [m.metadata[CLOSED_OUTWARD] for m in meshes] == [True, True, True, False]
    return meshes


def _full_cast(meshes: list[trimesh.Trimesh], T: np.ndarray, intr: CameraIntrinsics) -> np.ndarray:
    """Every pixel's occluder depth by the ray caster, from the near plane (the reference)."""
    every = np.arange(intr.width_px * intr.height_px)
    return _cast_pixels(_raycasting_scene(meshes), T, intr, every, 1, OCCLUDER_NEAR_PLANE_M)


def _scanned(meshes: list[trimesh.Trimesh], T: np.ndarray, intr: CameraIntrinsics) -> np.ndarray:
    idx, depth = cast_occluders(meshes, T, intr, nthreads=1)
    scanned = np.full(intr.width_px * intr.height_px, np.inf, dtype=np.float32)
    scanned[idx] = depth
    return scanned


@pytest.mark.parametrize("seed", range(32))
def test_scanned_occluders_match_a_ray_cast_of_every_pixel(seed: int) -> None:
    # The occluders are scan converted, their undecided pixels ray cast: the same pixels hit as
    # a ray cast of the whole image from the near plane, the same range decisions, and depths
    # within the ray caster's float32 error. Half the scenes crowd the near plane, seen by a
    # camera ~1 m from the world origin, as on the arm.
    rng = np.random.default_rng(seed)
    intr = CameraIntrinsics()
    crowd = seed % 2 == 1
    eye = np.array([0.6, 0.3, 0.7]) if crowd else np.array([0.3, 0.1, 0.5])
    T = look_at(eye, eye + np.array([0.2, -0.1, -0.5]))
    for _ in range(20):  # until the meshes cover part of the image
        if crowd:
            meshes = _occluder_meshes(rng, T, (-0.03, 0.05), spread_m=0.04)
        else:
            meshes = _occluder_meshes(rng, T)
        cast = _full_cast(meshes, T, intr)
        hit = np.isfinite(cast)
        if hit.sum() > 5_000:
            break
    assert hit.sum() > 5_000
    scanned = _scanned(meshes, T, intr)
    np.testing.assert_array_equal(np.isfinite(scanned), hit)
    np.testing.assert_allclose(scanned[hit], cast[hit], rtol=0, atol=5e-5)
    for limit in (intr.min_range_m, intr.max_range_m):
        np.testing.assert_array_equal(scanned >= limit, cast >= limit)


@pytest.mark.parametrize("side", [-1.0, 1.0])
@pytest.mark.parametrize("edge_row", [240.0, 240.0004, 239.9996])
def test_a_horizontal_edge_on_or_beside_a_pixel_row_is_decided_as_the_ray_cast(
    edge_row: float, side: float
) -> None:
    # A triangle with a horizontal edge exactly on row 240's centres or 4e-4 px off, the
    # triangle above it or below it: each pixel of rows 239-241 covered as the ray caster
    # covers it.
    intr = CameraIntrinsics()
    T = np.eye(4)
    z = 0.4
    y0 = (edge_row - intr.cy_px) / intr.fy_px * z
    vertices = np.array([[-0.05, y0, z], [0.05, y0, z], [0.0, y0 + side * 0.05, z]])
    mesh = trimesh.Trimesh(vertices, [[0, 1, 2]], process=False)
    scanned = _scanned([mesh], T, intr).reshape(intr.height_px, intr.width_px)
    cast = _full_cast([mesh], T, intr).reshape(intr.height_px, intr.width_px)
    assert np.isfinite(cast[239:242]).sum() > 50
    np.testing.assert_array_equal(np.isfinite(scanned[239:242]), np.isfinite(cast[239:242]))


def test_scan_marks_edge_and_range_pixels_uncertain() -> None:
    # A triangle whose edge runs exactly through column 300's pixel centres: those pixels are
    # uncertain, the inner ones are not; the same triangle at the near range limit: all are.
    intr = CameraIntrinsics()
    row = int(intr.cy_px)

    def triangle_at(z: float) -> np.ndarray:
        x0 = (300.0 - intr.cx_px) / intr.fx_px * z
        vertices = np.array([[x0, -0.05, z], [x0, 0.05, z], [x0 + 0.05, 0.0, z]]) * [1, z, 1]
        raster = rasterize_depth([(vertices, np.array([[0, 1, 2]]))], intr, near_m=0.01)
        return raster.uncertain.reshape(intr.height_px, intr.width_px)

    far = triangle_at(0.5)
    assert far[row, 300] and not far[row, 320] and not far[row, 299]
    assert far.sum() < 500  # the edges only
    near = triangle_at(intr.min_range_m)
    assert near[row, 300] and near[row, 320]


def test_meshes_outside_the_view_are_skipped_with_the_same_scan(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    # Triangles beyond each side of the image, behind the near plane, across the near plane
    # with their front part outside, and one just inside the first column: the scan that skips
    # the meshes outside the view gives the same depth, uncertain pixels and needed meshes as
    # the scan of every triangle, and skips exactly the four outside ones.
    from viewgrasp.sim import rasterize

    intr = CameraIntrinsics()
    z = 0.4

    def at_column(u: float, v: float, depth: float = z) -> list[float]:
        x = (u - intr.cx_px) / intr.fx_px * depth
        return [x, (v - intr.cy_px) / intr.fy_px * depth, depth]

    W = intr.width_px
    tris = {
        "left": [at_column(-40, 100), at_column(-2, 120), at_column(-30, 300)],
        "right": [at_column(W + 1, 100), at_column(W + 40, 120), at_column(W + 30, 300)],
        "above": [at_column(100, -30), at_column(300, -2.5), at_column(200, -40)],
        "behind": [[0.0, 0.0, 0.005], [0.1, 0.0, 0.002], [0.0, 0.1, -0.3]],
        "first_column": [at_column(-5, 200), at_column(0.2, 210), at_column(-5, 260)],
        "across_near": [[-0.3, 0.0, 0.005], [-0.2, 0.0, 0.2], [-0.25, 0.05, -0.1]],
    }
    meshes = [(np.array(v), np.array([[0, 1, 2]])) for v in tris.values()]
    culled = [
        rasterize._outside_view(v, intr, 0.01 - rasterize.NEAR_EPS_M, 1.0 + rasterize.EDGE_EPS_PX)
        for v, _ in meshes
    ]
    assert culled == [True, True, True, True, False, True]
    ours = rasterize_depth(meshes, intr, near_m=0.01)
    monkeypatch.setattr(rasterize, "_outside_view", lambda *args: False)
    every = rasterize_depth(meshes, intr, near_m=0.01)
    assert np.isfinite(every.depth_m).sum() + every.uncertain.sum() > 0  # the first column's
    np.testing.assert_array_equal(ours.depth_m, every.depth_m)
    np.testing.assert_array_equal(ours.uncertain, every.uncertain)
    np.testing.assert_array_equal(ours.meshes_at_uncertain, every.meshes_at_uncertain)
