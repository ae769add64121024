"""sim/collision_shape.py, sim/settle.py, truth/lift.py: V-HACD cache, settling, the lift test, and
recorded failures on bad input."""

from __future__ import annotations

import dataclasses
import hashlib
import json
import math
import re
from pathlib import Path

import numpy as np
import pytest
import trimesh

from clouds import hand_grasp
from viewgrasp import ConfigError, MeshError
from viewgrasp.geometry import make_pose, matrix_to_quat_wxyz, quantise_pose, quat_wxyz_to_matrix
from viewgrasp.sim.collision_shape import (
    _CACHE_VERSION,
    collision_shape,
    collision_shape_path,
    overhang_m,
)
from viewgrasp.sim.objects import ObjectSpec, PlacedObject, placed_at, resolve_object
from viewgrasp.sim.physics import PhysicsConfig, on_grid, with_shape
from viewgrasp.sim.settle import rested, settle
from viewgrasp.truth.lift import LiftConfig, LiftResult, lift_test


@pytest.fixture(scope="module")
def cache(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A fresh V-HACD cache for this module."""
    return tmp_path_factory.mktemp("vhacd")


@pytest.fixture(scope="module")
def physics(cache: Path) -> PhysicsConfig:
    return PhysicsConfig(cache_dir=cache)


@pytest.fixture(scope="module")
def lift_config(physics: PhysicsConfig) -> LiftConfig:
    return LiftConfig(physics=physics)


def _box(
    tmp_path_factory: pytest.TempPathFactory, extents: tuple[float, float, float], T: np.ndarray
) -> PlacedObject:
    """A box centred in its own frame, written to an .stl and placed with mesh pose ``T``."""
    path = tmp_path_factory.mktemp("meshes") / f"box_{'x'.join(map(str, extents))}.stl"
    trimesh.creation.box(extents=extents).export(path)
    return placed_at(resolve_object(str(path)), 0, T)


def _rot_x(deg: float) -> np.ndarray:
    c, s = math.cos(math.radians(deg)), math.sin(math.radians(deg))
    return np.array([[1.0, 0.0, 0.0], [0.0, c, -s], [0.0, s, c]])


@pytest.fixture(scope="module")
def standing_box(tmp_path_factory: pytest.TempPathFactory) -> PlacedObject:
    """A 5 x 5 x 10 cm box standing on the table at (0.3, 0)."""
    return _box(tmp_path_factory, (0.05, 0.05, 0.10), make_pose(np.eye(3), [0.3, 0.0, 0.05]))


@pytest.fixture(scope="module")
def edge_box(tmp_path_factory: pytest.TempPathFactory) -> PlacedObject:
    """A 5 x 8 x 12 cm box on its edge (45 deg about x), its lowest edge on the table."""
    R = _rot_x(45.0)
    lowest = (trimesh.creation.box(extents=(0.05, 0.08, 0.12)).vertices @ R.T)[:, 2].min()
    return _box(tmp_path_factory, (0.05, 0.08, 0.12), make_pose(R, [0.3, 0.0, -lowest]))


def test_box_on_its_edge_settles_face_down(edge_box: PlacedObject, physics: PhysicsConfig) -> None:
    result = settle(edge_box, seed=0, config=physics)
    assert result.status == "rest", result.reason
    assert result.collision_shape == "vhacd"
    down = rested(edge_box, result)
    assert abs(float(down.mesh_world.bounds[0, 2])) < 0.002  # lowest point on the table
    assert abs(result.clearance_m - float(down.mesh_world.bounds[0, 2])) < 1e-9
    # Some box axis is vertical: a face lies on the table.
    assert np.abs(result.T_world_obj_rest[2, :3]).max() > math.cos(math.radians(3.0))
    assert np.allclose(down.T_world_obj, result.T_world_obj_rest)
    assert down.spec == edge_box.spec and down.pose_index == edge_box.pose_index
    assert down.spawn_quat_wxyz == edge_box.spawn_quat_wxyz
    assert edge_box.T_world_obj[2, 3] != result.T_world_obj_rest[2, 3]  # input not changed
    x, y, z = result.rest_position_world
    assert (x, y, z) == tuple(result.T_world_obj_rest[:3, 3])
    assert abs(np.linalg.norm(result.rest_quat_wxyz) - 1.0) < 1e-12
    json.dumps(result.to_dict())


def test_same_seed_same_rest_pose_bit_identical(
    edge_box: PlacedObject, physics: PhysicsConfig
) -> None:
    first = settle(edge_box, seed=7, config=physics)
    second = settle(edge_box, seed=7, config=physics)
    assert np.array_equal(first.T_world_obj_rest, second.T_world_obj_rest)
    assert first.rest_quat_wxyz == second.rest_quat_wxyz
    assert first.settle_time_s == second.settle_time_s


def test_on_grid_the_rest_pose_lies_on_its_grid_near_the_plain_one(
    edge_box: PlacedObject, physics: PhysicsConfig
) -> None:
    plain = settle(edge_box, seed=7, config=physics)
    gridded = settle(edge_box, seed=7, config=on_grid(physics))
    assert gridded.status == plain.status == "rest"
    T = gridded.T_world_obj_rest
    steps = T[:3, 3] / 1e-4
    np.testing.assert_allclose(steps, np.round(steps), atol=1e-6)
    moved = T.copy()
    moved[:3, :3] *= 1 + 1e-15  # a last-bit neighbour rounds onto the same pose
    assert np.array_equal(
        quantise_pose(moved, step_m=1e-4, step_rad=1e-4),
        quantise_pose(T, step_m=1e-4, step_rad=1e-4),
    )
    # The 1 um drop grid moves the start by nothing physical; the rest pose stays close.
    assert np.max(np.abs(T[:3, 3] - plain.T_world_obj_rest[:3, 3])) < 1e-3
    assert np.max(np.abs(T[:3, :3] - plain.T_world_obj_rest[:3, :3])) < 1e-2


def test_grasp_across_two_faces_lifts_and_repeats(
    standing_box: PlacedObject, lift_config: LiftConfig
) -> None:
    # Contacts on the +-x faces, closing along x, from above. They sit 2.5 cm under the top
    # face: at mid-height (5 cm down) the palm, 3.9 cm above the grasp target, hits the top.
    grasp = hand_grasp((0.3, 0.0, 0.075), (1.0, 0.0, 0.0))
    result = lift_test(standing_box, grasp, seed=0, config=lift_config)
    assert result.lifted, result.detail
    assert result.reason == "lifted"
    assert result.object_rise_m >= 0.08
    assert 0.045 < result.finger_gap_m < 0.056  # the fingers hold the 5 cm box
    again = lift_test(standing_box, grasp, seed=0, config=lift_config)
    same = [f.name for f in dataclasses.fields(LiftResult) if f.name != "wall_time_s"]
    assert all(getattr(result, k) == getattr(again, k) for k in same)
    json.dumps(result.to_dict())
    # A grasp pose a few ulps away (another CPU's BLAS kernel) is sent to the same point of the
    # hand's 0.1 mm / 0.1 mrad grid: the same lift, bit for bit.
    T = grasp.T_world_grasp.copy()
    T[:3, 3] += 3e-15
    T[:3, :3] = quat_wxyz_to_matrix(np.array(matrix_to_quat_wxyz(T[:3, :3])) + 1e-15)
    nudged = lift_test(standing_box, dataclasses.replace(grasp, T_world_grasp=T), seed=0,
                       config=lift_config)  # fmt: skip
    assert all(getattr(result, k) == getattr(nudged, k) for k in same)


def test_palm_on_the_top_face_blocks_the_approach(
    standing_box: PlacedObject, lift_config: LiftConfig
) -> None:
    grasp = hand_grasp((0.3, 0.0, 0.05), (1.0, 0.0, 0.0))  # mid-height: the palm reaches the top
    result = lift_test(standing_box, grasp, seed=0, config=lift_config)
    assert (result.lifted, result.reason) == (False, "approach_blocked"), result.detail


def test_gripper_starting_inside_the_box_is_recorded(
    tmp_path_factory: pytest.TempPathFactory, lift_config: LiftConfig
) -> None:
    # A 30 cm tall box grasped at its middle from above: 10 cm back, palm and fingers are in it.
    tall = _box(tmp_path_factory, (0.05, 0.05, 0.30), make_pose(np.eye(3), [0.3, 0.0, 0.15]))
    grasp = hand_grasp((0.3, 0.0, 0.15), (1.0, 0.0, 0.0), opening=0.03)
    result = lift_test(tall, grasp, seed=0, config=lift_config)
    assert (result.lifted, result.reason) == (False, "gripper_starts_in_collision")
    assert "object" in result.detail
    assert result.sim_time_s == 0.0


def test_gripper_starting_in_the_table_is_recorded(
    standing_box: PlacedObject, lift_config: LiftConfig
) -> None:
    grasp = hand_grasp((0.3, 0.0, 0.10), (1.0, 0.0, 0.0), approach=(0.0, 0.0, 1.0))  # from below
    result = lift_test(standing_box, grasp, seed=0, config=lift_config)
    assert (result.lifted, result.reason) == (False, "gripper_starts_in_collision")
    assert "table" in result.detail


def test_grasp_in_the_air_beside_the_object_misses(
    standing_box: PlacedObject, lift_config: LiftConfig
) -> None:
    grasp = hand_grasp((0.3, 0.2, 0.05), (1.0, 0.0, 0.0))
    result = lift_test(standing_box, grasp, seed=0, config=lift_config)
    assert (result.lifted, result.reason) == (False, "missed"), result.detail
    assert abs(result.object_rise_m) < 1e-3
    assert result.finger_gap_m < 0.002  # closed on nothing


#: The squeeze of ``test_grasp_across_two_faces_lifts_and_repeats``, which lifts the 0.1 kg box.
SQUEEZE = ((0.3, 0.0, 0.075), (1.0, 0.0, 0.0))


def _detail_mm(result: LiftResult, label: str) -> float:
    """A length [mm] of the lift result's detail: ``"object pushed"`` or ``"hand"`` (off)."""
    found = re.search(rf"{label} (-?[0-9.]+) mm", result.detail)
    assert found, result.detail
    return float(found.group(1))


@pytest.mark.parametrize(
    ("physics_change", "lift_change"),
    [
        # 15 kg (147 N): more than the 2 x 30 N squeeze can hold even at pad-object mu 1.
        ({"density_kg_m3": 60_000.0, "max_mass_kg": 15.0}, {}),
        # 0.5 N per finger: at most 2 x 0.5 N x mu 0.5 (pad 1 x object 0.5) = 0.5 N of
        # friction for a box of 0.98 N.
        ({}, {"finger_force_n": 0.5}),
    ],
    ids=["too_heavy", "too_weak_a_squeeze"],
)
def test_a_grasp_that_cannot_hold_the_weight_slips(
    standing_box: PlacedObject,
    lift_config: LiftConfig,
    physics_change: dict[str, float],
    lift_change: dict[str, float],
) -> None:
    """The lifting squeeze, with the object too heavy or the squeeze too weak: both fingers
    touch the box after closing (so it is no miss), but it stays on the table."""
    physics = dataclasses.replace(lift_config.physics, **physics_change)
    config = dataclasses.replace(lift_config, physics=physics, **lift_change)
    result = lift_test(standing_box, hand_grasp(*SQUEEZE), seed=0, config=config)
    assert (result.lifted, result.reason) == (False, "slipped"), result.detail
    assert abs(result.object_rise_m) < 0.005  # the box never left the table
    # The hand reached the grasp pose (not approach_blocked) and did not push the box.
    assert _detail_mm(result, "hand") < 1.0
    assert _detail_mm(result, "object pushed") < 2.0


def test_frictionless_pads_do_not_lift_the_box(
    standing_box: PlacedObject, lift_config: LiftConfig
) -> None:
    """With pad mu 0 the pad-object mu (Bullet multiplies them) is 0: nothing holds the box.

    Before the pads' friction reached the fingers (it was set in one changeDynamics call with
    collisionMargin, which PyBullet applies to the base link) it lifted exactly as with mu 1.
    Now the box squirts out sideways (``pushed_away``; at pad mu 0.002-0.005 it ``slipped``), so
    only "not lifted" is asserted."""
    config = dataclasses.replace(lift_config, finger_friction=0.0)
    result = lift_test(standing_box, hand_grasp(*SQUEEZE), seed=0, config=config)
    assert not result.lifted, result.detail
    assert result.object_rise_m < 0.01


def test_a_finger_that_hits_the_side_pushes_the_object_away(
    standing_box: PlacedObject, lift_config: LiftConfig
) -> None:
    """A side grasp (approach along +x, closing along y, 4 cm up) centred 4.5 cm beside the
    box's centre line: the +y finger (y in [-0.010, 0.016]) is in front of the box's -x face
    (y in [-0.025, 0.025]) and, moving 10 cm in, shoves the box along +x until the fingertip
    stops 7 mm past the grasp target, at x = 0.307: 3.2 cm past the face's x = 0.275."""
    grasp = hand_grasp((0.3, -0.045, 0.04), (0.0, 1.0, 0.0), approach=(1.0, 0.0, 0.0))
    result = lift_test(standing_box, grasp, seed=0, config=lift_config)
    assert (result.lifted, result.reason) == (False, "pushed_away"), result.detail
    # More than push_tolerance_m (2 cm): about the fingertip's 3.2 cm.
    assert 25.0 < _detail_mm(result, "object pushed") < 40.0
    assert _detail_mm(result, "hand") < 1.0  # the box gave way: the hand got there
    assert abs(result.object_rise_m) < 0.005
    assert result.finger_gap_m < 0.002  # the fingers closed on nothing


def _flat_square() -> PlacedObject:
    """A 10 cm square of zero thickness, built directly (its spec names no file)."""
    v = np.array([[0.25, -0.05, 0.0], [0.35, -0.05, 0.0], [0.35, 0.05, 0.0], [0.25, 0.05, 0.0]])
    mesh = trimesh.Trimesh(v, [[0, 1, 2], [0, 2, 3]], process=False)
    spec = ObjectSpec("flat", "file", Path("/nonexistent/flat.obj"))
    return PlacedObject(spec, 0, (1.0, 0.0, 0.0, 0.0), np.eye(4), mesh)


def test_flat_mesh_gives_recorded_failures(physics: PhysicsConfig, lift_config: LiftConfig) -> None:
    flat = _flat_square()
    with pytest.raises(MeshError, match="flat"):
        collision_shape(flat.mesh_world, cache_dir=physics.cache_dir)
    result = settle(flat, seed=0, config=physics)
    assert (result.status, result.collision_shape) == ("shape_failed", "none")
    assert "flat" in result.reason
    assert np.array_equal(result.T_world_obj_rest, flat.T_world_obj)
    json.dumps(result.to_dict())
    lift = lift_test(
        flat, hand_grasp((0.3, 0.0, 0.01), (1.0, 0.0, 0.0)), seed=0, config=lift_config
    )
    assert (lift.lifted, lift.reason) == (False, "shape_failed")


def test_thin_plate_falls_back_to_its_convex_hull(
    tmp_path_factory: pytest.TempPathFactory, physics: PhysicsConfig
) -> None:
    # V-HACD writes no hull for a 0.2 mm plate (measured): its convex hull is used and said so.
    plate = _box(tmp_path_factory, (0.1, 0.1, 0.0002), make_pose(np.eye(3), [0.3, 0.0, 1e-4]))
    result = settle(plate, seed=0, config=physics)
    assert result.collision_shape == "convex_hull"
    assert result.status in ("rest", "not_at_rest")
    assert "convex hull" in result.reason


def test_object_spawned_beside_the_table_falls_off(
    tmp_path_factory: pytest.TempPathFactory, physics: PhysicsConfig
) -> None:
    outside = _box(tmp_path_factory, (0.05, 0.05, 0.10), make_pose(np.eye(3), [1.0, 0.0, 0.05]))
    result = settle(outside, seed=0, config=physics)
    assert result.status == "fell_off", result.reason
    assert "left the table" in result.reason


def test_sinking_under_the_threshold_counts_as_falling_through(
    standing_box: PlacedObject, physics: PhysicsConfig
) -> None:
    # Physically the table holds; a threshold above the drop height shows the classification.
    strict = dataclasses.replace(physics, fell_through_z_m=0.004)
    assert settle(standing_box, seed=0, config=strict).status == "fell_through"


def test_vhacd_cache_second_call_is_a_hit(cache: Path) -> None:
    mesh = trimesh.creation.icosphere(subdivisions=2, radius=0.03)
    first = collision_shape(mesh, cache_dir=cache)
    second = collision_shape(mesh, cache_dir=cache)
    assert (first.cache_hit, second.cache_hit) == (False, True)
    assert first.path == second.path == collision_shape_path(mesh, cache_dir=cache)
    assert first.path.is_file() and first.path.parent == cache
    # The hit is the flag and the same hulls, not a time (a wall-clock bound fails when busy).
    assert first.kind == "vhacd" and len(first.hulls_obj) >= 1
    for a, b in zip(first.hulls_obj, second.hulls_obj, strict=True):
        assert np.array_equal(a, b)
    # The decomposition stays in the mesh's own frame and hugs it (refitted to the vertices).
    hulls = np.vstack(first.hulls_obj)
    assert np.abs(hulls.min(axis=0) - mesh.bounds[0]).max() < 1e-3
    assert np.abs(hulls.max(axis=0) - mesh.bounds[1]).max() < 1e-3
    with pytest.raises(ConfigError):
        collision_shape(mesh, cache_dir=cache, resolution=10)


def test_vhacd_options_get_their_own_cache_file_and_are_checked(cache: Path) -> None:
    mesh = trimesh.creation.icosphere(subdivisions=2, radius=0.03)
    plain = collision_shape(mesh, cache_dir=cache)
    # The defaults' file is named as before the options existed (caches stay valid), and
    # V-HACD's own default values given are the defaults.
    key = hashlib.sha256(f"{_CACHE_VERSION} 100000".encode())
    key.update(np.ascontiguousarray(mesh.vertices, dtype=np.float64).tobytes())
    key.update(np.ascontiguousarray(mesh.faces, dtype=np.int64).tobytes())
    assert plain.path.name == f"{key.hexdigest()[:32]}-vhacd.obj"
    same = collision_shape(mesh, cache_dir=cache, concavity=0.0025, max_vertices_per_hull=64)
    assert same.path == plain.path and same.cache_hit
    finer = collision_shape(mesh, cache_dir=cache, concavity=0.0002, max_vertices_per_hull=256)
    assert finer.path != plain.path and finer.kind == "vhacd"
    again = collision_shape(mesh, cache_dir=cache, concavity=0.0002, max_vertices_per_hull=256)
    assert again.cache_hit and again.path == finer.path
    for bad in ({"concavity": 0.0}, {"concavity": float("nan")}, {"max_vertices_per_hull": 2}):
        with pytest.raises(ConfigError, match=next(iter(bad))):
            collision_shape(mesh, cache_dir=cache, **bad)  # type: ignore[arg-type]
    with pytest.raises(ConfigError, match="vhacd_concavity"):
        PhysicsConfig(vhacd_concavity=-1.0)
    with pytest.raises(ConfigError, match="vhacd_max_vertices_per_hull"):
        PhysicsConfig(vhacd_max_vertices_per_hull=True)  # type: ignore[arg-type]


def test_the_physics_shapes_by_name() -> None:
    base = on_grid()
    assert with_shape(base, "vhacd") is base and with_shape(None, "vhacd") is None
    fine = with_shape(base, "vhacd-fine")
    assert (fine.vhacd_resolution, fine.vhacd_concavity, fine.vhacd_max_vertices_per_hull) == (
        400_000, 0.0002, 256,
    )  # fmt: skip
    assert dataclasses.replace(fine, **{k: getattr(base, k) for k in (
        "vhacd_resolution", "vhacd_concavity", "vhacd_max_vertices_per_hull")}) == base  # fmt: skip
    with pytest.raises(ConfigError, match="unknown physics shape 'fat'"):
        with_shape(base, "fat")


def test_overhang_is_the_depth_inside_the_hulls_and_negative_outside() -> None:
    cube = trimesh.creation.box((0.02, 0.02, 0.02)).vertices  # one hull, |x|, |y|, |z| <= 1 cm
    points = np.array([[0.01, 0.0, 0.0], [0.007, 0.0, 0.0], [0.013, 0.0, 0.0], [0.0, 0.0, 0.0]])
    assert np.allclose(overhang_m([cube], points), [0.0, 0.003, -0.003, 0.01])
    # An L of two boxes as one convex hull bridges the inside corner: the shape is fatter there.
    arms = (((0.06, 0.02, 0.08), [0.02, 0.0, 0.0]), ((0.02, 0.06, 0.08), [0.0, 0.02, 0.0]))
    l_shape = trimesh.util.concatenate(
        [trimesh.creation.box(e, transform=make_pose(np.eye(3), c)) for e, c in arms]
    )
    corner = np.array([[0.01, 0.01, 0.0]])  # the L's inside corner, on the true surface
    # One hull: the corner lies 2 cm inside its nearest faces (x = -1 cm and y = -1 cm; the
    # bridging face is (6 - 2) / sqrt(2) = 2.8 cm away), where the true surface has none.
    one_hull = overhang_m([l_shape.vertices], corner)[0]
    two_hulls = overhang_m([m.vertices for m in l_shape.split(only_watertight=False)], corner)[0]
    assert one_hull == pytest.approx(0.02) and abs(two_hulls) < 1e-9
    with pytest.raises(ValueError, match="at least one hull"):
        overhang_m([], corner)
    with pytest.raises(ValueError, match=r"\(N, 3\)"):
        overhang_m([cube], np.zeros((2, 2)))
    with pytest.raises(MeshError, match="spans no volume"):
        overhang_m([cube[:3]], corner)


def test_configs_check_their_ranges() -> None:
    with pytest.raises(ConfigError, match="timestep_s"):
        PhysicsConfig(timestep_s=0.0)
    with pytest.raises(ConfigError, match="lateral_friction"):
        PhysicsConfig(lateral_friction=-0.1)
    with pytest.raises(ConfigError, match="table"):
        PhysicsConfig(table_x_range_m=(0.9, -0.3))
    with pytest.raises(ConfigError, match="min_mass_kg"):
        PhysicsConfig(min_mass_kg=2.0)
    with pytest.raises(ConfigError, match="finger_force_n"):
        LiftConfig(finger_force_n=0.0)
    with pytest.raises(ConfigError, match=r"hand_pose_step_m is in \[0, 0.01\]"):
        LiftConfig(hand_pose_step_m=0.5)
    with pytest.raises(ConfigError, match="hand_pose_step_rad"):
        LiftConfig(hand_pose_step_rad=float("nan"))
    for bad in (-0.01, 2.0, float("nan")):
        with pytest.raises(ConfigError, match=r"LiftConfig\.min_mass_kg"):
            LiftConfig(min_mass_kg=bad)
    assert PhysicsConfig(fell_off_z_m=-1.0).fell_off_z_m == -1.0
    with pytest.raises(ConfigError, match="rest_pose_step_m"):
        PhysicsConfig(rest_pose_step_m=-1e-4)
    with pytest.raises(ConfigError, match="drop_pose_step_rad"):
        PhysicsConfig(drop_pose_step_rad=float("nan"))


@pytest.fixture(scope="module")
def cup(tmp_path_factory: pytest.TempPathFactory) -> PlacedObject:
    """An 8 cm tall cup at (0.3, 0): a 5 mm wall of 8 cm outer diameter on a 5 mm floor."""
    wall = trimesh.creation.annulus(r_min=0.035, r_max=0.04, height=0.08, sections=48)
    wall.apply_translation((0.0, 0.0, 0.04))
    floor = trimesh.creation.cylinder(radius=0.04, height=0.005, sections=48)
    floor.apply_translation((0.0, 0.0, 0.0025))
    path = tmp_path_factory.mktemp("meshes") / "cup.stl"
    trimesh.util.concatenate([wall, floor]).export(path)
    return placed_at(resolve_object(str(path)), 0, make_pose(np.eye(3), [0.3, 0.0, 0.0]))


def test_a_shake_drops_a_cup_held_at_its_rim_with_too_little_force(
    cup: PlacedObject, cache: Path
) -> None:
    """From above, pads across the wall 1 cm below the rim: the cup hangs 3.75 cm off the
    grip, held against that torque by pad friction alone. At 10 N per finger it stays up
    through the hold (the threshold is about 8.5 N here) but not through a shake of 8 cm out
    and back per axis (peak 6.3 m/s^2); the default 30 N holds it through the same shake."""
    physics = PhysicsConfig(cache_dir=cache, density_kg_m3=3000.0)  # hulls of ~0.25 kg
    rim = hand_grasp((0.3375, 0.0, 0.07), (1.0, 0.0, 0.0), width=0.005, opening=0.03)
    weak = LiftConfig(physics=physics, finger_force_n=10.0, shake_distance_m=0.08)
    assert weak.shake_peak_acceleration_m_s2 == pytest.approx(6.3, abs=0.05)
    still = lift_test(cup, rim, seed=0, config=dataclasses.replace(weak, shake_distance_m=0.0))
    assert (still.lifted, still.reason) == (True, "lifted"), still.detail
    shaken = lift_test(cup, rim, seed=0, config=weak)
    assert (shaken.lifted, shaken.reason) == (False, "dropped_in_shake"), shaken.detail
    assert shaken.object_rise_m < 0.01  # back on the table
    assert _detail_mm(shaken, "before the shake") > 80.0  # it was up before
    strong = lift_test(cup, rim, seed=0, config=dataclasses.replace(weak, finger_force_n=30.0))
    assert (strong.lifted, strong.reason) == (True, "lifted"), strong.detail


def test_the_lift_uses_ycb_published_masses(
    standing_box: PlacedObject, lift_config: LiftConfig
) -> None:
    """The pitcher's published 178 g, not the 1.24 kg its solid hulls would weigh; a mesh YCB
    does not list keeps the hull estimate (mass_kg None)."""
    from viewgrasp.sim.masses import YCB_MASS_KG, published_mass_kg
    from viewgrasp.sim.objects import catalogue

    ycb = {name for name, spec in catalogue().items() if spec.source == "ycb"}
    assert set(YCB_MASS_KG) <= ycb  # every listed name is a catalogue object
    assert published_mass_kg(resolve_object("019_pitcher_base")) == pytest.approx(0.178)
    assert published_mass_kg(resolve_object("025_mug", scale=0.5)) == pytest.approx(0.118 / 8)
    assert published_mass_kg(resolve_object("063-a_marbles")) is None  # a kit: no per-piece mass
    assert published_mass_kg(resolve_object("duck")) is None
    # The 5 x 5 x 10 cm box's hulls weigh 0.1 kg; named as the bleach bottle it weighs the
    # bottle's 1.131 kg: 10 N per finger carries 2 x 0.5 x 10 N = 10 N, not its 11.1 N.
    bottle = dataclasses.replace(
        standing_box, spec=ObjectSpec("021_bleach_cleanser", "ycb", standing_box.spec.path)
    )
    weak = dataclasses.replace(lift_config, finger_force_n=10.0)
    heavy = lift_test(bottle, hand_grasp(*SQUEEZE), seed=0, config=weak)
    assert (heavy.reason, heavy.mass_kg) == ("slipped", pytest.approx(1.131)), heavy.detail
    light = lift_test(standing_box, hand_grasp(*SQUEEZE), seed=0, config=weak)
    assert (light.reason, light.mass_kg) == ("lifted", None), light.detail


def test_a_mesh_file_gets_its_mass_from_the_masses_file_beside_it(
    standing_box: PlacedObject, lift_config: LiftConfig, tmp_path: Path
) -> None:
    """A user's mesh named in its folder's masses.json is lifted at that mass: the box at the
    bleach bottle's 1.131 kg slips where its 0.1 kg hull estimate lifts (as above)."""
    import json
    import shutil

    from viewgrasp import MeshError
    from viewgrasp.sim.masses import MASSES_FILE, known_mass_kg, unmatched_mass_names

    mesh = tmp_path / "part.stl"
    shutil.copy(standing_box.spec.path, mesh)
    spec = resolve_object(str(mesh))
    assert known_mass_kg(spec) is None  # no table: the hull estimate
    table = tmp_path / MASSES_FILE
    shutil.copy(mesh, tmp_path / "other.stl")
    table.write_text(json.dumps({"other.stl": 0.5}))
    assert known_mass_kg(spec) is None  # the table does not name it
    table.write_text(json.dumps({"other.stl": 0.5, "prat.stl": 1.0}))  # a misspelt name
    assert known_mass_kg(spec) is None  # still the estimate: the CLI warns of the name
    assert unmatched_mass_names(tmp_path) == (
        f"'{table}' names no file of its folder: 'prat.stl' (did you mean 'part.stl'?)"
    )
    table.write_text(json.dumps({"part.stl": 1.131}))
    assert known_mass_kg(resolve_object(str(mesh), scale=0.5)) == 1.131  # a unit, not a size
    part = dataclasses.replace(standing_box, spec=spec)
    weak = dataclasses.replace(lift_config, finger_force_n=10.0)
    heavy = lift_test(part, hand_grasp(*SQUEEZE), seed=0, config=weak)
    assert (heavy.reason, heavy.mass_kg) == ("slipped", pytest.approx(1.131)), heavy.detail
    for bad, match in (("{", "cannot read"), ("[1]", "must map"), ('{"part.stl": -1}', "> 0"),
                       ('{"part.stl": "heavy"}', "> 0")):  # fmt: skip
        table.write_text(bad)
        with pytest.raises(MeshError, match=match):
            known_mass_kg(spec)


def test_a_light_object_stays_in_the_grip(
    standing_box: PlacedObject, lift_config: LiftConfig
) -> None:
    """The 5 x 5 x 10 cm box named as YCB's 18 g strawberry: the default squeeze lifts it and
    holds it through the shake at its own 18 g, without the mass floor (at 70 N PyBullet's
    240 Hz solver threw such light objects out of the grip, see LiftConfig); by default it is
    lifted as if it weighed the floor's 50 g, and holds too."""
    berry = dataclasses.replace(
        standing_box, spec=ObjectSpec("012_strawberry", "ycb", standing_box.spec.path)
    )
    no_floor = dataclasses.replace(lift_config, min_mass_kg=0.0)
    result = lift_test(berry, hand_grasp(*SQUEEZE), seed=0, config=no_floor)
    assert (result.reason, result.mass_kg) == ("lifted", pytest.approx(0.018)), result.detail
    assert 0.045 < result.finger_gap_m < 0.056
    floored = lift_test(berry, hand_grasp(*SQUEEZE), seed=0, config=lift_config)
    assert (floored.reason, floored.mass_kg) == ("lifted", pytest.approx(0.05)), floored.detail


def test_a_dice_squeezed_out_of_the_grip_is_lifted_with_the_mass_floor(
    tmp_path_factory: pytest.TempPathFactory, lift_config: LiftConfig
) -> None:
    """A 1.6 cm cube named as YCB's 5.2 g dice, squeezed across its middle: the 30 N grip
    throws it out (the fingers close on nothing), which is PyBullet's contact solver, not the
    load: lifted as if it weighed 50 g (``min_mass_kg``), the same grasp holds through the
    shake (the default; 0 turns the floor off). The floor only raises a mass: the 18 g
    strawberry's box keeps its 18 g at a 10 g floor."""
    cube = _box(tmp_path_factory, (0.016, 0.016, 0.016), make_pose(np.eye(3), [0.3, 0.0, 0.008]))
    dice = dataclasses.replace(cube, spec=ObjectSpec("062_dice", "ycb", cube.spec.path))
    squeeze = hand_grasp((0.3, 0.0, 0.008), (0.0, 1.0, 0.0), width=0.016, opening=0.036)
    floor = lift_config
    assert floor.min_mass_kg == 0.05  # the default, the hull estimate's floor
    light = lift_test(dice, squeeze, seed=0, config=dataclasses.replace(floor, min_mass_kg=0.0))
    assert not light.lifted and light.mass_kg == pytest.approx(0.0052), light.detail
    assert light.finger_gap_m < 0.002  # closed on nothing: thrown out
    floored = lift_test(dice, squeeze, seed=0, config=floor)
    assert (floored.reason, floored.mass_kg) == ("lifted", pytest.approx(0.05)), floored.detail
    assert 0.014 < floored.finger_gap_m < 0.02  # closed on the 16 mm cube
    berry = dataclasses.replace(cube, spec=ObjectSpec("012_strawberry", "ycb", cube.spec.path))
    kept = lift_test(berry, squeeze, seed=0, config=dataclasses.replace(floor, min_mass_kg=0.01))
    assert kept.mass_kg == pytest.approx(0.018)
