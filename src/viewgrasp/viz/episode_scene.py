"""What there is to draw of one episode, read from its files: mesh, arm, cloud, cameras, grasp.

Shared by the HTML page (``viz.page``) and the PNG snapshot (``viz.snapshot``).
"""

from __future__ import annotations

import html
import os
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import numpy.typing as npt
import trimesh

from .._errors import ViewgraspError
from ..episode import EpisodeResult, cloud_path, read_episode
from ..grasp.gripper import GripperSpec
from ..grasp.registry import QUALITY_UNITS, base_detector
from ..sensor import CameraIntrinsics

FloatArray = npt.NDArray[np.float64]


IntArray = npt.NDArray[np.int64]


MESH_RGB = (0.82, 0.62, 0.40)


ARM_RGB = (0.74, 0.76, 0.80)


BOX_EDGES = [(0, 1), (2, 3), (4, 5), (6, 7), (0, 2), (1, 3), (4, 6), (5, 7), (0, 4), (1, 5)]


BOX_EDGES += [(2, 6), (3, 7)]


# corners ordered by sign bits (x, y, z) in {-1, 1}: index = 4 * (x > 0) + 2 * (y > 0) + (z > 0)
BOX_SIGNS = np.array([[x, y, z] for x in (-1, 1) for y in (-1, 1) for z in (-1, 1)], float)


# the 12 triangles of a box over those corners
BOX_FACES = np.array([int(c) for c in "013032467475045051237276026064157173"]).reshape(-1, 3)


BOX_QUADS = np.array([int(c) for c in "013245760154237602641375"]).reshape(-1, 4)


def view_colors(n: int) -> FloatArray:
    """(n, 3) RGB in [0, 1], one colour per view (tab10, tab20, then an HSV wheel)."""
    from matplotlib import colormaps
    from matplotlib.colors import hsv_to_rgb

    for name, size in (("tab10", 10), ("tab20", 20)):
        if n <= size:
            return np.asarray(colormaps[name](np.arange(n))[:, :3], dtype=np.float64)
    hsv = np.stack([np.arange(n) / n, np.full(n, 0.75), np.full(n, 0.85)], axis=1)
    return np.asarray(hsv_to_rgb(hsv), dtype=np.float64)


def decimate_mesh(
    vertices: npt.ArrayLike, faces: npt.ArrayLike, max_faces: int
) -> tuple[FloatArray, IntArray, str]:
    """At most ``max_faces`` triangles of a mesh, for drawing.

    Quadric decimation when trimesh's optional ``fast_simplification`` is installed, else vertex
    clustering on a regular grid made coarser until the mesh fits.

    Args:
        vertices: (V, 3) [m]. faces: (F, 3) vertex indices. max_faces: the budget, >= 4.

    Returns:
        new vertices (V', 3), faces (F', 3), and how it was done (``"full"``, ``"quadric"``,
        ``"clustered <cell> mm"``).
    """
    V = np.asarray(vertices, dtype=np.float64).reshape(-1, 3)
    F = np.asarray(faces, dtype=np.int64).reshape(-1, 3)
    if max_faces < 4:
        raise ViewgraspError(f"max_faces must be >= 4, got {max_faces}")
    if len(F) <= max_faces:
        return V, F, "full"
    try:
        import trimesh

        small = trimesh.Trimesh(V, F, process=False).simplify_quadric_decimation(
            face_count=max_faces
        )
        if 0 < len(small.faces) <= max_faces:
            return np.asarray(small.vertices, float), np.asarray(small.faces, np.int64), "quadric"
    except (ImportError, ValueError):
        pass
    extent = float(np.ptp(V, axis=0).max()) or 1.0
    cells = 2.0 * np.sqrt(max_faces)
    while True:
        cell = extent / cells
        keys = np.floor((V - V.min(axis=0)) / cell).astype(np.int64)
        _, inverse, counts = np.unique(keys, axis=0, return_inverse=True, return_counts=True)
        inverse = inverse.reshape(-1)
        merged = np.zeros((len(counts), 3))
        np.add.at(merged, inverse, V)
        merged /= counts[:, None]
        G = inverse[F]
        G = G[(G[:, 0] != G[:, 1]) & (G[:, 1] != G[:, 2]) & (G[:, 0] != G[:, 2])]
        G = np.unique(G, axis=0)
        if len(G) <= max_faces or cells < 4:
            used, G = np.unique(G, return_inverse=True)
            return merged[used], G.reshape(-1, 3), f"clustered {cell * 1e3:.1f} mm"
        cells /= 1.3


