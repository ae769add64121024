"""A map of the object's region that tells observed surface, free space and unknown space apart.

Every depth frame is integrated, with its camera pose, into a truncated signed distance field
(TSDF) with weights over a cube about the object, as active_grasp (Breyer et al. 2022) and vgn
do. A voxel the camera has never seen has weight 0 (**unknown**); a seen voxel whose signed
distance puts it more than ``free_margin_voxels`` voxels in front of the observed surface is
**free**; every other seen voxel is at or just behind the surface (**occupied**). Voxels more
than ``sdf_trunc_m`` behind a seen surface are never updated, so they stay unknown: the far side
of an object is unknown until a camera looks at it. Pixels with no return (0 or non-finite:
too close, too far, NaN, and the robot's own pixels, which the self filter sets to 0) carve
nothing.

Implementation: Open3D's ``UniformTSDFVolume``. Measured on one core for a 640x480 image
(``benchmarks/latency.py`` has the per-view numbers): 40^3 voxels 1.1 ms, 60^3 2.6 ms,
80^3 6.0 ms to integrate, and 0.2 / 1.5 / 4.1 ms to read the (tsdf, weight) grid back;
``VoxelBlockGrid`` at 5 mm took ~10 ms and pyoctomap's ``insertPointCloud`` ~100 ms for 20k
points. The default, 64^3 voxels over a 0.4 m cube (6.25 mm, as fine as the fusion's 4 mm leaf
allows at that cost), keeps integration and read-back near 4 ms. A numpy projection of every
voxel was slower than Open3D's loop, so Open3D it is.

The cube is placed once, at the first frame that shows the object: centred on the segmented
points' bounding box in x and y, its floor ``floor_margin_m`` below the table under them (or
below their lowest point, if lower or if no table plane was fitted). What the
map cannot hold is reported, not hidden: ``points_outside`` counts fused points that lie outside
the cube (an object larger than the cube, or one that moved).
"""

from __future__ import annotations

import copy
from dataclasses import dataclass, field
from typing import Any, Final

import numpy as np
import numpy.typing as npt

from .._errors import ConfigError, PerceptionError
from .._o3d import o3d
from .._validate import require
from ..sensor import CameraIntrinsics

FloatArray = npt.NDArray[np.float64]

#: Points per piece in ``VoxelGrid.padded_keys``: 65k rows were 3x faster than one pass over
#: 400k (the columns of a piece stay in the cache).
_KEYS_CHUNK = 65_536

#: Voxel states of ``VolumeMap.states`` and ``VolumeMap.query``.
UNKNOWN: Final = 0
FREE: Final = 1
OCCUPIED: Final = 2
#: ``query`` of a point outside the cube.
OUTSIDE: Final = -1


@dataclass(frozen=True)
class VolumeMapConfig:
    """The map's cube and how a voxel's state is read from the TSDF.

    Attributes:
        side_m: edge of the cube, [m] (objects up to ~0.3 m fit with a margin).
        resolution: voxels along each edge (edge / resolution = voxel size).
        sdf_trunc_m: truncation distance of the TSDF, [m]: voxels farther than this behind an
            observed surface are not updated (they stay unknown).
        free_margin_voxels: a seen voxel is free when the observed surface lies more than this
            many voxels behind it; closer ones are occupied (the surface and just behind it).
        floor_margin_m: the cube's floor lies this far below the first frame's lowest object
            point, [m], so that the object's foot and the table next to it are inside.
        max_depth_m: depth returns beyond this are not integrated, [m].
    """

    side_m: float = 0.40
    resolution: int = 64
    sdf_trunc_m: float = 0.02
    free_margin_voxels: float = 1.0
    floor_margin_m: float = 0.03
    max_depth_m: float = 3.0

    def __post_init__(self) -> None:
        require(
            self,
            positive=("side_m", "sdf_trunc_m", "max_depth_m"),
            nonnegative=("free_margin_voxels", "floor_margin_m"),
            integers=(("resolution", 8),),
        )
        if self.resolution > 256:
            raise ConfigError(
                f"VolumeMapConfig.resolution must be <= 256 (memory), got {self.resolution}"
            )

    @property
    def voxel_m(self) -> float:
        """Voxel edge, [m]."""
        return self.side_m / self.resolution


