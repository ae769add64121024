"""The oracle's lower bound on views to a holding grasp, per object, pose and seed.

    .venv/bin/python benchmarks/oracle.py [--objects ycb-other] [--poses 0-9] [--seeds 0]
        [--witnesses runs/planners_s0] [--workers 2] [--out runs/oracle.csv]

For each episode key the oracle (``viewgrasp.truth.oracle``: it knows the true object) searches
the arm's views from 8 candidates, exhaustively to depth two and greedily beyond, for the fewest
views after which the default detector's stop holds (verified on the true mesh and lifted). One
CSV row per key is appended as soon as it is done, so a killed run resumes where it stopped
(keys already in ``--out`` are skipped; only with the same code: ``OUT.source`` holds the digest
of the code that began it). ``benchmarks/planners.py`` compares planners with it.

``--witnesses``: a benchmark folder of the same keys (``viewgrasp benchmark ... --verify``). The
bound is the least of the oracle's views and the views of every episode that held there, so a
key needs searching only for sequences shorter than its best episode (branch and bound: the
column ``max_views`` is the length searched); the bound comes out the same as after the full
search, at a fraction of the cost (most keys have an episode that held in two or three views).
"""

from __future__ import annotations

import argparse
import csv
import sys
import time
from concurrent.futures import as_completed
from pathlib import Path
from typing import Any

from viewgrasp._version import source_digest
from viewgrasp.bench.grid import worker_pool
from viewgrasp.grasp.registry import DEFAULT_DETECTOR

COLUMNS = (
    *("object", "pose", "seed", "max_views", "views", "sequence", "reason"),
    *("sequences", "referee_checks", "candidates", "wall_time_s"),
)


def _job(job: tuple[str, int, int, int, str]) -> dict[str, Any]:
    from viewgrasp.truth.oracle import OracleConfig, oracle_views

    name, pose, seed, max_views, detector = job
    config = OracleConfig(max_views=max_views, detector=detector)
    row = oracle_views(name, pose, seed=seed, config=config).to_dict()
    row["max_views"] = max_views
    row["views"] = "" if row["views"] is None else row["views"]
    row["sequence"] = " ".join(str(c) for c in row["sequence"])
    row["wall_time_s"] = round(row["wall_time_s"], 2)
    return row


def read_done(path: Path) -> set[tuple[str, int, int]]:
    """Keys (object, pose, seed) already in the CSV at ``path`` (none when it does not exist).

    Raises:
        SystemExit: the file's columns are not this script's (another version wrote it).
    """
    if not path.exists():
        return set()
    with path.open(newline="") as fh:
        reader = csv.DictReader(fh)
        if tuple(reader.fieldnames or ()) != COLUMNS:
            raise SystemExit(
                f"{path} has the columns {reader.fieldnames}, not {list(COLUMNS)}: it was"
                " written by another version of this script; give another --out"
            )
        return {(r["object"], int(r["pose"]), int(r["seed"])) for r in reader}


def check_source(out: Path) -> Path:
    """``OUT.source``, the digest of the code that began ``out`` (``source_digest``).

    Raises:
        SystemExit: ``out`` was begun by other code; resumed, it would mix the two codes' rows.
    """
    side = out.with_name(out.name + ".source")
    if out.exists() and side.exists() and (theirs := side.read_text().strip()) != source_digest():
        raise SystemExit(
            f"{out} was begun by other code (source {theirs}; this is {source_digest()}):"
            " give another --out, or delete it and its .source file"
        )
    return side