@dataclass(frozen=True)
class EpisodeScene:
    """What the page and the snapshot draw, world frame, metres.

    Attributes:
        result: the episode record.
        mesh_vertices, mesh_faces: (V, 3) and (F, 3) true mesh at rest (decimated), or None.
        mesh_note: where the mesh came from, or why it is missing.
        cloud_points, cloud_view_ids: (N, 3) fused cloud (subsampled) and 0-based view per
            point, or None when there is no cloud file.
        cloud_counts: (K,) points each view contributed, over the whole cloud (before
            subsampling); zeros without a cloud.
        cloud_note: where the cloud came from, or why it is missing.
        camera_positions: (K, 3) camera centres, view order.
        frusta: (K, 5, 3) apex and the four image corners at ``frustum_depth_m``.
        colors: (K, 3) RGB in [0, 1] per view.
        sphere_center, sphere_radius_m: the view sphere (last centroid estimate when recorded).
        sphere_note: where its centre comes from.
        gripper_boxes: (3, 8, 3) palm, left and right finger corners, or None without a grasp.
        contacts: (2, 3) grasp contacts, or None.
        intrinsics_note: the camera model the frusta use.
        arm_vertices, arm_faces: the Panda's link meshes at the last view's joint angles, or
            None (a free camera, or a record without joint angles); ``arm_note`` says which.
    """

    result: EpisodeResult
    mesh_vertices: FloatArray | None
    mesh_faces: IntArray | None
    mesh_note: str
    cloud_points: FloatArray | None
    cloud_view_ids: IntArray | None
    cloud_counts: IntArray
    cloud_note: str
    camera_positions: FloatArray
    frusta: FloatArray
    colors: FloatArray
    sphere_center: FloatArray
    sphere_radius_m: float
    sphere_note: str
    gripper_boxes: FloatArray | None
    contacts: FloatArray | None
    intrinsics_note: str
    arm_vertices: FloatArray | None = None
    arm_faces: IntArray | None = None
    arm_note: str = ""


def _load_mesh(result: EpisodeResult, max_faces: int) -> tuple[Any, Any, str]:
    from ..truth.verify import rest_placement

    try:
        result.check_object_file()  # a changed file is another object: not drawn under the cloud
        mesh = rest_placement(result).mesh_world
    except (ViewgraspError, OSError, ValueError) as exc:
        return None, None, f"true mesh not shown: {exc}"
    V, F, how = decimate_mesh(mesh.vertices, mesh.faces, max_faces)
    full = len(mesh.faces)
    if how == "full":
        return V, F, f"true mesh at the rest pose: {full:,} triangles"
    return V, F, f"true mesh at the rest pose: {full:,} triangles, drawn {len(F):,} ({how})"


def _load_arm(result: EpisodeResult) -> tuple[FloatArray | None, IntArray | None, str]:
    if result.config.robot != "panda" or not result.view_records:
        return None, None, ""
    record = result.view_records[-1]
    q = record.motion.get("q_rad")
    if q is None:
        return None, None, "arm not shown: the record has no joint angles"
    from ..robot.panda_model import PandaModel

    model = PandaModel()
    try:
        model.set_q(q)
        meshes = model.body_meshes_world(whole_arm=True)
    finally:
        model.close()
    arm = trimesh.util.concatenate(meshes)
    assert isinstance(arm, trimesh.Trimesh)
    V, F = np.asarray(arm.vertices, dtype=np.float64), np.asarray(arm.faces, dtype=np.int64)
    return V, F, f"Panda arm at view {record.view} (URDF collision meshes, {len(F):,} triangles)"


def _load_cloud(
    path: Path, n_views: int, max_points: int
) -> tuple[FloatArray | None, IntArray | None, IntArray, str]:
    counts = np.zeros(n_views, dtype=np.int64)
    if not path.is_file():
        return None, None, counts, f"no fused cloud: {path.name} not found, so no cloud is shown"
    try:
        with np.load(path) as data:
            pts = np.asarray(data["points_world"], dtype=np.float64)
            ids = np.asarray(data["view_ids"], dtype=np.int64)
    except (OSError, KeyError, ValueError) as exc:
        return None, None, counts, f"fused cloud not shown: cannot read {path.name}: {exc}"
    if pts.ndim != 2 or pts.shape[1:] != (3,) or ids.shape != (len(pts),):
        note = f"fused cloud not shown: {path.name} has points {pts.shape} and view ids {ids.shape}"
        return None, None, counts, note
    keep = np.all(np.isfinite(pts), axis=1) & (ids >= 0)
    pts, ids = pts[keep], ids[keep]
    counts = np.bincount(ids, minlength=n_views).astype(np.int64)
    note = f"fused cloud: {len(pts):,} points from {path.name}"
    if len(pts) > max_points:
        pick = np.sort(np.random.default_rng(0).choice(len(pts), max_points, replace=False))
        pts, ids = pts[pick], ids[pick]
        note += f" (drawn: {max_points:,}, a fixed random subset)"
    return pts, ids, counts, note


