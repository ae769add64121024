"""Object masses for physics: YCB's published masses where they exist, the hull estimate otherwise.

Source of the published masses: B. Calli, A. Walsman, A. Singh, S. Srinivasa, P. Abbeel and
A. M. Dollar, "Benchmarking in Manipulation Research: The YCB Object and Model Set and
Benchmarking Protocols", IEEE Robotics & Automation Magazine 22(3), 2015, Table 1 (the object
list, mass in grams; the same figures are on ycbbenchmarks.com's object page). The table was
transcribed by hand; 14 of its values were compared with an independent public transcription
(the food boxes and cans, the mug, hammer, banana, foam brick) and agree to the gram.

Objects of the catalogue without a mass here use the estimate of
:class:`~viewgrasp.sim.physics.PhysicsConfig` (400 kg/m^3 times the collision hulls' volume,
clipped to 0.05-1.5 kg): the marbles, wood blocks, nine-hole peg test, toy airplane and Duplo
parts (YCB lists one mass for a kit, not per piece, or none), and every non-YCB mesh. The hull
estimate is far off for hollow objects (the pitcher base: 1.24 kg estimated, 0.178 kg measured),
which is why the lift test uses these where it can.

A mesh file of your own gets its mass from a ``masses.json`` in its folder, file name to kg
(``{"part.stl": 0.25, "bottle.obj": 0.031}``): the lift test uses it as it uses YCB's (the
settling, as for YCB objects, the hull estimate). It is the real object's mass, whatever unit
the mesh is in (``--scale`` converts the mesh, not the mass). A file the table does not name
keeps the hull estimate.
"""

from __future__ import annotations

import difflib
import json
from pathlib import Path
from typing import Any, Final

from .._errors import MeshError
from .._validate import is_number
from .objects import ObjectSpec

__all__ = [
    "MASSES_FILE", "YCB_MASS_KG", "known_mass_kg", "published_mass_kg", "unmatched_mass_names"
]

#: The file beside a user's meshes that gives their masses (module doc).
MASSES_FILE: Final = "masses.json"

#: YCB id -> published mass, [kg] (Calli et al. 2015, Table 1).
YCB_MASS_KG: Final[dict[str, float]] = {
    "002_master_chef_can": 0.414,
    "003_cracker_box": 0.411,
    "004_sugar_box": 0.514,
    "005_tomato_soup_can": 0.349,
    "006_mustard_bottle": 0.603,
    "007_tuna_fish_can": 0.171,
    "008_pudding_box": 0.187,
    "009_gelatin_box": 0.097,
    "010_potted_meat_can": 0.370,
    "011_banana": 0.066,
    "012_strawberry": 0.018,
    "013_apple": 0.068,
    "014_lemon": 0.029,
    "015_peach": 0.033,
    "016_pear": 0.049,
    "017_orange": 0.047,
    "018_plum": 0.025,
    "019_pitcher_base": 0.178,
    "021_bleach_cleanser": 1.131,
    "022_windex_bottle": 1.022,
    "024_bowl": 0.147,
    "025_mug": 0.118,
    "026_sponge": 0.0062,
    "028_skillet_lid": 0.652,
    "029_plate": 0.279,
    "030_fork": 0.034,
    "031_spoon": 0.030,
    "032_knife": 0.031,
    "033_spatula": 0.0515,
    "035_power_drill": 0.895,
    "036_wood_block": 0.729,
    "037_scissors": 0.082,
    "038_padlock": 0.208,
    "040_large_marker": 0.0158,
    "042_adjustable_wrench": 0.252,
    "043_phillips_screwdriver": 0.097,
    "044_flat_screwdriver": 0.0984,
    "048_hammer": 0.665,
    "050_medium_clamp": 0.059,
    "051_large_clamp": 0.125,
    "052_extra_large_clamp": 0.202,
    "053_mini_soccer_ball": 0.123,
    "054_softball": 0.191,
    "055_baseball": 0.148,
    "056_tennis_ball": 0.058,
    "057_racquetball": 0.041,
    "058_golf_ball": 0.046,
    "059_chain": 0.098,
    "061_foam_brick": 0.028,
    "062_dice": 0.0052,
    "065-a_cups": 0.013,
    "065-b_cups": 0.014,
    "065-c_cups": 0.017,
    "065-d_cups": 0.019,
    "065-e_cups": 0.021,
    "065-f_cups": 0.026,
    "065-g_cups": 0.028,
    "065-h_cups": 0.031,
    "065-i_cups": 0.035,
    "065-j_cups": 0.038,
    "077_rubiks_cube": 0.252,
}


def published_mass_kg(spec: ObjectSpec) -> float | None:
    """The published mass of a YCB object at the spec's scale (mass grows with its cube; YCB
    meshes are in metres, so ``spec.scale`` is the user's), or None when YCB publishes none
    for it or it is not a YCB object."""
    mass = YCB_MASS_KG.get(spec.name) if spec.source == "ycb" else None
    return None if mass is None else mass * spec.scale**3


def _mass_table(table: Path) -> dict[str, Any]:
    """A ``masses.json`` as read: a JSON object of file names (its values unchecked).

    Raises:
        MeshError: the file cannot be read, is no JSON, or is not such an object (none there:
            ``{}``).
    """
    if not table.is_file():
        return {}
    try:
        data = json.loads(table.read_text())
    except (OSError, UnicodeDecodeError, ValueError) as exc:
        raise MeshError(f"cannot read the masses in '{table}': {exc}") from None
    if not isinstance(data, dict):
        raise MeshError(
            f"'{table}' must map mesh file names to masses in kg, e.g. {{\"part.stl\": 0.25}}"
        )
    return data


def unmatched_mass_names(folder: str | Path) -> str:
    """The names a folder's ``masses.json`` gives that are no file of the folder, each with the
    close name of a file it does not name ("did you mean"), as one sentence; "" when every
    name is a file or there is no readable table. A misspelt name leaves its file on the hull
    estimate; a stale one (a scan deleted) is harmless."""
    table = Path(folder) / MASSES_FILE
    try:
        data = _mass_table(table)
    except MeshError:  # said by known_mass_kg, for the files it names
        return ""
    unknown = sorted(str(k) for k in data if not (table.parent / str(k)).is_file())
    if not unknown:
        return ""
    unnamed = sorted(p.name for p in table.parent.iterdir()
                     if p.is_file() and p != table and p.name not in data)  # fmt: skip
    said = []
    for name in unknown:
        near = difflib.get_close_matches(name, unnamed, n=1)
        said.append(f"'{name}'" + (f" (did you mean '{near[0]}'?)" if near else ""))
    return f"'{table}' names no file of its folder: {', '.join(said)}"


def known_mass_kg(spec: ObjectSpec) -> float | None:
    """The mass the lift test uses: YCB's published one (``published_mass_kg``), or for a mesh
    file the one its folder's ``masses.json`` gives (module doc); None: the hull estimate.

    Raises:
        MeshError: a ``masses.json`` that cannot be read, is not a table of file names to
            masses, or gives this file a mass that is not a number of kg > 0.
    """
    if spec.source != "file":
        return published_mass_kg(spec)
    table = Path(spec.path).parent / MASSES_FILE
    if not table.is_file():
        return None
    value = _mass_table(table).get(Path(spec.path).name)
    if value is None:
        return None
    if not (is_number(value) and value > 0):  # is_number: finite
        raise MeshError(
            f"'{table}': the mass of '{Path(spec.path).name}' must be a number of kg > 0, got"
            f" {value!r}"
        )
    return float(value)
