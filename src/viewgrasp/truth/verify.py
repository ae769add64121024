"""Grasp truth: check an episode's grasp on the true object, after the episode has ended.

The explorer (state machine, planners, detectors) never sees the true mesh. Once an episode is
over, the simulator's knowledge is used to say whether its grasp would hold:

- ``grasp_verified``: the geometric check of ``verification.check_grasp`` (contacts on the true
  surface, true normals in the friction cone, true width fits, no collision of the hand);
- ``grasp_lifted``: the physics lift test of ``physics.lift_test`` (close, lift 10 cm, hold 1 s).

Both are rebuilt from the episode record alone (object, scale, rest pose and grasp), so a saved
episode JSON can be re-checked later (``viewgrasp verify EPISODE.json``).
"""

from __future__ import annotations

import dataclasses
import functools
import time
from typing import Any

import numpy as np

from ..episode import EpisodeResult
from ..geometry import make_pose, quat_wxyz_to_matrix
from ..grasp.base import Grasp
from ..sim.objects import PlacedObject, placed_at, resolve_object
from .geometric import GeometricCheckConfig, TrueObject, check_grasp


@functools.cache
def default_geometric_config() -> GeometricCheckConfig:
    """The default check settings, built once."""
    return GeometricCheckConfig()


def rest_placement(result: EpisodeResult) -> PlacedObject:
    """The object of ``result`` at its recorded rest pose, world frame."""
    spec = resolve_object(result.config.object, scale=result.config.scale)
    T_world_obj = make_pose(
        quat_wxyz_to_matrix(result.rest_quat_wxyz), np.asarray(result.rest_position_world)
    )
    return placed_at(spec, result.config.pose, T_world_obj)


def grasp_holds(
    placed: PlacedObject, grasp: Grasp, *, seed: int, truth: TrueObject | None = None
) -> bool:
    """Whether ``grasp`` holds on the true object: verified on the true mesh, then lifted in
    physics (the lift runs only when the mesh check passes). ``truth``: the object's
    ``TrueObject`` when the caller already built it (it is reused across grasps)."""
    from .lift import lift_test

    truth = truth or TrueObject(placed.mesh_world, seed=seed)
    if not check_grasp(grasp, truth, config=default_geometric_config()).ok:
        return False
    return bool(lift_test(placed, grasp, seed=seed).lifted)


def verify_episode(result: EpisodeResult, *, lift: bool = True) -> EpisodeResult:
    """A copy of ``result`` with ``grasp_verified``, ``grasp_lifted`` and their reasons.

    An episode without a grasp is returned with both None and reason ``"no_grasp"``.

    Args:
        result: a finished episode (fresh, or read back with ``read_episode``).
        lift: also run the physics lift test (about a second of wall time).
    """
    from .lift import lift_config_for, lift_test

    result.check_object_file()
    if result.grasp is None:
        info: dict[str, Any] = {"verified_reason": "no_grasp", "lifted_reason": "no_grasp"}
        return dataclasses.replace(
            result, grasp_verified=None, grasp_lifted=None, verification=info
        )
    grasp = Grasp.from_dict(result.grasp)
    placed = rest_placement(result)
    t0 = time.perf_counter()
    truth = TrueObject(placed.mesh_world, seed=result.config.seed)
    t1 = time.perf_counter()
    referee = default_geometric_config()
    check = check_grasp(grasp, truth, config=referee)
    info = {
        "verified_reason": check.reason,
        "referee_seat_line": referee.seat_line,  # feasibility tables of another line differ
        "geometric": check.to_dict(),
        "true_object_build_ms": (t1 - t0) * 1e3,
        "geometric_ms": (time.perf_counter() - t1) * 1e3,
    }
    lifted: bool | None = None
    if lift:
        t2 = time.perf_counter()
        config = lift_config_for(result.config.physics_shape)
        outcome = lift_test(placed, grasp, seed=result.config.seed, config=config)
        lifted = outcome.lifted
        info.update(
            lifted_reason=outcome.reason,
            lift=outcome.to_dict(),
            lift_ms=(time.perf_counter() - t2) * 1e3,
        )
    else:
        info["lifted_reason"] = "not_run"
    return dataclasses.replace(
        result, grasp_verified=check.ok, grasp_lifted=lifted, verification=info
    )
