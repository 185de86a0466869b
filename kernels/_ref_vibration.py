"""NumPy/SciPy twins of the vibration-feature kernels (same signatures, same contracts).

They define what the Taichi kernels compute; the tests compare the kernels against them. They are
written for clarity, in float64, on top of ``scipy.signal`` and ``scipy.ndimage``.

Contracts shared with the kernels
---------------------------------
* Time is axis 0. Frames are ``(T, H, W)`` uint8, uint16 or float32.
* ``sosfilt_frames`` follows ``scipy.signal.sosfilt``: ``zi=None`` is a zero state; ``zi``/``zf``
  have shape ``(n_sections, H, W, 2)``.
* Moving windows cover the trailing ``n`` frames ``(t-n, t]``. With ``state=None`` the history
  before the first frame is taken as copies of the first frame (``scipy.ndimage`` ``mode="nearest"``),
  so a window never averages over made-up zeros. The returned state carries the last ``n - 1``
  frames, so a stream cut anywhere gives the one-pass result.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
import scipy.ndimage as ndi
import scipy.signal as signal

from ._validate import as_frames, check_finite_scalar, check_frame_size, check_sos, check_stream_dtype, check_state_shape, check_window

__all__ = [
    "sosfilt_frames",
    "sosfilt_frames_zi",
    "settling_frames",
    "WindowState",
    "move_max",
    "move_min",
    "move_range",
    "move_mean",
    "FeatureResult",
    "VibrationFeature",
    "warmup_frames",
]


# --------------------------------------------------------------------------- IIR
def _check_zi(zi, n_sections, H, W, name="zi"):
    if not isinstance(zi, np.ndarray):
        raise TypeError(f"{name} must be a NumPy array of shape {(n_sections, H, W, 2)}; got {type(zi).__name__}")
    check_state_shape(name, zi.shape, (n_sections, H, W, 2))
    if not np.issubdtype(zi.dtype, np.floating) or not np.isfinite(zi).all():
        raise ValueError(f"{name} must be finite floats; got dtype {zi.dtype} with non-finite values"
                         if np.issubdtype(zi.dtype, np.floating) else f"{name} must be float; got dtype {zi.dtype}")
    return zi


def sosfilt_frames_zi(sos, first_frame):
    """Steady-state filter state for a scene that has shown ``first_frame`` forever.

    Parameters
    ----------
    sos : array_like, shape (n_sections, 6)
    first_frame : ndarray, shape (H, W)

    Returns
    -------
    zi : ndarray, shape (n_sections, H, W, 2), float32
        ``scipy.signal.sosfilt_zi(sos)`` scaled by every pixel's value: a static scene then filters
        to ~0 (a band-pass has zero DC gain) from the first frame on.
    """
    sos = check_sos(sos)
    first = as_frames(first_frame, "first_frame", ndim=2).astype(np.float64)
    zi = signal.sosfilt_zi(sos)  # (n_sections, 2)
    return (zi[:, None, None, :] * first[None, :, :, None]).astype(np.float32)


def sosfilt_frames(sos, frames, zi=None):
    """Filter every pixel's time series with a cascade of second-order sections.

    Parameters
    ----------
    sos : array_like, shape (n_sections, 6)
        As made by ``scipy.signal.butter(..., output="sos")``; each row ``b0 b1 b2 a0 a1 a2``.
    frames : ndarray, shape (T, H, W)
        uint8, uint16 or float32.
    zi : ndarray, shape (n_sections, H, W, 2), optional
        Initial state (transposed-direct-form-II delays, as ``scipy.signal.sosfilt``);
        ``None`` is a zero state.

    Returns
    -------
    g : ndarray, shape (T, H, W), float32
    zf : ndarray, shape (n_sections, H, W, 2), float32
        Final state, to pass as ``zi`` with the next chunk.
    """
    sos = check_sos(sos)
    frames = as_frames(frames)
    T, H, W = frames.shape
    ns = sos.shape[0]
    z = np.zeros((ns, 2, H, W)) if zi is None else np.moveaxis(_check_zi(zi, ns, H, W).astype(np.float64), -1, 1)
    g, zf = signal.sosfilt(sos, frames.astype(np.float64), axis=0, zi=z)
    return g.astype(np.float32), np.ascontiguousarray(np.moveaxis(zf, 1, -1)).astype(np.float32)


def settling_frames(sos, energy=0.99):
    """Frames until the filter's impulse response has delivered ``energy`` of its total energy.

    A vibration that starts with the recording needs this long before the band-pass output has
    grown to its steady amplitude; :class:`VibrationFeature` adds it to the warm-up.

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


# --------------------------------------------------------------------------- moving windows
@dataclass
class WindowState:
    """State of a trailing moving window: the last ``n - 1`` frames seen.

    Attributes
    ----------
    n : int
        Window length in frames.
    history : ndarray, shape (n - 1, H, W)
        In time order, in the dtype of the input.
    """

    n: int
    history: np.ndarray = field(repr=False)


def _window_history(frames, n, state):
    T, H, W = frames.shape
    if state is None:
        return np.repeat(frames[:1], n - 1, axis=0)
    if not isinstance(state, WindowState):
        raise TypeError(f"state must be the WindowState returned by the previous call (or None); got {type(state).__name__}")
    if state.n != n:
        raise ValueError(f"state was made for a window of n={state.n} frames; got n={n}")
    check_state_shape("state.history", state.history.shape, (n - 1, H, W))
    if state.history.dtype != frames.dtype:
        raise TypeError(f"state was made for frames of dtype {state.history.dtype}; got frames of dtype {frames.dtype}")
    return state.history


