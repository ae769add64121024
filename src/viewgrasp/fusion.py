"""Fusion of segmented object clouds across views, in the world frame (seed IV-E).

The seed appends every new cloud to the fused one, which grows without bound over views. Here the
fused cloud is kept on a voxel grid: a new point whose voxel is already occupied is dropped, so
re-observing a surface adds nothing. Each fused point remembers the camera position it was first
seen from, which orients its normal later (a surface normal faces the camera that saw it).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
import numpy.typing as npt

from ._errors import ConfigError

FloatArray = npt.NDArray[np.float64]

#: Voxel keys pack three signed 21-bit integers; at 1 mm leaves that spans +-1 km.
_KEY_BITS = 21
_KEY_OFFSET = 1 << (_KEY_BITS - 1)


def voxel_keys(points: npt.ArrayLike, leaf_m: float) -> npt.NDArray[np.int64]:
    """(N,) int64 key of the voxel (edge ``leaf_m``) holding each of (N, 3) points."""
    idx = np.floor(np.asarray(points, dtype=np.float64) / leaf_m).astype(np.int64) + _KEY_OFFSET
    return (idx[:, 0] << (2 * _KEY_BITS)) | (idx[:, 1] << _KEY_BITS) | idx[:, 2]


@dataclass(frozen=True)
class FusedCloud:
    """The object as seen so far: de-duplicated points with the viewpoint each came from.

    Attributes:
        points_world: (N, 3) float64, world frame, [m].
        viewpoints_world: (N, 3) float64, camera position each point was first seen from, [m].
        view_ids: (N,) int, 0-based index of the view that contributed each point.
        leaf_m: voxel edge of the de-duplication grid, [m].
    """

    points_world: FloatArray = field(default_factory=lambda: np.zeros((0, 3)))
    viewpoints_world: FloatArray = field(default_factory=lambda: np.zeros((0, 3)))
    view_ids: npt.NDArray[np.int64] = field(default_factory=lambda: np.zeros(0, dtype=np.int64))
    leaf_m: float = 0.003
    _keys: npt.NDArray[np.int64] = field(
        default_factory=lambda: np.zeros(0, dtype=np.int64), repr=False
    )

    def __post_init__(self) -> None:
        if not self.leaf_m > 0:
            raise ConfigError(f"fusion leaf must be > 0 m, got {self.leaf_m}")
        n = len(self.points_world)
        if self.viewpoints_world.shape != (n, 3) or self.view_ids.shape != (n,):
            raise ConfigError("points, viewpoints and view ids of a fused cloud must match in N")

    def __len__(self) -> int:
        return len(self.points_world)

    @property
    def num_views(self) -> int:
        """How many views contributed at least one point."""
        return len(np.unique(self.view_ids))

    def centroid_world(self) -> FloatArray:
        """(3,) mean of the fused points, [m]; raises ``ValueError`` when empty."""
        if len(self) == 0:
            raise ValueError("the fused cloud is empty")
        return self.points_world.mean(axis=0)

    def fuse(
        self, points_world: npt.ArrayLike, *, viewpoint_world: npt.ArrayLike, view_id: int
    ) -> FusedCloud:
        """A new fused cloud with the points of one view added; ``self`` is unchanged.

        Points falling in a voxel that is already occupied (or twice in the new view) are dropped.

        Args:
            points_world: (M, 3) segmented object points of this view, world frame, [m].
            viewpoint_world: (3,) camera position of this view, world frame, [m].
            view_id: index of this view.
        """
        new = np.asarray(points_world, dtype=np.float64).reshape(-1, 3)
        new = new[np.all(np.isfinite(new), axis=1)]
        keys = voxel_keys(new, self.leaf_m)
        keys_unique, first = np.unique(keys, return_index=True)
        fresh = ~np.isin(keys_unique, self._keys, assume_unique=True)
        take = first[fresh]
        vp = np.broadcast_to(np.asarray(viewpoint_world, dtype=np.float64), (len(take), 3))
        return FusedCloud(
            points_world=np.vstack([self.points_world, new[take]]),
            viewpoints_world=np.vstack([self.viewpoints_world, vp]),
            view_ids=np.concatenate([self.view_ids, np.full(len(take), view_id, dtype=np.int64)]),
            leaf_m=self.leaf_m,
            _keys=np.concatenate([self._keys, keys_unique[fresh]]),
        )
