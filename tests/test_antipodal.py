"""antipodal.py: friction-cone antipodal grasps with smoothed normals and pad-patch support."""

from __future__ import annotations

import dataclasses
import math
from typing import Any

import numpy as np
import numpy.typing as npt
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from clouds import box_cloud, fuse_views
from viewgrasp._errors import ConfigError, ViewgraspError
from viewgrasp.geometry import angle_between_deg, quat_wxyz_to_matrix, unit
from viewgrasp.grasp.antipodal import (
    AntipodalCandidates,
    AntipodalDetector,
    AntipodalDetectorConfig,
)
from viewgrasp.grasp.base import MIN_POINTS, Grasp, GraspDetector
from viewgrasp.grasp.flat import FlatPairsConfig
from viewgrasp.grasp.gripper import GripperSpec, gripper_collides
from viewgrasp.grasp.report import ReportDetector
from viewgrasp.grasp.surface import smooth_normals
from viewgrasp.perception.fusion import FusedCloud

FloatArray = npt.NDArray[np.float64]
CENTRE_XY = np.array([0.3, 0.0])
CONE_DEG = math.degrees(math.atan(0.5))


def tilted_plates(tilt_deg: float, *, spacing: float = 0.002) -> FusedCloud:
    """Two 4 x 8 cm plates 5 cm apart along x, lifted 2 cm off the table: plate a faces -x,
    plate b is turned ``tilt_deg`` about z (normal (cos t, sin t, 0)); each seen from outside."""
    t = math.radians(tilt_deg)
    s, z = np.meshgrid(
        np.arange(-0.02, 0.02 + 1e-9, spacing), np.arange(0.02, 0.10 + 1e-9, spacing), indexing="ij"
    )
    s, z = s.ravel(), z.ravel()
    views = []
    for origin, normal, along in (
        (np.array([0.275, 0.0, 0.0]), np.array([-1.0, 0.0, 0.0]), np.array([0.0, 1.0, 0.0])),
        (
            np.array([0.325, 0.0, 0.0]),
            np.array([math.cos(t), math.sin(t), 0.0]),
            np.array([-math.sin(t), math.cos(t), 0.0]),
        ),
    ):
        pts = origin + s[:, None] * along + z[:, None] * np.array([0.0, 0.0, 1.0])
        viewpoint = pts.mean(axis=0) + 0.5 * normal + np.array([0.0, 0.0, 0.3])
        views.append((pts, np.tile(normal, (len(pts), 1)), viewpoint))
    return fuse_views(views)


def closing_axis(g: Grasp) -> FloatArray:
    return unit(g.contact_b_world - g.contact_a_world)


def assert_valid_grasp(g: Grasp, cloud: FusedCloud, gripper: GripperSpec) -> None:
    """Pose orthonormal, y along the closing line, origin at the contacts' midpoint, and the
    gripper clear of the cloud and the table (exactly as ``gripper_collides`` tests it)."""
    T = g.T_world_grasp
    R = T[:3, :3]
    np.testing.assert_allclose(R.T @ R, np.eye(3), atol=1e-9)
    assert np.linalg.det(R) == pytest.approx(1.0, abs=1e-9)
    assert float(np.dot(R[:, 1], closing_axis(g))) == pytest.approx(1.0, abs=1e-9)
    np.testing.assert_allclose(T[:3, 3], (g.contact_a_world + g.contact_b_world) / 2, atol=1e-12)
    assert g.opening_m == pytest.approx(min(g.width_m + 2 * 0.01, gripper.max_opening_m))
    clear = gripper_collides(
        T,
        opening_m=g.opening_m,
        gripper=gripper,
        points_world=cloud.points_world,
        table_clearance_m=0.002,
    )
    assert clear is None
    # Both (patch mean) normals inside the friction cone about the closing line, facing out.
    y = closing_axis(g)
    assert angle_between_deg(g.normal_a_world, -y) <= CONE_DEG + 1e-9
    assert angle_between_deg(g.normal_b_world, y) <= CONE_DEG + 1e-9


@pytest.fixture(scope="module")
def box5() -> FusedCloud:
    return box_cloud((0.05, 0.05, 0.10))


@pytest.fixture(scope="module")
def box5_grasps(box5: FusedCloud) -> list[Grasp]:
    return AntipodalDetector().detect(box5)


# --- known geometry -----------------------------------------------------------------------


def test_grasp_across_5cm_box(box5: FusedCloud, box5_grasps: list[Grasp]) -> None:
    assert box5_grasps
    qualities = [g.quality_deg for g in box5_grasps]
    assert qualities == sorted(qualities, reverse=True)
    assert all(0.0 <= q <= 1.0 for q in qualities)
    assert qualities[0] > 0.95  # exact faces: full pads, flat, on axis, near the centre
    for g in box5_grasps:
        assert_valid_grasp(g, box5, GripperSpec())
        # The closing axis is a face normal (world x or y), the width the box's, exactly.
        y = closing_axis(g)
        axis = int(np.argmax(np.abs(y)))
        assert axis in (0, 1)
        assert abs(y[axis]) == pytest.approx(1.0, abs=1e-9)
        assert g.width_m == pytest.approx(0.05, abs=1e-9)
        for p in (g.contact_a_world, g.contact_b_world):
            assert abs(p[axis] - CENTRE_XY[axis]) == pytest.approx(0.025, abs=1e-9)


