"""A simulated pinhole depth camera (RealSense-D435-like), rendered by ray casting.

The camera frame follows the optical convention (x right, y down, z forward). Depth images hold
the camera-z distance in metres, with 0 where there is no return (as a RealSense reports it).
The object is ray cast with Open3D's ``RaycastingScene``; the table is the plane z = 0 over a
finite rectangle, intersected in closed form. Only the rays inside the image rectangle of the
meshes' bounding box are cast: a ray that misses the box cannot hit a mesh, so the image is exact
and the cast, the costly part, shrinks to the part of the image the object can cover.
"""

from __future__ import annotations

import functools
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Literal

import numpy as np
import numpy.typing as npt
import trimesh

from ._errors import ConfigError
from ._o3d import o3d
from .geometry import invert_pose, transform_points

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
        if not (self.fx_px > 0 and self.fy_px > 0):
            raise ConfigError(f"focal lengths must be > 0 px, got {self.fx_px}, {self.fy_px}")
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
def _ray_dirs_cam(intr: CameraIntrinsics) -> FloatArray:
    """(H*W, 3) ray directions with z = 1 (so the ray parameter is the depth), row-major."""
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
        if not (self.subpixel >= 0 and self.baseline_m > 0):
            raise ConfigError("noise needs subpixel >= 0 and baseline_m > 0")

    def sigma_m(self, depth_m: npt.ArrayLike, fx_px: float) -> FloatArray:
        """Standard deviation of the depth error at ``depth_m``, [m] (float32 in, float32 out)."""
        z = np.asarray(depth_m)
        if z.dtype.kind != "f":
            z = z.astype(np.float64)
        if self.model == "none":
            return np.zeros_like(z)
        return z * z * z.dtype.type(self.subpixel / (fx_px * self.baseline_m))


@dataclass(frozen=True)
class TableSpec:
    """The support plane z = ``z_m`` over an axis-aligned rectangle, world frame, [m]."""

    z_m: float = 0.0
    x_range_m: tuple[float, float] = (-0.3, 0.9)
    y_range_m: tuple[float, float] = (-0.6, 0.6)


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
        dirs = _ray_dirs_cam(self.intrinsics)[mask]
        return dirs * self.depth_m.reshape(-1)[mask, None].astype(np.float64)

    def points_world(self) -> FloatArray:
        """(N, 3) back-projected valid pixels, world frame, [m]."""
        return transform_points(self.T_world_cam, self.points_cam())


