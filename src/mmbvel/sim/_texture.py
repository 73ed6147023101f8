"""Ground textures: the bundled real road photographs and a procedural asphalt."""

from __future__ import annotations

from importlib import resources
from pathlib import Path

import numpy as np

__all__ = ["list_textures", "load_texture", "procedural_asphalt", "texture_path"]

_PKG = "mmbvel.data.textures"
_SUFFIXES = (".jpg", ".jpeg", ".png", ".tif", ".tiff")


def list_textures() -> list[str]:
    """Names of the bundled road photographs (see ``data/textures/ATTRIBUTION.md``)."""
    root = resources.files(_PKG)
    return sorted(p.name.rsplit(".", 1)[0] for p in root.iterdir() if p.name.lower().endswith(_SUFFIXES))


def texture_path(name: str) -> Path:
    """Path of a bundled texture by name (with or without its file ending)."""
    root = resources.files(_PKG)
    for p in root.iterdir():
        if p.name == name or p.name.rsplit(".", 1)[0] == name:
            return Path(str(p))
    raise ValueError(f"no bundled texture {name!r}; choose one of: {', '.join(list_textures())}, or 'procedural'")


def load_texture(name_or_path, *, seed: int = 0) -> np.ndarray:
    """Load a ground texture as float64 grey levels (0-255).

    Parameters
    ----------
    name_or_path : str or path-like
        A bundled texture's name (``list_textures()``), ``"procedural"``
        for :func:`procedural_asphalt`, or an image file.
    seed : int
        Seed of the procedural texture.

    Returns
    -------
    texture : ndarray, shape (h, w)
    """
    import cv2

    s = str(name_or_path)
    if s == "procedural":
        return procedural_asphalt(seed=seed)
    p = Path(s)
    if not p.exists():
        p = texture_path(s)
    img = cv2.imread(str(p), cv2.IMREAD_UNCHANGED)
    if img is None:
        raise ValueError(f"cannot read texture image {str(p)!r}")
    if img.ndim == 3:
        code = cv2.COLOR_BGRA2GRAY if img.shape[2] == 4 else cv2.COLOR_BGR2GRAY
        img = cv2.cvtColor(img, code)
    img = img.astype(np.float64)
    if img.max() > 255:  # 16-bit
        img /= 257.0
    return img


def procedural_asphalt(shape=(1024, 1024), *, seed: int = 0, contrast: float = 18.0, mean: float = 100.0) -> np.ndarray:
    """A seamless synthetic asphalt: multi-scale noise plus aggregate stones.

    Built in the Fourier domain so it tiles exactly. Stones are discs of 1.5
    to 7 px radius with random brightness, on a 1/f background.

    Parameters
    ----------
    shape : (int, int)
        Size in pixels.
    seed : int
        Random seed (the texture is reproducible).
    contrast : float
        Standard deviation of the result in grey levels.
    mean : float
        Mean grey level.

    Returns
    -------
    texture : ndarray, shape ``shape``, float64 in [0, 255]
    """
    rng = np.random.default_rng(seed)
    h, w = shape
    fy = np.fft.fftfreq(h)[:, None]
    fx = np.fft.rfftfreq(w)[None, :]
    f = np.hypot(fx, fy)
    f[0, 0] = 1.0
    # background: 1/f amplitude noise
    bg = np.fft.irfft2(np.fft.rfft2(rng.standard_normal(shape)) / f**0.8, s=shape)
    bg /= bg.std()
    stones = np.zeros(shape)
    for radius, density in ((1.5, 0.02), (3.0, 0.006), (5.0, 0.002), (7.0, 0.0008)):
        imp = (rng.random(shape) < density) * rng.normal(0.0, 1.0, shape)
        # a disc's spectrum: 2 J1(2 pi r f) / (2 pi r f), soft-edged by a Gaussian
        from scipy.special import j1

        z = 2 * np.pi * radius * f
        disc = np.where(z > 0, 2 * j1(z) / np.where(z > 0, z, 1.0), 1.0) * np.exp(-((f * 1.2) ** 2) * 4)
        disc[0, 0] = 1.0
        stones += np.fft.irfft2(np.fft.rfft2(imp) * disc, s=shape)
    stones /= stones.std() or 1.0
    tex = 0.5 * bg + stones
    tex = (tex - tex.mean()) / tex.std()
    # clipping to 0..255 lowers the spread; rescale until the clipped result has the asked-for contrast
    gain = contrast
    for _ in range(8):
        out = np.clip(tex * gain + mean, 0.0, 255.0)
        sd = out.std()
        if sd <= 0 or abs(sd - contrast) < 0.002 * contrast:
            break
        gain *= contrast / sd
    return out
