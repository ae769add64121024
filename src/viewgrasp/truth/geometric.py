"""Geometric check of a found grasp against the true object mesh (issue 3, item 2).

The explorer only sees the fused partial cloud; after the episode, the simulator's true mesh
says whether a grasp is really there. :func:`check_grasp` runs four tests in order and stops at
the first that fails:

1. ``contact_off_surface``: a contact is further than ``surface_tolerance_m`` from the surface.
2. ``outside_friction_cone``: a true outward normal at a contact is more than atan(mu) from the
   direction its finger pushes from (``-y`` at contact a, ``+y`` at contact b; y is the grasp
   frame's closing axis, along b - a). The normal is the true surface's at the pad's scale: the
   mean normal of the faces that rays along y through a pad-sized grid about the contact meet
   within two tolerances (a scanned mesh's single faces scatter by tens of degrees over its
   millimetre bumps; a pad presses on their mean). Where no such ray hits, that of the closest
   face or, if that one fails, of the face the finger meets moving along y within the
   tolerance of the contact (the near face of a wall thinner than the tolerance, the side face
   next to an edge).
3. ``too_wide``: the object's true extent along the closing line through the grasp centre,
   between the open finger pads, exceeds ``grasp.opening_m`` (or ``opening_m`` exceeds the
   gripper's maximum); where that line meets no surface between the pads, the largest extent
   along the lines through every point of the pads' grid counts (the upper part of the pads
   alone may squeeze a thin object lying flat, with the hand held back from the table);
   ``misses_object``: none of those lines meets a surface between the pads.
4. ``collides_with_table`` / ``collides_with_object``: a palm or finger box at ``T_world_grasp``
   and ``opening_m`` reaches below ``table_z + table_clearance`` or holds true surface points
   (or has its centre inside the object).
5. ``pads_not_seated``: across the whole of each finger pad (a grid over its face, not only the
   centre line), the pad closes along y until it first meets the true surface: the patch it
   meets is every pad ray within ``pad_seat_tolerance_m`` of that first touch. Its contact
   normal is the pad's own when the patch reaches inside the pad (the surface is tangent to the
   pad there, or an edge of the object such as a thin rim presses into it), else, when only the
   pad's rim touches, the mean true normal of the slope it rests on. The line between the two
   patches must lie inside both friction cones about those normals: by default
   (``GeometricCheckConfig.seat_line = "best"``) the line between a point of each patch
   nearest inside both cones (two patch contacts squeeze along any line through a point of
   each); ``seat_line = "centres"``, the rule until late 2026-12-24, the line between the
   patches' centres. A bulge beside the centre line that a pad's edge meets first, on its
   flank, fails here; so do flat pads closing 20 deg off a box's faces, and a pad that meets
   nothing.
6. ``approach_collides``: the palm and finger boxes, open at ``opening_m``, swept from the
   pre-grasp pose (``pregrasp_distance_m`` back along the approach, hand -z) to the grasp pose
   hold true surface points or reach below the table.

Everything is in the world frame, in metres; angles are in degrees. Grasp frame: see
:mod:`viewgrasp.gripper`.
"""

from __future__ import annotations

import functools
import math
from dataclasses import asdict, dataclass, field
from typing import Any, Final, Literal, get_args

import numpy as np
import numpy.typing as npt
import trimesh

from .._errors import ConfigError, MeshError
from .._o3d import o3d
from .._validate import require
from ..grasp.base import Grasp
from ..grasp.gripper import GripperSpec, box_corners, patch_lines

__all__ = ["REASONS", "CheckReason", "GeometricCheck", "GeometricCheckConfig", "TrueObject"]
__all__ += ["check_grasp"]

FloatArray = npt.NDArray[np.float64]
CheckReason = Literal[
    "ok",
    "contact_off_surface",
    "outside_friction_cone",
    "too_wide",
    "misses_object",
    "collides_with_table",
    "collides_with_object",
    "pads_not_seated",
    "approach_collides",
]
#: Every value :attr:`GeometricCheck.reason` can take, in the order the tests run.
REASONS: Final[tuple[str, ...]] = get_args(CheckReason)
#: Below this |cos| between a face normal and the grasp's own normal, the grasp normal cannot
#: orient the face; the closing line does.
_AMBIGUOUS_COS: Final = 0.1
#: Slack on the width comparisons (float32 ray casts), [m].
_WIDTH_SLACK_M: Final = 1e-6


