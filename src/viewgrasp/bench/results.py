"""A benchmark folder's results on disk, and their summary, read back from the files only.

``results.sqlite`` (table ``episodes``), ``benchmark.json`` and, from ``write_summary``,
``summary.csv``, ``summary.md`` and ``episodes.csv`` (see ``benchmark`` for the folder layout).
Plots and reports read these files, never the in-memory state of a run.
"""

from __future__ import annotations

import contextlib
import csv
import dataclasses
import io
import itertools
import json
import os
import sqlite3
import statistics
from collections import Counter
from collections.abc import Iterable, Iterator, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any, Final

from scipy.stats import binomtest

from .._errors import ConfigError, ViewgraspError

if TYPE_CHECKING:
    from ..episode import EpisodeResult

#: Columns of ``episodes.csv``, in order (the plotting code reads these names).
EPISODE_COLUMNS: Final = (
    "object", "pose", "planner", "seed", "status", "success", "views", "stop_reason",
    "grasp_verified", "grasp_lifted", "wall_time_s", "ms_per_view",
)  # fmt: skip


#: Per-episode cost of moving the camera and the arm's occlusion (None for the free camera
#: where they do not apply): moves that failed, moves that used a fallback view, totals of the
#: joint path [rad], camera path [m] and [deg on the view sphere], planning (IK included) and
#: execution time [s], views where the arm hid part of the object, the largest hidden fraction.
MOTION_COLUMNS: Final = (
    "unreachable_moves", "fallback_moves", "joint_path_rad", "camera_path_m", "camera_path_deg",
    "planning_s", "execution_s", "occluded_views", "max_hidden_fraction",
)  # fmt: skip


#: The feasibility bound of a benchmark folder (``benchmarks/feasibility.py``'s CSV, copied in
#: by ``viewgrasp benchmark/summary --feasibility``): object, pose, seed -> a holding grasp
#: exists for this gripper on the complete observation.
FEASIBILITY_FILE: Final = "feasible.csv"

#: The referee's seat lines (``GeometricCheckConfig.seat_line``) a feasibility table or an
#: episode can be judged with; a table or record made before the line was recorded was judged
#: with ``"centres"``, the referee's rule until late 2026-12-24 (tables) or is unknown (records).
SEAT_LINES: Final = ("centres", "best")


def read_feasibility(path: str | os.PathLike[str]) -> dict[tuple[str, int, int], bool]:
    """(object, pose, seed) -> feasible, from a feasibility CSV (columns ``object``, ``pose``,
    ``seed``, ``feasible`` = True/False). ``BenchmarkError`` says what is wrong with it."""
    file = Path(path)
    try:
        with open(file, newline="") as fh:
            reader = csv.DictReader(fh)
            missing = {"object", "pose", "seed", "feasible"} - set(reader.fieldnames or ())
            if missing:
                raise BenchmarkError(
                    f"'{file}' is not a feasibility file: no column {', '.join(sorted(missing))}"
                    " (write one with `python benchmarks/feasibility.py --out FILE`)"
                )
            out: dict[tuple[str, int, int], bool] = {}
            for line, row in enumerate(reader, 2):
                if row["feasible"] not in ("True", "False"):
                    raise BenchmarkError(
                        f"'{file}' line {line}: feasible must be True or False,"
                        f" got {row['feasible']!r}"
                    )
                try:
                    key = (row["object"], int(row["pose"]), int(row["seed"]))
                except ValueError:
                    raise BenchmarkError(
                        f"'{file}' line {line}: pose and seed must be integers"
                    ) from None
                out[key] = row["feasible"] == "True"
    except OSError as exc:
        raise BenchmarkError(f"cannot read the feasibility file '{file}': {exc}") from None
    return out


def motion_columns(episode: EpisodeResult) -> dict[str, float | int | None]:
    """The ``MOTION_COLUMNS`` of one episode, from its ``motion`` and ``occlusion`` records."""
    m, occ = episode.motion, episode.occlusion
    fallbacks = m.get("fallbacks")
    planning = None
    if "planning_s" in m:
        planning = float(m["planning_s"]) + float(m.get("ik_s", 0.0))
    return {
        "unreachable_moves": m.get("unreachable"),
        "fallback_moves": None if fallbacks is None else m["moves"] - fallbacks.get("exact", 0),
        "joint_path_rad": m.get("joint_path_rad"),
        "camera_path_m": m.get("camera_path_m"),
        "camera_path_deg": m.get("camera_path_deg"),
        "planning_s": planning,
        "execution_s": m.get("execution_s"),
        "occluded_views": occ.get("views_occluded"),
        "max_hidden_fraction": occ.get("max_hidden_fraction"),
    }


