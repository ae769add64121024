"""An episode as an MCAP file with ROS 2 messages: Foxglove opens it, ``ros2 bag play`` plays it.

    viewgrasp export EPISODE.json --mcap OUT.mcap        (pip install viewgrasp[mcap])

One step per view, stamped at the view's GRAB_POINTCLOUD transition (the episode's own clock,
from 1 s after the epoch, so two exports of one record are the same bytes):

- ``/tf_static`` (``tf2_msgs/msg/TFMessage``): world -> object, its rest pose;
- ``/tf`` (``tf2_msgs/msg/TFMessage``): world -> camera_depth_optical_frame (the RealSense
  driver's name), per view;
- ``/camera/depth/image_rect_raw`` (``sensor_msgs/msg/Image``): 16UC1 in millimetres, 0 for no
  return, frame camera_depth_optical_frame;
- ``/camera/depth/camera_info`` (``sensor_msgs/msg/CameraInfo``): K and P, no distortion;
- ``/viewgrasp/fused_cloud`` (``sensor_msgs/msg/PointCloud2``): the fused cloud after the view,
  frame world, fields x, y, z and view (float32);
- ``/viewgrasp/markers`` (``visualization_msgs/msg/MarkerArray``): the camera path and views so
  far, the planner's next target (deleted at a view that has none: markers of lifetime 0 stay
  until deleted), and at the last view the grasp (the Panda hand's palm and fingers; green
  when it held on the true object, red when a check failed, grey when it was not checked).

Each channel carries the QoS its publisher would offer (``offered_qos_profiles``, which the MCAP
``ros2`` profile requires and ``ros2 bag play`` republishes with): reliable and volatile, but
``/tf_static`` transient local, as tf2's static broadcaster offers it, so that a node started
later in the playback still gets the object's frame. Topic names follow the RealSense ROS 2
driver's, so a lab's own recordings line up. The depth
images are those the explorer got (:func:`~viewgrasp.viz.replay.replay` runs the episode again;
a record it cannot replay is refused with the reason). The message definitions are ROS 2
Humble's, written into the file (MCAP's ``ros2msg`` schemas), so readers need no ROS install.
"""

from __future__ import annotations

import os
from pathlib import Path
from typing import Any

import numpy as np

from .._errors import ViewgraspError
from ..episode import EpisodeResult
from ..geometry import matrix_to_quat_wxyz, quat_wxyz_to_matrix
from ..grasp.gripper import GripperSpec
from .replay import ReplayedView, replay, replayed_cloud
from .style import grasp_rgb

__all__ = ["TOPICS", "export_mcap"]

TOPICS = {
    "tf_static": "/tf_static",
    "tf": "/tf",
    "image": "/camera/depth/image_rect_raw",
    "camera_info": "/camera/depth/camera_info",
    "cloud": "/viewgrasp/fused_cloud",
    "markers": "/viewgrasp/markers",
}
WORLD, CAMERA, OBJECT = "world", "camera_depth_optical_frame", "object"
_START_NS = 1_000_000_000  # the episode's t = 0 at 1 s after the epoch

#: rosbag2's YAML of one offered QoS profile (``rosbag2_storage/qos.cpp``; rmw's enums: history
#: 1 keep last, reliability 1 reliable, durability 1 transient local / 2 volatile, liveliness 1
#: automatic; durations 0 = the rmw default, none).
_QOS_YAML = (
    "- history: 1\n  depth: {depth}\n  reliability: 1\n  durability: {durability}\n"
    "  deadline:\n    sec: 0\n    nsec: 0\n  lifespan:\n    sec: 0\n    nsec: 0\n"
    "  liveliness: 1\n  liveliness_lease_duration:\n    sec: 0\n    nsec: 0\n"
    "  avoid_ros_namespace_conventions: false"
)
#: Each topic's ``offered_qos_profiles``: /tf_static latched (depth 1, transient local), the
#: others reliable and volatile with rclcpp's default depth of 10.
QOS = {
    topic: _QOS_YAML.format(depth=1, durability=1)
    if name == "tf_static"
    else _QOS_YAML.format(depth=10, durability=2)
    for name, topic in TOPICS.items()
}

