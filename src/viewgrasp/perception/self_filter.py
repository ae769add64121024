"""Robot self filter: the arm's own pixels of a depth image, from the robot's model depth.

Method (as ROS ``realtime_urdf_filter`` and MoveIt's depth self filter do it): the robot knows
its link geometry at its current joint state, so it renders a model depth image of itself from
the camera pose, and every pixel whose observed depth lies at or behind the model surface, less
a padding, is the robot (or hidden by it) and is dropped:

    robot pixel  <=>  the pixel has a return and  observed_depth >= model_depth - padding_m.

A pixel whose observed surface is well in front of the model (an object between the camera and
the arm) is kept. The padding absorbs the depth noise and small errors of the model and joint
encoders; 1 cm is ~25 sigma of the D400 noise at 0.5 m. In simulation the model is exact, so the
model depth is the noise-free occluder layer ``RenderLayers.robot_depth_m`` of
``DepthCamera.render_layers``, rendered with the same link meshes at the same pose.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

from .._errors import ConfigError
from .._validate import require
from ..sensor import DepthFrame


@dataclass(frozen=True)
class SelfFilterConfig:
    """Parameters of the self filter.

    Attributes:
        padding_m: the model surface is moved this much toward the camera before the depth
            comparison, [m], finite and >= 0.
    """

    padding_m: float = 0.01

    def __post_init__(self) -> None:
        require(self, nonnegative=("padding_m",))


def robot_pixel_mask(
    depth_m: npt.ArrayLike,
    robot_depth_m: npt.ArrayLike,
    config: SelfFilterConfig | None = None,
) -> npt.NDArray[np.bool_]:
    """(H, W) True on the robot's pixels: a return (finite, > 0) at or behind the model surface.

    This mask is what ``Explorer.observe(..., robot_mask=)`` takes.

    Args:
        depth_m: (H, W) observed depth image, [m]; 0 or non-finite = no return.
        robot_depth_m: (H, W) model depth of the robot from the same camera pose, [m], ``inf``
            (or NaN) where the robot is absent.
        config: the padding (defaults when None).
    """
    cfg = config or SelfFilterConfig()
    depth, model = np.asarray(depth_m), np.asarray(robot_depth_m)
    if model.shape != depth.shape:
        raise ConfigError(
            f"robot_depth_m has shape {model.shape}, the frame's depth image {depth.shape}"
        )
    with np.errstate(invalid="ignore"):  # NaN in the model: no robot there
        return np.isfinite(depth) & (depth > 0) & (depth >= model - cfg.padding_m)


def filter_robot_pixels(
    frame: DepthFrame,
    robot_depth_m: npt.ArrayLike,
    config: SelfFilterConfig | None = None,
) -> tuple[DepthFrame, int]:
    """A copy of ``frame`` with the robot's pixels (``robot_pixel_mask``) set to 0 (no return),
    and how many there were. The frame is not modified.

    Args:
        frame: the observed depth image.
        robot_depth_m: (H, W) model depth of the robot from the frame's camera pose, [m],
            ``inf`` where the robot is absent.
        config: the padding (defaults when None).

    Returns:
        The filtered frame (its own depth and pose arrays) and the number of pixels removed.
    """
    robot = robot_pixel_mask(frame.depth_m, robot_depth_m, config)
    depth = np.array(frame.depth_m, copy=True)
    depth[robot] = 0.0
    filtered = dataclasses.replace(
        frame, depth_m=depth, T_world_cam=np.array(frame.T_world_cam, copy=True)
    )
    return filtered, int(np.count_nonzero(robot))
