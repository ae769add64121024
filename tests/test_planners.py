"""planners/: PCA of clouds, the PCA planner's 10-degree steps and fallbacks, the fixed path."""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
import numpy.typing as npt
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays

from viewgrasp import ConfigError, FixedPlanner, PcaPlanner, ViewSphere, make_planner
from viewgrasp.perception.fusion import FusedCloud
from viewgrasp.planners import PLANNERS, ExplorationState, PlannerDecision
from viewgrasp.planners.base import angular_distance_deg
from viewgrasp.planners.pca import principal_axes
from viewgrasp.robot import HOME_POSITION_WORLD

RADIUS = 0.5
STEP = 10.0
MIN_HEIGHT = ViewSphere().min_height_m


def unit(v: npt.ArrayLike) -> np.ndarray:
    a = np.asarray(v, dtype=np.float64)
    return a / np.linalg.norm(a)


def look_at_by_hand(eye: np.ndarray, target: np.ndarray) -> np.ndarray:
    """The seed's look-at, written out again so the planner tests don't trust geometry.look_at."""
    z = unit(target - eye)
    x = np.cross(z, [0.0, 1.0, 0.0])
    if np.linalg.norm(x) < 1e-6:
        x = np.cross(z, [1.0, 0.0, 0.0])
    x = unit(x)
    T = np.eye(4)
    T[:3, :3] = np.column_stack([x, np.cross(z, x), z])
    T[:3, 3] = eye
    return T


def make_state(
    points: np.ndarray, eye: np.ndarray, visited: Sequence[np.ndarray] = (), view_index: int = 1
) -> ExplorationState:
    # A 0.1 mm fusion grid keeps every point of these clouds (spaced >= 1 mm, or identical).
    fused = FusedCloud(leaf_m=1e-4).fuse(points, viewpoint_world=eye, view_id=0)
    return ExplorationState(
        fused,
        look_at_by_hand(eye, points.mean(axis=0)),
        np.array(visited).reshape(-1, 3),
        view_index,
    )


def assert_camera_on_sphere_looking_at(
    decision: PlannerDecision, center: np.ndarray, radius: float = RADIUS
) -> np.ndarray:
    assert decision.T_world_cam is not None, decision.reason
    T = decision.T_world_cam
    eye = T[:3, 3]
    assert np.linalg.norm(eye - center) == pytest.approx(radius, abs=1e-9)
    np.testing.assert_allclose(T[:3, 2], unit(center - eye), atol=1e-9)
    R = T[:3, :3]
    np.testing.assert_allclose(R.T @ R, np.eye(3), atol=1e-9)
    assert np.linalg.det(R) == pytest.approx(1.0, abs=1e-9)
    return eye


@pytest.fixture
def elongated(box_grid) -> np.ndarray:
    """Points filling a 0.2 x 0.05 x 0.01 m box centred at (0.3, 0, 0.1): minor axis z."""
    return box_grid((0.2, 0.05, 0.01), center=(0.3, 0.0, 0.1), step_m=0.005)


# --- principal axes ------------------------------------------------------------------------------


def test_principal_axes_of_an_elongated_box(elongated: np.ndarray) -> None:
    pca = principal_axes(elongated)
    np.testing.assert_allclose(pca.centroid_world, [0.3, 0.0, 0.1], atol=1e-12)
    np.testing.assert_allclose(np.abs(pca.minor_world), [0.0, 0.0, 1.0], atol=1e-9)
    np.testing.assert_allclose(np.abs(pca.axes_world[:, 1]), [0.0, 1.0, 0.0], atol=1e-9)
    np.testing.assert_allclose(np.abs(pca.axes_world[:, 2]), [1.0, 0.0, 0.0], atol=1e-9)
    assert np.all(np.diff(pca.variances_m2) > 0)
    # A uniform grid of n points over [-a, a] has variance a^2 (n + 1) / (3 (n - 1)).
    n, a = 41, 0.1
    assert pca.variances_m2[2] == pytest.approx(a**2 * (n + 1) / (3 * (n - 1)), rel=1e-9)


@settings(max_examples=200, deadline=None)
@given(
    points=arrays(
        np.float64,
        st.tuples(st.integers(1, 60), st.just(3)),
        elements=st.floats(-1.0, 1.0, allow_nan=False, allow_infinity=False),
    )
)
def test_principal_axes_are_orthonormal_and_sorted(points: np.ndarray) -> None:
    pca = principal_axes(points)
    V = pca.axes_world
    np.testing.assert_allclose(V.T @ V, np.eye(3), atol=1e-9)
    assert np.all(np.diff(pca.variances_m2) >= -1e-12)
    assert np.all(pca.variances_m2 >= -1e-12)
    # Each axis is an eigenvector of the covariance with its variance.
    c = points - points.mean(axis=0)
    cov = c.T @ c / len(points)
    np.testing.assert_allclose(cov @ V, V * pca.variances_m2, atol=1e-9)


def test_principal_axes_of_nothing_raises() -> None:
    with pytest.raises(ValueError):
        principal_axes(np.zeros((0, 3)))


# --- PCA planner ---------------------------------------------------------------------------------


def test_one_pca_step_moves_ten_degrees_on_the_sphere(elongated: np.ndarray) -> None:
    O = elongated.mean(axis=0)
    E0 = O + RADIUS * unit([-1.0, 0.5, 2.0])
    decision = PcaPlanner().next_view(make_state(elongated, E0))
    E1 = assert_camera_on_sphere_looking_at(decision, O)
    assert angular_distance_deg(E1, E0, O) == pytest.approx(STEP, abs=1e-9)
    assert decision.info["fallback"] == []
    assert "COMPUTE_PCA" in decision.stages_ms
    # The move stays in the plane of v and the minor axis z (it turns v toward +-z).
    normal = np.cross(E0 - O, [0.0, 0.0, 1.0])
    assert (E1 - O) @ normal == pytest.approx(0.0, abs=1e-12)


def test_first_pca_step_turns_toward_the_minor_axis_pointing_away_from_the_camera(
    elongated: np.ndarray,
) -> None:
    # Documented sign rule: the first m satisfies m . v <= 0, so from above the camera goes down.
    O = elongated.mean(axis=0)
    E0 = O + RADIUS * unit([-1.0, 0.5, 2.0])
    decision = PcaPlanner().next_view(make_state(elongated, E0))
    m = np.array(decision.info["minor_axis_world"])
    np.testing.assert_allclose(m, [0.0, 0.0, -1.0], atol=1e-9)
    assert decision.T_world_cam is not None
    assert decision.T_world_cam[2, 3] < E0[2]


