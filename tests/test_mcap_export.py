"""viz/mcap_export.py, viz/replay.py: an episode as MCAP with ROS 2 messages, read back with the
mcap reader and decoded channel by channel."""

from __future__ import annotations

import json
from collections import defaultdict
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from viewgrasp import ViewgraspError
from viewgrasp.cli import main
from viewgrasp.episode import EpisodeConfig, read_episode
from viewgrasp.state_machine import run_episode
from viewgrasp.viz.mcap_export import SCHEMAS, TOPICS, export_mcap
from viewgrasp.viz.replay import replay

mcap_ros2_reader = pytest.importorskip("mcap_ros2.reader")


@pytest.fixture(scope="module")
def episode(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A sugar box episode with the free camera that stops on a grasp after a few views."""
    folder = tmp_path_factory.mktemp("episode")
    config = EpisodeConfig(object="004_sugar_box", pose=0, planner="fixed", robot="free")
    result = run_episode(config)
    assert result.success and result.views >= 2, result.stop_reason
    return result.write_json(folder)


def _read(path: Path) -> dict[str, list[Any]]:
    by_topic: dict[str, list[Any]] = defaultdict(list)
    for m in mcap_ros2_reader.read_ros2_messages(str(path)):
        assert m.schema is not None and m.schema.name in SCHEMAS
        by_topic[m.channel.topic].append(m)
    return by_topic


def test_every_channel_decodes_one_message_per_view(episode: Path, tmp_path: Path) -> None:
    result = read_episode(episode)
    cloud = dict(np.load(episode.with_suffix(".cloud.npz")))
    out = export_mcap(result, cloud, tmp_path / "ep.mcap")
    by_topic = _read(out)
    n = result.views
    assert set(by_topic) == set(TOPICS.values())
    assert len(by_topic["/tf_static"]) == 1
    for name in ("tf", "image", "camera_info", "cloud", "markers"):
        assert len(by_topic[TOPICS[name]]) == n, name
    stamps = [m.log_time_ns for m in by_topic["/tf"]]
    assert stamps == sorted(stamps) and len(set(stamps)) == n
    for k, record in enumerate(result.view_records):
        tf = by_topic["/tf"][k].ros_msg.transforms[0]
        assert (tf.header.frame_id, tf.child_frame_id) == ("world", "camera_depth_optical_frame")
        t = tf.transform.translation
        np.testing.assert_allclose([t.x, t.y, t.z], np.asarray(record.T_world_cam)[:3, 3])
        image = by_topic[TOPICS["image"]][k].ros_msg
        assert (image.width, image.height, image.encoding) == (640, 480, "16UC1")
        depth_mm = np.frombuffer(bytes(image.data), dtype="<u2").reshape(480, 640)
        assert np.count_nonzero(depth_mm) > 1000 and depth_mm.max() < 3000  # mm, 0.175-3 m
        info = by_topic[TOPICS["camera_info"]][k].ros_msg
        assert info.k[0] == pytest.approx(385.0)
        assert info.header.frame_id == "camera_depth_optical_frame"
        cloud_msg = by_topic[TOPICS["cloud"]][k].ros_msg
        assert cloud_msg.width == record.fused_points and cloud_msg.point_step == 16
    last = by_topic[TOPICS["markers"]][-1].ros_msg.markers
    assert {m.ns for m in last} >= {"camera_path", "views", "grasp"}
    assert len(last[0].points) == n  # the camera path through every view
    # The last view deletes the earlier views' arrow (markers of lifetime 0 stay), and the
    # grasp of an episode not checked on the true object is grey, not red.
    (arrow,) = [m for m in last if m.ns == "next_target"]
    assert arrow.action == 2
    assert all(m.action == 0 for m in by_topic[TOPICS["markers"]][0].ros_msg.markers)
    grasp = [m for m in last if m.ns == "grasp"]
    assert result.grasp_verified is None
    assert all(np.allclose([m.color.r, m.color.g, m.color.b], 0.6) for m in grasp)


def test_every_channel_offers_its_qos_and_tf_static_is_latched(
    episode: Path, tmp_path: Path
) -> None:
    from mcap.reader import make_reader

    out = export_mcap(read_episode(episode), None, tmp_path / "ep.mcap")
    with out.open("rb") as f:
        summary = make_reader(f).get_summary()
    assert summary is not None
    offered = {c.topic: c.metadata["offered_qos_profiles"] for c in summary.channels.values()}
    assert set(offered) == set(TOPICS.values())
    yaml = pytest.importorskip("yaml")
    for topic, text in offered.items():
        (profile,) = yaml.safe_load(text)  # one publisher's profile, as rosbag2 writes it
        latched = topic == "/tf_static"
        assert profile["durability"] == (1 if latched else 2), topic  # transient local, volatile
        assert (profile["history"], profile["reliability"], profile["liveliness"]) == (1, 1, 1)
        assert profile["depth"] == (1 if latched else 10)
        assert profile["deadline"] == {"sec": 0, "nsec": 0}


def test_the_images_are_the_depth_the_explorer_got(episode: Path, tmp_path: Path) -> None:
    result = read_episode(episode)
    views = replay(result)
    out = export_mcap(result, None, tmp_path / "no_cloud.mcap")
    images = _read(out)[TOPICS["image"]]
    # Without the .cloud.npz the replay's own fused cloud is the cloud topic: the same bytes.
    cloud = dict(np.load(episode.with_suffix(".cloud.npz")))
    stored = export_mcap(result, cloud, tmp_path / "cloud.mcap")
    rebuilt, kept = _read(out)[TOPICS["cloud"]], _read(stored)[TOPICS["cloud"]]
    assert len(rebuilt) == len(kept) == result.views
    for a, b in zip(rebuilt, kept, strict=True):
        assert bytes(a.ros_msg.data) == bytes(b.ros_msg.data) and a.ros_msg.width > 0
    for view, message in zip(views, images, strict=True):
        mm = np.frombuffer(bytes(message.ros_msg.data), dtype="<u2").reshape(480, 640)
        np.testing.assert_array_equal(mm, np.round(np.nan_to_num(view.depth_m) * 1000))


def test_two_exports_of_one_record_are_the_same_bytes(episode: Path, tmp_path: Path) -> None:
    result = read_episode(episode)
    a = export_mcap(result, None, tmp_path / "a.mcap").read_bytes()
    b = export_mcap(result, None, tmp_path / "b.mcap").read_bytes()
    assert a == b


def test_a_record_that_does_not_replay_is_refused_with_the_reason(
    episode: Path, tmp_path: Path
) -> None:
    doc = json.loads(episode.read_text())
    doc["view_records"][1]["T_world_cam"][0][3] += 0.01  # as if another version had moved
    edited = tmp_path / "edited.json"
    edited.write_text(json.dumps(doc))
    # The same versions as this code's: the record was edited, not written by other code.
    with pytest.raises(ViewgraspError, match=r"does not replay \(view 2's camera.*same versions"):
        export_mcap(read_episode(edited), None, tmp_path / "x.mcap")
    assert not (tmp_path / "x.mcap").exists()
    doc["view_records"] = []
    edited.write_text(json.dumps(doc))
    with pytest.raises(ViewgraspError, match=r"inconsistent: \d+ views but 0 view records"):
        export_mcap(read_episode(edited), None, tmp_path / "x.mcap")
    doc["view_records"] = [{"camera_pose": 1}]
    edited.write_text(json.dumps(doc))
    with pytest.raises(ViewgraspError, match="not an episode this version can read"):
        read_episode(edited)


def test_the_cli_writes_it_and_explains_bad_input(
    episode: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    assert main(["export", str(episode), "--mcap", str(tmp_path / "cli.mcap")]) == 0
    assert "MCAP written to" in capsys.readouterr().out
    assert (tmp_path / "cli.mcap").stat().st_size > 10_000
    old = json.loads(episode.read_text())
    old["schema"] = 0
    (tmp_path / "old.json").write_text(json.dumps(old))
    code = main(["export", str(tmp_path / "old.json"), "--mcap", str(tmp_path / "o.mcap")])
    assert code != 0
    err = capsys.readouterr().err
    assert "schema" in err and "Traceback" not in err
