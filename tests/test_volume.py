"""perception/volume.py and grasp/swept_volume.py: the map of seen and unseen space, and grasps
tested against it, on a numpy box whose answers are known."""

from __future__ import annotations

import dataclasses
import pickle
from pathlib import Path
from typing import Any

import numpy as np
import pytest
import trimesh

from frames import BOX_HI, BOX_LO, HOME, H, K, W, render_box_mm
from viewgrasp import Explorer, PerceptionError
from viewgrasp.explorer import intrinsics_from_K
from viewgrasp.geometry import look_at, make_pose
from viewgrasp.grasp.gripper import GripperSpec
from viewgrasp.grasp.swept_volume import SweptVolume, SweptVolumeConfig, check_in_map
from viewgrasp.perception.volume import (
    FREE,
    OCCUPIED,
    OUTSIDE,
    UNKNOWN,
    VolumeMap,
    VolumeMapConfig,
    VoxelGrid,
)

INTR = intrinsics_from_K(K, W, H)
CENTRE = (BOX_LO + BOX_HI) / 2
SIDE_A = look_at(np.array([0.3, -0.45, 0.35]), CENTRE)  # sees the box's -y face (5 x 12 cm)
SIDE_B = look_at(np.array([0.3, 0.45, 0.35]), CENTRE)  # sees its +y face


def metres(T: np.ndarray) -> np.ndarray:
    return render_box_mm(T)[0].astype(np.float32) / 1000.0


def box_map(*views: np.ndarray) -> VolumeMap:
    volume = VolumeMap.from_points(np.vstack([BOX_LO, BOX_HI]), plane_world=(0.0, 0.0, 1.0, 0.0))
    for T in views:
        volume.integrate(metres(T), INTR, T)
    return volume


def test_in_front_of_a_seen_surface_is_free_and_behind_it_unknown() -> None:
    grid = box_map(HOME).grid()
    top = BOX_HI[2]
    above, on, inside = [0.3, 0.0, top + 0.03], [0.3, 0.0, top - 0.002], [0.3, 0.0, top - 0.06]
    assert grid.query([above, on, inside]).tolist() == [FREE, OCCUPIED, UNKNOWN]
    # Under the table, out of any camera's sight: unknown; beyond the cube: outside.
    assert grid.query([[0.3, 0.15, -0.025], [0.3, 0.0, 0.9]]).tolist() == [UNKNOWN, OUTSIDE]
    assert grid.frames == 1


def test_a_second_view_reveals_what_the_first_left_unknown() -> None:
    # 1 cm in front of the box's -y face at mid-height; the home camera looks past it onto
    # the table, so it is free already, but the voxel just inside that face is unknown until a
    # camera sees the face.
    inside_face = [0.3, -0.015 + 0.003, 0.06]
    assert box_map(HOME).grid().query([inside_face])[0] == UNKNOWN
    assert box_map(HOME, SIDE_A).grid().query([inside_face])[0] == OCCUPIED


def test_pixels_with_no_return_carve_nothing() -> None:
    volume = box_map()
    volume.integrate(np.zeros((H, W), np.float32), INTR, HOME)
    volume.integrate(np.full((H, W), np.nan, np.float32), INTR, HOME)
    counts = volume.grid().counts()
    assert counts["free"] == 0 and counts["occupied"] == 0 and volume.frames == 2
    # A hole in the image (a masked robot, a missing return) leaves its rays unknown.
    depth = metres(HOME)
    hole = np.zeros((H, W), bool)
    hole[200:280, 280:360] = True
    depth[hole] = 0.0
    holed = box_map()
    holed.integrate(depth, INTR, HOME)
    full = box_map(HOME).grid()
    free_lost = (full.states == FREE) & (holed.grid().states == UNKNOWN)
    assert np.count_nonzero(free_lost) > 100  # the voxels those rays would have carved
    assert np.count_nonzero((holed.grid().states == FREE) & (full.states != FREE)) == 0


