"""State-only versions of LeRobot datasets published on the Hugging Face hub.

Only ``meta/**`` and ``data/**`` are downloaded (``huggingface_hub.snapshot_download`` with ``allow_patterns``), and
``videos/**`` only when images are kept; images embedded in the parquet files are skipped by reading only the
columns needed. For lerobot/metaworld_mt50 the 39-d ``observation.environment_state`` (Meta-World's full observation)
becomes our ``observation.state``; its 4-d ``observation.state`` (hand and gripper only) is dropped, as are actions,
rewards and images unless asked for. Kept images, whether the source embeds them in its parquet files or stores
them as videos, become LeRobot video features of the output.
"""

from __future__ import annotations

import io
from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np
import pyarrow.compute as pc
import pyarrow.parquet as pq
from tqdm import tqdm

from ifobench.data.errors import DatasetError
from ifobench.data.verify import check_source, load_info
from ifobench.data.video_feature import read_frames, video_feature
from ifobench.data.writer import DatasetWriter, Episode, state_features

ALLOW_PATTERNS = ["meta/**", "data/**"]
VIDEO_PATTERNS = ["videos/**"]
IMAGE_DTYPES = ("image", "video")


@dataclass(frozen=True)
class HubRecipe:
    """Which dataset to fetch and which of its features to keep."""

    repo_id: str
    revision: str | None = None
    state_key: str = "observation.environment_state"
    keep_actions: bool = False
    keep_rewards: bool = False
    keep_images: bool = False
    endpoint: str | None = None
    cache_dir: str | None = None


def fetch(recipe: HubRecipe) -> Path:
    """A local copy of the dataset's metadata and data files: ``repo_id`` itself when it is a local directory."""
    if Path(recipe.repo_id).is_dir():
        if recipe.revision is not None:
            raise DatasetError(Path(recipe.repo_id), "--revision selects a hub revision; this is a local copy, "
                               "which has none (leave --revision out)")
        return Path(recipe.repo_id)
    from huggingface_hub import constants, snapshot_download
    from huggingface_hub.errors import LocalEntryNotFoundError, RepositoryNotFoundError, RevisionNotFoundError

    try:
        return Path(snapshot_download(
            recipe.repo_id, repo_type="dataset", revision=recipe.revision,
            allow_patterns=ALLOW_PATTERNS + (VIDEO_PATTERNS if recipe.keep_images else []),
            endpoint=recipe.endpoint, cache_dir=recipe.cache_dir,
        ))
    except LocalEntryNotFoundError:
        where = "offline (HF_HUB_OFFLINE=1)" if constants.HF_HUB_OFFLINE else "the hub could not be reached"
        raise DatasetError(recipe.repo_id, f"{where} and hub dataset {recipe.repo_id!r} is not in the local cache; "
                           "give a local copy's folder instead, or go online") from None
    except (RepositoryNotFoundError, RevisionNotFoundError) as e:
        raise DatasetError(recipe.repo_id, f"no such hub dataset or revision ({type(e).__name__})") from None


def _feature(info: dict, info_path: Path, key: str, dims: int | None = None) -> int:
    features = info.get("features", {})
    if key not in features:
        raise DatasetError(info_path, f"source dataset has no feature {key!r} (features: {', '.join(features)})")
    shape = features[key].get("shape", [1])
    if len(shape) != 1 or (dims is not None and shape[0] != dims):
        raise DatasetError(info_path, f"feature {key!r} has shape {shape}, expected a {dims or 'n'}-vector")
    return int(shape[0])


def _image_features(info: dict, info_path: Path) -> dict[str, dict]:
    """The source's image and video features, declared as video features of the output."""
    kept = {}
    for key, feature in info.get("features", {}).items():
        if feature.get("dtype") in IMAGE_DTYPES:
            names = feature.get("names") or []
            size = dict(zip(names if {"height", "width"} <= set(names) else ["height", "width"], feature["shape"]))
            kept[key] = video_feature(size["height"], size["width"])
    if not kept:
        raise DatasetError(info_path, "--keep-images: the source dataset has no image or video feature")
    return kept


def _video_sources(root: Path, info: dict, keys: list[str]) -> dict[tuple[int, str], tuple[Path, float]]:
    """(episode, key) -> (mp4 file, start of the episode in it, seconds) for the source's video features."""
    sources: dict[tuple[int, str], tuple[Path, float]] = {}
    if not keys:
        return sources
    columns = ["episode_index", *(f"videos/{k}/{c}" for k in keys for c in ("chunk_index", "file_index", "from_timestamp"))]
    for file in sorted((root / "meta" / "episodes").rglob("*.parquet")):
        for row in pq.read_table(file, columns=columns).to_pylist():
            for key in keys:
                path = info["video_path"].format(video_key=key, chunk_index=row[f"videos/{key}/chunk_index"],
                                                 file_index=row[f"videos/{key}/file_index"])
                sources[row["episode_index"], key] = (root / path, row[f"videos/{key}/from_timestamp"])
    return sources