def test_pca_step_from_off_the_sphere_lands_on_it(elongated: np.ndarray) -> None:
    O = elongated.mean(axis=0)
    E0 = np.array(HOME_POSITION_WORLD)
    decision = PcaPlanner().next_view(make_state(elongated, E0))
    E1 = assert_camera_on_sphere_looking_at(decision, O)
    assert angular_distance_deg(E1, E0, O) == pytest.approx(STEP, abs=1e-9)


def test_consecutive_pca_steps_keep_their_direction(elongated: np.ndarray) -> None:
    O = elongated.mean(axis=0)
    E0 = O + RADIUS * unit([-1.0, 0.5, 2.0])
    planner = PcaPlanner()
    E1 = assert_camera_on_sphere_looking_at(planner.next_view(make_state(elongated, E0)), O)
    d2 = planner.next_view(make_state(elongated, E1, visited=[E0], view_index=2))
    E2 = assert_camera_on_sphere_looking_at(d2, O)
    assert d2.info["fallback"] == []
    assert angular_distance_deg(E1, E0, O) == pytest.approx(STEP, abs=1e-9)
    assert angular_distance_deg(E2, E1, O) == pytest.approx(STEP, abs=1e-9)
    assert angular_distance_deg(E2, E0, O) == pytest.approx(2 * STEP, abs=1e-7)


def test_camera_on_the_minor_axis_uses_the_middle_axis(elongated: np.ndarray) -> None:
    # Straight above the plate-like box: v = +z = +-m, so the move turns toward +-y (middle axis).
    O = elongated.mean(axis=0)
    E0 = O + np.array([0.0, 0.0, RADIUS])
    decision = PcaPlanner().next_view(make_state(elongated, E0))
    E1 = assert_camera_on_sphere_looking_at(decision, O)
    assert "v_parallel_m" in decision.info["fallback"]
    np.testing.assert_allclose(np.abs(decision.info["minor_axis_world"]), [0, 1, 0], atol=1e-9)
    assert angular_distance_deg(E1, E0, O) == pytest.approx(STEP, abs=1e-9)
    assert E1[0] == pytest.approx(O[0], abs=1e-12)  # moved in the y-z plane through O
    assert abs(E1[1] - O[1]) == pytest.approx(RADIUS * np.sin(np.radians(STEP)), abs=1e-12)


def test_steps_keep_their_direction_after_the_parallel_fallback(elongated: np.ndarray) -> None:
    # The same box, exact and with 10 um jitter under five seeds: every run must continue.
    clouds = [elongated] + [
        elongated + np.random.default_rng(seed).normal(0.0, 1e-5, elongated.shape)
        for seed in range(5)
    ]
    angles = []
    for points in clouds:
        O = points.mean(axis=0)
        E0 = O + np.array([0.0, 0.0, RADIUS])
        planner = PcaPlanner()
        E1 = assert_camera_on_sphere_looking_at(planner.next_view(make_state(points, E0)), O)
        d2 = planner.next_view(make_state(points, E1, visited=[E0], view_index=2))
        angles.append(angular_distance_deg(assert_camera_on_sphere_looking_at(d2, O), E0, O))
    np.testing.assert_allclose(angles, 2 * STEP, atol=1e-6)


@pytest.mark.parametrize(
    "points",
    [
        np.array([[0.3, 0.0, 0.05], [0.31, 0.0, 0.05], [0.3, 0.01, 0.06]]),  # 3 points
        np.column_stack([np.linspace(0.25, 0.35, 20), np.zeros(20), np.full(20, 0.05)]),  # a line
        np.tile([0.3, 0.0, 0.05], (12, 1)),  # one point seen 12 times
    ],
    ids=["three_points", "collinear", "one_point"],
)
def test_degenerate_cloud_walks_around_the_object(points: np.ndarray) -> None:
    O = points.mean(axis=0)
    E0 = O + RADIUS * unit([np.cos(np.pi / 4), 0.0, np.sin(np.pi / 4)])
    decision = PcaPlanner().next_view(make_state(points, E0))
    E1 = assert_camera_on_sphere_looking_at(decision, O)
    assert "degenerate_cloud" in decision.info["fallback"]
    # A turn of 10 deg about the vertical through O, keeping the height, toward +y.
    azimuth = np.degrees(np.arctan2(E1[1] - O[1], E1[0] - O[0]))
    assert azimuth == pytest.approx(STEP, abs=1e-9)
    assert E1[2] == pytest.approx(E0[2], abs=1e-12)


def test_degenerate_cloud_step_keeps_the_height() -> None:
    points = np.array([[0.3, 0.0, 0.05], [0.31, 0.0, 0.05], [0.3, 0.01, 0.06]])
    O = points.mean(axis=0)
    E0 = O + RADIUS * unit([1.0, 0.0, 1.0])
    decision = PcaPlanner().next_view(make_state(points, E0))
    assert decision.T_world_cam is not None
    assert decision.T_world_cam[2, 3] == pytest.approx(E0[2], abs=1e-9)


def test_step_below_min_height_is_lifted(box_grid) -> None:
    # A flat plate (minor axis z) seen from 10.4 deg elevation: the step goes down to 0.37 deg,
    # below the 0.10 m floor, and is lifted along its meridian to z = 0.10 exactly.
    points = box_grid((0.2, 0.2, 0.004), center=(0.3, 0.0, 0.05), step_m=0.01)
    O = points.mean(axis=0)
    elevation = np.arcsin((0.14 - O[2]) / RADIUS)
    E0 = O + RADIUS * np.array([np.cos(elevation), 0.0, np.sin(elevation)])
    decision = PcaPlanner().next_view(make_state(points, E0))
    E1 = assert_camera_on_sphere_looking_at(decision, O)
    assert "lifted_above_min_height" in decision.info["fallback"]
    assert E1[2] == pytest.approx(MIN_HEIGHT, abs=1e-12)
    assert E1[1] == pytest.approx(O[1], abs=1e-12)  # same azimuth
    assert E1[0] > O[0]


def test_blocked_downward_step_goes_sideways(box_grid) -> None:
    # Already at the floor: lifting the step brings it back to the camera, so step sideways.
    points = box_grid((0.2, 0.2, 0.004), center=(0.3, 0.0, 0.05), step_m=0.01)
    O = points.mean(axis=0)
    elevation = np.arcsin((MIN_HEIGHT - O[2]) / RADIUS)
    E0 = O + RADIUS * np.array([np.cos(elevation), 0.0, np.sin(elevation)])
    decision = PcaPlanner().next_view(make_state(points, E0))
    E1 = assert_camera_on_sphere_looking_at(decision, O)
    assert "turn_about_vertical" in decision.info["fallback"]
    assert E1[2] >= MIN_HEIGHT - 1e-12
    assert angular_distance_deg(E1, E0, O) > PcaPlanner().revisit_deg


