"""Grasp truth after an episode: settling in the state machine, verify_episode, the CLI."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import pytest

from viewgrasp import EpisodeConfig, read_episode, verify_episode
from viewgrasp.cli import main
from viewgrasp.state_machine import run_episode


@pytest.fixture(scope="module")
def mug_episode() -> Any:
    # The mug upright is graspable from the home view (1 view) in the report grid.
    return run_episode(EpisodeConfig(object="mug", pose=0, max_views=3))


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
    assert mug_episode.success, "the mug upright should give a grasp from the home view"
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

    monkeypatch.setattr(physics, "settle", lambda placed, *, seed: FellOff())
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
            "0",
            "--max-views",
            "2",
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
    assert main(["verify", str(path), "--no-lift"]) == 0
    out = capsys.readouterr().out
    assert "grasp lifted in physics: - (not_run)" in out


def test_cli_verify_of_a_missing_file_is_a_clear_error(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    assert main(["verify", str(tmp_path / "nope.json")]) == 2
    err = capsys.readouterr().err
    assert "cannot read episode file" in err and "Traceback" not in err