@dataclass(frozen=True)
class GeometricCheckConfig:
    """Settings of :func:`check_grasp`; lengths in [m], world frame.

    Attributes:
        surface_tolerance_m: how far a contact may lie from the true surface. Default 6 mm:
            3 sigma of one depth pixel at the 0.5 m view-sphere radius (D400 model, f = 385 px:
            1.04 mm) plus half a detector leaf (2.5 mm, the most a 5 mm-leaf centroid lies off
            a surface through its leaf, at an edge or on a curve) = 5.6 mm. From the ~0.9 m
            home view a pixel's sigma is 3.4 mm, but a contact averages a leaf of 4 mm-voxel
            centroids (~3 pixels per voxel there), so its sigma is ~1.6 mm (bound 7.3 mm).
            Measured on the report detector's grasps (5 objects x 10 poses x 2 planners, 77
            grasps): median 0.3 mm, 95th percentile 3 mm, largest 5.4 mm. A contact on a
            surface that is not there is off by centimetres and still fails.
        friction_coefficient: mu of the friction cone; its half-angle is atan(mu)
            (26.6 deg for the default 0.5).
        table_z_m: table top height, world z.
        table_clearance_m: how far above the table every box corner must stay. Default 0: the
            table is known exactly and the boxes already bound the finger meshes, so a corner
            touching the table (z = table_z) is not a collision; only going below it is. (The
            detector keeps its own 2 mm safety margin; this check judges feasibility.)
        gripper: box model of the hand and fingers (default the Panda's).
        pad_seat_tolerance_m: how much further than a pad's first touch a pad ray may go and
            still belong to the contact patch. Default 1 mm: the scans' own noise (YCB meshes
            are Poisson reconstructions of 1-2 mm-noise scans) and a rubber pad's give; a
            patch wider than that is a line or face contact either way.
        pad_grid: pad rays per side (pad_grid x pad_grid over each pad). 7: 2.9 mm apart on the
            Panda's 17.4 x 17.7 mm pads, under the 6 mm surface tolerance.
        pregrasp_distance_m: how far back along the approach the swept volume starts (the lift
            test's pre-grasp distance, and the detector's).
        seat_line: which line between the two pads' patches ``pads_not_seated`` judges:
            ``"best"`` (the default since late 2026-12-24), the line between a hit of one patch
            and a hit of the other that lies nearest inside both cones; ``"centres"`` (the
            default before), the line between the patches' centres. Two contacts squeeze
            along any line through a point of each (the pressure over a patch puts its
            resultant anywhere inside it), so ``"best"`` is the statics; across a wall a few
            millimetres thick the centres' line tilts by tens of degrees when the patches lie
            a few millimetres apart along the pads (a 2 mm cup wall: 2.6 mm tilts it 52 deg),
            where a line straight across from one patch to the other exists
            (``benchmarks/referee_seat.py`` counts the verdicts the two give on a benchmark's
            stops).
    """

    surface_tolerance_m: float = 0.006
    friction_coefficient: float = 0.5
    table_z_m: float = 0.0
    table_clearance_m: float = 0.0
    gripper: GripperSpec = field(default_factory=GripperSpec.panda)
    pad_seat_tolerance_m: float = 0.001
    pad_grid: int = 7
    pregrasp_distance_m: float = 0.10
    seat_line: Literal["centres", "best"] = "best"

    def __post_init__(self) -> None:
        if self.seat_line not in ("centres", "best"):
            raise ConfigError(
                "GeometricCheckConfig.seat_line must be 'centres' or 'best', got"
                f" {self.seat_line!r}"
            )
        require(
            self,
            positive=("surface_tolerance_m", "friction_coefficient", "pad_seat_tolerance_m"),
            nonnegative=("table_clearance_m", "pregrasp_distance_m"),
            finite=("table_z_m",),
            integers=(("pad_grid", 2),),
        )
        if not isinstance(self.gripper, GripperSpec):
            raise ConfigError(
                f"GeometricCheckConfig.gripper must be a GripperSpec, got {self.gripper!r}"
            )

    @property
    def cone_half_angle_deg(self) -> float:
        """Friction cone half-angle atan(mu), [deg]."""
        return math.degrees(math.atan(self.friction_coefficient))


