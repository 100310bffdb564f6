"""MCAP converter: logs written by the test in JSON, ROS 2 (CDR) and protobuf give back the known states, aligned
by log time or by the messages' header stamps."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from _checks import assert_refused, assert_sound
from ifobench.cli import main
from ifobench.data.loader import load_demos

FPS, SECONDS = 20, 2.0
JOINT_HZ, POSE_HZ = 50, 10
START_NS = 1_700_000_000_000_000_000
TOLERANCE = 2e-3  # linear interpolation of smooth trajectories sampled at 10 Hz
# a delayed log's latency per topic (by rate): base + up to jitter ms; 40 ms of jitter reorders the 50 Hz joint messages
LATENCY_MS = {JOINT_HZ: (10, 40), POSE_HZ: (80, 10)}

HEADER = """================================================================================
MSG: std_msgs/Header
builtin_interfaces/Time stamp
string frame_id
================================================================================
MSG: builtin_interfaces/Time
int32 sec
uint32 nanosec
"""
JOINT_STATE = "std_msgs/Header header\nstring[] name\nfloat64[] position\nfloat64[] velocity\nfloat64[] effort\n" + HEADER
POSE_STAMPED = "std_msgs/Header header\ngeometry_msgs/Pose pose\n" + HEADER + """================================================================================
MSG: geometry_msgs/Pose
Point position
Quaternion orientation
================================================================================
MSG: geometry_msgs/Point
float64 x
float64 y
float64 z
================================================================================
MSG: geometry_msgs/Quaternion
float64 x
float64 y
float64 z
float64 w
"""


def joints(t: float) -> list[float]:
    return [0.3 * np.sin(t), -0.2 + 0.1 * np.cos(2 * t), 0.05 * t]


def pose(t: float) -> tuple[list[float], list[float]]:
    angle = 0.4 * np.sin(t)
    return [0.1 + 0.02 * t, -0.05, 0.02 * np.cos(t)], [0.0, 0.0, np.sin(angle / 2), np.cos(angle / 2)]


def truth(t: np.ndarray) -> np.ndarray:
    return np.array([joints(x) + sum(pose(x), []) for x in t])


def samples(hz: int, delayed: bool = False):
    """(log_time ns, header stamp, seconds) of each message; ``delayed``: logged ``LATENCY_MS`` after its stamp."""
    base, jitter = LATENCY_MS[hz]
    for i in range(int(SECONDS * hz) + 1):
        ns = START_NS + int(i * 1e9 / hz)
        delay_ns = int((base + jitter * (i * 7 % 5) / 4) * 1e6) if delayed else 0
        yield ns + delay_ns, {"stamp": {"sec": ns // 10**9, "nanosec": ns % 10**9}, "frame_id": "world"}, i / hz


def write_json(path: Path, episode_marks: tuple[float, ...] = (), delayed: bool = False) -> Path:
    from mcap.writer import Writer

    with open(path, "wb") as f:
        writer = Writer(f)
        writer.start()
        schema = writer.register_schema("Json", "jsonschema", b'{"type": "object"}')
        joint_channel = writer.register_channel("/joint_states", "json", schema)
        pose_channel = writer.register_channel("/object_pose", "json", schema)
        mark_channel = writer.register_channel("/episode", "json", schema)
        messages = [(ns, joint_channel, {"header": header, "position": joints(t)})
                    for ns, header, t in samples(JOINT_HZ, delayed)]
        for ns, header, t in samples(POSE_HZ, delayed):
            position, orientation = pose(t)
            messages.append((ns, pose_channel, {"header": header, "pose": {"position": dict(zip("xyz", position)),
                                                                           "orientation": dict(zip("xyzw", orientation))}}))
        messages += [(START_NS + int(t * 1e9), mark_channel, {"start": True}) for t in episode_marks]
        for ns, channel, message in sorted(messages, key=lambda m: m[0]):
            writer.add_message(channel, log_time=ns, publish_time=ns, data=json.dumps(message).encode())
        writer.finish()
    return path


def write_ros2(path: Path, delayed: bool = False) -> Path:
    from mcap_ros2.writer import Writer

    with open(path, "wb") as f:
        writer = Writer(f)
        joint_schema = writer.register_msgdef("sensor_msgs/msg/JointState", JOINT_STATE)
        pose_schema = writer.register_msgdef("geometry_msgs/msg/PoseStamped", POSE_STAMPED)
        for ns, header, t in samples(JOINT_HZ, delayed):
            writer.write_message("/joint_states", joint_schema, {"header": header, "name": ["a", "b", "c"],
                                 "position": joints(t), "velocity": [], "effort": []}, log_time=ns, publish_time=ns)
        for ns, header, t in samples(POSE_HZ, delayed):
            position, orientation = pose(t)
            message = {"header": header, "pose": {"position": dict(zip("xyz", position)),
                                                  "orientation": dict(zip("xyzw", orientation))}}
            writer.write_message("/object_pose", pose_schema, message, log_time=ns, publish_time=ns)
        writer.finish()
    return path


def protobuf_classes():
    """JointState and Pose message classes, each with a ROS-like header, built at run time from a FileDescriptorProto."""
    from google.protobuf import descriptor_pb2, descriptor_pool, message_factory

    kinds = descriptor_pb2.FieldDescriptorProto
    proto = descriptor_pb2.FileDescriptorProto(name="robot.proto", package="robot", syntax="proto3")
    for name, fields in (("Vector3", "xyz"), ("Quaternion", "xyzw")):
        message = proto.message_type.add(name=name)
        for number, field in enumerate(fields, 1):
            message.field.add(name=field, number=number, type=kinds.TYPE_DOUBLE)
    time = proto.message_type.add(name="Time")
    time.field.add(name="sec", number=1, type=kinds.TYPE_INT64)
    time.field.add(name="nanosec", number=2, type=kinds.TYPE_UINT32)
    header = proto.message_type.add(name="Header")
    header.field.add(name="stamp", number=1, type=kinds.TYPE_MESSAGE, type_name=".robot.Time")
    header.field.add(name="frame_id", number=2, type=kinds.TYPE_STRING)
    joint_message = proto.message_type.add(name="JointState")
    joint_message.field.add(name="position", number=1, type=kinds.TYPE_DOUBLE, label=kinds.LABEL_REPEATED)
    joint_message.field.add(name="header", number=2, type=kinds.TYPE_MESSAGE, type_name=".robot.Header")
    pose_message = proto.message_type.add(name="Pose")
    pose_message.field.add(name="position", number=1, type=kinds.TYPE_MESSAGE, type_name=".robot.Vector3")
    pose_message.field.add(name="orientation", number=2, type=kinds.TYPE_MESSAGE, type_name=".robot.Quaternion")
    pose_message.field.add(name="header", number=3, type=kinds.TYPE_MESSAGE, type_name=".robot.Header")
    pool = descriptor_pool.DescriptorPool()
    pool.Add(proto)
    return (message_factory.GetMessageClass(pool.FindMessageTypeByName("robot.JointState")),
            message_factory.GetMessageClass(pool.FindMessageTypeByName("robot.Pose")))


def write_protobuf(path: Path, delayed: bool = False) -> Path:
    from mcap_protobuf.writer import Writer

    joint_class, pose_class = protobuf_classes()
    with open(path, "wb") as f, Writer(f) as writer:
        for ns, header, t in samples(JOINT_HZ, delayed):
            writer.write_message("/joint_states", joint_class(position=joints(t), header=header), log_time=ns, publish_time=ns)
        for ns, header, t in samples(POSE_HZ, delayed):
            position, orientation = pose(t)
            message = pose_class(header=header)
            message.position.x, message.position.y, message.position.z = position
            message.orientation.x, message.orientation.y, message.orientation.z, message.orientation.w = orientation
            writer.write_message("/object_pose", message, log_time=ns, publish_time=ns)
    return path


def write_config(path: Path, pose_field: str = "pose.", joint_topic: str = "/joint_states", stamp: str | None = None,
                 **extra) -> Path:
    stamped = f'\nstamp = "{stamp}"' if stamp else ""
    lines = [f"fps = {FPS}", 'task = "pick the block"', *[f'{k} = "{v}"' for k, v in extra.items()],
             f'[[state]]\ntopic = "{joint_topic}"\nfield = "position"\nsize = 3{stamped}',
             f'[[state]]\ntopic = "/object_pose"\nfield = "{pose_field}position"\nsize = 3{stamped}',
             f'[[state]]\ntopic = "/object_pose"\nfield = "{pose_field}orientation"\nsize = 4{stamped}']
    path.write_text("\n".join(lines) + "\n")
    return path


def state_error(root: Path, starts: tuple[float, ...] = (0.0,)) -> float:
    """The largest difference between the dataset's states and the truth, episode ``e`` starting at ``starts[e]``."""
    demos = load_demos(root)
    states, episodes = demos.states.numpy(), demos.episode_index.numpy()
    return max(np.abs(ep - truth(start + np.arange(len(ep)) / FPS)).max()
               for ep, start in ((states[episodes == e], start) for e, start in enumerate(starts)))


