"""How heavy an object lying flat can the lift test's fingertips carry? The pinch the flat pairs
of ``grasp/flat.py`` make: a low wall held by the tips of the pads, the hand held back until
the fingertips clear the table.

Usage: python benchmarks/fingertip_load.py [--thickness-mm 3,5,8,12] [--masses 0.05,...]

A 20 x 2 cm bar of each thickness lies flat on the table along world x; it is given each mass
(uniform density) and gripped from above across its 2 cm width at its centre (no gravity
torque about the closing axis), the contacts half-way up its walls and the hand held back as
the flat pairs hold it (the fingertips ``table_clearance_m`` above the table), then put through
the lift test (rise, hold, shake). Prints the outcome per thickness and mass, and per thickness
the heaviest mass that held and the lightest that did not.
"""

from __future__ import annotations

import argparse
import math
import sys
import tempfile
from pathlib import Path


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--thickness-mm", default="3,5,8,12", help="bar thicknesses, mm")
    parser.add_argument(
        "--masses", default="0.05,0.1,0.15,0.2,0.3,0.5,1.0", help="object masses, kg"
    )
    parser.add_argument(
        "--offset-mm", type=float, default=0.0, help="grip this far from the bar's centre, mm"
    )
    args = parser.parse_args()

    import numpy as np
    import trimesh

    from viewgrasp.geometry import make_pose
    from viewgrasp.grasp.antipodal import AntipodalDetectorConfig
    from viewgrasp.grasp.base import Grasp
    from viewgrasp.grasp.gripper import GripperSpec
    from viewgrasp.grasp.load import LoadConfig
    from viewgrasp.sim.objects import placed_at, resolve_object
    from viewgrasp.sim.physics import PhysicsConfig
    from viewgrasp.truth.lift import LiftConfig, lift_test

    grip, detector = GripperSpec(), AntipodalDetectorConfig()
    masses = [float(m) for m in args.masses.split(",")]
    tmp = Path(tempfile.mkdtemp(prefix="fingertip_load_"))
    width = 0.02
    cell = 29  # the lift's reasons whole (the longest, "gripper_starts_in_collision"), not cut
    print(f"{'mm':>4}  " + "".join(f"{m:>{cell}.2f}" for m in masses) + "   kg")
    held_max: dict[float, float] = {}
    dropped_min: dict[float, float] = {}
    for t_mm in (float(v) for v in args.thickness_mm.split(",")):
        t = t_mm / 1000.0
        bar = trimesh.creation.box(extents=(0.20, width, t))
        path = tmp / f"bar_{t_mm:g}.stl"
        bar.export(path)
        placed = placed_at(resolve_object(str(path)), 0, make_pose(np.eye(3), [0.4, 0.0, t / 2]))
        # As ``AntipodalDetector._flat_grasps`` holds it: contacts half-way up the wall, the hand
        # held back until the fingertips clear the table (to the next 0.1 mm).
        z_contact = t / 2
        back = grip.tips_clear_back_m(z_contact - detector.table_clearance_m)
        centre = np.array([0.4 + args.offset_mm / 1000.0, 0.0, z_contact])
        y, z = np.array([0.0, 1.0, 0.0]), np.array([0.0, 0.0, -1.0])
        T = make_pose(np.column_stack([np.cross(y, z), y, z]), centre - back * z)
        a, b = centre - y * width / 2, centre + y * width / 2
        opening = min(width + 2 * detector.finger_clearance_m, grip.max_opening_m)
        grasp = Grasp(a, b, -y, y, width, 1.0, T, opening)
        cells = []
        for mass in masses:
            physics = PhysicsConfig(
                density_kg_m3=mass / bar.volume, max_mass_kg=100.0, cache_dir=tmp / "vhacd"
            )
            config = LiftConfig(physics=physics, use_published_mass=False)
            result = lift_test(placed, grasp, seed=0, config=config)
            if result.lifted:
                held_max[t_mm] = max(held_max.get(t_mm, 0.0), mass)
            else:
                dropped_min[t_mm] = min(dropped_min.get(t_mm, math.inf), mass)
            cells.append(f"{'held' if result.lifted else result.reason:>{cell}}")
        print(f"{t_mm:>4g}  " + "".join(cells), flush=True)
    if args.offset_mm:
        # The gravity torque about the closing axis at the shake's peak (the load check's
        # model: grasp/load.py), which the pads' torsional friction must carry.
        g = 9.81 + LoadConfig().carry_acceleration_m_s2
        torques = "".join(f"{m * g * args.offset_mm / 1000:>{cell}.2f}" for m in masses)
        print(f"{'N m':>4}  {torques}   (m (g + shake) x offset)")
    for t_mm in sorted(set(held_max) | set(dropped_min)):
        held = f"{held_max[t_mm]:.2f} kg" if t_mm in held_max else "none"
        dropped = f"{dropped_min[t_mm]:.2f} kg" if t_mm in dropped_min else "none (all held)"
        print(f"{t_mm:g} mm: heaviest held {held}, lightest dropped {dropped}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
