"""Download: dataset cards, resume after a dropped connection, checksums, safe extraction; server on 127.0.0.1."""

from __future__ import annotations

import hashlib
import io
import tarfile
from pathlib import Path

import numpy as np
import pytest

from _checks import assert_refused, assert_sound
from _servers import file_handler, serve
from ifobench.cli import main
from ifobench.data.download import CARDS_DIR, cards
from ifobench.data.provenance import sha256_file
from ifobench.data.writer import DatasetWriter, Episode, state_features


@pytest.fixture(scope="module")
def archive(tmp_path_factory) -> tuple[bytes, dict[str, str]]:
    """A small ifobench dataset as a .tar.gz, and the sha256 of each of its files."""
    root = tmp_path_factory.mktemp("published") / "tiny"
    with DatasetWriter(root, fps=10, features=state_features(5)) as writer:
        for e in range(2):
            writer.add_episode(Episode("reach", {"observation.state": np.full((8, 5), e, np.float32),
                                                 "next.success": np.arange(8) == 7}))
        writer.finish({"kind": "test"})
    buffer = io.BytesIO()
    with tarfile.open(fileobj=buffer, mode="w:gz") as tar:
        for path in sorted(root.rglob("*")):
            tar.add(path, arcname=path.relative_to(root).as_posix(), recursive=False)
    files = {p.relative_to(root).as_posix(): sha256_file(p) for p in root.rglob("*") if p.is_file()}
    return buffer.getvalue(), files


def write_card(folder: Path, url: str, data: bytes, files: dict[str, str] | None = None, sha256: str | None = None) -> Path:
    folder.mkdir(exist_ok=True)
    lines = ['name = "tiny"', 'description = "two reach episodes"', 'license = "CC-BY-4.0"', f"size = {len(data)}",
             "[source]", 'kind = "url"', f'url = "{url}"', f'sha256 = "{sha256 or hashlib.sha256(data).hexdigest()}"']
    if files:
        lines += ["[files]", *[f'"{k}" = "{v}"' for k, v in files.items()]]
    (folder / "tiny.toml").write_text("\n".join(lines) + "\n")
    return folder


def tar_with(member: tarfile.TarInfo, content: bytes = b"x") -> bytes:
    buffer = io.BytesIO()
    with tarfile.open(fileobj=buffer, mode="w:gz") as tar:
        member.size = len(content) if member.isfile() else 0
        tar.addfile(member, io.BytesIO(content) if member.isfile() else None)
    return buffer.getvalue()


@pytest.mark.skipif(not CARDS_DIR.is_dir(), reason="no datasets/ cards in this checkout")
def test_shipped_cards_are_valid():
    for card in cards(CARDS_DIR).values():
        assert card.size > 0 and card.license


def test_download_resumes_after_dropped_connection(archive, tmp_path, capsys):
    data, files = archive
    ranges: list[str] = []
    with serve(file_handler(data, drop_first_at=len(data) // 2, ranges=ranges)) as base:
        folder = write_card(tmp_path / "cards", f"{base}/tiny.tar.gz", data, files)
        assert main(["datasets", "list", "--cards", str(folder)]) == 0
        assert "tiny" in capsys.readouterr().out
        out = tmp_path / "tiny"
        argv = ["datasets", "download", "tiny", "--out", str(out), "--cards", str(folder)]
        assert main(argv) == 2 and not out.exists()
        err = capsys.readouterr().err.strip().splitlines()[-1]
        assert f"{base}/tiny.tar.gz" in err and "interrupted" in err and "run the command again to resume" in err
        assert (tmp_path / ".tiny.download").is_dir()  # kept to resume from
        assert main(argv) == 0
    assert ranges == [f"bytes={len(data) // 2}-"]
    assert not (tmp_path / ".tiny.download").exists()
    assert_sound(out)


def test_checksum_mismatch_is_refused(archive, tmp_path, capsys):
    data, _ = archive
    with serve(file_handler(data, None, [])) as base:
        folder = write_card(tmp_path / "cards", f"{base}/tiny.tar.gz", data, sha256="0" * 64)
        out = tmp_path / "tiny"
        assert_refused(["datasets", "download", "tiny", "--out", str(out), "--cards", str(folder)],
                       out, capsys, "sha256 mismatch", "0" * 64)


@pytest.mark.parametrize("member, problem", [
    (tarfile.TarInfo("../escape.txt"), "'..'"),
    (tarfile.TarInfo("/etc/evil.txt"), "absolute path"),
    (lambda: (m := tarfile.TarInfo("meta/link"), setattr(m, "type", tarfile.SYMTYPE), setattr(m, "linkname", "/etc/passwd"), m)[-1], "is a link"),
])
def test_unsafe_archives_are_refused(member, problem, tmp_path, capsys):
    data = tar_with(member() if callable(member) else member)
    with serve(file_handler(data, None, [])) as base:
        folder = write_card(tmp_path / "cards", f"{base}/evil.tar.gz", data)
        out = tmp_path / "tiny"
        assert_refused(["datasets", "download", "tiny", "--out", str(out), "--cards", str(folder)],
                       out, capsys, "evil.tar.gz", problem, "refusing to extract")
    assert not (tmp_path / "escape.txt").exists()


def test_bad_card_names_file_and_field(tmp_path, capsys):
    folder = tmp_path / "cards"
    folder.mkdir()
    (folder / "x.toml").write_text('name = "x"\ndescription = "d"\nlicense = "MIT"\nsize = 1\n[source]\nkind = "ftp"\n')
    assert main(["datasets", "list", "--cards", str(folder)]) == 2
    assert "x.toml: field 'source.kind': 'ftp' is not one of 'url', 'hub'" in capsys.readouterr().err
