"""flat.py: pairs across the footprint of an object lying flat, and antipodal2-flat."""

from __future__ import annotations

import math

import numpy as np
import pytest

from clouds import box_cloud
from viewgrasp._errors import ConfigError
from viewgrasp.geometry import angle_between_deg
from viewgrasp.grasp.flat import FlatPairsConfig, flat_pairs
from viewgrasp.grasp.gripper import GripperSpec
from viewgrasp.grasp.registry import make_detector

GRIPPER = GripperSpec.panda()
TOP = ((2, 1),)  # only the top face seen, as from above


def bar_points(
    size: tuple[float, float, float] = (0.12, 0.015, 0.004), turn_deg: float = 0.0
) -> np.ndarray:
    """The top face of a bar on the table at (0.3, 0), its long side turned about z."""
    pts = np.asarray(box_cloud(size, faces=TOP, spacing=0.002).points_world)
    t = math.radians(turn_deg)
    R = np.array([[math.cos(t), -math.sin(t)], [math.sin(t), math.cos(t)]])
    xy = (pts[:, :2] - [0.3, 0.0]) @ R.T + [0.3, 0.0]
    return np.column_stack([xy, pts[:, 2]])


def pairs_of(points: np.ndarray, **kwargs: float) -> object:
    return flat_pairs(
        points,
        table_z_m=0.0,
        pad_width_m=GRIPPER.pad_width_m,
        min_width_m=0.01,
        max_width_m=GRIPPER.max_opening_m - 0.002,
        **kwargs,  # type: ignore[arg-type]
    )


@pytest.mark.parametrize("turn_deg", [0.0, 37.0, 90.0])
def test_a_bar_is_closed_across_its_width(turn_deg: float) -> None:
    pairs = pairs_of(bar_points(turn_deg=turn_deg))
    assert len(pairs) > 0
    across = np.array([-math.sin(math.radians(turn_deg)), math.cos(math.radians(turn_deg)), 0.0])
    for k in range(len(pairs)):
        # The narrowest direction of each centre: across the bar, within one 15 deg step (half
        # a step where the widths are exact; the points are 2 mm apart).
        tilt = min(angle_between_deg(pairs.closing_world[k], s * across) for s in (1, -1))
        assert tilt <= 15.0 + 1e-6
        assert pairs.width_m[k] == pytest.approx(0.015, abs=0.0025)
        # Half-way up the 4 mm walls, the line horizontal; the bar's top is 4 mm high.
        assert pairs.contact_a_world[k, 2] == pairs.contact_b_world[k, 2] == pytest.approx(0.002)
        assert pairs.height_m[k] == pytest.approx(0.004, abs=1e-9)
    # The nearest the centroid first.
    assert np.all(np.diff(pairs.offset_m) >= 0)
    assert pairs.offset_m[0] < 0.01


def test_tall_and_wide_objects_and_too_few_points_give_no_pairs() -> None:
    tall = np.asarray(box_cloud((0.05, 0.03, 0.12), faces=TOP, spacing=0.003).points_world)
    assert len(pairs_of(tall)) == 0  # its top is 12 cm up: its walls are not flat
    wide = bar_points((0.12, 0.09, 0.004))
    assert len(pairs_of(wide)) == 0  # 9 cm across and 12 cm along: wider than the gripper
    assert len(pairs_of(np.zeros((2, 3)))) == 0
    assert len(pairs_of(np.full((10, 3), np.nan))) == 0


def test_the_height_limit_is_a_setting() -> None:
    low = bar_points((0.12, 0.015, 0.025))
    assert len(pairs_of(low)) > 0
    assert len(pairs_of(low, config=FlatPairsConfig(max_height_m=0.02))) == 0  # type: ignore[arg-type]


@pytest.mark.parametrize(
    "kwargs",
    [{"max_height_m": 0.0}, {"num_directions": 0}, {"max_gap_m": -1.0}, {"max_pairs": 1.5}],
)
def test_config_validation(kwargs: dict[str, float]) -> None:
    with pytest.raises(ConfigError):
        FlatPairsConfig(**kwargs)  # type: ignore[arg-type]


