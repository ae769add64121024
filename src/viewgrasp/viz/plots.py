"""Benchmark plots, made from the files only (``DIR/episodes.csv``), PNG and SVG.

The headline is the grasp that **holds** (found, verified on the true mesh and lifted) whenever
the table has the truth of every grasp found (``--verify``); a table without it shows grasps
found, and the titles say which.

- ``plot_views_per_pose``: the report's Fig. 12, views to a holding grasp for each spawn pose,
  one bar per planner, one panel per object. An object/pose where a planner stopped only on
  grasps that fail on the true object is a cross-hatched bar at the views of the stop marked
  "W" (a wrong stop); where it found none, a hatched bar at the views it took marked "F" ("E",
  at the view limit, when every episode of it raised).
- ``plot_cumulative_success``: share of episodes with a holding grasp by view k, one curve per
  planner (dotted: a grasp found, holding or not).
- ``plot_heatmap``: views to a holding grasp per object x pose, one panel per planner, wrong
  stops ("W") and failures marked.

Several seeds of one object/pose/planner are averaged: bars and cells show the mean views over
the seeds that held (found), and "k/n" when only k of the n seeds did. Figures are built with
``matplotlib.figure.Figure`` (no pyplot, no global backend change), so the ``*_figure`` builders can
be used and inspected on their own.
"""

from __future__ import annotations

import csv
import math
import os
import textwrap
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import numpy.typing as npt
from matplotlib import colormaps
from matplotlib.colors import to_rgb
from matplotlib.figure import Figure
from matplotlib.patches import Patch, Rectangle

from .._errors import ViewgraspError
from ..bench.results import EPISODE_COLUMNS, object_labels
from .style import (
    FAILED_GREY,
    WRONG_STOP_ROSE,
    empty_figure,
    ink_on,
    planner_colors,
    save_figure,
    unique_in_order,
)

PLOT_NAMES = ("views_per_pose", "cumulative_success", "heatmap_views")


@dataclass(frozen=True)
class EpisodeRow:
    """One row of ``episodes.csv``.

    Attributes:
        object, pose, planner, seed: the episode's key.
        status: ``ok`` or ``error`` (the episode raised).
        success: a grasp was found.
        views: depth images taken (up to and including the one that gave the grasp).
        stop_reason: why the episode ended.
        grasp_verified, grasp_lifted: grasp truth, None when not checked.
        wall_time_s: wall time of the episode [s], None when empty.
        ms_per_view: compute time per view [ms], None when empty.
    """

    object: str
    pose: int
    planner: str
    seed: int
    status: str
    success: bool
    views: int
    stop_reason: str
    grasp_verified: bool | None = None
    grasp_lifted: bool | None = None
    wall_time_s: float | None = None
    ms_per_view: float | None = None

    @property
    def found(self) -> bool:
        """The episode ran and found a grasp."""
        return self.status == "ok" and self.success

    @property
    def holds(self) -> bool:
        """A grasp was found, verified on the true mesh and lifted."""
        return self.found and self.grasp_verified is True and self.grasp_lifted is True

    @property
    def checked(self) -> bool:
        """Nothing was found, or the grasp found has both truth checks filled."""
        return not self.found or (self.grasp_verified is not None and self.grasp_lifted is not None)


def with_truth(rows: Sequence[EpisodeRow]) -> bool:
    """Whether the plots can count holding grasps: a grasp was found and every one found has
    both truth checks (a ``--verify`` run that lifted)."""
    return any(r.found for r in rows) and all(r.checked for r in rows)


def _parse_bool(text: str, *, where: str, optional: bool) -> bool | None:
    value = text.strip().lower()
    if value in ("true", "1", "yes"):
        return True
    if value in ("false", "0", "no"):
        return False
    if optional and value in ("", "none", "nan"):
        return None
    valid = "True, False" + (" or empty" if optional else "")
    raise ViewgraspError(f"{where}: expected {valid}, got {text!r}")


