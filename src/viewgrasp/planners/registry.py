"""The next-view planners by name: ``make_planner("pca" | "fixed", sphere=...)``."""

from __future__ import annotations

from collections.abc import Callable
from typing import Final

from .._errors import ConfigError
from .base import Planner, ViewSphere
from .fixed import FixedPlanner
from .pca import PcaPlanner

#: Planner name -> factory taking the view sphere. New planners register here.
PLANNERS: Final[dict[str, Callable[[ViewSphere], Planner]]] = {
    "pca": lambda sphere: PcaPlanner(sphere=sphere),
    "fixed": lambda sphere: FixedPlanner(sphere=sphere),
}


def make_planner(name: str, *, sphere: ViewSphere | None = None) -> Planner:
    """A fresh planner (one per episode) by name."""
    if name not in PLANNERS:
        raise ConfigError(f"unknown planner '{name}'; valid: {', '.join(PLANNERS)}")
    return PLANNERS[name](sphere or ViewSphere())