def test_best_grasp_closes_near_the_centroid(box5: FusedCloud) -> None:
    cand = AntipodalDetector().candidates(box5)
    assert isinstance(cand, AntipodalCandidates) and len(cand) > 10
    # The centre term favours closing lines through the cloud's centroid.
    assert cand.centre_offset_m[0] < 0.01
    assert cand.centre_offset_m[0] <= np.median(cand.centre_offset_m)
    # The quality is the documented weighted mean of its terms, sorted, in [0, 1].
    cfg = AntipodalDetectorConfig()
    w = np.array([cfg.weight_cone, cfg.weight_coverage, cfg.weight_flatness, cfg.weight_width])
    w = np.append(w, cfg.weight_centre)
    np.testing.assert_allclose(cand.quality, cand.terms @ (w / w.sum()), atol=1e-12)
    assert np.all(np.diff(cand.quality) <= 1e-12)
    assert np.all((cand.terms >= 0) & (cand.terms <= 1))
    # Pads away from the face edges lie on full faces; pads over an edge cover less of it.
    np.testing.assert_allclose(cand.coverage[0], 1.0)
    assert 0.5 <= cand.coverage.min() < 1.0
    np.testing.assert_allclose(cand.depth_std_m[0], 0.0, atol=1e-9)


def test_no_grasp_across_box_wider_than_the_gripper() -> None:
    assert AntipodalDetector().detect(box_cloud((0.12, 0.12, 0.12))) == []


@pytest.mark.parametrize("axis", [0, 2])
def test_no_grasp_on_a_lone_plane(axis: int) -> None:
    size = (0.06, 0.10, 0.10) if axis == 0 else (0.10, 0.10, 0.10)
    cloud = box_cloud(size, faces=((axis, 1),))
    assert len(cloud) > 1000
    assert AntipodalDetector().detect(cloud) == []


def test_faces_tilted_40_deg_are_outside_the_cone() -> None:
    # Plate b turned 40 deg: a pair proposed along one plate's normal meets the other plate's
    # normal 40 deg off the closing line, outside the 26.6 deg cone of mu = 0.5. (The seed's
    # 300 deg rule read literally, with the better-aligned normal, scores 140 + 180 = 320 and
    # accepts; ``ReportDetector`` takes the worse one, 140 + 140 = 280, and rejects too.)
    cloud = tilted_plates(40.0)
    assert AntipodalDetector().detect(cloud) == []
    assert len(AntipodalDetector().candidates(cloud)) == 0


def test_the_cone_decides_where_the_300_deg_rule_does_not() -> None:
    # Plate b turned 29 deg: the pairs found close 5 deg off plate a's normal and 24 deg off
    # plate b's. The 300 deg rule accepts them (151 + 156 = 307); so does the cone of mu = 0.5
    # (26.6 deg, the default), but not that of mu = 0.4 (21.8 deg), nor 0.35 (19.3 deg).
    cloud = tilted_plates(29.0)
    assert ReportDetector().detect(cloud)
    assert AntipodalDetector(AntipodalDetectorConfig(friction_coef=0.35)).detect(cloud) == []
    grasps = AntipodalDetector().detect(cloud)
    assert grasps
    for g in grasps:
        assert_valid_grasp(g, cloud, GripperSpec())
        y = closing_axis(g)
        worst = max(angle_between_deg(g.normal_a_world, -y), angle_between_deg(g.normal_b_world, y))
        assert math.degrees(math.atan(0.4)) < worst <= CONE_DEG
    assert AntipodalDetector(AntipodalDetectorConfig(friction_coef=0.4)).detect(cloud) == []


def test_slightly_tilted_faces_are_a_grasp() -> None:
    cloud = tilted_plates(10.0)
    grasps = AntipodalDetector().detect(cloud)
    assert grasps
    for g in grasps:
        assert_valid_grasp(g, cloud, GripperSpec())


def test_thin_strip_patch_ranks_below_full_faces() -> None:
    # The +y face was only seen as a 3 mm vertical strip: grasps across y rest one pad on it.
    strip = {(1, 1): {0: (-0.0015, 0.0015)}}
    cloud = box_cloud((0.05, 0.05, 0.10), spacing=0.001, spans=strip)
    lenient = AntipodalDetector(
        AntipodalDetectorConfig(min_pad_coverage=0.0, max_grasps=80, max_candidates=80)
    )
    cand = lenient.candidates(cloud)
    across_y = np.abs(cand.closing_world[:, 1]) > 0.99
    assert across_y.any() and (~across_y).any()
    # Every pair across y has a pad on the strip: poor coverage, and it ranks below all the
    # pairs across x (full faces under both pads).
    assert cand.coverage[across_y].min(axis=1).max() < AntipodalDetectorConfig().min_pad_coverage
    assert np.flatnonzero(across_y).min() > np.flatnonzero(~across_y).max()
    grasps = lenient.detect(cloud)
    kinds = [abs(closing_axis(g)[1]) > 0.99 for g in grasps]
    assert True in kinds and False in kinds
    assert kinds == sorted(kinds)  # all across-x grasps first
    # With the default coverage threshold (0.5) the strip (0.31) is no support at all.
    assert all(abs(closing_axis(g)[1]) < 0.01 for g in AntipodalDetector().detect(cloud))


