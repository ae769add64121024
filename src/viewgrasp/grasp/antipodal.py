"""A friction-cone antipodal grasp detector with smoothed normals and contact-patch support.

Beyond the report's 300 deg rule (:class:`~viewgrasp.grasping.ReportDetector`), which scores two
single points by their normals, this detector asks what a parallel-jaw gripper with flat pads
needs to lift the object:

1. **Smoothed normals.** The fused per-view normals are re-estimated by PCA over a neighbourhood
   (``smooth_radius_m``, 1.5 cm) larger than the sensor noise, among neighbours whose normal is
   within ``smooth_max_angle_deg`` of the point's own (so the two faces of a thin wall, and the
   faces meeting at a box edge, are not blended), and kept facing the camera that saw the point.
   With ``fine_smooth_radius_m``, pairs narrower than twice that radius are also sought with
   normals smoothed over the smaller radius (an option; docs/experiments.md, "Two scales of
   normals").
2. **Friction cone.** Both contact normals lie within ``atan(mu)`` of the closing line, facing
   away from each other along it (Coulomb friction, ``mu = 0.5``: 26.6 deg).
3. **Contact-patch support.** Each finger pad is a disc of radius ``pad_radius_m`` perpendicular
   to the closing line, centred on the contact. The cloud points facing that finger, inside the
   disc and within ``pad_depth_m`` of the contact along the closing line, form the patch. A patch
   must cover at least ``min_pad_coverage`` of the pad (share of the pad's cells holding a point;
   cells are ``pad_cell_spacings`` times the cloud's point spacing, at least ``pad_cell_m``),
   hold at least ``min_patch_in_cone`` of its points' normals inside the friction cone, have its
   mean normal inside the cone and a depth spread (standard deviation along the closing line) of
   at most ``max_patch_depth_std_m``. Each contact is then moved along the closing line
   to its patch's mean depth, which averages the position noise out of the width.
4. **Quality** in [0, 1], a weighted mean of five terms in [0, 1] (see
   :class:`AntipodalDetectorConfig` for the weights)::

       cone     = 1 - max(theta_a, theta_b) / atan(mu)     theta: patch mean normal vs closing line
       coverage = min(coverage_a, coverage_b)               share of pad cells holding a point
       flatness = 1 - max(std_a, std_b) / max_patch_depth_std_m
       width    = clip((max_opening - width_margin - width) / width_score_span_m, 0, 1)
       centre   = 1 / (1 + (r / centre_scale_m) ** 2)       r: cloud centroid to closing line

   The cloud centroid stands in for the centre of mass: a closing line far from it leaves a
   gravity torque about the closing axis that the pads' friction must hold. Grasps are returned
   by quality, best first, and ``Grasp.quality_deg`` holds this quality (a number in [0, 1], not
   an angle; the field keeps its name for the report detector's sake).
5. **Collision-free pose**: the report detector's search, by composition (its ``approaches`` and
   first-clear-pose search on the same voxel grid), so every returned pose passes
   :func:`~viewgrasp.gripper.gripper_collides`; with a map, also the swept volume
   (``check_in_map``), and the pads' seat on the seen points (``check_seat``).

Candidate pairs come from the report detector's ray march along each voxel centroid's inward
(smoothed) normal, never from all pairs; pairs closer than a leaf (a thin wall such as a bowl's
rim) take their closing line from the normals, as there (only with ``min_width_m`` below a leaf:
the default's 1 cm leaves thin walls out). Only the best pair per midpoint cell and
closing-axis bin, at most ``max_patch_candidates`` of them, ranked by the quality they would have
with perfect patches, gets its patches measured, so the cost grows with the cloud's surface, not
with its square. On one core of these machines: ~10 ms for a 6k-point fused box, 17-25 ms for
5-6k-point fused pitcher clouds of an episode, where the collision search costs as much as in
the report detector.

Limits: pairs are proposed along one contact's normal, so a pair whose only antipodal closing
line is a bisector between two tilted faces (each up to atan(mu) off it) is not proposed; with
flat pads such a wedge is held on a pad edge only. A patch is judged on the points seen so far:
an unseen far side shows no patch and gives no grasp, which is the point of the patch test.
"""

from __future__ import annotations

import functools
import math
from collections.abc import Callable
from dataclasses import dataclass, field, fields
from typing import Any, Literal

import numpy as np
import numpy.typing as npt

from .._errors import ConfigError
from .._validate import is_number, require
from ..perception.fusion import FusedCloud, voxel_keys
from ..perception.volume import UNKNOWN, VoxelGrid
from .base import MIN_POINTS, TABLE_ONLY_FACTOR, Grasp, downsample_cloud
from .flat import FlatPairsConfig, flat_pairs
from .gripper import GripperSpec, patch_lines
from .load import LoadConfig, LoadEstimate, estimate_load, load_ok
from .report import ReportDetector, ReportDetectorConfig
from .surface import pad_patches, smooth_normals
from .swept_volume import SweptVolume, SweptVolumeConfig, check_in_map, unknown_in_swept

__all__ = [
    "AntipodalCandidates",
    "AntipodalDetector",
    "AntipodalDetectorConfig",
    "smooth_normals",
]

FloatArray = npt.NDArray[np.float64]
IndexArray = npt.NDArray[np.intp]

#: Pad rays per side of the referee's seat check (``truth.geometric``'s ``pad_grid``): where
#: ``seat_reference="referee"`` tells a patch inside the pad from one on its rim.
_REFEREE_PAD_GRID = 7
#: ... and how far beyond a pad's first touch its patch reaches there (``pad_seat_tolerance_m``).
_REFEREE_SEAT_TOLERANCE_M = 0.001
#: How many millimetres further than the fingertips need from straight above a flat pair's
#: hand is held back at most (``_flat_grasps``).
_FLAT_EXTRA_BACK_MM = 8
_WEIGHT_NAMES = ("weight_cone", "weight_coverage", "weight_flatness", "weight_width")
_WEIGHTS = (*_WEIGHT_NAMES, "weight_centre")