@dataclass
class RenderScene:
    """Meshes to ray cast (world frame) plus the analytic table.

    Attributes:
        meshes_world: triangle meshes already in the world frame, [m].
        table: the support plane, or None for none.
    """

    meshes_world: Sequence[trimesh.Trimesh]
    table: TableSpec | None = field(default_factory=TableSpec)

    def __post_init__(self) -> None:
        self._scene = o3d.t.geometry.RaycastingScene()
        corners = []
        for mesh in self.meshes_world:
            tmesh = o3d.t.geometry.TriangleMesh()
            tmesh.vertex.positions = o3d.core.Tensor(np.asarray(mesh.vertices, dtype=np.float32))
            tmesh.triangle.indices = o3d.core.Tensor(np.asarray(mesh.faces, dtype=np.int32))
            self._scene.add_triangles(tmesh)
            lo, hi = mesh.bounds
            corners.append(
                np.array(
                    [
                        [x, y, z]
                        for x in (lo[0], hi[0])
                        for y in (lo[1], hi[1])
                        for z in (lo[2], hi[2])
                    ]
                )
            )
        self._bbox_corners_world = np.vstack(corners) if corners else np.zeros((0, 3))

    def cast_depth(
        self, T_world_cam: FloatArray, intr: CameraIntrinsics, *, nthreads: int = 0
    ) -> npt.NDArray[np.float32]:
        """(H, W) float32 noise-free camera-z depth, [m], ``inf`` where nothing is hit."""
        dirs_cam = _ray_dirs_cam(intr)
        R, eye = T_world_cam[:3, :3], T_world_cam[:3, 3]
        H, W = intr.height_px, intr.width_px
        depth = np.full((H, W), np.inf, dtype=np.float32)
        if self.table is not None:
            # A ray's world direction is R @ (u', v', 1) with u' = (u - cx) / fx: each component
            # is a sum of a row term and a column term, so the plane hit is computed on the
            # (H, W) grid by broadcasting, in float32, without forming the (H*W, 3) rays.
            du = ((np.arange(W) - intr.cx_px) / intr.fx_px).astype(np.float32)
            dv = ((np.arange(H) - intr.cy_px) / intr.fy_px).astype(np.float32)

            def world_dir(axis: int) -> npt.NDArray[np.float32]:
                r = R[axis].astype(np.float32)
                return (r[0] * du)[None, :] + (r[1] * dv + r[2])[:, None]

            with np.errstate(divide="ignore", invalid="ignore"):
                t = np.float32(self.table.z_m - eye[2]) / world_dir(2)
                x = np.float32(eye[0]) + t * world_dir(0)
                y = np.float32(eye[1]) + t * world_dir(1)
            (x0, x1), (y0, y1) = self.table.x_range_m, self.table.y_range_m
            hit = (t > 0) & (x >= x0) & (x <= x1) & (y >= y0) & (y <= y1)
            depth[hit] = t[hit]
        flat = depth.reshape(-1)  # a view: writes go into depth
        rows, cols = self._pixel_window(T_world_cam, intr)
        if rows.stop > rows.start and cols.stop > cols.start:
            idx = (
                np.arange(rows.start, rows.stop)[:, None] * intr.width_px
                + np.arange(cols.start, cols.stop)[None, :]
            ).reshape(-1)
            d_world = dirs_cam[idx] @ R.T
            rays = np.empty((len(idx), 6), dtype=np.float32)
            rays[:, :3] = eye
            rays[:, 3:] = d_world
            t_hit = self._scene.cast_rays(o3d.core.Tensor(rays), nthreads=nthreads)["t_hit"].numpy()
            flat[idx] = np.minimum(flat[idx], t_hit)
        return depth

    def _pixel_window(self, T_world_cam: FloatArray, intr: CameraIntrinsics) -> tuple[slice, slice]:
        """Rows and columns of the image that the meshes' bounding box can cover."""
        full = (slice(0, intr.height_px), slice(0, intr.width_px))
        if len(self._bbox_corners_world) == 0:
            return (slice(0, 0), slice(0, 0))
        pc = transform_points(invert_pose(T_world_cam), self._bbox_corners_world)
        if np.any(pc[:, 2] <= 1e-6):
            return full  # the box reaches behind the camera: cast everything
        u = intr.fx_px * pc[:, 0] / pc[:, 2] + intr.cx_px
        v = intr.fy_px * pc[:, 1] / pc[:, 2] + intr.cy_px
        c0 = int(np.clip(np.floor(u.min()) - 1, 0, intr.width_px))
        c1 = int(np.clip(np.ceil(u.max()) + 2, 0, intr.width_px))
        r0 = int(np.clip(np.floor(v.min()) - 1, 0, intr.height_px))
        r1 = int(np.clip(np.ceil(v.max()) + 2, 0, intr.height_px))
        return (slice(r0, r1), slice(c0, c1))


@dataclass(frozen=True)
class DepthCamera:
    """A depth camera: intrinsics plus noise. ``render`` takes the generator explicitly."""

    intrinsics: CameraIntrinsics = field(default_factory=CameraIntrinsics)
    noise: DepthNoise = field(default_factory=DepthNoise)
    nthreads: int = 0

    def render(
        self, scene: RenderScene, T_world_cam: FloatArray, *, rng: np.random.Generator
    ) -> DepthFrame:
        """Ray cast ``scene`` from ``T_world_cam`` and add seeded depth noise."""
        intr = self.intrinsics
        depth = scene.cast_depth(
            np.asarray(T_world_cam, dtype=np.float64), intr, nthreads=self.nthreads
        )
        valid = np.isfinite(depth) & (depth >= intr.min_range_m) & (depth <= intr.max_range_m)
        out = np.zeros(depth.shape, dtype=np.float32)
        z = depth[valid]
        if self.noise.model != "none":
            sigma = self.noise.sigma_m(z, intr.fx_px).astype(np.float32)
            z = z + rng.standard_normal(z.shape, dtype=np.float32) * sigma
        out[valid] = z
        return DepthFrame(out, intr, np.array(T_world_cam, dtype=np.float64))
