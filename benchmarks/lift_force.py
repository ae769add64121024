"""The lift test's squeeze force and time step against each other, on the default detector's grasps.

Usage: python benchmarks/lift_force.py [--cases OBJECT:POSE,...] [--workers 1]

For each case one fixed-path episode runs (the arm, seed 0, the default detector keeps the
first grasp it finds), and that grasp is lifted with each finger force and time step of the
grid (70 N and 30 N at 240 Hz, the same at 960 Hz). A light object that drops at 70 N / 240 Hz
but holds at 960 Hz was thrown out by the contact solver, not by physics; the lift test's force
(``LiftConfig.finger_force_n``) is chosen so that 240 Hz agrees with 960 Hz. The default cases
are light fruit and heavier objects held off their centre of mass.
"""

from __future__ import annotations

import argparse
import sys
from typing import Any

from viewgrasp.bench.grid import worker_pool

CASES = "012_strawberry:6,013_apple:7,014_lemon:1,014_lemon:3,014_lemon:6,014_lemon:9,015_peach:9"
CASES += ",016_pear:0,016_pear:8,021_bleach_cleanser:7,021_bleach_cleanser:8,048_hammer:0"
CASES += ",048_hammer:3,006_mustard_bottle:0,004_sugar_box:1,003_cracker_box:2"
GRID = ((70.0, 240), (30.0, 240), (70.0, 960), (30.0, 960))


def _case(job: tuple[str, int]) -> str:
    from viewgrasp import EpisodeConfig
    from viewgrasp.sim.physics import PhysicsConfig
    from viewgrasp.state_machine import run_episode
    from viewgrasp.truth.lift import LiftConfig, lift_test
    from viewgrasp.truth.verify import rest_placement

    name, pose = job
    result = run_episode(EpisodeConfig(object=name, pose=pose, planner="fixed"))
    if result.grasp is None:
        return f"{name} pose {pose}: no grasp"
    from viewgrasp.grasp.base import Grasp

    grasp, placed = Grasp.from_dict(result.grasp), rest_placement(result)
    cells: list[Any] = []
    for force, hz in GRID:
        config = LiftConfig(finger_force_n=force, physics=PhysicsConfig(timestep_s=1.0 / hz))
        outcome = lift_test(placed, grasp, seed=0, config=config)
        cells.append(f"{force:g} N/{hz} Hz {outcome.reason}")
    return f"{name} pose {pose}: " + ", ".join(cells)


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--cases", default=CASES)
    parser.add_argument("--workers", type=int, default=1)
    args = parser.parse_args()
    jobs = [(c.split(":")[0], int(c.split(":")[1])) for c in args.cases.split(",")]
    with worker_pool(args.workers) as pool:
        for line in pool.map(_case, jobs):
            print(line, flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