@functools.cache
def _default_config() -> GeometricCheckConfig:
    return GeometricCheckConfig()


class TrueObject:
    """The true object mesh, prepared once per episode for :func:`check_grasp`.

    Holds an Open3D ``RaycastingScene`` (closest points, ray casts), outward unit face normals
    and a dense surface sample for the gripper collision test.

    Non-watertight meshes (the YCB bowl and mug) are handled: surface distances are unsigned;
    collisions are surface points inside a box, not occupancy. Face normals are trusted as
    outward (``normals_oriented``) when the winding is consistent (all five report objects);
    their global sign is that of the signed volume about the bounding-box centre (exact for a
    closed mesh, right for a scan with holes). Otherwise each face normal is oriented per
    contact by the grasp's own outward normal (by the closing line where that is ambiguous),
    and inside/outside falls back to a ray-parity vote, which holes can fool.

    Attributes:
        vertices_world: (V, 3) float64 vertices, world frame, [m].
        faces: (F, 3) int64 vertex indices.
        face_normals_world: (F, 3) unit face normals, outward when ``normals_oriented``
            (zero for zero-area faces).
        surface_points_world: (V + num_samples, 3) the vertices plus area-uniform surface
            samples, world frame, [m]. 25,000 samples on the YCB pitcher (0.13 m^2) are ~2 mm
            apart, so a box entering the object by more than that holds some.
        is_watertight: the mesh is closed (trimesh's test after merging vertices).
        normals_oriented: face normals point out of the material.
    """

    def __init__(
        self, mesh_world: trimesh.Trimesh, *, num_samples: int = 25_000, seed: int = 0
    ) -> None:
        """Build from a world-frame mesh; ``seed`` fixes the surface sample.

        Raises:
            MeshError: no triangles, non-finite or out-of-range indices, or zero area.
            ConfigError: ``num_samples`` < 0 or ``seed`` < 0.
        """
        for name, value in (("num_samples", num_samples), ("seed", seed)):
            if isinstance(value, bool) or not isinstance(value, int | np.integer) or value < 0:
                raise ConfigError(f"TrueObject {name} must be an integer >= 0, got {value!r}")
        V = np.asarray(mesh_world.vertices, dtype=np.float64).reshape(-1, 3)
        F = np.asarray(mesh_world.faces, dtype=np.int64).reshape(-1, 3)
        if len(F) == 0 or not np.all(np.isfinite(V)) or F.min() < 0 or F.max() >= len(V):
            raise MeshError("the true mesh needs triangles with finite, in-range vertices")
        mesh = trimesh.Trimesh(vertices=V, faces=F, process=True)  # merges duplicate vertices
        V = np.array(mesh.vertices, dtype=np.float64)
        F = np.array(mesh.faces, dtype=np.int64)
        tri = V[F]
        cross = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
        area2 = np.linalg.norm(cross, axis=1)
        if not area2.sum() > 0:
            raise MeshError("the true mesh has zero surface area")
        rel = tri - (V.min(axis=0) + V.max(axis=0)) / 2.0
        signed_volume = float(np.einsum("ij,ij->", rel[:, 0], np.cross(rel[:, 1], rel[:, 2])))
        self.is_watertight = bool(mesh.is_watertight)
        self.normals_oriented = bool(mesh.is_winding_consistent) and signed_volume != 0.0
        sign = -1.0 if signed_volume < 0 else 1.0
        normals = sign * cross / np.where(area2 > 0, area2, 1.0)[:, None]
        rng = np.random.default_rng(seed)
        pick = rng.choice(len(F), size=int(num_samples), p=area2 / area2.sum())
        r1, r2 = np.sqrt(rng.random(int(num_samples))), rng.random(int(num_samples))
        bary = np.column_stack([1 - r1, r1 * (1 - r2), r1 * r2])
        samples = np.einsum("ij,ijk->ik", bary, tri[pick])
        used = np.unique(F)
        for arr in (V, F, normals):
            arr.setflags(write=False)
        self.vertices_world: FloatArray = V
        self.faces: npt.NDArray[np.int64] = F
        self.face_normals_world: FloatArray = normals
        self.surface_points_world: FloatArray = np.vstack([V[used], samples])
        self.surface_points_world.setflags(write=False)
        self._points_t = np.ascontiguousarray(self.surface_points_world.T)
        tmesh = o3d.t.geometry.TriangleMesh()
        tmesh.vertex.positions = o3d.core.Tensor(V.astype(np.float32))
        tmesh.triangle.indices = o3d.core.Tensor(F.astype(np.int32))
        self._scene = o3d.t.geometry.RaycastingScene()
        self._scene.add_triangles(tmesh)
        # Open3D builds its BVH on the first query: pay for it here, not in the first check.
        self.cast(V[:1], np.array([[0.0, 0.0, 1.0]]))
        self.closest_points(V[:1])

    def closest_points(self, points_world: npt.ArrayLike) -> tuple[FloatArray, npt.NDArray[Any]]:
        """(N, 3) closest surface points and (N,) their face indices, for (N, 3) points."""
        q = np.asarray(points_world, dtype=np.float32).reshape(-1, 3)
        out = self._scene.compute_closest_points(o3d.core.Tensor(q), nthreads=1)
        ids = out["primitive_ids"].numpy().astype(np.int64)
        return out["points"].numpy().astype(np.float64), ids

    def surface_distance_m(self, points_world: npt.ArrayLike) -> FloatArray:
        """(N,) unsigned distance of (N, 3) world points to the surface, [m]."""
        p = np.asarray(points_world, dtype=np.float64).reshape(-1, 3)
        return np.asarray(np.linalg.norm(p - self.closest_points(p)[0], axis=1))

    def cast(self, origins: FloatArray, dirs: FloatArray) -> tuple[FloatArray, npt.NDArray[Any]]:
        """(N,) hit distances (``inf`` on a miss; in units of |dir|) and (N,) face indices of
        rays from (N, 3) ``origins`` along (N, 3) ``dirs``, world frame."""
        rays = np.hstack([origins, dirs]).astype(np.float32)
        out = self._scene.cast_rays(o3d.core.Tensor(rays), nthreads=1)
        t = out["t_hit"].numpy().astype(np.float64)
        ids = out["primitive_ids"].numpy().astype(np.int64)
        return t, np.where(np.isfinite(t), ids, -1)

    def outward(self, face: int, hint_world: FloatArray, fallback_world: FloatArray) -> FloatArray:
        """Unit outward normal of ``face``: the mesh's own when ``normals_oriented``, else the
        face normal turned towards ``hint_world`` (towards ``fallback_world`` when it is
        within ~6 deg of perpendicular to the hint)."""
        n = self.face_normals_world[face]
        if self.normals_oriented:
            return n
        cos = float(n @ hint_world)
        if abs(cos) < _AMBIGUOUS_COS:
            cos = float(n @ fallback_world)
        return -n if cos < 0 else n

    def inside(self, points_world: FloatArray, dirs: FloatArray) -> npt.NDArray[np.bool_]:
        """(N,) whether (N, 3) world points are inside the material. With oriented normals:
        the first face a ray along (N, 3) ``dirs`` meets faces away from it (exact for a
        closed mesh; a ray leaving through a hole says outside). Otherwise a 3-ray parity vote
        (Open3D occupancy; exact for a closed mesh, a guess with holes)."""
        if not self.normals_oriented:
            q = o3d.core.Tensor(np.asarray(points_world, dtype=np.float32))
            occupied = self._scene.compute_occupancy(q, nthreads=1, nsamples=3).numpy()
            return np.asarray(occupied > 0.5)
        faces = self.cast(points_world, dirs)[1]
        out = np.zeros(len(faces), dtype=bool)
        hit = faces >= 0
        out[hit] = np.einsum("ij,ij->i", self.face_normals_world[faces[hit]], dirs[hit]) > 0
        return out


