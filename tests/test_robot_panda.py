"""robot/: the Panda model (IK, collisions), joint planning, the arm as a camera motion, and the
arm's links in the depth image.

Building a ``PandaModel`` costs ~0.2 s (the URDF load), so the arm for the pitcher scene is
built once per module.
"""

from __future__ import annotations

import math
from collections.abc import Iterator

import numpy as np
import pytest
import trimesh

from viewgrasp import ConfigError, EpisodeConfig
from viewgrasp._o3d import o3d
from viewgrasp.geometry import CLOSED_OUTWARD, angle_between_deg, look_at
from viewgrasp.perception.segmentation import segment
from viewgrasp.perception.self_filter import filter_robot_pixels
from viewgrasp.robot import HOME_POSITION_WORLD, CameraMotion, make_motion
from viewgrasp.robot.motion_planning import (
    JointPlanner,
    MotionPlanningConfig,
    densify,
    execution_time_s,
    first_collision,
    joint_path_length_rad,
)
from viewgrasp.robot.panda import PandaCamera, PandaConfig
from viewgrasp.robot.panda_model import (
    LOWER_LIMITS_RAD,
    READY_Q_RAD,
    UPPER_LIMITS_RAD,
    IKConfig,
    PandaModel,
    _rotation_error,
)
from viewgrasp.sim.depth_camera import DepthCamera
from viewgrasp.sim.objects import place_object, resolve_object
from viewgrasp.sim.occlusion import occlusion_stats
from viewgrasp.sim.raycast import RenderScene
from viewgrasp.state_machine import run_episode
from viewgrasp.workspace import TableSpec

CENTRE = np.array([0.30, 0.0, 0.12])  # about the pitcher's centroid, [m]
FINE_STEP_RAD = 0.001


@pytest.fixture(scope="module")
def pitcher() -> trimesh.Trimesh:
    return place_object(resolve_object("pitcher"), 0).mesh_world


@pytest.fixture(scope="module")
def arm(pitcher: trimesh.Trimesh) -> Iterator[PandaCamera]:
    camera = PandaCamera(table=TableSpec(), obstacles_world=[pitcher])
    yield camera
    camera.close()


@pytest.fixture(scope="module")
def checker(pitcher: trimesh.Trimesh) -> Iterator[PandaModel]:
    """A second, independent model of the same scene, for re-checking executed paths."""
    model = PandaModel(table=TableSpec(), obstacles_world=[pitcher])
    yield model
    model.close()


def pose_error(T_a: np.ndarray, T_b: np.ndarray) -> tuple[float, float]:
    """Position error [m] and rotation angle between two poses [deg]."""
    cos = (np.trace(T_a[:3, :3].T @ T_b[:3, :3]) - 1) / 2
    return float(np.linalg.norm(T_a[:3, 3] - T_b[:3, 3])), math.degrees(math.acos(min(1, cos)))


def sphere_view(azimuth_deg: float, elevation_deg: float, radius_m: float = 0.5) -> np.ndarray:
    a, e = np.radians(azimuth_deg), np.radians(elevation_deg)
    eye = CENTRE + radius_m * np.array([np.cos(a) * np.cos(e), np.sin(a) * np.cos(e), np.sin(e)])
    return look_at(eye, CENTRE)


# -- model ------------------------------------------------------------------------------------
def test_ik_reaches_the_home_camera_pose_within_1mm_and_1deg(checker: PandaModel) -> None:
    home = look_at(np.array(HOME_POSITION_WORLD), np.array([0.30, 0.0, 0.0]))
    result = checker.solve_ik(home, rng=np.random.default_rng(0))
    assert result.q_rad is not None
    error_m, error_deg = pose_error(checker.camera_pose(result.q_rad), home)
    assert error_m < 1e-3 and error_deg < 1.0
    assert checker.within_limits(result.q_rad)
    assert not checker.in_collision(result.q_rad)


