"""Export an ifobench dataset with actions in LeRobot's own Meta-World layout, so that LeRobot's training CLI takes it
unchanged (``lerobot-train --policy.type=diffusion`` or ``act``).

Our datasets keep Meta-World's whole 39-d observation in ``observation.state``, which LeRobot's policies refuse as
their only input ("You must provide at least one image or the environment state among the inputs"). LeRobot's own
Meta-World datasets (lerobot/metaworld_mt50) keep the agent's hand position and gripper opening, s[0:4], in
``observation.state`` and the whole 39-d observation in ``observation.environment_state``; the export writes that,
with every other feature (``action``, ``next.success``, ``next.reward``) as it is, and its own provenance: the
source's provenance record and the sha256 of its file (which a result records as ``dataset.sha256``), and the sha256 of every new file. The source is not touched, so the
committed dataset cards and the results that name them stay as they are.

``ifobench datasets convert hub EXPORT --keep-actions`` reads an export back into our layout (its default
``--state-key`` is ``observation.environment_state``), bit for bit.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pyarrow as pa
import pyarrow.compute as pc
import pyarrow.parquet as pq

from ifobench.data import provenance
from ifobench.data.errors import DatasetError
from ifobench.data.verify import check_source, load_info
from ifobench.data.writer import DEFAULT_FEATURES, DatasetWriter, Episode

AGENT = slice(0, 4)
"""hand xyz and gripper opening: LeRobot's Meta-World ``observation.state``"""
STATE_DIM = 39
"""Meta-World's observation, LeRobot's Meta-World ``observation.environment_state``"""


def _features(info: dict, info_path: Path) -> dict[str, dict]:
    """The export's feature declarations: the state split in two, every other non-default feature as it is."""
    features = info["features"]
    state = features.get("observation.state", {})
    if state.get("shape") != [STATE_DIM]:
        raise DatasetError(info_path, f"'observation.state' has shape {state.get('shape')}; LeRobot's Meta-World layout "
                           f"needs Meta-World's {STATE_DIM}-d observation")
    if "action" not in features:
        raise DatasetError(info_path, "the dataset has no 'action' column: LeRobot's policies train on actions "
                           "(convert with --keep-actions)")
    videos = [k for k, f in features.items() if f["dtype"] in ("video", "image")]
    if videos:
        raise DatasetError(info_path, f"image features {videos} are not exported (only state datasets)")
    kept = {k: {**f, "shape": tuple(f["shape"])} for k, f in features.items()
            if k not in DEFAULT_FEATURES and k != "observation.state"}
    return {"observation.state": {"dtype": "float32", "shape": (AGENT.stop - AGENT.start,), "names": None},
            "observation.environment_state": {"dtype": "float32", "shape": (STATE_DIM,), "names": None}, **kept}


def _column(rows, key: str) -> np.ndarray:
    column = rows.column(key).combine_chunks()
    if pa.types.is_fixed_size_list(column.type) or pa.types.is_list(column.type):
        return column.flatten().to_numpy().reshape(len(column), -1)
    return column.to_numpy(zero_copy_only=False)


def export_lerobot(src: str | Path, out: str | Path) -> Path:
    """Write ``src`` (checked first: every sha256 and its structure) in LeRobot's Meta-World layout to ``out``
    (atomically)."""
    src = Path(src)
    check_source(src)
    info_path = src / "meta" / "info.json"
    info = load_info(info_path)
    features = _features(info, info_path)
    tasks = pq.read_table(src / "meta" / "tasks.parquet").to_pandas()
    task_names = {int(i): str(t) for t, i in zip(tasks.index, tasks["task_index"])}
    copied = [k for k in features if k not in ("observation.state", "observation.environment_state")]
    with DatasetWriter(out, fps=int(info["fps"]), features=features) as writer:
        for file in sorted((src / "data").rglob("*.parquet")):
            table = pq.read_table(file)
            for episode in pc.unique(table.column("episode_index")).to_pylist():
                rows = table.filter(pc.equal(table.column("episode_index"), episode))
                rows = rows.take(pc.sort_indices(rows.column("frame_index")))
                state = _column(rows, "observation.state")
                frames = {"observation.state": state[:, AGENT], "observation.environment_state": state,
                          **{k: _column(rows, k) for k in copied}}
                writer.add_episode(Episode(task_names[int(rows.column("task_index")[0].as_py())], frames))
        record = provenance.read(src)
        source = {"kind": "lerobot-layout", "from": record["source"],
                  "from_sha256": provenance.sha256_file(src / provenance.PROVENANCE_PATH),  # a result's dataset.sha256
                  "layout": {"observation.state": "observation.state[0:4]",
                             "observation.environment_state": "observation.state[0:39]"}}
        return writer.finish(source)
