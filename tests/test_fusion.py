"""fusion.py: voxel de-duplicated fusion of object clouds across views."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from viewgrasp import ConfigError, FusedCloud
from viewgrasp.perception.fusion import voxel_keys

LEAF = 0.004
N = 5
EYE_A = np.array([0.14, 0.0, 0.94])
# Both cameras look down on the lattice, so its points face +z from either (one normal bin).
EYE_B = np.array([0.3, 0.2, 0.9])


def lattice(shift_x: float = 0.0) -> np.ndarray:
    """(N^3, 3) points, one per voxel, at ((i, j, k) + 0.75) * LEAF, x shifted by ``shift_x``."""
    idx = np.stack(np.meshgrid(*[np.arange(N)] * 3, indexing="ij"), -1).reshape(-1, 3)
    pts = (idx + 0.75) * LEAF
    pts[:, 0] += shift_x
    return pts


def test_empty_cloud() -> None:
    cloud = FusedCloud(leaf_m=LEAF)
    assert len(cloud) == 0
    assert cloud.num_views == 0
    with pytest.raises(ValueError, match="empty"):
        cloud.centroid_world()


def test_first_view_keeps_one_point_per_voxel() -> None:
    pts = lattice()
    cloud = FusedCloud(leaf_m=LEAF).fuse(pts, viewpoint_world=EYE_A, view_id=0)
    assert len(cloud) == N**3
    np.testing.assert_allclose(np.sort(cloud.points_world, axis=0), np.sort(pts, axis=0))
    np.testing.assert_allclose(cloud.centroid_world(), pts.mean(axis=0))
    # Two points in one voxel: only the first one is kept.
    doubled = np.vstack([pts, pts + 0.1 * LEAF])
    assert len(FusedCloud(leaf_m=LEAF).fuse(doubled, viewpoint_world=EYE_A, view_id=0)) == N**3


def test_fusing_the_same_cloud_twice_adds_nothing() -> None:
    once = FusedCloud(leaf_m=LEAF).fuse(lattice(), viewpoint_world=EYE_A, view_id=0)
    twice = once.fuse(lattice(), viewpoint_world=EYE_B, view_id=1)
    assert len(twice) == len(once)
    np.testing.assert_array_equal(twice.points_world, once.points_world)
    np.testing.assert_array_equal(twice.view_ids, np.zeros(N**3))
    assert twice.num_views == 1


def test_half_voxel_shift_adds_only_the_new_voxels() -> None:
    # Half a voxel along x moves x = (i + 0.75) LEAF to (i + 1.25) LEAF, into voxel i + 1:
    # voxels 1..N-1 along x are already occupied, only the slab of voxel N is new.
    first = FusedCloud(leaf_m=LEAF).fuse(lattice(), viewpoint_world=EYE_A, view_id=0)
    fused = first.fuse(lattice(0.5 * LEAF), viewpoint_world=EYE_B, view_id=1)
    assert len(fused) == N**3 + N**2
    new = fused.points_world[fused.view_ids == 1]
    assert len(new) == N**2
    np.testing.assert_allclose(new[:, 0], (N + 0.25) * LEAF, atol=1e-12)
    np.testing.assert_array_equal(
        fused.viewpoints_world[fused.view_ids == 1], np.tile(EYE_B, (N**2, 1))
    )
    # The old points are unchanged and first in order.
    np.testing.assert_array_equal(fused.points_world[: N**3], first.points_world)
    # A shift that stays inside every voxel (0.2 voxel) adds nothing.
    assert len(first.fuse(lattice(0.2 * LEAF), viewpoint_world=EYE_B, view_id=1)) == N**3
    assert fused.num_views == 2


def test_view_ids_and_viewpoints_are_recorded() -> None:
    first = FusedCloud(leaf_m=LEAF).fuse(lattice(), viewpoint_world=EYE_A, view_id=0)
    fused = first.fuse(lattice(10 * LEAF), viewpoint_world=EYE_B, view_id=3)
    assert len(fused) == 2 * N**3
    np.testing.assert_array_equal(np.unique(fused.view_ids), [0, 3])
    np.testing.assert_array_equal(
        fused.viewpoints_world[fused.view_ids == 0], np.tile(EYE_A, (N**3, 1))
    )
    np.testing.assert_array_equal(
        fused.viewpoints_world[fused.view_ids == 3], np.tile(EYE_B, (N**3, 1))
    )
    assert fused.view_ids.dtype == np.int64
    assert fused.points_world.shape == fused.viewpoints_world.shape == (2 * N**3, 3)


def test_fuse_mutates_neither_its_input_nor_the_old_cloud() -> None:
    pts = lattice()
    before = pts.copy()
    eye = EYE_A.copy()
    empty = FusedCloud(leaf_m=LEAF)
    first = empty.fuse(pts, viewpoint_world=eye, view_id=0)
    np.testing.assert_array_equal(pts, before)
    np.testing.assert_array_equal(eye, EYE_A)
    assert len(empty) == 0
    first_points = first.points_world.copy()
    first.fuse(lattice(10 * LEAF), viewpoint_world=EYE_B, view_id=1)
    np.testing.assert_array_equal(first.points_world, first_points)
    assert len(first) == N**3
    # The fused cloud does not alias the caller's array.
    pts[:] = 0.0
    np.testing.assert_array_equal(np.sort(first.points_world, axis=0), np.sort(before, axis=0))


def test_non_finite_points_are_dropped() -> None:
    pts = lattice()
    bad = np.array([[np.nan, 0.0, 0.0], [0.0, np.inf, 0.0], [0.0, 0.0, -np.inf]])
    cloud = FusedCloud(leaf_m=LEAF).fuse(np.vstack([bad, pts]), viewpoint_world=EYE_A, view_id=0)
    assert len(cloud) == N**3
    assert np.all(np.isfinite(cloud.points_world))


def test_default_normals_face_the_camera() -> None:
    pts = lattice()
    cloud = FusedCloud(leaf_m=LEAF).fuse(pts, viewpoint_world=EYE_A, view_id=0)
    expected = EYE_A - cloud.points_world
    expected /= np.linalg.norm(expected, axis=1, keepdims=True)
    np.testing.assert_allclose(cloud.normals_world, expected, atol=1e-12)


def test_opposite_faces_of_a_thin_wall_are_both_kept() -> None:
    # One layer of points (a wall thinner than a voxel) seen from +x and from -x.
    pts = lattice()
    plus_x = np.tile([1.0, 0.0, 0.0], (len(pts), 1))
    front = FusedCloud(leaf_m=LEAF).fuse(
        pts, normals_world=plus_x, viewpoint_world=[1.0, 0.0, 0.0], view_id=0
    )
    both = front.fuse(pts, normals_world=-plus_x, viewpoint_world=[-1.0, 0.0, 0.0], view_id=1)
    assert len(both) == 2 * N**3
    np.testing.assert_array_equal(both.normals_world[N**3 :], -plus_x)
    # The same face again, normals tilted but still mostly +x: nothing new.
    tilted = np.tile([0.9, 0.3, -0.3], (len(pts), 1))
    tilted /= np.linalg.norm(tilted, axis=1, keepdims=True)
    again = both.fuse(pts, normals_world=tilted, viewpoint_world=[1.0, 0.5, 0.0], view_id=2)
    assert len(again) == len(both)


def test_normals_must_match_the_points() -> None:
    with pytest.raises(ConfigError, match="normals"):
        FusedCloud(leaf_m=LEAF).fuse(
            lattice(), normals_world=np.zeros((3, 3)), viewpoint_world=EYE_A, view_id=0
        )


def test_fusing_an_empty_view_is_a_no_op() -> None:
    first = FusedCloud(leaf_m=LEAF).fuse(lattice(), viewpoint_world=EYE_A, view_id=0)
    again = first.fuse(np.zeros((0, 3)), viewpoint_world=EYE_B, view_id=1)
    assert len(again) == len(first)
    assert again.num_views == 1


@pytest.mark.parametrize("leaf", [0.0, -0.001, float("nan")])
def test_bad_leaf_raises_config_error(leaf: float) -> None:
    with pytest.raises(ConfigError, match="leaf"):
        FusedCloud(leaf_m=leaf)


def test_mismatched_arrays_raise_config_error() -> None:
    with pytest.raises(ConfigError, match="match"):
        FusedCloud(points_world=np.zeros((3, 3)), viewpoints_world=np.zeros((2, 3)))


@settings(max_examples=100, deadline=None)
@given(
    points=st.lists(
        st.tuples(*[st.floats(-0.5, 0.5, allow_nan=False) for _ in range(3)]),
        min_size=1,
        max_size=200,
    )
)
def test_voxel_keys_are_equal_exactly_for_points_in_one_voxel(points: list) -> None:
    pts = np.array(points)
    keys = voxel_keys(pts, LEAF)
    cells = np.floor(pts / LEAF).astype(np.int64)
    same_key = keys[:, None] == keys[None, :]
    same_cell = np.all(cells[:, None, :] == cells[None, :, :], axis=2)
    np.testing.assert_array_equal(same_key, same_cell)
    up = np.tile([0.0, 0.0, 1.0], (len(pts), 1))  # one normal bin: one point per voxel
    fused = FusedCloud(leaf_m=LEAF).fuse(pts, normals_world=up, viewpoint_world=EYE_A, view_id=0)
    assert len(fused) == len(np.unique(cells, axis=0))