def test_antipodal2_flat_holds_a_bar_seen_from_above_by_the_tips_of_the_pads() -> None:
    cloud = box_cloud((0.12, 0.015, 0.004), faces=TOP, spacing=0.002)
    # The cloud's own pairs need walls seen facing each other: none here.
    assert make_detector("antipodal2").detect(cloud) == []
    grasps = make_detector("antipodal2-flat").detect(cloud)
    assert grasps
    g = grasps[0]
    T = g.T_world_grasp
    assert g.width_m == pytest.approx(0.015, abs=0.0025)
    assert min(angle_between_deg(T[:3, 1], [0.0, s, 0.0]) for s in (1.0, -1.0)) <= 15.0 + 1e-6
    assert T[2, 2] < -0.9  # from above
    # Held back from the contacts (2 mm up) so that the fingertips clear the table by 2 mm.
    tip_world = T[:3, 3] + GRIPPER.fingertip_z_grasp_m * T[:3, 2]
    assert tip_world[2] >= 0.002 - 1e-9
    assert tip_world[2] <= 0.004 + 0.0085  # and no further than it takes (8 mm for tilts)
    # The normals are the implied walls', facing out along the closing line.
    assert angle_between_deg(g.normal_a_world, -T[:3, 1]) < 1e-6
    assert angle_between_deg(g.normal_b_world, T[:3, 1]) < 1e-6


def test_with_min_wall_points_a_pair_needs_both_its_walls_seen() -> None:
    size = (0.12, 0.015, 0.012)  # 12 mm high: its sides hold points below the top's edge

    def seen(faces: tuple[tuple[int, int], ...]) -> np.ndarray:
        return np.asarray(box_cloud(size, faces=faces, spacing=0.002).points_world)

    walls = FlatPairsConfig(min_wall_points=8)
    top_only, one_side = seen(TOP), seen((*TOP, (1, 1)))
    both_sides = seen((*TOP, (1, 1), (1, -1)))
    assert len(pairs_of(top_only)) > 0  # the walls taken on trust
    assert len(pairs_of(top_only, config=walls)) == 0
    assert len(pairs_of(one_side, config=walls)) == 0
    kept = pairs_of(both_sides, config=walls)
    assert len(kept) > 0
    assert np.all(np.abs(kept.width_m - 0.015) <= 0.0025)
    # The option of the detector's name.
    config = make_detector("antipodal2-flatlast8").config  # type: ignore[attr-defined]
    assert config.flat.min_wall_points == 8 and config.flat_last_resort
    assert make_detector("antipodal2-flat3").config.flat.min_wall_points == 3  # type: ignore[attr-defined]
    with pytest.raises(ConfigError, match="min_wall_points"):
        FlatPairsConfig(min_wall_points=-1)


def test_with_max_edge_tilt_a_pair_needs_the_top_level_by_its_walls() -> None:
    # A 25 mm bar's top seen with vertical normals (a square edge) keeps its pairs; with normals
    # tilting outward toward its long sides (a rounded top: the pad's first touch would be a
    # slope; 80 deg at the sides, about 40 on average 3-10 mm inside them) it keeps none across
    # them; without normals the test is not made.
    points = bar_points((0.12, 0.025, 0.006))
    up = np.tile([0.0, 0.0, 1.0], (len(points), 1))
    across = np.clip(points[:, 1] / 0.0125, -1.0, 1.0)  # -1 and 1 at the long sides
    tilt = np.radians(80.0) * across
    rounded = np.column_stack([np.zeros(len(points)), np.sin(tilt), np.cos(tilt)])
    square = pairs_of(points, normals_world=up, max_edge_tilt_deg=30.0)
    assert len(square) and len(square) == len(pairs_of(points))
    assert len(pairs_of(points, normals_world=rounded, max_edge_tilt_deg=30.0)) == 0
    assert len(pairs_of(points, max_edge_tilt_deg=30.0)) == len(square)  # no normals given
    with pytest.raises(ConfigError, match=r"flat_max_edge_tilt_deg must be None or a number"):
        make_detector("antipodal2-flatlast8-edge0")
    assert make_detector("antipodal2-flatlast8-edge30").config.flat_max_edge_tilt_deg == 30.0
