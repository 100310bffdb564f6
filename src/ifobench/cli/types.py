"""Argument types that name the option and the rule when a value breaks it (argparse adds the option's name)."""

from __future__ import annotations

import argparse


def _integer(value: str, least: int) -> int:
    try:
        number = int(value)
    except ValueError:
        raise argparse.ArgumentTypeError(f"must be an integer, got {value!r}") from None
    if number < least:
        raise argparse.ArgumentTypeError(f"must be >= {least}, got {number}")
    return number


def non_negative(value: str) -> int:
    """An integer >= 0 (seeds)."""
    return _integer(value, 0)


def positive(value: str) -> int:
    """An integer >= 1 (counts of episodes, workers, threads)."""
    return _integer(value, 1)