def episode_scene(
    episode_json: str | os.PathLike[str],
    *,
    max_triangles: int = 20_000,
    max_points: int = 100_000,
    intrinsics: CameraIntrinsics | None = None,
    frustum_depth_m: float = 0.08,
) -> EpisodeScene:
    """Read an episode JSON (and its cloud file) into the scene the viewer draws.

    Args:
        episode_json: an episode file written by ``EpisodeResult.write_json``.
        max_triangles: mesh triangle budget (decimated beyond it).
        max_points: cloud point budget (a fixed random subset beyond it).
        intrinsics: the camera's intrinsics (the episode does not record them; default: the
            RealSense D435 model the episodes use).
        frustum_depth_m: how deep each frustum is drawn, [m].
    """
    path = Path(episode_json)
    result = read_episode(path)
    intr = intrinsics or CameraIntrinsics()
    records = result.view_records
    n_views = len(records)
    T = np.array([r.T_world_cam for r in records], dtype=np.float64).reshape(-1, 4, 4)
    u = np.array([0.0, intr.width_px - 1, intr.width_px - 1, 0.0])
    v = np.array([0.0, 0.0, intr.height_px - 1, intr.height_px - 1])
    corners_cam = np.stack(
        [(u - intr.cx_px) / intr.fx_px, (v - intr.cy_px) / intr.fy_px, np.ones(4)], axis=1
    )
    corners_cam = np.vstack([np.zeros(3), corners_cam * frustum_depth_m])
    frusta = np.einsum("kij,nj->kni", T[:, :3, :3], corners_cam) + T[:, None, :3, 3]
    mesh_v, mesh_f, mesh_note = _load_mesh(result, max_triangles)
    pts, ids, counts, cloud_note = _load_cloud(cloud_path(path), n_views, max_points)
    n_colors = max(n_views, len(counts))
    centroids = [r.planner["centroid_world"] for r in records if "centroid_world" in r.planner]
    if centroids:
        center = np.asarray(centroids[-1], dtype=np.float64)
        about = "the planner's last centroid estimate"
    elif mesh_v is not None:
        center = (mesh_v.min(axis=0) + mesh_v.max(axis=0)) / 2.0
        about = "the true mesh's box centre (no centroid recorded)"
    else:
        center = np.asarray(result.rest_position_world, dtype=np.float64)
        about = "the object's rest position (no centroid recorded)"
    boxes = contacts = None
    if result.grasp is not None:
        g = result.grasp
        T_world_grasp = np.asarray(g["T_world_grasp"], dtype=np.float64)
        centers, halves = GripperSpec.panda().boxes_grasp(float(g["opening_m"]))
        local = centers[:, None, :] + BOX_SIGNS[None] * halves[:, None, :]
        boxes = local @ T_world_grasp[:3, :3].T + T_world_grasp[:3, 3]
        contacts = np.array([g["contact_a_world"], g["contact_b_world"]], dtype=np.float64)
    h, w = intr.fov_deg
    arm_v, arm_f, arm_note = _load_arm(result)
    return EpisodeScene(
        result=result,
        mesh_vertices=mesh_v,
        mesh_faces=mesh_f,
        mesh_note=mesh_note,
        cloud_points=pts,
        cloud_view_ids=ids,
        cloud_counts=counts,
        cloud_note=cloud_note,
        camera_positions=T[:, :3, 3],
        frusta=frusta,
        colors=view_colors(n_colors),
        sphere_center=center,
        sphere_radius_m=float(result.config.radius_m),
        sphere_note=f"view sphere centred on {about}: ({', '.join(f'{c:.3f}' for c in center)}) m",
        gripper_boxes=boxes,
        contacts=contacts,
        intrinsics_note=(
            f"frusta: {intr.width_px}x{intr.height_px} px, fx {intr.fx_px:g} px"
            f" ({h:.0f}° x {w:.0f}°), drawn {frustum_depth_m * 100:g} cm deep"
        ),
        arm_vertices=arm_v,
        arm_faces=arm_f,
        arm_note=arm_note,
    )


