"""The next-view planners by name: ``make_planner(name, sphere=..., seed=...)``."""

from __future__ import annotations

from collections.abc import Callable
from typing import Final

from .._errors import ConfigError
from .base import Planner, ViewSphere
from .chained import ChainedPlanner
from .fixed import FixedPlanner
from .grasp_driven import GraspDrivenPlanner
from .heuristic3d import Heuristic3DPlanner
from .info_gain import InfoGainPlanner
from .pca import PcaPlanner
from .pca_across import PcaAcrossPlanner
from .random_view import RandomPlanner

#: Planner name -> factory taking the view sphere and the episode's seed. New planners register
#: here.
PLANNERS: Final[dict[str, Callable[[ViewSphere, int], Planner]]] = {
    "pca": lambda sphere, seed: PcaPlanner(sphere=sphere),
    "fixed": lambda sphere, seed: FixedPlanner(sphere=sphere),
    "random": lambda sphere, seed: RandomPlanner(sphere=sphere, seed=seed),
    "info_gain": lambda sphere, seed: InfoGainPlanner(sphere=sphere),
    "heuristic3d": lambda sphere, seed: Heuristic3DPlanner(sphere=sphere),
    "grasp_driven": lambda sphere, seed: GraspDrivenPlanner(sphere=sphere),
    "pca_across": lambda sphere, seed: PcaAcrossPlanner(sphere=sphere),
    # active_grasp's released code: constant motion cost.
    "info_gain_nocost": lambda sphere, seed: InfoGainPlanner(
        sphere=sphere, cost_weight=0.0, name="info_gain_nocost"
    ),
    # Delmerico et al. 2018's occlusion-aware gain on the same candidates (planners/info_gain.py).
    "info_gain_oa": lambda sphere, seed: InfoGainPlanner(
        sphere=sphere, gain="occlusion_aware", name="info_gain_oa"
    ),
    # pca_across's four views, then grasp_driven's (planners/chained.py).
    "pca_across_driven": lambda sphere, seed: ChainedPlanner(
        PcaAcrossPlanner(sphere=sphere), GraspDrivenPlanner(sphere=sphere), "pca_across_driven"
    ),
    # The report's four views, then grasp_driven's (planners/chained.py).
    "fixed_driven": lambda sphere, seed: ChainedPlanner(
        FixedPlanner(sphere=sphere), GraspDrivenPlanner(sphere=sphere), "fixed_driven"
    ),
    # The report's four views, then pca_across's (both ends of the footprint's narrow axis,
    # then of its long one, those not taken yet), then grasp_driven's.
    "fixed_across_driven": lambda sphere, seed: ChainedPlanner(
        ChainedPlanner(
            FixedPlanner(sphere=sphere), PcaAcrossPlanner(sphere=sphere), "fixed_across"
        ),
        GraspDrivenPlanner(sphere=sphere),
        "fixed_across_driven",
    ),
    # The report's four views, then random's: the control for fixed_driven (is it the views
    # grasp_driven chooses, or only that there are more?).
    "fixed_random": lambda sphere, seed: ChainedPlanner(
        FixedPlanner(sphere=sphere), RandomPlanner(sphere=sphere, seed=seed), "fixed_random"
    ),
}


def make_planner(name: str, *, sphere: ViewSphere | None = None, seed: int = 0) -> Planner:
    """A fresh planner (one per episode) by name; ``seed`` drives the random ones."""
    if name not in PLANNERS:
        raise ConfigError(f"unknown planner '{name}'; valid: {', '.join(PLANNERS)}")
    return PLANNERS[name](sphere or ViewSphere(), seed)
