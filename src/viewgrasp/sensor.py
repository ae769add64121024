"""What a depth camera gives: pinhole intrinsics, a depth frame with its pose, the noise model.

The camera frame follows the optical convention (x right, y down, z forward). Depth images hold
the camera-z distance in metres, with 0 where there is no return (as a RealSense reports it).
These types are shared by the simulator (which renders frames) and the explorer (which reads
them, from the simulator or from a real camera).
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass
from typing import Literal

import numpy as np
import numpy.typing as npt

from ._errors import ConfigError
from ._validate import require
from .geometry import transform_points

FloatArray = npt.NDArray[np.float64]


NoiseModel = Literal["d400", "none"]


@dataclass(frozen=True)
class CameraIntrinsics:
    """Pinhole intrinsics and working range.

    Attributes:
        width_px, height_px: image size in [px].
        fx_px, fy_px: focal lengths in [px].
        cx_px, cy_px: principal point in [px]; rays pass through integer pixel coordinates.
        min_range_m, max_range_m: depths outside [min, max] give no return, [m].
    """

    width_px: int = 640
    height_px: int = 480
    fx_px: float = 385.0
    fy_px: float = 385.0
    cx_px: float = 319.5
    cy_px: float = 239.5
    min_range_m: float = 0.175
    max_range_m: float = 3.0

    def __post_init__(self) -> None:
        for name in ("width_px", "height_px"):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, int | np.integer):
                raise ConfigError(f"{name} must be a whole number of pixels, got {value!r}")
        if self.width_px < 2 or self.height_px < 2:
            raise ConfigError(
                f"image must be at least 2x2 px, got {self.width_px}x{self.height_px}"
            )
        if not (self.fx_px > 0 and self.fy_px > 0 and math.isfinite(self.fx_px * self.fy_px)):
            raise ConfigError(
                f"focal lengths must be finite and > 0 px, got {self.fx_px}, {self.fy_px}"
            )
        if not (math.isfinite(self.cx_px) and math.isfinite(self.cy_px)):
            raise ConfigError(
                f"the principal point must be finite [px], got ({self.cx_px}, {self.cy_px})"
            )
        if not 0 <= self.min_range_m < self.max_range_m:
            raise ConfigError(
                f"need 0 <= min_range_m < max_range_m, got {self.min_range_m}, {self.max_range_m}"
            )

    @classmethod
    def realsense_d435(cls) -> CameraIntrinsics:
        """Depth stream of a D435 at 640x480: ~80 x 64 deg field of view, 0.175-3 m."""
        return cls()

    @property
    def K(self) -> FloatArray:
        """(3, 3) camera matrix."""
        return np.array(
            [[self.fx_px, 0.0, self.cx_px], [0.0, self.fy_px, self.cy_px], [0.0, 0.0, 1.0]]
        )

    @property
    def fov_deg(self) -> tuple[float, float]:
        """Horizontal and vertical field of view in [deg]."""
        h = 2 * np.degrees(np.arctan2(self.width_px / 2, self.fx_px))
        v = 2 * np.degrees(np.arctan2(self.height_px / 2, self.fy_px))
        return (float(h), float(v))


@functools.cache
@functools.lru_cache(maxsize=8)
def ray_dirs_cam(intr: CameraIntrinsics) -> FloatArray:
    """(H*W, 3) ray directions with z = 1 (so the ray parameter is the depth), row-major.

    Read-only, and computed once per intrinsics (a few cameras at most): 7 MB at 640 x 480,
    which took ~20 ms to build in the first view and several ms in each later one."""
    u, v = np.meshgrid(np.arange(intr.width_px), np.arange(intr.height_px))
    dirs = np.stack(
        [(u - intr.cx_px) / intr.fx_px, (v - intr.cy_px) / intr.fy_px, np.ones(u.shape)], axis=-1
    ).reshape(-1, 3)
    dirs.setflags(write=False)
    return dirs


@dataclass(frozen=True)
class DepthNoise:
    """Axial depth noise of an active stereo camera (RealSense D400 RMS error model).

    sigma(Z) = Z^2 * subpixel / (f_px * baseline), about 1 mm at 0.5 m with the defaults.

    Attributes:
        model: ``"d400"`` or ``"none"``.
        subpixel: stereo matching sub-pixel accuracy [px].
        baseline_m: stereo baseline [m] (D435: 50 mm).
    """

    model: NoiseModel = "d400"
    subpixel: float = 0.08
    baseline_m: float = 0.050

    def __post_init__(self) -> None:
        if self.model not in ("d400", "none"):
            raise ConfigError(f"unknown noise model {self.model!r}; valid: 'd400', 'none'")
        require(self, positive=("baseline_m",), nonnegative=("subpixel",))

    def sigma_m(self, depth_m: npt.ArrayLike, fx_px: float) -> FloatArray:
        """Standard deviation of the depth error at ``depth_m``, [m] (float32 in, float32 out)."""
        z = np.asarray(depth_m)
        if z.dtype.kind != "f":
            z = z.astype(np.float64)
        if self.model == "none":
            return np.zeros_like(z)
        sigma = z * z
        sigma *= z.dtype.type(self.subpixel / (fx_px * self.baseline_m))  # in place: same bits
        return sigma


@dataclass(frozen=True)
class DepthFrame:
    """One depth image and where it was taken.

    Attributes:
        depth_m: (H, W) float32 camera-z depth, [m]; 0 (or non-finite) means no return.
        intrinsics: the camera's intrinsics.
        T_world_cam: (4, 4) camera pose, optical frame.
    """

    depth_m: npt.NDArray[np.float32]
    intrinsics: CameraIntrinsics
    T_world_cam: FloatArray

    def valid_mask(self) -> npt.NDArray[np.bool_]:
        """(H, W) True where the pixel has a finite, positive depth."""
        d = self.depth_m
        return np.isfinite(d) & (d > 0)

    def points_cam(self) -> FloatArray:
        """(N, 3) back-projected valid pixels, camera frame, [m]."""
        mask = self.valid_mask().reshape(-1)
        dirs = ray_dirs_cam(self.intrinsics)[mask]
        return dirs * self.depth_m.reshape(-1)[mask, None].astype(np.float64)

    def points_world(self) -> FloatArray:
        """(N, 3) back-projected valid pixels, world frame, [m]."""
        return transform_points(self.T_world_cam, self.points_cam())

