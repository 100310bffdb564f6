"""Checkpoints without pickle: tensors in safetensors, everything else (config, counters, scalars) in JSON."""

from __future__ import annotations

import json
import shutil
from collections.abc import Callable
from pathlib import Path
from typing import Any

import torch
from safetensors.torch import load_file, save_file

from ifobench.data.atomic import give_default_modes

TENSORS = "tensors.safetensors"
META = "meta.json"


def save_checkpoint(directory: str | Path, tensors: dict[str, torch.Tensor], meta: dict[str, Any]) -> None:
    """Write ``tensors.safetensors`` and ``meta.json`` into ``directory`` (created if missing)."""
    directory = Path(directory)
    directory.mkdir(parents=True, exist_ok=True)
    save_file({k: v.detach().contiguous() for k, v in tensors.items()}, str(directory / TENSORS))
    (directory / META).write_text(json.dumps(meta, indent=2, sort_keys=True))
    give_default_modes(directory)


def load_checkpoint(directory: str | Path) -> tuple[dict[str, torch.Tensor], dict[str, Any]]:
    directory = Path(directory)
    return load_file(str(directory / TENSORS)), json.loads((directory / META).read_text())


def optimizer_state(name: str, optimizer: torch.optim.Optimizer) -> tuple[dict[str, torch.Tensor], list[Any]]:
    """An optimiser's per-parameter tensors (flattened under ``name``) and its JSON-able param groups."""
    state = optimizer.state_dict()
    tensors = {
        f"{name}.{index}.{key}": torch.as_tensor(value)
        for index, slot in state["state"].items()
        for key, value in slot.items()
    }
    return tensors, state["param_groups"]


def load_optimizer_state(
    name: str, optimizer: torch.optim.Optimizer, tensors: dict[str, torch.Tensor], groups: list[Any]
) -> None:
    slots: dict[int, dict[str, torch.Tensor]] = {}
    prefix = f"{name}."
    for key, value in tensors.items():
        if key.startswith(prefix):
            index, field = key[len(prefix) :].split(".", 1)
            slots.setdefault(int(index), {})[field] = value
    optimizer.load_state_dict({"state": slots, "param_groups": groups})


class CheckpointDir:
    """The latest resumable state of a training run, in one directory that is replaced atomically.

    ``save(write)`` lets ``write`` fill a fresh sibling ``<name>.tmp``, adds ``extra`` (e.g. the harness's own
    counters, so that both always describe the same step) and swaps it in; a process killed at any moment leaves
    either the previous state or the new one, never a mix.
    """

    def __init__(self, path: str | Path, extra: Callable[[Path], None] | None = None):
        self.path = Path(path)
        self.extra = extra
        self._tmp = self.path.with_name(self.path.name + ".tmp")
        self._old = self.path.with_name(self.path.name + ".old")

    def latest(self) -> Path | None:
        """The directory of the last completed save, or None."""
        if not self.path.exists() and self._old.exists():
            self._old.rename(self.path)
        return self.path if self.path.exists() else None

    def save(self, write: Callable[[Path], None]) -> None:
        shutil.rmtree(self._tmp, ignore_errors=True)
        self._tmp.mkdir(parents=True)
        write(self._tmp)
        if self.extra is not None:
            self.extra(self._tmp)
        if self.path.exists():
            shutil.rmtree(self._old, ignore_errors=True)
            self.path.rename(self._old)
        self._tmp.rename(self.path)
        shutil.rmtree(self._old, ignore_errors=True)
