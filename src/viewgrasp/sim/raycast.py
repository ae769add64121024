"""Ray casting of the simulator's scene: the object meshes, the analytic table and the arm's links.

The object is ray cast with Open3D's ``RaycastingScene``; the table is the plane z = 0 over a
finite rectangle, intersected in closed form. Only the rays inside the image rectangle of the
meshes' bounding box are cast: a ray that misses the box cannot hit a mesh, so the image is exact
and the cast, the costly part, shrinks to the part of the image the object can cover.

Occluders (the robot arm's link meshes, world frame, a new pose every view) are drawn into the
same image by scan conversion (``rasterize``: a few thousand large triangles over tens of
thousands of pixels; 2.7 times less CPU than casting their pixels, the ray cast below
included), clipped at the near plane z = ``OCCLUDER_NEAR_PLANE_M`` (camera frame): occluder
geometry closer to the camera than it is ignored, as by a renderer's near clip plane. The few
pixels the scan leaves undecided (on a triangle's edge, at a range limit or at the near plane)
are ray cast, with rays starting on the near plane, in one ``RaycastingScene`` of the occluders
that may cover them, so every pixel's coverage and range are decided as the ray caster decides
them. The observed depth is the nearest of scene meshes, table and
occluders, so an occluder closer than ``min_range_m`` gives no return and hides what lies behind
it. ``DepthCamera.render_layers`` also returns the noise-free depth of each layer.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import numpy.typing as npt
import trimesh

from .._o3d import o3d
from ..geometry import CLOSED_OUTWARD, invert_pose, transform_points
from ..sensor import CameraIntrinsics, ray_dirs_cam
from ..workspace import TableSpec
from .rasterize import rasterize_depth

FloatArray = npt.NDArray[np.float64]


#: Near clip plane of the occluder cast: camera-frame z, [m]. Occluder geometry closer to the
#: camera than this is ignored (it lies far inside ``min_range_m`` anyway).
OCCLUDER_NEAR_PLANE_M = 0.01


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
    d_world = ray_dirs_cam(intr)[idx] @ R.T
    rays = np.empty((len(idx), 6), dtype=np.float32)
    rays[:, :3] = eye + near_m * d_world if near_m else eye
    rays[:, 3:] = d_world
    t_hit = scene.cast_rays(o3d.core.Tensor(rays), nthreads=nthreads)["t_hit"].numpy()
    return t_hit + np.float32(near_m) if near_m else t_hit


def cast_occluders(
    occluders: Sequence[trimesh.Trimesh],
    T_world_cam: FloatArray,
    intr: CameraIntrinsics,
    *,
    nthreads: int = 0,
    near_m: float = OCCLUDER_NEAR_PLANE_M,
) -> tuple[npt.NDArray[np.intp], npt.NDArray[np.float32]]:
    """Camera-z depth of the occluders wherever they are seen (see the module doc). A mesh
    whose ``metadata[CLOSED_OUTWARD]`` is True has its back faces skipped.

    Returns:
        (K,) flat (row-major) indices of the pixels an occluder covers, and their (K,) float32
        depths, [m]; pixels not listed see no occluder.
    """
    meshes = [m for m in occluders if len(m.faces) > 0]
    if not meshes:
        return np.zeros(0, dtype=np.intp), np.zeros(0, dtype=np.float32)
    T_cam_world = invert_pose(T_world_cam)
    meshes_cam = [(transform_points(T_cam_world, np.asarray(m.vertices)), m.faces) for m in meshes]
    closed = [m.metadata.get(CLOSED_OUTWARD) is True for m in meshes]
    raster = rasterize_depth(meshes_cam, intr, near_m=near_m, closed=closed)
    depth = raster.depth_m
    (uncertain,) = np.nonzero(raster.uncertain)
    if len(uncertain):
        # Only the meshes that may cover those pixels: a ray's hit on a triangle does not
        # depend on what else is in the scene (the same bits as a scene of all the meshes,
        # checked on 5,358 uncertain rays of 175 arm views), and the scene is built per view.
        needed = [m for m, need in zip(meshes, raster.meshes_at_uncertain, strict=True) if need]
        scene = _raycasting_scene(needed)
        depth[uncertain] = _cast_pixels(scene, T_world_cam, intr, uncertain, nthreads, near_m)
    idx = np.flatnonzero(np.isfinite(depth))
    return idx, depth[idx]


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
        # Open3D builds the scene's BVH at its first query: one ray here, so that the build is
        # part of making the scene, not of the first view's render.
        self._scene.cast_rays(o3d.core.Tensor(np.zeros((1, 6), dtype=np.float32)), nthreads=1)
        corners = [_box_corners(mesh.bounds) for mesh in self.meshes_world]
        self._bbox_corners_world = np.vstack(corners) if corners else np.zeros((0, 3))

    def __getstate__(self) -> dict[str, Any]:
        """A pickle holds the meshes; Open3D's scene (which cannot be pickled) is built again."""
        state = self.__dict__.copy()
        del state["_scene"]
        return state

    def __setstate__(self, state: dict[str, Any]) -> None:
        self.__dict__.update(state)
        self._scene = _raycasting_scene(self.meshes_world)

    def cast_depth(
        self, T_world_cam: FloatArray, intr: CameraIntrinsics, *, nthreads: int = 0
    ) -> npt.NDArray[np.float32]:
        """(H, W) float32 noise-free camera-z depth, [m], ``inf`` where nothing is hit."""
        cast = self.cast_layers(T_world_cam, intr, nthreads=nthreads)
        flat = cast.depth_m.reshape(-1)  # a view: writes go into depth
        flat[cast.mesh_idx] = np.minimum(flat[cast.mesh_idx], cast.mesh_t_hit)
        return cast.depth_m

    def cast_layers(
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
