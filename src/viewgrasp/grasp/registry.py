"""The grasp detectors by name, and variants of the antipodal detectors by options in the name.

- ``report``: the report's 300 deg rule, as written;
- ``antipodal2-tips6-smooth10-flatlast8-edge20-thinlast-patches256`` (the default, since
  2026-12-25): the default before with the pads of 256 pairs measured, not 64 (``patchesN``
  below; README, "How many pairs get their pads measured" and "Three seeds": on the 73
  unnamed objects, three seeds, 1,549 holds of 2,190 against 1,527, 23 episodes holding only
  with it and 1 only without, at 91.3 % precision against 91.6 % and the same cost per view);
- ``antipodal2-tips6-smooth10-flatlast8-edge20-thinlast`` (the default of late 2026-12-24):
  ``antipodal2-tips6-smooth10`` with walls under its 1 cm width floor pinched after every wider
  pair (``thinlast``) and, as a last resort, pairs across the footprint of a flat object whose
  walls are seen and whose top by them is level (``flatlast8``, ``edge20``; docs/experiments.md,
  "The thin pinches and the flat last resort together": on the 73 unnamed objects, three seeds,
  1,527 holds of 2,190 against 1,386 at 91.6 % precision, judged with the best seat line);
- ``antipodal2-tips6-smooth10``: ``antipodal2-tips6`` with the normals smoothed over 10 mm, not
  15 (``smoothMM`` below: on the 73 unnamed objects, two seeds, 915 holds of 1,460 against 891,
  0.32 views fewer to a holding grasp, at the same cost per view); the default of 2026-12-24;
- ``antipodal2-tips6``: ``antipodal2`` with fingertip grasps, the hand held back up to 6 mm
  where every approach of a pair reaches the table (``tipsMM`` below; docs/experiments.md,
  "Fingertip grasps in the detector"); the default before 10 mm normals;
- ``antipodal2``: the friction-cone detector with smoothed normals, finger-pad
  patches, the map, the seat, width and load checks; a patch needs half its normals in the cone
  (``min_patch_in_cone`` 0.5) and the seat check judges the line between the pads' first touches
  against the patches' seen normals, as the referee does (``seat_reference="normals"``); the
  default before fingertip grasps, and the base of the default (README, "The map of what has not
  been seen, and the detector");
- ``antipodal``: the same detector as it was before those two changes (in-cone share 0.8, the
  seat judged against the closing axis), kept because an earlier planner comparison was
  measured with it (docs/experiments.md).

``antipodal-OPT[-OPT...]`` and ``antipodal2-OPT[-OPT...]`` are those detectors with options
changed, for ablations and to reproduce results measured with an earlier default
(``antipodal-minw0-noload`` is ``antipodal`` before its width and load checks):

- ``nomap``: collisions against the seen points only, not the map;
- ``noseat``: no check on the seen points that the flat pads seat;
- ``seataxis`` / ``seatnormals`` / ``seatreferee``: the seat's line judged against the closing
  axis / the seen normals / as the referee judges it (``seat_reference``); ``seatbest``: the
  line between a seen point of each pad's patch nearest inside both cones, not the centres'
  (``seat_line``); ``thinlast``: pairs under the width floor tried after every wider pair,
  not left out (``thin_last``); ``thincap``: with ``thinlast``, those pairs also after every
  wider one where the pairs whose pads are measured are chosen (``thin_last_before_cap``);
- ``noload`` / ``load`` / ``loadRHO``: the load check off / on / on with density prior RHO kg/m^3;
  ``share``: the load check on, and with it the turn of the load across the closing line
  that the pads' friction and pushes must resist (``LoadConfig.share_between_pads``);
  ``carve``: the load check on, the map's free voxels taken out of the hull it weighs
  (``LoadConfig.carve_free``); ``loadRHO``, ``share`` and ``carve`` combine (``-share-carve``),
  none of them with ``noload``;
- ``patchesN`` / ``checksN``: at most N pairs get their pads measured (``max_patch_candidates``)
  / are checked for collisions (``max_candidates``);
- ``approachesN``: N approach directions tried per pair, evenly about the closing axis
  (``num_approaches``); ``clearMM``: the fingers open MM millimetres wider than the pair on each
  side (``finger_clearance_m``); ``mapclearMM``: a swept sample nearer than MM millimetres to the
  map's observed surface is blocked (``SweptVolumeConfig.clearance_m``; 1 by default);
- ``unknownX``: a share X in [0, 1] of the samples of the swept volume may lie in space the map
  has not seen (``SweptVolumeConfig.max_unknown_fraction``; 0 by default);
- ``muX``: friction coefficient X assumed by the detector;
- ``minwMM``: no grasp narrower than MM millimetres;
- ``inconeX``: a patch needs a share X in [0, 1] of its normals inside the friction cone;
- ``smoothMM``: the normals smoothed over MM millimetres (``smooth_radius_m``; 15 by default);
- ``fineMM``: pairs narrower than twice that radius also sought with normals smoothed over MM
  millimetres (``fine_smooth_radius_m``);
- ``tipsMM``: where every approach reaches the table, the hand held back 1, 2, ... up to MM
  millimetres, the least that clears it (the contacts nearer the fingertips: ``tip_offsets_m``);
- ``flat``: where no pair of the cloud gives a grasp, pairs across the footprint of an object
  lying flat (``grasp/flat.py``); ``flatlast``: the same only as a last resort, when the
  exploration would end without a grasp; ``flatN`` / ``flatlastN``: the same, with each implied
  wall seen (at least N seen points on it where the pad would press: ``min_wall_points``);
  ``edgeDEG``: a flat pair only where the seen top by each wall is level, its normals tilted
  DEG or less on average (``flat_max_edge_tilt_deg``).

An option may be given once.
"""

