"""A parallel-jaw grasp and the detector Protocol every grasp detector follows.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Protocol, TypeGuard, runtime_checkable

import numpy as np
import numpy.typing as npt

from .._errors import ConfigError
from .._validate import is_number
from ..geometry import make_pose, matrix_to_quat_wxyz
from ..perception.fusion import FusedCloud, normal_bins, voxel_keys
from ..perception.volume import VoxelGrid

FloatArray = npt.NDArray[np.float64]
IndexArray = npt.NDArray[np.intp]


#: Fewer valid points than this and a detector returns no grasp (no normals can be trusted).
MIN_POINTS = 10


_GRASP_FIELDS = (
    *("contact_a_world", "contact_b_world", "normal_a_world", "normal_b_world"),
    *("width_m", "quality_deg", "T_world_grasp", "opening_m", "grasp_target_z_m"),
)


@dataclass(frozen=True, eq=False)
class Grasp:
    """A two-finger grasp: contacts on the object and a collision-free gripper pose.

    Arrays are copied and read-only. Equality is identity (arrays have no single truth value).

    Attributes:
        contact_a_world: (3,) contact of the right finger (-y side), world frame, [m].
        contact_b_world: (3,) contact of the left finger (+y side), world frame, [m].
        normal_a_world: (3,) outward unit surface normal at contact a.
        normal_b_world: (3,) outward unit surface normal at contact b.
        width_m: distance between the contacts, [m].
        quality_deg: the detector's score, higher is better. The name is the report's: for
            ``--detector report`` the seed's angle between normals + folded alignment, [deg]
            (<= 360); for the antipodal detectors (the default) a number in [0, 1], no unit.
        T_world_grasp: (4, 4) grasp pose; origin at the contacts' midpoint, y along b - a,
            z = approach, x = y x z.
        opening_m: finger opening the collision check used, [m].
        grasp_target_z_m: hand z of the grasp target (``GripperSpec.grasp_target_z_m``), [m].
    """

    contact_a_world: FloatArray
    contact_b_world: FloatArray
    normal_a_world: FloatArray
    normal_b_world: FloatArray
    width_m: float
    quality_deg: float
    T_world_grasp: FloatArray
    opening_m: float
    grasp_target_z_m: float = 0.105

    def __post_init__(self) -> None:
        for name in _GRASP_FIELDS:
            value = getattr(self, name)
            if name == "T_world_grasp" or name.endswith("_world"):
                a = np.array(value, dtype=np.float64)
                shape = (4, 4) if name == "T_world_grasp" else (3,)
                if a.shape != shape or not np.all(np.isfinite(a)):
                    raise ConfigError(f"Grasp.{name} must be {shape} finite numbers, got {value!r}")
                if name.startswith("normal") and abs(float(np.linalg.norm(a)) - 1.0) > 1e-6:
                    raise ConfigError(f"Grasp.{name} must be a unit vector, got {value!r}")
                a.setflags(write=False)
                object.__setattr__(self, name, a)
            elif not (is_number(value) and value >= 0):
                raise ConfigError(f"Grasp.{name} must be a finite number >= 0, got {value!r}")
            else:
                object.__setattr__(self, name, float(value))
        T = self.T_world_grasp
        R = T[:3, :3]
        if np.abs(R.T @ R - np.eye(3)).max() > 1e-6 or np.linalg.det(R) < 0:
            raise ConfigError("Grasp.T_world_grasp must hold a rotation (orthonormal, det +1)")
        if np.abs(T[3] - [0.0, 0.0, 0.0, 1.0]).max() > 1e-9:
            raise ConfigError("Grasp.T_world_grasp's last row must be (0, 0, 0, 1)")

    @property
    def T_world_hand(self) -> FloatArray:
        """(4, 4) pose of the hand (``panda_hand``): the grasp pose moved back along approach."""
        return self.T_world_grasp @ make_pose(np.eye(3), [0.0, 0.0, -self.grasp_target_z_m])

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready lists and floats; the pose also as ``position_world`` + ``quat_wxyz``."""
        out: dict[str, Any] = {}
        for k in _GRASP_FIELDS:
            v = getattr(self, k)
            out[k] = v.tolist() if isinstance(v, np.ndarray) else v
        out["position_world"] = self.T_world_grasp[:3, 3].tolist()
        out["quat_wxyz"] = list(matrix_to_quat_wxyz(self.T_world_grasp[:3, :3]))
        return out

    @classmethod
    def from_dict(cls, data: dict[str, Any]) -> Grasp:
        """Inverse of :meth:`to_dict` (the pose is read from ``T_world_grasp``)."""
        missing = [k for k in _GRASP_FIELDS if k not in data]
        if missing:
            raise ConfigError(f"a grasp record lacks the fields {missing}")
        return cls(**{k: data[k] for k in _GRASP_FIELDS})


