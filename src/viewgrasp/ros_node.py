"""``viewgrasp ros``: the explorer as a ROS 1 node. It suggests views; the lab's controller moves.

Subscribes to a depth image (``sensor_msgs/Image``, 16UC1 in millimetres or 32FC1 in metres)
and its ``sensor_msgs/CameraInfo``, looks up the camera pose in TF (``world_frame`` ->
``camera_frame``, the optical frame, at the image's stamp), feeds each frame to
:class:`~viewgrasp.Explorer`, and publishes

- ``~next_view`` (``geometry_msgs/PoseStamped``, frame ``world_frame``): where to look next;
- ``~grasp`` (``geometry_msgs/PoseStamped``) and ``~grasp_width`` (``std_msgs/Float32``, m):
  the grasp once the stop decision finds one, as the pose of the Panda hand frame
  (``panda_hand``, ``Grasp.T_world_hand``: z approach, y closing; the fingertips' contact
  midpoint lies ``grasp_target_z_m`` = 10.5 cm ahead of it along z);
- ``~fused_cloud`` (``sensor_msgs/PointCloud2``, x y z float32, frame ``world_frame``).

and listens to ``~reset`` (``std_msgs/Empty``): a new exploration (a new Explorer, same
settings), for the next object or after a stop.

A camera streams frames at 30 Hz while the arm moves; a view is the first frame taken at the
pose the node asked for. After the first frame (any pose: the arm's start), a frame counts only
when its camera lies within ``view_tolerance_m`` and ``view_tolerance_deg`` of the last
``~next_view``, or when the camera has stood still ``substitute_after_s`` away from the last
view (a controller that could not reach the view stopped it elsewhere); the others are skipped.
Infinite tolerances take every new frame. ``~next_view`` and ``~grasp`` are not latched: a
controller that subscribes after a ``~reset`` must not be handed the last object's grasp.
Frames with no depth return at all (a camera warming up) are skipped, not counted. Bad frames
(an encoding other than 16UC1/32FC1, a size that is not the CameraInfo's, no TF at the stamp, a
frame older than the last view, a frame after the explorer stopped) are logged with what was
wrong, each kind once until the next view, and skipped: the node keeps running. The ROS side is
thin: :class:`FrameHandler` holds all the logic on plain arrays, so a ROS 2 node is a small
wrapper (rclpy subscriptions, a tf2 buffer, the same handler). Debian's ROS 1 Python packages
are built for the system Python; ``_import_ros`` appends ``/usr/lib/python3/dist-packages`` to
the path (after the venv's packages) when ``rospy`` is not importable otherwise.
"""

from __future__ import annotations

import math
import os
import sys
import threading
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import numpy.typing as npt

from ._errors import ConfigError, DepthUnitError, ViewgraspError
from .explorer import Explorer, ExplorerStep, has_return
from .geometry import make_pose, matrix_to_quat_wxyz, quat_wxyz_to_matrix

#: A frame counts as the view the node asked for when its camera is this near it (module doc).
VIEW_TOLERANCE_M = 0.02
VIEW_TOLERANCE_DEG = 5.0
#: ... or when the camera has stood still this long [s] away from the last view (module doc):
#: still = moved less than STILL_M and STILL_DEG between frames (an arm at rest; a D435's pose
#: from TF jitters by well under a millimetre).
SUBSTITUTE_AFTER_S = 1.0
STILL_M = 0.002
STILL_DEG = 0.5

__all__ = ["FrameHandler", "run_node"]

ENCODINGS: dict[str, tuple[np.dtype[Any], float]] = {
    "16UC1": (np.dtype("<u2"), 0.001),
    "32FC1": (np.dtype("<f4"), 1.0),
}


