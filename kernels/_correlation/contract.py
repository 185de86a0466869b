"""The contract of the correlation-surface kernels and their twins (docs/method.md §2.1-2.2).

Both the Taichi kernels (:mod:`.matcher` and the modules it launches) and their NumPy/OpenCV twins
(:mod:`.reference`) import this module; they never import each other. It holds the input checks,
the result type :class:`SurfaceStats` and :class:`MatcherBase`, the template and shape handling
both ``TemplateMatcher`` twins share.

Contract
--------
* ``match_template(image, template)`` is OpenCV's ``TM_CCOEFF_NORMED``: at every top-left ``(x, y)``
  with the ``h x w`` window inside the image,
  ``s = sum (I - mean_I)(R - mean_R) / sqrt(sum (I - mean_I)^2 * sum (R - mean_R)^2)``.
  The surface is float32 of shape ``(H - h + 1, W - w + 1)``.
* Colour: image ``(H, W, 3)`` with a template ``(h, w, 3)``; the surface is the mean of the three
  per-channel surfaces (docs/method.md §2.1; OpenCV itself would pool the channels into one score).
* The template's number of dimensions says what the image is: with a gray ``(h, w)`` template an
  image is ``(H, W)`` or a batch ``(T, H, W)``; with a colour template it is ``(H, W, 3)`` or a
  batch ``(T, H, W, 3)``. A batch gives ``(T, H - h + 1, W - w + 1)``.
* dtypes uint8, uint16 or float32 (image and template may differ); values must be finite.
* Zero variance: a window or template whose variance is "zero" scores 0 (never NaN, and not
  OpenCV's 1 for a constant template). "Zero" is decided relative to the magnitudes, because a
  variance from sums is only known to the rounding of the sums: a window (or the template) counts
  as constant when ``sum (I - mean)^2 <= ZERO_VARIANCE_RTOL * sum I^2`` (``ZERO_VARIANCE_RTOL =
  1e-12``; sums in float64 or exact integers), which is far above float64 rounding and far below any
  variance whose score a float32 numerator can resolve. In colour each channel is decided on its
  own (a constant channel contributes 0 to the mean).
* The reference twin computes the scores with OpenCV, from image and template both minus the template's mean (the same
  scores mathematically; without it OpenCV's float32 numerator is off by up to ~1e-3 on bright
  uint16 frames, where it correlates raw values).
* Every score lies in ``[-1, 1]`` (rounding can overshoot 1 by ~1e-7, the kernels clip to [-1, 1]).
* ``surface_stats`` gives the maximum, its position ``x`` (column) and ``y`` (row) with ties broken
  like ``cv2.minMaxLoc`` (the first maximum in row-major order), and the mean and the (population,
  ``ddof=0``) standard deviation of the whole surface.
"""

from __future__ import annotations

import numbers
from dataclasses import dataclass

import numpy as np

from .._validate import FRAME_DTYPES

__all__ = [
    "ZERO_VARIANCE_RTOL",
    "METHODS",
    "SurfaceStats",
    "MatcherBase",
    "check_image_shape",
    "check_match_inputs",
    "check_method",
    "check_region",
    "check_surface",
    "check_template",
    "check_template_update",
]

#: A window/template is constant when its variance sum is <= this times its sum of squares.
ZERO_VARIANCE_RTOL = 1e-12
#: Numerator paths of ``match_template`` and ``TemplateMatcher`` (``"auto"``: the cheaper one).
METHODS = ("auto", "direct", "fft")

_DTYPE_NAMES = "uint8, uint16 or float32"


# --------------------------------------------------------------------------- input checks
def _check_array(a, name):
    if not isinstance(a, np.ndarray):
        raise TypeError(f"{name} must be a NumPy array; got {type(a).__name__}")
    if a.dtype not in FRAME_DTYPES:
        raise TypeError(f"{name} must have dtype {_DTYPE_NAMES}; got {a.dtype}")
    if a.size == 0:
        raise ValueError(f"{name} must not be empty; got shape {a.shape}")
    if a.dtype == np.float32 and not np.isfinite(a).all():
        bad = tuple(int(i) for i in np.argwhere(~np.isfinite(a))[0])
        raise ValueError(f"{name} must be finite; found {a[bad]} at index {bad}")


