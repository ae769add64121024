"""Benchmark plots from a small synthetic episodes.csv: files, panels, failures, empty tables."""

from __future__ import annotations

import csv
import struct
from pathlib import Path

import numpy as np
import pytest

from viewgrasp import ViewgraspError
from viewgrasp.bench.results import EPISODE_COLUMNS
from viewgrasp.viz.plot_all import plot_all
from viewgrasp.viz.plots import (
    PLOT_NAMES,
    cumulative_success_figure,
    heatmap_figure,
    plot_cumulative_success,
    plot_heatmap,
    plot_views_per_pose,
    read_episodes_csv,
    views_per_pose_figure,
)

MAX_VIEWS = 6


def _rows() -> list[dict[str, object]]:
    """2 objects x 3 poses x 3 planners x 2 seeds; planner 'never' finds nothing, one error."""
    rows: list[dict[str, object]] = []
    for obj in ("024_bowl", "025_mug"):
        for pose in (0, 3, 7):
            for planner in ("pca", "fixed", "never"):
                for seed in (0, 1):
                    views = 1 + (pose + seed + len(obj)) % 4
                    success = planner != "never" and not (planner == "fixed" and pose == 7)
                    if planner == "pca" and pose == 3 and seed == 1:
                        success = False  # one of two seeds: a partial cell
                    status = "ok"
                    if planner == "never" and obj == "025_mug" and pose == 0:
                        status = "error"  # every seed raised: an "E" cell
                    rows.append(
                        {
                            "object": obj,
                            "pose": pose,
                            "planner": planner,
                            "seed": seed,
                            "status": status,
                            "success": success if status == "ok" else "",
                            "views": (views if success else MAX_VIEWS) if status == "ok" else "",
                            "stop_reason": "grasp_found" if success else "view_limit",
                            "grasp_verified": (seed == 0) if success else "",
                            "grasp_lifted": "",
                            "wall_time_s": 0.5,
                            "ms_per_view": "" if status == "error" else 21.5,
                        }
                    )
    return rows


def _write(
    path: Path, rows: list[dict[str, object]], columns: tuple[str, ...] = EPISODE_COLUMNS
) -> Path:
    with open(path, "w", newline="") as fh:
        writer = csv.DictWriter(fh, fieldnames=list(columns), extrasaction="ignore")
        writer.writeheader()
        writer.writerows(rows)
    return path


@pytest.fixture
def bench(tmp_path: Path) -> Path:
    _write(tmp_path / "episodes.csv", _rows())
    return tmp_path


def _png_size(path: Path) -> tuple[int, int]:
    head = path.read_bytes()[:24]
    assert head[:8] == b"\x89PNG\r\n\x1a\n"
    return struct.unpack(">II", head[16:24])


def _panels(fig) -> list:  # type: ignore[no-untyped-def]
    """Axes that draw data (not switched off, not colour bars)."""
    return [ax for ax in fig.axes if ax.axison and ax.get_label() != "<colorbar>"]


def test_read_episodes_csv_parses_types(bench: Path) -> None:
    rows = read_episodes_csv(bench / "episodes.csv")
    assert len(rows) == 2 * 3 * 3 * 2
    first = rows[0]
    assert (first.object, first.pose, first.planner, first.seed) == ("024_bowl", 0, "pca", 0)
    assert first.success is True and first.found and isinstance(first.views, int)
    assert first.grasp_verified is True and first.grasp_lifted is None
    errors = [r for r in rows if r.status == "error"]
    assert len(errors) == 2 and all(not r.found and r.views == 0 for r in errors)
    assert all(r.ms_per_view is None for r in errors)


def test_read_episodes_csv_rejects_bad_tables(tmp_path: Path) -> None:
    short = _write(tmp_path / "a.csv", _rows(), columns=EPISODE_COLUMNS[:-2])
    with pytest.raises(ViewgraspError, match=r"missing column.*wall_time_s, ms_per_view"):
        read_episodes_csv(short)
    bad = _rows()
    bad[4]["views"] = "three"
    with pytest.raises(ViewgraspError, match="line 6, column views"):
        read_episodes_csv(_write(tmp_path / "b.csv", bad))
    with pytest.raises(ViewgraspError, match="cannot read"):
        read_episodes_csv(tmp_path / "missing.csv")


