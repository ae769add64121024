"""The episode viewer: one self-contained HTML page (and a PNG snapshot) of an episode.

The page shows, in the world frame: the true object mesh at its rest pose, the fused cloud
coloured by the view that contributed each point, the camera path on the view sphere with a
frustum per view, and the chosen grasp as the Panda hand (palm and finger boxes, contacts and
closing line). It works offline: the renderer (``assets/viewer.js``, WebGL with a canvas-2D
fallback) and all data are inline; nothing is fetched.

Everything is read back from files: the episode JSON and, when present, the fused cloud beside it
(``<stem>.cloud.npz``: ``points_world`` (N, 3), ``view_ids`` (N,) 0-based, ``normals_world``).
Without the cloud file the page says so and shows no cloud.
"""

from __future__ import annotations

import base64
import html
import json
import os
import re
from dataclasses import dataclass
from importlib import resources
from pathlib import Path
from typing import Any

import numpy as np
import numpy.typing as npt
import trimesh

from ._errors import ViewgraspError
from .camera import CameraIntrinsics
from .detectors import QUALITY_UNITS
from .episode import EpisodeResult, cloud_path, read_episode
from .gripper import GripperSpec

FloatArray = npt.NDArray[np.float64]
IntArray = npt.NDArray[np.int64]

_MESH_RGB = (0.82, 0.62, 0.40)
_ARM_RGB = (0.74, 0.76, 0.80)
_BOX_EDGES = [(0, 1), (2, 3), (4, 5), (6, 7), (0, 2), (1, 3), (4, 6), (5, 7), (0, 4), (1, 5)]
_BOX_EDGES += [(2, 6), (3, 7)]
# corners ordered by sign bits (x, y, z) in {-1, 1}: index = 4 * (x > 0) + 2 * (y > 0) + (z > 0)
_BOX_SIGNS = np.array([[x, y, z] for x in (-1, 1) for y in (-1, 1) for z in (-1, 1)], float)
# the 12 triangles of a box over those corners
_BOX_FACES = np.array([int(c) for c in "013032467475045051237276026064157173"]).reshape(-1, 3)
_BOX_QUADS = np.array([int(c) for c in "013245760154237602641375"]).reshape(-1, 4)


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
    from .truth import rest_placement

    try:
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
    from .robot.panda_model import PandaModel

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
        local = centers[:, None, :] + _BOX_SIGNS[None] * halves[:, None, :]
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


def _b64(array: npt.NDArray[Any], dtype: str) -> str:
    return base64.b64encode(np.ascontiguousarray(array, dtype=dtype).tobytes()).decode("ascii")


def _rgb8(colors: FloatArray) -> npt.NDArray[np.uint8]:
    return np.clip(np.round(np.asarray(colors) * 255), 0, 255).astype(np.uint8)


def _layer(
    kind: str,
    name: str,
    group: str,
    positions: FloatArray,
    *,
    rgb: npt.ArrayLike | None = None,
    rgba: tuple[float, ...] | None = None,
    indices: IntArray | None = None,
    size: float = 1.0,
) -> dict[str, Any]:
    """One layer of the page: ``points``, ``lines`` (vertex pairs) or ``tris`` (indexed).

    positions (N, 3) or (S, 2, 3) world frame [m]; rgb (3,) or (N, 3) in [0, 1] per vertex;
    rgba one colour of a triangle layer.
    """
    pts = np.asarray(positions, dtype=np.float64).reshape(-1, 3)
    out: dict[str, Any] = {"name": name, "group": group, "kind": kind, "size": size}
    out["positions"] = _b64(pts, "<f4")
    if rgb is not None:
        cols = np.broadcast_to(np.asarray(rgb, dtype=np.float64), (len(pts), 3))
        out["colors"] = _b64(_rgb8(cols), "u1")
    if rgba is not None:
        out["color"] = list(rgba)
    if indices is not None:
        out["indices"] = _b64(indices, "<u4")
    return out


def _table_segments(center: FloatArray, half_m: float, step_m: float = 0.1) -> FloatArray:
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


def _framing(scene: EpisodeScene) -> dict[str, dict[str, Any]]:
    """Bounding spheres to frame: the object (mesh, cloud, gripper) and everything."""
    obj: list[FloatArray | None] = [scene.mesh_vertices, scene.cloud_points, scene.gripper_boxes]
    if all(p is None for p in obj):  # nothing of the object to show: a 20 cm box at its place
        obj = [scene.sphere_center + _BOX_SIGNS * 0.1]
    cams = scene.camera_positions
    if not len(cams):  # no views: the view sphere instead
        cams = scene.sphere_center + _BOX_SIGNS * scene.sphere_radius_m
    return {"object": _sphere_bound(obj), "all": _sphere_bound([*obj, cams])}


