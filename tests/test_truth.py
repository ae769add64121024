"""Grasp truth after an episode: settling in the state machine, verify_episode, the CLI, and
the geometric check and lift of grasps built by hand on a box, with known answers."""

from __future__ import annotations

import dataclasses
import json
from pathlib import Path
from typing import Any

import numpy as np
import pytest
import trimesh

from clouds import hand_grasp
from viewgrasp import EpisodeConfig, read_episode, verify_episode
from viewgrasp._errors import ConfigError
from viewgrasp.cli import main
from viewgrasp.geometry import make_pose
from viewgrasp.grasp.base import Grasp
from viewgrasp.sim.objects import PlacedObject, placed_at, resolve_object
from viewgrasp.state_machine import run_episode
from viewgrasp.truth.geometric import REASONS, GeometricCheckConfig, TrueObject, check_grasp


@pytest.fixture(scope="module")
def mug_episode() -> Any:
    # The mug at pose 3 is graspable from the home view (1 view) in the report grid.
    return run_episode(EpisodeConfig(object="mug", pose=3, max_views=3, detector="report"))


def test_episode_settles_by_default_and_records_it(mug_episode: Any) -> None:
    assert mug_episode.settle["status"] in ("rest", "not_at_rest")
    assert mug_episode.transitions[0].state == "INIT"
    assert mug_episode.transitions[0].note == mug_episode.settle["status"]
    # The rest pose is the settled one: the mesh's lowest point on the table.
    assert mug_episode.rest_position_world != mug_episode.spawn_position_world
    data = mug_episode.to_dict()
    assert data["spawn_pose"]["position_world"] and data["rest_pose"]["position_world"]


def test_no_settle_keeps_the_static_placement() -> None:
    result = run_episode(EpisodeConfig(object="mug", pose=0, max_views=1, settle=False))
    assert result.settle == {}
    assert result.rest_position_world == result.spawn_position_world


def test_the_same_seed_settles_to_the_same_rest_pose() -> None:
    a = run_episode(EpisodeConfig(object="sugar_box", pose=5, max_views=1, seed=3))
    b = run_episode(EpisodeConfig(object="sugar_box", pose=5, max_views=1, seed=3))
    assert a.rest_quat_wxyz == b.rest_quat_wxyz
    assert a.rest_position_world == b.rest_position_world


def test_verify_episode_adds_both_checks_and_round_trips(mug_episode: Any, tmp_path: Path) -> None:
    assert mug_episode.success, "the mug at pose 3 should give a grasp from the home view"
    assert mug_episode.grasp_verified is None and mug_episode.grasp_lifted is None
    checked = verify_episode(mug_episode)
    assert isinstance(checked.grasp_verified, bool)
    assert isinstance(checked.grasp_lifted, bool)
    v = checked.verification
    assert v["verified_reason"] == ("ok" if checked.grasp_verified else v["geometric"]["reason"])
    assert v["lifted_reason"] and v["lift"]["lifted"] == checked.grasp_lifted
    assert v["geometric_ms"] >= 0 and v["lift_ms"] > 0
    back = read_episode(checked.write_json(tmp_path))
    assert back.grasp_verified == checked.grasp_verified
    assert back.grasp_lifted == checked.grasp_lifted
    # Re-checking the read-back record gives the same answers (deterministic).
    again = verify_episode(back)
    assert (again.grasp_verified, again.grasp_lifted) == (
        checked.grasp_verified,
        checked.grasp_lifted,
    )
    assert again.verification["lifted_reason"] == v["lifted_reason"]


def test_the_physics_shape_settles_and_lifts_and_is_recorded(
    mug_episode: Any, monkeypatch: pytest.MonkeyPatch, tmp_path: Path
) -> None:
    import viewgrasp.sim.physics as physics

    seen: list[tuple[Any, ...]] = []
    real = physics.collision_shape

    def spy(mesh: trimesh.Trimesh, **kw: Any) -> Any:
        seen.append((kw["resolution"], kw["concavity"], kw["max_vertices_per_hull"]))
        return real(mesh, **kw)

    monkeypatch.setattr(physics, "collision_shape", spy)
    config = dataclasses.replace(mug_episode.config, physics_shape="vhacd-fine")
    result = run_episode(config)
    assert seen and set(seen) == {(400_000, 0.0002, 256)}  # the settling's shape
    path = result.write_json(tmp_path)
    assert json.loads(path.read_text())["config"]["physics_shape"] == "vhacd-fine"
    assert "physics_shape" not in mug_episode.to_dict()["config"]  # the default: left out
    seen.clear()
    checked = verify_episode(read_episode(path))
    assert checked.config.physics_shape == "vhacd-fine" and checked.grasp is not None
    assert set(seen) == {(400_000, 0.0002, 256)}  # the lift's
    with pytest.raises(ConfigError, match="unknown physics shape 'exact'"):
        dataclasses.replace(mug_episode.config, physics_shape="exact")


