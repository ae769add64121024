"""The load check: the object's weight and centre from what was seen, and the torque the pads
must resist about the closing axis."""

from __future__ import annotations

import numpy as np
import pytest

from clouds import box_cloud
from viewgrasp import AntipodalDetector, AntipodalDetectorConfig
from viewgrasp._errors import ConfigError
from viewgrasp.grasp.load import GRAVITY_M_S2, LoadConfig, LoadEstimate, estimate_load, load_ok
from viewgrasp.perception.volume import VoxelGrid

BAR = (0.24, 0.04, 0.06)  # 24 cm along x, gripped across its 4 cm


def test_the_hull_down_to_the_table_fills_the_unseen_sides() -> None:
    # Seen from above and from one long side only: the far side and the ends are filled in.
    cloud = box_cloud(BAR, faces=((2, 1), (1, 1)))
    load = estimate_load(cloud.points_world, 0.0, LoadConfig(density_prior_kg_m3=1000.0))
    assert load is not None
    volume = BAR[0] * BAR[1] * BAR[2]
    assert load.mass_kg == pytest.approx(1000.0 * volume, rel=0.03)
    np.testing.assert_allclose(load.com_world, [0.3, 0.0, BAR[2] / 2], atol=0.002)


_ON_TABLE = np.array([[0.3, 0.0, 0.0], [0.35, 0.0, 0.0], [0.3, 0.05, 0.0], [0.36, 0.04, 0.0]])
_WALL = np.column_stack([np.full(20, 0.3), np.linspace(0, 0.1, 20), np.linspace(0.01, 0.1, 20)])


@pytest.mark.parametrize(
    "points",
    [np.zeros((3, 3)), np.full((10, 3), np.nan), _WALL, _ON_TABLE],
    ids=["three_points", "all_nan", "one_vertical_plane", "all_on_the_table"],
)
def test_points_that_span_no_volume_give_no_estimate(points: np.ndarray) -> None:
    assert estimate_load(points, 0.0, LoadConfig()) is None


def test_the_torque_about_the_closing_axis_decides() -> None:
    cfg = LoadConfig()
    load = LoadEstimate(1.0, np.array([0.3, 0.0, 0.03]))
    limit_m = cfg.grip_torque_nm / (1.0 * (GRAVITY_M_S2 + cfg.carry_acceleration_m_s2))
    across = np.array([0.0, 1.0, 0.0])  # closing across the bar, offset along x
    centres = np.array([[0.3 + d, 0.0, 0.045] for d in (0.0, 0.9 * limit_m, 1.1 * limit_m)])
    np.testing.assert_array_equal(load_ok(load, centres, np.tile(across, (3, 1)), cfg), [1, 1, 0])
    # Offset along the closing axis, or a vertical closing axis: no lever, any offset holds.
    along = np.array([[0.3, 0.1, 0.045]])
    assert load_ok(load, along, across[None], cfg).all()
    vertical = np.array([[0.0, 0.0, 1.0]])
    assert load_ok(load, centres[2:], vertical, cfg).all()
    # Heavier than 2 mu F can carry (30 N at the defaults): nowhere.
    heavy = LoadEstimate(2.5, load.com_world)
    assert not load_ok(heavy, centres[:1], across[None], cfg).any()


def test_a_heavy_bar_is_gripped_near_its_centre_and_a_light_one_anywhere() -> None:
    cloud = box_cloud(BAR, spacing=0.004)
    volume = BAR[0] * BAR[1] * BAR[2]

    def detector(mass_kg: float | None) -> AntipodalDetector:
        if mass_kg is None:
            return AntipodalDetector(AntipodalDetectorConfig(check_load=False))
        load = LoadConfig(density_prior_kg_m3=mass_kg / volume)
        return AntipodalDetector(AntipodalDetectorConfig(check_load=True, load=load))

    def offsets(mass_kg: float | None) -> np.ndarray:
        # Every pair passing the cone and patch tests: its centre's distance from the bar's.
        cand = detector(mass_kg).candidates(cloud)
        return np.abs((cand.contact_a_world + cand.contact_b_world)[:, 0] / 2 - 0.3)

    cfg = LoadConfig()
    limit_m = cfg.grip_torque_nm / (1.0 * (GRAVITY_M_S2 + cfg.carry_acceleration_m_s2))
    free = offsets(None)
    assert free.max() > limit_m + 0.005  # without the check, pairs further along the bar
    held = offsets(1.0)
    assert len(held) and held.max() <= limit_m + 0.002  # 1 kg: within the torque's reach
    assert detector(1.0).detect(cloud)
    np.testing.assert_array_equal(offsets(0.05), free)  # 50 g: the same pairs as without


