"""cli.py: flags, error messages (no tracebacks), ``run`` and ``objects``.

The CLI is called in-process through ``viewgrasp.cli.main`` (fast); two subprocess tests check
what a user sees in a shell.
"""

from __future__ import annotations

import contextlib
import json
import shutil
import sqlite3
import subprocess
import sys
from pathlib import Path

import pytest
import trimesh

from viewgrasp.cli import main
from viewgrasp.grasp.registry import DEFAULT_DETECTOR


def run_cli(args: list[str], capsys: pytest.CaptureFixture[str]) -> tuple[int, str, str]:
    """Exit code, stdout and stderr of ``viewgrasp ARGS`` (argparse exits are caught)."""
    try:
        code = main(args)
    except SystemExit as exc:
        code = exc.code if isinstance(exc.code, int) else 1
    out, err = capsys.readouterr()
    return code, out, err


def test_unknown_object_suggests_and_points_to_the_catalogue(
    capsys: pytest.CaptureFixture[str], tmp_path: Path
) -> None:
    code, out, err = run_cli(["run", "--object", "bwol", "--out", str(tmp_path)], capsys)
    assert code != 0
    assert "did you mean" in err
    assert "bowl" in err
    assert "viewgrasp objects" in err
    assert "Traceback" not in err + out
    assert not list(tmp_path.iterdir())


@pytest.mark.parametrize(
    ("flags", "expected"),
    [
        (["--pose", "12"], "0-9"),
        (["--pose", "x"], "0-9"),
        (["--planner", "nope"], "pca"),
        (["--max-views", "0"], ">= 1"),
        (["--max-views", "two"], ">= 1"),
        (["--seed", "-1"], ">= 0"),
        (["--scale", "0"], "positive"),
        (["--scale", "inf"], "positive"),
        (["--robot", "ur5"], "panda"),
    ],
)
def test_bad_flags_exit_non_zero_with_a_clear_message(
    capsys: pytest.CaptureFixture[str], flags: list[str], expected: str
) -> None:
    code, _, err = run_cli(["run", "--object", "bowl", *flags], capsys)
    assert code != 0
    assert flags[0] in err
    assert expected in err
    assert "Traceback" not in err


def test_mesh_in_millimetres_asks_for_scale(
    capsys: pytest.CaptureFixture[str], tmp_path: Path
) -> None:
    path = tmp_path / "box_mm.stl"
    trimesh.creation.box(extents=(100.0, 100.0, 100.0)).export(path)
    code, _, err = run_cli(["run", "--object", str(path), "--out", str(tmp_path)], capsys)
    assert code != 0
    assert "--scale" in err
    assert "millimetres" in err


def test_missing_mesh_file(capsys: pytest.CaptureFixture[str], tmp_path: Path) -> None:
    path = tmp_path / "missing.obj"
    code, _, err = run_cli(["run", "--object", str(path), "--out", str(tmp_path)], capsys)
    assert code != 0
    assert "missing.obj" in err
    assert "does not exist" in err


@pytest.mark.parametrize("content", ["", "garbage \x00 not an obj\nv 1 2\nf x y z\n"])
def test_empty_or_garbage_mesh_file(
    capsys: pytest.CaptureFixture[str], tmp_path: Path, content: str
) -> None:
    path = tmp_path / "broken.obj"
    path.write_text(content)
    code, out, err = run_cli(["run", "--object", str(path), "--out", str(tmp_path)], capsys)
    assert code != 0
    assert "broken.obj" in err
    assert err.startswith("viewgrasp: error:")
    assert out == ""  # refused before the view table's header
    assert "Traceback" not in err + out


@pytest.mark.parametrize("command", [[], ["run"], ["objects"]])
def test_help_works_for_every_command(
    capsys: pytest.CaptureFixture[str], command: list[str]
) -> None:
    code, out, _ = run_cli([*command, "--help"], capsys)
    assert code == 0
    assert out.startswith("usage: viewgrasp")