@dataclass(frozen=True)
class GeometricCheck:
    """Outcome of :func:`check_grasp`; numbers of tests that did not run are None.

    Attributes:
        ok: every test passed.
        reason: ``"ok"`` or the test that failed (see :data:`REASONS`).
        contact_distance_a_m, contact_distance_b_m: contacts' distances to the surface, [m].
        cone_angle_a_deg, cone_angle_b_deg: angle between the true outward normal and the
            direction its finger pushes from (-y at a, +y at b), [deg].
        cone_half_angle_deg: the friction cone's half-angle atan(mu) they were held to, [deg].
        true_width_m: object extent along the closing line through the grasp centre, [m]:
            from each open pad (``opening_m / 2`` from the centre) inward to the first surface,
            or out to where the material ends when a pad starts inside it; where that line
            meets no surface between the pads, the largest such extent along the lines through
            the pads' grid; 0 when none of them meets a surface.
        lowest_box_z_m: lowest palm or finger box corner, world z, [m].
        colliding_points: true surface points inside the palm or finger boxes.
        embedded_boxes: boxes whose centre is inside the object (a box wholly inside holds
            no surface point).
        pad_angle_a_deg, pad_angle_b_deg: angle between the line joining the two pads' contact
            patches and each patch's mean true normal (inward at a, outward at b), [deg]; 180
            when a pad meets nothing.
        seated_width_m: the distance between the pads when both have first touched, [m].
        approach_colliding_points: true surface points inside the boxes swept from the
            pre-grasp pose.
        approach_lowest_z_m: lowest corner of those swept boxes, world z, [m].
    """

    ok: bool
    reason: CheckReason
    contact_distance_a_m: float
    contact_distance_b_m: float
    cone_half_angle_deg: float
    cone_angle_a_deg: float | None = None
    cone_angle_b_deg: float | None = None
    true_width_m: float | None = None
    lowest_box_z_m: float | None = None
    colliding_points: int | None = None
    embedded_boxes: int | None = None
    pad_angle_a_deg: float | None = None
    pad_angle_b_deg: float | None = None
    seated_width_m: float | None = None
    approach_colliding_points: int | None = None
    approach_lowest_z_m: float | None = None

    def __post_init__(self) -> None:
        if self.reason not in REASONS:
            raise ConfigError(f"unknown check reason {self.reason!r}; valid: {', '.join(REASONS)}")
        if self.ok != (self.reason == "ok"):
            raise ConfigError(f"GeometricCheck.ok={self.ok} contradicts reason {self.reason!r}")

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready dict (bool, str, float, int or None values)."""
        return asdict(self)

    @classmethod
    def from_dict(cls, data: dict[str, Any]) -> GeometricCheck:
        """Inverse of :meth:`to_dict`."""
        try:
            return cls(**data)
        except TypeError as exc:
            raise ConfigError(f"not a geometric check record: {exc}") from None


def check_grasp(
    grasp: Grasp, truth: TrueObject, *, config: GeometricCheckConfig | None = None
) -> GeometricCheck:
    """Check ``grasp`` against the true mesh: the four tests of the module doc, in order.

    Args:
        grasp: contacts, normals (world frame, [m]), ``T_world_grasp`` and ``opening_m``.
            Contact a is on the -y side of the grasp frame, b on the +y side.
        truth: the true object, world frame.
        config: tolerances and the gripper; default :class:`GeometricCheckConfig()`.

    Returns:
        The first failed test (or ``"ok"``) with the numbers measured up to it. Bad grasps
        give a failed check, never an exception.
    """
    cfg = config if config is not None else _default_config()
    grip, tol, limit = cfg.gripper, cfg.surface_tolerance_m, cfg.cone_half_angle_deg
    contacts = np.vstack([grasp.contact_a_world, grasp.contact_b_world])
    closest, faces = truth.closest_points(contacts)
    dist = np.linalg.norm(contacts - closest, axis=1)
    rec: dict[str, Any] = {
        "contact_distance_a_m": float(dist[0]),
        "contact_distance_b_m": float(dist[1]),
        "cone_half_angle_deg": limit,
    }

    def done(reason: CheckReason) -> GeometricCheck:
        return GeometricCheck(ok=reason == "ok", reason=reason, **rec)

    if not dist.max() <= tol:
        return done("contact_off_surface")

    # 2. Friction cones. Finger a pushes along +y, so a's outward normal should be near -y.
    T = grasp.T_world_grasp
    R, center = T[:3, :3], T[:3, 3]
    y = R[:, 1]
    push = np.vstack([y, -y])  # direction each finger pushes, at a and at b
    hints = np.vstack([grasp.normal_a_world, grasp.normal_b_world])
    normals = [truth.outward(int(f), h, -p) for f, h, p in zip(faces, hints, push, strict=True)]
    angles = np.array([_angle_deg(normals[k], -push[k]) for k in (0, 1)])
    for side in (0, 1):
        # The surface at the pad's scale: a scanned mesh's single faces scatter (bumps of a
        # millimetre), a pad presses on the mean of what it covers.
        mean = _pad_scale_normal(truth, contacts[side], push[side], R[:, 0], R[:, 2], cfg)
        if mean is not None:
            angles[side] = _angle_deg(mean, -push[side])
    if angles.max() > limit:
        # The closest face may be the wrong one (the far face of a thin wall, the next face at
        # an edge); the face the finger meets when moving along y near the contact also counts.
        t, hit_faces = truth.cast(contacts - tol * push, push)
        for k in np.flatnonzero((angles > limit) & (t <= 2.0 * tol)):
            n = truth.outward(int(hit_faces[k]), hints[k], -push[k])
            angles[k] = min(angles[k], _angle_deg(n, -push[k]))
    rec["cone_angle_a_deg"], rec["cone_angle_b_deg"] = float(angles[0]), float(angles[1])
    if not angles.max() <= limit:
        return done("outside_friction_cone")

    # 3. True width along the closing line through the grasp centre; where that line meets
    # nothing between the pads, along the lines through every point of the pads' grid (the
    # pads' upper part alone may squeeze a thin object lying flat; a pad that meets nothing
    # at all misses).
    width = _true_width(truth, center[None], y, grasp.opening_m)
    if width is None:
        right, _ = grip.pad_grid_grasp(grasp.opening_m, cfg.pad_grid)
        pad_lines = right * np.array([1.0, 0.0, 1.0]) @ R.T + center  # their points at y = 0
        width = _true_width(truth, pad_lines, y, grasp.opening_m)
    rec["true_width_m"] = 0.0 if width is None else width
    if width is None:
        return done("misses_object")
    if (
        rec["true_width_m"] > min(grip.max_opening_m, grasp.opening_m) + _WIDTH_SLACK_M
        or grasp.opening_m > grip.max_opening_m + _WIDTH_SLACK_M
    ):
        return done("too_wide")

    # 4. Collisions of the palm and finger boxes, table first (as gripper_collides).
    centers, halves = grip.boxes_grasp(grasp.opening_m)
    corners = box_corners(centers, halves)
    rec["lowest_box_z_m"] = float((corners @ R[2] + T[2, 3]).min())
    if rec["lowest_box_z_m"] < cfg.table_z_m + cfg.table_clearance_m:
        return done("collides_with_table")
    q = R.T @ (truth._points_t - center[:, None])  # (3, N) grasp frame; rows are fast
    count = 0
    for c, h in zip(centers, halves, strict=True):
        held = np.abs(q[1] - c[1]) <= h[1]
        held &= np.abs(q[0] - c[0]) <= h[0]
        held &= np.abs(q[2] - c[2]) <= h[2]
        count += int(np.count_nonzero(held))
    rec["colliding_points"] = count
    back = np.repeat(-R[:, 2][None], len(centers), axis=0)  # back along the approach
    rec["embedded_boxes"] = int(np.count_nonzero(truth.inside(centers @ R.T + center, back)))
    if count or rec["embedded_boxes"]:
        return done("collides_with_object")

    # 5. The pads seat: each pad closes along its push direction over its whole face.
    patches = _pad_patches(grasp, truth, cfg)
    if patches is None:
        rec["pad_angle_a_deg"] = rec["pad_angle_b_deg"] = 180.0
        return done("pads_not_seated")
    (c_a, n_a, t_a, hits_a), (c_b, n_b, t_b, hits_b) = patches
    if cfg.seat_line == "best":
        rec["pad_angle_a_deg"], rec["pad_angle_b_deg"] = _best_seat_angles_deg(
            hits_a, n_a, hits_b, n_b
        )
    else:
        line = c_b - c_a
        rec["pad_angle_a_deg"] = _angle_deg(-n_a, line)
        rec["pad_angle_b_deg"] = _angle_deg(n_b, line)
    rec["seated_width_m"] = float(grasp.opening_m - t_a - t_b)
    if not max(rec["pad_angle_a_deg"], rec["pad_angle_b_deg"]) <= limit:
        return done("pads_not_seated")

    # 6. The approach: every box swept back to the pre-grasp pose (along grasp -z).
    d = cfg.pregrasp_distance_m
    swept_centers, swept_halves = centers.copy(), halves.copy()
    swept_centers[:, 2] -= d / 2.0
    swept_halves[:, 2] += d / 2.0
    corners = box_corners(swept_centers, swept_halves)
    rec["approach_lowest_z_m"] = float((corners @ R[2] + T[2, 3]).min())
    hit = np.zeros(q.shape[1], dtype=bool)
    for c, h in zip(swept_centers, swept_halves, strict=True):
        hit |= np.all(np.abs(q - c[:, None]) <= h[:, None], axis=0)
    rec["approach_colliding_points"] = int(np.count_nonzero(hit))
    if rec["approach_colliding_points"] or rec["approach_lowest_z_m"] < cfg.table_z_m:
        return done("approach_collides")
    return done("ok")


def _true_width(
    truth: TrueObject, line_points: FloatArray, y: FloatArray, opening_m: float
) -> float | None:
    """The object's largest extent between the open pads along the closing axis ``y`` through
    any of the (K, 3) ``line_points``, [m], or None when no such line meets the surface there.

    Along each line: from where each pad starts (``opening_m / 2`` from the point) inward to
    the first surface; through to the material's far end when a pad starts inside it (material
    behind the pads is the collision test's business)."""
    half = opening_m / 2.0
    k = len(line_points)
    push = np.vstack([np.repeat(y[None], k, axis=0), np.repeat(-y[None], k, axis=0)])
    origins = np.vstack([line_points - half * y, line_points + half * y])  # pad a's, then b's
    t = truth.cast(origins, push)[0]
    inside = truth.inside(origins, push)
    t_out = np.zeros(2 * k)
    if inside.any():
        t_out[inside] = truth.cast(origins[inside], -push[inside])[0]
    t_out[~np.isfinite(t_out)] = 0.0
    sign = np.repeat([-1.0, 1.0], k)
    met = (inside | (t <= 2.0 * half)).reshape(2, k)  # row 0: pad a's rays, row 1: pad b's
    ends = np.where(inside, sign * (half + t_out), sign * (half - t)).reshape(2, k)
    lines = met.any(axis=0)
    if not lines.any():
        return None
    far = np.where(met, ends, -np.inf).max(axis=0)
    near = np.where(met, ends, np.inf).min(axis=0)
    return float((far - near)[lines].max())


