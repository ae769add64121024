"""Does any grasp of this gripper hold on the true object? A search on the true mesh.

The feasibility bound (:mod:`viewgrasp.truth.feasibility`) asks the default detector which
grasps exist on a complete observation, so it can only be as good as that detector's
candidates: a pose it calls infeasible may still have a grasp the detector never proposes
(a thin handle held near the fingertips, a pair off its best approaches). This search asks
the true mesh directly, as antipodal samplers do (Dex-Net's and GPD's: contacts from surface
samples, the second contact where the inward normal leaves the material), and lets the referee
decide every candidate:

1. ``num_points`` area-uniform samples of the true surface, each with its outward face normal
   (both signs where the mesh's winding does not say which is outward).
2. From each, a ray into the material along the inward normal; where it leaves is the second
   contact, and where it leaves again after entering the object once more (across a cup's two
   walls, a handle's loop) a second candidate. A pair is kept when the two contacts are at most
   ``max_opening - width_margin_m`` apart and the second face's normal lies inside the
   friction cone about the closing line (the first lies on it by construction).
3. One pair per cell of ``cell_m`` (of the contacts' midpoint) and per closing-axis bin, the one
   whose far normal is best aligned; pairs are tried in order of the distance from their
   closing line to the mesh's centroid (a grasp far off the centre of mass fails by torque in
   the lift), over ``num_approaches`` approaches about each closing line (from straight down
   first) with the hand held back by each of ``hand_back_m`` (0: the contacts on the grasp
   target, as the detectors place them; 6 mm: nearer the fingertips, where a flat object is
   held by the pads' tips or not at all).
4. Poses whose hand or fingers reach below the table or hold a point of a surface sample are
   screened out; the rest go to the referee's geometric check (:func:`check_grasp`, at most
   ``max_checked``, at most ``checks_per_pair`` per pair), and those that pass to the lift test
   (at most ``max_lifted``). The pose **has a holding grasp** once one holds.

A found grasp is a proof (the referee held it). None found is evidence, not proof: the search
is finite; the counts of what it tried are recorded with the result.
"""

from __future__ import annotations

import math
import time
from collections import Counter
from dataclasses import asdict, dataclass, field
from typing import Any

import numpy as np
import numpy.typing as npt

from .._errors import ConfigError
from .._validate import require
from ..grasp.base import Grasp
from ..grasp.gripper import GripperSpec, box_corners
from ..sim.objects import PlacedObject
from .geometric import GeometricCheckConfig, TrueObject, check_grasp
from .lift import LiftConfig, lift_test
from .verify import default_geometric_config

FloatArray = npt.NDArray[np.float64]

#: How far inside the surface the inward ray starts, so it does not meet its own face, [m].
_RAY_START_M = 1e-5


@dataclass(frozen=True)
class GraspSearchConfig:
    """How much of the grasp space the search tries.

    Attributes:
        num_points: surface samples taken as first contacts.
        min_width_m: contacts closer than this are one point, not a pair, [m].
        width_margin_m: contacts at most ``max_opening - width_margin_m`` apart (the
            detectors' margin), [m].
        finger_clearance_m: the opening is ``min(width + 2 clearance, max opening)`` (the
            detectors' rule), [m].
        cell_m: one pair per cell of this edge of the contacts' midpoint and per closing-axis
            bin, [m].
        axis_bin: closing axes whose unit components agree to this are one bin.
        num_approaches: approach directions about each closing line, evenly spaced.
        hand_back_m: how far the hand is held back along the approach from the contacts'
            midpoint, each tried in turn (0: the contacts on the grasp target; > 0: nearer the
            fingertips; < 0: deeper between the pads; :func:`held_back_m`), [m].
        screen_points: surface samples the table-and-collision screen uses.
        max_checked: geometric checks in all; ``checks_per_pair`` per pair.
        max_lifted: lift tests of grasps that passed the geometric check.
        seed: the surface sample's seed (the lift's is the result's).
    """

    num_points: int = 2000
    min_width_m: float = 5e-4
    width_margin_m: float = 0.002
    finger_clearance_m: float = 0.01
    cell_m: float = 0.01
    axis_bin: float = 0.25
    num_approaches: int = 12
    hand_back_m: tuple[float, ...] = (0.0, 0.006)
    screen_points: int = 4000
    max_checked: int = 600
    checks_per_pair: int = 3
    max_lifted: int = 40
    seed: int = 0
    gripper: GripperSpec = field(default_factory=GripperSpec.panda)

    def __post_init__(self) -> None:
        require(
            self,
            positive=("min_width_m", "cell_m", "axis_bin"),
            nonnegative=("width_margin_m", "finger_clearance_m"),
            integers=(
                *(("num_points", 1), ("num_approaches", 1), ("screen_points", 1)),
                *(("max_checked", 1), ("checks_per_pair", 1), ("max_lifted", 1), ("seed", 0)),
            ),
        )
        offsets = tuple(float(v) for v in self.hand_back_m)
        if not offsets or not all(math.isfinite(v) and abs(v) < 0.02 for v in offsets):
            raise ConfigError(
                "GraspSearchConfig.hand_back_m needs one or more offsets within 2 cm,"
                f" got {self.hand_back_m!r}"
            )
        object.__setattr__(self, "hand_back_m", offsets)