def test_noisy_box_still_gives_the_grasp() -> None:
    cloud = box_cloud((0.05, 0.05, 0.10), noise_m=0.0015, seed=3)
    grasps = AntipodalDetector().detect(cloud)
    assert grasps
    for g in grasps:
        assert g.width_m == pytest.approx(0.05, abs=0.003)
        y = closing_axis(g)
        assert max(abs(y[0]), abs(y[1])) > math.cos(math.radians(5.0))
        assert_valid_grasp(g, cloud, GripperSpec())


def test_smoothing_removes_normal_noise() -> None:
    cloud = box_cloud((0.05, 0.05, 0.10), noise_m=0.0015, seed=3, faces=((0, 1),))
    pts, raw = cloud.points_world, cloud.normals_world
    inner = np.abs(pts[:, 1]) < 0.015  # away from the face's edges
    inner &= (pts[:, 2] > 0.015) & (pts[:, 2] < 0.085)
    smooth = smooth_normals(pts, raw, radius_m=0.015)
    truth = np.array([1.0, 0.0, 0.0])
    err_raw = np.degrees(np.arccos(np.clip(raw[inner] @ truth, -1, 1)))
    err_smooth = np.degrees(np.arccos(np.clip(smooth[inner] @ truth, -1, 1)))
    assert np.median(err_raw) > 5.0
    assert np.median(err_smooth) < 0.5 * np.median(err_raw)
    assert np.percentile(err_smooth, 95) < CONE_DEG / 2


def test_smoothing_keeps_the_two_faces_of_a_thin_wall_apart() -> None:
    # Two 4 x 4 cm sheets 1 mm apart, facing away from each other (a bowl's wall).
    g = np.arange(-0.02, 0.02 + 1e-9, 0.002)
    A, B = np.meshgrid(g, g, indexing="ij")
    sheet = np.column_stack([np.zeros(A.size), A.ravel(), B.ravel()])
    offset = np.array([0.0005, 0.0, 0.0])
    pts = np.vstack([sheet + offset, sheet - offset])
    normals = np.vstack([np.tile([1.0, 0, 0], (A.size, 1)), np.tile([-1.0, 0, 0], (A.size, 1))])
    out = smooth_normals(pts, normals, radius_m=0.015)
    np.testing.assert_allclose(out, normals, atol=1e-9)


def test_smoothing_a_one_voxel_strip_keeps_its_mean_normal() -> None:
    # Points on a line have no PCA normal; the mean of the given normals stands in.
    pts = np.column_stack([np.zeros(30), np.zeros(30), np.linspace(0.0, 0.06, 30)])
    normals = np.tile(unit(np.array([1.0, 0.2, 0.0])), (30, 1))
    np.testing.assert_allclose(smooth_normals(pts, normals, radius_m=0.015), normals, atol=1e-12)


@settings(max_examples=25, deadline=None)
@given(
    quat=st.tuples(*[st.floats(-1, 1)] * 4).filter(lambda q: np.linalg.norm(q) > 0.1),
    seed=st.integers(0, 2**16),
)
def test_smoothed_normals_are_unit_oriented_and_rotate_with_the_cloud(
    quat: tuple[float, float, float, float], seed: int
) -> None:
    rng = np.random.default_rng(seed)
    # A noisy patch of a sphere of radius 5 cm, normals pointing out (as seen from outside).
    d = rng.normal(size=(300, 3))
    d[:, 2] = np.abs(d[:, 2]) + 0.5
    d /= np.linalg.norm(d, axis=1, keepdims=True)
    pts = 0.05 * d + rng.normal(0, 0.0005, d.shape)
    raw = unit(d + rng.normal(0, 0.1, d.shape))
    out = smooth_normals(pts, raw, radius_m=0.015)
    np.testing.assert_allclose(np.linalg.norm(out, axis=1), 1.0, atol=1e-9)
    assert np.all(np.einsum("ij,ij->i", out, raw) > 0)
    R = quat_wxyz_to_matrix(np.asarray(quat) / np.linalg.norm(quat))
    turned = smooth_normals(pts @ R.T + [0.3, 0.0, 0.1], raw @ R.T, radius_m=0.015)
    np.testing.assert_allclose(turned, out @ R.T, atol=1e-6)


# --- bad and degenerate input ---------------------------------------------------------------


def test_empty_tiny_and_nan_clouds_give_no_grasp(box5: FusedCloud) -> None:
    detector = AntipodalDetector()
    assert detector.detect(FusedCloud()) == []
    assert len(detector.candidates(FusedCloud())) == 0
    n = MIN_POINTS - 1
    few = FusedCloud(
        points_world=box5.points_world[:n],
        normals_world=box5.normals_world[:n],
        viewpoints_world=box5.viewpoints_world[:n],
        view_ids=box5.view_ids[:n],
    )
    assert detector.detect(few) == []
    nan = FusedCloud().fuse(np.full((50, 3), np.nan), viewpoint_world=[0, 0, 1], view_id=0)
    assert detector.detect(nan) == []
    all_nan = FusedCloud(
        points_world=np.full((50, 3), np.nan),
        normals_world=np.full((50, 3), np.nan),
        viewpoints_world=np.zeros((50, 3)),
        view_ids=np.zeros(50, dtype=np.int64),
    )
    assert detector.detect(all_nan) == []


