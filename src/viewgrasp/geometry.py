"""Rigid transforms, quaternions (w, x, y, z), the seed's spawn poses and the look-at.

Poses are 4x4 homogeneous matrices named by their frames: ``T_world_cam`` maps camera-frame points
to the world frame. Quaternions at every public boundary are (w, x, y, z); SciPy is called with
``scalar_first=True`` so its (x, y, z, w) default never leaks out.
"""

from __future__ import annotations

import math
from typing import Final

import numpy as np
import numpy.typing as npt
import trimesh
from scipy.spatial.transform import Rotation

from ._errors import ConfigError

FloatArray = npt.NDArray[np.float64]

_S: Final = math.sqrt(0.5)

#: The seed report's ten spawn quaternions (Fig. 5), (w, x, y, z).
SPAWN_QUATS_WXYZ: Final[tuple[tuple[float, float, float, float], ...]] = (
    (1.0, 0.0, 0.0, 0.0),  # 0 identity
    (0.0, 1.0, 0.0, 0.0),  # 1 180 deg about X
    (0.0, 0.0, 1.0, 0.0),  # 2 180 deg about Y
    (0.0, 0.0, 0.0, 1.0),  # 3 180 deg about Z
    (_S, _S, 0.0, 0.0),  # 4 90 deg about X
    (_S, 0.0, _S, 0.0),  # 5 90 deg about Y
    (_S, 0.0, 0.0, _S),  # 6 90 deg about Z
    (_S, -_S, 0.0, 0.0),  # 7 -90 deg about X
    (_S, 0.0, -_S, 0.0),  # 8 -90 deg about Y
    (_S, 0.0, 0.0, -_S),  # 9 -90 deg about Z
)

SPAWN_POSE_DESCRIPTIONS: Final[tuple[str, ...]] = (
    "identity",
    "180 deg about X",
    "180 deg about Y",
    "180 deg about Z",
    "90 deg about X",
    "90 deg about Y",
    "90 deg about Z",
    "-90 deg about X",
    "-90 deg about Y",
    "-90 deg about Z",
)

#: The reference axis of the seed's look-at (IV-B, Eq. 6).
LOOK_AT_REFERENCE: Final = np.array([0.0, 1.0, 0.0])
#: Used instead when the viewing direction is (anti)parallel to the reference axis.
LOOK_AT_FALLBACK_REFERENCE: Final = np.array([1.0, 0.0, 0.0])


def spawn_quat_wxyz(pose_index: int) -> tuple[float, float, float, float]:
    """The seed's spawn quaternion number ``pose_index`` (0-9), (w, x, y, z)."""
    if isinstance(pose_index, bool) or not isinstance(pose_index, int | np.integer):
        raise ConfigError(f"pose index must be an integer 0-9, got {pose_index!r}")
    if not 0 <= pose_index < len(SPAWN_QUATS_WXYZ):
        raise ConfigError(f"pose index {pose_index} is out of range; valid: 0-9")
    return SPAWN_QUATS_WXYZ[int(pose_index)]


def vector_norm(v: npt.ArrayLike) -> float:
    """|v| summed in Python floats in order: np.linalg.norm of a vector is BLAS's dot, whose last
    bits follow the CPU's kernel (#12)."""
    return math.sqrt(sum(float(c) * float(c) for c in np.asarray(v, dtype=np.float64).ravel()))


def quat_wxyz_to_matrix(quat_wxyz: npt.ArrayLike) -> FloatArray:
    """(3, 3) rotation matrix of a (w, x, y, z) quaternion (normalised first)."""
    q = np.asarray(quat_wxyz, dtype=np.float64)
    norm = vector_norm(q) if q.shape == (4,) else 0.0  # PyBullet's poses come back through here
    if q.shape != (4,) or not np.all(np.isfinite(q)) or norm < 1e-12:
        raise ConfigError(f"a quaternion needs 4 finite values (w, x, y, z), not all 0; got {q}")
    return Rotation.from_quat(q / norm, scalar_first=True).as_matrix()


def matrix_to_quat_wxyz(R: npt.ArrayLike) -> tuple[float, float, float, float]:
    """(w, x, y, z) quaternion of a (3, 3) rotation matrix, with w >= 0."""
    q = Rotation.from_matrix(np.asarray(R, dtype=np.float64)).as_quat(scalar_first=True)
    if q[0] < 0:
        q = -q
    return (float(q[0]), float(q[1]), float(q[2]), float(q[3]))


