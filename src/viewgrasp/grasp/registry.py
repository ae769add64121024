"""The grasp detectors by name.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Final

from .._errors import ConfigError
from .antipodal import AntipodalDetector
from .base import GraspDetector
from .report import ReportDetector

#: Detector name -> factory. ``report`` is the report's 300 deg rule (the default);
#: ``antipodal`` the friction-cone detector with smoothed normals and contact patches.
DETECTORS: Final[dict[str, Callable[[], GraspDetector]]] = {
    "report": ReportDetector,
    "antipodal": AntipodalDetector,
}


#: What ``Grasp.quality_deg`` holds for each detector, for printing.
#: The detector of ``run``, ``benchmark`` and ``Explorer`` when none is named: the one whose
#: grasps hold (README, "Grasp truth"); ``report`` is the report's rule as written.
DEFAULT_DETECTOR: Final = "antipodal"
QUALITY_UNITS: Final[dict[str, str]] = {"report": "deg", "antipodal": "score 0-1"}


def make_detector(name: str) -> GraspDetector:
    """A grasp detector by name."""
    if name not in DETECTORS:
        raise ConfigError(f"unknown detector '{name}'; valid: {', '.join(DETECTORS)}")
    return DETECTORS[name]()

