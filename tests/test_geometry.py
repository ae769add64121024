"""geometry.py: look-at, spawn poses, quaternions (w, x, y, z), rigid transforms."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import example, given, settings
from hypothesis import strategies as st

from viewgrasp import ConfigError
from viewgrasp.geometry import (
    SPAWN_QUATS_WXYZ,
    angle_between_deg,
    compose_poses,
    cross3,
    invert_pose,
    look_at,
    make_pose,
    matrix_to_quat_wxyz,
    quantise_pose,
    quat_wxyz_to_matrix,
    rotate_about_axis,
    spawn_quat_wxyz,
    symmetric_eig3,
    transform_points,
)

TARGET = np.array([0.3, 0.0, 0.05])


def assert_rotation(R: np.ndarray, atol: float = 1e-9) -> None:
    """R is orthonormal and right-handed (a proper rotation)."""
    assert R.shape == (3, 3)
    np.testing.assert_allclose(R.T @ R, np.eye(3), atol=atol)
    assert np.linalg.det(R) == pytest.approx(1.0, abs=atol)


def assert_looks_at(T_world_cam: np.ndarray, eye: np.ndarray, target: np.ndarray) -> None:
    """A valid optical-frame pose at ``eye`` whose +z axis points at ``target``."""
    assert T_world_cam.shape == (4, 4)
    np.testing.assert_array_equal(T_world_cam[3], [0.0, 0.0, 0.0, 1.0])
    assert_rotation(T_world_cam[:3, :3])
    np.testing.assert_allclose(T_world_cam[:3, 3], eye, atol=1e-12)
    expected_z = (target - eye) / np.linalg.norm(target - eye)
    np.testing.assert_allclose(T_world_cam[:3, 2], expected_z, atol=1e-9)


# --- look-at -------------------------------------------------------------------------------------

unit_directions = (
    st.tuples(*[st.floats(-1.0, 1.0, allow_nan=False) for _ in range(3)])
    .map(np.array)
    .filter(lambda v: np.linalg.norm(v) > 1e-3)
    .map(lambda v: v / np.linalg.norm(v))
)


@settings(max_examples=300, deadline=None)
@given(direction=unit_directions, radius=st.floats(0.05, 2.0))
@example(direction=np.array([0.0, 0.0, 1.0]), radius=0.5)  # north pole
@example(direction=np.array([0.0, 0.0, -1.0]), radius=0.5)  # south pole
@example(direction=np.array([0.0, 1.0, 0.0]), radius=0.5)  # z = -y: the reference axis
@example(direction=np.array([0.0, -1.0, 0.0]), radius=0.5)  # z = +y: the reference axis
@example(direction=np.array([1e-7, 1.0, 0.0]) / np.linalg.norm([1e-7, 1.0, 0.0]), radius=0.5)
@example(direction=np.array([0.0, -1.0, 2e-6]) / np.linalg.norm([0.0, -1.0, 2e-6]), radius=0.5)
@example(direction=np.array([1.0, 0.0, 0.0]), radius=0.5)
def test_look_at_is_a_rotation_pointing_at_the_target_everywhere_on_the_sphere(
    direction: np.ndarray, radius: float
) -> None:
    eye = TARGET + radius * direction
    assert_looks_at(look_at(eye, TARGET), eye, TARGET)


finite = st.floats(-1e6, 1e6, allow_nan=False, allow_subnormal=True)


@settings(max_examples=300, deadline=None)
@given(a=st.lists(finite, min_size=3, max_size=3), b=st.lists(finite, min_size=3, max_size=3))
@example(a=[1e-300, 3.0, -7.1], b=[2.5e-310, 1e300, 0.1])
def test_cross3_is_numpy_cross_bit_for_bit(a: list[float], b: list[float]) -> None:
    # look_at's cross products: the same bits as np.cross, so camera poses do not move.
    u, v = np.array(a), np.array(b)
    assert cross3(u, v).tobytes() == np.cross(u, v).tobytes()


@pytest.mark.parametrize("sign", [1.0, -1.0])
def test_look_at_along_the_reference_axis_uses_the_fallback(sign: float) -> None:
    # Camera looking along +-y: z x (0, 1, 0) = 0, so x = unit(z x (1, 0, 0)).
    eye = TARGET - sign * np.array([0.0, 0.5, 0.0])
    T = look_at(eye, TARGET)
    z = np.array([0.0, sign, 0.0])
    x = np.cross(z, [1.0, 0.0, 0.0])
    np.testing.assert_allclose(T[:3, :3], np.column_stack([x, np.cross(z, x), z]), atol=1e-12)


def test_look_at_straight_down_follows_the_seed_formula() -> None:
    # z = (0, 0, -1); x = z x (0, 1, 0) = (1, 0, 0); y = z x x = (0, -1, 0).
    T = look_at([0.3, 0.0, 0.6], [0.3, 0.0, 0.0])
    expected = np.array([[1.0, 0.0, 0.0], [0.0, -1.0, 0.0], [0.0, 0.0, -1.0]])
    np.testing.assert_allclose(T[:3, :3], expected, atol=1e-12)
    np.testing.assert_allclose(T[:3, 3], [0.3, 0.0, 0.6])


def test_look_at_horizontal_follows_the_seed_formula() -> None:
    # z = (1, 0, 0); x = z x (0, 1, 0) = (0, 0, 1); y = z x x = (0, -1, 0).
    T = look_at([0.0, 0.0, 0.1], [1.0, 0.0, 0.1])
    expected = np.column_stack([[0.0, 0.0, 1.0], [0.0, -1.0, 0.0], [1.0, 0.0, 0.0]])
    np.testing.assert_allclose(T[:3, :3], expected, atol=1e-12)


def test_look_at_rejects_eye_at_target() -> None:
    with pytest.raises(ConfigError, match="different points"):
        look_at(TARGET, TARGET)


# --- the seed's spawn poses ----------------------------------------------------------------------

# Written by hand from the table in DESIGN.md: column j is the image of the j-th world axis.
EX, EY, EZ = np.eye(3)
EXPECTED_SPAWN_ROTATIONS = {
    0: np.column_stack([EX, EY, EZ]),  # identity
    1: np.column_stack([EX, -EY, -EZ]),  # 180 about X: y -> -y, z -> -z
    2: np.column_stack([-EX, EY, -EZ]),  # 180 about Y: x -> -x, z -> -z
    3: np.column_stack([-EX, -EY, EZ]),  # 180 about Z: x -> -x, y -> -y
    4: np.column_stack([EX, EZ, -EY]),  # 90 about X: y -> z, z -> -y
    5: np.column_stack([-EZ, EY, EX]),  # 90 about Y: z -> x, x -> -z
    6: np.column_stack([EY, -EX, EZ]),  # 90 about Z: x -> y, y -> -x
    7: np.column_stack([EX, -EZ, EY]),  # -90 about X: y -> -z, z -> y
    8: np.column_stack([EZ, EY, -EX]),  # -90 about Y: x -> z, z -> -x
    9: np.column_stack([-EY, EX, EZ]),  # -90 about Z: x -> -y, y -> x
}


@pytest.mark.parametrize("index", range(10))
def test_spawn_pose_rotations_match_the_report_table(index: int) -> None:
    R = quat_wxyz_to_matrix(spawn_quat_wxyz(index))
    assert_rotation(R)
    np.testing.assert_allclose(R, EXPECTED_SPAWN_ROTATIONS[index], atol=1e-12)


def test_spawn_pose_examples_from_the_brief() -> None:
    R4 = quat_wxyz_to_matrix(SPAWN_QUATS_WXYZ[4])
    np.testing.assert_allclose(R4 @ EY, EZ, atol=1e-12)
    R1 = quat_wxyz_to_matrix(SPAWN_QUATS_WXYZ[1])
    np.testing.assert_allclose(R1 @ EY, -EY, atol=1e-12)
    np.testing.assert_allclose(R1 @ EZ, -EZ, atol=1e-12)
    R6 = quat_wxyz_to_matrix(SPAWN_QUATS_WXYZ[6])
    np.testing.assert_allclose(R6 @ EX, EY, atol=1e-12)


def test_there_are_ten_unit_spawn_quaternions() -> None:
    assert len(SPAWN_QUATS_WXYZ) == 10
    for q in SPAWN_QUATS_WXYZ:
        assert np.linalg.norm(q) == pytest.approx(1.0, abs=1e-12)


@pytest.mark.parametrize("bad", [10, -1, "a", True, 1.0, None])
def test_bad_pose_index_raises_config_error(bad: object) -> None:
    with pytest.raises(ConfigError, match="0-9"):
        spawn_quat_wxyz(bad)  # type: ignore[arg-type]


def test_numpy_integer_pose_index_is_accepted() -> None:
    index: int = np.int64(4)  # type: ignore[assignment]
    assert spawn_quat_wxyz(index) == SPAWN_QUATS_WXYZ[4]


# --- quaternions -----------------------------------------------------------------------------


def test_quaternion_is_scalar_first() -> None:
    # (cos 45, sin 45, 0, 0) is +90 deg about x, not a rotation about anything else.
    R = quat_wxyz_to_matrix([math.cos(math.pi / 4), math.sin(math.pi / 4), 0.0, 0.0])
    np.testing.assert_allclose(R, EXPECTED_SPAWN_ROTATIONS[4], atol=1e-12)


quaternions = (
    st.tuples(*[st.floats(-1.0, 1.0, allow_nan=False) for _ in range(4)])
    .map(np.array)
    .filter(lambda q: np.linalg.norm(q) > 1e-3)
)


@settings(max_examples=300, deadline=None)
@given(q=quaternions)
@example(q=np.array([0.0, 1.0, 0.0, 0.0]))  # w = 0: sign is ambiguous
@example(q=np.array([-1.0, 0.0, 0.0, 0.0]))
def test_quaternion_matrix_round_trip(q: np.ndarray) -> None:
    R = quat_wxyz_to_matrix(q)
    assert_rotation(R)
    back = np.array(matrix_to_quat_wxyz(R))
    assert back[0] >= 0
    assert np.linalg.norm(back) == pytest.approx(1.0, abs=1e-12)
    qn = q / np.linalg.norm(q)
    assert min(np.linalg.norm(back - qn), np.linalg.norm(back + qn)) < 1e-9
    np.testing.assert_allclose(quat_wxyz_to_matrix(back), R, atol=1e-9)


def test_quaternion_is_normalised_first() -> None:
    np.testing.assert_allclose(quat_wxyz_to_matrix([2.0, 0.0, 0.0, 0.0]), np.eye(3))


@pytest.mark.parametrize(
    "bad", [[0.0, 0.0, 0.0, 0.0], [1.0, 0.0, 0.0], [np.nan, 0.0, 0.0, 1.0], [np.inf, 0, 0, 0]]
)
def test_bad_quaternion_raises_config_error(bad: list[float]) -> None:
    with pytest.raises(ConfigError, match="quaternion"):
        quat_wxyz_to_matrix(bad)


# --- rigid transforms ----------------------------------------------------------------------------


def test_invert_pose_of_a_known_transform() -> None:
    # 90 deg about z, then translate by (1, 2, 3): the inverse maps (1, 2, 3) to the origin.
    T = make_pose(EXPECTED_SPAWN_ROTATIONS[6], [1.0, 2.0, 3.0])
    T_inv = invert_pose(T)
    np.testing.assert_allclose(T_inv[:3, :3], EXPECTED_SPAWN_ROTATIONS[6].T, atol=1e-12)
    np.testing.assert_allclose(T_inv[:3, 3], [-2.0, 1.0, -3.0], atol=1e-12)
    np.testing.assert_allclose(T @ T_inv, np.eye(4), atol=1e-12)
    np.testing.assert_allclose(invert_pose(T_inv), T, atol=1e-12)
    np.testing.assert_allclose(transform_points(T_inv, [[1.0, 2.0, 3.0]]), [[0.0, 0.0, 0.0]])


@settings(max_examples=100, deadline=None)
@given(
    q=quaternions,
    t=st.tuples(*[st.floats(-5.0, 5.0, allow_nan=False) for _ in range(3)]),
)
def test_invert_pose_property(q: np.ndarray, t: tuple[float, float, float]) -> None:
    T = make_pose(quat_wxyz_to_matrix(q), t)
    np.testing.assert_allclose(T @ invert_pose(T), np.eye(4), atol=1e-9)
    np.testing.assert_allclose(invert_pose(T) @ T, np.eye(4), atol=1e-9)


def test_invert_pose_does_not_mutate_its_input() -> None:
    T = make_pose(EXPECTED_SPAWN_ROTATIONS[4], [0.1, 0.2, 0.3])
    before = T.copy()
    invert_pose(T)
    np.testing.assert_array_equal(T, before)


def test_transform_points_composes_frames() -> None:
    T_world_cam = look_at([0.3, 0.0, 0.6], [0.3, 0.0, 0.0])
    # A point 0.6 m ahead of the camera is the target.
    np.testing.assert_allclose(
        transform_points(T_world_cam, [[0.0, 0.0, 0.6]]), [[0.3, 0.0, 0.0]], atol=1e-12
    )


def test_transform_points_and_compose_poses_are_the_matrix_products_in_a_fixed_order() -> None:
    """Each coordinate is ((x r0 + y r1) + z r2) + t, rounded per operation as IEEE-754 says:
    the exact same bits as Python floats computing it (no BLAS kernel, no fused multiply-add),
    and within rounding of numpy's matrix products."""
    rng = np.random.default_rng(3)
    A = make_pose(quat_wxyz_to_matrix(rng.normal(size=4)), rng.normal(size=3))
    B = make_pose(quat_wxyz_to_matrix(rng.normal(size=4)), rng.normal(size=3))
    p = rng.normal(size=(50, 3))
    out = transform_points(A, p)
    by_hand = [
        [((x * A[i, 0] + y * A[i, 1]) + z * A[i, 2]) + A[i, 3] for i in range(3)]
        for x, y, z in p.tolist()
    ]
    assert out.tolist() == by_hand
    np.testing.assert_allclose(out, p @ A[:3, :3].T + A[:3, 3], rtol=0, atol=1e-15)
    AB = compose_poses(A, B)
    np.testing.assert_allclose(AB, A @ B, rtol=0, atol=1e-15)
    assert AB[3].tolist() == [0.0, 0.0, 0.0, 1.0]
    np.testing.assert_array_equal(AB[:3, 3], transform_points(A, B[:3, 3])[0])
    np.testing.assert_allclose(compose_poses(A, invert_pose(A)), np.eye(4), atol=1e-14)