def _parse_int(text: str, *, where: str, blank: int | None = None) -> int:
    value = text.strip()
    if value == "" and blank is not None:
        return blank
    try:
        number = float(value)
    except ValueError:
        raise ViewgraspError(f"{where}: expected a whole number, got {text!r}") from None
    if not number.is_integer():
        raise ViewgraspError(f"{where}: expected a whole number, got {text!r}")
    return int(number)


def _parse_float(text: str, *, where: str) -> float | None:
    value = text.strip()
    if value == "":
        return None
    try:
        return float(value)
    except ValueError:
        raise ViewgraspError(f"{where}: expected a number or empty, got {text!r}") from None


def read_episodes_csv(path: str | os.PathLike[str]) -> list[EpisodeRow]:
    """The rows of a benchmark's ``episodes.csv`` (columns ``EPISODE_COLUMNS``; extra ones ignored).

    Raises:
        ViewgraspError: the file is missing or unreadable, lacks a column, or holds a value
            that does not parse (the message names the line and column).
    """
    try:
        with open(path, newline="") as fh:
            reader = csv.DictReader(fh)
            missing = [c for c in EPISODE_COLUMNS if c not in (reader.fieldnames or ())]
            if missing:
                raise ViewgraspError(
                    f"'{path}' is not an episodes table: missing column(s) {', '.join(missing)};"
                    f" expected {','.join(EPISODE_COLUMNS)}"
                )
            raw = list(reader)
    except OSError as exc:
        raise ViewgraspError(f"cannot read '{path}': {exc.strerror}") from None
    rows = []
    for line, r in enumerate(raw, start=2):

        def at(col: str, line: int = line) -> str:
            return f"{path}, line {line}, column {col}"

        status = r["status"].strip()
        if status not in ("ok", "error"):
            raise ViewgraspError(f"{at('status')}: expected ok or error, got {r['status']!r}")
        views_blank = 0 if status == "error" else None
        rows.append(
            EpisodeRow(
                object=r["object"].strip(),
                pose=_parse_int(r["pose"], where=at("pose")),
                planner=r["planner"].strip(),
                seed=_parse_int(r["seed"], where=at("seed")),
                status=status,
                success=bool(
                    _parse_bool(r["success"], where=at("success"), optional=status == "error")
                ),
                views=_parse_int(r["views"], where=at("views"), blank=views_blank),
                stop_reason=r["stop_reason"].strip(),
                grasp_verified=_parse_bool(
                    r["grasp_verified"], where=at("grasp_verified"), optional=True
                ),
                grasp_lifted=_parse_bool(
                    r["grasp_lifted"], where=at("grasp_lifted"), optional=True
                ),
                wall_time_s=_parse_float(r["wall_time_s"], where=at("wall_time_s")),
                ms_per_view=_parse_float(r["ms_per_view"], where=at("ms_per_view")),
            )
        )
    return rows


@dataclass(frozen=True)
class _Cell:
    """The episodes (seeds) of one object/pose/planner."""

    n: int
    n_found: int
    n_held: int  # found and held (counts found when the table has no truth)
    n_error: int
    mean_views: float  # among the episodes that held; nan when none did
    min_views: float
    max_views: float
    stop_views: float  # mean views of the found ones (wrong stops when none held); nan if none
    taken_views: float  # mean views of those that ran but found nothing; nan when none

    @property
    def kind(self) -> str:
        """``"held"``, ``"W"`` (found, none held), ``"F"`` (none found) or ``"E"`` (all raised)."""
        if self.n_held:
            return "held"
        if self.n_found:
            return "W"
        return "E" if self.n_error == self.n else "F"


def _cell(rows: Sequence[EpisodeRow], truth: bool) -> _Cell:
    def mean(values: list[int]) -> float:
        return float(np.mean(values)) if values else math.nan

    held = [r.views for r in rows if (r.holds if truth else r.found)]
    found = [r.views for r in rows if r.found]
    taken = [r.views for r in rows if r.status == "ok" and not r.found]
    n_error = sum(r.status == "error" for r in rows)
    low, high = (min(held), max(held)) if held else (math.nan, math.nan)
    return _Cell(
        len(rows), len(found), len(held), n_error, mean(held), low, high, mean(found), mean(taken)
    )


