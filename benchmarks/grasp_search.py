"""Does a holding grasp exist on the true mesh? The search of ``viewgrasp.truth.grasp_search``.

    .venv/bin/python benchmarks/grasp_search.py [--objects ycb-other] [--poses 0-9] [--seed 0]
        [--workers 2] [--out runs/grasp_search.csv] [--reuse] [--bound BOUND.csv]
        [--detectors-rows ROWS.csv] [--markdown FILE.md] [--feasible-out FILE.csv]
        [--figure FILE.png]

Each object is settled at each spawn pose as in an episode; antipodal pairs sampled on its true
mesh, over approaches and grasp depths, go to the referee (the geometric check, then the lift)
until one holds. Prints the poses with a holding grasp per object and in all, and writes one CSV
row per object and pose (with the holding grasp's pose, for pictures, and how far its hand is
held back from the contacts). Each finished pose is
also appended to ``OUT.partial.jsonl`` at once: a killed run started again with the same
arguments goes on where it stopped. ``--reuse`` reads ``--out`` instead of searching. The CSV
records the seat line the referee judged with (``GeometricCheckConfig.seat_line``); ``--reuse``
and ``--bound`` refuse a CSV of another line (one without the column: ``centres``, the rule
until late 2026-12-24), and ``--feasible-out`` carries it.

With ``--bound`` (the CSV of ``benchmarks/feasibility.py``: a detector's bound on a complete
observation) it counts the poses each finds and both; with ``--detectors-rows`` (the
``--rows`` of ``benchmarks/detectors.py``) also the witnesses (an episode held there), and each
detector and planner's holds over the poses where any of the three shows a holding grasp: the
most any view planner with any detector could reach, as far as these searches know.
``--feasible-out`` writes the search or the bound per pose in the form ``viewgrasp benchmark
--feasibility`` reads; ``--figure`` draws holding grasps of the search on poses where the bound
found none (one per object, the true mesh and the hand's boxes).
"""

from __future__ import annotations

import argparse
import csv
import sys
import time
from collections import defaultdict
from pathlib import Path
from typing import Any

sys.path.insert(0, str(Path(__file__).resolve().parent))
import journal
from feasibility import detector_episodes, other_seat_line, referee_seat_line

#: The columns of the search's CSV.
KEYS = ("object", "pose", "seed", "holds", "pairs", "screened", "checked", "verified", "lifted",
        "reasons", "settle_status", "grasp_position_world", "grasp_quat_wxyz", "grasp_width_m",
        "grasp_opening_m", "grasp_back_m", "wall_time_s", "seat_line")  # fmt: skip


def _job(job: tuple[str, int, int]) -> dict[str, Any]:
    from viewgrasp.truth.feasibility import settled_object
    from viewgrasp.truth.grasp_search import search_holding_grasp

    name, pose, seed = job
    start = time.perf_counter()
    spec, placed, status = settled_object(name, pose, seed)
    row: dict[str, Any] = {"object": spec.name, "pose": pose, "seed": seed, "settle_status": status}
    row["seat_line"] = referee_seat_line()
    if placed is None:
        row.update(holds=False, pairs=0, screened=0, checked=0, verified=0, lifted=0, reasons={})
        row.update(grasp=None, wall_time_s=time.perf_counter() - start)
        return row
    result = search_holding_grasp(placed, seed=seed).to_dict()
    row.update(result, wall_time_s=time.perf_counter() - start)
    return row


def _progress(row: dict[str, Any]) -> str:
    return (
        f"{row['object']} pose {row['pose']}: holds {row['holds']} ({row['checked']} checked,"
        f" {row['verified']} verified, {row['lifted']} lifted; {row['wall_time_s']:.1f} s)"
    )


