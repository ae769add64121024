"""The benchmark, summary and show commands, run in-process on a tiny grid."""

from __future__ import annotations

import re
from pathlib import Path

import pytest

from viewgrasp.cli import main


def test_benchmark_then_summary_then_show(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    out = tmp_path / "bench"
    args = [
        "benchmark",
        "--objects",
        "mug",
        "--poses",
        "0",
        "--planners",
        "pca,fixed",
        "--max-views",
        "2",
        "--out",
        str(out),
        "--workers",
        "1",
        "--quiet",
    ]
    assert main(args) == 0
    printed = capsys.readouterr().out
    assert "025_mug" in printed and "pca" in printed and "fixed" in printed
    assert (out / "results.sqlite").is_file() and (out / "summary.md").is_file()
    for name in ("views_per_pose", "cumulative_success", "heatmap_views"):
        assert (out / "plots" / f"{name}.png").stat().st_size > 1000
    # Same folder, same settings, no --resume: refused with a hint; with --resume: nothing to do.
    assert main(args) == 2
    assert "--resume" in capsys.readouterr().err
    assert main([*args, "--resume", "--no-plots"]) == 0
    capsys.readouterr()
    for name in ("summary.csv", "summary.md", "episodes.csv"):  # as a killed run leaves it
        (out / name).unlink()
    assert main(["summary", str(out)]) == 0
    assert "025_mug" in capsys.readouterr().out
    assert all((out / n).is_file() for n in ("summary.csv", "summary.md", "episodes.csv"))
    bound = tmp_path / "feasible.csv"
    bound.write_text("object,pose,seed,feasible\n025_mug,0,0,True\n")
    assert main(["summary", str(out), "--feasibility", str(bound)]) == 0
    assert "holds / feasible" in capsys.readouterr().out
    assert (out / "feasible.csv").read_text() == bound.read_text()
    # The tables settle with the default physics shape: not for a folder of another one,
    # refused before any episode runs.
    fine = tmp_path / "bench_fine"
    fine_args = [*args[:-5], "--out", str(fine), "--physics-shape", "vhacd-fine"]
    assert main([*fine_args, "--feasibility", str(bound), "--quiet"]) == 2
    assert "--feasibility with --physics-shape vhacd-fine" in capsys.readouterr().err
    assert not (fine / "results.sqlite").exists()
    bound.write_text("object,pose\n")
    assert main(["summary", str(out), "--feasibility", str(bound)]) == 2
    assert "not a feasibility file" in capsys.readouterr().err
    # A second seed in its own folder: the two print as one pooled summary.
    seed1 = tmp_path / "bench_s1"
    seed1_args = ["--out", str(seed1), "--seeds", "1", "--workers", "1", "--quiet", "--no-plots"]
    assert main([*args[:-5], *seed1_args]) == 0
    capsys.readouterr()
    assert main(["summary", str(out), str(seed1)]) == 0
    pooled = capsys.readouterr().out
    assert pooled.startswith(f"benchmarks pooled {out}, {seed1}:")
    assert re.search(r"^pca\s+all\s+2\s", pooled, re.MULTILINE), pooled  # both seeds' episodes
    assert main(["summary", str(out), str(seed1), "--plots"]) == 2
    assert "one folder" in capsys.readouterr().err
    episode = next((out / "episodes").glob("*.json"))
    assert main(["show", str(episode)]) == 0
    assert episode.with_suffix(".html").stat().st_size > 10_000
    assert episode.with_suffix(".png").is_file()


@pytest.mark.parametrize(
    ("flag", "value", "message"),
    [
        ("--poses", "3-1", "backwards"),
        ("--seeds", "x", "not a whole number"),
        ("--objects", "bwol", "did you mean"),
        ("--planners", "pca,nope", "nope"),
        ("--objects", "ycb-others", "or a set: report, ycb, ycb-other"),
        ("--seeds", "0-1000000000", "more than 100,000 values"),
    ],
)
def test_benchmark_bad_grid_is_a_clear_error(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], flag: str, value: str, message: str
) -> None:
    assert main(["benchmark", flag, value, "--out", str(tmp_path / "b")]) == 2
    err = capsys.readouterr().err
    assert message in err and "Traceback" not in err
    assert not (tmp_path / "b" / "results.sqlite").exists()
