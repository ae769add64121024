"""The seed's fixed-path baseline (III-C): four views toward the top corners of a prism.

After the home view the object's bounding prism is the axis-aligned box of the fused cloud
(world frame, base on its lowest point). The four directions run from the centre of its base to
its four top corners; each is put on the view sphere about the fused centroid O and lifted to the
sphere's lowest height when needed. The path is computed once, from the home view, and visited
starting with the corner nearest the home camera, going around the object counter-clockwise (seen
from above). The episode ends after the fourth of these views.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
import numpy.typing as npt

from ..geometry import look_at, unit
from .base import ExplorationState, PlannerDecision, ViewSphere

FloatArray = npt.NDArray[np.float64]


def prism_corner_views(
    points_world: npt.ArrayLike, sphere: ViewSphere, start_near_world: npt.ArrayLike
) -> tuple[FloatArray, FloatArray]:
    """(4, 3) camera positions of the fixed path and the (3,) centre O they look at.

    Args:
        points_world: (N, 3) fused object points, [m].
        sphere: view sphere about O = mean of the points.
        start_near_world: (3,) the path starts at the corner view nearest this point.
    """
    p = np.asarray(points_world, dtype=np.float64).reshape(-1, 3)
    lo, hi = p.min(axis=0), p.max(axis=0)
    O = p.mean(axis=0)
    base = np.array([(lo[0] + hi[0]) / 2, (lo[1] + hi[1]) / 2, lo[2]])
    height = max(hi[2] - lo[2], 1e-3)
    # Counter-clockwise about +z, starting at (+x, +y).
    corners = np.array([[hi[0], hi[1]], [lo[0], hi[1]], [lo[0], lo[1]], [hi[0], lo[1]]])
    views = []
    for cx, cy in corners:
        d = unit(np.array([cx, cy, base[2] + height]) - base)
        views.append(sphere.clamp_height(O + sphere.radius_m * d, O))
    cams = np.array(views)
    start = int(np.argmin(np.linalg.norm(cams - np.asarray(start_near_world), axis=1)))
    return np.roll(cams, -start, axis=0), O


@dataclass
class FixedPlanner:
    """Visit the four prism-corner views after the home view, then stop."""

    sphere: ViewSphere = field(default_factory=ViewSphere)
    name: str = "fixed"
    _path: FloatArray | None = None
    _center: FloatArray | None = None
    _next: int = 0

    @property
    def num_views(self) -> int:
        """Views on the path after the home view."""
        return 4

    def next_view(self, state: ExplorationState) -> PlannerDecision:
        if self._path is None:
            if len(state.fused) == 0:
                return PlannerDecision(None, "no points to plan from")
            self._path, self._center = prism_corner_views(
                state.fused.points_world, self.sphere, state.T_world_cam[:3, 3]
            )
        if self._next >= len(self._path):
            return PlannerDecision(None, "fixed path exhausted after its four views")
        assert self._center is not None
        target = self._path[self._next]
        self._next += 1
        info = {"path_index": self._next, "target_world": target.tolist()}
        return PlannerDecision(
            look_at(target, self._center), info=info, look_at_world=self._center.copy()
        )