class BenchmarkError(ViewgraspError):
    """A benchmark folder cannot be used (other settings, unwritable, full) or a backend fails."""


@contextlib.contextmanager
def io_errors(folder: Path) -> Iterator[None]:
    """Turn sqlite and OS errors into a ``BenchmarkError`` that names the folder."""
    try:
        yield
    except (sqlite3.Error, OSError) as exc:
        raise BenchmarkError(
            f"cannot write benchmark results to '{folder}': {exc}; check that the folder is"
            " writable and the disk has space (finished episodes stay in results.sqlite:"
            " run again with --resume)"
        ) from exc


def write_text_atomic(path: Path, text: str) -> None:
    """Write atomically, as UTF-8: a temporary file in the same folder, then rename (readable
    by all, as the episode files are)."""
    from ..episode import write_bytes_atomic  # not at the top: summaries stay light to import

    with io_errors(path.parent):
        write_bytes_atomic(path, text.encode("utf-8"))


def read_meta(folder: Path) -> dict[str, Any]:
    """``benchmark.json``, or {} when there is none."""
    path = folder / "benchmark.json"
    try:
        return dict(json.loads(path.read_text())) if path.is_file() else {}
    except (OSError, json.JSONDecodeError) as exc:
        raise BenchmarkError(f"cannot read '{path}': {exc}") from None


def wilson_interval(successes: int, n: int, *, confidence: float = 0.95) -> tuple[float, float]:
    """The Wilson score interval of a success rate (SciPy's ``binomtest``); (0, 1) when ``n`` is 0.
    ``wilson_interval(8, 10)`` is about (0.490, 0.943)."""
    if not 0 <= successes <= n:
        raise ConfigError(f"need 0 <= successes <= n, got {successes} of {n}")
    if not 0 < confidence < 1:
        raise ConfigError(f"confidence must be in (0, 1), got {confidence}")
    if n == 0:
        return (0.0, 1.0)
    ci = binomtest(successes, n).proportion_ci(confidence_level=confidence, method="wilson")
    return (float(ci.low), float(ci.high))


def mean(values: Iterable[float]) -> float | None:
    values = list(values)
    return statistics.fmean(values) if values else None


@dataclass(frozen=True)
class GroupSummary:
    """The episodes of one planner (``object`` is ``"all"``) or of one planner x object.

    Attributes:
        episodes: episodes that finished without an error (the denominator of the rates).
        errors: episodes that raised (rows with status ``error``).
        successes: episodes that found a grasp; ``ci95`` the Wilson interval of their rate.
        mean_views, median_views: views among successes (None without successes).
        views_hist: view number -> successes that needed that many views.
        failures: stop reason -> episodes that ended FAILED with it.
        ms_per_view: mean over episodes of their mean compute time per view [ms].
        verified, lifted: (grasps that passed, grasps checked) on the true mesh, in physics.
        holds: episodes whose grasp both verified and lifted (the headline number; None when
            the grasps were not checked); ``mean_views_to_hold`` their mean views.
        feasible: episodes whose object and pose have a holding grasp at all: the folder's
            ``feasible.csv`` says so, or an episode of the folder (any planner) held there;
            None without the file. ``holds_feasible``: the holds among them.
        motion: means over episodes of the ``MOTION_COLUMNS`` that hold numbers (empty for
            folders without them), plus ``occluded_episodes`` (episodes with a view where the
            arm hid the object) and ``fallback_episodes``.
    """

    planner: str
    object: str
    episodes: int
    errors: int
    successes: int
    ci95: tuple[float, float]
    mean_views: float | None
    median_views: float | None
    views_hist: dict[int, int]
    failures: dict[str, int]
    ms_per_view: float | None
    verified: tuple[int, int]
    lifted: tuple[int, int]
    motion: dict[str, float] = dataclasses.field(default_factory=dict)
    holds: int | None = None
    mean_views_to_hold: float | None = None
    feasible: int | None = None
    holds_feasible: int | None = None

    @property
    def success_rate(self) -> float | None:
        return self.successes / self.episodes if self.episodes else None

    @property
    def precision(self) -> float | None:
        """Holding grasps among the grasps found: how often the stop decision was right."""
        if self.holds is None or not self.successes:
            return None
        return self.holds / self.successes


def holds_row(row: Mapping[str, Any]) -> bool:
    """The episode's grasp was found, verified on the true mesh and lifted in physics."""
    return bool(row["success"] and row["grasp_verified"] and row["grasp_lifted"])