def test_nan_points_are_ignored(box5: FusedCloud, box5_grasps: list[Grasp]) -> None:
    with_nan = FusedCloud(
        points_world=np.vstack([box5.points_world, np.full((5, 3), np.nan)]),
        normals_world=np.vstack([box5.normals_world, np.full((5, 3), np.nan)]),
        viewpoints_world=np.vstack([box5.viewpoints_world, np.zeros((5, 3))]),
        view_ids=np.concatenate([box5.view_ids, np.zeros(5, dtype=np.int64)]),
    )
    grasps = AntipodalDetector().detect(with_nan)
    assert [g.quality_deg for g in grasps] == [g.quality_deg for g in box5_grasps]


def test_inputs_are_not_modified(box5: FusedCloud) -> None:
    before = [a.copy() for a in (box5.points_world, box5.normals_world, box5.viewpoints_world)]
    AntipodalDetector().detect(box5)
    after = (box5.points_world, box5.normals_world, box5.viewpoints_world)
    for b, a in zip(before, after, strict=True):
        np.testing.assert_array_equal(a, b)


@pytest.mark.parametrize(
    "kwargs",
    [
        {"friction_coef": 0.0},
        {"friction_coef": -0.5},
        {"friction_coef": float("nan")},
        {"leaf_m": 0.0},
        {"smooth_radius_m": -0.01},
        {"smooth_max_angle_deg": 0.0},
        {"smooth_max_angle_deg": 190.0},
        {"pad_radius_m": 0.0},
        {"pad_depth_m": float("inf")},
        {"pad_cell_m": -1.0},
        {"min_pad_coverage": 1.5},
        {"min_patch_in_cone": -0.1},
        {"max_patch_depth_std_m": 0.0},
        {"width_margin_m": -0.001},
        {"weight_cone": -1.0},
        {
            "weight_cone": 0.0,
            "weight_coverage": 0.0,
            "weight_flatness": 0.0,
            "weight_width": 0.0,
            "weight_centre": 0.0,
        },
        {"max_grasps": 0},
        {"max_candidates": 2.5},
        {"num_approaches": True},
        {"max_patch_candidates": 0},
        {"thin_max_view_angle_deg": 95.0},
        {"table_z_m": float("nan")},
    ],
)
def test_config_validation(kwargs: dict[str, Any]) -> None:
    with pytest.raises(ConfigError) as info:
        AntipodalDetectorConfig(**kwargs)
    assert isinstance(info.value, ViewgraspError)
    assert next(iter(kwargs)) in str(info.value) or "weights" in str(info.value)


def test_config_defaults_and_cone() -> None:
    cfg = AntipodalDetectorConfig()
    assert cfg.friction_coef == 0.5
    assert cfg.cone_half_angle_deg == pytest.approx(26.565, abs=1e-3)
    with pytest.raises(ConfigError):
        smooth_normals(np.zeros((3, 3)), np.zeros((3, 3)), radius_m=0.0)
    with pytest.raises(ConfigError):
        smooth_normals(np.zeros((3, 3)), np.zeros((2, 3)), radius_m=0.01)
    assert smooth_normals(np.zeros((0, 3)), np.zeros((0, 3)), radius_m=0.01).shape == (0, 3)


def test_detector_satisfies_the_protocol() -> None:
    detector = AntipodalDetector()
    assert isinstance(detector, GraspDetector)
    assert detector.name == "antipodal"


def test_detect_does_not_enumerate_pairs() -> None:
    # ~6k points, ~18M pairs: the ray march proposes a few pairs per voxel of the grasp cloud,
    # and patches are measured for at most max_patch_candidates of them (a count, not a time:
    # a wall-clock bound fails on a busy machine).
    cloud = box_cloud((0.05, 0.05, 0.10), spacing=0.002)
    assert 4000 < len(cloud) < 6500
    detector = AntipodalDetector()
    prep = detector._prepare(cloud)
    assert prep is not None
    a, _, _ = detector._report.candidates(prep.down, prep.smooth, prep.down_viewpoints)
    assert 0 < len(a) <= 4 * len(prep.down) < len(cloud) ** 2 / 1000
    assert 0 < len(detector._pairs(prep)[0]) <= detector.config.max_patch_candidates
    assert detector.detect(cloud)


def test_the_seat_check_on_seen_points() -> None:
    from viewgrasp.grasp.antipodal import _pads_seat

    grip, cfg = GripperSpec(), AntipodalDetectorConfig(check_seat=True)
    T = np.eye(4)  # grasp frame = world frame: closing along y, pads at y = +-0.035
    xs, zs = np.meshgrid(np.linspace(-0.02, 0.02, 21), np.linspace(-0.02, 0.02, 21))
    face = np.column_stack([xs.ravel(), np.zeros(xs.size), zs.ravel()])

    def faces(tilt_deg: float) -> np.ndarray:
        t = np.radians(tilt_deg)  # both faces turned about z, as a box turned in the grip
        turn = np.array([[np.cos(t), -np.sin(t), 0.0], [np.sin(t), np.cos(t), 0.0], [0, 0, 1]])
        near, far = face + np.array([0, -0.025, 0]), face + np.array([0, 0.025, 0])
        return np.vstack([near @ turn.T, far @ turn.T])

    assert _pads_seat(faces(0.0), None, grip, cfg, 0.05, 0.07, T)
    assert _pads_seat(faces(5.0), None, grip, cfg, 0.05, 0.07, T)
    # Turned 20 deg: the pads meet the faces at opposite pad edges, the line between the
    # patches is ~36 deg off the closing axis (the referee's pads_not_seated case).
    assert not _pads_seat(faces(20.0), None, grip, cfg, 0.05 / np.cos(np.radians(20.0)), 0.075, T)
    # A bump 6 mm ahead of the +y contact, under the pad: the pad meets it first.
    bump = np.array([[0.005, 0.031, 0.0], [0.006, 0.031, 0.001]])
    assert not _pads_seat(np.vstack([faces(0.0), bump]), None, grip, cfg, 0.05, 0.07, T)
    # Nothing over one pad: no seat.
    assert not _pads_seat(face + np.array([0, -0.025, 0]), None, grip, cfg, 0.05, 0.07, T)