def _counts(rows: Sequence[EpisodeRow], truth: bool, episodes: str = "") -> str:
    """A panel's counts: ``h/n hold, f found`` (``h/n episodes hold, ...`` with ``episodes``),
    or ``f/n found`` without the truth."""
    found = sum(r.found for r in rows)
    if truth:
        return f"{sum(r.holds for r in rows)}/{len(rows)}{episodes} hold, {found} found"
    return f"{found}/{len(rows)}{episodes} found" + (" a grasp" if episodes else "")


def _what(truth: bool) -> str:
    return "a holding grasp" if truth else "a grasp"


def _truth_note(rows: Sequence[EpisodeRow]) -> str:
    """What the plots count, for their titles."""
    found = [r for r in rows if r.found]
    if with_truth(rows):
        return "holds: found, verified on the true mesh and lifted"
    if not found:
        return "no grasp found"
    if all(r.grasp_verified is not None for r in found):
        return "grasps found: verified on the true mesh, not all lifted, so holds are unknown"
    return "grasps found, not all checked on the true object (run with --verify)"


def _view_limit(rows: Sequence[EpisodeRow], max_views: int | None) -> int:
    if max_views is not None:
        if max_views < 1:
            raise ViewgraspError(f"max_views must be >= 1, got {max_views}")
        return max_views
    return max([r.views for r in rows] + [1])


def _seeds_note(rows: Sequence[EpisodeRow]) -> str:
    seeds = sorted({r.seed for r in rows})
    if len(seeds) <= 1:
        return f"seed {seeds[0]}" if seeds else "no seeds"
    return f"mean over {len(seeds)} seeds"


def _seeds_count(rows: Sequence[EpisodeRow]) -> str:
    n = len({r.seed for r in rows})
    return f"{n} seed" + ("s" if n != 1 else "")


