"""An episode's depth images again, from its record: the episode is run once more from its config.

An episode JSON keeps poses, counts and timings, not its 640 x 480 depth images (a 10-view
episode would grow from ~100 kB to ~12 MB). Exports that show what the camera saw (MCAP, Rerun)
run the episode again with a camera that keeps each frame. Episodes are deterministic for their
config (and, quantised, on any machine: #12), so the replay must take the recorded views; if it
does not (a record of another viewgrasp version or settings), :func:`replay` says so and
returns nothing rather than pictures of another episode.
"""

from __future__ import annotations

import inspect
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import numpy.typing as npt
import trimesh

from .._errors import ViewgraspError
from ..episode import EpisodeResult
from ..explorer import ExplorerStep
from ..grasp.base import Grasp, GraspDetector
from ..grasp.registry import make_detector
from ..perception.fusion import FusedCloud
from ..perception.volume import VoxelGrid
from ..sensor import DepthFrame, DepthNoise
from ..sim.depth_camera import D435_DEPTH_UNIT_M, DepthCamera, RenderLayers
from ..sim.raycast import RenderScene
from ..state_machine import run_episode

__all__ = ["ReplayedView", "replay"]

#: Camera positions of the replay and the record may differ by this much, [m] (the record keeps
#: the pose as float64 JSON, which round-trips exactly; the margin is for records rounded by
#: hand).
POSE_TOLERANCE_M = 1e-9


@dataclass(frozen=True)
class ReplayedView:
    """One view of a replayed episode: the depth image the explorer got, its pose, the map the
    detector was handed after it (None before the object was seen) and the object points the
    segmentation kept."""

    depth_m: npt.NDArray[np.float32]
    T_world_cam: npt.NDArray[np.float64]
    K: npt.NDArray[np.float64]
    grid: VoxelGrid | None = None
    segmented_world: npt.NDArray[np.float64] | None = None


class _KeepingDetector:
    """The episode's detector, keeping the map it is handed at each view (by the frame count
    of the camera): the detector's answers are the inner one's, so the episode is unchanged."""

    def __init__(self, inner: GraspDetector, camera: _KeepingCamera) -> None:
        self.inner, self.camera = inner, camera
        self.grids: dict[int, VoxelGrid | None] = {}
        self._takes_map = len(inspect.signature(inner.detect).parameters) >= 2

    @property
    def name(self) -> str:
        return self.inner.name

    def detect(self, cloud: FusedCloud, volume: VoxelGrid | None = None) -> list[Grasp]:
        self.grids[len(self.camera.kept)] = volume
        if self._takes_map:
            return self.inner.detect(cloud, volume)
        return self.inner.detect(cloud)

    def __getattr__(self, name: str) -> Any:  # uncertain_space and the like, when it has them
        if name in ("inner", "camera"):
            raise AttributeError(name)
        return getattr(self.inner, name)


@dataclass(frozen=True)
class _KeepingCamera(DepthCamera):
    """A depth camera that keeps every frame it renders (the explorer's view of the episode)."""

    kept: list[DepthFrame] = field(default_factory=list, compare=False, repr=False)

    def render(
        self,
        scene: RenderScene,
        T_world_cam: npt.NDArray[np.float64],
        *,
        rng: np.random.Generator,
        occluders: Sequence[trimesh.Trimesh] = (),
    ) -> DepthFrame:
        frame = super().render(scene, T_world_cam, rng=rng, occluders=occluders)
        self.kept.append(frame)
        return frame

    def render_layers(
        self,
        scene: RenderScene,
        T_world_cam: npt.NDArray[np.float64],
        *,
        rng: np.random.Generator,
        occluders: Sequence[trimesh.Trimesh] = (),
    ) -> tuple[DepthFrame, RenderLayers]:
        frame, layers = super().render_layers(scene, T_world_cam, rng=rng, occluders=occluders)
        self.kept.append(frame)
        return frame, layers


def replay(result: EpisodeResult) -> list[ReplayedView]:
    """The depth images of ``result``'s views, from a new run of its config.

    Raises:
        ViewgraspError: the new run does not take the recorded views (another version of
            viewgrasp, or other settings, wrote the record), naming the first difference.
    """
    cfg = result.config
    camera = _KeepingCamera(  # the camera run_episode builds for this config, keeping frames
        noise=DepthNoise("d400" if cfg.noise else "none"),
        depth_unit_m=D435_DEPTH_UNIT_M if cfg.quantise else 0.0,
    )
    detector = _KeepingDetector(make_detector(cfg.detector), camera)
    steps: list[ExplorerStep] = []
    again = run_episode(cfg, camera=camera, detector=detector, on_step=steps.append)
    why = _difference(result, again)
    if why is not None:
        written = result.versions.get("viewgrasp", "an unknown version")
        raise ViewgraspError(
            f"the episode does not replay ({why}); it was written by viewgrasp {written} "
            f"with {_versions_text(result.versions)}: run it again with this version "
            f"(`viewgrasp run`) and export the new record"
        )
    K = camera.intrinsics.K
    return [
        ReplayedView(
            frame.depth_m,
            np.asarray(frame.T_world_cam, dtype=np.float64),
            K,
            detector.grids.get(k + 1),
            np.asarray(steps[k].segmentation.points_world) if k < len(steps) else None,
        )
        for k, frame in enumerate(camera.kept[: result.views])
    ]


def _difference(recorded: EpisodeResult, again: EpisodeResult) -> str | None:
    if (again.views, again.stop_reason) != (recorded.views, recorded.stop_reason):
        return (
            f"{again.views} views ending {again.stop_reason} against the record's "
            f"{recorded.views} ending {recorded.stop_reason}"
        )
    for a, b in zip(recorded.view_records, again.view_records, strict=True):
        err = float(np.max(np.abs(np.asarray(a.T_world_cam) - np.asarray(b.T_world_cam))))
        if err > POSE_TOLERANCE_M:
            return f"view {a.view}'s camera is {err:.3g} m from the record's"
    return None


def _versions_text(versions: dict[str, str]) -> str:
    keys = ("numpy", "scipy", "open3d", "trimesh")
    return ", ".join(f"{k} {versions[k]}" for k in keys if k in versions) or "no versions recorded"