def test_the_map_is_what_open3d_makes_of_the_frame_as_an_rgbd_image() -> None:
    # The map builds Open3D's RGBD image itself (no colour conversion): the TSDF must be the one
    # RGBDImage.create_from_color_and_depth gives, bit for bit, with holes, NaNs and returns at,
    # just under and beyond a truncation that float32 cannot hold exactly.
    from viewgrasp._o3d import o3d

    config = VolumeMapConfig(max_depth_m=0.45)
    depth = metres(HOME)
    at = np.float32(config.max_depth_m)
    depth[100:110, :] = np.nan
    depth[110:120, :] = 0.0
    depth[120:125, :] = at
    depth[125:130, :] = np.nextafter(at, np.float32(0))
    depth[130:135, :] = np.nextafter(at, np.float32(1))
    depth[135:138, :], depth[138:141, :], depth[141:144, :] = np.inf, -np.inf, -0.3
    assert (depth[np.isfinite(depth)] > config.max_depth_m).any()
    ours = VolumeMap.from_points(np.vstack([BOX_LO, BOX_HI]), config)
    ours.integrate(depth, INTR, HOME)
    ours.integrate(metres(SIDE_A), INTR, SIDE_A)  # the RGBD image is reused
    theirs = VolumeMap(ours.origin_world, config)
    fx, fy, cx, cy = INTR.fx_px, INTR.fy_px, INTR.cx_px, INTR.cy_px
    pinhole = o3d.camera.PinholeCameraIntrinsic(W, H, fx, fy, cx, cy)
    for image, T in ((depth, HOME), (metres(SIDE_A), SIDE_A)):
        clean = np.where(np.isfinite(image) & (image > 0), image, 0.0).astype(np.float32)
        rgbd = o3d.geometry.RGBDImage.create_from_color_and_depth(
            o3d.geometry.Image(np.zeros((H, W, 3), np.uint8)),
            o3d.geometry.Image(clean),
            depth_scale=1.0,
            depth_trunc=config.max_depth_m,
            convert_rgb_to_intensity=False,
        )
        theirs._volume.integrate(rgbd, pinhole, np.linalg.inv(T))
    np.testing.assert_array_equal(
        np.asarray(ours._volume.extract_volume_tsdf()),
        np.asarray(theirs._volume.extract_volume_tsdf()),
    )
    assert ours.grid().counts()["free"] > 0
    # A deep copy (the oracle copies explorers) goes on as the original does.
    import copy

    # ... and so does a pickled one (its TSDF travels as the float32 array Open3D stores).
    twin = copy.deepcopy(ours)
    pickled = pickle.loads(pickle.dumps(ours))
    for volume in (ours, twin, pickled):
        volume.integrate(metres(SIDE_B), INTR, SIDE_B)
    for other in (twin, pickled):
        np.testing.assert_array_equal(
            np.asarray(ours._volume.extract_volume_tsdf()),
            np.asarray(other._volume.extract_volume_tsdf()),
        )
        assert other.frames == ours.frames == 3
    np.testing.assert_array_equal(ours.grid().sdf_m, pickled.grid().sdf_m)


def test_the_snapshot_reads_the_tsdf_as_the_plain_formula_does_bit_for_bit() -> None:
    # grid() and the padded grids are computed in place for speed: the same bits as the plain
    # numpy formulas (np.where over the channels, np.pad), unseen voxels and the border NaN.
    volume = box_map(HOME)
    volume.integrate(metres(SIDE_A), INTR, SIDE_A)
    R = volume.config.resolution
    raw = np.asarray(volume._volume.extract_volume_tsdf(), dtype=np.float32).reshape(R, R, R, 2)
    plain = np.where(raw[..., 1] > 0, raw[..., 0] * volume.config.sdf_trunc_m, np.nan)
    grid = volume.grid()
    assert grid.sdf_m.dtype == np.float32 and np.isnan(grid.sdf_m).any()
    assert (grid.sdf_m < 0).any() and (grid.sdf_m > 0).any()
    bits = np.uint32
    np.testing.assert_array_equal(grid.sdf_m.view(bits), plain.astype(np.float32).view(bits))
    padded_sdf = np.pad(grid.sdf_m, 1, constant_values=np.nan).reshape(-1)
    padded_states = np.pad(grid.states, 1, constant_values=OUTSIDE).reshape(-1)
    np.testing.assert_array_equal(grid._padded_flat("sdf_m").view(bits), padded_sdf.view(bits))
    np.testing.assert_array_equal(grid.padded_states(), padded_states)
    plain_states = np.full(grid.sdf_m.shape, UNKNOWN, dtype=np.int8)
    plain_states[grid.sdf_m > grid.free_margin_m] = FREE
    plain_states[grid.sdf_m <= grid.free_margin_m] = OCCUPIED
    np.testing.assert_array_equal(grid.states, plain_states)
    assert set(np.unique(grid.states)) == {UNKNOWN, FREE, OCCUPIED}
    assert not grid.padded_states().flags.writeable