def views_per_pose_figure(rows: Sequence[EpisodeRow], *, max_views: int | None = None) -> Figure:
    """The report's Fig. 12: one panel per object, bars per pose and planner (see the module
    doc for what a bar and its mark mean).

    Args:
        rows: episodes (``read_episodes_csv``).
        max_views: the view limit, the height of an "E" bar (default: the most views in
            ``rows``).
    """
    if not rows:
        return empty_figure("Views to a grasp per spawn pose")
    truth = with_truth(rows)
    limit = _view_limit(rows, max_views)
    objects = unique_in_order(r.object for r in rows)
    planners = unique_in_order(r.planner for r in rows)
    poses = sorted({r.pose for r in rows})
    colors = planner_colors(planners)
    labels = object_labels(objects)  # a mesh file by its stem, as the summary names it
    ncols = min(3, math.ceil(len(objects) / 6))
    nrows = math.ceil(len(objects) / ncols)
    width = max(7.0, 0.55 * len(poses) * max(1, len(planners)) * 0.75 + 1.5) * ncols
    fig = Figure(figsize=(min(width, 24.0), 0.6 + 1.9 * nrows), layout="constrained")
    axes = fig.subplots(nrows, ncols, sharex=True, sharey=True, squeeze=False).ravel()
    bar_w = 0.8 / len(planners)
    by_key: dict[tuple[str, int, str], list[EpisodeRow]] = {}
    for r in rows:
        by_key.setdefault((r.object, r.pose, r.planner), []).append(r)
    hatches = {"W": "xxx", "F": "///", "E": "///"}
    for ax, obj in zip(axes, objects, strict=False):
        for j, planner in enumerate(planners):
            color = colors[planner]
            for i, pose in enumerate(poses):
                group = by_key.get((obj, pose, planner))
                if not group:
                    continue
                x = i - 0.4 + bar_w * (j + 0.5)
                c = _cell(group, truth)
                if c.kind != "held":
                    height = {"W": c.stop_views, "F": c.taken_views, "E": float(limit)}[c.kind]
                    ax.bar(
                        x,
                        height,
                        bar_w,
                        color=(*to_rgb(color), 0.25),
                        edgecolor=color,
                        hatch=hatches[c.kind],
                        linewidth=0.8,
                    )
                    ax.text(
                        x,
                        height + 0.1,
                        c.kind,
                        ha="center",
                        va="bottom",
                        fontsize=7,
                        fontweight="bold",
                        color=color,
                    )
                    continue
                ax.bar(x, c.mean_views, bar_w, color=color, edgecolor="white", linewidth=0.4)
                if c.max_views > c.min_views:
                    ax.plot([x, x], [c.min_views, c.max_views], color="black", linewidth=0.8)
                if c.n_held < c.n:
                    ax.text(
                        x,
                        max(c.mean_views, c.max_views) + 0.1,
                        f"{c.n_held}/{c.n}",
                        ha="center",
                        va="bottom",
                        fontsize=6.5,
                    )
        counts = _counts([r for r in rows if r.object == obj], truth, " episodes")
        ax.set_title(f"{labels[obj]}  ({counts})", fontsize=9, loc="left")
        ax.set_ylim(0, limit * 1.25 + 0.5)
        ax.axhline(limit, color="0.6", linewidth=0.6, linestyle="--", zorder=0)
        ax.grid(axis="y", linewidth=0.3, alpha=0.6)
        ax.set_axisbelow(True)
        ax.set_xticks(range(len(poses)), [str(p) for p in poses])
    for ax in axes[len(objects) :]:
        ax.set_axis_off()
    for ax in axes[::ncols]:
        ax.set_ylabel("views")
    for ax in axes[-ncols:]:
        ax.set_xlabel("spawn pose (report's quaternion index)")
        ax.xaxis.set_tick_params(labelbottom=True)
    handles = [Patch(color=colors[p], label=p) for p in planners]
    if truth:
        handles.append(
            Patch(
                facecolor="white",
                edgecolor="0.3",
                hatch="xxx",
                label="W: the grasps found fail (bar: views at the stop)",
            )
        )
    handles.append(
        Patch(
            facecolor="white",
            edgecolor="0.3",
            hatch="///",
            label=f"F: none found (bar: views taken; E: raised, at the {limit}-view limit)",
        )
    )
    # In rows of at most four: the 10 planners of --planners all ran past the figure's edge.
    ncols = min(len(handles), 4 if len(planners) > 2 else 2)
    fig.legend(handles=handles, loc="outside lower center", ncols=ncols, fontsize=8)
    several = len({r.seed for r in rows}) > 1
    held = "held" if truth else "found a grasp"
    notes = f"\nwhiskers: min-max over seeds; k/n: seeds that {held}" if several else ""
    title = f"Views to {_what(truth)} per spawn pose ({_seeds_note(rows)}; {_truth_note(rows)})"
    fig.suptitle(_fit(title + notes, fig.get_figwidth(), 11), fontsize=11)
    return fig


