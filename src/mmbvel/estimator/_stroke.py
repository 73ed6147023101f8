"""The stroke model ``spectral-fit`` assumes, as a value: the ideal triangle, a locked cam, an unlocked cam.

The image model's stroke goes up and back at constant speed and turns at
once (:class:`Triangle`, the default). A cam rounds its turns over a share
of the period (paper Fig. 11): locked to the exposure, every frame starts at
the bottom of the stroke (:class:`LockedCam`); not locked, the stroke's
phase against the exposure changes from frame to frame and is fitted
(:class:`UnlockedCam`, with its turn share when known).

:func:`as_stroke` reads the older keyword forms of :class:`~mmbvel.Estimator`
(``stroke="triangle" | "cam" | share``, ``turn_share=...``).

Examples
--------
>>> from mmbvel.estimator import LockedCam, UnlockedCam, as_stroke
>>> as_stroke(0.12) == LockedCam(0.12)
True
>>> as_stroke("cam", turn_share=0.1)
UnlockedCam(turn_share=0.1)
>>> UnlockedCam(0.1).keyword, LockedCam(0.12).keyword
('cam', 0.12)
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import ClassVar, Literal

from . import _model as M

__all__ = ["Triangle", "LockedCam", "UnlockedCam", "Stroke", "StrokeName", "TRIANGLE", "as_stroke"]

#: the older string spellings of a stroke
StrokeName = Literal["triangle", "cam"]


def turn_fraction(x, name: str, kinds: str) -> float:
    """A cam's turn share of the exposure as a float in [0, 0.45), or a ValueError naming the argument."""
    try:
        w = float(x)
    except (TypeError, ValueError):
        raise ValueError(f"{name} must be {kinds} in [0, 0.45), not {x!r}") from None
    if not 0.0 <= w < 0.45:
        raise ValueError(f"{name} (a cam's turn fraction) must be in [0, 0.45), got {x!r}")
    return w


@dataclass(frozen=True)
class Triangle:
    """The image model's ideal stroke: up and back at constant speed, turning at once (the model's closed form)."""

    #: the stroke's phase is fitted per frame
    unlocked: ClassVar[bool] = False

    @property
    def keyword(self) -> Literal["triangle"]:
        """The older ``stroke=`` spelling of this stroke."""
        return "triangle"

    @property
    def turn_share(self) -> None:
        """None: the triangle has no turns to share the period."""
        return None

    def pieces(self, n_turn: int):
        """The stroke's pieces for the model: None, the ideal V's closed form."""
        return None


@dataclass(frozen=True)
class LockedCam:
    """A cam locked to the exposure (every frame starts at the bottom of the stroke), whose turns last ``turn_share``.

    Parameters
    ----------
    turn_share : float
        Share of the period each turn lasts, in [0, 0.45) (0 is the
        triangle's path, through the general model).
    """

    turn_share: float
    unlocked: ClassVar[bool] = False

    def __post_init__(self):
        object.__setattr__(self, "turn_share", turn_fraction(self.turn_share, "turn_share", "a number"))

    @property
    def keyword(self) -> float:
        """The older ``stroke=`` spelling of this stroke: the share."""
        return self.turn_share

    def pieces(self, n_turn: int):
        """The stroke's pieces for the model (:func:`~mmbvel.estimator._model.stroke_pieces`, phase 0)."""
        return M.stroke_pieces(0.0, self.turn_share, n_turn=n_turn)


@dataclass(frozen=True)
class UnlockedCam:
    """A cam whose stroke is not locked to the exposure: its phase is fitted per frame, and its turn share unless given.

    Parameters
    ----------
    turn_share : float, optional
        The cam's turn share of the period, when known (it is the cam's,
        the same in every frame: see
        :func:`~mmbvel.estimator.calibrate_turn_share`). One frame tells it
        poorly.
    """

    turn_share: float | None = None
    unlocked: ClassVar[bool] = True

    def __post_init__(self):
        if self.turn_share is not None:
            object.__setattr__(self, "turn_share", turn_fraction(self.turn_share, "turn_share", "a number"))

    @property
    def keyword(self) -> Literal["cam"]:
        """The older ``stroke=`` spelling of this stroke (the share goes to ``turn_share=``)."""
        return "cam"


Stroke = Triangle | LockedCam | UnlockedCam
TRIANGLE = Triangle()


def as_stroke(stroke="triangle", turn_share=None) -> Stroke:
    """The stroke value from :class:`~mmbvel.Estimator`'s ``stroke`` and ``turn_share`` arguments.

    ``stroke`` is a stroke value, or one of the older forms: ``"triangle"``,
    ``"cam"`` (an unlocked cam, with ``turn_share`` when known) or a number
    (a locked cam's turn share).
    """
    if isinstance(stroke, (Triangle, LockedCam, UnlockedCam)):
        if turn_share is not None:
            raise ValueError(f"turn_share goes with stroke='cam'; the stroke value {stroke!r} carries its own share")
        return stroke
    if isinstance(stroke, str):
        if stroke not in ("triangle", "cam"):
            raise ValueError(f"stroke must be 'triangle', 'cam' or a turn fraction in [0, 0.45), not {stroke!r}")
    else:
        stroke = turn_fraction(stroke, "stroke", "'triangle', 'cam' or a turn fraction")
    if turn_share is not None:
        if stroke != "cam":
            raise ValueError("turn_share is the turn share of a cam whose stroke is not locked to the exposure: "
                             f"it needs stroke='cam', not {stroke!r} (a number for stroke is a locked cam's turn share)")
        turn_share = turn_fraction(turn_share, "turn_share", "a number")
    if stroke == "triangle":
        return TRIANGLE
    if stroke == "cam":
        return UnlockedCam(turn_share)
    return LockedCam(stroke)
