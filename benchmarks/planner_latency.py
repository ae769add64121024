"""Each planner's decision time per view on the same exploration states, on one core.

    .venv/bin/python benchmarks/planner_latency.py [--objects 011_banana,...] [--poses 0,4]
        [--views 6] [--planners all]

Runs fixed-path episodes (the arm, a detector that never reports a grasp, so every view is
planned from) and keeps each view's exploration state: fused cloud, map, views so far. Every
planner then decides from every state, timed, one planner per episode deciding from its states
in order (so a chain such as ``fixed_driven`` hands over where it would: at the fifth state).
``grasp_driven``'s time includes ``antipodal``'s ``uncertain_space`` that the explorer computes
for it when it reads it (a chain's first planner's views do not), after the view's detection
(untimed, as in an episode, where it is the grasp stage's time) has prepared the same cloud.
Prints the median and p90 [ms] per planner, and the ratio to ``fixed`` (timings are noisy here;
compare within one run).
"""

from __future__ import annotations

import argparse
import dataclasses
import os
import statistics
import sys
import time


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--objects", default="011_banana,021_bleach_cleanser,025_mug,065-d_cups")
    parser.add_argument("--poses", default="0,4")
    parser.add_argument("--views", type=int, default=6)
    parser.add_argument("--planners", default="all")
    args = parser.parse_args()
    for var in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
        os.environ[var] = "1"
    if hasattr(os, "sched_setaffinity"):
        os.sched_setaffinity(0, {sorted(os.sched_getaffinity(0))[0]})
    import numpy as np

    from viewgrasp import DepthCamera, EpisodeConfig
    from viewgrasp.grasp.registry import make_detector
    from viewgrasp.planners import PLANNERS, make_planner
    from viewgrasp.planners.fixed import FixedPlanner
    from viewgrasp.state_machine import run_episode

    states = []
    detector = make_detector("antipodal")

    class NeverStop:
        name = "never-stop"

        def detect(self, cloud, volume=None):  # type: ignore[no-untyped-def]
            return []

    original = FixedPlanner.next_view

    def keep(self, state):  # type: ignore[no-untyped-def]
        states.append(state)
        return original(self, state)

    FixedPlanner.next_view = keep  # type: ignore[method-assign]
    for name in args.objects.split(","):
        for pose in (int(p) for p in args.poses.split(",")):
            config = EpisodeConfig(object=name, pose=pose, planner="fixed", max_views=args.views)
            run_episode(config, camera=DepthCamera(nthreads=1), detector=NeverStop())
    FixedPlanner.next_view = original  # type: ignore[method-assign]
    names = list(PLANNERS) if args.planners == "all" else args.planners.split(",")
    print(f"{len(states)} states from {args.objects} poses {args.poses}; one core; ms per decision")
    print(f"{'planner':<18}{'median':>9}{'p90':>9}{'x fixed':>9}")
    medians = {}
    for planner_name in names:
        times = []
        planner = make_planner(planner_name)
        for state in states:
            if state.view_index == 1:  # a new episode: a new planner, which then decides in
                planner = make_planner(planner_name)  # order (a chain switches as it would)
            wants_uncertain = getattr(planner, "wants_uncertain_space", False)
            if wants_uncertain:
                # As in an episode: the view's detection has prepared this cloud already, and
                # the uncertain space is computed when the planner reads it.
                detector.detect(state.fused, state.volume)
                state = dataclasses.replace(
                    state,
                    uncertain_source=lambda s=state: detector.uncertain_space(s.fused, s.volume),  # type: ignore[attr-defined]
                )
            t = time.perf_counter()
            planner.next_view(state)
            times.append((time.perf_counter() - t) * 1e3)
        medians[planner_name] = statistics.median(times)
        ratio = medians[planner_name] / medians.get("fixed", medians[planner_name])
        p90 = float(np.percentile(times, 90))
        print(f"{planner_name:<18}{medians[planner_name]:>9.2f}{p90:>9.2f}{ratio:>9.0f}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
