"""Speed units: the one table every layer converts with (u, v and vc share the unit of vc)."""

from __future__ import annotations

__all__ = ["SPEED_UNITS", "mps_per_unit"]

#: metres per second in one unit of speed
SPEED_UNITS = {"km/h": 1.0 / 3.6, "m/s": 1.0, "mph": 0.44704}


def mps_per_unit(speed_unit: str) -> float:
    """Metres per second in one ``speed_unit``; a ValueError naming the choices for an unknown unit."""
    try:
        return SPEED_UNITS[speed_unit]
    except (KeyError, TypeError):
        raise ValueError(f"speed_unit must be one of {', '.join(SPEED_UNITS)}, not {speed_unit!r}") from None