def _move(frames, n, state, func, out_dtype=None):
    frames = as_frames(frames)
    n = check_window(n)
    hist = _window_history(frames, n, state)
    x = np.concatenate([hist, frames], axis=0)
    work = x if out_dtype is None else x.astype(np.float64)
    # origin=(n-1)//2 turns scipy's centred window into the trailing window (t-n, t]
    out = func(work, size=n, axis=0, mode="nearest", origin=(n - 1) // 2)[n - 1:]
    if out_dtype is not None:
        out = out.astype(out_dtype)
    new_state = WindowState(n, np.ascontiguousarray(x[x.shape[0] - (n - 1):]))
    return out, new_state


def move_max(frames, n, state=None):
    """Maximum over the trailing ``n`` frames ``(t-n, t]`` of every pixel.

    Parameters
    ----------
    frames : ndarray, shape (T, H, W)
        uint8, uint16 or float32.
    n : int
        Window length in frames, >= 1.
    state : WindowState, optional
        From the previous chunk; ``None`` starts a stream (history = copies of the first frame).

    Returns
    -------
    out : ndarray, shape (T, H, W), dtype of ``frames``
    state : WindowState
    """
    return _move(frames, n, state, ndi.maximum_filter1d)


def move_min(frames, n, state=None):
    """Minimum over the trailing ``n`` frames; see :func:`move_max`."""
    return _move(frames, n, state, ndi.minimum_filter1d)


def move_range(frames, n, state=None):
    """``move_max - move_min`` over the trailing ``n`` frames (>= 0, dtype of ``frames``)."""
    mx, st = move_max(frames, n, state)
    mn, _ = move_min(frames, n, state)
    return mx - mn, st


def move_mean(frames, n, state=None):
    """Mean over the trailing ``n`` frames, float32; see :func:`move_max`."""
    return _move(frames, n, state, ndi.uniform_filter1d, out_dtype=np.float32)


# --------------------------------------------------------------------------- fused feature
@dataclass
class FeatureResult:
    """Per-frame output of :class:`VibrationFeature` for one chunk of ``T`` frames.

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


def _check_feature_args(sos, frame_shape, n0, nf, theta1, theta2, settle):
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


def _maps_wanted(maps, first, T):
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
                for i in _maps_wanted(maps, first, T)}
    return FeatureResult(idx, count, cx, cy, x0, y0, x1, y1, valid, maps_out)


class VibrationFeature:
    """Streaming vibration feature of the vibration paper (docs/method.md §1), NumPy/SciPy reference.

    Per pixel: band-pass ``g`` of the brightness ``I``; ranges ``I_A``, ``g_A`` over the trailing
    ``n0`` frames; their trailing means ``K``, ``G`` over ``nf`` frames; vibration pixel
    ``V = (K > theta1) & (G / K > theta2)``. Per frame: count, centroid and box of ``V``.

    Parameters
    ----------
    sos : array_like, shape (n_sections, 6)
        Band-pass filter.
    frame_shape : (H, W)
    n0 : int
        Cycle window in frames (>= 1; the localiser asks for >= 2).
    nf : int
        Averaging window in frames (>= 1).
    theta1 : float
        Amplitude threshold on ``K`` (>= 0).
    theta2 : float
        Threshold on the ratio ``G / K`` (>= 0).
    settle : int, optional
        Extra warm-up frames for the filter to settle; default :func:`settling_frames` of ``sos``.

    Notes
    -----
    The filter starts in the steady state of the first frame (:func:`sosfilt_frames_zi`) and the
    windows start filled with the first frame's values, so a static scene reports nothing from
    frame 0. ``G / K`` is taken as 0 where ``K == 0``. The first :func:`warmup_frames` frames are
    reported invalid and empty.
    """

    def __init__(self, sos, frame_shape, n0, nf, theta1, theta2, *, settle=None):
        (self.sos, self.frame_shape, self.n0, self.nf,
         self.theta1, self.theta2, self.settle) = _check_feature_args(sos, frame_shape, n0, nf, theta1, theta2, settle)
        self.warmup = warmup_frames(self.n0, self.nf, self.settle)
        self.reset()

    def reset(self):
        """Forget the stream: the next chunk starts a new one."""
        self.frames_seen = 0
        self._zi = None
        self._s_i = self._s_gmax = self._s_k = self._s_g = None

    def process(self, frames, maps=None):
        """Feed the next chunk of the stream.

        Parameters
        ----------
        frames : ndarray, shape (T, H, W)
            uint8, uint16 or float32; ``(H, W)`` must equal ``frame_shape``.
        maps : iterable of int or "all", optional
            Stream frame indices whose ``K``, ``G``, ``ratio`` and ``V`` maps to return.

        Returns
        -------
        FeatureResult
        """
        frames = as_frames(frames)
        check_frame_size(frames, self.frame_shape)
        check_stream_dtype(frames, self._stream_dtype if self.frames_seen else None)
        self._stream_dtype = frames.dtype
        T = frames.shape[0]
        first = self.frames_seen
        if self._zi is None:
            self._zi = sosfilt_frames_zi(self.sos, frames[0])
        g, self._zi = sosfilt_frames(self.sos, frames, self._zi)
        ia, self._s_i = move_range(frames, self.n0, self._s_i)
        ia = ia.astype(np.float32)
        ga, self._s_gmax = move_range(g, self.n0, self._s_gmax)
        K, self._s_k = move_mean(ia, self.nf, self._s_k)
        G, self._s_g = move_mean(ga, self.nf, self._s_g)
        self.frames_seen += T
        return feature_from_averages(K, G, first, self.warmup, self.theta1, self.theta2, maps)

