"""viz/motion_plots.py: the arm's panel figure, from episodes.csv only."""

from __future__ import annotations

import csv
from pathlib import Path

import numpy as np
import pytest
from matplotlib.backends.backend_agg import FigureCanvasAgg

from viewgrasp import ViewgraspError
from viewgrasp.bench.results import EPISODE_COLUMNS, MOTION_COLUMNS
from viewgrasp.viz.motion_plots import motion_figure, plot_motion, read_motion_rows
from viewgrasp.viz.plot_all import plot_all

COLUMNS = (*EPISODE_COLUMNS, *MOTION_COLUMNS)


def _rows(arm: bool = True) -> list[dict[str, object]]:
    rows: list[dict[str, object]] = []
    for planner in ("pca", "fixed"):
        for obj in ("024_bowl", "032_knife"):
            for pose in range(4):
                reason = "unreachable" if (obj, pose) == ("032_knife", 3) else "grasp_found"
                row: dict[str, object] = {
                    "object": obj, "pose": pose, "planner": planner, "seed": 0, "status": "ok",
                    "success": int(reason == "grasp_found"), "views": pose + 1,
                    "stop_reason": reason, "grasp_verified": "", "grasp_lifted": "",
                    "wall_time_s": 1.0, "ms_per_view": 40.0,
                }  # fmt: skip
                if arm:
                    row.update(
                        unreachable_moves=int(reason == "unreachable"),
                        fallback_moves=pose % 2,
                        execution_s=0.8 + pose,
                        max_hidden_fraction=0.25 * pose,
                        joint_path_rad=2.0, camera_path_m=0.5, camera_path_deg=30.0,
                        planning_s=0.1, occluded_views=int(pose > 0),
                    )  # fmt: skip
                rows.append(row)
    return rows


def _write(folder: Path, rows: list[dict[str, object]]) -> Path:
    with open(folder / "episodes.csv", "w", newline="") as fh:
        writer = csv.DictWriter(fh, fieldnames=list(COLUMNS), restval="")
        writer.writeheader()
        writer.writerows(rows)
    return folder


def test_rows_are_read_and_drawn_as_three_panels(tmp_path: Path) -> None:
    rows = read_motion_rows(_write(tmp_path, _rows()) / "episodes.csv")
    assert len(rows) == 16
    knife3 = [r for r in rows if r.object == "032_knife" and r.views == 4]
    assert all(r.stop_reason == "unreachable" for r in knife3)
    fig = motion_figure(rows)
    axes = fig.get_axes()
    assert [a.get_title() for a in axes] == [
        "Reaching the planned views", "Cost of motion (GOHOME included)", "Self-occlusion"
    ]  # fmt: skip
    # Bars: 2 planners x 3 outcomes x 2 objects; their heights add up to the episodes.
    bars = axes[0].patches
    assert len(bars) == 12 and sum(b.get_height() for b in bars) == 16
    # One dot per episode in the cost panel.
    assert sum(len(c.get_offsets()) for c in axes[1].collections) == 16
    labels = [t.get_text() for t in axes[2].get_legend().get_texts()]
    assert "pca: 6 of 8 episodes occluded" in labels  # hidden > 0 for poses 1-3 of 2 objects


def test_plot_all_adds_the_motion_plot_only_for_arm_runs(tmp_path: Path) -> None:
    arm, free = tmp_path / "arm", tmp_path / "free"
    arm.mkdir()
    free.mkdir()
    paths = plot_all(_write(arm, _rows()))
    assert [p.name for p in paths[-2:]] == ["motion.png", "motion.svg"]
    canvas = FigureCanvasAgg(motion_figure(read_motion_rows(arm / "episodes.csv")))
    canvas.draw()
    pixels = np.asarray(canvas.buffer_rgba())
    assert pixels.std() > 10  # not blank
    assert plot_motion(_write(free, _rows(arm=False))) == []
    assert len(plot_all(free)) == 6


def test_a_bad_motion_value_names_the_line(tmp_path: Path) -> None:
    rows = _rows()
    rows[2]["execution_s"] = "fast"
    with pytest.raises(ViewgraspError, match="line 4: bad motion column"):
        read_motion_rows(_write(tmp_path, rows) / "episodes.csv")