def check_template(template):
    """Check a template: ``(h, w)`` gray or ``(h, w, 3)`` colour, uint8/uint16/float32, finite.

    Returns
    -------
    int
        Channels (1 or 3).
    """
    _check_array(template, "template")
    if template.ndim == 2:
        return 1
    if template.ndim == 3 and template.shape[2] == 3:
        return 3
    raise ValueError(f"template must be (h, w) gray or (h, w, 3) colour; got shape {template.shape}")


def check_template_update(template, current):
    """Check a template that replaces ``current`` (``set_template``): valid, and of its shape."""
    check_template(template)
    if template.shape != current.shape:
        raise ValueError(f"template must have the shape of the current one, {current.shape}; got {template.shape}")


def check_image_shape(shape, tshape, name="image"):
    """Check an image/batch shape against a template shape.

    Returns
    -------
    (batched, T, H, W, C) : (bool, int, int, int, int)
    """
    shape = tuple(int(s) for s in shape)
    C = 3 if len(tshape) == 3 else 1
    nd = len(shape)
    if C == 1:
        if nd == 3 and shape[2] == 3 and shape[1] > 3:
            raise ValueError(f"channel mismatch: {name} of shape {shape} looks like (H, W, 3) colour but the "
                             f"template is gray {tuple(tshape)}; pass a (h, w, 3) template or a gray image")
        if nd not in (2, 3):
            raise ValueError(f"with a gray (h, w) template, {name} must be (H, W) or a batch (T, H, W); "
                             f"got {nd}-D shape {shape}")
        batched = nd == 3
    else:
        if nd not in (3, 4) or shape[-1] != 3:
            raise ValueError(f"channel mismatch: with a colour (h, w, 3) template, {name} must be (H, W, 3) or a "
                             f"batch (T, H, W, 3); got shape {shape}")
        batched = nd == 4
    T = shape[0] if batched else 1
    H, W = (shape[1], shape[2]) if batched else (shape[0], shape[1])
    if T == 0 or H == 0 or W == 0:
        raise ValueError(f"{name} must not be empty; got shape {shape}")
    h, w = int(tshape[0]), int(tshape[1])
    if h > H or w > W:
        raise ValueError(f"template ({h}x{w}, rows x columns) is larger than the {name} ({H}x{W}); "
                         "it must fit inside it")
    return batched, T, H, W, C


def check_match_inputs(image, template):
    """Validate ``match_template`` inputs (shared by the kernels and the references).

    Returns
    -------
    (batched, T, H, W, C) : (bool, int, int, int, int)
    """
    check_template(template)
    if not isinstance(image, np.ndarray):
        raise TypeError(f"image must be a NumPy array; got {type(image).__name__}")
    if image.dtype not in FRAME_DTYPES:
        raise TypeError(f"image must have dtype {_DTYPE_NAMES}; got {image.dtype}")
    if image.size == 0:
        raise ValueError(f"image must not be empty; got shape {image.shape}")
    out = check_image_shape(image.shape, template.shape)
    if image.dtype == np.float32 and not np.isfinite(image).all():
        bad = tuple(int(i) for i in np.argwhere(~np.isfinite(image))[0])
        raise ValueError(f"image must be finite; found {image[bad]} at index {bad}")
    return out


