"""Fusion of segmented object clouds across views, in the world frame (seed IV-E).

The seed appends every new cloud to the fused one, which grows without bound over views. Here the
fused cloud is kept on a voxel grid: a new point whose voxel is already occupied by a point facing
the same way is dropped, so re-observing a surface adds nothing. "Facing the same way" is the
dominant axis and sign of the point's normal (six bins): the two faces of a wall thinner than a
voxel (the YCB bowl's is ~1 mm) face opposite ways and are both kept, which a rim pinch needs.
Each fused point remembers its normal and the camera position it was first seen from.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
import numpy.typing as npt

from .._errors import ConfigError

FloatArray = npt.NDArray[np.float64]

#: Voxel keys pack three signed 20-bit integers (+-524 m at 1 mm leaves) and a 3-bit side bin.
_KEY_BITS = 20
_KEY_OFFSET = 1 << (_KEY_BITS - 1)


def voxel_keys(
    points: npt.ArrayLike, leaf_m: float, side: npt.ArrayLike | None = None
) -> npt.NDArray[np.int64]:
    """(N,) int64 key of the voxel (edge ``leaf_m``) holding each of (N, 3) points.

    Args:
        points: (N, 3) points, [m].
        leaf_m: voxel edge, [m].
        side: optional (N,) bins 0-7 (see ``normal_bins``) that split a voxel by facing.
    """
    idx = np.floor(np.asarray(points, dtype=np.float64) / leaf_m).astype(np.int64) + _KEY_OFFSET
    keys = (idx[:, 0] << (2 * _KEY_BITS)) | (idx[:, 1] << _KEY_BITS) | idx[:, 2]
    if side is not None:
        keys |= np.asarray(side, dtype=np.int64) << (3 * _KEY_BITS)
    return keys


def normal_bins(normals: npt.ArrayLike) -> npt.NDArray[np.int64]:
    """(N,) bin 0-5 of each (N, 3) normal: 2 * dominant axis + (1 if that component < 0).

    Opposite normals always fall in bins ``b`` and ``b ^ 1``.
    """
    n = np.asarray(normals, dtype=np.float64).reshape(-1, 3)
    axis = np.abs(n).argmax(axis=1)
    negative = n[np.arange(len(n)), axis] < 0
    return (2 * axis + negative).astype(np.int64)


@dataclass(frozen=True)
class FusedCloud:
    """The object as seen so far: de-duplicated points with the viewpoint each came from.

    Attributes:
        points_world: (N, 3) float64, world frame, [m].
        normals_world: (N, 3) float64 unit surface normals, facing the camera that saw the point.
        viewpoints_world: (N, 3) float64, camera position each point was first seen from, [m].
        view_ids: (N,) int, 0-based index of the view that contributed each point.
        leaf_m: voxel edge of the de-duplication grid, [m].
    """

    points_world: FloatArray = field(default_factory=lambda: np.zeros((0, 3)))
    normals_world: FloatArray = field(default_factory=lambda: np.zeros((0, 3)))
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
        shapes = (self.normals_world.shape, self.viewpoints_world.shape, self.view_ids.shape)
        if shapes != ((n, 3), (n, 3), (n,)):
            raise ConfigError("points, normals, viewpoints and view ids must match in N")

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
        self,
        points_world: npt.ArrayLike,
        *,
        viewpoint_world: npt.ArrayLike,
        view_id: int,
        normals_world: npt.ArrayLike | None = None,
    ) -> FusedCloud:
        """A new fused cloud with the points of one view added; ``self`` is unchanged.

        A point is dropped when its voxel already holds a point whose normal falls in the same
        bin (or when it repeats one of this view).

        Args:
            points_world: (M, 3) segmented object points of this view, world frame, [m].
            viewpoint_world: (3,) camera position of this view, world frame, [m].
            view_id: index of this view.
            normals_world: (M, 3) unit normals facing the camera; when None, the direction from
                each point to the camera stands in for its normal.
        """
        vp = np.asarray(viewpoint_world, dtype=np.float64).reshape(3)
        new = np.asarray(points_world, dtype=np.float64).reshape(-1, 3)
        finite = np.all(np.isfinite(new), axis=1)
        if normals_world is None:
            new = new[finite]
            normals = vp - new
            normals /= np.maximum(np.linalg.norm(normals, axis=1, keepdims=True), 1e-12)
        else:
            normals = np.asarray(normals_world, dtype=np.float64).reshape(-1, 3)
            if normals.shape != new.shape:
                raise ConfigError(f"normals {normals.shape} do not match points {new.shape}")
            finite &= np.all(np.isfinite(normals), axis=1)
            new, normals = new[finite], normals[finite]
        keys = voxel_keys(new, self.leaf_m, normal_bins(normals))
        keys_unique, first = np.unique(keys, return_index=True)
        fresh = ~np.isin(keys_unique, self._keys, assume_unique=True)
        take = first[fresh]
        return FusedCloud(
            points_world=np.vstack([self.points_world, new[take]]),
            normals_world=np.vstack([self.normals_world, normals[take]]),
            viewpoints_world=np.vstack([self.viewpoints_world, np.tile(vp, (len(take), 1))]),
            view_ids=np.concatenate([self.view_ids, np.full(len(take), view_id, dtype=np.int64)]),
            leaf_m=self.leaf_m,
            _keys=np.concatenate([self._keys, keys_unique[fresh]]),
        )
