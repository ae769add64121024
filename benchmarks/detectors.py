"""The grasp detectors on the same views: how soon they find a grasp, and how often it holds.

Usage: python benchmarks/detectors.py [--workers 2] [--seed 0] [--objects report|ycb-other|...]
    [--planners pca,fixed] [--poses 0-9] [--detectors report,antipodal,...] [--out FILE.md]
    [--rows FILE.csv] [--every-grasp]

For each object, spawn pose and planner, one episode is run that never stops at a grasp (PCA: 10
views; fixed: home + 4), keeping the fused cloud and the map after every view. Each detector is
then run on those same clouds and maps: the first view where it finds a grasp is its "views to a
grasp", and that grasp is checked on the true mesh (geometric) and lifted in physics. A grasp
*holds* when it verifies and lifts; precision is the share of found grasps that hold. The
explorer's path does not depend on the detector here, so all see exactly the same views.
Detectors: ``report`` (the report's rule), ``antipodal2`` (friction cone, pads, the map, the seat
against the seen normals, the width and load checks; the default is
``antipodal2-tips6-smooth10-flatlast8-edge20-thinlast-patches256``, the same with fingertip
grasps, normals smoothed over 10 mm, thin walls pinched last, flat pairs as a last resort and the
pads of 256 pairs measured), ``antipodal`` (the
default before ``antipodal2``) and their variants ``antipodal2-OPT[-OPT...]``
(``viewgrasp.grasp.registry``): ``nomap`` (collisions against the points seen only), ``noseat`` (no
check on the seen points that the pads seat), ``seataxis`` / ``seatnormals`` / ``seatreferee`` (what
the seat's line is judged against), ``noload`` (no load check), ``loadRHO`` (density prior RHO
kg/m^3), ``muX`` (friction coefficient X assumed by the detector, the referee keeping its 0.5),
``minwMM`` (no grasp narrower than MM mm; ``minw0``: no limit), ``inconeX`` (a patch's share of
normals in the cone), ``tipsMM`` (the hand held back up to MM mm where every approach reaches the
table), ``thincap`` (with ``thinlast``, the thin pairs after the wider ones also where the pairs
to measure are chosen), ``patchesN`` / ``checksN`` (at most N pairs measured / checked for
collisions), ``approachesN`` (approach directions per pair), ``clearMM`` (the fingers' room on
each side of the pair), ``mapclearMM`` / ``unknownX`` (the map's clearance of the swept volume /
its share allowed in unseen space) and ``flat`` (pairs across the footprint of an object lying
flat, ``grasp/flat.py``). A detector that keeps grasps for the end (``flatlast``) is asked for
them after the path's last view when no view gave a grasp, as the explorer asks (its row's
``last_resort``).

With ``--rows``, each finished episode is also appended to ``ROWS.partial.jsonl`` at once: a
killed run started again with the same arguments goes on where it stopped (the file is removed
when the run is complete).

The referee's two halves are also put side by side: of the found grasps, how many the geometric
check and the lift test judge alike, and the reasons where they differ.

With ``--every-grasp``, every other grasp of the list the stop was taken from (the detector's
grasps at that view, best first, up to its ``max_grasps``; the explorer takes the first) is
judged the same way: the stops whose list holds anywhere bound what any other order of the
detector's own grasps could do.
"""

from __future__ import annotations

import argparse
import ast
import dataclasses
import statistics
import sys
import time
from pathlib import Path
from typing import Any

sys.path.insert(0, str(Path(__file__).resolve().parent))
import journal

DETECTOR_NAMES = ("report", "antipodal2", "antipodal")
_GEOMETRIC_KEYS: tuple[str, ...] = ("cone_angle_a_deg", "cone_angle_b_deg", "pad_angle_a_deg")
_GEOMETRIC_KEYS += ("pad_angle_b_deg",)
_GEOMETRIC_KEYS += ("seated_width_m",)


