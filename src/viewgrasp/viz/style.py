"""Colours and file output shared by every benchmark figure.
"""

from __future__ import annotations

import os
from collections.abc import Iterable, Sequence
from pathlib import Path

import matplotlib
from matplotlib.figure import Figure

from .._errors import ViewgraspError

#: Matplotlib's tab10 without its grey (``FAILED_GREY`` marks failures), then indigo, olive,
#: ochre and brick from tab20b: thirteen planners apart, as many as ``--planners all`` has.
_PALETTE = (
    "#1f77b4", "#ff7f0e", "#2ca02c", "#d62728", "#9467bd", "#8c564b", "#e377c2", "#17becf",
    "#bcbd22", "#393b79", "#637939", "#8c6d31", "#843c39",
)  # fmt: skip


FAILED_GREY = "#c8c8c8"
#: A cell where grasps were found and none held (a wrong stop), apart from one where none was found.
WRONG_STOP_ROSE = "#efc3bd"


def grasp_rgb(verified: bool | None, lifted: bool | None) -> tuple[float, float, float]:
    """A grasp's colour in the MCAP and Rerun exports, the episode page and its PNG: green
    when it held on the true object (verified and lifted), red when a check failed, grey when
    its holding is unknown (not checked, or verified and not lifted: ``--no-lift``)."""
    return {"held": (0.1, 0.8, 0.2), "failed": (0.9, 0.2, 0.2)}.get(
        grasp_verdict(verified, lifted), (0.6, 0.6, 0.6)
    )


def grasp_verdict(verified: bool | None, lifted: bool | None) -> str:
    """``"held"`` (verified and lifted), ``"failed"`` (a check failed) or ``"unchecked"``."""
    if verified is None or (verified and lifted is None):
        return "unchecked"
    return "held" if verified and lifted else "failed"


def unique_in_order(values: Iterable[str]) -> list[str]:
    return list(dict.fromkeys(values))


def planner_colors(planners: Sequence[str]) -> dict[str, str]:
    """One colour per planner, in order, shared by every benchmark plot."""
    return {p: _PALETTE[i % len(_PALETTE)] for i, p in enumerate(planners)}


def ink_on(rgb: Sequence[float]) -> str:
    """Black or white, whichever reads on a cell of colour ``rgb`` (its luma above 0.5)."""
    return "black" if 0.299 * rgb[0] + 0.587 * rgb[1] + 0.114 * rgb[2] > 0.5 else "white"


def empty_figure(what: str) -> Figure:
    fig = Figure(figsize=(6.0, 3.0), layout="constrained")
    ax = fig.add_subplot()
    ax.set_axis_off()
    ax.set_title(what)
    ax.text(0.5, 0.5, "no episodes in the table", ha="center", va="center", fontsize=12)
    return fig


def save_figure(fig: Figure, out_stem: str | os.PathLike[str]) -> list[Path]:
    """Write ``<out_stem>.png`` (150 dpi) and ``<out_stem>.svg``; returns both paths."""
    stem = Path(out_stem)
    try:
        stem.parent.mkdir(parents=True, exist_ok=True)
        paths = [stem.with_name(stem.name + ".png"), stem.with_name(stem.name + ".svg")]
        fig.savefig(paths[0], dpi=150)
        # The same figure, the same bytes: no creation date, clip ids from a fixed salt (by
        # default an SVG carries the time it was written and random ids).
        with matplotlib.rc_context({"svg.hashsalt": "viewgrasp"}):
            fig.savefig(paths[1], metadata={"Date": None})
    except OSError as exc:
        raise ViewgraspError(f"cannot write the plot '{stem}': {exc.strerror}") from None
    return paths