def test_views_per_pose_has_a_panel_per_object_and_marks_failures(bench: Path) -> None:
    fig = views_per_pose_figure(read_episodes_csv(bench / "episodes.csv"), max_views=MAX_VIEWS)
    panels = _panels(fig)
    assert [ax.get_title(loc="left").split()[0] for ax in panels] == ["024_bowl", "025_mug"]
    mug = panels[1]
    hatched = [p for p in mug.patches if p.get_hatch()]
    # 'never' fails at all 3 poses, 'fixed' at pose 7: hatched bars at the view limit
    assert len(hatched) == 4
    assert all(p.get_height() == pytest.approx(MAX_VIEWS) for p in hatched)
    marks = sorted(t.get_text() for t in mug.texts)
    assert marks.count("F") == 3 and marks.count("E") == 1 and "1/2" in marks


def test_heatmap_has_a_panel_per_planner(bench: Path) -> None:
    rows = read_episodes_csv(bench / "episodes.csv")
    fig = heatmap_figure(rows)
    panels = _panels(fig)
    assert [ax.get_title().split()[0] for ax in panels] == ["pca", "fixed", "never"]
    never = panels[2]
    assert sorted(t.get_text() for t in never.texts) == ["E", "F", "F", "F", "F", "F"]
    image = never.get_images()[0].get_array()
    assert np.ma.getmaskarray(image).all() or np.all(np.isnan(image.filled(np.nan)))


def test_cumulative_success_curves(bench: Path) -> None:
    rows = read_episodes_csv(bench / "episodes.csv")
    fig = cumulative_success_figure(rows, max_views=MAX_VIEWS)
    (ax,) = _panels(fig)
    steps = {ln.get_label().split(":")[0]: ln for ln in ax.lines if ln.get_linestyle() == "-"}
    assert set(steps) == {"pca", "fixed", "never"}
    never = steps["never"].get_ydata()
    assert np.all(np.asarray(never) == 0.0)
    pca = [r for r in rows if r.planner == "pca"]
    expected = [100.0 * sum(r.found and r.views <= k for r in pca) / len(pca) for k in range(7)]
    assert np.allclose(steps["pca"].get_ydata(), expected)
    # The lift was not run (grasp_lifted empty): no holding curves, and the title says so.
    assert not [ln for ln in ax.lines if ln.get_linestyle() == ":"]
    assert "verified on the true mesh, not all lifted, so holds are unknown" in ax.get_title()
    unchecked = [dict(r, grasp_verified="") for r in _rows()]
    (ax,) = _panels(cumulative_success_figure(read_episodes_csv_rows(unchecked)))
    assert "not all checked on the true object (run with --verify)" in ax.get_title()


def test_plot_all_writes_png_and_svg(bench: Path) -> None:
    paths = plot_all(bench)
    assert [p.name for p in paths] == [f"{n}.{ext}" for n in PLOT_NAMES for ext in ("png", "svg")]
    for p in paths:
        assert p.parent == bench / "plots" and p.stat().st_size > 10_000
        if p.suffix == ".png":
            width, height = _png_size(p)
            assert width > 600 and height > 300
        else:
            assert "<svg" in p.read_text()[:2000]


def test_the_same_table_gives_the_same_bytes(bench: Path) -> None:
    """Committed figures come out the same from a fresh clone: no date, no random ids."""
    first = {p.name: p.read_bytes() for p in plot_all(bench)}
    second = {p.name: p.read_bytes() for p in plot_all(bench)}
    assert first == second


def test_single_plot_functions_write_to_their_stem(bench: Path) -> None:
    csv_path = bench / "episodes.csv"
    for plot in (plot_views_per_pose, plot_cumulative_success, plot_heatmap):
        png, svg = plot(csv_path, bench / "out" / f"fig.{plot.__name__}")
        assert png.name == f"fig.{plot.__name__}.png" and svg.suffix == ".svg"
        assert png.stat().st_size > 10_000 and svg.stat().st_size > 10_000