@dataclass
class FrameHandler:
    """Frames in, the explorer's answer out; every refusal is a message, never an exception.

    Attributes:
        explorer: the exploration in progress.
        factory: makes the next explorer on ``reset`` (None: ``reset`` is refused).
        view_tolerance_m, view_tolerance_deg: how near the requested view a frame's camera
            must be to count as it (module doc).
        substitute_after_s: a camera that has stood still this long [s] (its pose within
            ``STILL_M`` and ``STILL_DEG`` from frame to frame) away from the last view is where
            the controller took it instead of the requested view (out of its reach): that frame
            counts as the view. ``inf``: only the requested view counts.
        lock: held by ``handle`` and ``reset``; the node holds it while it publishes a step,
            so that a ``~reset`` from another callback thread never meets half a step.
    """

    explorer: Explorer
    factory: Callable[[], Explorer] | None = None
    view_tolerance_m: float = VIEW_TOLERANCE_M
    view_tolerance_deg: float = VIEW_TOLERANCE_DEG
    substitute_after_s: float = SUBSTITUTE_AFTER_S
    last_stamp_s: float = -np.inf
    log: list[str] = field(default_factory=list)
    lock: threading.RLock = field(default_factory=threading.RLock, repr=False)
    #: The view the explorer asked for last (None before the first frame and after a stop).
    requested_T_world_cam: npt.NDArray[np.float64] | None = None  # noqa: N815
    #: Kinds of skip logged since the last view (each once: frames come at 30 Hz).
    _logged: set[str] = field(default_factory=set)
    _last_view_pose: npt.NDArray[np.float64] | None = None
    _previous_pose: npt.NDArray[np.float64] | None = None
    _still_since_s: float = np.inf

    def __post_init__(self) -> None:
        for name in ("view_tolerance_m", "view_tolerance_deg", "substitute_after_s"):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, int | float) or not value >= 0:
                raise ConfigError(f"FrameHandler.{name} must be a number >= 0, got {value!r}")

    def _log_once(self, kind: str, message: str) -> None:
        if kind not in self._logged:
            self._logged.add(kind)
            self.log.append(f"{message} (logged once until the next view)")

    def reset(self) -> bool:
        """A new exploration from the next frame (``factory``'s explorer); False without one."""
        with self.lock:
            if self.factory is None:
                self.log.append("reset refused: this handler has no explorer factory")
                return False
            self.explorer = self.factory()
            self.requested_T_world_cam = self._last_view_pose = None
            self._logged.clear()
            self.log.append("reset: a new exploration starts with the next frame")
            return True

    def handle(
        self,
        data: bytes,
        encoding: str,
        width: int,
        height: int,
        K: npt.ArrayLike,
        info_size: tuple[int, int],
        T_world_cam: npt.ArrayLike | None,
        stamp_s: float,
        *,
        step_bytes: int | None = None,
        is_bigendian: bool = False,
    ) -> ExplorerStep | None:
        """One frame (the raw image bytes and their fields, the CameraInfo's K and (width,
        height), the camera pose at the stamp or None when TF had none; ``step_bytes``, the
        Image's ``step``, the bytes of a row, None for rows without padding); None when refused
        or skipped (the reason in ``log``, each kind once until the next view)."""
        with self.lock:
            again = "; publish to ~reset to explore again" if self.factory else ""
            ended = self.explorer.stop_reason or self.explorer.broken
            if ended:
                self._log_once(
                    "stopped", f"the explorer has stopped ({ended}); frames are ignored{again}"
                )
                return None
            refused = self._refusal(
                data, encoding, width, height, info_size, T_world_cam, stamp_s, step_bytes
            )
            if refused is not None:
                self._log_once(*refused)
                return None
            dtype, scale = ENCODINGS[encoding]
            if is_bigendian:
                dtype = dtype.newbyteorder(">")
            row = _row_bytes(step_bytes, width, dtype.itemsize)
            depth = np.ndarray(
                (height, width), dtype=dtype, buffer=data, strides=(row, dtype.itemsize)
            )
            if not has_return(depth):  # as the explorer judges it, before the view test
                self._log_once(
                    "empty",
                    f"frame at {stamp_s:.3f} s has no depth return (all 0, NaN or inf: a camera"
                    " warming up?): skipped, not counted as a view",
                )
                return None
            T = np.asarray(T_world_cam, dtype=np.float64)
            if not self._is_a_view(T, stamp_s):
                return None
            try:
                step = self.explorer.observe(
                    depth, K, T, depth_scale=scale if dtype.kind == "u" else None
                )
            except ViewgraspError as exc:
                hint = ""
                if isinstance(exc, DepthUnitError):  # its advice names depth_scale; not the node
                    hint = (" (REP 118: a 16UC1 image is in millimetres, a 32FC1 image in metres;"
                            f" this {encoding} image is not: fix its publisher)")  # fmt: skip
                kind = f"refused:{type(exc).__name__}:{str(exc)[:40]}"
                self._log_once(kind, f"frame at {stamp_s:.3f} s refused: {exc}{hint}")
                return None
            self.last_stamp_s = stamp_s
            self.requested_T_world_cam = step.next_T_world_cam
            self._last_view_pose = T
            self._logged.clear()
            return step

    def _is_a_view(self, T_world_cam: npt.NDArray[np.float64], stamp_s: float) -> bool:
        """Whether the frame counts as a view: the first one; one at the requested view; or
        one where the camera has stood still ``substitute_after_s`` away from the last view."""
        previous, self._previous_pose = self._previous_pose, T_world_cam
        still = _offset(previous, T_world_cam) if previous is not None else (np.inf, np.inf)
        if not (still[0] <= STILL_M and still[1] <= STILL_DEG):
            self._still_since_s = stamp_s
        target = self.requested_T_world_cam
        if target is None or self._last_view_pose is None:
            return True
        offset_m, offset_deg = _offset(target, T_world_cam)
        if offset_m <= self.view_tolerance_m and offset_deg <= self.view_tolerance_deg:
            return True
        moved_m, moved_deg = _offset(self._last_view_pose, T_world_cam)
        away = moved_m > self.view_tolerance_m or moved_deg > self.view_tolerance_deg
        if away and stamp_s - self._still_since_s >= self.substitute_after_s:
            self.log.append(
                f"frame at {stamp_s:.3f} s taken as the view: the camera has stood still for"
                f" {stamp_s - self._still_since_s:.1f} s, {100 * offset_m:.1f} cm and"
                f" {offset_deg:.1f} deg from the requested view (where the controller took it)"
            )
            return True
        x, y, z = target[:3, 3]
        self._log_once(
            "waiting",
            f"frame at {stamp_s:.3f} s skipped: waiting for the camera at the next view"
            f" ({x:.3f}, {y:.3f}, {z:.3f}) m; this frame's is {100 * offset_m:.1f} cm and"
            f" {offset_deg:.1f} deg from it (tolerance {100 * self.view_tolerance_m:g} cm,"
            f" {self.view_tolerance_deg:g} deg), or still for {self.substitute_after_s:g} s"
            " elsewhere",
        )
        return False

    def _refusal(
        self,
        data: bytes,
        encoding: str,
        width: int,
        height: int,
        info_size: tuple[int, int],
        T_world_cam: npt.ArrayLike | None,
        stamp_s: float,
        step_bytes: int | None = None,
    ) -> tuple[str, str] | None:
        """(kind, message) of a frame that cannot be taken, or None."""
        if encoding not in ENCODINGS:
            return "encoding", (f"depth image encoding {encoding!r} is not supported; valid: "
                                "16UC1 (millimetres) or 32FC1 (metres)")  # fmt: skip
        if (width, height) != tuple(info_size):
            return "size", (f"depth image is {width}x{height} but its CameraInfo says "
                            f"{info_size[0]}x{info_size[1]}")  # fmt: skip
        pixel = ENCODINGS[encoding][0].itemsize
        row = _row_bytes(step_bytes, width, pixel)
        if row < width * pixel:
            return "step", (f"depth image's step is {row} bytes a row, fewer than its {width}"
                            f" {encoding} pixels take ({width * pixel})")  # fmt: skip
        if len(data) != height * row:
            return "bytes", (f"depth image holds {len(data)} bytes, not {height} rows of {row}"
                             f" bytes ({width}x{height} {encoding})")  # fmt: skip
        if T_world_cam is None:
            return "tf", f"no camera pose in TF at {stamp_s:.3f} s: frame skipped"
        if stamp_s <= self.last_stamp_s:
            return "stale", (f"frame at {stamp_s:.3f} s is not newer than the last view's "
                             f"({self.last_stamp_s:.3f} s): skipped")  # fmt: skip
        return None


