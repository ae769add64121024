"""The arm's side of a benchmark, from ``DIR/episodes.csv`` only: ``plots/motion.png`` and ``.svg``.

Three panels, one colour per planner:

- reaching the planned views: per object, episodes whose every move reached its planned view,
  episodes that needed a fallback view (rolled camera, nearby view, smaller sphere) and
  episodes that ended FAILED(unreachable);
- the cost of motion: execution time at the Panda's limits against views, one dot per episode;
- self-occlusion: the largest share of the object the arm hid in any view of an episode.

Written only for folders run with the arm (the ``fallback_moves`` column filled).
"""

from __future__ import annotations

import csv
import os
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from matplotlib.figure import Figure
from matplotlib.patches import Patch

from .._errors import ViewgraspError
from .style import planner_colors, save_figure

_SHADES = {"exact": 1.0, "fallback": 0.55, "unreachable": 0.2}


@dataclass(frozen=True)
class MotionRow:
    """The motion columns of one ``episodes.csv`` row of an arm run (see ``MOTION_COLUMNS``)."""

    object: str
    planner: str
    views: int
    stop_reason: str
    fallback_moves: int
    execution_s: float
    max_hidden_fraction: float


def read_motion_rows(path: str | os.PathLike[str]) -> list[MotionRow]:
    """The rows of ``episodes.csv`` that carry the arm's columns (others are skipped)."""
    try:
        with open(path, newline="") as fh:
            raw = list(csv.DictReader(fh))
    except OSError as exc:
        raise ViewgraspError(f"cannot read '{path}': {exc.strerror}") from None
    rows = []
    for line, r in enumerate(raw, start=2):
        if r.get("status") != "ok" or not (r.get("fallback_moves") or "").strip():
            continue
        try:
            rows.append(
                MotionRow(
                    object=Path(r["object"]).stem,
                    planner=r["planner"],
                    views=int(r["views"]),
                    stop_reason=r["stop_reason"],
                    fallback_moves=int(float(r["fallback_moves"])),
                    execution_s=float(r["execution_s"] or 0.0),
                    max_hidden_fraction=float(r["max_hidden_fraction"] or 0.0),
                )
            )
        except (KeyError, ValueError) as exc:
            raise ViewgraspError(f"{path}, line {line}: bad motion column ({exc})") from None
    return rows


def _outcome(row: MotionRow) -> str:
    if row.stop_reason == "unreachable":
        return "unreachable"
    return "fallback" if row.fallback_moves > 0 else "exact"


def motion_figure(rows: Sequence[MotionRow]) -> Figure:
    """The three panels of the module docstring."""
    fig = Figure(figsize=(15, 4.6), layout="constrained")
    ax_reach, ax_cost, ax_hide = fig.subplots(1, 3, width_ratios=(1.5, 1, 1))
    planners = list(dict.fromkeys(r.planner for r in rows))
    objects = list(dict.fromkeys(r.object for r in rows))
    colors = planner_colors(planners)
    width = 0.8 / max(len(planners), 1)
    for i, planner in enumerate(planners):
        x = np.arange(len(objects)) - 0.4 + width * (i + 0.5)
        bottom = np.zeros(len(objects))
        for outcome, alpha in _SHADES.items():
            counts = np.array(
                [
                    sum(
                        1
                        for r in rows
                        if (r.planner, r.object) == (planner, o) and _outcome(r) == outcome
                    )
                    for o in objects
                ]
            )
            ax_reach.bar(x, counts, width * 0.95, bottom=bottom, color=colors[planner], alpha=alpha)
            bottom += counts
        mine = [r for r in rows if r.planner == planner]
        ax_cost.scatter(
            [r.views + (i - 0.5 * (len(planners) - 1)) * 0.12 for r in mine],
            [r.execution_s for r in mine],
            s=18,
            color=colors[planner],
            alpha=0.7,
            label=planner,
        )
        hidden = [r.max_hidden_fraction * 100 for r in mine]
        occluded = sum(1 for h in hidden if h > 0)
        ax_hide.hist(
            hidden,
            bins=np.linspace(0, 100, 21),
            histtype="step",
            linewidth=1.8,
            color=colors[planner],
            label=f"{planner}: {occluded} of {len(mine)} episodes occluded",
        )
    ax_reach.set_xticks(np.arange(len(objects)), objects, rotation=20)
    ax_reach.set_ylabel("episodes")
    ax_reach.set_title("Reaching the planned views")
    handles = [Patch(color=colors[p], label=p) for p in planners]
    handles += [
        Patch(color="0.3", alpha=a, label={"exact": "every view as planned",
                                            "fallback": "a fallback view",
                                            "unreachable": "FAILED(unreachable)"}[k])
        for k, a in _SHADES.items()
    ]  # fmt: skip
    tallest = max((sum(1 for r in rows if (r.planner, r.object) == (p, o)) for p in planners
                   for o in objects), default=1)  # fmt: skip
    ax_reach.set_ylim(0, tallest * 1.4)
    ax_reach.legend(handles=handles, fontsize=8, loc="upper center", ncols=3)
    ax_cost.set_xlabel("views in the episode")
    ax_cost.set_ylabel("execution time at the Panda's limits [s]")
    ax_cost.set_title("Cost of motion (GOHOME included)")
    ax_cost.legend(fontsize=8)
    ax_hide.set_xlabel("largest share of the object the arm hid in a view [%]")
    ax_hide.set_ylabel("episodes")
    ax_hide.set_title("Self-occlusion")
    ax_hide.legend(fontsize=8, loc="upper center")
    return fig


def plot_motion(bench_dir: str | os.PathLike[str]) -> list[Path]:
    """``bench_dir/plots/motion.png`` and ``.svg`` from ``bench_dir/episodes.csv``; nothing (an
    empty list) for a folder run without the arm."""
    folder = Path(bench_dir)
    rows = read_motion_rows(folder / "episodes.csv")
    if not rows:
        return []
    return save_figure(motion_figure(rows), folder / "plots" / "motion")
