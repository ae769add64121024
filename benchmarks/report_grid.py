"""The report's grid: five objects x ten spawn poses x both planners, one table of views.

Usage: python benchmarks/report_grid.py [--out runs/report_grid] [--workers 2] [--seed 0]

Each cell is the number of views to a grasp, or the FAILED reason. Episodes are written as JSON
into --out; a cell whose JSON already exists is read back instead of re-run.
(The full benchmark command with resume, summaries and plots is a later issue.)
"""

from __future__ import annotations

import argparse
import sys
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

OBJECTS = ("bowl", "pitcher", "mug", "knife", "sugar_box")
PLANNERS = ("pca", "fixed")


def _run(job: tuple[str, int, str, int, str]) -> tuple[str, int, str, str, float]:
    from viewgrasp import EpisodeConfig, ViewgraspError, read_episode
    from viewgrasp.episode import episode_file_name
    from viewgrasp.objects import resolve_object
    from viewgrasp.state_machine import run_episode

    name, pose, planner, seed, out = job
    config = EpisodeConfig(object=name, pose=pose, planner=planner, seed=seed)
    try:  # already done in an earlier (perhaps killed) run: read it back
        result = read_episode(Path(out) / episode_file_name(resolve_object(name).name, config))
        if result.config != config:
            raise ViewgraspError("settings differ")
    except ViewgraspError:
        result = run_episode(config)
        result.write_json(out)
    cell = str(result.views) if result.success else result.stop_reason
    return name, pose, planner, cell, result.wall_time_s


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", default="runs/report_grid")
    parser.add_argument("--workers", type=int, default=2)
    parser.add_argument("--seed", type=int, default=0)
    args = parser.parse_args()
    jobs = [(o, p, pl, args.seed, args.out) for o in OBJECTS for p in range(10) for pl in PLANNERS]
    cells: dict[tuple[str, int, str], str] = {}
    with ProcessPoolExecutor(args.workers) as pool:
        for i, (name, pose, planner, cell, wall) in enumerate(pool.map(_run, jobs), 1):
            cells[(name, pose, planner)] = cell
            print(
                f"[{i}/{len(jobs)}] {name} pose {pose} {planner}: {cell} ({wall:.1f} s)",
                file=sys.stderr,
                flush=True,
            )
    print("views to a grasp (or FAILED reason), seed", args.seed)
    print("| object | planner | " + " | ".join(f"pose {p}" for p in range(10)) + " | success |")
    print("|---|---|" + "---|" * 11)
    for name in OBJECTS:
        for planner in PLANNERS:
            row = [cells[(name, p, planner)] for p in range(10)]
            ok = sum(c.isdigit() for c in row)
            print(f"| {name} | {planner} | " + " | ".join(row) + f" | {ok}/10 |")
    return 0


if __name__ == "__main__":
    sys.exit(main())