def test_the_pads_resist_the_turn_of_a_load_off_along_the_closing_line() -> None:
    # 1 kg held 3 cm wide, closing along y, the centre of mass d along y from the grasp's
    # centre: its moment W d (W = 13.0 N) against the pads' friction, (2 mu F - W) 0.03 / 2,
    # and their pushes, F e (0.53 N m): held up to 6.0 cm off.
    even, share = LoadConfig(), LoadConfig(share_between_pads=True)
    load = LoadEstimate(1.0, np.array([0.3, 0.0, 0.03]))
    weight = 1.0 * (GRAVITY_M_S2 + share.carry_acceleration_m_s2)
    mu_f, force = share.friction_coef * share.grip_force_n, share.grip_force_n
    limit_m = ((2 * mu_f - weight) * 0.03 / 2 + force * share.pad_extent_m) / weight
    assert limit_m == pytest.approx(0.0604, abs=5e-4)
    along = np.array([0.0, 1.0, 0.0])
    centres = np.array([[0.3, -d, 0.045] for d in (0.0, 0.9 * limit_m, 1.1 * limit_m, 0.08)])
    closing, widths = np.tile(along, (4, 1)), np.full(4, 0.03)
    np.testing.assert_array_equal(load_ok(load, centres, closing, share, widths), [1, 1, 0, 0])
    assert load_ok(load, centres, closing, even).all()  # the even split holds them all
    # Where the pads are one above the other, the lower one pushes: not checked.
    vertical = np.tile([0.0, 0.0, 1.0], (4, 1))
    assert load_ok(load, centres, vertical, share, widths).all()
    with pytest.raises(ValueError, match="widths_m"):
        load_ok(load, centres, closing, share)


@pytest.mark.parametrize(
    "kwargs",
    [
        {"density_prior_kg_m3": 0.0},
        {"grip_torque_nm": -1.0},
        {"grip_force_n": float("nan")},
        {"carry_acceleration_m_s2": -0.1},
        {"friction_coef": 0.0},
        {"pad_extent_m": -0.01},
    ],
)
def test_load_config_validation(kwargs: dict[str, float]) -> None:
    with pytest.raises(ConfigError):
        LoadConfig(**kwargs)


@pytest.mark.parametrize("seed", range(5))
def test_the_hull_is_trimeshs_hull_of_the_points_and_their_footprint(
    seed: int, monkeypatch: pytest.MonkeyPatch
) -> None:
    # Our fan of tetrahedra over the points and their 2D hull on the table against trimesh's
    # repaired hull mesh over the points and every footprint point (some points lie below the
    # table, as noisy points next to it do).
    trimesh = pytest.importorskip("trimesh")
    rng = np.random.default_rng(seed)
    points = rng.normal(size=(300, 3)) * [0.05, 0.02, 0.04] + [0.3, 0.0, 0.05]
    points[:5, 2] = -0.001
    foot = points.copy()
    foot[:, 2] = 0.0
    hull = trimesh.convex.convex_hull(np.vstack([points, foot]))

    def no_trimesh(*args: object, **kwargs: object) -> None:
        raise AssertionError("a cloud with volume took the trimesh fallback")

    monkeypatch.setattr(trimesh.convex, "convex_hull", no_trimesh)
    load = estimate_load(points, 0.0, LoadConfig(density_prior_kg_m3=1.0))
    assert load is not None
    assert load.mass_kg == pytest.approx(hull.volume, rel=1e-12)
    np.testing.assert_allclose(load.com_world, hull.center_mass, rtol=0, atol=1e-12)


Boxes = list[tuple[np.ndarray, np.ndarray]]


