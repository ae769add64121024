"""state_machine.py and episode.py: whole episodes, their records and JSON files.

Episodes cost ~0.1-0.3 s each here; they are run once per module and shared.
"""

from __future__ import annotations

import json
from collections.abc import Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from viewgrasp import (
    CameraMotion,
    ConfigError,
    EpisodeConfig,
    EpisodeResult,
    FreeCamera,
    MeshError,
    UnknownObjectError,
    ViewgraspError,
    ViewRecord,
    read_episode,
)
from viewgrasp.geometry import look_at
from viewgrasp.grasp.base import Grasp
from viewgrasp.grasp.registry import DETECTORS
from viewgrasp.perception.fusion import FusedCloud
from viewgrasp.robot import HOME_POSITION_WORLD, MotionResult
from viewgrasp.state_machine import run_episode
from viewgrasp.truth.geometric import TrueObject
from viewgrasp.truth.verify import rest_placement

SEED_STATES = ("INIT", "GOHOME", "GRAB_POINTCLOUD", "SEGMENT", "FUSE", "CHECK_GRASPQUALITY")
STOP_REASONS = {"grasp_found", "view_limit", "object_lost", "planner_gave_up", "unreachable"}


class NeverDetector:
    """A grasp detector that finds nothing, so an episode runs until another stop."""

    name = "never"

    def detect(self, cloud: FusedCloud) -> list[Grasp]:
        return []


@pytest.fixture(scope="module")
def never() -> Iterator[str]:
    """Registers the ``never`` detector for this module; use ``EpisodeConfig(detector=never)``."""
    with pytest.MonkeyPatch.context() as mp:
        mp.setitem(DETECTORS, "never", NeverDetector)
        yield "never"


@pytest.fixture(scope="module")
def bowl() -> EpisodeResult:
    return run_episode(EpisodeConfig(object="bowl", pose=0, planner="pca", max_views=4))


@pytest.fixture(scope="module")
def pitcher() -> EpisodeResult:
    return run_episode(EpisodeConfig(object="pitcher", pose=4, planner="pca", max_views=4))


@pytest.fixture(scope="module")
def knife_fixed(never: str) -> EpisodeResult:
    """The fixed path with no grasp ever found: home plus the four corner views."""
    return run_episode(
        # The free camera: the fixed path's low corners behind the base are out of the arm's
        # reach, and this test is about the path (test_robot_panda covers the arm's fallbacks).
        EpisodeConfig(
            object="knife", pose=0, planner="fixed", max_views=10, detector=never, robot="free"
        )
    )


@pytest.fixture(scope="module")
def mug_fixed() -> EpisodeResult:
    return run_episode(EpisodeConfig(object="mug", pose=0, planner="fixed", max_views=3))


@pytest.fixture(scope="module")
def episodes(
    bowl: EpisodeResult,
    pitcher: EpisodeResult,
    knife_fixed: EpisodeResult,
    mug_fixed: EpisodeResult,
) -> list[EpisodeResult]:
    return [bowl, pitcher, knife_fixed, mug_fixed]


def assert_well_formed(result: EpisodeResult) -> None:
    """Invariants of every episode record."""
    assert result.stop_reason in STOP_REASONS, result.stop_detail
    assert result.success == (result.stop_reason == "grasp_found")
    assert result.outcome == ("DONE" if result.success else f"FAILED({result.stop_reason})")
    assert 1 <= result.views <= result.config.max_views
    assert len(result.view_records) == result.views
    assert [v.view for v in result.view_records] == list(range(1, result.views + 1))
    fused = [v.fused_points for v in result.view_records]
    assert fused == sorted(fused)  # the fused cloud never shrinks
    states = [t.state for t in result.transitions]
    for name in SEED_STATES:
        assert name in states
    assert states[0] == "INIT"
    assert states[1] == "GOHOME"
    assert states[-1] == ("DONE" if result.success else "FAILED")
    assert states.count("GRAB_POINTCLOUD") == result.views
    assert all(t.duration_ms >= 0 for t in result.transitions)
    starts = [t.start_ms for t in result.transitions if t.state in SEED_STATES]
    assert starts == sorted(starts)
    # The first view is taken from the seed's home position, looking at the object: the optical
    # axis, ~10 deg off vertical, aims at the object's centre line x = 0.3, y = 0, so it passes
    # within 1 cm + 0.2 h of that line at every height h up to the object's top.
    first = result.view_records[0]
    # The arm reaches home within its IK tolerance (0.1 mm); the free camera exactly.
    np.testing.assert_allclose(first.camera_position_world, HOME_POSITION_WORLD, atol=1e-3)
    T = np.array(first.T_world_cam)
    np.testing.assert_allclose(T[:3, :3].T @ T[:3, :3], np.eye(3), atol=1e-6)
    eye, z = T[:3, 3], T[:3, 2]
    for height in np.linspace(0.0, result.object_extents_m[2], 5):
        p = np.array([0.3, 0.0, height]) - eye
        assert np.linalg.norm(p - (p @ z) * z) < 0.01 + 0.2 * height
    if result.success:
        assert result.grasp is not None
        assert result.view_records[-1].num_grasps >= 1
    else:
        assert result.grasp is None


