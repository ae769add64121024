"""What every planner sees and returns, and the Protocol a planner implements."""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any, Protocol

import numpy as np
import numpy.typing as npt

from .._errors import ConfigError
from .._validate import require
from ..geometry import unit
from ..perception.fusion import FusedCloud
from ..perception.volume import VoxelGrid

FloatArray = npt.NDArray[np.float64]


@dataclass(frozen=True)
class ViewSphere:
    """Where cameras may go: a sphere about the object estimate, kept above the table.

    Attributes:
        radius_m: view-sphere radius (seed: 0.5 m).
        step_deg: angular step per move (seed: 10 deg).
        min_height_m: lowest camera height above the table z = 0, [m]; the seed is silent, and a
            camera lower than this sees the object edge-on across the table.
    """

    radius_m: float = 0.5
    step_deg: float = 10.0
    min_height_m: float = 0.10

    def __post_init__(self) -> None:
        require(self, positive=("radius_m", "step_deg"), nonnegative=("min_height_m",))
        if not self.step_deg < 180:
            raise ConfigError(f"ViewSphere.step_deg must be in (0, 180) deg, got {self.step_deg}")

    def project(self, point_world: npt.ArrayLike, center_world: npt.ArrayLike) -> FloatArray:
        """The point of the sphere about ``center_world`` in the direction of ``point_world``."""
        c = np.asarray(center_world, dtype=np.float64)
        return c + self.radius_m * unit(np.asarray(point_world, dtype=np.float64) - c)

    def clamp_height(self, point_world: FloatArray, center_world: FloatArray) -> FloatArray:
        """``point_world`` (on the sphere) moved up along its meridian to ``min_height_m``.

        Keeps the azimuth about the vertical through the centre; unchanged when high enough.
        """
        if point_world[2] >= self.min_height_m:
            return point_world
        dz = self.min_height_m - center_world[2]
        if dz >= self.radius_m:  # the whole sphere is below: go straight up
            return center_world + np.array([0.0, 0.0, self.radius_m])
        horizontal = point_world[:2] - center_world[:2]
        norm = float(np.linalg.norm(horizontal))
        direction = horizontal / norm if norm > 1e-9 else np.array([1.0, 0.0])
        rho = float(np.sqrt(self.radius_m**2 - dz**2))
        return np.array([*(center_world[:2] + rho * direction), self.min_height_m])


@dataclass(frozen=True)
class ExplorationState:
    """What a planner may use: only what the camera has seen (never the true object).

    Attributes:
        fused: the fused object cloud so far.
        T_world_cam: (4, 4) current camera pose.
        visited_world: (K, 3) camera positions of the views before the current one, oldest
            first, [m] (the current one is ``T_world_cam``'s; :func:`views_taken` gives both).
        view_index: number of views taken so far (1 after the home view).
        volume: the map of observed surface, free and unknown space about the object (None
            before the object was first seen).
        uncertain_world: (K, 3) unknown-space points inside the swept volumes of the
            detector's leading candidate grasps, [m], when given outright (read them with
            :meth:`uncertain_space_world`, which also asks ``uncertain_source``).
        uncertain_source: computes those points when first asked (the explorer's, for planners
            that set ``wants_uncertain_space``; None otherwise, or when the detector cannot
            tell): a chain whose second planner wants them pays only from the view it decides.
    """

    fused: FusedCloud
    T_world_cam: FloatArray
    visited_world: FloatArray
    view_index: int
    volume: VoxelGrid | None = None
    uncertain_world: FloatArray | None = None
    uncertain_source: Callable[[], FloatArray | None] | None = field(
        default=None, repr=False, compare=False
    )
    _uncertain_kept: list[FloatArray | None] = field(
        default_factory=list, init=False, repr=False, compare=False
    )

    def uncertain_space_world(self) -> FloatArray | None:
        """``uncertain_world`` if given, else ``uncertain_source``'s answer, asked once and kept
        (None without a source)."""
        if self.uncertain_world is not None or self.uncertain_source is None:
            return self.uncertain_world
        if not self._uncertain_kept:
            self._uncertain_kept.append(self.uncertain_source())
        return self._uncertain_kept[0]


@dataclass(frozen=True)
class PlannerDecision:
    """A planner's answer: the next camera pose, or None with the reason it gives up.

    Attributes:
        T_world_cam: (4, 4) next camera pose (optical frame), or None.
        reason: why there is no next pose (``""`` when there is one).
        stages_ms: planner-specific sub-stages and their durations, recorded as states
            (for example ``{"COMPUTE_PCA": 0.4}``).
        info: planner-specific numbers for the episode record (JSON-ready).
        look_at_world: (3,) the point the next pose looks at (the view-sphere centre), or
            None; a robot that cannot reach the pose looks for a nearby view of this point.
    """

    T_world_cam: FloatArray | None
    reason: str = ""
    stages_ms: dict[str, float] = field(default_factory=dict)
    info: dict[str, Any] = field(default_factory=dict)
    look_at_world: FloatArray | None = None


class Planner(Protocol):
    """A next-best-view strategy; one instance serves one episode (it may keep state)."""

    name: str

    def next_view(self, state: ExplorationState) -> PlannerDecision:
        """The next camera pose, looking at the object estimate."""
        ...


def angular_distance_deg(a_world: FloatArray, b_world: FloatArray, center: FloatArray) -> float:
    """Angle at ``center`` between the directions to two camera positions, [deg]."""
    u, v = unit(a_world - center), unit(b_world - center)
    return float(np.degrees(np.arccos(np.clip(u @ v, -1.0, 1.0))))


def sphere_direction(polar_rad: float, azimuth_rad: float) -> FloatArray:
    """(3,) unit direction at a polar angle from +z and an azimuth from +x about +z."""
    return np.array(
        [
            np.sin(polar_rad) * np.cos(azimuth_rad),
            np.sin(polar_rad) * np.sin(azimuth_rad),
            np.cos(polar_rad),
        ]
    )


def away_from_visited(
    cameras_world: FloatArray, center_world: FloatArray, visited_world: FloatArray, min_deg: float
) -> npt.NDArray[np.bool_]:
    """(K,) whether each of (K, 3) camera positions is more than ``min_deg`` (seen from
    ``center_world``) from every one of the (V, 3) visited positions (all True when V = 0)."""
    visited = np.asarray(visited_world, dtype=np.float64).reshape(-1, 3) - center_world
    if not len(visited):
        return np.ones(len(cameras_world), dtype=bool)
    visited /= np.maximum(np.linalg.norm(visited, axis=1, keepdims=True), 1e-12)
    dirs = np.asarray(cameras_world, dtype=np.float64) - center_world
    dirs /= np.maximum(np.linalg.norm(dirs, axis=1, keepdims=True), 1e-12)
    return np.asarray(np.all(dirs @ visited.T < np.cos(np.radians(min_deg)), axis=1))


def views_taken(state: ExplorationState) -> FloatArray:
    """(K + 1, 3) camera positions of every view taken, the current one last: what a planner
    must not take again."""
    before = np.asarray(state.visited_world, dtype=np.float64).reshape(-1, 3)
    return np.vstack([before, np.asarray(state.T_world_cam, dtype=np.float64)[:3, 3]])


def missing_input(state: ExplorationState, *, needs_map: bool) -> PlannerDecision | None:
    """A give-up decision when the state lacks what a planner needs (points; the map), else
    None."""
    if len(state.fused) == 0:
        return PlannerDecision(None, "no points to plan from")
    if needs_map and state.volume is None:
        return PlannerDecision(None, "no map to plan from")
    return None
