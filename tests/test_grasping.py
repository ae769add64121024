"""grasp/report.py and grasp/gripper.py: the seed's antipodal rule, the gripper box model and its
collision checks (the Panda's dimensions against its URDF: tests/test_gripper.py)."""

from __future__ import annotations

import json
import math
from typing import Any

import numpy as np
import numpy.typing as npt
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from clouds import box_cloud, face_grid
from viewgrasp._errors import ConfigError, PerceptionError, ViewgraspError
from viewgrasp.geometry import angle_between_deg, make_pose, quat_wxyz_to_matrix, unit
from viewgrasp.grasp.base import MIN_POINTS, Grasp, GraspDetector, downsample_cloud
from viewgrasp.grasp.gripper import GripperSpec, gripper_collides
from viewgrasp.grasp.report import ReportDetector, ReportDetectorConfig
from viewgrasp.perception.fusion import FusedCloud
from viewgrasp.perception.segmentation import estimate_normals

FloatArray = npt.NDArray[np.float64]
LEAF = ReportDetectorConfig().leaf_m


def box_corners_world(grasp: Grasp, gripper: GripperSpec) -> FloatArray:
    centers, halves = gripper.boxes_grasp(grasp.opening_m)
    signs = np.array([[x, y, z] for x in (-1, 1) for y in (-1, 1) for z in (-1, 1)], float)
    corners = (centers[:, None] + signs[None] * halves[:, None]).reshape(-1, 3)
    T = grasp.T_world_grasp
    return corners @ T[:3, :3].T + T[:3, 3]


@pytest.fixture(scope="module")
def box5() -> FusedCloud:
    return box_cloud((0.05, 0.05, 0.10))


@pytest.fixture(scope="module")
def box5_grasps(box5: FusedCloud) -> list[Grasp]:
    return ReportDetector().detect(box5)


# --- the detector on known geometry ---------------------------------------------------------


def test_grasp_across_5cm_box(box5: FusedCloud, box5_grasps: list[Grasp]) -> None:
    assert box5_grasps
    gripper = GripperSpec()
    qualities = [g.quality_deg for g in box5_grasps]
    assert qualities == sorted(qualities, reverse=True)
    for g in box5_grasps:
        assert g.width_m == pytest.approx(0.05, abs=LEAF)
        assert 300.0 <= g.quality_deg <= 360.0
        assert angle_between_deg(g.normal_a_world, g.normal_b_world) > 170.0
        # The contacts lie on two opposite side faces (x or y = 0.3 +- 0.025 / 0 +- 0.025).
        d = g.contact_b_world - g.contact_a_world
        axis = int(np.argmax(np.abs(d)))
        assert axis in (0, 1)
        centre = (0.3, 0.0)[axis]
        for p in (g.contact_a_world, g.contact_b_world):
            assert abs(abs(p[axis] - centre) - 0.025) <= LEAF
        T = g.T_world_grasp
        R = T[:3, :3]
        np.testing.assert_allclose(R.T @ R, np.eye(3), atol=1e-9)
        assert np.linalg.det(R) == pytest.approx(1.0, abs=1e-9)
        np.testing.assert_allclose(T[3], [0, 0, 0, 1])
        assert abs(float(np.dot(R[:, 1], unit(d)))) == pytest.approx(1.0, abs=1e-9)
        np.testing.assert_allclose(T[:3, 3], (g.contact_a_world + g.contact_b_world) / 2)
        assert g.opening_m == pytest.approx(min(g.width_m + 2 * 0.01, 0.08))
        # Nothing below the table, nothing of the cloud inside the hand.
        assert box_corners_world(g, gripper)[:, 2].min() >= 0.0
        none = gripper_collides(
            T, opening_m=g.opening_m, gripper=gripper, points_world=box5.points_world
        )
        assert none is None


