"""Write state-only datasets in the LeRobot v3.0 layout, fast and atomically.

The layout is LeRobot's own (``meta/info.json``, ``meta/stats.json``, ``meta/tasks.parquet``,
``meta/episodes/chunk-000/file-000.parquet``, ``data/chunk-000/file-000.parquet``), so ``LeRobotDataset(repo_id,
root=DIR)`` opens the result. Frames go to parquet one episode (one row group) at a time with pyarrow instead of
``add_frame``/``save_episode``, which costs about 1 ms a frame. Statistics use LeRobot's own functions. Everything
is built in a temporary sibling directory and renamed into place by :meth:`DatasetWriter.finish`, together with
``meta/ifobench.json``: the provenance and the sha256 of every file.
"""

from __future__ import annotations

import warnings
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd
import pyarrow as pa
import pyarrow.parquet as pq

from ifobench.data import provenance
from ifobench.data.atomic import check_output_dir, discard, move_into_place, temporary_sibling

CODEBASE_VERSION = "v3.0"
DEFAULT_FEATURES = {
    "timestamp": {"dtype": "float32", "shape": (1,), "names": None},
    "frame_index": {"dtype": "int64", "shape": (1,), "names": None},
    "episode_index": {"dtype": "int64", "shape": (1,), "names": None},
    "index": {"dtype": "int64", "shape": (1,), "names": None},
    "task_index": {"dtype": "int64", "shape": (1,), "names": None},
}
DATA_PATH = "data/chunk-{chunk_index:03d}/file-{file_index:03d}.parquet"
EPISODES_PATH = "meta/episodes/chunk-{chunk_index:03d}/file-{file_index:03d}.parquet"
CHUNKS_SIZE = 1000
DATA_FILE_SIZE_MB = 100
VIDEO_PATH = "videos/{video_key}/chunk-{chunk_index:03d}/file-{file_index:03d}.mp4"


def state_features(state_dim: int, action_dim: int | None = None, with_reward: bool = False) -> dict[str, dict]:
    """Feature declarations of a state-only dataset (plus ``action``/``next.reward`` when kept)."""
    features: dict[str, dict] = {
        "observation.state": {"dtype": "float32", "shape": (state_dim,), "names": None},
        "next.success": {"dtype": "bool", "shape": (1,), "names": None},
    }
    if action_dim is not None:
        features["action"] = {"dtype": "float32", "shape": (action_dim,), "names": None}
    if with_reward:
        features["next.reward"] = {"dtype": "float32", "shape": (1,), "names": None}
    return features


@dataclass
class Episode:
    """One episode: its task string and one array per feature, first axis time (``videos``: [T, H, W, 3] uint8)."""

    task: str
    frames: dict[str, np.ndarray]
    videos: dict[str, np.ndarray] = field(default_factory=dict)

    def __len__(self) -> int:
        return len(next(iter(self.frames.values())))


def _arrow_column(values: np.ndarray, feature: dict) -> pa.Array:
    values = np.ascontiguousarray(values, dtype=np.dtype(feature["dtype"]))
    if tuple(feature["shape"]) == (1,):
        return pa.array(values.reshape(-1))
    if len(feature["shape"]) != 1:
        raise ValueError(f"only scalar and vector features are written here, not shape {feature['shape']}")
    return pa.FixedSizeListArray.from_arrays(pa.array(values.reshape(-1)), feature["shape"][0])


