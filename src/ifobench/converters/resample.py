"""Align timestamped streams on one clock, resample them to the dataset's fps and split them at long gaps.

Video markers and MCAP topics are both streams of (time, value) samples at their own rates, with holes where a
marker was not seen or a message is missing. Each grid time is linearly interpolated between the two samples of
every stream around it; when two samples of some stream are more than ``max_gap_s`` apart, the grid times in
between are not bridged and the episode splits there.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass
class Stream:
    """Samples of one state slot: ``times`` ascending seconds, ``values`` [N, D]."""

    name: str
    times: np.ndarray
    values: np.ndarray


@dataclass
class Segment:
    """A run of grid times where every stream is bridged: ``start`` seconds, ``values`` [T, sum of D]."""

    start: float
    values: np.ndarray


def interpolate(stream: Stream, grid: np.ndarray, max_gap_s: float) -> tuple[np.ndarray, np.ndarray]:
    """Values of ``stream`` at ``grid`` and a mask of the grid times its samples bridge within ``max_gap_s``."""
    times, values = stream.times, stream.values.reshape(len(stream.times), -1)
    if len(times) == 1:
        ok = np.isclose(grid, times[0], atol=1e-9)
        return np.repeat(values, len(grid), axis=0), ok
    left = np.clip(np.searchsorted(times, grid, side="right") - 1, 0, len(times) - 2)
    span = times[left + 1] - times[left]
    weight = np.clip((grid - times[left]) / np.maximum(span, 1e-12), 0.0, 1.0)[:, None]
    out = values[left] * (1 - weight) + values[left + 1] * weight
    ok = (span <= max_gap_s + 1e-9) & (grid >= times[0] - 1e-9) & (grid <= times[-1] + 1e-9)
    return out, ok


def resample(streams: list[Stream], fps: float, max_gap_s: float) -> tuple[list[Segment], list[tuple[float, float]]]:
    """Segments of the streams resampled at ``fps`` on their common time span, and the (start, end) of each gap.

    The grid starts at the latest first sample, so every stream has begun; it ends at the earliest last sample.
    """
    start = max(float(s.times[0]) for s in streams)
    end = min(float(s.times[-1]) for s in streams)
    if end < start:
        return [], []
    grid = start + np.arange(int(np.floor((end - start) * fps + 1e-6)) + 1) / fps
    columns, ok = [], np.ones(len(grid), bool)
    for stream in streams:
        values, bridged = interpolate(stream, grid, max_gap_s)
        columns.append(values)
        ok &= bridged
    values = np.concatenate(columns, axis=1)
    edges = np.flatnonzero(np.diff(np.concatenate([[0], ok.astype(np.int8), [0]])))
    runs = list(zip(edges[::2], edges[1::2]))
    segments = [Segment(float(grid[a]), values[a:b]) for a, b in runs]
    gaps = [(float(grid[end - 1]), float(grid[start])) for (_, end), (start, _) in zip(runs, runs[1:])]
    return segments, gaps


@dataclass(frozen=True)
class GapPolicy:
    """What to do when a stream has a hole: bridge up to ``max_gap_s``; beyond, split or drop the episode."""

    max_gap_s: float
    on_long_gap: str = "split"
    min_episode_s: float = 0.0

    ON_LONG_GAP = ("split", "drop")

    @classmethod
    def from_table(cls, table) -> GapPolicy:
        """Read ``max_gap_s``, ``on_long_gap`` and ``min_episode_s`` from a config table."""
        return cls(
            max_gap_s=table.positive("max_gap_s", 0.25),
            on_long_gap=table.get("on_long_gap", str, "split", choices=cls.ON_LONG_GAP),
            min_episode_s=table.get("min_episode_s", float, 0.0),
        )

    def apply(self, segments: list[Segment], gaps: list[tuple[float, float]], fps: float) -> tuple[list[Segment], dict]:
        """The segments kept as episodes, and a report of the gaps and of what was dropped and why."""
        report = {"gaps_s": [[round(a, 4), round(b, 4)] for a, b in gaps], "dropped": []}
        if gaps and self.on_long_gap == "drop":
            report["dropped"].append(f"{len(segments)} segment(s): gap longer than max_gap_s={self.max_gap_s}")
            return [], report
        kept = []
        for segment in segments:
            if len(segment.values) / fps < self.min_episode_s:
                report["dropped"].append(f"segment at {segment.start:.3f}s: shorter than min_episode_s={self.min_episode_s}")
            else:
                kept.append(segment)
        return kept, report
