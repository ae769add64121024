"""What the load check saw of each stop, against the true object: mass, centre of mass and levers.

    .venv/bin/python benchmarks/load_levers.py DIR [--objects 035_power_drill,...] [--planner fixed]

For every stop of ``--planner`` in a benchmark folder run with ``--verify`` (its episodes' fused
clouds, ``*.cloud.npz``), the load the detector estimates from the cloud (``grasp/load.py``:
the hull of the seen points and their footprint, times the density prior) against the true
object's (its published mass, ``sim/masses.py``; the centre of its mesh's hull at the episode's
rest pose), and at the grasp, on the true centre of mass and the true mass: the gravity torque
about the closing axis (the load check's twist, at the lift's 9.81 + 3.2 m/s^2) and the
centre's horizontal offset along the closing line (what ``share`` weighs), with the lift's
outcome. Prints one line per stop, by object and pose.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import numpy as np


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("folder", type=Path, help="a benchmark folder run with --verify")
    parser.add_argument("--objects", default="", help="comma separated (all the folder's)")
    parser.add_argument("--planner", default="fixed")
    args = parser.parse_args()

    import trimesh

    from viewgrasp.grasp.load import (
        GRAVITY_M_S2,
        LoadConfig,
        estimate_load,
        lever_about_closing_m,
        offset_along_closing_m,
    )
    from viewgrasp.sim.masses import known_mass_kg
    from viewgrasp.sim.objects import resolve_object

    wanted = set(filter(None, args.objects.split(",")))
    load_cfg = LoadConfig()
    accel = GRAVITY_M_S2 + load_cfg.carry_acceleration_m_s2
    truth: dict[str, tuple[np.ndarray, float]] = {}  # per object: its hull's centre, its mass
    print(
        f"{'object':<24}{'pose':>5}  {'lift':<18}{'width mm':>9}{'mass est/true kg':>18}"
        f"{'com error mm':>13}{'twist N m':>10}{'offset mm':>10}"
    )
    for path in sorted((args.folder / "episodes").glob(f"*_{args.planner}_seed*.json")):
        doc = json.loads(path.read_text())
        if doc["planner"] != args.planner or not doc["success"] or not doc.get("grasp"):
            continue
        name = doc["object"]
        if wanted and name not in wanted:
            continue
        if name not in truth:
            spec = resolve_object(name)
            mesh = trimesh.load(spec.path, force="mesh")
            mesh.apply_scale(spec.scale)
            mass = known_mass_kg(spec) or float("nan")
            truth[name] = (np.asarray(mesh.convex_hull.center_mass), mass)
        centre_obj, mass_true = truth[name]
        T = np.array(doc["settle"]["T_world_obj_rest"], dtype=np.float64)
        com_true = T[:3, :3] @ centre_obj + T[:3, 3]
        points = np.load(path.with_suffix("").with_suffix(".cloud.npz"))["points_world"]
        load = estimate_load(points, 0.0, load_cfg)
        grasp = doc["grasp"]
        a, b = np.array(grasp["contact_a_world"]), np.array(grasp["contact_b_world"])
        y = ((b - a) / np.linalg.norm(b - a))[None, :]
        arm = (com_true - (a + b) / 2.0)[None, :]
        twist = mass_true * accel * float(lever_about_closing_m(arm, y)[0])
        level = np.hypot(y[:, 0], y[:, 1])
        offset = float(offset_along_closing_m(arm, y, level)[0]) if level[0] > 1e-9 else np.nan
        lift = (doc.get("verification") or {}).get("lifted_reason", "-")
        est_mass = load.mass_kg if load is not None else float("nan")
        error = np.linalg.norm(load.com_world - com_true) if load is not None else float("nan")
        print(
            f"{name:<24}{doc['pose_index']:>5}  {lift:<18}{grasp['width_m'] * 1e3:>9.1f}"
            f"{est_mass:>10.2f}/{mass_true:<7.3f}{error * 1e3:>13.1f}{twist:>10.2f}"
            f"{offset * 1e3:>10.1f}"
        )
    return 0


if __name__ == "__main__":
    sys.exit(main())