@dataclass(frozen=True)
class AntipodalDetectorConfig:
    """Settings of :class:`AntipodalDetector`; lengths in [m], angles in [deg].

    Attributes:
        friction_coef: the friction coefficient mu the detector assumes; cone half-angle
            atan(mu) (26.6 deg at the default 0.5, the referee's and the lift test's). A
            smaller mu leaves room for the smoothed normals' error (``benchmarks/
            normal_error.py`` measures it against the true meshes): on the 73 YCB objects the
            report does not name (fixed path, the arm, seed 0; ``benchmarks/detectors.py
            --detectors antipodal,antipodal-mu0.35``, before the seat check) mu 0.35 stopped
            right slightly more often but found fewer holding grasps, so the default stays 0.5.
        leaf_m: voxel edge of the grasp cloud (pair search, smoothing, collision screening).
        smooth_radius_m: neighbourhood radius of the smoothed normals (larger than the noise).
        fine_smooth_radius_m: pairs narrower than twice ``smooth_radius_m`` are also sought
            with the normals smoothed over this smaller radius (None: not sought). Across an
            object narrower than twice the radius, a contact's neighbourhood reaches around
            its edges: the sides of a marker or a spoon's handle lying on the table blend into
            their tops, and their smoothed normals tilt out of the cone of a pair across them
            (docs/experiments.md, "Two scales of normals"). ``uncertain_space`` (the
            ``grasp_driven`` planner's) still looks at the pairs of ``smooth_radius_m`` only.
        smooth_max_angle_deg: neighbours whose fused normal is further than this from the
            point's own are left out of its neighbourhood (other faces, the far side of a wall).
        pad_radius_m: radius of the disc standing for a finger pad (~2 cm x 2 cm pad).
        pad_depth_m: patch points lie within this of the contact along the closing line.
        pad_cell_m: smallest edge of the cells the pad is divided into to measure coverage.
        pad_cell_spacings: the cells are at least this many point spacings wide, so a fully seen
            face leaves no cell empty; the spacing is estimated as ``leaf_m / sqrt(mean points
            per leaf voxel)`` (~4 mm for the 4 mm fused clouds of an episode).
        min_pad_coverage: least share of pad cells holding a patch point, in [0, 1]. A contact
            on a rim or next to an edge covers about half the disc.
        min_patch_in_cone: least share of a patch's points whose normal is in the cone, [0, 1].
            Defaults (0.5, 0.8): on the report's grid (5 objects x 10 poses x 2 planners, one
            run of the physics lift test as it stood) they found 46 grasps of which 27 lifted,
            against 60 / 25 with (0.35, 0.6), 62 / 24 with (0.25, 0.5) and 68 / 23 for the
            report's rule; re-check once the lift test is settled.
        max_patch_depth_std_m: largest depth spread (std along the closing line) of a patch.
        min_width_m: contacts closer than this along the closing line are not a grasp. Below
            two leaves (1 cm) the two faces of a wall (a cup's rim, a lid's edge, a hammer's
            claw) fall in the same or neighbouring voxels of the grasp cloud: the closing line
            comes from their estimated normals and the pads' seat is not measured. On the 73
            YCB objects the report does not name (fixed path, the arm, seed 0, before this
            limit) such grasps held in 15 of 67 stops (22 %), those 2 cm or wider in 357 of 396
            (90 %); with the limit the episodes hold as often (379 of 730, a wider grasp later
            on the same path) and stop right in 88 % of stops against 80 %
            (``benchmarks/detectors.py --detectors antipodal-minw0-noload,antipodal-noload``).
            0 lets thin walls be pinched (the report's bowl rims).
        width_margin_m: contacts must be at most ``max_opening - width_margin_m`` apart.
        width_score_span_m: the width term rises from 0 at the widest allowed grasp to 1 at this
            much narrower.
        centre_scale_m: distance from the cloud centroid to the closing line at which the
            centre term is 1/2.
        weight_cone, weight_coverage, weight_flatness, weight_width, weight_centre: weights of
            the quality terms (>= 0, not all 0); the quality divides by their sum.
        finger_clearance_m: free space on each side of the object when closing:
            opening = min(width + 2 * clearance, max opening).
        candidate_cell_m: only the best pair per cell of this edge (of the contacts' midpoint)
            and per closing-axis direction bin gets its patches measured.
        max_patch_candidates: at most this many pairs get their patches measured.
        max_candidates: at most this many pairs are checked against the cloud for collisions
            (pairs that only fail on the table are not counted).
        max_grasps: stop once this many collision-free grasps are found.
        num_approaches: approach directions tried per pair, evenly about the closing axis.
        table_z_m: table top height, world z.
        table_clearance_m: gripper boxes must stay this far above the table.
        thin_max_view_angle_deg: a pair closer than a leaf (a thin wall) needs each face seen
            within this angle of its normal (as for the report detector).
        use_map: ask the map for the swept volume (``swept``).
        check_seat: also ask the seen points whether the flat pads seat as the referee's
            ``pads_not_seated`` test will (``antipodal-noseat`` in ``benchmarks/detectors.py``
            turns it off: on the 73 unnamed YCB objects it held in 8 fewer episodes and was
            right less often). In the pose's grasp frame, the seen points over each
            pad (its 17 x 18 mm face, between the middle and the open pad) must not lie more than
            ``seat_margin_m`` (3 sigma of the depth noise plus 1 mm) ahead of the contact, and
            the line between the two patches they form (within ``seat_patch_m`` of each pad's
            first touch) must lie inside the cone about ``seat_reference``.
        seat_reference: what the line between the pads' first touches is judged against:
            ``"axis"``, the closing axis (the ``antipodal`` detector); ``"normals"``, each
            patch's mean seen normal, as the referee judges it against the true surface's
            normal (``antipodal2``). A pair whose contacts sit on faces tilted the same way
            (flat pads closing 20 deg up a box's sides near its top edge) passes the first and
            fails the second, as it fails the referee's ``pads_not_seated``. Where the referee
            takes the pad's own normal (a face met inside the pad), it can be less strict than
            the seen normals, which this check always takes; ``"referee"`` mirrors the
            referee's rule on the seen points: the closing axis where the patch reaches inside
            the pad's face (off the outer ring of the referee's 7 x 7 pad grid), the patch's
            mean seen normal where it touches the rim only.
        seat_line: the line between the pads' two patches the seat judges: between their
            centres (``"centres"``, the default, which the default detector keeps) or between a
            seen point of each nearest inside both cones (``"best"``, as the referee's default
            ``GeometricCheckConfig.seat_line``: across a thin wall the centres' line tilts with
            any offset of the patches along the pads).
        thin_last: pairs narrower than ``min_width_m`` are not left out but tried after every
            wider pair of the view (a thin wall pinched only where nothing wider clears).
        thin_last_before_cap: with ``thin_last``, the narrower pairs also come after every
            wider one when the ``max_patch_candidates`` pairs to measure are chosen, not only
            after measuring (the walls of a hollow brick or a clamp's frame, a few mm thick,
            otherwise fill the slots before any wider pair across the object).
        check_load: also ask whether the pads can carry the object (``grasp/load.py``): its
            mass and centre of mass estimated from the seen points' hull down to the table, a
            pair is kept when the gravity torque about its closing axis, carried at the shake's
            acceleration, is within the pads' torsional friction (``load``). On the same 730
            episodes it removed 26 stops (13 that verified and slipped) and the episodes held as
            often (379); with the width limit, precision 91 % (``antipodal-noload``
            against the default in ``benchmarks/detectors.py``).
        load: the grip's capacity and the density prior of the load check.
        tip_offsets_m: when every approach of a pair reaches below the table with the
            contacts on the grasp target, the hand is held back by each of these in turn, [m]
            (the contacts nearer the fingertips, which end 7.2 mm beyond the target on the
            Panda): an object lying flat and a few millimetres thick is held only by the tips of
            the pads (the search on the true mesh, ``truth/grasp_search.py``, found 98 such
            poses). Empty: not tried.
        flat: where no pair of the cloud gives a grasp, pairs across the footprint of an object
            lying flat (``grasp/flat.py``: its walls implied by the outline of what is seen from
            above), with the hand held back as far as the fingertips need; None: not tried.
        flat_last_resort: the flat pairs only as a last resort (``last_resort``: when the
            exploration would end without a grasp), not at every view without a pair.
        flat_max_edge_tilt_deg: a flat pair is kept only when the seen top near each of its
            walls is level: the fused normals of the band's upper points 3-10 mm inside the
            contact tilt from vertical by at most this on average (a bevelled or rounded edge,
            where a pad's first touch is a slope, tilts them); None: not asked.
    """

    friction_coef: float = 0.5
    leaf_m: float = 0.005
    smooth_radius_m: float = 0.015
    fine_smooth_radius_m: float | None = None
    smooth_max_angle_deg: float = 60.0
    pad_radius_m: float = 0.01
    pad_depth_m: float = 0.004
    pad_cell_m: float = 0.0025
    pad_cell_spacings: float = 1.5
    min_pad_coverage: float = 0.5
    min_patch_in_cone: float = 0.8
    max_patch_depth_std_m: float = 0.003
    min_width_m: float = 0.01
    width_margin_m: float = 0.002
    width_score_span_m: float = 0.02
    centre_scale_m: float = 0.05
    weight_cone: float = 0.3
    weight_coverage: float = 0.25
    weight_flatness: float = 0.15
    weight_width: float = 0.1
    weight_centre: float = 0.2
    finger_clearance_m: float = 0.01
    candidate_cell_m: float = 0.01
    max_patch_candidates: int = 64
    max_candidates: int = 50
    max_grasps: int = 5
    num_approaches: int = 16
    table_z_m: float = 0.0
    table_clearance_m: float = 0.002
    thin_max_view_angle_deg: float = 70.0
    use_map: bool = True
    swept: SweptVolumeConfig = field(default_factory=SweptVolumeConfig)
    check_seat: bool = True
    seat_margin_m: float = 0.003
    seat_patch_m: float = 0.002
    seat_reference: Literal["axis", "normals", "referee"] = "axis"
    seat_line: Literal["centres", "best"] = "centres"
    thin_last: bool = False
    thin_last_before_cap: bool = False
    check_load: bool = True
    load: LoadConfig = field(default_factory=LoadConfig)
    tip_offsets_m: tuple[float, ...] = ()
    flat: FlatPairsConfig | None = None
    flat_last_resort: bool = False
    flat_max_edge_tilt_deg: float | None = None

    def __post_init__(self) -> None:
        require(
            self,
            positive=(
                *("friction_coef", "leaf_m", "smooth_radius_m", "pad_radius_m", "pad_depth_m"),
                *("pad_cell_m", "pad_cell_spacings", "max_patch_depth_std_m"),
                *("width_score_span_m",),
                *("centre_scale_m", "candidate_cell_m"),
            ),
            nonnegative=(
                *("min_width_m", "width_margin_m", "finger_clearance_m", "table_clearance_m"),
                *_WEIGHTS,
            ),
            finite=("table_z_m", "seat_margin_m", "seat_patch_m"),
            integers=(
                *(("max_patch_candidates", 1), ("max_candidates", 1)),
                *(("max_grasps", 1), ("num_approaches", 1)),
            ),
        )
        offsets = tuple(self.tip_offsets_m)
        if not all(is_number(v) and 0 < v < 0.02 for v in offsets):
            raise ConfigError(
                "AntipodalDetectorConfig.tip_offsets_m needs offsets in (0, 0.02) m, got"
                f" {self.tip_offsets_m!r}"
            )
        object.__setattr__(self, "tip_offsets_m", tuple(float(v) for v in offsets))
        tilt = self.flat_max_edge_tilt_deg
        if tilt is not None and not (is_number(tilt) and 0 < tilt <= 90):
            raise ConfigError(
                "AntipodalDetectorConfig.flat_max_edge_tilt_deg must be None or a number in"
                f" (0, 90] deg, got {tilt!r}"
            )
        fine = self.fine_smooth_radius_m
        if fine is not None and not (is_number(fine) and 0 < fine < self.smooth_radius_m):
            raise ConfigError(
                "AntipodalDetectorConfig.fine_smooth_radius_m must be None or a number in"
                f" (0, smooth_radius_m = {self.smooth_radius_m!r}), got {fine!r}"
            )
        if self.seat_line not in ("centres", "best"):
            raise ConfigError(
                "AntipodalDetectorConfig.seat_line must be 'centres' or 'best', got"
                f" {self.seat_line!r}"
            )
        if self.seat_reference not in ("axis", "normals", "referee"):
            raise ConfigError(
                "AntipodalDetectorConfig.seat_reference must be 'axis', 'normals' or 'referee',"
                f" got {self.seat_reference!r}"
            )
        for name in ("min_pad_coverage", "min_patch_in_cone"):
            value = getattr(self, name)
            if not (is_number(value) and 0 <= value <= 1):
                raise ConfigError(
                    f"AntipodalDetectorConfig.{name} must be in [0, 1], got {value!r}"
                )
        for name, low, high in (
            ("smooth_max_angle_deg", 0.0, 180.0),
            ("thin_max_view_angle_deg", 0.0, 90.0),
        ):
            value = getattr(self, name)
            if not (is_number(value) and low < value <= high):
                raise ConfigError(
                    f"AntipodalDetectorConfig.{name} must be in ({low:g}, {high:g}], got {value!r}"
                )
        if sum(getattr(self, w) for w in _WEIGHTS) <= 0:
            raise ConfigError(
                f"AntipodalDetectorConfig weights ({', '.join(_WEIGHTS)}) must not all be 0"
            )

    @property
    def pair_min_width_m(self) -> float:
        """The narrowest pair the search keeps: ``min_width_m``, or 0 with ``thin_last`` (the
        narrower pairs are then ordered last, not left out), [m]."""
        return 0.0 if self.thin_last else self.min_width_m

    @property
    def cone_half_angle_deg(self) -> float:
        """Half-angle of the friction cone, atan(mu), [deg]."""
        return math.degrees(math.atan(self.friction_coef))


