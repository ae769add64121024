"""truth/geometric.py: the geometric check of a grasp against the true mesh, on exact boxes."""

from __future__ import annotations

import dataclasses
import json
import math

import numpy as np
import numpy.typing as npt
import pytest
import trimesh
from hypothesis import given, settings
from hypothesis import strategies as st

from viewgrasp._errors import ConfigError, MeshError
from viewgrasp.geometry import make_pose, unit
from viewgrasp.grasp.base import Grasp
from viewgrasp.grasp.gripper import GripperSpec
from viewgrasp.truth.geometric import (
    REASONS,
    GeometricCheck,
    GeometricCheckConfig,
    TrueObject,
    check_grasp,
)

FloatArray = npt.NDArray[np.float64]
DOWN = (0.0, 0.0, -1.0)
CFG = GeometricCheckConfig()


def box(
    extents: tuple[float, float, float], center_xy: tuple[float, float] = (0.3, 0.0)
) -> trimesh.Trimesh:
    """An axis-aligned box standing on z = 0, centred over ``center_xy``."""
    center = (center_xy[0], center_xy[1], extents[2] / 2.0)
    return trimesh.creation.box(extents=extents, transform=make_pose(np.eye(3), center))


def union(*meshes: trimesh.Trimesh) -> trimesh.Trimesh:
    """One mesh holding all the given meshes' triangles."""
    both = trimesh.util.concatenate(list(meshes))
    assert isinstance(both, trimesh.Trimesh)
    return both


def make_grasp(
    a: npt.ArrayLike,
    b: npt.ArrayLike,
    n_a: npt.ArrayLike,
    n_b: npt.ArrayLike,
    *,
    approach: npt.ArrayLike = DOWN,
    opening: float = 0.07,
) -> Grasp:
    """A grasp per gripper.py: y = unit(b - a), z = approach, x = y x z, origin = midpoint."""
    pa, pb = np.asarray(a, float), np.asarray(b, float)
    y = unit(pb - pa)
    z = np.asarray(approach, float)
    z = unit(z - (z @ y) * y)
    T = make_pose(np.column_stack([np.cross(y, z), y, z]), (pa + pb) / 2.0)
    width = float(np.linalg.norm(pb - pa))
    return Grasp(pa, pb, unit(n_a), unit(n_b), width, 360.0, T, opening)


def across_x(
    z: float, half: float = 0.025, *, approach: npt.ArrayLike = DOWN, opening: float = 0.07
) -> Grasp:
    """Contacts on the -x and +x faces of a box centred at x = 0.3, at height z."""
    a, b = (0.3 - half, 0.0, z), (0.3 + half, 0.0, z)
    return make_grasp(a, b, (-1, 0, 0), (1, 0, 0), approach=approach, opening=opening)


@pytest.fixture(scope="module")
def tall_box() -> TrueObject:
    """The 5 x 5 x 10 cm box standing on the table at (0.3, 0)."""
    return TrueObject(box((0.05, 0.05, 0.10)), seed=0)


def test_grasp_across_two_faces_verifies(tall_box: TrueObject) -> None:
    # From above, 2 cm below the top: the palm starts 3.9 cm above the grasp target, clear of it.
    check = check_grasp(across_x(0.08), tall_box, config=CFG)
    assert (check.ok, check.reason) == (True, "ok")
    assert check.contact_distance_a_m < 1e-6 and check.contact_distance_b_m < 1e-6
    assert check.cone_angle_a_deg == pytest.approx(0.0, abs=1e-3)
    assert check.cone_angle_b_deg == pytest.approx(0.0, abs=1e-3)
    assert check.true_width_m == pytest.approx(0.05, abs=1e-6)
    assert check.colliding_points == 0 and check.embedded_boxes == 0
    # At mid height from the side (approach along +y world) it verifies too.
    side = check_grasp(across_x(0.05, approach=(0, 1, 0)), tall_box, config=CFG)
    assert side.reason == "ok"


def test_mid_height_from_above_puts_the_palm_on_the_top(tall_box: TrueObject) -> None:
    check = check_grasp(across_x(0.05), tall_box, config=CFG)
    assert check.reason == "collides_with_object" and not check.ok
    assert check.colliding_points is not None and check.colliding_points > 100


def test_contact_in_the_air_fails(tall_box: TrueObject) -> None:
    g = make_grasp((0.255, 0, 0.08), (0.325, 0, 0.08), (-1, 0, 0), (1, 0, 0))
    check = check_grasp(g, tall_box, config=CFG)
    assert check.reason == "contact_off_surface" and not check.ok
    assert check.contact_distance_a_m == pytest.approx(0.02, abs=1e-6)
    assert check.contact_distance_b_m < 1e-6
    assert check.cone_angle_a_deg is None and check.true_width_m is None