class VolumeMap:
    """The TSDF of one object's region (see the module doc). Use ``from_points`` to place it.

    Args:
        origin_world: (3,) the cube's corner with the smallest x, y, z, world frame, [m].
        config: size, resolution and thresholds.
    """

    def __init__(self, origin_world: npt.ArrayLike, config: VolumeMapConfig | None = None) -> None:
        self.config = config or VolumeMapConfig()
        origin = np.array(origin_world, dtype=np.float64).reshape(-1)
        if origin.shape != (3,) or not np.all(np.isfinite(origin)):
            raise PerceptionError(f"map origin must be 3 finite numbers, got {origin_world!r}")
        self.origin_world = origin
        self._volume = self._new_volume()
        self._snapshot: VoxelGrid | None = None
        self._rgbd: Any = None
        self._rgbd_shape: tuple[int, ...] = ()
        self.frames = 0

    @classmethod
    def from_points(
        cls,
        points_world: npt.ArrayLike,
        config: VolumeMapConfig | None = None,
        *,
        plane_world: tuple[float, float, float, float] | None = None,
    ) -> VolumeMap:
        """A map whose cube holds the (N, 3) object points of a first frame (see module doc).

        Args:
            points_world: (N, 3) segmented object points, world frame, [m].
            config: size and resolution.
            plane_world: the table plane (a, b, c, d) the segmentation fitted, when it did: the
                floor then goes ``floor_margin_m`` below the lower of the table under the
                points' centre and their lowest point (a first view from above may not see the
                object's foot).

        Raises:
            PerceptionError: no finite point to place the cube on.
        """
        cfg = config or VolumeMapConfig()
        pts = np.asarray(points_world, dtype=np.float64).reshape(-1, 3)
        pts = pts[np.all(np.isfinite(pts), axis=1)]
        if len(pts) == 0:
            raise PerceptionError("cannot place the map: no object point seen yet")
        lo, hi = pts.min(axis=0), pts.max(axis=0)
        centre_xy = (lo[:2] + hi[:2]) / 2.0
        floor = float(lo[2])
        if plane_world is not None and abs(plane_world[2]) > 1e-6:
            a, b, c, d = plane_world
            floor = min(floor, -(a * centre_xy[0] + b * centre_xy[1] + d) / c)
        origin = np.array([*(centre_xy - cfg.side_m / 2.0), floor - cfg.floor_margin_m])
        return cls(origin, cfg)

    @property
    def voxel_m(self) -> float:
        return self.config.voxel_m

    def __deepcopy__(self, memo: dict[int, Any]) -> VolumeMap:
        """A copy with Open3D's own copy of the TSDF (the oracle deep-copies explorers); the
        reused RGBD image is left out (the next ``integrate`` makes a new one)."""
        new = type(self).__new__(type(self))
        memo[id(self)] = new
        for name, value in self.__dict__.items():
            if name not in ("_rgbd", "_rgbd_shape"):
                new.__dict__[name] = copy.deepcopy(value, memo)
        new._rgbd, new._rgbd_shape = None, ()
        return new

    def __getstate__(self) -> dict[str, Any]:
        """A pickle holds the TSDF as its (tsdf, weight) array, which Open3D stores in float32
        (Open3D's volume and RGBD image cannot be pickled): the unpickled map is the same bit
        for bit (tests/test_volume.py)."""
        state = self.__dict__.copy()
        state["_rgbd"], state["_rgbd_shape"] = None, ()
        state["_volume"] = np.asarray(self._volume.extract_volume_tsdf(), dtype=np.float32)
        return state

    def __setstate__(self, state: dict[str, Any]) -> None:
        tsdf_weight = state.pop("_volume")
        self.__dict__.update(state)
        self._volume = self._new_volume()
        self._volume.inject_volume_tsdf(
            o3d.utility.Vector2dVector(np.asarray(tsdf_weight, dtype=np.float64))
        )

    def _new_volume(self) -> Any:
        cfg = self.config
        integration = o3d.pipelines.integration
        return integration.UniformTSDFVolume(
            length=cfg.side_m,
            resolution=cfg.resolution,
            sdf_trunc=cfg.sdf_trunc_m,
            color_type=integration.TSDFVolumeColorType.NoColor,
            origin=self.origin_world.reshape(3, 1),
        )

    def integrate(
        self,
        depth_m: npt.NDArray[np.float32],
        intrinsics: CameraIntrinsics,
        T_world_cam: FloatArray,
    ) -> None:
        """Fuse one (H, W) depth image [m] (0 or non-finite = no return: carves nothing) taken
        from ``T_world_cam`` (optical frame) into the map."""
        # No return (0, negative, NaN, -inf) is 0; +inf is caught by the truncation below.
        depth = np.array(depth_m, dtype=np.float32)
        depth[~(depth > 0)] = 0.0
        intr = intrinsics
        if depth.shape != (intr.height_px, intr.width_px):
            raise PerceptionError(
                f"depth image {depth.shape} does not match the intrinsics' "
                f"{intr.height_px}x{intr.width_px}"
            )
        pinhole = o3d.camera.PinholeCameraIntrinsic(
            intr.width_px, intr.height_px, intr.fx_px, intr.fy_px, intr.cx_px, intr.cy_px
        )
        # What RGBDImage.create_from_color_and_depth(depth_scale=1, depth_trunc=max_depth_m)
        # does to a float depth image (a return at or beyond the truncation is none), in numpy
        # and compared in double as Open3D does; building the RGBD image that way copied and
        # converted a 640x480 colour image every frame (1.5-5 ms of the map's ~10 ms). The TSDF
        # has no colour, but Open3D's legacy API wants an RGBD image: one, its colour black and
        # set once, gets each frame's depth (the same TSDF bit for bit, tests/test_volume.py).
        depth[depth >= np.float64(self.config.max_depth_m)] = 0.0
        if self._rgbd is None or self._rgbd_shape != depth.shape:
            self._rgbd = o3d.geometry.RGBDImage()
            self._rgbd.color = o3d.geometry.Image(np.zeros((*depth.shape, 3), dtype=np.uint8))
            self._rgbd_shape = depth.shape
        rgbd = self._rgbd
        rgbd.depth = o3d.geometry.Image(depth)
        T_cam_world = np.linalg.inv(np.asarray(T_world_cam, dtype=np.float64))
        self._volume.integrate(rgbd, pinhole, T_cam_world)
        self._snapshot = None
        self.frames += 1

    def grid(self) -> VoxelGrid:
        """The map now, as an immutable snapshot (read back once per frame)."""
        if self._snapshot is None:
            # Open3D's (R^3, 2) float64 tsdf in [-1, 1] and weight, channel by channel: the
            # tsdf in float32 times the truncation (in float32), NaN where the weight is 0. The
            # plain np.where over an (R, R, R, 2) float32 copy and a float32 copy of its result
            # took 2.0 ms a frame here, this 1.1 (the same bits: tests/test_volume.py). Open3D
            # 0.20 orders voxels z fastest (index z + y R + x R^2; checked on a box), so the
            # reshape is indexed [ix, iy, iz].
            R = self.config.resolution
            flat = np.asarray(self._volume.extract_volume_tsdf())
            sdf_m = flat[:, 0].astype(np.float32)
            sdf_m *= self.config.sdf_trunc_m
            sdf_m[~(flat[:, 1].astype(np.float32) > 0)] = np.nan
            self._snapshot = VoxelGrid(
                self.origin_world,
                self.voxel_m,
                sdf_m.reshape(R, R, R),
                free_margin_m=self.config.free_margin_voxels * self.voxel_m,
                frames=self.frames,
            )
        return self._snapshot


