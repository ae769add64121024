"""The table-top workspace every part agrees on: the support plane and where the object stands.

World frame = robot base frame, z up, metres; the table top is z = 0.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Final


@dataclass(frozen=True)
class TableSpec:
    """The support plane z = ``z_m`` over an axis-aligned rectangle, world frame, [m]."""

    z_m: float = 0.0
    x_range_m: tuple[float, float] = (-0.3, 0.9)
    y_range_m: tuple[float, float] = (-0.6, 0.6)


#: Where the object stands (seed: 0.3 m from the robot base), world frame, [m].
OBJECT_XY_WORLD: Final = (0.30, 0.0)

