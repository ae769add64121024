"""A simulated pinhole depth camera (RealSense-D435-like), rendered by ray casting.

The camera frame follows the optical convention (x right, y down, z forward). Depth images hold
the camera-z distance in metres, with 0 where there is no return (as a RealSense reports it).
The object is ray cast with Open3D's ``RaycastingScene``; the table is the plane z = 0 over a
finite rectangle, intersected in closed form. Only the rays inside the image rectangle of the
meshes' bounding box are cast: a ray that misses the box cannot hit a mesh, so the image is exact
and the cast, the costly part, shrinks to the part of the image the object can cover.

Occluders (the robot arm's link meshes, world frame, a new pose every view) are cast into the same
image: one ``RaycastingScene`` per render holds all of them, and only the rays inside the union of
the per-link image windows are cast. A link wholly in front of the near plane z =
``OCCLUDER_NEAR_PLANE_M`` (camera frame) gets the rectangle of its projected vertices; a link
crossing the plane gets that of its bounding box clipped against the plane, so a link beside the
camera does not force a full-image cast; a link wholly behind the plane casts nothing. Occluder
rays start on the near plane: occluder geometry closer to the camera than it is ignored, as by a
renderer's near clip plane, and the rest is exact. The observed depth is the nearest of scene
meshes, table and occluders, so an occluder closer than ``min_range_m`` gives no return and hides
what lies behind it. The scene meshes keep their own window, so a render without occluders is
unchanged. ``DepthCamera.render_layers`` also returns the noise-free depth of each layer.
"""

from __future__ import annotations

import functools
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any, Literal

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


#: Near clip plane of the occluder cast: camera-frame z, [m]. Occluder geometry closer to the
#: camera than this is ignored (it lies far inside ``min_range_m`` anyway).
OCCLUDER_NEAR_PLANE_M = 0.01

# The 8 corners of an axis-aligned box are indexed 4 ix + 2 iy + iz; an edge joins two corners
# that differ in one bit.
_BOX_EDGES = np.array([(i, i | bit) for i in range(8) for bit in (1, 2, 4) if not i & bit])


def _box_corners(bounds: npt.ArrayLike) -> FloatArray:
    """(8, 3) corners of the axis-aligned box ``bounds`` = (lo, hi), indexed 4 ix + 2 iy + iz."""
    lo, hi = np.asarray(bounds, dtype=np.float64)
    return np.array(
        [[x, y, z] for x in (lo[0], hi[0]) for y in (lo[1], hi[1]) for z in (lo[2], hi[2])]
    )


def _window_of_points_cam(points_cam: FloatArray, intr: CameraIntrinsics) -> tuple[slice, slice]:
    """Rows and columns of the image covering the projections of (N, 3) points with z > 0, with a
    margin of one pixel (rays are cast in float32)."""
    pc = points_cam
    u = intr.fx_px * pc[:, 0] / pc[:, 2] + intr.cx_px
    v = intr.fy_px * pc[:, 1] / pc[:, 2] + intr.cy_px
    c0 = int(np.clip(np.floor(u.min()) - 1, 0, intr.width_px))
    c1 = int(np.clip(np.ceil(u.max()) + 2, 0, intr.width_px))
    r0 = int(np.clip(np.floor(v.min()) - 1, 0, intr.height_px))
    r1 = int(np.clip(np.ceil(v.max()) + 2, 0, intr.height_px))
    return (slice(r0, r1), slice(c0, c1))


