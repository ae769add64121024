"""viz/rerun_export.py: an episode as a Rerun recording, read back chunk by chunk: each view's
step holds the entities it should."""

from __future__ import annotations

from collections import defaultdict
from pathlib import Path

import numpy as np
import pytest

from viewgrasp.cli import main
from viewgrasp.episode import EpisodeConfig, read_episode
from viewgrasp.state_machine import run_episode
from viewgrasp.viz.rerun_export import ENTITIES, export_rerun

rr = pytest.importorskip("rerun")


@pytest.fixture(scope="module")
def episode(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """Three views of the mug with the arm and info_gain (which records its candidates)."""
    config = EpisodeConfig(object="mug", pose=2, planner="info_gain", max_views=3)
    result = run_episode(config)
    assert result.views >= 2, result.stop_reason  # so that there are planned views to show
    return result.write_json(tmp_path_factory.mktemp("episode"))


def _steps(path: Path) -> dict[str, set[object]]:
    """Entity path -> the ``view`` steps it was logged at ("static" for static data)."""
    steps: dict[str, set[object]] = defaultdict(set)
    for chunk in rr.chunk.RrdReader(str(path)).stream():
        batch = chunk.to_record_batch()
        if "view" in batch.schema.names:
            steps[chunk.entity_path.lstrip("/")].update(batch.column("view").to_pylist())
        else:
            steps[chunk.entity_path.lstrip("/")].add("static")
    return steps


def _cleared(path: Path) -> dict[str, set[object]]:
    """Entity path -> the ``view`` steps at which it was cleared (``rr.Clear``)."""
    cleared: dict[str, set[object]] = defaultdict(set)
    for chunk in rr.chunk.RrdReader(str(path)).stream():
        batch = chunk.to_record_batch()
        if "view" in batch.schema.names and any("Clear" in n for n in batch.schema.names):
            cleared[chunk.entity_path.lstrip("/")].update(batch.column("view").to_pylist())
    return cleared


def test_each_view_is_a_step_with_its_entities(episode: Path, tmp_path: Path) -> None:
    result = read_episode(episode)
    cloud = dict(np.load(episode.with_suffix(".cloud.npz")))
    steps = _steps(export_rerun(result, cloud, tmp_path / "ep.rrd"))
    views = {r.view for r in result.view_records}
    assert len(views) == result.views >= 1
    assert steps["world/object"] == {"static"}
    for entity in ENTITIES:
        assert steps[entity] == views, entity
    seen = {r.view for r in result.view_records if r.fused_points > 0}
    assert steps["world/map/occupied"] == steps["world/map/unknown"] == seen
    links = [e for e in steps if e.startswith("world/arm/link")]
    assert len(links) >= 8 and all(steps[e] == views for e in links)
    # A target and candidates while it goes on (info_gain's, with its gains), cleared at the
    # last view (Rerun shows an entity's latest value): logged at every view.
    assert steps.get("world/next_target", set()) == views
    assert steps.get("world/candidates", set()) == views
    cleared = _cleared(export_rerun(result, cloud, tmp_path / "again.rrd"))
    assert cleared["world/next_target"] == cleared["world/candidates"] == {result.views}
    if result.grasp is not None:
        assert steps["world/grasp"] == {result.views}


def test_the_cli_writes_it(
    episode: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    out = tmp_path / "cli.rrd"
    assert main(["show", str(episode), "--rerun", str(out)]) == 0
    assert "Rerun recording written to" in capsys.readouterr().out
    assert out.stat().st_size > 10_000 and not out.with_name("cli.rrd.part").exists()


def test_an_output_that_is_the_input_or_cannot_be_written_is_refused(
    episode: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    import shutil

    copy = tmp_path / episode.name
    shutil.copy(episode, copy)
    shutil.copy(episode.with_suffix(".cloud.npz"), copy.with_suffix(".cloud.npz"))
    before = copy.read_bytes(), copy.with_suffix(".cloud.npz").read_bytes()
    for command in (
        ["show", str(copy), "--rerun", str(copy)],
        ["show", str(copy), "--rerun", str(copy.with_suffix(".cloud.npz"))],
        ["export", str(copy), "--mcap", str(copy)],
    ):
        assert main(command) == 2, command
        assert "would overwrite it" in capsys.readouterr().err
    assert (copy.read_bytes(), copy.with_suffix(".cloud.npz").read_bytes()) == before
    assert main(["export", str(copy), "--mcap", ""]) == 2
    assert "output path is empty" in capsys.readouterr().err
    # Rerun's file sink raises a RuntimeError where it cannot write: a clear error, exit 2.
    assert main(["show", str(copy), "--rerun", "/proc/viewgrasp_test.rrd"]) == 2
    err = capsys.readouterr().err
    assert "cannot write" in err and "Traceback" not in err
    not_episode = tmp_path / "other.json"
    not_episode.write_text('{"a": 1}')
    assert main(["show", str(not_episode), "--rerun", str(tmp_path / "x.rrd")]) == 2
    assert "not an episode record" in capsys.readouterr().err


def test_two_records_of_one_episode_are_two_recordings(episode: Path, tmp_path: Path) -> None:
    import dataclasses

    from viewgrasp.viz.rerun_export import _recording_id

    result = read_episode(episode)
    checked = dataclasses.replace(result, grasp_verified=True, grasp_lifted=True)
    assert _recording_id(result) != _recording_id(checked)
    assert f"seed {result.config.seed}" in _recording_id(result)
