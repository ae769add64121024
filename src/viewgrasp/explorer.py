"""The explorer: the loop without the simulator. Depth frames in, a grasp or the next view out.

``Explorer`` holds the fused cloud, the planner, the grasp detector and the stop rule, and sees
only what a real robot gives it: a depth image in metres, the camera's intrinsics, the camera's
pose and, optionally, the mask of the robot's own pixels (its self filter)::

    explorer = viewgrasp.Explorer(planner="fixed")           # the default detector
    step = explorer.observe(depth_m, K, T_world_cam)        # one call per frame
    if step.stop_reason is None:
        move_the_camera_to(step.next_T_world_cam)           # the lab's controller does this
    elif step.grasp is not None:
        grasp_with(step.grasp.T_world_hand, step.grasp.width_m)

The simulated episode (``state_machine.run_episode``) is the simulator feeding this class its
frames, so a simulated run and a run on a real camera share one code path. This module and the
packages it imports (``perception``, ``grasp``, ``planners``) never import the simulator or the
truth checks: the import contract in ``pyproject.toml`` (``make test``) fails if they do.

Stop rule (the report's state machine): a grasp found -> ``grasp_found``; nothing segmented in
the first view, or in ``MAX_LOST_VIEWS`` views in a row, or most of the cloud outside the map's
cube (an object larger than the cube, or one that moved) -> ``object_lost``; the view limit
reached -> ``view_limit``; the planner has no next view -> ``planner_gave_up``; before those two,
a detector that keeps grasps for the end (``LastResort.keeps_last_resort``) is asked for them,
and a grasp it gives is taken (``grasp_found``). Reachability is
the robot's business: a lab whose arm cannot reach ``next_T_world_cam`` ends the episode (or
sends another pose near ``next_look_at_world``) itself.
"""

from __future__ import annotations

import contextlib
import inspect
import time
import weakref
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any, Final, Literal

import numpy as np
import numpy.typing as npt

from ._errors import ConfigError, DepthUnitError, FrameError, ViewgraspError
from ._validate import is_integer, is_number, require
from .grasp.base import Grasp, GraspDetector, UncertainSpace, keeps_last_resort
from .grasp.registry import DEFAULT_DETECTOR, make_detector
from .perception.fusion import FusedCloud
from .perception.segmentation import SegmentationConfig, SegmentationResult, segment
from .perception.volume import VolumeMap, VolumeMapConfig, VoxelGrid
from .planners.base import ExplorationState, Planner, ViewSphere
from .planners.registry import make_planner
from .sensor import CameraIntrinsics, DepthFrame, DepthNoise

FloatArray = npt.NDArray[np.float64]
ExplorerStopReason = Literal["grasp_found", "object_lost", "view_limit", "planner_gave_up"]

#: Consecutive views with an empty segmentation after which the object counts as lost.
MAX_LOST_VIEWS: Final = 2
#: A principal point farther than this share of the image's size from its centre is K of
#: another image (another resolution, or the image transposed): calibrated depth cameras have
#: theirs within a few per cent of the centre (a D435's within 1 %).
PRINCIPAL_POINT_OFF_CENTRE: Final = 0.15
#: A float depth image whose median return exceeds this many "metres" is in another unit: no
#: depth camera of this kind sees 20 m (a D435 is specified to 10 m), while an image in
#: millimetres has its median in the hundreds.
MAX_PLAUSIBLE_MEDIAN_DEPTH_M: Final = 20.0
#: ... and one whose median return is nearer than this is too: a D435 returns nothing nearer
#: than ~0.1 m, while metres taken for millimetres (scaled twice) have their median near 0.001.
MIN_PLAUSIBLE_MEDIAN_DEPTH_M: Final = 0.05
#: Largest deviation of a pose's rotation from orthonormal (``|R^T R - I|``, det = +1) accepted.
RIGID_TOLERANCE: Final = 1e-6


@dataclass(frozen=True)
class Stage:
    """One stage of the explorer's work on a frame, for the episode's state record.

    Attributes:
        state: state name (``SEGMENT``, ``FUSE``, ``CHECK_GRASPQUALITY``, a planner's own stage
            such as ``COMPUTE_PCA``, ``COMPUTE_NEXTACTION``, ``DONE``, ``FAILED``).
        start_s: ``time.perf_counter()`` when it began, [s].
        duration_ms: how long it took, [ms].
        note: a short note (segmentation status, number of grasps, stop reason).
    """

    state: str
    start_s: float
    duration_ms: float
    note: str = ""


