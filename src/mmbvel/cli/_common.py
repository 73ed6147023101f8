"""Helpers shared by the subcommands: argument checks and an optional progress bar."""

from __future__ import annotations

import math
import sys


def _number(name: str, *, positive: bool):
    import argparse

    def parse(text: str) -> float:
        try:
            x = float(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"{name} must be a number, got {text!r}") from None
        if not math.isfinite(x) or (positive and not x > 0):
            need = "a positive number" if positive else "finite"
            raise argparse.ArgumentTypeError(f"{name} must be {need}, got {text!r}")
        return x

    return parse


def positive_float(name: str):
    """An argparse type for a positive finite float, with a message naming the option."""
    return _number(name, positive=True)


def finite_float(name: str):
    """An argparse type for any finite float, with a message naming the option."""
    return _number(name, positive=False)


def progress(iterable, *, desc: str = "", total=None, enabled=None):
    """Wrap in a tqdm bar on stderr when it is a terminal and tqdm is installed."""
    if enabled is None:
        enabled = sys.stderr.isatty()
    if not enabled:
        return iterable
    try:
        from tqdm import tqdm
    except ImportError:
        return iterable
    return tqdm(iterable, desc=desc, total=total, file=sys.stderr, leave=False)
