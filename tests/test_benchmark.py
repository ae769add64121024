"""The benchmark: parsing, the durable results folder, resume, kill-and-resume, errors, summary,
and the process-pool and Ray backends. Tiny grids (max_views 3): the file runs in about a minute."""

from __future__ import annotations

import contextlib
import csv
import json
import os
import re
import shutil
import signal
import sqlite3
import statistics
import subprocess
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np
import pytest
import trimesh

from viewgrasp import (
    REPORT_OBJECTS,
    UnknownObjectError,
    read_episode,
    resolve_object,
)
from viewgrasp._errors import ConfigError
from viewgrasp.bench.grid import (
    BenchmarkSettings,
    Progress,
    _Store,
    build_grid,
    parse_int_range,
    parse_names,
    parse_objects,
    run_benchmark,
    stored_errors,
)
from viewgrasp.bench.results import (
    EPISODE_COLUMNS,
    MOTION_COLUMNS,
    BenchmarkError,
    format_table,
    io_errors,
    summarize,
    summarize_pooled,
    wilson_interval,
)
from viewgrasp.episode import cloud_path
from viewgrasp.grasp.registry import DEFAULT_DETECTOR
from viewgrasp.planners import PLANNERS

SETTINGS = BenchmarkSettings(max_views=3)
GRID: dict[str, Any] = {
    "objects": ("bowl", "mug"),
    "poses": (0, 1, 2),
    "planners": ("pca", "fixed"),
    "seeds": (0,),
}
TOTAL = 12


def _rows(folder: Path) -> list[dict[str, Any]]:
    with contextlib.closing(sqlite3.connect(folder / "results.sqlite")) as con:
        con.row_factory = sqlite3.Row
        return [dict(r) for r in con.execute("SELECT * FROM episodes")]


def _outcomes(folder: Path) -> dict[tuple[Any, ...], tuple[Any, ...]]:
    """(object, pose, planner, seed) -> (status, success, views, stop_reason)."""
    keys = ("object", "pose", "planner", "seed")
    values = ("status", "success", "views", "stop_reason")
    return {tuple(r[k] for k in keys): tuple(r[v] for v in values) for r in _rows(folder)}


def _count(folder: Path) -> int:
    path = folder / "results.sqlite"
    if not path.is_file():
        return 0
    try:
        with contextlib.closing(sqlite3.connect(path, timeout=1.0)) as con:
            return int(con.execute("SELECT COUNT(*) FROM episodes").fetchone()[0])
    except sqlite3.Error:  # the table is not created yet
        return 0