@dataclass(frozen=True)
class ExplorerStep:
    """What the explorer made of one frame.

    Attributes:
        view: 1-based number of this frame.
        grasps: grasps the detector accepted on the fused cloud, best first (may be empty).
        stop_reason: None while the explorer wants another view; else why it stopped.
        stop_detail: a sentence on the stop (empty while going on).
        next_T_world_cam: (4, 4) the next camera pose (optical frame), or None when stopped.
        next_look_at_world: (3,) the point that pose looks at (a robot that cannot reach the pose
            may look for a nearby view of it), or None.
        points_seen: object points segmented in this frame (after the voxel grid).
        fused_points: points in the fused cloud after this frame.
        segmentation: the segmentation of this frame (status, counts, plane, timings).
        robot_pixels: pixels the robot mask removed.
        volume: the map after this frame: voxels ``unknown`` / ``free`` / ``occupied``,
            ``frames`` integrated, and ``points_outside`` (fused points outside the map's cube);
            empty before the object was first seen.
        timings_ms: ``segment``, ``fuse``, ``map``, ``grasp`` and (when planned) ``next_view``,
            [ms].
        planner_info: the planner's numbers for the move after this frame (JSON-ready).
        stages: the stages of this frame in order, with their times (for state records).
    """

    view: int
    grasps: tuple[Grasp, ...]
    stop_reason: ExplorerStopReason | None
    stop_detail: str
    next_T_world_cam: FloatArray | None  # noqa: N815 (frames in names: T_world_cam)
    next_look_at_world: FloatArray | None
    points_seen: int
    fused_points: int
    segmentation: SegmentationResult
    robot_pixels: int
    volume: dict[str, int]
    timings_ms: dict[str, float]
    planner_info: dict[str, Any] = field(default_factory=dict)
    stages: tuple[Stage, ...] = ()

    @property
    def grasp(self) -> Grasp | None:
        """The best grasp, or None."""
        return self.grasps[0] if self.grasps else None

    @property
    def stopped(self) -> bool:
        """True when the explorer wants no more frames."""
        return self.stop_reason is not None


def _float_depth(depth: npt.NDArray[Any], depth_scale: float | None) -> npt.NDArray[np.float32]:
    """The (H, W) image as float32 metres (if its unit was given right: ``_plausible_metres``
    checks), or a ``FrameError`` saying how to convert it."""
    if depth.ndim != 2 or depth.shape[0] < 2 or depth.shape[1] < 2:
        what = f"a {type(depth.item()).__name__}" if depth.ndim == 0 else f"shape {depth.shape}"
        raise FrameError(f"depth image must be a 2-D (H, W) array, got {what}")
    kind = depth.dtype.kind
    if kind not in "fiu":
        raise FrameError(f"depth image must hold numbers, got dtype {depth.dtype}")
    if isinstance(depth_scale, np.ndarray) and depth_scale.shape == ():
        depth_scale = depth_scale.item()  # a 0-d array, as numpy's reductions give
    if depth_scale is not None:
        if not (is_number(depth_scale) and depth_scale > 0):
            raise FrameError(
                f"depth_scale must be a number > 0 (metres per unit), got {depth_scale!r}"
            )
        return (depth.astype(np.float64) * float(depth_scale)).astype(np.float32)
    if kind in "iu":
        raise DepthUnitError(
            f"depth image is {depth.dtype}, not metres: a RealSense 16UC1 image is in millimetres"
            " (its depth unit); pass depth_scale=0.001 (metres per unit) or a float32 image in"
            " metres"
        )
    return depth if depth.dtype == np.float32 else depth.astype(np.float32)


def _median_return(depth: npt.NDArray[Any]) -> float | None:
    """The median of a depth image's returns (finite, > 0) on every 7th row and column, or
    None when that sample holds none."""
    sample = depth[::7, ::7]
    with np.errstate(invalid="ignore"):
        returns = sample[np.isfinite(sample) & (sample > 0)]
    return float(np.median(returns)) if len(returns) else None


def _plausible_metres(
    depth: npt.NDArray[np.float32], depth_scale: float | None, *, integer: bool
) -> None:
    """A ``DepthUnitError`` naming the likely unit unless the median return of ``depth`` (the
    robot's own pixels already 0) is a distance a depth camera of this kind sees, in metres
    (``integer``: the image came as integers, scaled by ``depth_scale``)."""
    median = _median_return(depth)
    if median is None:
        return
    given = "" if depth_scale is None else f" after depth_scale={depth_scale!r}"
    if median > MAX_PLAUSIBLE_MEDIAN_DEPTH_M:
        raise DepthUnitError(
            f"depth image{given} has a median return of {median:.4g} 'metres', more than any"
            f" depth camera sees ({MAX_PLAUSIBLE_MEDIAN_DEPTH_M:.0f} m): it is in another unit;"
            " pass depth_scale in metres per unit (0.001 for millimetres) or an image in metres"
        )
    if median < MIN_PLAUSIBLE_MEDIAN_DEPTH_M:
        if depth_scale is None:
            unit = "is it in another unit (kilometres?)"
        elif integer:
            unit = "is depth_scale too small? (0.001 for millimetres)"
        else:
            unit = "is the image already in metres (then drop depth_scale)?"
        raise DepthUnitError(
            f"depth image{given} has a median return of {median:.4g} m, nearer than a depth"
            f" camera returns ({MIN_PLAUSIBLE_MEDIAN_DEPTH_M} m): {unit}"
        )


def has_return(depth: npt.NDArray[Any]) -> bool:
    """Whether some pixel of a depth image is a return: finite and > 0 (any unit)."""
    with np.errstate(invalid="ignore"):
        sample = depth[::7, ::7]
        if np.any(np.isfinite(sample) & (sample > 0)):  # the usual frame: a 1/49 look
            return True
        return bool(np.any(np.isfinite(depth) & (depth > 0)))


