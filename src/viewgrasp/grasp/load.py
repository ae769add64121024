"""Can the pads carry the object? Its weight and the gravity torque about the closing axis.

Of the grasps that seat and verify on the true mesh but fail the lift, most slip: held far from
the centre of mass of a heavy object (a drill, a bleach bottle, a hammer), the object turns about
the closing axis, because the gravity torque there beats what the pads' friction can resist. A
pad resists a torque about its normal only by torsional friction over its small patch, far less
than it resists a pull, so the binding limit is the torque, not the weight.

What the explorer may know is what it has seen, so the object is estimated from the fused cloud:

- **volume and centre of mass**: the convex hull of the seen points and of their footprint on the
  table (the object rests on it), a solid of uniform density. Unseen sides are filled in by the
  hull; hollow objects are over-estimated (a cup is its hull of air), which errs towards caution.
  With ``carve_free`` (an option) the share of the hull the map has seen free is taken out.
- **mass**: that volume times ``density_prior_kg_m3``, a cautious prior over household objects:
  YCB's published masses over their meshes' hull volumes (61 objects with a published mass;
  ``sim/masses.py`` for the source) have median 361 kg/m^3, 75th percentile 780 and 90th 977;
  the default, 800, makes three in four objects lighter than the check assumes. On the 73 YCB
  objects the report does not name (fixed path, the arm, seed 0, ``benchmarks/detectors.py``),
  361 removed 13 stops at the cost of 2 holds, 800 removed 25 and held as often (3 lost, 3
  gained by a later grasp on the same path).

A pair with contacts ``a``, ``b`` and closing axis ``y`` is held at their midpoint ``p``; carried
with vertical acceleration up to ``carry_acceleration_m_s2`` the load is ``m (g + a)`` at the
centre of mass ``c``, and its torque about the closing axis is ``m (g + a) |y . ((c - p) x -z)|``.
The pair is kept when that torque is at most ``grip_torque_nm`` and the load at most
``2 mu F`` (``grip_force_n`` per pad, friction ``friction_coef``). With ``share_between_pads``
the turn about the other horizontal axis, the one across the closing line, is checked too: with
the centre of mass a horizontal distance ``d`` from ``p`` along the closing line, the load's
moment ``W d`` is resisted by the pads' vertical friction forces, ``s`` apart horizontally
(their sum is ``W``, each at most ``mu F``: at most ``(2 mu F - W) s / 2``), and by each pad's
push moving towards one edge of the pad (at most ``F e`` for the two, ``e`` the pad's extent,
``pad_extent_m``). A grasp that pinches the end of an L-shaped object (a drill's battery or
handle) with the rest of it beyond one finger fails this where the even split passes; a pinch
across a thin rim leans on the pushes alone. The torque capacity is a
property of the gripper and its pads; the default is measured with the lift test's pads
(``benchmarks/grip_torque.py``: a 24 x 4 x 6 cm bar and a 5 cm cylinder of 0.3-1 kg held off
their centre, through the lift and the shake, torques 0.2-0.7 N m in steps of 0.05: the bar's flat
faces held up to 0.50 N m and dropped from 0.55, the cylinder's line contacts held up to 0.45 and
dropped from 0.50, whatever the mass). The default is the cylinder's 0.45, the smaller.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import numpy.typing as npt
import trimesh
from scipy.spatial import ConvexHull, QhullError

from .._validate import require
from ..perception.volume import FREE, VoxelGrid
from .gripper import GripperSpec

FloatArray = npt.NDArray[np.float64]

GRAVITY_M_S2 = 9.81


@dataclass(frozen=True)
class LoadConfig:
    """What the grip can carry, and the prior on what the object weighs (see the module doc).

    Attributes:
        density_prior_kg_m3: mass per volume of the seen points' hull down to the table.
        carry_acceleration_m_s2: largest vertical acceleration of the carrying hand (the lift
            test's shake peaks at 3.2 m/s^2).
        grip_torque_nm: largest torque about the closing axis the two pads resist, [N m].
        grip_force_n: squeeze of each pad, [N].
        friction_coef: pad-object friction for the load along the pads.
        share_between_pads: also check the turn of the load about the horizontal axis across
            the closing line (module doc): what holds a grasp whose centre of mass lies off
            along the line, beyond a pad.
        pad_extent_m: a pad's extent across that axis, [m] (by default the hand's
            ``GripperSpec.pad_length_m``, 17.7 mm; its width is 17.4): each pad's push can move
            half of it.
        carve_free: with a map, the share of the hull the map has seen free (air between a
            toy airplane's wings, inside a cup seen from above, under a clamp's frame) is taken
            out of its volume and centre of mass (``_carve_free``): only what may be solid, seen
            surface or unseen space, is counted.
    """

    density_prior_kg_m3: float = 800.0
    carry_acceleration_m_s2: float = 3.2
    grip_torque_nm: float = 0.45
    grip_force_n: float = 30.0
    friction_coef: float = 0.5
    share_between_pads: bool = False
    pad_extent_m: float = GripperSpec.pad_length_m
    carve_free: bool = False

    def __post_init__(self) -> None:
        require(
            self,
            positive=(
                *("density_prior_kg_m3", "grip_torque_nm", "grip_force_n", "friction_coef"),
                "pad_extent_m",
            ),
            nonnegative=("carry_acceleration_m_s2",),
        )


@dataclass(frozen=True)
class LoadEstimate:
    """The object as the load sees it: mass [kg] and centre of mass, world frame [m]."""

    mass_kg: float
    com_world: FloatArray


def estimate_load(
    points_world: FloatArray,
    table_z_m: float,
    config: LoadConfig,
    *,
    grid: VoxelGrid | None = None,
) -> LoadEstimate | None:
    """The mass and centre of mass of the hull of (N, 3) seen points and their footprint on the
    table, less what the map (``grid``) has seen free inside it with ``config.carve_free``;
    None when the points span no volume (fewer than 4, or all in one plane)."""
    pts = np.asarray(points_world, dtype=np.float64).reshape(-1, 3)
    pts = pts[np.all(np.isfinite(pts), axis=1)]
    if len(pts) < 4:
        return None
    try:
        hull = _hull(pts, table_z_m)
        solid, com = _hull_volume_com(hull)
        if config.carve_free and grid is not None:
            solid, com = _carve_free(hull, solid, com, grid)
    except QhullError:  # flat or degenerate: trimesh retries with a joggled hull, as before
        try:
            mesh = trimesh.convex.convex_hull(np.vstack([pts, _on_table(pts, table_z_m)]))
        except Exception:
            return None
        solid, com = float(mesh.volume), np.asarray(mesh.center_mass)
    if not (np.isfinite(solid) and solid > 0):
        return None
    return LoadEstimate(solid * config.density_prior_kg_m3, com)


def _on_table(points_world: FloatArray, table_z_m: float) -> FloatArray:
    foot = points_world.copy()
    foot[:, 2] = table_z_m
    return foot


def _hull(points_world: FloatArray, table_z_m: float) -> ConvexHull:
    """The convex hull of the points and their footprint on the table. Only the corners of the
    footprint can be corners of the hull, so the footprint enters as the points' 2D hull in x, y
    put on the table.

    Raises:
        QhullError: the points span no area in x, y or no volume.
    """
    ring = _on_table(points_world[ConvexHull(points_world[:, :2]).vertices], table_z_m)
    return ConvexHull(np.vstack([points_world, ring]))


def _hull_volume_com(hull: ConvexHull) -> tuple[float, FloatArray]:
    """Volume [m^3] and centroid of a convex hull (``_hull``).

    The solid is the fan of tetrahedra from the mean
    hull corner (inside a convex hull) to each hull triangle, so no face needs orienting. Own
    code, not ``trimesh.convex.convex_hull(...).volume``, because that builds and repairs a mesh
    for these two numbers: 2-3x slower on the fused clouds of episodes (1.5k points median),
    the same volume within 5e-16 relative and centroid within 1e-16 m (measured on 100 of them).

    Raises:
        QhullError: the hull has no volume.
    """
    apex = hull.points[hull.vertices].mean(axis=0)
    tri = hull.points[hull.simplices] - apex
    six_volumes = np.abs(np.einsum("ij,ij->i", tri[:, 0], np.cross(tri[:, 1], tri[:, 2])))
    total = float(six_volumes.sum())
    if not total > 0:
        raise QhullError("the hull has no volume")
    # Each tetrahedron's centroid is apex + (its triangle's corners, about the apex) / 4.
    com = apex + (six_volumes[:, None] * tri.sum(axis=1)).sum(axis=0) / (4.0 * total)
    return total / 6.0, com


def _carve_free(
    hull: ConvexHull, solid_m3: float, com_world: FloatArray, grid: VoxelGrid
) -> tuple[float, FloatArray]:
    """The hull's volume and centroid less the share of it the map has seen free
    (``carve_free``): each map voxel whose centre lies inside the hull stands for an equal part
    of the hull's volume, and the ``FREE`` ones are taken out (a share, so the result does not
    jump with the voxel size at the hull's faces; centres beyond the map's cube are not free).
    Unchanged where no voxel centre lies inside, or every one is free (a map that does not hold
    the object: the hull, the cautious answer)."""
    # The map's lattice over the hull's bounding box, beyond the map's cube too (not free there).
    lo = np.floor((hull.min_bound - grid.origin_world) / grid.voxel_m).astype(np.int64)
    hi = np.ceil((hull.max_bound - grid.origin_world) / grid.voxel_m).astype(np.int64)
    cells = np.argwhere(np.ones(tuple(hi - lo), dtype=bool))
    centres = grid.origin_world + (cells + lo + 0.5) * grid.voxel_m
    # Qhull's facets: unit outward normal n and offset d, n . x + d <= 0 inside.
    inside = np.all(centres @ hull.equations[:, :3].T + hull.equations[:, 3] <= 0.0, axis=1)
    free = inside & (grid.query(centres) == FREE)
    n_inside, n_free = int(inside.sum()), int(free.sum())
    if n_free == 0 or n_free == n_inside:
        return solid_m3, com_world
    part_m3 = solid_m3 / n_inside
    left = solid_m3 - n_free * part_m3
    com = (solid_m3 * com_world - part_m3 * centres[free].sum(axis=0)) / left
    return left, com


def load_ok(
    load: LoadEstimate,
    centres_world: FloatArray,
    closing_world: FloatArray,
    config: LoadConfig,
    widths_m: FloatArray | None = None,
) -> npt.NDArray[np.bool_]:
    """(K,) whether grasps held at (K, 3) centres with (K, 3) unit closing axes carry the load;
    ``widths_m`` (K,), the distance between the contacts, for ``share_between_pads``."""
    force = load.mass_kg * (GRAVITY_M_S2 + config.carry_acceleration_m_s2)
    arm = load.com_world - np.asarray(centres_world, dtype=np.float64).reshape(-1, 3)
    y = np.asarray(closing_world, dtype=np.float64).reshape(-1, 3)
    lever = lever_about_closing_m(arm, y)
    carried = force <= 2.0 * config.friction_coef * config.grip_force_n
    ok = (force * lever <= config.grip_torque_nm) & carried
    if config.share_between_pads:
        if widths_m is None:
            raise ValueError("load_ok: share_between_pads needs the grasps' widths_m")
        widths = np.asarray(widths_m, dtype=np.float64)
        ok &= _turn_across_line_resisted(force, arm, y, widths, config)
    return ok


def lever_about_closing_m(arm_world: FloatArray, y_world: FloatArray) -> FloatArray:
    """(K,) the lever of the weight about the closing axis, [m]: ``|y . (arm x -z)|`` for (K, 3)
    arms from the grasp centres to the centre of mass and (K, 3) unit closing axes."""
    # y . (arm x -z) = -(y_x arm_y - y_y arm_x)
    return np.abs(y_world[:, 0] * arm_world[:, 1] - y_world[:, 1] * arm_world[:, 0])


def offset_along_closing_m(
    arm_world: FloatArray, y_world: FloatArray, horizontal: FloatArray
) -> FloatArray:
    """(K,) the centre of mass's horizontal offset along the closing line, [m], for (K, 3) arms
    and unit closing axes: the arm's horizontal part along the axis's, divided by ``horizontal``
    (> 0), the length of the axis's horizontal part (a caller may pass a placeholder where the
    axis is near vertical and mask those rows)."""
    return np.abs(arm_world[:, 0] * y_world[:, 0] + arm_world[:, 1] * y_world[:, 1]) / horizontal


#: Closing axes whose horizontal part is shorter than this (within 60 deg of vertical) put one
#: pad above the other: the lower one carries the load by its push, not by friction, and the
#: turn across the closing line is not checked there.
_LEVEL_CLOSING = 0.5


def _turn_across_line_resisted(
    force_n: float,
    arm_world: FloatArray,
    y_world: FloatArray,
    widths_m: FloatArray,
    config: LoadConfig,
) -> npt.NDArray[np.bool_]:
    """Whether the pads resist the turn of the load about the horizontal axis across the closing
    line (``share_between_pads``, module doc)."""
    horizontal = np.hypot(y_world[:, 0], y_world[:, 1])
    level = horizontal >= _LEVEL_CLOSING
    safe = np.where(level, horizontal, 1.0)
    # The centre of mass's horizontal offset d along the closing line, the pads' horizontal
    # distance s apart: the moment W d against the pads' vertical friction forces (f_b - f_a)
    # s / 2, with f_a + f_b = W and each at most mu F, and their pushes' shift.
    offset = offset_along_closing_m(arm_world, y_world, safe)
    mu_f = config.friction_coef * config.grip_force_n
    friction_nm = (2.0 * mu_f - force_n) * widths_m * safe / 2.0
    pushes_nm = config.grip_force_n * config.pad_extent_m
    return ~level | (force_n * offset <= friction_nm + pushes_nm)
