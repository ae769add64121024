"""The benchmark: a grid of episodes (objects x poses x planners x seeds) run in parallel into a
folder that survives being killed, and its summary, read back from that folder only.

A benchmark folder ``DIR`` holds ``benchmark.json`` (settings, their hash, and the grid: the axes
asked for, those of earlier runs resumed in it first), ``results.sqlite`` (table ``episodes``, one
row per finished episode keyed by object, pose, planner, seed and settings_hash, committed the
moment the episode finishes: WAL, one transaction per episode, so SIGKILL loses no finished
episode), ``episodes/*.json`` (schema-1 episode files) and, from ``write_summary``,
``summary.csv``, ``summary.md`` and ``episodes.csv``. Workers (a local process pool or Ray tasks)
run ``run_job`` and return a dict; only the main process writes.
"""

from __future__ import annotations

import contextlib
import dataclasses
import difflib
import glob
import hashlib
import itertools
import json
import math
import multiprocessing
import os
import re
import sqlite3
import sys
import threading
import time
import traceback
from collections.abc import Callable, Collection, Generator, Iterator, Sequence
from concurrent.futures import ProcessPoolExecutor, as_completed
from concurrent.futures.process import BrokenProcessPool
from dataclasses import dataclass
from datetime import UTC, datetime
from pathlib import Path
from typing import Any, Final, Literal, NamedTuple

from .._errors import ConfigError, MeshError, UnknownObjectError
from .._version import source_digest
from ..episode import (
    EpisodeConfig,
    EpisodeResult,
    cloud_path,
    without_later_defaults,
    write_bytes_atomic,
)
from ..planners.registry import PLANNERS
from ..sim.collision_shape import DEFAULT_SHAPE
from ..sim.objects import MESH_SUFFIXES, REPORT_OBJECTS, catalogue, resolve_object
from ..state_machine import run_episode
from ..truth.verify import verify_episode
from .results import (
    EPISODE_COLUMNS,
    MOTION_COLUMNS,
    RECORD_SHA256_SQL,
    BenchmarkError,
    Summary,
    io_errors,
    mean,
    motion_columns,
    object_labels,
    read_meta,
    results_file,
    settings_differences,
    write_summary,
    write_text_atomic,
)

Backend = Literal["process", "ray"]
_Results = Generator[dict[str, Any], None, None]
_COLUMNS: Final = (
    *EPISODE_COLUMNS, *MOTION_COLUMNS, "settings_hash", "episode_json", "traceback", "finished_at"
)  # fmt: skip
_TABLE_SQL: Final = """CREATE TABLE IF NOT EXISTS episodes (
    object TEXT NOT NULL, pose INTEGER NOT NULL, planner TEXT NOT NULL, seed INTEGER NOT NULL,
    settings_hash TEXT NOT NULL, status TEXT NOT NULL CHECK (status IN ('ok', 'error')),
    success INTEGER, views INTEGER, stop_reason TEXT, grasp_verified INTEGER,
    grasp_lifted INTEGER, wall_time_s REAL, ms_per_view REAL, episode_json TEXT, traceback TEXT,
    finished_at TEXT NOT NULL, PRIMARY KEY (object, pose, planner, seed, settings_hash))"""