class DatasetWriter:
    """Collects episodes into a new LeRobot v3.0 dataset at ``out``; nothing appears there before ``finish``.

    Use as a context manager: if the body raises, the temporary directory is removed.
    """

    def __init__(self, out: str | Path, fps: int, features: dict[str, dict], repo_id: str | None = None):
        from lerobot.datasets.utils import get_hf_features_from_features

        self.out = Path(out)
        check_output_dir(self.out)
        self.fps = fps
        self.repo_id = repo_id or f"local/{self.out.name}"
        self.user_features = {k: {**v, "shape": tuple(v["shape"])} for k, v in features.items() if v["dtype"] != "video"}
        self.video_features = {k: {**v, "shape": tuple(v["shape"])} for k, v in features.items() if v["dtype"] == "video"}
        self._encoders: dict = {}
        self.features = {**self.user_features, **DEFAULT_FEATURES}
        self.schema = get_hf_features_from_features(self.features).arrow_schema
        self.tmp = temporary_sibling(self.out)
        self.tasks: dict[str, int] = {}
        self.episode_rows: list[dict[str, Any]] = []
        self.episode_stats: list[dict] = []
        self.total_frames = 0
        bytes_per_frame = sum(
            np.dtype(f["dtype"]).itemsize * int(np.prod(f["shape"])) for f in self.features.values()
        )
        self.frames_per_file = max(1, DATA_FILE_SIZE_MB * 1024 * 1024 // bytes_per_frame)
        self._file_index = 0
        self._frames_in_file = 0
        self._writer: pq.ParquetWriter | None = None

    def __enter__(self) -> DatasetWriter:
        return self

    def __exit__(self, exc_type, exc, tb) -> None:
        if exc_type is not None:
            self.abort()

    def abort(self) -> None:
        if self._writer is not None:
            self._writer.close()
            self._writer = None
        for encoder in self._encoders.values():
            encoder.container.close()
        self._encoders = {}
        discard(self.tmp)

    def add_episode(self, episode: Episode) -> None:
        """Append one episode; arrays must match the declared features."""
        from lerobot.datasets.compute_stats import compute_episode_stats

        length = len(episode)
        if length == 0:
            raise ValueError("an episode needs at least one frame")
        if set(episode.frames) != set(self.user_features):
            raise ValueError(f"episode features {sorted(episode.frames)} != declared {sorted(self.user_features)}")
        if set(episode.videos) != set(self.video_features):
            raise ValueError(f"episode videos {sorted(episode.videos)} != declared {sorted(self.video_features)}")
        index = len(self.episode_rows)
        task_index = self.tasks.setdefault(episode.task, len(self.tasks))
        frame_index = np.arange(length, dtype=np.int64)
        frames = {
            **episode.frames,
            "timestamp": (frame_index / self.fps).astype(np.float32),
            "frame_index": frame_index,
            "episode_index": np.full(length, index, dtype=np.int64),
            "index": np.arange(self.total_frames, self.total_frames + length, dtype=np.int64),
            "task_index": np.full(length, task_index, dtype=np.int64),
        }
        for key, values in frames.items():
            expected = (length, *self.features[key]["shape"]) if self.features[key]["shape"] != (1,) else (length,)
            if values.reshape(expected).shape != expected:
                raise ValueError(f"feature {key}: shape {values.shape}, expected {expected}")
        if self._writer is not None and self._frames_in_file + length > self.frames_per_file:
            self._writer.close()
            self._writer = None
            self._file_index += 1
            self._frames_in_file = 0
        chunk_index, file_index = divmod(self._file_index, CHUNKS_SIZE)
        if self._writer is None:
            path = self.tmp / DATA_PATH.format(chunk_index=chunk_index, file_index=file_index)
            path.parent.mkdir(parents=True, exist_ok=True)
            self._writer = pq.ParquetWriter(path, self.schema, compression="snappy", use_dictionary=True)
        columns = [_arrow_column(frames[name], self.features[name]) for name in self.schema.names]
        self._writer.write_table(pa.Table.from_arrays(columns, schema=self.schema))

        with warnings.catch_warnings():  # LeRobot histograms the bool next.success; numpy warns of the cast
            warnings.filterwarnings("ignore", message="Converting input from bool to", category=RuntimeWarning)
            stats = compute_episode_stats(
                {k: v.reshape(length, -1) if v.ndim > 1 else v for k, v in frames.items()}, self.features
            )
        video_columns = {}
        for key, video in episode.videos.items():
            if video.shape != (length, *self.video_features[key]["shape"]):
                raise ValueError(f"video {key}: shape {video.shape}, expected {(length, *self.video_features[key]['shape'])}")
            stats[key] = self._append_video(key, video, video_columns)
        self.episode_stats.append(stats)
        self.episode_rows.append(
            {
                "episode_index": index,
                "tasks": [episode.task],
                "length": length,
                "data/chunk_index": chunk_index,
                "data/file_index": file_index,
                "dataset_from_index": self.total_frames,
                "dataset_to_index": self.total_frames + length,
                **{f"stats/{k}/{s}": np.asarray(v).tolist() for k, st in stats.items() for s, v in st.items()},
                "meta/episodes/chunk_index": 0,
                "meta/episodes/file_index": 0,
                **video_columns,
            }
        )
        self.total_frames += length
        self._frames_in_file += length

    def _append_video(self, key: str, video: np.ndarray, columns: dict[str, Any]) -> dict:
        """Encode one episode's frames of video ``key``; fills its episode columns and returns its statistics."""
        from ifobench.data.video_feature import VideoEncoder, video_stats

        if key not in self._encoders:
            path = self.tmp / VIDEO_PATH.format(video_key=key, chunk_index=0, file_index=0)
            self._encoders[key] = VideoEncoder(path, self.fps, *self.video_features[key]["shape"][:2])
        start, end = self._encoders[key].append(video)
        columns.update({f"videos/{key}/chunk_index": 0, f"videos/{key}/file_index": 0,
                        f"videos/{key}/from_timestamp": start, f"videos/{key}/to_timestamp": end})
        return video_stats(video)

    def finish(self, source: dict[str, Any]) -> Path:
        """Write the metadata and the provenance, then move the dataset into place."""
        from lerobot.datasets.compute_stats import aggregate_stats
        from lerobot.datasets.utils import write_info, write_stats, write_tasks

        if not self.episode_rows:
            self.abort()
            raise ValueError("no episode to write")
        self._writer.close()
        self._writer = None
        video_info = {key: encoder.close() for key, encoder in self._encoders.items()}
        self._encoders = {}
        episodes_path = self.tmp / EPISODES_PATH.format(chunk_index=0, file_index=0)
        episodes_path.parent.mkdir(parents=True, exist_ok=True)
        table = pa.Table.from_pylist(self.episode_rows)
        pq.write_table(table, episodes_path, compression="snappy")
        tasks = pd.DataFrame({"task_index": list(self.tasks.values())}, index=list(self.tasks))
        write_tasks(tasks, self.tmp)
        # aggregate_stats gathers feature names in a set: sort them so stats.json does not depend on PYTHONHASHSEED
        write_stats(dict(sorted(aggregate_stats(self.episode_stats).items())), self.tmp)
        info = {
            "codebase_version": CODEBASE_VERSION,
            "robot_type": None,
            "total_episodes": len(self.episode_rows),
            "total_frames": self.total_frames,
            "total_tasks": len(self.tasks),
            "chunks_size": CHUNKS_SIZE,
            "data_files_size_in_mb": DATA_FILE_SIZE_MB,
            "video_files_size_in_mb": 200,
            "fps": self.fps,
            "splits": {"train": f"0:{len(self.episode_rows)}"},
            "data_path": DATA_PATH,
            "video_path": VIDEO_PATH if self.video_features else None,
            "features": {
                **{k: {**v, "shape": list(v["shape"])} for k, v in self.features.items()},
                **{k: {**v, "shape": list(v["shape"]), "info": video_info[k]} for k, v in self.video_features.items()},
            },
        }
        write_info(info, self.tmp)
        provenance.write(self.tmp, source)
        move_into_place(self.tmp, self.out)
        return self.out