def test_grasp_survives_noise_and_nan_points() -> None:
    cloud = box_cloud((0.05, 0.05, 0.10), noise_m=0.0005, seed=3, noisy_normals=False)
    with_nan = FusedCloud(
        points_world=np.vstack([cloud.points_world, np.full((5, 3), np.nan)]),
        normals_world=np.vstack([cloud.normals_world, np.full((5, 3), np.nan)]),
        viewpoints_world=np.vstack([cloud.viewpoints_world, np.zeros((5, 3))]),
        view_ids=np.concatenate([cloud.view_ids, np.zeros(5, dtype=np.int64)]),
    )
    grasps = ReportDetector().detect(with_nan)
    assert grasps
    assert grasps[0].width_m == pytest.approx(0.05, abs=LEAF)
    clean = ReportDetector().detect(cloud)
    assert [g.width_m for g in grasps] == [g.width_m for g in clean]


def test_no_grasp_across_box_wider_than_the_gripper() -> None:
    assert ReportDetector().detect(box_cloud((0.12, 0.12, 0.12))) == []


@pytest.mark.parametrize("axis", [0, 2])
def test_no_grasp_on_a_lone_plane(axis: int) -> None:
    # A 10 x 10 cm patch seen from one side: a vertical wall (x face) or a floating roof (z face).
    size = (0.06, 0.10, 0.10) if axis == 0 else (0.10, 0.10, 0.10)
    cloud = box_cloud(size, faces=((axis, 1),))
    assert len(cloud) > 1000
    assert ReportDetector().detect(cloud) == []


def two_plates(*, seen_from_inside: bool) -> FusedCloud:
    """Two 4 x 8 cm plates at y = +-0.02 m, each seen from one side (outside or inside)."""
    cloud = FusedCloud(leaf_m=0.001)
    for view_id, sign in enumerate((1, -1)):
        pts, normal = face_grid((0.04, 0.04, 0.08), 1, sign, 0.003)
        pts = pts + np.array([0.0, 0.0, 0.01])  # lift them off the table
        # A camera 1.9 cm off the plate, outside (along its normal) or inside, and 0.5 m up.
        side = -1.0 if seen_from_inside else 1.0
        viewpoint = pts.mean(axis=0) + side * 0.019 * normal + np.array([0.0, 0.0, 0.5])
        normals = np.tile(side * normal, (len(pts), 1))  # facing the camera that saw them
        cloud = cloud.fuse(pts, normals_world=normals, viewpoint_world=viewpoint, view_id=view_id)
    return cloud


def test_inner_walls_are_not_a_grasp() -> None:
    # Same geometry; only the side it was seen from (so the normals' orientation) differs.
    outside = ReportDetector().detect(two_plates(seen_from_inside=False))
    assert outside and outside[0].width_m == pytest.approx(0.04, abs=LEAF)
    assert ReportDetector().detect(two_plates(seen_from_inside=True)) == []


def test_knife_sized_bar_is_graspable_from_above() -> None:
    # A 1.6 cm wide, 2 cm tall bar lying on the table, like a knife handle: the 5 mm leaf, 1 cm
    # normal radius and 2 mm table clearance exist for this case. (Much flatter bars are out of
    # reach: the contacts' midpoint is the grasp target and the fingertips reach 7 mm past it.)
    grasps = ReportDetector().detect(box_cloud((0.016, 0.15, 0.02), spacing=0.002))
    assert grasps
    g = grasps[0]
    assert g.width_m == pytest.approx(0.016, abs=LEAF)
    assert g.T_world_grasp[2, 2] < -0.9  # approaches from above


def test_empty_and_tiny_clouds_give_no_grasp() -> None:
    detector = ReportDetector()
    assert detector.detect(FusedCloud()) == []
    full = box_cloud((0.05, 0.05, 0.1))
    n = MIN_POINTS - 1
    few = FusedCloud(
        points_world=full.points_world[:n],
        normals_world=full.normals_world[:n],
        viewpoints_world=full.viewpoints_world[:n],
        view_ids=full.view_ids[:n],
    )
    assert detector.detect(few) == []
    nan = FusedCloud().fuse(np.full((50, 3), np.nan), viewpoint_world=[0, 0, 1], view_id=0)
    assert detector.detect(nan) == []