def _clipped_box_window(
    corners_cam: FloatArray, intr: CameraIntrinsics, near_m: float = OCCLUDER_NEAR_PLANE_M
) -> tuple[slice, slice]:
    """Image window of the part of a box in front of the plane z = ``near_m`` (camera frame).

    The clipped box is the convex polytope whose vertices are the corners with z >= ``near_m`` and
    the intersections of the 12 edges with the plane; its image lies inside the bounding rectangle
    of their projections. Empty slices when the whole box is behind the plane.

    Args:
        corners_cam: (8, 3) box corners, camera frame, indexed as ``_box_corners`` returns them.
        intr: the camera's intrinsics.
        near_m: the near plane, [m], > 0.
    """
    z = corners_cam[:, 2]
    front = z >= near_m
    if not np.any(front):
        return (slice(0, 0), slice(0, 0))
    if np.all(front):
        return _window_of_points_cam(corners_cam, intr)
    i, j = _BOX_EDGES[:, 0], _BOX_EDGES[:, 1]
    crossing = (z[i] - near_m) * (z[j] - near_m) < 0
    i, j = i[crossing], j[crossing]
    s = (near_m - z[i]) / (z[j] - z[i])
    cut = corners_cam[i] + s[:, None] * (corners_cam[j] - corners_cam[i])
    cut[:, 2] = near_m  # exactly on the plane, whatever the rounding
    return _window_of_points_cam(np.vstack([corners_cam[front], cut]), intr)


def _raycasting_scene(meshes: Sequence[trimesh.Trimesh]) -> Any:
    """One Open3D ``RaycastingScene`` holding all the (world-frame) meshes as one geometry."""
    scene = o3d.t.geometry.RaycastingScene()
    meshes = [m for m in meshes if len(m.faces) > 0]
    if not meshes:
        return scene
    offsets = np.cumsum([0] + [len(m.vertices) for m in meshes[:-1]])
    tmesh = o3d.t.geometry.TriangleMesh()
    tmesh.vertex.positions = o3d.core.Tensor(
        np.vstack([np.asarray(m.vertices, dtype=np.float32) for m in meshes])
    )
    tmesh.triangle.indices = o3d.core.Tensor(
        np.vstack(
            [
                np.asarray(m.faces, dtype=np.int32) + np.int32(o)
                for m, o in zip(meshes, offsets, strict=True)
            ]
        )
    )
    scene.add_triangles(tmesh)
    return scene


def _cast_pixels(
    scene: Any,
    T_world_cam: FloatArray,
    intr: CameraIntrinsics,
    idx: npt.NDArray[np.intp],
    nthreads: int,
    near_m: float = 0.0,
) -> npt.NDArray[np.float32]:
    """(K,) float32 camera-z depth, [m], of the rays through the flat pixel indices ``idx`` into
    an Open3D ``RaycastingScene``, ``inf`` where they miss. With ``near_m`` > 0 the rays start on
    the plane z = ``near_m``: the direction has camera z = 1, so the depth is near_m + t_hit."""
    R, eye = T_world_cam[:3, :3], T_world_cam[:3, 3]
    d_world = _ray_dirs_cam(intr)[idx] @ R.T
    rays = np.empty((len(idx), 6), dtype=np.float32)
    rays[:, :3] = eye + near_m * d_world if near_m else eye
    rays[:, 3:] = d_world
    t_hit = scene.cast_rays(o3d.core.Tensor(rays), nthreads=nthreads)["t_hit"].numpy()
    return t_hit + np.float32(near_m) if near_m else t_hit


def _cast_occluders(
    occluders: Sequence[trimesh.Trimesh],
    T_world_cam: FloatArray,
    intr: CameraIntrinsics,
    *,
    nthreads: int = 0,
    near_m: float = OCCLUDER_NEAR_PLANE_M,
) -> tuple[npt.NDArray[np.intp], npt.NDArray[np.float32]]:
    """Camera-z depth of the occluders on the pixels inside the union of their windows.

    Returns:
        (K,) flat (row-major) pixel indices that were cast, and their (K,) float32 depths, [m],
        ``inf`` where the ray misses; pixels outside the windows see no occluder.
    """
    empty = (np.zeros(0, dtype=np.intp), np.zeros(0, dtype=np.float32))
    meshes = [m for m in occluders if len(m.faces) > 0]
    if not meshes:
        return empty
    T_cam_world = invert_pose(T_world_cam)
    mask = np.zeros((intr.height_px, intr.width_px), dtype=bool)
    for mesh in meshes:
        vertices_cam = transform_points(T_cam_world, np.asarray(mesh.vertices))
        z = vertices_cam[:, 2]
        if np.all(z < near_m):
            continue  # wholly behind the near plane
        if np.all(z >= near_m):
            # The image of the triangles lies in the hull of their projected vertices: tighter
            # than the world-frame box of a rotated link.
            rows, cols = _window_of_points_cam(vertices_cam, intr)
        else:
            rows, cols = _clipped_box_window(
                transform_points(T_cam_world, _box_corners(mesh.bounds)), intr, near_m
            )
        mask[rows, cols] = True
    idx = np.flatnonzero(mask)
    if len(idx) == 0:
        return empty
    t_hit = _cast_pixels(_raycasting_scene(meshes), T_world_cam, intr, idx, nthreads, near_m)
    return idx, t_hit


