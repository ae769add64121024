"""The simulated depth camera (RealSense-D435-like): a ray cast of scene and arm, plus noise.

The observed depth is the nearest of scene meshes, table and occluders (the arm's links), so an
occluder closer than ``min_range_m`` gives no return and hides what lies behind it.
``DepthCamera.render_layers`` also returns the noise-free depth of each layer (the truth, for the
self filter's model depth and the occlusion statistics; never given to the explorer).
"""

from __future__ import annotations

import hashlib
import math
import time
from collections.abc import Sequence
from dataclasses import dataclass, field, replace
from typing import Final

import numpy as np
import numpy.typing as npt
import trimesh

from .._errors import ConfigError
from ..perception.self_filter import SelfFilterConfig, robot_pixel_mask
from ..sensor import CameraIntrinsics, DepthFrame, DepthNoise, ray_dirs_cam
from .raycast import RenderScene, cast_occluders

FloatArray = npt.NDArray[np.float64]

#: The RealSense D435's default depth unit (z16 frames count millimetres), [m].
D435_DEPTH_UNIT_M: Final = 0.001


@dataclass(frozen=True)
class RenderLayers:
    """Noise-free layers of one render, [m], ``inf`` where nothing: for the self filter and for
    occlusion statistics (the truth, never given to the explorer).

    Attributes:
        object_depth_m: (H, W) float32 depth of the scene's meshes alone (no table, no occluders).
        robot_depth_m: (H, W) float32 depth of the occluder meshes alone (geometry closer than
            ``OCCLUDER_NEAR_PLANE_M`` ignored).
        table_depth_m: (H, W) float32 depth of the table alone.
        robot_ms: time this render spent on the robot: casting its links, merging them into
            the image and (``render_with_robot``) finding its pixels, [ms]. That is what a real
            robot's self filter computes per frame from its joint states; the rest of the
            render is the simulated camera's work.
    """

    object_depth_m: npt.NDArray[np.float32]
    robot_depth_m: npt.NDArray[np.float32]
    table_depth_m: npt.NDArray[np.float32]
    robot_ms: float = 0.0

    def nearest_depth_m(self) -> npt.NDArray[np.float32]:
        """(H, W) float32 noise-free depth of the nearest surface, before the range check, [m]."""
        return np.minimum(np.minimum(self.object_depth_m, self.table_depth_m), self.robot_depth_m)


#: Flat pixel indices of an image and the depths cast there, [m] (``inf``: missed).
_Cast = tuple[npt.NDArray[np.intp], npt.NDArray[np.float32]]


def _merge_casts(first: _Cast, second: _Cast, size: int) -> _Cast:
    """Two casts of the same image as one: every pixel either cast, the nearer depth."""
    if not len(second[0]):
        return first
    image = np.full(size, np.inf, dtype=np.float32)
    image[first[0]] = first[1]
    image[second[0]] = np.minimum(image[second[0]], second[1])
    cast = np.zeros(size, dtype=bool)
    cast[first[0]] = True
    cast[second[0]] = True
    idx = np.flatnonzero(cast)
    return idx, image[idx]


