"""A killed benchmark script's finished jobs, kept so that a new run with the same settings goes
on where it stopped: ``PATH`` holds the run's settings on its first line, then one JSON record
per finished job, each appended and flushed at once (detectors.py, feasibility.py,
grasp_search.py, all through ``run_pool``). The settings
line also holds the code's ``source_digest``: a journal of other code is not reused."""

from __future__ import annotations

import json
import sys
from collections.abc import Callable, Hashable, Iterator, Sequence
from contextlib import contextmanager, nullcontext
from pathlib import Path
from typing import Any, TextIO

from viewgrasp._version import source_digest
from viewgrasp.bench.grid import worker_pool


def _keyed(settings: dict[str, Any]) -> dict[str, Any]:
    return {**settings, "source": source_digest()}


def finished(path: Path, settings: dict[str, Any]) -> list[Any] | str:
    """The records of a killed run with these ``settings`` (none when there is no journal), or
    a sentence saying why that journal cannot be reused."""
    if not path.exists():
        return []
    settings = _keyed(settings)
    with open(path) as fh:
        lines = [json.loads(line) for line in fh if line.strip()]
    if not lines or lines[0] != {"settings": settings}:
        theirs = lines[0].get("settings") if lines else None
        return (f"{path} holds a killed run with other settings ({theirs}, here {settings}):"
                " run with those (and that code) to finish it, or delete the file")  # fmt: skip
    return lines[1:]


@contextmanager
def appending(path: Path, settings: dict[str, Any]) -> Iterator[TextIO]:
    """The journal open for appending; one not begun yet starts with its settings line (one
    begun holds it already, even when its run was killed before its first job finished)."""
    begun = path.exists() and path.stat().st_size > 0
    with open(path, "a") as fh:
        if not begun:
            fh.write(json.dumps({"settings": _keyed(settings)}) + "\n")
        yield fh


def append(fh: TextIO, record: Any) -> None:
    """One finished job's record, on disk at once (a killed run keeps it)."""
    fh.write(json.dumps(record) + "\n")
    fh.flush()


def run_pool(
    path: Path | None,
    settings: dict[str, Any],
    jobs: Sequence[Any],
    work: Callable[[Any], Any],
    *,
    key: Callable[[Any], Hashable],
    job_key: Callable[[Any], Hashable],
    workers: int,
    describe: Callable[[Any], str],
) -> list[Any] | str:
    """Every job's record, in the order of ``jobs``: those of a killed run with these settings
    read back from the journal at ``path``, the rest computed by ``work`` in a pool of
    ``workers`` spawned single-threaded processes (``viewgrasp.bench.grid.worker_pool``, as the
    benchmark's: the records do not depend on the worker count or the machine's load), each
    appended at once and printed (``[i/n] describe(record)``) to stderr. ``path`` None: no
    journal. The caller removes the journal once it has written what it
    makes of the records. A sentence instead when the journal holds another run
    (``finished``)."""
    records = finished(path, settings) if path is not None else []
    if isinstance(records, str):
        return records
    done = {key(r): r for r in records}
    todo = [j for j in jobs if job_key(j) not in done]
    if done:
        print(f"resuming: {len(jobs) - len(todo)} of {len(jobs)} jobs read from {path}",
              file=sys.stderr)  # fmt: skip
    log = appending(path, settings) if path is not None else nullcontext()
    with worker_pool(workers) as pool, log as fh:
        for i, record in enumerate(pool.map(work, todo), len(jobs) - len(todo) + 1):
            if fh is not None:
                append(fh, record)
            done[key(record)] = record
            print(f"[{i}/{len(jobs)}] {describe(record)}", file=sys.stderr, flush=True)
    return [done[job_key(j)] for j in jobs]