def test_the_seat_line_across_a_thin_wall_on_seen_points() -> None:
    """A wall seen on both faces: all of the -y face under its pad; on the +y side a strip
    2.5 mm proud of the face over the pad's tip end (grasp z >= 4 mm; the face behind it is
    past the 2 mm patch). The patches' centres lie 4.5 mm apart along the pads, 7 mm apart
    across: a line 33 deg off the axis, outside the 26.6 deg cone; straight across from one
    patch to the other it is level."""
    from viewgrasp.grasp.antipodal import _pads_seat

    grip, T = GripperSpec(), np.eye(4)  # grasp frame = world frame: closing along y
    xs, zs = np.meshgrid(np.linspace(-0.008, 0.008, 9), np.linspace(-0.005, 0.007, 13))
    x, z = xs.ravel(), zs.ravel()
    near = np.column_stack([x, np.full(x.size, -0.0035), z])
    far = np.column_stack([x, np.where(z >= 0.004, 0.0035, 0.001), z])
    points, width, opening = np.vstack([near, far]), 0.007, 0.027
    centres = AntipodalDetectorConfig(seat_reference="axis")
    best = dataclasses.replace(centres, seat_line="best")
    assert not _pads_seat(points, None, grip, centres, width, opening, T)
    assert _pads_seat(points, None, grip, best, width, opening, T)
    # Both faces flat: the two lines are the same and both seat.
    flat = np.vstack([near, np.column_stack([x, np.full(x.size, 0.0035), z])])
    assert _pads_seat(flat, None, grip, centres, width, opening, T)
    assert _pads_seat(flat, None, grip, best, width, opening, T)
    with pytest.raises(ConfigError, match="seat_line"):
        AntipodalDetectorConfig(seat_line="mean")  # type: ignore[arg-type]


def test_the_seat_check_against_the_seen_normals() -> None:
    """A wedge whose faces slope ``slope`` deg from the closing axis, narrowing upwards: the
    pads first touch its lower rows on both sides, so the line between the touches is the
    closing axis itself, while the surface under each pad slopes away. Judged against the axis
    every slope seats; against the seen normals, as the referee judges the true ones, only a
    slope inside the 26.6 deg cone does."""
    from viewgrasp.grasp.antipodal import _pads_seat

    grip, T = GripperSpec(), np.eye(4)  # grasp frame = world frame: closing along y
    axis_cfg = AntipodalDetectorConfig(seat_reference="axis")
    normals_cfg = AntipodalDetectorConfig(seat_reference="normals")
    xs, zs = np.meshgrid(np.linspace(-0.02, 0.02, 21), np.linspace(-0.02, 0.02, 21))
    x, z = xs.ravel(), zs.ravel()

    def wedge(slope_deg: float) -> tuple[np.ndarray, np.ndarray]:
        t = np.radians(slope_deg)
        points, normals = [], []
        for side in (-1.0, 1.0):  # the face towards the pad at y = side * 0.035
            y = side * (0.025 - (z + 0.02) * np.tan(t))  # widest at the bottom, z = -2 cm
            points.append(np.column_stack([x, y, z]))
            normals.append(np.tile([0.0, side * np.cos(t), np.sin(t)], (len(x), 1)))
        return np.vstack(points), np.vstack(normals)

    referee_cfg = AntipodalDetectorConfig(seat_reference="referee")
    for slope, seats_on_normals in ((10.0, True), (20.0, True), (35.0, False)):
        points, normals = wedge(slope)
        assert _pads_seat(points, None, grip, axis_cfg, 0.05, 0.07, T)
        assert _pads_seat(points, normals, grip, normals_cfg, 0.05, 0.07, T) == seats_on_normals
        # Only the pads' lower rims touch the wedge: the referee's rule takes the normals too.
        assert _pads_seat(points, normals, grip, referee_cfg, 0.05, 0.07, T) == seats_on_normals