def test_no_command_is_an_error(capsys: pytest.CaptureFixture[str]) -> None:
    code, _, err = run_cli([], capsys)
    assert code != 0
    assert "COMMAND" in err or "required" in err


def test_objects_lists_the_ycb_bowl_with_its_size(capsys: pytest.CaptureFixture[str]) -> None:
    code, out, _ = run_cli(["objects", "--no-random", "--source", "ycb"], capsys)
    assert code == 0
    lines = out.splitlines()
    bowl = [line for line in lines if line.startswith("024_bowl")]
    assert len(bowl) == 1
    fields = bowl[0].split()
    assert fields[1:3] == ["bowl", "ycb"]
    assert [float(f) for f in fields[3:6]] == pytest.approx([16.1, 16.1, 5.5], abs=0.1)
    assert not any(line.startswith(("random_", "duck")) for line in lines)
    assert len(lines) > 50  # the header and ~80 YCB objects


def test_run_writes_the_episode_json(capsys: pytest.CaptureFixture[str], tmp_path: Path) -> None:
    code, out, err = run_cli(
        ["run", "--object", "bowl", "--max-views", "1", "--no-noise", "--out", str(tmp_path)],
        capsys,
    )
    assert code == 0, err
    [path] = tmp_path.glob("*.json")
    assert path.name == "024_bowl_pose0_pca_seed0.json"
    data = json.loads(path.read_text())
    assert data["views"] == 1
    assert data["config"]["noise"] is False
    assert "outcome" in out
    assert str(path) in out
    assert data["robot"] == "panda" and "robot panda" in out  # the default
    assert data["view_records"][0]["motion"]["fallback"] in out.splitlines()[3]


def test_run_with_the_free_camera(capsys: pytest.CaptureFixture[str], tmp_path: Path) -> None:
    code, out, err = run_cli(
        ["run", "--object", "bowl", "--max-views", "1", "--robot", "free", "--out", str(tmp_path)],
        capsys,
    )
    assert code == 0, err
    [path] = tmp_path.glob("*.json")
    data = json.loads(path.read_text())
    assert data["robot"] == "free" and data["occlusion"] == {}
    assert "robot free" in out
    assert "replaced" not in out
    # The same file name with another detector: replaced, and said so.
    again = ["run", "--object", "bowl", "--max-views", "1", "--robot", "free"]
    again += ["--out", str(tmp_path)]
    code, out, err = run_cli([*again, "--detector", "report"], capsys)
    assert code == 0, err
    assert f"replaced an episode of other settings, detector '{DEFAULT_DETECTOR}'" in out
    code, out, _ = run_cli([*again, "--detector", "report"], capsys)
    assert "replaced" not in out  # the same settings again
    again[again.index("bowl")] = "024_bowl"  # the same object by its catalogue name
    code, out, _ = run_cli([*again, "--detector", "report"], capsys)
    assert "replaced" not in out