@dataclass
class _SceneCast:
    """One cast of a ``RenderScene``: the table's depth image and the meshes' hits in the window.

    Attributes:
        depth_m: (H, W) float32 table depth, [m], ``inf`` where nothing.
        mesh_idx: (K,) flat pixel indices of the window that was cast.
        mesh_t_hit: (K,) float32 mesh depth on those pixels, [m], ``inf`` where missed.
    """

    depth_m: npt.NDArray[np.float32]
    mesh_idx: npt.NDArray[np.intp]
    mesh_t_hit: npt.NDArray[np.float32]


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
        self._scene = _raycasting_scene(self.meshes_world)
        corners = [_box_corners(mesh.bounds) for mesh in self.meshes_world]
        self._bbox_corners_world = np.vstack(corners) if corners else np.zeros((0, 3))

    def cast_depth(
        self, T_world_cam: FloatArray, intr: CameraIntrinsics, *, nthreads: int = 0
    ) -> npt.NDArray[np.float32]:
        """(H, W) float32 noise-free camera-z depth, [m], ``inf`` where nothing is hit."""
        cast = self._cast(T_world_cam, intr, nthreads=nthreads)
        flat = cast.depth_m.reshape(-1)  # a view: writes go into depth
        flat[cast.mesh_idx] = np.minimum(flat[cast.mesh_idx], cast.mesh_t_hit)
        return cast.depth_m

    def _cast(
        self, T_world_cam: FloatArray, intr: CameraIntrinsics, *, nthreads: int
    ) -> _SceneCast:
        """The table's depth image and the meshes' depth inside their pixel window."""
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
        rows, cols = self._pixel_window(T_world_cam, intr)
        if not (rows.stop > rows.start and cols.stop > cols.start):
            return _SceneCast(depth, np.zeros(0, dtype=np.intp), np.zeros(0, dtype=np.float32))
        idx = (
            np.arange(rows.start, rows.stop)[:, None] * intr.width_px
            + np.arange(cols.start, cols.stop)[None, :]
        ).reshape(-1)
        t_hit = _cast_pixels(self._scene, T_world_cam, intr, idx, nthreads)
        return _SceneCast(depth, idx, t_hit)

    def _pixel_window(self, T_world_cam: FloatArray, intr: CameraIntrinsics) -> tuple[slice, slice]:
        """Rows and columns of the image that the meshes' bounding box can cover."""
        full = (slice(0, intr.height_px), slice(0, intr.width_px))
        if len(self._bbox_corners_world) == 0:
            return (slice(0, 0), slice(0, 0))
        pc = transform_points(invert_pose(T_world_cam), self._bbox_corners_world)
        if np.any(pc[:, 2] <= 1e-6):
            return full  # the box reaches behind the camera: cast everything
        return _window_of_points_cam(pc, intr)


@dataclass(frozen=True)
class RenderLayers:
    """Noise-free layers of one render, [m], ``inf`` where nothing: for the self filter and for
    occlusion statistics (the truth, never given to the explorer).

    Attributes:
        object_depth_m: (H, W) float32 depth of the scene's meshes alone (no table, no occluders).
        robot_depth_m: (H, W) float32 depth of the occluder meshes alone (geometry closer than
            ``OCCLUDER_NEAR_PLANE_M`` ignored).
        table_depth_m: (H, W) float32 depth of the table alone.
    """

    object_depth_m: npt.NDArray[np.float32]
    robot_depth_m: npt.NDArray[np.float32]
    table_depth_m: npt.NDArray[np.float32]

    def nearest_depth_m(self) -> npt.NDArray[np.float32]:
        """(H, W) float32 noise-free depth of the nearest surface, before the range check, [m]."""
        return np.minimum(np.minimum(self.object_depth_m, self.table_depth_m), self.robot_depth_m)


