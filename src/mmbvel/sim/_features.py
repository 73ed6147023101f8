"""Things on the road besides texture: painted markings, cracks, a manhole cover (paper Figs. 20-21).

Each function returns a new ground image with the feature drawn into a copy
of the texture, at ground resolution, so the renderer blurs it like the rest.
"""

from __future__ import annotations

import math

import numpy as np

__all__ = ["add_lane_marking", "add_crack", "add_manhole", "add_feature", "FEATURES"]

FEATURES = ("lane", "double-line", "crosswalk", "crack", "manhole")


def _rng(seed):
    return np.random.default_rng(seed)


def add_lane_marking(texture, *, angle_deg: float = 0.0, width: float = 30.0, offset: float = 0.0,
                     brightness: float = 220.0, double: bool = False, gap: float = 25.0, seed=0):
    """A painted line (white ground painting, or a doubled centre line) across the ground.

    Parameters
    ----------
    texture : ndarray
        Ground grey levels.
    angle_deg : float
        Direction of the line against the image x axis (0: along the
        driving direction).
    width : float
        Line width in ground pixels (a 10-15 cm line at 1 mm/px is 100-150 px;
        the default is narrower so it fits a 192 px frame with road around it).
    offset : float
        Signed distance of the line's centre from the texture centre.
    brightness : float
        Paint grey level; it keeps a little of the texture beneath (worn paint).
    double : bool
        Two parallel lines ``gap`` px apart (a doubled centre line).
    """
    t = np.array(texture, dtype=float, copy=True)
    h, w = t.shape
    yy, xx = np.mgrid[0:h, 0:w]
    a = math.radians(angle_deg)
    d = -(xx - w / 2) * math.sin(a) + (yy - h / 2) * math.cos(a) - offset
    centres = [0.0] if not double else [-(gap + width) / 2, (gap + width) / 2]
    mask = np.zeros_like(t)
    for c in centres:
        # soft edges over ~1.5 px, like a real painted edge seen at 1 mm/px
        mask = np.maximum(mask, np.clip((width / 2 - np.abs(d - c)) / 1.5 + 0.5, 0.0, 1.0))
    rng = _rng(seed)
    worn = brightness + 0.35 * (t - t.mean()) + rng.normal(0.0, 4.0, t.shape)
    return np.clip(t * (1 - mask) + worn * mask, 0, 255)


def add_crosswalk(texture, *, stripe: float = 40.0, period: float = 90.0, brightness: float = 225.0, seed=0):
    """Zebra stripes across the driving direction (white ground paintings)."""
    t = np.array(texture, dtype=float, copy=True)
    h, w = t.shape
    xx = np.arange(w)[None, :]
    phase = np.mod(xx, period)
    mask = np.clip((stripe - phase) / 1.5 + 0.5, 0, 1) * np.clip(phase / 1.5 + 0.5, 0, 1)
    mask = np.broadcast_to(mask, t.shape)
    worn = brightness + 0.35 * (t - t.mean()) + _rng(seed).normal(0.0, 4.0, t.shape)
    return np.clip(t * (1 - mask) + worn * mask, 0, 255)


def add_crack(texture, *, width: float = 3.0, darkness: float = 60.0, seed=0):
    """A dark, meandering crack across the ground (a random walk, 2-4 px wide)."""
    import cv2

    t = np.array(texture, dtype=float, copy=True)
    h, w = t.shape
    rng = _rng(seed)
    mask = np.zeros((h, w), np.float32)
    x, y = 0.0, rng.uniform(0.3, 0.7) * h
    ang = rng.uniform(-0.3, 0.3)
    pts = []
    while x < w:
        pts.append((x, y))
        ang = 0.85 * ang + rng.normal(0.0, 0.25)
        x += 6.0 * math.cos(ang)
        y += 6.0 * math.sin(ang)
    cv2.polylines(mask, [np.array(pts, np.int32).reshape(-1, 1, 2)], False, 1.0, thickness=max(int(round(width)), 1),
                  lineType=cv2.LINE_AA)
    mask = cv2.GaussianBlur(mask, (0, 0), 0.8)
    return np.clip(t - darkness * mask, 0, 255)


def add_manhole(texture, *, radius: float = 300.0, centre=None, seed=0):
    """A cast-iron manhole cover: a dark disc with a bright rim and a raised grid pattern."""
    t = np.array(texture, dtype=float, copy=True)
    h, w = t.shape
    rng = _rng(seed)
    cx, cy = centre if centre is not None else (w / 2, h / 2)
    yy, xx = np.mgrid[0:h, 0:w]
    r = np.hypot(xx - cx, yy - cy)
    disc = np.clip(radius - r + 0.5, 0, 1)
    rim = np.clip(1.0 - np.abs(r - radius) / 6.0, 0, 1)
    grid = 0.5 + 0.5 * np.sign(np.sin((xx - cx) * 2 * np.pi / 40.0) * np.sin((yy - cy) * 2 * np.pi / 40.0))
    iron = 55.0 + 35.0 * grid + rng.normal(0.0, 6.0, t.shape)
    out = t * (1 - disc) + iron * disc
    out = out * (1 - rim) + 190.0 * rim
    return np.clip(out, 0, 255)


def add_feature(texture, kind: str, *, seed=0):
    """Draw one of :data:`FEATURES` onto a copy of the texture, at a seeded random place."""
    rng = _rng(seed)
    if kind == "lane":
        return add_lane_marking(texture, angle_deg=rng.uniform(-5, 5), offset=rng.uniform(-60, 60), seed=seed)
    if kind == "double-line":
        return add_lane_marking(texture, angle_deg=rng.uniform(-3, 3), width=18.0, gap=20.0, double=True,
                                offset=rng.uniform(-40, 40), brightness=200.0, seed=seed)
    if kind == "crosswalk":
        return add_crosswalk(texture, seed=seed)
    if kind == "crack":
        return add_crack(texture, seed=seed)
    if kind == "manhole":
        h, w = np.shape(texture)
        return add_manhole(texture, radius=rng.uniform(150, 300), centre=(w / 2 + rng.uniform(-100, 100), h / 2), seed=seed)
    raise ValueError(f"unknown feature {kind!r}; choose one of {', '.join(FEATURES)}")