def assert_states(root: Path, starts: tuple[float, ...] = (0.0,)) -> None:
    error = state_error(root, starts)
    assert error < TOLERANCE, error


WRITERS = {"json": write_json, "ros2": write_ros2, "protobuf": write_protobuf}


@pytest.mark.parametrize("encoding", list(WRITERS))
def test_each_encoding_round_trips(encoding, tmp_path, capsys):
    write = WRITERS[encoding]
    log = write(tmp_path / f"log-{encoding}.mcap")
    config = write_config(tmp_path / "c.toml", pose_field="" if encoding == "protobuf" else "pose.")
    out = tmp_path / "ds"
    assert main(["datasets", "convert", "mcap", str(log), "--config", str(config), "--out", str(out)]) == 0
    assert "1 episode(s), long gaps none" in capsys.readouterr().out
    dataset = assert_sound(out)
    assert dataset.meta.total_frames == int(SECONDS * FPS) + 1 and dataset.meta.fps == FPS
    assert_states(out)
    (source,) = json.loads((out / "meta/ifobench.json").read_text())["source"]["inputs"]
    assert source["start_time_s"] == pytest.approx(START_NS * 1e-9) and source["episode_grid_offsets_s"] == [0.0]


@pytest.mark.parametrize("encoding", list(WRITERS))
def test_header_stamps_undo_logging_latency(encoding, tmp_path, capsys):
    log = WRITERS[encoding](tmp_path / f"late-{encoding}.mcap", delayed=True)
    pose_field = "" if encoding == "protobuf" else "pose."
    by_log_time, by_stamp = tmp_path / "by_log_time", tmp_path / "by_stamp"
    for out, stamp in ((by_log_time, None), (by_stamp, "header.stamp")):
        config = write_config(tmp_path / f"{out.name}.toml", pose_field=pose_field, stamp=stamp)
        assert main(["datasets", "convert", "mcap", str(log), "--config", str(config), "--out", str(out)]) == 0
    with capsys.disabled():
        print(f"{encoding}: largest state error aligned by log_time {state_error(by_log_time):.4f}, "
              f"by header stamp {state_error(by_stamp):.5f}")
    assert state_error(by_log_time) > 5 * TOLERANCE  # the latency differs by topic, so log times misalign the streams
    assert_sound(by_stamp)
    assert_states(by_stamp)
    out = tmp_path / "ds"
    missing = str(write_config(tmp_path / "missing.toml", pose_field=pose_field, stamp="header.time"))
    assert_refused(["datasets", "convert", "mcap", str(log), "--config", missing, "--out", str(out)], out, capsys,
                   str(log), "topic '/joint_states'", "no stamp 'header.time'")