def test_detect_does_not_enumerate_pairs() -> None:
    # ~5k points; all pairs would be ~12M: the ray march along each voxel's inward normal
    # proposes a few per voxel (a count, not a time: a wall-clock bound fails on a busy machine).
    cloud = box_cloud((0.05, 0.05, 0.10), spacing=0.002)
    assert 4000 < len(cloud) < 6000
    detector = ReportDetector()
    pts = np.asarray(cloud.points_world)
    nrm, vps = np.asarray(cloud.normals_world), np.asarray(cloud.viewpoints_world)
    down, normals, down_vps, _ = downsample_cloud(pts, nrm, vps, detector.config.leaf_m)
    a, _, _ = detector.candidates(down, normals, down_vps)
    assert 0 < len(a) <= 4 * len(down) < len(cloud) ** 2 / 1000
    assert detector.detect(cloud)


def test_detector_satisfies_the_protocol() -> None:
    detector = ReportDetector()
    assert isinstance(detector, GraspDetector)
    assert detector.name == "report"


# --- the candidate rule at its boundaries ---------------------------------------------------
#
# quality = angle(n_a, n_b) + the worse alignment of a normal with the closing line (folded to
# [90, 180]); a pair counts at >= 300 deg. Hand-made pairs sit on voxel centres, one per voxel.


def voxel_center(i: int, j: int, k: int) -> FloatArray:
    """The centre of voxel (i, j, k) of the detector's leaf grid, [m]."""
    return (np.array([i, j, k], dtype=float) + 0.5) * LEAF


def turned_from_x(deg: float) -> FloatArray:
    """The unit vector +x turned ``deg`` towards +z."""
    r = math.radians(deg)
    return np.array([math.cos(r), 0.0, math.sin(r)])


@pytest.mark.parametrize("tilted", ["a", "b"])
@pytest.mark.parametrize(("tilt_deg", "accepted"), [(29.5, True), (30.5, False)])
def test_candidate_quality_threshold_is_300_deg(
    tilted: str, tilt_deg: float, accepted: bool
) -> None:
    """Two points 4 cm apart along x; one normal on the line, the other tilted by t: the angle
    between the normals is 180 - t and the worse alignment 180 - t, so quality = 360 - 2t:
    301 deg at t = 29.5 (a grasp region), 299 deg at t = 30.5 (not one)."""
    a, b = voxel_center(60, 0, 10), voxel_center(68, 0, 10)
    n_a, n_b = -turned_from_x(0.0), turned_from_x(0.0)
    if tilted == "a":
        n_a = -turned_from_x(tilt_deg)
    else:
        n_b = turned_from_x(tilt_deg)
    quality = 360.0 - 2.0 * tilt_deg
    points, normals = np.array([b, a]), np.array([n_b, n_a])
    found_a, found_b, found_q = ReportDetector().candidates(points, normals)
    if accepted:
        assert sorted([*found_a, *found_b]) == [0, 1]
        d = points[found_b[0]] - points[found_a[0]]  # oriented: the normals face away along d
        assert normals[found_a[0]] @ d < 0 < normals[found_b[0]] @ d
        np.testing.assert_allclose(found_q, [quality], atol=1e-9)
    else:
        assert len(found_a) == len(found_b) == len(found_q) == 0
    # The pair is found either way: a threshold just under its quality accepts it.
    lower = ReportDetector(ReportDetectorConfig(quality_threshold_deg=quality - 0.5))
    np.testing.assert_allclose(lower.candidates(points, normals)[2], [quality], atol=1e-9)


