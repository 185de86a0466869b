"""The contract of the vibration-feature kernels and their twins (docs/method.md §1).

Both the Taichi kernels (:mod:`.iir`, :mod:`.window`, :mod:`.feature`) and their NumPy/SciPy twins
(:mod:`.reference`) import this module; they never import each other. It holds what the two must
agree on and that is not the computation itself: input checks, result types, warm-up rules and the
assembly of a :class:`FeatureResult` from a per-pixel mask.

Conventions
-----------
* Time is axis 0. Frames are ``(T, H, W)`` uint8, uint16 or float32.
* ``sosfilt_frames`` follows ``scipy.signal.sosfilt``: ``zi=None`` is a zero state; ``zi``/``zf``
  have shape ``(n_sections, H, W, 2)``.
* Moving windows cover the trailing ``n`` frames ``(t-n, t]``. With ``state=None`` the history
  before the first frame is taken as copies of the first frame (``scipy.ndimage`` ``mode="nearest"``),
  so a window never averages over made-up zeros. The returned state carries the stream on, so a
  stream cut anywhere gives the one-pass result.
* :class:`FeatureStream` (the base of both ``VibrationFeature`` twins) starts the filter in the
  steady state of the first frame and the windows filled with the first frame's values; the first
  :func:`warmup_frames` frames are reported invalid and empty.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
import scipy.signal as signal

from .._validate import (
    as_frames,
    check_finite_scalar,
    check_frame_size,
    check_sos,
    check_state_shape,
    check_stream_dtype,
    check_window,
)

__all__ = [
    "FeatureResult",
    "FeatureStream",
    "check_feature_args",
    "check_zi",
    "feature_from_averages",
    "maps_wanted",
    "reduce_mask",
    "settling_frames",
    "warmup_frames",
]


# --------------------------------------------------------------------------- IIR
def check_zi(zi, n_sections, H, W, name="zi"):
    """A filter state: a finite float ndarray of shape ``(n_sections, H, W, 2)``; returned as is."""
    if not isinstance(zi, np.ndarray):
        raise TypeError(f"{name} must be a NumPy array of shape {(n_sections, H, W, 2)}; got {type(zi).__name__}")
    check_state_shape(name, zi.shape, (n_sections, H, W, 2))
    if not np.issubdtype(zi.dtype, np.floating) or not np.isfinite(zi).all():
        raise ValueError(f"{name} must be finite floats; got dtype {zi.dtype} with non-finite values"
                         if np.issubdtype(zi.dtype, np.floating) else f"{name} must be float; got dtype {zi.dtype}")
    return zi


def settling_frames(sos, energy=0.99):
    """Frames until the filter's impulse response has delivered ``energy`` of its total energy.

    A vibration that starts with the recording needs this long before the band-pass output has
    grown to its steady amplitude; ``VibrationFeature`` adds it to the warm-up.

    Parameters
    ----------
    sos : array_like, shape (n_sections, 6)
    energy : float
        Fraction in (0, 1).

    Returns
    -------
    int
    """
    sos = check_sos(sos)
    check_finite_scalar(energy, "energy", 0.0, 1.0)
    length = 256
    while True:
        x = np.zeros(length)
        x[0] = 1.0
        h = signal.sosfilt(sos, x)
        h2 = np.cumsum(h ** 2)
        total = h2[-1]
        tail = h[-length // 8:]
        if total == 0:
            return 0
        # the response must have died out within the computed length for `total` to be the total
        if np.sum(tail ** 2) < 1e-12 * total or length >= 1 << 22:
            return int(np.searchsorted(h2, energy * total) + 1)
        length *= 4


# --------------------------------------------------------------------------- fused feature
@dataclass
class FeatureResult:
    """Per-frame output of ``VibrationFeature`` for one chunk of ``T`` frames.

    Attributes
    ----------
    frame : ndarray (T,), int64
        Index of each frame since the start of the stream.
    count : ndarray (T,), int64
        Number of vibration pixels (0 on invalid frames).
    cx, cy : ndarray (T,), float64
        Centroid of the vibration pixels, x = column, y = row, pixel centres at integers;
        -1 where ``count == 0``.
    x0, y0, x1, y1 : ndarray (T,), int32
        Inclusive bounding box (min/max column and row); -1 where ``count == 0``.
    valid : ndarray (T,), bool
        False during warm-up (see :func:`warmup_frames`); such frames report no detection.
    maps : dict
        ``{frame: {"K", "G", "ratio", "V"}}`` maps ``(H, W)`` (float32, float32, float32, bool)
        for the frames asked for with ``maps=``.
    """

    frame: np.ndarray
    count: np.ndarray
    cx: np.ndarray
    cy: np.ndarray
    x0: np.ndarray
    y0: np.ndarray
    x1: np.ndarray
    y1: np.ndarray
    valid: np.ndarray
    maps: dict = field(default_factory=dict)

    def __len__(self):
        return len(self.frame)


def warmup_frames(n0, nf, settle):
    """Frames at the start of a stream that are reported invalid: ``n0 + nf - 1 + settle``."""
    return int(n0) + int(nf) - 1 + int(settle)


def check_feature_args(sos, frame_shape, n0, nf, theta1, theta2, settle):
    """The checked parameters of ``VibrationFeature``: ``(sos, (H, W), n0, nf, theta1, theta2, settle)``."""
    sos = check_sos(sos)
    if (not isinstance(frame_shape, (tuple, list)) or len(frame_shape) != 2
            or not all(isinstance(s, (int, np.integer)) and s >= 1 for s in frame_shape)):
        raise ValueError(f"frame_shape must be (H, W) with H, W >= 1; got {frame_shape!r}")
    n0 = check_window(n0, "n0")
    nf = check_window(nf, "nf")
    theta1 = check_finite_scalar(theta1, "theta1", lo=0.0)
    theta2 = check_finite_scalar(theta2, "theta2", lo=0.0)
    settle = settling_frames(sos) if settle is None else check_window(settle + 1, "settle + 1") - 1
    return sos, (int(frame_shape[0]), int(frame_shape[1])), n0, nf, theta1, theta2, settle


def maps_wanted(maps, first, T):
    """Chunk positions (0 .. T-1) of the stream frames ``maps`` asks for, for a chunk starting at ``first``."""
    if maps is None:
        return []
    if isinstance(maps, str) and maps == "all":
        return list(range(T))
    want = sorted({int(m) for m in np.atleast_1d(maps)})
    return [m - first for m in want if first <= m < first + T]


def reduce_mask(V):
    """Per-frame count, centroid and inclusive box of a boolean stack ``(T, H, W)``.

    Sums are taken in integers, so the centroid is exact (the kernels do the same with integer
    atomics).
    """
    T, H, W = V.shape
    count = V.sum(axis=(1, 2), dtype=np.int64)
    ys = np.arange(H, dtype=np.int64)
    xs = np.arange(W, dtype=np.int64)
    sx = (V.sum(axis=1, dtype=np.int64) * xs).sum(axis=1)
    sy = (V.sum(axis=2, dtype=np.int64) * ys).sum(axis=1)
    has = count > 0
    safe = np.maximum(count, 1)
    cx = np.where(has, sx / safe, -1.0)
    cy = np.where(has, sy / safe, -1.0)
    anyx = V.any(axis=1)
    anyy = V.any(axis=2)
    x0 = np.where(has, np.argmax(anyx, axis=1), -1).astype(np.int32)
    x1 = np.where(has, W - 1 - np.argmax(anyx[:, ::-1], axis=1), -1).astype(np.int32)
    y0 = np.where(has, np.argmax(anyy, axis=1), -1).astype(np.int32)
    y1 = np.where(has, H - 1 - np.argmax(anyy[:, ::-1], axis=1), -1).astype(np.int32)
    return count, cx, cy, x0, y0, x1, y1


def feature_from_averages(K, G, first, warmup, theta1, theta2, maps=None):
    """Steps 4-5 of the feature: threshold the averaged amplitudes and reduce each frame.

    Parameters
    ----------
    K, G : ndarray, shape (T, H, W), float32
        Trailing means of the raw and band-passed amplitudes for frames ``first .. first+T-1``.
    first : int
        Stream index of the first frame.
    warmup : int
        Frames before this stream index are invalid and report nothing.
    theta1, theta2 : float
    maps : iterable of int or "all", optional
        Stream frame indices whose maps to return.

    Returns
    -------
    FeatureResult
    """
    T = K.shape[0]
    ratio = np.where(K > 0, G / np.where(K > 0, K, 1), 0).astype(np.float32)
    idx = first + np.arange(T, dtype=np.int64)
    valid = idx >= warmup
    V = (K > np.float32(theta1)) & (ratio > np.float32(theta2)) & valid[:, None, None]
    count, cx, cy, x0, y0, x1, y1 = reduce_mask(V)
    maps_out = {int(first + i): {"K": K[i], "G": G[i], "ratio": ratio[i], "V": V[i]}
                for i in maps_wanted(maps, first, T)}
    return FeatureResult(idx, count, cx, cy, x0, y0, x1, y1, valid, maps_out)


class FeatureStream:
    """Parameters, warm-up and chunk checks shared by both ``VibrationFeature`` twins.

    The parameters are those of ``VibrationFeature`` (checked by :func:`check_feature_args`);
    ``warmup`` is :func:`warmup_frames` of ``n0``, ``nf`` and ``settle``; ``frames_seen`` counts the
    frames of the stream so far.
    """

    def __init__(self, sos, frame_shape, n0, nf, theta1, theta2, *, settle=None):
        (self.sos, self.frame_shape, self.n0, self.nf,
         self.theta1, self.theta2, self.settle) = check_feature_args(sos, frame_shape, n0, nf, theta1, theta2, settle)
        self.warmup = warmup_frames(self.n0, self.nf, self.settle)
        self.reset()

    def reset(self):
        """Forget the stream: the next chunk starts a new one."""
        self.frames_seen = 0

    def _check_chunk(self, frames):
        """The next chunk, checked: ``(T, H, W)`` of ``frame_shape``, of the stream's dtype."""
        frames = as_frames(frames)
        check_frame_size(frames, self.frame_shape)
        check_stream_dtype(frames, self._stream_dtype if self.frames_seen else None)
        self._stream_dtype = frames.dtype
        return frames