@runtime_checkable
class GraspDetector(Protocol):
    """Finds grasps on a fused cloud (and, for detectors that ask it, the map of what has and
    has not been seen); the explorer and the benchmark use only this."""

    @property
    def name(self) -> str:
        """Short name recorded in the episode."""
        ...

    def detect(self, cloud: FusedCloud, volume: VoxelGrid | None = None) -> list[Grasp]:
        """Collision-free grasps, best first; ``[]`` when there is none or too few points.

        Args:
            cloud: the fused object cloud so far.
            volume: the map of observed surface, free and unknown space (None: no map yet).
        """
        ...


@runtime_checkable
class UncertainSpace(Protocol):
    """A detector that can say where its leading candidates are still undecided (the
    ``grasp_driven`` planner asks it; detectors without it leave that planner to its
    fallback gain)."""

    def uncertain_space(self, cloud: FusedCloud, volume: VoxelGrid | None) -> FloatArray:
        """(K, 3) world points in unknown space that would confirm or reject the detector's
        leading candidate grasps once seen, [m]; (0, 3) when there are none."""
        ...


@runtime_checkable
class LastResort(Protocol):
    """A detector with grasps it proposes only when the exploration would end without one
    (the planner has no view left, or the view limit): weaker hypotheses that must not
    pre-empt the grasps a later view would have found."""

    @property
    def keeps_last_resort(self) -> bool:
        """Whether it keeps any (False: the explorer never asks, and records nothing)."""
        ...

    def last_resort(self, cloud: FusedCloud, volume: VoxelGrid | None) -> list[Grasp]:
        """Grasps to take rather than none, best first; ``[]`` when there is none."""
        ...


def keeps_last_resort(detector: object) -> TypeGuard[LastResort]:
    """Whether ``detector`` keeps last-resort grasps to be asked for (``LastResort``)."""
    return isinstance(detector, LastResort) and detector.keeps_last_resort


#: Pairs whose every approach hits the table are cheap to reject and do not count towards
#: ``max_candidates``; at most this many times ``max_candidates`` pairs are looked at in all.
TABLE_ONLY_FACTOR = 10


def downsample_cloud(
    points: FloatArray, normals: FloatArray, viewpoints: FloatArray, leaf_m: float
) -> tuple[FloatArray, FloatArray, FloatArray, IndexArray]:
    """One centroid per voxel and normal bin: (M, 3) points, unit normals and viewpoints, and
    the (N,) index of the centroid each input point went into.

    Splitting voxels by normal bin keeps the two faces of a wall thinner than a voxel apart.
    """
    _, inverse, counts = np.unique(
        voxel_keys(points, leaf_m, normal_bins(normals)), return_inverse=True, return_counts=True
    )
    inverse = inverse.reshape(-1)
    out = []
    for arr in (points, normals, viewpoints):
        sums = np.stack([np.bincount(inverse, weights=arr[:, k]) for k in range(3)], axis=1)
        out.append(sums / counts[:, None])
    out[1] /= np.maximum(np.linalg.norm(out[1], axis=1, keepdims=True), 1e-12)
    return out[0], out[1], out[2], inverse
