"""How close the physics shape lies to the true mesh, and what that does to the lift test.

The settling and the lift simulate each object as V-HACD's convex hulls of its mesh
(``sim/collision_shape.py``), not as the mesh: where the hulls bridge a concave part (a drill's
grip under its body, a bottle's neck) the simulated object is fatter than the true one, and a
pad meets it before the contact the geometric check judged on the mesh.

    .venv/bin/python benchmarks/lift_shape.py [--objects ycb-other] [--samples 2000]
        [--stops DIR ...] [--relift] [--settle] [--jobs 2] [--planner fixed]
        [--vhacd-resolution N] [--vhacd-concavity C] [--vhacd-max-vertices V]

Fit: for each object, ``--samples`` area-uniform points of its mesh (seeded), and how far
the shape reaches beyond each (``overhang_m``: the point's depth inside the hulls; 0 where
the shape's surface is the mesh's, > 0 where it is fatter, < 0 where no hull holds it); per object
the hulls, the median, 90th and 99th percentiles [mm], the shares over 3 mm and under -1 mm
and, for a closed mesh, how far the simulated centre of mass (the hulls', over which the
physics spreads the mass: overlapping hulls count twice) lies from the mesh's; then over the
catalogue. Stops (``--stops``, benchmark folders run with ``--verify``):
for every stop of ``--planner`` whose grasp the geometric check verified, the overhang at both
contacts (the larger of the two), by the lift's outcome, and
the share lifted by overhang. ``--relift``: those stops lifted again with the shape of the
``--vhacd-*`` options (the episodes' rest poses kept: they were settled with the default
shape), before and after. ``--settle``: every object's ten poses settled (seed 0) with the
default shape and with the ``--vhacd-*`` one: how far the rest poses move, and how high the true
mesh's lowest point rests over the table (the simulated object stands on its hulls). The
``--vhacd-*`` options give V-HACD's resolution, concavity and
vertices a hull (``PhysicsConfig``); the defaults are the physics' own.
"""

from __future__ import annotations

import argparse
import collections
import dataclasses
import itertools
import sys
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np

from viewgrasp.bench.grid import worker_pool

OVER_MM = 3.0
UNDER_MM = -1.0
BINS_MM = (0.0, 1.0, 2.0, 3.0, 5.0, 8.0)


def _physics(args: argparse.Namespace) -> Any:
    from viewgrasp.sim.physics import PhysicsConfig

    return PhysicsConfig(
        vhacd_resolution=args.vhacd_resolution,
        vhacd_concavity=args.vhacd_concavity,
        vhacd_max_vertices_per_hull=args.vhacd_max_vertices,
    )


def _shape(placed: Any, physics: Any) -> Any:
    from viewgrasp.sim.physics import object_collision_shape

    shape = object_collision_shape(placed, physics)
    if isinstance(shape, str):
        raise SystemExit(f"{placed.spec.name}: no collision shape ({shape})")
    return shape


