"""The feasibility bound per object and pose: does a holding grasp exist for this gripper at all?

    .venv/bin/python benchmarks/feasibility.py [--objects ycb-other] [--poses 0-9] [--seed 0]
        [--workers 2] [--out runs/feasible.csv] [--detectors-rows ROWS.csv] [--reuse]
        [--markdown FILE.md] [--detector antipodal2] [--seat-line centres|best]

Each object is settled at each spawn pose and seen from the whole upper view sphere (25 views,
free camera, ``viewgrasp.truth.feasibility``); the default detector's best grasps on that
complete observation are checked by the referee (true mesh and lift); ``--detector`` names
another antipodal detector whose grasps make the bound, and ``--seat-line`` the line the
referee's seat test judges (``GeometricCheckConfig.seat_line``). Prints feasible poses per
object and in all, and writes one CSV row per object and pose. Each finished pose is also
appended to ``OUT.partial.jsonl`` at once: a killed run started again with the same arguments
goes on where it stopped (the file is removed when the bound is complete). The CSV records the
seat line each pose was judged with; ``--reuse`` reads it without writing it and refuses a bound
of another line (a CSV without the column was judged with ``centres``, the rule before). With
``--detectors-rows`` (the ``--rows`` file of ``benchmarks/detectors.py`` on the same objects
and poses), it also reports
each detector's holding success over all episodes and over the feasible ones: feasible by the
bound alone, and by the bound or a witness (an episode of any detector whose grasp held there).
"""

from __future__ import annotations

import argparse
import csv
import sys
import time
from collections import defaultdict
from collections.abc import Container
from pathlib import Path
from typing import Any

sys.path.insert(0, str(Path(__file__).resolve().parent))
import journal

#: The columns of the bound's CSV.
KEYS = ("object", "pose", "seed", "feasible", "views", "fused_points", "checked", "holding",
        "settle_status", "wall_time_s", "seat_line")  # fmt: skip


def _job(job: tuple[str, int, int, str, str]) -> dict[str, Any]:
    from viewgrasp.truth.feasibility import check_feasible
    from viewgrasp.truth.geometric import GeometricCheckConfig

    name, pose, seed, detector, seat_line = job
    geometric = GeometricCheckConfig(seat_line=seat_line)  # type: ignore[arg-type]
    found = check_feasible(name, pose, seed=seed, detector_name=detector, geometric=geometric)
    return {**found.to_dict(), "seat_line": seat_line}


def other_seat_line(path: str, rows: list[dict[str, Any]], line: str) -> str:
    """A sentence when the rows of a CSV (of this script or ``grasp_search.py``) were judged
    with another seat line than ``line``, else ``""``. A CSV made before the column was
    recorded was judged with the centres' line, the referee's rule until late 2026-12-24."""
    lines = sorted({r.get("seat_line") or "centres" for r in rows})
    if lines == [line]:
        return ""
    return f"{path} was judged with the seat line {', '.join(map(repr, lines))}, not {line!r}"


def detector_episodes(rows_csv: str, keys: Container[tuple[str, int]]) -> list[dict[str, Any]]:
    """The rows of ``benchmarks/detectors.py --rows`` whose (object, pose) is in ``keys``, each
    with ``held``: its grasp verified and lifted."""
    with open(rows_csv, newline="") as fh:
        episodes = [r for r in csv.DictReader(fh) if (r["object"], int(r["pose"])) in keys]
    for r in episodes:
        r["held"] = r["verified"] == "True" and r["lifted"] == "True"
    return episodes


def _progress(row: dict[str, Any]) -> str:
    return (
        f"{row['object']} pose {row['pose']}: feasible {row['feasible']} ({row['holding']}"
        f"/{row['checked']} checked held; {' '.join(row['reasons'])})"
    )