def test_files_and_marker_topic_split_episodes(tmp_path):
    logs = [str(write_json(tmp_path / "a.mcap")), str(write_ros2(tmp_path / "b.mcap"))]
    out = tmp_path / "by_file"
    assert main(["datasets", "convert", "mcap", *logs, "--config", str(write_config(tmp_path / "c.toml")), "--out", str(out)]) == 0
    assert assert_sound(out).meta.total_episodes == 2
    assert_states(out, starts=(0.0, 0.0))
    marked = write_json(tmp_path / "marked.mcap", episode_marks=(0.0, 1.0))
    out = tmp_path / "by_marker"
    config = write_config(tmp_path / "m.toml", episode_topic="/episode")
    assert main(["datasets", "convert", "mcap", str(marked), "--config", str(config), "--out", str(out)]) == 0
    assert assert_sound(out).meta.total_episodes == 2
    assert_states(out, starts=(0.0, 1.0))


def test_bad_logs_are_refused(tmp_path, capsys):
    log = write_json(tmp_path / "log.mcap")
    config = str(write_config(tmp_path / "c.toml"))
    out = tmp_path / "ds"
    truncated = tmp_path / "truncated.mcap"
    truncated.write_bytes(log.read_bytes()[: log.stat().st_size * 2 // 3])
    assert_refused(["datasets", "convert", "mcap", str(log), str(truncated), "--config", config, "--out", str(out)],
                   out, capsys, str(truncated))
    corrupt = tmp_path / "corrupt.mcap"
    corrupt.write_bytes(b"\x89MCAP0\r\n" + bytes(range(256)) * 8)
    assert_refused(["datasets", "convert", "mcap", str(corrupt), "--config", config, "--out", str(out)],
                   out, capsys, str(corrupt), "MCAP")
    unknown_topic = str(write_config(tmp_path / "t.toml", joint_topic="/arm/joints"))
    assert_refused(["datasets", "convert", "mcap", str(log), "--config", unknown_topic, "--out", str(out)],
                   out, capsys, str(log), "unknown topic '/arm/joints'")
    unknown_field = str(write_config(tmp_path / "f.toml", pose_field="pose.target."))
    assert_refused(["datasets", "convert", "mcap", str(log), "--config", unknown_field, "--out", str(out)],
                   out, capsys, str(log), "no field 'pose.target.position'", "fields under 'pose': position, orientation")


def test_a_field_of_strings_is_named_as_not_numeric(tmp_path, capsys):
    log = write_ros2(tmp_path / "log.mcap")
    config = tmp_path / "names.toml"
    config.write_text(write_config(tmp_path / "c.toml").read_text().replace('field = "position"\nsize = 3',
                                                                           'field = "name"\nsize = 3', 1))
    out = tmp_path / "ds"
    assert_refused(["datasets", "convert", "mcap", str(log), "--config", str(config), "--out", str(out)],
                   out, capsys, str(log), "topic '/joint_states' field 'name': is a list of str, not of numbers")


def test_a_rosbag2_folder_is_read_through_its_metadata(tmp_path, capsys):
    bag = tmp_path / "bag"
    bag.mkdir()
    write_json(bag / "bag_0.mcap")
    (bag / "metadata.yaml").write_text(
        "rosbag2_bagfile_information:\n  version: 8\n  storage_identifier: mcap\n"
        "  relative_file_paths:\n    - bag_0.mcap\n")
    config = str(write_config(tmp_path / "c.toml"))
    out = tmp_path / "ds"
    assert main(["datasets", "convert", "mcap", str(bag), "--config", config, "--out", str(out)]) == 0
    assert_states(out)
    (bag / "metadata.yaml").write_text((bag / "metadata.yaml").read_text().replace("bag_0", "bag_1"))
    assert_refused(["datasets", "convert", "mcap", str(bag), "--config", config, "--out", str(tmp_path / "ds2")],
                   tmp_path / "ds2", capsys, "metadata.yaml: lists bag_1.mcap, which is not in")