def test_rotate_about_axis_and_angle_between() -> None:
    p = rotate_about_axis(
        [1.0, 0.0, 0.5], axis=[0.0, 0.0, 2.0], angle_rad=np.pi / 2, center=[0, 0, 0]
    )
    np.testing.assert_allclose(p, [0.0, 1.0, 0.5], atol=1e-12)
    assert angle_between_deg([1, 0, 0], [0, 1, 0]) == pytest.approx(90.0)
    assert angle_between_deg([1, 0, 0], [-2, 0, 0]) == pytest.approx(180.0)
    assert angle_between_deg([1, 1e-9, 0], [1, 0, 0]) == pytest.approx(0.0, abs=1e-6)


@settings(max_examples=60, deadline=None)
@given(
    st.floats(-1, 1), st.floats(-1, 1), st.floats(0.2, 1),
    st.floats(-0.2, 0.2), st.floats(-0.2, 0.2),
)  # fmt: skip
def test_quantised_pose_is_a_rotation_on_the_grid_near_the_pose(
    x: float, y: float, z: float, tx: float, ty: float
) -> None:
    T = look_at([x, y, z], [tx, ty, 0.0])
    Q = quantise_pose(T, step_m=1e-4, step_rad=1e-4)
    assert_rotation(Q[:3, :3], atol=1e-12)
    assert np.allclose(Q[:3, 3] / 1e-4, np.round(Q[:3, 3] / 1e-4), atol=1e-6)
    assert np.max(np.abs(Q[:3, 3] - T[:3, 3])) <= 0.5e-4 + 1e-12
    assert angle_between_deg(Q[:3, 2], T[:3, 2]) < math.degrees(2e-4)


