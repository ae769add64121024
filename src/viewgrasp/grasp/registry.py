"""The grasp detectors by name, and variants of the antipodal detector by options in the name.

``antipodal-OPT[-OPT...]`` is the antipodal detector with options changed, for ablations and to
reproduce results measured with an earlier default (``antipodal-minw0-noload`` is the default
before its width and load checks):

- ``nomap``: collisions against the seen points only, not the map;
- ``noseat``: no check on the seen points that the flat pads seat;
- ``noload`` / ``load`` / ``loadRHO``: the load check off / on / on with density prior RHO kg/m^3;
- ``muX``: friction coefficient X assumed by the detector;
- ``minwMM``: no grasp narrower than MM millimetres.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable
from typing import Any, Final

from .._errors import ConfigError
from .antipodal import AntipodalDetector, AntipodalDetectorConfig
from .base import GraspDetector
from .report import ReportDetector

#: Detector name -> factory. ``report`` is the report's 300 deg rule; ``antipodal`` the
#: friction-cone detector with smoothed normals, contact patches, the map and the load check.
DETECTORS: Final[dict[str, Callable[[], GraspDetector]]] = {
    "report": ReportDetector,
    "antipodal": AntipodalDetector,
}

#: The detector of ``run``, ``benchmark`` and ``Explorer`` when none is named: the one whose
#: grasps hold (README, "Grasp truth"); ``report`` is the report's rule as written.
DEFAULT_DETECTOR: Final = "antipodal"
#: What ``Grasp.quality_deg`` holds for each detector, for printing.
QUALITY_UNITS: Final[dict[str, str]] = {"report": "deg", "antipodal": "score 0-1"}
#: The options of ``antipodal-OPT`` names (module doc).
ANTIPODAL_OPTIONS: Final = ("nomap", "noseat", "noload", "load", "loadRHO", "muX", "minwMM")


def base_detector(name: str) -> str:
    """The detector a name is a variant of (``antipodal-noseat`` -> ``antipodal``)."""
    return name.split("-", 1)[0]


def _antipodal_changes(options: str) -> dict[str, Any]:
    """``AntipodalDetectorConfig`` fields set by the ``-`` separated options of a name."""
    base = AntipodalDetectorConfig()
    changes: dict[str, Any] = {}
    for option in options.split("-"):
        try:
            if option == "nomap":
                changes["use_map"] = False
            elif option == "noseat":
                changes["check_seat"] = False
            elif option == "noload":
                changes["check_load"] = False
            elif option.startswith("load"):
                changes["check_load"] = True
                if option != "load":
                    rho = float(option.removeprefix("load"))
                    changes["load"] = dataclasses.replace(base.load, density_prior_kg_m3=rho)
            elif option.startswith("mu"):
                changes["friction_coef"] = float(option.removeprefix("mu"))
            elif option.startswith("minw"):
                changes["min_width_m"] = float(option.removeprefix("minw")) / 1000.0
            else:
                raise ValueError(option)
        except ValueError:
            raise ConfigError(
                f"unknown antipodal detector option '{option}'; valid:"
                f" {', '.join(ANTIPODAL_OPTIONS)} (e.g. antipodal-noseat-mu0.35)"
            ) from None
    return changes


def make_detector(name: str) -> GraspDetector:
    """A grasp detector by name: ``report``, ``antipodal`` or ``antipodal-OPT[-OPT...]``.

    Raises:
        ConfigError: an unknown name or option, or an option value out of range.
    """
    if name in DETECTORS:
        return DETECTORS[name]()
    base, _, options = name.partition("-")
    if base != "antipodal" or not options:
        raise ConfigError(
            f"unknown detector '{name}'; valid: {', '.join(DETECTORS)}, or"
            f" antipodal-OPT[-OPT...] with OPT in {', '.join(ANTIPODAL_OPTIONS)}"
        )
    config = AntipodalDetectorConfig(**_antipodal_changes(options))
    return AntipodalDetector(config, name=name)


def check_detector_name(name: str) -> None:
    """Raise ``ConfigError`` unless ``make_detector(name)`` would work."""
    make_detector(name)
