"""NumPy/SciPy twins of the vibration-feature kernels (same signatures, same contracts).

They define what the Taichi kernels compute (docs/method.md §1); the tests compare the kernels
against them. They are written for clarity, in float64, on top of ``scipy.signal`` and
``scipy.ndimage``. The conventions both sides follow are in :mod:`.contract`.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
import scipy.ndimage as ndi
import scipy.signal as signal

from .._validate import as_frames, check_sos, check_state_shape, check_window
from .contract import (
    FeatureResult,
    FeatureStream,
    check_zi,
    feature_from_averages,
    reduce_mask,
    settling_frames,
    warmup_frames,
)

__all__ = [
    "sosfilt_frames",
    "sosfilt_frames_zi",
    "settling_frames",
    "StreamWindowState",
    "move_max",
    "move_min",
    "move_range",
    "move_mean",
    "FeatureResult",
    "VibrationFeature",
    "warmup_frames",
    "reduce_mask",
]


# --------------------------------------------------------------------------- IIR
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
    z = np.zeros((ns, 2, H, W)) if zi is None else np.moveaxis(check_zi(zi, ns, H, W).astype(np.float64), -1, 1)
    g, zf = signal.sosfilt(sos, frames.astype(np.float64), axis=0, zi=z)
    return g.astype(np.float32), np.ascontiguousarray(np.moveaxis(zf, 1, -1)).astype(np.float32)


# --------------------------------------------------------------------------- moving windows
@dataclass
class StreamWindowState:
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
    if not isinstance(state, StreamWindowState):
        raise TypeError(f"state must be the StreamWindowState returned by the previous call (or None); got {type(state).__name__}")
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
    new_state = StreamWindowState(n, np.ascontiguousarray(x[x.shape[0] - (n - 1):]))
    return out, new_state


def move_max(frames, n, state=None):
    """Maximum over the trailing ``n`` frames ``(t-n, t]`` of every pixel.

    Parameters
    ----------
    frames : ndarray, shape (T, H, W)
        uint8, uint16 or float32.
    n : int
        Window length in frames, >= 1.
    state : StreamWindowState, optional
        From the previous chunk; ``None`` starts a stream (history = copies of the first frame).

    Returns
    -------
    out : ndarray, shape (T, H, W), dtype of ``frames``
    state : StreamWindowState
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
class VibrationFeature(FeatureStream):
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

    def reset(self):
        """Forget the stream: the next chunk starts a new one."""
        super().reset()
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
        frames = self._check_chunk(frames)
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

