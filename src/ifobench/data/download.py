"""Dataset cards in ``datasets/*.toml``: downloads that resume, rebuilds from a recipe, checksums, safe extraction.

A card names the dataset and where it comes from: an archive at a URL with its sha256, a hub dataset at a pinned
revision, or a recipe for the scripted converter that rebuilds it here, the last two with the sha256 of every file.
An interrupted archive download is kept next to ``--out`` and resumed with an HTTP Range request. Nothing is
extracted before the archive's checksum matches; no member may be absolute, climb out with ``..``, or be a link or
device. Every file, downloaded or built, is checked against the card's ``[files]`` table (none missing, none
extra), and the result is renamed into place only when all of that passed.
"""

from __future__ import annotations

import shutil
import tarfile
import zipfile
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path, PurePosixPath
from typing import Any

from ifobench.data.atomic import check_output_dir, discard, move_into_place, temporary_sibling
from ifobench.data.errors import DatasetError
from ifobench.data.provenance import PROVENANCE_PATH, sha256_file
from ifobench.data.tomlfile import read_toml

CARDS_DIR = Path(__file__).resolve().parents[3] / "datasets"
# the fields of ``converters.scripted.ScriptedRecipe``, all required so that a card never relies on a default
RECIPE_FIELDS = {"tasks": list, "episodes": int, "seed": int, "action_noise": float, "keep_actions": bool,
                 "keep_rewards": bool, "only_success": bool}
SOURCE_FIELDS = {"url": ("url", "sha256"), "hub": ("repo_id", "revision"), "recipe": tuple(RECIPE_FIELDS)}
KINDS = tuple(SOURCE_FIELDS)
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
    recipe: dict[str, Any] | None = None

    @classmethod
    def load(cls, path: str | Path) -> Card:
        root = read_toml(path)
        root.check_unknown({"name", "description", "license", "size", "source", "files"})
        source = root.table("source")
        kind = source.get("kind", str, choices=KINDS)
        source.check_unknown({"kind", *SOURCE_FIELDS[kind]})
        files = root.get("files", dict, {})
        for name, digest in files.items():
            _check_sha(root, f"files.{name}", digest)
        sha256 = revision = recipe = None
        if kind == "url":
            location = source.get("url", str)
            if not location.endswith(ARCHIVES):
                raise source.error("url", f"expected an archive ({', '.join(ARCHIVES)})")
            sha256 = _check_sha(source, "sha256", source.get("sha256", str))
        elif kind == "hub":
            location, revision = source.get("repo_id", str), source.get("revision", str)
        else:
            recipe = {name: source.get(name, expected) for name, expected in RECIPE_FIELDS.items()}
            if not recipe["tasks"] or not all(isinstance(t, str) for t in recipe["tasks"]):
                raise source.error("tasks", "expected a non-empty list of task names")
            location = f"scripted {','.join(recipe['tasks'])} x{recipe['episodes']} seed {recipe['seed']}"
        if kind != "url" and not files:
            raise root.error("files", f"a {kind} card needs the sha256 of every file")
        size = root.get("size", int)
        return cls(Path(path), root.get("name", str), root.get("description", str), root.get("license", str),
                   size, kind, location, sha256, revision, files, recipe)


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


def card_for_recipe(recipe: dict[str, Any], directory: str | Path = CARDS_DIR) -> Card | None:
    """The recipe card that publishes exactly ``recipe`` (the fields of a ``ScriptedRecipe``), if any."""
    wanted = {**recipe, "tasks": list(recipe["tasks"])}
    return next((c for c in cards(directory).values() if c.kind == "recipe" and c.recipe == wanted), None)


class DownloadInterrupted(DatasetError):
    """The connection dropped: what arrived is kept, and the next run continues it."""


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
        raise DownloadInterrupted(url, f"download interrupted after {size} bytes ({e}); run the command again to resume") from None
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


def check_files(card: Card, root: Path, outcome: str = "nothing was kept") -> None:
    """Every file under ``root`` is in the card's ``[files]`` with its sha256, and every listed file is there;
    ``outcome`` ends the error line (what happened to ``root``)."""
    if not card.files:
        return
    present = {p.relative_to(root).as_posix() for p in root.rglob("*") if p.is_file()}
    for name, digest in sorted(card.files.items(), key=lambda item: (item[0] == PROVENANCE_PATH, item[0])):  # it hashes the rest
        if name not in present:
            raise DatasetError(card.path, f"file {name!r} listed in the card is missing from the dataset")
        got = sha256_file(root / name)
        if got != digest:
            raise DatasetError(card.path, f"file {name!r}: sha256 {got} differs from the card's {digest}; {outcome}")
    if extra := sorted(present - card.files.keys()):
        raise DatasetError(card.path, f"file {extra[0]!r} of the dataset is not listed in the card; {outcome}")


def _into_place(card: Card, out: Path, fill: Callable[[Path], Any]) -> Path:
    """``fill`` a temporary sibling of ``out``, check every file against the card, then rename it into place."""
    check_output_dir(out)
    tmp = temporary_sibling(out)
    try:
        fill(tmp)
        check_files(card, tmp)
    except BaseException:
        discard(tmp)
        raise
    move_into_place(tmp, out)
    return out


def download(card: Card, out: str | Path, progress: bool = True) -> Path:
    """Fetch ``card``'s dataset into ``out``; checksums are verified before anything is extracted or kept."""
    if card.kind == "recipe":
        raise DatasetError(card.path, f"{card.name!r} is built here, not downloaded: run `ifobench datasets build {card.name}`")
    out = Path(out)
    staging = out.parent / f".{out.name}.download"

    def fill(tmp: Path) -> None:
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

    try:
        _into_place(card, out, fill)
    except DownloadInterrupted:
        raise
    except DatasetError:  # refused (a wrong checksum, an unsafe archive): nothing of it is kept to resume from
        shutil.rmtree(staging, ignore_errors=True)
        raise
    shutil.rmtree(staging, ignore_errors=True)
    return out


def build(card: Card, out: str | Path, workers: int = 1, progress: bool = True) -> Path:
    """Rebuild a recipe card's dataset with the scripted converter into ``out``; every file's sha256 must match."""
    from ifobench.converters.scripted import ScriptedRecipe, convert_scripted

    if card.kind != "recipe":
        raise DatasetError(card.path, f"{card.name!r} is downloaded, not built: run `ifobench datasets download {card.name}`")
    try:
        recipe = ScriptedRecipe(**{**card.recipe, "tasks": tuple(card.recipe["tasks"])})
    except ValueError as e:
        raise DatasetError(card.path, f"field 'source': {e}") from None
    return _into_place(card, Path(out), lambda tmp: convert_scripted(recipe, tmp, workers=workers, progress=progress))