def test_the_snapshot_is_immutable_and_checks_its_input() -> None:
    grid = box_map(HOME).grid()
    with pytest.raises(ValueError):
        grid.states[0, 0, 0] = FREE
    with pytest.raises(PerceptionError, match="VoxelGrid needs"):
        VoxelGrid(np.zeros(2), 0.01, np.zeros((4, 4, 4), np.int8))
    with pytest.raises(PerceptionError, match="no object point"):
        VolumeMap.from_points(np.full((3, 3), np.nan))
    with pytest.raises(viewgrasp_config_error()):
        VolumeMapConfig(resolution=4)


def viewgrasp_config_error() -> type[Exception]:
    from viewgrasp import ConfigError

    return ConfigError


def squeeze_across_x(z: float = 0.09) -> np.ndarray:
    """The grasp pose closing across the box's 5 cm (x) from above, contacts at height z."""
    R = np.column_stack([[0.0, -1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, -1.0]])  # x, y, z=down
    return make_pose(R, [0.3, 0.0, z])


FAR_SIDE = look_at(np.array([0.75, 0.0, 0.35]), CENTRE)  # sees the +x face, away from home


@pytest.fixture(scope="module")
def swept() -> SweptVolume:
    return SweptVolume(GripperSpec.panda(), SweptVolumeConfig(), VolumeMapConfig().voxel_m)


def test_a_finger_through_never_seen_space_is_rejected(swept: SweptVolume) -> None:
    T = squeeze_across_x()
    # From home (x = 0.14 m) the box hides the space beyond its +x face: the +x finger would
    # go where no camera has looked (unknown, or in the band a TSDF marks behind the top face
    # along the camera's rays).
    one = box_map(HOME).grid()
    reason = check_in_map(T, 0.05, 0.07, one, swept, table_z_m=0.0)
    assert reason in ("approach_unknown", "approach_blocked")
    # Seen from beyond it too, the same grasp passes.
    both = box_map(HOME, FAR_SIDE).grid()
    assert check_in_map(T, 0.05, 0.07, both, swept, table_z_m=0.0) == "ok"
    # Lowered to 2 cm above the table, the palm reaches the box's top: blocked.
    low = squeeze_across_x(z=0.02)
    assert check_in_map(low, 0.05, 0.07, both, swept, table_z_m=0.0) == "approach_blocked"


def test_one_view_of_the_box_gives_no_thin_grasp_and_two_sides_give_its_3_cm() -> None:
    explorer = Explorer(planner="fixed", detector="antipodal")
    step = explorer.observe(metres(HOME), K, HOME)
    assert step.grasp is None or step.grasp.width_m > 0.025
    assert step.volume["frames"] == 1 and step.volume["points_outside"] == 0
    for T in (SIDE_A, SIDE_B):
        if step.stop_reason is None:
            step = explorer.observe(metres(T), K, T)
    assert step.grasp is not None, step.stop_reason
    assert step.grasp.width_m == pytest.approx(0.03, abs=0.003)


