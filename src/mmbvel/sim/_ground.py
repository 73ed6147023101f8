"""A ground that does not repeat: the road photo laid in cells, each shifted at random, blended at the seams.

A drive over a ground tiled from one photo sees the same ground again every
photo's width: a 1024-pixel photo at 1000 px/m repeats every 1.02 m, every
2.2 frames at 50 km/h and 30 frames/s. The frames of such a drive are not
independent samples of a road surface: a statistic over the drive (a
stream's learnt cam share, a mean error) keeps the few patches' own
deviations, where on a real road they average away.

:class:`VariedGround` lays the photo in cells of its own size, each cell's
copy shifted by its own random offset (wrapped: the bundled photos are
seamless), so that no two cells show the same ground at the same place. At
the cells' edges, over ``blend`` of a cell each side, neighbouring cells are
mixed with weights ``cos`` and ``sin`` of a ramp (their squares sum to 1),
about the photo's mean: the mix of two independent patches keeps the
ground's variance and power spectrum. Inside a cell, away from its edges,
the ground is the photo itself.
"""

from __future__ import annotations

import math

import numpy as np

__all__ = ["GROUNDS", "VariedGround"]

#: the ground models of :class:`~mmbvel.sim.DriveSimulator`: the photo tiled, or laid in shifted cells
GROUNDS = ("tiled", "varied")
#: pixels between the samples of the blend's weights (interpolated between them)
_STEP = 8


class VariedGround:
    """The photo ``texture`` laid in shifted cells over the plane (see the module notes).

    Parameters
    ----------
    texture : ndarray
        The road photo (grey levels), seamless when tiled.
    seed : int
        Seeds every cell's offset (cell (i, j)'s from ``(seed, i, j)``).
    blend : float
        The share of a cell's width (and height) each side of an edge over
        which neighbouring cells are mixed, in (0, 0.5]. Default 0.125
        (128 px of a 1024-px photo).

    Examples
    --------
    >>> import numpy as np
    >>> tex = np.random.default_rng(0).normal(100.0, 20.0, (256, 256))
    >>> g = VariedGround(tex, seed=3)
    >>> out = g.patch([[1.0, 0.0, 0.0], [0.0, 1.0, 0.0]], (1024, 256))  # four cells along a row
    >>> ox, oy = g.offset(0, 0)
    >>> bool(np.allclose(out[50:200, 50:200], np.roll(tex, (-int(oy), -int(ox)), (0, 1))[50:200, 50:200],
    ...                  atol=1e-3))  # inside a cell: the photo, shifted
    True
    >>> bool(np.allclose(out[:, 50:200], out[:, 306:456]))  # the next cell shows another part of it
    False
    """

    def __init__(self, texture, seed: int = 0, blend: float = 0.125):
        tex = np.asarray(texture, dtype=np.float32)
        if tex.ndim != 2 or min(tex.shape) < 2:
            raise ValueError(f"texture must be a 2-D grey image, got shape {tex.shape}")
        if not 0.0 < blend <= 0.5:
            raise ValueError(f"blend must be in (0, 0.5], got {blend!r}")
        if blend * min(tex.shape) < 2 * _STEP:
            raise ValueError(f"blend {blend!r} of a {min(tex.shape)}-px cell is under {2 * _STEP} px: too sharp for "
                             f"the blend's weights, sampled every {_STEP} px")
        self.texture = tex
        self.mean = float(tex.mean())
        self.seed = int(seed)
        self.blend = float(blend)

    def offset(self, i: int, j: int) -> tuple[float, float]:
        """Cell (i, j)'s shift of the photo, texture pixels (column, row)."""
        th, tw = self.texture.shape
        rng = np.random.default_rng([self.seed, 0x67726F, int(i) & 0xFFFFFFFF, int(j) & 0xFFFFFFFF])
        return float(rng.integers(tw)), float(rng.integers(th))

    def patch(self, A, size) -> np.ndarray:
        """The ground over an image whose pixel (column c, row r) lies at texture ``A @ (c, r, 1)``, bilinear.

        Parameters
        ----------
        A : array_like, shape (2, 3)
            The affine map from the image's pixels to the texture's
            (column, row), its offsets not wrapped (the cell a pixel lies in
            matters), as ``cv2.warpAffine`` takes it with ``WARP_INVERSE_MAP``.
        size : (int, int)
            The image's (columns, rows).

        Returns
        -------
        ndarray, float32, shape (rows, columns)
        """
        import cv2

        A = np.asarray(A, dtype=np.float64)
        th, tw = self.texture.shape
        cols, rows = int(size[0]), int(size[1])
        # the weights vary over a blend's width (128 px): computed every _STEP pixels and interpolated linearly
        # (by warpAffine, the coarse grid's sample k at pixel k _STEP), their error under 1e-3
        step = _STEP
        jj, ii = np.meshgrid(np.arange(0, cols - 1 + 2 * step, step, dtype=np.float32),
                             np.arange(0, rows - 1 + 2 * step, step, dtype=np.float32))
        up = np.array([[1.0 / step, 0.0, 0.0], [0.0, 1.0 / step, 0.0]])
        weights = []
        for k, n in ((0, tw), (1, th)):
            # the cell of the offset's point, and the pixels' coordinates from that cell's start (float32 holds them)
            base = math.floor(A[k, 2] / n)
            local = np.float32(A[k, 0]) * jj + np.float32(A[k, 1]) * ii + np.float32(A[k, 2] - base * n)
            weights.append({c: cv2.warpAffine(w, up, (cols, rows), flags=cv2.INTER_LINEAR | cv2.WARP_INVERSE_MAP,
                                              borderMode=cv2.BORDER_REPLICATE)
                            for c, w in self._axis_weights(local, n, base).items()})
        out = np.zeros((rows, cols), dtype=np.float32)
        for i, wi in weights[0].items():
            for j, wj in weights[1].items():
                w = wi * wj
                if not w.any():
                    continue
                ox, oy = self.offset(i, j)
                M = A.copy()
                M[0, 2] = (A[0, 2] + ox) % tw
                M[1, 2] = (A[1, 2] + oy) % th
                v = cv2.warpAffine(self.texture, M, (cols, rows), flags=cv2.INTER_LINEAR | cv2.WARP_INVERSE_MAP,
                                   borderMode=cv2.BORDER_WRAP)
                out += w * (v - np.float32(self.mean))
        return out + np.float32(self.mean)

    def _axis_weights(self, local, size: int, base: int) -> dict:
        """Per cell index along one axis (``base`` + the cell of ``local``, pixels from cell ``base``'s start),
        each pixel's weight of it: the two cells about its nearest edge, ``cos`` and ``sin`` of the ramp."""
        u = local / np.float32(size)
        edge = np.floor(u + np.float32(0.5))
        s = np.clip((u - edge + np.float32(self.blend)) / np.float32(2.0 * self.blend), 0.0, 1.0)
        w_lo, w_hi = np.cos(np.float32(0.5 * math.pi) * s), np.sin(np.float32(0.5 * math.pi) * s)
        out: dict = {}
        for e in range(int(edge.min()), int(edge.max()) + 1):  # (a few edges: no sort of every pixel)
            at = edge == e
            for cell, w in ((base + int(e) - 1, w_lo), (base + int(e), w_hi)):
                part = np.where(at, w, np.float32(0.0))
                if part.any():
                    out[cell] = out[cell] + part if cell in out else part
        return out