_SEP = "\n" + "=" * 80 + "\nMSG: "
_TIME = "int32 sec\nuint32 nanosec"
_HEADER = "builtin_interfaces/Time stamp\nstring frame_id"
_VECTOR3 = "float64 x\nfloat64 y\nfloat64 z"
_QUATERNION = "float64 x\nfloat64 y\nfloat64 z\nfloat64 w"
_POSE = "geometry_msgs/Point position\ngeometry_msgs/Quaternion orientation"
_COLOR = "float32 r\nfloat32 g\nfloat32 b\nfloat32 a"


def _msgdef(main: str, *deps: tuple[str, str]) -> str:
    return main + "".join(f"{_SEP}{name}\n{text}" for name, text in deps)


_HEADER_DEPS = (("std_msgs/Header", _HEADER), ("builtin_interfaces/Time", _TIME))
SCHEMAS = {
    "tf2_msgs/msg/TFMessage": _msgdef(
        "geometry_msgs/TransformStamped[] transforms",
        ("geometry_msgs/TransformStamped",
         "std_msgs/Header header\nstring child_frame_id\ngeometry_msgs/Transform transform"),
        *_HEADER_DEPS,
        ("geometry_msgs/Transform",
         "geometry_msgs/Vector3 translation\ngeometry_msgs/Quaternion rotation"),
        ("geometry_msgs/Vector3", _VECTOR3),
        ("geometry_msgs/Quaternion", _QUATERNION),
    ),
    "sensor_msgs/msg/Image": _msgdef(
        "std_msgs/Header header\nuint32 height\nuint32 width\nstring encoding\n"
        "uint8 is_bigendian\nuint32 step\nuint8[] data",
        *_HEADER_DEPS,
    ),
    "sensor_msgs/msg/CameraInfo": _msgdef(
        "std_msgs/Header header\nuint32 height\nuint32 width\nstring distortion_model\n"
        "float64[] d\nfloat64[9] k\nfloat64[9] r\nfloat64[12] p\nuint32 binning_x\n"
        "uint32 binning_y\nsensor_msgs/RegionOfInterest roi",
        *_HEADER_DEPS,
        ("sensor_msgs/RegionOfInterest",
         "uint32 x_offset\nuint32 y_offset\nuint32 height\nuint32 width\nbool do_rectify"),
    ),
    "sensor_msgs/msg/PointCloud2": _msgdef(
        "std_msgs/Header header\nuint32 height\nuint32 width\nsensor_msgs/PointField[] fields\n"
        "bool is_bigendian\nuint32 point_step\nuint32 row_step\nuint8[] data\nbool is_dense",
        *_HEADER_DEPS,
        ("sensor_msgs/PointField",
         "uint8 INT8=1\nuint8 UINT8=2\nuint8 INT16=3\nuint8 UINT16=4\nuint8 INT32=5\n"
         "uint8 UINT32=6\nuint8 FLOAT32=7\nuint8 FLOAT64=8\n"
         "string name\nuint32 offset\nuint8 datatype\nuint32 count"),
    ),
    "visualization_msgs/msg/MarkerArray": _msgdef(
        "visualization_msgs/Marker[] markers",
        ("visualization_msgs/Marker",
         "int32 ARROW=0\nint32 CUBE=1\nint32 SPHERE=2\nint32 CYLINDER=3\nint32 LINE_STRIP=4\n"
         "int32 LINE_LIST=5\nint32 CUBE_LIST=6\nint32 SPHERE_LIST=7\nint32 POINTS=8\n"
         "int32 TEXT_VIEW_FACING=9\nint32 MESH_RESOURCE=10\nint32 TRIANGLE_LIST=11\n"
         "int32 ADD=0\nint32 MODIFY=0\nint32 DELETE=2\nint32 DELETEALL=3\n"
         "std_msgs/Header header\nstring ns\nint32 id\nint32 type\nint32 action\n"
         "geometry_msgs/Pose pose\ngeometry_msgs/Vector3 scale\nstd_msgs/ColorRGBA color\n"
         "builtin_interfaces/Duration lifetime\nbool frame_locked\n"
         "geometry_msgs/Point[] points\nstd_msgs/ColorRGBA[] colors\n"
         "string texture_resource\nsensor_msgs/CompressedImage texture\n"
         "visualization_msgs/UVCoordinate[] uv_coordinates\nstring text\n"
         "string mesh_resource\nvisualization_msgs/MeshFile mesh_file\n"
         "bool mesh_use_embedded_materials"),
        *_HEADER_DEPS,
        ("geometry_msgs/Pose", _POSE),
        ("geometry_msgs/Point", _VECTOR3),
        ("geometry_msgs/Quaternion", _QUATERNION),
        ("geometry_msgs/Vector3", _VECTOR3),
        ("std_msgs/ColorRGBA", _COLOR),
        ("builtin_interfaces/Duration", _TIME),
        ("sensor_msgs/CompressedImage", "std_msgs/Header header\nstring format\nuint8[] data"),
        ("visualization_msgs/UVCoordinate", "float32 u\nfloat32 v"),
        ("visualization_msgs/MeshFile", "string filename\nuint8[] data"),
    ),
}  # fmt: skip