def test_the_issue_box_in_simulation_a_grasp_across_it_that_holds(tmp_path: Path) -> None:
    """A 5 x 3 x 12 cm box at pose 0, the fixed path: the episode goes on until a grasp across
    the box is clear in the map, and that grasp holds on the true box. (The issue's thin pair
    across the box's edge from the home view, which the detector without the map took, depends
    on the last bits of the home view: the synthetic box above shows the map's answer to it.)"""
    from viewgrasp import EpisodeConfig, verify_episode
    from viewgrasp.state_machine import run_episode

    mesh = tmp_path / "box.stl"
    trimesh.creation.box((0.05, 0.03, 0.12)).export(mesh)
    config = EpisodeConfig(object=str(mesh), pose=0, planner="fixed", detector="antipodal")
    result = verify_episode(run_episode(config))
    assert result.success and result.views > 1
    assert result.grasp is not None and result.grasp["width_m"] > 0.025
    assert result.grasp_verified and result.grasp_lifted, result.verification
    assert all(v.volume["points_outside"] == 0 for v in result.view_records)


def test_the_padded_lookups_are_the_voxel_index_lookups_everywhere() -> None:
    # query / sdf_nearest / padded_keys (one clipped key into a grid with a border) against the
    # per-axis index of voxel_index, on points inside, on cell faces, outside, far and NaN.
    rng = np.random.default_rng(3)
    R, v = 12, 0.01
    sdf = rng.uniform(-0.02, 0.02, (R, R, R)).astype(np.float32)
    sdf[rng.random((R, R, R)) < 0.3] = np.nan
    grid = VoxelGrid(np.array([0.1, -0.05, 0.0]), v, sdf, free_margin_m=0.005)
    pts = grid.origin_world + rng.uniform(-0.05, 0.17, (4000, 3))
    faces = grid.origin_world + rng.integers(-2, R + 3, (500, 3)) * v  # on cell boundaries
    odd = np.array([[np.nan, 0.1, 0.0], [1e30, 0.0, 0.0], [-np.inf, 0.0, 0.0]])
    pts = np.vstack([pts, faces, odd])
    with np.errstate(invalid="ignore"):
        idx, inside = grid.voxel_index(pts)
    i = idx[inside]
    want_state = np.full(len(pts), OUTSIDE, dtype=np.int8)
    want_state[inside] = grid.states[i[:, 0], i[:, 1], i[:, 2]]
    want_sdf = np.full(len(pts), np.nan, dtype=np.float32)
    want_sdf[inside] = grid.sdf_m[i[:, 0], i[:, 1], i[:, 2]]
    assert inside.any() and (~inside).any()
    assert grid.query(pts).tolist() == want_state.tolist()
    assert grid.sdf_nearest(pts).tobytes() == want_sdf.tobytes()
    keys = grid.padded_keys(pts)
    same = keys[:, None] == keys[None, :]
    same_voxel = (idx[:, None, :] == idx[None, :, :]).all(axis=2)
    both_inside = inside[:, None] & inside[None, :]
    assert (same[both_inside] == same_voxel[both_inside]).all()  # one key per voxel
    assert not same[inside][:, ~inside].any()  # outside points never share an inside key
    copy = pickle.loads(pickle.dumps(grid))  # the padded grids are not pickled, and rebuilt
    assert not copy._padded and copy.query(pts).tolist() == want_state.tolist()