def fit(objects: tuple[str, ...], samples: int, physics: Any) -> None:
    """One row per object: the overhang of its shape over its surface."""
    import trimesh

    from viewgrasp.sim.collision_shape import hulls_mesh, overhang_m
    from viewgrasp.sim.objects import load_mesh, placed_at, resolve_object

    print(f"fit over {samples} surface points an object (how far the shape reaches beyond, mm)")
    print("com: the simulated centre of mass (the hulls', as sim/physics.py spreads the mass)")
    print("from the mesh's, mm, for closed meshes")
    head = ("object", "hulls", "median", "p90", "p99", f">{OVER_MM:g}mm", f"<{UNDER_MM:g}mm", "com")
    print("{:<28}{:>6}{:>8}{:>8}{:>8}{:>8}{:>8}{:>7}".format(*head))
    every: list[np.ndarray] = []
    p90s: list[float] = []
    offsets: list[float] = []
    for name in objects:
        spec = resolve_object(name)
        mesh = load_mesh(spec)
        shape = _shape(placed_at(spec, 0, np.eye(4)), physics)
        points, _ = trimesh.sample.sample_surface(mesh, samples, seed=0)
        over = overhang_m(shape.hulls_obj, points) * 1e3
        every.append(over)
        p90s.append(float(np.percentile(over, 90)))
        row = (np.median(over), *np.percentile(over, (90, 99)))
        shares = (100 * np.mean(over > OVER_MM), 100 * np.mean(over < UNDER_MM))
        com = "-"
        if mesh.is_watertight and mesh.volume > 0:
            whole = hulls_mesh(shape.hulls_obj)  # the body the physics builds
            offsets.append(float(np.linalg.norm(whole.center_mass - mesh.center_mass)) * 1e3)
            com = f"{offsets[-1]:.1f}"
        print(
            f"{spec.name:<28}{len(shape.hulls_obj):>6}"
            + "".join(f"{v:>8.2f}" for v in row)
            + "".join(f"{v:>7.1f}%" for v in shares)
            + f"{com:>7}"
        )
    allv = np.concatenate(every)
    p90, p99 = np.percentile(allv, (90, 99))
    print(
        f"all {len(objects)} objects: median {np.median(allv):.2f} mm, p90 {p90:.2f},"
        f" p99 {p99:.2f}; {100 * np.mean(allv > OVER_MM):.1f} % of the surface"
        f" over {OVER_MM:g} mm, {100 * np.mean(allv < UNDER_MM):.1f} % under {UNDER_MM:g} mm;"
        f" objects whose p90 is over {OVER_MM:g} mm: {sum(p > OVER_MM for p in p90s)}"
    )
    if offsets:
        com = np.array(offsets)
        print(
            f"centre of mass, {len(com)} closed meshes: the hulls' a median {np.median(com):.1f} mm"
            f" from the mesh's, p90 {np.percentile(com, 90):.1f}, max {com.max():.1f}"
        )


def _pooled(job: Callable[[Any], Any], work: list[Any], jobs: int, what: str) -> list[Any]:
    """``job`` over ``work`` in ``jobs`` processes, in order, with progress on stderr."""
    rows = []
    with worker_pool(jobs) as pool:
        for i, row in enumerate(pool.map(job, work, chunksize=4), start=1):
            rows.append(row)
            if i % 50 == 0 or i == len(work):
                print(f"  {what}: {i}/{len(work)}", file=sys.stderr, flush=True)
    return rows


def _verified_stops(
    folder: Path, planner: str, measured: tuple[int, float | None, int | None] | None
) -> list[Path]:
    """The verified stops of ``planner`` in ``folder``; with ``measured`` (the shape whose
    overhang is read against the folder's own lifts, as V-HACD's (resolution, concavity,
    vertices)), each stop must have been lifted with that shape."""
    import json

    from viewgrasp.sim.collision_shape import DEFAULT_SHAPE, SHAPES

    files = sorted((folder / "episodes").glob("*.json"))
    if not files:
        raise SystemExit(f"{folder}: no episodes/*.json (a `viewgrasp benchmark` folder?)")
    out = []
    for path in files:
        record = json.loads(path.read_text())
        if record["planner"] != planner or record["grasp"] is None:
            continue
        if record["grasp_verified"] is None:
            raise SystemExit(f"{path}: not verified (run the benchmark with --verify)")
        if record["grasp_lifted"] is None:
            raise SystemExit(f"{path}: not lifted (run the benchmark without --no-lift)")
        shape = record["config"].get("physics_shape", DEFAULT_SHAPE)
        if measured is not None and SHAPES.get(shape) != measured:
            raise SystemExit(
                f"{path}: lifted with the physics shape {shape!r} {SHAPES.get(shape)}, not the"
                f" one measured {measured}: give its --vhacd-* options, or --relift"
            )
        if record["grasp_verified"]:
            out.append(path)
    return out


