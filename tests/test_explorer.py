"""The Explorer on frames that the simulator did not render: a box on a table drawn with numpy,
written to disk as a RealSense-style 16-bit PNG in millimetres and read back."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import numpy.typing as npt
import pytest

import viewgrasp
from frames import BOX_HI, BOX_LO, HOME, H, K, W, read_png, render_box_mm, write_png
from viewgrasp import EpisodeConfig, Explorer, FrameError
from viewgrasp.explorer import ExplorerStep
from viewgrasp.state_machine import run_episode


def box_distance_m(points: npt.NDArray[np.float64]) -> npt.NDArray[np.float64]:
    """Distance of points to the box's surface, [m]."""
    c, half = (BOX_LO + BOX_HI) / 2, (BOX_HI - BOX_LO) / 2
    q = np.abs(points - c) - half
    outside = np.linalg.norm(np.maximum(q, 0.0), axis=1)
    inside = np.minimum(np.max(q, axis=1), 0.0)
    return np.asarray(outside + np.abs(inside))


@pytest.fixture(scope="module")
def home_png(tmp_path_factory: pytest.TempPathFactory) -> Path:
    return write_png(tmp_path_factory.mktemp("frames") / "home.png", render_box_mm(HOME)[0])


def test_a_frame_read_from_disk_is_segmented_on_the_box(home_png: Path) -> None:
    depth_mm = read_png(home_png)
    assert depth_mm.dtype == np.uint16 and depth_mm.shape == (H, W)
    explorer = Explorer(planner="fixed", detector="antipodal")
    step = explorer.observe(depth_mm, K, HOME, depth_scale=0.001)
    assert isinstance(step, ExplorerStep) and step.view == 1
    assert step.segmentation.status == "ok" and step.points_seen > 100
    # Every fused point lies on the box (1 mm depth quantisation, 4 mm voxels): the table is gone.
    assert np.max(box_distance_m(explorer.fused.points_world)) < 0.004
    assert step.fused_points == len(explorer.fused)


def test_frames_outside_the_simulator_follow_the_planner(home_png: Path, tmp_path: Path) -> None:
    explorer = Explorer(planner="fixed", detector="antipodal")
    step = explorer.observe(read_png(home_png), K, HOME, depth_scale=0.001)
    views = 1
    while step.stop_reason is None:
        T = step.next_T_world_cam
        assert T is not None and T.shape == (4, 4)
        np.testing.assert_allclose(T[:3, :3].T @ T[:3, :3], np.eye(3), atol=1e-9)
        # The next view looks at the object: its optical axis passes through the box's bounding
        # sphere, and the box is in the next image.
        to_box = (BOX_LO + BOX_HI) / 2 - T[:3, 3]
        miss = np.linalg.norm(np.cross(T[:3, 2], to_box))
        assert miss < np.linalg.norm(BOX_HI - BOX_LO) / 2
        frame = write_png(tmp_path / f"view{views + 1}.png", render_box_mm(T)[0])
        step = explorer.observe(read_png(frame), K, T, depth_scale=0.001)
        assert step.points_seen > 50
        views += 1
    assert explorer.views == views == step.view
    assert step.stop_reason in ("grasp_found", "planner_gave_up")
    if step.grasp is not None:
        # A grasp across the box: its width is the box's 3 or 5 cm side, and both contacts on it.
        contacts = np.array([step.grasp.contact_a_world, step.grasp.contact_b_world])
        assert np.max(box_distance_m(contacts)) < 0.005
        assert min(abs(step.grasp.width_m - 0.03), abs(step.grasp.width_m - 0.05)) < 0.006


def test_the_robot_mask_counts_as_no_return(home_png: Path) -> None:
    depth_mm, box_pixels = render_box_mm(HOME)
    assert np.count_nonzero(box_pixels) > 300
    explorer = Explorer(planner="fixed")
    step = explorer.observe(depth_mm, K, HOME, robot_mask=box_pixels, depth_scale=0.001)
    assert step.robot_pixels == np.count_nonzero(box_pixels)
    assert step.points_seen == 0 and step.stop_reason == "object_lost"