@dataclass(frozen=True, eq=False)
class AntipodalCandidates:
    """Pairs that pass the cone and patch tests, before the collision search, best first.

    All arrays have K rows; contacts are moved to their patch's mean depth.

    Attributes:
        contact_a_world, contact_b_world: (K, 3) contacts, world frame, [m]; b - a is the
            closing line (``closing_world``).
        normal_a_world, normal_b_world: (K, 3) outward unit mean normals of the patches.
        closing_world: (K, 3) unit closing direction from a to b.
        width_m: (K,) distance between the contacts along the closing line, [m].
        cone_angle_deg: (K, 2) angle of each patch's mean normal from the closing line, [deg].
        coverage: (K, 2) share of each pad's cells holding a patch point.
        in_cone: (K, 2) share of each patch's points whose normal is inside the cone.
        depth_std_m: (K, 2) depth spread of each patch along the closing line, [m].
        patch_points: (K, 2) number of cloud points in each patch.
        centre_offset_m: (K,) distance from the cloud centroid to the closing line, [m].
        terms: (K, 5) quality terms cone, coverage, flatness, width, centre, each in [0, 1].
        quality: (K,) weighted mean of the terms, in [0, 1], descending.
    """

    contact_a_world: FloatArray
    contact_b_world: FloatArray
    normal_a_world: FloatArray
    normal_b_world: FloatArray
    closing_world: FloatArray
    width_m: FloatArray
    cone_angle_deg: FloatArray
    coverage: FloatArray
    in_cone: FloatArray
    depth_std_m: FloatArray
    patch_points: npt.NDArray[np.int64]
    centre_offset_m: FloatArray
    terms: FloatArray
    quality: FloatArray

    def __len__(self) -> int:
        return len(self.quality)