def test_variants_by_name_change_only_their_options() -> None:
    from viewgrasp.grasp.registry import base_detector, make_detector

    old = make_detector("antipodal-minw0-noload")
    assert isinstance(old, AntipodalDetector) and old.name == "antipodal-minw0-noload"
    expected = dataclasses.replace(AntipodalDetectorConfig(), min_width_m=0.0, check_load=False)
    assert old.config == expected
    combined = make_detector("antipodal-noseat-mu0.35-load600-minw12")
    assert isinstance(combined, AntipodalDetector)
    cfg = combined.config
    assert (cfg.check_seat, cfg.friction_coef, cfg.check_load) == (False, 0.35, True)
    assert (cfg.load.density_prior_kg_m3, cfg.min_width_m) == (600.0, 0.012)
    tips = make_detector("antipodal2-tips6")
    assert isinstance(tips, AntipodalDetector)
    assert tips.config.tip_offsets_m == (0.001, 0.002, 0.003, 0.004, 0.005, 0.006)
    flat = make_detector("antipodal2-flat")
    assert isinstance(flat, AntipodalDetector) and flat.config.flat == FlatPairsConfig()
    assert make_detector("antipodal2").config.flat is None  # type: ignore[attr-defined]
    assert base_detector("antipodal-noseat") == "antipodal" and base_detector("report") == "report"
    bad_names = ("antipodal-bogus", "antipodal-mux", "antipodal-tipsx", "antipodal-tips+6")
    for bad in (*bad_names, "antipodal-", "report-noseat", "nope"):
        with pytest.raises(ConfigError, match="valid"):
            make_detector(bad)
    for bad in ("antipodal2-tips0", "antipodal2-tips20"):
        with pytest.raises(ConfigError, match=r"held back 1 to 19 mm at most \(tips1 ... tips19\)"):
            make_detector(bad)
    with pytest.raises(ConfigError):
        make_detector("antipodal-mu-1")  # a value out of range: the config's own check


def test_the_two_antipodal_presets_and_their_options() -> None:
    from viewgrasp.grasp.registry import (
        DEFAULT_DETECTOR,
        QUALITY_UNITS,
        antipodal_config,
        base_detector,
        make_detector,
    )

    first, second = antipodal_config("antipodal"), antipodal_config("antipodal2")
    assert first == AntipodalDetectorConfig()
    # antipodal2 differs from ``antipodal`` in exactly its in-cone share and seat reference.
    assert second == dataclasses.replace(first, min_patch_in_cone=0.5, seat_reference="normals")
    assert QUALITY_UNITS["antipodal2"] == "score 0-1"
    # The default is antipodal2 with the hand held back up to 6 mm for fingertip grasps, the
    # normals smoothed over 10 mm, thin walls pinched after every wider pair, and as a last
    # resort pairs across a flat footprint whose walls are seen (8 points) and level (20 deg),
    # the pads of 256 pairs measured, not 64.
    assert DEFAULT_DETECTOR == "antipodal2-tips6-smooth10-flatlast8-edge20-thinlast-patches256"
    assert antipodal_config(DEFAULT_DETECTOR) == dataclasses.replace(
        second,
        tip_offsets_m=(0.001, 0.002, 0.003, 0.004, 0.005, 0.006),
        smooth_radius_m=0.01,
        thin_last=True,
        flat=FlatPairsConfig(min_wall_points=8),
        flat_last_resort=True,
        flat_max_edge_tilt_deg=20.0,
        max_patch_candidates=256,
    )
    assert make_detector(DEFAULT_DETECTOR).keeps_last_resort
    # An option of antipodal2 names its other settings: antipodal2-seataxis is
    # antipodal2 with the old seat check, antipodal-incone0.5-seatnormals is antipodal2.
    assert antipodal_config("antipodal2-seataxis") == dataclasses.replace(
        second, seat_reference="axis"
    )
    assert antipodal_config("antipodal-incone0.5-seatnormals") == second
    detector = make_detector("antipodal2-noload")
    assert isinstance(detector, AntipodalDetector) and detector.name == "antipodal2-noload"
    assert detector.config == dataclasses.replace(second, check_load=False)
    assert base_detector("antipodal2-noload") == "antipodal2"
    shared = antipodal_config("antipodal2-share")
    assert shared.check_load and shared.load.share_between_pads
    assert not antipodal_config("antipodal2").load.share_between_pads
    # The load's options combine into one LoadConfig, and turn the load check on.
    both = antipodal_config("antipodal2-share-carve-load600")
    assert both.check_load and both.load == dataclasses.replace(
        second.load, share_between_pads=True, carve_free=True, density_prior_kg_m3=600.0
    )
    for both_ways in ("antipodal2-noload-carve", "antipodal2-carve-noload"):
        with pytest.raises(ConfigError, match="'noload' turns off the load check that 'carve'"):
            make_detector(both_ways)
    # Each option once: two that set the same setting are refused, naming the option.
    twice_each = ("antipodal2-incone0.5-incone0.6", "antipodal2-load600-load700")
    for twice in (*twice_each, "antipodal-seataxis-seatnormals"):
        with pytest.raises(ConfigError, match="once"):
            make_detector(twice)
    for bad in ("antipodal3", "antipodal2-", "antipodal2-inconex", "antipodal2x-noload"):
        with pytest.raises(ConfigError, match="valid"):
            make_detector(bad)
    with pytest.raises(ConfigError, match=r"min_patch_in_cone must be in \[0, 1\]"):
        make_detector("antipodal2-incone1.5")
    assert antipodal_config("antipodal2-smooth8") == dataclasses.replace(
        second, smooth_radius_m=0.008
    )
    with pytest.raises(ConfigError, match="smooth_radius_m must be a number > 0"):
        make_detector("antipodal2-smooth0")
    assert antipodal_config("antipodal2-tips6-fine8").fine_smooth_radius_m == 0.008
    assert antipodal_config(DEFAULT_DETECTOR).fine_smooth_radius_m is None
    with pytest.raises(ConfigError, match="fine_smooth_radius_m must be None or a number in"):
        make_detector("antipodal2-fine20")  # not below the 15 mm radius
    with pytest.raises(ConfigError, match="seat_reference"):
        AntipodalDetectorConfig(seat_reference="pads")  # type: ignore[arg-type]


