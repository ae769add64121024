"""sim/objects.py: catalogue, name resolution, mesh loading checks, placement on the table."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import trimesh

from viewgrasp import ConfigError, MeshError, UnknownObjectError, ViewgraspError
from viewgrasp.geometry import SPAWN_QUATS_WXYZ, transform_points
from viewgrasp.sim.objects import (
    ALIASES,
    REPORT_OBJECTS,
    catalogue,
    load_mesh,
    object_size_m,
    place_object,
    resolve_object,
)
from viewgrasp.workspace import OBJECT_XY_WORLD

BOX_EXTENTS = (0.10, 0.04, 0.02)


@pytest.fixture(scope="module")
def box_file(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A 10 x 4 x 2 cm box, off-centre in its own frame, as an .stl file in metres."""
    box = trimesh.creation.box(extents=BOX_EXTENTS)
    box.apply_translation((0.5, -0.2, 0.1))
    path = tmp_path_factory.mktemp("meshes") / "box.stl"
    box.export(path)
    return path


def test_every_report_object_resolves_to_a_ycb_mesh() -> None:
    assert set(REPORT_OBJECTS) == set(ALIASES)
    for alias in REPORT_OBJECTS:
        spec = resolve_object(alias)
        assert spec.name == ALIASES[alias]
        assert spec.source == "ycb"
        assert spec.path.is_file()


def test_catalogue_has_ycb_and_pybullet_entries() -> None:
    entries = catalogue()
    assert "024_bowl" in entries
    assert entries["024_bowl"].source == "ycb"
    assert any(spec.source == "pybullet" for spec in entries.values())
    assert catalogue() is entries  # cached


def test_bowl_size_is_that_of_the_ycb_bowl() -> None:
    x, y, z = object_size_m(resolve_object("bowl"))
    assert x == pytest.approx(0.161, abs=0.002)
    assert y == pytest.approx(0.161, abs=0.002)
    assert z == pytest.approx(0.055, abs=0.002)


@pytest.mark.parametrize(
    "name",
    [
        "pb_mug",
        "duck",
        "teddy",
        "bunny",
        "random_000",
        "random_999",
    ],
)
def test_pybullet_catalogue_entries_load_at_table_top_size(name: str) -> None:
    extent = max(load_mesh(catalogue()[name]).extents)
    assert 0.02 <= extent <= 0.4


def test_unknown_object_suggests_close_names() -> None:
    with pytest.raises(UnknownObjectError) as info:
        resolve_object("bwol")
    message = str(info.value)
    assert "did you mean" in message
    assert "bowl" in message
    assert "viewgrasp objects" in message
    assert not message.startswith(("'", '"'))  # not KeyError's quoting
    assert isinstance(info.value, ViewgraspError)


@pytest.mark.parametrize("scale", [0.0, -1.0, float("nan"), float("inf")])
def test_bad_scale_raises_config_error(scale: float) -> None:
    with pytest.raises(ConfigError, match="scale"):
        resolve_object("bowl", scale=scale)


def test_scale_multiplies_the_catalogue_scale() -> None:
    assert resolve_object("duck", scale=2.0).scale == pytest.approx(2 * catalogue()["duck"].scale)


def test_mesh_file_path_resolves_and_loads_in_metres(box_file: Path) -> None:
    spec = resolve_object(str(box_file))
    assert spec.source == "file"
    np.testing.assert_allclose(np.sort(load_mesh(spec).extents), np.sort(BOX_EXTENTS), atol=1e-6)


def test_a_loaded_mesh_is_a_new_copy_and_a_rewritten_file_is_read_again(tmp_path: Path) -> None:
    path = tmp_path / "part.stl"
    trimesh.creation.box(extents=(0.05, 0.03, 0.02)).export(path)
    spec = resolve_object(str(path))
    first = load_mesh(spec)
    first.apply_translation((1.0, 0.0, 0.0))  # the caller's copy, not the cached one
    again = load_mesh(spec)
    assert again is not first and abs(float(again.vertices[:, 0].mean())) < 1e-9
    trimesh.creation.box(extents=(0.08, 0.03, 0.02)).export(path)  # same name, new content
    np.testing.assert_allclose(np.sort(load_mesh(spec).extents), [0.02, 0.03, 0.08], atol=1e-9)


