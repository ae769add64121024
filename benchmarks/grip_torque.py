"""How much gravity torque about the closing axis the lift test's pads hold: the load check's
capacity (``LoadConfig.grip_torque_nm``, ``grasp/load.py``).

Usage: python benchmarks/grip_torque.py [--masses 0.3,0.6,1.0] [--torques 0.2-0.7/0.05]

Two shapes lie on the table along world x: a 24 x 4 x 6 cm bar (flat faces under the pads) and a
24 cm cylinder of 2.5 cm radius (a line under each pad). Each is given a mass (uniform density),
gripped from above across its width at a distance d from its centre along its length, and put
through the lift test (rise, hold, shake). d is chosen so the carried torque m (g + a_shake) d
steps through the grid. Prints, per shape and mass, the outcome at each torque, then per shape
the largest torque that held and the smallest that did not.
"""

from __future__ import annotations

import argparse
import sys
import tempfile
from pathlib import Path


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--masses", default="0.3,0.6,1.0", help="object masses, kg")
    parser.add_argument("--torques", default="0.2-0.7/0.05", help="LO-HI/STEP, N m")
    args = parser.parse_args()

    import numpy as np
    import trimesh

    from viewgrasp.geometry import make_pose
    from viewgrasp.grasp.base import Grasp
    from viewgrasp.grasp.load import GRAVITY_M_S2
    from viewgrasp.sim.objects import placed_at, resolve_object
    from viewgrasp.sim.physics import PhysicsConfig
    from viewgrasp.truth.lift import LiftConfig, lift_test

    span, step = args.torques.split("/")
    lo, hi = (float(v) for v in span.split("-"))
    torques = np.arange(lo, hi + float(step) / 2, float(step))
    masses = [float(m) for m in args.masses.split(",")]
    shake = LiftConfig().shake_peak_acceleration_m_s2
    tmp = Path(tempfile.mkdtemp(prefix="grip_torque_"))
    bar = trimesh.creation.box(extents=(0.24, 0.04, 0.06))
    cylinder = trimesh.creation.cylinder(radius=0.025, height=0.24, sections=48)
    cylinder.apply_transform(trimesh.transformations.rotation_matrix(np.pi / 2, [0, 1, 0]))
    # (mesh, centre height, contact height, contact width)
    shapes = {"bar": (bar, 0.03, 0.045, 0.04), "cylinder": (cylinder, 0.025, 0.03, 0.049)}
    print(f"lift test's shake: {shake:.2f} m/s^2; torque = m (g + shake) d, N m")
    print(f"{'shape':<9}{'kg':>5}  " + "".join(f"{t:>7.2f}" for t in torques))
    held_max: dict[str, float] = {}
    dropped_min: dict[str, float] = {}
    for name, (mesh, z_centre, z_contact, width) in shapes.items():
        path = tmp / f"{name}.stl"
        mesh.export(path)
        placed = placed_at(resolve_object(str(path)), 0, make_pose(np.eye(3), [0.4, 0.0, z_centre]))
        for mass in masses:
            physics = PhysicsConfig(
                density_kg_m3=mass / mesh.volume, max_mass_kg=100.0, cache_dir=tmp / "vhacd"
            )
            config = LiftConfig(physics=physics, use_published_mass=False)
            cells = []
            for torque in torques:
                d = torque / (mass * (GRAVITY_M_S2 + shake))
                if d > 0.11:  # past the bar's end (12 cm) less a pad
                    cells.append(f"{'':>7}")
                    continue
                centre = np.array([0.4 + d, 0.0, z_contact])
                y, z = np.array([0.0, 1.0, 0.0]), np.array([0.0, 0.0, -1.0])
                T = make_pose(np.column_stack([np.cross(y, z), y, z]), centre)
                a, b = centre - y * width / 2, centre + y * width / 2
                grasp = Grasp(a, b, -y, y, width, 1.0, T, 0.08)
                lifted = lift_test(placed, grasp, seed=0, config=config).lifted
                key = float(round(torque, 3))
                if lifted:
                    held_max[name] = max(held_max.get(name, 0.0), key)
                else:
                    dropped_min[name] = min(dropped_min.get(name, np.inf), key)
                cells.append(f"{'held' if lifted else 'DROP':>7}")
            print(f"{name:<9}{mass:>5.2f}  " + "".join(cells), flush=True)
    for name in shapes:
        print(
            f"{name}: largest torque held {held_max.get(name, float('nan')):.2f} N m,"
            f" smallest dropped {dropped_min.get(name, float('nan')):.2f} N m"
        )
    return 0


if __name__ == "__main__":
    sys.exit(main())