def _stop_job(job: tuple[Path, Any, bool]) -> tuple[str, int, bool, float, bool | None, str]:
    """(object, pose, lifted as recorded, overhang at the contacts [mm], lifted again, reason)."""
    from viewgrasp.episode import read_episode
    from viewgrasp.geometry import invert_pose, transform_points
    from viewgrasp.grasp.base import Grasp
    from viewgrasp.sim.collision_shape import overhang_m
    from viewgrasp.truth.lift import LiftConfig, lift_test
    from viewgrasp.truth.verify import rest_placement

    path, physics, relift = job
    episode = read_episode(path)
    grasp = Grasp.from_dict(episode.grasp)  # type: ignore[arg-type]
    placed = rest_placement(episode)
    T_obj_world = invert_pose(placed.T_world_obj)
    ends = np.stack([grasp.contact_a_world, grasp.contact_b_world])
    contacts = transform_points(T_obj_world, ends)
    over = float(overhang_m(_shape(placed, physics).hulls_obj, contacts).max() * 1e3)
    again: bool | None = None
    reason = ""
    if relift:
        config = dataclasses.replace(LiftConfig(), physics=physics)
        result = lift_test(placed, grasp, seed=episode.config.seed, config=config)
        again, reason = result.lifted, result.reason
    lifted = bool(episode.grasp_lifted)
    return episode.config.object, episode.config.pose, lifted, over, again, reason


def stops(folders: list[Path], planner: str, physics: Any, relift: bool, jobs: int) -> None:
    """The overhang at the verified stops' contacts by the lift's outcome (and the lift again)."""
    shape = (physics.vhacd_resolution, physics.vhacd_concavity, physics.vhacd_max_vertices_per_hull)
    for folder in folders:
        paths = _verified_stops(folder, planner, None if relift else shape)
        work = [(p, physics, relift) for p in paths]
        rows = _pooled(_stop_job, work, jobs, f"{folder}: stops")
        over = np.array([r[3] for r in rows])
        recorded = np.array([r[2] for r in rows])
        # The outcome under the shape measured: the lift again (--relift), else the folder's.
        lifted = np.array([bool(r[4]) for r in rows]) if relift else recorded
        whose = "lifted again with this shape" if relift else "the folder's lift"
        print(f"\n{folder}: {len(rows)} verified stops of {planner} (outcome: {whose})")
        for label, sel in (("lifted", lifted), ("not lifted", ~lifted)):
            if sel.any():
                v = over[sel]
                over_n, over_pct = np.sum(v > OVER_MM), 100 * np.mean(v > OVER_MM)
                print(
                    f"  {label:<11} {sel.sum():>4}: overhang at the contacts median"
                    f" {np.median(v):.1f} mm, p75 {np.percentile(v, 75):.1f}, over {OVER_MM:g} mm"
                    f" {over_n} ({over_pct:.0f} %)"
                )
        edges = (*BINS_MM, np.inf)
        for low, high in itertools.pairwise(edges):
            sel = (over >= low) & (over < high)
            if low == 0.0:
                sel |= over < 0.0
            if sel.any():
                span = f"{low:g}-{high:g} mm" if np.isfinite(high) else f">= {low:g} mm"
                span = f"< {high:g} mm" if low == 0.0 else span  # outside the shape too
                print(
                    f"  overhang {span:<10} {sel.sum():>4} stops, lifted {lifted[sel].sum():>4}"
                    f" ({100 * lifted[sel].mean():.0f} %)"
                )
        if relift:
            print(
                f"  lifted again with this shape: {lifted.sum()} of {len(rows)} (recorded"
                f" {recorded.sum()}); {np.sum(lifted & ~recorded)} now lift,"
                f" {np.sum(recorded & ~lifted)} no longer"
            )
            changes = collections.Counter(
                (r[0], "now lifts" if r[4] else f"now {r[5]}") for r in rows if bool(r[4]) != r[2]
            )
            for (name, what), n in sorted(changes.items()):
                print(f"    {name}: {what} x{n}")


SettleRow = tuple[str, int, str, str, float, float, float, float]