@pytest.fixture(scope="module")
def baseline(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """The 12-episode grid, run uninterrupted in this process."""
    out = tmp_path_factory.mktemp("baseline")
    run_benchmark(out, **GRID, settings=SETTINGS, workers=1, quiet=True)
    return out


# --- parsing ---------------------------------------------------------------------------------


def test_int_ranges_parse() -> None:
    assert parse_int_range("0-9") == tuple(range(10))
    assert parse_int_range("0,3,5") == (0, 3, 5)
    assert parse_int_range("2") == (2,)
    assert parse_int_range(" 0-2, 7 ,1") == (0, 1, 2, 7)
    assert parse_int_range("4-4") == (4,)
    assert parse_int_range("0-9", name="--poses", maximum=9)[-1] == 9


@pytest.mark.parametrize(
    ("text", "expected"),
    [
        ("3-1", "runs backwards; write '1-3'"),
        ("x", "'x' is not a whole number"),
        ("", "empty value"),
        ("1,,2", "empty value"),
        ("-1", "negative number"),
        ("1.5", "not a whole number"),
        ("0-12", "'0-12' is out of range; valid: 0-9"),
    ],
)
def test_malformed_ranges_are_refused(text: str, expected: str) -> None:
    with pytest.raises(ConfigError, match=r"^--poses: ") as info:
        parse_int_range(text, name="--poses", maximum=9)
    assert expected in str(info.value)


def test_seeds_x_names_the_flag_and_what_is_valid() -> None:
    with pytest.raises(ConfigError) as info:
        parse_int_range("x", name="--seeds")
    assert str(info.value).startswith("--seeds: ")
    assert "'0-9'" in str(info.value)


def test_object_sets_and_names() -> None:
    assert parse_objects("report") == tuple(resolve_object(n).name for n in REPORT_OBJECTS)
    ycb = parse_objects("ycb")
    assert len(ycb) > 70 and "024_bowl" in ycb and "duck" not in ycb
    assert parse_objects("mug, 025_mug,duck") == ("025_mug", "duck")  # aliases fold
    with pytest.raises(UnknownObjectError, match="did you mean"):
        parse_objects("bowl,bwol")
    with pytest.raises(ConfigError, match="empty object list"):
        parse_objects(" ")


def test_a_folder_or_a_pattern_stands_for_its_mesh_files(tmp_path: Path) -> None:
    import trimesh

    from viewgrasp import MeshError

    for name in ("b_box.stl", "a_box.obj", "c_box.PLY"):
        trimesh.creation.box((0.05, 0.04, 0.03)).export(tmp_path / name)
    (tmp_path / "notes.txt").write_text("not a mesh")
    (tmp_path / "sub").mkdir()
    in_order = tuple(str((tmp_path / n).resolve()) for n in ("a_box.obj", "b_box.stl", "c_box.PLY"))
    assert parse_objects(str(tmp_path)) == in_order
    assert parse_objects(f"mug,{tmp_path}/*.stl") == ("025_mug", in_order[1])
    assert parse_objects(f"{tmp_path},{tmp_path}/a_box.obj") == in_order  # each once
    with pytest.raises(MeshError, match="holds no mesh file"):
        parse_objects(str(tmp_path / "sub"))
    with pytest.raises(MeshError, match="matches no mesh file"):
        parse_objects(f"{tmp_path}/*.glb")
    with pytest.raises(MeshError, match="does not exist"):
        parse_objects(f"{tmp_path}/missing/")


def test_meshes_of_one_name_in_two_folders_keep_their_own_episodes(tmp_path: Path) -> None:
    import trimesh

    from viewgrasp.bench.results import object_labels, summarize

    for folder, size in (("a", (0.05, 0.04, 0.03)), ("b", (0.06, 0.05, 0.04))):
        (tmp_path / folder).mkdir()
        trimesh.creation.box(size).export(tmp_path / folder / "box.stl")
    objects = parse_objects(f"{tmp_path}/a,{tmp_path}/b,mug")
    labels = object_labels(objects)
    assert [labels[o] for o in objects] == ["a/box.stl", "b/box.stl", "025_mug"]
    assert object_labels([objects[0], "mug"])[objects[0]] == "box"  # no clash: the stem
    out = tmp_path / "bench"
    settings = BenchmarkSettings(max_views=1, settle=False, robot="free")
    run_benchmark(out, objects=objects[:2], poses=(0,), planners=("fixed",), seeds=(0,),
                  settings=settings, workers=1, quiet=True)  # fmt: skip
    files = sorted(p.name for p in (out / "episodes").glob("*.json"))
    assert len(files) == 2 and files[0] != files[1]
    assert all(f.startswith("box-") for f in files)
    text = (out / "summary.md").read_text()
    assert "a/box.stl" in text and "b/box.stl" in text
    assert len(summarize(out).cells) == 2


def test_planner_names() -> None:
    assert parse_names("pca,fixed,pca", PLANNERS) == ("pca", "fixed")
    message = r"unknown planner 'pcaa' \(did you mean 'pca'\?\); valid"
    with pytest.raises(ConfigError, match=message):
        parse_names("pcaa", PLANNERS)
    assert parse_names("random,info_gain", PLANNERS) == ("random", "info_gain")
    with pytest.raises(ConfigError, match="valid: pca, fixed, random"):
        parse_names("bfs", PLANNERS)
    with pytest.raises(ConfigError, match="unknown planner"):
        build_grid(["mug"], [0], ["pca", "nope"], [0], SETTINGS)
    with pytest.raises(ConfigError, match="no seeds"):
        build_grid(["mug"], [0], ["pca"], [], SETTINGS)
    with pytest.raises(ConfigError, match="pose"):
        build_grid(["mug"], [10], ["pca"], [0], SETTINGS)


def test_settings_validate_and_hash_stably() -> None:
    assert BenchmarkSettings().hash == BenchmarkSettings().hash
    assert BenchmarkSettings(step_deg=10).hash == BenchmarkSettings(step_deg=10.0).hash
    assert BenchmarkSettings(max_views=3).hash != BenchmarkSettings().hash
    assert BenchmarkSettings(**SETTINGS.to_dict()) == SETTINGS
    for bad in ({"max_views": 0}, {"detector": "x"}, {"radius_m": -1.0}, {"settle": "yes"}):
        with pytest.raises(ConfigError):
            BenchmarkSettings(**bad)
    # The physics shape: out of the settings at its default (folders before it resume), in
    # them otherwise, and checked.
    assert "physics_shape" not in BenchmarkSettings().to_dict()
    fine = BenchmarkSettings(physics_shape="vhacd-fine")
    assert fine.to_dict()["physics_shape"] == "vhacd-fine" and fine.hash != BenchmarkSettings().hash
    assert fine.episode_config("mug", 0, "fixed", 0).physics_shape == "vhacd-fine"
    with pytest.raises(ConfigError, match="physics shape 'fat'; valid: vhacd, vhacd-fine"):
        BenchmarkSettings(physics_shape="fat")
    with pytest.raises(ConfigError, match=r"physics shape \['vhacd'\]"):  # not a crash
        BenchmarkSettings(physics_shape=["vhacd"])  # type: ignore[arg-type]


def test_wilson_interval_known_values() -> None:
    assert wilson_interval(8, 10) == pytest.approx((0.490, 0.943), abs=5e-4)
    assert wilson_interval(0, 10) == pytest.approx((0.0, 0.278), abs=5e-4)
    assert wilson_interval(10, 10) == pytest.approx((0.722, 1.0), abs=5e-4)
    assert wilson_interval(34, 50) == pytest.approx((0.542, 0.792), abs=5e-4)
    assert wilson_interval(0, 0) == (0.0, 1.0)


# --- runs ------------------------------------------------------------------------------------


def test_a_grid_stores_one_row_per_key_and_the_summary_matches(baseline: Path) -> None:
    rows = _rows(baseline)
    assert len(rows) == len(_outcomes(baseline)) == TOTAL
    assert {r["object"] for r in rows} == {"024_bowl", "025_mug"}
    assert all(r["status"] == "ok" and r["traceback"] is None for r in rows)
    for r in rows:
        episode = read_episode(baseline / "episodes" / f"{r['object']}_pose{r['pose']}_"
                               f"{r['planner']}_seed{r['seed']}.json")  # fmt: skip
        assert (episode.success, episode.views, episode.stop_reason) == (
            bool(r["success"]), r["views"], r["stop_reason"])  # fmt: skip
        assert json.loads(r["episode_json"])["views"] == r["views"]
        cloud = np.load(cloud_path(baseline / "episodes" / episode.file_name()))
        assert cloud["points_world"].shape == (episode.view_records[-1].fused_points, 3)
        assert r["ms_per_view"] > 0 and r["wall_time_s"] > 0
    summary = summarize(baseline)
    assert [g.planner for g in summary.planners] == ["pca", "fixed"]
    assert len(summary.cells) == 4
    for group in (*summary.planners, *summary.cells):
        mine = [r for r in rows if r["planner"] == group.planner]
        mine = [r for r in mine if group.object in ("all", r["object"])]
        wins = sorted(r["views"] for r in mine if r["success"])
        assert group.episodes == len(mine) and group.errors == 0
        assert group.successes == len(wins)
        assert group.ci95 == wilson_interval(len(wins), len(mine))
        assert sum(group.views_hist.values()) == len(wins)
        assert sum(group.failures.values()) == len(mine) - len(wins)
        if wins:
            assert group.mean_views == pytest.approx(sum(wins) / len(wins))
            assert group.median_views == statistics.median(wins)
        assert group.verified == group.lifted == (0, 0)  # verify is off
    with open(baseline / "episodes.csv") as fh:
        table = list(csv.DictReader(fh))
    assert tuple(table[0]) == (*EPISODE_COLUMNS, *MOTION_COLUMNS) and len(table) == TOTAL
    for row in table:  # the arm's cost of motion, per episode
        assert float(row["joint_path_rad"]) > 0 and float(row["planning_s"]) > 0
        assert int(row["unreachable_moves"]) == int(row["stop_reason"] == "unreachable")
    assert (baseline / "summary.csv").read_text().startswith("planner,object,episodes,errors")
    assert "| pca | all |" in (baseline / "summary.md").read_text()
    text = format_table(summary)
    assert "95% CI" in text and "024_bowl" in text and "max_views=3" in text


def test_resume_refuses_episodes_of_other_code_unless_told(tmp_path: Path, baseline: Path) -> None:
    """The folder records the code that ran it (``source_digest``, also in every episode's
    versions); resuming with other code would mix their numbers, so it is refused by name."""
    from viewgrasp._version import source_digest

    out = tmp_path / "bench"
    shutil.copytree(baseline, out)
    meta = json.loads((out / "benchmark.json").read_text())
    assert meta["source"] == source_digest() and len(source_digest()) == 16
    episode = json.loads(_rows(out)[0]["episode_json"])
    assert episode["versions"]["source"] == source_digest()
    (out / "benchmark.json").write_text(json.dumps({**meta, "source": "0123456789abcdef"}))
    with pytest.raises(BenchmarkError, match=r"12 episode\(s\) run by other code \(source 0123"):
        run_benchmark(out, **GRID, settings=SETTINGS, workers=1, resume=True, quiet=True)
    before = _outcomes(out)
    run_benchmark(out, **GRID, settings=SETTINGS, workers=1, resume=True, other_code=True,
                  quiet=True)  # fmt: skip
    assert _outcomes(out) == before  # nothing was missing, nothing ran again
    assert json.loads((out / "benchmark.json").read_text())["source"] == source_digest()


def test_resume_runs_only_what_is_missing(tmp_path: Path, baseline: Path) -> None:
    out = tmp_path / "bench"
    run_benchmark(out, **{**GRID, "poses": (0,)}, settings=SETTINGS, workers=1, quiet=True)
    first = {(r["object"], r["pose"], r["planner"]): r["finished_at"] for r in _rows(out)}
    assert len(first) == 4
    with pytest.raises(BenchmarkError, match=r"already holds 4 finished episode\(s\).*--resume"):
        run_benchmark(out, **GRID, settings=SETTINGS, workers=1, quiet=True)
    seen: list[Progress] = []
    run_benchmark(out, **GRID, settings=SETTINGS, workers=1, resume=True, progress=seen.append)
    assert len(seen) == TOTAL - 4 and seen[0].done == 5 and seen[-1].done == TOTAL
    assert all(p.total == TOTAL for p in seen)
    again = {(r["object"], r["pose"], r["planner"]): r["finished_at"] for r in _rows(out)}
    assert all(again[k] == v for k, v in first.items())  # not run again
    assert _outcomes(out) == _outcomes(baseline)
    seen.clear()
    run_benchmark(out, **GRID, settings=SETTINGS, resume=True, progress=seen.append)
    assert seen == []  # nothing left


def test_other_settings_are_refused_naming_them(tmp_path: Path) -> None:
    out = tmp_path / "bench"
    one = {**GRID, "objects": ("mug",), "poses": (0,), "planners": ("pca",)}
    run_benchmark(out, **one, settings=SETTINGS, workers=1, quiet=True)
    other = BenchmarkSettings(max_views=2, detector="report")
    for resume in (False, True):
        with pytest.raises(BenchmarkError) as info:
            run_benchmark(out, **one, settings=other, workers=1, resume=resume, quiet=True)
        message = str(info.value)
        assert "other settings" in message and str(out) in message
        assert "max_views: 3 there, 2 asked" in message
        assert f"detector: '{DEFAULT_DETECTOR}' there, 'report' asked" in message
        assert "settle" not in message
    assert len(_rows(out)) == 1


def _live_in_group(pgid: int) -> list[int]:
    """Processes of a process group that are not zombies (Linux /proc)."""
    live = []
    for entry in Path("/proc").iterdir():
        with contextlib.suppress(OSError, ValueError, IndexError):
            fields = (entry / "stat").read_text().rsplit(")", 1)[1].split()
            if int(fields[2]) == pgid and fields[0] != "Z":
                live.append(int(entry.name))
    return live


def _signalled_run(out: Path, signum: int) -> int:
    """Start the grid in a subprocess (2 workers), send its parent ``signum`` once two episodes
    are stored, and return how many are stored when it has ended and its workers with it."""
    code = (  # SIGINT as a terminal sends it, also when this runs in a background job
        "import signal\nsignal.signal(signal.SIGINT, signal.default_int_handler)\n"
        "from viewgrasp.bench.grid import BenchmarkSettings, run_benchmark\n"
        f"run_benchmark({str(out)!r}, **{GRID!r}, settings=BenchmarkSettings(max_views=3),"
        " workers=2, quiet=True)\n"
    )
    proc = subprocess.Popen([sys.executable, "-c", code], start_new_session=True)
    try:
        deadline = time.monotonic() + 120
        while _count(out) < 2:
            assert proc.poll() is None, "the benchmark ended before the signal"
            assert time.monotonic() < deadline, "no episode finished within 120 s"
            time.sleep(0.02)
        os.kill(proc.pid, signum)  # the parent only, as `kill` or `timeout -s INT` sends it
        assert proc.wait(timeout=60) != 0
        stored = _count(out)
        if Path("/proc/self/stat").exists():  # the pool's workers end with their parent
            deadline = time.monotonic() + 10
            while _live_in_group(proc.pid) and time.monotonic() < deadline:
                time.sleep(0.1)
            assert _live_in_group(proc.pid) == []
    finally:
        with contextlib.suppress(ProcessLookupError):
            os.killpg(proc.pid, signal.SIGKILL)
    return stored


def test_sigkill_loses_nothing_and_resume_equals_an_uninterrupted_run(
    tmp_path: Path, baseline: Path
) -> None:
    out = tmp_path / "killed"
    stored = _signalled_run(out, signal.SIGKILL)
    assert 2 <= stored < TOTAL
    seen: list[Progress] = []
    run_benchmark(out, **GRID, settings=SETTINGS, workers=1, resume=True, progress=seen.append)
    assert len(seen) == TOTAL - stored
    assert len(_rows(out)) == TOTAL  # no duplicates
    assert _outcomes(out) == _outcomes(baseline)
    assert len(list((out / "episodes").glob("*.json"))) == TOTAL


def test_ctrl_c_leaves_no_worker_behind_and_resume_equals_an_uninterrupted_run(
    tmp_path: Path, baseline: Path
) -> None:
    # Ctrl-C does not wait for the episodes in flight: their workers are ended with the
    # interrupted run (none of theirs was stored), and --resume runs them again.
    out = tmp_path / "interrupted"
    stored = _signalled_run(out, signal.SIGINT)
    assert 2 <= stored <= TOTAL
    run_benchmark(out, **GRID, settings=SETTINGS, workers=1, resume=True, quiet=True)
    assert len(_rows(out)) == TOTAL
    assert _outcomes(out) == _outcomes(baseline)


def test_an_episode_that_raises_is_an_error_row_and_the_batch_goes_on(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    broken = tmp_path / "broken.obj"
    broken.write_text("this is not a mesh\n")  # resolves as a path, fails to load in the worker
    out = tmp_path / "bench"
    grid = {"objects": ("mug", str(broken)), "poses": (0,), "planners": ("pca",), "seeds": (0, 1)}
    summary = run_benchmark(out, **grid, settings=SETTINGS, workers=2)
    *lines, last = capsys.readouterr().err.splitlines()
    assert len(lines) == 4 and all(re.match(r"\[\d/4\] ", line) for line in lines)
    assert "episodes/s" in lines[0] and " left" in lines[0] and "2 error(s)" in lines[-1]
    shown = [line for line in lines if "broken pose 0 pca seed" in line]
    assert len(shown) == 2 and all("ERROR" in line and "MeshError" in line for line in shown)
    assert last.startswith("2 episode(s) raised") and "--errors" in last
    assert "--retry-errors" in last
    errors = stored_errors(out)
    names = sorted((Path(k.object).name, k.seed) for k, _ in errors)
    assert names == [("broken.obj", 0), ("broken.obj", 1)]
    assert all("Traceback" in text and "broken.obj" in text for _, text in errors)
    rows = {(Path(r["object"]).name, r["seed"]): r for r in _rows(out)}
    assert {k: r["status"] for k, r in rows.items()} == {
        ("025_mug", 0): "ok", ("025_mug", 1): "ok",
        ("broken.obj", 0): "error", ("broken.obj", 1): "error",
    }  # fmt: skip
    error = rows[("broken.obj", 0)]
    assert "Traceback" in error["traceback"] and "broken.obj" in error["traceback"]
    assert error["episode_json"] is None and error["success"] == 0 and error["views"] is None
    group = summary.planners[0]
    assert (group.episodes, group.errors) == (2, 2) and "error" not in group.failures
    finished = {k: r["finished_at"] for k, r in rows.items()}
    capsys.readouterr()
    run_benchmark(out, **grid, settings=SETTINGS, workers=2, resume=True)
    assert {(Path(r["object"]).name, r["seed"]): r["finished_at"] for r in _rows(out)} == finished
    # A plain resume keeps the error rows and says how to run them again.
    assert "2 stored episode(s) of this grid raised and were not run again" in (
        capsys.readouterr().err
    )
    trimesh.creation.box(extents=(0.05, 0.05, 0.1)).export(broken)  # fixed: retry the errors
    run_benchmark(out, **grid, settings=SETTINGS, resume=True, retry_errors=True, quiet=True)
    assert [r["status"] for r in _rows(out)] == ["ok"] * 4
    assert capsys.readouterr().err == ""  # quiet


def test_unwritable_folder_and_full_disk_are_clear_errors(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    blocker = tmp_path / "a_file"
    blocker.write_text("")
    one = {**GRID, "objects": ("mug",), "planners": ("pca",)}
    with pytest.raises(BenchmarkError, match=r"cannot write benchmark results to .*a_file"):
        run_benchmark(blocker / "bench", **one, settings=SETTINGS, workers=1, quiet=True)
    original, calls = _Store.insert, []

    def full_after_one(self: _Store, row: dict[str, Any]) -> None:
        calls.append(row)
        if len(calls) == 2:
            with io_errors(self.folder):
                raise sqlite3.OperationalError("database or disk is full")
        original(self, row)

    monkeypatch.setattr(_Store, "insert", full_after_one)
    out = tmp_path / "bench"
    with pytest.raises(BenchmarkError) as info:
        run_benchmark(out, **one, settings=SETTINGS, workers=1, quiet=True)
    assert str(out) in str(info.value) and "disk is full" in str(info.value)
    assert "--resume" in str(info.value)
    assert len(_rows(out)) == 1  # the finished episode is kept
    monkeypatch.setattr(_Store, "insert", original)
    run_benchmark(out, **one, settings=SETTINGS, workers=1, resume=True, quiet=True)
    assert len(_rows(out)) == 3


def test_summary_of_a_folder_without_results_is_a_clear_error(tmp_path: Path) -> None:
    with pytest.raises(BenchmarkError, match=r"no benchmark results in .*viewgrasp benchmark"):
        summarize(tmp_path)
    # A copy of the summary files (the README's docs/benchmark): not "run the benchmark into
    # it", which would overwrite them, but where its summary is and how to compute one again.
    copied = Path(__file__).parents[1] / "docs" / "benchmark"
    with pytest.raises(BenchmarkError, match=r"a benchmark's summary .*summary\.md.*into a new"):
        summarize(copied)


def test_folders_of_two_seeds_pool_into_one_summary(tmp_path: Path, baseline: Path) -> None:
    seed1 = tmp_path / "seed1"
    grid = {**GRID, "objects": ("bowl",), "poses": (0,), "seeds": (1,)}
    run_benchmark(seed1, **grid, settings=SETTINGS, workers=1, quiet=True)
    pooled = summarize_pooled([baseline, seed1])
    assert len(pooled.rows) == TOTAL + 2
    assert {int(r["seed"]) for r in pooled.rows} == {0, 1}
    parts = (summarize(baseline), summarize(seed1))
    for group in pooled.planners:
        mine = [next(g for g in part.planners if g.planner == group.planner) for part in parts]
        assert group.episodes == sum(g.episodes for g in mine)
        assert group.successes == sum(g.successes for g in mine)
    assert pooled.pooled_from == (baseline, seed1)
    assert format_table(pooled).startswith(f"benchmarks pooled {baseline}, {seed1}:")
    # Feasibility: the folders' bounds together; a key none of them covers is unknown.
    first = tmp_path / "seed0"
    shutil.copytree(baseline, first)
    keys = sorted({(r["object"], int(r["pose"])) for r in _rows(first)})
    lines = [f"{o},{p},0,{p == 0}" for o, p in keys]
    (first / "feasible.csv").write_text("object,pose,seed,feasible\n" + "\n".join(lines) + "\n")
    assert all(g.feasible is None for g in summarize_pooled([first, seed1]).planners)
    (seed1 / "feasible.csv").write_text("object,pose,seed,feasible\n024_bowl,0,1,True\n")
    both = summarize_pooled([first, seed1])
    assert [g.feasible for g in both.planners] == [2 + 1, 2 + 1]  # pose 0 of bowl and mug; seed 1
    # A stale bound in another folder that disagrees on a key is refused, not silently taken.
    (seed1 / "feasible.csv").write_text("object,pose,seed,feasible\n024_bowl,0,0,False\n")
    with pytest.raises(BenchmarkError, match=r"disagree on 024_bowl pose 0 seed 0 \(False here"):
        summarize_pooled([first, seed1])
    with pytest.raises(BenchmarkError, match="is in both"):
        summarize_pooled([baseline, baseline])
    other = tmp_path / "other"
    run_benchmark(other, **grid, settings=BenchmarkSettings(max_views=2), workers=1, quiet=True)
    differ = r"settings differ \(max_views: 3 in the first, 2 in this one\)"
    with pytest.raises(BenchmarkError, match=differ):
        summarize_pooled([seed1, other])


def test_ray_missing_is_a_clear_error(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setitem(sys.modules, "ray", None)  # import ray raises ImportError
    one = {**GRID, "objects": ("mug",), "poses": (0,), "planners": ("pca",)}
    with pytest.raises(BenchmarkError, match=r"pip install 'viewgrasp\[ray\]'"):
        run_benchmark(tmp_path, **one, settings=SETTINGS, backend="ray", quiet=True)


def test_ray_backend_on_a_local_instance(tmp_path: Path, baseline: Path) -> None:
    ray = pytest.importorskip("ray")
    ray.init(num_cpus=2, include_dashboard=False)
    try:
        out = tmp_path / "ray"
        one = {**GRID, "poses": (0, 1), "planners": ("pca",)}
        summary = run_benchmark(out, **one, settings=SETTINGS, backend="ray", quiet=True)
        assert ray.is_initialized()  # the test's instance is left running
    finally:
        ray.shutdown()
    expected = {k: v for k, v in _outcomes(baseline).items() if k[1] in (0, 1) and k[2] == "pca"}
    assert _outcomes(out) == expected
    assert sum(g.episodes for g in summary.planners) == 4


def test_a_folder_from_before_the_motion_columns_is_migrated_and_summarized(
    tmp_path: Path, baseline: Path
) -> None:
    """A results.sqlite written before MOTION_COLUMNS existed: its rows still summarize (with no
    motion means), and opening it to resume adds the columns."""
    folder = tmp_path / "old"
    folder.mkdir()
    old_sql = re.sub(r"\s+", " ", _OLD_TABLE_SQL)
    with contextlib.closing(sqlite3.connect(folder / "results.sqlite")) as con, con:
        con.execute(old_sql)
        con.execute(
            "INSERT INTO episodes (object, pose, planner, seed, settings_hash, status, success,"
            " views, stop_reason, wall_time_s, ms_per_view, finished_at) VALUES"
            " ('024_bowl', 0, 'pca', 0, 'h', 'ok', 1, 2, 'grasp_found', 1.0, 20.0, 'now')"
        )
    summary = summarize(folder)
    assert summary.planners[0].successes == 1 and summary.planners[0].motion == {}
    assert "motion and occlusion" not in format_table(summary)
    _Store(folder).close()
    with contextlib.closing(sqlite3.connect(folder / "results.sqlite")) as con:
        have = {row[1] for row in con.execute("PRAGMA table_info(episodes)")}
    assert set(MOTION_COLUMNS) <= have
    # A folder written now has them, and the table shows them.
    table = format_table(summarize(baseline))
    assert "motion and occlusion" in table and "joint path (rad)" in table


_OLD_TABLE_SQL = """CREATE TABLE episodes (
    object TEXT NOT NULL, pose INTEGER NOT NULL, planner TEXT NOT NULL, seed INTEGER NOT NULL,
    settings_hash TEXT NOT NULL, status TEXT NOT NULL, success INTEGER, views INTEGER,
    stop_reason TEXT, grasp_verified INTEGER, grasp_lifted INTEGER, wall_time_s REAL,
    ms_per_view REAL, episode_json TEXT, traceback TEXT, finished_at TEXT NOT NULL,
    PRIMARY KEY (object, pose, planner, seed, settings_hash))"""


def test_holds_and_precision_count_grasps_that_verified_and_lifted() -> None:
    from viewgrasp.bench.results import _group

    def row(success: bool, views: int, verified: bool | None, lifted: bool | None) -> dict:
        reason = "grasp_found" if success else "view_limit"
        return {
            "status": "ok",
            "success": success,
            "views": views,
            "stop_reason": reason,
            "grasp_verified": verified,
            "grasp_lifted": lifted,
            "ms_per_view": 10.0,
        }

    rows = [
        row(True, 2, True, True),
        row(True, 4, True, True),
        row(True, 1, True, False),  # found, verified, dropped in the lift: not a hold
        row(True, 3, False, True),  # lifted, but not on the true mesh: not a hold
        row(False, 10, None, None),
    ]
    g = _group("fixed", "all", rows, verified_run=True)
    assert (g.successes, g.holds, g.episodes) == (4, 2, 5)
    assert g.precision == pytest.approx(0.5)
    assert g.mean_views_to_hold == pytest.approx(3.0)
    unchecked = _group("fixed", "all", rows, verified_run=False)
    assert unchecked.holds is None and unchecked.precision is None


def test_holds_over_feasible_episodes() -> None:
    from viewgrasp.bench.results import _group

    def row(pose: int, held: bool, feasible: bool | None) -> dict:
        return {
            "status": "ok", "success": True, "views": 2, "stop_reason": "grasp_found",
            "grasp_verified": held, "grasp_lifted": held, "ms_per_view": 10.0,
            "pose": pose, "feasible": feasible,
        }  # fmt: skip

    rows = [row(0, True, True), row(1, False, True), row(2, False, False), row(3, True, False)]
    g = _group("fixed", "all", rows, verified_run=True)
    # Pose 3 held where the bound found none: it counts in all episodes, not over feasible.
    assert (g.holds, g.episodes, g.holds_feasible, g.feasible) == (2, 4, 1, 2)
    unknown = _group("fixed", "all", [*rows, row(4, True, None)], verified_run=True)
    assert (unknown.feasible, unknown.holds_feasible) == (None, None)  # not every pose known


def test_a_feasibility_file_joins_the_summary_and_bad_ones_are_clear_errors(
    tmp_path: Path, baseline: Path
) -> None:
    from viewgrasp.bench.results import (
        FEASIBILITY_FILE,
        BenchmarkError,
        format_table,
        read_feasibility,
        write_summary,
    )

    folder = tmp_path / "bench"
    shutil.copytree(baseline, folder)
    rows = write_summary(folder).rows
    lines = ["object,pose,seed,feasible"]
    lines += [f"{r['object']},{r['pose']},{r['seed']},{r['pose'] % 2 == 0}" for r in rows]
    (folder / FEASIBILITY_FILE).write_text("\n".join(lines) + "\n")
    summary = write_summary(folder)
    expected = sum(1 for r in summary.rows if r["pose"] % 2 == 0 and r["planner"] == "pca")
    pca = next(g for g in summary.planners if g.planner == "pca")
    assert pca.feasible == expected
    assert "holds / feasible" in format_table(summary)
    assert "feasible" in (folder / "episodes.csv").read_text().splitlines()[0]
    bad = tmp_path / "bad.csv"
    bad.write_text("object,pose,feasible\nmug,0,True\n")
    with pytest.raises(BenchmarkError, match="no column seed"):
        read_feasibility(bad)
    bad.write_text("object,pose,seed,feasible\nmug,0,0,yes\n")
    with pytest.raises(BenchmarkError, match="line 2: feasible must be True or False"):
        read_feasibility(bad)
    with pytest.raises(BenchmarkError, match="cannot read the feasibility file"):
        read_feasibility(tmp_path / "missing.csv")


def test_a_feasibility_table_says_which_seat_line_judged_it(tmp_path: Path) -> None:
    from viewgrasp.bench.results import (
        BenchmarkError,
        feasibility_seat_lines,
        read_feasibility,
        write_feasibility,
    )

    table = tmp_path / "t.csv"
    write_feasibility(table, {("025_mug", 1, 0): True, ("025_mug", 0, 0): False}, "best")
    assert table.read_text().splitlines() == [
        "object,pose,seed,feasible,seat_line", "025_mug,0,0,False,best", "025_mug,1,0,True,best",
    ]  # fmt: skip
    assert read_feasibility(table) == {("025_mug", 0, 0): False, ("025_mug", 1, 0): True}
    assert feasibility_seat_lines(table) == {"best"}
    # A table made before the column, or a row without a line: the centres' line of that time.
    table.write_text("object,pose,seed,feasible\n025_mug,0,0,True\n")
    assert feasibility_seat_lines(table) == {"centres"}
    table.write_text("object,pose,seed,feasible,seat_line\nmug,0,0,True,best\nmug,1,0,True,\n")
    assert feasibility_seat_lines(table) == {"best", "centres"}
    table.write_text("object,pose,seed,feasible,seat_line\n")
    assert feasibility_seat_lines(table) == set()  # no rows: any line fits
    with pytest.raises(ConfigError, match="seat_line must be one of centres, best"):
        write_feasibility(table, {}, "axis")
    table.write_text("object,pose,seed,feasible,seat_line\nmug,0,0,True,axis\n")
    with pytest.raises(BenchmarkError, match="seat_line 'axis' is not a referee's line"):
        feasibility_seat_lines(table)


def test_all_planners_and_the_paired_comparison(tmp_path: Path) -> None:
    from viewgrasp.bench.results import GroupSummary, Summary, paired_comparisons

    assert parse_names("all", PLANNERS) == tuple(PLANNERS)
    assert parse_names("fixed,all", PLANNERS)[0] == "fixed"

    def row(planner: str, pose: int, held: bool) -> dict:
        return {
            "planner": planner, "object": "mug", "pose": pose, "seed": 0, "status": "ok",
            "success": held, "grasp_verified": held, "grasp_lifted": held,
        }  # fmt: skip

    # fixed holds on poses 0-5, random on 0-1 and 6-9: 4 discordant pairs each way, then 0-9.
    rows = [row("fixed", k, k < 6) for k in range(10)]
    rows += [row("random", k, k < 2 or k >= 6) for k in range(10)]
    rows += [row("info_gain", k, True) for k in range(10)]

    def group(planner: str) -> GroupSummary:
        holds = sum(r["success"] for r in rows if r["planner"] == planner)
        return GroupSummary(planner, "all", 10, 0, holds, (0.0, 1.0), None, None, {}, {}, None,
                            (0, 0), (0, 0), holds=holds)  # fmt: skip

    summary = Summary(tmp_path, {}, tuple(group(p) for p in ("fixed", "random", "info_gain")),
                      (), tuple(rows))  # fmt: skip
    by = {c.planner: c for c in paired_comparisons(summary)}
    assert by["random"].reference == "fixed"
    assert (by["random"].only_reference, by["random"].only_planner) == (4, 4)
    assert by["random"].difference == 0.0 and by["random"].p_value == pytest.approx(1.0)
    # info_gain holds where fixed did not on 4 poses, never the other way: p = 2 / 2^4.
    assert (by["info_gain"].only_reference, by["info_gain"].only_planner) == (0, 4)
    assert by["info_gain"].difference == pytest.approx(0.4)
    assert by["info_gain"].p_value == pytest.approx(0.125)
    with pytest.raises(BenchmarkError, match="reference planner 'pca' did not run"):
        paired_comparisons(summary, reference="pca")


def test_an_episode_that_held_is_a_witness_of_feasibility(tmp_path: Path, baseline: Path) -> None:
    from viewgrasp.bench.results import FEASIBILITY_FILE, summarize

    folder = tmp_path / "bench"
    shutil.copytree(baseline, folder)
    rows = summarize(folder).rows
    first = rows[0]
    lines = ["object,pose,seed,feasible"]
    lines += [f"{r['object']},{r['pose']},{r['seed']},False" for r in rows]
    (folder / FEASIBILITY_FILE).write_text("\n".join(lines) + "\n")
    assert all(r["feasible"] is False for r in summarize(folder).rows)
    # Mark one episode as a grasp that verified and lifted: its object and pose become feasible
    # for every planner, whatever the bound said.
    with contextlib.closing(sqlite3.connect(folder / "results.sqlite")) as con:
        con.execute(
            "UPDATE episodes SET success = 1, grasp_verified = 1, grasp_lifted = 1"
            " WHERE object = ? AND pose = ? AND seed = ? AND planner = ?",
            (first["object"], first["pose"], first["seed"], first["planner"]),
        )
        con.commit()
    same = [
        r["feasible"]
        for r in summarize(folder).rows
        if (r["object"], r["pose"], r["seed"]) == (first["object"], first["pose"], first["seed"])
    ]
    assert len(same) >= 2 and all(same)  # every planner's episode of that pose
    where = (first["object"], first["pose"])
    others = [r for r in summarize(folder).rows if (r["object"], r["pose"]) != where]
    assert others and not any(r["feasible"] for r in others)


def test_the_progress_line_rounds_the_time_left_to_whole_seconds() -> None:
    def left(eta_s: float) -> str:
        line = Progress(done=2, total=100, errors=0, rate_per_s=0.41, eta_s=eta_s, last="x").line()
        return line.split(", ")[-1]

    assert left(239.6) == "4 min 00 s left"  # not "3 min 60 s"
    assert left(59.4) == "0 min 59 s left" and left(0.0) == "0 min 00 s left"
    assert left(3725.0) == "62 min 05 s left"
    assert left(-3.0) == "0 min 00 s left"
    assert left(float("nan")) == left(float("inf")) == "an unknown time left"


def _thread_settings(_: int) -> tuple[int, str | None, str | None]:
    """What a pool worker runs with: its process id and thread settings."""
    return os.getpid(), os.environ.get("OMP_NUM_THREADS"), os.environ.get("OPENBLAS_NUM_THREADS")


def test_the_benchmark_scripts_pool_is_spawned_and_single_threaded(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    from viewgrasp.bench.grid import worker_pool

    monkeypatch.setenv("OMP_NUM_THREADS", "8")
    monkeypatch.delenv("OPENBLAS_NUM_THREADS", raising=False)
    with worker_pool(2) as pool:
        got = list(pool.map(_thread_settings, range(4)))
    assert {(omp, blas) for _, omp, blas in got} == {("1", "1")}
    assert os.getpid() not in {pid for pid, _, _ in got}
    # The main process's environment is as it was.
    assert os.environ["OMP_NUM_THREADS"] == "8" and "OPENBLAS_NUM_THREADS" not in os.environ
