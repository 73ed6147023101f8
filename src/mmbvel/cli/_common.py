"""Helpers shared by the subcommands: argument checks and an optional progress bar."""

from __future__ import annotations

import math
import sys


def positive_float(name: str):
    """An argparse type for a positive finite float, with a message naming the option."""
    import argparse

    def parse(text: str) -> float:
        try:
            x = float(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"{name} must be a number, got {text!r}") from None
        if not (x > 0 and math.isfinite(x)):
            raise argparse.ArgumentTypeError(f"{name} must be a positive number, got {text!r}")
        return x

    return parse


def finite_float(name: str):
    """An argparse type for any finite float."""
    import argparse

    def parse(text: str) -> float:
        try:
            x = float(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"{name} must be a number, got {text!r}") from None
        if not math.isfinite(x):
            raise argparse.ArgumentTypeError(f"{name} must be finite, got {text!r}")
        return x

    return parse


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