@pytest.mark.parametrize("name", ["bowl", "pitcher"])
def test_report_episodes_finish_with_a_record(name: str, request: pytest.FixtureRequest) -> None:
    result: EpisodeResult = request.getfixturevalue(name)
    assert_well_formed(result)
    assert result.stop_reason != "error", result.stop_detail
    assert result.view_records[0].segmentation_status == "ok"
    assert result.view_records[0].points_seen > 100
    if result.views >= 2:
        assert "COMPUTE_PCA" in [t.state for t in result.transitions]
        assert "GOTONEXTPOSE" in [t.state for t in result.transitions]


def test_pitcher_record_has_its_spawn_pose(pitcher: EpisodeResult) -> None:
    s = np.sqrt(0.5)
    np.testing.assert_allclose(pitcher.spawn_quat_wxyz, [s, s, 0.0, 0.0], atol=1e-12)
    assert pitcher.object_name == "019_pitcher_base"
    assert len(pitcher.rest_quat_wxyz) == 4
    assert len(pitcher.rest_position_world) == 3


def test_fixed_planner_takes_at_most_home_plus_four_views(
    knife_fixed: EpisodeResult, mug_fixed: EpisodeResult
) -> None:
    for result in (knife_fixed, mug_fixed):
        assert_well_formed(result)
        assert result.views <= 5
        assert result.stop_reason != "view_limit" or result.views == result.config.max_views
    assert knife_fixed.views == 5
    assert knife_fixed.outcome == "FAILED(planner_gave_up)"
    assert "COMPUTE_PCA" not in [t.state for t in knife_fixed.transitions]
    # After home, every camera sits on the 0.5 m view sphere about the point it looks at.
    for record in knife_fixed.view_records[1:]:
        T = np.array(record.T_world_cam)
        assert T[2, 3] >= 0.10 - 1e-3
        np.testing.assert_allclose(T[:3, :3].T @ T[:3, :3], np.eye(3), atol=1e-6)


def test_json_has_every_field_of_the_design(tmp_path: Path, episodes: list[EpisodeResult]) -> None:
    for result in episodes:
        path = result.write_json(tmp_path)
        assert path.parent == tmp_path
        data = json.loads(path.read_text())
        assert data["schema"] == 1
        assert data["object"] == result.object_name
        assert data["pose_index"] == result.config.pose
        assert len(data["spawn_pose"]["quat_wxyz"]) == 4
        assert len(data["rest_pose"]["quat_wxyz"]) == 4
        assert len(data["rest_pose"]["position_world"]) == 3
        assert data["planner"] == result.config.planner
        assert data["robot"] == result.config.robot == data["motion"]["robot"]
        if data["robot"] == "panda":  # the default
            assert data["occlusion"]["views"] == result.views
        assert data["seed"] == 0
        assert isinstance(data["success"], bool)
        assert data["views"] == len(data["view_records"]) == result.views
        assert data["stop_reason"] == result.stop_reason
        for record in data["view_records"]:
            assert np.array(record["T_world_cam"]).shape == (4, 4)
            assert len(record["camera_position_world"]) == 3
            assert isinstance(record["points_seen"], int)
            assert isinstance(record["fused_points"], int)
            ms = record["timings_ms"]
            for stage in ("render", "segment", "fuse", "grasp", "total"):
                assert ms[stage] >= 0
            # The total is the stages' sum; the self filter is a part of the render, not added.
            stages = sum(v for k, v in ms.items() if k not in ("total", "self_filter"))
            assert ms["total"] == pytest.approx(stages, abs=0.01)
            if data["robot"] == "panda":
                assert 0 < ms["self_filter"] <= ms["render"]
            else:
                assert "self_filter" not in ms
        if data["success"]:
            assert_grasp_fields(data["grasp"])
        else:
            assert data["grasp"] is None
        assert not list(tmp_path.glob(".tmp-*"))  # written atomically, nothing left over


