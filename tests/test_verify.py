"""``datasets verify`` finds damaged datasets: one line per problem, naming the file, and a non-zero exit."""

from __future__ import annotations

import shutil
from pathlib import Path

import pytest

from ifobench.cli import main
from ifobench.data import DatasetError, load_demos
from ifobench.data.verify import verify


def _copy(src: Path, dst: Path) -> Path:
    shutil.copytree(src, dst)
    return dst


def test_sound_dataset_verifies(state_only_dataset, capsys):
    assert main(["datasets", "verify", str(state_only_dataset)]) == 0
    assert "OK" in capsys.readouterr().out


def test_every_flipped_byte_is_detected(state_only_dataset, tmp_path):
    files = sorted(p.relative_to(state_only_dataset) for p in state_only_dataset.rglob("*") if p.is_file())
    assert len(files) >= 6
    for rel in files:
        root = _copy(state_only_dataset, tmp_path / rel.as_posix().replace("/", "_"))
        path = root / rel
        data = bytearray(path.read_bytes())
        data[len(data) // 2] ^= 0x01
        path.write_bytes(bytes(data))
        problems = verify(root)
        assert problems, f"flipped byte in {rel} went unnoticed"
        assert any(str(path) in line or str(root) in line for line in problems)


def test_truncated_parquet_is_reported(state_only_dataset, tmp_path, capsys):
    root = _copy(state_only_dataset, tmp_path / "ds")
    data_file = next((root / "data").rglob("*.parquet"))
    data_file.write_bytes(data_file.read_bytes()[:1000])
    assert main(["datasets", "verify", str(root)]) == 1
    err = capsys.readouterr().err.splitlines()
    assert any(str(data_file) in line and "unreadable parquet" in line for line in err)
    with pytest.raises(DatasetError, match="unreadable parquet"):
        load_demos(root)


def test_missing_and_extra_files_are_reported(state_only_dataset, tmp_path):
    root = _copy(state_only_dataset, tmp_path / "ds")
    (root / "meta" / "stats.json").unlink()
    (root / "data" / "stray.txt").write_text("?")
    problems = verify(root)
    assert any("stats.json: listed in provenance but missing" in p for p in problems)
    assert any("stray.txt: not listed in provenance" in p for p in problems)


def test_info_prints_summary(scripted_dataset, capsys):
    assert main(["datasets", "info", str(scripted_dataset)]) == 0
    out = capsys.readouterr().out
    assert "episodes  4" in out and "reach-v3, push-v3" in out and "action float32[4]" in out