def test_pca_planner_gives_up_when_every_next_view_was_visited(elongated: np.ndarray) -> None:
    O = elongated.mean(axis=0)
    E0 = O + RADIUS * unit([-1.0, 0.5, 2.0])
    Q = O + RADIUS * unit([-1.0, 0.3, 2.0])  # the camera before E0: it sets the course
    target = PcaPlanner().next_view(make_state(elongated, E0, visited=[Q])).T_world_cam
    assert target is not None
    sideways = PcaPlanner().next_view(make_state(elongated, E0, visited=[target[:3, 3], Q]))
    assert "turn_about_vertical" in sideways.info["fallback"]
    assert sideways.T_world_cam is not None
    visited = [target[:3, 3], sideways.T_world_cam[:3, 3], Q]
    decision = PcaPlanner().next_view(make_state(elongated, E0, visited=visited))
    assert decision.T_world_cam is None
    assert "visited" in decision.reason


def test_pca_planner_with_no_points_gives_up() -> None:
    state = ExplorationState(
        FusedCloud(),
        look_at_by_hand(np.array(HOME_POSITION_WORLD), np.array([0.3, 0, 0])),
        np.zeros((0, 3)),
        1,
    )
    decision = PcaPlanner().next_view(state)
    assert decision.T_world_cam is None
    assert decision.reason


def test_pca_planner_rejects_bad_options() -> None:
    with pytest.raises(ConfigError, match="min_points"):
        PcaPlanner(min_points=2)
    with pytest.raises(ConfigError, match="revisit_deg"):
        PcaPlanner(revisit_deg=10.0)


# --- fixed planner -------------------------------------------------------------------------------


def run_fixed(points: np.ndarray, start: np.ndarray) -> tuple[list[np.ndarray], PlannerDecision]:
    planner = FixedPlanner()
    O = points.mean(axis=0)
    eyes: list[np.ndarray] = []
    eye = start
    for _ in range(4):
        decision = planner.next_view(make_state(points, eye, visited=eyes))
        eye = assert_camera_on_sphere_looking_at(decision, O)
        eyes.append(eye)
    return eyes, planner.next_view(make_state(points, eye, visited=eyes))


def test_fixed_planner_visits_the_four_prism_corner_views(box_grid) -> None:
    # A 8 x 8 x 10 cm box: the views point from the base centre to the top corners,
    # direction (+-0.04, +-0.04, 0.10), placed on the sphere about the centroid.
    points = box_grid((0.08, 0.08, 0.10), center=(0.3, 0.0, 0.05), step_m=0.01)
    O = points.mean(axis=0)
    eyes, last = run_fixed(points, start=np.array([0.14, 0.05, 0.94]))
    expected = [
        O + RADIUS * unit([sx * 0.04, sy * 0.04, 0.10])
        for sx, sy in [(-1, 1), (-1, -1), (1, -1), (1, 1)]
    ]  # nearest the start, then counter-clockwise
    np.testing.assert_allclose(np.array(eyes), np.array(expected), atol=1e-9)
    assert all(e[2] >= MIN_HEIGHT for e in eyes)
    assert last.T_world_cam is None
    assert last.reason


def test_fixed_planner_lifts_views_of_a_flat_object(box_grid) -> None:
    points = box_grid((0.2, 0.2, 0.01), center=(0.3, 0.0, 0.005), step_m=0.01)
    O = points.mean(axis=0)
    eyes, last = run_fixed(points, start=np.array(HOME_POSITION_WORLD))
    for eye in eyes:
        assert eye[2] == pytest.approx(MIN_HEIGHT, abs=1e-12)
    azimuths = sorted(np.degrees(np.arctan2(e[1] - O[1], e[0] - O[0])) % 360 for e in eyes)
    np.testing.assert_allclose(azimuths, [45.0, 135.0, 225.0, 315.0], atol=1e-9)
    assert last.T_world_cam is None


def test_fixed_planner_with_no_points_gives_up() -> None:
    state = ExplorationState(
        FusedCloud(),
        look_at_by_hand(np.array(HOME_POSITION_WORLD), np.array([0.3, 0, 0])),
        np.zeros((0, 3)),
        1,
    )
    assert FixedPlanner().next_view(state).T_world_cam is None


# --- random ----------------------------------------------------------------------------------


def _random_walk(points: np.ndarray, seed: int, views: int = 9) -> list[np.ndarray]:
    """The camera positions a RandomPlanner picks over ``views`` decisions from the home view."""
    from viewgrasp.planners import RandomPlanner

    planner = RandomPlanner(seed=seed)
    eye = np.asarray(HOME_POSITION_WORLD, dtype=float)
    visited = [eye]
    for k in range(1, views + 1):
        decision = planner.next_view(make_state(points, eye, visited, view_index=k))
        eye = assert_camera_on_sphere_looking_at(decision, points.mean(axis=0))
        visited.append(eye)
    return visited


def test_random_repeats_for_a_seed_and_differs_between_seeds(elongated: np.ndarray) -> None:
    first, again = _random_walk(elongated, seed=3), _random_walk(elongated, seed=3)
    np.testing.assert_array_equal(np.array(first), np.array(again))
    other = _random_walk(elongated, seed=4)
    assert not np.allclose(np.array(first[1:]), np.array(other[1:]))


@pytest.mark.parametrize("seed", range(5))
def test_random_keeps_the_minimum_height_and_never_revisits(
    elongated: np.ndarray, seed: int
) -> None:
    walk = _random_walk(elongated, seed=seed)
    center = elongated.mean(axis=0)
    assert all(eye[2] >= MIN_HEIGHT - 1e-9 for eye in walk[1:])
    for i in range(1, len(walk)):
        for j in range(i):
            assert angular_distance_deg(walk[i], walk[j], center) >= 20.0 - 1e-9


def test_random_draws_cover_the_upper_sphere_uniformly() -> None:
    from viewgrasp.planners.random_view import sample_upper_sphere

    sphere, center = ViewSphere(min_height_m=0.1), np.array([0.3, 0.0, 0.1])
    pts = sample_upper_sphere(np.random.default_rng(0), sphere, center, 20_000)
    assert pts[:, 2].min() >= 0.1 - 1e-12  # the cap starts at the minimum height (z = 0.1)
    np.testing.assert_allclose(np.linalg.norm(pts - center, axis=1), sphere.radius_m)
    # Uniform by area: the height above the centre is uniform on [0, r] (Archimedes), and the
    # azimuth uniform; quartiles within 2 %.
    heights = (pts[:, 2] - center[2]) / sphere.radius_m
    quartiles = [0.25, 0.5, 0.75]
    np.testing.assert_allclose(np.quantile(heights, quartiles), quartiles, atol=0.02)
    azimuth = np.arctan2(pts[:, 1] - center[1], pts[:, 0] - center[0])
    expected = [-np.pi / 2, 0.0, np.pi / 2]
    np.testing.assert_allclose(np.quantile(azimuth, quartiles), expected, atol=0.13)