def _progress(got: list[dict[str, Any]]) -> str:
    """One episode's detectors, for the progress line."""
    return f"{got[0]['object']} pose {got[0]['pose']} {got[0]['planner']}: " + ", ".join(
        f"{r['detector']} {r['views']} {r['verified_reason']}/{r['lifted_reason']}" for r in got
    )


def _episode(job: tuple[str, int, str, int, str, tuple[str, ...], bool]) -> list[dict[str, Any]]:
    from viewgrasp import EpisodeConfig
    from viewgrasp.grasp.base import keeps_last_resort
    from viewgrasp.grasp.registry import make_detector
    from viewgrasp.state_machine import run_episode
    from viewgrasp.truth.verify import verify_episode

    name, pose, planner, seed, robot, detector_names, every_grasp = job
    clouds = []

    class Keep:
        """Keeps every fused cloud and never reports a grasp, so the path runs to its end."""

        name = "keep"

        def detect(self, cloud: Any, volume: Any = None) -> list[Any]:
            clouds.append((cloud, volume))
            return []

    config = EpisodeConfig(object=name, pose=pose, planner=planner, seed=seed, robot=robot)
    result = run_episode(config, detector=Keep())
    rows = []
    for det_name in detector_names:
        detector = make_detector(det_name)
        row: dict[str, Any] = {
            "object": name,
            "pose": pose,
            "planner": planner,
            "detector": det_name,
            "views": None,
            "verified": None,
            "lifted": None,
            "verified_reason": "",
            "lifted_reason": "",
            "last_resort": False,
        }
        t = time.perf_counter()
        stop_list: list[Any] = []
        for view, (cloud, volume) in enumerate(clouds, 1):
            grasps = detector.detect(cloud, volume)
            if (
                not grasps
                and view == len(clouds)
                and result.stop_reason in ("view_limit", "planner_gave_up")
                and keeps_last_resort(detector)
            ):
                # As the explorer does when the path ends without a grasp (not when the object
                # was lost or a move failed).
                grasps = detector.last_resort(cloud, volume)
                row["last_resort"] = bool(grasps)
            if grasps:
                found = dataclasses.replace(result, grasp=grasps[0].to_dict(), views=view)
                checked = verify_episode(found)
                row.update(
                    views=view,
                    verified=checked.grasp_verified,
                    lifted=checked.grasp_lifted,
                    verified_reason=checked.verification["verified_reason"],
                    lifted_reason=checked.verification["lifted_reason"],
                    geometric_ms=checked.verification["geometric_ms"],
                    lift_ms=checked.verification["lift_ms"],
                    quality=grasps[0].quality_deg,
                    width_m=grasps[0].width_m,
                    **{k: checked.verification["geometric"].get(k) for k in _GEOMETRIC_KEYS},
                )
                stop_list = grasps
                break
        row["detect_ms_per_view"] = (time.perf_counter() - t) * 1e3 / max(len(clouds), 1)
        if every_grasp and stop_list:  # the rest of the list the stop was taken from, alike
            rest = [
                verify_episode(dataclasses.replace(result, grasp=g.to_dict(), views=row["views"]))
                for g in stop_list[1:]
            ]
            holds = [bool(c.grasp_verified) and bool(c.grasp_lifted) for c in rest]
            row.update(list_size=len(stop_list), list_holds=[_holds(row), *holds])
        rows.append(row)
    return rows


def _holds(row: dict[str, Any]) -> bool:
    return bool(row["verified"]) and bool(row["lifted"])


