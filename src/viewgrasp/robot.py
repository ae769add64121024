"""Camera motion: how the camera gets to a target pose (GOHOME, GOTONEXTPOSE).

The state machine talks to a ``CameraMotion``; today the only one is a free-flying camera that
reaches every target exactly. The Panda arm (IK and motion planning) goes behind the same Protocol.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any, Protocol, runtime_checkable

import numpy as np
import numpy.typing as npt

FloatArray = npt.NDArray[np.float64]

#: The seed's home camera position (GOHOME), world frame, [m].
HOME_POSITION_WORLD = (0.14, 0.0, 0.94)


@dataclass(frozen=True)
class MotionResult:
    """Outcome of one move.

    Attributes:
        reached: True when the camera is at (or acceptably near) the target.
        T_world_cam: (4, 4) the camera pose after the move (the old pose when not reached).
        reason: why the move failed, ``""`` on success.
        info: motion-specific numbers (planning time, path length, attempts).
    """

    reached: bool
    T_world_cam: FloatArray
    reason: str = ""
    info: dict[str, Any] = field(default_factory=dict)


@runtime_checkable
class CameraMotion(Protocol):
    """Moves the eye-in-hand camera. ``name`` goes into the episode record."""

    name: str

    def move_to(self, T_world_cam_target: FloatArray) -> MotionResult:
        """Move the camera to ``T_world_cam_target`` (optical frame)."""
        ...


@dataclass
class FreeCamera:
    """A free-flying camera: every target is reached exactly, instantly."""

    name: str = "free"
    path_length_m: float = 0.0
    _position: FloatArray | None = None

    def move_to(self, T_world_cam_target: FloatArray) -> MotionResult:
        T = np.array(T_world_cam_target, dtype=np.float64)
        step = 0.0 if self._position is None else float(np.linalg.norm(T[:3, 3] - self._position))
        self.path_length_m += step
        self._position = T[:3, 3].copy()
        return MotionResult(True, T, info={"step_m": step})
