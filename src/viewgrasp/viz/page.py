"""The episode page: one self-contained HTML page of an episode (the PNG is ``viz.snapshot``).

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
from importlib import resources
from pathlib import Path
from typing import Any

import numpy as np
import numpy.typing as npt

from .._errors import ViewgraspError
from .episode_scene import (
    ARM_RGB,
    BOX_EDGES,
    BOX_FACES,
    FRUSTUM_EDGES,
    MESH_RGB,
    EpisodeScene,
    IntArray,
    episode_scene,
    framing,
    header,
    sphere_segments,
    table_segments,
)
from .style import grasp_rgb, grasp_verdict

FloatArray = npt.NDArray[np.float64]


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


_RED = (0.85, 0.1, 0.1)


def _page_data(scene: EpisodeScene) -> dict[str, Any]:
    K = len(scene.camera_positions)
    table = table_segments(scene.sphere_center, scene.sphere_radius_m + 0.1)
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
        layers.append(_layer("tris", "object mesh", "mesh", V, rgba=(*MESH_RGB, 1.0), indices=F))
    if scene.arm_vertices is not None and scene.arm_faces is not None:
        layers.append(
            _layer("tris", "Panda arm", "arm", scene.arm_vertices, rgba=(*ARM_RGB, 1.0),
                   indices=scene.arm_faces)
        )  # fmt: skip
    if scene.cloud_points is not None and scene.cloud_view_ids is not None:
        cols = scene.colors[np.clip(scene.cloud_view_ids, 0, len(scene.colors) - 1)]
        layers.append(
            _layer("points", "fused cloud", "cloud", scene.cloud_points, rgb=cols, size=2.5)
        )
    if K:
        cams = scene.camera_positions
        segs = scene.frusta[:, FRUSTUM_EDGES]
        cols = np.repeat(scene.colors[:K], 2 * len(FRUSTUM_EDGES), axis=0)
        path = np.stack([cams[:-1], cams[1:]], axis=1)
        layers.append(_layer("lines", "frusta", "cameras", segs, rgb=cols))
        layers.append(_layer("lines", "camera path", "cameras", path, rgb=np.full(3, 0.15)))
        layers.append(_layer("points", "cameras", "cameras", cams, rgb=scene.colors[:K], size=7))
        labels += [
            {"text": str(k), "pos": p.tolist(), "group": "cameras"} for k, p in enumerate(cams, 1)
        ]
    if scene.gripper_boxes is not None and scene.contacts is not None:
        names = ("palm", "left finger", "right finger")
        r = scene.result
        hand = np.asarray(grasp_rgb(r.grasp_verified, r.grasp_lifted))
        shades = (hand, 0.6 * hand, 0.6 * hand)  # the fingers darker, apart from the palm
        for box, name, rgb in zip(scene.gripper_boxes, names, shades, strict=True):
            layers.append(
                _layer("tris", name, "gripper", box, rgba=(*rgb, 1.0), indices=BOX_FACES)
            )
            edges = box[np.array(BOX_EDGES)]
            layers.append(_layer("lines", name + " edges", "gripper", edges, rgb=np.full(3, 0.1)))
        q = scene.contacts
        layers.append(_layer("lines", "closing line", "contacts", q, rgb=_RED))
        layers.append(_layer("points", "contacts", "contacts", q, rgb=_RED, size=9))
        grasp_at = scene.gripper_boxes[0].mean(axis=0).tolist()
        verdict = grasp_verdict(r.grasp_verified, r.grasp_lifted)
        text = f"grasp ({verdict})"
        label = {"text": text, "pos": grasp_at, "group": "gripper", "color": _hex(0.6 * hand)}
        labels.append(label)
    return {
        "layers": layers,
        "labels": labels,
        "framing": framing(scene),
        "initial_view": {"azimuth_deg": -65.0, "elevation_deg": 22.0, "framing": "all"},
        "mesh_alpha": 0.6,
    }


def _hex(rgb: FloatArray) -> str:
    return "#" + "".join(f"{int(v):02x}" for v in _rgb8(rgb))


def episode_page_html(scene: EpisodeScene) -> str:
    """The page of ``scene`` as one HTML string (renderer and data inline)."""
    title, facts = header(scene)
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
    script = resources.files("viewgrasp.viz").joinpath("assets/viewer.js").read_text("utf-8")
    template = resources.files("viewgrasp.viz").joinpath("assets/viewer.html").read_text("utf-8")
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