def _group(
    planner: str, obj: str, rows: list[dict[str, Any]], *, verified_run: bool = False
) -> GroupSummary:
    """One group's summary; ``verified_run``: the grasps were checked (``--verify``), so the
    holding rate is known."""
    ok = [r for r in rows if r["status"] == "ok"]
    wins = [int(r["views"]) for r in ok if r["success"]]

    def passed(column: str) -> tuple[int, int]:
        checked = [int(r[column]) for r in ok if r[column] is not None]
        return (sum(checked), len(checked))

    held = [int(r["views"]) for r in ok if holds_row(r)]
    known = all(r.get("feasible") is not None for r in ok) and bool(ok)
    feasible = [r for r in ok if r.get("feasible")] if known else []
    return GroupSummary(
        planner, obj, len(ok), len(rows) - len(ok), len(wins), wilson_interval(len(wins), len(ok)),
        mean(wins), statistics.median(wins) if wins else None, dict(sorted(Counter(wins).items())),
        dict(Counter(r["stop_reason"] for r in ok if not r["success"]).most_common()),
        mean(r["ms_per_view"] for r in ok if r["ms_per_view"] is not None),
        passed("grasp_verified"), passed("grasp_lifted"), _motion_means(ok),
        len(held) if verified_run else None, mean(held),
        len(feasible) if known else None,
        sum(holds_row(r) for r in feasible) if known and verified_run else None,
    )  # fmt: skip


def _motion_means(rows: list[dict[str, Any]]) -> dict[str, float]:
    out: dict[str, float] = {}
    for column in MOTION_COLUMNS:
        values = [float(r[column]) for r in rows if r.get(column) is not None]
        if values:
            out[column] = statistics.fmean(values)
    if "occluded_views" in out:
        out["occluded_episodes"] = sum(1 for r in rows if (r.get("occluded_views") or 0) > 0)
    if "fallback_moves" in out:
        out["fallback_episodes"] = sum(1 for r in rows if (r.get("fallback_moves") or 0) > 0)
    return out


@dataclass(frozen=True)
class Summary:
    """A benchmark folder read back: ``planners`` (one group each), ``cells`` (planner x
    object), the settings of ``benchmark.json`` and the rows (columns ``EPISODE_COLUMNS``)."""

    out_dir: Path
    settings: dict[str, Any]
    planners: tuple[GroupSummary, ...]
    cells: tuple[GroupSummary, ...]
    rows: tuple[dict[str, Any], ...]
    #: The folders a pooled summary (``summarize_pooled``) was made of; empty for one folder.
    pooled_from: tuple[Path, ...] = ()


def summarize(out_dir: str | os.PathLike[str]) -> Summary:
    """The summary of a benchmark folder, from ``results.sqlite`` and ``benchmark.json`` only
    (planners and objects in the grid's order)."""
    folder = Path(out_dir)
    meta, rows, bound = _read_folder(folder)
    if bound:
        _mark_feasible(rows, bound)
    return _grouped(folder, meta, rows)


def results_file(folder: Path) -> Path:
    """``folder``'s ``results.sqlite``, or a ``BenchmarkError`` saying it has none."""
    path = folder / "results.sqlite"
    if not path.is_file() and (folder / "summary.md").is_file():
        # A copy of a benchmark's summary files (the README's docs/ folders): running the
        # benchmark into it would overwrite what was copied there.
        raise BenchmarkError(
            f"'{folder}' holds a benchmark's summary (summary.md) but not its results"
            f" (results.sqlite): its summary is {folder / 'summary.md'}; to compute it"
            " again, run the benchmark into a new folder (`viewgrasp benchmark ... --out"
            " runs/NAME`, the README names each folder's command), then `viewgrasp summary"
            " runs/NAME`"
        )
    if not path.is_file():
        raise BenchmarkError(
            f"no benchmark results in '{folder}' (results.sqlite is missing); run"
            f" `viewgrasp benchmark --out {folder}` first"
        )
    return path


def _read_folder(
    folder: Path,
) -> tuple[dict[str, Any], list[dict[str, Any]], dict[tuple[str, int, int], bool]]:
    """A benchmark folder's settings, its episode rows (unmarked) and its feasibility bound
    (empty without ``feasible.csv``)."""
    path, meta = results_file(folder), read_meta(folder)
    try:
        with contextlib.closing(sqlite3.connect(path)) as con:
            have = {row[1] for row in con.execute("PRAGMA table_info(episodes)")}
            columns = [*EPISODE_COLUMNS, *(c for c in MOTION_COLUMNS if c in have)]
            sql = f"SELECT {', '.join(columns)} FROM episodes WHERE settings_hash LIKE ?"
            con.row_factory = sqlite3.Row
            order = " ORDER BY planner, object, pose, seed"
            rows = [dict(r) for r in con.execute(sql + order, [meta.get("settings_hash", "%")])]
    except sqlite3.Error as exc:
        raise BenchmarkError(f"cannot read '{path}': {exc}") from None
    bound = {}
    if (folder / FEASIBILITY_FILE).is_file():
        bound = read_feasibility(folder / FEASIBILITY_FILE)
    return meta, rows, bound


