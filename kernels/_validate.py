"""Input checks shared by the Taichi kernels and their NumPy/SciPy references.

Every check raises ``TypeError`` (wrong kind of object or dtype) or ``ValueError`` (wrong shape or
values) with a message that says what was expected and what came. The kernels and the references
call the same checks, so both reject the same inputs with the same words.
"""

from __future__ import annotations

import numbers

import numpy as np

FRAME_DTYPES = (np.uint8, np.uint16, np.float32)
_FRAME_DTYPE_NAMES = "uint8, uint16 or float32"


#: Largest magnitude accepted in float32 frames: far above any brightness, far below where sums of a
#: few hundred frames' ranges (or squares in the correlation kernels' float64 sums) overflow.
FLOAT_FRAME_LIMIT = 1e30


def as_frames(frames, name="frames", ndim=3, allow_float64=False):
    """Check a stack of frames: ndarray of ``ndim`` dims, dtype uint8/uint16/float32, finite.

    Parameters
    ----------
    frames : ndarray
        ``(T, H, W)`` for ``ndim=3``.
    name : str
        Used in messages.
    ndim : int or tuple of int
        Accepted numbers of dimensions.
    allow_float64 : bool
        Accept float64 too (converted to float32).

    Returns
    -------
    ndarray
        C-contiguous array of the same dtype (float64 converted to float32 when allowed).
    """
    if not isinstance(frames, np.ndarray):
        if isinstance(frames, (list, tuple)):
            frames = np.asarray(frames)
        else:
            raise TypeError(f"{name} must be a NumPy array; got {type(frames).__name__}")
    ndims = (ndim,) if isinstance(ndim, int) else tuple(ndim)
    if frames.ndim not in ndims:
        want = " or ".join(f"{d}-D" for d in ndims)
        raise ValueError(f"{name} must be {want}{' (T, H, W)' if ndims == (3,) else ''}; "
                         f"got {frames.ndim}-D array of shape {frames.shape}")
    if frames.dtype == np.float64 and allow_float64:
        frames = frames.astype(np.float32)
    if frames.dtype not in FRAME_DTYPES:
        raise TypeError(f"{name} must have dtype {_FRAME_DTYPE_NAMES}; got {frames.dtype}")
    if frames.size == 0:
        raise ValueError(f"{name} must not be empty; got shape {frames.shape}")
    if frames.dtype == np.float32:
        lo, hi = float(frames.min()), float(frames.max())  # NaN if any is NaN
        if not (np.isfinite(lo) and np.isfinite(hi)):
            bad = np.argwhere(~np.isfinite(frames))[0]
            raise ValueError(f"{name} must be finite; found {frames[tuple(bad)]} at index {tuple(int(i) for i in bad)}")
        if max(-lo, hi) > FLOAT_FRAME_LIMIT:
            raise ValueError(f"{name} must lie within +-{FLOAT_FRAME_LIMIT:g} (float32 window sums and filter states "
                             f"overflow beyond, giving inf and NaN); got values from {lo:g} to {hi:g}")
    return np.ascontiguousarray(frames)


def check_window(n, name="n"):
    """A window length in frames: an integer >= 1."""
    if isinstance(n, bool) or not isinstance(n, numbers.Integral):
        raise TypeError(f"{name} must be an integer number of frames; got {n!r} ({type(n).__name__})")
    if n < 1:
        raise ValueError(f"{name} must be >= 1 frame; got {n}")
    return int(n)


def check_sos(sos):
    """Second-order sections: float array of shape ``(n_sections, 6)``, ``a0 == 1``, stable.

    Returns
    -------
    ndarray
        float64 copy with every section normalised by its ``a0``.
    """
    try:
        sos = np.array(sos, dtype=np.float64)
    except (TypeError, ValueError):
        raise TypeError(f"sos must be an array of numbers of shape (n_sections, 6); got {type(sos).__name__}")
    if sos.ndim != 2 or sos.shape[1] != 6 or sos.shape[0] < 1:
        raise ValueError(f"sos must have shape (n_sections, 6) with n_sections >= 1; got shape {sos.shape}")
    if not np.isfinite(sos).all():
        raise ValueError("sos must be finite; it contains NaN or inf")
    a0 = sos[:, 3]
    if np.any(a0 == 0):
        raise ValueError(f"sos[:, 3] (a0 of each section) must be non-zero; got {a0.tolist()}")
    sos = sos / a0[:, None]
    for i, (_, _, _, _, a1, a2) in enumerate(sos):
        poles = np.roots([1.0, a1, a2])
        if np.any(np.abs(poles) >= 1.0):
            raise ValueError(
                f"sos section {i} is unstable: its poles {np.round(poles, 6).tolist()} are not inside the unit circle"
            )
    return sos


def check_state_shape(name, got, expected):
    """``got`` must equal ``expected`` (tuples); say both otherwise."""
    if tuple(got) != tuple(expected):
        raise ValueError(f"{name} must have shape {tuple(expected)}; got {tuple(got)}")


def check_frame_size(frames, frame_shape):
    """A chunk of a stream must have the stream's frame size ``(H, W)``."""
    if frames.shape[1:] != tuple(frame_shape):
        raise ValueError(f"frames must have frame size {tuple(frame_shape)} (H, W) like the stream so far; "
                         f"got {frames.shape[1:]}")


def check_stream_dtype(frames, stream_dtype):
    """A chunk of a stream must have the dtype of the stream's first chunk (``None``: no chunk yet)."""
    if stream_dtype is not None and frames.dtype != stream_dtype:
        raise TypeError(f"this stream's frames are {np.dtype(stream_dtype)}; got a chunk of {frames.dtype} "
                        "(call reset() to start a new stream)")


def check_finite_scalar(x, name, lo=None, hi=None):
    """A finite real number within ``[lo, hi]`` where given."""
    if isinstance(x, bool) or not isinstance(x, numbers.Real) or not np.isfinite(x):
        raise ValueError(f"{name} must be a finite number; got {x!r}")
    if lo is not None and x < lo:
        raise ValueError(f"{name} must be >= {lo}; got {x}")
    if hi is not None and x > hi:
        raise ValueError(f"{name} must be <= {hi}; got {x}")
    return float(x)
