"""One error type for bad input: its message is the one line the command line prints."""

from __future__ import annotations

from pathlib import Path


class DatasetError(Exception):
    """Bad input: names the file and the problem in one line."""

    def __init__(self, path: str | Path, problem: str):
        self.path = str(path)
        self.problem = problem
        super().__init__(f"{self.path}: {problem}")