@dataclass(frozen=True)
class DepthCamera:
    """A depth camera: intrinsics plus noise. ``render`` takes the generator explicitly."""

    intrinsics: CameraIntrinsics = field(default_factory=CameraIntrinsics)
    noise: DepthNoise = field(default_factory=DepthNoise)
    nthreads: int = 0
    #: Depth is reported in whole units of this, [m]; 0: the ray caster's float32 as it is. The
    #: D435 streams z16 depth in 1 mm units by default (``D435_DEPTH_UNIT_M``), and rounding
    #: there also stops the ray caster's last-bit differences between CPUs (Embree's SSE/AVX2
    #: kernels) from growing into a different episode: a pixel changes only where its depth
    #: lies within that difference of a half millimetre.
    depth_unit_m: float = D435_DEPTH_UNIT_M

    def __post_init__(self) -> None:
        if not (math.isfinite(self.depth_unit_m) and 0 <= self.depth_unit_m <= 0.01):
            raise ConfigError(
                f"depth_unit_m is in [0, 0.01] m (D435: 0.001; 0: no rounding), "
                f"got {self.depth_unit_m!r}"
            )
        ray_dirs_cam(self.intrinsics)  # the rays of every render, built with the camera
        # Casts of links rigid in the camera's frame, by their meshes (``mounted_cast``).
        object.__setattr__(self, "_mounted", {})

    def mounted_cast(self, meshes_cam: Sequence[trimesh.Trimesh]) -> _Cast | None:
        """The cast of links rigid in the camera's frame (``render_with_robot``'s
        ``mounted_meshes_cam``): flat pixel indices and depths, [m], made at the first call
        for these meshes and reused (None for none)."""
        if not meshes_cam:
            return None
        digest = hashlib.blake2b(digest_size=16)
        for mesh in meshes_cam:
            digest.update(np.ascontiguousarray(mesh.vertices, dtype=np.float64).tobytes())
            digest.update(np.ascontiguousarray(mesh.faces, dtype=np.int64).tobytes())
        key = digest.hexdigest()
        store: dict[str, _Cast] = self._mounted  # type: ignore[attr-defined]
        cached = store.get(key)
        if cached is None:
            intr, n = self.intrinsics, self.nthreads
            idx, t_hit = cast_occluders(meshes_cam, np.eye(4), intr, nthreads=n)
            idx.setflags(write=False)
            t_hit.setflags(write=False)
            cached = store[key] = (idx, t_hit)
        return cached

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

    def render_with_robot(
        self,
        scene: RenderScene,
        T_world_cam: FloatArray,
        *,
        rng: np.random.Generator,
        robot_meshes: Sequence[trimesh.Trimesh],
        self_filter: SelfFilterConfig | None = None,
        mounted_meshes_cam: Sequence[trimesh.Trimesh] = (),
    ) -> tuple[DepthFrame, RenderLayers | None, npt.NDArray[np.bool_] | None]:
        """The frame a camera on a robot returns, its layers, and the robot's own pixels as its
        self filter finds them from the robot's model depth (exact here: the simulator knows the
        joints); ``(render, None, None)`` when no link is given (a free camera).

        ``mounted_meshes_cam`` are links rigid in the camera's frame, in that frame
        (``CameraMotion.mounted_meshes_cam``): cast once per camera and reused in every view.
        """
        if not robot_meshes and not mounted_meshes_cam:
            return self.render(scene, T_world_cam, rng=rng), None, None
        frame, layers = self._render(
            scene,
            T_world_cam,
            rng=rng,
            occluders=robot_meshes,
            layers=True,
            mounted=self.mounted_cast(mounted_meshes_cam),
        )
        assert layers is not None
        t = time.perf_counter()
        mask = robot_pixel_mask(frame.depth_m, layers.robot_depth_m, self_filter)
        robot_ms = layers.robot_ms + (time.perf_counter() - t) * 1e3
        return frame, replace(layers, robot_ms=robot_ms), mask

    def _render(
        self,
        scene: RenderScene,
        T_world_cam: FloatArray,
        *,
        rng: np.random.Generator,
        occluders: Sequence[trimesh.Trimesh],
        layers: bool,
        mounted: _Cast | None = None,
    ) -> tuple[DepthFrame, RenderLayers | None]:
        intr = self.intrinsics
        T = np.asarray(T_world_cam, dtype=np.float64)
        cast = scene.cast_layers(T, intr, nthreads=self.nthreads)
        table = cast.depth_m.copy() if layers else cast.depth_m
        depth = cast.depth_m
        flat = depth.reshape(-1)  # a view: writes go into depth
        flat[cast.mesh_idx] = np.minimum(flat[cast.mesh_idx], cast.mesh_t_hit)
        t_robot = time.perf_counter()
        robot_idx, robot_t_hit = cast_occluders(occluders, T, intr, nthreads=self.nthreads)
        if mounted is not None and len(mounted[0]):
            robot_idx, robot_t_hit = _merge_casts(mounted, (robot_idx, robot_t_hit), flat.size)
        if len(robot_idx):
            flat[robot_idx] = np.minimum(flat[robot_idx], robot_t_hit)
        robot_ms = (time.perf_counter() - t_robot) * 1e3
        valid = np.isfinite(depth) & (depth >= intr.min_range_m) & (depth <= intr.max_range_m)
        out = np.zeros(depth.shape, dtype=np.float32)
        z = depth[valid]  # a copy: computed in place below (the same bits, half the time)
        if self.noise.model != "none":
            noise = rng.standard_normal(z.shape, dtype=np.float32)
            noise *= self.noise.sigma_m(z, intr.fx_px).astype(np.float32, copy=False)
            z += noise
        if self.depth_unit_m > 0:
            unit = np.float32(self.depth_unit_m)
            z /= unit
            np.round(z, out=z)
            z *= unit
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
            robot_ms=robot_ms,
        )