def summary(rows: list[dict[str, Any]]) -> str:
    lines = [
        "| detector | planner | grasp found | holds (verified and lifted)"
        " | precision (holds / found) | mean views when found | mean views to a hold"
        " | verified | lifted |",
        "|---|---|---|---|---|---|---|---|---|",
    ]
    planners = list(dict.fromkeys(r["planner"] for r in rows))
    for det in dict.fromkeys(r["detector"] for r in rows):
        for planner in planners:
            sel = [r for r in rows if r["detector"] == det and r["planner"] == planner]
            if not sel:
                continue
            found = [r for r in sel if r["views"] is not None]
            held = [r for r in found if _holds(r)]
            views = statistics.mean(r["views"] for r in found) if found else float("nan")
            to_hold = statistics.mean(r["views"] for r in held) if held else float("nan")
            precision = f"{100 * len(held) / len(found):.0f} %" if found else "-"
            verified = sum(bool(r["verified"]) for r in found)
            lifted = sum(bool(r["lifted"]) for r in found)
            lines.append(
                f"| {det} | {planner} | {len(found)}/{len(sel)} | {len(held)}/{len(sel)}"
                f" ({100 * len(held) / len(sel):.0f} %) | {precision} | {views:.2f} |"
                f" {to_hold:.2f} | {verified}/{len(found)} | {lifted}/{len(found)} |"
            )
    return "\n".join(lines)


def referee_agreement(rows: list[dict[str, Any]]) -> str:
    """Of the found grasps, per detector: both halves of the referee agree or not, and why."""
    from collections import Counter

    lines = [
        "| detector | found | both pass | both fail | verified, not lifted | lifted, not verified"
        " | agree |",
        "|---|---|---|---|---|---|---|",
    ]
    why: Counter[tuple[str, str, str]] = Counter()
    for det in dict.fromkeys(r["detector"] for r in rows):
        found = [r for r in rows if r["detector"] == det and r["views"] is not None]
        cells = Counter((bool(r["verified"]), bool(r["lifted"])) for r in found)
        for r in found:
            if bool(r["verified"]) != bool(r["lifted"]):
                why[(det, r["verified_reason"], r["lifted_reason"])] += 1
        agree = cells[(True, True)] + cells[(False, False)]
        share = f"{100 * agree / len(found):.0f} %" if found else "-"
        lines.append(
            f"| {det} | {len(found)} | {cells[(True, True)]} | {cells[(False, False)]}"
            f" | {cells[(True, False)]} | {cells[(False, True)]} | {share} |"
        )
    lines += ["", "| detector | geometric | lift | grasps |", "|---|---|---|---|"]
    lines += [f"| {d} | {g} | {lf} | {n} |" for (d, g, lf), n in why.most_common(20)]
    return "\n".join(lines)


def stop_lists(rows: list[dict[str, Any]]) -> str:
    """Per detector, of the stops with every grasp of the list judged (``--every-grasp``): how
    many of the lists hold anywhere, and whether another order of the same list would stop on
    a holding grasp more often (by the referee's own verdicts: the best any order can do)."""
    lines = [
        "| detector | stops | first holds | any of the list holds | another holds, the first"
        " does not | list sizes (n:count) |",
        "|---|---|---|---|---|---|",
    ]
    for det in dict.fromkeys(r["detector"] for r in rows):
        judged = [r for r in rows if r["detector"] == det and r.get("list_holds")]
        if not judged:
            continue
        first = sum(r["list_holds"][0] for r in judged)
        anywhere = sum(any(r["list_holds"]) for r in judged)
        sizes = sorted({r["list_size"] for r in judged})
        counts = " ".join(f"{n}:{sum(r['list_size'] == n for r in judged)}" for n in sizes)
        lines.append(
            f"| {det} | {len(judged)} | {first} | {anywhere} | {anywhere - first} | {counts} |"
        )
    return "\n".join(lines)


def _tables(rows: list[dict[str, Any]]) -> str:
    text = summary(rows) + "\n\nThe referee's two halves on the found grasps:\n\n"
    text += referee_agreement(rows)
    if any(r.get("list_holds") for r in rows):
        text += "\n\nEvery grasp of the list each stop was taken from:\n\n" + stop_lists(rows)
    return text


