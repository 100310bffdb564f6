"""TOML configuration files validated on load: every error names the file and the field."""

from __future__ import annotations

import tomllib
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from ifobench.data.errors import DatasetError

_REQUIRED = object()


def read_toml(path: str | Path) -> Table:
    """Parse ``path``; a missing file or a syntax error is a :class:`DatasetError` naming it."""
    path = Path(path)
    if not path.is_file():
        raise DatasetError(path, "config file not found")
    try:
        return Table(path, "", tomllib.loads(path.read_text()))
    except (tomllib.TOMLDecodeError, UnicodeDecodeError) as e:
        raise DatasetError(path, f"not valid TOML ({e})") from None


@dataclass
class Table:
    """One TOML table; ``prefix`` is its dotted name, used in error messages."""

    path: Path
    prefix: str
    data: dict[str, Any]

    def field(self, key: str) -> str:
        return f"{self.prefix}{key}"

    def error(self, key: str, problem: str) -> DatasetError:
        return DatasetError(self.path, f"field '{self.field(key)}': {problem}")

    def get(self, key: str, kind: type | tuple[type, ...], default: Any = _REQUIRED, choices: tuple | None = None) -> Any:
        """The value of ``key``, checked against ``kind`` (and ``choices``); ``default`` when absent."""
        if key not in self.data:
            if default is _REQUIRED:
                raise self.error(key, "missing")
            return default
        value = self.data[key]
        kinds = kind if isinstance(kind, tuple) else (kind,)
        if float in kinds and isinstance(value, int) and not isinstance(value, bool):
            value = float(value)
        if not isinstance(value, kinds) or (isinstance(value, bool) and bool not in kinds):
            names = " or ".join(k.__name__ for k in kinds)
            raise self.error(key, f"expected {names}, got {type(value).__name__} {value!r}")
        if choices is not None and value not in choices:
            raise self.error(key, f"{value!r} is not one of {', '.join(map(repr, choices))}")
        return value

    def positive(self, key: str, default: Any = _REQUIRED, kind: type = float) -> Any:
        """A number > 0 (``kind`` int or float)."""
        value = self.get(key, kind, default)
        if value is not None and value <= 0:
            raise self.error(key, f"must be positive, got {value}")
        return value

    def table(self, key: str, default: Any = _REQUIRED) -> Table:
        return Table(self.path, f"{self.prefix}{key}.", self.get(key, dict, default))

    def tables(self, key: str) -> list[Table]:
        """An array of tables (``[[key]]``), each named ``key[i]`` in errors; at least one."""
        items = self.get(key, list)
        if not items or not all(isinstance(item, dict) for item in items):
            raise self.error(key, "expected a non-empty array of tables ([[" + key + "]])")
        return [Table(self.path, f"{self.prefix}{key}[{i}].", item) for i, item in enumerate(items)]

    def numbers(self, key: str, shape: tuple[int, ...], default: Any = _REQUIRED) -> Any:
        """A nested list of numbers of the given shape, as a float64 array."""
        import numpy as np

        value = self.get(key, list, default)
        if value is default and default is not _REQUIRED:
            return value
        try:
            array = np.array(value, dtype=np.float64)
        except (TypeError, ValueError):
            raise self.error(key, "expected numbers") from None
        if array.shape != shape:
            raise self.error(key, f"expected shape {list(shape)}, got {list(array.shape)}")
        return array

    def check_unknown(self, known: set[str]) -> None:
        """Unknown keys are typos: refuse them."""
        for key in self.data:
            if key not in known:
                raise self.error(key, f"unknown field (expected one of {', '.join(sorted(known))})")
