"""ros_node.py: bad frames are refused with the reason (no ROS needed), and on a real roscore the
node's next views are the offline explorer's on the same frames of a recorded episode."""

from __future__ import annotations

import os
import shutil
import socket
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from viewgrasp import ConfigError, Explorer
from viewgrasp.episode import EpisodeConfig
from viewgrasp.ros_node import FrameHandler, pose_from_fields, pose_msg_fields
from viewgrasp.state_machine import run_episode
from viewgrasp.viz.replay import replay

K = np.array([[385.0, 0, 319.5], [0, 385.0, 239.5], [0, 0, 1]])


@pytest.fixture(scope="module")
def frames() -> list[tuple[np.ndarray, np.ndarray]]:
    """(depth in mm as uint16, camera pose) of a fixed-path sugar box episode, free camera."""
    result = run_episode(EpisodeConfig(object="sugar_box", pose=0, planner="fixed", robot="free",
                                       max_views=4))  # fmt: skip
    views = replay(result)
    assert len(views) >= 2
    out = []
    for v in views:
        mm = np.round(np.nan_to_num(v.depth_m.astype(np.float64)) * 1000).astype("<u2")
        out.append((mm, v.T_world_cam))
    return out


def test_bad_frames_are_refused_with_what_was_wrong(
    frames: list[tuple[np.ndarray, np.ndarray]],
) -> None:
    handler = FrameHandler(Explorer("fixed"))
    mm, T = frames[0]
    data = mm.tobytes()
    assert handler.handle(data, "rgb8", 640, 480, K, (640, 480), T, 1.0) is None
    assert "16UC1" in handler.log[-1] and "32FC1" in handler.log[-1]
    assert handler.handle(data, "16UC1", 640, 480, K, (320, 240), T, 1.0) is None
    assert "CameraInfo says 320x240" in handler.log[-1]
    assert handler.handle(data[:-2], "16UC1", 640, 480, K, (640, 480), T, 1.0) is None
    assert "bytes" in handler.log[-1]
    assert handler.handle(data, "16UC1", 640, 480, K, (640, 480), None, 1.0) is None
    assert "no camera pose in TF" in handler.log[-1]
    metres = (mm.astype(np.float32) * 1000).tobytes()  # 32FC1 in the wrong unit
    assert handler.handle(metres, "32FC1", 640, 480, K, (640, 480), T, 1.0) is None
    assert "unit" in handler.log[-1] and "REP 118" in handler.log[-1]
    empty = np.zeros_like(mm).tobytes()  # a camera warming up: skipped, logged once
    assert handler.handle(empty, "16UC1", 640, 480, K, (640, 480), T, 1.1) is None
    assert handler.handle(empty, "16UC1", 640, 480, K, (640, 480), T, 1.2) is None
    assert sum("no depth return" in line for line in handler.log) == 1
    assert handler.handle(data, "16UC1", 640, 480, K, (640, 480), T, 2.0) is not None
    assert handler.handle(data, "16UC1", 640, 480, K, (640, 480), T, 1.5) is None
    assert "not newer" in handler.log[-1]
    assert handler.explorer.views == 1  # only the good frame counted