def test_missing_mesh_file_raises_mesh_error(tmp_path: Path) -> None:
    with pytest.raises(MeshError, match="does not exist"):
        resolve_object(str(tmp_path / "missing.obj"))


def test_existing_file_of_another_kind_raises_mesh_error(tmp_path: Path) -> None:
    path = tmp_path / "notes.txt"
    path.write_text("not a mesh")
    with pytest.raises(MeshError, match=r"\.obj"):
        resolve_object(str(path))


@pytest.mark.parametrize("content", ["", "hello world\nthis is not a mesh\n"])
def test_empty_or_garbage_obj_raises_mesh_error(tmp_path: Path, content: str) -> None:
    path = tmp_path / "broken.obj"
    path.write_text(content)
    with pytest.raises(MeshError, match=r"broken\.obj"):
        load_mesh(resolve_object(str(path)))


def test_mesh_in_millimetres_asks_for_scale(tmp_path: Path) -> None:
    path = tmp_path / "mm_box.stl"
    trimesh.creation.box(extents=(100.0, 100.0, 100.0)).export(path)
    with pytest.raises(MeshError, match=r"--scale 0\.001"):
        load_mesh(resolve_object(str(path)))
    mesh = load_mesh(resolve_object(str(path), scale=0.001))
    np.testing.assert_allclose(mesh.extents, [0.1, 0.1, 0.1], atol=1e-9)
    # 12 units across is no object in millimetres (1.2 cm), one in centimetres (12 cm).
    cm = tmp_path / "cm_box.stl"
    trimesh.creation.box(extents=(5.0, 8.0, 12.0)).export(cm)
    with pytest.raises(MeshError, match=r"in centimetres \(12 cm across so\): pass --scale 0\.01"):
        load_mesh(resolve_object(str(cm)))
    scene = tmp_path / "scene.stl"  # 5 m in millimetres, 50 m in centimetres: neither
    trimesh.creation.box(extents=(5000.0, 100.0, 100.0)).export(scene)
    with pytest.raises(MeshError, match=r"no unit .* makes it an object of 2 cm to 1 m"):
        load_mesh(resolve_object(str(scene)))
    with pytest.raises(MeshError, match=r"2\.34 m with --scale 20.*in metres as it is"):
        load_mesh(resolve_object("mug", scale=20.0))


@pytest.mark.parametrize("pose", range(10))
def test_placed_box_stands_on_the_table_at_the_object_place(box_file: Path, pose: int) -> None:
    placed = place_object(resolve_object(str(box_file)), pose)
    lo, hi = placed.mesh_world.bounds
    assert lo[2] == pytest.approx(0.0, abs=1e-12)
    np.testing.assert_allclose((lo[:2] + hi[:2]) / 2, OBJECT_XY_WORLD, atol=1e-12)
    np.testing.assert_allclose(placed.center_world[:2], OBJECT_XY_WORLD, atol=1e-12)
    # The world extents are the box extents permuted by the spawn rotation.
    R = placed.T_world_obj[:3, :3]
    np.testing.assert_allclose(hi - lo, np.abs(R) @ np.array(BOX_EXTENTS), atol=1e-6)
    # T_world_obj maps the mesh frame onto the placed mesh.
    mesh_obj = load_mesh(placed.spec)
    np.testing.assert_allclose(
        transform_points(placed.T_world_obj, mesh_obj.vertices),
        placed.mesh_world.vertices,
        atol=1e-12,
    )
    q, spawn = np.array(placed.rest_quat_wxyz), np.array(SPAWN_QUATS_WXYZ[pose])
    assert min(np.linalg.norm(q - spawn), np.linalg.norm(q + spawn)) < 1e-9
    np.testing.assert_allclose(placed.rest_position_world, placed.T_world_obj[:3, 3])


def test_pose_4_stands_the_box_on_its_side(box_file: Path) -> None:
    # 90 deg about x maps y -> z: the 4 cm side stands up, the 2 cm side lies along y.
    placed = place_object(resolve_object(str(box_file)), 4)
    np.testing.assert_allclose(placed.mesh_world.extents, [0.10, 0.02, 0.04], atol=1e-6)


def test_bad_pose_index_raises_before_loading(box_file: Path) -> None:
    with pytest.raises(ConfigError, match="0-9"):
        place_object(resolve_object(str(box_file)), 10)