def test_a_flat_bar_is_also_taken_with_the_hand_held_back_when_the_target_is_too_low() -> None:
    """With ``tip_offsets_m``, a pair whose approaches all reach the table with the contacts on
    the grasp target is tried with the hand held back: the contacts near the fingertips."""
    cloud = box_cloud((0.05, 0.08, 0.014), spacing=0.002)
    grip = GripperSpec()
    plain = AntipodalDetector(AntipodalDetectorConfig(min_patch_in_cone=0.5)).detect(cloud)
    tips = AntipodalDetector(
        AntipodalDetectorConfig(min_patch_in_cone=0.5, tip_offsets_m=(0.006,))
    ).detect(cloud)
    assert plain and tips

    def back_m(g: Grasp) -> float:
        mid = (g.contact_a_world + g.contact_b_world) / 2
        return float((mid - g.T_world_grasp[:3, 3]) @ g.T_world_grasp[:3, 2])

    assert all(back_m(g) == pytest.approx(0.0, abs=1e-12) for g in plain)
    held_back = [g for g in tips if back_m(g) == pytest.approx(0.006, abs=1e-12)]
    assert held_back
    plain_pairs = {tuple(np.round(g.contact_a_world, 6)) for g in plain}
    for g in held_back:
        # A pair the plain detector could not pose, now clear of the cloud and the table.
        assert tuple(np.round(g.contact_a_world, 6)) not in plain_pairs
        clear = gripper_collides(
            g.T_world_grasp,
            opening_m=g.opening_m,
            gripper=grip,
            points_world=cloud.points_world,
            table_clearance_m=0.002,
        )
        assert clear is None
        assert g.contact_a_world[2] < 0.0072  # the contacts below the fingertips' reach
        assert float(np.dot(g.T_world_grasp[:3, 1], closing_axis(g))) == pytest.approx(1.0)


@pytest.mark.parametrize("offsets", [(0.0,), (-0.006,), (0.03,), (float("nan"),)])
def test_tip_offsets_must_be_small_positive_lengths(offsets: tuple[float, ...]) -> None:
    with pytest.raises(ConfigError, match=r"tip_offsets_m needs offsets in \(0, 0.02\) m"):
        AntipodalDetectorConfig(tip_offsets_m=offsets)


def seen_rod(radius: float) -> tuple[FusedCloud, Any]:
    """A 12 cm rod of ``radius`` lying on the table along x, seen as the camera sees it (D435
    noise and depth unit, nine views above it): its fused cloud and map."""
    import trimesh

    from viewgrasp.truth.feasibility import FeasibilityConfig, complete_observation

    rod = trimesh.creation.cylinder(radius=radius, height=0.12, sections=48)
    rod.apply_transform(trimesh.transformations.rotation_matrix(math.pi / 2, [0, 1, 0]))
    rod.apply_translation([0.3, 0.0, radius])
    views = FeasibilityConfig(elevations_deg=(25.0, 50.0), azimuths=4)
    explorer = complete_observation(rod, seed=0, config=views)
    assert explorer.views == 9 and explorer.volume is not None
    return explorer.fused, explorer.volume.grid()


def test_a_thin_cylinder_lying_flat_needs_the_fine_normals() -> None:
    """A 1.7 cm rod lying on the table (a marker), seen as the camera sees it: over the 1.5 cm
    neighbourhood its sides' smoothed normals blend into its top and tilt out of the cone of a
    pair across it; the fine normals give that pair (``fine_smooth_radius_m``), and only pairs
    narrower than twice the coarse radius."""
    from viewgrasp.grasp.registry import make_detector

    radius = 0.0085
    fused, grid = seen_rod(radius)
    assert make_detector("antipodal2-tips6").detect(fused, grid) == []
    fine = make_detector("antipodal2-tips6-fine8")
    grasps = fine.detect(fused, grid)
    assert grasps
    for g in grasps:
        across = min(angle_between_deg(closing_axis(g), [0.0, s, 0.0]) for s in (1.0, -1.0))
        assert across < 15.0  # across the rod
        assert 0.012 < g.width_m < 2 * radius + 0.002
    assert isinstance(fine, AntipodalDetector)
    # Only the pairs narrower than twice the coarse radius come from the fine normals: with a
    # coarse radius under half the pairs' width (1.5 cm), which finds them itself, the fine
    # normals add none.
    narrow = dataclasses.replace(fine.config, smooth_radius_m=0.006, fine_smooth_radius_m=0.005)
    coarse_only = dataclasses.replace(narrow, fine_smooth_radius_m=None)

    def poses(config: AntipodalDetectorConfig) -> list[tuple[float, ...]]:
        found = AntipodalDetector(config).detect(fused, grid)
        return [(g.width_m, *g.T_world_grasp.ravel()) for g in found]

    assert poses(narrow) and poses(narrow) == poses(coarse_only)