#: A stored record's ``object_sha256`` (NULL when it has none), read from its text as
#: ``json.dumps`` writes it (``"object_sha256": "<64 hex digits>"``, a top-level key), not
#: with SQLite's JSON functions: not every build has them, and they refuse the ``NaN`` that
#: Python's JSON writes where a record holds one.
RECORD_SHA256_SQL: Final = (
    "CASE WHEN instr(episode_json, '\"object_sha256\": \"') > 0 THEN"
    " substr(episode_json, instr(episode_json, '\"object_sha256\": \"') + 18, 64) END"
)


def write_feasibility(
    path: str | os.PathLike[str], table: dict[tuple[str, int, int], bool], seat_line: str
) -> None:
    """Write a feasibility CSV as ``read_feasibility`` reads it, its rows sorted by key, each
    judged with the referee's ``seat_line`` (its column, as the bound scripts write it); other
    columns of those scripts' tables are not kept."""
    if seat_line not in SEAT_LINES:
        raise ConfigError(f"seat_line must be one of {', '.join(SEAT_LINES)}, got {seat_line!r}")
    rows = [[o, p, s, f, seat_line] for (o, p, s), f in sorted(table.items())]
    file = Path(path)
    file.parent.mkdir(parents=True, exist_ok=True)
    write_text_atomic(file, _csv(["object", "pose", "seed", "feasible", "seat_line"], rows))


def feasibility_seat_lines(path: str | os.PathLike[str]) -> set[str]:
    """The referee's seat lines a feasibility CSV's rows were judged with (column
    ``seat_line``; ``"centres"`` for a row or table without it, made before it was recorded).
    Empty for a table of no rows. ``BenchmarkError`` when the file cannot be read or names
    another line."""
    file = Path(path)
    try:
        with open(file, newline="") as fh:
            lines = {row.get("seat_line") or "centres" for row in csv.DictReader(fh)}
    except OSError as exc:
        raise BenchmarkError(f"cannot read the feasibility file '{file}': {exc}") from None
    if unknown := lines - set(SEAT_LINES):
        raise BenchmarkError(
            f"'{file}': seat_line {', '.join(sorted(map(repr, unknown)))} is not a referee's"
            f" line; valid: {', '.join(SEAT_LINES)}"
        )
    return lines  # empty for a table of no rows, which any line fits


def episode_seat_lines(out_dir: str | os.PathLike[str]) -> Counter[str | None]:
    """How many of a benchmark folder's judged episodes (a grasp checked on the true mesh)
    the referee judged with each seat line (their records' ``verification.referee_seat_line``;
    None: a record made before the line was recorded). Read from the record's text as
    ``json.dumps`` writes it (as ``RECORD_SHA256_SQL``), not with SQLite's JSON functions."""
    folder = Path(out_dir)
    path, settings_hash = results_file(folder), read_meta(folder).get("settings_hash", "%")
    has = "instr(episode_json, '\"referee_seat_line\": \"{}\"') > 0"
    cases = " ".join(f"WHEN {has.format(line)} THEN '{line}'" for line in SEAT_LINES)
    sql = (
        f"SELECT CASE {cases} END AS line, count(*) FROM episodes WHERE status = 'ok'"
        " AND grasp_verified IS NOT NULL AND episode_json IS NOT NULL"
        " AND settings_hash LIKE ? GROUP BY line"  # the rows the summary reads
    )
    try:
        with contextlib.closing(sqlite3.connect(path)) as con:
            return Counter({line: n for line, n in con.execute(sql, [settings_hash])})
    except sqlite3.Error as exc:
        raise BenchmarkError(f"cannot read '{path}': {exc}") from None


