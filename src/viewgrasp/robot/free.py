"""A free-flying camera: every target is reached exactly and instantly, and it has no body."""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np
import trimesh

from ..geometry import angle_between_deg
from .base import FloatArray, MotionResult


class FreeCamera:
    """A free-flying camera: every target is reached exactly, instantly, on a straight line."""

    name = "free"

    def __init__(self) -> None:
        self._position: FloatArray | None = None
        self._moves = 0
        self._path_m = 0.0
        self._path_deg = 0.0

    @property
    def path_length_m(self) -> float:
        """Straight-line camera travel so far, [m]."""
        return self._path_m

    def move_to(
        self, T_world_cam_target: FloatArray, *, look_at_world: FloatArray | None = None
    ) -> MotionResult:
        T = np.array(T_world_cam_target, dtype=np.float64)
        info: dict[str, Any] = {"status": "reached", "fallback": "exact"}
        if self._position is not None:
            info["camera_path_m"] = float(np.linalg.norm(T[:3, 3] - self._position))
            self._path_m += info["camera_path_m"]
            if look_at_world is not None:
                centre = np.asarray(look_at_world, dtype=np.float64)
                deg = angle_between_deg(self._position - centre, T[:3, 3] - centre)
                info["camera_path_deg"] = deg
                self._path_deg += deg
        self._position = T[:3, 3].copy()
        self._moves += 1
        return MotionResult(True, T, info=info)

    def body_meshes_world(self) -> Sequence[trimesh.Trimesh]:
        return ()

    def mounted_meshes_cam(self) -> Sequence[trimesh.Trimesh]:
        return ()

    def summary(self) -> dict[str, Any]:
        """Totals over the episode's moves, JSON-ready (the same keys as the arm's, where they
        apply)."""
        return {
            "robot": self.name,
            "moves": self._moves,
            "unreachable": 0,
            "camera_path_m": round(self._path_m, 4),
            "camera_path_deg": round(self._path_deg, 4),
        }