def _row_bytes(step_bytes: int | None, width: int, pixel_bytes: int) -> int:
    """The bytes of an image row: the Image's ``step``, or the pixels' bytes where it is None
    or 0 (a message that left it unset)."""
    return int(step_bytes or width * pixel_bytes)


def _offset(
    a: npt.NDArray[np.float64], b: npt.NDArray[np.float64]
) -> tuple[float, float]:
    """(distance [m], rotation angle [deg]) between two poses."""
    cos = (np.trace(a[:3, :3].T @ b[:3, :3]) - 1.0) / 2.0
    angle = math.degrees(math.acos(float(np.clip(cos, -1.0, 1.0))))
    return float(np.linalg.norm(a[:3, 3] - b[:3, 3])), angle


def pose_msg_fields(T: npt.ArrayLike) -> tuple[list[float], list[float]]:
    """(position xyz, orientation xyzw) of a (4, 4) pose, as ROS messages order them."""
    T = np.asarray(T, dtype=np.float64)
    w, x, y, z = matrix_to_quat_wxyz(T[:3, :3])
    return [float(v) for v in T[:3, 3]], [x, y, z, w]


def pose_from_fields(position: Any, orientation: Any) -> np.ndarray:
    """(4, 4) pose of a ROS position (x, y, z) and orientation (x, y, z, w)."""
    q = (orientation.w, orientation.x, orientation.y, orientation.z)
    return make_pose(quat_wxyz_to_matrix(q), [position.x, position.y, position.z])


