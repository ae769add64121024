"""Import PyBullet without its "pybullet build time: ..." banner.

The C library writes the banner to standard error when it is imported, so it is silenced at
the file-descriptor level for the import only. viewgrasp imports PyBullet through here:
``from ._pybullet import pybullet``.
"""

from __future__ import annotations

import importlib
import os
import sys
from typing import Any


def _import_quietly() -> Any:
    if "pybullet" in sys.modules:
        return sys.modules["pybullet"]
    sys.stderr.flush()
    saved = os.dup(2)
    try:
        with open(os.devnull, "w") as devnull:
            os.dup2(devnull.fileno(), 2)
            return importlib.import_module("pybullet")
    finally:
        os.dup2(saved, 2)
        os.close(saved)


pybullet: Any = _import_quietly()

__all__ = ["pybullet"]