@dataclass(frozen=True)
class GraspSearchResult:
    """What the search tried on one object at rest, and the grasp that held (if any).

    Attributes:
        holds: a grasp held (verified on the true mesh and lifted).
        pairs: antipodal pairs after the cell-and-axis thinning.
        screened: poses that cleared the table-and-collision screen (at most
            ``checks_per_pair`` counted per pair).
        checked: geometric checks run; ``verified`` of them passed; ``lifted`` lift tests run.
        reasons: the geometric checks' and lifts' failure reasons, counted.
        grasp: the holding grasp's record (``Grasp.to_dict``), or None.
        wall_time_s: [s].
    """

    holds: bool
    pairs: int
    screened: int
    checked: int
    verified: int
    lifted: int
    reasons: dict[str, int]
    grasp: dict[str, Any] | None
    wall_time_s: float

    def to_dict(self) -> dict[str, Any]:
        return asdict(self)


def held_back_m(grasp: Grasp) -> float:
    """How far the hand is held back along the approach from the contacts' midpoint, [m] (0
    for a grasp whose contacts are on its grasp target)."""
    T = grasp.T_world_grasp
    mid = (grasp.contact_a_world + grasp.contact_b_world) / 2.0
    return float((mid - T[:3, 3]) @ T[:3, 2])


