"""An episode's page and its PNG, side by side with the episode JSON (``viewgrasp show``).
"""

from __future__ import annotations

import os
from pathlib import Path

from .page import write_episode_page


def write_episode_report(episode_json: str | os.PathLike[str]) -> tuple[Path, Path]:
    """The page and the snapshot of an episode, beside its JSON: ``(<stem>.html, <stem>.png)``."""
    from .snapshot import write_episode_snapshot

    return write_episode_page(episode_json), write_episode_snapshot(episode_json)

