"""Does choosing the elbow keep the arm out of the picture? Two variants, same grid, one run.

The report's grid (5 objects x 10 poses x 2 planners, seed 0, the report's detector) with the
camera on the Panda,
run twice: the move takes the first collision-free IK solution of the planned view; or, when
the arm at that solution crosses the line of sight to the view's centre, it goes on to the
fallback views for one where it does not (``avoid_blocked_views``, the default). Keeping the
view and searching more IK seeds for another elbow position was tried first: it found a clear
solution in none of the 29 blocked moves of this grid, so it is not an option.

Prints, per variant: success, mean views, episodes and views where the arm hid part of the
object, views where it hid all of it, object_lost episodes, moves that had to take a blocked
view, and the IK time per move; then the ratios.

    python benchmarks/self_occlusion.py [--workers 2] [--seed 0]
"""

from __future__ import annotations

import argparse
import statistics
import time
from typing import Any

from viewgrasp.bench.grid import worker_pool

#: label -> avoid_blocked_views
VARIANTS = {"first solution": False, "clear view": True}


def _episode(job: tuple[str, int, str, int, bool]) -> dict[str, Any]:
    from viewgrasp import EpisodeConfig
    from viewgrasp.robot.panda import PandaCamera, PandaConfig
    from viewgrasp.state_machine import run_episode

    name, pose, planner, seed, clear = job
    config = PandaConfig(avoid_blocked_views=clear)

    def factory(table, obstacles, seed):  # type: ignore[no-untyped-def]
        return PandaCamera(table=table, obstacles_world=obstacles, config=config, seed=seed)

    result = run_episode(
        EpisodeConfig(
            object=name, pose=pose, planner=planner, seed=seed, robot="panda", detector="report"
        ),
        motion_factory=factory,
    )
    hidden = [v.occlusion.get("hidden_fraction", 0.0) for v in result.view_records]
    ik = [v.motion.get("ik_ms", 0.0) for v in result.view_records]
    return {
        "clear": clear,
        "success": result.success,
        "views": result.views,
        "stop_reason": result.stop_reason,
        "occluded_views": sum(1 for h in hidden if h > 0),
        "fully_hidden_views": sum(1 for h in hidden if h >= 0.999),
        "ik_ms": ik,
        "blocked_moves": sum(1 for v in result.view_records if v.motion.get("view_blocked")),
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--workers", type=int, default=2)
    parser.add_argument("--seed", type=int, default=0)
    args = parser.parse_args()
    from viewgrasp.sim.objects import REPORT_OBJECTS

    jobs = [
        (o, p, pl, args.seed, clear)
        for clear in VARIANTS.values()
        for o in REPORT_OBJECTS
        for p in range(10)
        for pl in ("pca", "fixed")
    ]
    t0 = time.perf_counter()
    with worker_pool(args.workers) as pool:
        rows = list(pool.map(_episode, jobs))
    print(f"{len(jobs)} episodes in {time.perf_counter() - t0:.0f} s")
    header = (
        f"{'variant':<15}{'success':>9}{'views':>7}{'occluded ep.':>14}{'occluded views':>16}"
        f"{'all hidden':>12}{'object_lost':>13}{'blocked moves':>15}{'IK ms/move':>12}"
    )
    print(header)
    summary = {}
    for label, clear in VARIANTS.items():
        mine = [r for r in rows if r["clear"] == clear]
        wins = [r["views"] for r in mine if r["success"]]
        ik = [t for r in mine for t in r["ik_ms"]]
        summary[label] = {
            "occluded_views": sum(r["occluded_views"] for r in mine),
            "ik": statistics.median(ik),
        }
        print(
            f"{label:<15}{len(wins):>6}/{len(mine):<2}{statistics.fmean(wins):>7.2f}"
            f"{sum(1 for r in mine if r['occluded_views']):>14}"
            f"{summary[label]['occluded_views']:>16}"
            f"{sum(r['fully_hidden_views'] for r in mine):>12}"
            f"{sum(1 for r in mine if r['stop_reason'] == 'object_lost'):>13}"
            f"{sum(r['blocked_moves'] for r in mine) if clear else '-':>15}"
            f"{summary[label]['ik']:>12.1f}"
        )
    a = summary["first solution"]
    for label in list(VARIANTS)[1:]:
        b = summary[label]
        if b["occluded_views"]:
            ratio = a["occluded_views"] / b["occluded_views"]
            print(f"occluded views first solution / {label}: {ratio:.2f}x")
        print(f"median IK time {label} / first solution: {b['ik'] / a['ik']:.2f}x")


if __name__ == "__main__":
    main()