def _csv_row(r: dict[str, Any]) -> list[Any]:
    from viewgrasp.grasp.base import Grasp
    from viewgrasp.truth.grasp_search import held_back_m

    grasp = r.get("grasp") or {}
    out = dict(r)
    out["reasons"] = " ".join(f"{k}:{v}" for k, v in sorted(r["reasons"].items()))
    out["grasp_position_world"] = " ".join(f"{v:.5f}" for v in grasp.get("position_world", []))
    out["grasp_quat_wxyz"] = " ".join(f"{v:.6f}" for v in grasp.get("quat_wxyz", []))
    out["grasp_width_m"] = f"{grasp['width_m']:.4f}" if grasp else ""
    out["grasp_opening_m"] = f"{grasp['opening_m']:.4f}" if grasp else ""
    out["grasp_back_m"] = f"{held_back_m(Grasp.from_dict(grasp)):.4f}" if grasp else ""
    return [out[k] for k in KEYS]


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--objects", default="ycb-other")
    parser.add_argument("--poses", default="0-9")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--workers", type=int, default=2)
    parser.add_argument("--out", default="runs/grasp_search.csv")
    parser.add_argument(
        "--reuse", action="store_true", help="read the search from --out instead of running it"
    )
    parser.add_argument("--bound", default="", help="benchmarks/feasibility.py's CSV")
    parser.add_argument("--detectors-rows", default="", help="benchmarks/detectors.py's --rows")
    parser.add_argument("--markdown", default="", help="a per-object table to this file")
    parser.add_argument("--figure", default="", help="with --bound: a picture of found grasps")
    parser.add_argument(
        "--feasible-out",
        default="",
        help="with --bound: the union (search or bound) as a feasibility CSV for --feasibility",
    )
    args = parser.parse_args()
    from viewgrasp.bench.grid import parse_int_range, parse_objects

    poses = parse_int_range(args.poses, name="--poses", minimum=0)
    jobs = [(o, p, args.seed) for o in parse_objects(args.objects) for p in poses]
    t0 = time.perf_counter()
    holds: dict[tuple[str, int], bool] = {}
    line = referee_seat_line()
    if args.reuse:
        with open(args.out, newline="") as fh:
            reused = [r for r in csv.DictReader(fh) if int(r["seed"]) == args.seed]
        holds = {(r["object"], int(r["pose"])): r["holds"] == "True" for r in reused}
        missing = [(o, p) for o, p, _ in jobs if (o, p) not in holds]
        if missing:
            print(
                f"{args.out} lacks {len(missing)} of the {len(jobs)} poses asked", file=sys.stderr
            )
            return 2
        asked = {(o, p) for o, p, _ in jobs}
        asked_rows = [r for r in reused if (r["object"], int(r["pose"])) in asked]
        if other := other_seat_line(args.out, asked_rows, line):
            print(f"{other}, the referee's: search again without --reuse", file=sys.stderr)
            return 2
        holds = {(o, p): holds[(o, p)] for o, p, _ in jobs}
    else:
        Path(args.out).parent.mkdir(parents=True, exist_ok=True)
        path = Path(args.out).with_suffix(".partial.jsonl")
        settings = {"search": "mesh", "seed": args.seed, "seat_line": line}
        rows = journal.run_pool(
            path, settings, jobs, _job, key=lambda r: (r["object"], r["pose"], r["seed"]),
            job_key=lambda j: j, workers=args.workers, describe=_progress,
        )  # fmt: skip
        if isinstance(rows, str):
            print(rows, file=sys.stderr)
            return 2
        with open(args.out, "w", newline="") as fh:
            writer = csv.writer(fh)
            writer.writerow(KEYS)
            writer.writerows(_csv_row(r) for r in rows)
        path.unlink()
        holds = {(r["object"], r["pose"]): bool(r["holds"]) for r in rows}
    found = sum(holds.values())
    print(f"poses with a holding grasp on the mesh: {found}/{len(holds)}"
          f" ({time.perf_counter() - t0:.0f} s)")  # fmt: skip
    if args.bound:
        from viewgrasp.bench.results import read_feasibility

        with open(args.bound, newline="") as fh:
            if other := other_seat_line(args.bound, list(csv.DictReader(fh)), line):
                print(f"{other}, the search's: make the bound again", file=sys.stderr)
                return 2
        found_by = read_feasibility(args.bound)
        bound = {(o, p): ok for (o, p, seed), ok in found_by.items() if seed == args.seed}
        _compare(
            holds, bound, args.detectors_rows, args.markdown, args.feasible_out, args.seed, line
        )
        if args.figure:
            _figure(args.out, bound, args.figure, args.seed)
    return 0