def test_ik_from_random_seeds_respects_the_real_joint_limits(checker: PandaModel) -> None:
    rng = np.random.default_rng(3)
    for azimuth in (90, 135, 200, 270):
        result = checker.solve_ik(sphere_view(azimuth, 45), rng=rng, config=IKConfig(restarts=10))
        assert result.q_rad is not None, azimuth
        assert np.all(result.q_rad >= LOWER_LIMITS_RAD) and np.all(result.q_rad <= UPPER_LIMITS_RAD)
        assert pose_error(checker.camera_pose(result.q_rad), sphere_view(azimuth, 45))[0] < 1e-3


def test_camera_pose_leaves_the_current_configuration_alone(checker: PandaModel) -> None:
    checker.set_q(READY_Q_RAD)
    before = checker.camera_pose()
    checker.camera_pose(np.zeros(7))
    np.testing.assert_allclose(checker.camera_pose(), before)


def test_collisions_name_the_pairs(checker: PandaModel) -> None:
    assert checker.collisions(READY_Q_RAD) == []
    folded = READY_Q_RAD.copy()
    folded[1] = 1.7  # shoulder forward: the hand goes down through the table
    names = checker.collisions(folded)
    assert names and all("-" in n for n in names)
    assert any(n.endswith("table") or n.endswith("object") for n in names)


def test_bad_configurations_are_refused(checker: PandaModel) -> None:
    with pytest.raises(ConfigError, match="7 finite joint angles"):
        checker.set_q([0.0, 1.0])
    with pytest.raises(ConfigError, match="7 finite joint angles"):
        checker.set_q([np.nan] * 7)
    with pytest.raises(ConfigError, match="finger_opening_m"):
        PandaModel(finger_opening_m=0.1)
    with pytest.raises(ConfigError, match="unknown OMPL planner 'RRTx'; valid: RRTConnect"):
        MotionPlanningConfig(planner="RRTx")
    with pytest.raises(ConfigError, match="attempts"):
        MotionPlanningConfig(attempts=0)
    with pytest.raises(ConfigError, match="radius_scales"):
        PandaConfig(radius_scales=(1.5,))
    with pytest.raises(ConfigError, match="unknown robot 'ur5'; valid: panda, free"):
        EpisodeConfig(object="bowl", pose=0, robot="ur5")


# -- planning ---------------------------------------------------------------------------------
def test_densify_caps_the_joint_step_and_keeps_the_waypoints() -> None:
    path = np.array([np.zeros(7), np.full(7, 0.3), np.r_[np.full(6, 0.3), -0.2]])
    dense = densify(path, 0.01)
    assert np.max(np.abs(np.diff(dense, axis=0))) <= 0.01 + 1e-12
    for waypoint in path:
        assert np.min(np.linalg.norm(dense - waypoint, axis=1)) < 1e-12
    assert joint_path_length_rad(dense) == pytest.approx(joint_path_length_rad(path))


def test_execution_time_follows_the_trapezoid_of_the_slowest_joint() -> None:
    # Joint 1: v 2.175 rad/s, a 15 rad/s^2. 1 rad reaches full speed: 1/2.175 + 2.175/15 s.
    one = np.array([np.zeros(7), np.r_[1.0, np.zeros(6)]])
    assert execution_time_s(one) == pytest.approx(1 / 2.175 + 2.175 / 15)
    # 0.1 rad never reaches it: 2 sqrt(d/a).
    short = np.array([np.zeros(7), np.r_[0.1, np.zeros(6)]])
    assert execution_time_s(short) == pytest.approx(2 * math.sqrt(0.1 / 15))
    # Joint 2 accelerates at 7.5 rad/s^2: the same 0.1 rad takes longer there.
    second = np.array([np.zeros(7), np.r_[0.0, 0.1, np.zeros(5)]])
    assert execution_time_s(second) == pytest.approx(2 * math.sqrt(0.1 / 7.5))


@pytest.fixture(scope="module")
def wall_model() -> Iterator[PandaModel]:
    """A wall the straight joint path from A to B goes through (found by construction)."""
    wall = trimesh.creation.box(extents=(0.04, 0.5, 0.35))
    wall.apply_translation((0.45, 0.0, 0.45))
    model = PandaModel(table=TableSpec(), obstacles_world=[wall])
    yield model
    model.close()


