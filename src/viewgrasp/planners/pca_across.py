"""The report's PCA idea made to move (ours): look at both ends of the axis a grasp closes along.

The report's planner (:mod:`~viewgrasp.planners.pca`) turns the camera 10 deg at a time toward
the fused cloud's minor principal axis. Seen from one side, a cloud is a 2.5D shell whose minor
axis lies close to the line of sight, so the steps stall near the views already taken (the
hovering the benchmark issue saw near the top of the sphere). What a parallel-jaw grasp needs is
the two faces across the object's narrowest graspable extent; for an object on a table that is
its narrowest horizontal axis. So this planner:

- takes the principal axes of the fused cloud's horizontal footprint (x, y): the minor one is the
  closing axis a grasp across the object would use, the major one the axis along it;
- looks from the view sphere at ``polar_deg`` from the vertical in the four horizontal
  directions +-minor, then +-major (in that order of preference), at the cloud's centroid;
- takes the first of them that is more than ``revisit_deg`` from every view taken, starting
  with the end of the minor axis away from the current camera; it gives up when all four
  were taken (the explorer then ends the episode: ``planner_gave_up``).

It is a jump, not a step: the second view already shows the far face across the narrow axis.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field

import numpy as np
import numpy.typing as npt

from .._errors import ConfigError
from .._validate import require
from ..geometry import look_at
from .base import (
    ExplorationState,
    PlannerDecision,
    ViewSphere,
    away_from_visited,
    missing_input,
    views_taken,
)

FloatArray = npt.NDArray[np.float64]


@dataclass
class PcaAcrossPlanner:
    """Views from both ends of the fused footprint's minor, then major, axis (module doc).

    Attributes:
        sphere: the view sphere (radius, lowest height).
        polar_deg: the views' angle from the vertical, [deg].
        revisit_deg: a view this close (seen from the centroid) to one taken is not taken again.
    """

    sphere: ViewSphere = field(default_factory=ViewSphere)
    polar_deg: float = 50.0
    revisit_deg: float = 20.0
    name: str = "pca_across"

    def __post_init__(self) -> None:
        require(self, nonnegative=("revisit_deg",))
        if not 0 <= self.polar_deg < 90:
            raise ConfigError(f"polar_deg must be in [0, 90) deg, got {self.polar_deg}")

    def next_view(self, state: ExplorationState) -> PlannerDecision:
        if (missing := missing_input(state, needs_map=False)) is not None:
            return missing
        t0 = time.perf_counter()
        points = np.asarray(state.fused.points_world, dtype=np.float64)
        center = points.mean(axis=0)
        xy = points[:, :2] - center[:2]
        variances, axes = np.linalg.eigh(xy.T @ xy / max(len(xy), 1))  # ascending
        minor, major = axes[:, 0], axes[:, 1]
        eye = state.T_world_cam[:3, 3]
        away = -minor if minor @ (eye[:2] - center[:2]) > 0 else minor
        directions = [away, -away, major, -major]
        polar = np.radians(self.polar_deg)
        views = np.array(
            [center + self.sphere.radius_m * np.array([*(np.sin(polar) * d), np.cos(polar)])
             for d in directions]
        )  # fmt: skip
        views = np.array([self.sphere.clamp_height(v, center) for v in views])
        free = away_from_visited(views, center, views_taken(state), self.revisit_deg)
        ms = (time.perf_counter() - t0) * 1e3
        info = {
            "footprint_variances_m2": variances.tolist(),
            "minor_axis_xy": minor.tolist(),
        }
        if not free.any():
            return PlannerDecision(None, "both ends of both footprint axes were seen", info=info)
        k = int(np.argmax(free))
        info["choice"] = ("minor, far end", "minor, near end", "major", "major, other end")[k]
        return PlannerDecision(
            look_at(views[k], center), stages_ms={"COMPUTE_PCA_ACROSS": ms}, info=info,
            look_at_world=center,
        )  # fmt: skip
