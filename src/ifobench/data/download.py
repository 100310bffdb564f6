"""Published datasets: cards in ``datasets/*.toml``, downloads that resume, checksums, safe archive extraction.

A card names the dataset and where it lives: an archive at a URL with its sha256, or a hub dataset at a pinned
revision with the sha256 of every file. An interrupted archive download is kept next to ``--out`` and resumed
with an HTTP Range request. Nothing is extracted before the archive's checksum matches; no member may be
absolute, climb out with ``..``, or be a link or device; extracted files are checked against the card's
``[files]`` table, and the result is renamed into place only when all of that passed.
"""

from __future__ import annotations

import shutil
import tarfile
import zipfile
from dataclasses import dataclass, field
from pathlib import Path, PurePosixPath

from ifobench.data.atomic import check_output_dir, discard, move_into_place, temporary_sibling
from ifobench.data.errors import DatasetError
from ifobench.data.provenance import sha256_file
from ifobench.data.tomlfile import read_toml

CARDS_DIR = Path(__file__).resolve().parents[3] / "datasets"
KINDS = ("url", "hub")
ARCHIVES = (".tar.gz", ".tgz", ".tar", ".zip")
CHUNK = 1 << 16


@dataclass(frozen=True)
class Card:
    """One ``datasets/*.toml`` card."""

    path: Path
    name: str
    description: str
    license: str
    size: int
    kind: str
    location: str
    sha256: str | None = None
    revision: str | None = None
    files: dict[str, str] = field(default_factory=dict)

    @classmethod
    def load(cls, path: str | Path) -> Card:
        root = read_toml(path)
        root.check_unknown({"name", "description", "license", "size", "source", "files"})
        source = root.table("source")
        source.check_unknown({"kind", "url", "sha256", "repo_id", "revision"})
        kind = source.get("kind", str, choices=KINDS)
        files = root.get("files", dict, {})
        for name, digest in files.items():
            _check_sha(root, f"files.{name}", digest)
        if kind == "url":
            location = source.get("url", str)
            if not location.endswith(ARCHIVES):
                raise source.error("url", f"expected an archive ({', '.join(ARCHIVES)})")
            sha256 = _check_sha(source, "sha256", source.get("sha256", str))
            revision = None
        else:
            location, sha256, revision = source.get("repo_id", str), None, source.get("revision", str)
            if not files:
                raise root.error("files", "a hub card needs the sha256 of every file")
        size = root.get("size", int)
        return cls(Path(path), root.get("name", str), root.get("description", str), root.get("license", str),
                   size, kind, location, sha256, revision, files)


def _check_sha(table, key: str, digest: object) -> str:
    if not (isinstance(digest, str) and len(digest) == 64 and all(c in "0123456789abcdef" for c in digest)):
        raise table.error(key, "expected a sha256 as 64 lowercase hex digits")
    return digest


def cards(directory: str | Path = CARDS_DIR) -> dict[str, Card]:
    """Every card in ``directory``, by name."""
    directory = Path(directory)
    if not directory.is_dir():
        raise DatasetError(directory, "no dataset card directory")
    found: dict[str, Card] = {}
    for path in sorted(directory.glob("*.toml")):
        card = Card.load(path)
        if card.name in found:
            raise DatasetError(path, f"name {card.name!r} is also used by {found[card.name].path}")
        found[card.name] = card
    return found