def _compare(
    mesh: dict[tuple[str, int], bool],
    bound: dict[tuple[str, int], bool],
    rows_csv: str,
    markdown: str,
    feasible_out: str,
    seed: int,
    seat_line: str,
) -> None:
    """The search against the detector's bound and the witnesses (see the module doc)."""
    keys = [k for k in mesh if k in bound]
    episodes = detector_episodes(rows_csv, mesh) if rows_csv else []
    witness = {(r["object"], int(r["pose"])) for r in episodes if r["held"]}
    both = sum(mesh[k] and bound[k] for k in keys)
    print(
        f"of {len(keys)} poses: the mesh search {sum(mesh[k] for k in keys)}, the detector's"
        f" bound {sum(bound[k] for k in keys)}, both {both}, the search only"
        f" {sum(mesh[k] and not bound[k] for k in keys)}, the bound only"
        f" {sum(bound[k] and not mesh[k] for k in keys)}"
    )
    any_of = {k: mesh[k] or bound[k] or k in witness for k in keys}
    if feasible_out:  # what `viewgrasp benchmark/summary --feasibility` reads
        with open(feasible_out, "w", newline="") as fh:
            writer = csv.writer(fh)
            writer.writerow(
                ("object", "pose", "seed", "feasible", "mesh_search", "bound", "seat_line")
            )
            writer.writerows((o, p, seed, mesh[(o, p)] or bound[(o, p)], mesh[(o, p)],
                              bound[(o, p)], seat_line) for o, p in keys)  # fmt: skip
        print(f"the search or the bound, per pose, written to {feasible_out}")
    print(
        f"a holding grasp shown by the search, the bound or a witness: {sum(any_of.values())}"
        f"/{len(keys)} ({100 * sum(any_of.values()) / len(keys):.1f} %)"
    )
    counts: dict[str, list[int]] = defaultdict(lambda: [0, 0])
    for r in episodes:
        c = counts[f"{r['detector']} ({r['planner']})"]
        c[0] += 1
        c[1] += r["held"]
    n = sum(any_of.values())
    for name, (total, held) in counts.items():
        print(f"  {name}: holds {held}/{total}, {held}/{n} ({100 * held / n:.0f} %) of those poses")
    if markdown:
        objects = list(dict.fromkeys(o for o, _ in keys))
        lines = [
            "Where a holding grasp exists, by object: the search on the true mesh"
            " (`benchmarks/grasp_search.py`), a detector's bound (`--bound`) on a complete"
            " observation (`benchmarks/feasibility.py`), an episode that held (a witness), and"
            " any of them. Written by `benchmarks/grasp_search.py --reuse --bound BOUND.csv"
            " --detectors-rows ROWS.csv --markdown FILE`.",
            "",
            "| object | poses | mesh search | detector's bound | witness | any |",
            "|---|---|---|---|---|---|",
        ]
        for o in objects:
            ks = [k for k in keys if k[0] == o]
            cells = [len(ks), sum(mesh[k] for k in ks), sum(bound[k] for k in ks)]
            cells += [sum(k in witness for k in ks), sum(any_of[k] for k in ks)]
            lines.append(f"| {o} | " + " | ".join(map(str, cells)) + " |")
        cells = [len(keys), sum(mesh[k] for k in keys), sum(bound[k] for k in keys)]
        cells += [sum(k in witness for k in keys), n]
        lines.append("| all | " + " | ".join(map(str, cells)) + " |")
        Path(markdown).write_text("\n".join(lines) + "\n")
        print(f"written to {markdown}")