def export_mcap(
    result: EpisodeResult,
    cloud: dict[str, np.ndarray] | None,
    out: str | os.PathLike[str],
) -> Path:
    """Write ``result`` (with its fused cloud ``cloud``: ``points_world``, ``view_ids``; None:
    the cloud the replay rebuilds) to ``out`` as MCAP; returns the path.

    Raises:
        ViewgraspError: ``mcap`` / ``mcap-ros2-support`` are not installed, or the episode
            does not replay (see :func:`~viewgrasp.viz.replay.replay`).
        ConfigError: the episode has no views.
    """
    try:
        from mcap_ros2.writer import Writer
    except ImportError:
        raise ViewgraspError(
            "the MCAP export needs the mcap packages: pip install 'viewgrasp[mcap]'"
        ) from None
    views = replay(result)
    if cloud is None:  # no .cloud.npz: the replay rebuilt it
        cloud = replayed_cloud(views)
    stamps = _view_stamps_ns(result)
    path = Path(out)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(path.name + ".part")
    with open(tmp, "wb") as stream:
        writer = Writer(stream)
        schemas = {name: writer.register_msgdef(name, text) for name, text in SCHEMAS.items()}

        # mcap_ros2's Writer registers a topic's channel at its first message, without
        # metadata; the export registers its own there first (pyproject.toml bounds the version).
        found = getattr(writer, "_channel_ids", None)
        if not isinstance(found, dict) or not hasattr(writer, "_writer"):
            tmp.unlink()  # no half-written file left
            raise ViewgraspError(
                "this mcap-ros2-support has no Writer._channel_ids / _writer: install"
                " 'mcap-ros2-support>=0.5,<0.7' (pip install 'viewgrasp[mcap]')"
            )
        channels: dict[str, int] = found

        def write(topic: str, schema: str, message: dict[str, Any], t_ns: int) -> None:
            name = TOPICS[topic]
            if name not in channels:  # the channel with its QoS, which write_message cannot add
                metadata = {"offered_qos_profiles": QOS[name]}
                channels[name] = writer._writer.register_channel(
                    name, "cdr", schemas[schema].id, metadata
                )
            writer.write_message(name, schemas[schema], message, t_ns, t_ns)

        T_obj = np.eye(4)
        T_obj[:3, :3] = quat_wxyz_to_matrix(result.rest_quat_wxyz)
        T_obj[:3, 3] = result.rest_position_world
        write("tf_static", "tf2_msgs/msg/TFMessage",
              {"transforms": [_transform(T_obj, WORLD, OBJECT, _START_NS)]}, _START_NS)  # fmt: skip
        for k, (view, t_ns) in enumerate(zip(views, stamps, strict=True)):
            record = result.view_records[k]
            tf = {"transforms": [_transform(view.T_world_cam, WORLD, CAMERA, t_ns)]}
            write("tf", "tf2_msgs/msg/TFMessage", tf, t_ns)
            write("image", "sensor_msgs/msg/Image", _image(view, t_ns), t_ns)
            write("camera_info", "sensor_msgs/msg/CameraInfo", _camera_info(view, t_ns), t_ns)
            if cloud is not None:
                pts, ids = cloud["points_world"], cloud["view_ids"]
                seen = ids <= record.view - 1  # the cloud's view ids count from 0
                msg = _cloud(pts[seen], ids[seen], t_ns)
                write("cloud", "sensor_msgs/msg/PointCloud2", msg, t_ns)
            last = k == len(views) - 1
            markers = _markers(result, views[: k + 1], record.planner, t_ns, last)
            write("markers", "visualization_msgs/msg/MarkerArray", markers, t_ns)
        writer.finish()
    tmp.replace(path)
    return path