def _decode_images(column, file: Path, key: str) -> np.ndarray:
    """The frames of an image feature embedded in a parquet file (PNG or JPEG bytes), as [T, H, W, 3] uint8."""
    from PIL import Image

    frames = []
    for item in column.to_pylist():
        if not item or item.get("bytes") is None:
            raise DatasetError(file, f"feature {key!r}: image bytes not embedded in the parquet file")
        frames.append(np.asarray(Image.open(io.BytesIO(item["bytes"])).convert("RGB")))
    return np.stack(frames)


def convert_hub(recipe: HubRecipe, out: str | Path, progress: bool = True) -> Path:
    """Fetch ``recipe.repo_id`` and write its state-only version to ``out`` (atomically)."""
    root = fetch(recipe)
    info_path = root / "meta" / "info.json"
    if not info_path.is_file():
        raise DatasetError(info_path, "missing: not a LeRobot dataset")
    info = load_info(info_path)
    if info.get("codebase_version") != "v3.0":
        raise DatasetError(info_path, f"codebase_version {info.get('codebase_version')!r}; only LeRobot v3.0 is read")
    check_source(root)
    state_dim = _feature(info, info_path, recipe.state_key)
    columns = {"observation.state": recipe.state_key}
    action_dim = None
    if recipe.keep_actions:
        action_dim = _feature(info, info_path, "action")
        columns["action"] = "action"
    if recipe.keep_rewards:
        _feature(info, info_path, "next.reward", 1)
        columns["next.reward"] = "next.reward"
    has_success = "next.success" in info.get("features", {})
    images = _image_features(info, info_path) if recipe.keep_images else {}
    embedded = [k for k in images if info["features"][k]["dtype"] == "image"]
    videos = _video_sources(root, info, [k for k in images if k not in embedded])
    tasks = pq.read_table(root / "meta" / "tasks.parquet").to_pandas()
    task_names = {int(i): str(t) for t, i in zip(tasks.index, tasks["task_index"])}
    files = sorted((root / "data").rglob("*.parquet"))
    if not files:
        raise DatasetError(root / "data", "no data files")
    read = [*columns.values(), "episode_index", "frame_index", "task_index", *(["next.success"] if has_success else []),
            *embedded]
    fps = int(info["fps"])
    features = {**state_features(state_dim, action_dim, recipe.keep_rewards), **images}
    with DatasetWriter(out, fps=fps, features=features) as writer, tqdm(
        total=info.get("total_episodes"), desc="episodes", unit="ep", disable=not progress
    ) as bar:
        for file in files:
            table = pq.read_table(file, columns=list(dict.fromkeys(read)))
            for episode in pc.unique(table.column("episode_index")).to_pylist():
                rows = table.filter(pc.equal(table.column("episode_index"), episode))
                rows = rows.take(pc.sort_indices(rows.column("frame_index")))
                frames = {ours: np.stack(rows.column(theirs).to_numpy(zero_copy_only=False)).astype(np.float32)
                          for ours, theirs in columns.items()}
                if "next.reward" in frames:
                    frames["next.reward"] = frames["next.reward"].reshape(-1)
                length = rows.num_rows
                frames["next.success"] = (rows.column("next.success").to_numpy(zero_copy_only=False).astype(bool)
                                          if has_success else np.zeros(length, bool))
                task = task_names[int(rows.column("task_index")[0].as_py())]
                kept = {}
                for key in images:
                    if key in embedded:
                        kept[key] = _decode_images(rows.column(key), file, key)
                    elif (episode, key) in videos:
                        kept[key] = read_frames(*videos[episode, key], length, fps)
                    else:
                        raise DatasetError(root / "meta" / "episodes", f"episode {episode} has no {key!r} video entry")
                writer.add_episode(Episode(task=task, frames=frames, videos=kept))
                bar.update()
        source = {"kind": "lerobot-hub", "recipe": asdict(recipe), "source_codebase_version": info["codebase_version"],
                  "source_episodes": info.get("total_episodes"), "state_from": recipe.state_key,
                  "images_from": {k: info["features"][k]["dtype"] for k in images}}
        return writer.finish(source)