def _pad_scale_normal(
    truth: TrueObject,
    contact: FloatArray,
    push: FloatArray,
    x: FloatArray,
    z: FloatArray,
    cfg: GeometricCheckConfig,
) -> FloatArray | None:
    """The mean true outward normal of the surface a pad faces about ``contact``: rays along
    ``push`` through a pad-sized grid (axes ``x``, ``z``) centred on the contact, started one
    surface tolerance behind it, hitting within two tolerances; None when none hits."""
    tol, grip, n = cfg.surface_tolerance_m, cfg.gripper, cfg.pad_grid
    gx, gz = np.meshgrid(
        np.linspace(-grip.pad_width_m / 2.0, grip.pad_width_m / 2.0, n),
        np.linspace(-grip.pad_length_m / 2.0, grip.pad_length_m / 2.0, n),
    )
    origins = contact - tol * push + gx.reshape(-1, 1) * x + gz.reshape(-1, 1) * z
    t, faces = truth.cast(origins, np.repeat(push[None], len(origins), axis=0))
    return _mean_outward(truth, faces[t <= 2.0 * tol], push)


def _mean_outward(
    truth: TrueObject, faces: npt.NDArray[Any], push: FloatArray
) -> FloatArray | None:
    """The unit mean of the faces' outward normals (turned against ``push``, towards the
    finger), or None for no faces or a mean of zero length."""
    if not len(faces):
        return None
    mean = np.mean([truth.outward(int(f), -push, -push) for f in faces], axis=0)
    norm = float(np.linalg.norm(mean))
    return mean / norm if norm > 1e-9 else None