def test_float_metres_and_millimetres_with_scale_agree(home_png: Path) -> None:
    depth_mm = read_png(home_png)
    a = Explorer(planner="fixed").observe(depth_mm, K, HOME, depth_scale=0.001)
    b = Explorer(planner="fixed").observe(depth_mm.astype(np.float32) / 1000, K, HOME)
    assert a.points_seen == b.points_seen and a.fused_points == b.fused_points


def test_bad_frames_are_refused_with_what_is_valid(home_png: Path) -> None:
    depth_mm = read_png(home_png)
    explorer = Explorer()
    with pytest.raises(viewgrasp.DepthUnitError, match=r"depth_scale=0\.001"):
        explorer.observe(depth_mm, K, HOME)  # uint16 millimetres without a scale
    with pytest.raises(FrameError, match="another unit"):
        explorer.observe(depth_mm.astype(np.float32), K, HOME)  # float millimetres
    with pytest.raises(FrameError, match=r"2-D \(H, W\)"):
        explorer.observe(np.zeros((H, W, 3), np.float32), K, HOME)
    with pytest.raises(FrameError, match="focal lengths must be > 0"):
        explorer.observe(np.zeros((H, W), np.float32), np.diag([-1.0, 385.0, 1.0]), HOME)
    with pytest.raises(FrameError, match="3x3"):
        explorer.observe(np.zeros((H, W), np.float32), np.eye(4), HOME)
    scaled = HOME.copy()
    scaled[:3, :3] *= 1.01
    with pytest.raises(FrameError, match="not rigid"):
        explorer.observe(np.zeros((H, W), np.float32), K, scaled)
    mirrored = HOME @ np.diag([-1.0, 1.0, 1.0, 1.0])
    with pytest.raises(FrameError, match="reflection"):
        explorer.observe(np.zeros((H, W), np.float32), K, mirrored)
    with pytest.raises(FrameError, match="robot_mask"):
        explorer.observe(np.zeros((H, W), np.float32), K, HOME, robot_mask=np.zeros((2, 2), bool))
    with pytest.raises(FrameError, match="depth_scale must be"):
        explorer.observe(depth_mm, K, HOME, depth_scale=-1.0)
    # A scale that leaves the image in another unit: millimetres as metres, metres scaled twice.
    unit = viewgrasp.DepthUnitError  # a FrameError the ROS node can tell apart
    with pytest.raises(unit, match=r"after depth_scale=1\.0 has a median return of"):
        explorer.observe(depth_mm, K, HOME, depth_scale=1.0)
    metres = depth_mm.astype(np.float32) / 1000
    with pytest.raises(FrameError, match=r"nearer than a depth camera returns.*drop depth_scale"):
        explorer.observe(metres, K, HOME, depth_scale=0.001)
    with pytest.raises(FrameError, match=r"nearer than a depth camera returns.*another unit"):
        explorer.observe(metres / 1000, K, HOME)
    with pytest.raises(FrameError, match=r"depth_scale too small\? \(0\.001 for millimetres"):
        explorer.observe(depth_mm, K, HOME, depth_scale=1e-6)
    # The robot's own pixels do not count: an arm filling most of the image at 1 cm is masked.
    close = metres.copy()
    arm = np.zeros(close.shape, dtype=bool)
    arm[: 3 * H // 4] = True
    close[arm] = 0.01
    masked = Explorer()
    masked.observe(close, K, HOME, robot_mask=arm)  # no FrameError: the frame is taken
    assert masked.views == 1
    with pytest.raises(FrameError, match="finite"):
        explorer.observe(metres, np.full((3, 3), np.nan), HOME)
    far_centre = K.copy()
    far_centre[0, 2] = 10 * W  # K of another resolution
    with pytest.raises(FrameError, match=r"principal point .* outside"):
        explorer.observe(metres, far_centre, HOME)
    # K of another image: the image transposed, or at half or double the resolution.
    for image in (metres.T.copy(), metres[::2, ::2].copy(), np.kron(metres, np.ones((2, 2)))):
        with pytest.raises(FrameError, match=r"far from the centre.*transposed"):
            explorer.observe(image, K, HOME)
    # A crop whose K moved with it is taken when the check is off.
    crop = metres[:, 100:].copy()
    cropped_K = K.copy()
    cropped_K[0, 2] -= 100
    unchecked = Explorer(principal_point_tolerance=None)
    unchecked.observe(crop, cropped_K, HOME)
    assert unchecked.views == 1
    with pytest.raises(viewgrasp.ConfigError, match="principal_point_tolerance"):
        Explorer(principal_point_tolerance=0.0)
    rounded = HOME.copy()
    rounded[:3, :3] = np.round(rounded[:3, :3], 3)
    with pytest.raises(FrameError, match=r"Rotation\.from_matrix"):  # |R^T R - I| = 4e-4
        explorer.observe(metres, K, rounded)
    assert explorer.views == 0  # nothing was fused by a refused frame


def test_a_frame_with_no_return_is_refused_and_changes_nothing(home_png: Path) -> None:
    # A camera's first frames (or a dropped one) can hold no return: refused, nothing taken,
    # the planner not moved on; the next good frame is view 1, and a dropped frame mid-way
    # leaves the next view where it was.
    explorer = Explorer(planner="fixed")
    negative = np.full((H, W), -0.5, np.float32)
    for image in (np.zeros((H, W), np.float32), np.full((H, W), np.nan, np.float32),
                  np.full((H, W), np.inf, np.float32), negative):  # fmt: skip
        with pytest.raises(FrameError, match=r"no return.*explorer is unchanged"):
            explorer.observe(image, K, HOME)
    with pytest.raises(FrameError, match="negative: a sign flipped"):
        explorer.observe(negative, K, HOME)
    assert explorer.views == 0 and explorer.stop_reason is None
    first = explorer.observe(read_png(home_png), K, HOME, depth_scale=0.001)
    assert first.view == 1 and first.next_T_world_cam is not None
    with pytest.raises(FrameError, match="no return"):
        explorer.observe(np.zeros((H, W), np.uint16), K, first.next_T_world_cam, depth_scale=0.001)
    twin = Explorer(planner="fixed")
    twin.observe(read_png(home_png), K, HOME, depth_scale=0.001)
    frame = render_box_mm(first.next_T_world_cam)[0]
    ours = explorer.observe(frame, K, first.next_T_world_cam, depth_scale=0.001)
    theirs = twin.observe(frame, K, first.next_T_world_cam, depth_scale=0.001)
    assert ours.view == theirs.view == 2
    np.testing.assert_array_equal(ours.next_T_world_cam, theirs.next_T_world_cam)


def test_counted_empty_frames_and_a_masked_view_end_as_object_lost(home_png: Path) -> None:
    # empty_frames="count" (the simulated episode's): a frame with no return is a view of
    # nothing, and the first one ends the exploration; so does a frame whose every return
    # the robot mask covers, whatever empty_frames is, with the mask named.
    for image in (np.zeros((H, W), np.float32), np.full((H, W), np.nan, np.float32)):
        explorer = Explorer(empty_frames="count")
        step = explorer.observe(image, K, HOME)
        assert step.stop_reason == "object_lost" and step.next_T_world_cam is None
        assert step.stop_detail.endswith("depth image has no return (every pixel 0, NaN or inf)")
        with pytest.raises(viewgrasp.ViewgraspError, match="stopped") as raised:
            explorer.observe(image, K, HOME)
        assert not isinstance(raised.value, FrameError)  # the frame is not what is wrong
    arm = np.zeros((H, W), bool)
    arm[400:, :] = True  # an arm in the picture of an empty frame: still "no return"
    step = Explorer(empty_frames="count").observe(np.zeros((H, W), np.float32), K, HOME, arm)
    assert step.stop_detail.endswith("depth image has no return (every pixel 0, NaN or inf)")
    depth = read_png(home_png)
    masked = Explorer().observe(depth, K, HOME, robot_mask=np.ones((H, W), bool), depth_scale=1e-3)
    assert masked.stop_reason == "object_lost"
    assert f"robot_mask covers every pixel with a return ({H * W} masked)" in masked.stop_detail
    with pytest.raises(viewgrasp.ConfigError, match="'refuse' or 'count'"):
        Explorer(empty_frames="skip")


def test_a_first_frame_that_shows_nothing_says_what_to_check(home_png: Path) -> None:
    depth_mm = read_png(home_png)
    # The pose's inverse puts every point outside the workspace.
    inverse = Explorer()
    step = inverse.observe(depth_mm, K, np.linalg.inv(HOME), depth_scale=0.001)
    assert step.stop_reason == "object_lost"
    assert "workspace box" in step.stop_detail and "not its inverse" in step.stop_detail
    assert "0 above it" in step.stop_detail, step.stop_detail
    # The top of an object larger than the view (a plane 35 cm above the table filling the
    # image) is fitted as the table: the detail says where.
    top_z = 0.35
    u, v = np.meshgrid(np.arange(W), np.arange(H))
    rays_cam = np.stack([(u - K[0, 2]) / K[0, 0], (v - K[1, 2]) / K[1, 1], np.ones((H, W))])
    rays_z = np.tensordot(HOME[2, :3], rays_cam, axes=1)  # world z per unit of camera depth
    depth_top = ((top_z - HOME[2, 3]) / rays_z).astype(np.float32)
    big = Explorer()
    step = big.observe(depth_top, K, HOME)
    assert step.stop_reason == "object_lost"
    assert "table plane was fitted at z = 0.350 m" in step.stop_detail, step.stop_detail
    with pytest.raises(viewgrasp.ViewgraspError, match="make a new Explorer to explore again"):
        big.observe(depth_top, K, HOME)


def test_an_explorer_pickles_and_goes_on_as_the_original(home_png: Path) -> None:
    import pickle

    explorer = Explorer(planner="fixed", detector="antipodal", rng=np.int64(3))
    step = explorer.observe(read_png(home_png), K, HOME, depth_scale=0.001)
    assert step.next_T_world_cam is not None
    twin = pickle.loads(pickle.dumps(explorer))
    T = step.next_T_world_cam
    frame = render_box_mm(T)[0]
    a, b = (e.observe(frame, K, T, depth_scale=0.001) for e in (explorer, twin))
    assert a.fused_points == b.fused_points and a.stop_reason == b.stop_reason
    assert a.volume == b.volume and a.volume["frames"] == 2
    assert (a.next_T_world_cam is None) == (b.next_T_world_cam is None)
    if a.next_T_world_cam is not None:
        np.testing.assert_array_equal(a.next_T_world_cam, b.next_T_world_cam)
    assert explorer.volume is not None and twin.volume is not None
    np.testing.assert_array_equal(explorer.volume.grid().sdf_m, twin.volume.grid().sdf_m)


def test_numpy_numbers_and_arrays_are_taken_as_options() -> None:
    explorer = Explorer(max_views=np.int64(3), rng=np.int64(3),
                        workspace_min_world=np.array([0.0, -0.3, -0.05]),
                        workspace_max_world=np.array([0.6, 0.3, 0.6]))  # fmt: skip
    assert explorer.max_views == 3 and isinstance(explorer.max_views, int)
    assert explorer.segmentation.workspace_min_world == (0.0, -0.3, -0.05)
    with pytest.raises(viewgrasp.ConfigError, match="workspace_max_world must be 3 finite"):
        Explorer(workspace_max_world=np.array([0.6, np.nan, 0.6]))


def test_bad_options_are_config_errors() -> None:
    with pytest.raises(viewgrasp.ConfigError, match="max_views"):
        Explorer(max_views=0)
    with pytest.raises(viewgrasp.ConfigError, match="unknown planner"):
        Explorer(planner="nope")
    with pytest.raises(viewgrasp.ConfigError, match="workspace box"):
        Explorer(workspace_min_world=(1.0, 1.0, 1.0), workspace_max_world=(0.0, 0.0, 0.0))
    with pytest.raises(viewgrasp.ConfigError, match="sphere must be a ViewSphere"):
        Explorer(sphere="x")  # type: ignore[arg-type]
    with pytest.raises(viewgrasp.ConfigError, match="volume must be a VolumeMapConfig"):
        Explorer(volume=64)  # type: ignore[arg-type]


def test_the_simulated_episode_runs_through_the_explorer(monkeypatch: pytest.MonkeyPatch) -> None:
    seen: list[int] = []
    original = Explorer.observe

    def spy(self: Explorer, *args: object, **kwargs: object) -> ExplorerStep:
        step = original(self, *args, **kwargs)  # type: ignore[arg-type]
        seen.append(step.view)
        return step

    monkeypatch.setattr(Explorer, "observe", spy)
    result = run_episode(EpisodeConfig(object="mug", pose=1, max_views=3, robot="free"))
    assert seen == list(range(1, result.views + 1)) and result.views >= 1


class _Scripted:
    """A detector that returns, at its k-th call, grasps centred at ``script[k]`` (best first)."""

    name = "scripted"

    def __init__(self, script: list[list[tuple[float, float, float]]]) -> None:
        self.script = script
        self.calls = 0

    def detect(self, cloud: object, volume: object = None) -> list[viewgrasp.Grasp]:
        centres = self.script[min(self.calls, len(self.script) - 1)]
        self.calls += 1
        return [_grasp_at(np.asarray(c)) for c in centres]


def _grasp_at(centre: npt.NDArray[np.float64]) -> viewgrasp.Grasp:
    half = np.array([0.0, 0.02, 0.0])
    T = np.eye(4)
    T[:3, 3] = centre
    y = np.array([0.0, 1.0, 0.0])
    return viewgrasp.Grasp(centre - half, centre + half, -y, y, 0.04, 0.9, T, 0.05)


_C = (0.30, 0.0, 0.05)
_NEAR = (0.303, 0.004, 0.05)  # 5 mm from _C: within the default 1 cm
_FAR = (0.30, 0.05, 0.05)


def _stops(home_png: Path, script, planner: str = "random", **kwargs) -> tuple[int, ExplorerStep]:  # type: ignore[no-untyped-def]
    explorer = Explorer(planner=planner, detector=_Scripted(script), **kwargs)
    depth = read_png(home_png).astype(np.float32) * 0.001
    for _ in range(explorer.max_views):
        step = explorer.observe(depth, K, HOME)
        if step.stop_reason is not None:
            return step.view, step
    raise AssertionError("the explorer never stopped")


def test_the_report_rule_stops_at_the_first_grasp(home_png: Path) -> None:
    view, step = _stops(home_png, [[_C]])
    assert (view, step.stop_reason) == (1, "grasp_found")


def test_a_stable_stop_waits_for_the_grasp_to_be_accepted_again_nearby(home_png: Path) -> None:
    view, step = _stops(home_png, [[_C], [_NEAR]], stable_views=2)
    assert (view, step.stop_reason) == (2, "grasp_found")
    np.testing.assert_allclose(step.grasps[0].T_world_grasp[:3, 3], _NEAR)
    # A grasp that moved is a new one: it must be accepted again; three views in a row, too.
    assert _stops(home_png, [[_C], [_FAR], [_FAR]], stable_views=2)[0] == 3
    assert _stops(home_png, [[_C], [_NEAR], [], [_C], [_C], [_C]], stable_views=3)[0] == 6
    assert _stops(home_png, [[_C], [_FAR]], stable_views=2, stable_distance_m=0.06)[0] == 2


def test_the_stable_grasp_is_taken_even_when_a_better_one_is_new(home_png: Path) -> None:
    _, step = _stops(home_png, [[_C], [_FAR, _NEAR]], stable_views=2)
    np.testing.assert_allclose(step.grasps[0].T_world_grasp[:3, 3], _NEAR)
    np.testing.assert_allclose(step.grasps[1].T_world_grasp[:3, 3], _FAR)


def test_at_the_view_limit_the_last_grasp_is_taken_unconfirmed(home_png: Path) -> None:
    view, step = _stops(home_png, [[_C], [_FAR]], stable_views=2, max_views=2)
    assert (view, step.stop_reason) == (2, "grasp_found")
    assert "not yet accepted in 2 frames" in step.stop_detail
    view, step = _stops(home_png, [[_C], []], stable_views=2, max_views=2)
    assert (view, step.stop_reason) == (2, "view_limit")


def test_when_the_planner_has_no_view_left_the_last_grasp_is_taken(home_png: Path) -> None:
    # The fixed path has five views (home and four corners), then gives up.
    script = [[_C], [_FAR], [_C], [_FAR], [_C]]
    view, step = _stops(home_png, script, planner="fixed", stable_views=2)
    assert (view, step.stop_reason) == (5, "grasp_found")
    assert "planner's last view" in step.stop_detail


class _KeptForTheEnd(_Scripted):
    """No grasp at any view; one grasp as a last resort (``LastResort``)."""

    keeps_last_resort = True

    def __init__(self) -> None:
        super().__init__([[]])
        self.asked_at: list[int] = []

    def last_resort(self, cloud: object, volume: object = None) -> list[viewgrasp.Grasp]:
        self.asked_at.append(self.calls)
        return [_grasp_at(np.asarray(_C))]


def _run_to_the_end(home_png: Path, detector: _Scripted, **kwargs) -> ExplorerStep:  # type: ignore[no-untyped-def]
    explorer = Explorer(detector=detector, **kwargs)
    depth = read_png(home_png).astype(np.float32) * 0.001
    while True:
        step = explorer.observe(depth, K, HOME)
        if step.stop_reason is not None:
            return step


def test_a_last_resort_is_asked_only_when_the_exploration_would_end_without_a_grasp(
    home_png: Path,
) -> None:
    # The fixed path's five views: asked once, after the fifth, when the planner has no view.
    kept = _KeptForTheEnd()
    step = _run_to_the_end(home_png, kept, planner="fixed")
    assert (step.view, step.stop_reason, kept.asked_at) == (5, "grasp_found", [5])
    assert "last resort at the planner's last view" in step.stop_detail
    assert [s.state for s in step.stages].count("LAST_RESORT") == 1
    # At the view limit, likewise; a detector without one ends as before.
    kept = _KeptForTheEnd()
    step = _run_to_the_end(home_png, kept, planner="random", max_views=3)
    assert (step.view, step.stop_reason, kept.asked_at) == (3, "grasp_found", [3])
    assert "last resort at the view limit" in step.stop_detail
    step = _run_to_the_end(home_png, _Scripted([[]]), planner="random", max_views=3)
    assert (step.view, step.stop_reason) == (3, "view_limit")
    # One that keeps none is not asked: its episodes' records are as before.
    kept = _KeptForTheEnd()
    kept.keeps_last_resort = False  # type: ignore[misc]
    step = _run_to_the_end(home_png, kept, planner="fixed")
    assert (step.stop_reason, kept.asked_at) == ("planner_gave_up", [])
    assert "LAST_RESORT" not in [s.state for s in step.stages]


def test_antipodal_detectors_keep_the_flat_pairs_for_the_end_only_when_asked() -> None:
    from clouds import box_cloud
    from viewgrasp.grasp.registry import make_detector

    cloud = box_cloud((0.12, 0.015, 0.004), faces=((2, 1),), spacing=0.002)  # a bar from above
    flat, last = make_detector("antipodal2-flat"), make_detector("antipodal2-flatlast")
    assert flat.detect(cloud) and flat.last_resort(cloud) == []  # type: ignore[attr-defined]
    assert last.detect(cloud) == [] and last.last_resort(cloud)  # type: ignore[attr-defined]
    assert make_detector("antipodal2").last_resort(cloud) == []  # type: ignore[attr-defined]
    keeps = [d.keeps_last_resort for d in (flat, last, make_detector("antipodal2"))]  # type: ignore[attr-defined]
    assert keeps == [False, True, False]


@pytest.mark.parametrize("bad", [0, True, 1.5, "2"])
def test_a_bad_stop_rule_is_a_config_error(bad: object) -> None:
    with pytest.raises(viewgrasp.ConfigError, match="stable_views"):
        Explorer(stable_views=bad)  # type: ignore[arg-type]
    with pytest.raises(viewgrasp.ConfigError, match="stable_views"):
        EpisodeConfig(object="mug", pose=0, stable_views=bad)  # type: ignore[arg-type]
    with pytest.raises(viewgrasp.ConfigError, match="stable_distance_m"):
        Explorer(stable_distance_m=-0.01)


def test_the_default_stop_rule_leaves_episodes_and_benchmark_keys_as_before() -> None:
    from viewgrasp.bench.grid import BenchmarkSettings

    assert "stable_views" not in BenchmarkSettings().to_dict()
    assert BenchmarkSettings(stable_views=2).to_dict()["stable_views"] == 2
    assert BenchmarkSettings().hash != BenchmarkSettings(stable_views=2).hash


def test_a_part_that_raises_part_way_leaves_an_explorer_that_says_so(home_png: Path) -> None:
    class Raises:
        name = "raises-once"

        def __init__(self) -> None:
            self.calls = 0

        def detect(self, cloud, volume=None):  # type: ignore[no-untyped-def]
            self.calls += 1
            raise RuntimeError("a bug in a custom detector")

    explorer = Explorer(planner="fixed", detector=Raises())  # type: ignore[arg-type]
    frame = read_png(home_png)
    with pytest.raises(RuntimeError, match="a bug"):
        explorer.observe(frame, K, HOME, depth_scale=0.001)
    assert explorer.volume is not None and explorer.volume.frames == 1  # the map took it
    # The frame's map and cloud are in; retrying would take it twice: refused, with why.
    with pytest.raises(viewgrasp.ViewgraspError, match=r"cannot go on: frame 1 raised Runtime"):
        explorer.observe(frame, K, HOME, depth_scale=0.001)
    assert explorer.views == 0


def test_a_part_that_raises_before_any_state_changes_leaves_the_explorer_usable(
    home_png: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    import viewgrasp.explorer as explorer_module

    explorer = Explorer(planner="fixed", detector="antipodal")
    real = explorer_module.segment

    def fails(*args, **kwargs):  # type: ignore[no-untyped-def]
        raise RuntimeError("segmentation failed")

    monkeypatch.setattr(explorer_module, "segment", fails)
    with pytest.raises(RuntimeError, match="segmentation failed"):
        explorer.observe(read_png(home_png), K, HOME, depth_scale=0.001)
    monkeypatch.setattr(explorer_module, "segment", real)
    step = explorer.observe(read_png(home_png), K, HOME, depth_scale=0.001)  # nothing was in
    assert step.view == 1


def test_a_planner_instance_serves_one_explorer() -> None:
    import gc

    from viewgrasp.planners.registry import make_planner

    planner = make_planner("fixed")
    with pytest.raises(viewgrasp.ConfigError, match="rng"):
        Explorer(planner=planner, rng=-1)  # a construction that fails claims nothing
    first = Explorer(planner=planner)
    with pytest.raises(viewgrasp.ConfigError, match="already served an Explorer"):
        Explorer(planner=planner)
    del first
    gc.collect()
    # The first explorer is gone, but its planner keeps the views it was asked for (it has no
    # reset): it serves no other explorer.
    with pytest.raises(viewgrasp.ConfigError, match="pass a new instance"):
        Explorer(planner=planner)
    Explorer(planner="fixed")
    Explorer(planner="fixed")  # names make a new planner each time


def test_parts_and_values_of_the_wrong_kind_are_refused_before_any_frame(home_png: Path) -> None:
    from viewgrasp.perception.segmentation import SegmentationConfig
    from viewgrasp.planners.base import ViewSphere
    from viewgrasp.sensor import DepthNoise

    for kwargs, match in (
        ({"planner": None}, "planner must be a name or a Planner"),
        ({"planner": 3}, "next_view method"),
        ({"detector": None}, "detector must be a name or a GraspDetector"),
    ):
        with pytest.raises(viewgrasp.ConfigError, match=match):
            Explorer(**kwargs)  # type: ignore[arg-type]
    for make, match in (
        (lambda: SegmentationConfig(plane_sample_size=10.5), "plane_sample_size must be an"),
        (lambda: SegmentationConfig(normal_radius_m=-1.0), "normal_radius_m must be a number"),
        (lambda: SegmentationConfig(plane_band_sigmas=float("nan")), "plane_band_sigmas"),
        (lambda: SegmentationConfig(max_plane_tilt_deg=120.0), r"in \(0, 90\]"),
        (lambda: ViewSphere(radius_m=float("inf")), "radius_m must be a number > 0"),
        (lambda: ViewSphere(radius_m=True), "radius_m"),
        (lambda: ViewSphere(step_deg=180.0), r"in \(0, 180\)"),
        (lambda: DepthNoise(subpixel=float("inf")), "subpixel must be a number >= 0"),
        (lambda: Explorer(workspace_min_world="abc"), "workspace_min_world must be an array"),
    ):
        with pytest.raises(viewgrasp.ConfigError, match=match):
            make()
    explorer = Explorer(stable_distance_m=np.int64(0))  # numpy numbers are numbers
    depth = read_png(home_png)
    with pytest.raises(FrameError, match="K must be an array of numbers"):
        explorer.observe(depth, "K", HOME, depth_scale=0.001)  # type: ignore[arg-type]
    with pytest.raises(FrameError, match="T_world_cam must be an array of numbers"):
        explorer.observe(depth, K, "T", depth_scale=0.001)  # type: ignore[arg-type]
    assert explorer.observe(depth, K, HOME, depth_scale=np.array(0.001)).view == 1


def test_a_detector_that_returns_none_is_named() -> None:
    class Nothing:
        name = "nothing"

        def detect(self, cloud, volume=None):  # type: ignore[no-untyped-def]
            return None

    explorer = Explorer(detector=Nothing())  # type: ignore[arg-type]
    frame = render_box_mm(HOME)[0]
    with pytest.raises(viewgrasp.ViewgraspError, match=r"Nothing\.detect returned None"):
        explorer.observe(frame, K, HOME, depth_scale=0.001)


def test_first_frame_hints_for_an_inverse_pose_and_a_camera_of_another_unit(
    home_png: Path,
) -> None:
    depth_mm = read_png(home_png)
    # A few stray points in the box do not hide the hint on the pose (no cluster can form).
    inverse = Explorer(segmentation=viewgrasp.SegmentationConfig(min_cluster_points=10**6))
    step = inverse.observe(depth_mm, K, np.linalg.inv(HOME), depth_scale=0.001)
    assert "not its inverse" in step.stop_detail, step.stop_detail
    # A D405's 0.1 mm units read as millimetres: 10x too far, under the 20 m of DepthUnitError.
    d405 = Explorer().observe(depth_mm * 10, K, HOME, depth_scale=0.001)
    assert d405.stop_reason == "object_lost"
    assert "is depth_scale this camera's unit (0.0001 m for a D405" in d405.stop_detail
