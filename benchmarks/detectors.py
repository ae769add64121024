"""The two grasp detectors on the same views: how soon they find a grasp, and how often it holds.

Usage: python benchmarks/detectors.py [--workers 2] [--seed 0] [--objects ...] [--out FILE.md]

For each of the report's objects, spawn poses and planners, one episode is run that never stops
at a grasp (PCA: 10 views; fixed: home + 4), keeping the fused cloud after every view. Each
detector is then run on those same clouds: the first view where it finds a grasp is its "views to
a grasp", and that grasp is checked on the true mesh (geometric) and lifted in physics. Precision
is the share of found grasps that verify and lift. The explorer's path does not depend on the
detector here, so both see exactly the same views.
"""

from __future__ import annotations

import argparse
import dataclasses
import statistics
import sys
import time
from concurrent.futures import ProcessPoolExecutor
from typing import Any

OBJECTS = ("bowl", "pitcher", "mug", "knife", "sugar_box")
PLANNERS = ("pca", "fixed")
DETECTOR_NAMES = ("report", "antipodal")


def _episode(job: tuple[str, int, str, int, str]) -> list[dict[str, Any]]:
    from viewgrasp import EpisodeConfig
    from viewgrasp.grasp.registry import make_detector
    from viewgrasp.state_machine import run_episode
    from viewgrasp.truth.verify import verify_episode

    name, pose, planner, seed, robot = job
    clouds = []

    class Keep:
        """Keeps every fused cloud and never reports a grasp, so the path runs to its end."""

        name = "keep"

        def detect(self, cloud):  # type: ignore[no-untyped-def]
            clouds.append(cloud)
            return []

    config = EpisodeConfig(object=name, pose=pose, planner=planner, seed=seed, robot=robot)
    result = run_episode(config, detector=Keep())
    rows = []
    for det_name in DETECTOR_NAMES:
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
        }
        t = time.perf_counter()
        for view, cloud in enumerate(clouds, 1):
            grasps = detector.detect(cloud)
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
                )
                break
        row["detect_ms_per_view"] = (time.perf_counter() - t) * 1e3 / max(len(clouds), 1)
        rows.append(row)
    return rows


def _share(rows: list[dict[str, Any]], key: str) -> str:
    found = [r for r in rows if r["views"] is not None]
    if not found:
        return "-"
    return f"{sum(bool(r[key]) for r in found)}/{len(found)}"


def summary(rows: list[dict[str, Any]]) -> str:
    lines = [
        "| detector | planner | grasp found | mean views | verified | lifted | both |",
        "|---|---|---|---|---|---|---|",
    ]
    for det in DETECTOR_NAMES:
        for planner in PLANNERS:
            sel = [r for r in rows if r["detector"] == det and r["planner"] == planner]
            found = [r for r in sel if r["views"] is not None]
            views = statistics.mean(r["views"] for r in found) if found else float("nan")
            both = sum(bool(r["verified"]) and bool(r["lifted"]) for r in found)
            lines.append(
                f"| {det} | {planner} | {len(found)}/{len(sel)} | {views:.2f} | "
                f"{_share(sel, 'verified')} | {_share(sel, 'lifted')} | "
                f"{both}/{len(found) if found else 0} |"
            )
    return "\n".join(lines)


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--workers", type=int, default=2)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--objects", default=",".join(OBJECTS))
    parser.add_argument("--poses", default="0-9")
    parser.add_argument("--out", default="")
    parser.add_argument("--robot", default="panda", help="panda or free (panda)")
    args = parser.parse_args()
    lo, _, hi = args.poses.partition("-")
    poses = range(int(lo), int(hi or lo) + 1)
    jobs = [
        (o, p, pl, args.seed, args.robot)
        for o in args.objects.split(",")
        for p in poses
        for pl in PLANNERS
    ]
    rows: list[dict[str, Any]] = []
    t0 = time.perf_counter()
    with ProcessPoolExecutor(args.workers) as pool:
        for i, got in enumerate(pool.map(_episode, jobs), 1):
            rows += got
            print(
                f"[{i}/{len(jobs)}] {got[0]['object']} pose {got[0]['pose']} "
                f"{got[0]['planner']}: "
                + ", ".join(
                    f"{r['detector']} {r['views']} {r['verified_reason']}/{r['lifted_reason']}"
                    for r in got
                ),
                file=sys.stderr,
                flush=True,
            )
    text = summary(rows)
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
    return 0


if __name__ == "__main__":
    sys.exit(main())
