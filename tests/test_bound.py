"""bench/bound.py and viz/planner_plots.py: planners against the oracle's bound, from files."""

from __future__ import annotations

from pathlib import Path
from types import SimpleNamespace
from typing import Any

import numpy as np
import pytest

from viewgrasp.bench.bound import against_bound, bound_views, format_against_bound, read_oracle
from viewgrasp.bench.results import BenchmarkError


def row(obj: str, pose: int, planner: str, views: int, held: bool, **kw: Any) -> dict[str, Any]:
    return {
        "object": obj, "pose": pose, "seed": 0, "planner": planner, "status": "ok",
        "success": True, "views": views, "grasp_verified": held, "grasp_lifted": held,
        "stop_reason": "grasp_found", **kw,
    }  # fmt: skip


def test_read_oracle_and_its_errors(tmp_path: Path) -> None:
    path = tmp_path / "oracle.csv"
    path.write_text("object,pose,seed,views,reason\nmug,0,0,2,held\nmug,1,0,,none_held\n")
    assert read_oracle(path) == {("mug", 0, 0): 2, ("mug", 1, 0): None}
    path.write_text("object,pose,seed\nmug,0,0\n")
    with pytest.raises(BenchmarkError, match="missing column"):
        read_oracle(path)
    path.write_text("object,pose,seed,views\nmug,zero,0,2\n")
    with pytest.raises(BenchmarkError, match="line 2"):
        read_oracle(path)
    with pytest.raises(BenchmarkError, match="cannot read"):
        read_oracle(tmp_path / "nope.csv")


def test_a_planner_that_held_in_fewer_views_is_a_witness() -> None:
    oracle = {("mug", 0, 0): 3, ("mug", 1, 0): None, ("mug", 2, 0): 2}
    rows = [
        row("mug", 0, "a", 2, True),  # fewer views than the oracle's 3: the bound is 2
        row("mug", 1, "a", 4, True),  # the oracle found none: the witness gives 4
        row("mug", 2, "a", 1, False),  # did not hold: no witness
        row("box", 0, "a", 5, True),  # not searched: the witness alone
    ]
    assert bound_views(oracle, rows) == {
        ("mug", 0, 0): 2, ("mug", 1, 0): 4, ("mug", 2, 0): 2, ("box", 0, 0): 5,
    }  # fmt: skip


def test_against_bound_counts_and_views_over_it() -> None:
    rows = [
        row("mug", 0, "a", 3, True), row("mug", 1, "a", 2, False),
        row("mug", 0, "b", 2, True), row("mug", 1, "b", 4, True),
    ]  # fmt: skip
    bound = bound_views({("mug", 0, 0): 2, ("mug", 1, 0): None}, rows)
    planners = [SimpleNamespace(planner="a"), SimpleNamespace(planner="b")]
    summary = SimpleNamespace(planners=planners, rows=rows)
    a, b, oracle = against_bound(summary, bound, {"a": 1.5})  # type: ignore[arg-type]
    assert (a.holds, a.episodes, a.mean_views_to_hold) == (1, 2, 3.0)
    assert (a.mean_over_bound, a.at_bound) == (1.0, 0)
    assert (b.holds, b.mean_views_to_hold, b.mean_over_bound, b.at_bound) == (2, 3.0, 0.0, 2)
    assert a.decision_ms_median == 1.5 and b.decision_ms_median is None
    assert oracle.is_bound
    assert (oracle.holds, oracle.episodes, oracle.mean_views_to_hold) == (2, 2, 3.0)
    text = format_against_bound([a, b, oracle])
    assert "*oracle (bound)*" in text and "| a | 2 | 1/2 (50%) | 3.00 | +1.00 | 0 | 1.5 |" in text


def _episode_rows(dicts: list[dict[str, Any]]) -> list[Any]:
    from viewgrasp.viz.plots import EpisodeRow

    fields = ("object", "pose", "planner", "seed", "status", "success", "views", "stop_reason")
    return [
        EpisodeRow(**{f: d[f] for f in fields}, grasp_verified=d["grasp_verified"],
                   grasp_lifted=d["grasp_lifted"])
        for d in dicts
    ]  # fmt: skip


def test_the_bound_curve_is_never_below_a_planner() -> None:
    from viewgrasp.viz.planner_plots import (
        BOUND_LABEL,
        holds_by_view_figure,
        holds_per_object_figure,
    )

    rng = np.random.default_rng(0)
    dicts = [
        row(f"obj{o}", p, planner, int(rng.integers(1, 11)), bool(rng.random() < 0.5))
        for o in range(4) for p in range(5) for planner in ("fixed", "random")
    ]  # fmt: skip
    rows = _episode_rows(dicts)
    bound = bound_views({}, dicts)
    fig = holds_by_view_figure(rows, bound)
    ax = fig.axes[0]
    curves = {line.get_label(): np.asarray(line.get_ydata()) for line in ax.get_lines()}
    ours = [v for k, v in curves.items() if k.startswith(BOUND_LABEL)]
    assert len(ours) == 1
    for label, values in curves.items():
        assert np.all(ours[0] >= values - 1e-9), label
    assert len(holds_per_object_figure(rows, bound).axes) == 1


def test_the_holds_matrix_prints_each_cells_count() -> None:
    from viewgrasp.viz.planner_plots import holds_matrix_figure

    held = {("a", 0): (True, True), ("a", 1): (True, False), ("b", 0): (False, False)}
    dicts = [
        row(obj, pose, planner, 3, ok)
        for (obj, pose), oks in held.items()
        for planner, ok in zip(("fixed", "random"), oks, strict=True)
    ]
    rows = _episode_rows(dicts)
    bound = bound_views({}, dicts)  # the planners' episodes as the only witnesses
    ax = holds_matrix_figure(rows, bound).axes[0]
    cells = {
        (round(t.get_position()[1]), round(t.get_position()[0])): t.get_text() for t in ax.texts
    }
    # Rows a, b; columns fixed, random, bound: a held twice with fixed, once with random, and
    # the bound holds wherever a planner did.
    assert cells == {
        (0, 0): "2/2", (0, 1): "1/2", (0, 2): "2/2",
        (1, 0): "0/1", (1, 1): "0/1", (1, 2): "0/1",
    }  # fmt: skip
    assert [t.get_text() for t in ax.get_xticklabels()] == ["fixed", "random", "bound"]
    assert len(holds_matrix_figure([], bound).axes) == 1