def test_quantised_pose_forgets_last_bit_differences() -> None:
    """Two machines' poses that differ in the last bits land on the same grid point."""
    T = look_at([0.31, -0.27, 0.55], [0.3, 0.0, 0.05])
    other = T * (1 + 4e-16) + 3e-17
    assert not np.array_equal(other, T)
    a = quantise_pose(T, step_m=1e-4, step_rad=1e-4)
    assert np.array_equal(a, quantise_pose(other, step_m=1e-4, step_rad=1e-4))


@pytest.mark.parametrize(
    ("T", "step_m", "step_rad"),
    [(np.full((4, 4), np.nan), 1e-4, 1e-4), (np.eye(3), 1e-4, 1e-4), (np.eye(4), 0.0, 1e-4)],
)
def test_quantise_pose_rejects_bad_input(T: np.ndarray, step_m: float, step_rad: float) -> None:
    with pytest.raises(ConfigError, match=r"pose|steps"):
        quantise_pose(T, step_m=step_m, step_rad=step_rad)


def test_symmetric_eig3_matches_lapack_and_gives_a_right_handed_basis() -> None:
    rng = np.random.default_rng(3)
    cases = [np.eye(3), np.diag([3.0, 1.0, 2.0]), np.diag([1.0, 1.0, 2.0]) * 1e-5]
    for _ in range(300):
        B = rng.normal(size=(3, 3)) * 10.0 ** float(rng.integers(-9, 3))
        cases.append(B + B.T)
        cases.append(np.diag([1.0, 1.0 + 1e-12, 2.0]) + (B + B.T) * 1e-14)  # near-degenerate
    for A in cases:
        values, V = symmetric_eig3(A)
        scale = max(float(np.abs(A).max()), 1e-300)
        assert np.all(np.diff(values) >= 0)
        np.testing.assert_allclose(values, np.linalg.eigvalsh(A), atol=1e-14 * scale)
        np.testing.assert_allclose(A @ V, V * values, atol=1e-14 * scale)
        np.testing.assert_allclose(V.T @ V, np.eye(3), atol=1e-14)
        assert np.linalg.det(V) > 0
    # Each of the first two axes points its largest component the positive way.
    _, V = symmetric_eig3(np.diag([1.0, 2.0, 3.0]))
    np.testing.assert_array_equal(V, np.eye(3))
    _, V = symmetric_eig3([[2.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 3.0]])
    np.testing.assert_array_equal(V, [[0.0, 1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, -1.0]])
    with pytest.raises(ConfigError, match=r"finite \(3, 3\)"):
        symmetric_eig3(np.full((3, 3), np.nan))