def check_region(region, sh, sw):
    """Clip ``region = (x, y, w, h)`` (top-left positions) to a ``(sh, sw)`` surface.

    Returns
    -------
    (x0, y0, x1, y1) : ints, half-open, non-empty
    """
    if region is None:
        return 0, 0, sw, sh
    try:
        vals = [v for v in region]
    except TypeError:
        raise TypeError(f"region must be (x, y, w, h) integers; got {region!r}")
    if len(vals) != 4 or not all(isinstance(v, numbers.Integral) and not isinstance(v, bool) for v in vals):
        raise TypeError(f"region must be (x, y, w, h) integers; got {region!r}")
    x, y, w, h = (int(v) for v in vals)
    if w < 1 or h < 1:
        raise ValueError(f"region width and height must be >= 1; got {region!r}")
    x0, y0 = max(x, 0), max(y, 0)
    x1, y1 = min(x + w, sw), min(y + h, sh)
    if x0 >= x1 or y0 >= y1:
        raise ValueError(f"region {tuple(vals)} does not overlap the {sh}x{sw} surface (rows x columns)")
    return x0, y0, x1, y1


def check_method(method):
    """``method`` must be one of :data:`METHODS`."""
    if method not in METHODS:
        raise ValueError(f"method must be 'auto', 'direct' or 'fft'; got {method!r}")


@dataclass
class SurfaceStats:
    """Statistics of a correlation surface (docs/method.md §2.2, §2.4).

    Scalars for one surface; arrays of shape ``(T,)`` for a batch.

    Attributes
    ----------
    max : float or ndarray
        Largest score (within ``region`` where given).
    x, y : int or ndarray
        Column and row of that score (the box's top-left), first in row-major order on ties.
    mean, std : float or ndarray
        Mean and population standard deviation of all scores of the surface (never restricted).
    """

    max: object
    x: object
    y: object
    mean: object
    std: object


def check_surface(surface):
    """A surface ``(sh, sw)`` or a batch ``(T, sh, sw)`` of finite floats; returns float32 (T, sh, sw)."""
    if not isinstance(surface, np.ndarray):
        raise TypeError(f"surface must be a NumPy array; got {type(surface).__name__}")
    if surface.ndim not in (2, 3):
        raise ValueError(f"surface must be (sh, sw) or a batch (T, sh, sw); got shape {surface.shape}")
    if not np.issubdtype(surface.dtype, np.floating):
        raise TypeError(f"surface must be float32 or float64; got {surface.dtype}")
    if surface.size == 0:
        raise ValueError(f"surface must not be empty; got shape {surface.shape}")
    if not np.isfinite(surface).all():
        raise ValueError("surface must be finite; it contains NaN or inf")
    return surface.ndim == 3


class MatcherBase:
    """Template and shape handling shared by both ``TemplateMatcher`` twins (no computation).

    Parameters
    ----------
    template : ndarray, shape (h, w) or (h, w, 3)
        uint8, uint16 or float32, finite; kept as a copy in ``.template``.
    image_shape : tuple
        Shape of one image, ``(H, W)`` or ``(H, W, 3)`` (a batch's shape is accepted too).
    method : {"auto", "direct", "fft"}

    Attributes
    ----------
    image_shape : tuple
        ``(H, W)`` or ``(H, W, 3)``.
    surface_shape : (int, int)
        ``(H - h + 1, W - w + 1)``.
    """

    def __init__(self, template, image_shape, method):
        check_template(template)
        check_method(method)
        try:
            image_shape = tuple(int(s) for s in image_shape)
        except TypeError:
            raise TypeError(f"image_shape must be a tuple of ints; got {image_shape!r}")
        _, _, H, W, C = check_image_shape(image_shape, template.shape, name="image_shape")
        self.template = np.array(template)
        self.image_shape = (H, W) if C == 1 else (H, W, 3)
        self.surface_shape = (H - template.shape[0] + 1, W - template.shape[1] + 1)

    def set_template(self, template):
        """Replace the template by another of the same shape."""
        check_template_update(template, self.template)
        self.template = np.array(template)

    def _check(self, image):
        """Check an image or batch against the template and ``image_shape``: ``(batched, T)``."""
        batched, T, H, W, C = check_match_inputs(image, self.template)
        got = (H, W) if C == 1 else (H, W, 3)
        if got != self.image_shape:
            raise ValueError(f"image must have shape {self.image_shape} (or a batch of them), as given to "
                             f"TemplateMatcher; got {image.shape}")
        return batched, T