def sphere_segments(center: npt.ArrayLike, radius_m: float, *, z_min_m: float = 0.0) -> FloatArray:
    """(S, 2, 3) line segments of a view-sphere wireframe above ``z_min_m``: meridians every
    30 deg, parallels every 15 deg, world frame, [m]."""
    c = np.asarray(center, dtype=np.float64)
    segs = []
    t = np.radians(np.arange(0, 361, 6))
    for lat in np.radians(np.arange(-75, 90, 15)):
        ring = np.stack(
            [np.cos(lat) * np.cos(t), np.cos(lat) * np.sin(t), np.full_like(t, np.sin(lat))], 1
        )
        segs.append(np.stack([ring[:-1], ring[1:]], axis=1))
    lat = np.radians(np.arange(-90, 91, 6))
    for lon in np.radians(np.arange(0, 360, 30)):
        arc = np.stack([np.cos(lat) * np.cos(lon), np.cos(lat) * np.sin(lon), np.sin(lat)], 1)
        segs.append(np.stack([arc[:-1], arc[1:]], axis=1))
    out = np.concatenate(segs) * radius_m + c
    return out[(out[:, :, 2] >= z_min_m - 1e-9).all(axis=1)]


def table_segments(center: FloatArray, half_m: float, step_m: float = 0.1) -> FloatArray:
    lo = np.floor((center[:2] - half_m) / step_m) * step_m
    hi = np.ceil((center[:2] + half_m) / step_m) * step_m
    segs = [[[x, lo[1], 0.0], [x, hi[1], 0.0]] for x in np.arange(lo[0], hi[0] + 1e-9, step_m)]
    segs += [[[lo[0], y, 0.0], [hi[0], y, 0.0]] for y in np.arange(lo[1], hi[1] + 1e-9, step_m)]
    return np.asarray(segs, dtype=np.float64)


def _sphere_bound(points: list[FloatArray | None]) -> dict[str, Any]:
    allp = np.concatenate([p.reshape(-1, 3) for p in points if p is not None and p.size])
    lo, hi = allp.min(axis=0), allp.max(axis=0)
    return {
        "center": ((lo + hi) / 2).tolist(),
        "radius": max(float(np.linalg.norm(hi - lo)) / 2, 0.02),
    }


def framing(scene: EpisodeScene) -> dict[str, dict[str, Any]]:
    """Bounding spheres to frame: the object (mesh, cloud, gripper) and everything."""
    obj: list[FloatArray | None] = [scene.mesh_vertices, scene.cloud_points, scene.gripper_boxes]
    if all(p is None for p in obj):  # nothing of the object to show: a 20 cm box at its place
        obj = [scene.sphere_center + BOX_SIGNS * 0.1]
    cams = scene.camera_positions
    if not len(cams):  # no views: the view sphere instead
        cams = scene.sphere_center + BOX_SIGNS * scene.sphere_radius_m
    return {"object": _sphere_bound(obj), "all": _sphere_bound([*obj, cams])}


FRUSTUM_EDGES = [(0, 1), (0, 2), (0, 3), (0, 4), (1, 2), (2, 3), (3, 4), (4, 1)]


def yes_no(value: bool | None, reason: str | None) -> str:
    why = f" ({html.escape(reason)})" if reason else ""
    if value is None:
        return f'<span class="na">not checked{why}</span>'
    return f'<span class="{"ok" if value else "bad"}">{"yes" if value else "no"}</span>{why}'


def header(scene: EpisodeScene) -> tuple[str, str]:
    r = scene.result
    esc = html.escape
    cfg = r.config
    title = f"{r.object_name} · pose {cfg.pose} · planner {cfg.planner} · seed {cfg.seed}"
    outcome = f'<span class="{"ok" if r.success else "bad"}">{esc(r.outcome)}</span>'
    facts = [
        f"outcome {outcome}",
        f"views <b>{r.views}</b> of at most {r.config.max_views}",
        f"detector {esc(r.config.detector)}",
    ]
    if r.grasp is not None:
        facts.append(
            f"grasp width {float(r.grasp['width_m']) * 100:.1f} cm,"
            f" quality {float(r.grasp.get('quality_deg', float('nan'))):.2f}"
            f" {QUALITY_UNITS.get(base_detector(cfg.detector), '')}"
        )
    ver = r.verification or {}
    facts.append("verified " + yes_no(r.grasp_verified, ver.get("verified_reason")))
    facts.append("lifted " + yes_no(r.grasp_lifted, ver.get("lifted_reason")))
    facts.append(f"wall time {r.wall_time_s:.2f} s")
    if not r.success and r.stop_detail:
        facts.append(f"stop: {esc(r.stop_detail.splitlines()[0][:160])}")
    return esc(title), " ".join(f"<span>{f}</span>" for f in facts)

