"""Known geometry for the tests: synthetic clouds (boxes and plates on the table) for the
detectors, and grasps built by hand for the truth checks and the lift test."""

from __future__ import annotations

import numpy as np
import numpy.typing as npt

from viewgrasp.geometry import make_pose
from viewgrasp.grasp.base import Grasp
from viewgrasp.perception.fusion import FusedCloud
from viewgrasp.perception.segmentation import estimate_normals

FloatArray = npt.NDArray[np.float64]
#: The five faces of a box standing on the table (no bottom): (axis, sign).
FACES = ((0, 1), (0, -1), (1, 1), (1, -1), (2, 1))


def face_grid(
    size: tuple[float, float, float],
    axis: int,
    sign: int,
    spacing: float,
    *,
    span: dict[int, tuple[float, float]] | None = None,
) -> tuple[FloatArray, FloatArray]:
    """Grid points on one face of a box centred over (0.3, 0) on z = 0, and its normal.

    ``span`` limits the face's in-plane axes to [lo, hi] (box-centred coordinates).
    """
    half = np.asarray(size) / 2.0
    center = np.array([0.3, 0.0, half[2]])
    u, v = (k for k in range(3) if k != axis)
    limits = {k: (-half[k], half[k]) for k in (u, v)} | (span or {})
    gu, gv = (np.arange(limits[k][0], limits[k][1] + 1e-9, spacing) for k in (u, v))
    A, B = np.meshgrid(gu, gv, indexing="ij")
    pts = np.zeros((A.size, 3))
    pts[:, u], pts[:, v], pts[:, axis] = A.ravel(), B.ravel(), sign * half[axis]
    normal = np.zeros(3)
    normal[axis] = sign
    return pts + center, normal


def fuse_views(views: list[tuple[FloatArray, FloatArray, FloatArray]]) -> FusedCloud:
    """Fuse (points, normals, viewpoint) views, in order, on a 1 mm grid."""
    cloud = FusedCloud(leaf_m=0.001)
    for view_id, (pts, normals, viewpoint) in enumerate(views):
        cloud = cloud.fuse(pts, normals_world=normals, viewpoint_world=viewpoint, view_id=view_id)
    return cloud


def box_cloud(
    size: tuple[float, float, float],
    *,
    spacing: float = 0.003,
    faces: tuple[tuple[int, int], ...] = FACES,
    spans: dict[tuple[int, int], dict[int, tuple[float, float]]] | None = None,
    noise_m: float = 0.0,
    seed: int = 0,
    noisy_normals: bool = True,
) -> FusedCloud:
    """A box on the table at (0.3, 0), each face one view from 0.5 m outside it.

    With ``noise_m``, points get Gaussian noise and, when ``noisy_normals``, each view's normals
    are estimated from the noisy points (1 cm radius, as the per-view normals of the pipeline);
    otherwise they stay the exact face normals.
    """
    rng = np.random.default_rng(seed)
    views = []
    for axis, sign in faces:
        pts, normal = face_grid(size, axis, sign, spacing, span=(spans or {}).get((axis, sign)))
        viewpoint = pts.mean(axis=0) + 0.5 * normal
        normals = np.tile(normal, (len(pts), 1))
        if noise_m:
            pts = pts + rng.normal(0.0, noise_m, pts.shape)
            if noisy_normals:
                normals = estimate_normals(pts, viewpoint, radius_m=0.01, max_nn=20)
        views.append((pts, normals, viewpoint))
    return fuse_views(views)


def hand_grasp(
    center: tuple[float, float, float],
    closing: tuple[float, float, float],
    *,
    approach: tuple[float, float, float] = (0.0, 0.0, -1.0),
    width: float = 0.05,
    opening: float = 0.07,
    origin: tuple[float, float, float] | None = None,
) -> Grasp:
    """A grasp built by hand per gripper.py: y = ``closing`` (unit), z = ``approach`` (unit,
    default from above), x = y x z. Contacts ``width / 2`` either side of ``center`` along y,
    with outward normals -y at a and +y at b (a flat squeeze, quality 360 deg). The pose's
    origin is ``center`` unless ``origin`` moves it off the contacts' midpoint."""
    y, z, c = (np.array(v, dtype=float) for v in (closing, approach, center))
    T = make_pose(np.column_stack([np.cross(y, z), y, z]), c if origin is None else origin)
    a, b = c - y * width / 2.0, c + y * width / 2.0
    return Grasp(a, b, -y, y, width, 360.0, T, opening)
