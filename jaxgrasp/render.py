"""Synthetic camera frames: outlines rendered as a grey camera sees a dark object.

:func:`render_outline` turns any closed outline in pixel coordinates into a grey frame:
each pixel's exact area coverage (:func:`coverage`), a lit background, Gaussian blur and
sensor noise. The demo's deforming
blob (:class:`DeformingBlob`, :func:`iter_demo_frames`) is one such outline per frame.

Pixel coordinates are (column, row) with (0, 0) the centre of the top-left pixel, as in
``jaxgrasp.vision`` (``vision.mm_to_pixels`` maps an outline in mm onto a frame).
"""
from __future__ import annotations

from typing import Iterator, NamedTuple

import cv2
import numpy as np

__all__ = ["lit_background", "coverage", "render_outline", "DeformingBlob", "iter_demo_frames",
           "render_demo_frames"]


def lit_background(shape: tuple[int, int], level: float = 200.0, gradient: tuple[float, float] = (12.0, -8.0)
                   ) -> np.ndarray:
    """A background of grey ``level`` under a mild linear light gradient.

    Args:
      shape: (H, W) of the frame.
      level: the grey level at the frame's centre.
      gradient: the change in grey level (x, y) from the left to the right edge and from
        the top to the bottom edge.

    Returns:
      (H, W) float64 grey levels.

    >>> lit_background((3, 3))[1].tolist()
    [194.0, 200.0, 206.0]
    """
    h, w = shape
    rows, cols = np.mgrid[0:h, 0:w]
    xx, yy = cols / max(w - 1, 1), rows / max(h - 1, 1)
    return level + gradient[0] * (xx - 0.5) + gradient[1] * (yy - 0.5)


def coverage(outline_px, shape: tuple[int, int], supersample: int = 8) -> np.ndarray:
    """The fraction of every pixel inside a closed outline (anti-aliased rasterisation).

    Every pixel row is cut into ``supersample`` sub-rows; on each, the outline's crossings
    (even-odd rule) give the inside intervals, whose exact overlap with every pixel is
    accumulated. So the coverage is exact across a row and a midpoint rule down a column:
    no bias towards the inside or the outside (a rasteriser that fills the pixels an edge
    touches makes objects about a sub-pixel larger).

    Args:
      outline_px: (N, 2) points (column, row) of the closed outline, in order; pixel
        (c, r) covers [c - 0.5, c + 0.5] x [r - 0.5, r + 0.5].
      shape: (H, W) of the frame.
      supersample: sub-rows per pixel row.

    Returns:
      (H, W) float32 coverage in [0, 1].

    >>> c = coverage([[0.5, 0.5], [2.5, 0.5], [2.5, 2.5], [0.5, 2.5]], (4, 4))
    >>> c[1:3, 1:3].tolist(), float(c.sum())
    ([[1.0, 1.0], [1.0, 1.0]], 4.0)
    """
    h, w = shape
    p = np.asarray(outline_px, np.float64)
    a, b = p, np.roll(p, -1, axis=0)
    ys = (np.arange(h * supersample) + 0.5) / supersample - 0.5  # sub-row centres
    lo, hi = np.minimum(a[:, 1], b[:, 1]), np.maximum(a[:, 1], b[:, 1])
    crosses = (ys[:, None] >= lo[None]) & (ys[:, None] < hi[None])  # (rows, edges), half-open
    dy = np.where(b[:, 1] != a[:, 1], b[:, 1] - a[:, 1], 1.0)
    x = a[None, :, 0] + (ys[:, None] - a[None, :, 1]) * ((b[:, 0] - a[:, 0]) / dy)[None]
    x = np.sort(np.where(crosses, x, np.inf), axis=1)
    cols = np.arange(w)
    out = np.zeros((h * supersample, w))
    for k in range(0, x.shape[1] - 1, 2):  # the inside intervals [x_k, x_k+1], even-odd
        start, end = x[:, k : k + 1], x[:, k + 1 : k + 2]
        ok = np.isfinite(end)
        overlap = np.minimum(np.where(ok, end, 0.0), cols + 0.5) - np.maximum(np.where(ok, start, 0.0), cols - 0.5)
        out += np.where(ok, np.clip(overlap, 0.0, 1.0), 0.0)
        if not ok.any():
            break
    return out.reshape(h, supersample, w).mean(axis=1).astype(np.float32)


def render_outline(outline_px, background: np.ndarray, *, object_grey: float = 45.0, blur: float = 0.8,
                   noise: float = 5.0, rng: np.random.Generator | None = None, supersample: int = 8) -> np.ndarray:
    """A grey camera frame of a uniform object with the given outline.

    Args:
      outline_px: (N, 2) points (column, row) of the object's closed outline.
      background: (H, W) grey levels of the empty scene (e.g. :func:`lit_background`).
      object_grey: the object's grey level.
      blur: Gaussian blur sigma in pixels (0: none), the optics.
      noise: Gaussian sensor noise sigma in grey levels (0: none).
      rng: the noise generator (default a fresh unseeded one).
      supersample: the anti-aliasing factor of :func:`coverage`.

    Returns:
      (H, W) uint8 frame.
    """
    cover = coverage(outline_px, background.shape, supersample)
    img = background * (1 - cover) + object_grey * cover
    if blur > 0:
        img = cv2.GaussianBlur(img.astype(np.float32), (0, 0), blur)
    if noise > 0:
        rng = np.random.default_rng() if rng is None else rng
        img = img + rng.normal(0.0, noise, img.shape)
    return np.clip(np.rint(img), 0, 255).astype(np.uint8)


