"""Taichi building blocks shared by the vibration kernels (:mod:`.iir`, :mod:`.window`, :mod:`.feature`).

Layout
------
Pixels are flattened (``p = y * W + x``) and cut into groups of ``L`` consecutive pixels ("lanes");
the last group is padded by repeating the last pixel. One thread owns one group and walks the
whole chunk in time, so a group's state stays in the core's cache while the chunk streams
through, and the ``L`` lanes are one ``ti.Vector`` that LLVM turns into SIMD instructions.
Frames go in as ``(T, G)`` arrays of ``L``-vectors; state arrays are pixel-group-major
``(G, ..., L)``.

Moving windows: the streaming van Herk / Gil-Werman scheme
----------------------------------------------------------
Stream time ``t`` (frames since the stream began) is cut into blocks of ``n`` frames; ``j = t mod n``
is the position inside the block and is the same for every pixel, so all branches are uniform.
The trailing window ``(t-n, t]`` is the tail ``j+1 .. n-1`` of the previous block plus the head
``0 .. j`` of the current block. Per lane we keep one buffer of ``n`` values that holds the
previous block's suffix aggregates at positions ``> j`` and the current block's raw values at
positions ``<= j``, plus a running prefix aggregate of the current block. At the end of a block the
raw values are turned, in place, into suffix aggregates. Every output costs O(1) amortised
(about three operations) whatever ``n`` is, and is an aggregate of at most two partials:

* max / min are exact, so any cut of the stream gives bit-identical results;
* the moving sum is recomputed from the raw values every block, so it cannot drift: each output
  is a float32 sum of at most ``n`` terms however long the stream runs.

History before the first frame is "copies of the first value" (``mode="nearest"``): a fresh
state is a previous block made of that value.
"""

import numpy as np
import taichi as ti

from .. import _backend

#: Taichi compile options of every vibration kernel: IEEE float32 arithmetic, no fast math. With
#: Taichi's default fast math LLVM may reassociate and fuse multiply-adds across the unrolled
#: iterations of a kernel's frame loop, so the same frame's numbers depend on where a chunk began:
#: on an AMD EPYC (Zen 3, AVX2) the IIR's output of frames cut 1, 1, 2, 7, 1, 30 differed from the
#: one-pass output in the last bit from frame 2 on, and the fused kernel's from the per-stage
#: kernels'. Without it the numbers are those of the written operations on every host (cost there:
#: the fused kernel at 512x512 uint8 ran at 0.90x the frames/s, in alternating rounds).
EXACT_MATH = {"fast_math": False}

#: Largest finite float32, used as "empty" for running max/min (fast-math code must not see inf).
BIG = float(np.finfo(np.float32).max)
BIG_I = 2**31 - 1


def lanes():
    """Pixels per thread for the arch in use: SIMD width on CPU, 1 on GPU-like archs."""
    return 16 if _backend.current_arch() == "cpu" else 1


def launch_frames():
    """Most frames one launch may walk: unlimited on CPU; 4096 elsewhere (lavapipe returned garbage
    past ~26,000 time steps in one launch, so long chunks are cut and the state carried)."""
    return None if _backend.current_arch() == "cpu" else 4096