def _l_shape_points(spacing_m: float = 0.003) -> tuple[np.ndarray, Boxes]:
    """Points on the top and sides of an L lying on the table: a 12 x 2 x 3 cm bar along x and
    a 2 x 10 x 3 cm bar along y at its x = 0.20 end (their boxes as (low, high) corners)."""
    boxes = [
        (np.array([0.20, 0.00, 0.0]), np.array([0.32, 0.02, 0.03])),
        (np.array([0.20, 0.02, 0.0]), np.array([0.22, 0.12, 0.03])),
    ]
    pts = []
    for lo, hi in boxes:
        axes = [np.arange(lo[i], hi[i] + 1e-9, spacing_m) for i in range(3)]
        grid = np.stack(np.meshgrid(*axes, indexing="ij"), axis=-1).reshape(-1, 3)
        on_face = np.isclose(grid, lo, atol=1e-9) | np.isclose(grid, hi, atol=1e-9)
        on_face[:, 2] &= ~np.isclose(grid[:, 2], 0.0)  # not the face on the table
        pts.append(grid[on_face.any(axis=1)])
    return np.vstack(pts), boxes


def _map_of(
    boxes: Boxes, seen_free: bool, origin: tuple[float, float, float] = (0.17, -0.03, -0.004)
) -> VoxelGrid:
    """A 4 mm map of 48^3 voxels from ``origin`` (by default over the whole L): voxels inside a
    box occupied, the rest free (``seen_free``) or unseen."""
    voxel, n = 0.004, 48
    centres = np.array(origin) + (np.stack(np.indices((n, n, n)), axis=-1) + 0.5) * voxel
    inside = np.zeros((n, n, n), dtype=bool)
    for lo, hi in boxes:
        inside |= np.all((centres >= lo) & (centres <= hi), axis=-1)
    sdf = np.where(inside, -0.002, 0.02 if seen_free else np.nan).astype(np.float32)
    return VoxelGrid(np.array(origin), voxel, sdf, free_margin_m=0.0)


def test_the_free_space_the_map_has_seen_is_carved_out_of_the_hull() -> None:
    pts, boxes = _l_shape_points()
    volume = sum(float(np.prod(hi - lo)) for lo, hi in boxes)
    com = sum(float(np.prod(hi - lo)) * (lo + hi) / 2 for lo, hi in boxes) / volume
    cfg = LoadConfig(density_prior_kg_m3=1000.0, carve_free=True)
    hull = estimate_load(pts, 0.0, LoadConfig(density_prior_kg_m3=1000.0))
    carved = estimate_load(pts, 0.0, cfg, grid=_map_of(boxes, seen_free=True))
    assert hull is not None and carved is not None
    # The hull fills the L's corner triangle: about twice the L's volume.
    assert hull.mass_kg > 1.8 * 1000.0 * volume
    assert carved.mass_kg == pytest.approx(1000.0 * volume, rel=0.1)
    assert np.linalg.norm(carved.com_world - com) < 0.004 < np.linalg.norm(hull.com_world - com)
    # Nothing seen free, or no map, or the option off: the hull, to the bit.
    for load in (
        estimate_load(pts, 0.0, cfg, grid=_map_of(boxes, seen_free=False)),
        estimate_load(pts, 0.0, cfg),
        estimate_load(pts, 0.0, LoadConfig(density_prior_kg_m3=1000.0), grid=_map_of(boxes, True)),
    ):
        assert load is not None and load.mass_kg == hull.mass_kg
        np.testing.assert_array_equal(load.com_world, hull.com_world)


def test_carving_takes_out_only_what_the_map_covers_and_keeps_the_hull_where_all_is_free() -> None:
    pts, boxes = _l_shape_points()
    cfg = LoadConfig(density_prior_kg_m3=1000.0, carve_free=True)
    hull = estimate_load(pts, 0.0, LoadConfig(density_prior_kg_m3=1000.0))
    whole = estimate_load(pts, 0.0, cfg, grid=_map_of(boxes, seen_free=True))
    # A map whose cube starts at x = 0.26 covers the far half of the bar only: less is carved.
    part = estimate_load(pts, 0.0, cfg, grid=_map_of(boxes, True, origin=(0.26, -0.03, -0.004)))
    assert hull is not None and whole is not None and part is not None
    assert whole.mass_kg < part.mass_kg < hull.mass_kg
    # A map that has seen every voxel free does not hold the object: the hull, not nothing.
    empty = estimate_load(pts, 0.0, cfg, grid=_map_of([], seen_free=True))
    assert empty is not None and empty.mass_kg == hull.mass_kg