def assert_grasp_fields(grasp: dict) -> None:
    a, b = np.array(grasp["contact_a_world"]), np.array(grasp["contact_b_world"])
    assert a.shape == b.shape == (3,)
    T = np.array(grasp["T_world_grasp"])
    assert T.shape == (4, 4)
    # The width is measured along the closing axis (hand y); a thin pair takes that axis from
    # its normals, so it need not be the contacts' distance.
    assert grasp["width_m"] == pytest.approx(abs((b - a) @ T[:3, 1]), abs=1e-9)
    assert 0 < grasp["width_m"] <= 0.08
    assert 0 <= grasp["quality_deg"] <= 360
    np.testing.assert_allclose(T[:3, :3].T @ T[:3, :3], np.eye(3), atol=1e-9)
    np.testing.assert_allclose(grasp["position_world"], T[:3, 3])
    assert len(grasp["quat_wxyz"]) == 4


@pytest.fixture(scope="module")
def mug() -> EpisodeResult:
    """The mug at pose 3: the report detector finds a grasp from the home view (report grid)."""
    # The report's rule: it takes the mug at pose 3 from the home view (a record to check;
    # whether the grasp holds is the truth tests' business).
    return run_episode(EpisodeConfig(object="mug", pose=3, max_views=3, detector="report"))


def test_a_successful_episode_records_its_grasp(
    mug: EpisodeResult, episodes: list[EpisodeResult]
) -> None:
    assert_well_formed(mug)
    assert mug.outcome == "DONE", mug.stop_detail
    assert mug.stop_reason == "grasp_found" and mug.stop_detail == ""
    # Found from home: one view, no planning, and the grasp check is the last state before DONE.
    assert mug.views == 1
    states = [t.state for t in mug.transitions]
    assert states[-2:] == ["CHECK_GRASPQUALITY", "DONE"]
    assert "COMPUTE_PCA" not in states and "GOTONEXTPOSE" not in states
    assert mug.grasp is not None
    assert_grasp_fields(mug.grasp)
    grasp = Grasp.from_dict(mug.grasp)  # a valid grasp: unit normals, a rotation
    np.testing.assert_allclose(
        grasp.T_world_grasp[:3, 3], (grasp.contact_a_world + grasp.contact_b_world) / 2, atol=1e-9
    )
    # It is one of the detector's grasps on the episode's fused cloud, which the record counts.
    assert mug.fused is not None and len(mug.fused) == mug.view_records[-1].fused_points
    found = DETECTORS[mug.config.detector]().detect(mug.fused)
    assert len(found) == mug.view_records[-1].num_grasps >= 1
    assert any(g.to_dict() == grasp.to_dict() for g in found)
    # Its contacts are on the true mug at its rest pose, within the check's 6 mm tolerance.
    truth = TrueObject(rest_placement(mug).mesh_world)
    assert truth.surface_distance_m([grasp.contact_a_world, grasp.contact_b_world]).max() < 0.006
    # The other episodes of this module that succeed record their grasps the same way.
    for result in episodes:
        if result.success:
            assert result.stop_reason == "grasp_found"
            assert_grasp_fields(result.grasp)  # type: ignore[arg-type]


def test_read_episode_round_trips(tmp_path: Path, episodes: list[EpisodeResult]) -> None:
    for result in episodes:
        back = read_episode(result.write_json(tmp_path))
        assert json.loads(json.dumps(back.to_dict())) == json.loads(json.dumps(result.to_dict()))
        assert back.config == result.config
        assert back.transitions == result.transitions
        assert back.outcome == result.outcome


def test_read_episode_gives_back_an_equal_result(tmp_path: Path, bowl: EpisodeResult) -> None:
    back = read_episode(bowl.write_json(tmp_path))
    assert back.view_records == bowl.view_records


