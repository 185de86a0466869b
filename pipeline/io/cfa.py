"""Colour of camera frames: RGB to luminance, and Bayer mosaics of raw frames demosaiced to luminance.

:func:`luminance` converts RGB with the Rec. 601 weights, ``0.299 R + 0.587 G + 0.114 B``; every
source of colour frames (videos, image folders, colour MRAW and cine files) uses it.

A colour sensor records one colour per pixel through a 2x2 Bayer mosaic named by its top-left
four pixels, row by row (``"RGGB"``: red at (0, 0), green at (0, 1) and (1, 0), blue at (1, 1)).
OpenCV's edge-aware bilinear demosaicing (``cv2.cvtColor`` with ``COLOR_Bayer<PATTERN>2RGB``) fills
in the two missing colours of every pixel; the result is converted by :func:`luminance`.
"""

from __future__ import annotations

import numpy as np

from vibrotrack.pipeline.errors import InputError

__all__ = ["BAYER_PATTERNS", "luminance", "check_pattern", "demosaic_luminance", "mosaic"]

BAYER_PATTERNS = ("RGGB", "BGGR", "GRBG", "GBRG")
_LUMA = np.array([0.299, 0.587, 0.114], dtype=np.float32)


def luminance(rgb):
    """``(..., 3)`` RGB (channel order R, G, B) to float32 luminance ``(...)``, Rec. 601 weights."""
    return (np.asarray(rgb).astype(np.float32) @ _LUMA).astype(np.float32)


def check_pattern(pattern, what):
    """``pattern`` upper-cased if it is one of :data:`BAYER_PATTERNS`, else an InputError naming ``what``."""
    p = str(pattern).strip().upper()
    if p not in BAYER_PATTERNS:
        raise InputError(f"{what}: Bayer pattern {pattern!r}; expected one of {', '.join(BAYER_PATTERNS)}")
    return p


def demosaic_luminance(raw, pattern):
    """Demosaic raw mosaic frames and convert them to luminance.

    Parameters
    ----------
    raw : ndarray (T, H, W), uint8 or uint16
        Raw sensor values, one colour per pixel.
    pattern : str
        One of :data:`BAYER_PATTERNS`.

    Returns
    -------
    ndarray (T, H, W), float32
        ``0.299 R + 0.587 G + 0.114 B`` in the raw values' units.
    """
    import cv2

    code = getattr(cv2, f"COLOR_Bayer{pattern}2RGB")
    raw = np.ascontiguousarray(raw)
    out = np.empty(raw.shape, dtype=np.float32)
    for t in range(raw.shape[0]):
        out[t] = luminance(cv2.cvtColor(raw[t], code))
    return out


def mosaic(rgb, pattern):
    """Sample ``(..., H, W, 3)`` RGB frames through a Bayer mosaic: ``(..., H, W)`` raw values.

    The inverse of demosaicing where colours vary slowly; writers of synthetic raw recordings use it.
    """
    rgb = np.asarray(rgb)
    raw = np.empty(rgb.shape[:-1], dtype=rgb.dtype)
    for k, (dy, dx) in enumerate(((0, 0), (0, 1), (1, 0), (1, 1))):
        c = "RGB".index(pattern[k])
        raw[..., dy::2, dx::2] = rgb[..., dy::2, dx::2, c]
    return raw