def _read_rows(path: str) -> list[dict[str, Any]]:
    """The rows of a ``--rows`` file, typed as the run made them."""
    import csv

    def cell(key: str, value: str) -> Any:
        if key == "views":
            return int(value) if value else None
        if key in ("verified", "lifted"):
            return {"True": True, "False": False}.get(value)
        if key == "list_size":
            return int(value) if value else None
        if key == "list_holds":  # written as a Python list of booleans
            return ast.literal_eval(value) if value else None
        return value

    with open(path, newline="") as fh:
        return [{k: cell(k, v) for k, v in r.items()} for r in csv.DictReader(fh)]


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--workers", type=int, default=2)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--objects", default="report", help="report, ycb-other, ycb or names")
    parser.add_argument("--planners", default="pca,fixed")
    parser.add_argument("--poses", default="0-9")
    parser.add_argument("--out", default="")
    parser.add_argument("--rows", default="", help="write one CSV row per episode and detector")
    parser.add_argument("--robot", default="panda", help="panda or free (panda)")
    parser.add_argument(
        "--detectors",
        default=",".join(DETECTOR_NAMES),
        help="report, antipodal2, antipodal, antipodal2-OPT[-OPT...] (report,antipodal2,antipodal)",
    )
    parser.add_argument(
        "--every-grasp",
        action="store_true",
        help="also judge every other grasp of the list each stop was taken from",
    )
    parser.add_argument(
        "--from-rows",
        default="",
        help="print the tables of earlier --rows files (comma separated), run nothing",
    )
    args = parser.parse_args()
    if args.from_rows:
        print(_tables([r for path in args.from_rows.split(",") for r in _read_rows(path)]))
        return 0
    detector_names = tuple(args.detectors.split(","))
    from viewgrasp.grasp.registry import make_detector

    for name in detector_names:
        make_detector(name)  # a bad name fails here, before any episode runs
    lo, _, hi = args.poses.partition("-")
    poses = range(int(lo), int(hi or lo) + 1)
    from viewgrasp.bench.grid import parse_objects

    jobs = [
        (o, p, pl, args.seed, args.robot, detector_names, args.every_grasp)
        for o in parse_objects(args.objects)
        for p in poses
        for pl in args.planners.split(",")
    ]
    t0 = time.perf_counter()
    settings = {"seed": args.seed, "robot": args.robot, "detectors": list(detector_names)}
    if args.every_grasp:
        settings["every_grasp"] = True
    path = Path(args.rows).with_suffix(".partial.jsonl") if args.rows else None
    found = journal.run_pool(
        path, settings, jobs, _episode,
        key=lambda got: (got[0]["object"], got[0]["pose"], got[0]["planner"]),
        job_key=lambda j: j[:3], workers=args.workers, describe=_progress,
    )  # fmt: skip
    if isinstance(found, str):
        print(found, file=sys.stderr)
        return 2
    rows = [r for got in found for r in got]
    text = _tables(rows)
    geo = [r["geometric_ms"] for r in rows if "geometric_ms" in r]
    lift = [r["lift_ms"] for r in rows if "lift_ms" in r]
    if geo:
        text += (
            f"\n\nmedian geometric check {statistics.median(geo):.1f} ms "
            f"(after building the true-mesh scene once), median lift test "
            f"{statistics.median(lift):.0f} ms, over {len(geo)} grasps; "
            f"total {time.perf_counter() - t0:.0f} s with {args.workers} workers"
        )
    print(text)
    if args.out:
        with open(args.out, "w") as fh:
            fh.write(text + "\n")
    if args.rows:
        import csv

        keys = ["object", "pose", "planner", "detector", "views", "verified", "lifted"]
        keys += ["verified_reason", "lifted_reason", "quality", "width_m", "cone_angle_a_deg"]
        keys += ["cone_angle_b_deg", "pad_angle_a_deg", "pad_angle_b_deg", "seated_width_m"]
        keys += ["last_resort"]
        if args.every_grasp:
            keys += ["list_size", "list_holds"]
        with open(args.rows, "w", newline="") as fh:
            writer = csv.writer(fh)
            writer.writerow(keys)
            writer.writerows([[r.get(k) for k in keys] for r in rows])
    if path:
        path.unlink()
    return 0


if __name__ == "__main__":
    sys.exit(main())
