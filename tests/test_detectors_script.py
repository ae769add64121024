"""benchmarks/detectors.py: every detector on the same views, with the last resort asked where
the explorer asks it."""

from __future__ import annotations

import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "benchmarks"))
import detectors
from viewgrasp import run_episode
from viewgrasp.grasp.registry import DEFAULT_DETECTOR


def test_the_last_resort_is_asked_after_the_paths_last_view_as_in_an_episode() -> None:
    # The fork lying flat at pose 0: no pair of the cloud in the fixed path's five views, so
    # the default's grasp is its flat last resort at the last view; the detector without it
    # finds none. The row is what a benchmark episode with the default gives.
    # With every grasp of the stop's list judged (``--every-grasp``), the first one's verdict
    # is the row's.
    names = (DEFAULT_DETECTOR, "antipodal2-tips6-smooth10")
    rows = detectors._episode(("030_fork", 0, "fixed", 0, "panda", names, True))
    default, without = rows
    assert (default["detector"], without["detector"]) == (
        DEFAULT_DETECTOR,
        "antipodal2-tips6-smooth10",
    )
    assert (without["views"], without["last_resort"]) == (None, False)
    assert (default["views"], default["last_resort"]) == (5, True)
    assert "list_holds" not in without
    # The fork's last resort lists five flat pairs, each of which holds (runs/stop_lists.csv).
    assert (default["list_size"], default["list_holds"]) == (5, [True] * 5)
    # Without --every-grasp, the row is the same but for the list.
    alone = detectors._episode(("030_fork", 0, "fixed", 0, "panda", names[:1], False))[0]
    assert "list_holds" not in alone
    same = ("views", "verified", "lifted", "verified_reason", "lifted_reason", "width_m")
    assert [alone[k] for k in same] == [default[k] for k in same]
    episode = run_episode(object="030_fork", pose=0, planner="fixed", seed=0)
    assert episode.stop_reason == "grasp_found" and episode.views == default["views"]
    assert episode.grasp is not None
    assert episode.grasp["width_m"] == default["width_m"]
    assert "last resort" in episode.stop_detail


def test_the_stop_lists_table_counts_the_lists_that_hold_anywhere() -> None:
    def row(det: str, holds: list[bool] | None) -> dict[str, object]:
        extra = {} if holds is None else {"list_size": len(holds), "list_holds": holds}
        return {"detector": det, "planner": "fixed", **extra}

    lists = ([True, False], [False, False, True], [False], None)
    table = detectors.stop_lists([*(row("d", h) for h in lists), row("e", None)])
    # Three judged stops: one first holds, two hold somewhere, one only further down its list.
    assert table.splitlines()[2] == "| d | 3 | 1 | 2 | 1 | 1:1 2:1 3:1 |"
    assert len(table.splitlines()) == 3  # e has no judged list