def referee_seat_line() -> str:
    """The seat line the referee judges by default (``GeometricCheckConfig``'s), so that the
    bound (and ``grasp_search.py``'s search) follows the referee when its rule changes."""
    from viewgrasp.truth.geometric import GeometricCheckConfig

    return GeometricCheckConfig().seat_line


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--objects", default="ycb-other")
    parser.add_argument("--poses", default="0-9")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--workers", type=int, default=2)
    parser.add_argument("--out", default="runs/feasible.csv")
    parser.add_argument("--detectors-rows", default="")
    parser.add_argument(
        "--detector", default="", help="the antipodal detector of the bound (the default's)"
    )
    referee_line = referee_seat_line()
    parser.add_argument(
        "--seat-line",
        default=referee_line,
        choices=("centres", "best"),
        help=f"the seat line judged (GeometricCheckConfig.seat_line; default {referee_line})",
    )
    parser.add_argument(
        "--reuse", action="store_true", help="read the bound from --out instead of computing it"
    )
    parser.add_argument(
        "--markdown", default="", help="with --detectors-rows: a per-object table to this file"
    )
    args = parser.parse_args()
    from viewgrasp.bench.grid import parse_int_range, parse_objects
    from viewgrasp.grasp.registry import DEFAULT_DETECTOR, antipodal_config

    detector = args.detector or DEFAULT_DETECTOR
    antipodal_config(detector)  # a wrong name fails here, before any work
    poses = parse_int_range(args.poses, name="--poses", minimum=0)
    objects = parse_objects(args.objects)
    jobs = [(o, p, args.seed, detector, args.seat_line) for o in objects for p in poses]
    rows: list[dict[str, Any]] = []
    t0 = time.perf_counter()

    if args.reuse:  # the bound of an earlier run, for the same grid
        with open(args.out, newline="") as fh:
            wanted = {(o, p) for o, p, *_ in jobs}
            for r in csv.DictReader(fh):
                if (r["object"], int(r["pose"])) in wanted and int(r["seed"]) == args.seed:
                    rows.append({**r, "pose": int(r["pose"]), "feasible": r["feasible"] == "True"})
        if len(rows) != len(jobs):
            print(f"{args.out} holds {len(rows)} of the {len(jobs)} poses asked", file=sys.stderr)
            return 2
        if other := other_seat_line(args.out, rows, args.seat_line):
            print(f"{other} (--seat-line): run it again without --reuse, or pass that line",
                  file=sys.stderr)  # fmt: skip
            return 2
    else:
        Path(args.out).parent.mkdir(parents=True, exist_ok=True)
        path = Path(args.out).with_suffix(".partial.jsonl")
        settings = {"detector": detector, "seed": args.seed, "seat_line": args.seat_line}
        got = journal.run_pool(
            path, settings, jobs, _job, key=lambda r: (r["object"], r["pose"], r["seed"]),
            job_key=lambda j: j[:3], workers=args.workers, describe=_progress,
        )  # fmt: skip
        if isinstance(got, str):
            print(got, file=sys.stderr)
            return 2
        rows = got
        with open(args.out, "w", newline="") as fh:  # --reuse leaves the file as it is
            writer = csv.writer(fh)
            writer.writerow(KEYS)
            writer.writerows([[r[k] for k in KEYS] for r in rows])
        path.unlink()
    by_object: dict[str, list[bool]] = defaultdict(list)
    for r in rows:
        by_object[r["object"]].append(bool(r["feasible"]))
    feasible = sum(sum(v) for v in by_object.values())
    print(f"feasible poses: {feasible}/{len(rows)} ({time.perf_counter() - t0:.0f} s)")
    never = sorted(o for o, v in by_object.items() if not any(v))
    print(f"objects with no feasible pose ({len(never)}): {', '.join(never) or '-'}")
    if args.detectors_rows:
        bound = {(r["object"], int(r["pose"])): bool(r["feasible"]) for r in rows}
        episodes = detector_episodes(args.detectors_rows, bound)
        # A witness: some detector's episode held there, so a holding grasp exists even where
        # the bound's 20 grasps found none.
        witness = {(r["object"], int(r["pose"])) for r in episodes if r["held"]}
        either = {key: ok or key in witness for key, ok in bound.items()}
        print(
            f"feasible poses, the bound or a holding episode: {sum(either.values())}/{len(either)}"
            f" ({sum(either.values()) - sum(bound.values())} by a witness only)"
        )
        counts: dict[tuple[str, str], list[int]] = defaultdict(lambda: [0] * 6)
        for r in episodes:
            key, c = (r["object"], int(r["pose"])), counts[(r["detector"], r["planner"])]
            for k, value in enumerate((1, r["held"], bound[key], r["held"] and bound[key])):
                c[k] += value
            c[4] += either[key]
            c[5] += r["held"] and either[key]
        print(
            "| detector | planner | holds, all episodes | holds, feasible by the bound"
            " | holds, feasible by the bound or a witness |"
        )
        print("|---|---|---|---|---|")
        for (det, planner), (n, h, nf, hf, ne, he) in counts.items():
            cells = [f"{h}/{n} ({100 * h / n:.0f} %)"]
            for a, b in ((hf, nf), (he, ne)):
                cells.append(f"{a}/{b} ({100 * a / b:.0f} %)" if b else "-")
            print(f"| {det} | {planner} | " + " | ".join(cells) + " |")
        if args.markdown:
            Path(args.markdown).write_text(_by_object(bound, either, episodes, detector))
            print(f"feasibility by object written to {args.markdown}")
    return 0


def _by_object(
    bound: dict[tuple[str, int], bool],
    either: dict[tuple[str, int], bool],
    episodes: list[dict[str, Any]],
    bound_detector: str,
) -> str:
    """One row per object: feasible poses (the bound, made with ``bound_detector``; the bound or
    a witness) and each detector's holding episodes, out of the poses run."""
    detectors = list(dict.fromkeys(f"{r['detector']} ({r['planner']})" for r in episodes))
    held: dict[tuple[str, str], int] = defaultdict(int)
    for r in episodes:
        held[(r["object"], f"{r['detector']} ({r['planner']})")] += r["held"]
    objects = list(dict.fromkeys(o for o, _ in bound))
    lines = [
        "Feasibility by object: poses where a holding grasp exists (the bound: the 20 best"
        f" grasps of `{bound_detector}`, without its seat, width and load checks, on the"
        " complete observation; or a witness: an episode of any detector held there), and each"
        " detector's holding episodes. Written by `benchmarks/feasibility.py --detector"
        f" {bound_detector} --detectors-rows ROWS.csv --markdown FILE`.",
        "",
        "| object | poses | feasible (bound) | feasible (bound or witness) | "
        + " | ".join(f"holds, {d}" for d in detectors)
        + " |",
        "|---|---|---|---|" + "---|" * len(detectors),
    ]
    for o in objects:
        keys = [k for k in bound if k[0] == o]
        cells = [str(len(keys)), *(str(sum(d[k] for k in keys)) for d in (bound, either))]
        cells += [str(held[(o, d)]) for d in detectors]
        lines.append(f"| {o} | " + " | ".join(cells) + " |")
    return "\n".join(lines) + "\n"


if __name__ == "__main__":
    sys.exit(main())