@dataclass(frozen=True)
class _Prepared:
    points: FloatArray  # (N, 3) finite fused points
    viewpoints: FloatArray  # (N, 3)
    down: FloatArray  # (M, 3) voxel centroids
    down_viewpoints: FloatArray  # (M, 3)
    smooth: FloatArray  # (M, 3) smoothed normals of the centroids
    voxel_of: IndexArray  # (N,) centroid of each point
    spacing_m: float  # typical distance between neighbouring fused points
    load: LoadEstimate | None  # the object's estimated mass and centre (``check_load``)
    #: The same cloud with the normals smoothed over ``fine_smooth_radius_m`` (or None).
    fine: _Prepared | None = field(default=None, repr=False, compare=False)
    #: (N, 3) the fused normals of ``points`` (the flat pairs' edge test).
    normals: FloatArray | None = field(default=None, repr=False, compare=False)
    #: ``_pairs`` of this cloud, once computed (``detect`` and ``uncertain_space`` share it).
    pairs: list[tuple[IndexArray, IndexArray, FloatArray]] = field(
        default_factory=list, repr=False, compare=False
    )


def _empty_candidates() -> AntipodalCandidates:
    z3, z1, z2 = np.zeros((0, 3)), np.zeros(0), np.zeros((0, 2))
    return AntipodalCandidates(
        *(z3, z3, z3, z3, z3, z1, z2, z2, z2, z2),
        np.zeros((0, 2), dtype=np.int64),
        z1,
        np.zeros((0, 5)),
        z1,
    )