def test_shell_user_sees_no_traceback_for_an_unknown_object(tmp_path: Path) -> None:
    proc = subprocess.run(
        [sys.executable, "-m", "viewgrasp.cli", "run", "--object", "bwol", "--out", str(tmp_path)],
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert proc.returncode != 0
    assert "did you mean" in proc.stderr
    assert "Traceback" not in proc.stderr + proc.stdout


def test_objects_piped_into_head_has_no_traceback() -> None:
    proc = subprocess.Popen(
        [sys.executable, "-m", "viewgrasp.cli", "objects", "--source", "ycb", "--no-random"],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    assert proc.stdout is not None and proc.stderr is not None
    proc.stdout.readline()
    proc.stdout.close()  # like `head -1`
    err = proc.stderr.read()
    proc.wait(timeout=120)
    assert "Traceback" not in err
    assert "BrokenPipeError" not in err


def test_graspable_answers_pose_by_pose_and_writes_its_results(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    box, cube = tmp_path / "box.stl", tmp_path / "cube.stl"
    trimesh.creation.box(extents=(0.05, 0.03, 0.12)).export(box)
    trimesh.creation.box(extents=(0.12, 0.12, 0.12)).export(cube)
    out = tmp_path / "box.json"
    code, text, _ = run_cli(["graspable", str(box), "--poses", "0", "--json", str(out)], capsys)
    assert code == 0 and "a holding grasp in 1 of 1 pose(s)" in text
    assert text.splitlines()[1].split()[:2] == ["0", "yes"]
    (row,) = json.loads(out.read_text())
    assert row["holds"] is True and row["pose"] == 0 and row["grasp"]["width_m"] < 0.06
    code, text, _ = run_cli(["graspable", str(cube), "--poses", "0"], capsys)
    assert code == 0 and "a holding grasp in 0 of 1 pose(s)" in text
    assert text.splitlines()[1].split()[:3] == ["0", "no", "-"]
    code, _, err = run_cli(["graspable", str(box), "--poses", "10"], capsys)
    assert code == 2 and "--poses" in err and "valid: 0-9" in err
    deeper = tmp_path / "new" / "folder" / "out.json"  # its folders are made, as run's --out
    code, text, err = run_cli(["graspable", str(box), "--poses", "0", "--json", str(deeper)],
                              capsys)  # fmt: skip
    assert code == 0 and json.loads(deeper.read_text())[0]["holds"] is True, err
    under_a_file = str(out / "out.json")  # refused before the search, not after
    code, text, err = run_cli(["graspable", str(box), "--poses", "0", "--json", under_a_file],
                              capsys)  # fmt: skip
    assert code == 2 and "is a file, not a folder" in err and text == ""


def test_a_flat_mesh_on_the_arm_is_a_recorded_settle_failure(
    capsys: pytest.CaptureFixture[str], tmp_path: Path
) -> None:
    """A sheet (no thickness) has no convex shape for the arm's collision world either: the
    episode ends recorded as settle_failed, before the arm is built, not in a traceback."""
    path = tmp_path / "sheet.stl"
    corners = [[0, 0, 0], [0.1, 0, 0], [0.1, 0.1, 0], [0, 0.1, 0]]
    sheet = trimesh.Trimesh(corners, [[0, 1, 2], [0, 2, 3]])
    sheet.export(path)
    code, out, err = run_cli(["run", "--object", str(path), "--out", str(tmp_path)], capsys)
    assert code == 0, err
    assert "FAILED(settle_failed)" in out and "flat" in out
    assert "Traceback" not in out + err
    (written,) = tmp_path.glob("sheet-*_pose0_pca_seed0.json")  # the stem and the path's hash
    record = json.loads(written.read_text())
    assert record["config"]["object"] == str(path.resolve())  # replays from any folder
    assert record["motion"]["moves"] == 0 and record["motion"]["robot"] == "panda"


def test_files_that_are_not_episodes_or_outputs_that_cannot_be_written(
    capsys: pytest.CaptureFixture[str], tmp_path: Path
) -> None:
    binary = tmp_path / "results.sqlite"
    binary.write_bytes(b"SQLite format 3\x00\xf8\xff")
    listed = tmp_path / "list.json"
    listed.write_text("[1, 2]")
    for path, expected in ((binary, "cannot read episode file"), (listed, "not an episode")):
        for command in (["export", str(path), "--mcap", str(tmp_path / "x.mcap")],
                        ["verify", str(path)], ["show", str(path)]):  # fmt: skip
            code, out, err = run_cli(command, capsys)
            assert code == 2 and expected in err, (command, err)
            assert "Traceback" not in out + err
    a_file = tmp_path / "a_file"
    a_file.write_text("")
    code, _, err = run_cli(["run", "--object", "bowl", "--out", str(a_file)], capsys)
    assert code == 2 and "is a file; give a folder" in err
    code, _, err = run_cli(["benchmark", "--out", str(a_file)], capsys)
    assert code == 2 and "is a file; give a folder" in err


def test_outputs_are_checked_before_any_work(tmp_path: Path) -> None:
    from viewgrasp import ViewgraspError
    from viewgrasp.cli import _require_writable

    _require_writable(str(tmp_path / "new" / "deeper" / "x.mcap"))  # folders made on the way
    _require_writable(str(tmp_path / "new" / "runs"), directory=True)
    _require_writable(".", directory=True)
    with pytest.raises(ViewgraspError, match="is a folder; give the file"):
        _require_writable(str(tmp_path))
    a_file = tmp_path / "a_file"
    a_file.write_text("")
    with pytest.raises(ViewgraspError, match="is a file, not a folder"):
        _require_writable(str(a_file / "x.mcap"))
    with pytest.raises(ViewgraspError, match="is a file, not a folder"):
        _require_writable(str(a_file / "runs"), directory=True)
    if Path("/proc/self").is_dir():  # a folder that takes no file (its bits allow root to)
        with pytest.raises(ViewgraspError, match="cannot write '/proc/nope'"):
            _require_writable("/proc/nope", directory=True)


def test_a_folder_whose_bits_allow_but_that_takes_no_file_is_refused(
    monkeypatch: pytest.MonkeyPatch, tmp_path: Path
) -> None:
    import errno

    import viewgrasp.cli as cli
    from viewgrasp import ViewgraspError

    def read_only(*args: object, **kwargs: object) -> None:
        raise OSError(errno.EROFS, "Read-only file system")

    monkeypatch.setattr(cli.tempfile, "TemporaryFile", read_only)
    with pytest.raises(ViewgraspError, match=r"takes no files \(Read-only file system\)"):
        cli._require_writable(str(tmp_path / "runs"), directory=True)


def test_a_flat_mesh_placed_without_settling_is_a_clear_error(
    capsys: pytest.CaptureFixture[str], tmp_path: Path
) -> None:
    path = tmp_path / "sheet.stl"
    corners = [[0, 0, 0], [0.1, 0, 0], [0.1, 0.1, 0], [0, 0.1, 0]]
    trimesh.Trimesh(corners, [[0, 1, 2], [0, 2, 3]]).export(path)
    code, out, err = run_cli(
        ["run", "--object", str(path), "--no-settle", "--out", str(tmp_path)], capsys
    )
    assert code == 2 and "no convex obstacle" in err and "is it flat?" in err
    assert "Traceback" not in out + err


def test_a_changed_mesh_file_is_refused_and_no_lift_is_not_a_wrong_stop(
    capsys: pytest.CaptureFixture[str], tmp_path: Path
) -> None:
    mesh = tmp_path / "part.stl"
    trimesh.creation.box((0.05, 0.04, 0.06)).export(mesh)
    out = tmp_path / "runs"
    code, _, err = run_cli(["run", "--object", str(mesh), "--planner", "fixed", "--robot", "free",
                            "--out", str(out)], capsys)  # fmt: skip
    assert code == 0, err
    (episode,) = out.glob("part-*_pose0_fixed_seed0.json")
    code, printed, _ = run_cli(["verify", str(episode), "--no-lift"], capsys)
    assert code == 0
    if json.loads(episode.read_text())["grasp"] is not None:
        assert "the stop was wrong: not_run" not in printed
    trimesh.creation.cylinder(radius=0.03, height=0.08).export(mesh)  # another object, same path
    for command in (["verify", str(episode)], ["export", str(episode), "--mcap",
                                                 str(tmp_path / "x.mcap")]):  # fmt: skip
        code, _, err = run_cli(command, capsys)
        assert code == 2 and "has changed" in err and "Traceback" not in err, (command, err)
    # The 3D page is drawn without the true mesh, and says why (the new file is another object).
    code, printed, err = run_cli(["show", str(episode)], capsys)
    assert code == 0, err
    page = Path(printed.split("written to ")[1].split(" and ")[0]).read_text()
    assert "true mesh not shown" in page and "has changed" in page


def test_benchmark_checks_its_meshes_before_any_episode(
    capsys: pytest.CaptureFixture[str], tmp_path: Path
) -> None:
    mm = tmp_path / "part_mm.stl"
    trimesh.creation.box((50.0, 40.0, 60.0)).export(mm)  # millimetres
    code, _, err = run_cli(["benchmark", "--objects", str(mm), "--poses", "0", "--planners",
                            "fixed", "--out", str(tmp_path / "bench")], capsys)  # fmt: skip
    assert code == 2 and "millimetres" in err and "save it in metres" in err
    assert not (tmp_path / "bench" / "results.sqlite").exists()


def test_benchmark_refuses_a_bad_masses_file_before_any_episode(
    capsys: pytest.CaptureFixture[str], tmp_path: Path
) -> None:
    trimesh.creation.box((0.05, 0.04, 0.06)).export(tmp_path / "part.stl")
    (tmp_path / "masses.json").write_text('{"part.stl": "heavy"}')
    code, _, err = run_cli(["benchmark", "--objects", str(tmp_path), "--poses", "0", "--planners",
                            "fixed", "--out", str(tmp_path / "bench")], capsys)  # fmt: skip
    assert code == 2 and "must be a number of kg" in err and "Traceback" not in err


def test_benchmark_says_every_bad_mesh_of_a_folder_at_once_and_skips_hidden_files(
    capsys: pytest.CaptureFixture[str], tmp_path: Path
) -> None:
    # A folder of scans: a millimetre mesh and an empty file are said in one error, a macOS
    # resource fork (._NAME) is not taken for a mesh, an open box is a warning.
    trimesh.creation.box((50.0, 40.0, 60.0)).export(tmp_path / "a_mm.stl")
    (tmp_path / "b_empty.obj").write_text("")
    (tmp_path / "._a_mm.stl").write_bytes(b"\x00\x05\x16\x07")
    code, _, err = run_cli(["benchmark", "--objects", str(tmp_path), "--poses", "0", "--planners",
                            "fixed", "--out", str(tmp_path / "bench")], capsys)  # fmt: skip
    assert code == 2 and "2 meshes cannot be used" in err, err
    assert "a_mm.stl" in err and "b_empty.obj" in err and "._a_mm" not in err
    for bad in ("a_mm.stl", "b_empty.obj"):
        (tmp_path / bad).unlink()
    box = trimesh.creation.box((0.05, 0.04, 0.06))
    trimesh.Trimesh(box.vertices, box.faces[:-2]).export(tmp_path / "open.stl")
    code, _, err = run_cli(["benchmark", "--objects", str(tmp_path), "--poses", "0", "--planners",
                            "fixed", "--max-views", "1", "--no-settle", "--out",
                            str(tmp_path / "bench")], capsys)  # fmt: skip
    assert code == 0, err
    assert "warning: mesh" in err and "open.stl' is not watertight" in err


def test_run_refuses_a_bad_masses_file_before_the_episode(
    capsys: pytest.CaptureFixture[str], tmp_path: Path
) -> None:
    trimesh.creation.box((0.05, 0.04, 0.06)).export(tmp_path / "part.stl")
    (tmp_path / "masses.json").write_text('{"part.stl": "heavy"}')
    code, out, err = run_cli(["run", "--object", str(tmp_path / "part.stl"), "--pose", "0",
                              "--out", str(tmp_path / "out")], capsys)  # fmt: skip
    assert code == 2 and "must be a number of kg" in err and "view" not in out


def test_benchmark_resume_refuses_a_mesh_file_that_changed(
    capsys: pytest.CaptureFixture[str], tmp_path: Path
) -> None:
    # A re-scan saved under the same name is another object: resuming would pool the two.
    folder, out = tmp_path / "parts", tmp_path / "bench"
    folder.mkdir()
    trimesh.creation.box((0.05, 0.04, 0.06)).export(folder / "part.stl")
    args = ["benchmark", "--objects", str(folder), "--planners", "fixed", "--max-views", "1",
            "--no-settle", "--out", str(out)]  # fmt: skip
    assert run_cli([*args, "--poses", "0"], capsys)[0] == 0
    grid = json.loads((out / "benchmark.json").read_text())["grid"]
    trimesh.creation.cylinder(radius=0.03, height=0.08).export(folder / "part.stl")
    code, _, err = run_cli([*args, "--poses", "0-1", "--resume"], capsys)
    assert code == 2 and "has changed since this folder's episodes of it ran" in err, err
    assert json.loads((out / "benchmark.json").read_text())["grid"] == grid  # nothing written
    assert run_cli([*args, "--poses", "0", "--resume"], capsys)[0] == 0  # nothing of it to run
    trimesh.creation.box((0.05, 0.04, 0.06)).export(folder / "part.stl")  # restored
    assert run_cli([*args, "--poses", "1", "--resume"], capsys)[0] == 0
    grid = json.loads((out / "benchmark.json").read_text())["grid"]
    assert grid["poses"] == [0, 1]  # a smaller resume adds to the folder's grid


def test_seeds_beyond_64_bits_are_refused_before_any_episode(
    capsys: pytest.CaptureFixture[str], tmp_path: Path
) -> None:
    code, _, err = run_cli(["benchmark", "--objects", "bowl", "--poses", "0", "--planners",
                            "fixed", "--seeds", str(2**64), "--out", str(tmp_path / "b")],
                           capsys)  # fmt: skip
    assert code == 2 and "valid: 0 to 2^63 - 1" in err


def test_verify_says_when_its_answer_differs_from_the_record(
    capsys: pytest.CaptureFixture[str], tmp_path: Path
) -> None:
    trimesh.creation.box((0.05, 0.04, 0.06)).export(tmp_path / "part.stl")
    out = tmp_path / "runs"
    code, text, err = run_cli(["run", "--object", str(tmp_path / "part.stl"), "--planner",
                               "fixed", "--robot", "free", "--verify", "--out", str(out)],
                              capsys)  # fmt: skip
    assert code == 0, err
    (episode,) = out.glob("part-*.json")
    assert "holds: yes" in text, text  # the box's top grasp holds at its hull mass
    code, text, _ = run_cli(["verify", str(episode)], capsys)
    assert code == 0 and "holds: yes" in text and "note:" not in text
    (tmp_path / "masses.json").write_text('{"part.stl": 1000.0}')  # now a tonne
    code, text, _ = run_cli(["verify", str(episode)], capsys)
    assert code == 0 and "holds: no" in text
    assert "note: the record says lifted yes" in text
    assert "the record is not rewritten" in text


def test_a_masses_file_is_one_problem_and_a_name_of_no_file_a_warning(
    capsys: pytest.CaptureFixture[str], tmp_path: Path
) -> None:
    for name in ("a.stl", "b.stl"):
        trimesh.creation.box((0.05, 0.04, 0.06)).export(tmp_path / name)
    (tmp_path / "masses.json").write_text("{not json")
    code, _, err = run_cli(["benchmark", "--objects", str(tmp_path), "--poses", "0", "--planners",
                            "fixed", "--out", str(tmp_path / "bench")], capsys)  # fmt: skip
    assert code == 2 and err.count("cannot read the masses") == 1 and "meshes cannot" not in err
    (tmp_path / "masses.json").write_text('{"a.stl": 0.2, "bb.stl": 0.3}')  # a misspelt name
    code, _, err = run_cli(["run", "--object", str(tmp_path / "a.stl"), "--robot", "free",
                            "--no-settle", "--max-views", "1", "--out", str(tmp_path / "o")],
                           capsys)  # fmt: skip
    assert code == 0, err
    assert "names no file of its folder: 'bb.stl' (did you mean 'b.stl'?) (ignored)" in err


def test_pooled_folders_take_a_moved_mesh_for_the_same_object(
    capsys: pytest.CaptureFixture[str], tmp_path: Path
) -> None:
    # Seed 0 run on /a/part.stl, seed 1 on the same file moved to /b/part.stl (another machine,
    # a folder moved): pooled, one object of two episodes; a file changed under one path between
    # the runs is refused.
    for folder in ("a", "b"):
        (tmp_path / folder).mkdir()
        trimesh.creation.box((0.05, 0.04, 0.06)).export(tmp_path / folder / "part.stl")
    args = ["benchmark", "--poses", "0", "--planners", "fixed", "--max-views", "1",
            "--no-settle", "--robot", "free"]  # fmt: skip
    for folder, seed in (("a", "0"), ("b", "1")):
        code, _, err = run_cli([*args, "--objects", str(tmp_path / folder / "part.stl"),
                                "--seeds", seed, "--out", str(tmp_path / f"bench_{folder}")],
                               capsys)  # fmt: skip
        assert code == 0, err
    from viewgrasp.bench.results import summarize_pooled

    pooled = summarize_pooled([tmp_path / "bench_a", tmp_path / "bench_b"])
    assert [(g.object, g.episodes) for g in pooled.cells] == [(str(tmp_path / "a" / "part.stl"), 2)]
    trimesh.creation.cylinder(radius=0.03, height=0.08).export(tmp_path / "b" / "part.stl")
    code, _, err = run_cli([*args, "--objects", str(tmp_path / "b" / "part.stl"), "--seeds", "2",
                            "--out", str(tmp_path / "bench_c")], capsys)  # fmt: skip
    assert code == 0, err
    code, _, err = run_cli(["summary", str(tmp_path / "bench_b"), str(tmp_path / "bench_c")],
                           capsys)  # fmt: skip
    assert code == 2 and "differs between" in err and "SHA-256 changed" in err


def test_graspable_writes_the_feasibility_of_ones_own_meshes_for_the_summary(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    # graspable's answers, added to one table mesh by mesh, give a benchmark of those meshes
    # its holds / feasible column.
    box, cube = tmp_path / "box.stl", tmp_path / "cube.stl"
    trimesh.creation.box(extents=(0.05, 0.03, 0.12)).export(box)
    trimesh.creation.box(extents=(0.12, 0.12, 0.12)).export(cube)  # too wide for the gripper
    table = tmp_path / "feasible.csv"
    for mesh in (box, cube, box):  # the box twice: its row is replaced, not repeated
        code, _, err = run_cli(["graspable", str(mesh), "--poses", "0", "--feasible-csv",
                                str(table)], capsys)  # fmt: skip
        assert code == 0, err
    lines = table.read_text().splitlines()
    assert lines == ["object,pose,seed,feasible,seat_line", f"{box},0,0,True,best",
                     f"{cube},0,0,False,best"]  # fmt: skip
    code, text, err = run_cli(["benchmark", "--objects", f"{box},{cube}", "--poses", "0",
                               "--planners", "fixed", "--robot", "free", "--verify",
                               "--feasibility", str(table), "--out", str(tmp_path / "b")],
                              capsys)  # fmt: skip
    assert code == 0, err
    all_row = next(line for line in text.splitlines() if line.startswith("fixed    all"))
    assert "/1 (" in all_row  # holds over the 1 feasible episode
    # The episodes record the referee's seat line; a table judged with another line is refused
    # (before the run, by the summary, and by graspable adding to it), with what is wrong.
    from viewgrasp.bench.results import episode_seat_lines

    assert episode_seat_lines(tmp_path / "b") == {"best": 1}  # the box's grasp; none on the cube
    centres = tmp_path / "centres.csv"
    centres.write_text("".join(f"{line.rsplit(',', 1)[0]}\n" for line in lines))  # no column
    code, _, err = run_cli(["summary", str(tmp_path / "b"), "--feasibility", str(centres)],
                           capsys)  # fmt: skip
    assert code == 2 and "judged with the referee's seat line 'centres'" in err
    assert "the episodes are judged with 'best'" in err
    code, _, err = run_cli(["benchmark", "--objects", str(box), "--poses", "0", "--planners",
                            "fixed", "--robot", "free", "--verify", "--feasibility",
                            str(centres), "--out", str(tmp_path / "c")], capsys)  # fmt: skip
    assert code == 2 and "seat line 'centres'" in err and not (tmp_path / "c").exists()
    code, _, err = run_cli(["graspable", str(box), "--poses", "0", "--feasible-csv",
                            str(centres)], capsys)  # fmt: skip
    assert code == 2 and "one table, one line" in err
    # Folders judged with two lines are not pooled (their holds would be of two referees).
    shutil.copytree(tmp_path / "b", tmp_path / "b_centres")
    with contextlib.closing(sqlite3.connect(tmp_path / "b_centres" / "results.sqlite")) as con:
        con.execute("UPDATE episodes SET seed = 1, episode_json = replace(episode_json,"
                    " '\"referee_seat_line\": \"best\"', '\"referee_seat_line\": \"centres\"')")
        con.commit()
    code, _, err = run_cli(["summary", str(tmp_path / "b"), str(tmp_path / "b_centres")],
                           capsys)  # fmt: skip
    assert code == 2 and "judged with different seat lines" in err, err
    assert f"'{tmp_path / 'b'}': 'best'; '{tmp_path / 'b_centres'}': 'centres'" in err
    code, _, err = run_cli(["graspable", str(box), "--scale", "0.5", "--feasible-csv",
                            str(table)], capsys)  # fmt: skip
    assert code == 2 and "--feasible-csv takes a mesh in metres" in err
    code, _, err = run_cli(["graspable", str(box), "--physics-shape", "vhacd-fine",
                            "--feasible-csv", str(table)], capsys)  # fmt: skip
    assert code == 2 and "are of the default shape (vhacd)" in err
    # With another physics shape the search settles and lifts with it (its own cache files).
    code, text, err = run_cli(["graspable", str(box), "--poses", "0", "--physics-shape",
                               "vhacd-fine"], capsys)  # fmt: skip
    assert code == 0 and "a holding grasp in 1 of 1 pose(s)" in text, err


def test_widths_under_a_centimetre_print_in_millimetres() -> None:
    from viewgrasp.cli import _width_text

    assert _width_text(0.0621) == "6.2 cm" and _width_text(0.01) == "1.0 cm"
    assert _width_text(0.00145) == "1.4 mm" and _width_text(0.0099) == "9.9 mm"


def test_a_feasibility_table_is_attached_with_a_note_where_episodes_do_not_say_their_line(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    from viewgrasp._errors import ConfigError
    from viewgrasp.bench.results import FEASIBILITY_FILE
    from viewgrasp.cli import _attach_feasibility

    table = tmp_path / "t.csv"
    table.write_text("object,pose,seed,feasible,seat_line\n025_mug,0,0,True,best\n")
    _attach_feasibility(str(tmp_path / "b"), str(table), "vhacd", {None: 3})
    assert "3 episode(s)" in capsys.readouterr().err  # old records: said, not refused
    assert (tmp_path / "b" / FEASIBILITY_FILE).read_text() == table.read_text()
    _attach_feasibility(str(tmp_path / "b"), str(table), "vhacd", {"best": 2, None: 1})
    assert "1 episode(s)" in capsys.readouterr().err
    with pytest.raises(ConfigError, match="the episodes are judged with 'centres'"):
        _attach_feasibility(str(tmp_path / "b"), str(table), "vhacd", {"centres": 2})
    with pytest.raises(ConfigError, match="the episodes will be judged with 'centres'"):
        _attach_feasibility(str(tmp_path / "b"), str(table), "vhacd", {}, "centres")
    with pytest.raises(ConfigError, match=r"2 with 'centres', those to run with 'best'.*one"):
        _attach_feasibility(str(tmp_path / "b"), str(table), "vhacd", {"centres": 2}, "best")
    mixed = tmp_path / "mixed.csv"
    mixed.write_text("object,pose,seed,feasible,seat_line\nmug,0,0,True,best\nmug,1,0,True,\n")
    with pytest.raises(ConfigError, match="mixes rows judged with the referee's seat lines"):
        _attach_feasibility(str(tmp_path / "b"), str(mixed), "vhacd", {}, "best")
    empty = tmp_path / "empty.csv"  # no pose settled: any line fits
    empty.write_text("object,pose,seed,feasible,seat_line\n")
    _attach_feasibility(str(tmp_path / "b"), str(empty), "vhacd", {"centres": 1}, "centres")