def test_a_stream_counts_one_view_per_requested_pose(
    frames: list[tuple[np.ndarray, np.ndarray]],
) -> None:
    # A camera streams 30 frames a second while the arm stands and moves: only the first frame
    # (the arm's start) and then a frame at each requested view are views.
    handler = FrameHandler(Explorer("fixed", rng=0))
    mm, T = frames[0]
    data = mm.tobytes()
    first = handler.handle(data, "16UC1", 640, 480, K, (640, 480), T, 0.0)
    assert first is not None and first.next_T_world_cam is not None
    for i in range(1, 31):  # a second at the start pose: not the next view
        assert handler.handle(data, "16UC1", 640, 480, K, (640, 480), T, i / 30) is None
    assert handler.explorer.views == 1
    assert sum("waiting for the camera" in line for line in handler.log) == 1
    near = first.next_T_world_cam.copy()
    near[:3, 3] += [0.01, 0.0, 0.0]  # 1 cm off: within the 2 cm tolerance
    mm2 = frames[1][0]
    step = handler.handle(mm2.tobytes(), "16UC1", 640, 480, K, (640, 480), near, 2.0)
    assert step is not None and handler.explorer.views == 2
    # A view out of the controller's reach: it stops the camera elsewhere; once the camera has
    # stood still there for a second, away from the last view, that frame is the view.
    requested = step.next_T_world_cam
    assert requested is not None
    elsewhere = requested.copy()
    elsewhere[:3, 3] += [0.0, 0.10, 0.0]
    for i in range(30):  # on the way: moving (1 cm a frame), never a view
        passing = elsewhere.copy()
        passing[:3, 3] += [0.0, 0.0, 0.01 * (30 - i)]
        assert handler.handle(data, "16UC1", 640, 480, K, (640, 480), passing, 3 + i / 30) is None
    taken = [handler.handle(data, "16UC1", 640, 480, K, (640, 480), elsewhere, 4 + i / 30)
             for i in range(40)]  # fmt: skip
    counted = [i for i, t in enumerate(taken) if t is not None]
    assert counted == [30] and handler.explorer.views == 3  # 1.0 s after it stopped
    assert "taken as the view" in "\n".join(handler.log)
    # Refusals of one kind are logged once until the next view.
    before = len(handler.log)
    for i in range(5):
        handler.handle(data, "16UC1", 640, 480, K, (640, 480), None, 6 + i)
    assert len(handler.log) == before + 1 and "no camera pose in TF" in handler.log[-1]
    # Infinite tolerances take every new frame, as before.
    every = FrameHandler(Explorer("fixed", rng=0), view_tolerance_m=np.inf,
                         view_tolerance_deg=np.inf)  # fmt: skip
    for i in range(3):
        every.handle(data, "16UC1", 640, 480, K, (640, 480), T, float(i))
    assert every.explorer.views == 3
    with pytest.raises(ConfigError, match="view_tolerance_m"):
        FrameHandler(Explorer("fixed"), view_tolerance_m=-1.0)


def test_a_stopped_explorer_is_logged_once_and_reset_starts_again(
    frames: list[tuple[np.ndarray, np.ndarray]],
) -> None:
    mm, T = frames[0]
    handler = FrameHandler(Explorer("fixed", max_views=1), factory=lambda: Explorer("fixed"))
    assert handler.handle(mm.tobytes(), "16UC1", 640, 480, K, (640, 480), T, 0.0) is not None
    assert handler.explorer.stop_reason is not None  # the view limit of 1
    for i in range(1, 4):
        assert handler.handle(mm.tobytes(), "16UC1", 640, 480, K, (640, 480), T, i) is None
    assert sum("has stopped" in line for line in handler.log) == 1
    assert "~reset" in handler.log[-1]
    assert handler.reset()
    assert handler.explorer.views == 0 and handler.explorer.stop_reason is None
    assert handler.handle(mm.tobytes(), "16UC1", 640, 480, K, (640, 480), T, 5.0) is not None
    assert handler.explorer.views == 1
    assert not FrameHandler(Explorer("fixed")).reset()  # no factory: refused, said so


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def _ros_available() -> bool:
    if shutil.which("roscore") is None:
        return False
    sys.path.append("/usr/lib/python3/dist-packages")
    try:
        import rospy  # noqa: F401
    except ImportError:
        return False
    return True