def _settle_job(job: tuple[str, int, Any, Any]) -> SettleRow:
    """(object, pose, status by default, status with the shape, position change [m], turn
    [deg], the mesh's lowest point over the table at rest by default and with the shape [m])."""
    from viewgrasp.sim.objects import place_object, resolve_object
    from viewgrasp.sim.physics import on_grid
    from viewgrasp.sim.settle import settle

    name, pose, default, physics = job
    placed = place_object(resolve_object(name), pose)
    a = settle(placed, seed=0, config=on_grid(default))
    b = settle(placed, seed=0, config=on_grid(physics))
    Ta, Tb = a.T_world_obj_rest, b.T_world_obj_rest
    moved = float(np.linalg.norm(Ta[:3, 3] - Tb[:3, 3]))
    cos = (np.trace(Ta[:3, :3].T @ Tb[:3, :3]) - 1.0) / 2.0
    turn = float(np.degrees(np.arccos(np.clip(cos, -1.0, 1.0))))
    return name, pose, a.status, b.status, moved, turn, a.clearance_m, b.clearance_m


def settle_changes(objects: tuple[str, ...], physics: Any, jobs: int) -> None:
    """Each object's ten poses settled (seed 0, on the episodes' grids) with the physics' default
    shape and with ``physics``'s: how far the rest poses move, and how high the true mesh rests."""
    from viewgrasp.sim.physics import PhysicsConfig

    work = [(name, pose, PhysicsConfig(), physics) for name in objects for pose in range(10)]
    rows = _pooled(_settle_job, work, jobs, "poses settled")
    moved = np.array([r[4] for r in rows])
    turn = np.array([r[5] for r in rows])
    status = sum(r[2] != r[3] for r in rows)
    same = int(np.sum((moved == 0) & (turn == 0)))
    far = int(np.sum((moved > 0.005) | (turn > 5.0)))
    print(f"\nrest poses of {len(rows)} object poses (seed 0), this shape against the default's:")
    print(
        f"  the same {same}; moved a median {1e3 * np.median(moved):.2f} mm and"
        f" {np.median(turn):.2f} deg; over 5 mm or 5 deg (another face or side) {far};"
        f" status changed {status}"
    )
    for label, k in (("default", 6), ("this shape", 7)):
        v = np.array([r[k] for r in rows]) * 1e3
        print(
            f"  the true mesh's lowest point over the table at rest, {label}: median"
            f" {np.median(v):.2f} mm, p90 {np.percentile(v, 90):.2f}, max {v.max():.2f}"
        )
    for r in rows:
        if r[4] > 0.005 or r[5] > 5.0:
            print(f"    {r[0]} pose {r[1]}: moved {1e3 * r[4]:.1f} mm, turned {r[5]:.1f} deg")


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--objects", default="ycb-other", help="objects of the fit (ycb-other)")
    parser.add_argument("--samples", type=int, default=2000, help="surface points an object")
    parser.add_argument("--no-fit", action="store_true", help="skip the fit table")
    parser.add_argument(
        "--settle", action="store_true", help="settle the objects' poses with both shapes"
    )
    parser.add_argument("--stops", nargs="*", type=Path, default=[], help="benchmark folders")
    parser.add_argument("--planner", default="fixed", help="the planner's stops (fixed)")
    parser.add_argument("--relift", action="store_true", help="lift the stops again")
    parser.add_argument("--jobs", type=int, default=2, help="worker processes for the stops")
    parser.add_argument("--vhacd-resolution", type=int, default=100_000)
    parser.add_argument("--vhacd-concavity", type=float, default=None)
    parser.add_argument("--vhacd-max-vertices", type=int, default=None)
    args = parser.parse_args()
    if args.samples < 1 or args.jobs < 1:
        parser.error("--samples and --jobs must be >= 1")

    from viewgrasp._errors import ViewgraspError
    from viewgrasp.bench.grid import parse_objects

    try:
        physics = _physics(args)
        if not args.no_fit:
            fit(parse_objects(args.objects), args.samples, physics)
        if args.settle:
            settle_changes(parse_objects(args.objects), physics, args.jobs)
        stops(args.stops, args.planner, physics, args.relift, args.jobs)
    except ViewgraspError as exc:
        raise SystemExit(f"error: {exc}") from None
    return 0


if __name__ == "__main__":
    sys.exit(main())