def _mesh_files_by_content(folders: Sequence[Path]) -> dict[Path, dict[str, str]]:
    """Per folder, its mesh files to rename: a file whose content (the episodes'
    ``object_sha256``) an earlier folder holds under another path (a folder moved, or run on
    another machine) takes that path, so that pooled and paired they are one object.

    Raises:
        BenchmarkError: one path with two contents in two folders (the file changed between
            the runs: pooled, two objects would count as one).
    """
    sql = (
        f"SELECT DISTINCT object, {RECORD_SHA256_SQL} FROM episodes"
        " WHERE status = 'ok' AND episode_json IS NOT NULL"
    )
    path_of: dict[str, tuple[str, Path]] = {}  # content -> the first path and its folder
    content_of: dict[str, tuple[str, Path]] = {}  # path -> (content, folder)
    out: dict[Path, dict[str, str]] = {}
    for folder in folders:
        try:
            with contextlib.closing(sqlite3.connect(results_file(folder))) as con:
                found = [(o, d) for o, d in con.execute(sql) if d]
        except sqlite3.Error as exc:
            raise BenchmarkError(f"cannot read '{results_file(folder)}': {exc}") from None
        for name, digest in found:
            before = content_of.get(name)
            if before is not None and before[0] != digest:
                raise BenchmarkError(
                    f"the mesh file '{name}' differs between '{before[1]}' and '{folder}' (its"
                    " SHA-256 changed between the runs): pooled, two objects would count as"
                    " one; pool folders run on the same files"
                )
            content_of[name] = (digest, folder)
            first, where = path_of.setdefault(digest, (name, folder))
            if first != name and where != folder:  # one folder's two copies stay two objects
                out.setdefault(folder, {})[name] = first
    return out


def _mark_feasible(rows: list[dict[str, Any]], bound: dict[tuple[str, int, int], bool]) -> None:
    """Each row's ``feasible``: the bound found a holding grasp there, or an episode of ``rows``
    did (a witness: the bound checks only its 20 best grasps on the complete observation);
    None where neither says (the bound did not look at that key)."""
    witness = {
        (r["object"], int(r["pose"]), int(r["seed"]))
        for r in rows
        if r["status"] == "ok" and holds_row(r)
    }
    for r in rows:
        key = (r["object"], int(r["pose"]), int(r["seed"]))
        r["feasible"] = True if key in witness else bound.get(key)


def _grouped(folder: Path, meta: dict[str, Any], rows: list[dict[str, Any]]) -> Summary:
    """The per-planner and planner x object groups of ``rows``, in the grid's order."""

    def ordered(column: str) -> list[str]:
        first = list(meta.get("grid", {}).get(f"{column}s", []))
        rank = {v: i for i, v in enumerate(first)}
        return sorted({r[column] for r in rows}, key=lambda v: (rank.get(v, len(rank)), v))

    planners, objects = ordered("planner"), ordered("object")
    verified_run = bool(meta.get("settings", {}).get("verify", False))
    by_planner = [
        _group(p, "all", [r for r in rows if r["planner"] == p], verified_run=verified_run)
        for p in planners
    ]
    cells = [
        _group(p, o, sel, verified_run=verified_run)
        for p, o in itertools.product(planners, objects)
        if (sel := [r for r in rows if r["planner"] == p and r["object"] == o])
    ]
    return Summary(folder, meta.get("settings", {}), tuple(by_planner), tuple(cells), tuple(rows))


def settings_differences(
    old: Mapping[str, Any], new: Mapping[str, Any], *, there: str = "there", asked: str = "here"
) -> list[str]:
    """Each setting two benchmarks' settings disagree on, as ``"key: OLD there, NEW here"``
    (``(unset)`` where one lacks it); empty when they are the same."""
    keys = [k for k in {**new, **old} if old.get(k, "(unset)") != new.get(k, "(unset)")]
    return [
        f"{k}: {old.get(k, '(unset)')!r} {there}, {new.get(k, '(unset)')!r} {asked}" for k in keys
    ]