def fetch_resumable(url: str, partial: Path, progress: bool = True) -> Path:
    """Download ``url`` into ``partial``, continuing from its current size with an HTTP Range request."""
    import urllib.error
    import urllib.request
    from http.client import HTTPException

    from tqdm import tqdm

    partial.parent.mkdir(parents=True, exist_ok=True)
    have = partial.stat().st_size if partial.exists() else 0
    request = urllib.request.Request(url, headers={"Range": f"bytes={have}-"} if have else {})
    try:
        with urllib.request.urlopen(request, timeout=30) as response:
            resumed = response.status == 206
            total = int(response.headers.get("Content-Length", 0)) + (have if resumed else 0)
            with open(partial, "ab" if resumed else "wb") as f, tqdm(
                total=total or None, initial=have if resumed else 0, unit="B", unit_scale=True,
                desc=partial.name, disable=not progress, leave=False,
            ) as bar:
                while block := response.read(CHUNK):
                    f.write(block)
                    bar.update(len(block))
            if total and partial.stat().st_size < total:
                raise HTTPException(f"connection closed at {partial.stat().st_size} of {total} bytes")
    except urllib.error.HTTPError as e:
        if e.code == 416 and have:  # the range starts at the end: the previous run had the whole file
            return partial
        raise DatasetError(url, f"HTTP {e.code} {e.reason}") from None
    except (urllib.error.URLError, HTTPException, OSError) as e:
        size = partial.stat().st_size if partial.exists() else 0
        raise DatasetError(url, f"download interrupted after {size} bytes ({e}); run the command again to resume") from None
    return partial


def _members(archive: Path) -> list[tuple[str, str]]:
    """(name, kind) of every member, kind being 'file', 'dir' or what makes it unsafe."""
    if archive.name.endswith(".zip"):
        with zipfile.ZipFile(archive) as z:
            return [(i.filename, "link" if (i.external_attr >> 16) & 0o170000 == 0o120000 else
                     "dir" if i.is_dir() else "file") for i in z.infolist()]
    with tarfile.open(archive) as t:
        return [(m.name, "file" if m.isfile() else "dir" if m.isdir() else "link" if m.issym() or m.islnk() else
                 "special") for m in t.getmembers()]


def safe_extract(archive: Path, target: Path) -> None:
    """Extract ``archive`` into ``target`` after checking every member stays inside it and is a plain file."""
    try:
        members = _members(archive)
    except (tarfile.TarError, zipfile.BadZipFile, OSError) as e:
        raise DatasetError(archive, f"not a readable archive ({e})") from None
    for name, kind in members:
        path = PurePosixPath(name)
        if path.is_absolute() or name.startswith(("/", "\\")) or ":" in path.parts[0]:
            raise DatasetError(archive, f"member {name!r} has an absolute path; refusing to extract")
        if ".." in path.parts:
            raise DatasetError(archive, f"member {name!r} climbs out of the target with '..'; refusing to extract")
        if kind == "link":
            raise DatasetError(archive, f"member {name!r} is a link; refusing to extract links")
        if kind == "special":
            raise DatasetError(archive, f"member {name!r} is a device, fifo or other special file; refusing to extract")
    if archive.name.endswith(".zip"):
        with zipfile.ZipFile(archive) as z:
            z.extractall(target)
    else:
        with tarfile.open(archive) as t:
            t.extractall(target, filter="data")


def _check_files(card: Card, root: Path) -> None:
    for name, digest in card.files.items():
        path = root / name
        if not path.is_file():
            raise DatasetError(card.path, f"file {name!r} listed in the card is missing from the download")
        if sha256_file(path) != digest:
            raise DatasetError(path, f"sha256 mismatch with card {card.path.name} (expected {digest})")


def download(card: Card, out: str | Path, progress: bool = True) -> Path:
    """Fetch ``card``'s dataset into ``out``; checksums are verified before anything is extracted or kept."""
    out = Path(out)
    check_output_dir(out)
    staging = out.parent / f".{out.name}.download"
    tmp = temporary_sibling(out)
    try:
        if card.kind == "url":
            archive = fetch_resumable(card.location, staging / card.location.rsplit("/", 1)[-1], progress)
            digest = sha256_file(archive)
            if digest != card.sha256:
                archive.unlink()
                raise DatasetError(card.location, f"sha256 mismatch (expected {card.sha256}, got {digest}); "
                                                  "the download was deleted")
            safe_extract(archive, tmp)
        else:
            from huggingface_hub import snapshot_download

            snapshot_download(card.location, repo_type="dataset", revision=card.revision, local_dir=tmp,
                              allow_patterns=list(card.files))
            shutil.rmtree(tmp / ".cache", ignore_errors=True)
        _check_files(card, tmp)
    except BaseException:
        discard(tmp)
        raise
    move_into_place(tmp, out)
    shutil.rmtree(staging, ignore_errors=True)
    return out
