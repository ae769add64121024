"""truth/grasp_search.py: the search on the true mesh finds a holding grasp where one exists,
none where the hand cannot close on anything, and screens poses as the collision test does."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import trimesh

from viewgrasp._errors import ConfigError
from viewgrasp.grasp.base import Grasp
from viewgrasp.grasp.gripper import GripperSpec, gripper_collides
from viewgrasp.truth.feasibility import settled_object
from viewgrasp.truth.geometric import TrueObject, check_grasp
from viewgrasp.truth.grasp_search import (
    GraspSearchConfig,
    antipodal_pairs,
    candidate_poses,
    clear_of,
    search_holding_grasp,
)
from viewgrasp.truth.verify import default_geometric_config


def _settled(tmp_path: Path, extents: tuple[float, float, float]):  # type: ignore[no-untyped-def]
    path = tmp_path / f"box_{'x'.join(map(str, extents))}.stl"
    trimesh.creation.box(extents).export(path)
    _, placed, status = settled_object(str(path), 0, 0)
    assert placed is not None, status
    return placed


def test_the_issue_box_has_a_holding_grasp_across_one_of_its_narrow_sides(tmp_path: Path) -> None:
    placed = _settled(tmp_path, (0.05, 0.03, 0.12))
    result = search_holding_grasp(placed, seed=0)
    assert result.holds and result.verified >= 1 and result.grasp is not None
    grasp = Grasp.from_dict(result.grasp)
    # Across the 3 cm or the 5 cm side (the 12 cm one is wider than the hand).
    assert min(abs(grasp.width_m - 0.03), abs(grasp.width_m - 0.05)) < 1e-3
    truth = TrueObject(placed.mesh_world, seed=0)
    assert check_grasp(grasp, truth, config=default_geometric_config()).ok


def test_a_cube_wider_than_the_hand_gives_no_pair_and_no_grasp(tmp_path: Path) -> None:
    placed = _settled(tmp_path, (0.12, 0.12, 0.12))
    result = search_holding_grasp(placed, seed=0)
    assert not result.holds and result.grasp is None
    assert result.pairs == 0 and result.checked == 0 and result.lifted == 0


def test_pairs_close_along_a_normal_and_meet_the_far_face_inside_the_cone(tmp_path: Path) -> None:
    placed = _settled(tmp_path, (0.05, 0.03, 0.12))
    truth = TrueObject(placed.mesh_world, seed=0)
    cfg = GraspSearchConfig()
    a, b, n_a, n_b, angle_b = antipodal_pairs(truth, cfg, default_geometric_config())
    assert len(a) > 10
    y = (b - a) / np.linalg.norm(b - a, axis=1)[:, None]
    # The closing line is the first contact's inward normal; a box's far face is parallel.
    assert np.allclose(np.einsum("ij,ij->i", n_a, y), -1.0, atol=1e-6)
    assert np.all(angle_b < 1e-2) and np.allclose(np.einsum("ij,ij->i", n_b, y), 1.0, atol=1e-6)
    width = np.linalg.norm(b - a, axis=1)
    assert np.all(np.isclose(width, 0.03, atol=1e-4) | np.isclose(width, 0.05, atol=1e-4))


def test_candidate_poses_turn_about_the_closing_line_from_straight_down() -> None:
    cfg = GraspSearchConfig(num_approaches=8, hand_back_m=(0.0, 0.006))
    a, b = np.array([0.3, -0.02, 0.05]), np.array([0.3, 0.02, 0.05])
    poses, width, opening = candidate_poses(a, b, cfg)
    assert poses.shape == (16, 4, 4) and width == pytest.approx(0.04)
    assert opening == pytest.approx(0.06)
    for T in poses:
        R = T[:3, :3]
        assert np.allclose(R.T @ R, np.eye(3), atol=1e-12) and np.linalg.det(R) > 0
        assert np.allclose(R[:, 1], [0.0, 1.0, 0.0])
    assert np.allclose(poses[0, :3, 2], [0.0, 0.0, -1.0])  # the first approach is from above
    assert np.allclose(poses[0, :3, 3], (a + b) / 2)
    # The second hold-back puts the hand 6 mm back along the same approaches.
    assert np.allclose(poses[8:, :3, 3] - poses[:8, :3, 3], -0.006 * poses[:8, :3, 2])


def test_the_screen_agrees_with_the_gripper_collision_test() -> None:
    rng = np.random.default_rng(3)
    points = rng.uniform([0.27, -0.03, 0.0], [0.33, 0.03, 0.06], size=(500, 3))
    a, b = np.array([0.3, -0.035, 0.05]), np.array([0.3, 0.035, 0.05])
    cfg = GraspSearchConfig(num_approaches=12, hand_back_m=(0.0, 0.006, -0.008))
    poses, _, opening = candidate_poses(a, b, cfg)
    grip = GripperSpec.panda()
    clear = clear_of(poses, opening, grip, points, 0.0)
    expected = [
        gripper_collides(T, opening_m=opening, gripper=grip, points_world=points) is None
        for T in poses
    ]
    assert clear.tolist() == expected and 0 < sum(expected) < len(expected)


@pytest.mark.parametrize(
    ("field", "value", "says"),
    [
        ("num_points", 0, "num_points"),
        ("max_lifted", 1.5, "max_lifted"),
        ("hand_back_m", (0.05,), "within 2 cm"),
        ("hand_back_m", (), "one or more"),
        ("cell_m", -1.0, "cell_m"),
    ],
)
def test_bad_search_settings_say_what_is_valid(field: str, value: object, says: str) -> None:
    with pytest.raises(ConfigError, match=says):
        GraspSearchConfig(**{field: value})  # type: ignore[arg-type]


def test_the_script_counts_the_union_and_writes_it_as_a_feasibility_file(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    import sys

    sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "benchmarks"))
    import grasp_search
    from viewgrasp.bench.results import read_feasibility

    mesh = {("a", 0): True, ("a", 1): False, ("b", 0): False, ("b", 1): False}
    bound = tmp_path / "bound.csv"
    bound.write_text(
        "object,pose,seed,feasible\na,0,0,False\na,1,0,True\nb,0,0,False\nb,1,0,False\n"
    )
    rows = tmp_path / "rows.csv"
    rows.write_text(
        "object,pose,planner,detector,verified,lifted\n"
        "a,0,fixed,d,True,True\na,1,fixed,d,False,\nb,0,fixed,d,True,True\nb,1,fixed,d,,\n"
    )
    union, table = tmp_path / "union.csv", tmp_path / "by_object.md"
    by_bound = {(o, p): ok for (o, p, _), ok in read_feasibility(bound).items()}
    grasp_search._compare(mesh, by_bound, str(rows), str(table), str(union), 0, "best")
    out = capsys.readouterr().out
    assert "the mesh search 1, the detector's bound 1, both 0" in out
    # b pose 0 has a witness only: 3 of the 4 poses show a holding grasp.
    assert "the bound or a witness: 3/4 (75.0 %)" in out
    assert "d (fixed): holds 2/4, 2/3 (67 %)" in out
    assert read_feasibility(union) == {
        ("a", 0, 0): True, ("a", 1, 0): True, ("b", 0, 0): False, ("b", 1, 0): False
    }  # fmt: skip
    assert "| a | 2 | 1 | 1 | 1 | 2 |" in table.read_text()
    assert "| all | 4 | 1 | 1 | 2 | 3 |" in table.read_text()
    assert union.read_text().splitlines()[1] == "a,0,0,True,True,False,best"  # the line carried


def test_the_script_refuses_a_search_or_a_bound_judged_with_another_seat_line(
    tmp_path: Path,
) -> None:
    # --reuse and --bound read CSVs judged with the referee's seat line only; one made before
    # the line was recorded was judged with the centres' line (the rule until late 2026-12-24).
    import subprocess
    import sys

    script = Path(__file__).resolve().parents[1] / "benchmarks" / "grasp_search.py"
    search = tmp_path / "search.csv"
    search.write_text("object,pose,seed,holds\n030_fork,0,0,True\n")
    command = [sys.executable, str(script), "--objects", "030_fork", "--poses", "0", "--reuse"]
    old = subprocess.run([*command, "--out", str(search)], capture_output=True, text=True)
    assert old.returncode == 2
    assert "judged with the seat line 'centres', not 'best'" in old.stderr
    search.write_text("object,pose,seed,holds,seat_line\n030_fork,0,0,True,best\n")
    bound = tmp_path / "bound.csv"
    bound.write_text("object,pose,seed,feasible\n030_fork,0,0,False\n")
    command += ["--out", str(search), "--bound", str(bound)]
    refused = subprocess.run(command, capture_output=True, text=True)
    assert refused.returncode == 2 and f"{bound} was judged with the seat line 'centres'" in (
        refused.stderr
    )
    bound.write_text("object,pose,seed,feasible,seat_line\n030_fork,0,0,False,best\n")
    taken = subprocess.run(command, capture_output=True, text=True)
    assert taken.returncode == 0, taken.stderr
    assert "poses with a holding grasp on the mesh: 1/1" in taken.stdout


def test_a_mesh_whose_winding_does_not_say_outward_still_gives_its_pairs() -> None:
    box = trimesh.creation.box((0.05, 0.03, 0.12))
    box.apply_translation([0.3, 0.0, 0.06])
    faces = np.array(box.faces)
    faces[0] = faces[0][::-1]  # one triangle wound the other way: no consistent outside
    truth = TrueObject(trimesh.Trimesh(box.vertices, faces, process=False), seed=0)
    assert not truth.normals_oriented
    cfg = GraspSearchConfig(num_points=500)
    a, b, n_a, n_b, angle_b = antipodal_pairs(truth, cfg, default_geometric_config())
    assert len(a) > 10
    y = (b - a) / np.linalg.norm(b - a, axis=1)[:, None]
    # Both signs of each normal were tried; the kept pairs close into the material and each
    # far normal is turned to point out along the closing line.
    assert np.allclose(np.einsum("ij,ij->i", n_a, y), -1.0, atol=1e-6)
    assert np.all(np.einsum("ij,ij->i", n_b, y) > 0.99) and np.all(angle_b < 1.0)
    width = np.linalg.norm(b - a, axis=1)
    assert np.all(np.isclose(width, 0.03, atol=1e-4) | np.isclose(width, 0.05, atol=1e-4))


def test_a_tube_gives_pairs_across_one_wall_and_across_both() -> None:
    tube = trimesh.creation.annulus(r_min=0.02, r_max=0.025, height=0.08)
    tube.apply_translation([0.3, 0.0, 0.04])
    truth = TrueObject(tube, seed=0)
    a, b, *_ = antipodal_pairs(truth, GraspSearchConfig(), default_geometric_config())
    width = np.linalg.norm(b - a, axis=1)
    assert np.any(np.abs(width - 0.005) < 1e-3)  # across one wall, from the outside
    # Across the whole tube (the inner wall left, the far wall entered and left): its diameter.
    assert np.any(np.abs(width - 0.05) < 1e-3)
    assert np.all(width <= 0.078 + 1e-9)