def test_verify_without_a_grasp_says_so() -> None:
    result = run_episode(EpisodeConfig(object="knife", pose=0, max_views=1))
    assert not result.success
    checked = verify_episode(result)
    assert checked.grasp_verified is None and checked.grasp_lifted is None
    assert checked.verification["verified_reason"] == "no_grasp"


def test_an_object_that_falls_off_ends_as_settle_failed(monkeypatch: pytest.MonkeyPatch) -> None:
    import viewgrasp.sim.settle as physics

    class FellOff:
        status = "fell_off"

        def to_dict(self) -> dict[str, Any]:
            return {"status": "fell_off", "reason": "left the table at x = 1.2 m"}

    monkeypatch.setattr(physics, "settle", lambda placed, *, seed, config=None: FellOff())
    result = run_episode(EpisodeConfig(object="mug", pose=0))
    assert not result.success
    assert result.stop_reason == "settle_failed"
    assert "fell_off" in result.stop_detail and result.views == 0
    assert result.transitions[-1].state == "FAILED"


def test_cli_verify_and_run_verify(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    code = main(
        [
            "run",
            "--object",
            "mug",
            "--pose",
            "3",
            "--max-views",
            "2",
            "--detector",
            "report",
            "--verify",
            "--out",
            str(tmp_path),
        ]
    )
    out = capsys.readouterr().out
    assert code == 0
    assert "grasp verified on the true mesh:" in out and "grasp lifted in physics:" in out
    (path,) = tmp_path.glob("*.json")
    data = json.loads(path.read_text())
    assert isinstance(data["grasp_verified"], bool) and isinstance(data["grasp_lifted"], bool)
    held = data["grasp_verified"] and data["grasp_lifted"]
    assert ("holds: yes, after" in out) == held
    assert ("holds: no (the stop was wrong:" in out) == (not held)
    assert main(["verify", str(path), "--no-lift"]) == 0
    out = capsys.readouterr().out
    assert "grasp lifted in physics: - (not_run)" in out


def test_cli_verify_of_a_missing_file_is_a_clear_error(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    assert main(["verify", str(tmp_path / "nope.json")]) == 2
    err = capsys.readouterr().err
    assert "cannot read episode file" in err and "Traceback" not in err


# --- known answers on a 5 x 5 x 10 cm box -------------------------------------------------------
#
# The box stands on the table at (0.3, 0): x and y in 0.3 +- 0.025 / 0 +- 0.025, z in [0, 0.1].
# Grasps come from ``clouds.hand_grasp``: contacts width / 2 either side of the centre along the
# closing axis y, outward normals -y and +y, approach z (from above unless said otherwise).
# Panda boxes (GripperSpec.panda): the fingertips reach 7.2 mm past the grasp target, the palm
# starts 3.9 cm behind it.

BOX_CENTER = (0.3, 0.0, 0.05)
#: An antipodal squeeze across the box, 2.5 cm under its top (lower, the palm meets the top).
SQUEEZE = ((0.3, 0.0, 0.075), (1.0, 0.0, 0.0))


@pytest.fixture(scope="module")
def box_path(tmp_path_factory: pytest.TempPathFactory) -> Path:
    path = tmp_path_factory.mktemp("meshes") / "box_5x5x10cm.stl"
    trimesh.creation.box(extents=(0.05, 0.05, 0.10)).export(path)
    return path


@pytest.fixture(scope="module")
def box(box_path: Path) -> PlacedObject:
    return placed_at(resolve_object(str(box_path)), 0, make_pose(np.eye(3), BOX_CENTER))


@pytest.fixture(scope="module")
def box_truth(box: PlacedObject) -> TrueObject:
    return TrueObject(box.mesh_world)


def test_squeeze_across_the_box_passes_every_check(box_truth: TrueObject) -> None:
    check = check_grasp(hand_grasp(*SQUEEZE), box_truth)
    assert (check.ok, check.reason) == (True, "ok")
    assert check.contact_distance_a_m < 1e-6 and check.contact_distance_b_m < 1e-6
    assert check.cone_angle_a_deg == pytest.approx(0.0, abs=1e-3)
    assert check.cone_angle_b_deg == pytest.approx(0.0, abs=1e-3)
    assert check.true_width_m == pytest.approx(0.05, abs=1e-5)
    assert check.lowest_box_z_m == pytest.approx(0.075 - 0.0072, abs=2e-4)  # the fingertips
    assert (check.colliding_points, check.embedded_boxes) == (0, 0)


# (name, grasp, expected reason): each breaks exactly one test of check_grasp.
FAILING_GRASPS = [
    # 7 cm apart across the 5 cm box: both contacts 1 cm off the faces (tolerance 6 mm).
    (
        "contacts_in_the_air",
        hand_grasp(*SQUEEZE, width=0.07, opening=0.08),
        "contact_off_surface",
    ),
    # Both contacts on the +x face (y = -+0.015), closing along that face: the true normal +x
    # is 90 deg from each finger's push, outside the 26.6 deg cone.
    (
        "closing_along_a_face",
        hand_grasp((0.325, 0.0, 0.05), (0.0, 1.0, 0.0), approach=(1.0, 0.0, 0.0), width=0.03),
        "outside_friction_cone",
    ),
    # Top and bottom faces, along the 10 cm height: antipodal, but 10 cm > the 8 cm opening.
    (
        "along_the_10cm_height",
        hand_grasp(
            (0.3, 0.0, 0.05), (0.0, 0.0, 1.0), approach=(1.0, 0.0, 0.0), width=0.10, opening=0.08
        ),
        "too_wide",
    ),
    # The squeeze with the fingers opened 9 cm: wider than the Panda opens.
    ("opening_beyond_the_gripper", hand_grasp(*SQUEEZE, opening=0.09), "too_wide"),
    # The squeeze's contacts with the pose moved 6 cm aside: its closing line passes the box.
    (
        "pose_beside_its_contacts",
        hand_grasp(*SQUEEZE, origin=(0.3, 0.06, 0.075)),
        "misses_object",
    ),
    # The squeeze 5 mm above the table: the fingertips (7.2 mm past the target) are in it.
    (
        "fingertips_in_the_table",
        hand_grasp((0.3, 0.0, 0.005), (1.0, 0.0, 0.0)),
        "collides_with_table",
    ),
    # The squeeze at mid-height: the palm (3.9 cm behind the target) reaches into the top face.
    ("palm_in_the_top_face", hand_grasp((0.3, 0.0, 0.05), (1.0, 0.0, 0.0)), "collides_with_object"),
    # Closing 20 deg off the face normals: inside the 26.6 deg cone on the centre line, but the
    # flat pads meet the faces with opposite pad edges, 17 mm apart across the pads: the line
    # between those contacts is 36 deg off the normals.
    (
        "pads_20deg_off_the_faces",
        hand_grasp(
            (0.3, 0.0, 0.075),
            (float(np.sin(np.radians(20))), float(np.cos(np.radians(20))), 0.0),
            width=0.05 / float(np.cos(np.radians(20))),
            opening=0.08,
        ),
        "pads_not_seated",
    ),
]
#: Reasons the box alone cannot give, with the test that gives them.
OTHER_REASONS = {"approach_collides": "test_an_approach_through_a_shelf_above_collides"}


@pytest.mark.parametrize(
    ("name", "grasp", "reason"), FAILING_GRASPS, ids=[c[0] for c in FAILING_GRASPS]
)
def test_bad_grasps_fail_with_their_reason(
    box_truth: TrueObject, name: str, grasp: Grasp, reason: str
) -> None:
    check = check_grasp(grasp, box_truth)
    assert (check.ok, check.reason) == (False, reason), check
    # The tests run in order and stop at the first failure: later numbers are not measured.
    later = {
        "contact_off_surface": ("cone_angle_a_deg", "true_width_m", "lowest_box_z_m"),
        "outside_friction_cone": ("true_width_m", "lowest_box_z_m"),
        "too_wide": ("lowest_box_z_m", "colliding_points"),
        "misses_object": ("lowest_box_z_m", "colliding_points"),
        "collides_with_table": ("colliding_points", "embedded_boxes"),
        "collides_with_object": ("pad_angle_a_deg", "approach_colliding_points"),
        "pads_not_seated": ("approach_colliding_points", "approach_lowest_z_m"),
    }[reason]
    assert all(getattr(check, k) is None for k in later), check
    if name == "contacts_in_the_air":
        assert check.contact_distance_a_m == pytest.approx(0.01, abs=1e-5)
        assert check.contact_distance_b_m == pytest.approx(0.01, abs=1e-5)
    elif name == "closing_along_a_face":
        assert check.cone_angle_a_deg == pytest.approx(90.0, abs=1e-3)
        assert check.cone_angle_b_deg == pytest.approx(90.0, abs=1e-3)
    elif name == "along_the_10cm_height":
        assert check.true_width_m == pytest.approx(0.10, abs=1e-5)
    elif name == "opening_beyond_the_gripper":
        assert check.true_width_m == pytest.approx(0.05, abs=1e-5)  # the box itself fits
    elif name == "pose_beside_its_contacts":
        assert check.true_width_m == 0.0
    elif name == "fingertips_in_the_table":
        assert check.lowest_box_z_m == pytest.approx(0.005 - 0.0072, abs=2e-4)
    elif name == "pads_20deg_off_the_faces":
        assert check.cone_angle_a_deg == pytest.approx(20.0, abs=1e-3)
        assert check.pad_angle_a_deg == pytest.approx(36.3, abs=0.1)  # 20 + atan(17.4 / 59.5)
        assert check.pad_angle_b_deg == pytest.approx(36.3, abs=0.1)
        # Each pad meets its face along one edge: no line between them is straighter (the
        # referee's best line, the default), and the centres' line fails it as well.
        assert GeometricCheckConfig().seat_line == "best"
        centres = check_grasp(grasp, box_truth, config=GeometricCheckConfig(seat_line="centres"))
        assert (centres.ok, centres.reason) == (False, "pads_not_seated"), centres
    elif name == "palm_in_the_top_face":
        assert check.lowest_box_z_m is not None and check.lowest_box_z_m > 0.0
        assert check.colliding_points is not None and check.colliding_points > 100


def test_the_failing_grasps_cover_every_reason() -> None:
    assert {"ok"} | {reason for _, _, reason in FAILING_GRASPS} | set(OTHER_REASONS) == set(REASONS)
    assert all(name in globals() for name in OTHER_REASONS.values())


@pytest.fixture(scope="module")
def cylinder() -> trimesh.Trimesh:
    """A 6 cm wide, 12 cm tall cylinder standing at (0.3, 0) on the table."""
    mesh = trimesh.creation.cylinder(radius=0.03, height=0.12, sections=64)
    mesh.apply_translation((0.3, 0.0, 0.06))
    return mesh


def test_pads_seat_across_a_cylinder_but_not_on_a_bulge_beside_the_centre_line(
    cylinder: trimesh.Trimesh,
) -> None:
    # Across the cylinder at 9 cm, pads 8 cm apart: each pad meets a vertical line.
    grasp = hand_grasp((0.3, 0.0, 0.09), (0.0, 1.0, 0.0), width=0.06, opening=0.08)
    check = check_grasp(grasp, TrueObject(cylinder))
    assert (check.ok, check.reason) == (True, "ok"), check
    assert check.pad_angle_a_deg is not None and check.pad_angle_a_deg < 2.0
    assert check.seated_width_m == pytest.approx(0.06, abs=1e-4)
    # A 6 mm bump on the +y side, 12 mm beside the centre line (beyond the pad's 8.7 mm half
    # width, so the centre line still meets the cylinder): the pad's edge meets the bump's
    # flank, 33 deg up its slope, before it reaches the cylinder.
    bump = trimesh.creation.icosphere(subdivisions=3, radius=0.006)
    bump.apply_translation((0.3 + 0.012, 0.03, 0.09))
    bulged = TrueObject(trimesh.util.concatenate([cylinder, bump]))
    check = check_grasp(grasp, bulged, config=GeometricCheckConfig(seat_line="centres"))
    assert (check.ok, check.reason) == (False, "pads_not_seated"), check
    assert max(check.cone_angle_a_deg or 90.0, check.cone_angle_b_deg or 90.0) < 5.0  # centres
    assert check.pad_angle_a_deg is not None and check.pad_angle_a_deg < 10.0
    assert check.pad_angle_b_deg is not None and check.pad_angle_b_deg > 35.0
    assert check.seated_width_m is not None and check.seated_width_m > 0.064  # on the bump
    # The best line between the patches (the default) fails it too: the pad's edge rests on
    # the bump's slope.
    best = check_grasp(grasp, bulged)
    assert (best.ok, best.reason) == (False, "pads_not_seated"), best


def test_the_seat_line_between_patches_centres_or_the_best_across_a_thin_wall() -> None:
    # A wall 3 mm thick standing on the table, its +y face thickened by 1.5 mm from 2 mm under
    # the grasp's height up: pad a meets the whole flat -y face, pad b only the strip (the
    # rest of its face is 1.5 mm further, beyond the 1 mm seat tolerance). The centres' line
    # climbs ~4 mm over 4.5 mm; straight across, from a's patch to the strip, it is level.
    wall = trimesh.creation.box(extents=(0.06, 0.003, 0.06))
    wall.apply_translation((0.3, 0.0, 0.03))
    strip = trimesh.creation.box(extents=(0.06, 0.0015, 0.022))
    strip.apply_translation((0.3, 0.0015 + 0.00075, 0.038 + 0.011))
    truth = TrueObject(trimesh.util.concatenate([wall, strip]))
    grasp = hand_grasp((0.3, 0.00075, 0.04), (0.0, 1.0, 0.0), width=0.0045, opening=0.0245)
    centres = check_grasp(grasp, truth, config=GeometricCheckConfig(seat_line="centres"))
    assert (centres.ok, centres.reason) == (False, "pads_not_seated"), centres
    assert centres.pad_angle_a_deg is not None and centres.pad_angle_b_deg is not None
    assert min(centres.pad_angle_a_deg, centres.pad_angle_b_deg) > 30.0
    best = check_grasp(grasp, truth)  # the referee's default: the best line
    assert GeometricCheckConfig().seat_line == "best"
    assert (best.ok, best.reason) == (True, "ok"), best
    assert best.pad_angle_a_deg is not None and best.pad_angle_b_deg is not None
    assert max(best.pad_angle_a_deg, best.pad_angle_b_deg) < 1.0
    assert centres.seated_width_m == best.seated_width_m  # the same patches
    with pytest.raises(ConfigError, match="seat_line"):
        GeometricCheckConfig(seat_line="mean")  # type: ignore[arg-type]


def test_an_approach_through_a_shelf_above_collides(box_path: Path) -> None:
    # The top-down squeeze is clear where it stops (palm top at z = 0.206), but a 2 cm shelf
    # at z = 0.22-0.24 lies in the 10 cm the hand comes down through from the pre-grasp pose.
    box = trimesh.load(box_path, force="mesh")
    box.apply_translation(BOX_CENTER)
    shelf = trimesh.creation.box(extents=(0.2, 0.2, 0.02))
    shelf.apply_translation((0.3, 0.0, 0.23))
    check = check_grasp(hand_grasp(*SQUEEZE), TrueObject(trimesh.util.concatenate([box, shelf])))
    assert (check.ok, check.reason) == (False, "approach_collides"), check
    assert check.colliding_points == 0  # the grasp pose itself is clear
    assert check.approach_colliding_points is not None and check.approach_colliding_points > 100
    # Without the shelf the same sweep is clear, down to the fingertips' height.
    clear = check_grasp(hand_grasp(*SQUEEZE), TrueObject(box))
    assert (clear.approach_colliding_points, clear.approach_lowest_z_m) == (0, clear.lowest_box_z_m)


def _box_record(mug_episode: Any, box_path: Path, grasp: Grasp) -> Any:
    """The mug episode's record made into one of the box standing at BOX_CENTER with ``grasp``:
    verify_episode rebuilds everything from the object, scale, rest pose and grasp."""
    config = dataclasses.replace(mug_episode.config, object=str(box_path), scale=1.0)
    return dataclasses.replace(
        mug_episode,
        config=config,
        rest_quat_wxyz=(1.0, 0.0, 0.0, 0.0),
        rest_position_world=BOX_CENTER,
        grasp=grasp.to_dict(),
    )


def test_verify_episode_verifies_and_lifts_the_squeeze(mug_episode: Any, box_path: Path) -> None:
    checked = verify_episode(_box_record(mug_episode, box_path, hand_grasp(*SQUEEZE)))
    assert (checked.grasp_verified, checked.grasp_lifted) == (True, True)
    v = checked.verification
    assert (v["verified_reason"], v["lifted_reason"]) == ("ok", "lifted"), v["lift"]["detail"]
    assert v["geometric"]["true_width_m"] == pytest.approx(0.05, abs=1e-5)
    assert v["lift"]["object_rise_m"] >= 0.08  # LiftConfig.min_rise_m
    assert 0.045 < v["lift"]["finger_gap_m"] < 0.056  # the fingers hold the 5 cm box


def test_verify_episode_gives_the_geometric_reason(mug_episode: Any, box_path: Path) -> None:
    grasp = hand_grasp(*SQUEEZE, width=0.07, opening=0.08)  # contacts 1 cm off the faces
    checked = verify_episode(_box_record(mug_episode, box_path, grasp), lift=False)
    assert (checked.grasp_verified, checked.grasp_lifted) == (False, None)
    v = checked.verification
    assert (v["verified_reason"], v["lifted_reason"]) == ("contact_off_surface", "not_run")
    assert v["geometric"]["contact_distance_a_m"] == pytest.approx(0.01, abs=1e-5)