@pytest.mark.skipif(
    not _ros_available() and not os.environ.get("CI"), reason="ROS 1 is not installed"
)
def test_the_node_on_a_real_roscore_suggests_the_offline_views(
    frames: list[tuple[np.ndarray, np.ndarray]], tmp_path: Path
) -> None:
    assert _ros_available(), "CI installs ROS 1 (.ci/run); it must be there"
    import rospy
    import tf2_ros
    from geometry_msgs.msg import PoseStamped, TransformStamped
    from sensor_msgs.msg import CameraInfo, Image

    offline = Explorer("fixed", rng=0)
    expected = []
    for mm, T in frames:
        step = offline.observe(mm, K, T, depth_scale=0.001)
        if step.next_T_world_cam is None:
            break
        expected.append(step.next_T_world_cam[:3, 3])
    assert expected, "the episode has views to suggest"
    # The episode's last frame stops on a grasp: the node publishes the hand's pose for it.
    assert step.grasp is not None and len(frames) == len(expected) + 1
    env = {**os.environ, "ROS_MASTER_URI": f"http://127.0.0.1:{_free_port()}",
           "ROS_HOME": str(tmp_path), "ROS_LOG_DIR": str(tmp_path)}  # fmt: skip
    port = env["ROS_MASTER_URI"].rsplit(":", 1)[1]
    core = subprocess.Popen(["roscore", "-p", port], env=env, stdout=subprocess.DEVNULL,
                            stderr=subprocess.DEVNULL, start_new_session=True)  # fmt: skip
    node = None
    try:
        os.environ.update({k: env[k] for k in ("ROS_MASTER_URI", "ROS_HOME", "ROS_LOG_DIR")})
        time.sleep(3)
        node = subprocess.Popen(
            [sys.executable, "-m", "viewgrasp.cli", "ros", "--planner", "fixed"], env=env,
            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, start_new_session=True,
        )  # fmt: skip
        rospy.init_node("viewgrasp_test", anonymous=True, disable_signals=True)
        got: list[np.ndarray] = []
        rospy.Subscriber("/viewgrasp/next_view", PoseStamped,
                         lambda m: got.append(np.array([m.pose.position.x, m.pose.position.y,
                                                        m.pose.position.z])))  # fmt: skip
        grasps: list[np.ndarray] = []
        rospy.Subscriber("/viewgrasp/grasp", PoseStamped,
                         lambda m: grasps.append(pose_from_fields(m.pose.position,
                                                                  m.pose.orientation)))  # fmt: skip
        info_pub = rospy.Publisher("/camera/depth/camera_info", CameraInfo, queue_size=1,
                                   latch=True)  # fmt: skip
        image_pub = rospy.Publisher("/camera/depth/image_rect_raw", Image, queue_size=1)
        tf_pub = tf2_ros.TransformBroadcaster()
        info = CameraInfo(width=640, height=480, K=list(K.reshape(-1)))
        info_pub.publish(info)
        deadline = time.time() + 60
        while image_pub.get_num_connections() == 0 and time.time() < deadline:
            time.sleep(0.2)
        for k, (mm, T) in enumerate(frames):
            stamp = rospy.Time.from_sec(10.0 + k)
            tf = TransformStamped()
            tf.header.stamp, tf.header.frame_id = stamp, "world"
            tf.child_frame_id = "camera_depth_optical_frame"
            (tf.transform.translation.x, tf.transform.translation.y,
             tf.transform.translation.z), q = pose_msg_fields(T)  # fmt: skip
            r = tf.transform.rotation
            r.x, r.y, r.z, r.w = q
            for _ in range(3):
                tf_pub.sendTransform(tf)
                time.sleep(0.1)
            image = Image(width=640, height=480, encoding="16UC1", is_bigendian=0, step=1280,
                          data=mm.tobytes())  # fmt: skip
            image.header.stamp, image.header.frame_id = stamp, "camera_depth_optical_frame"
            image_pub.publish(image)
            wait = time.time() + 30
            while len(got) + len(grasps) <= k and time.time() < wait:
                time.sleep(0.1)
        assert len(got) == len(expected)
        for a, b in zip(got, expected, strict=True):
            np.testing.assert_allclose(a, b, atol=1e-9)
        assert len(grasps) == 1
        np.testing.assert_allclose(grasps[0], step.grasp.T_world_hand, atol=1e-6)
        assert np.linalg.norm(grasps[0][:3, 3] - step.grasp.T_world_grasp[:3, 3]) > 0.1
    finally:
        for p in (node, core):
            if p is not None:
                os.killpg(p.pid, 15)
                p.wait(timeout=20)