def cumulative_success_figure(
    rows: Sequence[EpisodeRow], *, max_views: int | None = None
) -> Figure:
    """Share of episodes with a holding grasp by view k, one curve per planner, and (dotted) with
    a grasp found by view k, holding or not; a table without the truth of every grasp found
    (no ``--verify``) has the found curves only, solid. Error episodes count as not found."""
    if not rows:
        return empty_figure("Grasp found by view k")
    truth = with_truth(rows)
    limit = _view_limit(rows, max_views)
    planners = unique_in_order(r.planner for r in rows)
    colors = planner_colors(planners)
    many = len(planners) > 3  # then the legend goes beside the curves, the figure wider
    fig = Figure(figsize=(11.5 if many else 7.0, 4.5), layout="constrained")
    ax = fig.add_subplot()
    ks = np.arange(0, limit + 1)

    def curve(group: list[EpisodeRow], views: npt.NDArray[np.int_], **style: Any) -> None:
        share = np.array([100.0 * np.sum(views <= k) / len(group) for k in ks])
        ax.step(ks, share, where="post", **style)
        if style.get("linestyle", "-") == "-":
            ax.plot(ks[1:], share[1:], "o", color=style["color"], markersize=3)

    for planner in planners:
        group = [r for r in rows if r.planner == planner]
        found = np.array([r.views for r in group if r.found], dtype=int)
        held = np.array([r.views for r in group if r.holds], dtype=int)
        if truth:
            mean = f", mean {held.mean():.2f} views to hold" if len(held) else ""
            label = f"{planner}: {len(held)}/{len(group)} hold{mean}"
            curve(group, held, color=colors[planner], linewidth=2, label=label)
            curve(
                group,
                found,
                color=colors[planner],
                linestyle=":",
                linewidth=1.4,
                label=f"{planner}: a grasp found, holding or not ({len(found)})",
            )
        else:
            mean = f", mean {found.mean():.2f} views when found" if len(found) else ""
            label = f"{planner}: {len(found)}/{len(group)} found{mean}"
            curve(group, found, color=colors[planner], linewidth=2, label=label)
    ax.set_xlim(0, limit + 0.2)
    ax.set_ylim(0, 102)
    ax.set_xticks(ks)
    ax.set_xlabel("views taken, k")
    ax.set_ylabel(f"episodes with {_what(truth)} by view k (%)")
    ax.grid(linewidth=0.3, alpha=0.6)
    if many:  # beside the curves, not over them
        fig.legend(loc="outside right upper", fontsize=7)
    else:
        ax.legend(loc="upper left", fontsize=8)
    n_obj = len({r.object for r in rows})
    n_pose = len({r.pose for r in rows})
    head = "Holding grasp" if truth else "Grasp found"
    ax.set_title(
        f"{head} by view k ({len(rows)} episodes: {n_obj} objects x {n_pose} poses,"
        f" {_seeds_count(rows)})\n{_truth_note(rows)}",
        fontsize=10,
    )
    return fig