def _wall_query(model: PandaModel) -> tuple[np.ndarray, np.ndarray]:
    rng = np.random.default_rng(0)
    a = model.solve_ik(look_at(np.array([0.3, 0.35, 0.5]), np.array([0.5, 0.5, 0.0])), rng=rng)
    b = model.solve_ik(look_at(np.array([0.3, -0.35, 0.5]), np.array([0.5, -0.5, 0.0])), rng=rng)
    assert a.q_rad is not None and b.q_rad is not None
    return a.q_rad, b.q_rad


def test_ompl_plans_around_an_obstacle_and_the_path_is_free_at_fine_resolution(
    wall_model: PandaModel,
) -> None:
    qa, qb = _wall_query(wall_model)
    straight = np.vstack([qa, qb])
    assert (
        first_collision(wall_model, straight, FINE_STEP_RAD) is not None
    )  # the wall is in the way
    planner = JointPlanner(wall_model, MotionPlanningConfig(planning_time_s=5.0))
    result = planner.plan(qa, qb)
    assert result.ok, result.detail
    assert result.method == "RRTConnect" and result.attempts >= 1
    np.testing.assert_allclose(result.path_rad[0], qa)
    np.testing.assert_allclose(result.path_rad[-1], qb)
    assert first_collision(wall_model, result.path_rad, FINE_STEP_RAD) is None


def test_infeasible_queries_end_in_a_status_within_the_budget(wall_model: PandaModel) -> None:
    qa, qb = _wall_query(wall_model)
    planner = JointPlanner(wall_model)
    assert planner.plan(qa, qa.copy()).method == "direct"  # start == goal
    folded = np.r_[qa[:1], 1.7, qa[2:]]  # shoulder forward: the hand goes through the table
    blocked = planner.plan(qa, folded)
    assert blocked.status == "goal_in_collision" and "table" in blocked.detail
    assert planner.plan(folded, qa).status == "start_in_collision"
    # The wall needs a planned path, in attempts of 0.1 ms. OMPL checks its time between
    # iterations, so one RRTConnect iteration may still connect the trees (seen in ~1 run of 2):
    # the attempts stop at the configured number, and a path found is re-checked clean.
    cfg = MotionPlanningConfig(planning_time_s=1e-4, attempts=2, try_direct=False)
    result = JointPlanner(wall_model, cfg).plan(qa, qb, budget_s=10.0)
    assert 1 <= result.attempts <= 2
    if result.ok:
        assert first_collision(wall_model, result.path_rad, FINE_STEP_RAD) is None
    else:
        assert result.status == "timeout" and result.attempts == 2
        assert result.detail == "RRTConnect found no path in attempt 2"
    assert result.planning_s < 5.0  # 0.2 ms of planning, generous slack for the checks around it
    # The straight-line check counts against the budget too: nothing is left for OMPL.
    spent = JointPlanner(wall_model, MotionPlanningConfig(planning_time_s=1e-4, attempts=2))
    assert spent.plan(qa, qb).detail == "no planning time left"


# -- the arm as a camera motion ---------------------------------------------------------------
def test_panda_camera_is_a_camera_motion(arm: PandaCamera) -> None:
    assert isinstance(arm, CameraMotion)
    assert isinstance(make_motion("free", table=None), CameraMotion)
    with pytest.raises(ConfigError, match="valid: panda, free"):
        make_motion("ur5", table=None)


def test_every_executed_path_is_collision_free_at_fine_resolution(
    arm: PandaCamera, checker: PandaModel
) -> None:
    targets = [sphere_view(az, el) for az, el in ((180, 60), (150, 40), (100, 30), (60, 50))]
    targets.append(look_at(np.array(HOME_POSITION_WORLD), CENTRE))
    reached = 0
    for T in targets:
        q_before = arm.model.q_rad
        result = arm.move_to(T, look_at_world=CENTRE)
        if not result.reached:
            continue
        reached += 1
        path = arm.last_path_rad
        np.testing.assert_allclose(path[0], q_before)
        assert first_collision(checker, path, FINE_STEP_RAD) is None
        np.testing.assert_allclose(checker.camera_pose(path[-1]), result.T_world_cam, atol=1e-9)
        assert result.info["joint_path_rad"] == pytest.approx(joint_path_length_rad(path), rel=1e-4)
        assert result.info["execution_s"] > 0 and result.info["camera_path_m"] > 0
    assert reached == len(targets)