_FRUSTUM_EDGES = [(0, 1), (0, 2), (0, 3), (0, 4), (1, 2), (2, 3), (3, 4), (4, 1)]
_RED = (0.85, 0.1, 0.1)


def _page_data(scene: EpisodeScene) -> dict[str, Any]:
    K = len(scene.camera_positions)
    table = _table_segments(scene.sphere_center, scene.sphere_radius_m + 0.1)
    axes = np.array([[0, 0, 0, 0.1, 0, 0], [0, 0, 0, 0, 0.1, 0], [0, 0, 0, 0, 0, 0.1]], float)
    axes[:, 2::3] += 0.001  # just above the table grid
    sphere = sphere_segments(scene.sphere_center, scene.sphere_radius_m)
    layers = [
        _layer("lines", "table z = 0 (10 cm grid)", "table", table, rgb=np.full(3, 0.82)),
        _layer("lines", "world axes", "table", axes, rgb=np.repeat(np.eye(3) * 0.85, 2, 0)),
        _layer("lines", "view sphere", "sphere", sphere, rgb=(0.72, 0.80, 0.90)),
    ]
    grey = "#555"
    labels: list[dict[str, Any]] = [
        {"text": t, "pos": e, "group": "table", "color": grey}
        for t, e in (("x", [0.1, 0, 0]), ("y", [0, 0.1, 0]), ("z", [0, 0, 0.1]))
    ]
    V, F = scene.mesh_vertices, scene.mesh_faces
    if V is not None and F is not None:
        layers.append(_layer("tris", "object mesh", "mesh", V, rgba=(*_MESH_RGB, 1.0), indices=F))
    if scene.arm_vertices is not None and scene.arm_faces is not None:
        layers.append(
            _layer("tris", "Panda arm", "arm", scene.arm_vertices, rgba=(*_ARM_RGB, 1.0),
                   indices=scene.arm_faces)
        )  # fmt: skip
    if scene.cloud_points is not None and scene.cloud_view_ids is not None:
        cols = scene.colors[np.clip(scene.cloud_view_ids, 0, len(scene.colors) - 1)]
        layers.append(
            _layer("points", "fused cloud", "cloud", scene.cloud_points, rgb=cols, size=2.5)
        )
    if K:
        cams = scene.camera_positions
        segs = scene.frusta[:, _FRUSTUM_EDGES]
        cols = np.repeat(scene.colors[:K], 2 * len(_FRUSTUM_EDGES), axis=0)
        path = np.stack([cams[:-1], cams[1:]], axis=1)
        layers.append(_layer("lines", "frusta", "cameras", segs, rgb=cols))
        layers.append(_layer("lines", "camera path", "cameras", path, rgb=np.full(3, 0.15)))
        layers.append(_layer("points", "cameras", "cameras", cams, rgb=scene.colors[:K], size=7))
        labels += [
            {"text": str(k), "pos": p.tolist(), "group": "cameras"} for k, p in enumerate(cams, 1)
        ]
    if scene.gripper_boxes is not None and scene.contacts is not None:
        names = ("palm", "left finger", "right finger")
        shades = ((0.55, 0.58, 0.62), (0.32, 0.34, 0.40), (0.32, 0.34, 0.40))
        for box, name, rgb in zip(scene.gripper_boxes, names, shades, strict=True):
            layers.append(
                _layer("tris", name, "gripper", box, rgba=(*rgb, 1.0), indices=_BOX_FACES)
            )
            edges = box[np.array(_BOX_EDGES)]
            layers.append(_layer("lines", name + " edges", "gripper", edges, rgb=np.full(3, 0.1)))
        q = scene.contacts
        layers.append(_layer("lines", "closing line", "contacts", q, rgb=_RED))
        layers.append(_layer("points", "contacts", "contacts", q, rgb=_RED, size=9))
        grasp_at = scene.gripper_boxes[0].mean(axis=0).tolist()
        labels.append({"text": "grasp", "pos": grasp_at, "group": "gripper", "color": "#b3261e"})
    return {
        "layers": layers,
        "labels": labels,
        "framing": _framing(scene),
        "initial_view": {"azimuth_deg": -65.0, "elevation_deg": 22.0, "framing": "all"},
        "mesh_alpha": 0.6,
    }


def _yes_no(value: bool | None, reason: str | None) -> str:
    why = f" ({html.escape(reason)})" if reason else ""
    if value is None:
        return f'<span class="na">not checked{why}</span>'
    return f'<span class="{"ok" if value else "bad"}">{"yes" if value else "no"}</span>{why}'