def summarize_pooled(folders: Sequence[str | os.PathLike[str]]) -> Summary:
    """One summary of several benchmark folders run with the same settings (for example one
    seed each): their episodes pooled, each (planner, object, pose, seed) once. Paired
    comparisons pair the episodes two planners share. Feasibility: the union of the folders'
    ``feasible.csv`` bounds and the witnesses among all pooled episodes; a key that no bound
    covers and no episode held is unknown, and a group with an unknown key shows no feasible
    count. ``out_dir`` is the first folder, ``pooled_from`` all of them.

    Raises:
        BenchmarkError: no folder, a folder without results, settings that differ, the same
            episode in two folders, episodes the referee judged with different seat lines, or
            two ``feasible.csv`` that disagree on a key (one of them is stale: pooled, the last
            would silently win).
    """
    if not folders:
        raise BenchmarkError("summarize_pooled: give at least one benchmark folder")
    paths = [Path(f) for f in folders]
    parts = [_read_folder(f) for f in paths]
    first_settings = parts[0][0].get("settings", {})
    for path, (meta, _, _) in zip(paths[1:], parts[1:], strict=True):
        if differ := settings_differences(
            first_settings, meta.get("settings", {}), there="in the first", asked="in this one"
        ):
            raise BenchmarkError(
                f"cannot pool '{path}' with '{paths[0]}': their settings differ"
                f" ({'; '.join(differ)}); pool folders run with the same settings"
            )
    _refuse_mixed_seat_lines(paths)
    rows: list[dict[str, Any]] = []
    seen: dict[tuple[Any, ...], Path] = {}
    bound: dict[tuple[str, int, int], bool] = {}
    same_mesh = _mesh_files_by_content(paths)
    for path, (_, part_rows, part_bound) in zip(paths, parts, strict=True):
        rename = same_mesh.get(path, {})
        part_bound = {(rename.get(o, o), p, s): f for (o, p, s), f in part_bound.items()}
        for r in part_rows:
            r["object"] = rename.get(r["object"], r["object"])
            key = (r["planner"], r["object"], int(r["pose"]), int(r["seed"]))
            if key in seen:
                raise BenchmarkError(
                    f"episode {key} is in both '{seen[key]}' and '{path}'; pool folders"
                    " that hold different seeds (or keys)"
                )
            seen[key] = path
            rows.append(r)
        for cell, feasible in part_bound.items():
            if bound.get(cell, feasible) != feasible:
                raise BenchmarkError(
                    f"the feasibility files of '{path}' and an earlier folder disagree on"
                    f" {cell[0]} pose {cell[1]} seed {cell[2]} ({feasible} here, {bound[cell]}"
                    " there): attach one file to all (viewgrasp summary DIR --feasibility FILE)"
                )
            bound[cell] = feasible
    rows.sort(key=lambda r: (r["planner"], r["object"], int(r["pose"]), int(r["seed"])))
    if bound:
        _mark_feasible(rows, bound)
    summary = _grouped(paths[0], parts[0][0], rows)
    return dataclasses.replace(summary, pooled_from=tuple(paths))


def _refuse_mixed_seat_lines(paths: Sequence[Path]) -> None:
    """Refuse folders whose episodes the referee judged with different seat lines: pooled,
    their holds would be of two referees. Records made before the line was recorded say none
    and are not counted (nothing to compare them with)."""
    lines = {path: {x for x in episode_seat_lines(path) if x is not None} for path in paths}
    if len(set().union(*lines.values())) > 1:
        said = "; ".join(
            f"'{path}': {', '.join(map(repr, sorted(found)))}" for path, found in lines.items()
            if found
        )  # fmt: skip
        raise BenchmarkError(
            "cannot pool folders whose episodes the referee judged with different seat lines"
            f" ({said}; GeometricCheckConfig.seat_line): pool folders of one line, or run the"
            " others again with it"
        )


_HEADER: Final = (
    "planner", "object", "episodes", "holds (95% CI)", "holds / feasible", "precision",
    "views to hold", "grasp found", "95% CI", "mean views", "median views", "views (n:count)",
    "failures", "ms/view", "verified", "lifted", "errors",
)  # fmt: skip


def object_labels(objects: Iterable[str]) -> dict[str, str]:
    """A short label per object for tables and progress lines: a catalogue name as it is, a
    mesh path by its file's stem, or, where two paths share a stem, by its folder and file name
    (``scans/box.obj``), or the whole path where those are shared too."""
    names = list(dict.fromkeys(objects))
    labels: dict[str, str] = {}
    for name in names:
        path = Path(name)
        labels[name] = path.stem if path.suffix else name
    for shorten in (lambda p: f"{p.parent.name}/{p.name}", str):
        counts = Counter(labels.values())
        for name in names:
            if counts[labels[name]] > 1 and Path(name).suffix:
                labels[name] = shorten(Path(name))
    return labels


def _cells(g: GroupSummary, labels: Mapping[str, str]) -> list[str]:
    def num(value: float | None, digits: int = 2) -> str:
        return "-" if value is None else f"{value:.{digits}f}"

    rate = "-" if g.success_rate is None else f"{g.successes}/{g.episodes} ({g.success_rate:.0%})"
    holds = "-"
    if g.holds is not None and g.episodes:
        lo, hi = wilson_interval(g.holds, g.episodes)
        holds = f"{g.holds}/{g.episodes} ({g.holds / g.episodes:.0%}, {lo:.2f}-{hi:.2f})"
    precision = "-" if g.precision is None else f"{g.precision:.0%}"
    feasible = "-"
    if g.feasible is not None:
        hf = g.holds_feasible
        share = f" ({hf / g.feasible:.0%})" if g.feasible and hf is not None else ""
        feasible = f"{'-' if hf is None else hf}/{g.feasible}{share}"
    return [
        g.planner, labels.get(g.object, g.object), str(g.episodes), holds, feasible, precision,
        num(g.mean_views_to_hold), rate,
        f"{g.ci95[0]:.2f}-{g.ci95[1]:.2f}" if g.episodes else "-", num(g.mean_views),
        num(g.median_views, 1),
        " ".join(f"{v}:{c}" for v, c in g.views_hist.items()) or "-",
        ", ".join(f"{k} {c}" for k, c in g.failures.items()) or "-", num(g.ms_per_view, 1),
        *(f"{a}/{n}" if n else "-" for a, n in (g.verified, g.lifted)), str(g.errors),
    ]  # fmt: skip