from __future__ import annotations

import dataclasses
import functools
from collections.abc import Callable
from typing import Any, Final

from .._errors import ConfigError
from .antipodal import AntipodalDetector, AntipodalDetectorConfig
from .base import GraspDetector
from .flat import FlatPairsConfig
from .report import ReportDetector

#: The antipodal detectors' settings by name (module doc): ``antipodal`` is the config's
#: defaults, ``antipodal2`` changes two of them.
ANTIPODAL_PRESETS: Final[dict[str, AntipodalDetectorConfig]] = {
    "antipodal": AntipodalDetectorConfig(),
    "antipodal2": AntipodalDetectorConfig(min_patch_in_cone=0.5, seat_reference="normals"),
}

#: Detector name -> factory.
DETECTORS: Final[dict[str, Callable[[], GraspDetector]]] = {
    "report": ReportDetector,
    **{
        name: functools.partial(AntipodalDetector, config, name=name)
        for name, config in ANTIPODAL_PRESETS.items()
    },
}

#: The detector of ``run``, ``benchmark`` and ``Explorer`` when none is named: the one whose
#: grasps hold (README, "The map of what has not been seen, and the detector"); ``report`` is
#: the report's rule as written.
DEFAULT_DETECTOR: Final = "antipodal2-tips6-smooth10-flatlast8-edge20-thinlast-patches256"
#: What ``Grasp.quality_deg`` holds for each detector, for printing.
QUALITY_UNITS: Final[dict[str, str]] = {
    "report": "deg",
    **{name: "score 0-1" for name in ANTIPODAL_PRESETS},
}
#: The options of ``antipodal-OPT`` and ``antipodal2-OPT`` names (module doc).
ANTIPODAL_OPTIONS: Final = (
    *("nomap", "noseat", "seataxis", "seatnormals", "seatreferee", "seatbest", "thinlast"),
    "thincap",
    *("noload", "load", "share", "carve"),
    "loadRHO",
    *("muX", "minwMM", "inconeX", "smoothMM", "fineMM", "tipsMM", "flat", "flatlast"),
    *("flatN", "flatlastN", "edgeDEG", "patchesN", "checksN", "unknownX"),
    *("approachesN", "clearMM", "mapclearMM"),
)


def base_detector(name: str) -> str:
    """The detector a name is a variant of (``antipodal-noseat`` -> ``antipodal``)."""
    return name.split("-", 1)[0]


def _antipodal_changes(base: AntipodalDetectorConfig, options: str) -> dict[str, Any]:
    """``AntipodalDetectorConfig`` fields set by the ``-`` separated options of a name."""
    changes: dict[str, Any] = {}
    needs_load = ""  # an option that sets the load check's settings, which turns it on
    for option in options.split("-"):
        change = _antipodal_option(base, option)
        if change.keys() & changes.keys():
            raise ConfigError(
                f"antipodal detector option '{option}' sets what an earlier option of the name"
                f" set; give each option once (valid: {', '.join(ANTIPODAL_OPTIONS)})"
            )
        if any(k.startswith("load.") for k in change):
            needs_load = needs_load or option
        changes |= change
    # The swept volume's and the load's settings (``swept.NAME``, ``load.NAME``), each set by
    # its own option, in one config each; a load setting turns the load check on.
    for group in ("swept", "load"):
        prefix = f"{group}."
        keys = [k for k in changes if k.startswith(prefix)]
        values = {k.removeprefix(prefix): changes.pop(k) for k in keys}
        if not values:
            continue
        changes[group] = dataclasses.replace(getattr(base, group), **values)
        if group == "load":
            if changes.get("check_load") is False:
                raise ConfigError(
                    f"antipodal detector option 'noload' turns off the load check that"
                    f" '{needs_load}' sets; give one of the two"
                )
            changes["check_load"] = True
    return changes


