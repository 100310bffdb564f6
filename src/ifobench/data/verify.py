"""Describe and verify datasets: schema, counts, index continuity and the sha256 of every file."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import numpy as np
import pyarrow.parquet as pq

from ifobench.data import provenance
from ifobench.data.errors import DatasetError
from ifobench.data.writer import DEFAULT_FEATURES


def _load_json(path: Path) -> Any:
    if not path.is_file():
        raise DatasetError(path, "missing")
    try:
        return json.loads(path.read_text())
    except (json.JSONDecodeError, UnicodeDecodeError) as e:
        raise DatasetError(path, f"not valid JSON ({e})") from None


def load_info(path: Path) -> dict[str, Any]:
    """``meta/info.json``, checked for the shape every reader relies on: an object whose ``features`` is an
    object of features, each an object with a ``dtype`` string and a ``shape`` list."""
    info = _load_json(path)
    if not isinstance(info, dict):
        raise DatasetError(path, f"must be a JSON object, got {type(info).__name__}")
    features = info.get("features")
    if not isinstance(features, dict):
        raise DatasetError(path, f"field 'features' must be an object, got {type(features).__name__}")
    for key, feature in features.items():
        if not (isinstance(feature, dict) and isinstance(feature.get("dtype"), str) and isinstance(feature.get("shape"), list)):
            raise DatasetError(path, f"field 'features.{key}' must be an object with a 'dtype' string and a 'shape' list")
    for key in ("total_episodes", "total_frames", "fps"):
        if key in info and not (isinstance(info[key], (int, float)) and not isinstance(info[key], bool)):
            raise DatasetError(path, f"field '{key}' must be a number, got {info[key]!r}")
    return info


def check_source(root: str | Path) -> None:
    """Refuse a dataset to be converted when it is not sound: the sha256 of every file when it carries ifobench's
    provenance (``meta/ifobench.json``), and always its counts, episode index and frame index (``verify``'s
    structure checks). One ``DatasetError`` naming the file and the first problem."""
    root = Path(root)
    problems = verify(root) if (root / provenance.PROVENANCE_PATH).exists() else _structure_problems(root)
    if problems:
        more = f" (and {len(problems) - 1} more problem(s); ifobench datasets verify lists them)" if len(problems) > 1 else ""
        file, _, problem = problems[0].partition(": ")
        raise DatasetError(Path(file), f"source dataset refused: {problem}{more}")


def _structure_problems(root: Path) -> list[str]:
    try:
        return _check_structure(root)
    except DatasetError as e:
        return [str(e)]


def _read_parquet(path: Path, columns: list[str] | None = None):
    try:
        return pq.read_table(path, columns=columns)
    except Exception as e:  # pyarrow raises ArrowInvalid, OSError, ... for damaged files
        raise DatasetError(path, f"unreadable parquet file ({str(e).splitlines()[0]})") from None


def summary(root: str | Path) -> dict[str, Any]:
    """Episodes, frames, tasks, features and provenance of a dataset, for ``ifobench datasets info``."""
    root = Path(root)
    info = load_info(root / "meta" / "info.json")
    tasks = _read_parquet(root / "meta" / "tasks.parquet").to_pandas()
    prov_path = root / provenance.PROVENANCE_PATH
    prov = _load_json(prov_path) if prov_path.exists() else None
    return {
        "path": str(root),
        "codebase_version": info.get("codebase_version"),
        "fps": info.get("fps"),
        "episodes": info.get("total_episodes"),
        "frames": info.get("total_frames"),
        "tasks": [str(t) for t in tasks.index],
        "features": {k: {"dtype": v["dtype"], "shape": v["shape"]} for k, v in info.get("features", {}).items()},
        "source": prov.get("source") if isinstance(prov, dict) else None,
    }


def verify(root: str | Path) -> list[str]:
    """Every problem found, one line each naming the file; an empty list means the dataset is sound."""
    root = Path(root)
    problems: list[str] = []
    if not root.is_dir():
        return [f"{root}: not a directory"]
    try:
        record = provenance.read(root)
        listed = set(record["files"])
        present = set(provenance.dataset_files(root))
        problems += [f"{root / rel}: listed in provenance but missing" for rel in sorted(listed - present)]
        problems += [f"{root / rel}: not listed in provenance" for rel in sorted(present - listed)]
        for rel in sorted(listed & present):
            if provenance.sha256_file(root / rel) != record["files"][rel]:
                problems.append(f"{root / rel}: sha256 mismatch (file changed since it was written)")
    except DatasetError as e:
        problems.append(str(e))
    problems += _structure_problems(root)
    return list(dict.fromkeys(problems))


def _check_structure(root: Path) -> list[str]:
    info_path = root / "meta" / "info.json"
    info = load_info(info_path)
    problems: list[str] = []
    if info.get("codebase_version") != "v3.0":
        problems.append(f"{info_path}: codebase_version {info.get('codebase_version')!r}, expected 'v3.0'")
    features = info.get("features", {})
    missing = [k for k in DEFAULT_FEATURES if k not in features]
    if missing:
        problems.append(f"{info_path}: default features missing: {', '.join(missing)}")
    episodes_files = sorted((root / "meta" / "episodes").rglob("*.parquet"))
    if not episodes_files:
        return problems + [f"{root / 'meta/episodes'}: no episode metadata files"]
    episodes = [_read_parquet(f, ["episode_index", "length", "dataset_from_index", "dataset_to_index"]) for f in episodes_files]
    ep = {c: np.concatenate([t.column(c).to_numpy() for t in episodes]) for c in episodes[0].column_names}
    n_eps = len(ep["episode_index"])
    if n_eps != info.get("total_episodes"):
        problems.append(f"{info_path}: total_episodes {info.get('total_episodes')} but {n_eps} episodes in metadata")
    if not np.array_equal(ep["episode_index"], np.arange(n_eps)):
        problems.append(f"{episodes_files[0]}: episode_index is not 0..{n_eps - 1}")
    ends = np.cumsum(ep["length"])
    if not (np.array_equal(ep["dataset_to_index"], ends) and np.array_equal(ep["dataset_from_index"], ends - ep["length"])):
        problems.append(f"{episodes_files[0]}: dataset_from_index/dataset_to_index do not follow episode lengths")
    data_files = sorted((root / "data").rglob("*.parquet"))
    if not data_files:
        return problems + [f"{root / 'data'}: no data files"]
    columns = ["index", "episode_index", "frame_index", "timestamp"]
    expected_columns = [k for k, v in features.items() if v.get("dtype") != "video"]
    total = 0
    for file in data_files:
        names = _read_parquet_schema(file)
        if sorted(names) != sorted(expected_columns):
            problems.append(f"{file}: columns {sorted(names)} do not match info.json features {sorted(expected_columns)}")
            continue
        table = _read_parquet(file, columns)
        index = table.column("index").to_numpy()
        if not np.array_equal(index, np.arange(total, total + len(index))):
            problems.append(f"{file}: index is not continuous from {total}")
        total += len(index)
        eps = table.column("episode_index").to_numpy()
        frame = table.column("frame_index").to_numpy()
        valid = (eps >= 0) & (eps < n_eps)
        if not valid.all():
            problems.append(f"{file}: episode_index outside 0..{n_eps - 1}")
            continue
        starts = ep["dataset_from_index"][eps]
        if not np.array_equal(frame, index - starts):
            problems.append(f"{file}: frame_index does not restart at 0 in every episode")
        fps = info.get("fps") or 1
        if not np.allclose(table.column("timestamp").to_numpy(), frame / fps, atol=1e-4):
            problems.append(f"{file}: timestamp is not frame_index / fps")
    if total != info.get("total_frames") or total != int(ends[-1] if n_eps else 0):
        problems.append(f"{info_path}: total_frames {info.get('total_frames')} but {total} frames in data files")
    return problems


def _read_parquet_schema(path: Path) -> list[str]:
    try:
        return pq.read_schema(path).names
    except Exception as e:
        raise DatasetError(path, f"unreadable parquet file ({str(e).splitlines()[0]})") from None
