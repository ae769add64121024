"""benchmarks/compare_runs.py: which differences between two benchmark folders count."""

from __future__ import annotations

import copy
import json
import sys
from pathlib import Path
from typing import Any

import pytest

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "benchmarks"))
import compare_runs


def _episode() -> dict[str, Any]:
    pose = [[1.0, 0.0, 0.0, 0.1], [0.0, 1.0, 0.0, 0.0], [0.0, 0.0, 1.0, 0.9], [0, 0, 0, 1.0]]
    view = {
        "view": 1,
        "T_world_cam": pose,
        "fused_points": 2335,
        "timings_ms": {"render": 12.0},
        "motion": {"execution_s": 1.5, "ik_ms": 3.0, "planning_ms": 9.0},
    }
    return {
        "object": "003_cracker_box",
        "pose_index": 4,
        "planner": "fixed",
        "seed": 0,
        "views": 1,
        "stop_reason": "grasp_found",
        "view_records": [view],
        "motion": {"execution_s": 1.5, "ik_s": 0.003, "planning_s": 0.009},
        "grasp_verified": True,
        "wall_time_s": 2.0,
        "versions": {"source": "abc"},
    }


def _folder(root: Path, name: str, doc: dict[str, Any]) -> Path:
    (root / name / "episodes").mkdir(parents=True)
    (root / name / "episodes" / "e.json").write_text(json.dumps(doc))
    return root / name


def _run(tmp_path: Path, change, every_field: bool) -> int:  # type: ignore[no-untyped-def]
    after = copy.deepcopy(_episode())
    change(after)
    before_dir = _folder(tmp_path, "before", _episode())
    after_dir = _folder(tmp_path, "after", after)
    flags = ["--every-field"] if every_field else []
    return compare_runs.main([str(before_dir), str(after_dir), *flags])


def _timings(doc: dict[str, Any]) -> None:
    doc["wall_time_s"] = 9.0
    doc["versions"]["source"] = "def"
    doc["motion"]["ik_s"] = 0.5
    doc["view_records"][0]["timings_ms"]["render"] = 30.0
    doc["view_records"][0]["motion"]["planning_ms"] = 99.0


def _points(doc: dict[str, Any]) -> None:
    doc["view_records"][0]["fused_points"] += 1


def _simulated_time(doc: dict[str, Any]) -> None:
    doc["motion"]["execution_s"] = 1.6  # simulated, not wall-clock: compared


def _verified(doc: dict[str, Any]) -> None:
    doc["grasp_verified"] = False


def _camera(doc: dict[str, Any]) -> None:
    doc["view_records"][0]["T_world_cam"][0][3] += 1e-12


@pytest.mark.parametrize(
    ("change", "default_differs", "every_field_differs"),
    [
        (_timings, False, False),
        (_points, False, True),
        (_simulated_time, False, True),
        (_verified, False, True),
        (_camera, True, True),
    ],
    ids=["timings", "fused_points", "execution_s", "verified", "camera_bit"],
)
def test_what_each_mode_counts_as_a_difference(
    tmp_path: Path,
    change,
    default_differs: bool,
    every_field_differs: bool,  # type: ignore[no-untyped-def]
) -> None:
    assert _run(tmp_path / "a", change, every_field=False) == int(default_differs)
    assert _run(tmp_path / "b", change, every_field=True) == int(every_field_differs)


def test_common_compares_only_the_episodes_both_folders_hold(tmp_path: Path) -> None:
    before_dir = _folder(tmp_path, "before", _episode())
    other = {**_episode(), "object": "025_mug"}
    after_dir = _folder(tmp_path, "after", _episode())
    (after_dir / "episodes" / "f.json").write_text(json.dumps(other))
    assert compare_runs.main([str(before_dir), str(after_dir)]) == 1  # the mug: only in after
    assert compare_runs.main([str(before_dir), str(after_dir), "--common"]) == 0
    changed = copy.deepcopy(_episode())
    _camera(changed)
    (after_dir / "episodes" / "e.json").write_text(json.dumps(changed))
    assert compare_runs.main([str(before_dir), str(after_dir), "--common"]) == 1