_MOTION_HEADER: Final = (
    "planner", "object", "episodes", "unreachable", "fallback episodes", "occluded episodes",
    "max hidden", "joint path (rad)", "camera path (m)", "camera path (deg)", "planning (s)",
    "execution (s)",
)  # fmt: skip


def _motion_cells(g: GroupSummary, labels: Mapping[str, str]) -> list[str]:
    m = g.motion

    def num(key: str, digits: int = 2) -> str:
        return "-" if key not in m else f"{m[key]:.{digits}f}"

    def count(key: str) -> str:
        return "-" if key not in m else f"{int(m[key])}/{g.episodes}"

    return [
        g.planner, labels.get(g.object, g.object), str(g.episodes),
        str(g.failures.get("unreachable", 0)),
        count("fallback_episodes"), count("occluded_episodes"), num("max_hidden_fraction"),
        num("joint_path_rad"), num("camera_path_m"), num("camera_path_deg", 1), num("planning_s"),
        num("execution_s"),
    ]  # fmt: skip


def _aligned(header: Sequence[str], body: list[list[str]], planners: int) -> list[str]:
    rows = [list(header), *body]
    widths = [max(len(r[i]) for r in rows) for i in range(len(header))]
    lines = ["  ".join(c.ljust(w) for c, w in zip(r, widths, strict=True)).rstrip() for r in rows]
    lines.insert(1, "  ".join("-" * w for w in widths))
    if len(body) > planners:
        lines.insert(2 + planners, "")
    return lines


@dataclass(frozen=True)
class PairedComparison:
    """One planner against the reference on the same object, pose and seed (holds).

    Attributes:
        planner, reference: the two planners.
        pairs: episodes both ran without an error.
        only_reference, only_planner: pairs where one held and the other did not.
        difference: (holds of planner - holds of reference) / pairs.
        p_value: McNemar's exact test, two-sided: the discordant pairs under a fair coin.
    """

    planner: str
    reference: str
    pairs: int
    only_reference: int
    only_planner: int
    difference: float
    p_value: float


def paired_comparisons(summary: Summary, reference: str | None = None) -> list[PairedComparison]:
    """Every other planner against ``reference`` (default: ``fixed`` if it ran, else the first
    planner) on the episodes they share; empty when the grasps were not checked or one planner
    ran."""
    planners = [g.planner for g in summary.planners]
    if len(planners) < 2 or any(g.holds is None for g in summary.planners):
        return []
    ref = reference or ("fixed" if "fixed" in planners else planners[0])
    if ref not in planners:
        raise BenchmarkError(f"reference planner '{ref}' did not run; ran: {', '.join(planners)}")

    def held(rows: Iterable[dict[str, Any]]) -> dict[tuple[Any, ...], bool]:
        ok = (r for r in rows if r["status"] == "ok")
        return {(r["object"], r["pose"], r["seed"]): holds_row(r) for r in ok}

    base = held(r for r in summary.rows if r["planner"] == ref)
    out = []
    for planner in planners:
        if planner == ref:
            continue
        other = held(r for r in summary.rows if r["planner"] == planner)
        keys = sorted(set(base) & set(other), key=str)
        b = sum(base[k] and not other[k] for k in keys)
        c = sum(other[k] and not base[k] for k in keys)
        p = 1.0 if b + c == 0 else float(binomtest(c, b + c, 0.5).pvalue)
        diff = (c - b) / len(keys) if keys else 0.0
        out.append(PairedComparison(planner, ref, len(keys), b, c, diff, p))
    return out


def _paired_lines(summary: Summary) -> list[str]:
    comparisons = paired_comparisons(summary)
    if not comparisons:
        return []
    ref = comparisons[0].reference
    lines = ["", f"holds against {ref} on the same object, pose and seed (McNemar's exact test):"]
    for c in comparisons:
        lines.append(
            f"  {c.planner}: {c.difference:+.0%} ({c.only_planner} held only with {c.planner},"
            f" {c.only_reference} only with {ref}, {c.pairs} pairs), p = {c.p_value:.3g}"
        )
    return lines