def witness_views(bench: str, detector: str) -> dict[tuple[str, int, int], int]:
    """The fewest views of an episode that held, per key of the benchmark folder ``bench``.

    Raises:
        SystemExit: its episodes ran another detector than the one bounded, or the referee
            judged them with another seat line than it judges the oracle's stops with: their
            views would bound another stop.
    """
    from viewgrasp.bench.bound import bound_views
    from viewgrasp.bench.results import episode_seat_lines, read_meta, summarize
    from viewgrasp.truth.verify import default_geometric_config

    theirs = read_meta(Path(bench)).get("settings", {}).get("detector")
    if theirs != detector:
        raise SystemExit(
            f"--witnesses {bench}: its episodes ran the detector {theirs!r}, the oracle bounds"
            f" {detector!r}; give --detector {theirs} or a folder of that detector"
        )
    line = default_geometric_config().seat_line
    if other := {x for x in episode_seat_lines(bench) if x not in (None, line)}:
        raise SystemExit(
            f"--witnesses {bench}: the referee judged its episodes with the seat line"
            f" {' and '.join(map(repr, sorted(other)))}, the oracle's stops are judged"
            f" with {line!r}: run the folder again with this code"
        )
    return {k: v for k, v in bound_views({}, summarize(bench).rows).items() if v is not None}


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--objects", default="ycb-other")
    parser.add_argument("--poses", default="0-9")
    parser.add_argument("--seeds", default="0")
    parser.add_argument(
        "--witnesses", help="a benchmark folder of the same keys: search below its best episode"
    )
    parser.add_argument("--workers", type=int, default=2)
    parser.add_argument("--out", default="runs/oracle.csv")
    parser.add_argument(
        "--detector",
        default=DEFAULT_DETECTOR,
        help=f"the episodes' detector, whose stop is bounded ({DEFAULT_DETECTOR})",
    )
    args = parser.parse_args()
    from viewgrasp.bench.grid import parse_int_range, parse_objects
    from viewgrasp.sim.objects import resolve_object

    poses = parse_int_range(args.poses, name="--poses", minimum=0)
    seeds = parse_int_range(args.seeds, name="--seeds", minimum=0)
    names = [resolve_object(o, scale=1.0).name for o in parse_objects(args.objects)]
    out = Path(args.out)
    side = check_source(out)
    done = read_done(out)
    from viewgrasp.truth.oracle import OracleConfig

    # The longest sequence searched without a witness; a bad detector name fails here.
    limit = OracleConfig(detector=args.detector).max_views
    witness = witness_views(args.witnesses, args.detector) if args.witnesses else {}
    keys = [(o, p, s) for o in names for p in poses for s in seeds if (o, p, s) not in done]
    # A witness that held in w views leaves sequences of at most w - 1 views to search (the
    # home view alone when w is 1 or 2: the oracle's home frame is the episodes' home frame).
    jobs = [
        (*k, max(1, min(limit, witness.get(k, limit + 1) - 1)), args.detector) for k in keys
    ]
    capped = sum(j[3] < limit for j in jobs)
    print(
        f"{len(jobs)} keys to search ({len(done)} already in {out}; {capped} below a witness)",
        flush=True,
    )
    out.parent.mkdir(parents=True, exist_ok=True)
    new_file = not out.exists()
    if new_file:
        side.write_text(source_digest() + "\n")
    t0 = time.perf_counter()
    with out.open("a", newline="") as fh, worker_pool(args.workers) as pool:
        writer = csv.DictWriter(fh, fieldnames=COLUMNS)
        if new_file:
            writer.writeheader()
        # The longest searches first: the pool's last minutes are not spent on one long key.
        order = sorted(jobs, key=lambda j: -j[3])
        futures = {pool.submit(_job, job): job for job in order}
        for k, future in enumerate(as_completed(futures), start=1):
            try:
                row = future.result()
            except Exception as exc:  # reported, not written: a resumed run tries it again
                print(f"[{k}/{len(jobs)}] {futures[future]}: {type(exc).__name__}: {exc}")
                continue
            writer.writerow(row)
            fh.flush()
            rate = k / (time.perf_counter() - t0)
            left = (len(jobs) - k) / rate
            views = row["views"] or "-"
            print(
                f"[{k}/{len(jobs)}] {row['object']} pose {row['pose']} seed {row['seed']}:"
                f" {views} views ({row['reason']}) | {left / 60:.0f} min left",
                flush=True,
            )
    return 0


if __name__ == "__main__":
    sys.exit(main())