def test_tolerance_is_the_boundary(tall_box: TrueObject) -> None:
    tol = CFG.surface_tolerance_m
    for off, reason in ((0.9 * tol, "ok"), (1.1 * tol, "contact_off_surface")):
        g = make_grasp((0.275 - off, 0, 0.08), (0.325, 0, 0.08), (-1, 0, 0), (1, 0, 0))
        assert check_grasp(g, tall_box, config=CFG).reason == reason


def test_wider_than_the_gripper_fails() -> None:
    wide = TrueObject(box((0.12, 0.12, 0.10)), num_samples=2000)
    check = check_grasp(across_x(0.08, half=0.06, opening=0.08), wide, config=CFG)
    assert check.reason == "too_wide"
    assert check.true_width_m == pytest.approx(0.12, abs=1e-5)


def test_wider_than_the_opening_fails(tall_box: TrueObject) -> None:
    check = check_grasp(across_x(0.08, opening=0.04), tall_box, config=CFG)
    assert check.reason == "too_wide"
    assert check.true_width_m == pytest.approx(0.05, abs=1e-6)


def test_fingers_through_the_table_fail(tall_box: TrueObject) -> None:
    check = check_grasp(across_x(0.003), tall_box, config=CFG)
    assert check.reason == "collides_with_table"
    tip = CFG.gripper.finger_base_z_m + CFG.gripper.finger_length_m - CFG.gripper.grasp_target_z_m
    assert check.lowest_box_z_m == pytest.approx(0.003 - tip, abs=1e-9)
    assert check.colliding_points is None
    # The clearance raises the floor: fingertips 2.8 mm above the table pass with 0, not 5 mm.
    low = across_x(0.01)
    assert check_grasp(low, tall_box, config=CFG).reason != "collides_with_table"
    strict = GeometricCheckConfig(table_clearance_m=0.005)
    assert check_grasp(low, tall_box, config=strict).reason == "collides_with_table"


def test_adjacent_faces_are_outside_the_cone(tall_box: TrueObject) -> None:
    g = make_grasp((0.275, 0, 0.08), (0.3, 0.025, 0.08), (-1, 0, 0), (0, 1, 0), opening=0.06)
    check = check_grasp(g, tall_box, config=CFG)
    assert check.reason == "outside_friction_cone"
    assert check.cone_angle_a_deg == pytest.approx(45.0, abs=1e-3)
    assert check.cone_angle_b_deg == pytest.approx(45.0, abs=1e-3)
    assert check.cone_half_angle_deg == pytest.approx(math.degrees(math.atan(0.5)))
    # mu = 1.5 opens the cone to 56 deg: the same contacts pass the cone test.
    loose = GeometricCheckConfig(friction_coefficient=1.5)
    assert check_grasp(g, tall_box, config=loose).reason != "outside_friction_cone"


def test_palm_through_a_taller_part_fails() -> None:
    low = box((0.05, 0.05, 0.04))
    tower = box((0.04, 0.04, 0.15), center_xy=(0.3, 0.045))
    truth = TrueObject(union(low, tower), num_samples=5000)
    check = check_grasp(across_x(0.02), truth, config=CFG)
    assert check.reason == "collides_with_object"
    assert check.true_width_m == pytest.approx(0.05, abs=1e-6)
    alone = TrueObject(low, num_samples=5000)
    assert check_grasp(across_x(0.02), alone, config=CFG).reason == "ok"


def test_a_box_inside_the_object_collides() -> None:
    # A 20 cm block with a 5 cm slot-free face pair: the fingers would be inside the material.
    big = TrueObject(box((0.05, 0.30, 0.30)), num_samples=0)
    check = check_grasp(across_x(0.2, approach=(0, 1, 0)), big, config=CFG)
    assert check.reason == "collides_with_object"
    assert check.colliding_points == 0 and check.embedded_boxes is not None
    assert check.embedded_boxes >= 1


def test_thin_wall_pinch_uses_the_face_the_finger_meets() -> None:
    plate = TrueObject(box((0.001, 0.05, 0.10)), num_samples=5000)
    # Contact a lies inside the 1 mm wall, nearer its +x face: the closest face points the
    # wrong way, the face finger a meets (the -x one) is inside the cone.
    g = make_grasp((0.3003, 0, 0.08), (0.3005, 0, 0.08), (-1, 0, 0), (1, 0, 0), opening=0.02)
    check = check_grasp(g, plate, config=CFG)
    assert check.reason == "ok"
    assert check.true_width_m == pytest.approx(0.001, abs=1e-5)