def format_table(summary: Summary) -> str:
    """The summary as aligned plain text: one row per planner, then one per planner x object;
    then the same rows for the cost of motion and the arm's occlusion (means per episode), when
    the folder has them."""
    groups = (*summary.planners, *summary.cells)
    labels = object_labels(g.object for g in summary.cells)
    lines = _aligned(_HEADER, [_cells(g, labels) for g in groups], len(summary.planners))
    if any(g.motion for g in groups):
        lines += ["", "motion and occlusion (means per episode; counts of episodes):"]
        motion = [_motion_cells(g, labels) for g in groups]
        lines += _aligned(_MOTION_HEADER, motion, len(summary.planners))
    lines += _paired_lines(summary)
    settings = " ".join(f"{k}={v}" for k, v in summary.settings.items())
    folders = ", ".join(str(f) for f in summary.pooled_from) or str(summary.out_dir)
    head = "benchmarks pooled" if summary.pooled_from else "benchmark"
    return f"{head} {folders}: {settings}\n" + "\n".join(lines) + "\n"


def _csv(header: Sequence[str], rows: Iterable[Sequence[Any]]) -> str:
    buffer = io.StringIO()
    writer = csv.writer(buffer, lineterminator="\n")
    writer.writerow(header)
    writer.writerows(["" if x is None else x for x in row] for row in rows)
    return buffer.getvalue()


def write_summary(out_dir: str | os.PathLike[str], summary: Summary | None = None) -> Summary:
    """Write ``summary.csv`` (one row per planner and per planner x object), ``summary.md`` and
    ``episodes.csv`` (one row per episode, columns ``EPISODE_COLUMNS``) into the folder, from
    its files (``summary``: the folder's, already made); returns the summary."""
    summary = summary or summarize(out_dir)
    groups = (*summary.planners, *summary.cells)
    top = max([summary.settings.get("max_views", 0), *(v for g in groups for v in g.views_hist)])
    views = range(1, top + 1)
    reasons = sorted({reason for g in groups for reason in g.failures})

    head = "planner object episodes errors successes success_rate ci95_low ci95_high mean_views"
    head += " median_views ms_per_view verified checked lifted lift_tested holds feasible"
    head += " holds_feasible"
    head += "".join(f" views_{v}" for v in views) + "".join(f" failed_{r}" for r in reasons)
    motion_keys = [k for k in (*MOTION_COLUMNS, "occluded_episodes", "fallback_episodes")
                   if any(k in g.motion for g in groups)]  # fmt: skip
    head += "".join(f" mean_{k}" if k in MOTION_COLUMNS else f" {k}" for k in motion_keys)
    table = [
        [g.planner, g.object, g.episodes, g.errors, g.successes, g.success_rate, *g.ci95]
        + [g.mean_views, g.median_views, g.ms_per_view, *g.verified, *g.lifted]
        + [g.holds, g.feasible, g.holds_feasible]
        + [g.views_hist.get(v, 0) for v in views]
        + [g.failures.get(r, 0) for r in reasons]
        + [g.motion.get(k) for k in motion_keys]
        for g in groups
    ]
    md = [f"Benchmark settings: {json.dumps(summary.settings)}", ""]
    md += ["| " + " | ".join(r) + " |" for r in ([*_HEADER], ["---"] * len(_HEADER))]
    labels = object_labels(g.object for g in summary.cells)
    md += ["| " + " | ".join(_cells(g, labels)) + " |" for g in groups]
    if motion_keys:
        md += ["", "Motion and occlusion (means per episode; counts of episodes):", ""]
        md += ["| " + " | ".join(r) + " |" for r in (_MOTION_HEADER, ["---"] * len(_MOTION_HEADER))]
        md += ["| " + " | ".join(_motion_cells(g, labels)) + " |" for g in groups]
    md += _paired_lines(summary)
    folder = Path(out_dir)
    write_text_atomic(folder / "summary.csv", _csv(head.split(), table))
    write_text_atomic(folder / "summary.md", "\n".join(md) + "\n")
    columns = [*EPISODE_COLUMNS, *(c for c in MOTION_COLUMNS if any(c in r for r in summary.rows))]
    columns += ["feasible"] if any(r.get("feasible") is not None for r in summary.rows) else []
    episodes = (list(map(r.get, columns)) for r in summary.rows)
    write_text_atomic(folder / "episodes.csv", _csv(columns, episodes))
    return summary