def _antipodal_option(base: AntipodalDetectorConfig, option: str) -> dict[str, Any]:
    """The config fields one option of a name sets."""
    try:
        if option == "nomap":
            return {"use_map": False}
        if option == "noseat":
            return {"check_seat": False}
        if option in ("seataxis", "seatnormals", "seatreferee"):
            return {"seat_reference": option.removeprefix("seat")}
        if option == "seatbest":
            return {"seat_line": "best"}
        if option == "thinlast":
            return {"thin_last": True}
        if option == "thincap":
            return {"thin_last_before_cap": True}
        if option == "noload":
            return {"check_load": False}
        if option == "load":
            return {"check_load": True}
        if option == "share":
            return {"load.share_between_pads": True}
        if option == "carve":
            return {"load.carve_free": True}
        if option.startswith("load"):
            return {"load.density_prior_kg_m3": float(option.removeprefix("load"))}
        if option.startswith("mu"):
            return {"friction_coef": float(option.removeprefix("mu"))}
        if option.startswith("minw"):
            return {"min_width_m": float(option.removeprefix("minw")) / 1000.0}
        if option.startswith("tips") and option.removeprefix("tips").isdigit():
            most_mm = int(option.removeprefix("tips"))
            if not 1 <= most_mm <= 19:
                raise ConfigError(
                    f"antipodal detector option '{option}': the hand is held back 1 to 19 mm"
                    " at most (tips1 ... tips19)"
                )
            return {"tip_offsets_m": tuple(k / 1000.0 for k in range(1, most_mm + 1))}
        if option == "flat":
            return {"flat": FlatPairsConfig()}
        if option == "flatlast":
            return {"flat": FlatPairsConfig(), "flat_last_resort": True}
        for prefix, last in (("flatlast", True), ("flat", False)):
            if option.startswith(prefix) and option.removeprefix(prefix).isdigit():
                walls = FlatPairsConfig(min_wall_points=int(option.removeprefix(prefix)))
                return {"flat": walls, "flat_last_resort": last}
        if option.startswith("edge"):
            return {"flat_max_edge_tilt_deg": float(option.removeprefix("edge"))}
        for prefix, field_name in (
            ("patches", "max_patch_candidates"),
            ("checks", "max_candidates"),
            ("approaches", "num_approaches"),
        ):
            if option.startswith(prefix) and option.removeprefix(prefix).isdigit():
                return {field_name: int(option.removeprefix(prefix))}
        if option.startswith("clear"):
            return {"finger_clearance_m": float(option.removeprefix("clear")) / 1000.0}
        if option.startswith("mapclear"):
            return {"swept.clearance_m": float(option.removeprefix("mapclear")) / 1000.0}
        if option.startswith("unknown"):
            return {"swept.max_unknown_fraction": float(option.removeprefix("unknown"))}
        if option.startswith("incone"):
            return {"min_patch_in_cone": float(option.removeprefix("incone"))}
        if option.startswith("smooth"):
            return {"smooth_radius_m": float(option.removeprefix("smooth")) / 1000.0}
        if option.startswith("fine"):
            return {"fine_smooth_radius_m": float(option.removeprefix("fine")) / 1000.0}
    except ConfigError:
        raise
    except ValueError:
        pass
    raise ConfigError(
        f"unknown antipodal detector option '{option}'; valid:"
        f" {', '.join(ANTIPODAL_OPTIONS)} (e.g. antipodal2-noseat-mu0.35; options are separated"
        " by '-', so their values are numbers >= 0)"
    )


def antipodal_config(name: str) -> AntipodalDetectorConfig:
    """The settings of an antipodal detector's name (``antipodal2-noload``, module doc).

    Raises:
        ConfigError: not an antipodal detector's name, an unknown or repeated option, or an
            option value out of range.
    """
    base, _, options = name.partition("-")
    if base not in ANTIPODAL_PRESETS or (not options and name != base):
        raise ConfigError(
            f"unknown detector '{name}'; valid: {', '.join(DETECTORS)}, or"
            f" {'/'.join(ANTIPODAL_PRESETS)}-OPT[-OPT...] with OPT in"
            f" {', '.join(ANTIPODAL_OPTIONS)}"
        )
    preset = ANTIPODAL_PRESETS[base]
    return dataclasses.replace(preset, **_antipodal_changes(preset, options)) if options else preset


def make_detector(name: str) -> GraspDetector:
    """A grasp detector by name: ``report``, ``antipodal2``, ``antipodal`` or one of the
    antipodal detectors with options, ``antipodal2-OPT[-OPT...]`` (module doc).

    Raises:
        ConfigError: an unknown name or option, or an option value out of range.
    """
    if name in DETECTORS:
        return DETECTORS[name]()
    return AntipodalDetector(antipodal_config(name), name=name)


def check_detector_name(name: str) -> None:
    """Raise ``ConfigError`` unless ``make_detector(name)`` would work."""
    make_detector(name)
