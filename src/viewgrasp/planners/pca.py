"""The seed's PCA planner (III-B, IV-G, IV-H).

m is the minor principal axis of the fused cloud, v = unit(E - O) points from the centroid O to
the camera E. E is rotated by ``step_deg`` about the axis v x m through O (which turns v toward m),
put back on the view sphere about O, and the camera looks at O (IV-B).

Where the seed is silent (each case is recorded in the decision's ``info["fallback"]``):

- **Sign of m.** An eigenvector's sign is arbitrary, and a flip reverses the move. Seen from one
  side, a cloud is a 2.5D shell whose minor axis is close to the line of sight, so turning v
  toward the m that points at the camera converges on the view already taken. The first m is
  therefore oriented away from the camera (m . v <= 0), so the first step leaves the current line
  of sight; every later m is oriented along the camera's last move (m . (E - E_prev) >= 0), so
  the camera keeps its course instead of swinging back and forth, also after a fallback.
- **v parallel to m** (|v x m| < sin 1 deg): the axis is undefined; the middle principal axis is
  used instead, with the same sign rule.
- **Degenerate cloud** (fewer than ``min_points`` points, or collinear: middle eigenvalue below
  1e-10 m^2): no plane of least variance exists; the camera turns by one step about the vertical
  through O instead (keeping its height), i.e. it walks around the object.
- **Next point too low** (below ``ViewSphere.min_height_m``, or under the table): it is lifted
  along its meridian to that height.
- **Revisits** (also a lifted target that lands back where the camera is): when the target is
  within ``revisit_deg`` of a camera position already used, the turn about the vertical is
  tried; if that too was visited, the planner gives up.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import numpy.typing as npt

from .._errors import ConfigError
from ..geometry import look_at, rotate_about_axis, symmetric_eig3, unit
from .base import ExplorationState, PlannerDecision, ViewSphere, angular_distance_deg

FloatArray = npt.NDArray[np.float64]
_PARALLEL_SIN = float(np.sin(np.radians(1.0)))
_Z = np.array([0.0, 0.0, 1.0])


@dataclass(frozen=True)
class PrincipalAxes:
    """PCA of a cloud: centroid, axes as columns sorted by increasing variance, variances."""

    centroid_world: FloatArray
    axes_world: FloatArray
    variances_m2: FloatArray

    @property
    def minor_world(self) -> FloatArray:
        """(3,) unit axis of least variance."""
        return self.axes_world[:, 0]


def principal_axes(points_world: npt.ArrayLike) -> PrincipalAxes:
    """Eigen-decomposition of the covariance of (N, 3) points (N >= 1); axes sorted ascending.

    The covariance is summed from elementwise products (numpy's pairwise sum) and the
    eigenvectors are ``geometry.symmetric_eig3``'s (Python floats), where a matrix product and
    LAPACK would give last bits that follow the CPU's BLAS kernel (#12)."""
    p = np.asarray(points_world, dtype=np.float64).reshape(-1, 3)
    if len(p) == 0:
        raise ValueError("PCA needs at least one point")
    c = p.mean(axis=0)
    d = p - c
    n = float(len(p))
    cols = [np.ascontiguousarray(d[:, i]) for i in range(3)]
    # Symmetric bit for bit: an elementwise product does not depend on the order of its factors.
    cov = [[float(np.sum(cols[i] * cols[j])) / n for j in range(3)] for i in range(3)]
    w, V = symmetric_eig3(cov)
    return PrincipalAxes(c, V, w)


@dataclass
class PcaPlanner:
    """Rotate the camera toward the minor principal axis of the fused cloud.

    Args:
        sphere: view sphere (radius, step, lowest height).
        min_points: fewer fused points than this count as a degenerate cloud.
        revisit_deg: a target this close to a used camera position is a revisit.
    """

    sphere: ViewSphere = field(default_factory=ViewSphere)
    min_points: int = 10
    revisit_deg: float = 2.0
    name: str = "pca"

    def __post_init__(self) -> None:
        if self.min_points < 3:
            raise ConfigError(f"min_points must be >= 3, got {self.min_points}")
        if not 0 <= self.revisit_deg < self.sphere.step_deg:
            raise ConfigError(f"revisit_deg must be in [0, step_deg), got {self.revisit_deg}")

    @staticmethod
    def _orient(axis: FloatArray, reference: FloatArray) -> FloatArray:
        return axis if axis @ reference >= 0 else -axis

    def next_view(self, state: ExplorationState) -> PlannerDecision:
        t0 = time.perf_counter()
        points = state.fused.points_world
        if len(points) == 0:
            return PlannerDecision(None, "no points to plan from")
        pca = principal_axes(points)
        O = pca.centroid_world
        E = state.T_world_cam[:3, 3]
        v = unit(E - O)
        info: dict[str, Any] = {
            "centroid_world": O.tolist(),
            "variances_m2": pca.variances_m2.tolist(),
            "fallback": [],
        }
        # Direction the camera moved last (or, at the first step, away from the line of sight).
        last_move = E - state.visited_world[-1] if len(state.visited_world) else np.zeros(3)
        course = last_move if np.linalg.norm(last_move) > 1e-9 else -v
        degenerate = len(points) < self.min_points or pca.variances_m2[1] < 1e-10
        t1 = time.perf_counter()
        if degenerate:
            info["fallback"].append("degenerate_cloud")
            target = self._turn_about_vertical(E, O, course)
        else:
            m = self._orient(pca.minor_world, course)
            if np.linalg.norm(np.cross(v, m)) < _PARALLEL_SIN:
                info["fallback"].append("v_parallel_m")
                m = self._orient(pca.axes_world[:, 1], course)
            info["minor_axis_world"] = m.tolist()
            target = self._step(E, O, m)
        if target[2] < self.sphere.min_height_m:
            info["fallback"].append("lifted_above_min_height")
            target = self.sphere.clamp_height(target, O)
        visited = [*state.visited_world, E]
        if any(angular_distance_deg(target, q, O) < self.revisit_deg for q in visited):
            info["fallback"].append("turn_about_vertical")
            target = self.sphere.clamp_height(self._turn_about_vertical(E, O, course), O)
            if any(angular_distance_deg(target, q, O) < self.revisit_deg for q in visited):
                stages = {"COMPUTE_PCA": (t1 - t0) * 1e3}
                return PlannerDecision(None, "every next view was already visited", stages, info)
        info["target_world"] = target.tolist()
        stages = {"COMPUTE_PCA": (t1 - t0) * 1e3}
        return PlannerDecision(look_at(target, O), "", stages, info, look_at_world=O)

    def _step(self, E: FloatArray, O: FloatArray, m: FloatArray) -> FloatArray:
        """E rotated by one step about v x m through O, on the sphere about O."""
        axis = np.cross(unit(E - O), m)
        rotated = rotate_about_axis(
            E, axis=axis, angle_rad=np.radians(self.sphere.step_deg), center=O
        )
        return self.sphere.project(rotated, O)

    def _turn_about_vertical(self, E: FloatArray, O: FloatArray, course: FloatArray) -> FloatArray:
        """E turned by one step about the vertical through O, the way ``course`` points, on the
        sphere about O (a camera straight above O is first tipped toward +x)."""
        radial = E - O
        if np.linalg.norm(radial[:2]) < 1e-9:
            radial = radial + np.array([1e-3, 0.0, 0.0])
        sign = 1.0 if np.cross(_Z, radial) @ course >= 0 else -1.0
        angle = sign * np.radians(self.sphere.step_deg)
        return self.sphere.project(
            rotate_about_axis(O + radial, axis=_Z, angle_rad=angle, center=O), O
        )
