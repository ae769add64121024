"""Depth of a few large triangles at every pixel centre by scan conversion (a z-buffer).

The arm's links are a few thousand triangles that cover tens of thousands of pixels of a view:
ray casting pays a BVH traversal per pixel, a rasteriser pays per triangle row. Measured on 174
arm views of episodes (one core, CPU time): Open3D's ``RaycastingScene.cast_rays`` over the
links' pixel windows took 4.4 times as long as this scan, and 2.7 times as long as the scan with
its uncertain pixels ray cast (``sim.raycast.cast_occluders``), with the same hit pixels and
depths within 1.3e-5 m (median 1.5e-8 m). OpenGL
rasterisers (pyrender, moderngl, Open3D's Filament renderer) need a GPU or an EGL/OSMesa
system library, which these machines do not have, so it is written here.

Geometry, all in the camera's optical frame (z forward, pixel (u, v) at column u, row v, its ray
through ((u - cx) / fx, (v - cy) / fy, 1)): each triangle is clipped against the near plane
z = ``near_m`` (what lies closer is ignored, as by a renderer's near clip plane and by the ray
caster's rays starting on that plane), projected, and filled row by row: on row v the pixels
inside are those on the inner side of all three edges, an interval of columns found from the
edges' lines. A pixel's depth is where its ray meets the triangle's plane (float64). The nearest
triangle wins (``np.minimum.at``). Triangles facing away from the camera are skipped for meshes
the caller marks closed that lie wholly in front of the near plane: every ray then starts outside
the mesh, and the nearest surface of a closed mesh seen from outside faces the camera.

Pixels the scan cannot decide as a ray caster would are returned as **uncertain**, for the caller
to ray cast: those within ``edge_eps_px`` of an edge (a ray caster working in float32 may put
them on the other side), those whose depth lies within ``range_eps_m`` of a range limit (a
ray caster's last bits decide there whether the camera gets a return) and those with a surface
within ``NEAR_EPS_M`` of the near plane (a ray starting there may or may not see it).
Everything is numpy's elementwise arithmetic in a fixed order (no BLAS, no einsum): the same
bits on any IEEE-754 machine.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

from ..sensor import CameraIntrinsics

FloatArray = npt.NDArray[np.float64]

#: Pixels this close to a triangle's edge, in pixels, are uncertain. What a ray caster errs by is
#: the float32 rounding of world coordinates, about fx |p_world| 2^-24 / z pixels: 2e-5 px for
#: the arm's links (world coordinates within ~1 m, edges beyond ~5 cm of the camera), past
#: 1e-3 px only for an edge within ~1.5 cm of a camera ~2 m from the world origin.
EDGE_EPS_PX = 1e-3
#: Depths this close to a range limit, [m], are uncertain (the two methods differ by <= 1.3e-5 m
#: on the measured views).
RANGE_EPS_M = 1e-4
#: Depths this close to the near plane, [m], are uncertain: the ray caster's rays start on it
#: from float32 world coordinates, ~1e-7 m off, so there a ray may or may not see a surface.
NEAR_EPS_M = 1e-6


@dataclass(frozen=True)
class RasterDepth:
    """The scan's result over the image, flat (row-major).

    Attributes:
        depth_m: (H*W,) float32 camera-z depth of the nearest triangle, [m], ``inf`` where none.
        uncertain: (H*W,) bool, True where a ray cast should decide (see the module doc).
        meshes_at_uncertain: (M,) bool per input mesh, True where one of its triangles covers
            or may cover an uncertain pixel: the meshes a ray cast of those pixels needs.
    """

    depth_m: npt.NDArray[np.float32]
    uncertain: npt.NDArray[np.bool_]
    meshes_at_uncertain: npt.NDArray[np.bool_]


def _dot3(a: FloatArray, b: FloatArray) -> FloatArray:
    """Row-wise dot products of (N, 3) arrays, summed in a fixed order."""
    return a[:, 0] * b[:, 0] + a[:, 1] * b[:, 1] + a[:, 2] * b[:, 2]


def _clip_near(tri: FloatArray, near_m: float) -> tuple[FloatArray, npt.NDArray[np.intp]]:
    """The parts of (T, 3, 3) triangles at z >= ``near_m`` as triangles, and for each the index
    of the triangle it came from: one vertex in front gives one triangle, two give two."""
    infront = tri[:, :, 2] >= near_m
    count = infront.sum(axis=1)
    out = [tri[count == 3]]
    source = [np.flatnonzero(count == 3)]
    for kept in (1, 2):
        (idx,) = np.nonzero(count == kept)
        if not len(idx):
            continue
        # Rotate each so that its odd vertex (alone in front, or alone behind) comes first.
        odd = infront[idx] if kept == 1 else ~infront[idx]
        order = (np.argmax(odd, axis=1)[:, None] + np.arange(3)[None, :]) % 3
        t = np.take_along_axis(tri[idx], order[:, :, None], axis=1)
        a, b, c = t[:, 0], t[:, 1], t[:, 2]

        def cut(p: FloatArray, q: FloatArray) -> FloatArray:
            s = (near_m - p[:, 2]) / (q[:, 2] - p[:, 2])
            point = p + s[:, None] * (q - p)
            point[:, 2] = near_m  # on the plane, whatever the rounding
            return point

        ab, ac = cut(a, b), cut(a, c)
        if kept == 1:
            out.append(np.stack([a, ab, ac], axis=1))
            source.append(idx)
        else:
            out += [np.stack([ab, b, c], axis=1), np.stack([ab, c, ac], axis=1)]
            source += [idx, idx]
    return np.concatenate(out), np.concatenate(source)


def _outside_view(
    vertices: FloatArray, intr: CameraIntrinsics, near_m: float, margin_px: float
) -> bool:
    """Whether the (N, 3) vertices of a mesh all lie behind the near plane ``near_m`` or all
    beyond one side of the image, ``margin_px`` or more past its first or last pixel centre:
    then so does every point of its triangles, clipped or not (a half-space through the camera's
    centre is convex), and the scan keeps none of them. Arm views see ~3 of the 7 links cast
    each view; the rest cost the scan its per-triangle work (~1/3 of its time, measured on 61
    arm views, the same images)."""
    if len(vertices) == 0 or bool(np.all(vertices[:, 2] < near_m)):
        return True
    x, y, z = vertices[:, 0], vertices[:, 1], vertices[:, 2]
    left, right = intr.cx_px + margin_px, intr.cx_px - (intr.width_px - 1 + margin_px)
    top, bottom = intr.cy_px + margin_px, intr.cy_px - (intr.height_px - 1 + margin_px)
    return bool(
        np.all(intr.fx_px * x + left * z < 0)
        or np.all(intr.fx_px * x + right * z > 0)
        or np.all(intr.fy_px * y + top * z < 0)
        or np.all(intr.fy_px * y + bottom * z > 0)
    )


def _runs(
    starts: npt.NDArray[np.int64], lengths: npt.NDArray[np.int64]
) -> tuple[npt.NDArray[np.intp], npt.NDArray[np.int64]]:
    """Runs of ``lengths`` consecutive integers from ``starts``, concatenated: each element's
    run and its integer."""
    first = np.cumsum(lengths) - lengths
    run = np.repeat(np.arange(len(lengths)), lengths)
    return run, np.repeat(starts - first, lengths) + np.arange(len(run))


def rasterize_depth(
    meshes_cam: Sequence[tuple[FloatArray, npt.NDArray[np.integer]]],
    intr: CameraIntrinsics,
    *,
    near_m: float,
    closed: Sequence[bool] | None = None,
    edge_eps_px: float = EDGE_EPS_PX,
    range_eps_m: float = RANGE_EPS_M,
) -> RasterDepth:
    """The nearest depth of the triangle meshes at every pixel centre (see the module doc).

    Args:
        meshes_cam: (vertices (N, 3) in the camera's optical frame [m], faces (F, 3)) pairs.
        intr: the camera's intrinsics (its range limits decide the uncertain depths).
        near_m: the near clip plane, camera z, [m], > 0.
        closed: per mesh, whether it is closed with outward faces (its back faces are skipped
            when it lies wholly in front of the near plane); None: none is.
        edge_eps_px: pixels this close to an edge are uncertain, [px].
        range_eps_m: depths this close to ``intr``'s range limits are uncertain, [m].

    Returns:
        The depth image and the uncertain pixels, flat.
    """
    H, W = intr.height_px, intr.width_px
    depth = np.full(H * W, np.inf)
    uncertain = np.zeros(H * W, dtype=bool)
    parts: list[FloatArray] = []
    normals: list[FloatArray] = []  # np.cross: elementwise products and differences, no BLAS
    mesh_of: list[npt.NDArray[np.intp]] = []
    flags = [False] * len(meshes_cam) if closed is None else list(closed)
    # The scan's near plane lies NEAR_EPS_M in front of the ray caster's: what is nearer than
    # its plane + NEAR_EPS_M is uncertain (below), and a culled mesh clears it by that much.
    near_scan = near_m - NEAR_EPS_M
    for (vertices, faces), is_closed in zip(meshes_cam, flags, strict=True):
        vertices = np.asarray(vertices, dtype=np.float64)
        if _outside_view(vertices, intr, near_scan, 1.0 + edge_eps_px):
            # None of its triangles would cover, or make uncertain, a pixel: the same image.
            vertices, faces = vertices[:0], np.zeros((0, 3), dtype=np.intp)
        tri = vertices[np.asarray(faces)]
        tri = tri[np.any(tri[:, :, 2] >= near_scan, axis=1)]
        normal = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
        if is_closed and len(tri) and np.all(tri[:, :, 2] >= near_m + NEAR_EPS_M):
            # Wholly in front of the near plane, so every ray starts outside it: its nearest
            # surface faces the camera (normal . vertex < 0 for outward normals).
            facing = _dot3(normal, tri[:, 0]) < 0
            tri, normal = tri[facing], normal[facing]
        parts.append(tri)
        normals.append(normal)
        mesh_of.append(np.full(len(tri), len(mesh_of)))
    needed = np.zeros(len(meshes_cam), dtype=bool)
    tri = np.concatenate(parts) if parts else np.zeros((0, 3, 3))
    if len(tri) == 0:
        return RasterDepth(depth.astype(np.float32), uncertain, needed)
    mesh_of_tri = np.concatenate(mesh_of)
    normal = np.concatenate(normals)
    offset = _dot3(normal, tri[:, 0])  # the plane: normal . p = offset
    clipped, source = _clip_near(tri, near_scan)
    u = intr.fx_px * clipped[:, :, 0] / clipped[:, :, 2] + intr.cx_px
    v = intr.fy_px * clipped[:, :, 1] / clipped[:, :, 2] + intr.cy_px
    e = edge_eps_px
    row0 = np.clip(np.ceil(v.min(axis=1) - e), 0, H).astype(np.int64)
    row1 = np.clip(np.floor(v.max(axis=1) + e) + 1, 0, H).astype(np.int64)
    umin, umax = u.min(axis=1), u.max(axis=1)
    # Edge i runs from vertex i to vertex i + 1; with the winding's sign s, inside is
    # a u + b v + c >= 0 for all three (a, b, c) = s (v_i - v_j, u_j - u_i, u_i v_j - u_j v_i).
    nxt = [1, 2, 0]
    area = (u[:, 1] - u[:, 0]) * (v[:, 2] - v[:, 0]) - (u[:, 2] - u[:, 0]) * (v[:, 1] - v[:, 0])
    keep = (row1 > row0) & (area != 0) & (umax >= -e) & (umin <= W - 1 + e)
    sign = np.sign(area)[:, None]
    ea = ((v - v[:, nxt]) * sign)[keep]
    eb = ((u[:, nxt] - u) * sign)[keep]
    ec = ((u * v[:, nxt] - u[:, nxt] * v) * sign)[keep]
    # An edge's value changes by its gradient's length per pixel: eps pixels in value units.
    tol = e * np.sqrt(ea * ea + eb * eb)
    row0, row1, source = row0[keep], row1[keep], source[keep]
    umin, umax = umin[keep], umax[keep]
    tri_of_row, row = _runs(row0, row1 - row0)
    y = row.astype(np.float64)
    # Per row: columns surely inside [lo_in, hi_in], possibly inside [lo_out, hi_out].
    lo_in = np.full(len(row), -np.inf)
    hi_in = np.full(len(row), np.inf)
    lo_out, hi_out = lo_in.copy(), hi_in.copy()
    for i in range(3):
        a = ea[tri_of_row, i]
        rest = eb[tri_of_row, i] * y + ec[tri_of_row, i]
        t = tol[tri_of_row, i]
        with np.errstate(divide="ignore", invalid="ignore"):
            sure = -(rest - t) / a  # where the value reaches +tol
            maybe = -(rest + t) / a  # where it reaches -tol
        pos, neg = a > 0, a < 0
        lo_in = np.where(pos, np.maximum(lo_in, sure), lo_in)
        hi_in = np.where(neg, np.minimum(hi_in, sure), hi_in)
        lo_out = np.where(pos, np.maximum(lo_out, maybe), lo_out)
        hi_out = np.where(neg, np.minimum(hi_out, maybe), hi_out)
        flat = a == 0  # a horizontal edge: the whole row is on one side, or on the edge
        hi_in = np.where(flat & (rest < t), -np.inf, hi_in)
        hi_out = np.where(flat & (rest < -t), -np.inf, hi_out)
    # The bounding box caps the spans where a row meets the triangle near a vertex. Per span:
    # [c0, c1) may be inside, [sure0, sure1) surely is; the rest of [c0, c1) is uncertain.
    c0 = np.clip(np.ceil(np.maximum(lo_out, umin[tri_of_row] - e)), 0, W).astype(np.int64)
    c1 = np.clip(np.floor(np.minimum(hi_out, umax[tri_of_row] + e)) + 1, 0, W).astype(np.int64)
    c1 = np.maximum(c1, c0)
    sure0 = np.clip(np.ceil(lo_in), c0, c1).astype(np.int64)
    sure1 = np.clip(np.floor(hi_in) + 1, sure0, c1).astype(np.int64)
    # Depth along a row: the plane's offset over n . ((x - cx) / fx, (y - cy) / fy, 1), a
    # linear function slope x + base of the column x.
    n = normal[source[tri_of_row]]
    slope = n[:, 0] / intr.fx_px
    base = n[:, 1] * ((y - intr.cy_px) / intr.fy_px) + n[:, 2] - slope * intr.cx_px
    plane = offset[source[tri_of_row]]
    span, col = _runs(sure0, sure1 - sure0)
    x = col.astype(np.float64)
    with np.errstate(divide="ignore", invalid="ignore"):
        z = plane[span] / (slope[span] * x + base[span])
    pixel = row[span] * W + col
    np.minimum.at(depth, pixel, z)
    # A pixel's depth is one of its z: those near a range limit or the near plane make it
    # uncertain.
    near_limit = np.abs(z - intr.min_range_m) < range_eps_m
    near_limit |= np.abs(z - intr.max_range_m) < range_eps_m
    near_limit |= z < near_m + NEAR_EPS_M
    uncertain[pixel[near_limit]] = True
    mesh_of_row = mesh_of_tri[source[tri_of_row]]
    for lo, hi in ((c0, sure0), (sure1, c1)):
        edge_span, edge_col = _runs(lo, hi - lo)
        uncertain[row[edge_span] * W + edge_col] = True
        needed[mesh_of_row[edge_span]] = True
    needed[mesh_of_row[span[uncertain[pixel]]]] = True
    return RasterDepth(depth.astype(np.float32), uncertain, needed)
