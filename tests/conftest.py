"""Shared fixtures: a fixed-seed generator and point clouds of known geometry."""

from __future__ import annotations

from collections.abc import Callable

import numpy as np
import numpy.typing as npt
import pytest

FloatArray = npt.NDArray[np.float64]


@pytest.fixture
def rng() -> np.random.Generator:
    """A generator with a fixed seed (seed 0 is a seed)."""
    return np.random.default_rng(0)


def _box_grid(
    extents: tuple[float, float, float],
    center: tuple[float, float, float] = (0.3, 0.0, 0.1),
    step_m: float = 0.005,
) -> FloatArray:
    """(N, 3) points on a regular grid filling an axis-aligned box, [m]."""
    axes = [
        np.linspace(-e / 2, e / 2, max(2, round(e / step_m) + 1)) + c
        for e, c in zip(extents, center, strict=True)
    ]
    grid = np.meshgrid(*axes, indexing="ij")
    return np.stack([g.reshape(-1) for g in grid], axis=1)


@pytest.fixture
def box_grid() -> Callable[..., FloatArray]:
    """``box_grid(extents, center=(0.3, 0, 0.1), step_m=0.005)``: (N, 3) grid in a box."""
    return _box_grid