@dataclass(frozen=True, eq=False)
class VoxelGrid:
    """The map at one moment: what detectors and planners receive.

    Attributes:
        origin_world: (3,) the cube's lowest corner, world frame, [m].
        voxel_m: voxel edge, [m].
        sdf_m: (R, R, R) float32 signed distance from each voxel centre to the observed surface,
            [m], positive in front of it, clipped to +-``sdf_trunc_m``; NaN where unseen;
            indexed [ix, iy, iz] (read-only).
        free_margin_m: a seen voxel with ``sdf_m`` above this is ``FREE``, else ``OCCUPIED``.
        frames: depth frames integrated so far.
    """

    origin_world: FloatArray
    voxel_m: float
    sdf_m: npt.NDArray[np.float32]
    free_margin_m: float = 0.0
    frames: int = 0

    def __post_init__(self) -> None:
        origin = np.array(self.origin_world, dtype=np.float64).reshape(-1)
        sdf = np.array(self.sdf_m, dtype=np.float32)
        if origin.shape != (3,) or sdf.ndim != 3 or not self.voxel_m > 0:
            raise PerceptionError(
                "VoxelGrid needs a (3,) origin, a voxel size > 0 and an (R, R, R) distance array,"
                f" got {origin.shape}, {self.voxel_m}, {sdf.shape}"
            )
        # UNKNOWN 0 (NaN: neither comparison holds), FREE 1, OCCUPIED 2, from the two masks'
        # bytes (masked assignments into a full array took 0.4 ms of the map's ~6 ms, 0.06 so;
        # tests/test_volume.py checks the values against those constants).
        occupied = (sdf <= self.free_margin_m).view(np.int8)
        states = (sdf > self.free_margin_m).view(np.int8)
        states += occupied
        states += occupied
        for array in (origin, sdf, states):
            array.setflags(write=False)
        object.__setattr__(self, "origin_world", origin)
        object.__setattr__(self, "sdf_m", sdf)
        object.__setattr__(self, "states", states)
        object.__setattr__(self, "_padded", {})

    #: (R, R, R) int8 ``UNKNOWN`` / ``FREE`` / ``OCCUPIED`` per voxel (read-only).
    states: npt.NDArray[np.int8] = field(init=False, repr=False)
    #: The grids with one voxel of border (sdf NaN, state ``OUTSIDE``), flat, built on first
    #: use: a point's value is then one clipped index and one gather, no inside mask.
    _padded: dict[str, npt.NDArray[Any]] = field(init=False, repr=False)

    def __getstate__(self) -> dict[str, Any]:
        # The padded grids are rebuilt on first use: not worth their megabyte in a pickle.
        return {k: v for k, v in self.__dict__.items() if k != "_padded"}

    def __setstate__(self, state: dict[str, Any]) -> None:
        self.__dict__.update(state, _padded={})

    def _padded_flat(self, name: str) -> npt.NDArray[Any]:
        if name not in self._padded:
            # np.full and a slice, not np.pad (1.1 ms against 0.2 for the float32 grid).
            inner = self.sdf_m if name == "sdf_m" else self.states
            border = np.nan if name == "sdf_m" else OUTSIDE
            padded = np.full(self.padded_shape, border, dtype=inner.dtype)
            padded[1:-1, 1:-1, 1:-1] = inner
            flat = padded.reshape(-1)
            flat.setflags(write=False)
            self._padded[name] = flat
        return self._padded[name]

    def padded_keys(self, points_world: npt.ArrayLike) -> npt.NDArray[np.int64]:
        """(N,) flat index of each (N, 3) world point's voxel in the grid with a one-voxel
        border: the same key for points in the same voxel; every point outside the cube falls
        on the border (the voxel index of ``voxel_index``, each axis clipped to [-1, R])."""
        pts = np.asarray(points_world, dtype=np.float64).reshape(-1, 3)
        if len(pts) <= _KEYS_CHUNK:
            return self.padded_keys_xyz(pts[:, 0], pts[:, 1], pts[:, 2])
        keys = np.empty(len(pts), dtype=np.int64)
        for s in range(0, len(pts), _KEYS_CHUNK):  # in pieces that stay in the cache
            rows = pts[s : s + _KEYS_CHUNK]
            keys[s : s + _KEYS_CHUNK] = self.padded_keys_xyz(rows[:, 0], rows[:, 1], rows[:, 2])
        return keys

    def padded_keys_xyz(
        self,
        x_world: npt.ArrayLike,
        y_world: npt.ArrayLike,
        z_world: npt.ArrayLike,
        *,
        overwrite: bool = False,
    ) -> npt.NDArray[np.int64]:
        """``padded_keys`` of points given as three same-shape arrays of world coordinates (any
        shape; the keys have it): for samples built axis by axis, whose contiguous columns
        make this about twice as fast as the (N, 3) rows (measured on 65k points).
        ``overwrite``: the three are float64 arrays the caller no longer needs, computed in."""
        key: FloatArray | None = None
        _, ny, nz = self.padded_shape
        weights = (ny * nz, nz, 1)
        columns = (x_world, y_world, z_world)
        for axis, (column, weight) in enumerate(zip(columns, weights, strict=True)):
            if overwrite:
                q = np.asarray(column)
                q -= self.origin_world[axis]
            else:
                q = np.asarray(column, dtype=np.float64) - self.origin_world[axis]
            q /= self.voxel_m
            np.floor(q, out=q)  # voxel_index's index, as floats (exact integers)
            # Clipped to [-1, R]; fmax/fmin send NaN to the border too. Weighted row-major and
            # shifted into the padded grid (by the weights' sum, once): integers below 2**53,
            # so the key is exact whatever the order of the sum.
            np.fmax(q, -1.0, out=q)
            np.fmin(q, float(self.states.shape[axis]), out=q)
            if weight != 1:
                q *= float(weight)
            key = q if key is None else np.add(key, q, out=key)
        assert key is not None
        key += float(sum(weights))
        return key.astype(np.int64)

    @property
    def padded_shape(self) -> tuple[int, int, int]:
        """Shape of the grid with its one-voxel border, which ``padded_keys`` index (flat)."""
        nx, ny, nz = self.states.shape
        return (nx + 2, ny + 2, nz + 2)

    def unpadded(self, flat: npt.NDArray[Any]) -> npt.NDArray[Any]:
        """The (R, R, R) inner part (a view) of a flat array over the padded grid."""
        return flat.reshape(self.padded_shape)[1:-1, 1:-1, 1:-1]

    def sdf_nearest(self, points_world: npt.ArrayLike) -> npt.NDArray[np.float32]:
        """(N,) ``sdf_m`` of the voxel holding each (N, 3) world point (no interpolation); NaN
        where that voxel is unseen or the point is outside the cube."""
        return self.sdf_nearest_keys(self.padded_keys(points_world))

    def sdf_nearest_keys(self, keys: npt.NDArray[np.int64]) -> npt.NDArray[np.float32]:
        """``sdf_nearest`` of the points whose ``padded_keys`` are ``keys``."""
        return self._padded_flat("sdf_m")[keys]

    @property
    def resolution(self) -> int:
        return int(self.states.shape[0])

    def voxel_index(
        self, points_world: npt.ArrayLike
    ) -> tuple[npt.NDArray[np.int64], npt.NDArray[np.bool_]]:
        """(N, 3) voxel indices of (N, 3) world points and (N,) whether each is inside the cube."""
        pts = np.asarray(points_world, dtype=np.float64).reshape(-1, 3)
        idx = np.floor((pts - self.origin_world) / self.voxel_m).astype(np.int64)
        # Per axis: the same test as np.all over (N, 3), without the (N, 3) temporaries.
        inside = np.ones(len(idx), dtype=bool)
        for axis, size in enumerate(self.states.shape):
            column = idx[:, axis]
            inside &= (column >= 0) & (column < size)
        return idx, inside

    def padded_states(self) -> npt.NDArray[np.int8]:
        """``states`` with its one-voxel border (``OUTSIDE``), flat: what ``padded_keys`` index
        (read-only)."""
        return self._padded_flat("states")

    def query(self, points_world: npt.ArrayLike) -> npt.NDArray[np.int8]:
        """(N,) state of the voxel holding each (N, 3) world point; ``OUTSIDE`` beyond the cube."""
        return self.padded_states()[self.padded_keys(points_world)]

    def sdf_at(self, points_world: npt.ArrayLike) -> FloatArray:
        """(N,) signed distance to the observed surface at (N, 3) world points, [m], trilinear
        between the seen voxel centres around each point; NaN where the point's own voxel is
        unseen (unknown space), ``+inf`` outside the cube (the cube holds the object)."""
        pts = np.asarray(points_world, dtype=np.float64).reshape(-1, 3)
        nx, ny, nz = self.sdf_m.shape
        out = np.full(len(pts), np.inf)
        g = (pts - self.origin_world) / self.voxel_m
        own = np.floor(g)
        inside = np.ones(len(pts), dtype=bool)
        for axis, size in enumerate((nx, ny, nz)):
            inside &= (own[:, axis] >= 0) & (own[:, axis] < size)
        if not np.any(inside):
            return out
        sdf = self.sdf_m.reshape(-1)
        every = bool(inside.all())  # the usual case: no masked copies
        g = (g if every else g[inside]) - 0.5
        own = (own if every else own[inside]).astype(np.int64)
        seen = ~np.isnan(sdf[(own[:, 0] * ny + own[:, 1]) * nz + own[:, 2]])
        lo = np.floor(g)
        f = g - lo
        lo = lo.astype(np.int64)
        corner = [
            [np.minimum(np.maximum(lo[:, a] + d, 0), n - 1) for d in (0, 1)]
            for a, n in enumerate((nx, ny, nz))
        ]
        share = [[1 - f[:, a], f[:, a]] for a in range(3)]
        flat = np.empty((8, len(g)), dtype=np.int64)
        w = np.empty((8, len(g)))
        k = 0
        for dx in (0, 1):
            for dy in (0, 1):
                row = (corner[0][dx] * ny + corner[1][dy]) * nz
                wxy = share[0][dx] * share[1][dy]
                for dz in (0, 1):
                    np.add(row, corner[2][dz], out=flat[k])
                    np.multiply(wxy, share[2][dz], out=w[k])
                    k += 1
        v = sdf[flat].astype(np.float64)
        ok = ~np.isnan(v)
        v[~ok] = 0.0
        w_seen = np.where(ok, w, 0.0)
        v *= w
        # Unseen corners add +0.0 (w >= 0), which leaves every sum as it was: a sum that starts
        # at +0.0 never becomes -0.0. The same bits as adding only the seen corners, corner by
        # corner in the same order (one gather of all 8 corners: 1.5x faster than a gather
        # and its temporaries per corner, measured on the swept volumes of 40 episode views).
        total = np.zeros(len(g))
        weight = np.zeros(len(g))
        for k in range(8):
            total += v[k]
            weight += w_seen[k]
        value = np.where(seen & (weight > 0), total / np.maximum(weight, 1e-12), np.nan)
        out[inside] = value
        return out

    def counts(self) -> dict[str, int]:
        """Voxels per state (JSON-ready)."""
        return {
            "unknown": int(np.count_nonzero(self.states == UNKNOWN)),
            "free": int(np.count_nonzero(self.states == FREE)),
            "occupied": int(np.count_nonzero(self.states == OCCUPIED)),
        }

    def points_outside(self, points_world: npt.ArrayLike) -> int:
        """How many of the (N, 3) points lie outside the cube."""
        return int(np.count_nonzero(~self.voxel_index(points_world)[1]))

    def centers_world(self, mask: npt.NDArray[np.bool_]) -> FloatArray:
        """(K, 3) centres of the voxels where the (R, R, R) ``mask`` is True, world frame."""
        return self.origin_world + (np.argwhere(mask) + 0.5) * self.voxel_m

    def padded_centers_world(self, flat: npt.NDArray[np.bool_]) -> FloatArray:
        """``centers_world`` of a flat mask over the padded grid (``padded_keys``) that is
        False on the border: the same centres in the same order, without the inner copy."""
        ijk = np.column_stack(np.unravel_index(np.flatnonzero(flat), self.padded_shape)) - 1
        return self.origin_world + (ijk + 0.5) * self.voxel_m