def test_reached_exact_targets_are_within_1mm_and_1deg(arm: PandaCamera) -> None:
    T = sphere_view(120, 55)
    result = arm.move_to(T, look_at_world=CENTRE)
    assert result.reached and result.info["fallback"] == "exact"
    error_m, error_deg = pose_error(result.T_world_cam, T)
    assert error_m < 1e-3 and error_deg < 1.0


def test_an_unreachable_view_falls_back_to_the_nearest_reachable_one(arm: PandaCamera) -> None:
    # Low on the far side, looking back at the robot: out of the arm's reach (found by search
    # over the sphere: the exact pose and its rolls have no IK solution).
    T = sphere_view(0, 30)
    result = arm.move_to(T, look_at_world=CENTRE)
    assert result.reached, result.reason
    assert result.info["fallback"] in ("sphere", "radius")
    assert result.info["candidates_tried"] > 1 + len(arm.config.roll_steps_deg)
    # Still looks at the centre, from the same sphere, within the largest ring.
    optical_axis = result.T_world_cam[:3, 2]
    assert angle_between_deg(optical_axis, CENTRE - result.T_world_cam[:3, 3]) < 1.0
    if result.info["fallback"] == "sphere":
        distance = np.linalg.norm(result.T_world_cam[:3, 3] - CENTRE)
        assert distance == pytest.approx(0.5, abs=1e-3)
        assert 0 < result.info["target_offset_deg"] <= max(arm.config.sphere_offsets_deg) + 0.1


def test_targets_nothing_can_reach_fail_cleanly_and_leave_the_arm_still(
    arm: PandaCamera,
) -> None:
    cases = {
        "out of reach": look_at(np.array([1.6, 0.0, 0.4]), np.array([1.6, 0.3, 0.0])),
        "inside the table": look_at(np.array([0.5, 0.0, -0.3]), np.array([0.5, 0.0, 0.5])),
        "inside the object": look_at(CENTRE, CENTRE + np.array([0.0, 0.0, -1.0])),
    }
    for what, T in cases.items():
        before = arm.model.camera_pose()
        q_before = arm.model.q_rad
        result = arm.move_to(T)  # no sphere centre: only the rolls are tried
        assert not result.reached, what
        assert "no reachable view" in result.reason, what
        np.testing.assert_allclose(result.T_world_cam, before)
        np.testing.assert_allclose(arm.model.q_rad, q_before)
    assert arm.summary()["unreachable"] >= len(cases)


def test_a_start_state_in_collision_is_reported_not_planned_from(pitcher: trimesh.Trimesh) -> None:
    camera = PandaCamera(table=TableSpec(), obstacles_world=[pitcher])
    try:
        folded = READY_Q_RAD.copy()
        folded[1] = 1.7
        camera.model.set_q(folded)
        result = camera.move_to(sphere_view(180, 60), look_at_world=CENTRE)
        assert not result.reached
        assert result.reason.startswith("start state in collision: ")
        assert "table" in result.reason
    finally:
        camera.close()


