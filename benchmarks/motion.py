"""IK + planning time per view for the Panda, and what the straight-path shortcut is worth.

Each report object stands at pose 0; the camera starts at home and walks the 0.5 m view sphere
in 10 deg steps about a random axis through the object (as the PCA planner moves), for
``--walks`` walks of ``--steps`` moves. Every move is timed (IK with restarts + joint planning +
dense re-check, as ``PandaCamera.move_to`` does it) for two variants in the same run:

- ``direct-first``: the straight joint segment, then OMPL RRTConnect if it is blocked (default);
- ``ompl-always``: OMPL RRTConnect for every move.

Prints the median, 90th percentile and largest time per move, how moves ended, and the ratio
of the medians. The target is a median of at most 200 ms per view on this machine.

    python benchmarks/motion.py [--walks 4] [--steps 9] [--seed 0]
    python benchmarks/motion.py --episodes runs/panda_bench   # times from a benchmark folder
"""

from __future__ import annotations

import argparse
import json
import math
import statistics
from collections import Counter
from pathlib import Path

import numpy as np

from viewgrasp.geometry import look_at, rotate_about_axis, unit
from viewgrasp.robot import HOME_POSITION_WORLD
from viewgrasp.robot.motion_planning import MotionPlanningConfig
from viewgrasp.robot.panda import PandaCamera, PandaConfig
from viewgrasp.sim.objects import REPORT_OBJECTS, place_object, resolve_object
from viewgrasp.workspace import TableSpec

VARIANTS = {
    "direct-first": PandaConfig(),
    "ompl-always": PandaConfig(planning=MotionPlanningConfig(try_direct=False)),
}


def walk_targets(
    centre: np.ndarray, rng: np.random.Generator, steps: int
) -> list[tuple[np.ndarray, np.ndarray]]:
    eye = np.array(HOME_POSITION_WORLD)
    out = [(look_at(eye, centre), centre)]
    axis = unit(np.cross(unit(eye - centre), unit(rng.normal(size=3))))
    eye = centre + 0.5 * unit(eye - centre)
    for _ in range(steps):
        eye = rotate_about_axis(eye, axis=axis, angle_rad=math.radians(10.0), center=centre)
        if eye[2] < 0.10:
            axis = -axis
            eye = rotate_about_axis(eye, axis=axis, angle_rad=math.radians(20.0), center=centre)
        out.append((look_at(eye, centre), centre))
    return out


def time_variants(walks: int, steps: int, seed: int) -> None:
    times: dict[str, list[float]] = {name: [] for name in VARIANTS}
    ends: dict[str, Counter[str]] = {name: Counter() for name in VARIANTS}
    rng = np.random.default_rng(seed)
    for name in REPORT_OBJECTS:
        mesh = place_object(resolve_object(name), 0).mesh_world
        centre = np.asarray(mesh.centroid)
        for _ in range(walks):
            targets = walk_targets(centre, rng, steps)
            for variant, config in VARIANTS.items():
                arm = PandaCamera(
                    table=TableSpec(), obstacles_world=[mesh], config=config, seed=seed
                )
                for T, look in targets:
                    result = arm.move_to(T, look_at_world=look)
                    times[variant].append(result.info["ik_ms"] + result.info["planning_ms"])
                    ends[variant][result.info.get("fallback", "unreachable")] += 1
                    if result.reached:
                        ends[variant][f"path {result.info['method']}"] += 1
                arm.close()
    print(f"{sum(len(v) for v in times.values()) // len(VARIANTS)} moves per variant")
    print(f"{'variant':<14} {'median ms':>10} {'p90 ms':>9} {'max ms':>9}  moves")
    for variant, values in times.items():
        p90 = float(np.percentile(values, 90))
        print(
            f"{variant:<14} {statistics.median(values):>10.1f} {p90:>9.1f} {max(values):>9.1f}"
            f"  {dict(ends[variant])}"
        )
    a, b = (statistics.median(times[v]) for v in VARIANTS)
    print(f"median ompl-always / direct-first: {b / a:.2f}x")


def from_episodes(folder: Path) -> None:
    values: list[float] = []
    by_fallback: Counter[str] = Counter()
    for path in sorted((folder / "episodes").glob("*.json")):
        data = json.loads(path.read_text())
        for view in data["view_records"]:
            motion = view.get("motion", {})
            if "ik_ms" in motion:
                values.append(float(motion["ik_ms"]) + float(motion["planning_ms"]))
                by_fallback[motion.get("fallback", "-")] += 1
    if not values:
        raise SystemExit(f"no Panda moves in {folder}/episodes (was it run with --robot panda?)")
    p90 = float(np.percentile(values, 90))
    print(
        f"{len(values)} moves that reached a view in {folder}: IK + planning median"
        f" {statistics.median(values):.1f} ms, p90 {p90:.1f} ms, max {max(values):.1f} ms;"
        f" by fallback {dict(by_fallback)}"
    )


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--walks", type=int, default=4, help="walks per object (4)")
    parser.add_argument("--steps", type=int, default=9, help="10-degree moves per walk (9)")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--episodes", type=Path, help="read the moves of a benchmark folder")
    args = parser.parse_args()
    if args.episodes is not None:
        from_episodes(args.episodes)
    else:
        time_variants(args.walks, args.steps, args.seed)


if __name__ == "__main__":
    main()
