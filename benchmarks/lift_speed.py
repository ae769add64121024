"""The lift test's wall time with the hand's orientation converted once per move (as now) and
at every step (as before 2026-12-24), alternately on the same grasps, and whether the two give
the same outcome to the last bit.

Usage: python benchmarks/lift_speed.py DIR [--planner fixed] [--limit 40]

For the first ``--limit`` stops of ``--planner`` in a benchmark folder (``0``: all of them),
each grasp is lifted twice, once each way (which goes first alternates); prints the median wall
time of each and their ratio, the stops whose two outcomes differ in any field but the wall time
(reason, detail, rise, finger gap, simulated time), and those whose outcome differs from the one
the folder recorded (``--verify``): there should be none.
"""

from __future__ import annotations

import argparse
import statistics
import sys
from pathlib import Path


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("folder", type=Path, help="a benchmark folder (episodes/*.json)")
    parser.add_argument("--planner", default="fixed")
    parser.add_argument("--limit", type=int, default=40, help="stops to lift (0: all)")
    args = parser.parse_args()

    from viewgrasp.episode import read_episode
    from viewgrasp.grasp.base import Grasp
    from viewgrasp.sim.physics import pb_quat
    from viewgrasp.truth import lift
    from viewgrasp.truth.verify import rest_placement

    cached = lift._Gripper.move_to

    def every_step(self: lift._Gripper, T_world_hand) -> None:  # type: ignore[no-untyped-def]
        # The conversion at every step, as before the cache.
        pose = {"jointChildPivot": T_world_hand[:3, 3].tolist()}
        pose["jointChildFrameOrientation"] = pb_quat(T_world_hand[:3, :3])
        force = self.cfg.hand_max_force_n
        lift.pybullet.changeConstraint(self.constraint, **pose, maxForce=force, **self.sim.c)

    stops = []
    for path in sorted((args.folder / "episodes").glob("*.json")):
        episode = read_episode(path)
        if episode.config.planner == args.planner and episode.grasp is not None:
            stops.append(episode)
        if args.limit and len(stops) >= args.limit:
            break
    if not stops:
        raise SystemExit(f"{args.folder}: no stops of {args.planner!r}")
    times: dict[str, list[float]] = {"cached": [], "every step": []}
    differ, recorded = [], []
    for k, episode in enumerate(stops):
        grasp, placed = Grasp.from_dict(episode.grasp), rest_placement(episode)
        outcomes = {}
        order = ("cached", "every step") if k % 2 == 0 else ("every step", "cached")
        for way in order:
            lift._Gripper.move_to = cached if way == "cached" else every_step  # type: ignore[method-assign]
            try:
                outcome = lift.lift_test(placed, grasp, seed=episode.config.seed)
            finally:
                lift._Gripper.move_to = cached  # type: ignore[method-assign]
            times[way].append(outcome.wall_time_s)
            fields = outcome.to_dict()
            fields.pop("wall_time_s")
            outcomes[way] = fields
        name = f"{episode.config.object} pose {episode.config.pose}"
        if outcomes["cached"] != outcomes["every step"]:
            differ.append(name)
        before = dict((episode.verification or {}).get("lift") or {})
        before.pop("wall_time_s", None)
        if before and before != outcomes["cached"]:
            recorded.append(name)
    a, b = statistics.median(times["cached"]), statistics.median(times["every step"])
    print(
        f"{len(stops)} lifts each way: median {a * 1e3:.0f} ms cached, {b * 1e3:.0f} ms at every"
        f" step, ratio {b / a:.2f}x; outcomes that differ: {len(differ)}"
        + (f" ({', '.join(differ)})" if differ else "")
        + f"; differ from the folder's: {len(recorded)}"
        + (f" ({', '.join(recorded)})" if recorded else "")
    )
    return 1 if differ or recorded else 0


if __name__ == "__main__":
    sys.exit(main())