# -- the arm in the depth image ---------------------------------------------------------------
def test_arm_pixels_are_in_the_depth_image_and_none_reach_the_object_cloud(
    arm: PandaCamera, pitcher: trimesh.Trimesh
) -> None:
    # From the side, looking across the base: the arm's links are in the picture.
    result = arm.move_to(sphere_view(-80, 25), look_at_world=CENTRE)
    assert result.reached, result.reason
    body = list(arm.body_meshes_world())
    scene = RenderScene([pitcher])
    camera = DepthCamera()
    frame, layers = camera.render_layers(
        scene, result.T_world_cam, rng=np.random.default_rng(0), occluders=body
    )
    stats = occlusion_stats(layers, camera.intrinsics)
    arm_returns = np.isfinite(layers.robot_depth_m) & (frame.depth_m > 0)
    arm_returns &= layers.robot_depth_m <= np.minimum(layers.object_depth_m, frame.depth_m + 0.01)
    assert stats.robot_pixels > 2000 and int(arm_returns.sum()) > 2000
    filtered, removed = filter_robot_pixels(frame, layers.robot_depth_m)
    assert removed >= int(arm_returns.sum()) * 0.95
    seg = segment(filtered, noise=camera.noise, rng=np.random.default_rng(0))
    assert len(seg.points_world) > 100  # the pitcher is still there
    arm_scene = o3d.t.geometry.RaycastingScene()
    for mesh in body:
        arm_scene.add_triangles(
            o3d.core.Tensor(np.asarray(mesh.vertices, np.float32)),
            o3d.core.Tensor(np.asarray(mesh.faces, np.uint32)),
        )
    dist = arm_scene.compute_distance(o3d.core.Tensor(seg.points_world.astype(np.float32)))
    assert float(dist.numpy().min()) > 0.005
    # Without the filter the arm does reach the cloud: the check above can fail.
    raw = segment(frame, noise=camera.noise, rng=np.random.default_rng(0))
    raw_dist = arm_scene.compute_distance(o3d.core.Tensor(raw.points_world.astype(np.float32)))
    assert len(raw.points_world) > len(seg.points_world)
    assert float(raw_dist.numpy().min()) < 0.005


# -- episodes ---------------------------------------------------------------------------------
@pytest.mark.parametrize("planner", ["pca", "fixed"])
def test_panda_episode_records_motion_cost_and_occlusion(planner: str) -> None:
    result = run_episode(EpisodeConfig(object="mug", pose=4, planner=planner, robot="panda"))
    assert result.stop_reason in ("grasp_found", "view_limit", "unreachable", "planner_gave_up")
    motion = result.motion
    assert motion["robot"] == "panda"
    assert motion["moves"] >= result.views  # GOHOME plus one move per later view
    assert sum(motion["fallbacks"].values()) == motion["moves"]
    assert motion["joint_path_rad"] > 0 and motion["camera_path_m"] > 0
    assert motion["execution_s"] > 0 and motion["planning_s"] > 0
    assert result.occlusion["views"] == result.views
    for view in result.view_records:
        assert view.motion["status"] == "reached"
        assert view.occlusion["robot_pixels"] > 0  # the fingers are always in the picture
        assert 0.0 <= view.occlusion["hidden_fraction"] <= 1.0
    data = result.to_dict()
    assert data["robot"] == "panda" and data["motion"] == motion
    from viewgrasp.episode import EpisodeResult

    again = EpisodeResult.from_dict(data)
    assert again.motion == motion and again.view_records == result.view_records


def test_free_camera_episode_has_no_occlusion_but_a_camera_path() -> None:
    result = run_episode(EpisodeConfig(object="mug", pose=4, planner="pca", robot="free"))
    assert result.occlusion == {}
    assert result.motion["robot"] == "free" and result.motion["unreachable"] == 0
    if result.views > 1:
        assert result.motion["camera_path_deg"] == pytest.approx(
            10.0 * (result.views - 1), abs=0.5 * result.views
        )


# -- keeping the arm out of the view ----------------------------------------------------------
BEHIND_BASE = np.array([-0.03, -0.02, 0.487])  # above the base, looking at the object: Fig. 13
PITCHER_CENTRE = np.array([0.291, -0.014, 0.104])


def _hidden_fraction(arm: PandaCamera, pitcher: trimesh.Trimesh, T: np.ndarray) -> float:
    camera = DepthCamera()
    _, layers = camera.render_layers(
        RenderScene([pitcher]), T, rng=np.random.default_rng(0), occluders=arm.body_meshes_world()
    )
    return occlusion_stats(layers, camera.intrinsics).hidden_fraction


