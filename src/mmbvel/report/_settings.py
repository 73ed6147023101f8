"""The sample sizes of the report's experiments: :class:`PaperSettings` and the full, quick and scaled runs."""

from __future__ import annotations

from dataclasses import dataclass, replace

__all__ = ["PaperSettings", "settings_for", "CIRCLE_LAP_S", "DRIVE_SECONDS"]

#: One lap of the circle of radius 20 m at 20 km/h (the drive of the paper's Figs. 25-26), s.
CIRCLE_LAP_S = 22.62

#: Length of each drive of Table VI, s: the circle of 20 m at 20 km/h once and five times, the urban loop twice.
DRIVE_SECONDS = {"circle1": CIRCLE_LAP_S, "circle5": 5 * CIRCLE_LAP_S, "urban": 2 * 150.0}

_QUICK_TEXTURES = ("polyhaven_asphalt_02", "polyhaven_asphalt_floor", "skimage_gravel", "procedural")


@dataclass(frozen=True)
class PaperSettings:
    """Sample sizes of every experiment (see :func:`settings_for`).

    Attributes
    ----------
    quick : bool
        Whether these are the sizes of a quick run (the report says so).
    seed : int
        Every random draw of every experiment derives from it.
    textures : tuple of str
        Ground textures the simulated frames are rendered over, cycled through.
    accuracy_speeds, accuracy_frames : int
        Tables II and IV: speeds per scenario and texture, consecutive frames per case.
    speed_repeats, speed_stream : int
        Table I: timed calls per method, frames of the memory stream.
    env_cases, env_frames : int
        Table III: sequences per environment, frames per sequence.
    rotation_cases, rotation_frames : int
        Table V: sequences per camera angle, frames per sequence.
    roll_grid, roll_frames : int
        Fig. 13: amplitudes (and frequencies) in the grid, frames per cell.
    optvc_speeds : tuple of float
        Eq. 22: the starting speeds, km/h.
    optvc_cases, optvc_frames : int
        Eq. 22: sequences per speed, frames per sequence.
    fig8_samples : int
        Fig. 8: Monte Carlo draws per point.
    drives : tuple of (str, float or None)
        Table VI: each drive's name and its length in s (None: the whole drive).
    drive_standstill : float
        Table VI: the standstill before each drive, s (the gyro's bias is taken there).
    """

    quick: bool = False
    seed: int = 2017
    textures: tuple = ()
    accuracy_speeds: int = 20
    accuracy_frames: int = 3
    speed_repeats: int = 2000
    speed_stream: int = 2000
    env_cases: int = 14
    env_frames: int = 4
    rotation_cases: int = 14
    rotation_frames: int = 4
    roll_grid: int = 5
    roll_frames: int = 6
    optvc_speeds: tuple = (10.0, 30.0, 50.0, 70.0, 90.0)
    optvc_cases: int = 14
    optvc_frames: int = 8
    fig8_samples: int = 20000
    drives: tuple = (("circle1", None), ("circle5", None), ("urban", None))
    drive_standstill: float = 5.0


def settings_for(*, quick: bool = False, seed: int = 2017, scale: float = 1.0) -> PaperSettings:
    """The sample sizes of a full or ``quick`` run, optionally shrunk by ``scale``.

    The full run uses every bundled road photo plus a procedural asphalt;
    the quick run four of them and fewer speeds and frames, and drives the
    second circle for two laps and the urban loop for 60 s. ``scale``
    shrinks the counts and the drives further (at least one of each).

    Parameters
    ----------
    quick : bool
        The small samples of ``mmbvel paper --quick``.
    seed : int
        The seed of every random draw.
    scale : float
        Factor on the counts and the drives' lengths, 0 < scale <= 1 (for tests).

    Returns
    -------
    PaperSettings

    Examples
    --------
    >>> s = settings_for(quick=True, seed=5)
    >>> s.seed, s.accuracy_speeds, s.drives[2]
    (5, 10, ('urban', 60.0))
    >>> settings_for(quick=True, scale=0.5).accuracy_speeds
    5
    """
    from ..sim import list_textures

    if not 0 < scale <= 1:
        raise ValueError(f"scale must lie in (0, 1], got {scale!r}")
    if quick:
        s = PaperSettings(quick=True, seed=seed, textures=_QUICK_TEXTURES, accuracy_speeds=10, accuracy_frames=2,
                          speed_repeats=200, speed_stream=100, env_cases=6, env_frames=3, rotation_cases=6,
                          rotation_frames=3, roll_grid=5, roll_frames=2, optvc_cases=4, optvc_frames=5,
                          fig8_samples=4000,
                          drives=(("circle1", None), ("circle5", 2 * CIRCLE_LAP_S), ("urban", 60.0)),
                          drive_standstill=3.0)
    else:
        s = PaperSettings(quick=False, seed=seed, textures=tuple(list_textures()) + ("procedural",))
    return _scaled(s, scale) if scale < 1 else s


def _scaled(s: PaperSettings, scale: float) -> PaperSettings:
    """``s`` with its counts and drives times ``scale`` (each count at least its floor)."""
    def n(x, lo=1):
        return max(lo, int(round(x * scale)))

    drives = tuple((name, max(1.0, (d or DRIVE_SECONDS[name]) * scale)) for name, d in s.drives)
    return replace(s, textures=s.textures[: n(len(s.textures), 2)], accuracy_speeds=n(s.accuracy_speeds, 5),
                   accuracy_frames=n(s.accuracy_frames, 2), speed_repeats=n(s.speed_repeats, 20),
                   speed_stream=n(s.speed_stream, 20), env_cases=n(s.env_cases, 2), env_frames=n(s.env_frames, 2),
                   rotation_cases=n(s.rotation_cases, 2), rotation_frames=n(s.rotation_frames, 2),
                   roll_grid=max(2, min(s.roll_grid, n(s.roll_grid, 2))), roll_frames=1,
                   optvc_cases=1, optvc_frames=n(s.optvc_frames, 3), fig8_samples=n(s.fig8_samples, 500),
                   drives=tuple(drives), drive_standstill=min(s.drive_standstill, 1.0))