def antipodal_pairs(
    truth: TrueObject, config: GraspSearchConfig, geometric: GeometricCheckConfig
) -> tuple[FloatArray, FloatArray, FloatArray, FloatArray, FloatArray]:
    """Contact pairs on the true mesh, best first (step 1-3 of the module doc).

    Returns:
        (P, 3) contacts a, (P, 3) contacts b, (P, 3) outward normals at a and at b, and (P,)
        the angle between b's normal and the closing line, [deg]; y = b - a is the closing axis.
    """
    rng = np.random.default_rng(config.seed)
    V, F = truth.vertices_world, truth.faces
    tri = V[F]
    area = np.linalg.norm(np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0]), axis=1)
    pick = rng.choice(len(F), size=config.num_points, p=area / area.sum())
    r1, r2 = np.sqrt(rng.random(config.num_points)), rng.random(config.num_points)
    bary = np.column_stack([1 - r1, r1 * (1 - r2), r1 * r2])
    points = np.einsum("ij,ijk->ik", bary, tri[pick])
    normals = truth.face_normals_world[pick]
    if not truth.normals_oriented:  # either side may be the outside: try both
        points, normals = np.vstack([points, points]), np.vstack([normals, -normals])
    inward = -normals
    t, faces = truth.cast(points + _RAY_START_M * inward, inward)
    width = t + _RAY_START_M
    # Where the ray leaves a wall and enters the object again (a cup, a handle), the pair
    # across both walls too: the contact where it leaves the second time.
    outer, faces_out = np.full(len(width), np.inf), np.full(len(width), -1)
    left = np.flatnonzero(np.isfinite(width))
    gap, _ = truth.cast(points[left] + (width[left] + _RAY_START_M)[:, None] * inward[left],
                        inward[left])  # fmt: skip
    back_in = width[left] + _RAY_START_M + gap
    again = np.isfinite(back_in)
    left, back_in = left[again], back_in[again]
    t_out, faces_out[left] = truth.cast(
        points[left] + (back_in + _RAY_START_M)[:, None] * inward[left], inward[left]
    )
    outer[left] = back_in + _RAY_START_M + t_out
    max_width = geometric.gripper.max_opening_m - config.width_margin_m
    points, normals, inward = (np.vstack([v, v]) for v in (points, normals, inward))
    width, faces = np.concatenate([width, outer]), np.concatenate([faces, faces_out])
    keep = np.isfinite(width) & (width >= config.min_width_m) & (width <= max_width)
    a, n_a, y, width, faces = points[keep], normals[keep], inward[keep], width[keep], faces[keep]
    n_b = truth.face_normals_world[faces]
    cos_b = np.einsum("ij,ij->i", n_b, y)
    if not truth.normals_oriented:  # the far face's normal turned to point out along y
        n_b = np.where(cos_b[:, None] < 0, -n_b, n_b)
        cos_b = np.abs(cos_b)
    angle_b = np.degrees(np.arccos(np.clip(cos_b, -1.0, 1.0)))
    keep = angle_b <= geometric.cone_half_angle_deg
    a, n_a, y, width, n_b, angle_b = (v[keep] for v in (a, n_a, y, width, n_b, angle_b))
    b = a + width[:, None] * y
    # One pair per midpoint cell and closing-axis bin (the axis's sign does not count).
    mid = (a + b) / 2.0
    first = np.argmax(np.abs(y) > 1e-9, axis=1)
    sign = np.sign(y[np.arange(len(y)), first])[:, None]
    keys = np.hstack([np.floor(mid / config.cell_m), np.round(sign * y / config.axis_bin)])
    order = np.lexsort((angle_b, *keys.T[::-1]))
    _, first_of = np.unique(keys[order], axis=0, return_index=True)
    chosen = order[first_of]
    # Nearest closing line to the centroid first (torque), then the better-aligned far face.
    centre = V[np.unique(F)].mean(axis=0)
    rel = centre - mid[chosen]
    off_line = np.linalg.norm(
        rel - np.einsum("ij,ij->i", rel, y[chosen])[:, None] * y[chosen], axis=1
    )
    chosen = chosen[np.lexsort((angle_b[chosen], np.round(off_line / 1e-3)))]
    return a[chosen], b[chosen], n_a[chosen], n_b[chosen], angle_b[chosen]