def test_random_gives_up_when_no_view_is_far_enough(elongated: np.ndarray) -> None:
    from viewgrasp.planners import RandomPlanner

    planner = RandomPlanner(min_separation_deg=179.0, max_draws=50)
    eye = np.asarray(HOME_POSITION_WORLD, dtype=float)
    decision = planner.next_view(make_state(elongated, eye, [eye]))
    assert decision.T_world_cam is None and "179 deg" in decision.reason
    with pytest.raises(ConfigError, match="min_separation_deg"):
        RandomPlanner(min_separation_deg=180.0)
    with pytest.raises(ConfigError, match="max_draws"):
        RandomPlanner(max_draws=0)


# --- info_gain -------------------------------------------------------------------------------


def _box_map_cube() -> tuple[np.ndarray, float, int, np.ndarray]:
    """The test maps' cube: origin, voxel edge, voxels per edge, (3, R^3) voxel centres."""
    res, side = 64, 0.4
    origin = np.array([0.1, -0.2, 0.0])
    voxel = side / res
    centers = origin + (np.indices((res, res, res)).reshape(3, -1).T + 0.5) * voxel
    return origin, voxel, res, centers.T


def _box_seen_from_plus_x() -> tuple[np.ndarray, object]:
    """A 6 x 6 x 10 cm box at (0.3, 0) on the table, seen only from +x: the points of its +x
    face, and a map in which the space in front of that face is free, a 2 cm band behind it is
    seen surface (negative distance), and everything else is unknown."""
    from viewgrasp.perception.volume import VoxelGrid

    origin, voxel, res, (x, y, z) = _box_map_cube()
    sdf = np.full(len(x), np.nan, dtype=np.float32)
    face = (np.abs(y) <= 0.03) & (z <= 0.10)
    sdf[x > 0.33] = np.minimum(x[x > 0.33] - 0.33, 0.02)
    band = face & (x <= 0.33) & (x > 0.31)
    sdf[band] = x[band] - 0.33
    grid = VoxelGrid(origin, voxel, sdf.reshape(res, res, res))
    ys, zs = np.meshgrid(np.arange(-0.03, 0.0301, 0.005), np.arange(0.0, 0.1001, 0.005))
    points = np.column_stack([np.full(ys.size, 0.33), ys.ravel(), zs.ravel()])
    return points, grid


@pytest.mark.parametrize("cost_weight", [0.0, 1.0])
def test_info_gain_turns_toward_the_unseen_side_of_a_box(cost_weight: float) -> None:
    import dataclasses

    from viewgrasp.planners import InfoGainPlanner

    points, grid = _box_seen_from_plus_x()
    eye = np.array([0.3 + 0.5, 0.0, 0.1])  # the camera that saw the +x face
    state = dataclasses.replace(make_state(points, eye, [eye]), volume=grid)
    planner = InfoGainPlanner(cost_weight=cost_weight)
    decision = planner.next_view(state)
    assert decision.T_world_cam is not None, decision.reason
    target = decision.T_world_cam[:3, 3]
    gains = decision.info["gains"]  # ring by ring (15, then 30 deg from vertical), azimuth 0-315
    assert len(gains) == 16 and max(gains) > 0
    # Rays reach the band behind the seen face through unknown space from the other sides:
    # in each ring the view over the seen face (azimuth 0) gains least, every view from the
    # -x half (azimuth 135-225) more.
    for ring in (gains[:8], gains[8:]):
        assert ring[0] == min(ring)
        assert min(ring[3:6]) > ring[0]
    # The chosen view is at least 90 deg of azimuth away from the camera that saw the face.
    center = (points.min(axis=0) + points.max(axis=0)) / 2.0
    azimuth = np.degrees(np.arctan2(target[1] - center[1], target[0] - center[0]))
    assert abs(azimuth) >= 90.0 - 1e-6, (azimuth, gains)
    assert target[2] >= MIN_HEIGHT


def test_occlusion_aware_gain_turns_toward_the_unseen_side_of_a_box() -> None:
    """The box of the test above seen from +x and from above, the space around it carved: only
    its inside is unknown. Over the seen faces rays stop at them (occupied); from -x they reach
    the unknown inside through free space. (With the travel cost, cost_weight 1, the nearest
    view wins here: the gains differ by less than the travels.)"""
    import dataclasses

    from viewgrasp.perception.volume import VoxelGrid
    from viewgrasp.planners import InfoGainPlanner

    origin, voxel, res, (x, y, z) = _box_map_cube()
    sdf = np.full(len(x), 0.02, dtype=np.float32)  # seen and free
    inside = (np.abs(y) <= 0.03) & (z <= 0.10) & (x >= 0.27) & (x <= 0.33)
    sdf[inside] = np.nan
    for band, distance in ((inside & (x > 0.31), x - 0.33), (inside & (z > 0.08), z - 0.10)):
        sdf[band] = np.fmin(sdf[band], distance[band])  # fmin: a NaN (unseen) takes the band's
    grid = VoxelGrid(origin, voxel, sdf.reshape(res, res, res))
    ys, zs = np.meshgrid(np.arange(-0.03, 0.0301, 0.005), np.arange(0.0, 0.1001, 0.005))
    face = np.column_stack([np.full(ys.size, 0.33), ys.ravel(), zs.ravel()])
    xs, ys = np.meshgrid(np.arange(0.27, 0.3301, 0.005), np.arange(-0.03, 0.0301, 0.005))
    top = np.column_stack([xs.ravel(), ys.ravel(), np.full(xs.size, 0.10)])
    points = np.vstack([face, top])
    eye = np.array([0.3 + 0.5, 0.0, 0.1])
    state = dataclasses.replace(make_state(points, eye, [eye]), volume=grid)
    decision = InfoGainPlanner(cost_weight=0.0, gain="occlusion_aware").next_view(state)
    assert decision.T_world_cam is not None, decision.reason
    assert decision.info["gain_kind"] == "occlusion_aware"
    gains = decision.info["gains"]  # ring by ring, azimuth 0-315
    for ring in (gains[:8], gains[8:]):
        assert ring[4] > ring[0]  # from -x more than over the seen face
    center = (points.min(axis=0) + points.max(axis=0)) / 2.0
    target = decision.T_world_cam[:3, 3]
    azimuth = np.degrees(np.arctan2(target[1] - center[1], target[0] - center[0]))
    assert abs(azimuth) >= 90.0 - 1e-6, (azimuth, gains)