def test_an_explorer_broken_by_its_detector_is_logged_once_with_the_reset(
    frames: list[tuple[np.ndarray, np.ndarray]],
) -> None:
    class Raises:
        name = "raises"

        def detect(self, cloud, volume=None):  # type: ignore[no-untyped-def]
            raise RuntimeError("a bug in a custom detector")

    mm, T = frames[0]
    handler = FrameHandler(Explorer("fixed", Raises()),  # type: ignore[arg-type]
                           factory=lambda: Explorer("fixed"))  # fmt: skip
    with pytest.raises(RuntimeError, match="a bug"):
        handler.handle(mm.tobytes(), "16UC1", 640, 480, K, (640, 480), T, 0.0)
    for i in range(1, 4):
        assert handler.handle(mm.tobytes(), "16UC1", 640, 480, K, (640, 480), T, i) is None
    stopped = [line for line in handler.log if "has stopped" in line]
    assert len(stopped) == 1 and "frame 1 raised RuntimeError" in stopped[0]
    assert "~reset" in stopped[0]
    assert handler.reset() and handler.explorer.broken == ""


def test_padded_rows_and_big_endian_images_give_the_same_view(
    frames: list[tuple[np.ndarray, np.ndarray]],
) -> None:
    # sensor_msgs/Image's step (bytes a row, padding included) and is_bigendian are read: the
    # same frame padded by 64 bytes a row, or big-endian, gives the step of the plain one.
    mm, T = frames[0]
    plain = FrameHandler(Explorer("fixed")).handle(mm.tobytes(), "16UC1", 640, 480, K,
                                                  (640, 480), T, 0.0)  # fmt: skip
    assert plain is not None
    padded = np.zeros((480, 640 * 2 + 64), np.uint8)
    padded[:, : 640 * 2] = mm.view(np.uint8).reshape(480, 640 * 2)
    for data, kwargs in (
        (padded.tobytes(), {"step_bytes": 640 * 2 + 64}),
        (mm.astype(">u2").tobytes(), {"is_bigendian": True}),
    ):
        step = FrameHandler(Explorer("fixed")).handle(data, "16UC1", 640, 480, K, (640, 480), T,
                                                      0.0, **kwargs)  # fmt: skip
        assert step is not None and step.points_seen == plain.points_seen
        np.testing.assert_array_equal(step.next_T_world_cam, plain.next_T_world_cam)
    unset = FrameHandler(Explorer("fixed")).handle(mm.tobytes(), "16UC1", 640, 480, K,
                                                   (640, 480), T, 0.0, step_bytes=0)  # fmt: skip
    assert unset is not None  # step 0: a hand-built message that left it unset
    inf = FrameHandler(Explorer("fixed"))
    data = np.full((480, 640), np.inf, "<f4").tobytes()
    assert inf.handle(data, "32FC1", 640, 480, K, (640, 480), T, 0.0) is None
    assert "no depth return" in inf.log[-1] and inf.requested_T_world_cam is None
    short = FrameHandler(Explorer("fixed"))
    assert short.handle(mm.tobytes(), "16UC1", 640, 480, K, (640, 480), T, 0.0,
                        step_bytes=100) is None  # fmt: skip
    assert "fewer than its 640 16UC1 pixels take (1280)" in short.log[-1]


def test_the_ros_command_checks_its_arguments_without_ros() -> None:
    # A bad value is said before the node asks for rospy (a machine without ROS included).
    from viewgrasp.ros_node import run_node

    with pytest.raises(ConfigError, match="unknown planner"):
        run_node(planner="nope")
    with pytest.raises(ConfigError, match="view_tolerance_m must be a number >= 0"):
        run_node(view_tolerance_m=-1.0)