def heatmap_figure(rows: Sequence[EpisodeRow], *, max_views: int | None = None) -> Figure:
    """Views to a holding grasp per object (rows) x spawn pose (columns), one panel per planner.

    Cells: mean views among the seeds that held (colour and number, "k/n" below when only some
    did); grey with "W" when some found a grasp and none held, "F" when none found ("E": every
    episode raised); blank "-" when the table has no such episode. A table without the truth of
    every grasp found counts grasps found.
    """
    if not rows:
        return empty_figure("Views to a grasp, object x pose")
    truth = with_truth(rows)
    limit = _view_limit(rows, max_views)
    objects = unique_in_order(r.object for r in rows)
    planners = unique_in_order(r.planner for r in rows)
    poses = sorted({r.pose for r in rows})
    by_key: dict[tuple[str, int, str], list[EpisodeRow]] = {}
    for r in rows:
        by_key.setdefault((r.object, r.pose, r.planner), []).append(r)
    labels = object_labels(objects)  # a mesh file by its stem, as the summary names it
    label_w = 0.09 * max(len(labels[o]) for o in objects) + 0.3
    panel_w = 0.42 * len(poses) + 0.3
    fig = Figure(
        figsize=(label_w + panel_w * len(planners) + 1.2, 1.3 + 0.36 * len(objects)),
        layout="constrained",
    )
    axes = fig.subplots(1, len(planners), sharey=True, squeeze=False)[0]
    cmap = colormaps["viridis"]
    image = None
    for ax, planner in zip(axes, planners, strict=True):
        values = np.full((len(objects), len(poses)), np.nan)
        for i, obj in enumerate(objects):
            for j, pose in enumerate(poses):
                group = by_key.get((obj, pose, planner))
                if not group:
                    ax.text(j, i, "-", ha="center", va="center", fontsize=7, color="0.5")
                    continue
                c = _cell(group, truth)
                if c.kind != "held":
                    rose = c.kind == "W"
                    ax.add_patch(_grey_cell(j, i, WRONG_STOP_ROSE if rose else FAILED_GREY))
                    ax.text(j, i, c.kind, ha="center", va="center", fontsize=8, fontweight="bold")
                    continue
                values[i, j] = c.mean_views
                rgb = cmap((c.mean_views - 1) / max(1, limit - 1))[:3]
                ink = ink_on(rgb)
                text = f"{c.mean_views:.3g}" + (f"\n{c.n_held}/{c.n}" if c.n_held < c.n else "")
                ax.text(
                    j, i, text, ha="center", va="center", fontsize=7, color=ink, linespacing=0.9
                )
        image = ax.imshow(values, cmap=cmap, vmin=1, vmax=max(limit, 2), aspect="auto")
        counts = _counts([r for r in rows if r.planner == planner], truth)
        ax.set_title(_fit(f"{planner} ({counts})", panel_w, 10), fontsize=10)
        ax.set_xticks(range(len(poses)), [str(p) for p in poses])
        ax.set_yticks(range(len(objects)), [labels[o] for o in objects])
        ax.set_xlabel("spawn pose")
        ax.set_xticks(np.arange(len(poses) + 1) - 0.5, minor=True)
        ax.set_yticks(np.arange(len(objects) + 1) - 0.5, minor=True)
        ax.grid(which="minor", color="white", linewidth=1.0)
        ax.tick_params(which="minor", length=0)
    if image is not None:
        bar = fig.colorbar(image, ax=list(axes), shrink=0.9, pad=0.01)
        bar.set_label(f"views to {_what(truth)}")
    wrong = "W (rose): stopped on grasps that fail, " if truth else ""
    title = (
        f"Views to {_what(truth)} per object and pose ({_seeds_note(rows)}; {wrong}F: none"
        f" found, view limit {limit})\n{_truth_note(rows)}"
    )
    fig.suptitle(_fit(title, fig.get_figwidth(), 10), fontsize=10)
    return fig


def _fit(text: str, width_in: float, fontsize: float) -> str:
    """``text`` with each line wrapped to ``width_in`` inches of ``fontsize``-point type (a
    character ~0.55 em wide): a small grid's figure is narrower than its title."""
    chars = max(8, int(width_in * 72.0 / (0.55 * fontsize)))
    # Whole words: an object's or a detector's name stays one, hyphens and all.
    return "\n".join(
        textwrap.fill(line, chars, break_long_words=False, break_on_hyphens=False)
        for line in text.split("\n")
    )


def _grey_cell(x: float, y: float, color: str = FAILED_GREY) -> Rectangle:
    return Rectangle((x - 0.5, y - 0.5), 1, 1, facecolor=color, edgecolor="none")


def plot_views_per_pose(
    episodes_csv: str | os.PathLike[str],
    out_stem: str | os.PathLike[str],
    *,
    max_views: int | None = None,
) -> list[Path]:
    """The report's Fig. 12 from ``episodes_csv``; writes ``<out_stem>.png`` and ``.svg``."""
    return save_figure(
        views_per_pose_figure(read_episodes_csv(episodes_csv), max_views=max_views), out_stem
    )


def plot_cumulative_success(
    episodes_csv: str | os.PathLike[str],
    out_stem: str | os.PathLike[str],
    *,
    max_views: int | None = None,
) -> list[Path]:
    """Grasp found by view k, per planner; writes ``<out_stem>.png`` and ``.svg``."""
    return save_figure(
        cumulative_success_figure(read_episodes_csv(episodes_csv), max_views=max_views), out_stem
    )


def plot_heatmap(
    episodes_csv: str | os.PathLike[str],
    out_stem: str | os.PathLike[str],
    *,
    max_views: int | None = None,
) -> list[Path]:
    """Views per object x pose, a panel per planner; writes ``<out_stem>.png`` and ``.svg``."""
    return save_figure(
        heatmap_figure(read_episodes_csv(episodes_csv), max_views=max_views), out_stem
    )