def test_info_gain_never_revisits_and_gives_up_when_all_candidates_are_taken() -> None:
    import dataclasses

    from viewgrasp.planners import InfoGainPlanner

    points, grid = _box_seen_from_plus_x()
    planner = InfoGainPlanner()
    center = (points.min(axis=0) + points.max(axis=0)) / 2.0
    eye = np.array([0.8, 0.0, 0.1])
    visited = [eye]
    for _ in range(16):
        state = dataclasses.replace(make_state(points, eye, visited), volume=grid)
        decision = planner.next_view(state)
        assert decision.T_world_cam is not None, decision.reason
        eye = decision.T_world_cam[:3, 3]
        assert all(angular_distance_deg(eye, v, center) > 10.0 for v in visited[1:])
        visited.append(eye)
    state = dataclasses.replace(make_state(points, eye, visited), volume=grid)
    assert planner.next_view(state).reason == "every candidate view was taken or is too low"
    assert InfoGainPlanner().next_view(make_state(points, eye, visited)).reason == (
        "no map to plan from"
    )
    with pytest.raises(ConfigError, match="cost_weight"):
        InfoGainPlanner(cost_weight=-1.0)
    with pytest.raises(ConfigError, match="unknown gain 'entropy'; valid: rear_side"):
        InfoGainPlanner(gain="entropy")
    with pytest.raises(ConfigError, match="p_free and p_occupied"):
        InfoGainPlanner(gain="occlusion_aware", p_free=0.6)


def test_occlusion_aware_gain_is_what_the_rays_can_reach() -> None:
    """An unknown box seen through free space gives bits; an occupied slab between the camera
    and the box, at least two samples thick along every ray, leaves at most
    ((1 - 0.97) / (1 - 0.03))^2 of them; the box seen and free gives fewer; seen through
    unknown space (1/2 a sample) it gives almost nothing."""
    from viewgrasp.geometry import look_at
    from viewgrasp.perception.volume import VoxelGrid
    from viewgrasp.planners.info_gain import occlusion_aware_gain
    from viewgrasp.sensor import CameraIntrinsics

    origin, voxel, res, (x, y, z) = _box_map_cube()
    box_lo, box_hi = np.array([0.25, -0.05, 0.0]), np.array([0.35, 0.05, 0.10])
    T = look_at(np.array([0.3, 0.0, 0.6]), (box_lo + box_hi) / 2.0)

    def gain(sdf: np.ndarray) -> float:
        grid = VoxelGrid(origin, voxel, sdf.reshape(res, res, res).astype(np.float32))
        return occlusion_aware_gain(grid, T, CameraIntrinsics(), box_lo, box_hi)

    centres = np.column_stack([x, y, z])
    in_box = np.all((centres >= box_lo) & (centres <= box_hi), axis=1)
    free = np.full(len(x), 0.02)  # seen and free
    unknown_box = np.where(in_box, np.nan, free)
    g = gain(unknown_box)
    assert g > 0.0
    slab = unknown_box.copy()
    slab[(z > 0.15) & (z < 0.15 + 4 * voxel)] = -0.001  # seen occupied, above the box
    assert 0.0 < gain(slab) <= (0.03 / 0.97) ** 2 * g
    assert 0.0 < gain(free) < g
    assert gain(np.full(len(x), np.nan)) < 1e-3 * g



# --- heuristic3d ------------------------------------------------------------------------------


def test_heuristic3d_takes_the_20_degree_compass_move_that_sees_most_finger_space() -> None:
    import dataclasses

    from viewgrasp.planners import Heuristic3DPlanner
    from viewgrasp.planners.heuristic3d import COMPASS

    points, grid = _box_seen_from_plus_x()
    eye = np.array([0.3 + 0.5 * np.cos(np.radians(30)), 0.0, 0.06 + 0.5 * np.sin(np.radians(30))])
    center = points.mean(axis=0)
    state = dataclasses.replace(make_state(points, eye, [eye]), volume=grid)
    planner = Heuristic3DPlanner()
    decision = planner.next_view(state)
    assert decision.T_world_cam is not None, decision.reason
    assert decision.info["useful_voxels"] > 0
    scores = decision.info["scores"]
    assert len(scores) == len(COMPASS) == 8 and max(scores) > 0
    target = assert_camera_on_sphere_looking_at(decision, center)
    moved = angular_distance_deg(target, eye, center)
    if 0 in decision.info["move"]:  # along a meridian or a parallel: 20 deg
        assert moved == pytest.approx(20.0, abs=0.5)
    else:  # a diagonal: 20 deg of polar angle and 20 deg of azimuth
        assert 20.0 < moved < 29.0
    assert target[2] >= MIN_HEIGHT
    # Every move is one of the eight compass moves of the current view.
    moves = planner.moves(eye, center)
    assert min(np.linalg.norm(moves - target, axis=1)) < 1e-9
    assert scores[COMPASS.index(tuple(decision.info["move"]))] == max(scores)


