"""The planner comparison's two figures, against the oracle's lower bound (PNG and SVG).

- ``holds_by_view_figure``: the cumulative curve, the share of episodes whose stop grasp holds
  (found, verified on the true mesh and lifted) by view k, one curve per planner, and the bound
  (``viewgrasp.bench.bound``: the oracle with the planners' episodes as witnesses) as a black
  dashed curve, marked as a bound.
- ``holds_per_object_figure``: per object, the share of its episodes that held, one bar per
  planner, and the bound's share as a black tick.
- ``holds_matrix_figure``: the same numbers as a matrix, objects by planners and the bound, each
  cell "held/episodes" on a colour of its share: the figure to read 9 planners on 73 objects.

All are built from ``episodes.csv`` rows and a bound mapping only.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence

import numpy as np
from matplotlib import colormaps
from matplotlib.figure import Figure
from matplotlib.lines import Line2D

from .plots import EpisodeRow
from .style import empty_figure, ink_on, planner_colors, unique_in_order

Key = tuple[str, int, int]
BOUND_LABEL = "oracle (bound, not a planner)"


def _held(r: EpisodeRow) -> bool:
    return bool(r.found and r.grasp_verified and r.grasp_lifted)


def _key(r: EpisodeRow) -> Key:
    return (r.object, r.pose, r.seed)


def holds_by_view_figure(
    rows: Sequence[EpisodeRow], bound: Mapping[Key, int | None], *, max_views: int = 10
) -> Figure:
    """Share of episodes holding by view k per planner, and of the bound (module doc)."""
    if not rows:
        return empty_figure("Grasp that holds by view k")
    planners = unique_in_order(r.planner for r in rows)
    colors = planner_colors(planners)
    fig = Figure(figsize=(7.5, 4.8), layout="constrained")
    ax = fig.add_subplot()
    ks = np.arange(0, max_views + 1)
    for planner in planners:
        group = [r for r in rows if r.planner == planner]
        views = np.array([r.views for r in group if _held(r)], dtype=int)
        share = np.array([100.0 * np.sum(views <= k) / len(group) for k in ks])
        mean = f", {views.mean():.2f} views" if len(views) else ""
        label = f"{planner}: {len(views)}/{len(group)} hold{mean}"
        ax.step(ks, share, where="post", color=colors[planner], linewidth=1.8, label=label)
    keys = sorted({_key(r) for r in rows})
    reached = np.array([bound[k] for k in keys if bound.get(k) is not None], dtype=int)
    share = np.array([100.0 * np.sum(reached <= k) / len(keys) for k in ks])
    mean = f", {reached.mean():.2f} views" if len(reached) else ""
    ax.step(
        ks, share, where="post", color="black", linestyle="--", linewidth=1.8,
        label=f"{BOUND_LABEL}: {len(reached)}/{len(keys)}{mean}",
    )  # fmt: skip
    ax.set_xlim(0, max_views + 0.2)
    ax.set_ylim(0, 102)
    ax.set_xticks(ks)
    ax.set_xlabel("views taken, k")
    ax.set_ylabel("episodes whose stop grasp holds by view k (%)")
    ax.grid(linewidth=0.3, alpha=0.6)
    ax.legend(loc="lower right", fontsize=8)
    n_obj, n_pose = len({r.object for r in rows}), len({r.pose for r in rows})
    n_seed = len({r.seed for r in rows})
    ax.set_title(
        f"A grasp that holds by view k ({n_obj} objects x {n_pose} poses x {n_seed} seed(s), the"
        " arm)",
        fontsize=10,
    )
    return fig


def holds_per_object_figure(
    rows: Sequence[EpisodeRow], bound: Mapping[Key, int | None]
) -> Figure:
    """Per object, the share of episodes that held, one bar per planner, the bound as a tick."""
    if not rows:
        return empty_figure("Holds per object")
    planners = unique_in_order(r.planner for r in rows)
    objects = unique_in_order(r.object for r in rows)
    colors = planner_colors(planners)
    columns = 2 if len(objects) > 30 else 1
    per_column = -(-len(objects) // columns)
    fig = Figure(
        figsize=(6.0 * columns, 1.6 + 0.11 * per_column * (1 + len(planners))),
        layout="constrained",
    )
    axes = fig.subplots(1, columns, squeeze=False)[0]
    height = 0.8 / len(planners)
    for c, ax in enumerate(axes):
        names = objects[c * per_column : (c + 1) * per_column]
        for j, planner in enumerate(planners):
            shares = []
            for obj in names:
                group = [r for r in rows if r.planner == planner and r.object == obj]
                shares.append(100.0 * sum(_held(r) for r in group) / len(group) if group else 0)
            y = np.arange(len(names)) + (j - (len(planners) - 1) / 2) * height
            ax.barh(y, shares, height=height, color=colors[planner], label=planner)
        for i, obj in enumerate(names):
            keys = {_key(r) for r in rows if r.object == obj}
            share = 100.0 * sum(bound.get(k) is not None for k in keys) / len(keys)
            ax.plot([share, share], [i - 0.45, i + 0.45], color="black", linewidth=1.6)
        ax.set_yticks(np.arange(len(names)), names, fontsize=7)
        ax.set_ylim(len(names) - 0.5, -0.5)
        ax.set_xlim(0, 104)
        ax.set_xlabel("episodes of the object whose stop grasp holds (%)", fontsize=8)
        ax.grid(axis="x", linewidth=0.3, alpha=0.6)
    handles, labels = axes[0].get_legend_handles_labels()
    handles.append(Line2D([0], [0], color="black", linewidth=1.6))
    labels.append(BOUND_LABEL)
    fig.legend(handles, labels, loc="outside lower center", ncol=min(6, len(labels)), fontsize=8)
    fig.suptitle("Holds per object, every planner and the bound", fontsize=10)
    return fig


def holds_matrix_figure(rows: Sequence[EpisodeRow], bound: Mapping[Key, int | None]) -> Figure:
    """Objects (rows) by planners and the bound (columns): held/episodes, coloured by share.

    The bound's column counts the object's keys where the bound holds at all (module doc); the
    planners' columns, their episodes that held. Long catalogues are split into side-by-side
    panels of at most 40 objects."""
    if not rows:
        return empty_figure("Holds per object")
    planners = unique_in_order(r.planner for r in rows)
    objects = unique_in_order(r.object for r in rows)
    columns = [*planners, "bound"]
    counts = np.zeros((len(objects), len(columns)), dtype=int)
    totals = np.zeros_like(counts)
    index = {obj: i for i, obj in enumerate(objects)}
    for r in rows:
        j = planners.index(r.planner)
        counts[index[r.object], j] += _held(r)
        totals[index[r.object], j] += 1
    for key in {_key(r) for r in rows}:
        counts[index[key[0]], -1] += bound.get(key) is not None
        totals[index[key[0]], -1] += 1
    panels = -(-len(objects) // 40)
    per_panel = -(-len(objects) // panels)
    label_w = 0.075 * max(len(o) for o in objects) + 0.2
    fig = Figure(
        figsize=(panels * (label_w + 0.5 * len(columns)) + 0.9, 1.5 + 0.19 * per_panel),
        layout="constrained",
    )
    axes = fig.subplots(1, panels, squeeze=False)[0]
    cmap = colormaps["viridis"]
    image = None
    for p, ax in enumerate(axes):
        names = objects[p * per_panel : (p + 1) * per_panel]
        held = counts[p * per_panel : p * per_panel + len(names)]
        total = totals[p * per_panel : p * per_panel + len(names)]
        share = np.where(total > 0, 100.0 * held / np.maximum(total, 1), np.nan)
        image = ax.imshow(share, cmap=cmap, vmin=0, vmax=100, aspect="auto")
        for i in range(len(names)):
            for j in range(len(columns)):
                rgb = cmap(share[i, j] / 100.0)[:3] if total[i, j] else (1.0, 1.0, 1.0)
                ink = ink_on(rgb)
                text = f"{held[i, j]}/{total[i, j]}" if total[i, j] else "-"
                ax.text(j, i, text, ha="center", va="center", fontsize=5.5, color=ink)
        ax.set_xticks(range(len(columns)), columns, rotation=60, ha="right", fontsize=7)
        ax.set_yticks(range(len(names)), names, fontsize=7)
        ax.set_xticks(np.arange(len(columns) + 1) - 0.5, minor=True)
        ax.set_yticks(np.arange(len(names) + 1) - 0.5, minor=True)
        ax.grid(which="minor", color="white", linewidth=0.6)
        ax.tick_params(which="minor", length=0)
        # The bound is not a planner: a black rule sets its column apart.
        ax.axvline(len(planners) - 0.5, color="black", linewidth=1.5)
    if image is not None:
        bar = fig.colorbar(image, ax=list(axes), shrink=0.6, pad=0.01)
        bar.set_label("episodes whose stop grasp holds (%)")
    fig.suptitle(
        "Holds per object: episodes whose stop grasp holds / episodes, every planner and the"
        " bound (the oracle with the planners as witnesses, not a planner)",
        fontsize=9,
    )
    return fig
