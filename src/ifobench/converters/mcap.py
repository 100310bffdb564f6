"""Demonstrations from robot logs in MCAP files (JSON, ROS 2 CDR or protobuf messages).

The config maps (topic, field) pairs to slots of ``observation.state``. A field is a dotted path into the decoded
message (``position``, ``pose.position``, ``pose.orientation``); its value may be a number, a list of numbers, or a
message with ``x, y, z`` (and ``w``) such as a ROS Point or Quaternion. Messages are placed on one clock by their
``log_time``, or, for a slot with ``stamp = "header.stamp"``, by the stamp the sender put in the message (``sec`` +
``nanosec`` as in ROS 2's ``std_msgs/Header``, or ``seconds`` + ``nanos`` as in protobuf's Timestamp), which
leaves out the transport's latency and jitter. They are resampled to the dataset's fps and split at long gaps
(:mod:`ifobench.converters.resample`). Each file is one episode, unless an ``episode_topic`` is configured: then
every message on it starts a new episode, at its ``log_time``. The provenance records, per file, the absolute
time of its first sample (``start_time_s``, on the clock the slots use: log time or header stamps, seconds since
the epoch) and where each episode's resampling grid starts after it (``episode_grid_offsets_s``), so that a frame
can be traced back to the log.
"""

from __future__ import annotations

import struct
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

import numpy as np
from tqdm import tqdm

from ifobench.converters.resample import GapPolicy, Stream, resample
from ifobench.data.errors import DatasetError
from ifobench.data.tomlfile import read_toml
from ifobench.data.writer import DatasetWriter, Episode, state_features

VECTOR_FIELDS = ("x", "y", "z", "w")
STAMP_FIELDS = (("sec", "nanosec"), ("seconds", "nanos"))


@dataclass(frozen=True)
class TopicField:
    """One slot of the state vector: ``field`` of the messages on ``topic``, ``size`` numbers wide, placed in time
    by their ``log_time`` or, when set, by the message's own ``stamp`` field (such as ``header.stamp``)."""

    topic: str
    field: str
    size: int
    stamp: str | None = None


@dataclass(frozen=True)
class McapConfig:
    """How to turn MCAP logs into states; loaded from TOML by :meth:`load`."""

    fps: int
    task: str
    slots: tuple[TopicField, ...]
    gaps: GapPolicy
    episode_topic: str | None = None
    success_at_end: bool = True

    @property
    def state_dim(self) -> int:
        return sum(s.size for s in self.slots)

    @classmethod
    def load(cls, path: str | Path) -> McapConfig:
        root = read_toml(path)
        root.check_unknown({"fps", "task", "state", "episode_topic", "max_gap_s", "on_long_gap", "min_episode_s",
                            "success_at_end"})
        slots = []
        for entry in root.tables("state"):
            entry.check_unknown({"topic", "field", "size", "stamp"})
            slots.append(TopicField(entry.get("topic", str), entry.get("field", str), entry.positive("size", kind=int),
                                    entry.get("stamp", str, None)))
        return cls(
            fps=root.positive("fps", kind=int),
            task=root.get("task", str),
            slots=tuple(slots),
            gaps=GapPolicy.from_table(root),
            episode_topic=root.get("episode_topic", str, None),
            success_at_end=root.get("success_at_end", bool, True),
        )


def _member(value: Any, name: str) -> Any:
    return value[name] if isinstance(value, dict) else getattr(value, name)


def _has(value: Any, name: str) -> bool:
    return name in value if isinstance(value, dict) else hasattr(value, name)


def field_at(message: Any, path: str) -> Any:
    """The value at dotted ``path`` of a decoded message (a dict, a ROS 2 object or a protobuf message)."""
    for part in path.split("."):
        message = _member(message, part)
    return message


def field_value(message: Any, path: str) -> list[float]:
    """The numbers at dotted ``path`` of a decoded message."""
    return _numbers(field_at(message, path))


def stamp_seconds(message: Any, path: str) -> float:
    """The time stamp at dotted ``path`` (``sec`` + ``nanosec``, or ``seconds`` + ``nanos``) in seconds."""
    stamp = field_at(message, path)
    for whole, fraction in STAMP_FIELDS:
        if _has(stamp, whole) and _has(stamp, fraction):
            return float(_member(stamp, whole)) + float(_member(stamp, fraction)) * 1e-9
    raise KeyError(path)


