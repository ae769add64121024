"""Every figure of a benchmark folder, from its files: ``plot_all(folder)``.
"""

from __future__ import annotations

import json
import os
from pathlib import Path

from .plots import (
    PLOT_NAMES,
    cumulative_success_figure,
    heatmap_figure,
    read_episodes_csv,
    views_per_pose_figure,
)
from .style import save_figure


def _settings_max_views(path: Path) -> int | None:
    """``settings.max_views`` of a benchmark's ``benchmark.json``, or None when absent."""
    try:
        value = json.loads(path.read_text()).get("settings", {}).get("max_views")
    except (OSError, ValueError, AttributeError):
        return None
    return value if isinstance(value, int) and not isinstance(value, bool) and value >= 1 else None


def plot_all(bench_dir: str | os.PathLike[str], *, max_views: int | None = None) -> list[Path]:
    """All three plots of ``bench_dir/episodes.csv`` into ``bench_dir/plots/`` (PNG and SVG).

    Args:
        bench_dir: a benchmark folder.
        max_views: the view limit (default: ``settings.max_views`` of ``bench_dir/benchmark.json``
            when that file has it, else the most views in the table).

    Returns:
        the six files written, in the order of ``PLOT_NAMES`` (PNG before SVG), then
        ``motion.png`` and ``.svg`` when the folder was run with the arm (``motion_plots``).
    """
    folder = Path(bench_dir)
    rows = read_episodes_csv(folder / "episodes.csv")
    if max_views is None:
        max_views = _settings_max_views(folder / "benchmark.json")
    builders = (views_per_pose_figure, cumulative_success_figure, heatmap_figure)
    paths: list[Path] = []
    for name, build in zip(PLOT_NAMES, builders, strict=True):
        paths += save_figure(build(rows, max_views=max_views), folder / "plots" / name)
    from .motion_plots import plot_motion

    return paths + plot_motion(folder)