def quantise_pose(T_a_b: npt.ArrayLike, *, step_m: float, step_rad: float) -> FloatArray:
    """``T_a_b`` on a grid: the translation rounded to ``step_m``, the rotation to about
    ``step_rad`` (its unit quaternion, w >= 0, rounded component-wise to ``step_rad / 2``).

    What it is for: two machines whose BLAS kernels or ``libm`` differ compute a pose that
    differs in its last bits; a robot cannot place a camera, nor a scene measurement an object,
    to 1e-16 m, so the pose is taken at a resolution it can have, and the last bits stop there.
    The grid point is computed in Python floats only (no BLAS, no SIMD), so it is the same bits
    on every IEEE-754 machine. A pose whose value lies within its machines' difference of a cell
    boundary can still round two ways; the chance is that difference over the step (~1e-12).
    """
    T = np.asarray(T_a_b, dtype=np.float64)
    if T.shape != (4, 4) or not np.all(np.isfinite(T)):
        raise ConfigError(f"a pose is a finite (4, 4) transform, got {T!r}")
    if not (step_m > 0 and step_rad > 0):
        raise ConfigError(f"quantise_pose needs steps > 0, got {step_m} m and {step_rad} rad")
    q_step = step_rad / 2.0
    q = [round(c / q_step) * q_step for c in matrix_to_quat_wxyz(T[:3, :3])]
    norm = math.sqrt(q[0] * q[0] + q[1] * q[1] + q[2] * q[2] + q[3] * q[3])
    w, x, y, z = (c / norm for c in q)
    R = [
        [1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
        [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
        [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)],
    ]
    t = [round(float(c) / step_m) * step_m for c in T[:3, 3]]
    return make_pose(R, t)


def make_pose(R: npt.ArrayLike, t: npt.ArrayLike) -> FloatArray:
    """(4, 4) homogeneous transform from a (3, 3) rotation and a (3,) translation."""
    T = np.eye(4)
    T[:3, :3] = np.asarray(R, dtype=np.float64)
    T[:3, 3] = np.asarray(t, dtype=np.float64)
    return T


def invert_pose(T_a_b: npt.ArrayLike) -> FloatArray:
    """``T_b_a`` from ``T_a_b`` (rigid inverse, no general matrix inverse)."""
    T = np.asarray(T_a_b, dtype=np.float64)
    R, t = T[:3, :3], T[:3, 3]
    # -R^T t as three products summed in order, not BLAS (see ``transform_points``).
    return make_pose(R.T, -((R[0] * t[0] + R[1] * t[1]) + R[2] * t[2]))


def compose_poses(T_a_b: npt.ArrayLike, T_b_c: npt.ArrayLike) -> FloatArray:
    """``T_a_c = T_a_b T_b_c`` of two (4, 4) rigid transforms, without BLAS (see
    ``transform_points``): the same bits on every IEEE-754 machine."""
    A, B = np.asarray(T_a_b, dtype=np.float64), np.asarray(T_b_c, dtype=np.float64)
    R = (A[:3, 0:1] * B[0, :3] + A[:3, 1:2] * B[1, :3]) + A[:3, 2:3] * B[2, :3]
    return make_pose(R, transform_points(A, B[:3, 3])[0])


def transform_points(T_a_b: npt.ArrayLike, points_b: npt.ArrayLike) -> FloatArray:
    """(N, 3) points in frame a from (N, 3) points in frame b.

    Each coordinate is three products summed in a fixed order with numpy's elementwise ufuncs,
    not a BLAS matrix product: OpenBLAS's kernels (chosen for the CPU) round ``p @ R.T`` in other
    last bits on other machines (#12), while IEEE-754 rounds each product and sum the same
    everywhere. It is also ~2x faster than the product for a depth image's points (measured).
    """
    T = np.asarray(T_a_b, dtype=np.float64)
    p = np.asarray(points_b, dtype=np.float64).reshape(-1, 3)
    x, y, z = p[:, 0], p[:, 1], p[:, 2]
    out = np.empty(p.shape, dtype=np.float64)
    for i in range(3):
        out[:, i] = ((x * T[i, 0] + y * T[i, 1]) + z * T[i, 2]) + T[i, 3]
    return out


def cross3(a: FloatArray, b: FloatArray) -> FloatArray:
    """``np.cross`` of two (3,) float64 vectors, the same bits (each component one product
    minus another, as numpy computes it) without its general-shape overhead (~10x faster)."""
    a0, a1, a2 = (float(c) for c in a)
    b0, b1, b2 = (float(c) for c in b)
    return np.array([a1 * b2 - a2 * b1, a2 * b0 - a0 * b2, a0 * b1 - a1 * b0])


def unit(v: npt.ArrayLike, *, eps: float = 1e-12) -> FloatArray:
    """``v / |v|``; raises ``ValueError`` for a (near) zero vector."""
    a = np.asarray(v, dtype=np.float64)
    n = float(np.linalg.norm(a))
    if not n > eps:
        raise ValueError(f"cannot normalise a zero vector {a}")
    return a / n


def perpendicular(v: npt.ArrayLike) -> FloatArray:
    """A unit vector perpendicular to ``v``: ``unit(v x z)``, or ``unit(v x x)`` where ``v`` is
    within ~26 deg of vertical (so the cross product never comes close to zero)."""
    a = unit(v)
    ref = np.array([0.0, 0.0, 1.0]) if abs(a[2]) < 0.9 else np.array([1.0, 0.0, 0.0])
    return unit(np.cross(a, ref))


def look_at(eye_world: npt.ArrayLike, target_world: npt.ArrayLike) -> FloatArray:
    """``T_world_cam`` of a camera at ``eye_world`` looking at ``target_world``.

    Optical convention (x right, y down, z forward), built as in the seed (IV-B):
    z = unit(O - E), x = unit(z x (0, 1, 0)), y = z x x. Where z is within 1e-6 rad of
    +-(0, 1, 0) the reference (1, 0, 0) is used instead, so the look-at is defined everywhere.

    Args:
        eye_world: (3,) camera position E in [m], world frame.
        target_world: (3,) point O the optical axis passes through, [m], world frame.
    """
    eye = np.asarray(eye_world, dtype=np.float64)
    try:
        z = unit(np.asarray(target_world, dtype=np.float64) - eye)
    except ValueError:
        raise ConfigError("look-at needs the camera and its target at different points") from None
    x = cross3(z, LOOK_AT_REFERENCE)
    if np.linalg.norm(x) < 1e-6:
        x = cross3(z, LOOK_AT_FALLBACK_REFERENCE)
    x = unit(x)
    y = cross3(z, x)
    return make_pose(np.column_stack([x, y, z]), eye)


def rotate_about_axis(
    point: npt.ArrayLike, *, axis: npt.ArrayLike, angle_rad: float, center: npt.ArrayLike
) -> FloatArray:
    """Rotate ``point`` by ``angle_rad`` (right hand) about the line through ``center``
    along ``axis``."""
    k = unit(axis)
    c = np.asarray(center, dtype=np.float64)
    R = Rotation.from_rotvec(k * angle_rad).as_matrix()
    return c + R @ (np.asarray(point, dtype=np.float64) - c)


#: Points thinner than this along their thinnest principal axis are flat: they span no convex
#: body (the collision shapes' and the arm's obstacles' limit).
FLAT_THICKNESS_M: Final = 1e-4


def thickness_m(points: npt.ArrayLike) -> float:
    """Extent of (N >= 1, 3) points along their thinnest principal axis, [m]."""
    pts = np.asarray(points, dtype=np.float64).reshape(-1, 3)
    centred = pts - pts.mean(axis=0)
    return float(np.ptp(centred @ np.linalg.svd(centred, full_matrices=False)[2][-1]))


def angle_between_deg(a: npt.ArrayLike, b: npt.ArrayLike) -> float:
    """Angle between two non-zero vectors in [deg], in [0, 180]."""
    cos = float(np.dot(unit(a), unit(b)))
    return math.degrees(math.acos(max(-1.0, min(1.0, cos))))


def symmetric_eig3(A: npt.ArrayLike) -> tuple[FloatArray, FloatArray]:
    """Eigenvalues (ascending) and unit eigenvectors (columns) of a symmetric 3x3 matrix,
    computed in Python floats: the same bits on every IEEE-754 machine.

    Why not ``np.linalg.eigh``: LAPACK's result follows the BLAS kernel, and OpenBLAS picks it
    for the CPU. The principal axes of the lemon's collision hulls (PyBullet's body frame)
    came out 1 ulp apart under OpenBLAS's SkylakeX (AVX-512) and Haswell kernels on one
    machine, and Bullet's contact dynamics grew that into rest poses 1e-4 rad apart and another
    episode (#12). Cyclic Jacobi rotations (Golub & Van Loan, Alg. 8.5.3) use only +, -, *, /
    and sqrt, which IEEE-754 rounds correctly everywhere. Each eigenvector's largest component
    (the first of equals) is made positive, and the third is the cross product of the first two,
    so the columns are a right-handed rotation.

    Raises:
        ConfigError: not a finite (3, 3) matrix.
    """
    M = np.asarray(A, dtype=np.float64)
    if M.shape != (3, 3) or not np.all(np.isfinite(M)):
        raise ConfigError(f"symmetric_eig3 needs a finite (3, 3) matrix, got {M!r}")
    a = [[float(M[i][j] + M[j][i]) / 2.0 for j in range(3)] for i in range(3)]
    V = [[1.0 if i == j else 0.0 for j in range(3)] for i in range(3)]
    scale = max(abs(a[i][j]) for i in range(3) for j in range(3))
    for _sweep in range(50):
        off = abs(a[0][1]) + abs(a[0][2]) + abs(a[1][2])
        if off <= 1e-300 or off <= 1e-17 * scale:
            break
        for p, q in ((0, 1), (0, 2), (1, 2)):
            if a[p][q] == 0.0:
                continue
            theta = (a[q][q] - a[p][p]) / (2.0 * a[p][q])
            t = 1.0 / (abs(theta) + math.sqrt(theta * theta + 1.0))
            t = t if theta >= 0.0 else -t
            c = 1.0 / math.sqrt(t * t + 1.0)
            s = t * c
            for k in range(3):  # A <- A J (columns p, q)
                akp, akq = a[k][p], a[k][q]
                a[k][p], a[k][q] = c * akp - s * akq, s * akp + c * akq
            for k in range(3):  # A <- J^T A (rows p, q)
                apk, aqk = a[p][k], a[q][k]
                a[p][k], a[q][k] = c * apk - s * aqk, s * apk + c * aqk
            a[p][q] = a[q][p] = 0.0
            for k in range(3):
                vkp, vkq = V[k][p], V[k][q]
                V[k][p], V[k][q] = c * vkp - s * vkq, s * vkp + c * vkq
    order = sorted(range(3), key=lambda i: (a[i][i], i))
    columns = []
    for i in order[:2]:
        col = [V[0][i], V[1][i], V[2][i]]
        norm = math.sqrt(col[0] * col[0] + col[1] * col[1] + col[2] * col[2])
        lead = max(range(3), key=lambda k: (abs(col[k]), -k))
        sign = 1.0 if col[lead] > 0.0 else -1.0
        columns.append([sign * v / norm for v in col])
    (x0, x1, x2), (y0, y1, y2) = columns
    columns.append([x1 * y2 - x2 * y1, x2 * y0 - x0 * y2, x0 * y1 - x1 * y0])
    values = np.array([a[i][i] for i in order])
    return values, np.array(columns).T


#: ``trimesh.Trimesh.metadata`` key: True on a mesh known to be closed with outward faces, whose
#: back faces a renderer may skip when it sees the mesh from outside (``sim.rasterize``). Set by
#: whoever builds the mesh and knows its shape (the robot, for its links); absent means unknown.
CLOSED_OUTWARD: Final = "closed_outward"


def is_closed_outward(mesh: trimesh.Trimesh) -> bool:
    """Whether a mesh, its coincident vertices merged, is watertight with consistent winding and
    positive volume (faces outward). For a mesh that keeps its shape, compute it once."""
    merged = trimesh.Trimesh(np.asarray(mesh.vertices), np.asarray(mesh.faces), process=True)
    return bool(merged.is_watertight and merged.is_winding_consistent and merged.volume > 0)
