"""The package version, in one place (``pyproject.toml`` reads it too); a digest of the source."""

from __future__ import annotations

import functools
import hashlib
from pathlib import Path

__version__ = "0.1.0"


def source_digest() -> str:
    """16 hex digits of SHA-256 over the package's own ``.py`` files (relative path and bytes,
    in sorted order): which code ran an episode, also for an install without git. A benchmark
    folder records it, so that a resumed run does not mix episodes of other code with this
    code's (their rest poses, views or outcomes can differ) without being told."""
    return _digest_of(Path(__file__).resolve().parent)


@functools.cache
def _digest_of(root: Path) -> str:
    digest = hashlib.sha256()
    for path in sorted(root.rglob("*.py")):
        digest.update(path.relative_to(root).as_posix().encode() + b"\0")
        digest.update(path.read_bytes() + b"\0")
    return digest.hexdigest()[:16]
