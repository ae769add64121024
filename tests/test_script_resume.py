"""The benchmark scripts' resume files (benchmarks/journal.py, oracle.py's CSV): a killed
script's finished jobs are reused by the same settings and the same code only; and what else
oracle.py takes from earlier runs (its --witnesses folder) is of the detector and referee it
bounds with."""

from __future__ import annotations

import sys
from pathlib import Path

import pytest

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "benchmarks"))
import journal
import oracle


def test_a_journal_is_reused_by_the_same_settings_and_code_only(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    path, settings = tmp_path / "rows.partial.jsonl", {"objects": "report", "seed": 0}
    assert journal.finished(path, settings) == []
    with journal.appending(path, settings) as fh:
        journal.append(fh, {"object": "024_bowl", "pose": 0})
    with journal.appending(path, settings) as fh:
        journal.append(fh, {"object": "024_bowl", "pose": 1})
    assert journal.finished(path, settings) == [
        {"object": "024_bowl", "pose": 0},
        {"object": "024_bowl", "pose": 1},
    ]
    other = journal.finished(path, {**settings, "seed": 1})
    assert isinstance(other, str) and "other settings" in other and "'seed': 1" in other
    monkeypatch.setattr(journal, "source_digest", lambda: "0123456789abcdef")
    changed = journal.finished(path, settings)
    assert isinstance(changed, str) and "'source': '0123456789abcdef'" in changed


def test_the_oracles_csv_is_resumed_by_the_code_that_began_it_only(tmp_path: Path) -> None:
    from viewgrasp._version import source_digest

    out = tmp_path / "oracle.csv"
    side = oracle.check_source(out)  # nothing yet: nothing to refuse
    assert side.name == "oracle.csv.source"
    out.write_text("object,pose\n")
    side.write_text(source_digest() + "\n")
    oracle.check_source(out)
    side.write_text("0123456789abcdef\n")
    with pytest.raises(SystemExit, match=r"begun by other code \(source 0123456789abcdef"):
        oracle.check_source(out)


def _square(job: int) -> dict[str, int]:
    return {"job": job, "square": job * job}


def test_a_pool_run_computes_only_the_jobs_a_killed_run_left(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    path, settings = tmp_path / "rows.partial.jsonl", {"grid": "squares"}
    with journal.appending(path, settings) as fh:  # a run killed after two jobs
        journal.append(fh, {"job": 3, "square": 9})
        journal.append(fh, {"job": 1, "square": -1})  # not recomputed: read back as it is
    rows = journal.run_pool(
        path, settings, [1, 2, 3, 4], _square, key=lambda r: r["job"], job_key=lambda j: j,
        workers=1, describe=lambda r: f"job {r['job']}",
    )  # fmt: skip
    assert rows == [
        {"job": 1, "square": -1}, {"job": 2, "square": 4}, {"job": 3, "square": 9},
        {"job": 4, "square": 16},
    ]  # fmt: skip
    err = capsys.readouterr().err
    assert "resuming: 2 of 4 jobs" in err and "[3/4] job 2" in err and "[4/4] job 4" in err
    # Everything is in the journal now; another run reads it all back.
    assert len(journal.finished(path, settings)) == 4
    other = journal.run_pool(
        path, {"grid": "cubes"}, [1], _square, key=lambda r: r["job"], job_key=lambda j: j,
        workers=1, describe=str,
    )  # fmt: skip
    assert isinstance(other, str) and "other settings" in other


def test_a_run_killed_before_its_first_job_resumes_more_than_once(tmp_path: Path) -> None:
    path, settings = tmp_path / "rows.partial.jsonl", {"grid": "squares"}
    with journal.appending(path, settings):
        pass  # killed before any job finished: the settings line only
    for _ in range(2):
        with journal.appending(path, settings) as fh:
            journal.append(fh, {"job": 1, "square": 1})
    assert journal.finished(path, settings) == [{"job": 1, "square": 1}] * 2


def test_the_oracles_witnesses_are_of_the_bounded_detector_and_seat_line(tmp_path: Path) -> None:
    import contextlib
    import sqlite3

    import trimesh

    from viewgrasp.bench.grid import BenchmarkSettings, run_benchmark
    from viewgrasp.grasp.registry import DEFAULT_DETECTOR

    box = tmp_path / "box.stl"
    trimesh.creation.box(extents=(0.05, 0.03, 0.12)).export(box)
    bench = tmp_path / "bench"
    settings = BenchmarkSettings(verify=True, robot="free")
    run_benchmark(bench, objects=(str(box),), poses=(0,), planners=("fixed",), seeds=(0,),
                  settings=settings, workers=1, quiet=True)  # fmt: skip
    assert oracle.witness_views(str(bench), DEFAULT_DETECTOR) == {(str(box), 0, 0): 4}
    with pytest.raises(SystemExit, match=r"ran the detector '.*', the oracle bounds 'report'"):
        oracle.witness_views(str(bench), "report")
    with contextlib.closing(sqlite3.connect(bench / "results.sqlite")) as con:
        con.execute("UPDATE episodes SET episode_json = replace(episode_json,"
                    " '\"referee_seat_line\": \"best\"', '\"referee_seat_line\": \"centres\"')")
        con.commit()
    with pytest.raises(SystemExit, match=r"seat line 'centres', the oracle's stops are judged"):
        oracle.witness_views(str(bench), DEFAULT_DETECTOR)
