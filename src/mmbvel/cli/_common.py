"""Helpers shared by the subcommands: argument checks, an optional progress bar, a recording folder as INPUT."""

from __future__ import annotations

import math
import sys
from pathlib import Path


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


def positive_int(name: str):
    """An argparse type for a positive int, with a message naming the option."""
    import argparse

    def parse(text: str) -> int:
        try:
            n = int(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"{name} must be a whole number, got {text!r}") from None
        if n < 1:
            raise argparse.ArgumentTypeError(f"{name} must be at least 1, got {text!r}")
        return n

    return parse


def stroke_arg(text: str):
    """An argparse type for --stroke: "triangle", "cam", "cam:SHARE", or a locked cam's turn share in [0, 0.45).

    Returns the Estimator's keyword arguments ``{"stroke": ..., "turn_share": ...}``.
    """
    import argparse

    if text in ("triangle", "cam"):
        return {"stroke": text, "turn_share": None}
    cam = text.startswith("cam:")
    try:
        x = float(text[4:] if cam else text)
    except ValueError:
        raise argparse.ArgumentTypeError(
            f"--stroke must be 'triangle', 'cam', 'cam:SHARE' or a turn share, got {text!r}") from None
    if not 0.0 <= x < 0.45:
        raise argparse.ArgumentTypeError(f"--stroke: a cam's turn share must be in [0, 0.45), got {text!r}")
    return {"stroke": "cam", "turn_share": x} if cam else {"stroke": x, "turn_share": None}


def stroke_name(kw) -> str:
    """The --stroke value back from :func:`stroke_arg`'s keyword arguments."""
    if kw["stroke"] == "cam" and kw["turn_share"] is not None:
        return f"cam:{kw['turn_share']:g}"
    return "triangle" if kw["stroke"] is None else str(kw["stroke"])


#: ``--ground``'s choices: :data:`mmbvel.sim.GROUNDS` (a test keeps them one), named here so that the command line
#: does not import the simulator at start-up
GROUND_CHOICES = ("tiled", "varied")

STROKE_HELP = ("stroke the spectral-fit model assumes: triangle (default); cam (a cam's rounded turns and a stroke "
               "not locked to the exposure: the turn share and the phase fitted per frame, about 11 x slower on a "
               "frame seen alone); cam:SHARE (the same with the cam's turn share known, e.g. cam:0.12: more precise, "
               "about 7 x slower on a frame seen alone; a stream learns how its phase drifts and then fits most "
               "frames at the phase it predicts, without the search); "
               "or a turn share alone (e.g. 0.1: a cam whose stroke is locked to the exposure, about 3 x slower)")


def rounded_turn_warning(check, verb: str) -> str:
    """The warning for a stream whose stroke check says rounded turns (``Estimator.turn_check``); ``verb`` names the command to re-run."""
    return (f"the frames look like a stroke with rounded turns (a cam; mean turn score {check.mean_z:.2f} over "
            f"{check.checks} checks, where an ideal stroke gives -0.3 to +0.9): the default model reads u about "
            f"1-3 % fast on such a sensor; measure its turn share with `mmbvel calibrate-stroke` and {verb} with "
            "--stroke cam:SHARE (for a cam locked to the exposure: calibrate-stroke --locked, --stroke SHARE)")


def learnt_share_line(learnt) -> str:
    """The summary's line on the turn share a stream learnt (``Estimator.learnt_share``)."""
    if learnt.turn_share is None:
        return f"stroke learnt from the frames: too few scored frames yet ({learnt.frames})"
    if not learnt.in_use:
        use = "not in use: the triangle stands (the share is not clear of 0, or its sigma is still too wide)"
    elif learnt.unlocked:
        use = ("in use: the stroke is not locked to the exposure, and the frames are fitted as such a cam with it, "
               "at the phase its drift predicts")
    else:
        use = "in use: the frames are fitted as a cam locked to the exposure with it"
    return (f"stroke learnt from the frames: turn share {learnt.turn_share:.3f} +- {learnt.sigma:.3f} over "
            f"{learnt.frames} scored frames ({use})")


def phase_drift_line(drift) -> str:
    """The summary's line on an unlocked cam's phase drift a stream learnt (``Estimator.phase_drift``)."""
    if not drift.learnt:
        return (f"stroke phase: its drift not learnt ({len(drift.picks)} phase picks; every frame searched its "
                "phase)")
    return (f"stroke phase: drifts {drift.delta:.4f} periods a frame against the exposure (learnt from the frames; "
            f"the frames are fitted at the phase it predicts, +- {drift.sigma(drift.k_ref):.3f})")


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


def recording_input(args) -> str | None:
    """A recording folder as INPUT (:func:`mmbvel.recordings.recording_at`) for ``track`` and ``calibrate``.

    ``args.input`` becomes the folder's input, and its gyro.csv and
    sensor.toml ``args.gyro`` and ``args.config`` where those are not given
    (nor ``--imu-topic``, for the gyro). Returns the note saying so, or None
    when INPUT is not such a folder (a folder of frames, a bag, a video).

    Raises
    ------
    UsageError
        The folder holds more than one input.
    """
    from ..io import IMAGE_EXTENSIONS, is_rosbag
    from ..recordings import recording_at
    from .main import UsageError

    folder = Path(args.input)
    if not folder.is_dir() or is_rosbag(folder) or any(
            p.suffix.lower() in IMAGE_EXTENSIONS for p in folder.iterdir() if p.is_file()):
        return None
    found = recording_at(folder, measure=False)  # (its size is a batch's scheduling guess: not needed here)
    if found is None:
        return None
    if found.input is None:
        raise UsageError(found.error)
    args.input = str(found.input)
    took = []
    if found.gyro is not None and not args.gyro and not getattr(args, "imu_topic", None):
        args.gyro = str(found.gyro)
        took.append(f"{found.gyro.name} as --gyro")
    if found.sensor is not None and not args.config:
        args.config = str(found.sensor)
        took.append(f"{found.sensor.name} as --config")
    return (f"{folder} is a recording: taking its {found.input.name}{'/' if found.input.is_dir() else ''}"
            + (" with " + " and ".join(took) if took else ""))