def test_the_keys_of_columns_are_the_keys_of_rows_in_any_shape_and_any_size() -> None:
    # padded_keys_xyz (three coordinate arrays, as samples built axis by axis come) against
    # padded_keys of the same points as rows, inside, on cell faces, outside and NaN; then a
    # cloud larger than padded_keys' piece, whose keys come piece by piece.
    rng = np.random.default_rng(5)
    R, v = 10, 0.0125
    grid = VoxelGrid(np.array([-0.05, 0.02, 0.01]), v, np.full((R, R, R), np.nan, np.float32))
    pts = grid.origin_world + rng.uniform(-0.04, 0.17, (3000, 3))
    pts[:300] = grid.origin_world + rng.integers(-2, R + 3, (300, 3)) * v  # on cell faces
    pts[300, 1] = np.nan
    keys = grid.padded_keys(pts)
    rows = pts.reshape(30, 100, 3)
    columns = [np.ascontiguousarray(rows[..., axis]) for axis in range(3)]
    by_columns = grid.padded_keys_xyz(*columns)
    assert by_columns.shape == (30, 100) and by_columns.reshape(-1).tolist() == keys.tolist()
    assert grid.padded_keys_xyz(*columns, overwrite=True).reshape(-1).tolist() == keys.tolist()
    assert not np.array_equal(columns[0], rows[..., 0])  # overwritten, as asked
    assert keys.min() >= 0 and keys.max() < np.prod(grid.padded_shape)
    big = grid.origin_world + rng.uniform(-0.04, 0.17, (150_000, 3))
    assert grid.padded_keys(big).tolist() == grid.padded_keys_xyz(*big.T).tolist()
    # The centres of a flat padded mask are centers_world's of the inner mask, in its order.
    inner = rng.random((R, R, R)) < 0.2
    flat = np.zeros(int(np.prod(grid.padded_shape)), dtype=bool)
    grid.unpadded(flat)[...] = inner
    assert grid.padded_centers_world(flat).tobytes() == grid.centers_world(inner).tobytes()
    assert grid.padded_states()[grid.padded_keys(pts)].tolist() == grid.query(pts).tolist()