def _pad_patches(
    grasp: Grasp, truth: TrueObject, cfg: GeometricCheckConfig
) -> tuple[tuple[FloatArray, FloatArray, float, FloatArray], ...] | None:
    """Per pad (a: the right pad at -y pushing +y; b: the left pad pushing -y): the centre of the
    patch it first meets, the patch's mean true outward normal (unit), how far the pad moved
    to meet it [m] and the patch's (K, 3) hits; None when a pad meets nothing before the middle
    of the gripper."""
    T = grasp.T_world_grasp
    R, center = T[:3, :3], T[:3, 3]
    n = cfg.pad_grid
    left, right = cfg.gripper.pad_grid_grasp(grasp.opening_m, n)
    i, j = np.divmod(np.arange(n * n), n)  # pad_grid_grasp's order: x index, z index
    edge = (i == 0) | (i == n - 1) | (j == 0) | (j == n - 1)
    out = []
    for pads, sign in ((right, 1.0), (left, -1.0)):
        push = sign * R[:, 1]
        origins = pads @ R.T + center
        dirs = np.repeat(push[None], len(origins), axis=0)
        t, faces = truth.cast(origins, dirs)
        met = t <= grasp.opening_m / 2.0 + _WIDTH_SLACK_M
        if not met.any():
            return None
        first = float(t[met].min())
        patch = met & (t <= first + cfg.pad_seat_tolerance_m)
        if (patch & ~edge).any():
            # The pad meets the object inside its face: there the surface is tangent to the
            # pad, or an edge or corner of the object presses into it; either way the contact
            # normal is the pad's own (an edge's normal fan holds it).
            unit = -push
        else:
            # Only the pad's rim touches: it rests on a slope, whose normal is the surface's.
            mean = _mean_outward(truth, faces[patch], push)
            unit = -push if mean is None else mean
        hits = origins[patch] + t[patch, None] * push
        out.append((hits.mean(axis=0), unit, first, hits))
    return tuple(out)