def test_empty_table_still_makes_every_plot(tmp_path: Path) -> None:
    _write(tmp_path / "episodes.csv", [])
    paths = plot_all(tmp_path)
    assert len(paths) == 6 and all(p.stat().st_size > 1_000 for p in paths)
    assert "no episodes" in (tmp_path / "plots" / "heatmap_views.svg").read_text()


def test_one_planner_that_never_succeeds(tmp_path: Path) -> None:
    rows = [r for r in _rows() if r["planner"] == "never" and r["status"] == "ok"]
    _write(tmp_path / "episodes.csv", rows)
    paths = plot_all(tmp_path)
    assert len(paths) == 6
    fig = views_per_pose_figure(read_episodes_csv(tmp_path / "episodes.csv"))
    assert all(p.get_hatch() for ax in _panels(fig) for p in ax.patches)


def test_plot_all_takes_the_view_limit_from_benchmark_json(bench: Path) -> None:
    (bench / "benchmark.json").write_text('{"schema": 1, "settings": {"max_views": 9}}')
    plot_all(bench)
    svg = (bench / "plots" / "views_per_pose.svg").read_text()
    assert "9-view limit" in svg and "6-view limit" not in svg


def test_every_planner_of_planners_all_has_its_own_colour() -> None:
    from viewgrasp.planners.registry import PLANNERS
    from viewgrasp.viz.style import FAILED_GREY, planner_colors

    colors = planner_colors(list(PLANNERS))
    assert len(PLANNERS) >= 10
    assert len(set(colors.values())) == len(PLANNERS) and FAILED_GREY not in colors.values()


def _checked_rows() -> list[dict[str, object]]:
    """The table of ``_rows`` with both truth checks of every grasp found, as ``--verify``
    writes it: on the bowl 'pca' holds at every pose and seed; on the mug its seed-1 grasps fail
    the lift (pose 0: one of two seeds holds; pose 7: no seed, a wrong stop); 'fixed' gives up
    at pose 7 after 3 views."""
    rows = _rows()
    for r in rows:
        if r["planner"] == "fixed" and r["pose"] == 7:
            r["views"] = 3
            r["stop_reason"] = "planner_gave_up"
        if r["success"] is True:
            r["grasp_verified"] = True
            fails = r["object"] == "025_mug" and r["planner"] == "pca"
            fails = fails and (r["seed"] == 1 or r["pose"] == 7)
            r["grasp_lifted"] = not fails
    return rows


@pytest.fixture
def checked(tmp_path: Path) -> list:  # type: ignore[type-arg]
    return read_episodes_csv(_write(tmp_path / "episodes.csv", _checked_rows()))