@dataclass(frozen=True)
class AntipodalDetector:
    """Antipodal grasps under a friction cone, supported by finger-pad patches (module doc).

    ``detect`` returns collision-free grasps by quality, best first; ``Grasp.quality_deg``
    holds the quality in [0, 1] (not an angle) and the normals are the patches' mean normals.
    ``candidates`` gives every pair that passes the cone and patch tests with its measures.
    """

    config: AntipodalDetectorConfig = field(default_factory=AntipodalDetectorConfig)
    gripper: GripperSpec = field(default_factory=GripperSpec)
    name: str = "antipodal"
    _report: ReportDetector = field(init=False, repr=False, compare=False)
    #: The last cloud ``_prepare`` saw and what it made of it: the explorer asks ``detect``
    #: and then ``uncertain_space`` about the same (frozen) cloud, which is prepared once.
    _last: tuple[FusedCloud, VoxelGrid | None, _Prepared | None] | None = field(
        default=None, init=False, repr=False, compare=False
    )

    def __post_init__(self) -> None:
        cfg = self.config
        # The report detector's pair search keeps pairs with angle(n_a, n_b) + worse alignment
        # >= threshold; two normals within a of the line score >= 360 - 3a, so this threshold
        # only drops pairs the cone test would drop (less 0.5 deg for rounding).
        threshold = max(1.0, 360.0 - 3.0 * cfg.cone_half_angle_deg - 0.5)
        report_cfg = ReportDetectorConfig(
            leaf_m=cfg.leaf_m,
            quality_threshold_deg=threshold,
            min_width_m=cfg.pair_min_width_m,
            width_margin_m=cfg.width_margin_m,
            finger_clearance_m=cfg.finger_clearance_m,
            candidate_cell_m=cfg.candidate_cell_m,
            max_candidates=cfg.max_candidates,
            max_grasps=cfg.max_grasps,
            num_approaches=cfg.num_approaches,
            table_z_m=cfg.table_z_m,
            table_clearance_m=cfg.table_clearance_m,
            thin_max_view_angle_deg=cfg.thin_max_view_angle_deg,
        )
        object.__setattr__(self, "_report", ReportDetector(report_cfg, self.gripper))

    def __getstate__(self) -> dict[str, Any]:
        state = dict(self.__dict__)
        state["_last"] = None  # a cache: copies and pickles do not carry the last cloud
        return state

    def _prepare(self, cloud: FusedCloud, volume: VoxelGrid | None = None) -> _Prepared | None:
        """The cloud's points, downsampled cloud, smoothed normals and load estimate (None
        below ``MIN_POINTS``), computed once per cloud: the same (frozen) cloud object again
        returns the stored result (and the same map, when the load estimate asks the map:
        ``LoadConfig.carve_free``)."""
        if not (self.config.check_load and self.config.load.carve_free):
            volume = None
        last = self._last
        if last is not None and last[0] is cloud and last[1] is volume:
            return last[2]
        prep = self._prepare_new(cloud, volume)
        object.__setattr__(self, "_last", (cloud, volume, prep))
        return prep

    def _prepare_new(self, cloud: FusedCloud, volume: VoxelGrid | None) -> _Prepared | None:
        pts = np.asarray(cloud.points_world, dtype=np.float64).reshape(-1, 3)
        vps = np.asarray(cloud.viewpoints_world, dtype=np.float64).reshape(-1, 3)
        nrm = np.asarray(cloud.normals_world, dtype=np.float64).reshape(-1, 3)
        if vps.shape != pts.shape or nrm.shape != pts.shape:
            return None
        ok = np.all(np.isfinite(np.hstack([pts, vps, nrm])), axis=1)
        ok &= np.linalg.norm(nrm, axis=1) > 1e-9
        pts, vps, nrm = pts[ok], vps[ok], nrm[ok]
        if len(pts) < MIN_POINTS:
            return None
        down, normals, down_vps, voxel_of = downsample_cloud(pts, nrm, vps, self.config.leaf_m)
        if len(down) < MIN_POINTS:
            return None
        smooth = smooth_normals(
            down,
            normals,
            radius_m=self.config.smooth_radius_m,
            max_angle_deg=self.config.smooth_max_angle_deg,
        )
        # A surface crossing a voxel of edge l holds ~(l / h)^2 points spaced h apart.
        spacing = self.config.leaf_m / math.sqrt(len(pts) / len(down))
        cfg = self.config
        load = estimate_load(down, cfg.table_z_m, cfg.load, grid=volume) if cfg.check_load else None
        for array in (pts, vps, down, down_vps, smooth, voxel_of):
            array.setflags(write=False)  # shared by the calls on this cloud (``_prepare``)
        fine = None
        if cfg.fine_smooth_radius_m is not None:
            fine_smooth = smooth_normals(
                down,
                normals,
                radius_m=cfg.fine_smooth_radius_m,
                max_angle_deg=cfg.smooth_max_angle_deg,
            )
            fine_smooth.setflags(write=False)
            fine = _Prepared(pts, vps, down, down_vps, fine_smooth, voxel_of, spacing, load)
        return _Prepared(
            pts, vps, down, down_vps, smooth, voxel_of, spacing, load, fine=fine, normals=nrm
        )

    def candidates(
        self, cloud: FusedCloud, volume: VoxelGrid | None = None
    ) -> AntipodalCandidates:
        """Pairs passing the friction-cone and patch tests, by quality (no collision check; the
        map, ``volume``, only weighs in the load check with ``LoadConfig.carve_free``).

        Non-finite points are dropped; fewer than ``MIN_POINTS`` points give no candidate.
        """
        prep = self._prepare(cloud, volume)
        return _empty_candidates() if prep is None else self._all_candidates(prep)[0]

    def _all_candidates(self, prep: _Prepared) -> tuple[AntipodalCandidates, npt.NDArray[np.bool_]]:
        """The candidates of the cloud's normals and, with ``fine_smooth_radius_m``, those
        narrower than twice ``smooth_radius_m`` of its fine normals, by quality (stable: the
        first scale's first among equals), and which of them come from the fine normals."""
        cand = self._evaluate(prep)
        if prep.fine is None:
            return cand, np.zeros(len(cand), dtype=bool)
        fine = self._evaluate(prep.fine)
        narrow = np.flatnonzero(fine.width_m < 2.0 * self.config.smooth_radius_m)
        from_fine = np.concatenate([np.zeros(len(cand), bool), np.ones(len(narrow), bool)])
        order = np.argsort(-np.concatenate([cand.quality, fine.quality[narrow]]), kind="stable")
        merged = {
            f.name: np.concatenate([getattr(cand, f.name), getattr(fine, f.name)[narrow]])[order]
            for f in fields(AntipodalCandidates)
        }
        return AntipodalCandidates(**merged), from_fine[order]

    def detect(self, cloud: FusedCloud, volume: VoxelGrid | None = None) -> list[Grasp]:
        """Collision-free grasps on the fused cloud, best quality first (see the module doc).

        With a map (``volume``, and ``config.use_map``) a pose must also pass
        :func:`~viewgrasp.grasp.swept_volume.check_in_map`: the volume the hand sweeps on its
        approach and closing seen and free in the map. Non-finite points are dropped; fewer
        than ``MIN_POINTS`` points give ``[]``.
        """
        prep = self._prepare(cloud, volume)
        if prep is None:
            return []
        cand, from_fine = self._all_candidates(prep)
        cfg, grip = self.config, self.gripper
        if cfg.thin_last:  # the pairs under the width floor after every wider one
            order = np.argsort(cand.width_m < cfg.min_width_m, kind="stable")
            cand = AntipodalCandidates(
                **{f.name: getattr(cand, f.name)[order] for f in fields(AntipodalCandidates)}
            )
            from_fine = from_fine[order]
        mean_vp = prep.viewpoints.mean(axis=0)
        grasps: list[Grasp] = []
        checked = 0
        on_axis = cfg.seat_reference == "axis"
        gates = [self._gate(prep, volume, seat_on_axis=on_axis)]
        if prep.fine is not None:  # the seat judged against the normals the pair came from
            gates.append(self._gate(prep.fine, volume, seat_on_axis=on_axis))
        for k in range(min(len(cand), TABLE_ONLY_FACTOR * cfg.max_candidates)):
            pa, pb = cand.contact_a_world[k], cand.contact_b_world[k]
            width = float(cand.width_m[k])
            opening = min(width + 2.0 * cfg.finger_clearance_m, grip.max_opening_m)
            gate = gates[int(from_fine[k])]
            accept = None if gate is None else functools.partial(gate, width, opening)
            T, screened = self._report.first_clear_pose(
                pa,
                pb,
                cand.closing_world[k],
                opening,
                mean_vp,
                prep.down,
                prep.points,
                prep.voxel_of,
                accept,
            )
            # Every approach reached the table: held back, the pads' tips may reach the pair.
            if not screened and cfg.tip_offsets_m:
                T, screened = self._held_back_pose(
                    *(prep, pa, pb, cand.closing_world[k], opening, mean_vp, accept),
                    cfg.tip_offsets_m,
                )
            checked += screened
            if T is not None:
                na, nb = cand.normal_a_world[k], cand.normal_b_world[k]
                q = float(cand.quality[k])
                values = (pa, pb, na, nb, width, q, T, opening)
                grasps.append(Grasp(*values, grasp_target_z_m=grip.grasp_target_z_m))
            if len(grasps) >= cfg.max_grasps or checked >= cfg.max_candidates:
                break
        if not grasps and cfg.flat is not None and not cfg.flat_last_resort:
            grasps = self._flat_grasps(prep, volume)
        return grasps

    @property
    def keeps_last_resort(self) -> bool:
        """Whether the flat pairs are kept for the end (``config.flat_last_resort``)."""
        return self.config.flat is not None and self.config.flat_last_resort

    def last_resort(self, cloud: FusedCloud, volume: VoxelGrid | None = None) -> list[Grasp]:
        """The flat pairs' grasps when ``config.flat_last_resort`` (the explorer asks only when
        it would stop without a grasp); ``[]`` otherwise."""
        if not self.keeps_last_resort:
            return []
        prep = self._prepare(cloud, volume)
        return [] if prep is None else self._flat_grasps(prep, volume)

    def _gate(
        self, prep: _Prepared, volume: VoxelGrid | None, *, seat_on_axis: bool
    ) -> Callable[[float, float, FloatArray], bool] | None:
        """What a pose must pass besides the collision search, as ``gate(width, opening, T)``:
        the swept volume in the map (with a map and ``use_map``) and the pads' seat on the seen
        points (``check_seat``; judged against the closing axis, or with ``seat_on_axis``
        False against the seen normals); None when neither is asked."""
        cfg, grip = self.config, self.gripper
        gate = None
        if volume is not None and cfg.use_map:
            swept = _swept_volume(grip, cfg.swept, volume.voxel_m)
            gate = functools.partial(_map_ok, volume, swept, cfg.table_z_m)
        if cfg.check_seat:
            normals = None if seat_on_axis else prep.smooth[prep.voxel_of]
            seat = functools.partial(_pads_seat, prep.points, normals, grip, cfg)
            # The seat first: it rejects most of the poses the map would pass and costs a
            # fifth of the map's test (the same verdicts: both are pure, their order free).
            gate = seat if gate is None else functools.partial(_both, seat, gate)
        return gate

    def _held_back_pose(
        self,
        prep: _Prepared,
        pa: FloatArray,
        pb: FloatArray,
        closing: FloatArray,
        opening: float,
        mean_vp: FloatArray,
        accept: Callable[[FloatArray], bool] | None,
        backs_m: tuple[float, ...],
    ) -> tuple[FloatArray | None, bool]:
        """The first clear pose of a pair with the hand held back by each of ``backs_m`` in
        turn (``ReportDetector.first_clear_pose``), and whether any of those tries cleared the
        table; ``(None, ...)`` when none gives a pose."""
        screened = False
        for back in backs_m:
            T, cleared = self._report.first_clear_pose(
                *(pa, pb, closing, opening, mean_vp, prep.down, prep.points, prep.voxel_of),
                accept,
                back_m=back,
            )
            screened |= cleared
            if T is not None:
                return T, screened
        return None, screened

    def _flat_grasps(self, prep: _Prepared, volume: VoxelGrid | None) -> list[Grasp]:
        """Grasps across the footprint of an object lying flat (``config.flat``)."""
        cfg, grip = self.config, self.gripper
        assert cfg.flat is not None
        pairs = flat_pairs(
            prep.points,
            table_z_m=cfg.table_z_m,
            pad_width_m=grip.pad_width_m,
            min_width_m=cfg.min_width_m,
            max_width_m=grip.max_opening_m - cfg.width_margin_m,
            max_wall_tilt_deg=cfg.cone_half_angle_deg,
            config=cfg.flat,
            normals_world=prep.normals,
            max_edge_tilt_deg=cfg.flat_max_edge_tilt_deg,
        )
        if prep.load is not None and len(pairs):  # the load check of the cloud's own pairs
            centres = (pairs.contact_a_world + pairs.contact_b_world) / 2.0
            carried = load_ok(prep.load, centres, pairs.closing_world, cfg.load, pairs.width_m)
        else:
            carried = np.ones(len(pairs), dtype=bool)
        gate = self._gate(prep, volume, seat_on_axis=True)  # the walls' normals are not seen
        mean_vp = prep.viewpoints.mean(axis=0)
        grasps: list[Grasp] = []
        for k in np.flatnonzero(carried):
            pa, pb, y = pairs.contact_a_world[k], pairs.contact_b_world[k], pairs.closing_world[k]
            width = float(pairs.width_m[k])
            opening = min(width + 2.0 * cfg.finger_clearance_m, grip.max_opening_m)
            # From straight above, the fingertips end fingertip_z past the contacts: held back
            # until they clear the table (to the next 0.1 mm), and further, a millimetre at a
            # time, for the approaches tilted from straight above (their fingers' corners reach
            # lower) and for the gates.
            back = grip.tips_clear_back_m(float(pa[2]) - cfg.table_z_m - cfg.table_clearance_m)
            accept = None if gate is None else functools.partial(gate, width, opening)
            backs = tuple(back + mm / 1000.0 for mm in range(_FLAT_EXTRA_BACK_MM + 1))
            T, _ = self._held_back_pose(prep, pa, pb, y, opening, mean_vp, accept, backs)
            if T is not None:
                quality = 1.0 / (1.0 + (float(pairs.offset_m[k]) / cfg.centre_scale_m) ** 2)
                values = (pa, pb, -y, y, width, quality, T, opening)
                grasps.append(Grasp(*values, grasp_target_z_m=grip.grasp_target_z_m))
            if len(grasps) >= cfg.max_grasps:
                break
        return grasps

    def uncertain_space(
        self,
        cloud: FusedCloud,
        volume: VoxelGrid | None,
        *,
        max_pairs: int = 8,
        max_lines: int = 16,
    ) -> FloatArray:
        """(K, 3) centres of the unknown map voxels that would confirm or reject the leading
        candidate grasps once seen, world frame [m] (the ``grasp_driven`` planner looks there).

        - **Pairs**: the ``max_pairs`` best pairs whose smoothed normals pass the cone test
          (before the patch test, so a pair whose far pad is barely seen counts), each posed as
          ``detect`` poses it (the first approach clear of the seen points) at the first
          approach the map does not reject on observed surface: the unknown samples of its
          swept volume.
        - **Lines**: a seen point whose far contact has not been seen yet gives no pair. So the
          ``max_lines`` seen points (one per ``candidate_cell_m`` cell) whose inward normal line
          passes nearest the cloud's centroid add the unknown voxels on that line within the
          widest opening, where the far contact of a grasp closing along it would be.

        Empty without a map.
        """
        prep = None if volume is None else self._prepare(cloud, volume)
        if prep is None or volume is None:
            return np.zeros((0, 3))
        cfg, grip = self.config, self.gripper
        a, b, y = self._pairs(prep)
        swept = _swept_volume(grip, cfg.swept, volume.voxel_m)
        mean_vp = prep.viewpoints.mean(axis=0)
        found: list[FloatArray] = [self._unseen_lines(prep, volume, max_lines)]
        for k in range(min(len(a), max_pairs)):
            pa, pb = prep.down[a[k]], prep.down[b[k]]
            width = float(np.linalg.norm(pb - pa))
            opening = min(width + 2.0 * cfg.finger_clearance_m, grip.max_opening_m)

            def keep(T: FloatArray, width: float = width, opening: float = opening) -> bool:
                unknown = unknown_in_swept(
                    T, width, opening, volume, swept, table_z_m=cfg.table_z_m
                )
                if unknown is not None:
                    found.append(unknown)
                return unknown is not None

            self._report.first_clear_pose(
                pa, pb, y[k], opening, mean_vp, prep.down, prep.points, prep.voxel_of, keep
            )
        idx, inside = volume.voxel_index(np.vstack(found))
        cells = np.unique(idx[inside], axis=0)
        return np.asarray(volume.origin_world + (cells + 0.5) * volume.voxel_m)

    def _unseen_lines(self, prep: _Prepared, volume: VoxelGrid, count: int) -> FloatArray:
        """(K, 3) unknown samples, one voxel apart, on the inward normal lines of up to
        ``count`` seen points (``uncertain_space``'s lines)."""
        cfg = self.config
        inward = -prep.smooth
        offset = _line_distance(prep.points.mean(axis=0), prep.down, inward)
        order = np.argsort(offset, kind="stable")
        _, first = np.unique(voxel_keys(prep.down[order], cfg.candidate_cell_m), return_index=True)
        order = order[np.sort(first)]
        max_width = self.gripper.max_opening_m - cfg.width_margin_m
        t = np.arange(1, int(max_width / volume.voxel_m) + 1) * volume.voxel_m
        # Every line's samples at once; a sample is unknown where its own voxel is unseen
        # (``VoxelGrid.sdf_at`` is NaN exactly there, as its seen own voxel always carries
        # weight), so the states lookup decides as the interpolation would, for less.
        lines = prep.down[order][:, None, :] + t[None, :, None] * inward[order][:, None, :]
        unknown = (volume.query(lines.reshape(-1, 3)) == UNKNOWN).reshape(len(order), len(t))
        (with_unknown,) = np.nonzero(unknown.any(axis=1))
        out: list[FloatArray] = [np.zeros((0, 3))]
        out += [lines[k][unknown[k]] for k in with_unknown[:count]]
        return np.vstack(out)

    def _pairs(self, prep: _Prepared) -> tuple[IndexArray, IndexArray, FloatArray]:
        """Pairs whose smoothed contact normals are in the cone, one per cell and axis bin, at
        most ``max_patch_candidates``: (K,) a, (K,) b and (K, 3) unit closing directions a -> b,
        by their quality with perfect patches (coverage and flatness 1) descending, which
        bounds their quality from above unless the patches' mean normals beat the contacts'.
        Computed once per prepared cloud (read-only arrays)."""
        if not prep.pairs:
            found = self._find_pairs(prep)
            for array in found:
                array.setflags(write=False)
            prep.pairs.append(found)
        return prep.pairs[0]

    def _find_pairs(self, prep: _Prepared) -> tuple[IndexArray, IndexArray, FloatArray]:
        cfg = self.config
        down, smooth = prep.down, prep.smooth
        a, b, _ = self._report.candidates(down, smooth, prep.down_viewpoints)
        d = down[b] - down[a]
        width = np.linalg.norm(d, axis=1)
        axis = d / np.maximum(width, 1e-12)[:, None]
        thin = width < cfg.leaf_m  # as the report detector: the line from the normals
        from_normals = smooth[b] - smooth[a]
        from_normals /= np.maximum(np.linalg.norm(from_normals, axis=1, keepdims=True), 1e-12)
        axis[thin] = from_normals[thin]
        cos_a = -np.einsum("ij,ij->i", smooth[a], axis)
        cos_b = np.einsum("ij,ij->i", smooth[b], axis)
        worst_deg = np.degrees(np.arccos(np.clip(np.minimum(cos_a, cos_b), -1.0, 1.0)))
        keep = (worst_deg <= cfg.cone_half_angle_deg) & (width > 0)
        if prep.load is not None:
            keep &= load_ok(prep.load, (down[a] + down[b]) / 2.0, axis, cfg.load, width)
        a, b, axis = a[keep], b[keep], axis[keep]
        if not len(a):
            return a, b, axis
        ones = np.ones(len(a))
        upper = self._quality(
            cone_deg=worst_deg[keep],
            coverage=ones,
            depth_std_m=0.0 * ones,
            width_m=width[keep],
            offset_m=_line_distance(prep.points.mean(axis=0), down[a], axis),
        )[1]
        if cfg.thin_last and cfg.thin_last_before_cap:
            order = np.lexsort((-upper, width[keep] < cfg.min_width_m))
        else:
            order = np.argsort(-upper, kind="stable")
        a, b, axis = a[order], b[order], axis[order]
        spread = self._report.spread(down, a, b)[: cfg.max_patch_candidates]
        return a[spread], b[spread], axis[spread]

    def _quality(
        self,
        *,
        cone_deg: FloatArray,
        coverage: FloatArray,
        depth_std_m: FloatArray,
        width_m: FloatArray,
        offset_m: FloatArray,
    ) -> tuple[FloatArray, FloatArray]:
        """(K, 5) terms cone, coverage, flatness, width, centre in [0, 1] and (K,) quality."""
        cfg = self.config
        max_width = self.gripper.max_opening_m - cfg.width_margin_m
        terms = np.stack(
            [
                1.0 - cone_deg / cfg.cone_half_angle_deg,
                coverage,
                1.0 - depth_std_m / cfg.max_patch_depth_std_m,
                (max_width - width_m) / cfg.width_score_span_m,
                1.0 / (1.0 + (offset_m / cfg.centre_scale_m) ** 2),
            ],
            axis=1,
        )
        terms = np.clip(terms, 0.0, 1.0)
        weights = np.array([getattr(cfg, w) for w in _WEIGHTS])
        return terms, terms @ (weights / weights.sum())

    def _evaluate(self, prep: _Prepared) -> AntipodalCandidates:
        cfg, grip = self.config, self.gripper
        a, b, y = self._pairs(prep)
        k = len(a)
        if k == 0:
            return _empty_candidates()
        # Query 2q is the pad on contact a (inward +y), 2q + 1 the pad on b (inward -y).
        centres = np.empty((2 * k, 3))
        centres[0::2], centres[1::2] = prep.down[a], prep.down[b]
        inward = np.empty((2 * k, 3))
        inward[0::2], inward[1::2] = y, -y
        patch = pad_patches(
            centres,
            inward,
            prep.points,
            prep.smooth[prep.voxel_of],
            radius_m=cfg.pad_radius_m,
            depth_m=cfg.pad_depth_m,
            cell_m=max(cfg.pad_cell_m, cfg.pad_cell_spacings * prep.spacing_m),
            cos_cone=math.cos(math.radians(cfg.cone_half_angle_deg)),
        )
        count, coverage, in_cone, std, mean_s, mean_n = patch
        outward_cos = -np.einsum("ij,ij->i", mean_n, inward)
        angle = np.degrees(np.arccos(np.clip(outward_cos, -1.0, 1.0)))
        ok = (count > 0) & (coverage >= cfg.min_pad_coverage) & (in_cone >= cfg.min_patch_in_cone)
        ok &= (std <= cfg.max_patch_depth_std_m) & (angle <= cfg.cone_half_angle_deg)
        contacts = centres + inward * mean_s[:, None]
        pa, pb = contacts[0::2], contacts[1::2]
        width = np.einsum("ij,ij->i", pb - pa, y)  # both contacts moved along y only
        max_width = grip.max_opening_m - cfg.width_margin_m
        pair_ok = ok[0::2] & ok[1::2] & (width >= cfg.pair_min_width_m) & (width <= max_width)
        # Thin walls: the contacts may pass each other by noise; the width is then 0.
        width = np.maximum(width, 0.0)
        offset = _line_distance(prep.points.mean(axis=0), pa, y)

        def per_pair(v: FloatArray) -> FloatArray:
            return np.stack([v[0::2], v[1::2]], axis=1)

        angles, coverages, stds = per_pair(angle), per_pair(coverage), per_pair(std)
        terms, quality = self._quality(
            cone_deg=angles.max(axis=1),
            coverage=coverages.min(axis=1),
            depth_std_m=stds.max(axis=1),
            width_m=width,
            offset_m=offset,
        )
        sel = np.flatnonzero(pair_ok)
        sel = sel[np.argsort(-quality[sel], kind="stable")]
        return AntipodalCandidates(
            contact_a_world=pa[sel],
            contact_b_world=pb[sel],
            normal_a_world=mean_n[0::2][sel],
            normal_b_world=mean_n[1::2][sel],
            closing_world=y[sel],
            width_m=width[sel],
            cone_angle_deg=angles[sel],
            coverage=coverages[sel],
            in_cone=per_pair(in_cone)[sel],
            depth_std_m=stds[sel],
            patch_points=np.stack([count[0::2], count[1::2]], axis=1)[sel].astype(np.int64),
            centre_offset_m=offset[sel],
            terms=terms[sel],
            quality=quality[sel],
        )