def _numbers(value: Any) -> list[float]:
    if isinstance(value, (int, float, np.number)) and not isinstance(value, bool):
        return [float(value)]
    if isinstance(value, (list, tuple, np.ndarray)) or type(value).__name__.startswith("Repeated"):
        kinds = sorted({type(v).__name__ for v in value if not isinstance(v, (int, float, np.number)) or isinstance(v, bool)})
        if kinds:
            raise TypeError(f"is a list of {', '.join(kinds)}, not of numbers")
        return [float(v) for v in value]
    names = [n for n in VECTOR_FIELDS if _has(value, n)]
    if len(names) >= 3:
        return [float(_member(value, n)) for n in names]
    raise TypeError(f"{type(value).__name__} is not a number, a list of numbers or an x/y/z(/w) message")


def _fields_near(message: Any, path: str) -> str:
    """The fields where ``path`` stops resolving: ``top-level fields: ...`` or ``fields under 'pose': ...``."""
    parts, found = path.split("."), []
    for part in parts[:-1]:
        if not _has(message, part):
            break
        message = _member(message, part)
        found.append(part)
    where = f"fields under {'.'.join(found)!r}" if found else "top-level fields"
    try:
        return f"{where}: {_fields_of(message)}"
    except TypeError:
        return f"{'.'.join(found)!r} is a {type(message).__name__}, which has no fields"


def _fields_of(message: Any) -> str:
    if isinstance(message, dict):
        return ", ".join(message)
    if hasattr(message, "DESCRIPTOR"):
        return ", ".join(f.name for f in message.DESCRIPTOR.fields)
    return ", ".join(getattr(message, "__slots__", None) or vars(message))


@dataclass
class Log:
    """The samples of every configured slot in one file, and the times of the episode markers."""

    streams: list[Stream]
    markers: np.ndarray
    messages: int


def read_log(path: Path, config: McapConfig, progress: bool = True) -> Log:
    """Decode the configured topics of one MCAP file."""
    from mcap.exceptions import McapError
    from mcap.reader import make_reader
    from mcap_protobuf.decoder import DecoderFactory as ProtobufDecoder
    from mcap_ros2.decoder import DecoderFactory as Ros2Decoder

    topics = {s.topic for s in config.slots} | ({config.episode_topic} if config.episode_topic else set())
    samples: dict[int, tuple[list[float], list[list[float]]]] = {i: ([], []) for i in range(len(config.slots))}
    markers: list[float] = []
    messages = 0
    try:
        with open(path, "rb") as f:
            reader = make_reader(f, decoder_factories=[Ros2Decoder(), ProtobufDecoder(), _JsonDecoder()])
            summary = reader.get_summary()
            if summary is None:
                raise DatasetError(path, "MCAP file has no summary section (truncated or still being written)")
            present = {c.topic for c in summary.channels.values()}
            missing = sorted(topics - present)
            if missing:
                raise DatasetError(path, f"unknown topic {missing[0]!r} (topics in file: {', '.join(sorted(present))})")
            total = sum(n for cid, n in (summary.statistics.channel_message_counts.items() if summary.statistics else [])
                        if summary.channels[cid].topic in topics) or None
            with tqdm(total=total, desc=path.name, unit="msg", disable=not progress, leave=False) as bar:
                for _, channel, message, decoded in reader.iter_decoded_messages(topics=sorted(topics), log_time_order=True):
                    t = message.log_time * 1e-9
                    messages += 1
                    bar.update()
                    if channel.topic == config.episode_topic:
                        markers.append(t)
                    for i, slot in enumerate(config.slots):
                        if slot.topic == channel.topic:
                            samples[i][0].append(t if slot.stamp is None else _slot_stamp(path, slot, decoded, t))
                            samples[i][1].append(_slot_value(path, slot, decoded))
    except (McapError, struct.error, EOFError, UnicodeDecodeError, ValueError) as e:
        raise DatasetError(path, f"corrupt or truncated MCAP file ({type(e).__name__}: {e})") from None
    streams = []
    for i, slot in enumerate(config.slots):
        times, values = samples[i]
        if not times:
            raise DatasetError(path, f"topic {slot.topic!r} has no messages")
        order = np.argsort(times, kind="stable")  # header stamps need not arrive in order
        streams.append(Stream(f"{slot.topic} {slot.field}", np.array(times)[order], np.array(values)[order]))
    return Log(streams, np.array(markers), messages)


def _slot_value(path: Path, slot: TopicField, decoded: Any) -> list[float]:
    try:
        values = field_value(decoded, slot.field)
    except (KeyError, AttributeError):
        raise DatasetError(path, f"topic {slot.topic!r} has no field {slot.field!r} "
                                 f"({_fields_near(decoded, slot.field)})") from None
    except TypeError as e:
        raise DatasetError(path, f"topic {slot.topic!r} field {slot.field!r}: {e}") from None
    if len(values) != slot.size:
        raise DatasetError(path, f"topic {slot.topic!r} field {slot.field!r} has {len(values)} numbers, config says size {slot.size}")
    return values