_ROS_APT = (
    "Debian: apt-get install ros-base python3-rospy python3-sensor-msgs python3-geometry-msgs"
    " python3-tf2-ros"
)


def _import_ros() -> dict[str, Any]:
    """rospy, tf2_ros and the message modules the node uses, or a ViewgraspError naming the
    missing one and the packages to install."""
    import importlib

    names = ("rospy", "tf2_ros", "geometry_msgs.msg", "sensor_msgs.msg", "std_msgs.msg")
    try:
        import rospy  # noqa: F401
    except ImportError:
        sys.path.append("/usr/lib/python3/dist-packages")  # Debian's ROS, after the venv
    modules: dict[str, Any] = {}
    for name in names:
        try:
            modules[name] = importlib.import_module(name)
        except ImportError as exc:
            raise ViewgraspError(
                f"`viewgrasp ros` needs ROS 1's {name} ({exc}); {_ROS_APT}"
            ) from None
    return modules


def run_node(
    *,
    planner: str = "pca",
    detector: str | None = None,
    world_frame: str = "world",
    camera_frame: str = "camera_depth_optical_frame",
    depth_topic: str = "/camera/depth/image_rect_raw",
    info_topic: str = "/camera/depth/camera_info",
    max_views: int = 10,
    seed: int = 0,
    view_tolerance_m: float = VIEW_TOLERANCE_M,
    view_tolerance_deg: float = VIEW_TOLERANCE_DEG,
    substitute_after_s: float = SUBSTITUTE_AFTER_S,
) -> None:
    """Run the node until ROS shuts it down (see the module doc)."""
    kwargs: dict[str, Any] = {"max_views": max_views, "rng": seed}
    if detector is not None:
        kwargs["detector"] = detector

    def new_explorer() -> Explorer:
        return Explorer(planner, **kwargs)

    # A bad name or tolerance fails before ROS is asked (and on a machine without ROS).
    handler = FrameHandler(
        new_explorer(),
        factory=new_explorer,
        view_tolerance_m=view_tolerance_m,
        view_tolerance_deg=view_tolerance_deg,
        substitute_after_s=substitute_after_s,
    )
    ros = _import_ros()
    rospy, tf2_ros = ros["rospy"], ros["tf2_ros"]
    PoseStamped = ros["geometry_msgs.msg"].PoseStamped
    sensor_msgs = ros["sensor_msgs.msg"]
    CameraInfo, Image = sensor_msgs.CameraInfo, sensor_msgs.Image
    PointCloud2, PointField = sensor_msgs.PointCloud2, sensor_msgs.PointField
    std_msgs = ros["std_msgs.msg"]
    Empty, Float32, Header = std_msgs.Empty, std_msgs.Float32, std_msgs.Header
    try:
        rospy.init_node("viewgrasp", anonymous=False)
    except rospy.exceptions.ROSInitException as exc:  # e.g. Ctrl-C while no master answers
        master = os.environ.get("ROS_MASTER_URI", "(ROS_MASTER_URI unset)")
        raise ViewgraspError(
            f"the node could not start: {exc}; is a ROS master (`roscore`) running at {master}?"
        ) from None
    buffer = tf2_ros.Buffer()
    tf2_ros.TransformListener(buffer)
    # Not latched: a controller that subscribes later (after a ~reset, for the next object)
    # must not be handed the last exploration's view or grasp.
    next_pub = rospy.Publisher("~next_view", PoseStamped, queue_size=10)
    grasp_pub = rospy.Publisher("~grasp", PoseStamped, queue_size=1)
    width_pub = rospy.Publisher("~grasp_width", Float32, queue_size=1)
    cloud_pub = rospy.Publisher("~fused_cloud", PointCloud2, queue_size=1, latch=True)
    info: dict[str, Any] = {}

    def on_info(msg: Any) -> None:
        info["K"] = np.asarray(msg.K, dtype=np.float64).reshape(3, 3)
        info["size"] = (msg.width, msg.height)

    def pose_stamped(T: np.ndarray, stamp: Any) -> Any:
        msg = PoseStamped(header=Header(stamp=stamp, frame_id=world_frame))
        (msg.pose.position.x, msg.pose.position.y, msg.pose.position.z), quat = pose_msg_fields(T)
        o = msg.pose.orientation
        o.x, o.y, o.z, o.w = quat
        return msg

    def on_image(msg: Any) -> None:
        if "K" not in info:
            rospy.logwarn("viewgrasp: no CameraInfo on %s yet; frame skipped", info_topic)
            return
        T = None
        try:
            tf = buffer.lookup_transform(
                world_frame, camera_frame, msg.header.stamp, rospy.Duration(1.0)
            )
            T = pose_from_fields(tf.transform.translation, tf.transform.rotation)
        except (tf2_ros.LookupException, tf2_ros.ConnectivityException,
                tf2_ros.ExtrapolationException):  # fmt: skip
            pass
        with handler.lock:  # a ~reset waits until this frame's step is published
            step = handler.handle(bytes(msg.data), msg.encoding, msg.width, msg.height, info["K"],
                                  info["size"], T, msg.header.stamp.to_sec(), step_bytes=msg.step,
                                  is_bigendian=bool(msg.is_bigendian))  # fmt: skip
            while handler.log:
                rospy.logwarn("viewgrasp: %s", handler.log.pop(0))
            if step is None:
                return
            pts = np.asarray(handler.explorer.fused.points_world, dtype="<f4")
            fields = [PointField(n, 4 * i, PointField.FLOAT32, 1) for i, n in enumerate("xyz")]
            cloud_pub.publish(PointCloud2(
                header=Header(stamp=msg.header.stamp, frame_id=world_frame), height=1,
                width=len(pts), fields=fields, is_bigendian=False, point_step=12,
                row_step=12 * len(pts), data=pts.tobytes(), is_dense=True,
            ))  # fmt: skip
            if step.grasp is not None:
                grasp_pub.publish(pose_stamped(step.grasp.T_world_hand, msg.header.stamp))
                width_pub.publish(Float32(step.grasp.width_m))
                rospy.loginfo("viewgrasp: grasp found after %d views", handler.explorer.views)
            elif step.next_T_world_cam is not None:
                next_pub.publish(pose_stamped(step.next_T_world_cam, msg.header.stamp))
            else:
                rospy.logwarn("viewgrasp: stopped (%s): %s", step.stop_reason, step.stop_detail)

    def on_reset(_: Any) -> None:
        with handler.lock:
            handler.reset()
            while handler.log:
                rospy.loginfo("viewgrasp: %s", handler.log.pop(0))

    rospy.Subscriber("~reset", Empty, on_reset, queue_size=1)
    rospy.Subscriber(info_topic, CameraInfo, on_info, queue_size=1)
    rospy.Subscriber(depth_topic, Image, on_image, queue_size=1, buff_size=2**24)
    rospy.loginfo("viewgrasp: waiting for %s and TF %s -> %s", depth_topic, world_frame,
                  camera_frame)  # fmt: skip
    rospy.spin()