def test_checked_tables_count_holding_grasps_in_every_plot(checked: list) -> None:  # type: ignore[type-arg]
    from viewgrasp.viz.plots import with_truth

    assert with_truth(checked) and not with_truth(read_episodes_csv_rows(_rows()))
    mug = [r for r in checked if r.object == "025_mug"]
    pca_mug = [r for r in mug if r.planner == "pca"]
    # The mug's 'pca' cells: pose 0 one seed of two holds, pose 3 one found of two (seed 1
    # lost), pose 7 both found and both fail: a wrong stop.
    fig = views_per_pose_figure(checked, max_views=MAX_VIEWS)
    panel = _panels(fig)[1]
    held = sum(r.holds for r in mug)
    assert panel.get_title(loc="left") == (
        f"025_mug  ({held}/{len(mug)} episodes hold, {sum(r.found for r in mug)} found)"
    )
    wrong = [p for p in panel.patches if p.get_hatch() == "xxx"]
    stop_views = [r.views for r in pca_mug if r.pose == 7]
    assert [p.get_height() for p in wrong] == [pytest.approx(np.mean(stop_views))]
    gave_up = [p for p in panel.patches if p.get_hatch() == "///"]
    # 'fixed' at pose 7 is drawn at the 3 views it took, 'never' at the view limit it reached
    assert sorted(p.get_height() for p in gave_up) == [3, MAX_VIEWS, MAX_VIEWS, MAX_VIEWS]
    marks = [t.get_text() for t in panel.texts]
    assert marks.count("W") == 1 and "1/2" in marks
    # Titles wrap to the figure's width: read them as one line.
    title = " ".join(fig.get_suptitle().split())
    assert "holds: found, verified on the true mesh and lifted" in title

    (ax,) = _panels(cumulative_success_figure(checked, max_views=MAX_VIEWS))
    solid = {ln.get_label().split(":")[0]: ln for ln in ax.lines if ln.get_linestyle() == "-"}
    dotted = {ln.get_label().split(":")[0]: ln for ln in ax.lines if ln.get_linestyle() == ":"}
    assert set(solid) == set(dotted) == {"pca", "fixed", "never"}
    pca = [r for r in checked if r.planner == "pca"]
    for curves, counted in ((solid, "holds"), (dotted, "found")):
        expected = [
            100.0 * sum(getattr(r, counted) and r.views <= k for r in pca) / len(pca)
            for k in range(MAX_VIEWS + 1)
        ]
        assert np.allclose(curves["pca"].get_ydata(), expected)
    assert sum(r.holds for r in pca) < sum(r.found for r in pca)
    assert ax.get_title().startswith("Holding grasp by view k")

    pca_panel = _panels(heatmap_figure(checked, max_views=MAX_VIEWS))[0]
    assert " ".join(pca_panel.get_title().split()) == (
        f"pca ({sum(r.holds for r in pca)}/{len(pca)} hold, {sum(r.found for r in pca)} found)"
    )
    assert [t.get_text() for t in pca_panel.texts].count("W") == 1


def read_episodes_csv_rows(rows: list[dict[str, object]]) -> list:  # type: ignore[type-arg]
    """``read_episodes_csv`` of a table written to a temporary file."""
    import tempfile

    with tempfile.TemporaryDirectory() as folder:
        return read_episodes_csv(_write(Path(folder) / "episodes.csv", rows))


def test_mesh_files_are_named_by_their_stem_as_in_the_summary(tmp_path: Path) -> None:
    rows = [dict(r, object=f"/data/scans/{r['object']}.stl") for r in _rows()]
    table = read_episodes_csv(_write(tmp_path / "episodes.csv", rows))
    titles = [ax.get_title(loc="left").split()[0] for ax in _panels(views_per_pose_figure(table))]
    assert titles == ["024_bowl", "025_mug"]
    first = _panels(heatmap_figure(table))[0]
    assert [t.get_text() for t in first.get_yticklabels()] == ["024_bowl", "025_mug"]


def test_a_grasp_is_green_when_it_held_red_when_a_check_failed_grey_when_unknown() -> None:
    from viewgrasp.viz.style import grasp_rgb

    green, red, grey = (0.1, 0.8, 0.2), (0.9, 0.2, 0.2), (0.6, 0.6, 0.6)
    for (verified, lifted), colour in {
        (True, True): green, (True, False): red, (False, True): red, (False, False): red,
        (False, None): red, (True, None): grey, (None, None): grey,
    }.items():  # fmt: skip
        assert grasp_rgb(verified, lifted) == colour, (verified, lifted)


def test_titles_wrap_to_the_figure_between_whole_words() -> None:
    from viewgrasp.viz.plots import _fit

    wide = "Views to a holding grasp per spawn pose (seed 0; holds: found, verified and lifted)"
    assert _fit(wide, 20.0, 11) == wide  # fits: as it was
    narrow = _fit("antipodal2-tips6-smooth10 (3/6 hold, 3 found)", 0.72, 10)
    assert narrow.split("\n")[0] == "antipodal2-tips6-smooth10"  # a name is not cut
    assert " ".join(narrow.split()) == "antipodal2-tips6-smooth10 (3/6 hold, 3 found)"
    assert _fit("a\nb", 1.0, 10) == "a\nb"  # its own lines kept