def _line_distance(point: FloatArray, on_line: FloatArray, direction: FloatArray) -> FloatArray:
    """(K,) distance of one (3,) point from K lines through (K, 3) points along unit (K, 3)."""
    rel = point - on_line
    along = np.einsum("ij,ij->i", rel, direction)
    return np.linalg.norm(rel - along[:, None] * direction, axis=1)


@functools.lru_cache(maxsize=8)
def _swept_volume(gripper: GripperSpec, config: SweptVolumeConfig, voxel_m: float) -> SweptVolume:
    """The swept-volume samples for one gripper, setting and voxel size (built once)."""
    return SweptVolume(gripper, config, voxel_m)


def _map_ok(
    volume: VoxelGrid,
    swept: SweptVolume,
    table_z_m: float,
    width_m: float,
    opening_m: float,
    T_world_grasp: FloatArray,
) -> bool:
    reason = check_in_map(
        T_world_grasp,
        width_m,
        opening_m,
        volume,
        swept,
        table_z_m=table_z_m,
    )
    return reason == "ok"


def _both(
    first: Callable[[float, float, FloatArray], bool],
    second: Callable[[float, float, FloatArray], bool],
    width_m: float,
    opening_m: float,
    T_world_grasp: FloatArray,
) -> bool:
    return first(width_m, opening_m, T_world_grasp) and second(width_m, opening_m, T_world_grasp)