class DeformingBlob(NamedTuple):
    """A slowly deforming blob: r(theta, t) = R (1 + sum_k a_k(t) cos(k theta + phi_k + w_k t))
    for k = 2..5, with amplitudes that drift, a pseudopod that grows and retracts once per
    ``period`` frames, and a centre that wanders a little.

    Fields:
      size: the side of the square frame in pixels (R = 0.27 size).
      period: frames of one pseudopod cycle.
      a0: (4,) base amplitudes of the harmonics k = 2..5.
      w: (4,) their angular speeds (rad per frame).
      phi0: (4,) their phases.
    """

    size: int
    period: int
    a0: np.ndarray
    w: np.ndarray
    phi0: np.ndarray

    #: The harmonics k of the outline and its number of points.
    HARMONICS = np.arange(2, 6)
    POINTS = 240

    @classmethod
    def random(cls, rng: np.random.Generator, size: int = 100, period: int = 40) -> "DeformingBlob":
        """A blob with random harmonics drawn from ``rng``."""
        k = len(cls.HARMONICS)
        a0 = rng.uniform(0.03, 0.10, k)
        w = rng.uniform(0.02, 0.06, k) * rng.choice([-1, 1], k)
        phi0 = rng.uniform(0, 2 * np.pi, k)
        return cls(size, period, a0, w, phi0)

    def outline(self, t: int) -> np.ndarray:
        """The outline at frame ``t``: (POINTS, 2) pixel points (column, row)."""
        ks, size = self.HARMONICS, self.size
        theta = np.linspace(0, 2 * np.pi, self.POINTS, endpoint=False)
        amp = self.a0 * (1.0 + 0.5 * np.sin(0.05 * t + self.phi0))
        r = 1.0 + np.sum(amp[:, None] * np.cos(ks[:, None] * theta[None] + self.phi0[:, None] + self.w[:, None] * t),
                         0)
        pod = 0.22 * (0.5 - 0.5 * np.cos(2 * np.pi * t / self.period))
        r += pod * np.exp(-((np.angle(np.exp(1j * (theta - 0.6 - 0.01 * t)))) / 0.35) ** 2)
        radius = 0.27 * size * r
        cx = 0.5 * size + 0.04 * size * np.sin(0.03 * t)
        cy = 0.5 * size + 0.03 * size * np.cos(0.025 * t)
        return np.stack([cx + radius * np.cos(theta), cy + radius * np.sin(theta)], 1)


def iter_demo_frames(n: int = 60, *, size: int = 100, seed: int = 0, noise: float = 5.0,
                     blur: float = 0.8) -> Iterator[np.ndarray]:
    """Stream the frames of :func:`render_demo_frames` one at a time (bounded memory).

    Args:
      n, size, seed, noise, blur: as in :func:`render_demo_frames`.

    Returns:
      An iterator of (size, size) uint8 frames.
    """
    rng = np.random.default_rng(seed)
    blob = DeformingBlob.random(rng, size, period=max(n, 40))
    background = lit_background((size, size))
    for t in range(n):
        yield render_outline(blob.outline(t), background, blur=blur, noise=noise, rng=rng)


def render_demo_frames(n: int = 60, *, size: int = 100, seed: int = 0, noise: float = 5.0,
                       blur: float = 0.8) -> np.ndarray:
    """A slowly deforming dark blob on a light background, as a grey camera would see it.

    The outline is a :class:`DeformingBlob` whose pseudopod grows and retracts once over
    the n frames (at least 40), rendered with :func:`render_outline`: a dark object of
    grey ~45 on a lit background of ~200, soft edges, blur and Gaussian sensor noise.
    About 1 px per mm at the default size (the paper's 100x100 camera).

    Args:
      n: frames.
      size: the frame's side in pixels.
      seed: the noise and shape seed.
      noise: sensor noise sigma in grey levels.
      blur: Gaussian blur sigma in pixels (0: none).

    Returns:
      (n, size, size) uint8 frames.

    >>> render_demo_frames(2, size=64).shape
    (2, 64, 64)
    """
    return np.stack(list(iter_demo_frames(n, size=size, seed=seed, noise=noise, blur=blur)))


def render_growing_frames(n: int = 60, *, size: int = 200, scale: tuple[float, float] = (0.4, 1.2), seed: int = 0,
                          noise: float = 5.0, blur: float = 0.8) -> np.ndarray:
    """The demo's deforming blob growing steadily from ``scale[0]`` to ``scale[1]`` times its
    size over the n frames (about the centre): a boundary that passes through several
    buckets, as an object coming closer to the camera.

    Args:
      n: frames.
      size: the frame's side in pixels.
      scale: the blob's size at the first and at the last frame (1: the demo's, R = 0.27 size).
      seed, noise, blur: as in :func:`render_demo_frames`.

    Returns:
      (n, size, size) uint8 frames.

    >>> render_growing_frames(2, size=64).shape
    (2, 64, 64)
    """
    rng = np.random.default_rng(seed)
    blob = DeformingBlob.random(rng, size, period=max(n, 40))
    background = lit_background((size, size))
    centre = np.array([0.5 * size, 0.5 * size])
    frames = []
    for t in range(n):
        grow = scale[0] + (scale[1] - scale[0]) * t / max(n - 1, 1)
        frames.append(render_outline(centre + grow * (blob.outline(t) - centre), background, blur=blur, noise=noise,
                                     rng=rng))
    return np.stack(frames)
