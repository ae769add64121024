"""How much of the object the robot hid in one image, from the render's noise-free layers (truth).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .._errors import ConfigError
from ..sensor import CameraIntrinsics
from .depth_camera import RenderLayers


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

