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


def stroke_arg(text: str):
    """An argparse type for --stroke: "triangle", "cam", or a cam's turn share in [0, 0.45)."""
    import argparse

    if text in ("triangle", "cam"):
        return text
    try:
        x = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"--stroke must be 'triangle', 'cam' or a turn share, got {text!r}") from None
    if not 0.0 <= x < 0.45:
        raise argparse.ArgumentTypeError(f"--stroke: a cam's turn share must be in [0, 0.45), got {text!r}")
    return x


STROKE_HELP = ("stroke the spectral-fit model assumes: triangle (default), a cam's turn share of the exposure "
               "of a stroke locked to the exposure (e.g. 0.1; exact, about 2 x slower), or cam (turn share and stroke "
               "phase fitted per frame; about 6 x slower)")


def jsonable(x, *, skip=()):
    """Plain JSON types from numpy values and containers (NaN and inf become null); dict keys in ``skip`` dropped."""
    import numpy as np

    if isinstance(x, dict):
        def key(k):
            return k if isinstance(k, str) else "-".join(str(c) for c in k) if isinstance(k, tuple) else str(k)

        return {key(k): jsonable(v, skip=skip) for k, v in x.items() if k not in skip}
    if isinstance(x, (list, tuple)):
        return [jsonable(v, skip=skip) for v in x]
    if isinstance(x, np.ndarray):
        return jsonable(x.tolist(), skip=skip)
    if isinstance(x, (bool, np.bool_)):
        return bool(x)
    if isinstance(x, (int, np.integer)):
        return int(x)
    if isinstance(x, (float, np.floating)):
        return float(x) if math.isfinite(x) else None
    return x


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