@dataclass(frozen=True)
class DepthCamera:
    """A depth camera: intrinsics plus noise. ``render`` takes the generator explicitly."""

    intrinsics: CameraIntrinsics = field(default_factory=CameraIntrinsics)
    noise: DepthNoise = field(default_factory=DepthNoise)
    nthreads: int = 0

    def render(
        self,
        scene: RenderScene,
        T_world_cam: FloatArray,
        *,
        rng: np.random.Generator,
        occluders: Sequence[trimesh.Trimesh] = (),
    ) -> DepthFrame:
        """Ray cast ``scene`` and the ``occluders`` from ``T_world_cam``, add seeded depth noise.

        Args:
            scene: the object meshes and the table.
            T_world_cam: (4, 4) camera pose, optical frame.
            rng: generator of the depth noise.
            occluders: meshes in front of the scene that move every view (the robot's links),
                world frame, [m]; with none, the frame is bit-identical to the scene's alone.
        """
        return self._render(scene, T_world_cam, rng=rng, occluders=occluders, layers=False)[0]

    def render_layers(
        self,
        scene: RenderScene,
        T_world_cam: FloatArray,
        *,
        rng: np.random.Generator,
        occluders: Sequence[trimesh.Trimesh] = (),
    ) -> tuple[DepthFrame, RenderLayers]:
        """``render``, plus the noise-free depth of the object, the occluders and the table.

        The frame equals ``render``'s for the same generator state; the layers cost three (H, W)
        images more, no extra ray.
        """
        frame, layers = self._render(scene, T_world_cam, rng=rng, occluders=occluders, layers=True)
        assert layers is not None
        return frame, layers

    def _render(
        self,
        scene: RenderScene,
        T_world_cam: FloatArray,
        *,
        rng: np.random.Generator,
        occluders: Sequence[trimesh.Trimesh],
        layers: bool,
    ) -> tuple[DepthFrame, RenderLayers | None]:
        intr = self.intrinsics
        T = np.asarray(T_world_cam, dtype=np.float64)
        cast = scene._cast(T, intr, nthreads=self.nthreads)
        table = cast.depth_m.copy() if layers else cast.depth_m
        depth = cast.depth_m
        flat = depth.reshape(-1)  # a view: writes go into depth
        flat[cast.mesh_idx] = np.minimum(flat[cast.mesh_idx], cast.mesh_t_hit)
        robot_idx, robot_t_hit = _cast_occluders(occluders, T, intr, nthreads=self.nthreads)
        if len(robot_idx):
            flat[robot_idx] = np.minimum(flat[robot_idx], robot_t_hit)
        valid = np.isfinite(depth) & (depth >= intr.min_range_m) & (depth <= intr.max_range_m)
        out = np.zeros(depth.shape, dtype=np.float32)
        z = depth[valid]
        if self.noise.model != "none":
            sigma = self.noise.sigma_m(z, intr.fx_px).astype(np.float32)
            z = z + rng.standard_normal(z.shape, dtype=np.float32) * sigma
        out[valid] = z
        frame = DepthFrame(out, intr, np.array(T_world_cam, dtype=np.float64))
        if not layers:
            return frame, None

        def layer(
            idx: npt.NDArray[np.intp], t_hit: npt.NDArray[np.float32]
        ) -> npt.NDArray[np.float32]:
            image = np.full(depth.shape, np.inf, dtype=np.float32)
            image.reshape(-1)[idx] = t_hit
            return image

        return frame, RenderLayers(
            object_depth_m=layer(cast.mesh_idx, cast.mesh_t_hit),
            robot_depth_m=layer(robot_idx, robot_t_hit),
            table_depth_m=table,
        )