def _figure(
    search_csv: str, bound: dict[tuple[str, int], bool], out: str, seed: int, panels: int = 8
) -> None:
    """Up to ``panels`` holding grasps of the search where the bound found none, one per object:
    the true mesh at rest and the Panda's palm and finger boxes at the grasp."""
    import numpy as np
    from matplotlib.figure import Figure
    from mpl_toolkits.mplot3d.art3d import Poly3DCollection

    from viewgrasp.geometry import make_pose, quat_wxyz_to_matrix
    from viewgrasp.grasp.gripper import GripperSpec, box_corners
    from viewgrasp.truth.feasibility import settled_object
    from viewgrasp.viz.episode_scene import BOX_QUADS, MESH_RGB, decimate_mesh

    chosen: dict[str, dict[str, str]] = {}
    with open(search_csv, newline="") as fh:
        for r in csv.DictReader(fh):
            key = (r["object"], int(r["pose"]))
            if r["holds"] == "True" and not bound.get(key, True) and r["object"] not in chosen:
                chosen[r["object"]] = r
    rows = list(chosen.values())[:panels]
    if not rows:
        print("no pose where the search holds and the bound does not: no figure")
        return
    cols = min(4, len(rows))
    fig = Figure(figsize=(3.3 * cols, 3.4 * ((len(rows) + cols - 1) // cols)), layout="constrained")
    fig.suptitle("Holding grasps the search found where the detector's bound found none")
    grip = GripperSpec.panda()
    for i, r in enumerate(rows):
        ax = fig.add_subplot((len(rows) + cols - 1) // cols, cols, i + 1, projection="3d")
        _, placed, _ = settled_object(r["object"], int(r["pose"]), seed)
        assert placed is not None
        V, F, _ = decimate_mesh(placed.mesh_world.vertices, placed.mesh_world.faces, 3000)
        ax.add_collection3d(Poly3DCollection(V[F], facecolors=(*MESH_RGB, 0.55), edgecolors="none"))
        quat = [float(v) for v in r["grasp_quat_wxyz"].split()]
        T = make_pose(
            quat_wxyz_to_matrix(quat), [float(v) for v in r["grasp_position_world"].split()]
        )
        centers, halves = grip.boxes_grasp(float(r["grasp_opening_m"]))
        boxes = box_corners(centers, halves).reshape(-1, 8, 3) @ T[:3, :3].T + T[:3, 3]
        ax.add_collection3d(
            Poly3DCollection(
                np.concatenate([b[BOX_QUADS] for b in boxes]),
                facecolors=(0.45, 0.47, 0.52, 0.35), edgecolors=(0.1, 0.1, 0.1, 0.6),
                linewidths=0.3,
            )
        )  # fmt: skip
        pts = np.vstack([V, boxes.reshape(-1, 3)])
        centre, half = (pts.min(0) + pts.max(0)) / 2, (pts.max(0) - pts.min(0)).max() / 2
        z0 = max(0.0, centre[2] - half)
        ax.set(
            xlim=(centre[0] - half, centre[0] + half),
            ylim=(centre[1] - half, centre[1] + half),
            zlim=(z0, z0 + 2 * half),
        )
        ax.set_box_aspect((1, 1, 1))
        ax.view_init(elev=25, azim=-60)
        ax.set_axis_off()
        width_mm = 1000 * float(r["grasp_width_m"])
        ax.set_title(f"{r['object']} pose {r['pose']}\n{width_mm:.0f} mm wide", fontsize=9)
    fig.savefig(out, dpi=110)
    print(f"figure written to {out}")


if __name__ == "__main__":
    sys.exit(main())
