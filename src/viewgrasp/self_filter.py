"""Robot self filter: remove the arm's own pixels from a depth image, and measure its occlusion.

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

``occlusion_stats`` measures, from the noise-free layers (the truth, never shown to the explorer),
how much of the object the arm hides in one view. "Nearest surface" is decided on the layers
themselves (object, table and robot depth before noise and before the range check), so a link
closer than ``min_range_m`` that returns no depth still counts as the arm hiding the object.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

from ._errors import ConfigError
from ._validate import require
from .camera import CameraIntrinsics, DepthFrame, RenderLayers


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


def filter_robot_pixels(
    frame: DepthFrame,
    robot_depth_m: npt.ArrayLike,
    config: SelfFilterConfig | None = None,
) -> tuple[DepthFrame, int]:
    """A copy of ``frame`` with the robot's pixels set to 0 (no return), and how many there were.

    A pixel is a robot pixel when it has a return (finite, > 0) and its observed depth is
    ``>= robot_depth_m - padding_m``. The frame is not modified.

    Args:
        frame: the observed depth image.
        robot_depth_m: (H, W) model depth of the robot from the frame's camera pose, [m],
            ``inf`` where the robot is absent.
        config: the padding (defaults when None).

    Returns:
        The filtered frame (its own depth and pose arrays) and the number of pixels removed.
    """
    cfg = config or SelfFilterConfig()
    model = np.asarray(robot_depth_m)
    if model.shape != frame.depth_m.shape:
        raise ConfigError(
            f"robot_depth_m has shape {model.shape}, the frame's depth image {frame.depth_m.shape}"
        )
    with np.errstate(invalid="ignore"):  # NaN in the model: no robot there
        robot = frame.valid_mask() & (frame.depth_m >= model - cfg.padding_m)
    depth = np.array(frame.depth_m, copy=True)
    depth[robot] = 0.0
    filtered = dataclasses.replace(
        frame, depth_m=depth, T_world_cam=np.array(frame.T_world_cam, copy=True)
    )
    return filtered, int(np.count_nonzero(robot))


@dataclass(frozen=True)
class OcclusionStats:
    """How much the arm hides the object in one view, from the noise-free render layers.

    Attributes:
        robot_pixels: pixels where the arm is the nearest surface (including those too close
            to return depth).
        object_pixels: pixels the object would cover with the arm absent: its depth is finite,
            within the camera's range, and not behind the table.
        object_pixels_hidden: of those, pixels where the arm is in front of the object.
        hidden_fraction: ``object_pixels_hidden / object_pixels``, 0.0 when there are none.
    """

    robot_pixels: int
    object_pixels: int
    object_pixels_hidden: int
    hidden_fraction: float

    def to_dict(self) -> dict[str, float | int]:
        """The fields by name, as plain Python numbers (for JSON and CSV rows)."""
        return {
            "robot_pixels": self.robot_pixels,
            "object_pixels": self.object_pixels,
            "object_pixels_hidden": self.object_pixels_hidden,
            "hidden_fraction": self.hidden_fraction,
        }


def occlusion_stats(layers: RenderLayers, intrinsics: CameraIntrinsics) -> OcclusionStats:
    """Count the arm's pixels and the object pixels it hides, from ``render_layers``' layers.

    Args:
        layers: the noise-free object, robot and table depth of one render.
        intrinsics: the camera that rendered them (image size and working range).
    """
    shape = (intrinsics.height_px, intrinsics.width_px)
    obj = np.asarray(layers.object_depth_m)
    robot = np.asarray(layers.robot_depth_m)
    table = np.asarray(layers.table_depth_m)
    for name, image in (("object", obj), ("robot", robot), ("table", table)):
        if image.shape != shape:
            raise ConfigError(
                f"{name}_depth_m has shape {image.shape}, the intrinsics' image is {shape}"
            )
    robot_nearest = np.isfinite(robot) & (robot < obj) & (robot < table)
    object_seen = (
        np.isfinite(obj)
        & (obj <= table)
        & (obj >= intrinsics.min_range_m)
        & (obj <= intrinsics.max_range_m)
    )
    hidden = object_seen & (robot < obj)
    n_object = int(np.count_nonzero(object_seen))
    n_hidden = int(np.count_nonzero(hidden))
    return OcclusionStats(
        robot_pixels=int(np.count_nonzero(robot_nearest)),
        object_pixels=n_object,
        object_pixels_hidden=n_hidden,
        hidden_fraction=n_hidden / n_object if n_object else 0.0,
    )
