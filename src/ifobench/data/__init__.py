"""The data layer: write, describe, verify and load state-only LeRobot v3.0 datasets.

Names are imported on first use, so that light commands (``--help``, ``leaderboard build``) do not load torch.
"""

from __future__ import annotations

import importlib

_EXPORTS = {
    "DatasetError": "ifobench.data.errors",
    "DatasetWriter": "ifobench.data.writer",
    "Episode": "ifobench.data.writer",
    "state_features": "ifobench.data.writer",
    "Demos": "ifobench.data.loader",
    "load_demos": "ifobench.data.loader",
}
__all__ = sorted(_EXPORTS)


def __getattr__(name: str):
    if name in _EXPORTS:
        return getattr(importlib.import_module(_EXPORTS[name]), name)
    raise AttributeError(f"module 'ifobench.data' has no attribute {name!r}")
