"""The referee's seat test with the line between the pads' patches chosen two ways, on the
stops of benchmark folders: which verdicts change, and what the lift said of them.

Usage: python benchmarks/referee_seat.py DIR [DIR ...] [--planner fixed] [--against BASE]

``pads_not_seated`` (``truth/geometric.py``) asks whether the line between the two patches the
pads first meet lies inside both friction cones. ``seat_line="centres"`` (the referee's rule until
late 2026-12-24) takes the line between the patches' centres; ``"best"`` (the referee's rule since)
the line between a hit of one patch and a hit of the other nearest inside both cones, which is
where two patch contacts can squeeze.
For every stop of ``--planner`` in each folder (``viewgrasp benchmark ... --verify``), the grasp
is checked again on the true mesh both ways (the line of the referee's rule when the folder ran
must give every verdict the folder recorded: it prints how many differ under each line); the
lift does not depend on the geometric check, so the folder's lift outcome stands.
Prints per folder the stops, the holds (verified and lifted) and precision under each rule,
how many verdicts change, how many of the changed lifted, and the changes by object with the
recorded seated width. With ``--against BASE`` (a folder of the same grid, for example the
default detector's), each folder's episodes are paired with BASE's under each line: how many
hold in one and not the other, with McNemar's exact test (BASE's stops are printed first).
"""

from __future__ import annotations

import argparse
import collections
import sys
from pathlib import Path

from scipy.stats import binomtest

Key = tuple[str, int, int]


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("folders", nargs="+", type=Path, help="benchmark folders (--verify)")
    parser.add_argument("--planner", default="fixed", help="the planner's stops (fixed)")
    parser.add_argument(
        "--against",
        type=Path,
        help="a benchmark folder of the same grid to pair each folder's episodes with: holds"
        " only in one or the other under each line, with McNemar's exact test",
    )
    args = parser.parse_args()
    base = judged(args.against, args.planner) if args.against else None
    for folder in args.folders:
        held = judged(folder, args.planner)
        if base is None:
            continue
        keys = sorted(set(base) & set(held))
        if not keys:
            raise SystemExit(
                f"{folder} and {args.against}: no episode of planner {args.planner} in common"
                f" ({len(held)} here, {len(base)} there; both are judged on --planner's episodes)"
            )
        for k, line in enumerate(("the centres' line", "the best line")):
            only_base = sum(base[e][k] and not held[e][k] for e in keys)
            only_here = sum(held[e][k] and not base[e][k] for e in keys)
            n = only_base + only_here
            p = 1.0 if n == 0 else float(binomtest(only_here, n, 0.5).pvalue)
            print(
                f"  against {args.against}, {line}, {len(keys)} episodes in common:"
                f" {sum(held[e][k] for e in keys)} against {sum(base[e][k] for e in keys)} hold;"
                f" {only_here} only here, {only_base} only there (McNemar p = {p:.2g})"
            )
    return 0


def judged(folder: Path, planner: str) -> dict[Key, tuple[bool, bool]]:
    """Print the folder's stops under both lines (the module doc) and return, per episode of
    ``planner`` (object, pose, seed), whether it holds under the centres' and the best line."""
    import dataclasses

    from viewgrasp.episode import read_episode
    from viewgrasp.grasp.base import Grasp
    from viewgrasp.truth.geometric import GeometricCheckConfig, TrueObject, check_grasp
    from viewgrasp.truth.verify import rest_placement

    # Both lines named, whichever the referee's default is.
    centres = dataclasses.replace(GeometricCheckConfig(), seat_line="centres")
    best = dataclasses.replace(centres, seat_line="best")
    files = sorted((folder / "episodes").glob("*.json"))
    if not files:
        raise SystemExit(f"{folder}: no episodes/*.json (a `viewgrasp benchmark` folder?)")
    stops = holds_centres = holds_best = lifted_changed = 0
    mismatched = collections.Counter[str]()
    changed: list[str] = []
    by_object: collections.Counter[str] = collections.Counter()
    held: dict[Key, tuple[bool, bool]] = {}
    for path in files:
        episode = read_episode(path)
        if episode.config.planner != planner:
            continue
        key = (episode.config.object, episode.config.pose, episode.config.seed)
        held[key] = (False, False)
        if episode.grasp is None:
            continue
        if episode.grasp_verified is None or episode.grasp_lifted is None:
            raise SystemExit(f"{path}: not verified (run the benchmark with --verify)")
        stops += 1
        grasp, placed = Grasp.from_dict(episode.grasp), rest_placement(episode)
        truth = TrueObject(placed.mesh_world, seed=episode.config.seed)
        before = check_grasp(grasp, truth, config=centres)
        after = check_grasp(grasp, truth, config=best)
        # The folder's verdicts were the referee's rule when it ran (the centres' line before
        # late 2026-12-24, the best line since): one line's check must give them all again
        # (otherwise another version of the check would be judged here).
        mismatched["centres"] += before.ok != episode.grasp_verified
        mismatched["best"] += after.ok != episode.grasp_verified
        lifted = bool(episode.grasp_lifted)
        held[key] = (before.ok and lifted, after.ok and lifted)
        holds_centres += before.ok and lifted
        holds_best += after.ok and lifted
        if after.ok != before.ok:
            lifted_changed += lifted
            by_object[episode.config.object] += 1
            seated = before.seated_width_m
            changed.append(
                f"  {episode.config.object} pose {episode.config.pose}: {before.reason}"
                f" -> {after.reason}, width {grasp.width_m * 1000:.1f} mm, seated"
                f" {'-' if seated is None else f'{seated * 1000:.1f} mm'},"
                f" pad angles {before.pad_angle_a_deg:.0f}/{before.pad_angle_b_deg:.0f} ->"
                f" {after.pad_angle_a_deg:.0f}/{after.pad_angle_b_deg:.0f} deg,"
                f" {'lifted' if lifted else 'not lifted'}"
            )
    print(
        f"{folder} ({planner}): {stops} stops; holds {holds_centres} with the centres'"
        f" line ({holds_centres / max(stops, 1):.1%} precision), {holds_best} with the best"
        f" line ({holds_best / max(stops, 1):.1%}); {len(changed)} verdicts change, of which"
        f" {lifted_changed} lifted; the folder's verdicts differ from the centres' line's in"
        f" {mismatched['centres']}, from the best line's in {mismatched['best']}"
    )
    if min(mismatched.values(), default=0) > 0:
        print(f"  warning: neither line gives all of {folder}'s verdicts (other code?)")
    print("  by object: " + ", ".join(f"{o} {n}" for o, n in by_object.most_common()))
    print("\n".join(changed), flush=True)
    return held


if __name__ == "__main__":
    sys.exit(main())