def _no_return_error(depth: npt.NDArray[np.float32]) -> FrameError:
    """The ``FrameError`` of an image without a return (``has_return`` False): it is no view
    of anything (a camera warming up, a dropped frame), and taking it as a view would move the
    planner on past a view never seen."""
    with np.errstate(invalid="ignore"):
        negative = int(np.count_nonzero(np.isfinite(depth) & (depth < 0)))
    why = f"; {negative} pixels are negative: a sign flipped?" if negative else ""
    return FrameError(
        f"the depth image has no return: no pixel is finite and > 0 (0, NaN and inf are no"
        f" return){why}; nothing was fused and the explorer is unchanged: pass the next frame"
        " (a camera's first frames can be empty)"
    )


def _takes_map(detector: GraspDetector) -> bool:
    """Whether ``detector.detect`` takes the map: detectors written before it existed take the
    cloud alone, and keep working."""
    try:
        params = inspect.signature(detector.detect).parameters.values()
    except (TypeError, ValueError):
        return True
    if any(p.kind in (p.VAR_POSITIONAL, p.VAR_KEYWORD) for p in params):
        return True
    return len(list(params)) >= 2


def intrinsics_from_K(
    K: npt.ArrayLike,
    width_px: int,
    height_px: int,
    *,
    principal_point_tolerance: float | None = PRINCIPAL_POINT_OFF_CENTRE,
) -> CameraIntrinsics:
    """``CameraIntrinsics`` of a 3x3 pinhole camera matrix for a (height, width) image.

    Raises:
        FrameError: K is not a finite 3x3 matrix with positive focal lengths, no skew and the
            last row (0, 0, 1), or its principal point lies outside the image or (unless
            ``principal_point_tolerance`` is None) farther than that share of the image's size
            from its centre.
    """
    K_arr = _numbers(K, "K", FrameError)
    if K_arr.shape != (3, 3):
        raise FrameError(f"K must be a 3x3 camera matrix, got shape {K_arr.shape}")
    if not np.all(np.isfinite(K_arr)):
        raise FrameError(f"K must be finite, got {K_arr.tolist()}")
    fx, fy, cx, cy = K_arr[0, 0], K_arr[1, 1], K_arr[0, 2], K_arr[1, 2]
    if not (fx > 0 and fy > 0):
        raise FrameError(f"K's focal lengths must be > 0 px, got fx = {fx}, fy = {fy}")
    if K_arr[0, 1] != 0 or K_arr[1, 0] != 0 or not np.array_equal(K_arr[2], [0.0, 0.0, 1.0]):
        raise FrameError(
            f"K must be [[fx, 0, cx], [0, fy, cy], [0, 0, 1]] (no skew), got {K_arr.tolist()}"
        )
    if not (0 <= cx <= width_px and 0 <= cy <= height_px):
        raise FrameError(
            f"K's principal point ({cx}, {cy}) px lies outside the {width_px}x{height_px} image:"
            " is K for another resolution, or in other units?"
        )
    centre_x, centre_y = (width_px - 1) / 2.0, (height_px - 1) / 2.0
    tol = principal_point_tolerance
    if tol is not None and (
        abs(cx - centre_x) > tol * width_px or abs(cy - centre_y) > tol * height_px
    ):
        raise FrameError(
            f"K's principal point ({cx}, {cy}) px is far from the centre ({centre_x},"
            f" {centre_y}) of the {width_px}x{height_px} image (more than {tol:.0%} of its"
            " size): is K for another resolution, or is the image transposed (pass it as"
            " (height, width))? For a cropped image whose K is right:"
            " Explorer(principal_point_tolerance=None)"
        )
    # The range limits are the sensor's business: a pixel with a return counts, whatever depth.
    return CameraIntrinsics(
        width_px=width_px,
        height_px=height_px,
        fx_px=float(fx),
        fy_px=float(fy),
        cx_px=float(cx),
        cy_px=float(cy),
        min_range_m=0.0,
        max_range_m=float("inf"),
    )


#: The planner instances an Explorer was given, by id (planners keep an episode's state, the
#: views taken, and have no reset: one serves one Explorer for its life; by id, since a
#: dataclass planner is not hashable), as weak references to them.
_CLAIMS: dict[int, weakref.ref[Any]] = {}


def _claim(planner: object) -> None:
    """Refuse a planner instance an Explorer was given before (living or not); else remember
    it."""
    for key, p in list(_CLAIMS.items()):  # forget the planners gone
        if p() is None:
            del _CLAIMS[key]
    held = _CLAIMS.get(id(planner))
    if held is not None and held() is planner:
        raise ConfigError(
            f"this {type(planner).__name__} instance already served an Explorer; planners keep"
            " an episode's state (the views taken) and have no reset: pass a new instance"
            " (viewgrasp.make_planner), or the planner's name"
        )
    with contextlib.suppress(TypeError):  # not weakly referenceable (slots): trusted
        _CLAIMS[id(planner)] = weakref.ref(planner)