def _slot_stamp(path: Path, slot: TopicField, decoded: Any, log_time: float) -> float:
    try:
        return stamp_seconds(decoded, slot.stamp)
    except (KeyError, AttributeError, TypeError):
        raise DatasetError(path, f"topic {slot.topic!r}: the message logged at {log_time:.6f} s has no stamp "
                                 f"{slot.stamp!r} with sec/nanosec or seconds/nanos (top-level fields: "
                                 f"{_fields_of(decoded)})") from None


class _JsonDecoder:
    """Decoder factory for ``message_encoding = "json"`` channels."""

    def decoder_for(self, message_encoding: str, schema: Any):
        import json

        return (lambda data: json.loads(data)) if message_encoding == "json" else None


def _episodes(log: Log, config: McapConfig) -> list[list[Stream]]:
    """The streams cut at the episode markers (the whole file when there is no marker topic)."""
    if config.episode_topic is None:
        return [log.streams]
    bounds = [*log.markers, np.inf]
    episodes = []
    for start, end in zip(bounds[:-1], bounds[1:]):
        cut = []
        for s in log.streams:
            keep = (s.times >= start) & (s.times < end)
            cut.append(Stream(s.name, s.times[keep], s.values[keep]))
        if all(len(s.times) for s in cut):
            episodes.append(cut)
    return episodes


def log_files(path: Path) -> list[Path]:
    """The MCAP files of one input: the file itself, or the files a rosbag2 folder's ``metadata.yaml`` lists (what
    ``ros2 bag record`` writes), in its order."""
    if path.is_file():
        return [path]
    metadata = path / "metadata.yaml"
    if not path.is_dir():
        raise DatasetError(path, "MCAP file not found")
    if not metadata.is_file():
        raise DatasetError(path, "a folder, but not a rosbag2 bag: no metadata.yaml in it")
    import yaml

    try:
        info = yaml.safe_load(metadata.read_text())["rosbag2_bagfile_information"]
        names = [str(n) for n in info["relative_file_paths"]]
        storage = info.get("storage_identifier", "mcap")
    except (yaml.YAMLError, KeyError, TypeError) as e:
        raise DatasetError(metadata, f"not a rosbag2 metadata file ({type(e).__name__}: {e})") from None
    if storage != "mcap":
        raise DatasetError(metadata, f"storage_identifier {storage!r}: only MCAP bags are read (record with -s mcap)")
    files = [path / name for name in names]
    for file in files:
        if not file.is_file():
            raise DatasetError(metadata, f"lists {file.name}, which is not in {path}")
    return files


def convert_mcap(files: list[str | Path], config: McapConfig, out: str | Path, progress: bool = True) -> Path:
    """Read the configured topics from ``files`` and write the state-only dataset to ``out`` (atomically)."""
    files = [f for given in files for f in log_files(Path(given))]
    reports = []
    with DatasetWriter(out, fps=config.fps, features=state_features(config.state_dim)) as writer:
        for file in tqdm(files, desc="logs", unit="file", disable=not progress or len(files) < 2):
            log = read_log(file, config, progress)
            if config.episode_topic is not None and not len(log.markers):
                raise DatasetError(file, f"no message on episode_topic {config.episode_topic!r}")
            start = min(float(stream.times[0]) for stream in log.streams)
            report = {"file": file.name, "messages": log.messages, "episodes": 0, "gaps_s": [], "dropped": [],
                      "start_time_s": start, "episode_grid_offsets_s": []}
            for streams in _episodes(log, config):
                segments, gaps = resample(streams, config.fps, config.gaps.max_gap_s)
                kept, part = config.gaps.apply(segments, gaps, config.fps)
                report["gaps_s"] += part["gaps_s"]
                report["dropped"] += part["dropped"]
                for segment in kept:
                    success = np.zeros(len(segment.values), bool)
                    success[-1] = config.success_at_end and segment is segments[-1]
                    states = segment.values.astype(np.float32)
                    writer.add_episode(Episode(task=config.task, frames={"observation.state": states, "next.success": success}))
                    report["episodes"] += 1
                    report["episode_grid_offsets_s"].append(round(segment.start - start, 9))
            reports.append(report)
        if not writer.episode_rows:
            raise DatasetError(files[0], "no episode left after gap handling (see --config max_gap_s, min_episode_s)")
        return writer.finish({"kind": "mcap", "config": asdict(config), "inputs": reports})
