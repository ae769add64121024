"""Pairs across an object lying flat: contacts on the walls its footprint implies.

A fork, a spoon, a marker or a clamp lying on the table shows the camera its top and hardly any
of its sides: its walls are a few millimetres high and seen edge-on from the view sphere, so the
antipodal pair search, which needs both contacts' surfaces seen facing each other, proposes
nothing there (the search on the true mesh, ``truth/grasp_search.py``, holds such objects with
the tips of the pads, the hand held back from the table). What is seen is the footprint: the
seen points projected on the table. Where the object is low (its seen top no higher than
``max_height_m`` above the table), its sides are taken as walls standing on the table under
the footprint's outline, and a pair closes across the footprint, horizontally, with its
contacts half-way up the lower of those walls (the highest seen point near each end).

For each of ``num_directions`` closing directions (half a turn) and each centre (one per
``centre_cell_m`` cell of the seen points, their mean), the band of points a pad's width wide
about the line through the centre gives the run along the line that holds the centre (gaps up
to ``max_gap_m`` joined): its ends are the contacts, its length the width. A pair is kept when
the run is no wider than the gripper allows and no narrower than ``min_width_m``, and the band's
highest point in the run is at most ``max_height_m`` above the table, and the outline at each end
runs within the friction cone of perpendicular to the line (``wall_tilt_deg``: the slope of the
run's end across the band; a line cutting across a corner fails); of a centre's pairs, only
the narrowest (across a bar, the direction nearest perpendicular to its walls; an oblique line
meets them off their normals). Pairs are ranked by how far their closing line
passes from the seen points' centroid (the gravity torque the pads must hold), the nearest
first.

The detector judges these pairs as it judges its own (``AntipodalDetector``): a collision-free
pose that the map and the pads' seat on the seen points accept, the hand held back from the
table as far as the fingertips need (the walls are low). The seat is judged against the closing
axis: the walls' normals are not seen.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, fields

import numpy as np
import numpy.typing as npt

from .._validate import require

FloatArray = npt.NDArray[np.float64]


@dataclass(frozen=True)
class FlatPairsConfig:
    """Settings of :func:`flat_pairs`; lengths in [m].

    Attributes:
        max_height_m: a band whose highest seen point is higher than this above the table is
            not flat (its walls are seen, or taller than the pads can reach from above).
            3 cm: the Panda's pads reach 2 cm up from the table; a wall twice as high as the
            pads are long would be seen from the side, where the cloud's own pairs hold it.
        num_directions: closing directions tried, evenly over half a turn (12: 15 deg apart).
        centre_cell_m: one centre per cell of this edge holding seen points.
        max_gap_m: gaps along the line up to this long are inside the object (the fused cloud's
            points are ~4 mm apart).
        max_pairs: at most this many pairs, nearest the centroid first.
        min_wall_points: a pair is kept only when each of its implied walls is seen: at least
            this many seen points on it, within the pad's half width across the line and
            ``wall_band_m`` along it of the contact, higher than ``wall_floor_m`` above the
            table and ``wall_top_margin_m`` below the wall's top (below the top's edge: on the
            side, where the pad would press). 0: not asked (the walls taken on trust).
        wall_band_m: how far along the line from the contact a wall point may lie (the fused
            cloud's leaf, 4 mm).
        wall_floor_m, wall_top_margin_m: the wall's points lie above the table's band and below
            its top edge, [m].
    """

    max_height_m: float = 0.03
    num_directions: int = 12
    centre_cell_m: float = 0.01
    max_gap_m: float = 0.008
    max_pairs: int = 48
    min_wall_points: int = 0
    wall_band_m: float = 0.004
    wall_floor_m: float = 0.002
    wall_top_margin_m: float = 0.003

    def __post_init__(self) -> None:
        require(
            self,
            positive=("max_height_m", "centre_cell_m", "max_gap_m", "wall_band_m"),
            nonnegative=("wall_floor_m", "wall_top_margin_m"),
            integers=(("num_directions", 1), ("max_pairs", 1), ("min_wall_points", 0)),
        )


@dataclass(frozen=True)
class FlatPairs:
    """Pairs across a flat footprint, ranked (see :func:`flat_pairs`).

    Attributes:
        contact_a_world, contact_b_world: (K, 3) contacts on the implied walls, world frame [m].
        closing_world: (K, 3) unit closing axes (horizontal, from a to b).
        width_m: (K,) the runs' lengths, [m].
        height_m: (K,) the bands' highest seen point above the table, [m].
        offset_m: (K,) distance of the closing line from the seen points' centroid, [m].
    """

    contact_a_world: FloatArray
    contact_b_world: FloatArray
    closing_world: FloatArray
    width_m: FloatArray
    height_m: FloatArray
    offset_m: FloatArray

    def __len__(self) -> int:
        return len(self.width_m)

    def select(self, keep: npt.NDArray[np.bool_]) -> FlatPairs:
        """The pairs where ``keep`` is True, in their order."""
        return FlatPairs(*(np.asarray(getattr(self, f.name))[keep] for f in fields(FlatPairs)))

    @classmethod
    def none(cls) -> FlatPairs:
        """No pair."""
        z3, z1 = np.zeros((0, 3)), np.zeros(0)
        return cls(z3, z3, z3, z1, z1, z1)


def wall_tilt_deg(s: FloatArray, t: FloatArray, side: float, strip_m: float = 0.002) -> float:
    """How far the outline at one end of a run turns from perpendicular to the line, [deg]:
    the slope of the run's end (its largest ``side * s`` in each ``strip_m`` strip across the
    line, ``t``) fitted by least squares; 90 with fewer than three strips."""
    strips = np.floor(t / strip_m).astype(np.int64)
    keys, inverse = np.unique(strips, return_inverse=True)
    if len(keys) < 3:
        return 90.0
    end = np.full(len(keys), -np.inf)
    np.maximum.at(end, inverse.reshape(-1), side * s)
    centre = keys * strip_m
    centre = centre - centre.mean()
    # Least squares by its closed form (a LAPACK fit may round differently on other CPUs).
    slope = float(centre @ (end - end.mean())) / float(centre @ centre)
    return math.degrees(math.atan(abs(slope)))


def flat_pairs(
    points_world: npt.ArrayLike,
    *,
    table_z_m: float,
    pad_width_m: float,
    min_width_m: float,
    max_width_m: float,
    max_wall_tilt_deg: float = math.degrees(math.atan(0.5)),
    config: FlatPairsConfig | None = None,
    normals_world: npt.ArrayLike | None = None,
    max_edge_tilt_deg: float | None = None,
) -> FlatPairs:
    """Pairs across the footprint of the low parts of (N, 3) seen points (module doc).

    ``max_wall_tilt_deg``: the friction cone's half-angle; the outline at each end of a pair
    must be within it of perpendicular to the line (``wall_tilt_deg``), or the implied wall's
    normal would be outside the cone (a line cutting across a corner). ``max_edge_tilt_deg``
    (with ``normals_world``, the points' unit normals): each wall's top must be level
    (``_edge_tilt_deg``)."""
    cfg = config or FlatPairsConfig()
    pts = np.asarray(points_world, dtype=np.float64).reshape(-1, 3)
    finite = np.all(np.isfinite(pts), axis=1)
    pts = pts[finite]
    nrm = None if normals_world is None else np.asarray(normals_world, dtype=np.float64)[finite]
    if len(pts) < 3:
        return FlatPairs.none()
    height = pts[:, 2] - table_z_m
    centroid = pts.mean(axis=0)
    _, inverse = np.unique(
        np.floor(pts[:, :2] / cfg.centre_cell_m).astype(np.int64), axis=0, return_inverse=True
    )
    inverse = inverse.reshape(-1)
    counts = np.bincount(inverse)
    centres = np.column_stack(
        [np.bincount(inverse, weights=pts[:, k]) / counts for k in (0, 1)]
    )  # (M, 2) the cells' mean xy
    # A cell higher than the limit is in every band through its centre: no pair there.
    cell_top = np.full(len(counts), -np.inf)
    np.maximum.at(cell_top, inverse, height)
    centres = centres[cell_top <= cfg.max_height_m]
    rows: list[tuple[float, ...]] = []
    half_pad = pad_width_m / 2.0
    for k in range(cfg.num_directions):
        angle = math.pi * k / cfg.num_directions
        d = np.array([math.cos(angle), math.sin(angle)])
        e = np.array([-d[1], d[0]])
        s, t = pts[:, :2] @ d, pts[:, :2] @ e
        order = np.argsort(s, kind="stable")
        s_sorted, t_sorted, h_sorted = s[order], t[order], height[order]
        for i, c in enumerate(centres):
            s_c, t_c = float(c @ d), float(c @ e)
            in_band = np.abs(t_sorted - t_c) <= half_pad
            band_s, band_t, band_h = s_sorted[in_band], t_sorted[in_band], h_sorted[in_band]
            if len(band_s) < 3:
                continue
            # The run of the band along the line that holds the centre (gaps joined).
            breaks = np.flatnonzero(np.diff(band_s) > cfg.max_gap_m)
            starts = np.concatenate([[0], breaks + 1])
            ends = np.concatenate([breaks, [len(band_s) - 1]])
            j = int(np.searchsorted(band_s[starts], s_c, side="right")) - 1
            j = min(max(j, 0), len(starts) - 1)
            lo, hi = band_s[starts[j]], band_s[ends[j]]
            if not lo <= s_c <= hi:
                continue
            run = slice(starts[j], ends[j] + 1)
            run_s, run_t, run_h = band_s[run], band_t[run], band_h[run]
            top = float(run_h.max())
            width = float(hi - lo)
            if top > cfg.max_height_m or not min_width_m <= width <= max_width_m:
                continue
            if wall_tilt_deg(run_s, run_t, -1.0) > max_wall_tilt_deg:
                continue
            if wall_tilt_deg(run_s, run_t, 1.0) > max_wall_tilt_deg:
                continue
            # How high the object is at each end: the walls stand there.
            walls = min(
                float(run_h[run_s <= lo + cfg.max_gap_m].max()),
                float(run_h[run_s >= hi - cfg.max_gap_m].max()),
            )
            # The closing line's distance from the centroid, in the table's plane.
            offset = abs(float((centroid[:2] @ e) - t_c))
            rows.append((lo, hi, t_c, angle, width, top, offset, walls, i))
    if not rows:
        return FlatPairs.none()
    table = np.array(rows)
    # Per centre, the narrowest direction only: across a bar, the one nearest perpendicular to
    # its walls; an oblique line meets them off their normals.
    table = table[np.lexsort((table[:, 4], table[:, 8]))]
    table = table[np.concatenate([[True], np.diff(table[:, 8]) != 0])]
    # One pair per (run, direction): centres of the same cell row give the same run.
    _, first = np.unique(np.round(table[:, [0, 1, 2, 3]] / 1e-3), axis=0, return_index=True)
    table = table[np.sort(first)]
    table = table[np.argsort(table[:, 6], kind="stable")][: cfg.max_pairs]
    lo, hi, t_c, angle, width, top, offset, walls, _ = table.T
    d = np.column_stack([np.cos(angle), np.sin(angle), np.zeros(len(angle))])
    e = np.column_stack([-np.sin(angle), np.cos(angle), np.zeros(len(angle))])
    z = table_z_m + walls / 2.0  # half-way up the lower of the implied walls
    a = lo[:, None] * d + t_c[:, None] * e
    b = hi[:, None] * d + t_c[:, None] * e
    a[:, 2] = b[:, 2] = z
    pairs = FlatPairs(a, b, d, width, top, offset)
    if max_edge_tilt_deg is not None and nrm is not None:
        tilt = np.maximum(
            *(_edge_tilt_deg(pts, nrm, c, side * d, e, table_z_m, half_pad) for c, side in
              ((a, -1.0), (b, 1.0)))
        )  # fmt: skip
        level = tilt <= max_edge_tilt_deg
        pairs = pairs.select(level)
        a, b, d, e, walls = a[level], b[level], d[level], e[level], walls[level]
    if not cfg.min_wall_points:
        return pairs
    wall_top = table_z_m + walls
    seen = np.minimum(
        *(_wall_points(pts, c, d, e, wall_top, table_z_m, half_pad, cfg) for c in (a, b))
    )
    return pairs.select(seen >= cfg.min_wall_points)


def _edge_tilt_deg(
    points_world: FloatArray,
    normals_world: FloatArray,
    contacts_world: FloatArray,
    outward: FloatArray,
    across: FloatArray,
    table_z_m: float,
    half_pad_m: float,
) -> FloatArray:
    """(K,) mean tilt from vertical [deg] of the normals of the seen top by each of K walls:
    the points of the pad's band 3-10 mm inside the contact (``outward`` points out of the
    object there) and in the upper half of that strip's height; 90 where none is seen."""
    out = np.full(len(contacts_world), 90.0)
    vertical = np.abs(normals_world[:, 2])
    height = points_world[:, 2] - table_z_m
    for k, (c, o, e) in enumerate(zip(contacts_world, outward, across, strict=True)):
        rel = points_world[:, :2] - c[:2]
        inward = -(rel @ o[:2])
        strip = (np.abs(rel @ e[:2]) <= half_pad_m) & (inward >= 0.003) & (inward < 0.010)
        if not np.any(strip):
            continue
        upper = strip & (height > 0.5 * float(height[strip].max()))
        cos = np.clip(vertical[upper], 0.0, 1.0)
        out[k] = float(np.degrees(np.arccos(cos)).mean())
    return out


def _wall_points(
    points_world: FloatArray,
    contacts_world: FloatArray,
    closing: FloatArray,
    across: FloatArray,
    wall_top_z_m: FloatArray,
    table_z_m: float,
    half_pad_m: float,
    cfg: FlatPairsConfig,
) -> npt.NDArray[np.int64]:
    """(K,) seen points on the implied wall at each of K contacts (``min_wall_points``)."""
    rel = points_world[None, :, :2] - contacts_world[:, None, :2]  # (K, N, 2)
    along = np.abs(np.einsum("knj,kj->kn", rel, closing[:, :2]))
    side = np.abs(np.einsum("knj,kj->kn", rel, across[:, :2]))
    z = points_world[None, :, 2]
    on_wall = (along <= cfg.wall_band_m) & (side <= half_pad_m)
    on_wall &= z > table_z_m + cfg.wall_floor_m
    on_wall &= z < wall_top_z_m[:, None] - cfg.wall_top_margin_m
    return np.count_nonzero(on_wall, axis=1)
