"""The ``ifobench`` command line: ``datasets``, ``bench`` and ``leaderboard`` command groups.

Each group lives in its own module with a ``register(subparsers)`` that only declares arguments; the work is
imported when a command runs, so ``--help`` is instant. Bad input ends with one line on stderr and exit code 2.
"""

from __future__ import annotations

import argparse
import signal
import sys
from collections.abc import Sequence

from ifobench import __version__
from ifobench.cli import bench, datasets, leaderboard

GROUPS = (datasets, bench, leaderboard)


class UsageError(Exception):
    """A user-facing error: printed as one line, exit code 2."""


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="ifobench", description="Datasets and a fixed benchmark for imitation learning from observation."
    )
    parser.add_argument("--version", action="version", version=f"ifobench {__version__}")
    parser.add_argument("--debug", action="store_true", help="show the traceback behind an error line")
    groups = parser.add_subparsers(dest="group", required=True, metavar="{" + ",".join(g.NAME for g in GROUPS) + "}")
    for group in GROUPS:
        group.register(groups)
    return parser


def _interrupt(signum: int, frame) -> None:
    raise KeyboardInterrupt


def main(argv: Sequence[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    signal.signal(signal.SIGTERM, _interrupt)  # `kill` cleans up like Ctrl-C
    from ifobench.data.errors import DatasetError
    from ifobench.harness.errors import BudgetExceeded

    try:
        return int(args.func(args) or 0)
    except (DatasetError, UsageError, ValueError, FileNotFoundError, FileExistsError, BudgetExceeded) as e:
        if args.debug:
            raise
        print(f"ifobench: error: {e}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("ifobench: interrupted; nothing half-written was left behind", file=sys.stderr)
        return 130