def test_file_name_and_unsupported_schema(tmp_path: Path, bowl: EpisodeResult) -> None:
    assert bowl.file_name() == "024_bowl_pose0_pca_seed0.json"
    data = bowl.to_dict()
    data["schema"] = 99
    path = tmp_path / "future.json"
    path.write_text(json.dumps(data))
    with pytest.raises(ViewgraspError, match="schema"):
        read_episode(path)
    with pytest.raises(ViewgraspError, match="cannot read"):
        read_episode(tmp_path / "missing.json")


def test_write_json_into_an_unwritable_place_raises_viewgrasp_error(
    tmp_path: Path, bowl: EpisodeResult
) -> None:
    blocker = tmp_path / "a_file"
    blocker.write_text("")
    with pytest.raises(ViewgraspError, match="cannot write"):
        bowl.write_json(blocker / "sub")


# --- camera motions that lose the object ---------------------------------------------------------


def looking_up(T_world_cam: np.ndarray) -> np.ndarray:
    eye = np.asarray(T_world_cam)[:3, 3]
    return look_at(eye, eye + np.array([0.0, 0.0, 1.0]))


class AwayAfterHome(FreeCamera):
    """Reaches home, then turns the camera to the sky at every later target."""

    def __init__(self) -> None:
        super().__init__()
        self.moves = 0

    def move_to(
        self, T_world_cam_target: np.ndarray, *, look_at_world: np.ndarray | None = None
    ) -> MotionResult:
        self.moves += 1
        if self.moves == 1:
            return super().move_to(T_world_cam_target)
        return MotionResult(True, looking_up(T_world_cam_target))


@dataclass
class SkyCamera:
    """Conforms to the CameraMotion Protocol without subclassing: always looks at the sky."""

    name: str = "sky"
    targets: list[np.ndarray] = field(default_factory=list)

    def move_to(
        self, T_world_cam_target: np.ndarray, *, look_at_world: np.ndarray | None = None
    ) -> MotionResult:
        self.targets.append(np.array(T_world_cam_target))
        return MotionResult(True, looking_up(T_world_cam_target))

    def body_meshes_world(self) -> tuple[()]:
        return ()

    def mounted_meshes_cam(self) -> tuple[()]:
        return ()

    def summary(self) -> dict[str, Any]:
        return {"robot": self.name, "moves": len(self.targets)}


def test_object_lost_after_home_ends_failed_not_in_an_exception(never: str) -> None:
    motion = AwayAfterHome()
    result = run_episode(
        EpisodeConfig(object="bowl", pose=0, planner="pca", max_views=6, detector=never),
        motion=motion,
    )
    assert_well_formed(result)
    assert result.outcome == "FAILED(object_lost)", result.stop_detail
    # Home sees the bowl; the next two views see nothing, and two empty views lose it.
    assert result.views == 3
    assert [v.points_seen > 0 for v in result.view_records] == [True, False, False]
    assert result.view_records[1].segmentation_status == "no_depth"


def test_protocol_motion_that_never_sees_the_object() -> None:
    motion = SkyCamera()
    assert isinstance(motion, CameraMotion)
    result = run_episode(EpisodeConfig(object="bowl", pose=0, max_views=3), motion=motion)
    assert result.outcome == "FAILED(object_lost)"
    assert result.views == 1
    assert "never seen" in result.stop_detail
    np.testing.assert_allclose(motion.targets[0][:3, 3], HOME_POSITION_WORLD)


@dataclass
class Unreachable:
    name: str = "stuck"

    def move_to(
        self, T_world_cam_target: np.ndarray, *, look_at_world: np.ndarray | None = None
    ) -> MotionResult:
        return MotionResult(False, np.eye(4), reason="joint limits")

    def body_meshes_world(self) -> tuple[()]:
        return ()

    def mounted_meshes_cam(self) -> tuple[()]:
        return ()

    def summary(self) -> dict[str, Any]:
        return {"robot": self.name, "moves": 0, "unreachable": 1}


def test_unreachable_home_ends_failed() -> None:
    result = run_episode(EpisodeConfig(object="bowl", pose=0), motion=Unreachable())
    assert result.outcome == "FAILED(unreachable)"
    assert result.views == 0
    assert "joint limits" in result.stop_detail