def _best_seat_angles_deg(
    hits_a: FloatArray, n_a: FloatArray, hits_b: FloatArray, n_b: FloatArray
) -> tuple[float, float]:
    """The two pads' angles (as ``pad_angle_a_deg``, ``pad_angle_b_deg``) of the line between a
    hit of patch a and one of patch b whose larger angle is the smallest
    (``GeometricCheckConfig.seat_line = "best"``)."""
    unit = patch_lines(hits_a, hits_b)
    if not len(unit):
        return 180.0, 180.0
    unit_a, unit_b = -n_a / np.linalg.norm(n_a), n_b / np.linalg.norm(n_b)
    angle_a = np.degrees(np.arccos(np.clip(unit @ unit_a, -1.0, 1.0)))
    angle_b = np.degrees(np.arccos(np.clip(unit @ unit_b, -1.0, 1.0)))
    k = int(np.argmin(np.maximum(angle_a, angle_b)))
    return float(angle_a[k]), float(angle_b[k])


def _angle_deg(u: FloatArray, v: FloatArray) -> float:
    """Angle between two vectors, [deg]; 180 when one of them is zero (a degenerate face)."""
    nu, nv = float(np.linalg.norm(u)), float(np.linalg.norm(v))
    if nu < 1e-12 or nv < 1e-12:
        return 180.0
    return math.degrees(math.acos(max(-1.0, min(1.0, float(u @ v) / (nu * nv)))))