def test_material_behind_a_pad_is_not_width() -> None:
    # A low block just behind finger b's pad, under the fingertips: neither width nor collision.
    plate = box((0.001, 0.05, 0.10))
    block = trimesh.creation.box(
        (0.025, 0.05, 0.05), transform=make_pose(np.eye(3), (0.3475, 0, 0.025))
    )
    truth = TrueObject(union(plate, block), num_samples=5000)
    g = make_grasp((0.2995, 0, 0.08), (0.3005, 0, 0.08), (-1, 0, 0), (1, 0, 0), opening=0.02)
    check = check_grasp(g, truth, config=CFG)
    assert check.reason == "ok"
    assert check.true_width_m == pytest.approx(0.001, abs=1e-5)


def two_squares() -> TrueObject:
    """Two outward-facing squares at x = 0.3 -+ 0.025, |y| <= 0.025, z from 0 to 0.1."""
    corners = np.array([[0, -1, 0], [0, 1, 0], [0, 1, 1], [0, -1, 1]], float) * [0, 0.025, 0.1]
    left, right = corners + np.array([0.275, 0, 0]), corners + np.array([0.325, 0, 0])
    faces = [[0, 2, 1], [0, 3, 2], [4, 5, 6], [4, 6, 7]]
    truth = TrueObject(trimesh.Trimesh(np.vstack([left, right]), faces), num_samples=2000)
    assert truth.normals_oriented and not truth.is_watertight
    return truth


def test_a_closing_line_past_the_object_is_measured_across_the_pads() -> None:
    # The contacts lie 1 mm past the squares' y edge: the closing line through the grasp centre
    # meets nothing, but the pads (17.4 mm wide, across y) cover the squares with their inner
    # half, and squeeze them there: the width is measured along the pads' grid.
    truth = two_squares()
    g = make_grasp((0.275, 0.026, 0.08), (0.325, 0.026, 0.08), (-1, 0, 0), (1, 0, 0))
    check = check_grasp(g, truth, config=CFG)
    assert check.contact_distance_a_m == pytest.approx(0.001, abs=1e-6)
    assert check.reason == "ok", check
    assert check.true_width_m == pytest.approx(0.05, abs=1e-5)
    on = make_grasp((0.275, 0.02, 0.08), (0.325, 0.02, 0.08), (-1, 0, 0), (1, 0, 0))
    assert check_grasp(on, truth, config=CFG).reason == "ok"


def test_pads_that_meet_nothing_miss() -> None:
    # The same contacts, the hand 2 cm further along y: no line through the pads meets a square.
    g = make_grasp((0.275, 0.026, 0.08), (0.325, 0.026, 0.08), (-1, 0, 0), (1, 0, 0))
    T = g.T_world_grasp.copy()
    T[1, 3] += 0.02
    check = check_grasp(dataclasses.replace(g, T_world_grasp=T), two_squares(), config=CFG)
    assert check.reason == "misses_object" and check.true_width_m == 0.0


def open_box() -> trimesh.Trimesh:
    """The 5 x 5 x 10 cm box without its top face (not watertight)."""
    mesh = box((0.05, 0.05, 0.10))
    keep = mesh.face_normals[:, 2] < 0.5
    return trimesh.Trimesh(mesh.vertices, mesh.faces[keep], process=False)


def test_non_watertight_mesh_gives_sensible_results() -> None:
    truth = TrueObject(open_box(), num_samples=5000)
    assert not truth.is_watertight and truth.normals_oriented
    assert check_grasp(across_x(0.08), truth, config=CFG).reason == "ok"
    assert check_grasp(across_x(0.003), truth, config=CFG).reason == "collides_with_table"
    g = make_grasp((0.255, 0, 0.08), (0.325, 0, 0.08), (-1, 0, 0), (1, 0, 0))
    assert check_grasp(g, truth, config=CFG).reason == "contact_off_surface"
    # Inconsistent winding: face normals are oriented by the grasp's own normals.
    mesh = open_box()
    faces = mesh.faces.copy()
    faces[::3] = faces[::3, ::-1]
    flipped = TrueObject(trimesh.Trimesh(mesh.vertices, faces, process=False), num_samples=5000)
    assert not flipped.normals_oriented
    assert check_grasp(across_x(0.08), flipped, config=CFG).reason == "ok"
    assert check_grasp(across_x(0.05), flipped, config=CFG).reason == "collides_with_object"
    adjacent = make_grasp((0.275, 0, 0.08), (0.3, 0.025, 0.08), (-1, 0, 0), (0, 1, 0))
    assert check_grasp(adjacent, flipped, config=CFG).reason == "outside_friction_cone"


