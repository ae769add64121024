"""The README's report grids, regenerated: the arm and the free camera, seeds 0 and 1.

Usage: python benchmarks/report_grids.py [--workers 2] [--plots-only]

Runs ``viewgrasp benchmark --objects report --poses 0-9 --planners pca,fixed --detector report
--verify`` four times (``--robot panda|free`` x ``--seeds 0|1``) into fresh folders under
``runs/`` (``report_bench``, ``report_bench_s1``, ``free_s0``, ``free_s1``), copies the seed-0
summaries and plots into ``docs/benchmark/`` (arm) and ``docs/benchmark_free/`` (free camera),
and prints the README's seeds table. About 10 minutes with 2 workers here. ``--plots-only``
redraws the committed folders' three benchmark figures from their ``episodes.csv`` (no episode
runs; the motion figure needs the episode records and is left as it is).
"""

from __future__ import annotations

import argparse
import shutil
import subprocess
import sys
from pathlib import Path

RUNS = (("panda", 0, "report_bench"), ("panda", 1, "report_bench_s1"))
RUNS += (("free", 0, "free_s0"), ("free", 1, "free_s1"))
DOCS = {"report_bench": "docs/benchmark", "free_s0": "docs/benchmark_free"}
COPIED = ("summary.csv", "summary.md", "episodes.csv")


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--workers", type=int, default=2)
    parser.add_argument(
        "--plots-only",
        action="store_true",
        help="redraw the committed figures from docs/*/episodes.csv, run nothing",
    )
    args = parser.parse_args()
    from viewgrasp.bench.results import summarize

    if args.plots_only:
        return redraw_plots()

    viewgrasp = str(Path(sys.executable).with_name("viewgrasp"))
    rows = []
    for robot, seed, name in RUNS:
        out = Path("runs") / name
        shutil.rmtree(out, ignore_errors=True)  # fresh: --resume would keep older verdicts
        command = [viewgrasp, "benchmark", "--objects", "report", "--poses", "0-9"]
        command += ["--planners", "pca,fixed", "--seeds", str(seed), "--detector", "report"]
        command += ["--verify", "--robot", robot, "--out", str(out), "--quiet"]
        command += ["--workers", str(args.workers)]
        print(" ".join(command[1:]), file=sys.stderr, flush=True)
        subprocess.run(command, check=True, stdout=subprocess.DEVNULL)
        if name in DOCS:
            docs = Path(DOCS[name])
            docs.mkdir(parents=True, exist_ok=True)
            for file in COPIED:
                shutil.copy(out / file, docs / file)
            for plot in (out / "plots").glob("*"):
                shutil.copy(plot, docs / plot.name)
        by = {g.planner: g for g in summarize(out).planners}
        cells = []
        for planner in ("pca", "fixed"):
            g = by[planner]
            views = "-" if g.mean_views is None else f"{g.mean_views:.2f}"
            cells += [f"{g.holds}/{g.episodes}", f"{g.successes}/{g.episodes}", views]
        rows.append(f"| {robot} | {seed} | " + " | ".join(cells) + " |")
    print(
        "| robot | seed | pca holds | pca found | pca mean views | fixed holds | fixed found"
        " | fixed mean views |"
    )
    print("|---|---|---|---|---|---|---|---|")
    print("\n".join(rows))
    return 0


def redraw_plots() -> int:
    """The three figures of ``plot_all`` for each committed folder, from its episodes table,
    at the episodes' default view limit (the grids run with it)."""
    from viewgrasp import EpisodeConfig
    from viewgrasp.viz.plots import (
        PLOT_NAMES,
        cumulative_success_figure,
        heatmap_figure,
        read_episodes_csv,
        views_per_pose_figure,
    )
    from viewgrasp.viz.style import save_figure

    builders = (views_per_pose_figure, cumulative_success_figure, heatmap_figure)
    limit = EpisodeConfig(object="024_bowl", pose=0).max_views
    for folder in DOCS.values():
        rows = read_episodes_csv(Path(folder) / "episodes.csv")
        for name, build in zip(PLOT_NAMES, builders, strict=True):
            for path in save_figure(build(rows, max_views=limit), Path(folder) / name):
                print(path)
    return 0


if __name__ == "__main__":
    sys.exit(main())
