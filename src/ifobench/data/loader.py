"""Load a state-only dataset into memory for training.

Reading the parquet columns once into tensors is about 100x faster than indexing ``LeRobotDataset`` item by item
(see ``perf/data_speed.py``). Samples never cross an episode boundary: an (s, s') pair or a window of k states
always comes from one episode.
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq
import torch

from ifobench.data.errors import DatasetError

STATE_KEY = "observation.state"
ACTION_KEY = "action"


@dataclass
class Demos:
    """Demonstrations as tensors. ``states[i]`` and ``states[i + 1]`` are consecutive when same episode."""

    states: torch.Tensor
    episode_index: torch.Tensor
    tasks: list[str]
    episode_task: torch.Tensor
    fps: int
    actions: torch.Tensor | None = None
    root: Path | None = None

    def __post_init__(self) -> None:
        same_episode = self.episode_index[1:] == self.episode_index[:-1]
        self._transition_starts = torch.nonzero(same_episode).squeeze(1)
        bounds = torch.nonzero(torch.diff(self.episode_index, prepend=self.episode_index[:1] - 1)).squeeze(1)
        self.episode_starts = bounds
        self.episode_lengths = torch.diff(bounds, append=torch.tensor([len(self.states)]))
        self._windows: dict[int, torch.Tensor] = {}

    @property
    def num_episodes(self) -> int:
        return len(self.episode_starts)

    @property
    def num_transitions(self) -> int:
        return len(self._transition_starts)

    @property
    def state_dim(self) -> int:
        return self.states.shape[1]

    def transitions(self) -> tuple[torch.Tensor, torch.Tensor]:
        """All (s, s') pairs."""
        i = self._transition_starts
        return self.states[i], self.states[i + 1]

    def sample_transitions(
        self, batch_size: int, generator: torch.Generator | None = None
    ) -> tuple[torch.Tensor, ...]:
        """A batch of (s, s'), or (s, a, s') when actions were loaded."""
        pick = torch.randint(len(self._transition_starts), (batch_size,), generator=generator)
        i = self._transition_starts[pick]
        if self.actions is None:
            return self.states[i], self.states[i + 1]
        return self.states[i], self.actions[i], self.states[i + 1]

    def window_starts(self, length: int) -> torch.Tensor:
        """Indices where a window of ``length`` states fits inside one episode."""
        room = self.episode_lengths - length + 1
        keep = room > 0
        if not bool(keep.any()):
            raise ValueError(f"no episode has {length} frames")
        return torch.cat([torch.arange(int(s), int(s) + int(r)) for s, r in zip(self.episode_starts[keep], room[keep])])

    def sample_windows(
        self, length: int, batch_size: int, generator: torch.Generator | None = None
    ) -> torch.Tensor:
        """A batch of windows of ``length`` consecutive states, shape [batch, length, state_dim]."""
        starts = self._windows.get(length)
        if starts is None:
            starts = self._windows[length] = self.window_starts(length)
        i = starts[torch.randint(len(starts), (batch_size,), generator=generator)]
        return self.states[i[:, None] + torch.arange(length)]



def _read_info(root: Path) -> dict:
    path = root / "meta" / "info.json"
    if not path.is_file():
        raise DatasetError(root, "not a LeRobot dataset (meta/info.json missing)")
    try:
        return json.loads(path.read_text())
    except json.JSONDecodeError as e:
        raise DatasetError(path, f"not valid JSON ({e.msg})") from None


def load_demos(root: str | Path, with_actions: bool = False) -> Demos:
    """Load ``observation.state`` (and ``action`` when asked) of every frame, in index order."""
    root = Path(root)
    info = _read_info(root)
    features = info.get("features", {})
    if STATE_KEY not in features:
        raise DatasetError(root / "meta/info.json", f"dataset has no '{STATE_KEY}' feature")
    if with_actions and ACTION_KEY not in features:
        raise DatasetError(root / "meta/info.json", "actions were asked for but the dataset has no 'action' column")
    columns = [STATE_KEY, "episode_index", "task_index"] + ([ACTION_KEY] if with_actions else [])
    files = sorted((root / "data").rglob("*.parquet"))
    if not files:
        raise DatasetError(root / "data", "no data files")
    parts: dict[str, list[np.ndarray]] = {c: [] for c in columns}
    for file in files:
        try:
            table = pq.read_table(file, columns=columns)
        except Exception as e:  # pyarrow raises several types for damaged files
            raise DatasetError(file, f"unreadable parquet file ({e})") from None
        for c in columns:
            col = table.column(c).combine_chunks()
            if pa.types.is_fixed_size_list(col.type) or pa.types.is_list(col.type):
                parts[c].append(col.flatten().to_numpy().reshape(len(col), -1))
            else:
                parts[c].append(col.to_numpy())
    data = {c: np.concatenate(v) for c, v in parts.items()}
    tasks_table = pq.read_table(root / "meta" / "tasks.parquet").to_pandas()
    tasks = [str(t) for t in sorted(tasks_table.index, key=lambda t: int(tasks_table.loc[t, "task_index"]))]
    episode_index = torch.from_numpy(data["episode_index"].astype(np.int64))
    first = torch.nonzero(torch.diff(episode_index, prepend=episode_index[:1] - 1)).squeeze(1)
    return Demos(
        states=torch.from_numpy(data[STATE_KEY].astype(np.float32)),
        episode_index=episode_index,
        tasks=tasks,
        episode_task=torch.from_numpy(data["task_index"][first.numpy()].astype(np.int64)),
        fps=int(info["fps"]),
        actions=torch.from_numpy(data[ACTION_KEY].astype(np.float32)) if with_actions else None,
        root=root,
    )