def _view_stamps_ns(result: EpisodeResult) -> list[int]:
    """Each view's time: the start of its GRAB_POINTCLOUD transition, [ns] after 1 s."""
    grabs = {t.view: t.start_ms for t in result.transitions if t.state == "GRAB_POINTCLOUD"}
    out, last = [], _START_NS
    for record in result.view_records:
        t = _START_NS + round(grabs.get(record.view, 0.0) * 1e6)
        last = max(t, last + 1)  # strictly increasing, also for records without transitions
        out.append(last)
    return out


def _stamp(t_ns: int) -> dict[str, int]:
    return {"sec": t_ns // 1_000_000_000, "nanosec": t_ns % 1_000_000_000}


def _header(frame: str, t_ns: int) -> dict[str, Any]:
    return {"stamp": _stamp(t_ns), "frame_id": frame}


def _pose(T: np.ndarray) -> dict[str, Any]:
    w, x, y, z = matrix_to_quat_wxyz(T[:3, :3])
    p = T[:3, 3]
    return {
        "position": {"x": float(p[0]), "y": float(p[1]), "z": float(p[2])},
        "orientation": {"x": x, "y": y, "z": z, "w": w},
    }


def _transform(T: np.ndarray, parent: str, child: str, t_ns: int) -> dict[str, Any]:
    pose = _pose(np.asarray(T, dtype=np.float64))
    return {
        "header": _header(parent, t_ns),
        "child_frame_id": child,
        "transform": {"translation": pose["position"], "rotation": pose["orientation"]},
    }


def _image(view: ReplayedView, t_ns: int) -> dict[str, Any]:
    """16UC1 in millimetres, 0 for no return, as the RealSense driver publishes depth."""
    depth = np.nan_to_num(view.depth_m.astype(np.float64), nan=0.0, posinf=0.0, neginf=0.0)
    mm = np.clip(np.round(depth * 1000.0), 0, 65535).astype("<u2")
    h, w = mm.shape
    return {
        "header": _header(CAMERA, t_ns), "height": h, "width": w, "encoding": "16UC1",
        "is_bigendian": 0, "step": 2 * w, "data": mm.tobytes(),
    }  # fmt: skip


def _camera_info(view: ReplayedView, t_ns: int) -> dict[str, Any]:
    h, w = view.depth_m.shape
    K = [float(v) for v in np.asarray(view.K).reshape(-1)]
    P = [K[0], K[1], K[2], 0.0, K[3], K[4], K[5], 0.0, K[6], K[7], K[8], 0.0]
    return {
        "header": _header(CAMERA, t_ns), "height": h, "width": w,
        "distortion_model": "plumb_bob", "d": [0.0] * 5, "k": K,
        "r": [1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0], "p": P,
        "binning_x": 0, "binning_y": 0,
        "roi": {"x_offset": 0, "y_offset": 0, "height": 0, "width": 0, "do_rectify": False},
    }  # fmt: skip


def _cloud(points: np.ndarray, view_ids: np.ndarray, t_ns: int) -> dict[str, Any]:
    data = np.empty((len(points), 4), dtype="<f4")
    data[:, :3] = points
    data[:, 3] = view_ids
    fields = [
        {"name": name, "offset": 4 * i, "datatype": 7, "count": 1}
        for i, name in enumerate(("x", "y", "z", "view"))
    ]
    return {
        "header": _header(WORLD, t_ns), "height": 1, "width": len(points), "fields": fields,
        "is_bigendian": False, "point_step": 16, "row_step": 16 * len(points),
        "data": data.tobytes(), "is_dense": True,
    }  # fmt: skip


def _point(p: Any) -> dict[str, float]:
    return {"x": float(p[0]), "y": float(p[1]), "z": float(p[2])}


def _marker(ns: str, marker_id: int, kind: int, t_ns: int, **kw: Any) -> dict[str, Any]:
    rgba = kw.pop("rgba", (1.0, 1.0, 1.0, 1.0))
    scale = kw.pop("scale", (0.01, 0.01, 0.01))
    base = {
        "header": _header(WORLD, t_ns), "ns": ns, "id": marker_id, "type": kind, "action": 0,
        "pose": _pose(kw.pop("T", np.eye(4))),
        "scale": {"x": scale[0], "y": scale[1], "z": scale[2]},
        "color": {"r": rgba[0], "g": rgba[1], "b": rgba[2], "a": rgba[3]},
        "lifetime": {"sec": 0, "nanosec": 0}, "frame_locked": False,
        "points": [], "colors": [], "texture_resource": "",
        "texture": {"header": _header("", t_ns), "format": "", "data": b""},
        "uv_coordinates": [], "text": "", "mesh_resource": "",
        "mesh_file": {"filename": "", "data": b""}, "mesh_use_embedded_materials": False,
    }  # fmt: skip
    base.update(kw)
    return base


def _markers(
    result: EpisodeResult,
    views: list[ReplayedView],
    planner_info: dict[str, Any],
    t_ns: int,
    last: bool,
) -> dict[str, Any]:
    """The camera path so far, a sphere per view, the planner's next target, and (at the last
    view of an episode that found one) the grasp as the Panda hand's palm and fingers."""
    eyes = [v.T_world_cam[:3, 3] for v in views]
    out = [
        _marker("camera_path", 0, 4, t_ns, points=[_point(p) for p in eyes],
                scale=(0.004, 0.0, 0.0), rgba=(0.2, 0.5, 1.0, 1.0)),
        _marker("views", 0, 7, t_ns, points=[_point(p) for p in eyes],
                scale=(0.02, 0.02, 0.02), rgba=(0.2, 0.5, 1.0, 1.0)),
    ]  # fmt: skip
    target = planner_info.get("target_world")
    if target is not None and not last:
        out.append(
            _marker("next_target", 0, 0, t_ns, points=[_point(eyes[-1]), _point(target)],
                    scale=(0.006, 0.012, 0.02), rgba=(1.0, 0.6, 0.1, 1.0))
        )  # fmt: skip
    else:  # markers stay until deleted (lifetime 0): an earlier view's arrow goes
        out.append(_marker("next_target", 0, 0, t_ns, action=2))
    if last and result.grasp is not None:
        T = np.asarray(result.grasp["T_world_grasp"], dtype=np.float64)
        centers, halves = GripperSpec().boxes_grasp(float(result.grasp["opening_m"]))
        rgba = (*grasp_rgb(result.grasp_verified, result.grasp_lifted), 0.8)
        for i, (c, h) in enumerate(zip(centers, halves, strict=True)):
            T_box = T.copy()
            T_box[:3, 3] = T[:3, :3] @ c + T[:3, 3]
            out.append(_marker("grasp", i, 1, t_ns, T=T_box, scale=tuple(2 * h), rgba=rgba))
    return {"markers": out}