def test_view_blocked_sees_the_forearm_in_the_line_of_sight(
    checker: PandaModel, pitcher: trimesh.Trimesh
) -> None:
    T = look_at(BEHIND_BASE, PITCHER_CENTRE)
    blocked = checker.solve_ik(T, rng=np.random.default_rng(0))
    assert blocked.q_rad is not None
    assert checker.view_blocked(blocked.q_rad, PITCHER_CENTRE)
    home = checker.solve_ik(
        look_at(np.array(HOME_POSITION_WORLD), PITCHER_CENTRE), rng=np.random.default_rng(0)
    )
    assert home.q_rad is not None
    assert not checker.view_blocked(home.q_rad, PITCHER_CENTRE)


def test_a_blocked_view_is_traded_for_a_clear_one_nearby(pitcher: trimesh.Trimesh) -> None:
    T = look_at(BEHIND_BASE, PITCHER_CENTRE)
    outcomes = {}
    for avoid in (False, True):
        config = PandaConfig(avoid_blocked_views=avoid)
        camera = PandaCamera(table=TableSpec(), obstacles_world=[pitcher], config=config)
        try:
            result = camera.move_to(T, look_at_world=PITCHER_CENTRE)
            assert result.reached, result.reason
            outcomes[avoid] = (result, _hidden_fraction(camera, pitcher, result.T_world_cam))
        finally:
            camera.close()
    taken, hidden = outcomes[False]
    assert taken.info["fallback"] == "exact" and hidden > 0.3  # the forearm hides the pitcher
    traded, clear = outcomes[True]
    assert traded.info["fallback"] != "exact" and traded.info["view_blocked"] is False
    assert clear < 0.05
    # Still a view of the same point from the same sphere.
    radius = np.linalg.norm(BEHIND_BASE - PITCHER_CENTRE)
    eye = traded.T_world_cam[:3, 3]
    if traded.info["fallback"] == "sphere":
        assert np.linalg.norm(eye - PITCHER_CENTRE) == pytest.approx(radius, abs=1e-3)


def test_a_planned_path_does_not_hang_on_what_was_planned_before(wall_model: PandaModel) -> None:
    """OMPL is seeded from the query: the same query gives the same path after other queries
    and in a new planner (the README's motion table and the episodes' path columns rest on it)."""
    qa, qb = _wall_query(wall_model)
    first = JointPlanner(wall_model).plan(qa, qb)
    assert first.ok and first.method == "RRTConnect"
    busy = JointPlanner(wall_model)
    for _ in range(2):
        assert busy.plan(qb, qa).ok  # other queries draw from OMPL's generator in between
    again = busy.plan(qa, qb)
    np.testing.assert_array_equal(again.path_rad, first.path_rad)


def test_a_planned_path_does_not_hang_on_the_last_bits_of_its_query(
    wall_model: PandaModel,
) -> None:
    """Start and goal computed on another machine differ in their last bits: OMPL's seed
    comes from where they put the camera, on a 1 mm grid, so the path goes the same way (the
    same waypoints to 1e-9 rad); a query 0.05 rad away is another query, with its own seed."""
    qa, qb = _wall_query(wall_model)
    first = JointPlanner(wall_model).plan(qa, qb)
    nudged = JointPlanner(wall_model).plan(qa * (1 + 4e-16), np.nextafter(qb, 10.0))
    assert first.ok and nudged.ok and nudged.method == "RRTConnect"
    np.testing.assert_allclose(nudged.path_rad, first.path_rad, rtol=0, atol=1e-9)
    other = JointPlanner(wall_model).plan(qa + 0.05, qb)
    assert other.ok
    same_shape = other.path_rad.shape == first.path_rad.shape
    assert not (same_shape and np.allclose(other.path_rad[1:-1], first.path_rad[1:-1], atol=1e-2))