def _numbers(value: object, name: str, error: type[ViewgraspError]) -> FloatArray:
    """``value`` as a float64 array, or ``error`` naming ``name`` when it holds no numbers."""
    try:
        return np.asarray(value, dtype=np.float64)
    except (TypeError, ValueError):
        raise error(f"{name} must be an array of numbers, got {value!r}") from None


def _corner(
    name: str, value: npt.ArrayLike | None, default: tuple[float, float, float]
) -> tuple[float, float, float]:
    """A workspace corner given as 3 finite numbers (any sequence or array), or the default."""
    if value is None:
        return default
    corner = _numbers(value, name, ConfigError).reshape(-1)
    if corner.shape != (3,) or not np.all(np.isfinite(corner)):
        raise ConfigError(f"{name} must be 3 finite numbers (x, y, z) [m], got {value!r}")
    return (float(corner[0]), float(corner[1]), float(corner[2]))


def rigid_pose(T_world_cam: npt.ArrayLike) -> FloatArray:
    """A (4, 4) float64 copy of a rigid pose, or a ``FrameError`` saying what is wrong."""
    T = _numbers(T_world_cam, "T_world_cam", FrameError).copy()
    if T.shape != (4, 4):
        raise FrameError(f"T_world_cam must be a 4x4 matrix, got shape {T.shape}")
    if not np.all(np.isfinite(T)):
        raise FrameError(f"T_world_cam must be finite, got {T.tolist()}")
    if not np.allclose(T[3], [0.0, 0.0, 0.0, 1.0], atol=RIGID_TOLERANCE, rtol=0):
        raise FrameError(f"T_world_cam's last row must be (0, 0, 0, 1), got {T[3].tolist()}")
    R = T[:3, :3]
    err = float(np.max(np.abs(R.T @ R - np.eye(3))))
    if np.linalg.det(R) < 0:
        raise FrameError(
            "T_world_cam is not rigid: its rotation is a reflection"
            f" (det = {np.linalg.det(R):.4f}); a camera pose's rotation has det +1: is an axis"
            " flipped (a left-handed frame)?"
        )
    if err > RIGID_TOLERANCE:
        raise FrameError(
            "T_world_cam is not rigid: its rotation must be orthonormal with det +1 to within"
            f" {RIGID_TOLERANCE:g} (|R^T R - I| = {err:.2g}, det = {np.linalg.det(R):.4f}); a"
            " rotation rounded when printed is made orthonormal again by"
            " scipy.spatial.transform.Rotation.from_matrix(R).as_matrix()"
        )
    return T