def test_sdf_between_voxel_centres_is_trilinear_and_unknown_stays_unknown() -> None:
    # A plane at x = 0.1 m: the signed distance of a voxel centre at x is 0.1 - x (in front of
    # the plane, x < 0.1, positive). Trilinear interpolation of a linear field is exact.
    R, v = 16, 0.01
    centres_x = (np.arange(R) + 0.5) * v
    sdf = np.broadcast_to((0.1 - centres_x)[:, None, None], (R, R, R)).astype(np.float32).copy()
    sdf[:, :, R // 2 :] = np.nan  # the upper half never seen
    grid = VoxelGrid(np.zeros(3), v, sdf)
    pts = np.array([[0.0537, 0.05, 0.03], [0.0912, 0.031, 0.02], [0.05, 0.05, 0.12]])
    got = grid.sdf_at(pts)
    np.testing.assert_allclose(got[:2], 0.1 - pts[:2, 0], atol=1e-6)
    assert np.isnan(got[2])  # its own voxel is unseen
    assert grid.sdf_at([[0.5, 0.0, 0.0]])[0] == np.inf  # outside the cube
    assert grid.query([[0.0537, 0.05, 0.03], [0.15, 0.05, 0.03]]).tolist() == [FREE, OCCUPIED]


def _sdf_at_corner_by_corner(grid: VoxelGrid, pts: np.ndarray) -> np.ndarray:
    """The plain form of ``sdf_at``: a gather per corner, seen corners summed in order."""
    idx, inside = grid.voxel_index(pts)
    out = np.full(len(pts), np.inf)
    sdf, (nx, ny, nz) = grid.sdf_m.reshape(-1), grid.sdf_m.shape
    p, own = pts[inside], idx[inside]
    seen = ~np.isnan(sdf[(own[:, 0] * ny + own[:, 1]) * nz + own[:, 2]])
    g = (p - grid.origin_world) / grid.voxel_m - 0.5
    lo = np.floor(g).astype(np.int64)
    f = g - lo
    corner = [[np.clip(lo[:, a] + d, 0, n - 1) for d in (0, 1)] for a, n in enumerate((nx, ny, nz))]
    share = [[1 - f[:, a], f[:, a]] for a in range(3)]
    total, weight = np.zeros(len(p)), np.zeros(len(p))
    for dx in (0, 1):
        for dy in (0, 1):
            for dz in (0, 1):
                w = share[0][dx] * share[1][dy] * share[2][dz]
                v = sdf[(corner[0][dx] * ny + corner[1][dy]) * nz + corner[2][dz]].astype(float)
                total += w * np.where(np.isnan(v), 0.0, v)
                weight += np.where(np.isnan(v), 0.0, w)
    out[inside] = np.where(seen & (weight > 0), total / np.maximum(weight, 1e-12), np.nan)
    return out


def test_sdf_at_is_the_corner_by_corner_sum_bit_for_bit() -> None:
    # sdf_at gathers all eight corners at once; the values must be those of the plain sum, on
    # a real map (seen, unseen and mixed corners, the cube's faces) and with points outside.
    grid = box_map(HOME).grid()
    rng = np.random.default_rng(3)
    lo, hi = grid.origin_world, grid.origin_world + grid.voxel_m * grid.resolution
    pts = rng.uniform(lo - 0.02, hi + 0.02, (20_000, 3))
    near = rng.uniform(np.array(BOX_LO) - 0.02, np.array(BOX_HI) + 0.02, (20_000, 3))
    for sample in (pts, near, near[(near >= lo).all(axis=1) & (near < hi).all(axis=1)]):
        got, want = grid.sdf_at(sample), _sdf_at_corner_by_corner(grid, sample)
        assert np.isfinite(got).any() and np.isnan(got).any()
        np.testing.assert_array_equal(got.view(np.uint64), want.view(np.uint64))
    assert np.isinf(grid.sdf_at(pts)).any()


def test_an_object_that_leaves_the_map_stops_the_explorer_with_the_reason() -> None:
    # A cube too small for the box (0.08 m): most of the fused cloud falls outside it.
    explorer = Explorer(planner="fixed", volume=VolumeMapConfig(side_m=0.08, resolution=16))
    step = explorer.observe(metres(HOME), K, HOME)
    if step.stop_reason is None:
        step = explorer.observe(metres(SIDE_A), K, SIDE_A)
    assert step.stop_reason == "object_lost"
    assert "left the map" in step.stop_detail and "VolumeMapConfig.side_m" in step.stop_detail
    assert step.volume["points_outside"] > 0.5 * step.fused_points


def test_the_uncertain_space_of_the_box_seen_from_above() -> None:
    """After the home view only the top is seen: the detector's leading candidates need the
    unknown space under it, which ``uncertain_space`` returns (all unknown voxels, below the
    top, on the box's footprint); seeing both long sides shrinks it."""
    from viewgrasp import AntipodalDetector

    explorer = Explorer(planner="grasp_driven", detector="antipodal")
    step = explorer.observe(metres(HOME), K, HOME)
    assert step.stop_reason is None and step.grasp is None
    grid = box_map(HOME).grid()
    uncertain = AntipodalDetector().uncertain_space(explorer.fused, grid)
    assert len(uncertain) > 20
    assert np.all(grid.query(uncertain) == UNKNOWN)
    assert np.all(uncertain[:, 2] < BOX_HI[2])
    assert np.all((uncertain[:, :2] > BOX_LO[:2] - 0.01) & (uncertain[:, :2] < BOX_HI[:2] + 0.01))
    both = box_map(HOME, SIDE_A, SIDE_B).grid()
    assert len(AntipodalDetector().uncertain_space(explorer.fused, both)) < len(uncertain)
    assert AntipodalDetector().uncertain_space(explorer.fused, None).shape == (0, 3)
    # The explorer asked the detector for the planner and timed it.
    assert "GRASP_UNCERTAINTY" in [s.state for s in step.stages]
    assert step.planner_info["gain_kind"] == "grasp"


def test_a_chain_asks_for_the_uncertain_space_only_from_its_second_planners_views() -> None:
    """``fixed_driven``'s second planner wants the uncertain space, its first does not: the
    explorer computes it (and records ``GRASP_UNCERTAINTY``) only on the views grasp_driven
    decides, once each, and grasp_driven decides as it does with the space given outright."""
    from viewgrasp import AntipodalDetector
    from viewgrasp.planners import ChainedPlanner, GraspDrivenPlanner, make_planner
    from viewgrasp.planners.base import ExplorationState

    class NoGrasp(AntipodalDetector):
        def detect(self, cloud: Any, volume: Any = None) -> list[Any]:
            super().detect(cloud, volume)  # prepares the cloud, as in an episode
            return []

    seen: list[ExplorationState] = []

    class Keeping(GraspDrivenPlanner):
        def next_view(self, state: ExplorationState) -> Any:
            seen.append(state)
            return super().next_view(state)

    chain = make_planner("fixed_driven")
    assert isinstance(chain, ChainedPlanner)
    chain = dataclasses.replace(chain, then=Keeping())
    explorer = Explorer(planner=chain, detector=NoGrasp())
    asked = []
    for _ in range(7):  # the home view again and again: the space under the top stays unknown
        step = explorer.observe(metres(HOME), K, HOME)
        assert step.stop_reason is None, step.stop_detail
        stages = [s.state for s in step.stages]
        asked.append((step.planner_info["decided_by"], stages.count("GRASP_UNCERTAINTY")))
    switch = next(view for view, (by, _) in enumerate(asked, start=1) if by == "grasp_driven")
    assert switch > 1
    after = len(asked) - switch + 1
    assert asked == [("fixed", 0)] * (switch - 1) + [("grasp_driven", 1)] * after
    # The last state's uncertain space, given outright, gives the same decision.
    last = seen[-1]
    given = dataclasses.replace(last, uncertain_world=last.uncertain_space_world())
    assert given.uncertain_world is not None and len(given.uncertain_world) > 0
    a, b = GraspDrivenPlanner().next_view(given), GraspDrivenPlanner().next_view(last)
    assert a.T_world_cam is not None and b.T_world_cam is not None
    np.testing.assert_array_equal(a.T_world_cam, b.T_world_cam)


def test_the_detector_prepares_a_cloud_once_for_detect_and_uncertain_space(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    """The explorer asks ``detect`` and then ``uncertain_space`` about one fused cloud: it is
    downsampled, smoothed and weighed once, and the answers are those of a detector that saw
    it first; another cloud, or a copy of the detector, starts afresh."""
    import copy
    import pickle

    from viewgrasp import AntipodalDetector, AntipodalDetectorConfig
    from viewgrasp.grasp import antipodal
    from viewgrasp.grasp.load import LoadConfig

    explorer = Explorer(planner="fixed", detector="antipodal")
    explorer.observe(metres(HOME), K, HOME)
    cloud, grid = explorer.fused, box_map(HOME).grid()
    fresh = AntipodalDetector().uncertain_space(cloud, grid)
    calls: list[int] = []
    real = antipodal.AntipodalDetector._prepare_new

    def counted(self: AntipodalDetector, c: Any, volume: Any) -> Any:
        calls.append(1)
        return real(self, c, volume)

    monkeypatch.setattr(antipodal.AntipodalDetector, "_prepare_new", counted)
    detector = AntipodalDetector()
    detector.detect(cloud, grid)
    np.testing.assert_array_equal(detector.uncertain_space(cloud, grid), fresh)
    assert len(calls) == 1
    detector.uncertain_space(dataclasses.replace(cloud), grid)  # an equal cloud, not the same
    assert len(calls) == 2
    for twin in (copy.deepcopy(detector), pickle.loads(pickle.dumps(detector))):
        assert twin._last is None
        np.testing.assert_array_equal(twin.uncertain_space(cloud, grid), fresh)
    # The load weighs the cloud alone, so another map of the same cloud is not prepared again;
    # with ``carve_free`` the load asks the map, and another map is.
    detector.detect(cloud, grid)
    calls.clear()
    detector.uncertain_space(cloud, box_map(HOME).grid())
    assert calls == []
    carving = AntipodalDetector(AntipodalDetectorConfig(load=LoadConfig(carve_free=True)))
    carving.detect(cloud, grid)
    carving.uncertain_space(cloud, grid)
    assert len(calls) == 1
    carving.uncertain_space(cloud, box_map(HOME).grid())
    assert len(calls) == 2
