"""Video features in the LeRobot v3.0 layout: all episodes of a key appended to one mp4 file.

Frames are encoded with PyAV (H.264, a keyframe every 2 frames so seeking is exact), one pts per frame at the
dataset's fps, so episode ``e`` spans ``[from_timestamp, to_timestamp)`` of the file. Read back with
``LeRobotDataset(..., video_backend="pyav")`` (torchcodec cannot load here), or one episode at a time, from any
LeRobot v3.0 video file, with :func:`read_frames`.
"""

from __future__ import annotations

from fractions import Fraction
from pathlib import Path

import numpy as np

CODEC = "libx264"


def video_feature(height: int, width: int) -> dict:
    """The feature declaration of an RGB video."""
    return {"dtype": "video", "shape": (height, width, 3), "names": ["height", "width", "channels"]}


class VideoEncoder:
    """Appends the frames of successive episodes to ``path``; ``frames_written / fps`` is the next start time."""

    def __init__(self, path: Path, fps: int, height: int, width: int):
        import av

        path.parent.mkdir(parents=True, exist_ok=True)
        self.path, self.fps = path, fps
        self.container = av.open(str(path), "w")
        self.stream = self.container.add_stream(CODEC, rate=fps)
        self.stream.width, self.stream.height, self.stream.pix_fmt = width, height, "yuv420p"
        self.stream.time_base = Fraction(1, fps)
        self.stream.options = {"g": "2", "crf": "23", "preset": "veryfast"}
        self.frames_written = 0

    def append(self, frames: np.ndarray) -> tuple[float, float]:
        """Encode ``frames`` [T, H, W, 3] uint8; returns the episode's (from_timestamp, to_timestamp)."""
        import av

        start = self.frames_written / self.fps
        for frame in frames:
            video_frame = av.VideoFrame.from_ndarray(np.ascontiguousarray(frame, dtype=np.uint8), format="rgb24")
            video_frame.pts = self.frames_written
            for packet in self.stream.encode(video_frame):
                self.container.mux(packet)
            self.frames_written += 1
        return start, self.frames_written / self.fps

    def close(self) -> dict:
        """Flush and close the file; returns LeRobot's ``info`` block for the feature."""
        from lerobot.datasets.video_utils import get_video_info

        for packet in self.stream.encode():
            self.container.mux(packet)
        self.container.close()
        return get_video_info(self.path)


def video_stats(frames: np.ndarray) -> dict[str, np.ndarray]:
    """LeRobot's per-channel image statistics, in [0, 1], of a sample of ``frames`` [T, H, W, 3]."""
    from lerobot.datasets.compute_stats import auto_downsample_height_width, get_feature_stats, sample_indices

    sample = np.stack([auto_downsample_height_width(frames[i].transpose(2, 0, 1)) for i in sample_indices(len(frames))])
    stats = get_feature_stats(sample, axis=(0, 2, 3), keepdims=True)
    return {k: v if k == "count" else np.squeeze(v / 255.0, axis=0) for k, v in stats.items()}


def read_frames(path: Path, start: float, count: int, fps: int) -> np.ndarray:
    """The ``count`` frames from ``start`` seconds of the video at ``path``, as [count, H, W, 3] uint8 (PyAV)."""
    import av

    from ifobench.data.errors import DatasetError

    if not path.is_file():
        raise DatasetError(path, "video file missing")
    frames: dict[int, np.ndarray] = {}
    try:
        with av.open(str(path)) as container:
            stream = container.streams.video[0]
            container.seek(int(start / stream.time_base), stream=stream, backward=True)
            for frame in container.decode(stream):
                i = round((frame.time - start) * fps)
                if i >= count:
                    break
                if i >= 0:
                    frames[i] = frame.to_ndarray(format="rgb24")
    except (av.error.FFmpegError, IndexError) as e:
        raise DatasetError(path, f"not a readable video ({e})") from None
    if len(frames) != count:
        raise DatasetError(path, f"{count - len(frames)} of the {count} frames from {start:.3f} s are missing")
    return np.stack([frames[i] for i in range(count)])