def _pads_seat(
    points_world: FloatArray,
    normals_world: FloatArray | None,
    gripper: GripperSpec,
    cfg: AntipodalDetectorConfig,
    width_m: float,
    opening_m: float,
    T_world_grasp: FloatArray,
) -> bool:
    """Whether the flat pads seat on the seen points at this pose (``check_seat``).

    The line between the pads' first-touch patches is judged against the closing axis, or,
    with ``normals_world`` (the points' outward normals), against each patch's mean normal
    turned to face along the line (``seat_reference``)."""
    R, c = T_world_grasp[:3, :3], T_world_grasp[:3, 3]
    q = (points_world - c) @ R  # grasp frame
    tip = gripper.fingertip_z_grasp_m
    over = (np.abs(q[:, 0]) <= gripper.pad_width_m / 2.0) & (q[:, 2] <= tip)
    over &= q[:, 2] >= tip - gripper.pad_length_m
    inner = None
    if normals_world is not None and cfg.seat_reference == "referee":
        # Off the outer ring of the referee's pad grid: nearer an inner grid point than a rim one.
        ring_x = gripper.pad_width_m / (2.0 * (_REFEREE_PAD_GRID - 1))
        ring_z = gripper.pad_length_m / (2.0 * (_REFEREE_PAD_GRID - 1))
        inner = over & (np.abs(q[:, 0]) < gripper.pad_width_m / 2.0 - ring_x)
        inner &= (q[:, 2] < tip - ring_z) & (q[:, 2] > tip - gripper.pad_length_m + ring_z)
    centres, inward, patches = [], [], []
    for side in (-1.0, 1.0):
        depth = side * q[:, 1]  # towards this pad
        mine = over & (depth > 0.0) & (depth <= opening_m / 2.0)
        if not mine.any():
            return False
        first = float(depth[mine].max())
        if first > width_m / 2.0 + cfg.seat_margin_m:
            return False  # the pad meets something else first
        patch = mine & (depth >= first - cfg.seat_patch_m)
        centres.append(q[patch].mean(axis=0))
        patches.append(q[patch])
        tolerance = _REFEREE_SEAT_TOLERANCE_M
        touch = None if inner is None else mine & inner & (depth >= first - tolerance)
        if normals_world is None or (touch is not None and touch.any()):
            # The axis; for the referee's rule, where the surface meets the pad inside its face.
            inward.append(np.array([0.0, -side, 0.0]))  # towards the other pad
        else:
            # The surface's outward normal faces this pad (side * y); the line runs against it.
            inward.append(-(normals_world[patch].mean(axis=0) @ R))
    cos_min = math.cos(math.radians(cfg.cone_half_angle_deg))
    units = [n / max(float(np.linalg.norm(n)), 1e-12) for n in inward]
    if cfg.seat_line == "best":
        # Every line from a point of the -y pad's patch to one of the +y pad's: one must lie
        # inside both cones (the pad at -y pushes along +line, the one at +y along -line).
        lines = patch_lines(patches[0], patches[1])
        ok = (lines @ units[0] >= cos_min) & (-(lines @ units[1]) >= cos_min)
        return bool(ok.any())
    line = centres[1] - centres[0]
    line /= max(float(np.linalg.norm(line)), 1e-12)
    for side, n_unit in zip((-1.0, 1.0), units, strict=True):
        # Pad -y pushes along +line, pad +y along -line: each against its surface's normal.
        if not float(-side * (line @ n_unit)) >= cos_min:
            return False
    return True