@pytest.mark.parametrize(("off_deg", "accepted"), [(35.0, True), (39.0, True), (41.0, False)])
def test_thin_pair_takes_its_closing_line_from_the_normals(off_deg: float, accepted: bool) -> None:
    """The report's rule as written, for pairs closer than a leaf (the two faces of a thin
    wall): the closing line is n_b - n_a, the bisector of the normals, so with normals g deg off
    anti-parallel each is g / 2 off the line and quality = (180 - g) + (180 - g / 2) =
    360 - 1.5 g, which passes up to g = 40 deg: 35 deg off (307.5) and 39 deg off (301.5) are
    accepted, 41 deg off (298.5) is not. The same normals on points 4 cm apart, one normal on
    the line, score 360 - 2 g and fail from g = 30 deg. Accepting 35 deg off anti-parallel is a
    known weakness of this rule (a later issue will fix it); this test pins the rule as written.
    """
    a = voxel_center(60, 0, 10)
    b = a + np.array([0.001, 0.0, 0.0])  # 1 mm: the same voxel, the opposite normal bin
    normals = np.array([-turned_from_x(0.0), turned_from_x(off_deg)])
    face_on = np.array([a + 0.5 * normals[0], b + 0.5 * normals[1]])  # each face seen head-on
    detector = ReportDetector()
    found_a, found_b, quality = detector.candidates(np.array([a, b]), normals, face_on)
    if accepted:
        assert sorted([*found_a, *found_b]) == [0, 1]
        np.testing.assert_allclose(quality, [360.0 - 1.5 * off_deg], atol=1e-9)
    else:
        assert len(quality) == 0
    # The thin branch needs each face seen from its own side: not without viewpoints, not from
    # one camera above both (90 deg from each normal, more than thin_max_view_angle_deg).
    assert len(detector.candidates(np.array([a, b]), normals)[2]) == 0
    above = np.tile(a + np.array([0.0, 0.0, 0.5]), (2, 1))
    assert len(detector.candidates(np.array([a, b]), normals, above)[2]) == 0
    # The same normals 4 cm apart: the closing line is b - a, along n_a; quality 360 - 2 g.
    far = np.array([a, a + np.array([0.04, 0.0, 0.0])])
    far_views = far + 0.5 * normals
    assert len(detector.candidates(far, normals, far_views)[2]) == 0
    lower = ReportDetector(ReportDetectorConfig(quality_threshold_deg=270.0))
    np.testing.assert_allclose(
        lower.candidates(far, normals, far_views)[2], [360.0 - 2.0 * off_deg], atol=1e-9
    )


# --- approaches ---------------------------------------------------------------------------

unit_vectors = st.tuples(*[st.floats(-1, 1)] * 3).filter(lambda v: np.linalg.norm(v) > 0.1)


@settings(max_examples=50, deadline=None)
@given(closing=unit_vectors, preferred=unit_vectors)
def test_approaches_are_unit_and_perpendicular(closing: tuple, preferred: tuple) -> None:
    y = unit(closing)
    zs = ReportDetector().approaches(y, np.asarray(preferred))
    assert zs.shape == (16, 3)
    np.testing.assert_allclose(np.linalg.norm(zs, axis=1), 1.0, atol=1e-9)
    np.testing.assert_allclose(zs @ y, 0.0, atol=1e-9)
    # The first is the preferred direction made perpendicular (or straight down as fallback).
    p = np.asarray(preferred) - np.dot(preferred, y) * y
    if np.linalg.norm(p) > 1e-2:
        np.testing.assert_allclose(zs[0], unit(p), atol=1e-9)
    # They are evenly spread: consecutive pairs (0, +1), (0, -1) are one step apart.
    assert angle_between_deg(zs[0], zs[1]) == pytest.approx(22.5, abs=1e-6)
    assert angle_between_deg(zs[0], zs[2]) == pytest.approx(22.5, abs=1e-6)


def test_approach_falls_back_to_from_above() -> None:
    zs = ReportDetector().approaches(np.array([1.0, 0.0, 0.0]), np.array([2.0, 0.0, 0.0]))
    np.testing.assert_allclose(zs[0], [0.0, 0.0, -1.0], atol=1e-12)


# --- the collision check ------------------------------------------------------------------


def top_down(height_m: float) -> FloatArray:
    """T_world_grasp at (0.3, 0, height), approach straight down, closing along world y."""
    R = np.column_stack([[-1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, -1.0]])
    return make_pose(R, [0.3, 0.0, height_m])


def test_gripper_collides_with_the_table() -> None:
    g = GripperSpec()
    tip_past_target = g.finger_base_z_m + g.finger_length_m - g.grasp_target_z_m  # 7.2 mm
    kw: dict[str, Any] = dict(opening_m=0.06, gripper=g, points_world=np.zeros((0, 3)))
    assert gripper_collides(top_down(tip_past_target - 0.001), **kw) == "table"
    assert gripper_collides(top_down(tip_past_target + 0.001), **kw) is None
    assert gripper_collides(top_down(tip_past_target + 0.001), table_clearance_m=0.002, **kw) == (
        "table"
    )
    # Approaching from the side low over the table: the palm (half width 3.2 cm) hits it.
    side = make_pose(np.column_stack([[0, 0, 1.0], [0, 1.0, 0], [-1.0, 0, 0]]), [0.3, 0, 0.02])
    assert gripper_collides(side, **kw) == "table"


