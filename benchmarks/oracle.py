"""The oracle's lower bound on views to a holding grasp, per object, pose and seed.

    .venv/bin/python benchmarks/oracle.py [--objects ycb-other] [--poses 0-9] [--seeds 0]
        [--workers 2] [--out runs/oracle.csv]

For each episode key the oracle (``viewgrasp.truth.oracle``: it knows the true object) searches
the arm's views from 8 candidates, exhaustively to depth two and greedily beyond, for the fewest
views after which the default detector's stop holds (verified on the true mesh and lifted). One
CSV row per key is appended as soon as it is done, so a killed run resumes where it stopped
(keys already in ``--out`` are skipped). ``benchmarks/planners.py`` compares planners with it.
"""

from __future__ import annotations

import argparse
import csv
import sys
import time
from concurrent.futures import ProcessPoolExecutor, as_completed
from pathlib import Path
from typing import Any

COLUMNS = (
    *("object", "pose", "seed", "views", "sequence", "reason"),
    *("sequences", "referee_checks", "candidates", "wall_time_s"),
)


def _job(job: tuple[str, int, int]) -> dict[str, Any]:
    from viewgrasp.truth.oracle import oracle_views

    name, pose, seed = job
    row = oracle_views(name, pose, seed=seed).to_dict()
    row["views"] = "" if row["views"] is None else row["views"]
    row["sequence"] = " ".join(str(c) for c in row["sequence"])
    row["wall_time_s"] = round(row["wall_time_s"], 2)
    return row


def read_done(path: Path) -> set[tuple[str, int, int]]:
    """Keys (object, pose, seed) already in the CSV at ``path`` (none when it does not exist)."""
    if not path.exists():
        return set()
    with path.open(newline="") as fh:
        return {(r["object"], int(r["pose"]), int(r["seed"])) for r in csv.DictReader(fh)}


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--objects", default="ycb-other")
    parser.add_argument("--poses", default="0-9")
    parser.add_argument("--seeds", default="0")
    parser.add_argument("--workers", type=int, default=2)
    parser.add_argument("--out", default="runs/oracle.csv")
    args = parser.parse_args()
    from viewgrasp.bench.grid import parse_int_range, parse_objects
    from viewgrasp.sim.objects import resolve_object

    poses = parse_int_range(args.poses, name="--poses", minimum=0)
    seeds = parse_int_range(args.seeds, name="--seeds", minimum=0)
    names = [resolve_object(o, scale=1.0).name for o in parse_objects(args.objects)]
    out = Path(args.out)
    done = read_done(out)
    jobs = [(o, p, s) for o in names for p in poses for s in seeds if (o, p, s) not in done]
    print(f"{len(jobs)} keys to search ({len(done)} already in {out})", flush=True)
    out.parent.mkdir(parents=True, exist_ok=True)
    new_file = not out.exists()
    t0 = time.perf_counter()
    with out.open("a", newline="") as fh, ProcessPoolExecutor(args.workers) as pool:
        writer = csv.DictWriter(fh, fieldnames=COLUMNS)
        if new_file:
            writer.writeheader()
        futures = {pool.submit(_job, job): job for job in jobs}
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
