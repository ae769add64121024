"""truth/feasibility.py: the bound says yes where a holding grasp exists and no where none can."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import numpy as np
import trimesh

from viewgrasp.truth.feasibility import FeasibilityConfig, check_feasible, view_poses

FEW_VIEWS = FeasibilityConfig(elevations_deg=(35.0, 70.0), azimuths=4, max_grasps_checked=3)


def _box(tmp_path: Path, extents: tuple[float, float, float]) -> str:
    path = tmp_path / f"box_{'x'.join(map(str, extents))}.stl"
    trimesh.creation.box(extents).export(path)
    return str(path)


def test_a_graspable_box_is_feasible_and_a_cube_wider_than_the_hand_is_not(tmp_path: Path) -> None:
    small = check_feasible(_box(tmp_path, (0.05, 0.05, 0.10)), 0, config=FEW_VIEWS)
    assert small.feasible and small.holding >= 1 and small.views == 9
    assert small.reasons[-1] == "ok/lifted"
    # 12 cm on every side: no two faces are within the Panda's 8 cm opening.
    wide = check_feasible(_box(tmp_path, (0.12, 0.12, 0.12)), 0, config=FEW_VIEWS)
    assert not wide.feasible and wide.holding == 0
    assert all(r != "ok/lifted" for r in wide.reasons)


def test_the_complete_observation_covers_the_upper_sphere() -> None:
    centre = np.array([0.3, 0.0, 0.05])
    poses = view_poses(centre, FeasibilityConfig())
    assert len(poses) == 1 + 3 * 8
    for T in poses:
        eye = T[:3, 3]
        # The top view is nudged 1 mm sideways (the look-at is defined there too).
        assert abs(np.linalg.norm(eye - centre) - 0.5) < 2e-6 and eye[2] >= 0.05
        # Each camera looks at the centre.
        assert np.linalg.norm(np.cross(T[:3, 2], centre - eye)) < 1e-9


def test_the_bound_script_reuses_only_a_bound_of_the_same_seat_line(tmp_path: Path) -> None:
    # --reuse reads the CSV and leaves it as it is; a bound of another seat line (or of the
    # rule before the CSV recorded it, the centres' line) is refused, saying which.
    script = Path(__file__).resolve().parents[1] / "benchmarks" / "feasibility.py"
    header = "object,pose,seed,feasible,views,fused_points,checked,holding,settle_status"
    header += ",wall_time_s"
    old = tmp_path / "old.csv"
    rows = ("030_fork,0,0,True,25,900,20,1,ok,3.0", "030_fork,1,0,False,25,900,20,0,ok,3.0")
    old.write_text("\n".join((header, *rows)) + "\n")
    new = tmp_path / "new.csv"
    new.write_text(f"{header},seat_line\n030_fork,0,0,True,25,900,20,1,ok,3.0,best\n")

    def reuse(out: Path, line: str) -> subprocess.CompletedProcess[str]:
        command = [sys.executable, str(script), "--objects", "030_fork", "--poses", "0"]
        command += ["--reuse", "--out", str(out), "--seat-line", line]
        return subprocess.run(command, capture_output=True, text=True, timeout=120)

    before = old.read_text()
    refused = reuse(old, "best")
    assert refused.returncode == 2
    assert "judged with the seat line 'centres', not 'best'" in refused.stderr
    taken = reuse(old, "centres")
    assert taken.returncode == 0, taken.stderr
    assert "feasible poses: 1/1" in taken.stdout
    assert old.read_text() == before  # both rows kept, though one pose was asked
    assert reuse(new, "best").returncode == 0
    assert "'best', not 'centres'" in reuse(new, "centres").stderr