def test_gripper_collides_with_cloud_points() -> None:
    g = GripperSpec()
    T = top_down(0.2)
    kw: dict[str, Any] = dict(opening_m=0.06, gripper=g)
    # Points between the finger pads are the object being grasped: no collision.
    between = np.array([[0.3, 0.0, 0.2], [0.3, 0.029, 0.2], [0.31, -0.029, 0.19]])
    assert gripper_collides(T, points_world=between, **kw) is None
    # A point where the palm is (hand z = palm centre, i.e. 8.5 cm above the grasp target).
    palm = np.array([[0.3, 0.05, 0.2 + g.grasp_target_z_m - g.palm_center_z_m]])
    assert gripper_collides(T, points_world=np.vstack([between, palm]), **kw) == "cloud"
    # A point in the left finger (+y, just outside the pad) and one just past its fingertip.
    finger = np.array([[0.3, 0.031, 0.2]])
    assert gripper_collides(T, points_world=finger, **kw) == "cloud"
    below_tip = np.array([[0.3, 0.031, 0.2 - 0.0072 - 0.001]])
    assert gripper_collides(T, points_world=below_tip, **kw) is None


def test_gripper_collides_rejects_bad_input() -> None:
    g = GripperSpec()
    with pytest.raises(ConfigError):
        gripper_collides(np.eye(3), opening_m=0.05, gripper=g, points_world=np.zeros((0, 3)))
    with pytest.raises(ConfigError):
        gripper_collides(top_down(0.2), opening_m=0.09, gripper=g, points_world=np.zeros((0, 3)))


def test_detected_poses_agree_with_gripper_collides(box5: FusedCloud) -> None:
    # A 15 cm post 3 cm beside the box: it blocks some of the poses found without it, yet the
    # detector still finds poses, and each of them is clear of it and of the table.
    post, _ = face_grid((0.01, 0.01, 0.15), 0, 1, 0.003)
    post = post + np.array([0.05, 0.0, 0.0])
    cloud = box5.fuse(post, viewpoint_world=[0.9, 0.0, 0.1], view_id=9)
    detector = ReportDetector(ReportDetectorConfig(max_grasps=20))

    def reason(grasp: Grasp) -> str | None:
        return gripper_collides(
            grasp.T_world_grasp,
            opening_m=grasp.opening_m,
            gripper=detector.gripper,
            points_world=cloud.points_world,
            table_clearance_m=detector.config.table_clearance_m,
        )

    assert "cloud" in {reason(g) for g in detector.detect(box5)}
    grasps = detector.detect(cloud)
    assert grasps
    assert all(reason(g) is None for g in grasps)


# --- GripperSpec ----------------------------------------------------------------------------


def test_finger_boxes_follow_the_opening() -> None:
    g = GripperSpec()
    centers, halves = g.boxes_grasp(0.05)
    inner_left = centers[1, 1] - halves[1, 1]
    inner_right = centers[2, 1] + halves[2, 1]
    assert inner_left == pytest.approx(0.025) and inner_right == pytest.approx(-0.025)
    assert centers[1, 2] + halves[1, 2] == pytest.approx(0.0584 + 0.0538 - 0.105)


@pytest.mark.parametrize(
    "kwargs",
    [
        {"max_opening_m": 0.0},
        {"max_opening_m": -0.08},
        {"finger_width_m": math.nan},
        {"finger_length_m": math.inf},
        {"palm_half_extents_m": (0.03, 0.1)},
        {"palm_half_extents_m": (0.03, 0.1, -0.04)},
        {"grasp_target_z_m": 0.2},  # past the fingertips
        {"palm_center_z_m": math.nan},
        {"max_opening_m": True},
    ],
)
def test_bad_gripper_spec_raises(kwargs: dict) -> None:
    with pytest.raises(ConfigError):
        GripperSpec(**kwargs)