class Explorer:
    """Next-best-view exploration on depth frames, from any source.

    Args:
        planner: planner name (``viewgrasp.PLANNERS``) or a ``Planner`` instance (one per
            exploration: planners keep state, so an instance serves one Explorer, ever).
        detector: grasp detector name (``viewgrasp.DETECTORS``, or ``antipodal2-OPT[-OPT]``:
            ``viewgrasp.grasp.registry``) or a ``GraspDetector``.
        max_views: frames allowed before the explorer stops with ``view_limit`` (report: 10).
        sphere: the view sphere planners move on (radius 0.5 m, 10 deg steps by default);
            ignored when ``planner`` is an instance.
        workspace_min_world, workspace_max_world: corners of the pass-through box that holds
            the object and a patch of its table, world frame, [m] (default: 0.7 x 0.7 m about
            (0.30, 0) m, z from -0.05 to 0.60 m); override ``segmentation``'s box.
        segmentation: segmentation parameters (voxel leaf, table plane, clustering).
        depth_noise: the sensor's depth-noise model; it sets the width of the table band
            (default: RealSense D400).
        volume: the map's cube and resolution (``perception.volume``); the map is placed on
            the first frame that shows the object and every frame is integrated into it.
        rng: generator of the table plane's RANSAC sample; a seed or None for seed 0 (the
            simulated episode passes its own generator so that one seed drives the episode).
            An integer seed also seeds a planner given by name (``random``); otherwise 0.
        stable_views: the stop rule. 1 (the report's, and the default): stop at the first
            frame whose fused cloud gives a grasp. N > 1: stop only on a grasp that was
            accepted, within ``stable_distance_m`` of where it is now, in each of the last N
            frames, as active_grasp does (``NextBestView.best_grasp_prediction_is_stable``:
            the best grasp's voxel scored in each of its last T views), so that a grasp the
            next view refutes is not taken. At the view limit, or when the planner has no view
            left, the best grasp of the last frame is taken even if it is not stable yet.
        stable_distance_m: how far the centre of a grasp may move between the frames that
            accept it, [m] (one leaf of the fused cloud, 4 mm, is the order of its noise).
        principal_point_tolerance: a K whose principal point lies farther than this share of
            the image's size from its centre is refused as K of another image (another
            resolution, the image transposed); None: no such check (a cropped image whose K
            was moved with it).
        empty_frames: what a frame with no return at all (every pixel 0, NaN or inf) is.
            ``"refuse"`` (the default, for a real camera, whose first frames can be empty or
            which drops one): a ``FrameError``, the explorer unchanged, as the ROS node skips
            them. ``"count"`` (the simulated episode's, whose camera really looked there, at
            the sky): a view of nothing, which moves the planner on; after two in a row, or as
            the first frame, the explorer stops with ``object_lost``.
    """

    def __init__(
        self,
        planner: str | Planner = "pca",
        detector: str | GraspDetector = DEFAULT_DETECTOR,
        *,
        max_views: int = 10,
        sphere: ViewSphere | None = None,
        workspace_min_world: tuple[float, float, float] | None = None,
        workspace_max_world: tuple[float, float, float] | None = None,
        segmentation: SegmentationConfig | None = None,
        depth_noise: DepthNoise | None = None,
        volume: VolumeMapConfig | None = None,
        rng: np.random.Generator | int | None = None,
        stable_views: int = 1,
        stable_distance_m: float = 0.01,
        principal_point_tolerance: float | None = PRINCIPAL_POINT_OFF_CENTRE,
        empty_frames: str = "refuse",
    ) -> None:
        if not is_integer(max_views) or max_views < 1:
            raise ConfigError(f"max_views must be an integer >= 1, got {max_views!r}")
        self.stable_views = stable_views
        self.stable_distance_m = stable_distance_m
        require(self, nonnegative=("stable_distance_m",), integers=(("stable_views", 1),))
        self._recent_grasp_centres: list[FloatArray] = []
        for value, name, kind in (
            (sphere, "sphere", ViewSphere),
            (segmentation, "segmentation", SegmentationConfig),
            (depth_noise, "depth_noise", DepthNoise),
            (volume, "volume", VolumeMapConfig),
        ):
            if value is not None and not isinstance(value, kind):
                raise ConfigError(
                    f"{name} must be a {kind.__name__} (or None for the default), got {value!r}"
                )
        seed = is_integer(rng)
        planner_seed = int(rng) if seed else 0  # type: ignore[arg-type]
        self.planner: Planner = (
            make_planner(planner, sphere=sphere, seed=planner_seed)
            if isinstance(planner, str)
            else planner
        )
        self.detector: GraspDetector = (
            make_detector(detector) if isinstance(detector, str) else detector
        )
        for part, role, method, protocol in (
            (self.planner, "planner", "next_view", "Planner"),
            (self.detector, "detector", "detect", "GraspDetector"),
        ):
            if not callable(getattr(part, method, None)):
                raise ConfigError(
                    f"{role} must be a name or a {protocol} (an object with a {method} method),"
                    f" got {part!r}"
                )
        self._detector_takes_map = _takes_map(self.detector)
        seg = segmentation or SegmentationConfig()
        if workspace_min_world is not None or workspace_max_world is not None:
            seg = SegmentationConfig(
                **{
                    **seg.__dict__,
                    "workspace_min_world": _corner(
                        "workspace_min_world", workspace_min_world, seg.workspace_min_world
                    ),
                    "workspace_max_world": _corner(
                        "workspace_max_world", workspace_max_world, seg.workspace_max_world
                    ),
                }
            )
        self.segmentation = seg
        self.depth_noise = depth_noise or DepthNoise()
        self.max_views = int(max_views)
        if isinstance(rng, np.random.Generator):
            self._rng = rng
        elif rng is None or (seed and rng >= 0):
            self._rng = np.random.default_rng(0 if rng is None else int(rng))
        else:
            raise ConfigError(f"rng must be a numpy Generator or a seed >= 0, got {rng!r}")
        self.fused = FusedCloud(leaf_m=seg.voxel_leaf_m)
        self.volume_config = volume or VolumeMapConfig()
        self.volume: VolumeMap | None = None
        self._visited: list[FloatArray] = []
        self._lost = 0
        self._broken = ""  # why a frame raised part-way (observe refuses frames after it)
        self._frame_had_return = True  # the last frame had a return before the robot mask
        self.stop_reason: ExplorerStopReason | None = None
        if principal_point_tolerance is not None and not (
            is_number(principal_point_tolerance) and 0 < principal_point_tolerance <= 0.5
        ):
            raise ConfigError(
                "principal_point_tolerance must be a share of the image in (0, 0.5] or None (no"
                f" check), got {principal_point_tolerance!r}"
            )
        self.principal_point_tolerance = principal_point_tolerance
        if empty_frames not in ("refuse", "count"):
            raise ConfigError(f"empty_frames must be 'refuse' or 'count', got {empty_frames!r}")
        self.empty_frames = empty_frames
        if not isinstance(planner, str):  # last: a construction that fails claims nothing
            _claim(planner)

    @property
    def broken(self) -> str:
        """Why the explorer takes no more frames after a part of it raised part-way through
        one (its map and cloud hold that frame), or "" while it is usable."""
        return self._broken

    @property
    def views(self) -> int:
        """Frames observed so far."""
        return len(self._visited)

    @property
    def visited_world(self) -> FloatArray:
        """(K, 3) camera positions of the frames so far, oldest first, world frame, [m]."""
        return np.array(self._visited).reshape(-1, 3)

    def observe(
        self,
        depth_m: npt.ArrayLike,
        K: npt.ArrayLike,
        T_world_cam: npt.ArrayLike,
        robot_mask: npt.ArrayLike | None = None,
        *,
        depth_scale: float | None = None,
    ) -> ExplorerStep:
        """Take one frame: segment it, fuse it, look for a grasp, and decide the next view.

        Args:
            depth_m: (H, W) float image in metres, camera-z depth; 0 or NaN = no return. An
                integer image (a RealSense 16UC1 in millimetres) needs ``depth_scale``.
            K: (3, 3) camera matrix [[fx, 0, cx], [0, fy, cy], [0, 0, 1]], [px].
            T_world_cam: (4, 4) pose of the camera's optical frame (x right, y down, z forward)
                in the world frame (z up, the table top at the workspace's floor), [m].
            robot_mask: (H, W) bool, True on the robot's own pixels (from its self filter);
                they count as no return.
            depth_scale: metres per unit of ``depth_m`` (0.001 for millimetres).

        Raises:
            FrameError: a frame of the wrong shape, unit or type, one with no return at all
                (every pixel 0, NaN or inf: a camera's first frames can be), a bad K or a
                non-rigid pose (nothing is fused; the explorer's state is unchanged: pass the
                next frame).
            ViewgraspError: a frame after the explorer stopped, or after a part of it raised.
        """
        if self._broken:
            raise ViewgraspError(
                f"the explorer cannot go on: {self._broken} part-way, after its map and fused"
                " cloud took it; make a new Explorer (or fix the part that raised)"
            )
        if self.stop_reason is not None:  # not a FrameError: the frame is not what is wrong
            raise ViewgraspError(
                f"the explorer stopped ({self.stop_reason}) after {self.views} frame(s) and takes"
                " no more; make a new Explorer to explore again (the same object or the next)"
            )
        raw = np.asarray(depth_m)
        depth = _float_depth(raw, depth_scale)
        H, W = depth.shape
        intr = intrinsics_from_K(K, W, H, principal_point_tolerance=self.principal_point_tolerance)
        T = rigid_pose(T_world_cam)
        robot = 0
        if robot_mask is not None:
            mask = np.asarray(robot_mask)
            if mask.shape != depth.shape or mask.dtype != np.bool_:
                raise FrameError(
                    f"robot_mask must be a bool array of the depth image's shape {depth.shape},"
                    f" got {mask.dtype} {mask.shape}"
                )
        returns = has_return(depth)  # before the mask: a view the arm blocks is a view
        if not returns and self.empty_frames == "refuse":
            raise _no_return_error(depth)
        self._frame_had_return = returns
        if robot_mask is not None:
            robot = int(np.count_nonzero(mask))
            if robot:
                depth = np.array(depth, copy=True)
                depth[mask] = 0.0
        _plausible_metres(depth, depth_scale, integer=raw.dtype.kind in "iu")
        before = (self.fused, self.volume, self.volume.frames if self.volume else 0)
        try:
            return self._step(DepthFrame(depth, intr, T), robot)
        except Exception as exc:
            # A part (a custom detector, a planner) raised with the frame part-way in: once the
            # map or the cloud holds it (the views do not), going on (or retrying the frame,
            # which would take it twice) would build on that: said so from now on.
            after = (self.fused, self.volume, self.volume.frames if self.volume else 0)
            if after[0] is not before[0] or after[1] is not before[1] or after[2] != before[2]:
                self._broken = f"frame {self.views + 1} raised {type(exc).__name__}: {exc}"
            raise

    def _first_stable(self, grasps: tuple[Grasp, ...]) -> int | None:
        """Index of the first grasp (best first) that the stop rule takes now, or None; and
        remembers this frame's grasps for the next frames (``stable_views``)."""
        need = self.stable_views - 1  # earlier frames that must have accepted it too
        if not need:  # the report's rule: the first grasp, nothing to remember
            return 0 if grasps else None
        centres = np.array([(g.contact_a_world + g.contact_b_world) / 2.0 for g in grasps])
        earlier = self._recent_grasp_centres[-need:]
        self._recent_grasp_centres = [*earlier, centres.reshape(-1, 3)]
        if not grasps or len(earlier) < need:
            return None
        for i, centre in enumerate(centres):
            near = (
                len(seen)
                and np.min(np.linalg.norm(seen - centre, axis=1)) <= self.stable_distance_m
                for seen in earlier
            )
            if all(near):
                return i
        return None

    def _uncertain_source(
        self, detector: UncertainSpace, grid: VoxelGrid | None, stages: list[Stage]
    ) -> Callable[[], FloatArray | None]:
        """The detector's uncertain space of this frame, for ``ExplorationState.uncertain_source``
        (which asks it once, when a planner first reads it), its time recorded in ``stages`` as
        ``GRASP_UNCERTAINTY``."""
        fused = self.fused

        def uncertain_space() -> FloatArray | None:
            t = time.perf_counter()
            found = detector.uncertain_space(fused, grid)
            stages.append(Stage("GRASP_UNCERTAINTY", t, (time.perf_counter() - t) * 1e3))
            return found

        return uncertain_space

    def _last_resort(
        self, grid: VoxelGrid | None, stages: list[Stage], timings: dict[str, float]
    ) -> tuple[Grasp, ...]:
        """The detector's last-resort grasps (``LastResort``), asked when the exploration
        would end without a grasp; their time goes to the frame's grasp stage."""
        detector = self.detector
        if not keeps_last_resort(detector):
            return ()
        if not len(self.fused):
            return ()
        t = time.perf_counter()
        found = tuple(detector.last_resort(self.fused, grid))
        ms = (time.perf_counter() - t) * 1e3
        stages.append(Stage("LAST_RESORT", t, ms, f"{len(found)}"))
        timings["grasp"] = timings.get("grasp", 0.0) + ms
        return found

    def _never_seen_hint(self, seg: SegmentationResult, frame: DepthFrame, robot: int) -> str:
        """What a first frame that shows no object says about its inputs: where its points
        went, and what to check."""
        cfg = self.segmentation
        lo, hi = (
            tuple(round(float(v), 3) for v in corner)
            for corner in (cfg.workspace_min_world, cfg.workspace_max_world)
        )
        check = (
            "; check that the object stands in the workspace box and that T_world_cam is the"
            " camera's pose in the world frame (its optical frame, in metres), not its inverse"
        )
        if seg.status == "no_depth":
            if self._frame_had_return:  # every return under the mask
                return f": robot_mask covers every pixel with a return ({robot} masked)"
            return ": the depth image has no return (every pixel 0, NaN or inf)"
        if seg.status == "empty_workspace":
            return (
                f": no pixel drawn for the table fit ({3 * cfg.plane_sample_size} draws) lies in"
                f" the workspace box {lo}-{hi} m{self._unit_hint(frame)}{check}"
            )
        if seg.status != "no_object":
            return ""
        where, table_too_high = "", False
        if seg.plane_world is not None and abs(seg.plane_world[2]) > 0.9:
            a, b, c, d = seg.plane_world
            x, y = ((lo[i] + hi[i]) / 2.0 for i in (0, 1))  # under the workspace's centre
            table_z = -(a * x + b * y + d) / c
            where = f" (fitted at z = {table_z:.3f} m)"
            floor = float(cfg.workspace_min_world[2])
            table_too_high = table_z > floor + 0.10
            if table_too_high:
                check = (
                    f": the table plane was fitted at z = {table_z:.3f} m, {table_z - floor:.2f}"
                    f" m above the workspace's floor (z = {floor} m): the top of an object"
                    " larger than the view, taken for the table?"
                )
        if seg.num_in_workspace >= cfg.min_cluster_points and not table_too_high:
            check = (
                f", in no cluster of {cfg.min_cluster_points} or more voxels (noise, or an object"
                " too small or too far to see)"
            )
        return (
            f": of {seg.num_pixels_valid} pixels with a return, {seg.num_table} lie on the table"
            f" plane{where} and {seg.num_in_workspace} above it in the workspace box {lo}-{hi}"
            f" m{check}"
        )

    def _unit_hint(self, frame: DepthFrame) -> str:
        """A word on the depth unit when the frame's median return lies well beyond the
        workspace box's farthest corner from the camera (a camera whose unit is not 1 mm, a
        D405's 0.1 mm or an L515's 0.25 mm, read as millimetres), else ""."""
        median = _median_return(frame.depth_m)
        if median is None:
            return ""
        cfg = self.segmentation
        corners = np.array(
            [[x, y, z] for x in (cfg.workspace_min_world[0], cfg.workspace_max_world[0])
             for y in (cfg.workspace_min_world[1], cfg.workspace_max_world[1])
             for z in (cfg.workspace_min_world[2], cfg.workspace_max_world[2])]
        )  # fmt: skip
        farthest = float(np.max(np.linalg.norm(corners - frame.T_world_cam[:3, 3], axis=1)))
        if median <= 1.5 * farthest:
            return ""
        return (
            f"; its median return is {median:.2f} m, farther than any corner of the box"
            f" ({farthest:.2f} m): is depth_scale this camera's unit (0.0001 m for a D405,"
            " 0.00025 m for an L515, 0.001 m for a D435)?"
        )

    def _unstable_detail(self, when: str) -> str:
        return (
            f"taken at {when}: not yet accepted in {self.stable_views} frames in a row"
            f" (stable_views)"
        )

    def _step(self, frame: DepthFrame, robot_pixels: int) -> ExplorerStep:
        view = self.views + 1
        stages: list[Stage] = []
        timings: dict[str, float] = {}

        def stage(state: str, start: float, note: str = "") -> float:
            ms = (time.perf_counter() - start) * 1e3
            stages.append(Stage(state, start, ms, note))
            return ms

        T = frame.T_world_cam
        t = time.perf_counter()
        seg = segment(frame, config=self.segmentation, noise=self.depth_noise, rng=self._rng)
        timings["segment"] = stage("SEGMENT", t, seg.status)
        t = time.perf_counter()
        self.fused = self.fused.fuse(
            seg.points_world,
            normals_world=seg.normals_world,
            viewpoint_world=T[:3, 3],
            view_id=view - 1,
        )
        timings["fuse"] = stage("FUSE", t)
        t = time.perf_counter()
        if self.volume is None and len(seg.points_world):
            self.volume = VolumeMap.from_points(
                seg.points_world, self.volume_config, plane_world=seg.plane_world
            )
        grid = None
        if self.volume is not None:
            self.volume.integrate(frame.depth_m, frame.intrinsics, T)
            grid = self.volume.grid()
            timings["map"] = stage("INTEGRATE_MAP", t)
        t = time.perf_counter()
        grasps: tuple[Grasp, ...] = ()
        if len(self.fused):
            found = (
                self.detector.detect(self.fused, grid)
                if self._detector_takes_map
                else self.detector.detect(self.fused)
            )
            if found is None:
                raise ViewgraspError(
                    f"the detector {type(self.detector).__name__}.detect returned None; it must"
                    " return a list of Grasp, best first (empty for none)"
                )
            grasps = tuple(found)
        timings["grasp"] = stage("CHECK_GRASPQUALITY", t, f"{len(grasps)}")
        stable = self._first_stable(grasps)
        if stable:  # the stable grasp first: it is the one the episode takes
            grasps = (grasps[stable], *grasps[:stable], *grasps[stable + 1 :])
        self._visited.append(T[:3, 3].copy())
        self._lost = self._lost + 1 if len(seg.points_world) == 0 else 0

        # Fused points outside the map's cube: recorded every view, and a stop when most are.
        outside = grid.points_outside(self.fused.points_world) if grid is not None else 0
        reason: ExplorerStopReason | None = None
        detail = ""
        next_T = look_at = None
        info: dict[str, Any] = {}
        if grasps and stable is not None:
            stage("DONE", time.perf_counter())
            reason = "grasp_found"
        elif outside > 0.5 * len(self.fused):
            reason, detail = "object_lost", (
                f"the object left the map, or is larger than it: {outside} of"
                f" {len(self.fused)} fused points lie outside its"
                f" {self.volume_config.side_m:.2f} m cube (for objects larger than ~0.3 m raise"
                " VolumeMapConfig.side_m; if the object is smaller, the points outside may be the"
                " table or noise the segmentation kept: a camera noisier than ``depth_noise``"
                " models, or a T_world_cam given inverted)"
            )
            stage("FAILED", time.perf_counter(), reason)
        elif len(self.fused) == 0 or self._lost >= MAX_LOST_VIEWS:
            what = (
                "never seen" if len(self.fused) == 0 else f"not seen in the last {self._lost} views"
            )
            reason, detail = "object_lost", f"object {what} (segmentation: {seg.status})"
            if len(self.fused) == 0:
                detail += self._never_seen_hint(seg, frame, robot_pixels)
            stage("FAILED", time.perf_counter(), reason)
        elif view == self.max_views and grasps:
            reason, detail = "grasp_found", self._unstable_detail("the view limit")
            stage("DONE", time.perf_counter(), detail)
        elif view == self.max_views and (last := self._last_resort(grid, stages, timings)):
            grasps = last
            reason, detail = "grasp_found", "a last resort at the view limit (no grasp before)"
            stage("DONE", time.perf_counter(), detail)
        elif view == self.max_views:
            reason, detail = "view_limit", f"no grasp in {view} views"
            stage("FAILED", time.perf_counter(), reason)
        else:
            t = time.perf_counter()
            uncertain_stages: list[Stage] = []
            source = None
            if getattr(self.planner, "wants_uncertain_space", False) and isinstance(
                self.detector, UncertainSpace
            ):
                source = self._uncertain_source(self.detector, grid, uncertain_stages)
            state = ExplorationState(
                self.fused, T, self.visited_world[:-1], view, grid, uncertain_source=source
            )
            decision = self.planner.next_view(state)
            planned_ms = (time.perf_counter() - t) * 1e3
            stages += uncertain_stages
            for name, ms in decision.stages_ms.items():
                stages.append(Stage(name, t, ms))
            stages.append(Stage("COMPUTE_NEXTACTION", t, planned_ms))
            timings["next_view"] = planned_ms
            info = decision.info
            if decision.T_world_cam is None and grasps:
                reason = "grasp_found"
                detail = self._unstable_detail(f"the planner's last view ({decision.reason})")
                stage("DONE", time.perf_counter(), detail)
            elif decision.T_world_cam is None and (
                last := self._last_resort(grid, stages, timings)
            ):
                grasps = last
                reason = "grasp_found"
                detail = f"a last resort at the planner's last view ({decision.reason})"
                stage("DONE", time.perf_counter(), detail)
            elif decision.T_world_cam is None:
                reason, detail = "planner_gave_up", decision.reason
                stage("FAILED", time.perf_counter(), reason)
            else:
                next_T = np.array(decision.T_world_cam, dtype=np.float64)
                if decision.look_at_world is not None:
                    look_at = np.array(decision.look_at_world, dtype=np.float64)
        self.stop_reason = reason
        volume_info: dict[str, int] = {}
        if grid is not None:
            volume_info = {
                "frames": grid.frames,
                **grid.counts(),
                "points_outside": outside,
            }
        return ExplorerStep(
            view=view,
            grasps=grasps,
            stop_reason=reason,
            stop_detail=detail,
            next_T_world_cam=next_T,
            next_look_at_world=look_at,
            points_seen=len(seg.points_world),
            fused_points=len(self.fused),
            segmentation=seg,
            robot_pixels=robot_pixels,
            volume=volume_info,
            timings_ms=timings,
            planner_info=info,
            stages=tuple(stages),
        )
