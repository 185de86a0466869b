"""Trailing moving max / min / range / mean over time as streaming Taichi kernels.

Constant cost per frame whatever the window (streaming van Herk / Gil-Werman blocks, see
:mod:`.core`); the moving mean is recomputed from raw values every ``n`` frames, so it does not
drift over long streams.
"""

import functools
from dataclasses import dataclass, field

import numpy as np
import taichi as ti

from .._backend import compile_options, ensure_init
from .._validate import as_frames, check_state_shape, check_window
from . import core

__all__ = ["StreamWindowState", "move_max", "move_min", "move_range", "move_mean"]

_ROWS = {"max": 1, "min": 1, "range": 2, "mean": 1}


@dataclass
class StreamWindowState:
    """State of a trailing moving window between chunks (opaque; pass it back as ``state=``).

    Attributes
    ----------
    kind : {"max", "min", "range", "mean"}
        The function that made it.
    n : int
        Window length in frames.
    frame_shape : (H, W)
    dtype : numpy.dtype
        Dtype of the frames it was made for.
    frames_seen : int
        Frames of the stream so far (fixes the block phase ``frames_seen % n``).
    buf, pref : ndarray
        Per-pixel block buffers ``(G, rows, n, L)`` and running prefixes ``(G, rows, L)``, float32,
        in the kernel's pixel-group layout.
    """

    kind: str
    n: int
    frame_shape: tuple
    dtype: np.dtype
    frames_seen: int
    buf: np.ndarray = field(repr=False)
    pref: np.ndarray = field(repr=False)


@functools.cache
def _window_kernel(mode, L, in_dtype):
    VF = core.vec(L, ti.f32)

    @ti.kernel
    def window(frames: ti.types.ndarray(dtype=core.vec(L, in_dtype), ndim=2),
               buf: ti.types.ndarray(dtype=VF, ndim=3),
               pref: ti.types.ndarray(dtype=VF, ndim=2),
               out: ti.types.ndarray(dtype=VF, ndim=2),
               n: ti.i32, j0: ti.i32, fresh: ti.i32):
        for gi in range(frames.shape[1]):
            for t in range(frames.shape[0]):
                j = (j0 + t) % n  # from t, not carried in a local (see .feature)
                x = ti.cast(frames[t, gi], ti.f32)
                if fresh != 0 and t == 0:
                    if ti.static(mode == "mean"):
                        core.sum_init(buf, gi, 0, n, x)
                        pref[gi, 0] = ti.Vector.zero(ti.f32, L)
                    else:
                        for r in ti.static(range(_ROWS[mode])):
                            core.ext_init(buf, gi, r, n, x)
                            big = core.BIG if ti.static(mode == "min" or r == 1) else -core.BIG
                            pref[gi, r] = ti.Vector.zero(ti.f32, L) + big
                if ti.static(mode == "max"):
                    out[t, gi] = core.ext_step(buf, gi, 0, pref, 0, x, j, n, True)
                elif ti.static(mode == "min"):
                    out[t, gi] = core.ext_step(buf, gi, 0, pref, 0, x, j, n, False)
                elif ti.static(mode == "range"):
                    hi = core.ext_step(buf, gi, 0, pref, 0, x, j, n, True)
                    lo = core.ext_step(buf, gi, 1, pref, 1, x, j, n, False)
                    out[t, gi] = hi - lo
                else:
                    out[t, gi] = core.sum_step(buf, gi, 0, pref, 0, x, j, n) / ti.cast(n, ti.f32)

    return window


def _check_state(state, kind, n, frames):
    if not isinstance(state, StreamWindowState):
        raise TypeError(f"state must be the state returned by the previous move_{kind} call (or None); "
                        f"got {type(state).__name__}")
    if state.kind != kind:
        raise ValueError(f"state was made by move_{state.kind}; got it in move_{kind}")
    if state.n != n:
        raise ValueError(f"state was made for a window of n={state.n} frames; got n={n}")
    check_state_shape("frames (H, W) for this state", frames.shape[1:], state.frame_shape)
    if state.dtype != frames.dtype:
        raise TypeError(f"state was made for frames of dtype {state.dtype}; got frames of dtype {frames.dtype}")


def _move(kind, frames, n, state):
    frames = as_frames(frames)
    n = check_window(n)
    T, H, W = frames.shape
    if state is not None:
        _check_state(state, kind, n, frames)
    ensure_init()
    limit = core.launch_frames()
    if limit is not None and T > limit:
        outs = []
        for a in range(0, T, limit):
            o, state = _move(kind, frames[a:a + limit], n, state)
            outs.append(o)
        return np.concatenate(outs), state
    L = core.lanes()
    fr = core.to_groups(frames, L)
    G = fr.shape[1]
    rows = _ROWS[kind]
    if state is None:
        buf = np.empty((G, rows, n, L), np.float32)
        pref = np.empty((G, rows, L), np.float32)
        seen, fresh = 0, 1
    else:
        buf, pref = state.buf.copy(), state.pref.copy()
        if buf.shape != (G, rows, n, L):
            raise ValueError(f"state was made on another backend layout {buf.shape}; expected {(G, rows, n, L)}")
        seen, fresh = state.frames_seen, 0
    out = np.empty((T, G, L), np.float32)
    with compile_options(**core.EXACT_MATH):
        _window_kernel(kind, L, core.ti_dtype(frames.dtype))(fr, buf, pref, out, n, seen % n, fresh)
    out = core.from_groups(out, (H, W))
    if kind != "mean" and frames.dtype != np.float32:
        out = out.astype(frames.dtype)  # extrema of integers are integers: exact
    return out, StreamWindowState(kind, n, (H, W), frames.dtype, seen + T, buf, pref)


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
        Cutting the stream anywhere gives the one-pass result bit for bit.
    """
    return _move("max", frames, n, state)


def move_min(frames, n, state=None):
    """Minimum over the trailing ``n`` frames; see :func:`move_max`."""
    return _move("min", frames, n, state)


def move_range(frames, n, state=None):
    """``max - min`` over the trailing ``n`` frames (>= 0, dtype of ``frames``); see :func:`move_max`."""
    return _move("range", frames, n, state)


def move_mean(frames, n, state=None):
    """Mean over the trailing ``n`` frames, float32; see :func:`move_max`.

    Each output is a float32 sum of at most ``n`` values (partials rebuilt every ``n`` frames), so
    the error stays at float32 rounding however long the stream is.
    """
    return _move("mean", frames, n, state)
