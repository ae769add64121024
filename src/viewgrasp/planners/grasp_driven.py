"""Grasp-driven views: look where the leading candidate grasps are still undecided (ours).

The information-gain planners (:mod:`~viewgrasp.planners.info_gain`,
:mod:`~viewgrasp.planners.heuristic3d`) value every unknown voxel near the object alike. A stop,
though, needs one grasp whose hand and fingers sweep through space seen to be free. So this
planner asks the detector (``GraspDetector`` with ``uncertain_space``: the antipodal
detectors) for the unknown voxels inside the swept volumes of its best candidate grasps, and
takes the view that would show most of them:

- **Candidates** are active_grasp's 16 views (:class:`InfoGainPlanner`: polar 15 and 30 deg,
  every 45 deg of azimuth, about the fused cloud's box; taken or too low views dropped).
- **Gain** of a view: how many of the uncertain voxels (at most ``max_points``, evenly
  subsampled) lie inside its image and are reached by the ray from the camera without passing
  behind an observed surface (a seen map sample with negative signed distance) on the way; the
  march stops ``stop_short_voxels`` voxels short of the target voxel, in steps of
  ``step_voxels`` voxels, over the last ``march_m`` before it.
- **Utility** as in :class:`InfoGainPlanner`: normalised gain minus ``cost_weight`` times
  normalised travel.
- **Fallback**: with no uncertain voxel, or none that any candidate view reaches (early, when
  the far side that would give a pair is not seen at all), the gain is active_grasp's rear-side
  gain, so the planner is never worse informed than ``info_gain``. ``info["gain_kind"]`` says
  which gain decided (``grasp`` or ``rear_side``).

The uncertain voxels come from the explorer (``ExplorationState.uncertain_space_world``), which
asks the detector only for planners that set ``wants_uncertain_space``, and only when the
planner reads them; the time it takes is recorded as the ``GRASP_UNCERTAINTY`` stage and counts
in the planner's decision time.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, ClassVar

import numpy as np
import numpy.typing as npt

from .._validate import require
from ..perception.volume import VoxelGrid
from ..sensor import CameraIntrinsics
from .base import ExplorationState, PlannerDecision
from .info_gain import InfoGainPlanner

FloatArray = npt.NDArray[np.float64]


def visible_from_each(
    volume: VoxelGrid,
    poses_world_cam: list[FloatArray],
    intrinsics: CameraIntrinsics,
    targets_world: FloatArray,
    *,
    step_voxels: float = 1.0,
    stop_short_voxels: float = 1.5,
    march_m: float = 0.3,
) -> npt.NDArray[np.bool_]:
    """(V, K) whether a camera at each of V poses would see each (K, 3) target point: inside
    its image, in front of it, and reached without passing behind an observed surface (module
    doc). Each view's projection on its own, then one march for the targets every view has in
    its image (a third of the time of marching view by view, the same bits)."""
    in_image = np.zeros((len(poses_world_cam), len(targets_world)), dtype=bool)
    rows: list[FloatArray] = []  # per view: the eye, and each target in its image, from it
    eyes: list[FloatArray] = []
    for view, T in enumerate(poses_world_cam):
        R, eye = T[:3, :3], T[:3, 3]
        in_cam = (targets_world - eye) @ R
        z = in_cam[:, 2]
        ok = z > 1e-6
        u = intrinsics.fx_px * in_cam[:, 0] / np.where(ok, z, 1.0) + intrinsics.cx_px
        v = intrinsics.fy_px * in_cam[:, 1] / np.where(ok, z, 1.0) + intrinsics.cy_px
        ok &= (u >= 0) & (u < intrinsics.width_px) & (v >= 0) & (v < intrinsics.height_px)
        in_image[view] = ok
        rows.append(targets_world[ok] - eye)
        eyes.append(np.broadcast_to(eye, (int(ok.sum()), 3)))
    if not in_image.any():
        return in_image
    rel, eye_rows = np.vstack(rows), np.vstack(eyes)
    dist = np.linalg.norm(rel, axis=1)
    dirs = rel / dist[:, None]
    step = step_voxels * volume.voxel_m
    # Distances before each target, counted back from it: t = dist - short - j step.
    back = stop_short_voxels * volume.voxel_m + step * np.arange(int(np.ceil(march_m / step)))
    t = dist[:, None] - back[None, :]
    t_ahead = np.maximum(t, 0.0)
    columns = [eye_rows[:, axis, None] + dirs[:, None, axis] * t_ahead for axis in range(3)]
    # NaN: unseen or outside.
    sdf = volume.sdf_nearest_keys(volume.padded_keys_xyz(*columns, overwrite=True))
    behind = (sdf < 0) & (t > 0)  # NaN (unknown) compares False: passable
    seen = in_image.copy()
    seen[in_image] = ~behind.any(axis=1)  # row-major: view by view, as the rows were stacked
    return seen


@dataclass
class GraspDrivenPlanner(InfoGainPlanner):
    """The candidate view that shows most of the unknown space the leading grasps need
    (module doc); attributes as :class:`InfoGainPlanner`, plus:

    Attributes:
        max_points: at most this many uncertain voxels are tested per view.
        step_voxels, stop_short_voxels, march_m: the visibility march (see
            :func:`visible_from_each`).
    """

    max_points: int = 256
    step_voxels: float = 1.0
    stop_short_voxels: float = 1.5
    march_m: float = 0.3
    name: str = "grasp_driven"
    #: The explorer asks the detector for ``ExplorationState.uncertain_space_world``.
    wants_uncertain_space: ClassVar[bool] = True
    stage_name: ClassVar[str] = "COMPUTE_GRASP_GAIN"

    def __post_init__(self) -> None:
        super().__post_init__()
        require(
            self,
            positive=("step_voxels", "march_m"),
            nonnegative=("stop_short_voxels",),
            integers=(("max_points", 1),),
        )

    def next_view(self, state: ExplorationState) -> PlannerDecision:
        # The uncertain space first, so that its time (the explorer's GRASP_UNCERTAINTY stage)
        # stays out of this planner's own COMPUTE_GRASP_GAIN; ``gains`` reads it again (kept).
        state.uncertain_space_world()
        return super().next_view(state)

    def gains(
        self,
        state: ExplorationState,
        poses: list[FloatArray],
        box_min_world: FloatArray,
        box_max_world: FloatArray,
    ) -> tuple[FloatArray, dict[str, Any]]:
        assert state.volume is not None
        targets = state.uncertain_space_world()
        if targets is not None and len(targets):
            targets = np.asarray(targets, dtype=np.float64).reshape(-1, 3)
            if len(targets) > self.max_points:
                targets = targets[np.linspace(0, len(targets) - 1, self.max_points).astype(int)]
            seen = visible_from_each(
                state.volume,
                poses,
                self.intrinsics,
                targets,
                step_voxels=self.step_voxels,
                stop_short_voxels=self.stop_short_voxels,
                march_m=self.march_m,
            )
            gains = np.count_nonzero(seen, axis=1).astype(np.float64)
            if gains.any():
                return gains, {"gain_kind": "grasp", "uncertain_voxels": len(targets)}
        return super().gains(state, poses, box_min_world, box_max_world)