def test_the_ik_orientation_error_is_the_rotation_from_now_to_the_target() -> None:
    """IK's error from two quaternions is the rotation vector of R_target R_now^T, the short
    way, for either sign of either quaternion and for angles from 1e-9 rad to nearly pi."""
    from scipy.spatial.transform import Rotation

    rng = np.random.default_rng(3)
    for k in range(400):
        now = Rotation.random(random_state=rng)
        angle = [1e-9, 1e-5, 0.01, 1.0, 3.1][k % 5]
        axis = rng.normal(size=3)
        turn = Rotation.from_rotvec(angle * axis / np.linalg.norm(axis))
        target = turn * now
        sign_now, sign_target = (-1.0 if k % 3 == 0 else 1.0), (-1.0 if k % 7 == 0 else 1.0)
        got = _rotation_error(
            tuple(float(v) for v in sign_target * target.as_quat()), sign_now * now.as_quat()
        )
        np.testing.assert_allclose(got, turn.as_rotvec(), rtol=1e-9, atol=1e-14)
    assert _rotation_error((0.0, 0.0, 0.0, 1.0), (0.0, 0.0, 0.0, -1.0)) == (0.0, 0.0, 0.0)


def test_the_fingers_cast_in_the_camera_frame_match_the_world_frame_cast(
    pitcher: trimesh.Trimesh,
) -> None:
    """``fingers_in_camera_frame``: the fingers leave the world-frame links and come as meshes
    in the camera's frame, cast once per camera; the arm's layer and self filter are those of
    the world-frame cast but for sub-pixel silhouette differences (the arm's reported pose is
    up to 0.1 mm off its on-grid one)."""

    mounted = PandaCamera(table=TableSpec(), obstacles_world=[pitcher])  # the default
    world = PandaCamera(
        table=TableSpec(),
        obstacles_world=[pitcher],
        config=PandaConfig(fingers_in_camera_frame=False),
    )
    try:
        T = look_at(np.array(HOME_POSITION_WORLD), PITCHER_CENTRE)
        for arm in (mounted, world):
            assert arm.move_to(T, look_at_world=PITCHER_CENTRE).reached
        fingers = mounted.mounted_meshes_cam()
        assert len(fingers) == 2 and world.mounted_meshes_cam() == ()
        assert len(mounted.body_meshes_world()) == len(world.body_meshes_world()) - 2
        camera, scene = DepthCamera(), RenderScene([pitcher])
        T_cam = mounted.model.camera_pose()
        frames = [
            camera.render_with_robot(
                scene,
                T_cam,
                rng=np.random.default_rng(0),
                robot_meshes=arm.body_meshes_world(),
                mounted_meshes_cam=arm.mounted_meshes_cam(),
            )
            for arm in (mounted, world)
        ]
        (_, layers_m, mask_m), (_, layers_w, mask_w) = frames
        assert layers_m is not None and layers_w is not None
        assert mask_m is not None and mask_w is not None
        assert mask_w.sum() > 0.05 * mask_w.size  # the fingers fill the lower part of the image
        assert np.count_nonzero(mask_m != mask_w) <= 20
        seen = np.isfinite(layers_m.robot_depth_m) & np.isfinite(layers_w.robot_depth_m)
        np.testing.assert_allclose(
            layers_m.robot_depth_m[seen], layers_w.robot_depth_m[seen], atol=1e-4
        )
        # Cast once: the same arrays at the next call for the same meshes.
        assert camera.mounted_cast(fingers) is camera.mounted_cast(mounted.mounted_meshes_cam())
    finally:
        mounted.close()
        world.close()


def test_link_meshes_carry_whether_they_are_closed(checker: PandaModel) -> None:
    # The renderer skips back faces only of meshes marked closed: every link's collision mesh
    # is, but panda_link6's (not watertight), and the flag travels with the moved meshes.
    moved = [*checker.body_meshes_world(whole_arm=True), *checker.mounted_meshes_cam()]
    flags = [m.metadata[CLOSED_OUTWARD] for m in moved]
    assert flags.count(False) == 1 and len(flags) == 13
    faces = [len(m.faces) for m in moved]
    assert faces[flags.index(False)] == 1308
