"""Per-pixel IIR band-pass (cascade of second-order sections) as a streaming Taichi kernel."""

import functools

import numpy as np
import scipy.signal as signal
import taichi as ti

from .._backend import compile_options, ensure_init
from .._validate import as_frames, check_sos
from . import core
from .contract import check_zi

__all__ = ["sosfilt_frames", "sosfilt_frames_zi"]


@functools.cache
def _iir_kernel(NS, L, in_dtype):
    VF = core.vec(L, ti.f32)

    @ti.kernel
    def iir(frames: ti.types.ndarray(dtype=core.vec(L, in_dtype), ndim=2),
            coef: ti.types.ndarray(dtype=ti.f32, ndim=2),
            zi: ti.types.ndarray(dtype=VF, ndim=2),
            out: ti.types.ndarray(dtype=VF, ndim=2)):
        for gi in range(frames.shape[1]):
            for t in range(frames.shape[0]):
                out[t, gi] = core.iir_step(coef, zi, gi, ti.cast(frames[t, gi], ti.f32), NS)

    return iir


def sosfilt_frames_zi(sos, first_frame):
    """Steady-state filter state for a scene that has shown ``first_frame`` forever.

    Parameters
    ----------
    sos : array_like, shape (n_sections, 6)
    first_frame : ndarray, shape (H, W)
        uint8, uint16 or float32.

    Returns
    -------
    zi : ndarray, shape (n_sections, H, W, 2), float32
        ``scipy.signal.sosfilt_zi(sos)`` (as float32) times every pixel's value, in float32: a static
        scene then filters to ~0 from the first frame on. An elementwise product, done by NumPy.
    """
    sos = check_sos(sos)
    first = as_frames(first_frame, "first_frame", ndim=2).astype(np.float32)
    zi = signal.sosfilt_zi(sos).astype(np.float32)  # (n_sections, 2)
    return np.ascontiguousarray(zi[:, None, None, :] * first[None, :, :, None])


def sosfilt_frames(sos, frames, zi=None):
    """Filter every pixel's time series with a cascade of second-order sections (float32).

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
        Final state, to pass as ``zi`` with the next chunk: cutting a stream anywhere gives the
        one-pass result bit for bit.
    """
    sos = check_sos(sos)
    frames = as_frames(frames)
    T, H, W = frames.shape
    ns = sos.shape[0]
    if zi is None:
        zi = np.zeros((ns, H, W, 2), np.float32)
    else:
        zi = check_zi(zi, ns, H, W).astype(np.float32)
    ensure_init()
    limit = core.launch_frames()
    if limit is not None and T > limit:
        outs = []
        for a in range(0, T, limit):
            g, zi = sosfilt_frames(sos, frames[a:a + limit], zi)
            outs.append(g)
        return np.concatenate(outs), zi
    L = core.lanes()
    fr = core.to_groups(frames, L)
    z = core.state_to_groups(zi, L)  # (G, ns, 2, L)
    G = fr.shape[1]
    z = np.ascontiguousarray(z.reshape(G, 2 * ns, L))
    out = np.empty((T, G, L), np.float32)
    with compile_options(**core.EXACT_MATH):
        _iir_kernel(ns, L, core.ti_dtype(frames.dtype))(fr, core.sos_coefficients(sos), z, out)
    zf = core.state_from_groups(z.reshape(G, ns, 2, L), (H, W), 1)
    return core.from_groups(out, (H, W)), zf
