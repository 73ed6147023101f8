"""Weather and road paint for the simulator: snow, rain, a wet sheen, white ground paintings (paper Figs. 18-21).

Two kinds of effect, told apart by where they are in the world:

* On the ground (they move with the ground, so they are drawn into the
  texture before :func:`~mmbvel.sim.render_frame` blurs it): snow flakes
  and compacted patches (:func:`add_snow`), a wet road's sheen -- lower
  contrast, darker, puddles that mirror the sky and glints on wet aggregate
  (:func:`add_wet_sheen`) --, splash crowns where drops hit
  (:func:`add_splashes`; a crown lasts longer than an exposure at one spot
  of the ground), and large white paintings: arrows, letters, blocks
  (:func:`add_ground_painting`).
* In the air between the lens and the ground (they do not move with the
  ground): falling rain drops and snow flakes (:func:`falling_particles`),
  composited onto the rendered frame with :func:`add_air_particles`. Each
  particle moves at its own, slower image speed and streaks over the
  exposure; the camera's stroke sweeps the whole view (the cam turns the
  camera), so it modulates the particles too (their own, steeper V).

:func:`render_weather_frame` chains the two: render the (weathered) ground
without noise, add the air, then sensor noise and quantisation, so a frame
stays reproducible from its seed.

Every function is pure: arrays and a seed in, a new array out.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace

import numpy as np

from ._render import MotionState, SensorConfig, _finish, modulation_displacement, render_frame

__all__ = [
    "AirParticles",
    "PAINTINGS",
    "add_snow",
    "add_wet_sheen",
    "add_splashes",
    "add_ground_painting",
    "falling_particles",
    "add_air_particles",
    "render_weather_frame",
]

PAINTINGS = ("arrow", "letters", "block")


def _rng(seed):
    return np.random.default_rng(seed)


def _smooth_field(shape, sigma: float, rng) -> np.ndarray:
    """Zero-mean, unit-std Gaussian random field with correlation length ``sigma`` px; periodic, so it tiles."""
    h, w = shape
    noise = rng.standard_normal(shape)
    fy = np.fft.fftfreq(h)[:, None]
    fx = np.fft.rfftfreq(w)[None, :]
    g = np.exp(-2.0 * (math.pi * sigma) ** 2 * (fx * fx + fy * fy))
    f = np.fft.irfft2(np.fft.rfft2(noise) * g, s=shape)
    f -= f.mean()
    return f / max(float(f.std()), 1e-12)


def _discs_mask(shape, xs, ys, radii, *, ring: float = 0.0) -> np.ndarray:
    """Soft-edged discs (or rings of width ``ring``) on a tiled plane: coverage 0-1, wrapping at the edges."""
    import cv2

    h, w = shape
    pad = int(math.ceil(max(radii, default=1.0))) + 3
    canvas = np.zeros((h + 2 * pad, w + 2 * pad), np.float32)
    s = 4  # cv2's sub-pixel shift: coordinates in 1/16 px
    for x, y, r in zip(xs, ys, radii):
        centre = (int(round((x + pad) * 16)), int(round((y + pad) * 16)))
        if ring > 0:
            cv2.circle(canvas, centre, int(round(r * 16)), 1.0, thickness=max(1, int(round(ring))), lineType=cv2.LINE_AA,
                       shift=s)
        else:
            cv2.circle(canvas, centre, int(round(r * 16)), 1.0, thickness=-1, lineType=cv2.LINE_AA, shift=s)
    # fold the margins back onto the opposite edges: the texture tiles the plane
    out = canvas[pad:pad + h, pad:pad + w].copy()
    out[-pad:, :] += canvas[:pad, pad:pad + w]
    out[:pad, :] += canvas[pad + h:, pad:pad + w]
    out[:, -pad:] += canvas[pad:pad + h, :pad]
    out[:, :pad] += canvas[pad:pad + h, pad + w:]
    out[-pad:, -pad:] += canvas[:pad, :pad]
    out[:pad, :pad] += canvas[pad + h:, pad + w:]
    out[-pad:, :pad] += canvas[:pad, pad + w:]
    out[:pad, -pad:] += canvas[pad + h:, :pad]
    return np.clip(out, 0.0, 1.0).astype(float)


# --------------------------------------------------------------------------- on the ground
def add_snow(texture, *, flake_coverage: float = 0.12, flake_radius=(1.0, 4.0), patch_fraction: float = 0.3,
             patch_scale: float = 60.0, brightness: float = 235.0, seed=0) -> np.ndarray:
    """Snow lying on the ground: bright flakes and compacted patches (paper Fig. 18).

    Parameters
    ----------
    texture : ndarray
        Ground grey levels (tiled over the plane).
    flake_coverage : float
        Share of the ground the scattered flakes cover (0-1).
    flake_radius : (float, float)
        Range of the flakes' radii, ground pixels.
    patch_fraction : float
        Share of the ground under compacted snow: bright, with a little of
        the road's texture showing through and a grain of its own.
    patch_scale : float
        Correlation length of the patches, ground pixels.
    brightness : float
        Grey level of the snow.
    seed : int or numpy.random.Generator

    Returns
    -------
    ndarray
        A new texture (float, 0-255), tiling like the input.
    """
    t = np.array(texture, dtype=float, copy=True)
    h, w = t.shape
    rng = _rng(seed)
    out = t
    if patch_fraction > 0:
        field = _smooth_field((h, w), patch_scale, rng)
        thr = np.quantile(field, 1.0 - patch_fraction)
        mask = np.clip((field - thr) / 0.25, 0.0, 1.0)  # soft, ~a few px, edges
        grain = _smooth_field((h, w), 1.5, rng)
        snow = brightness - 12.0 + 0.15 * (t - t.mean()) + 6.0 * grain
        out = out * (1 - mask) + snow * mask
    if flake_coverage > 0:
        r_lo, r_hi = flake_radius
        mean_area = math.pi * (r_lo * r_lo + r_lo * r_hi + r_hi * r_hi) / 3.0
        n = int(round(flake_coverage * h * w / mean_area))
        radii = rng.uniform(r_lo, r_hi, n)
        mask = _discs_mask((h, w), rng.uniform(0, w, n), rng.uniform(0, h, n), radii)
        out = out * (1 - mask) + (brightness + rng.normal(0.0, 5.0, (h, w))) * mask
    return np.clip(out, 0, 255)


def add_wet_sheen(texture, *, contrast: float = 0.55, darken: float = 0.8, puddle_fraction: float = 0.25,
                  puddle_scale: float = 80.0, sky: float = 60.0, glint_density: float = 0.002,
                  glint_brightness: float = 120.0, seed=0) -> np.ndarray:
    """A wet road: water film lowers the texture's contrast and darkens it; puddles mirror the sky; glints.

    Parameters
    ----------
    texture : ndarray
        Ground grey levels.
    contrast : float
        Factor on the texture's deviations from its mean (water fills the
        pores), 0-1.
    darken : float
        Factor on the mean grey level (wet asphalt is darker).
    puddle_fraction : float
        Share of the ground under standing water; there the contrast drops
        further and the reflected sky (a smooth, bright field of up to
        ``sky`` grey levels) adds to it.
    puddle_scale : float
        Correlation length of the puddles and of the reflection, ground px.
    glint_density : float
        Specular glints (tops of wet aggregate catching the light) per
        ground pixel.
    glint_brightness : float
        Grey levels a glint adds at its centre.
    seed : int or numpy.random.Generator

    Returns
    -------
    ndarray
        A new texture (float, 0-255). The glints and the reflection are
        drawn on the ground, so they move with it: a stand-in for
        view-dependent highlights that is exact for the small view changes
        within one exposure.
    """
    t = np.array(texture, dtype=float, copy=True)
    h, w = t.shape
    rng = _rng(seed)
    mean = t.mean()
    out = darken * mean + contrast * (t - mean)
    if puddle_fraction > 0:
        field = _smooth_field((h, w), puddle_scale, rng)
        thr = np.quantile(field, 1.0 - puddle_fraction)
        mask = np.clip((field - thr) / 0.3, 0.0, 1.0)
        reflection = sky * (0.6 + 0.4 * _smooth_field((h, w), puddle_scale / 2, rng).clip(-1.5, 1.5) / 1.5)
        out = out * (1 - 0.5 * mask) + (0.5 * darken * mean + reflection) * mask
    if glint_density > 0:
        n = int(round(glint_density * h * w))
        glints = _discs_mask((h, w), rng.uniform(0, w, n), rng.uniform(0, h, n), rng.uniform(0.6, 1.5, n))
        out = out + glint_brightness * glints * rng.uniform(0.5, 1.0, (h, w))
    return np.clip(out, 0, 255)


def add_splashes(texture, *, density: float = 2e-4, radius=(3.0, 10.0), brightness: float = 70.0, seed=0) -> np.ndarray:
    """Splash crowns where rain drops hit: bright thin rings with a few droplets around them.

    Parameters
    ----------
    texture : ndarray
        Ground grey levels.
    density : float
        Splashes per ground pixel.
    radius : (float, float)
        Range of the crowns' radii, ground px.
    brightness : float
        Grey levels a crown adds (water lit from above).
    seed : int or numpy.random.Generator
    """
    t = np.array(texture, dtype=float, copy=True)
    h, w = t.shape
    rng = _rng(seed)
    n = int(round(density * h * w))
    if n == 0:
        return t
    xs, ys = rng.uniform(0, w, n), rng.uniform(0, h, n)
    radii = rng.uniform(*radius, n)
    rings = _discs_mask((h, w), xs, ys, radii, ring=1.5)
    # droplets thrown out of each crown
    k = 6
    ang = rng.uniform(0, 2 * math.pi, (n, k))
    dist = radii[:, None] * rng.uniform(1.3, 2.2, (n, k))
    drops = _discs_mask((h, w), (xs[:, None] + dist * np.cos(ang)).ravel(), (ys[:, None] + dist * np.sin(ang)).ravel(),
                        rng.uniform(0.5, 1.2, n * k))
    return np.clip(t + brightness * np.clip(rings + drops, 0.0, 1.0), 0, 255)


def add_ground_painting(texture, kind: str = "arrow", *, size: float | None = None, angle_deg: float = 0.0,
                        centre=None, brightness: float = 225.0, seed=0) -> np.ndarray:
    """A large white ground painting: a direction arrow, letters, or a painted block (paper Fig. 21).

    Parameters
    ----------
    texture : ndarray
        Ground grey levels.
    kind : str
        One of :data:`PAINTINGS`: ``"arrow"`` (a straight-ahead arrow),
        ``"letters"`` (a word such as SLOW in stroke-thick capitals),
        ``"block"`` (a painted rectangle, e.g. a bus-lane box).
    size : float, optional
        Overall size in ground px; 0.7 of the texture's smaller side by
        default (at 1 mm/px: a 0.7 m painting on a 1 m texture).
    angle_deg : float
        Rotation of the painting against the image x axis.
    centre : (float, float), optional
        Centre (x, y) in texture px; the texture's centre by default.
    brightness : float
        Paint grey level; worn paint keeps a little of the texture beneath.
    seed : int or numpy.random.Generator

    Returns
    -------
    ndarray
        A new texture (float, 0-255) with soft (~1.5 px) paint edges.
    """
    import cv2

    if kind not in PAINTINGS:
        raise ValueError(f"unknown painting {kind!r}; choose one of {', '.join(PAINTINGS)}")
    t = np.array(texture, dtype=float, copy=True)
    h, w = t.shape
    rng = _rng(seed)
    size = 0.7 * min(h, w) if size is None else float(size)
    cx, cy = (w / 2, h / 2) if centre is None else centre
    mask = np.zeros((h, w), np.float32)
    a = math.radians(angle_deg)
    rot = np.array([[math.cos(a), -math.sin(a)], [math.sin(a), math.cos(a)]])

    def place(pts):
        p = np.asarray(pts, float) @ rot.T + (cx, cy)
        return np.round(p * 16).astype(np.int32).reshape(-1, 1, 2)

    if kind == "arrow":
        s = size / 2
        # shaft along +x, head at +x (the driving direction on the image)
        pts = [(-s, -0.12 * s), (0.3 * s, -0.12 * s), (0.3 * s, -0.4 * s), (s, 0.0), (0.3 * s, 0.4 * s),
               (0.3 * s, 0.12 * s), (-s, 0.12 * s)]
        cv2.fillPoly(mask, [place(pts)], 1.0, lineType=cv2.LINE_AA, shift=4)
    elif kind == "block":
        s = size / 2
        pts = [(-s, -0.6 * s), (s, -0.6 * s), (s, 0.6 * s), (-s, 0.6 * s)]
        cv2.fillPoly(mask, [place(pts)], 1.0, lineType=cv2.LINE_AA, shift=4)
    else:
        word = ("SLOW", "STOP", "BUS", "SCHOOL")[int(rng.integers(4))]
        font = cv2.FONT_HERSHEY_SIMPLEX
        thick = max(2, int(size / 25))
        (tw_, th_), _ = cv2.getTextSize(word, font, 1.0, thick)
        scale = size / max(tw_, 1)
        thick = max(2, int(round(thick * scale * 0.6)))
        (tw_, th_), _ = cv2.getTextSize(word, font, scale, thick)
        canvas = np.zeros((h, w), np.uint8)  # putText draws on 8-bit images only
        cv2.putText(canvas, word, (int(w / 2 - tw_ / 2), int(h / 2 + th_ / 2)), font, scale, 255, thick, cv2.LINE_AA)
        canvas = canvas.astype(np.float32) / 255.0
        M = cv2.getRotationMatrix2D((w / 2, h / 2), -angle_deg, 1.0)
        M[:, 2] += (cx - w / 2, cy - h / 2)
        mask = cv2.warpAffine(canvas, M, (w, h), flags=cv2.INTER_LINEAR)
    mask = cv2.GaussianBlur(mask, (0, 0), 0.7).astype(float)
    worn = brightness + 0.35 * (t - t.mean()) + rng.normal(0.0, 4.0, t.shape)
    return np.clip(t * (1 - mask) + worn * mask, 0, 255)


# --------------------------------------------------------------------------- in the air
@dataclass(frozen=True)
class AirParticles:
    """Drops or flakes in the air in front of the lens, for one exposure.

    Attributes
    ----------
    x, y : ndarray
        Image position (px) of each particle at the start of the exposure.
    dx, dy : ndarray
        Its travel in the image over the exposure (px): the streak.
    radius : ndarray
        Radius in the image, px.
    opacity : ndarray
        How much of the ground a particle hides while it covers a pixel (0-1).
    brightness : ndarray
        Its grey level.
    modulated : bool
        The stroke sweeps the particles too (a cam that turns the camera
        sweeps everything in view).
    """

    x: np.ndarray
    y: np.ndarray
    dx: np.ndarray
    dy: np.ndarray
    radius: np.ndarray
    opacity: np.ndarray
    brightness: np.ndarray
    modulated: bool = True

    def __len__(self) -> int:
        return int(np.size(self.x))


def falling_particles(shape, kind: str = "rain", *, count: int | None = None, streak=None, seed=0) -> AirParticles:
    """Rain drops or snow flakes falling past the lens during one exposure, at seeded random places.

    Parameters
    ----------
    shape : (int, int)
        Frame size (rows, columns).
    kind : str
        ``"rain"``: semi-transparent bright drops (radius 1.5-4 px, close to
        the lens and out of focus; opacity 0.4-0.7) streaking 15-60 px,
        mostly outward from the frame's centre (falling toward the ground,
        past a downward-looking lens); ``"snow"``: opaque white flakes
        (radius 1.5-4 px) drifting 2-12 px in any direction.
    count : int, optional
        Number of particles; 40 drops or 60 flakes per 256 x 192 frame by
        default (scaled with the frame area).
    streak : (float, float), optional
        Range of the streak lengths, px.
    seed : int or numpy.random.Generator

    Returns
    -------
    AirParticles
        Their image motion is their own: it does not depend on the ground's.
    """
    if kind not in ("rain", "snow"):
        raise ValueError(f"kind must be 'rain' or 'snow', not {kind!r}")
    h, w = shape
    rng = _rng(seed)
    area = h * w / (192.0 * 256.0)
    if count is None:
        count = int(round((40 if kind == "rain" else 60) * area))
    if count < 0:
        raise ValueError(f"count must be >= 0, got {count!r}")
    x = rng.uniform(-10, w + 10, count)
    y = rng.uniform(-10, h + 10, count)
    if kind == "rain":
        lo, hi = streak or (15.0, 60.0)
        length = rng.uniform(lo, hi, count)
        ang = np.arctan2(y - h / 2, x - w / 2) + rng.normal(0.0, 0.3, count)
        radius = rng.uniform(1.5, 4.0, count)  # close to the lens: large and out of focus
        opacity = rng.uniform(0.4, 0.7, count)
        bright = rng.uniform(170.0, 230.0, count)
    else:
        lo, hi = streak or (2.0, 12.0)
        length = rng.uniform(lo, hi, count)
        ang = rng.uniform(0, 2 * math.pi, count)
        radius = rng.uniform(1.5, 4.0, count)
        opacity = rng.uniform(0.8, 1.0, count)
        bright = rng.uniform(225.0, 250.0, count)
    return AirParticles(x, y, length * np.cos(ang), length * np.sin(ang), radius, opacity, bright)


def _disc_kernel(r: float) -> np.ndarray:
    n = int(math.ceil(r)) + 1
    yy, xx = np.mgrid[-n:n + 1, -n:n + 1]
    return np.clip(r - np.hypot(xx, yy) + 0.5, 0.0, 1.0).astype(np.float32)


def add_air_particles(frame, particles: AirParticles, sensor: SensorConfig, *, max_step_px: float = 0.5) -> np.ndarray:
    """Composite particles in the air onto a rendered frame: each one's time-averaged coverage over the exposure.

    A pixel sees the particle while the particle covers it and the ground
    otherwise, so the exposure records ``(1 - c) I + c b`` with ``c`` the
    share of the exposure it was covered (times the opacity) and ``b`` the
    particle's grey level.

    Parameters
    ----------
    frame : ndarray
        The ground's frame, float grey levels (render with ``bit_depth=None``
        and no noise, then add noise afterwards; see
        :func:`render_weather_frame`).
    particles : AirParticles
    sensor : SensorConfig
        For the stroke during the exposure (when ``particles.modulated``).
    max_step_px : float
        Largest step between time samples of a particle's path.

    Returns
    -------
    ndarray
        A new float frame.
    """
    import cv2

    img = np.array(frame, dtype=float, copy=True)
    if len(particles) == 0:
        return img
    H, W = img.shape
    stroke_px = 0.0
    if particles.modulated:
        tt = np.linspace(0.0, sensor.exposure, 257)
        stroke = modulation_displacement(tt, sensor) * sensor.px_per_unit_time
        stroke_px = float(np.abs(np.diff(stroke)).sum())
    travel = float(np.max(np.hypot(particles.dx, particles.dy))) + stroke_px
    n = max(16, int(math.ceil(travel / max_step_px)))
    s = (np.arange(n) + 0.5) / n  # midpoints of n equal time steps
    m = modulation_displacement(s * sensor.exposure, sensor) * sensor.px_per_unit_time if particles.modulated else 0 * s
    px = particles.x[:, None] + particles.dx[:, None] * s[None, :]
    py = particles.y[:, None] + particles.dy[:, None] * s[None, :] + m[None, :]
    pad = int(math.ceil(float(particles.radius.max()))) + 3
    hh, ww = H + 2 * pad, W + 2 * pad
    cover = np.zeros((H, W))
    shade = np.zeros((H, W))
    # particles of similar size share one disc kernel (radii rounded to 0.25 px)
    classes = np.round(particles.radius * 4) / 4
    for r in np.unique(classes):
        sel = classes == r
        x = px[sel] + pad
        y = py[sel] + pad
        wt = np.repeat(particles.opacity[sel] / n, n)
        wb = wt * np.repeat(particles.brightness[sel], n)
        x, y = x.ravel(), y.ravel()
        inside = (x >= 0) & (x < ww - 1) & (y >= 0) & (y < hh - 1)
        x, y, wt, wb = x[inside], y[inside], wt[inside], wb[inside]
        xi, yi = np.floor(x).astype(np.int64), np.floor(y).astype(np.int64)
        fx, fy = x - xi, y - yi
        acc_c = np.zeros(hh * ww)
        acc_b = np.zeros(hh * ww)
        for dyy, dxx, f in ((0, 0, (1 - fx) * (1 - fy)), (0, 1, fx * (1 - fy)), (1, 0, (1 - fx) * fy), (1, 1, fx * fy)):
            idx = (yi + dyy) * ww + xi + dxx
            acc_c += np.bincount(idx, weights=wt * f, minlength=hh * ww)
            acc_b += np.bincount(idx, weights=wb * f, minlength=hh * ww)
        k = _disc_kernel(float(r))
        c = cv2.filter2D(acc_c.reshape(hh, ww).astype(np.float32), -1, k, borderType=cv2.BORDER_CONSTANT)
        b = cv2.filter2D(acc_b.reshape(hh, ww).astype(np.float32), -1, k, borderType=cv2.BORDER_CONSTANT)
        cover += c[pad:pad + H, pad:pad + W]
        shade += b[pad:pad + H, pad:pad + W]
    cover = np.clip(cover, 0.0, None)
    c = np.minimum(cover, 1.0)
    mean_b = np.divide(shade, cover, out=np.zeros_like(shade), where=cover > 1e-12)
    return img * (1 - c) + mean_b * c


def render_weather_frame(texture, sensor: SensorConfig, motion: MotionState, *, particles: AirParticles | None = None,
                         rng=None) -> np.ndarray:
    """Render a frame of a (weathered) ground with particles in the air, then sensor noise and quantisation.

    Parameters
    ----------
    texture : ndarray
        The ground, with its ground effects already drawn in
        (:func:`add_snow`, :func:`add_wet_sheen`, ...).
    sensor : SensorConfig
    motion : MotionState
    particles : AirParticles, optional
        Drops or flakes in the air (:func:`falling_particles`).
    rng : numpy.random.Generator or int, optional
        The sensor noise's source; required when ``sensor.noise_sigma > 0``.

    Returns
    -------
    ndarray
        Like :func:`~mmbvel.sim.render_frame`: the same frame when
        ``particles`` is None or empty.

    Examples
    --------
    >>> from mmbvel.sim import SensorConfig, MotionState, procedural_asphalt
    >>> from mmbvel.sim._weather import add_wet_sheen, falling_particles, render_weather_frame
    >>> sensor = SensorConfig(vc=25.0, noise_sigma=2.0).with_half_stroke(40)
    >>> ground = add_wet_sheen(procedural_asphalt((512, 512), seed=1), seed=2)
    >>> frame = render_weather_frame(ground, sensor, MotionState(u=60.0), particles=falling_particles((192, 256), seed=3), rng=4)
    >>> frame.shape, frame.dtype
    ((192, 256), dtype('uint8'))
    """
    if particles is None or len(particles) == 0:
        return render_frame(texture, sensor, motion, rng=rng)
    clean = render_frame(texture, replace(sensor, noise_sigma=0.0, bit_depth=None), motion)
    return _finish(add_air_particles(clean, particles, sensor), sensor, rng)
