"""The episode viewer: an offline HTML page with the scene's data, its PNG snapshot, and the page
drawn by headless Chromium (no console errors, a non-blank 3D canvas)."""

from __future__ import annotations

import base64
import json
import os
import re
import shutil
import struct
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import trimesh

from viewgrasp import EpisodeConfig, read_episode
from viewgrasp.episode import cloud_path
from viewgrasp.state_machine import run_episode
from viewgrasp.truth.verify import rest_placement
from viewgrasp.viz.episode_scene import decimate_mesh, episode_scene, sphere_segments
from viewgrasp.viz.page import write_episode_page
from viewgrasp.viz.report import write_episode_report
from viewgrasp.viz.snapshot import write_episode_snapshot

CHROMIUM = Path("/usr/bin/chromium")
N_CLOUD = 3000


def _write_cloud(episode_json: Path, n_views: int) -> None:
    """A synthetic fused cloud: points on the true mesh, view ids in blocks, float32 / int16."""
    mesh = rest_placement(read_episode(episode_json)).mesh_world
    pts, faces = trimesh.sample.sample_surface(mesh, N_CLOUD, seed=0)
    ids = (np.arange(N_CLOUD) * n_views // N_CLOUD).astype(np.int16)
    np.savez_compressed(
        cloud_path(episode_json),
        points_world=pts.astype(np.float32),
        view_ids=ids,
        normals_world=mesh.face_normals[faces].astype(np.float32),
    )


@pytest.fixture(scope="module")
def episodes(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Path]:
    """The mug episode twice: with a synthetic cloud file, and without any."""
    result = run_episode(EpisodeConfig(object="mug", pose=1, max_views=3))
    with_cloud = result.write_json(tmp_path_factory.mktemp("with_cloud"))
    _write_cloud(with_cloud, len(result.view_records))
    bare_dir = tmp_path_factory.mktemp("no_cloud")
    bare = bare_dir / with_cloud.name
    shutil.copy(with_cloud, bare)
    return {"cloud": with_cloud, "bare": bare}


def _page_data(page: str) -> dict:  # type: ignore[type-arg]
    found = re.search(r'<script type="application/json" id="vg-data">(.*?)</script>', page, re.S)
    assert found, "the page holds its data inline"
    return json.loads(found.group(1))


def _layer(data: dict, name: str) -> dict:  # type: ignore[type-arg]
    (layer,) = [lay for lay in data["layers"] if lay["name"] == name]
    return layer


def _floats(b64: str) -> np.ndarray:
    return np.frombuffer(base64.b64decode(b64), dtype="<f4").reshape(-1, 3)


def test_page_is_offline_and_holds_the_scene(episodes: dict[str, Path], tmp_path: Path) -> None:
    out = write_episode_page(episodes["cloud"], tmp_path / "page.html")
    page = out.read_text()
    assert out.stat().st_size < 5_000_000
    assert not re.search(r"""(src|href)\s*=\s*["']?\s*(https?:)?//""", page, re.I)
    assert "http://" not in page and "https://" not in page
    assert "<script src" not in page and "<link" not in page
    data = _page_data(page)
    result = read_episode(episodes["cloud"])
    cloud = _floats(_layer(data, "fused cloud")["positions"])
    with np.load(cloud_path(episodes["cloud"])) as npz:
        assert np.allclose(cloud, npz["points_world"])
    mesh = _layer(data, "object mesh")
    n_tris = len(base64.b64decode(mesh["indices"])) // 12
    assert 0 < n_tris <= 20_000
    frusta = _floats(_layer(data, "frusta")["positions"])
    assert len(frusta) == 2 * 8 * len(result.view_records)
    apex = frusta.reshape(len(result.view_records), 8, 2, 3)[:, 0, 0]
    assert np.allclose(apex, [r.camera_position_world for r in result.view_records], atol=1e-5)
    if result.grasp is not None:
        contacts = _floats(_layer(data, "contacts")["positions"])
        assert np.allclose(contacts[0], result.grasp["contact_a_world"], atol=1e-6)
        palm = _floats(_layer(data, "palm")["positions"])
        assert palm.shape == (8, 3)
    header = page.split("<main>")[0]
    assert result.outcome in header and f"views <b>{result.views}</b>" in header
    assert "verified" in header and "lifted" in header
    assert f"{N_CLOUD:,} points from {cloud_path(episodes['cloud']).name}" in page


def test_page_without_cloud_says_so(episodes: dict[str, Path]) -> None:
    out = write_episode_page(episodes["bare"])
    assert out == episodes["bare"].with_suffix(".html")
    page = out.read_text()
    assert "no fused cloud" in page and "not found" in page
    assert not [lay for lay in _page_data(page)["layers"] if lay["group"] == "cloud"]


def test_unreadable_cloud_is_reported_not_raised(episodes: dict[str, Path], tmp_path: Path) -> None:
    bad = tmp_path / episodes["bare"].name
    shutil.copy(episodes["bare"], bad)
    np.savez(cloud_path(bad), points_world=np.zeros((5, 2)), view_ids=np.zeros(5, np.int16))
    scene = episode_scene(bad)
    assert scene.cloud_points is None and "fused cloud not shown" in scene.cloud_note


def test_decimate_mesh_meets_the_budget() -> None:
    sphere = trimesh.creation.icosphere(subdivisions=5)  # 20,480 faces
    V, F, how = decimate_mesh(sphere.vertices, sphere.faces, 2_000)
    assert 100 < len(F) <= 2_000 and how != "full"
    assert F.max() < len(V) and np.all(np.abs(np.linalg.norm(V, axis=1) - 1.0) < 0.1)
    _, F2, how2 = decimate_mesh(sphere.vertices, sphere.faces, 30_000)
    assert how2 == "full" and len(F2) == len(sphere.faces)


def test_sphere_segments_lie_on_the_sphere_above_the_table() -> None:
    segs = sphere_segments((0.3, 0.0, 0.1), 0.5)
    assert segs.shape[1:] == (2, 3) and len(segs) > 100
    assert np.allclose(np.linalg.norm(segs - [0.3, 0.0, 0.1], axis=2), 0.5)
    assert segs[:, :, 2].min() >= -1e-9


def _png_size(path: Path) -> tuple[int, int]:
    head = path.read_bytes()[:24]
    assert head[:8] == b"\x89PNG\r\n\x1a\n"
    return struct.unpack(">II", head[16:24])


def test_snapshot_and_report(episodes: dict[str, Path], tmp_path: Path) -> None:
    png = write_episode_snapshot(episodes["cloud"], tmp_path / "snap.png")
    assert png.stat().st_size > 50_000 and _png_size(png) > (1000, 500)
    src = tmp_path / "report" / episodes["cloud"].name
    src.parent.mkdir()
    shutil.copy(episodes["cloud"], src)
    html, png2 = write_episode_report(src)
    assert (html, png2) == (src.with_suffix(".html"), src.with_suffix(".png"))
    assert html.stat().st_size > 10_000 and png2.stat().st_size > 50_000


# ---------- headless Chromium ----------


def _chromium() -> Path:
    """Chromium, or a skip when it is missing off CI; on CI (env CI set) missing is a failure."""
    if CHROMIUM.exists():
        return CHROMIUM
    if os.environ.get("CI"):
        pytest.fail(
            f"CI is set but {CHROMIUM} is missing: install it (apt-get install -y chromium)"
        )
    pytest.skip(f"{CHROMIUM} not installed (apt-get install -y chromium); required when CI is set")


def _run_chromium(url: str, tmp: Path, action: list[str]) -> subprocess.CompletedProcess[str]:
    cmd = [
        str(_chromium()),
        *("--headless", "--no-sandbox", "--disable-gpu", "--disable-quic", "--no-first-run"),
        *("--disable-background-networking", "--disable-component-update", "--disable-sync"),
        "--enable-unsafe-swiftshader",
        f"--user-data-dir={tmp}",
        *("--enable-logging=stderr", "--v=0", "--window-size=900,700"),
        *action,
        url,
    ]
    return subprocess.run(cmd, capture_output=True, text=True, timeout=90, check=False)


def _console_messages(stderr: str) -> list[str]:
    """The page's console messages from Chromium's log, without the GPU driver's notes."""
    lines = [ln for ln in stderr.splitlines() if ":CONSOLE" in ln]
    return [ln for ln in lines if "GL Driver Message" not in ln]


@pytest.mark.parametrize("renderer", ["default", "2d"])
def test_page_draws_in_headless_chromium(
    episodes: dict[str, Path], tmp_path: Path, renderer: str
) -> None:
    page = write_episode_page(episodes["cloud"], tmp_path / "page.html")
    url = page.resolve().as_uri() + ("#renderer=2d" if renderer == "2d" else "")
    # the DOM run also drives orbit, pan and zoom through the page's own handlers (#selftest)
    selftest = url + ("&" if "#" in url else "#") + "selftest"
    dom = _run_chromium(selftest, tmp_path / "dom", ["--virtual-time-budget=5000", "--dump-dom"])
    assert dom.returncode == 0, dom.stderr[-2000:]
    title = re.search(r"<title>(.*?)</title>", dom.stdout)
    assert title, dom.stdout[:500]
    modes = ("2d",) if renderer == "2d" else ("webgl", "2d")
    expected = tuple(f"viewgrasp:ok:{m}:interaction" for m in modes)
    assert title.group(1) in expected, title.group(1)
    assert _console_messages(dom.stderr) == []
    rect = re.search(r'data-canvas-rect="(\d+),(\d+),(\d+),(\d+)"', dom.stdout)
    assert rect, "the page reports where its canvas is"
    x, y, w, h = map(int, rect.groups())
    assert w > 300 and h > 300

    shot = tmp_path / "shot.png"
    run = _run_chromium(url, tmp_path / "shot", [f"--screenshot={shot}"])
    assert run.returncode == 0 and shot.exists(), run.stderr[-2000:]
    assert _console_messages(run.stderr) == []
    from matplotlib.image import imread

    pixels = (imread(shot)[y : y + h, x : x + w, :3] * 255).round().astype(np.uint8)
    colours = np.unique(pixels.reshape(-1, 3), axis=0)
    drawn = np.any(pixels < 245, axis=2).mean()
    assert len(colours) > 200, f"only {len(colours)} colours in the canvas"
    assert drawn > 0.03, f"only {drawn:.1%} of the canvas is drawn"


def test_chromium_gate_fails_on_ci_and_skips_elsewhere(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setattr(sys.modules[__name__], "CHROMIUM", Path("/nonexistent/chromium"))
    monkeypatch.setenv("CI", "1")
    with pytest.raises(pytest.fail.Exception, match="CI is set"):
        _chromium()
    monkeypatch.delenv("CI")
    with pytest.raises(pytest.skip.Exception):
        _chromium()


def test_episode_without_views_mesh_or_grasp(episodes: dict[str, Path], tmp_path: Path) -> None:
    data = json.loads(episodes["bare"].read_text())
    data.update(view_records=[], grasp=None, success=False, views=0, stop_reason="settle_failed")
    data["config"]["object"] = str(tmp_path / "gone.stl")  # the mesh file no longer exists
    path = tmp_path / "empty.json"
    path.write_text(json.dumps(data))
    html, png = write_episode_report(path)
    page = html.read_text()
    assert "FAILED(settle_failed)" in page and "true mesh not shown" in page
    assert "no views were taken" in page and png.stat().st_size > 20_000
    groups = {lay["group"] for lay in _page_data(page)["layers"]}
    assert groups == {"table", "sphere"}


def test_the_arm_is_drawn_at_the_last_view_for_the_panda_only(
    episodes: dict[str, Path], tmp_path: Path
) -> None:
    scene = episode_scene(episodes["cloud"])  # the default robot: the Panda
    assert scene.arm_vertices is not None and scene.arm_faces is not None
    assert scene.arm_faces.max() < len(scene.arm_vertices)
    assert scene.arm_note.startswith(f"Panda arm at view {len(scene.camera_positions)}")
    # The camera sits on the hand: the nearest arm vertex is a few centimetres from it.
    last = scene.camera_positions[-1]
    assert np.min(np.linalg.norm(scene.arm_vertices - last, axis=1)) < 0.06
    # ... and the base stands at the world origin.
    assert np.min(np.linalg.norm(scene.arm_vertices, axis=1)) < 0.2
    page = write_episode_page(episodes["cloud"], tmp_path / "arm.html").read_text()
    layer = _layer(_page_data(page), "Panda arm")
    assert layer["group"] == "arm" and len(_floats(layer["positions"])) == len(scene.arm_vertices)
    assert 'data-group="arm" checked' in page
    free = run_episode(EpisodeConfig(object="mug", pose=1, max_views=2, robot="free"))
    free_scene = episode_scene(free.write_json(tmp_path / "free"))
    assert free_scene.arm_vertices is None and free_scene.arm_note == ""
    assert (
        'data-group="arm"'
        not in write_episode_page(
            tmp_path / "free" / free.file_name(), tmp_path / "free.html"
        ).read_text()
    )


def test_the_hand_is_coloured_by_whether_the_grasp_held(tmp_path: Path) -> None:
    result = run_episode(EpisodeConfig(object="003_cracker_box", pose=4, planner="fixed"))
    assert result.grasp is not None  # the README's demo episode
    record = json.loads(result.write_json(tmp_path).read_text())
    cases = {(True, True): "held", (True, False): "failed", (False, True): "failed"}
    cases[(None, None)] = cases[(True, None)] = "unchecked"
    colours = {"held": (0.1, 0.8, 0.2), "failed": (0.9, 0.2, 0.2), "unchecked": (0.6, 0.6, 0.6)}
    for k, ((verified, lifted), verdict) in enumerate(cases.items()):
        path = tmp_path / f"case{k}" / "episode.json"
        path.parent.mkdir()
        path.write_text(json.dumps({**record, "grasp_verified": verified, "grasp_lifted": lifted}))
        data = _page_data(write_episode_page(path).read_text())
        rgb = np.array(colours[verdict])
        assert np.allclose(_layer(data, "palm")["color"][:3], rgb)
        assert np.allclose(_layer(data, "left finger")["color"][:3], 0.6 * rgb)
        (label,) = [lab for lab in data["labels"] if lab["group"] == "gripper"]
        assert label["text"] == f"grasp ({verdict})"