def _approaches(y: FloatArray, n: int) -> FloatArray:
    """(n, 3) unit approaches perpendicular to the unit closing axis ``y``: straight down
    projected first, then turning about ``y`` alternately each way, nearest first."""
    down = np.array([0.0, 0.0, -1.0])
    z0 = down - float(down @ y) * y
    if np.linalg.norm(z0) < 1e-6:  # vertical closing axis: any horizontal approach
        z0 = np.cross(y, [1.0, 0.0, 0.0] if abs(y[0]) < 0.9 else [0.0, 1.0, 0.0])
    z0 /= np.linalg.norm(z0)
    steps = [0] + [s * k for k in range(1, n // 2 + 1) for s in (1, -1)]
    angles = 2.0 * np.pi * np.array(steps[:n]) / n
    return np.cos(angles)[:, None] * z0 + np.sin(angles)[:, None] * np.cross(y, z0)


def candidate_poses(
    a: FloatArray, b: FloatArray, config: GraspSearchConfig
) -> tuple[FloatArray, float, float]:
    """(C, 4, 4) grasp poses of one pair over every hold-back and approach (step 3), in order, with
    the pair's width and opening, [m]; not yet screened."""
    y = (b - a) / np.linalg.norm(b - a)
    width = float(np.linalg.norm(b - a))
    opening = min(width + 2.0 * config.finger_clearance_m, config.gripper.max_opening_m)
    zs = _approaches(y, config.num_approaches)
    xs = np.cross(y, zs)
    poses = []
    for back in config.hand_back_m:
        T = np.repeat(np.eye(4)[None], len(zs), axis=0)
        T[:, :3, 0], T[:, :3, 1], T[:, :3, 2] = xs, y, zs
        T[:, :3, 3] = (a + b) / 2.0 - back * zs
        poses.append(T)
    return np.concatenate(poses), width, opening


def clear_of(
    poses: FloatArray,
    opening_m: float,
    gripper: GripperSpec,
    points_world: FloatArray,
    table_z_m: float,
) -> npt.NDArray[np.bool_]:
    """(C,) whether the palm and finger boxes at each of the (C, 4, 4) grasp poses stay above
    the table and hold none of the (M, 3) points (``gripper_collides`` for many poses)."""
    centers, halves = gripper.boxes_grasp(opening_m)
    corners = box_corners(centers, halves)
    lowest = (np.einsum("cj,kj->ck", poses[:, 2, :3], corners) + poses[:, 2, 3:4]).min(axis=1)
    clear = lowest >= table_z_m
    for c in np.flatnonzero(clear):
        q = (points_world - poses[c, :3, 3]) @ poses[c, :3, :3]
        for center, half in zip(centers, halves, strict=True):
            if np.any(np.all(np.abs(q - center) <= half, axis=1)):
                clear[c] = False
                break
    return clear


def search_holding_grasp(
    placed_rest: PlacedObject,
    *,
    seed: int,
    config: GraspSearchConfig | None = None,
    truth: TrueObject | None = None,
    lift_config: LiftConfig | None = None,
) -> GraspSearchResult:
    """Search the true mesh of ``placed_rest`` for a grasp that holds (see the module doc).

    Args:
        placed_rest: the object at rest on the table, world frame.
        seed: the lift test's seed (and the truth's surface sample's).
        config: the search's budget; default :class:`GraspSearchConfig()`.
        truth: the object's ``TrueObject`` when the caller already built it.
        lift_config: the lift test's settings (None: its defaults; another physics shape).
    """
    start = time.perf_counter()
    cfg = config or GraspSearchConfig()
    geometric = default_geometric_config()
    truth = truth or TrueObject(placed_rest.mesh_world, seed=seed)
    pa, pb, na, nb, _ = antipodal_pairs(truth, cfg, geometric)
    every = truth.surface_points_world
    pick = np.random.default_rng(cfg.seed).choice(
        len(every), size=min(cfg.screen_points, len(every)), replace=False
    )
    screen = every[pick]
    reasons: Counter[str] = Counter()
    screened = checked = verified = lifted = 0
    held: Grasp | None = None
    for k in range(len(pa)):
        if checked >= cfg.max_checked or lifted >= cfg.max_lifted or held is not None:
            break
        poses, width, opening = candidate_poses(pa[k], pb[k], cfg)
        clear = np.flatnonzero(clear_of(poses, opening, cfg.gripper, screen, geometric.table_z_m))[
            : cfg.checks_per_pair
        ]
        screened += len(clear)
        for c in clear[: cfg.max_checked - checked]:
            checked += 1
            grasp = Grasp(
                contact_a_world=pa[k], contact_b_world=pb[k], normal_a_world=na[k],
                normal_b_world=nb[k], width_m=width, quality_deg=0.0, T_world_grasp=poses[c],
                opening_m=opening, grasp_target_z_m=cfg.gripper.grasp_target_z_m,
            )  # fmt: skip
            check = check_grasp(grasp, truth, config=geometric)
            if not check.ok:
                reasons[check.reason] += 1
                continue
            verified += 1
            lifted += 1
            lift = lift_test(placed_rest, grasp, seed=seed, config=lift_config)
            if lift.lifted:
                held = grasp
                break
            reasons[lift.reason] += 1
            if lifted >= cfg.max_lifted:
                break
    return GraspSearchResult(
        holds=held is not None, pairs=len(pa), screened=screened, checked=checked,
        verified=verified, lifted=lifted, reasons=dict(sorted(reasons.items())),
        grasp=None if held is None else held.to_dict(), wall_time_s=time.perf_counter() - start,
    )  # fmt: skip