def _header(scene: EpisodeScene) -> tuple[str, str]:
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
            f" {QUALITY_UNITS.get(cfg.detector, '')}"
        )
    ver = r.verification or {}
    facts.append("verified " + _yes_no(r.grasp_verified, ver.get("verified_reason")))
    facts.append("lifted " + _yes_no(r.grasp_lifted, ver.get("lifted_reason")))
    facts.append(f"wall time {r.wall_time_s:.2f} s")
    if not r.success and r.stop_detail:
        facts.append(f"stop: {esc(r.stop_detail.splitlines()[0][:160])}")
    return esc(title), " ".join(f"<span>{f}</span>" for f in facts)


def _hex(rgb: FloatArray) -> str:
    return "#" + "".join(f"{int(v):02x}" for v in _rgb8(rgb))


def episode_page_html(scene: EpisodeScene) -> str:
    """The page of ``scene`` as one HTML string (renderer and data inline)."""
    title, facts = _header(scene)
    groups = [
        ("mesh", "object mesh (true, at rest)", scene.mesh_vertices is not None),
        ("cloud", "fused cloud", scene.cloud_points is not None),
        ("cameras", "cameras, frusta and path", len(scene.camera_positions) > 0),
        ("sphere", f"view sphere (r = {scene.sphere_radius_m:g} m)", True),
        ("gripper", "grasp: Panda hand (palm, fingers)", scene.gripper_boxes is not None),
        ("contacts", "grasp: contacts, closing line", scene.contacts is not None),
        ("table", "table grid and world axes", True),
    ]
    if scene.arm_vertices is not None:
        groups.insert(3, ("arm", "Panda arm at the last view", True))
    layers = "".join(
        f'<label><input type="checkbox" data-group="{g}"{" checked" if ok else " disabled"}>'
        f" {html.escape(text)}{'' if ok else ' (none)'}</label>"
        for g, text, ok in groups
    )
    records = scene.result.view_records
    legend = []
    for k, rec in enumerate(records):
        n = int(scene.cloud_counts[k]) if k < len(scene.cloud_counts) else 0
        part = f"{n:,} fused" if scene.cloud_points is not None else "no cloud"
        legend.append(
            f'<div><span class="sw" style="background:{_hex(scene.colors[k])}"></span>'
            f"view {rec.view}: {part} ({rec.points_seen:,} seen)</div>"
        )
    if not records:
        legend.append('<p class="note">no views were taken</p>')
    notes = [
        *([scene.arm_note] if scene.arm_note else []),
        scene.mesh_note,
        scene.cloud_note,
        scene.intrinsics_note,
        "world axes at the robot base: x red, y green, z blue, 10 cm; table grid 10 cm",
        scene.sphere_note,
    ]
    data = json.dumps(_page_data(scene), separators=(",", ":")).replace("<", "\\u003c")
    script = resources.files("viewgrasp").joinpath("assets/viewer.js").read_text("utf-8")
    template = resources.files("viewgrasp").joinpath("assets/viewer.html").read_text("utf-8")
    parts = {
        "TITLE": title,
        "FACTS": facts,
        "LAYERS": layers,
        "LEGEND": "".join(legend),
        "NOTES": "".join(f'<p class="note">{html.escape(n)}</p>' for n in notes),
        "DATA": data,
        "SCRIPT": script,
    }
    return re.sub(r"@@([A-Z]+)@@", lambda m: parts[m.group(1)], template)


def _write_text(path: Path, text: str) -> None:
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        tmp = path.with_name(f".tmp-{path.name}")
        tmp.write_text(text, encoding="utf-8")
        os.replace(tmp, path)
    except OSError as exc:
        raise ViewgraspError(f"cannot write '{path}': {exc.strerror}") from None


def write_episode_page(
    episode_json: str | os.PathLike[str],
    out_html: str | os.PathLike[str] | None = None,
    *,
    max_triangles: int = 20_000,
    max_points: int = 100_000,
) -> Path:
    """Write the interactive, offline 3D page of an episode; returns its path.

    Args:
        episode_json: the episode file (its ``<stem>.cloud.npz`` is used when present).
        out_html: where to write (default: ``<stem>.html`` beside the JSON).
        max_triangles, max_points: mesh and cloud budgets of the page.
    """
    scene = episode_scene(episode_json, max_triangles=max_triangles, max_points=max_points)
    out = Path(out_html) if out_html is not None else Path(episode_json).with_suffix(".html")
    _write_text(out, episode_page_html(scene))
    return out


def write_episode_report(episode_json: str | os.PathLike[str]) -> tuple[Path, Path]:
    """The page and the snapshot of an episode, beside its JSON: ``(<stem>.html, <stem>.png)``."""
    from .viewer_snapshot import write_episode_snapshot

    return write_episode_page(episode_json), write_episode_snapshot(episode_json)