def test_heuristic3d_finger_space_and_visibility_are_the_per_sample_definitions() -> None:
    # useful_unknown and visible_count, vectorised, against their definitions evaluated one
    # sample at a time in Python floats (the same operations in the same order, so the same
    # voxels bit for bit): a sample ((p + a n) + b u) + c v of each finger box; a target seen
    # when no voxel sampled along the segment before it is occupied or unknown.
    import math

    from viewgrasp.perception.volume import OCCUPIED, UNKNOWN
    from viewgrasp.planners.heuristic3d import padded_blocking, useful_unknown, visible_count

    points, grid = _box_seen_from_plus_x()
    rng = np.random.default_rng(2)
    pick = rng.choice(len(points), 12, replace=False)
    pts = points[pick] + rng.normal(0.0, 0.002, (12, 3))
    nrm = np.array([1.0, 0.0, 0.0]) + rng.normal(0.0, 0.2, (12, 3))
    nrm /= np.linalg.norm(nrm, axis=1, keepdims=True)
    box = (0.16, 0.03, 0.03)
    got = useful_unknown(grid, pts, nrm, box, min_z_m=0.01)
    step = grid.voxel_m

    def offsets(size: float) -> list[float]:
        k = max(1, math.floor(size / 2.0 / step))
        return [float(i) * step for i in range(-k, k + 1)]

    def voxel(sample: list[float]) -> tuple[int, ...] | None:
        ijk = tuple(math.floor((sample[d] - grid.origin_world[d]) / step) for d in range(3))
        return ijk if all(0 <= i < grid.resolution for i in ijk) else None

    marked: set[tuple[int, ...]] = set()
    for p, n in zip(pts.tolist(), nrm.tolist(), strict=True):
        helper = [1.0, 0.0, 0.0] if abs(n[0]) < 0.9 else [0.0, 1.0, 0.0]
        u = np.cross(n, helper)
        u = (u / np.linalg.norm(u)).tolist()
        w = np.cross(n, u).tolist()
        for a in offsets(box[0]):
            for b in offsets(box[1]):
                for c in offsets(box[2]):
                    sample = [((p[d] + a * n[d]) + b * u[d]) + c * w[d] for d in range(3)]
                    if (ijk := voxel(sample)) is not None:
                        marked.add(ijk)
    want = sorted(i for i in marked if grid.states[i] == UNKNOWN)
    centres = grid.origin_world + (np.array(want) + 0.5) * step
    centres = centres[centres[:, 2] >= 0.01]
    assert len(got) > 50 and got.tobytes() == centres.tobytes()

    eye = np.array([0.75, 0.1, 0.3])
    targets = got[:: max(1, len(got) // 40)]
    blocking = padded_blocking(grid)
    count = visible_count(grid, eye, targets, blocking)
    assert count == visible_count(grid, eye, targets)  # the blocking grid is only a cache
    length = np.linalg.norm(targets - eye, axis=1)
    dirs = (targets - eye) / length[:, None]
    # The march starts where the first segment enters the cube.
    lo, hi = grid.origin_world, grid.origin_world + grid.resolution * step
    with np.errstate(divide="ignore", invalid="ignore"):
        t1, t2 = (lo - eye) / dirs, (hi - eye) / dirs
    start = max(float(np.nan_to_num(np.minimum(t1, t2), nan=-np.inf).max(axis=1).min()), 0.0)
    seen = 0
    for d, ell in zip(dirs.tolist(), length.tolist(), strict=True):
        j, blocked = 0, False
        while (s_m := start + j * step) < ell - 1.5 * step:
            ijk = voxel([eye[k] + d[k] * s_m for k in range(3)])
            blocked |= ijk is not None and grid.states[ijk] in (OCCUPIED, UNKNOWN)
            j += 1
        seen += not blocked
    assert 0 < count < len(targets) and count == seen


# --- grasp_driven ---------------------------------------------------------------------------


def _box_seen_from_plus_x_and_above():  # type: ignore[no-untyped-def]
    """The map of ``_box_seen_from_plus_x``'s box once its top (z = 0.10) was seen too: free
    above it and in front of the +x face, a 2 cm band behind both, unknown elsewhere."""
    from viewgrasp.perception.volume import VoxelGrid

    origin, voxel, res, (x, y, z) = _box_map_cube()
    sdf = np.full(len(x), np.nan, dtype=np.float32)
    free = (x > 0.33) | (z > 0.10)
    sdf[free] = 0.02
    box = (np.abs(y) <= 0.03) & (x <= 0.33) & (x > 0.27) & (z <= 0.10)
    front, top = box & (x > 0.31), box & (z > 0.08)
    sdf[front] = x[front] - 0.33
    sdf[top] = z[top] - 0.10
    return VoxelGrid(origin, voxel, sdf.reshape(res, res, res))


def test_grasp_driven_looks_at_the_unknown_space_its_candidates_need() -> None:
    import dataclasses

    from viewgrasp.planners import GraspDrivenPlanner

    points, _ = _box_seen_from_plus_x()
    grid = _box_seen_from_plus_x_and_above()
    eye = np.array([0.8, 0.0, 0.1])  # the camera that saw the +x face
    # Where the far finger of a grasp closing along x would go: behind the box, unknown.
    ys, zs = np.meshgrid(np.arange(-0.02, 0.021, 0.01), np.arange(0.03, 0.071, 0.01))
    far = np.column_stack([np.full(ys.size, 0.26), ys.ravel(), zs.ravel()])
    state = dataclasses.replace(make_state(points, eye, [eye]), volume=grid, uncertain_world=far)
    decision = GraspDrivenPlanner().next_view(state)
    assert decision.T_world_cam is not None, decision.reason
    assert decision.info["gain_kind"] == "grasp"
    assert decision.info["uncertain_voxels"] == len(far)
    gains = decision.info["gains"]
    # From over the seen faces (azimuth 0) every ray passes behind the seen top: nothing.
    # From the -x half (azimuth 135-225) the rays come through unknown space: all of them.
    for ring in (gains[:8], gains[8:]):
        assert ring[0] == 0
        assert min(ring[3:6]) == len(far)
    target = decision.T_world_cam[:3, 3]
    center = (points.min(axis=0) + points.max(axis=0)) / 2.0
    azimuth = np.degrees(np.arctan2(target[1] - center[1], target[0] - center[0]))
    assert abs(azimuth) >= 90.0 - 1e-6 and target[2] >= MIN_HEIGHT


def test_grasp_driven_marches_all_views_at_once_as_it_would_one_by_one() -> None:
    # visible_from_each stacks the views' rays into one march: each view's row must be what
    # that view alone gives (rows of different views with different counts in the image).
    from viewgrasp.geometry import look_at
    from viewgrasp.planners.grasp_driven import visible_from_each
    from viewgrasp.planners.info_gain import InfoGainPlanner

    points, _ = _box_seen_from_plus_x()
    grid = _box_seen_from_plus_x_and_above()
    rng = np.random.default_rng(4)
    targets = np.array([0.3, 0.0, 0.05]) + rng.uniform(-0.08, 0.08, (60, 3))
    planner = InfoGainPlanner()
    center = (points.min(axis=0) + points.max(axis=0)) / 2.0
    poses = [look_at(v, center) for v in planner.candidates(center)]
    away = center + np.array([0.5, 0.0, 0.0])
    poses.append(look_at(away, away + np.array([1.0, 0.0, 0.0])))  # looks away: sees nothing
    both = visible_from_each(grid, poses, planner.intrinsics, targets)
    alone = np.array([visible_from_each(grid, [T], planner.intrinsics, targets)[0] for T in poses])
    assert both.shape == (len(poses), len(targets)) and (both == alone).all()
    counts = both.sum(axis=1)
    assert counts[-1] == 0 and len(set(counts.tolist())) > 3  # views see different targets


def test_grasp_driven_falls_back_to_the_rear_side_gain() -> None:
    import dataclasses

    from viewgrasp.planners import GraspDrivenPlanner, InfoGainPlanner

    points, grid = _box_seen_from_plus_x()
    eye = np.array([0.8, 0.0, 0.1])
    state = dataclasses.replace(make_state(points, eye, [eye]), volume=grid)
    ours = GraspDrivenPlanner().next_view(state)
    theirs = InfoGainPlanner().next_view(state)
    assert ours.info["gain_kind"] == "rear_side"
    assert ours.info["gains"] == theirs.info["gains"]
    assert ours.T_world_cam is not None and theirs.T_world_cam is not None
    np.testing.assert_allclose(ours.T_world_cam, theirs.T_world_cam)
    # Uncertain space no view can reach (inside the seen band) also falls back.
    hidden = dataclasses.replace(state, uncertain_world=np.array([[0.325, 0.0, 0.05]]))
    assert GraspDrivenPlanner().next_view(hidden).info["gain_kind"] == "rear_side"


# --- pca_across ------------------------------------------------------------------------------


def test_pca_across_looks_from_both_ends_of_the_narrow_axis_then_gives_up() -> None:
    from viewgrasp.planners import PcaAcrossPlanner

    # A 12 x 4 cm footprint along x, seen from above, a little to +y: the narrow axis is y.
    xs, ys = np.meshgrid(np.arange(-0.06, 0.0601, 0.005), np.arange(-0.02, 0.0201, 0.005))
    points = np.column_stack([0.4 + xs.ravel(), ys.ravel(), np.full(xs.size, 0.05)])
    center = points.mean(axis=0)
    eye = center + np.array([0.0, 0.05, 0.5])
    planner, visited, seen = PcaAcrossPlanner(), [eye], []
    for _ in range(4):
        decision = planner.next_view(make_state(points, eye, visited))
        assert decision.T_world_cam is not None, decision.reason
        assert_camera_on_sphere_looking_at(decision, center)
        eye = decision.T_world_cam[:3, 3]
        assert eye[2] >= MIN_HEIGHT
        assert all(angular_distance_deg(eye, v, center) > 20.0 for v in visited)
        seen.append(decision.info["choice"])
        visited.append(eye)
        if len(seen) == 1:  # the far end of the narrow axis: -y, 50 deg from the vertical
            assert eye[1] - center[1] < -0.3 and abs(eye[0] - center[0]) < 1e-6
            assert angular_distance_deg(eye, center + np.array([0, 0, 1.0]), center) == (
                pytest.approx(50.0)
            )
    # Then the other end of the narrow axis (+y), then both ends of the long one (x).
    assert seen[:2] == ["minor, far end", "minor, far end"]
    offsets = [v - center for v in visited[1:]]
    assert offsets[1][1] > 0.3 and abs(offsets[1][0]) < 1e-6
    assert sorted(np.sign([offsets[2][0], offsets[3][0]])) == [-1.0, 1.0]
    assert all(abs(o[1]) < 1e-6 for o in offsets[2:])
    last = planner.next_view(make_state(points, eye, visited))
    assert last.T_world_cam is None and "both ends" in last.reason
    with pytest.raises(ConfigError, match="polar_deg"):
        PcaAcrossPlanner(polar_deg=95.0)


# --- registry and view sphere --------------------------------------------------------------------


def test_a_chain_takes_the_first_planners_views_then_the_seconds_for_good() -> None:
    # A first planner that gives up at its third decision (and would go on after, if asked):
    # the chain switches there, records where, and never asks the first planner again.
    from viewgrasp.planners import (
        ChainedPlanner,
        GraspDrivenPlanner,
        PcaAcrossPlanner,
        PlannerDecision,
        RandomPlanner,
    )

    class Counting:
        def __init__(self, name: str, give_up_at: int | None) -> None:
            self.name, self.give_up_at, self.asked = name, give_up_at, 0

        def next_view(self, state):  # type: ignore[no-untyped-def]
            self.asked += 1
            if self.asked == self.give_up_at:
                return PlannerDecision(None, "nothing left")
            return PlannerDecision(np.eye(4), info={"n": self.asked})

    first, then = Counting("a", 3), Counting("b", None)
    chain = ChainedPlanner(first, then, "a_then_b")
    points, _ = _box_seen_from_plus_x()
    decided = []
    for view in range(1, 7):
        decision = chain.next_view(make_state(points, np.array([0.8, 0.0, 0.3]), (), view))
        assert decision.T_world_cam is not None
        decided.append((decision.info["decided_by"], decision.info.get("switched_at_view")))
    assert decided == [("a", None), ("a", None)] + [("b", 3)] * 4
    assert first.asked == 3 and then.asked == 4
    assert not chain.wants_uncertain_space
    chains = (("pca_across_driven", PcaAcrossPlanner), ("fixed_driven", FixedPlanner))
    for name, first_kind in chains:
        registered = make_planner(name)
        assert isinstance(registered, ChainedPlanner) and registered.name == name
        assert isinstance(registered.first, first_kind)
        assert isinstance(registered.then, GraspDrivenPlanner)
        assert registered.wants_uncertain_space  # grasp_driven's
    control = make_planner("fixed_random", seed=4)
    assert isinstance(control, ChainedPlanner) and control.name == "fixed_random"
    assert isinstance(control.first, FixedPlanner) and isinstance(control.then, RandomPlanner)
    assert control.then.seed == 4  # the episode's seed reaches the random views
    assert not control.wants_uncertain_space


def test_fixed_driven_takes_fixeds_views_then_grasp_driven_s() -> None:
    # On the box seen from +x: the chain's first decisions are fixed's, view for view, and
    # once fixed has given up, grasp_driven's on the same state.
    import dataclasses

    from viewgrasp.planners import ChainedPlanner

    points, _ = _box_seen_from_plus_x()
    grid = _box_seen_from_plus_x_and_above()
    chain, fixed = make_planner("fixed_driven"), make_planner("fixed")
    assert isinstance(chain, ChainedPlanner)
    eye, visited = np.array([0.8, 0.0, 0.3]), []
    for view in range(1, 8):
        state = dataclasses.replace(make_state(points, eye, visited, view), volume=grid)
        decision = chain.next_view(state)
        alone = fixed.next_view(state)
        if alone.T_world_cam is not None:
            assert decision.info["decided_by"] == "fixed"
            np.testing.assert_array_equal(decision.T_world_cam, alone.T_world_cam)
        else:
            assert decision.info["decided_by"] == "grasp_driven"
            expected = make_planner("grasp_driven").next_view(state)
            if expected.T_world_cam is None:
                assert decision.T_world_cam is None
                break
            np.testing.assert_array_equal(decision.T_world_cam, expected.T_world_cam)
        assert decision.T_world_cam is not None
        visited.append(eye)
        eye = decision.T_world_cam[:3, 3]
    assert chain._switched_at_view is not None  # fixed's four views ran out


def test_the_uncertain_space_is_asked_of_its_source_once_a_state() -> None:
    # grasp_driven reads it before its own stage and again in its gain: one computation.
    import dataclasses

    from viewgrasp.planners import GraspDrivenPlanner

    points, _ = _box_seen_from_plus_x()
    grid = _box_seen_from_plus_x_and_above()
    eye = np.array([0.8, 0.0, 0.1])
    far = np.array([[0.26, 0.0, 0.05], [0.26, 0.01, 0.06]])
    asked: list[int] = []

    def source() -> np.ndarray:
        asked.append(1)
        return far

    base = dataclasses.replace(make_state(points, eye, [eye]), volume=grid)
    lazy = dataclasses.replace(base, uncertain_source=source)
    assert asked == [] and lazy.uncertain_world is None
    decision = GraspDrivenPlanner().next_view(lazy)
    assert asked == [1] and decision.info["uncertain_voxels"] == len(far)
    given = GraspDrivenPlanner().next_view(dataclasses.replace(base, uncertain_world=far))
    np.testing.assert_array_equal(decision.T_world_cam, given.T_world_cam)
    assert lazy.uncertain_space_world() is far and asked == [1]
    given_one = dataclasses.replace(lazy, uncertain_world=far[:1])
    assert given_one.uncertain_space_world() is given_one.uncertain_world
    assert base.uncertain_space_world() is None


def test_fixed_across_driven_takes_fixeds_then_pca_acrosss_then_grasp_drivens_views() -> None:
    # A chain inside a chain: fixed's views while it has any, then pca_across's (the ends of the
    # footprint's axes not seen yet), then grasp_driven's; each decision names its own planner.
    import dataclasses

    from viewgrasp.planners import ChainedPlanner

    points, _ = _box_seen_from_plus_x()
    grid = _box_seen_from_plus_x_and_above()
    chain, fixed = make_planner("fixed_across_driven"), make_planner("fixed")
    assert isinstance(chain, ChainedPlanner) and chain.wants_uncertain_space
    eye, visited, deciders = np.array([0.8, 0.0, 0.3]), [], []
    for view in range(1, 13):
        state = dataclasses.replace(make_state(points, eye, visited, view), volume=grid)
        decision = chain.next_view(state)
        by = decision.info["decided_by"]
        if "fixed" not in deciders or deciders[-1] == "fixed":
            alone = fixed.next_view(state)
            if alone.T_world_cam is not None:
                assert by == "fixed"
                np.testing.assert_array_equal(decision.T_world_cam, alone.T_world_cam)
        if by in ("pca_across", "grasp_driven"):
            expected = make_planner(by).next_view(state)
            np.testing.assert_array_equal(decision.T_world_cam, expected.T_world_cam)
        if by == "grasp_driven":  # pca_across has nothing left
            assert make_planner("pca_across").next_view(state).T_world_cam is None
        deciders.append(by)
        if decision.T_world_cam is None:
            break
        visited.append(eye)
        eye = decision.T_world_cam[:3, 3]
    order = [by for i, by in enumerate(deciders) if i == 0 or deciders[i - 1] != by]
    assert order == ["fixed", "pca_across", "grasp_driven"], deciders
    assert deciders.count("fixed") == 4 and 1 <= deciders.count("pca_across") <= 4


def test_make_planner_by_name() -> None:
    names = {"pca", "fixed", "random", "info_gain", "info_gain_nocost", "heuristic3d"}
    names |= {"grasp_driven", "pca_across", "info_gain_oa", "pca_across_driven", "fixed_driven"}
    names |= {"fixed_random", "fixed_across_driven"}
    assert set(PLANNERS) >= names
    assert isinstance(make_planner("pca"), PcaPlanner)
    assert isinstance(make_planner("fixed"), FixedPlanner)
    assert make_planner("pca") is not make_planner("pca")
    sphere = ViewSphere(radius_m=0.4)
    fixed = make_planner("fixed", sphere=sphere)
    assert isinstance(fixed, FixedPlanner)
    assert fixed.sphere is sphere


def test_make_planner_unknown_name_lists_the_valid_ones() -> None:
    with pytest.raises(ConfigError) as info:
        make_planner("nope")
    message = str(info.value)
    assert "nope" in message
    for name in PLANNERS:
        assert name in message


@pytest.mark.parametrize(
    "kwargs", [{"radius_m": 0.0}, {"step_deg": 0.0}, {"step_deg": 180.0}, {"min_height_m": -0.1}]
)
def test_view_sphere_rejects_bad_values(kwargs: dict[str, float]) -> None:
    with pytest.raises(ConfigError):
        ViewSphere(**kwargs)


def test_clamp_height_keeps_the_radius_and_azimuth() -> None:
    sphere = ViewSphere()
    O = np.array([0.3, 0.0, 0.05])
    low = O + RADIUS * unit([1.0, 1.0, -0.2])
    lifted = sphere.clamp_height(low, O)
    assert lifted[2] == pytest.approx(MIN_HEIGHT)
    assert np.linalg.norm(lifted - O) == pytest.approx(RADIUS, abs=1e-12)
    assert lifted[0] - O[0] == pytest.approx(lifted[1] - O[1], abs=1e-12)
    high = O + RADIUS * unit([1.0, 0.0, 1.0])
    np.testing.assert_array_equal(sphere.clamp_height(high, O), high)
    # The whole sphere below the floor: straight up.
    deep = np.array([0.3, 0.0, -1.0])
    np.testing.assert_allclose(
        sphere.clamp_height(deep + np.array([RADIUS, 0, 0]), deep), deep + np.array([0, 0, RADIUS])
    )


@pytest.mark.parametrize("name", sorted(PLANNERS))
def test_every_planner_keeps_the_minimum_height_and_never_revisits(name: str) -> None:
    """Eight decisions in a row on the box seen from +x and above (the map does not change, so
    the map-based planners see the same unknown space every time): every view is above the
    minimum height and more than 1 deg from every view taken before, or the planner gives up."""
    import dataclasses

    face, _ = _box_seen_from_plus_x()
    xs, ys = np.meshgrid(np.arange(0.27, 0.3301, 0.005), np.arange(-0.03, 0.0301, 0.005))
    top = np.column_stack([xs.ravel(), ys.ravel(), np.full(xs.size, 0.10)])
    points, grid = np.vstack([face, top]), _box_seen_from_plus_x_and_above()
    center = (points.min(axis=0) + points.max(axis=0)) / 2.0
    eye = np.array([0.8, 0.0, 0.3])
    planner = make_planner(name, seed=3)
    visited: list[np.ndarray] = []
    for view in range(1, 9):
        state = dataclasses.replace(make_state(points, eye, visited, view), volume=grid)
        decision = planner.next_view(state)
        if decision.T_world_cam is None:
            assert decision.reason
            break
        nxt = decision.T_world_cam[:3, 3]
        assert nxt[2] >= MIN_HEIGHT - 1e-9, (name, view, nxt)
        assert all(angular_distance_deg(nxt, v, center) > 1.0 for v in [*visited, eye]), (
            name,
            view,
        )
        visited.append(eye)
        eye = nxt
    else:
        assert len(visited) == 8
