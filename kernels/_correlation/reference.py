"""NumPy/OpenCV twins of the correlation-surface kernels (same signatures, same contracts).

They define what the Taichi kernels in :mod:`vibrotrack.kernels` compute (docs/method.md §2.1-2.2)
and are the reference in the tests. The contract both sides follow is in :mod:`.contract`.
"""

from __future__ import annotations

import cv2
import numpy as np

from .contract import (
    ZERO_VARIANCE_RTOL,
    MatcherBase,
    SurfaceStats,
    check_match_inputs,
    check_method,
    check_region,
    check_surface,
)

__all__ = [
    "ZERO_VARIANCE_RTOL",
    "SurfaceStats",
    "match_template",
    "surface_stats",
    "TemplateMatcher",
]


# --------------------------------------------------------------------------- surfaces
def _box_sums(plane, h, w):
    """float64 window sums of ``plane`` and of its square, for every top-left, from integral images."""
    p = plane.astype(np.float64)
    out = []
    for q in (p, p * p):
        ii = np.zeros((q.shape[0] + 1, q.shape[1] + 1))
        ii[1:, 1:] = q.cumsum(0).cumsum(1)
        out.append(ii[h:, w:] - ii[:-h, w:] - ii[h:, :-w] + ii[:-h, :-w])
    return out


def _plane_surface(plane, tplane):
    """One channel: OpenCV's TM_CCOEFF_NORMED with the zero-variance rule and clipping."""
    h, w = tplane.shape
    n = h * w
    t = tplane.astype(np.float64)
    t_var = ((t - t.mean()) ** 2).sum()
    if t_var <= ZERO_VARIANCE_RTOL * (t * t).sum():
        return np.zeros((plane.shape[0] - h + 1, plane.shape[1] - w + 1), np.float64)
    # OpenCV's float32 numerator cancels catastrophically on bright uint16 or float data (it
    # correlates raw values and subtracts S1 * mean_R afterwards); the score does not change when
    # a constant is subtracted from image and template, so hand it both minus the template mean.
    offset = t.mean()
    s = cv2.matchTemplate((plane.astype(np.float64) - offset).astype(np.float32),
                          (t - offset).astype(np.float32), cv2.TM_CCOEFF_NORMED).astype(np.float64)
    s1, s2 = _box_sums(plane, h, w)
    w_var = s2 - s1 * s1 / n
    s[w_var <= ZERO_VARIANCE_RTOL * s2] = 0.0
    return np.clip(np.nan_to_num(s, nan=0.0, posinf=0.0, neginf=0.0), -1.0, 1.0)


def _frame_surface(frame, template):
    if template.ndim == 2:
        return _plane_surface(frame, template)
    return sum(_plane_surface(frame[..., c], template[..., c]) for c in range(3)) / 3.0


def match_template(image, template, *, method="auto"):
    """Zero-mean normalised cross-correlation surface (OpenCV ``TM_CCOEFF_NORMED``).

    Parameters
    ----------
    image : ndarray, shape (H, W), (H, W, 3), (T, H, W) or (T, H, W, 3)
        uint8, uint16 or float32; the template's number of dimensions tells a gray batch from a
        colour image (see the module notes).
    template : ndarray, shape (h, w) or (h, w, 3)
        uint8, uint16 or float32, ``h <= H``, ``w <= W``.
    method : {"auto", "direct", "fft"}
        How the kernel computes the numerator; accepted and ignored here (OpenCV does it).

    Returns
    -------
    ndarray, float32, shape (H - h + 1, W - w + 1) or (T, H - h + 1, W - w + 1)
        Scores in [-1, 1]; 0 where the window or the template has zero variance.
    """
    batched, T, H, W, C = check_match_inputs(image, template)
    check_method(method)
    frames = image if batched else image[None]
    out = np.stack([_frame_surface(f, template) for f in frames]).astype(np.float32)
    return out if batched else out[0]


# --------------------------------------------------------------------------- statistics
def surface_stats(surface, region=None):
    """Maximum, argmax (``cv2.minMaxLoc`` ties), mean and standard deviation of a surface.

    Parameters
    ----------
    surface : ndarray, shape (sh, sw) or (T, sh, sw)
    region : (x, y, w, h), optional
        Restrict the maximum to top-left positions in this rectangle, clipped to the surface.

    Returns
    -------
    SurfaceStats
    """
    batched = check_surface(surface)
    s = surface if batched else surface[None]
    x0, y0, x1, y1 = check_region(region, s.shape[1], s.shape[2])
    mx, xs, ys, means, stds = [], [], [], [], []
    for plane in s:
        sub = np.ascontiguousarray(plane[y0:y1, x0:x1], dtype=np.float32)
        _, vmax, _, loc = cv2.minMaxLoc(sub)
        mx.append(vmax)
        xs.append(loc[0] + x0)
        ys.append(loc[1] + y0)
        p = plane.astype(np.float64)
        means.append(p.mean())
        stds.append(p.std())
    if batched:
        return SurfaceStats(np.array(mx, np.float32), np.array(xs, np.int64), np.array(ys, np.int64),
                            np.array(means), np.array(stds))
    return SurfaceStats(float(mx[0]), int(xs[0]), int(ys[0]), float(means[0]), float(stds[0]))


class TemplateMatcher(MatcherBase):
    """A template prepared for matching against image after image of one shape.

    Parameters
    ----------
    template : ndarray, shape (h, w) or (h, w, 3)
    image_shape : tuple
        Shape of one image, ``(H, W)`` or ``(H, W, 3)`` (a batch's shape is accepted too).
    method : {"auto", "direct", "fft"}
    """

    def __init__(self, template, image_shape, *, method="auto"):
        super().__init__(template, image_shape, method)
        self.method = method

    def surface(self, image):
        """Surface of one image ``(sh, sw)`` or of a batch ``(T, sh, sw)``, float32."""
        self._check(image)
        return match_template(image, self.template)

    def stats(self, image, region=None):
        """``(surface, SurfaceStats)`` for one image or a batch."""
        s = self.surface(image)
        return s, surface_stats(s, region)
