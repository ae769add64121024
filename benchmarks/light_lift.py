"""Light objects in the lift test: thrown out of the simulated grip, and a mass floor's effect.

Does the simulated grip throw light objects out, and what does the lift's mass floor
(``LiftConfig.min_mass_kg``, 50 g by default since 2026-12-24) change?

    .venv/bin/python benchmarks/light_lift.py [--cases OBJECT:POSE,...]
        [--masses 0.0052,0.01,0.015,0.02,0.03,0.05] [--detector NAME]
    .venv/bin/python benchmarks/light_lift.py --relift DIR [DIR ...] [--min-mass-kg 0.05]
        [--planner fixed]

Without ``--relift``: for each case one fixed-path episode runs (the arm, seed 0,
``--detector``, default the default detector; the README's table is ``antipodal2-tips6``'s),
and its grasp is lifted as if the object weighed each of ``--masses`` (at least its published
mass: the floor of ``LiftConfig.min_mass_kg``), one row per case. A grasp that slips at a few
grams and holds at 50 g was thrown out by PyBullet's contact solver, not by the load.

With ``--relift``: the stops of a benchmark folder (``viewgrasp benchmark ... --verify``) whose
grasp was verified on the true mesh and whose object's published mass is under
``--min-mass-kg`` are lifted again with that floor (the episodes do not depend on the lift, so
this is what the benchmark would count with it: for folders measured before the floor was on,
or to try another floor); prints per folder, detector and seed the stops,
holds and precision before and after, and the changes by object. The other stops keep their
outcome. A folder without verified stops (run without ``--verify``) is an error.
"""

from __future__ import annotations

import argparse
import collections
import sys
from pathlib import Path

CASES = "062_dice:0,062_dice:3,062_dice:6,026_sponge:0,026_sponge:4,040_large_marker:6,065-e_cups:0"
MASSES = "0.0052,0.01,0.015,0.02,0.03,0.05"


def sweep(cases: str, masses: list[float], detector: str | None) -> None:
    """One row per case: the lift's outcome at each mass floor, on ``detector``'s grasp
    (None: the default detector's)."""
    from viewgrasp import EpisodeConfig
    from viewgrasp.grasp.base import Grasp
    from viewgrasp.state_machine import run_episode
    from viewgrasp.truth.lift import LiftConfig, lift_test
    from viewgrasp.truth.verify import rest_placement

    chosen = {} if detector is None else {"detector": detector}
    print(f"{'case':<22}" + "".join(f"{m * 1000:>18.1f} g" for m in masses))
    for case in cases.split(","):
        name, pose = case.split(":")
        config = EpisodeConfig(object=name, pose=int(pose), planner="fixed", **chosen)
        result = run_episode(config)
        if result.grasp is None:
            print(f"{case}: no grasp on the fixed path")
            continue
        grasp, placed = Grasp.from_dict(result.grasp), rest_placement(result)
        cells = [
            lift_test(placed, grasp, seed=0, config=LiftConfig(min_mass_kg=m)).reason
            for m in masses
        ]
        print(f"{case:<22}" + "".join(f"{c:>20}" for c in cells), flush=True)


def relift(folder: Path, floor_kg: float, planner: str) -> None:
    """Re-lift the verified stops of objects lighter than ``floor_kg`` in one folder."""
    from viewgrasp.episode import read_episode
    from viewgrasp.grasp.base import Grasp
    from viewgrasp.sim.masses import published_mass_kg
    from viewgrasp.truth.lift import LiftConfig, lift_test
    from viewgrasp.truth.verify import rest_placement

    config = LiftConfig(min_mass_kg=floor_kg)
    files = sorted((folder / "episodes").glob("*.json"))
    if not files:
        raise SystemExit(f"{folder}: no episodes/*.json (a `viewgrasp benchmark` folder?)")
    # (detector, seed) -> [stops, holds before, holds after, lifted again]
    groups: dict[tuple[str, int], list[int]] = collections.defaultdict(lambda: [0, 0, 0, 0])
    changes: dict[tuple[str, int], collections.Counter[str]] = collections.defaultdict(
        collections.Counter
    )
    verified_any = False
    for path in files:
        episode = read_episode(path)
        if episode.config.planner != planner or episode.stop_reason != "grasp_found":
            continue
        key = (episode.config.detector, episode.config.seed)
        counts = groups[key]
        counts[0] += 1
        verified_any |= episode.grasp_verified is not None
        held = bool(episode.grasp_verified) and bool(episode.grasp_lifted)
        counts[1] += held
        if not episode.grasp_verified or episode.grasp is None:
            continue
        placed = rest_placement(episode)
        mass = published_mass_kg(placed.spec)
        if mass is None or mass >= floor_kg:
            counts[2] += held
            continue
        outcome = lift_test(
            placed, Grasp.from_dict(episode.grasp), seed=episode.config.seed, config=config
        )
        counts[2] += outcome.lifted
        counts[3] += 1
        if outcome.lifted != held:
            change = "now lifted" if outcome.lifted else outcome.reason
            changes[key][f"{episode.config.object} {change}"] += 1
    if not groups:
        print(f"{folder}: no stops of planner {planner}")
        return
    if not verified_any:
        raise SystemExit(f"{folder}: no stop was verified (run the benchmark with --verify)")
    for (detector, seed), (stops, before, after, again) in sorted(groups.items()):
        print(
            f"{folder} ({planner}, {detector}, seed {seed}): {stops} stops, {again} lifted again"
            f" (verified, lighter than {floor_kg * 1000:g} g); holds {before} -> {after},"
            f" precision {before / stops:.1%} -> {after / stops:.1%}"
        )
        for change, count in sorted(changes[(detector, seed)].items()):
            print(f"    {change}: {count}")


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--cases", default=CASES, help="OBJECT:POSE,... for the mass sweep")
    parser.add_argument("--masses", default=MASSES, help="mass floors of the sweep, [kg]")
    parser.add_argument("--relift", nargs="+", type=Path, help="benchmark folders to re-lift")
    parser.add_argument("--min-mass-kg", type=float, default=0.05, help="the floor (0.05)")
    parser.add_argument("--planner", default="fixed", help="the stops of this planner (fixed)")
    parser.add_argument(
        "--detector", help="the sweep's detector (default: the default detector's grasps)"
    )
    args = parser.parse_args()
    if args.relift and args.detector:
        parser.error("--detector chooses the sweep's grasps; --relift lifts the folders' own stops")
    if args.relift:
        for folder in args.relift:
            relift(folder, args.min_mass_kg, args.planner)
    else:
        sweep(args.cases, [float(m) for m in args.masses.split(",")], args.detector)
    return 0


if __name__ == "__main__":
    sys.exit(main())
