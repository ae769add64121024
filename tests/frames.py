"""Depth frames that no viewgrasp code rendered: a box on a table, by numpy slab tests, saved as
a RealSense-style 16-bit PNG in millimetres."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import numpy.typing as npt
from PIL import Image

from viewgrasp.geometry import look_at

K = np.array([[385.0, 0.0, 319.5], [0.0, 385.0, 239.5], [0.0, 0.0, 1.0]])
W, H = 640, 480
BOX_LO = np.array([0.275, -0.015, 0.0])  # a 5 x 3 x 12 cm box standing on the table
BOX_HI = np.array([0.325, 0.015, 0.12])
HOME = look_at(np.array([0.14, 0.0, 0.94]), np.array([0.30, 0.0, 0.0]))


def render_box_mm(
    T_world_cam: npt.NDArray[np.float64],
) -> tuple[npt.NDArray[np.uint16], npt.NDArray[np.bool_]]:
    """(H, W) uint16 depth in millimetres of the box and a 1.2 x 1.2 m table, by slab tests, and
    the (H, W) mask of the pixels that see the box.

    Camera-z depth: each ray is R (u', v', 1), so its parameter at a hit is the depth. No
    viewgrasp code is used: this stands in for a frame from a real camera.
    """
    u, v = np.meshgrid(np.arange(W), np.arange(H))
    d_cam = np.stack([(u - K[0, 2]) / K[0, 0], (v - K[1, 2]) / K[1, 1], np.ones(u.shape)], -1)
    d = d_cam.reshape(-1, 3) @ T_world_cam[:3, :3].T
    eye = T_world_cam[:3, 3]
    with np.errstate(divide="ignore", invalid="ignore"):
        t_table = -eye[2] / d[:, 2]
        hit = eye + t_table[:, None] * d
        on_table = (t_table > 0) & (np.abs(hit[:, 0] - 0.3) < 0.6) & (np.abs(hit[:, 1]) < 0.6)
        t_table = np.where(on_table, t_table, np.inf)
        t0 = (BOX_LO - eye) / d
        t1 = (BOX_HI - eye) / d
    t_near = np.nanmax(np.minimum(t0, t1), axis=1)
    t_far = np.nanmin(np.maximum(t0, t1), axis=1)
    t_box = np.where((t_near <= t_far) & (t_near > 0), t_near, np.inf)
    t = np.minimum(t_table, t_box).reshape(H, W)
    t[(t < 0.175) | (t > 3.0)] = 0.0  # the D435's range; no return is 0
    on_box = (t_box < t_table).reshape(H, W)
    return np.round(np.where(np.isfinite(t), t, 0.0) * 1000.0).astype(np.uint16), on_box


def write_png(path: Path, depth_mm: npt.NDArray[np.uint16]) -> Path:
    Image.fromarray(depth_mm).save(path)  # 16-bit greyscale, as RealSense tools save depth
    return path


def read_png(path: Path) -> npt.NDArray[np.uint16]:
    return np.asarray(Image.open(path), dtype=np.uint16)
