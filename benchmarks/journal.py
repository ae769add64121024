"""A killed benchmark script's finished jobs, kept so that a new run with the same settings goes
on where it stopped: ``PATH`` holds the run's settings on its first line, then one JSON record
per finished job, each appended and flushed at once (detectors.py, feasibility.py). The settings
line also holds the code's ``source_digest``: a journal of other code is not reused."""

from __future__ import annotations

import json
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import Any, TextIO

from viewgrasp._version import source_digest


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
def appending(path: Path, settings: dict[str, Any], *, new: bool) -> Iterator[TextIO]:
    """The journal open for appending; a ``new`` one starts with its settings line."""
    with open(path, "a") as fh:
        if new:
            fh.write(json.dumps({"settings": _keyed(settings)}) + "\n")
        yield fh


def append(fh: TextIO, record: Any) -> None:
    """One finished job's record, on disk at once (a killed run keeps it)."""
    fh.write(json.dumps(record) + "\n")
    fh.flush()
