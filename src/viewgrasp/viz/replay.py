"""An episode's depth images again, from its record: the episode is run once more from its config.

An episode JSON keeps poses, counts and timings, not its 640 x 480 depth images (a 10-view
episode would grow from ~100 kB to ~12 MB). Exports that show what the camera saw (MCAP, Rerun)
run the episode again and keep each frame, map and segmentation the explorer had. Episodes are
deterministic for their config (and, quantised, on any machine: #12), so the replay must take
the recorded views; if it does not (a record of another viewgrasp version or settings),
:func:`replay` says so and returns nothing rather than pictures of another episode.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np
import numpy.typing as npt

from .._errors import ConfigError, ViewgraspError
from ..episode import EpisodeResult
from ..explorer import Explorer, ExplorerStep
from ..perception.volume import VoxelGrid
from ..sensor import DepthFrame
from ..state_machine import run_episode

__all__ = ["ReplayedView", "replay"]

#: Camera positions of the replay and the record may differ by this much, [m] (the record keeps
#: the pose as float64 JSON, which round-trips exactly; the margin is for records rounded by
#: hand).
POSE_TOLERANCE_M = 1e-9


@dataclass(frozen=True)
class ReplayedView:
    """One view of a replayed episode: the depth image the explorer got, its pose, the map the
    explorer had after it (None before the object was seen) and the object points the
    segmentation kept."""

    depth_m: npt.NDArray[np.float32]
    T_world_cam: npt.NDArray[np.float64]
    K: npt.NDArray[np.float64]
    grid: VoxelGrid | None = None
    segmented_world: npt.NDArray[np.float64] | None = None
    #: The explorer's fused cloud after this view, and the 0-based view of each of its points.
    fused_world: npt.NDArray[np.float64] | None = None
    fused_view_ids: npt.NDArray[np.int64] | None = None


def replayed_cloud(views: list[ReplayedView]) -> dict[str, npt.NDArray[Any]] | None:
    """The episode's fused cloud as its ``.cloud.npz`` holds it (``points_world``,
    ``view_ids``), rebuilt by the replay: for an episode whose cloud file is missing."""
    last = views[-1] if views else None
    if last is None or last.fused_world is None or last.fused_view_ids is None:
        return None
    return {"points_world": last.fused_world, "view_ids": last.fused_view_ids}


def replay(result: EpisodeResult) -> list[ReplayedView]:
    """The depth images, maps and segmented points of ``result``'s views, from a new run of its
    config (``run_episode``'s ``on_step`` hands them over; the run itself is the episode's).

    Raises:
        ConfigError: the episode ended before its first view (nothing to show).
        ViewgraspError: the new run does not take the recorded views (another version of
            viewgrasp, or other settings, wrote the record), naming the first difference.
    """
    if result.views == 0:
        raise ConfigError(
            f"episode ends {result.stop_reason} before its first view; nothing to export"
        )
    views: list[ReplayedView] = []

    def keep(frame: DepthFrame, step: ExplorerStep, explorer: Explorer) -> None:
        grid = explorer.volume.grid() if explorer.volume is not None else None
        views.append(
            ReplayedView(
                frame.depth_m,
                np.asarray(frame.T_world_cam, dtype=np.float64),
                frame.intrinsics.K,
                grid,
                np.asarray(step.segmentation.points_world),
                # The cloud's own arrays: a FusedCloud is frozen, each view's fuse makes new ones.
                np.asarray(explorer.fused.points_world, dtype=np.float64),
                np.asarray(explorer.fused.view_ids, dtype=np.int64),
            )
        )

    result.check_object_file()
    if len(result.view_records) != result.views:
        raise ViewgraspError(
            f"the record is inconsistent: {result.views} views but"
            f" {len(result.view_records)} view records (was the file edited?)"
        )
    again = run_episode(result.config, on_step=keep)
    why = _difference(result, again)
    if why is not None:
        if all(result.versions.get(k) == again.versions.get(k) for k in ("viewgrasp", *_COMPARED)):
            raise ViewgraspError(
                f"the episode does not replay ({why}) with the same versions as it was written"
                " with: the record (its config, its views) was changed after the episode ran;"
                " run it again (`viewgrasp run`) and export the new record"
            )
        written = result.versions.get("viewgrasp", "an unknown version")
        raise ViewgraspError(
            f"the episode does not replay ({why}); it was written by viewgrasp {written} "
            f"with {_versions_text(result.versions)}: run it again with this version "
            f"(`viewgrasp run`) and export the new record"
        )
    return views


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


#: The versions a replay's refusal names and compares ("source": the digest of the code, as the
#: version string stays 0.1.0 between commits).
_COMPARED = ("source", "numpy", "scipy", "open3d", "trimesh")


def _versions_text(versions: dict[str, str]) -> str:
    return (
        ", ".join(f"{k} {versions[k]}" for k in _COMPARED if k in versions)
        or "no versions recorded"
    )
