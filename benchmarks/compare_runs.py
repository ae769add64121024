"""Do two benchmark folders hold the same episodes? Views, stop reason and every camera pose.

    .venv/bin/python benchmarks/compare_runs.py BEFORE_DIR AFTER_DIR [--atol-m 0] [--every-field]
        [--common]

Episodes are matched by object, pose, planner and seed (the episode JSONs under ``episodes/``).
An episode differs when its number of views or its stop reason differ, or when any view's camera
pose (``view_records[k].T_world_cam``) differs by more than ``--atol-m`` (default 0: bit for bit).
With ``--every-field`` an episode also differs when any other field of its document differs
(points seen and fused, grasp, verification, motion, map counts, ...), wall-clock timings and
``versions`` (which holds the source digest) aside: for a change that must move no bit.
Prints one line per differing episode and a total; exits 1 when any differ or are missing
(with ``--common``, only the episodes both folders hold are compared: a run of more objects or
planners against one of fewer).
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path
from typing import Any

import numpy as np


def _episodes(folder: Path) -> dict[tuple[str, int, str, int], dict[str, Any]]:
    found = {}
    for path in sorted((folder / "episodes").glob("*.json")):
        doc = json.loads(path.read_text())
        key = (doc["object"], int(doc["pose_index"]), doc["planner"], int(doc["seed"]))
        found[key] = doc
    if not found:
        raise SystemExit(f"compare_runs: no episode JSON under {folder / 'episodes'}")
    return found


#: Fields that measure wall-clock time (every field ending in ``_ms`` does too), and the code's
#: versions: they differ between any two runs of the same code or of outcome-neutral changes.
#: ``execution_s``, ``settle_time_s`` and ``sim_time_s`` are simulated time and are compared.
_NOT_COMPARED = frozenset({"ik_s", "planning_s", "wall_time_s", "versions"})


def _without_timings(value: Any) -> Any:
    if isinstance(value, dict):
        return {
            k: _without_timings(v)
            for k, v in value.items()
            if k not in _NOT_COMPARED and not k.endswith("_ms")
        }
    if isinstance(value, list):
        return [_without_timings(v) for v in value]
    return value


def _difference(
    a: dict[str, Any], b: dict[str, Any], atol_m: float, every_field: bool = False
) -> str | None:
    """Why two episode documents differ, or None."""
    if (a["views"], a["stop_reason"]) != (b["views"], b["stop_reason"]):
        return f"{a['views']} views {a['stop_reason']} -> {b['views']} views {b['stop_reason']}"
    for va, vb in zip(a["view_records"], b["view_records"], strict=True):
        Ta, Tb = np.asarray(va["T_world_cam"]), np.asarray(vb["T_world_cam"])
        err = float(np.max(np.abs(Ta - Tb)))
        if err > atol_m:
            return f"view {va['view']}: camera pose differs by {err:.3g}"
    if every_field:
        da, db = _without_timings(a), _without_timings(b)
        for field in sorted(da.keys() | db.keys()):
            if field == "view_records":
                for va, vb in zip(da[field], db[field], strict=True):
                    if va != vb:
                        fields = sorted(k for k in va.keys() | vb.keys() if va.get(k) != vb.get(k))
                        return f"view {va['view']}: {', '.join(fields)} differ"
            elif da.get(field) != db.get(field):
                return f"{field} differs"
    return None


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("before", type=Path)
    parser.add_argument("after", type=Path)
    parser.add_argument("--atol-m", type=float, default=0.0, help="camera pose tolerance")
    parser.add_argument(
        "--every-field", action="store_true", help="every field but timings must be equal"
    )
    parser.add_argument(
        "--common", action="store_true", help="compare only the episodes both folders hold"
    )
    args = parser.parse_args(argv)
    before, after = _episodes(args.before), _episodes(args.after)
    keys = before.keys() & after.keys() if args.common else before.keys() | after.keys()
    bad = 0
    for key in sorted(keys):
        name = f"{key[0]} pose {key[1]} {key[2]} seed {key[3]}"
        if key not in before or key not in after:
            print(f"{name}: only in {'after' if key not in before else 'before'}")
            bad += 1
            continue
        why = _difference(before[key], after[key], args.atol_m, args.every_field)
        if why is not None:
            print(f"{name}: {why}")
            bad += 1
    compared = "every field but timings" if args.every_field else "views, stop reason, camera poses"
    common = " held by both" if args.common else ""
    print(f"{bad} of {len(keys)} episodes{common} differ ({compared})")
    return 1 if bad else 0


if __name__ == "__main__":
    sys.exit(main())