#: Columns added after the first release: a folder written before them gets them on opening.
_COUNTS: Final = ("unreachable_moves", "fallback_moves", "occluded_views")
_ADDED_COLUMNS: Final = {n: "INTEGER" if n in _COUNTS else "REAL" for n in MOTION_COLUMNS}
_RANGE_HELP: Final = "valid: a range such as '0-9', a list such as '0,3,5', or a number"
_EPISODE_DEFAULTS: Final = {f.name: f.default for f in dataclasses.fields(EpisodeConfig)}
#: Episodes run in worker processes with one thread each: with several threads OpenBLAS is not
#: run-to-run deterministic and Open3D's results depend on the thread count, so a grid's results
#: would depend on the machine, the worker count and on resuming.
WORKER_ENV: Final = {k: "1" for k in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS")}


def _split(text: str, empty_message: str) -> list[str]:
    parts = [p.strip() for p in str(text).split(",")]
    if not str(text).strip() or not all(parts):
        raise ConfigError(empty_message)
    return parts


#: Values one range may hold (``--seeds 0-1000000000`` would fill the memory with its grid).
MAX_RANGE_VALUES: Final = 100_000


#: The largest pose or seed a benchmark stores (an SQLite INTEGER is 64-bit).
MAX_INTEGER = 2**63 - 1


def parse_int_range(
    text: str, *, name: str = "range", minimum: int = 0, maximum: int | None = None
) -> tuple[int, ...]:
    """Whole numbers from ``"0-9"``, ``"0,3,5"``, ``"2"`` or a mix (``"0-2,7"``), in the given
    order without repeats. ``name`` (e.g. ``"--poses"``) starts every error message."""
    values: list[int] = []
    for part in _split(text, f"{name}: empty value {text!r}; {_RANGE_HELP}"):
        found = re.fullmatch(r"([0-9]+)(?:\s*-\s*([0-9]+))?", part)
        if found is None and re.fullmatch(r"-\s*[0-9].*", part):
            raise ConfigError(f"{name}: negative number in {text!r}; values are >= {minimum}")
        if found is None:
            raise ConfigError(f"{name}: {part!r} is not a whole number or range; {_RANGE_HELP}")
        lo, hi = int(found.group(1)), int(found.group(2) or found.group(1))
        if lo > hi:
            raise ConfigError(f"{name}: range '{part}' runs backwards; write '{hi}-{lo}'")
        top = MAX_INTEGER if maximum is None else maximum  # results.sqlite stores 64-bit ints
        if lo < minimum or hi > top:
            valid = f"{minimum}-{top}" if maximum is not None else f"{minimum} to 2^63 - 1"
            raise ConfigError(f"{name}: '{part}' is out of range; valid: {valid}")
        if hi - lo + len(values) >= MAX_RANGE_VALUES:
            raise ConfigError(
                f"{name}: {text!r} holds more than {MAX_RANGE_VALUES:,} values; one benchmark"
                " takes at most that many (a seed takes ~1 s per object, pose and planner)"
            )
        values.extend(range(lo, hi + 1))
    return tuple(dict.fromkeys(values))


def parse_names(text: str, valid: Collection[str], *, name: str = "planner") -> tuple[str, ...]:
    """Comma-separated names, each one of ``valid`` (``parse_names("pca,fixed", PLANNERS)``);
    ``all`` stands for every valid name, in their order."""
    names = _split(text, f"empty {name} list {text!r}; valid: {', '.join(valid)}")
    names = [v for n in names for v in (list(valid) if n == "all" else [n])]
    for n in names:
        if n not in valid:
            close = difflib.get_close_matches(n, list(valid), n=2)
            hint = f" (did you mean {', '.join(repr(c) for c in close)}?)" if close else ""
            raise ConfigError(f"unknown {name} '{n}'{hint}; valid: {', '.join(valid)}")
    return tuple(dict.fromkeys(names))


def canonical_object(name: str) -> str:
    """The name an object is stored under: its catalogue name (``bowl`` -> ``024_bowl``) or the
    absolute path of a mesh file. Unknown names raise ``UnknownObjectError``."""
    spec = resolve_object(name)
    return str(spec.path) if spec.source == "file" else spec.name


def parse_objects(text: str) -> tuple[str, ...]:
    """Objects from ``"report"`` (the report's five), ``"ycb"`` (every YCB catalogue entry),
    ``"ycb-other"`` (the YCB entries other than the report's five: objects no constant was
    tuned on) or ``"NAME,NAME,..."`` (names, aliases, mesh paths; may be mixed with the sets);
    a folder stands for the mesh files in it and a pattern (``*``, ``?``, ``[``) for the mesh
    files it matches, each in name order."""
    valid = (
        "'report', 'ycb', 'ycb-other', catalogue names, mesh paths, folders of meshes or patterns"
        " (see `viewgrasp objects`)"
    )
    out: list[str] = []
    for token in _split(text, f"empty object list {text!r}; valid: {valid}"):
        meshes = _mesh_files(token)
        if meshes is not None:
            out.extend(canonical_object(str(m)) for m in meshes)
        elif token in ("report", "ycb", "ycb-other"):
            report = [canonical_object(n) for n in REPORT_OBJECTS]
            ycb = [n for n, spec in catalogue().items() if spec.source == "ycb"]
            if token == "report":
                out.extend(report)
            else:
                out.extend(n for n in ycb if token == "ycb" or n not in report)
        else:
            try:
                out.append(canonical_object(token))
            except UnknownObjectError as exc:
                comma = ""
                if "," in text and any(c in text for c in "/\\."):
                    comma = (
                        "; commas separate objects: a file whose name holds a comma is given"
                        " by its folder or a pattern (parts/ring*v2.stl)"
                    )
                raise UnknownObjectError(
                    f"{exc}, or a set: report, ycb, ycb-other{comma}"
                ) from None
    return tuple(dict.fromkeys(out))


def _mesh_files(token: str) -> list[Path] | None:
    """The mesh files a folder holds or a pattern matches, in name order (an error when none
    does); None when ``token`` is neither (a name or a file)."""
    path = Path(token).expanduser()
    suffixes = "/".join(MESH_SUFFIXES)
    if token.endswith(("/", os.sep)) and not path.is_dir():
        raise MeshError(f"folder '{token}' does not exist")
    if path.is_dir():
        # Not the hidden files (macOS's ._NAME resource forks, editors' backups).
        found = sorted(p for p in path.iterdir() if _is_mesh(p) and not p.name.startswith("."))
        if not found:
            raise MeshError(f"folder '{token}' holds no mesh file ({suffixes})")
        return found
    if any(c in token for c in "*?["):
        found = sorted(p for p in (Path(g) for g in glob.glob(str(path))) if _is_mesh(p))
        if not found:
            raise MeshError(f"pattern '{token}' matches no mesh file ({suffixes})")
        return found
    return None


def _is_mesh(path: Path) -> bool:
    return path.is_file() and path.suffix.lower() in MESH_SUFFIXES


@dataclass(frozen=True)
class BenchmarkSettings:
    """What every episode of a benchmark shares; part of each result's key (``hash``).

    Attributes:
        max_views: depth images allowed per episode (seed: 10).
        detector: grasp detector name (``report``, ``antipodal2``, ``antipodal``).
        settle: let each object fall to rest in physics before the first view.
        noise: add the D400 depth noise.
        verify: check each grasp on the true mesh and lift it in physics (~1 s per grasp).
        step_deg: planner step on the view sphere [deg].
        radius_m: view sphere radius [m].
        robot: camera motion, ``panda`` (the arm) or ``free`` (a free-flying camera).
        quantise: ``EpisodeConfig.quantise``; a folder written before it existed holds float
            episodes and is refused (its settings lack it).
        stable_views: ``EpisodeConfig.stable_views``, the stop rule; left out of the settings'
            dict (and hash) at its default 1, so folders written before it existed resume.
        physics_shape: ``EpisodeConfig.physics_shape``; left out at its default ``vhacd`` too.
    """

    max_views: int = 10
    detector: str = str(_EPISODE_DEFAULTS["detector"])
    settle: bool = True
    noise: bool = True
    verify: bool = False
    step_deg: float = float(_EPISODE_DEFAULTS["step_deg"])  # type: ignore[arg-type]
    radius_m: float = float(_EPISODE_DEFAULTS["radius_m"])  # type: ignore[arg-type]
    robot: str = str(_EPISODE_DEFAULTS["robot"])
    quantise: bool = True
    stable_views: int = 1
    physics_shape: str = DEFAULT_SHAPE

    def __post_init__(self) -> None:
        for flag in ("settle", "noise", "verify", "quantise"):
            if not isinstance(getattr(self, flag), bool):
                raise ConfigError(f"{flag} must be True or False, got {getattr(self, flag)!r}")
        for key in ("step_deg", "radius_m"):
            value = getattr(self, key)
            ok = isinstance(value, int | float) and not isinstance(value, bool)
            if not (ok and math.isfinite(value) and value > 0):
                raise ConfigError(f"{key} must be a positive finite number, got {value!r}")
            object.__setattr__(self, key, float(value))  # 10 and 10.0 hash alike
        self.episode_config(REPORT_OBJECTS[0], 0, "pca", 0)  # checks max_views and detector

    def episode_config(self, object: str, pose: int, planner: str, seed: int) -> EpisodeConfig:
        """The ``EpisodeConfig`` of one grid cell (``ConfigError`` for bad values)."""
        return EpisodeConfig(
            object=object, pose=pose, planner=planner, seed=seed, max_views=self.max_views,
            noise=self.noise, detector=self.detector, settle=self.settle,
            radius_m=self.radius_m, step_deg=self.step_deg, robot=self.robot,
            quantise=self.quantise, stable_views=self.stable_views,
            physics_shape=self.physics_shape,
        )  # fmt: skip

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready dict of every setting (``BenchmarkSettings(**d)`` reads it back)."""
        return without_later_defaults(dataclasses.asdict(self))

    @property
    def hash(self) -> str:
        """16 hex digits of SHA-256 over the sorted JSON of ``to_dict``; stable across runs."""
        text = json.dumps(self.to_dict(), sort_keys=True, separators=(",", ":"))
        return hashlib.sha256(text.encode()).hexdigest()[:16]


class EpisodeKey(NamedTuple):
    """One cell of the grid; with the settings hash, the primary key of a result row."""

    object: str
    pose: int
    planner: str
    seed: int


def build_grid(
    objects: Sequence[str],
    poses: Sequence[int],
    planners: Sequence[str],
    seeds: Sequence[int],
    settings: BenchmarkSettings,
) -> list[EpisodeKey]:
    """objects x poses x planners x seeds (repeats dropped), every cell checked as an
    ``EpisodeConfig``; objects under their ``canonical_object`` names."""
    axes = {"objects": objects, "poses": poses, "planners": planners, "seeds": seeds}
    if empty := [k for k, v in axes.items() if not v]:
        raise ConfigError(f"the grid is empty: no {' or '.join(empty)} given")
    for planner in planners:
        parse_names(planner, PLANNERS)
    names = [canonical_object(o) for o in objects]
    unique = (
        dict.fromkeys(names),
        dict.fromkeys(poses),
        dict.fromkeys(planners),
        dict.fromkeys(seeds),
    )
    grid = [EpisodeKey(*cell) for cell in itertools.product(*unique)]
    for key in grid:
        settings.episode_config(*key)
    return grid


def run_job(job: dict[str, Any]) -> dict[str, Any]:
    """Run one episode, in any process. ``job``: object, pose, planner, seed and ``settings``
    (``BenchmarkSettings.to_dict``). Returns the key, ``status`` (``ok``/``error``),
    ``episode_json`` and ``cloud_npz`` (the fused cloud file's bytes) or ``traceback``, and
    ``wall_time_s``; never raises for a failing episode."""
    start = time.perf_counter()
    out: dict[str, Any] = {k: job[k] for k in EpisodeKey._fields}
    try:
        settings = BenchmarkSettings(**job["settings"])
        result = run_episode(settings.episode_config(*EpisodeKey(**out)))
        if settings.verify:
            result = verify_episode(result, lift=True)
        out.update(status="ok", episode_json=json.dumps(result.to_dict()), traceback=None)
        out["cloud_npz"] = result.cloud_npz_bytes()
    except Exception:
        out.update(status="error", episode_json=None, traceback=traceback.format_exc())
    return {**out, "wall_time_s": time.perf_counter() - start}


def _watch_parent(parent_pid: int) -> None:
    """Pool-worker initializer: exit as soon as the main process is gone (e.g. SIGKILL)."""

    def watch() -> None:
        while os.getppid() == parent_pid:
            time.sleep(0.5)
        os._exit(1)

    threading.Thread(target=watch, daemon=True).start()


@contextlib.contextmanager
def _environ(values: dict[str, str]) -> Iterator[None]:
    """Set environment variables for the processes started inside the block."""
    saved = {k: os.environ.get(k) for k in values}
    os.environ.update(values)
    try:
        yield
    finally:
        for k, v in saved.items():
            os.environ.pop(k) if v is None else os.environ.update({k: v})


@contextlib.contextmanager
def worker_pool(workers: int) -> Iterator[ProcessPoolExecutor]:
    """A pool of ``workers`` spawned single-threaded processes (``WORKER_ENV``), each exiting
    as soon as the main process is gone: what the benchmark scripts run their jobs in, so that
    their numbers do not depend on the worker count or the machine's load (a forked worker would
    inherit the main process's threads; with several, OpenBLAS is not run-to-run deterministic).
    Submit the jobs inside the block: a worker starts when a job is submitted, with the block's
    environment."""
    with _environ(WORKER_ENV), _spawned_pool(workers) as pool:
        yield pool


def _spawned_pool(workers: int) -> ProcessPoolExecutor:
    """A pool of ``workers`` spawned processes (no fork after Open3D/OpenMP threads exist), each
    exiting as soon as the main process is gone; they take the environment of their ``submit``."""
    ctx = multiprocessing.get_context("spawn")
    return ProcessPoolExecutor(workers, ctx, _watch_parent, (os.getpid(),))


def _check_mesh_digests(store: _Store, objects: Collection[str]) -> None:
    """Refuse to add episodes of a mesh file whose content changed since the folder's stored
    episodes of it ran (a re-scan saved under the same name): the two would be pooled as one
    object."""
    from ..sim.objects import file_digest

    files = [name for name in objects if Path(name).suffix and Path(name).is_file()]
    for name, digests in sorted(store.object_digests(files).items()):
        now = file_digest(name)
        if digests != {now}:
            then = ", ".join(f"{d[:12]}..." for d in sorted(digests))
            raise BenchmarkError(
                f"the mesh file '{name}' has changed since this folder's episodes of it ran"
                f" (SHA-256 {then} then, {now[:12]}... now): its new episodes would be pooled"
                " with the old ones as one object; restore the file, or benchmark it into"
                " another --out"
            )


def _stored_grid(path: Path) -> dict[str, list[Any]]:
    """The ``grid`` of a folder's ``benchmark.json``, or {} when it has none readable."""
    try:
        grid = json.loads(path.read_text()).get("grid", {})
    except (OSError, ValueError, AttributeError):
        return {}
    if not isinstance(grid, dict):
        return {}
    return {k: list(v) for k, v in grid.items() if isinstance(v, list)}


def _pool_results(jobs: list[dict[str, Any]], workers: int) -> _Results:
    """Results as they finish, from a pool of spawned single-threaded processes (a worker is
    started by each ``submit`` until there are ``workers``)."""
    if not jobs:
        return
    with _environ(WORKER_ENV):
        pool = _spawned_pool(min(workers, len(jobs)))
        futures = [pool.submit(run_job, job) for job in jobs]
    completed = False
    try:
        for future in as_completed(futures):
            try:
                result = future.result()
            except BrokenProcessPool as exc:
                raise BenchmarkError(
                    "a worker process died (out of memory, or a crash in a native library);"
                    " finished episodes are stored: run again with --resume"
                ) from exc
            yield result
        completed = True
    finally:
        if not completed:
            # Interrupted (Ctrl-C) or failed: the episodes in flight are not waited for (up to
            # a verified episode's ~10 s); none of them is stored, so --resume runs them again.
            for process in list((getattr(pool, "_processes", None) or {}).values()):
                with contextlib.suppress(Exception):
                    process.terminate()
        pool.shutdown(wait=completed, cancel_futures=True)


def _ray_results(jobs: list[dict[str, Any]], address: str | None) -> _Results:
    """Results as they finish, from one Ray task per job (on the Ray instance of this process,
    else ``ray.init(address=address)``; a new local instance when ``address`` is None)."""
    try:
        import ray
    except ImportError:
        raise BenchmarkError(
            "backend 'ray' needs Ray, which is not installed: pip install 'viewgrasp[ray]';"
            " or use the default backend 'process'"
        ) from None
    started = not ray.is_initialized()
    try:
        if started:
            options: dict[str, Any] = {} if address else {"include_dashboard": False}
            ray.init(address=address, **options)
    except Exception as exc:
        where = f"the Ray cluster at {address!r}" if address else "a local Ray instance"
        raise BenchmarkError(f"cannot start or reach {where}: {exc}") from exc
    try:
        task = ray.remote(num_cpus=1, runtime_env={"env_vars": WORKER_ENV})(run_job)
        pending = {task.remote(job): job for job in jobs}
        while pending:  # all the finished tasks every 0.2 s (one wait per task is O(n^2))
            ready, _ = ray.wait(list(pending), num_returns=len(pending), timeout=0.2)
            for ref in ready:
                job = pending.pop(ref)
                try:
                    result = ray.get(ref)
                except Exception as exc:  # the task's process died, or Ray gave up on it
                    tb = "".join(traceback.format_exception(exc))
                    result = {**job, "status": "error", "traceback": tb, "wall_time_s": None}
                yield result
    finally:
        if started:
            ray.shutdown()


class _Store:
    """``results.sqlite``: WAL journal, full sync, one transaction per finished episode."""

    def __init__(self, folder: Path) -> None:
        self.folder = folder
        with io_errors(folder):
            self.con = sqlite3.connect(folder / "results.sqlite", timeout=30.0)
            self.con.execute("PRAGMA journal_mode=WAL")
            self.con.execute("PRAGMA synchronous=FULL")
            with self.con:
                self.con.execute(_TABLE_SQL)
                have = {row[1] for row in self.con.execute("PRAGMA table_info(episodes)")}
                for name, kind in _ADDED_COLUMNS.items():
                    if name not in have:
                        self.con.execute(f"ALTER TABLE episodes ADD COLUMN {name} {kind}")

    def keys(self, settings_hash: str, *, errors: bool = True) -> set[EpisodeKey]:
        """Keys of the stored rows of these settings (with or without the error rows)."""
        sql = "SELECT object, pose, planner, seed FROM episodes WHERE settings_hash = ?"
        with io_errors(self.folder):
            rows = self.con.execute(sql + ("" if errors else " AND status = 'ok'"), [settings_hash])
            return {EpisodeKey(*r) for r in rows}

    def object_digests(self, objects: Collection[str]) -> dict[str, set[str]]:
        """The mesh file's SHA-256s each of ``objects`` had when its stored episodes ran
        (objects without a stored episode, or not files, are left out)."""
        sql = (
            f"SELECT DISTINCT {RECORD_SHA256_SQL} FROM episodes"
            " WHERE object = ? AND status = 'ok' AND episode_json IS NOT NULL"
        )
        out: dict[str, set[str]] = {}
        with io_errors(self.folder):
            for name in objects:
                digests = {d for (d,) in self.con.execute(sql, [name]) if d}
                if digests:
                    out[name] = digests
        return out

    def errors(self) -> list[tuple[EpisodeKey, str]]:
        """The episodes that raised, with their tracebacks, in the order they finished."""
        with self.con:
            rows = self.con.execute(
                "SELECT object, pose, planner, seed, traceback FROM episodes"
                " WHERE status = 'error' ORDER BY finished_at"
            ).fetchall()
        return [(EpisodeKey(o, int(p), pl, int(s)), tb or "") for o, p, pl, s, tb in rows]

    def insert(self, row: dict[str, Any]) -> None:
        """Commit one row (replacing an earlier error row of the same key)."""
        sql = f"INSERT OR REPLACE INTO episodes ({', '.join(_COLUMNS)}) VALUES"
        with io_errors(self.folder), self.con:
            self.con.execute(
                f"{sql} ({', '.join('?' * len(_COLUMNS))})", list(map(row.get, _COLUMNS))
            )

    def close(self) -> None:
        self.con.close()


def _check_folder(
    folder: Path, store: _Store, settings: BenchmarkSettings, resume: bool, other_code: bool
) -> None:
    """Refuse a folder of other settings (naming them), of these settings with results but
    without ``resume``, or whose episodes other code ran (``source_digest``) unless
    ``other_code``."""
    meta = read_meta(folder)
    old, new = meta.get("settings"), settings.to_dict()
    if old is not None and (diffs := settings_differences(old, new, asked="asked")):
        raise BenchmarkError(
            f"'{folder}' holds a benchmark with other settings ({'; '.join(diffs)}); use"
            " another --out folder, or resume with the folder's settings"
        )
    if (done := len(store.keys(settings.hash))) and not resume:
        raise BenchmarkError(
            f"'{folder}' already holds {done} finished episode(s) of this benchmark; pass"
            " --resume (run_benchmark(resume=True) from Python) to run only the missing ones, or"
            " use another --out folder"
        )
    ran_by, this = meta.get("source"), source_digest()
    if done and ran_by is not None and ran_by != this and not other_code:
        raise BenchmarkError(
            f"'{folder}' holds {done} episode(s) run by other code (source {ran_by}; this is"
            f" {this}): resumed, its numbers would mix the two. Use another --out folder, or"
            " pass --resume-other-code (other_code=True) if the change cannot move a result"
        )


def _store_result(store: _Store, folder: Path, result: dict[str, Any], hash: str) -> dict[str, Any]:
    """Store one job's result: the episode JSON file first, then its row (committed)."""
    row = {**result, "settings_hash": hash, "success": 0, "stop_reason": "error"}
    row["finished_at"] = datetime.now(UTC).isoformat(timespec="milliseconds")
    if result["status"] == "ok":
        episode = EpisodeResult.from_dict(json.loads(result["episode_json"]))
        with io_errors(folder):
            path = episode.write_json(folder / "episodes")
            if result.get("cloud_npz"):
                write_bytes_atomic(cloud_path(path), result["cloud_npz"])
        totals = [v.timings_ms.get("total", 0.0) for v in episode.view_records]
        row.update(success=int(episode.success), views=episode.views, ms_per_view=mean(totals))
        row.update(motion_columns(episode))
        row["stop_reason"] = episode.stop_reason
        for k in ("grasp_verified", "grasp_lifted"):
            row[k] = None if getattr(episode, k) is None else int(getattr(episode, k))
    store.insert(row)
    return row


@dataclass(frozen=True)
class Progress:
    """Where a run stands: ``done`` of ``total`` episodes (counting those found in the folder),
    ``errors`` in this run, ``rate_per_s`` episodes per second, ``eta_s`` seconds left."""

    done: int
    total: int
    errors: int
    rate_per_s: float
    eta_s: float
    last: str

    def line(self) -> str:
        """``[12/100] 024_bowl pose 3 pca seed 0: DONE after 1 view(s) | 0.85 episodes/s, ...``"""
        if math.isfinite(self.eta_s):
            minutes, seconds = divmod(max(0, round(self.eta_s)), 60)  # never "3 min 60 s"
            eta = f"{minutes} min {seconds:02d} s"
        else:
            eta = "an unknown time"
        errors = f", {self.errors} error(s)" if self.errors else ""
        rate = f"{self.rate_per_s:.2f} episodes/s, {eta} left{errors}"
        return f"[{self.done}/{self.total}] {self.last} | {rate}"


def run_benchmark(
    out_dir: str | os.PathLike[str],
    *,
    objects: Sequence[str],
    poses: Sequence[int],
    planners: Sequence[str],
    seeds: Sequence[int],
    settings: BenchmarkSettings | None = None,
    workers: int | None = None,
    resume: bool = False,
    retry_errors: bool = False,
    other_code: bool = False,
    backend: Backend = "process",
    address: str | None = None,
    quiet: bool = False,
    progress: Callable[[Progress], None] | None = None,
) -> Summary:
    """Run the grid objects x poses x planners x seeds into ``out_dir``; returns
    ``write_summary(out_dir)``. Episodes run in spawned single-threaded processes (``WORKER_ENV``),
    so a script that calls this needs the ``if __name__ == "__main__":`` guard.

    Args:
        objects, poses, planners, seeds: the grid (see the ``parse_*`` functions).
        settings: what all episodes share (default: the report's).
        workers: local processes (default ``os.cpu_count()``); Ray schedules one task per
            episode on its cluster.
        resume: run only the cells without a stored row (needed when the folder has some);
            ``retry_errors``: the cells stored as errors too; ``other_code``: also when the
            folder's episodes were run by other code (its ``benchmark.json`` ``source``, the
            ``source_digest`` of the code that ran it last; refused otherwise).
        backend: ``process`` or ``ray`` (``address``: the cluster; None: the Ray instance of
            this process, or a new local one).
        quiet: no progress lines on stderr; ``progress`` is called after every episode anyway.

    Raises:
        ConfigError: bad grid or settings (nothing written).
        BenchmarkError: folder of other settings, or with results and no ``resume``;
            unwritable or full folder (finished episodes stay stored); Ray missing.
    """
    settings = settings or BenchmarkSettings()
    if workers is not None and (type(workers) is not int or workers < 1):
        raise ConfigError(f"workers must be a whole number >= 1, got {workers!r}")
    if backend not in ("process", "ray"):
        raise ConfigError(f"unknown backend '{backend}'; valid: process, ray")
    grid = build_grid(objects, poses, planners, seeds, settings)
    folder, start = Path(out_dir), time.perf_counter()
    with io_errors(folder):
        (folder / "episodes").mkdir(parents=True, exist_ok=True)
    with contextlib.closing(_Store(folder)) as store:
        _check_folder(folder, store, settings, resume, other_code)
        done = store.keys(settings.hash, errors=not retry_errors)
        _check_mesh_digests(store, {k.object for k in grid if k not in done})  # those to run
        # The grid the folder holds: a resume with a smaller grid adds to it, never shrinks it.
        before = _stored_grid(folder / "benchmark.json") if resume else {}
        axes = {
            f"{a}s": list(dict.fromkeys([*before.get(f"{a}s", []), *(getattr(k, a) for k in grid)]))
            for a in EpisodeKey._fields
        }  # fmt: skip
        meta = {"schema": 1, "settings": settings.to_dict(), "settings_hash": settings.hash}
        meta["source"] = source_digest()  # the code of the episodes run from now on
        write_text_atomic(folder / "benchmark.json", json.dumps({**meta, "grid": axes}, indent=1))
        for stale in (folder / "episodes").glob(".tmp-*"):  # left by a killed write
            stale.unlink(missing_ok=True)
        # Error rows of this grid a plain --resume keeps as they are (said at the end).
        kept = len(set(grid) & (done - store.keys(settings.hash, errors=False)))
        jobs = [{**k._asdict(), "settings": settings.to_dict()} for k in grid if k not in done]
        labels = object_labels(k.object for k in grid)
        skipped, ran, errors = len(grid) - len(jobs), 0, 0
        if backend == "ray":
            results = _ray_results(jobs, address)
        else:
            results = _pool_results(jobs, workers or os.cpu_count() or 1)
        with contextlib.closing(results):
            for result in results:
                row = _store_result(store, folder, result, settings.hash)
                ran, errors = ran + 1, errors + (row["status"] == "error")
                rate = ran / max(time.perf_counter() - start, 1e-9)
                if row["status"] == "error":
                    outcome = f"ERROR {error_line(row.get('traceback'))}"
                else:
                    outcome = "DONE" if row["success"] else f"FAILED({row['stop_reason']})"
                    outcome += f" after {row['views']} view(s)"
                what = f"{labels[row['object']]} pose {row['pose']} {row['planner']}"
                what += f" seed {row['seed']}: {outcome}"
                state = Progress(
                    skipped + ran, len(grid), errors, rate, (len(jobs) - ran) / rate, what
                )
                if progress is not None:
                    progress(state)
                if not quiet:
                    print(state.line(), file=sys.stderr, flush=True)
    if errors:
        print(
            f"{errors} episode(s) raised (each one's error above): `viewgrasp summary {folder}"
            " --errors` prints their tracebacks; fix the cause, then `--resume --retry-errors`"
            " runs them again",
            file=sys.stderr,
        )
    if kept and not quiet:
        print(
            f"{kept} stored episode(s) of this grid raised and were not run again:"
            " `--resume --retry-errors` runs them",
            file=sys.stderr,
        )
    return write_summary(folder)


def error_line(traceback_text: str | None) -> str:
    """The last line of a stored traceback: the exception and its message."""
    lines = [line for line in (traceback_text or "").splitlines() if line.strip()]
    return lines[-1].strip() if lines else "(no traceback)"


def stored_errors(out_dir: str | os.PathLike[str]) -> list[tuple[EpisodeKey, str]]:
    """The episodes of a benchmark folder that raised, with their tracebacks."""
    folder = Path(out_dir)
    results_file(folder)  # a folder without results is an error, not a new empty store
    with contextlib.closing(_Store(folder)) as store:
        return store.errors()