@pytest.mark.parametrize(
    "kwargs",
    [
        {"leaf_m": 0.0},
        {"quality_threshold_deg": 400.0},
        {"quality_threshold_deg": 0.0},
        {"min_width_m": math.nan},
        {"finger_clearance_m": -0.001},
        {"table_z_m": math.inf},
        {"max_candidates": 0},
        {"num_approaches": 1.5},
        {"max_grasps": True},
    ],
)
def test_bad_detector_config_raises(kwargs: dict) -> None:
    with pytest.raises(ConfigError) as info:
        ReportDetectorConfig(**kwargs)
    assert next(iter(kwargs)) in str(info.value)
    assert isinstance(info.value, ViewgraspError) and isinstance(info.value, ValueError)


# --- Grasp --------------------------------------------------------------------------------


def test_grasp_round_trips_through_json(box5_grasps: list[Grasp]) -> None:
    g = box5_grasps[0]
    data = json.loads(json.dumps(g.to_dict()))
    assert np.allclose(quat_wxyz_to_matrix(data["quat_wxyz"]), g.T_world_grasp[:3, :3])
    np.testing.assert_allclose(data["position_world"], g.T_world_grasp[:3, 3])
    back = Grasp.from_dict(data)
    for name in ("contact_a_world", "contact_b_world", "normal_a_world", "T_world_grasp"):
        np.testing.assert_array_equal(getattr(back, name), getattr(g, name))
    assert (back.width_m, back.quality_deg, back.opening_m) == (
        g.width_m,
        g.quality_deg,
        g.opening_m,
    )
    with pytest.raises(ConfigError, match="width_m"):
        Grasp.from_dict({k: v for k, v in data.items() if k != "width_m"})


def test_grasp_hand_pose_and_validation(box5_grasps: list[Grasp]) -> None:
    g = box5_grasps[0]
    T, H = g.T_world_grasp, g.T_world_hand
    np.testing.assert_allclose(H[:3, :3], T[:3, :3])
    np.testing.assert_allclose(H[:3, 3], T[:3, 3] - 0.105 * T[:3, 2])
    with pytest.raises(ValueError):
        g.contact_a_world[0] = 1.0  # read-only copies
    data = g.to_dict()
    with pytest.raises(ConfigError, match="unit"):
        Grasp.from_dict({**data, "normal_a_world": [0.0, 0.0, 2.0]})
    with pytest.raises(ConfigError, match="rotation"):
        Grasp.from_dict({**data, "T_world_grasp": (2 * np.eye(4)).tolist()})
    with pytest.raises(ConfigError, match="width_m"):
        Grasp.from_dict({**data, "width_m": -0.01})


# --- normals ------------------------------------------------------------------------------


def test_normals_face_their_viewpoints(box5: FusedCloud) -> None:
    pts, vps = box5.points_world.copy(), box5.viewpoints_world.copy()
    normals = estimate_normals(pts, vps, radius_m=0.01, max_nn=20)
    np.testing.assert_array_equal(pts, box5.points_world)  # inputs untouched
    assert normals.shape == pts.shape
    np.testing.assert_allclose(np.linalg.norm(normals, axis=1), 1.0, atol=1e-9)
    assert np.all(np.einsum("ij,ij->i", normals, vps - pts) >= 0)
    # Away from the edges the normal is the face normal.
    top = (pts[:, 2] > 0.099) & (np.abs(pts[:, 0] - 0.3) < 0.015) & (np.abs(pts[:, 1]) < 0.015)
    np.testing.assert_allclose(normals[top], np.tile([0, 0, 1.0], (top.sum(), 1)), atol=1e-6)


def test_normals_reject_bad_input() -> None:
    pts = np.zeros((5, 3))
    with pytest.raises(PerceptionError):
        estimate_normals(pts, np.zeros((4, 3)), radius_m=0.01, max_nn=10)
    with pytest.raises(PerceptionError):
        estimate_normals(np.full((5, 3), np.nan), pts, radius_m=0.01, max_nn=10)
    with pytest.raises(ConfigError):
        estimate_normals(pts, pts, radius_m=0.0, max_nn=10)
    with pytest.raises(ConfigError):
        estimate_normals(pts, pts, radius_m=0.01, max_nn=2)
    assert estimate_normals(np.zeros((0, 3)), np.zeros((0, 3)), radius_m=0.01, max_nn=5).shape == (
        0,
        3,
    )
