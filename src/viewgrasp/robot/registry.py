"""The camera motions by name: ``make_motion("panda" | "free", ...)``.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Final

import trimesh

from .._errors import ConfigError
from ..workspace import TableSpec
from .base import CameraMotion
from .free import FreeCamera
from .panda import PandaCamera

#: Valid ``EpisodeConfig.robot`` values.
ROBOTS: Final = ("panda", "free")


def make_motion(
    robot: str,
    *,
    table: TableSpec | None,
    obstacles_world: Sequence[trimesh.Trimesh] = (),
    seed: int = 0,
) -> CameraMotion:
    """The camera motion called ``robot`` (``ROBOTS``) for a scene.

    ``obstacles_world`` are the meshes an arm must avoid (ignored by the free camera).
    """
    if robot == "free":
        return FreeCamera()
    if robot == "panda":
        return PandaCamera(table=table, obstacles_world=obstacles_world, seed=seed)
    raise ConfigError(f"unknown robot '{robot}'; valid: {', '.join(ROBOTS)}")

