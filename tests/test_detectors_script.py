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
    rows = detectors._episode(
        ("030_fork", 0, "fixed", 0, "panda", (DEFAULT_DETECTOR, "antipodal2-tips6-smooth10"))
    )
    default, without = rows
    assert (default["detector"], without["detector"]) == (
        DEFAULT_DETECTOR,
        "antipodal2-tips6-smooth10",
    )
    assert (without["views"], without["last_resort"]) == (None, False)
    assert (default["views"], default["last_resort"]) == (5, True)
    episode = run_episode(object="030_fork", pose=0, planner="fixed", seed=0)
    assert episode.stop_reason == "grasp_found" and episode.views == default["views"]
    assert episode.grasp is not None
    assert episode.grasp["width_m"] == default["width_m"]
    assert "last resort" in episode.stop_detail