def test_pca_episode_without_grasps_stops_at_the_view_limit(never: str) -> None:
    seen: list[ViewRecord] = []
    config = EpisodeConfig(object="pitcher", pose=4, max_views=3, detector=never)
    result = run_episode(config, on_view=seen.append)
    assert result.outcome == "FAILED(view_limit)"
    assert result.views == 3
    assert tuple(seen) == result.view_records
    assert [t.state for t in result.transitions].count("COMPUTE_PCA") == 2
    # Every planned camera is on the 0.5 m sphere about the centroid the planner used.
    for record in result.view_records[:-1]:
        O = np.array(record.planner["centroid_world"])
        target = np.array(record.planner["target_world"])
        assert np.linalg.norm(target - O) == pytest.approx(0.5, abs=1e-9)
    for before, after in zip(result.view_records, result.view_records[1:], strict=False):
        if after.motion["fallback"] == "exact":  # the arm reached the planned view
            target = before.planner["target_world"]
            np.testing.assert_allclose(after.camera_position_world, target, atol=1e-3)
    # The same seed gives the same episode.
    again = run_episode(config)
    assert [v.points_seen for v in again.view_records] == [v.points_seen for v in seen]


# --- configuration -------------------------------------------------------------------------------


@pytest.mark.parametrize("max_views", [0, -1, True, 2.5])
def test_episode_config_rejects_bad_max_views(max_views: object) -> None:
    with pytest.raises(ConfigError, match="max_views"):
        EpisodeConfig(object="bowl", pose=0, max_views=max_views)  # type: ignore[arg-type]


@pytest.mark.parametrize("seed", [-1, True, 1.5])
def test_episode_config_rejects_bad_seeds(seed: object) -> None:
    with pytest.raises(ConfigError, match="seed"):
        EpisodeConfig(object="bowl", pose=0, seed=seed)  # type: ignore[arg-type]


@pytest.mark.parametrize(
    ("field", "value"),
    [
        *(("noise", "no"), ("settle", "no"), ("quantise", 1), ("quantise", np.True_)),
        *(("scale", "1"), ("scale", 0.0)),
    ],
)
def test_episode_config_rejects_flags_and_scales_of_the_wrong_kind(
    field: str, value: object
) -> None:
    # "no" is truthy: taken as is, it would have left the noise on and been recorded as "no".
    with pytest.raises(ConfigError, match=field):
        EpisodeConfig(object="bowl", pose=0, **{field: value})  # type: ignore[arg-type]


def test_episode_config_takes_numpy_numbers_as_python_ones(tmp_path: Path) -> None:
    config = EpisodeConfig(object="bowl", pose=np.int64(0), scale=np.int64(1),
                           radius_m=np.float32(0.5), robot="free", settle=False, max_views=1)
    assert type(config.scale) is float and type(config.pose) is int  # the record is JSON
    assert type(config.radius_m) is float
    run_episode(config).write_json(tmp_path)  # written, not lost at the write
    assert [p.name for p in tmp_path.iterdir() if p.name.startswith(".tmp")] == []


def test_episode_config_accepts_seed_zero_and_rejects_unknown_robot() -> None:
    assert EpisodeConfig(object="bowl", pose=0, seed=0).seed == 0
    with pytest.raises(ConfigError, match="robot"):
        EpisodeConfig(object="bowl", pose=0, robot="ur5")


def test_bad_configuration_raises_before_the_episode(tmp_path: Path) -> None:
    with pytest.raises(UnknownObjectError, match="did you mean"):
        run_episode(EpisodeConfig(object="bwol", pose=0))
    with pytest.raises(ConfigError, match="0-9"):
        run_episode(EpisodeConfig(object="bowl", pose=12))
    with pytest.raises(ConfigError, match="pca"):
        run_episode(EpisodeConfig(object="bowl", pose=0, planner="nope"))
    with pytest.raises(MeshError, match="does not exist"):
        run_episode(EpisodeConfig(object=str(tmp_path / "missing.obj"), pose=0))


def test_an_episode_sees_millimetres_from_poses_on_the_arms_grid(pitcher: EpisodeResult) -> None:
    """#12: every view's camera position lies on the arm's 0.1 mm grid, its rotation is one."""
    from viewgrasp.robot.base import POSE_STEP_M

    assert pitcher.config.quantise
    for v in pitcher.view_records:
        T = np.asarray(v.T_world_cam)
        steps = T[:3, 3] / POSE_STEP_M
        np.testing.assert_allclose(steps, np.round(steps), atol=1e-6)
        np.testing.assert_allclose(T[:3, :3] @ T[:3, :3].T, np.eye(3), atol=1e-12)