def test_two_scales_merge_their_candidates_by_quality_and_seat_each_with_its_normals(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    """On a 2.4 cm rod both scales give pairs: the merged candidates are the coarse ones and the
    fine ones narrower than 3 cm, by quality, each flagged by its scale; ``detect`` judges each
    pair's seat with the normals it came from."""
    from viewgrasp.grasp.registry import make_detector

    fused, grid = seen_rod(0.012)
    detector = make_detector("antipodal2-tips6-fine8")
    assert isinstance(detector, AntipodalDetector)
    prep = detector._prepare(fused)
    assert prep is not None and prep.fine is not None
    coarse, fine = detector._evaluate(prep), detector._evaluate(prep.fine)
    merged, from_fine = detector._all_candidates(prep)
    narrow = fine.width_m < 2 * detector.config.smooth_radius_m
    assert len(coarse) and narrow.any()
    assert len(merged) == len(from_fine) == len(coarse) + int(narrow.sum())
    assert np.all(np.diff(merged.quality) <= 0)
    for k in range(len(merged)):
        source = fine if from_fine[k] else coarse
        same = np.all(source.contact_a_world == merged.contact_a_world[k], axis=1)
        same &= np.all(source.contact_b_world == merged.contact_b_world[k], axis=1)
        (rows,) = np.nonzero(same)
        assert rows.size, k
        assert source.quality[rows[0]] == merged.quality[k]
        assert np.array_equal(source.closing_world[rows[0]], merged.closing_world[k])
    # Every gate asked refuses, and says whose normals it judges with.
    asked: list[tuple[bool, float]] = []

    def tagged_gate(self: AntipodalDetector, of: Any, volume: Any, *, seat_on_axis: bool) -> Any:
        def gate(width: float, opening: float, T: FloatArray) -> bool:
            asked.append((of is prep.fine, width))
            return False

        return gate

    monkeypatch.setattr(AntipodalDetector, "_gate", tagged_gate)
    assert detector.detect(fused, grid) == []
    assert {is_fine for is_fine, _ in asked} == {True, False}
    for is_fine, width in asked:
        widths = merged.width_m[from_fine] if is_fine else merged.width_m[~from_fine]
        assert np.any(widths == width)


@pytest.mark.parametrize("fine", [0.0, -0.001, 0.015, 0.02, float("nan")])
def test_the_fine_radius_is_below_the_coarse_one(fine: float) -> None:
    with pytest.raises(ConfigError, match="fine_smooth_radius_m"):
        AntipodalDetectorConfig(fine_smooth_radius_m=fine)


def test_thin_pairs_after_the_wider_ones_also_where_the_pairs_to_measure_are_chosen() -> None:
    from clouds import face_grid
    from viewgrasp.grasp.registry import antipodal_config, make_detector

    thinlast = "antipodal2-tips6-smooth10-flatlast8-edge20-thinlast"  # without a patches option
    # A 3 x 5 x 12 cm box and beside it a fin 2 mm thick (two faces seen from either side).
    views = []
    for axis, sign in ((0, 1), (0, -1), (1, 1), (1, -1), (2, 1)):
        pts, normal = face_grid((0.03, 0.05, 0.12), axis, sign, 0.003)
        views.append((pts, np.tile(normal, (len(pts), 1)), pts.mean(axis=0) + 0.5 * normal))
    for sign in (1, -1):
        pts, normal = face_grid((0.002, 0.04, 0.06), 0, sign, 0.003)
        pts = pts + np.array([0.06, 0.0, 0.0])
        views.append((pts, np.tile(normal, (len(pts), 1)), pts.mean(axis=0) + 0.5 * normal))
    cloud = fuse_views(views)
    assert antipodal_config(f"{thinlast}-thincap").thin_last_before_cap
    assert antipodal_config(f"{thinlast}-patches128").max_patch_candidates == 128
    assert antipodal_config("antipodal2-checks100").max_candidates == 100
    with pytest.raises(ConfigError, match="max_patch_candidates must be an integer >= 1"):
        make_detector("antipodal2-patches0")

    def pair_widths(name: str) -> FloatArray:
        detector = make_detector(name)
        assert isinstance(detector, AntipodalDetector)
        prep = detector._prepare(cloud)
        assert prep is not None
        a, b, _ = detector._pairs(prep)
        return np.linalg.norm(prep.down[b] - prep.down[a], axis=1)

    everything = f"{thinlast}-patches100000"
    before, after = pair_widths(everything), pair_widths(f"{everything}-thincap")
    thin = before < 0.01
    assert thin.any() and (~thin).any()  # both kinds, and the thin ones not all last
    assert not np.all(np.diff(thin.astype(int)) >= 0)
    # The same pairs, the wider ones first, each kind in the order it had.
    np.testing.assert_array_equal(after, np.concatenate([before[~thin], before[thin]]))
    # With as many slots as wider pairs, only wider pairs are measured with thincap.
    slots = int((~thin).sum())
    capped = pair_widths(f"{thinlast}-thincap-patches{slots}")
    assert np.all(capped >= 0.01) and len(capped) == slots


def test_the_collision_search_and_the_map_by_options() -> None:
    from viewgrasp.grasp.registry import antipodal_config

    base = antipodal_config("antipodal2")
    changed = antipodal_config("antipodal2-approaches32-clear5-mapclear0-unknown0.02")
    assert changed == dataclasses.replace(
        base,
        num_approaches=32,
        finger_clearance_m=0.005,
        swept=dataclasses.replace(base.swept, clearance_m=0.0, max_unknown_fraction=0.02),
    )
    for bad, why in (
        ("antipodal2-unknown2", r"max_unknown_fraction must be in \[0, 1\]"),
        ("antipodal2-approaches0", "num_approaches must be an integer >= 1"),
        ("antipodal2-mapclear0-mapclear1", "once"),
    ):
        with pytest.raises(ConfigError, match=why):
            antipodal_config(bad)