@settings(max_examples=30, deadline=None)
@given(turn_deg=st.floats(-180.0, 180.0))
def test_turning_the_approach_only_changes_collisions(
    tall_box: TrueObject, turn_deg: float
) -> None:
    # About the closing axis (world x), from straight down: contacts, cones and width stay put.
    t = math.radians(turn_deg)
    approach = (0.0, math.sin(t), -math.cos(t))
    check = check_grasp(across_x(0.05, approach=approach), tall_box, config=CFG)
    assert check.reason in (
        "ok",
        "collides_with_table",
        "collides_with_object",
        "approach_collides",
    )
    assert check.true_width_m == pytest.approx(0.05, abs=1e-6)
    if abs(turn_deg) > 150:  # from below: the palm is under the table
        assert check.reason == "collides_with_table"
    if check.reason == "approach_collides":  # from below the horizontal: through the table
        assert abs(turn_deg) > 90 and check.approach_lowest_z_m is not None
        assert check.approach_lowest_z_m < 0.0


def test_result_is_json_ready_and_round_trips(tall_box: TrueObject) -> None:
    for g in (across_x(0.08), across_x(0.003), across_x(0.08, opening=0.04)):
        check = check_grasp(g, tall_box)
        data = json.loads(json.dumps(check.to_dict()))
        assert data["reason"] in REASONS and data["ok"] == (data["reason"] == "ok")
        assert GeometricCheck.from_dict(data) == check


def test_result_rejects_inconsistent_values() -> None:
    with pytest.raises(ConfigError, match="contradicts"):
        GeometricCheck(
            ok=True,
            reason="too_wide",
            contact_distance_a_m=0.0,
            contact_distance_b_m=0.0,
            cone_half_angle_deg=26.0,
        )
    with pytest.raises(ConfigError, match="unknown check reason"):
        GeometricCheck(
            ok=False,
            reason="bad",  # type: ignore[arg-type]
            contact_distance_a_m=0.0,
            contact_distance_b_m=0.0,
            cone_half_angle_deg=26.0,
        )
    with pytest.raises(ConfigError):
        GeometricCheck.from_dict({"ok": True})


@pytest.mark.parametrize(
    "kwargs",
    [
        {"surface_tolerance_m": 0.0},
        {"surface_tolerance_m": -0.001},
        {"surface_tolerance_m": float("nan")},
        {"friction_coefficient": 0.0},
        {"friction_coefficient": float("inf")},
        {"table_clearance_m": -0.001},
        {"table_z_m": float("inf")},
        {"surface_tolerance_m": True},
        {"gripper": "panda"},
    ],
)
def test_bad_config_raises(kwargs: dict[str, object]) -> None:
    with pytest.raises(ConfigError):
        GeometricCheckConfig(**kwargs)  # type: ignore[arg-type]


def test_bad_true_object_input_raises() -> None:
    with pytest.raises(ConfigError):
        TrueObject(box((0.05, 0.05, 0.1)), num_samples=-1)
    with pytest.raises(MeshError):
        TrueObject(trimesh.Trimesh(np.zeros((3, 3)), np.zeros((0, 3), int)))
    with pytest.raises(MeshError):
        TrueObject(trimesh.Trimesh(np.zeros((3, 3)), [[0, 1, 2]], process=False))


def test_true_object_sample_is_seeded_and_on_the_surface() -> None:
    mesh = box((0.05, 0.05, 0.10))
    a, b = TrueObject(mesh, num_samples=500, seed=3), TrueObject(mesh, num_samples=500, seed=3)
    np.testing.assert_array_equal(a.surface_points_world, b.surface_points_world)
    assert len(a.surface_points_world) == 8 + 500
    assert a.surface_distance_m(a.surface_points_world).max() < 1e-6
    assert not a.surface_points_world.flags.writeable


def test_ycb_bowl_checks_without_exceptions() -> None:
    from viewgrasp.sim.objects import place_object, resolve_object

    placed = place_object(resolve_object("bowl"), 0)
    truth = TrueObject(placed.mesh_world, num_samples=20_000)
    rng = np.random.default_rng(0)
    pts = truth.surface_points_world[rng.choice(len(truth.surface_points_world), 40)]
    spec = GripperSpec.panda()
    seen = set()
    for a, b in zip(pts[::2], pts[1::2], strict=True):
        if np.linalg.norm(b - a) < 1e-3:
            continue
        d = unit(b - a)
        g = make_grasp(a, b, -d, d, approach=(0.3, 0.2, -1.0), opening=spec.max_opening_m)
        check = check_grasp(g, truth)
        json.dumps(check.to_dict())
        seen.add(check.reason)
    assert seen <= set(REASONS) and "contact_off_surface" not in seen
