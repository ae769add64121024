"""Planners against the oracle's lower bound on views to a holding grasp.

The oracle (:mod:`viewgrasp.truth.oracle`, ``benchmarks/oracle.py``) writes one row per object,
pose and seed: the fewest views after which the stop held, or none. Its candidate set is finite,
so an episode of a planner that held in fewer views is a **witness**: the bound of its key is the
least of the oracle's views and every witness's (the bound is never above a planner on the same
episodes). Everything here reads files only: the oracle CSV, and a benchmark folder's rows
(:func:`viewgrasp.bench.results.summarize`) and episode records (for the planners' decision
time per view).
"""

from __future__ import annotations

import csv
import json
import os
import statistics
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from .results import BenchmarkError, Summary, holds_row

Key = tuple[str, int, int]  # object, pose, seed


def read_oracle(path: str | os.PathLike[str]) -> dict[Key, int | None]:
    """Views to a holding grasp per (object, pose, seed) of an oracle CSV (None: none held).

    Raises:
        BenchmarkError: the file is missing, lacks a column, or a value does not parse.
    """
    try:
        with open(path, newline="") as fh:
            reader = csv.DictReader(fh)
            need = ("object", "pose", "seed", "views")
            missing = [c for c in need if c not in (reader.fieldnames or ())]
            if missing:
                raise BenchmarkError(
                    f"'{path}' is not an oracle table (benchmarks/oracle.py): missing column(s)"
                    f" {', '.join(missing)}"
                )
            out: dict[Key, int | None] = {}
            for line, r in enumerate(reader, start=2):
                try:
                    views = int(r["views"]) if r["views"].strip() else None
                    out[(r["object"], int(r["pose"]), int(r["seed"]))] = views
                except ValueError:
                    raise BenchmarkError(
                        f"{path}, line {line}: pose, seed and views must be integers (views may"
                        f" be empty), got {r['pose']!r}, {r['seed']!r}, {r['views']!r}"
                    ) from None
    except OSError as exc:
        raise BenchmarkError(f"cannot read '{path}': {exc.strerror}") from None
    return out


def _key(row: Mapping[str, Any]) -> Key:
    return (str(row["object"]), int(row["pose"]), int(row["seed"]))


def bound_views(
    oracle: Mapping[Key, int | None], rows: Iterable[Mapping[str, Any]]
) -> dict[Key, int | None]:
    """The bound per key of ``rows``: the least views to a holding grasp of the oracle and of
    every episode on that key that held (a witness); None where neither held. Keys the oracle
    did not search are left out unless a witness held there."""
    out: dict[Key, int | None] = dict(oracle)
    for r in rows:
        if r["status"] != "ok" or not holds_row(r):
            continue
        k, v = _key(r), int(r["views"])
        known = out.get(k)
        out[k] = v if known is None else min(v, known)
    return out


@dataclass(frozen=True)
class AgainstBound:
    """One planner (or the bound itself, ``is_bound``) on the keys the bound covers.

    Attributes:
        planner: its name (``oracle (bound)`` for the bound).
        episodes: episodes on keys the bound covers.
        holds: of them, the ones that held.
        mean_views_to_hold: mean views of the episodes that held.
        mean_over_bound: mean (views - bound views) over the episodes that held.
        at_bound: episodes that held in exactly the bound's views.
        decision_ms_median: median compute of the planner's decision per view [ms] (None when
            the records were not read).
    """

    planner: str
    episodes: int
    holds: int
    mean_views_to_hold: float | None
    mean_over_bound: float | None
    at_bound: int
    decision_ms_median: float | None = None
    is_bound: bool = False


def against_bound(
    summary: Summary,
    bound: Mapping[Key, int | None],
    decision_ms: Mapping[str, float] | None = None,
) -> list[AgainstBound]:
    """Each planner of ``summary`` on the keys ``bound`` covers, then the bound's own row."""
    out = []
    keys: set[Key] = set()
    for g in summary.planners:
        rows = [r for r in summary.rows if r["planner"] == g.planner and _key(r) in bound]
        rows = [r for r in rows if r["status"] == "ok"]
        keys |= {_key(r) for r in rows}
        held = [r for r in rows if holds_row(r)]
        views = [int(r["views"]) for r in held]
        over = [int(r["views"]) - int(bound[_key(r)] or 0) for r in held]
        out.append(
            AgainstBound(
                g.planner,
                len(rows),
                len(held),
                statistics.fmean(views) if views else None,
                statistics.fmean(over) if over else None,
                sum(o == 0 for o in over),
                (decision_ms or {}).get(g.planner),
            )
        )
    reached = [bound[k] for k in sorted(keys) if bound.get(k) is not None]
    out.append(
        AgainstBound(
            "oracle (bound)",
            len(keys),
            len(reached),
            statistics.fmean(int(v) for v in reached if v is not None) if reached else None,
            0.0 if reached else None,
            len(reached),
            is_bound=True,
        )
    )
    return out


def decision_ms_per_planner(folder: str | os.PathLike[str]) -> dict[str, float]:
    """Median compute time of the next-view decision per view [ms] and planner, from the episode
    records of a benchmark folder (``episodes/*.json``: ``timings_ms.next_view``)."""
    per: dict[str, list[float]] = {}
    for path in sorted(Path(folder, "episodes").glob("*.json")):
        try:
            record = json.loads(path.read_text())
        except (OSError, ValueError) as exc:
            raise BenchmarkError(f"cannot read the episode record '{path}': {exc}") from None
        for view in record.get("view_records", []):
            ms = view.get("timings_ms", {}).get("next_view")
            if ms:  # 0 or absent: the view that stopped
                per.setdefault(record["planner"], []).append(float(ms))
    return {p: statistics.median(v) for p, v in per.items()}


def format_against_bound(rows: Sequence[AgainstBound]) -> str:
    """A markdown table of :func:`against_bound` (the bound's row marked as a bound)."""
    header = (
        "| planner | episodes | holds | views to a holding grasp | views over the bound |"
        " held at the bound | decision ms/view (median) |"
    )
    lines = [header, "|" + " --- |" * 7]
    for r in rows:
        share = f"{r.holds}/{r.episodes} ({r.holds / r.episodes:.0%})" if r.episodes else "-"
        views = "-" if r.mean_views_to_hold is None else f"{r.mean_views_to_hold:.2f}"
        over = "-" if r.mean_over_bound is None else f"{r.mean_over_bound:+.2f}"
        ms = "-" if r.decision_ms_median is None else f"{r.decision_ms_median:.1f}"
        name = f"*{r.planner}*" if r.is_bound else r.planner
        at = "-" if r.is_bound else str(r.at_bound)
        lines.append(f"| {name} | {r.episodes} | {share} | {views} | {over} | {at} | {ms} |")
    return "\n".join(lines)
