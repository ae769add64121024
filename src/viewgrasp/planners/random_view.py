"""The baseline every next-best-view paper reports: a random view on the upper view sphere.

Each next view is drawn uniformly (by area) from the part of the view sphere about the fused
centroid O that lies at or above ``ViewSphere.min_height_m``, and redrawn while it is closer than
``min_separation_deg`` (seen from O) to a view already taken. The generator is seeded by the
episode's seed and the view index, so an episode repeats exactly and two seeds differ. After
``max_draws`` draws without a view far enough from the others the planner gives up.
"""

from __future__ import annotations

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


def sample_upper_sphere(
    rng: np.random.Generator, sphere: ViewSphere, center_world: FloatArray, n: int
) -> FloatArray:
    """(n, 3) camera positions uniform by area on the view sphere about ``center_world``, at
    or above ``sphere.min_height_m`` (the cap's lowest z-component is where that height cuts
    the sphere; a uniform z-component gives a uniform density on a sphere, Archimedes)."""
    z_low = (sphere.min_height_m - float(center_world[2])) / sphere.radius_m
    z = rng.uniform(float(np.clip(z_low, -1.0, 1.0)), 1.0, n)
    phi = rng.uniform(0.0, 2.0 * np.pi, n)
    rho = np.sqrt(np.clip(1.0 - z**2, 0.0, None))
    directions = np.column_stack([rho * np.cos(phi), rho * np.sin(phi), z])
    return np.asarray(center_world, dtype=np.float64) + sphere.radius_m * directions


@dataclass
class RandomPlanner:
    """A seeded uniform random view on the upper view sphere, away from the views taken.

    Attributes:
        sphere: where the camera may go (radius, lowest height).
        seed: the episode's seed; view k uses the generator seeded with (seed, k).
        min_separation_deg: least angle, seen from the fused centroid, to every view taken.
        max_draws: draws per decision before giving up.
    """

    sphere: ViewSphere = field(default_factory=ViewSphere)
    seed: int = 0
    min_separation_deg: float = 20.0
    max_draws: int = 1000
    name: str = "random"

    def __post_init__(self) -> None:
        if not 0 <= self.min_separation_deg < 180:
            raise ConfigError(
                f"min_separation_deg must be in [0, 180), got {self.min_separation_deg}"
            )
        require(self, integers=(("max_draws", 1),))

    def next_view(self, state: ExplorationState) -> PlannerDecision:
        if (missing := missing_input(state, needs_map=False)) is not None:
            return missing
        center = np.asarray(state.fused.points_world, dtype=np.float64).mean(axis=0)
        rng = np.random.default_rng([int(self.seed), int(state.view_index)])
        candidates = sample_upper_sphere(rng, self.sphere, center, self.max_draws)
        far = away_from_visited(candidates, center, views_taken(state), self.min_separation_deg)
        if not far.any():
            return PlannerDecision(
                None,
                f"no view among {self.max_draws} random draws is {self.min_separation_deg:g} deg"
                " from every view taken",
            )
        k = int(np.argmax(far))  # the first draw that is far enough
        target = candidates[k]
        info = {"draws": k + 1, "target_world": target.tolist()}
        return PlannerDecision(look_at(target, center), info=info, look_at_world=center)