def n_groups(n_pixels, L):
    return -(-n_pixels // L)


def to_groups(frames, L, out=None):
    """``(T, H, W)`` -> ``(T, G, L)`` C-contiguous, the last group padded with the last pixel.

    ``out``: a C-contiguous ``(T, G' >= G, L)`` array of the frames' dtype to write into (groups
    past ``G`` left as they are), returned; without it, a view of ``frames`` where the pixels fill
    whole groups, else a copy."""
    T = frames.shape[0]
    flat = frames.reshape(T, -1)
    P = flat.shape[1]
    G = n_groups(P, L)
    if out is not None:
        dst = out.reshape(T, -1)  # a view: out is C-contiguous
        dst[:, :P] = flat
        dst[:, P:G * L] = flat[:, -1:]
        return out
    if G * L != P:
        flat = np.concatenate([flat, np.repeat(flat[:, -1:], G * L - P, axis=1)], axis=1)
    return np.ascontiguousarray(flat).reshape(T, G, L)


def from_groups(a, shape):
    """``(T, G, L)`` -> ``(T, H, W)`` (drops the padding)."""
    T = a.shape[0]
    H, W = shape
    return a.reshape(T, -1)[:, : H * W].reshape(T, H, W)


def state_to_groups(a, L):
    """``(..., H, W, k)`` per-pixel state -> ``(G, ..., k, L)`` group-major (padded with the last pixel)."""
    lead = a.shape[:-3]
    H, W, k = a.shape[-3:]
    P = H * W
    flat = a.reshape(lead + (P, k))
    G = n_groups(P, L)
    if G * L != P:
        flat = np.concatenate([flat, np.repeat(flat[..., -1:, :], G * L - P, axis=-2)], axis=-2)
    flat = flat.reshape(lead + (G, L, k))
    nl = len(lead)
    # lead..., G, L, k -> G, lead..., k, L
    order = (nl,) + tuple(range(nl)) + (nl + 2, nl + 1)
    return np.ascontiguousarray(flat.transpose(order))


def state_from_groups(a, shape, n_lead):
    """Inverse of :func:`state_to_groups` for ``n_lead`` leading axes."""
    H, W = shape
    nl = n_lead
    # G, lead..., k, L -> lead..., G, L, k
    order = tuple(range(1, nl + 1)) + (0, nl + 2, nl + 1)
    b = a.transpose(order)
    lead = b.shape[:nl]
    k = b.shape[-1]
    b = b.reshape(lead + (-1, k))[..., : H * W, :]
    return np.ascontiguousarray(b.reshape(lead + (H, W, k)))


def sos_coefficients(sos):
    """Normalised sos (float64, from ``check_sos``) -> ``(n_sections, 5)`` float32 ``b0 b1 b2 a1 a2``."""
    return np.ascontiguousarray(sos[:, [0, 1, 2, 4, 5]], dtype=np.float32)


# --------------------------------------------------------------------------- Taichi funcs
@ti.func
def iir_step(coef: ti.template(), zi: ti.template(), gi, x, NS: ti.template()):
    """One frame through the cascade (transposed direct form II, the order scipy.signal.sosfilt uses).

    ``zi[gi, 2*s]`` and ``zi[gi, 2*s+1]`` are section ``s``'s two delays (L-vectors).
    """
    y = x
    for s in ti.static(range(NS)):
        b0 = coef[s, 0]
        b1 = coef[s, 1]
        b2 = coef[s, 2]
        a1 = coef[s, 3]
        a2 = coef[s, 4]
        out = b0 * y + zi[gi, 2 * s]
        zi[gi, 2 * s] = b1 * y - a1 * out + zi[gi, 2 * s + 1]
        zi[gi, 2 * s + 1] = b2 * y - a2 * out
        y = out
    return y


@ti.func
def ext_init(buf: ti.template(), gi, row, n, x):
    """Fresh extremum window: the previous block is made of ``x``."""
    for k in range(n):
        buf[gi, row, k] = x


@ti.func
def sum_init(buf: ti.template(), gi, row, n, v):
    """Fresh sum window: suffix sums of a previous block made of ``v``."""
    buf[gi, row, n - 1] = v
    k = n - 2
    while k >= 0:
        buf[gi, row, k] = v + buf[gi, row, k + 1]
        k -= 1


@ti.func
def ext_step(buf: ti.template(), gi, row, pref: ti.template(), pi, x, j, n, IS_MAX: ti.template()):
    """Trailing max (``IS_MAX``) or min over ``n`` frames at block position ``j``; see module doc."""
    p = ti.max(pref[gi, pi], x) if ti.static(IS_MAX) else ti.min(pref[gi, pi], x)
    out = p
    buf[gi, row, j] = x
    if j == n - 1:
        # block complete: raw values -> suffix extrema, in place; empty prefix
        acc = x
        k = n - 2
        while k >= 0:
            acc = ti.max(buf[gi, row, k], acc) if ti.static(IS_MAX) else ti.min(buf[gi, row, k], acc)
            buf[gi, row, k] = acc
            k -= 1
        pref[gi, pi] = ti.Vector.zero(ti.f32, x.n) + (-BIG if ti.static(IS_MAX) else BIG)
    else:
        tail = buf[gi, row, j + 1]
        out = ti.max(tail, p) if ti.static(IS_MAX) else ti.min(tail, p)
        pref[gi, pi] = p
    return out


@ti.func
def sum_step(buf: ti.template(), gi, row, pref: ti.template(), pi, v, j, n):
    """Trailing sum over ``n`` frames at block position ``j``; see module doc."""
    p = pref[gi, pi] + v
    out = p
    buf[gi, row, j] = v
    if j == n - 1:
        acc = v
        k = n - 2
        while k >= 0:
            acc = buf[gi, row, k] + acc
            buf[gi, row, k] = acc
            k -= 1
        pref[gi, pi] = ti.Vector.zero(ti.f32, v.n)
    else:
        out = buf[gi, row, j + 1] + p
        pref[gi, pi] = p
    return out


def vec(L, dtype):
    return ti.types.vector(L, dtype)


def ti_dtype(np_dtype):
    return {np.dtype(np.uint8): ti.u8, np.dtype(np.uint16): ti.u16, np.dtype(np.float32): ti.f32}[np.dtype(np_dtype)]

