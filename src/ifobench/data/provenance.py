"""``meta/ifobench.json``: where a dataset came from and the sha256 of every file in it.

The file holds its own checksum (of its canonical JSON without the ``self_sha256`` field) and must be byte-equal
to that canonical form, so a changed byte anywhere in the dataset, this file included, is detected.
"""

from __future__ import annotations

import hashlib
import json
from pathlib import Path
from typing import Any

from ifobench import __version__
from ifobench.data.errors import DatasetError

PROVENANCE_PATH = "meta/ifobench.json"
FORMAT = "ifobench-provenance/1"


def sha256_file(path: Path, chunk: int = 1 << 20) -> str:
    digest = hashlib.sha256()
    with open(path, "rb") as f:
        while block := f.read(chunk):
            digest.update(block)
    return digest.hexdigest()


def dataset_files(root: Path) -> list[str]:
    """Every file of a dataset, as sorted POSIX paths relative to ``root``, the provenance file excluded."""
    return sorted(
        p.relative_to(root).as_posix() for p in root.rglob("*") if p.is_file() and p.relative_to(root).as_posix() != PROVENANCE_PATH
    )


def _canonical(record: dict[str, Any]) -> str:
    return json.dumps(record, indent=2, sort_keys=True) + "\n"


def _self_sha(record: dict[str, Any]) -> str:
    body = {k: v for k, v in record.items() if k != "self_sha256"}
    return hashlib.sha256(json.dumps(body, sort_keys=True, separators=(",", ":")).encode()).hexdigest()


def write(root: Path, source: dict[str, Any]) -> dict[str, Any]:
    """Hash every file under ``root`` and write the provenance record."""
    record: dict[str, Any] = {
        "format": FORMAT,
        "toolkit": {"name": "ifobench", "version": __version__},
        "source": source,
        "files": {rel: sha256_file(root / rel) for rel in dataset_files(root)},
    }
    record["self_sha256"] = _self_sha(record)
    (root / PROVENANCE_PATH).write_text(_canonical(record))
    return record


def read(root: Path) -> dict[str, Any]:
    """Read and self-check the provenance record of the dataset at ``root``."""
    path = root / PROVENANCE_PATH
    if not path.is_file():
        raise DatasetError(path, "missing provenance file (not written by ifobench)")
    text = path.read_text(errors="replace")
    try:
        record = json.loads(text)
    except json.JSONDecodeError as e:
        raise DatasetError(path, f"not valid JSON ({e.msg} at line {e.lineno})") from None
    if not isinstance(record, dict) or record.get("format") != FORMAT:
        raise DatasetError(path, f"not an {FORMAT} record")
    if record.get("self_sha256") != _self_sha(record) or text != _canonical(record):
        raise DatasetError(path, "provenance record was modified (self checksum mismatch)")
    return record
