"""Correlation surfaces in Taichi: OpenCV-exact zero-mean NCC (``TM_CCOEFF_NORMED``), gray and RGB.

Same contracts as the twins in :mod:`vibrotrack.kernels._ref_correlation` (read its notes); this
module computes them with Taichi kernels:

* Denominators: window sums of ``I`` and ``I^2`` by sliding sums (down the columns, then along the
  rows) in float64. For integer input the partial sums are integers, exact below 2^53 (uint8 at any
  frame size: a 4K frame of 255s has sums ~5e11; uint16 windows up to ~2 Mpx), ~1e-16 relative
  beyond; for float32 input float64 keeps ~1e-16 relative error. A window is constant (score 0)
  when its variance sum is <= ``ZERO_VARIANCE_RTOL`` times its sum of squares, as in the reference.
  (float64 is needed: CPU, CUDA and Vulkan have it; Metal does not.) On non-CPU archs the sums run
  as two short-item kernels and frames are converted to float32 first (exact for uint8/uint16).
* Numerator ``sum (I - mu)(R - mean_R)`` (any constant ``mu`` gives the same value because the
  template is made zero-mean; we take ``mu = mean_R`` so float32 sees deviations, not raw
  brightness), by one of two paths, ``method="auto"`` choosing by cost:

  - ``"direct"``: a tiled direct correlation (runtime template size: one compiled kernel for all
    sizes), for small templates;
  - ``"fft"``: circular cross-correlation through a 2-D mixed-radix FFT written in Taichi
    (:mod:`._fft`; sizes ``2^a`` or ``3 * 2^a`` at least the frame), for the rest. Each real plane
    is cut into a left and a right half (overlapping by ``w - 1`` columns; the split is a multiple
    of 8 columns, :func:`_fft_geometry`) packed as the real and imaginary parts of one complex
    image: because the template is real,
    ``IFFT(FFT(left + i right) * conj(FFT(R)))`` is ``corr(left) + i corr(right)``, so one complex
    transform of half the width does the work of a real one. The forward transform along
    columns, the product with the template's spectrum and the inverse along columns run in one
    kernel while the data is in cache; the inverse along rows is fused with the normalisation and
    the channel mean.

* :class:`TemplateMatcher` keeps the template's spectrum, statistics and all work buffers, so a
  tracker pays only the per-frame transforms.
* On CPU the FFT path and its denominators run in "vector" forms (``*_v``, ``_inv_std_kernel_x``):
  8-lane vector-typed arrays in kernels compiled under :func:`._fft.vector_codegen`, so their
  loads and stores are SIMD instructions (Taichi 1.7.4 scalarises vector stores otherwise):

  - frames are read as planes of 8-column vectors (``TemplateMatcher._planes``: colour
    de-interleaved, rows padded to a multiple of 8, data 64-byte aligned), one load per 8 pixels;
  - the spectrum between the passes is one array of 8-row vectors (row-group layout), in which
    the row transforms run in place (:func:`._fft.inplace_func`: decimation in frequency forward,
    its stage-by-stage inverse back, the spectrum in digit-reversed order in between, which the
    template's spectrum shares);
  - the denominators take 8 columns per vector (prefix sums along the row);
  - for frames of 256 x 256 and up the four passes run as one launch with one parallel loop
    (its threads claim work items from atomic counters and wait for each other between passes:
    :func:`_fft_pipeline_kernel_v`), in groups of at most ~4 planes (so that a group's spectrum
    stays near the caches).

  Same contract and tests; ``TemplateMatcher`` picks the forms by arch.
"""

import contextlib
import functools
import math

import cv2
import numpy as np
import taichi as ti

from . import _fft
from ._backend import CPU_SPREAD, current_arch, ensure_init
from ._ref_correlation import (
    ZERO_VARIANCE_RTOL,
    SurfaceStats,
    check_image_shape,
    check_match_inputs,
    check_region,
    check_surface,
    check_template,
    check_template_update,
)

__all__ = ["match_template", "surface_stats", "TemplateMatcher", "SurfaceStats", "choose_method"]

TILE = 8  # output pixels per work item in the direct kernel
# Why short work items: Mesa lavapipe (the software Vulkan here) silently stops a shader invocation
# after ~65k loop iterations (its loop limit), so on non-CPU archs every work item is kept far below
# that (one sequence per FFT item, short chunks for the window sums).
_MAX_ITEM_ITERATIONS = 40000


def _lanes():
    """Sequences per FFT work item: 8 on CPU (one thread transforms 8 at once, in cache), 1 elsewhere."""
    return 8 if current_arch() == "cpu" else 1
_METHODS = ("auto", "direct", "fft")
_MAX_PLANE_ELEMS = 1 << 23  # complex elements per launch group (bounds work-buffer memory)
# On CPU (FFT path) a launch group is kept near the caches instead: a batch of 8 RGB 640x480 frames
# (24 planes of 512 x 384) ran at 7.8 ms a frame in one launch, 6.1 in launches of one frame
_CPU_PLANE_ELEMS = 4 * 512 * 384

arr1f = ti.types.ndarray(dtype=ti.f32, ndim=1)
arr2f = ti.types.ndarray(dtype=ti.f32, ndim=2)
arr3f = ti.types.ndarray(dtype=ti.f32, ndim=3)
arr2d = ti.types.ndarray(dtype=ti.f64, ndim=2)
arr3d = ti.types.ndarray(dtype=ti.f64, ndim=3)


@ti.func
def _spread(workers):
    """Iterations per worker of the outermost loop of the CPU kernels below, which have a few dozen
    work items: ``workers * spread >= CPU_SPREAD`` (see there), so that Taichi runs the loop on
    every CPU thread."""
    return ti.max(1, CPU_SPREAD // workers)


@ti.func
def _spread_task(task, spread, items):
    """``(worker, first item)`` of iteration ``task`` of such a loop: every ``spread``-th
    iteration is a worker's, whose items are ``first, first + workers, ...``; the others get
    ``items`` (nothing to do)."""
    wkr = task // spread
    first = wkr
    if task % spread != 0:
        first = items
    return wkr, first


def _workers(items):
    return _fft.workers_for(items)


# --------------------------------------------------------------------------- denominators
@ti.kernel
def _inv_std_kernel(img: ti.types.ndarray(ndim=4), inv: arr3f, c1: arr2d, c2: arr2d,
                    T: ti.i32, H: ti.i32, W: ti.i32, C: ti.i32, h: ti.i32, w: ti.i32,
                    nch: ti.i32, workers: ti.i32, rtol: ti.f64):
    """inv[p, y, x] = 1 / sqrt(sum over the window of (I - mean)^2), 0 for a constant window.

    Work item = (plane, chunk of output rows); a worker keeps the column sums of its chunk's current
    row in c1/c2 and slides them down, then slides the window sum along the row.
    """
    oh = H - h + 1
    ow = W - w + 1
    n = ti.f64(h * w)
    items = T * C * nch
    spread = _spread(workers)
    for task in range(workers * spread):
        wkr, it = _spread_task(task, spread, items)
        while it < items:
            p = it // nch
            ch = it % nch
            t = p // C
            c = p % C
            y0 = ch * oh // nch
            y1 = (ch + 1) * oh // nch
            for y in range(y0, y1):
                if y == y0:
                    for x in range(W):
                        s1 = ti.f64(0.0)
                        s2 = ti.f64(0.0)
                        for i in range(h):
                            v = ti.cast(img[t, y + i, x, c], ti.f64)
                            s1 += v
                            s2 += v * v
                        c1[wkr, x] = s1
                        c2[wkr, x] = s2
                else:
                    for x in range(W):
                        a = ti.cast(img[t, y + h - 1, x, c], ti.f64)
                        b = ti.cast(img[t, y - 1, x, c], ti.f64)
                        c1[wkr, x] += a - b
                        c2[wkr, x] += a * a - b * b
                a1 = ti.f64(0.0)
                a2 = ti.f64(0.0)
                for x in range(w):
                    a1 += c1[wkr, x]
                    a2 += c2[wkr, x]
                for x in range(ow):
                    if x > 0:
                        a1 += c1[wkr, x + w - 1] - c1[wkr, x - 1]
                        a2 += c2[wkr, x + w - 1] - c2[wkr, x - 1]
                    var = a2 - a1 * a1 / n  # exact sums; the cancellation is done in float64
                    r = 0.0
                    if var > rtol * a2 and var > 0:
                        r = 1.0 / ti.sqrt(ti.cast(var, ti.f32))
                    inv[p, y, x] = r
            it += workers


_LV = 8  # lanes of the CPU form of the denominators (8 columns a vector)
_TINY = float(np.finfo(np.float32).tiny)  # keeps 1/sqrt finite in lanes that are then zeroed


_ELEM = {"|u1": ti.u8, "<u2": ti.u16, "<f4": ti.f32}  # frame dtypes (numpy .str) of the CPU vector kernels


_ALIGN = 64  # bytes: arrays the CPU kernels read as vectors start on this boundary


def _aligned_zeros(shape, dtype):
    """``np.zeros(shape, dtype)`` whose data starts on an ``_ALIGN``-byte boundary."""
    dtype = np.dtype(dtype)
    n = int(np.prod(shape)) * dtype.itemsize
    raw = np.zeros(n + _ALIGN, np.uint8)
    off = (-raw.ctypes.data) % _ALIGN
    return raw[off:off + n].view(dtype).reshape(shape)


def _planes_arg(elem):
    """Frames as the CPU kernels read them: ``(P, H, Wp / 8)`` 8-column vectors (see ``_planes``)."""
    return ti.types.ndarray(dtype=ti.types.vector(_LV, _ELEM[elem]), ndim=3)


@functools.lru_cache(maxsize=None)
def _inv_std_kernel_x(s, integer, elem):
    """CPU denominators with lanes over 8 consecutive columns, for templates with ``w % 8 == s``.

    Per output row: the column sums of I and I^2 slide down one row (vector over x), an exclusive
    prefix sum along the row turns them into ``P`` (``P[x]`` = sum of the column sums left of x),
    and a window sum is ``P[x + w] - P[x]``: the second term is the aligned block, the first a
    static funnel shift by ``s`` lanes of two blocks. Eight output rows are then transposed into the
    row-group layout ``inv[p, rg, x]`` the FFT kernels read. The image is one plane after the other
    in 8-column vectors (``_planes``: colour de-interleaved, rows padded to a multiple of 8), so a
    block of a row is one load. Sums in float64; sums of integer input are exact, as in the scalar
    form (float input may differ from it in the last bits: the sums are grouped differently).
    ``integer`` (uint8 input with ``h * w * 255^2 < 2^32``): the column and prefix sums are uint32,
    eight to a register, in wrapping arithmetic. The prefix sums overflow, but every window sum
    (a difference of two of them) is exact modulo 2^32 and smaller than 2^32, so it is the exact
    integer. The variance sum is formed as ``(n * S2 - S1^2) / n`` in float64: the difference is
    exact for these integer sums (both products stay below 2^53), and the division is one
    multiplication by ``1 / n``, not one per pixel.
    """
    ST = ti.u32 if integer else ti.f64  # type of the sums
    VS = ti.types.vector(_LV, ST)
    V32 = ti.types.vector(_LV, ti.f32)

    @ti.func
    def shifted(v, d: ti.template()):
        """``v`` moved up by ``d`` lanes, zeros below (lists built at compile time)."""
        return ti.Vector([ti.cast(0, ST)] * d + [v[l] for l in ti.static(range(_LV - d))], ST)

    @ti.func
    def scan_excl(v):
        """Exclusive prefix sum across the 8 lanes (log-step)."""
        a = shifted(v, 1)
        a = a + shifted(a, 1)
        a = a + shifted(a, 2)
        a = a + shifted(a, 4)
        return a

    @ti.func
    def funnel(a, b):
        """Lanes s .. s+7 of the 16 lanes (a, b)."""
        return ti.Vector([a[l + s] for l in ti.static(range(_LV - s))] + [b[l] for l in ti.static(range(s))], ST)

    @ti.func
    def row8(img: ti.template(), p, y, xb):
        """Columns 8 xb .. 8 xb + 7 of row y of plane p in the sums' type (one vector load; lane by
        lane casts: a whole-vector integer cast does not compile under vector_codegen)."""
        u = img[p, y, xb]
        return ti.Vector([ti.cast(u[l], ST) for l in ti.static(range(_LV))], ST)

    @ti.func
    def item(img: ti.template(), inv: ti.template(), c1: ti.template(), c2: ti.template(), p1: ti.template(), p2: ti.template(), rbuf: ti.template(), H, W, h, w, nch, rtol, wkr, it):
        # work item it: chunk it % nch of the output row groups of plane it // nch (scratch row wkr)
        oh = H - h + 1
        ow = W - w + 1
        n = ti.f64(h * w)
        rn = 1.0 / n
        wb = (W + _LV - 1) // _LV  # column blocks
        ob_n = (ow + _LV - 1) // _LV  # output blocks
        q0 = w // _LV
        n_rg = (oh + _LV - 1) // _LV
        p = it // nch
        ch = it % nch
        rg0 = ch * n_rg // nch
        rg1 = (ch + 1) * n_rg // nch
        for rg in range(rg0, rg1):
            for i in ti.static(range(_LV)):
                y = rg * _LV + i
                if y < oh:
                    for xb in range(wb):
                        if y == rg0 * _LV:
                            s1 = ti.Vector.zero(ST, _LV)
                            s2 = ti.Vector.zero(ST, _LV)
                            for r in range(h):
                                v = row8(img, p, y + r, xb)
                                s1 = s1 + v
                                s2 = s2 + v * v
                            c1[wkr, xb] = s1
                            c2[wkr, xb] = s2
                        else:
                            a = row8(img, p, y + h - 1, xb)
                            b = row8(img, p, y - 1, xb)
                            c1[wkr, xb] = c1[wkr, xb] + (a - b)
                            c2[wkr, xb] = c2[wkr, xb] + (a * a - b * b)
                    carry1 = ti.cast(0, ST)
                    carry2 = ti.cast(0, ST)
                    for xb in range(wb):
                        v1 = c1[wkr, xb]
                        v2 = c2[wkr, xb]
                        e1 = scan_excl(v1)
                        e2 = scan_excl(v2)
                        p1[wkr, xb] = e1 + carry1
                        p2[wkr, xb] = e2 + carry2
                        carry1 += e1[_LV - 1] + v1[_LV - 1]
                        carry2 += e2[_LV - 1] + v2[_LV - 1]
                    p1[wkr, wb] = ti.Vector.zero(ST, _LV) + carry1
                    p2[wkr, wb] = ti.Vector.zero(ST, _LV) + carry2
                    p1[wkr, wb + 1] = ti.Vector.zero(ST, _LV) + carry1
                    p2[wkr, wb + 1] = ti.Vector.zero(ST, _LV) + carry2
                    for ob in range(ob_n):
                        q = ob + q0
                        w1 = funnel(p1[wkr, q], p1[wkr, q + 1]) - p1[wkr, ob]
                        w2 = funnel(p2[wkr, q], p2[wkr, q + 1]) - p2[wkr, ob]
                        a1 = ti.Vector([ti.cast(w1[l], ti.f64) for l in ti.static(range(_LV))])
                        a2 = ti.Vector([ti.cast(w2[l], ti.f64) for l in ti.static(range(_LV))])
                        nvar = n * a2 - a1 * a1  # n times the variance sum
                        ok = (nvar > rtol * n * a2) & (nvar > 0.0)
                        var = nvar * rn
                        vf = ti.Vector([ti.cast(var[l], ti.f32) for l in ti.static(range(_LV))])
                        rbuf[wkr, i * ob_n + ob] = ti.select(ok, 1.0 / ti.sqrt(ti.max(vf, _TINY)), 0.0)
            # transpose the group's 8 rows (lanes over x) into lanes over rows
            for ob in range(ob_n):
                rows = [rbuf[wkr, i * ob_n + ob] for i in ti.static(range(_LV))]
                for j in ti.static(range(_LV)):
                    x = ob * _LV + j
                    if x < ow:
                        inv[p, rg, x] = ti.Vector([rows[i][j] for i in ti.static(range(_LV))])

    @ti.func
    def body(img: ti.template(), inv: ti.template(), c1: ti.template(), c2: ti.template(), p1: ti.template(), p2: ti.template(), rbuf: ti.template(), T, H, W, C, h, w, nch, workers, rtol):
        items = T * C * nch
        spread = _spread(workers)
        for task in range(workers * spread):
            wkr, it = _spread_task(task, spread, items)
            while it < items:
                item(img, inv, c1, c2, p1, p2, rbuf, H, W, h, w, nch, rtol, wkr, it)
                it += workers

    @ti.kernel
    def k(img: _planes_arg(elem), inv: ti.types.ndarray(dtype=V32, ndim=3),
          c1: ti.types.ndarray(dtype=VS, ndim=2), c2: ti.types.ndarray(dtype=VS, ndim=2),
          p1: ti.types.ndarray(dtype=VS, ndim=2), p2: ti.types.ndarray(dtype=VS, ndim=2),
          rbuf: ti.types.ndarray(dtype=V32, ndim=2),
          T: ti.i32, H: ti.i32, W: ti.i32, C: ti.i32, h: ti.i32, w: ti.i32,
          nch: ti.i32, workers: ti.i32, rtol: ti.f64):
        body(img, inv, c1, c2, p1, p2, rbuf, T, H, W, C, h, w, nch, workers, rtol)

    k.item = item  # for the single-launch pipeline (_fft_pipeline_kernel_v)
    return k


@ti.kernel
def _col_sums_kernel(img: ti.types.ndarray(ndim=4), c1: arr3d, c2: arr3d, T: ti.i32, H: ti.i32, W: ti.i32,
                     C: ti.i32, h: ti.i32, rows: ti.i32):
    """GPU form, step 1: c1/c2[p, y, x] = sums of I and I^2 over rows y..y+h-1 of column x.

    Work item = (plane, column, chunk of ``rows`` output rows): short loops for GPU threads.
    """
    oh = H - h + 1
    nch = (oh + rows - 1) // rows
    for it in range(T * C * W * nch):
        p = it // (W * nch)
        x = (it // nch) % W
        y0 = (it % nch) * rows
        t = p // C
        c = p % C
        s1 = ti.f64(0.0)
        s2 = ti.f64(0.0)
        for i in range(h):
            v = ti.cast(img[t, y0 + i, x, c], ti.f64)
            s1 += v
            s2 += v * v
        c1[p, y0, x] = s1
        c2[p, y0, x] = s2
        for y in range(y0 + 1, ti.min(y0 + rows, oh)):
            a = ti.cast(img[t, y + h - 1, x, c], ti.f64)
            b = ti.cast(img[t, y - 1, x, c], ti.f64)
            s1 += a - b
            s2 += a * a - b * b
            c1[p, y, x] = s1
            c2[p, y, x] = s2


@ti.kernel
def _row_sums_kernel(c1: arr3d, c2: arr3d, inv: arr3f, P: ti.i32, oh: ti.i32, ow: ti.i32, w: ti.i32,
                     cols: ti.i32, npix: ti.f64, rtol: ti.f64):
    """GPU form, step 2: slide the column sums along the rows, ``cols`` outputs per work item."""
    nch = (ow + cols - 1) // cols
    for it in range(P * oh * nch):
        p = it // (oh * nch)
        y = (it // nch) % oh
        x0 = (it % nch) * cols
        a1 = ti.f64(0.0)
        a2 = ti.f64(0.0)
        for j in range(w):
            a1 += c1[p, y, x0 + j]
            a2 += c2[p, y, x0 + j]
        for x in range(x0, ti.min(x0 + cols, ow)):
            if x > x0:
                a1 += c1[p, y, x + w - 1] - c1[p, y, x - 1]
                a2 += c2[p, y, x + w - 1] - c2[p, y, x - 1]
            var = a2 - a1 * a1 / npix
            r = ti.f64(0.0)
            if var > rtol * a2 and var > 0:
                r = 1.0 / ti.sqrt(var)
            inv[p, y, x] = ti.cast(r, ti.f32)


# --------------------------------------------------------------------------- direct numerator
@ti.kernel
def _direct_kernel(img: ti.types.ndarray(ndim=4), tz: arr3f, mu: arr1f, inv: arr3f, rinv: arr1f, out: arr3f,
                   T: ti.i32, C: ti.i32, h: ti.i32, w: ti.i32, oh: ti.i32, ow: ti.i32):
    """Direct correlation of zero-mean template tz (C, h, w), normalised, averaged over channels.

    Work item = TILE consecutive outputs of one row; the template size is a runtime argument.
    """
    inv_c = 1.0 / C
    nxb = (ow + TILE - 1) // TILE
    for it in range(T * oh * nxb):
        t = it // (oh * nxb)
        y = (it // nxb) % oh
        x0 = (it % nxb) * TILE
        total = ti.Vector.zero(ti.f32, TILE)
        for c in range(C):
            p = t * C + c
            m = mu[c]
            acc = ti.Vector.zero(ti.f32, TILE)
            if x0 + TILE <= ow:
                for i in range(h):
                    for j in range(w):
                        r = tz[c, i, j]
                        for l in ti.static(range(TILE)):
                            acc[l] += (ti.cast(img[t, y + i, x0 + j + l, c], ti.f32) - m) * r
            else:
                for i in range(h):
                    for j in range(w):
                        r = tz[c, i, j]
                        for l in ti.static(range(TILE)):
                            xx = ti.min(x0 + l, ow - 1) + j
                            acc[l] += (ti.cast(img[t, y + i, xx, c], ti.f32) - m) * r
            for l in ti.static(range(TILE)):
                x = ti.min(x0 + l, ow - 1)
                total[l] += ti.math.clamp(acc[l] * inv[p, y, x] * rinv[c], -1.0, 1.0) * inv_c
        for l in ti.static(range(TILE)):
            if x0 + l < ow:
                out[t, y, x0 + l] = total[l]


# --------------------------------------------------------------------------- FFT numerator
@functools.lru_cache(maxsize=None)
def _rows_fwd_kernel(N1, L):
    """Pack (left + i right) halves of each plane's rows, minus mu, and FFT them along the rows."""
    run = _fft.stages_func(N1, L, False, 0)
    fin = _fft.end_half(N1, 0) * 2 * N1 * L

    @ti.kernel
    def k(img: ti.types.ndarray(ndim=4), mu: arr1f, Zre: arr3f, Zim: arr3f, S: arr1f,
          twr: arr1f, twi: arr1f, T: ti.i32, H: ti.i32, C: ti.i32, Wa: ti.i32, xb: ti.i32, Wb: ti.i32,
          workers: ti.i32):
        G = (H + L - 1) // L
        items = T * C * G
        for wkr in range(workers):
            it = wkr
            while it < items:
                p = it // G
                y0 = (it % G) * L
                sb = wkr * 4 * N1 * L
                t = p // C
                c = p % C
                m = mu[c]
                for x in range(N1):  # left half [0, Wa) + i right half [xb, xb + Wb), zeros after each
                    for l in ti.static(range(L)):
                        y = ti.min(y0 + l, H - 1)
                        a = 0.0
                        b = 0.0
                        if x < Wa:
                            a = ti.cast(img[t, y, x, c], ti.f32) - m
                        if x < Wb:
                            b = ti.cast(img[t, y, xb + x, c], ti.f32) - m
                        S[sb + x * L + l] = a
                        S[sb + N1 * L + x * L + l] = b
                run(S, wkr, twr, twi)
                for x in range(N1):
                    for l in ti.static(range(L)):
                        if y0 + l < H:
                            Zre[p, y0 + l, x] = S[sb + fin + x * L + l]
                            Zim[p, y0 + l, x] = S[sb + N1 * L + fin + x * L + l]
                it += workers

    return k


@functools.lru_cache(maxsize=None)
def _cols_kernel(N0, N1, template_mode, L):
    """Along the columns: forward FFT; then either store the template spectrum (scaled), or
    multiply by conj(template spectrum) and inverse FFT, keeping the first ``oh`` rows."""
    fwd = _fft.stages_func(N0, L, False, 0)
    mid = _fft.end_half(N0, 0)
    inv = _fft.stages_func(N0, L, True, mid)
    fin = _fft.end_half(N0, mid)
    mid_off = mid * 2 * N0 * L
    fin_off = fin * 2 * N0 * L

    @ti.kernel
    def k(Zre: arr3f, Zim: arr3f, Tre: arr3f, Tim: arr3f, S: arr1f,
          twr: arr1f, twi: arr1f, P: ti.i32, C: ti.i32, Hsrc: ti.i32, oh: ti.i32, scale: ti.f32,
          workers: ti.i32):
        G = N1 // L
        items = P * G
        for wkr in range(workers):
            it = wkr
            while it < items:
                p = it // G
                k0 = (it % G) * L
                sb = wkr * 4 * N0 * L
                c = p % C
                for r in range(Hsrc):
                    for l in ti.static(range(L)):
                        S[sb + r * L + l] = Zre[p, r, k0 + l]
                        S[sb + N0 * L + r * L + l] = Zim[p, r, k0 + l]
                for r in range(Hsrc, N0):
                    for l in ti.static(range(L)):
                        S[sb + r * L + l] = 0.0
                        S[sb + N0 * L + r * L + l] = 0.0
                fwd(S, wkr, twr, twi)
                if ti.static(template_mode):
                    for r in range(N0):
                        for l in ti.static(range(L)):
                            Tre[c, r, k0 + l] = S[sb + mid_off + r * L + l] * scale
                            Tim[c, r, k0 + l] = S[sb + N0 * L + mid_off + r * L + l] * scale
                else:
                    for r in range(N0):
                        for l in ti.static(range(L)):
                            a = S[sb + mid_off + r * L + l]
                            b = S[sb + N0 * L + mid_off + r * L + l]
                            u = Tre[c, r, k0 + l]
                            v = Tim[c, r, k0 + l]
                            # (a + ib) * (u - iv)
                            S[sb + mid_off + r * L + l] = a * u + b * v
                            S[sb + N0 * L + mid_off + r * L + l] = b * u - a * v
                    inv(S, wkr, twr, twi)
                    for r in range(oh):
                        for l in ti.static(range(L)):
                            Zre[p, r, k0 + l] = S[sb + fin_off + r * L + l]
                            Zim[p, r, k0 + l] = S[sb + N0 * L + fin_off + r * L + l]
                it += workers

    return k


@functools.lru_cache(maxsize=None)
def _rows_inv_kernel(N1, L):
    """Inverse FFT along the rows, unpack the halves, normalise, clip and average the channels."""
    run = _fft.stages_func(N1, L, True, 0)
    fin = _fft.end_half(N1, 0) * 2 * N1 * L

    @ti.kernel
    def k(Zre: arr3f, Zim: arr3f, S: arr1f, twr: arr1f, twi: arr1f, inv: arr3f, rinv: arr1f,
          out: arr3f, T: ti.i32, C: ti.i32, oh: ti.i32, ow: ti.i32, owa: ti.i32, workers: ti.i32):
        G = (oh + L - 1) // L
        items = T * G
        inv_c = 1.0 / C
        for wkr in range(workers):
            it = wkr
            while it < items:
                t = it // G
                y0 = (it % G) * L
                sb = wkr * 4 * N1 * L
                for c in range(C):
                    p = t * C + c
                    rc = rinv[c]
                    for x in range(N1):
                        for l in ti.static(range(L)):
                            y = ti.min(y0 + l, oh - 1)
                            S[sb + x * L + l] = Zre[p, y, x]
                            S[sb + N1 * L + x * L + l] = Zim[p, y, x]
                    run(S, wkr, twr, twi)
                    for x in range(ow):
                        for l in ti.static(range(L)):
                            y = y0 + l
                            if y < oh:
                                num = 0.0
                                if x < owa:
                                    num = S[sb + fin + x * L + l]
                                else:
                                    num = S[sb + N1 * L + fin + (x - owa) * L + l]
                                s = ti.math.clamp(num * inv[p, y, x] * rc, -1.0, 1.0) * inv_c
                                if c == 0:
                                    out[t, y, x] = s
                                else:
                                    out[t, y, x] += s
                it += workers

    return k


# CPU forms of the three FFT kernels: the scratch holds L-vectors (one SIMD register each) and the
# kernels are compiled under _fft.vector_codegen(), so the butterflies load and store whole vectors.
# Same arithmetic as the scalar forms above. The spectrum between the passes is kept in "row-group"
# layout Z[p, rg, k]: an L-vector of rows rg*L .. rg*L+L-1 at column k, so both row passes (whose
# lanes are L rows) read and write it as whole vectors, and the column pass (whose lanes are L
# columns) moves L x L blocks with a register transpose instead of L^2 scalar stores.
VL = 8  # lanes of the CPU FFT kernels (and rows per row group)


def _vec_arr(ndim):
    return ti.types.ndarray(dtype=ti.types.vector(VL, ti.f32), ndim=ndim)


@functools.lru_cache(maxsize=None)
def _rows_fwd_kernel_v(N0, N1, L, elem):
    """CPU form of :func:`_rows_fwd_kernel`: the image is read as planes of 8-column vectors
    (``_planes``), a block of 8 rows x 8 columns at a time, transposed in registers into the 8
    column vectors (lanes over rows) the transform takes, straight into the row group's place in
    the spectrum ``Z`` (:meth:`TemplateMatcher._spectrum_bufs`), where it is transformed in place.
    Columns past ``Wa`` (``Wb``) are zeroed after the blocks: the blocks may reach into them, and
    a template's padding must be 0."""
    assert L == VL
    run = _fft.inplace_func(N1, False)
    G0 = -(-N0 // L)  # row groups of a plane in Z

    @ti.func
    def load_half(img: ti.template(), S: ti.template(), at, p, y0, H, b0, nb, m):
        ys = [ti.min(y0 + l, H - 1) for l in ti.static(range(L))]
        for b in range(nb):
            blk = [img[p, ys[l], b0 + b] for l in ti.static(range(L))]
            # each row to float32 first (one vector conversion), then the transpose
            rows = [ti.Vector([ti.cast(blk[l][j], ti.f32) for j in ti.static(range(L))]) - m for l in ti.static(range(L))]
            for j in ti.static(range(L)):
                S[at + b * L + j] = ti.Vector([rows[l][j] for l in ti.static(range(L))])

    @ti.func
    def item(img: ti.template(), mu: ti.template(), Z: ti.template(), twr: ti.template(), twi: ti.template(), H, C, Wa, xb, Wb, it):
        G = (H + L - 1) // L
        p = it // G  # plane
        rg = it % G
        y0 = rg * L
        sb = (p * G0 + rg) * 2 * N1
        m = mu[p % C]
        load_half(img, Z, sb, p, y0, H, 0, (Wa + L - 1) // L, m)
        load_half(img, Z, sb + N1, p, y0, H, xb // L, (Wb + L - 1) // L, m)
        for x in range(Wa, N1):
            Z[sb + x] = ti.Vector.zero(ti.f32, L)
        for x in range(Wb, N1):
            Z[sb + N1 + x] = ti.Vector.zero(ti.f32, L)
        run(Z, sb, twr, twi)  # the spectrum in _fft.inplace_order: the template's is too

    @ti.func
    def body(img: ti.template(), mu: ti.template(), Z: ti.template(), twr: ti.template(), twi: ti.template(), T, H, C, Wa, xb, Wb, workers):
        G = (H + L - 1) // L
        items = T * C * G
        spread = _spread(workers)
        for task in range(workers * spread):
            wkr, it = _spread_task(task, spread, items)
            while it < items:
                item(img, mu, Z, twr, twi, H, C, Wa, xb, Wb, it)
                it += workers

    @ti.kernel
    def k(img: _planes_arg(elem), mu: arr1f, Z: _vec_arr(1),
          twr: arr1f, twi: arr1f, T: ti.i32, H: ti.i32, C: ti.i32, Wa: ti.i32, xb: ti.i32, Wb: ti.i32,
          workers: ti.i32):
        body(img, mu, Z, twr, twi, T, H, C, Wa, xb, Wb, workers)

    k.body = body
    k.item = item  # for the single-launch pipeline (_fft_pipeline_kernel_v)
    return k


@functools.lru_cache(maxsize=None)
def _cols_kernel_v(N0, N1, template_mode, L):
    assert L == VL
    fwd = _fft.inplace_func(N0, False)
    inv = _fft.inplace_func(N0, True)
    G0 = -(-N0 // L)  # row groups of a plane in Z

    @ti.func
    def load_block(Z: ti.template(), at):
        """The L x L block at Z[at ..] (8 columns of a row group) as L vectors over columns (a transpose)."""
        cols = [Z[at + j] for j in ti.static(range(L))]
        return [ti.Vector([cols[j][i] for j in ti.static(range(L))]) for i in ti.static(range(L))]

    @ti.func
    def item(Z: ti.template(), Tre: ti.template(), Tim: ti.template(), S: ti.template(), twr: ti.template(), twi: ti.template(), C, Hsrc, oh, scale, wkr, it):
        G = N1 // L
        p = it // G
        k0 = (it % G) * L
        sb = wkr * 2 * N0
        c = p % C
        for rg in range((Hsrc + L - 1) // L):
            zb = (p * G0 + rg) * 2 * N1 + k0
            re = load_block(Z, zb)
            im = load_block(Z, zb + N1)
            for i in ti.static(range(L)):
                r = rg * L + i
                if r < Hsrc:
                    S[sb + r] = re[i]
                    S[sb + N0 + r] = im[i]
        for r in range(Hsrc, N0):
            S[sb + r] = ti.Vector.zero(ti.f32, L)
            S[sb + N0 + r] = ti.Vector.zero(ti.f32, L)
        fwd(S, sb, twr, twi)
        if ti.static(template_mode):
            for r in range(N0):
                a = S[sb + r] * scale
                b = S[sb + N0 + r] * scale
                Tre[c, k0 // L, r] = a
                Tim[c, k0 // L, r] = b
        else:
            for r in range(N0):
                a = S[sb + r]
                b = S[sb + N0 + r]
                u = Tre[c, k0 // L, r]
                v = Tim[c, k0 // L, r]
                # (a + ib) * (u - iv)
                S[sb + r] = a * u + b * v
                S[sb + N0 + r] = b * u - a * v
            inv(S, sb, twr, twi)
            for rg in range((oh + L - 1) // L):
                # rows past N0 (tiny transforms only) are left as they are; rows_inv never reads them
                rows_re = [S[sb + ti.min(rg * L + i, N0 - 1)] for i in ti.static(range(L))]
                rows_im = [S[sb + N0 + ti.min(rg * L + i, N0 - 1)] for i in ti.static(range(L))]
                zb = (p * G0 + rg) * 2 * N1 + k0
                for j in ti.static(range(L)):
                    Z[zb + j] = ti.Vector([rows_re[i][j] for i in ti.static(range(L))])
                    Z[zb + N1 + j] = ti.Vector([rows_im[i][j] for i in ti.static(range(L))])

    @ti.func
    def body(Z: ti.template(), Tre: ti.template(), Tim: ti.template(), S: ti.template(), twr: ti.template(), twi: ti.template(), P, C, Hsrc, oh, scale, workers):
        G = N1 // L
        items = P * G
        spread = _spread(workers)
        for task in range(workers * spread):
            wkr, it = _spread_task(task, spread, items)
            while it < items:
                item(Z, Tre, Tim, S, twr, twi, C, Hsrc, oh, scale, wkr, it)
                it += workers

    @ti.kernel
    def k(Z: _vec_arr(1), Tre: _vec_arr(3), Tim: _vec_arr(3), S: _vec_arr(1),
          twr: arr1f, twi: arr1f, P: ti.i32, C: ti.i32, Hsrc: ti.i32, oh: ti.i32, scale: ti.f32,
          workers: ti.i32):
        body(Z, Tre, Tim, S, twr, twi, P, C, Hsrc, oh, scale, workers)

    k.body = body
    k.item = item  # for the single-launch pipeline (_fft_pipeline_kernel_v)
    return k


@functools.lru_cache(maxsize=None)
def _rows_inv_kernel_v(N0, N1, L, C, with_stats=False):
    """CPU form of :func:`_rows_inv_kernel` for ``C`` channels: each channel's row group is
    transformed in place in ``Z``, then normalisation, clipping and the channel mean run on whole vectors (``inv`` in
    row-group layout), and each output row group is written once. ``with_stats``: also the per-row
    partials of :func:`_stats_kernel` (max and first argmax over columns [x0, x1), float64 sum and
    sum of squares in column order), from the values while they are in registers: the same numbers
    as running that kernel on the surface afterwards (scores are finite, so every row's range has a
    maximum above the start value)."""
    assert L == VL
    run = _fft.inplace_func(N1, True)
    G0 = -(-N0 // L)  # row groups of a plane in Z

    @ti.func
    def item(Z: ti.template(), twr: ti.template(), twi: ti.template(), inv: ti.template(), rinv: ti.template(), out: ti.template(), oh, ow, owa, rmax: ti.template(), rarg: ti.template(), rsum: ti.template(), rsq: ti.template(), x0, x1, it):
        G = (oh + L - 1) // L
        inv_c = 1.0 / C
        t = it // G
        rg = it % G
        y0 = rg * L
        for c in ti.static(range(C)):
            run(Z, ((t * C + c) * G0 + rg) * 2 * N1, twr, twi)
        vs = ti.Vector.zero(ti.f64, L)
        vq = ti.Vector.zero(ti.f64, L)
        vbest = ti.Vector.zero(ti.f32, L) - 3.0e38
        varg = ti.Vector.zero(ti.i32, L) + x0
        for x in range(ow):
            acc = ti.Vector.zero(ti.f32, L)
            for c in ti.static(range(C)):
                sb = ((t * C + c) * G0 + rg) * 2 * N1
                num = ti.Vector.zero(ti.f32, L)
                if x < owa:
                    num = Z[sb + x]
                else:
                    num = Z[sb + N1 + (x - owa)]
                s = ti.math.clamp(num * inv[t * C + c, rg, x] * rinv[c], -1.0, 1.0) * inv_c
                if ti.static(c == 0):
                    acc = s
                else:
                    acc = acc + s
            if ti.static(with_stats):
                d = ti.Vector([ti.cast(acc[l], ti.f64) for l in ti.static(range(L))])
                vs = vs + d
                vq = vq + d * d
                better = (acc > vbest) & (x >= x0) & (x < x1)
                vbest = ti.select(better, acc, vbest)
                varg = ti.select(better, x, varg)
            if y0 + L <= oh:
                for l in ti.static(range(L)):
                    out[t, y0 + l, x] = acc[l]
            else:
                for l in ti.static(range(L)):
                    if y0 + l < oh:
                        out[t, y0 + l, x] = acc[l]
        if ti.static(with_stats):
            for l in ti.static(range(L)):
                if y0 + l < oh:
                    rmax[t, y0 + l] = vbest[l]
                    rarg[t, y0 + l] = varg[l]
                    rsum[t, y0 + l] = vs[l]
                    rsq[t, y0 + l] = vq[l]

    @ti.func
    def body(Z: ti.template(), twr: ti.template(), twi: ti.template(), inv: ti.template(), rinv: ti.template(), out: ti.template(), T, oh, ow, owa, workers, rmax: ti.template(), rarg: ti.template(), rsum: ti.template(), rsq: ti.template(), x0, x1):
        G = (oh + L - 1) // L
        items = T * G
        spread = _spread(workers)
        for task in range(workers * spread):
            wkr, it = _spread_task(task, spread, items)
            while it < items:
                item(Z, twr, twi, inv, rinv, out, oh, ow, owa, rmax, rarg, rsum, rsq, x0, x1, it)
                it += workers

    @ti.kernel
    def k(Z: _vec_arr(1), twr: arr1f, twi: arr1f, inv: _vec_arr(3),
          rinv: arr1f, out: arr3f, T: ti.i32, oh: ti.i32, ow: ti.i32, owa: ti.i32, workers: ti.i32,
          rmax: arr2f, rarg: ti.types.ndarray(dtype=ti.i32, ndim=2), rsum: arr2d, rsq: arr2d,
          x0: ti.i32, x1: ti.i32):
        body(Z, twr, twi, inv, rinv, out, T, oh, ow, owa, workers, rmax, rarg, rsum, rsq, x0, x1)

    k.item = item  # for the single-launch pipeline (_fft_pipeline_kernel_v)
    return k


@functools.lru_cache(maxsize=None)
def _template_kernel_v(N0, N1):
    """The template's spectrum on CPU (rows forward, then columns in template mode) as one launch
    (:class:`TemplateMatcher`'s constructor; a one-shot call does it in the frame's launch)."""
    rows_fwd = _rows_fwd_kernel_v(N0, N1, VL, "<f4").body
    cols = _cols_kernel_v(N0, N1, True, VL).body

    @ti.func
    def body(timg: ti.template(), mu: ti.template(), Z: ti.template(), Tre: ti.template(), Tim: ti.template(), S2: ti.template(), tw1r: ti.template(), tw1i: ti.template(), tw0r: ti.template(), tw0i: ti.template(), C, h, w, wk1, wk2, scale):
        rows_fwd(timg, mu, Z, tw1r, tw1i, 1, h, C, w, 0, 0, wk1)
        cols(Z, Tre, Tim, S2, tw0r, tw0i, C, C, h, 0, scale, wk2)

    @ti.kernel
    def k(timg: _planes_arg("<f4"), mu: arr1f, Z: _vec_arr(1), Tre: _vec_arr(3), Tim: _vec_arr(3), S2: _vec_arr(1),
          tw1r: arr1f, tw1i: arr1f, tw0r: arr1f, tw0i: arr1f, C: ti.i32, h: ti.i32, w: ti.i32, wk1: ti.i32,
          wk2: ti.i32, scale: ti.f32):
        body(timg, mu, Z, Tre, Tim, S2, tw1r, tw1i, tw0r, tw0i, C, h, w, wk1, wk2, scale)

    return k


#: Frames from this size up run the CPU FFT path as one launch (:func:`_fft_pipeline_kernel_v`). It
#: compiles once per geometry in ~10 s (then Taichi's offline cache keeps it), so small frames,
#: where many geometries are common and the work is short, keep the separately compiled kernels.
_PIPELINE_MIN_PIXELS = 256 * 256

#: Iterations per task of a Taichi 1.7.4 CPU range-for with a runtime bound (see ``CPU_SPREAD``).
_CPU_TASK = 512
#: Participants of the one-launch kernel; None: one per CPU thread (tests set more).
_PIPELINE_WORKERS = None
#: ``geom`` of the one-launch kernel: parameters in ``[0, _GEOM_CTR)``, then per stage a claim
#: counter (``_GEOM_CTR + s``) and a done counter (``_GEOM_CTR + _STAGES + s``).
_GEOM_CTR = 16
_STAGES = 8
_GEOM_LEN = _GEOM_CTR + 2 * _STAGES


@ti.func
def _claim(ctr: ti.template(), s: ti.template()):
    """The next work item of stage ``s`` (counters in ``ctr``; see _fft_pipeline_kernel_v)."""
    return ti.atomic_add(ctr[_GEOM_CTR + s], 1)


@ti.func
def _done(ctr: ti.template(), s: ti.template()):
    ti.atomic_add(ctr[_GEOM_CTR + _STAGES + s], 1)


@ti.func
def _wait(ctr: ti.template(), s: ti.template(), n):
    """Until all ``n`` items of stage ``s`` are done (an atomic read: it cannot be hoisted)."""
    while ti.atomic_add(ctr[_GEOM_CTR + _STAGES + s], 0) < n:
        pass


@functools.lru_cache(maxsize=None)
def _fft_pipeline_kernel_v(N0, N1, C, s, integer, elem, with_stats, with_template=False, serial=False):
    """The CPU FFT path (denominators, rows forward, columns, rows inverse) as one launch with one
    parallel loop. Each parallel loop costs ~75-250 us here (Taichi's thread pool wakes its
    threads and the caller waits on a condition variable; on this VM a sleeping vCPU is slow to
    wake), more than a stage's work for one 640x480 frame, so the stages run inside one loop:

    * the loop has ``workers`` participants (one per CPU thread; iteration ``wkr * _CPU_TASK``,
      so each is a task of its own), each with its scratch row ``wkr``;
    * a participant claims the items of a stage one at a time from an atomic counter in
      ``geom``, counts each one done, and before a stage that reads another's results waits
      until all of that stage's items are done.

    A participant waits only for items that another running participant has claimed, so the
    launch finishes whichever threads run and in whatever order (one thread alone does all the
    work), and a thread that starts late takes a share of what is left instead of holding up a
    fixed half. A waiting participant spins (Taichi kernels cannot sleep): on a machine with more
    busy threads than cores a wait can last until the OS runs the participant it waits for.
    Stages: the denominators (independent: no wait), rows forward, columns (after
    the rows), rows inverse (after the columns and the denominators). ``with_template``: the
    template's spectrum first, rows then columns (one-shot :func:`match_template`; ``timg`` and
    ``tscale`` describe it), which the frame's stages wait for. ``serial``: one participant,
    the loop in the calling thread (``cpu_max_num_threads=1``: no thread pool at all)."""
    L = VL
    den = _inv_std_kernel_x(s, integer, elem).item
    rows_fwd = _rows_fwd_kernel_v(N0, N1, L, elem).item
    cols = _cols_kernel_v(N0, N1, False, L).item
    rows_inv = _rows_inv_kernel_v(N0, N1, L, C, with_stats).item
    t_rows = _rows_fwd_kernel_v(N0, N1, L, "<f4").item
    t_cols = _cols_kernel_v(N0, N1, True, L).item
    VS = ti.types.vector(_LV, ti.u32 if integer else ti.f64)
    V32 = ti.types.vector(_LV, ti.f32)
    sums = ti.types.ndarray(dtype=VS, ndim=2)
    T_ROWS, T_COLS, DEN, ROWS, COLS, INV = range(6)

    @ti.kernel
    def k(img: _planes_arg(elem), inv: ti.types.ndarray(dtype=V32, ndim=3),
          c1: sums, c2: sums, p1: sums, p2: sums, rbuf: ti.types.ndarray(dtype=V32, ndim=2),
          mu: arr1f, Z: _vec_arr(1), S2: _vec_arr(1),
          tw1r: arr1f, tw1i: arr1f, tw0r: arr1f, tw0i: arr1f, Tre: _vec_arr(3), Tim: _vec_arr(3), rinv: arr1f,
          out: arr3f, rmax: arr2f, rarg: ti.types.ndarray(dtype=ti.i32, ndim=2), rsum: arr2d, rsq: arr2d,
          geom: ti.types.ndarray(dtype=ti.i32, ndim=1), rtol: ti.f64, timg: _planes_arg("<f4"), tscale: ti.f32):
        for i in ti.static(range(_GEOM_CTR, _GEOM_LEN)):  # a serial task before the loop
            geom[i] = 0
        # the integer parameters come in one array: Taichi's Python side costs ~5-10 us per argument
        T, H, W, h, w, nch, workers = geom[0], geom[1], geom[2], geom[3], geom[4], geom[5], geom[6]
        Wa, xb, Wb, oh, ow, owa, x0, x1 = geom[7], geom[8], geom[9], geom[10], geom[11], geom[12], geom[13], geom[14]
        P = T * C
        n_den = P * nch
        n_rows = P * ((H + L - 1) // L)
        n_cols = P * (N1 // L)
        n_inv = T * ((oh + L - 1) // L)
        n_trows = C * ((h + L - 1) // L)
        n_tcols = C * (N1 // L)
        if ti.static(serial):
            ti.loop_config(serialize=True)
        for task in range(workers * _CPU_TASK):
            if task % _CPU_TASK == 0:
                wkr = task // _CPU_TASK
                if ti.static(with_template):
                    it = _claim(geom, T_ROWS)
                    while it < n_trows:
                        t_rows(timg, mu, Z, tw1r, tw1i, h, C, w, 0, 0, it)
                        _done(geom, T_ROWS)
                        it = _claim(geom, T_ROWS)
                it = _claim(geom, DEN)
                while it < n_den:
                    den(img, inv, c1, c2, p1, p2, rbuf, H, W, h, w, nch, rtol, wkr, it)
                    _done(geom, DEN)
                    it = _claim(geom, DEN)
                if ti.static(with_template):
                    _wait(geom, T_ROWS, n_trows)
                    it = _claim(geom, T_COLS)
                    while it < n_tcols:
                        t_cols(Z, Tre, Tim, S2, tw0r, tw0i, C, h, 0, tscale, wkr, it)
                        _done(geom, T_COLS)
                        it = _claim(geom, T_COLS)
                    _wait(geom, T_COLS, n_tcols)  # Z is then overwritten by the frames
                it = _claim(geom, ROWS)
                while it < n_rows:
                    rows_fwd(img, mu, Z, tw1r, tw1i, H, C, Wa, xb, Wb, it)
                    _done(geom, ROWS)
                    it = _claim(geom, ROWS)
                _wait(geom, ROWS, n_rows)
                it = _claim(geom, COLS)
                while it < n_cols:
                    cols(Z, Tre, Tim, S2, tw0r, tw0i, C, H, oh, 1.0, wkr, it)
                    _done(geom, COLS)
                    it = _claim(geom, COLS)
                _wait(geom, COLS, n_cols)
                _wait(geom, DEN, n_den)
                it = _claim(geom, INV)
                while it < n_inv:
                    rows_inv(Z, tw1r, tw1i, inv, rinv, out, oh, ow, owa, rmax, rarg, rsum, rsq, x0, x1, it)
                    _done(geom, INV)
                    it = _claim(geom, INV)

    return k


# --------------------------------------------------------------------------- statistics
@ti.kernel
def _stats_kernel(s: arr3f, rmax: arr2f, rarg: ti.types.ndarray(dtype=ti.i32, ndim=2), rsum: arr2d, rsq: arr2d,
                  T: ti.i32, sh: ti.i32, sw: ti.i32, x0: ti.i32, x1: ti.i32):
    """Per row: max and first argmax over columns [x0, x1); sum and sum of squares over the whole row."""
    for it in range(T * sh):
        t = it // sh
        y = it % sh
        best = s[t, y, x0]
        arg = x0
        a = ti.f64(0.0)
        b = ti.f64(0.0)
        for x in range(sw):
            v = s[t, y, x]
            a += ti.cast(v, ti.f64)
            b += ti.cast(v, ti.f64) * ti.cast(v, ti.f64)
            if x >= x0 and x < x1 and v > best:
                best = v
                arg = x
        rmax[t, y] = best
        rarg[t, y] = arg
        rsum[t, y] = a
        rsq[t, y] = b


@ti.kernel
def _stats_kernel_v(s: arr3f, rmax: arr2f, rarg: ti.types.ndarray(dtype=ti.i32, ndim=2), rsum: arr2d, rsq: arr2d,
                    T: ti.i32, sh: ti.i32, sw: ti.i32, x0: ti.i32, x1: ti.i32):
    """CPU form of :func:`_stats_kernel` (compiled under ``_fft.vector_codegen``): 8 columns per
    vector. Each lane keeps its first maximum (strict ``>``), the lanes are merged by value and then
    by the smaller column, and the tail columns after them, so the argmax is the row's first
    maximum exactly as in the scalar form; the float64 sums are grouped by lane."""
    for it in range(T * sh):
        t = it // sh
        y = it % sh
        nb = sw // 8
        vs = ti.Vector.zero(ti.f64, 8)
        vq = ti.Vector.zero(ti.f64, 8)
        vbest = ti.Vector.zero(ti.f32, 8) - 3.0e38
        varg = ti.Vector.zero(ti.i32, 8) + sw
        lane = ti.Vector([l for l in ti.static(range(8))], ti.i32)
        for b in range(nb):
            v = ti.Vector([s[t, y, b * 8 + l] for l in ti.static(range(8))])
            d = ti.Vector([ti.cast(v[l], ti.f64) for l in ti.static(range(8))])
            vs = vs + d
            vq = vq + d * d
            xs = lane + b * 8
            better = (xs >= x0) & (xs < x1) & (v > vbest)
            vbest = ti.select(better, v, vbest)
            varg = ti.select(better, xs, varg)
        best = ti.f32(-3.0e38)
        arg = sw
        for l in ti.static(range(8)):
            if vbest[l] > best or (vbest[l] == best and varg[l] < arg):
                best = vbest[l]
                arg = varg[l]
        a = vs.sum()
        q = vq.sum()
        for x in range(nb * 8, sw):
            v = s[t, y, x]
            a += ti.cast(v, ti.f64)
            q += ti.cast(v, ti.f64) * ti.cast(v, ti.f64)
            if x >= x0 and x < x1 and v > best:
                best = v
                arg = x
        if arg == sw:  # region empty in this row: as the scalar form, report its first column
            best = s[t, y, x0]
            arg = x0
        rmax[t, y] = best
        rarg[t, y] = arg
        rsum[t, y] = a
        rsq[t, y] = q


def surface_stats(surface, region=None):
    """Maximum, argmax (``cv2.minMaxLoc`` ties), mean and standard deviation of a surface.

    Parameters
    ----------
    surface : ndarray, shape (sh, sw) or (T, sh, sw)
        float32 (float64 is converted).
    region : (x, y, w, h), optional
        Restrict the maximum to top-left positions in this rectangle, clipped to the surface
        (mean and std stay over the whole surface).

    Returns
    -------
    SurfaceStats
        Scalars for one surface, arrays ``(T,)`` for a batch. One kernel pass computes per-row
        partials (max, first argmax, sum, sum of squares in float64); NumPy combines the rows.
    """
    batched = check_surface(surface)
    ensure_init()
    s = np.ascontiguousarray(surface if batched else surface[None], dtype=np.float32)
    T, sh, sw = s.shape
    x0, y0, x1, y1 = check_region(region, sh, sw)
    rmax = np.empty((T, sh), np.float32)
    rarg = np.empty((T, sh), np.int32)
    rsum = np.empty((T, sh), np.float64)
    rsq = np.empty((T, sh), np.float64)
    if current_arch() == "cpu":
        with _fft.vector_codegen():
            _stats_kernel_v(s, rmax, rarg, rsum, rsq, T, sh, sw, x0, x1)
    else:
        _stats_kernel(s, rmax, rarg, rsum, rsq, T, sh, sw, x0, x1)
    return _combine_stats(rmax, rarg, rsum, rsq, sh, sw, y0, y1, batched)


def _combine_stats(rmax, rarg, rsum, rsq, sh, sw, y0, y1, batched):
    """SurfaceStats from per-row partials (``(T, sh)`` arrays) of rows y0 .. y1-1 (max) and all (moments)."""
    T = rmax.shape[0]
    sub = rmax[:, y0:y1]
    iy = np.argmax(sub, axis=1)  # first row holding the maximum, as minMaxLoc's row-major scan
    ts = np.arange(T)
    mx = sub[ts, iy]
    xs = rarg[:, y0:y1][ts, iy].astype(np.int64)
    ys = (iy + y0).astype(np.int64)
    n = sh * sw
    mean = rsum.sum(axis=1) / n
    var = np.maximum(rsq.sum(axis=1) / n - mean * mean, 0.0)
    std = np.sqrt(var)
    if batched:
        return SurfaceStats(mx.astype(np.float32), xs, ys, mean, std)
    return SurfaceStats(float(mx[0]), int(xs[0]), int(ys[0]), float(mean[0]), float(std[0]))


# --------------------------------------------------------------------------- planning
def _fft_geometry(H, W, h, w):
    """Transform sizes and the split of each plane into a left half (output columns [0, owa),
    image columns [0, Wa)) and a right half (outputs [owa, ow), image columns [owa, owa + Wb)).
    ``owa`` is a multiple of 8 (the CPU kernels load the right half as whole 8-column blocks),
    the one nearest ``ow / 2`` that needs the shorter transform."""
    oh, ow = H - h + 1, W - w + 1

    def halves(owa):
        owb = ow - owa
        return owa + w - 1, (owb + w - 1 if owb > 0 else 0)

    owa = ow
    if ow > 8:
        owa = min((8 * (ow // 16), 8 * -(-ow // 16)), key=lambda a: (max(halves(a)), -a))
        owa = max(owa, 8)
    Wa, Wb = halves(owa)
    N0 = _fft.next_fft_size(H)
    N1 = _fft.next_fft_size(max(Wa, Wb, 8), 8)  # column groups of 8 lanes on CPU
    return dict(oh=oh, ow=ow, owa=owa, Wa=Wa, xb=owa, Wb=Wb, N0=N0, N1=N1)


def choose_method(image_hw, template_hw):
    """``"direct"`` or ``"fft"``: which numerator path ``method="auto"`` takes for these sizes.

    A cost model in multiply-adds per plane: the direct path does ``oh * ow * h * w``; the FFT path
    ~``c * N0 * N1 * log2(N0 * N1)`` for its four passes of 1-D transforms (``c`` measured on this
    machine: 10 on the CPU backend, 100 on other archs, whose FFT items run serially per thread).
    """
    (H, W), (h, w) = image_hw, template_hw
    g = _fft_geometry(H, W, h, w)
    direct = g["oh"] * g["ow"] * h * w
    cost = _FFT_COST if current_arch() in (None, "cpu") else _FFT_COST_OTHER
    fft = cost * g["N0"] * g["N1"] * math.log2(g["N0"] * g["N1"])
    return "direct" if direct <= fft else "fft"


_FFT_COST = 10.0  # measured here on cpu: an FFT-path "unit" costs ~10 direct multiply-adds
# GPU archs run the direct path one short item per 8 outputs (massively parallel) but each FFT
# work item serially; on lavapipe here a unit cost ~110 multiply-adds (160x120, 16x16: 316 vs 65 ms).
_FFT_COST_OTHER = 100.0

# Work buffers (not results) of the last few match_template geometries, so that one-shot calls in a
# loop do not allocate ~MBs of Taichi ndarrays every frame. Only match_template uses it.
_WORKSPACES = {}


class TemplateMatcher:
    """A template prepared for matching against image after image of one shape.

    Parameters
    ----------
    template : ndarray, shape (h, w) or (h, w, 3)
        uint8, uint16 or float32, finite.
    image_shape : tuple
        Shape of one image, ``(H, W)`` or ``(H, W, 3)`` (a batch's shape is accepted too).
    method : {"auto", "direct", "fft"}
        Numerator path; ``"auto"`` picks by :func:`choose_method`. The chosen path is in
        ``.method`` (``"constant"`` when every template channel is flat: the surface is all zeros).

    Notes
    -----
    Construction computes the template's zero-mean channels, their norms and (FFT path) their
    spectra once, and allocates the work buffers; :meth:`surface` then costs only the per-frame
    work. Use it from the thread that initialised Taichi.
    """

    def __init__(self, template, image_shape, *, method="auto", _shared=False):
        ensure_init()
        check_template(template)
        if method not in _METHODS:
            raise ValueError(f"method must be 'auto', 'direct' or 'fft'; got {method!r}")
        try:
            image_shape = tuple(int(s) for s in image_shape)
        except TypeError:
            raise TypeError(f"image_shape must be a tuple of ints; got {image_shape!r}")
        _, _, H, W, C = check_image_shape(image_shape, template.shape, name="image_shape")
        h, w = template.shape[:2]
        self.template = np.array(template)
        self.image_shape = (H, W) if C == 1 else (H, W, 3)
        self.surface_shape = (H - h + 1, W - w + 1)
        self._C = C
        self._h, self._w, self._H, self._W = h, w, H, W
        self.method = choose_method((H, W), (h, w)) if method == "auto" else method
        if method == "auto" and current_arch() != "cpu" and C * h * w > _MAX_ITEM_ITERATIONS:
            self.method = "fft"

        self._method = self.method  # the numerator path, kept while a flat template makes it "constant"
        self._bufs = {}
        self._L = _lanes()
        self._vec = current_arch() == "cpu"  # vector-scratch FFT kernels (see _fft.vector_codegen)
        if self._vec:
            self._L = VL
        if _shared:
            self._share_buffers()
        self._template_stats()
        if self.method == "direct" and current_arch() != "cpu" and C * h * w > _MAX_ITEM_ITERATIONS:
            raise ValueError(
                f"method='direct' with a {h}x{w}x{C} template needs {C * h * w} loop iterations per work "
                f"item, more than the {current_arch()} backend runs reliably here (Mesa lavapipe stops "
                f"shader loops after ~65k iterations); use method='fft' or 'auto'")
        if self.method == "fft":
            self._prepare_fft(defer=_shared)  # one-shot: the transform in the frame's launch

    def _template_stats(self):
        """The template's zero-mean channels, their means and inverse norms, and ``.method``."""
        h, w, C = self._h, self._w, self._C
        t64 = self.template.astype(np.float64).reshape(h, w, C)
        means = t64.mean(axis=(0, 1))
        zero = t64 - means
        var = (zero * zero).sum(axis=(0, 1))
        sq = (t64 * t64).sum(axis=(0, 1))
        ok = (var > ZERO_VARIANCE_RTOL * sq) & (var > 0)
        self._rinv = np.where(ok, 1.0 / np.sqrt(np.where(ok, var, 1.0)), 0.0).astype(np.float32)
        self._mu = means.astype(np.float32)
        self._tz = np.ascontiguousarray(zero.transpose(2, 0, 1), dtype=np.float32)  # (C, h, w)
        # every channel of the template flat: the surface is all 0
        self.method = self._method if np.any(self._rinv) else "constant"

    def set_template(self, template):
        """Replace the template by another of the same shape, keeping the work buffers.

        For a tracker that updates its template: the same surfaces as a new
        ``TemplateMatcher(template, image_shape, method=...)`` without allocating its buffers
        again; on the CPU backend with frames of 256 x 256 and up, the new template's transform
        runs inside the next surface's launch (as in a one-shot :func:`match_template`).

        Parameters
        ----------
        template : ndarray, shape (h, w) or (h, w, 3)
            The shape and channel count of the current template; uint8, uint16 or float32, finite.
        """
        check_template_update(template, self.template)
        self.template = np.array(template)
        self._template_stats()
        if self.method == "fft":
            self._prepare_fft(defer=True)

    # ---------------------------------------------------------------- buffers
    def _buf(self, name, dtype, shape):
        key = (name, shape)
        b = self._bufs.get(key)
        if b is None:
            b = ti.ndarray(dtype, shape=shape)
            self._bufs[key] = b
        return b

    def _share_buffers(self):
        """Take work buffers from a recent matcher of the same geometry (one-shot calls reuse them)."""
        key = (self._H, self._W, self._C, self._h, self._w, self.method, current_arch())
        bufs = _WORKSPACES.pop(key, None)
        if bufs is not None:
            self._bufs = bufs
        _WORKSPACES[key] = self._bufs
        while len(_WORKSPACES) > 4:
            _WORKSPACES.pop(next(iter(_WORKSPACES)))

    def _scratch(self, name, workers, n):  # see _fft.scratch / _fft.inplace_scratch
        if self._vec:
            key = (name, workers, n, "vec")
            b = self._bufs.get(key)
            if b is None:
                b = self._bufs[key] = _fft.inplace_scratch(workers, n, self._L)
            return b
        return self._buf(name, ti.f32, (workers * 4 * n * self._L,))

    def _spectrum_bufs(self, planes):
        """The spectrum between the FFT passes, a tuple of the kernels' array arguments: real and
        imaginary parts ``(planes, N0, N1)``, or for the CPU kernels one array of VL-vectors in
        row-group layout: for each plane and group of VL rows, the real then the imaginary parts
        of its N1 columns (``2 * N1`` vectors, the layout of :func:`._fft.inplace_func`, so the
        row transforms run in place there)."""
        N0, N1 = self._g["N0"], self._g["N1"]
        if not self._vec:
            return self._buf("Zre", ti.f32, (planes, N0, N1)), self._buf("Zim", ti.f32, (planes, N0, N1))
        key = ("Zv", planes, N0, N1)
        if key not in self._bufs:
            self._bufs[key] = (ti.Vector.ndarray(VL, ti.f32, shape=(planes * -(-N0 // VL) * 2 * N1,)),)
        return self._bufs[key]

    def _fft_kernels(self, template_mode=False, elem=None, stats=False):
        """(rows forward, columns, rows inverse) kernels and the context to launch them in (``elem``:
        the CPU kernels' frame dtype)."""
        g, L = self._g, self._L
        if self._vec:
            return (_rows_fwd_kernel_v(g["N0"], g["N1"], L, elem), _cols_kernel_v(g["N0"], g["N1"], template_mode, L),
                    _rows_inv_kernel_v(g["N0"], g["N1"], L, self._C, stats), _fft.vector_codegen())
        return (_rows_fwd_kernel(g["N1"], L), _cols_kernel(g["N0"], g["N1"], template_mode, L),
                _rows_inv_kernel(g["N1"], L), contextlib.nullcontext())

    def _prepare_fft(self, defer=False):
        """The FFT path's geometry, twiddles and buffers, and the template's spectrum; ``defer``:
        on the CPU one-launch path, left to the next frame's launch (``self._pending``)."""
        g = _fft_geometry(self._H, self._W, self._h, self._w)
        self._g = g
        C, h, w, N0, N1 = self._C, self._h, self._w, g["N0"], g["N1"]
        self._tw0 = _fft.twiddles(N0)
        self._tw1 = _fft.twiddles(N1)
        if self._vec:  # the template's spectrum as 8-column vectors, column group after column group
            key = ("Tv", C, N0, N1)
            if key not in self._bufs:
                self._bufs[key] = (ti.Vector.ndarray(VL, ti.f32, shape=(C, N1 // VL, N0)),
                                   ti.Vector.ndarray(VL, ti.f32, shape=(C, N1 // VL, N0)))
            self._Tre, self._Tim = self._bufs[key]
        else:
            self._Tre = self._buf("Tre", ti.f32, (C, N0, N1))
            self._Tim = self._buf("Tim", ti.f32, (C, N0, N1))
        Z = self._spectrum_bufs(C)
        timg = np.ascontiguousarray(self.template.reshape(1, h, w, C), dtype=np.float32)  # one kernel for all dtypes
        if self._vec:
            timg = self._planes(timg, keep=False)
        L = self._L
        G1 = (h + L - 1) // L
        self._pending = None
        if self._vec and defer and self._H * self._W >= _PIPELINE_MIN_PIXELS:
            self._pending = (timg, 1.0 / (N0 * N1))
            return
        wk = _workers(C * G1)
        wk2 = _workers(C * (N1 // L))
        S2 = self._scratch("t2", wk2, N0)
        if self._vec:  # one launch; the rows are transformed in place in Z
            with _fft.vector_codegen():
                _template_kernel_v(N0, N1)(timg, self._mu, *Z, self._Tre, self._Tim, S2, *self._tw1, *self._tw0,
                                           C, h, w, wk, wk2, 1.0 / (N0 * N1))
            return
        S = self._scratch("t1", wk, N1)
        rows_fwd, cols, _, ctx = self._fft_kernels(template_mode=True)
        with ctx:
            rows_fwd(timg, self._mu, *Z, S, *self._tw1, 1, h, C, w, 0, 0, wk)
            cols(*Z, self._Tre, self._Tim, S2, *self._tw0, C, C, h, 0, 1.0 / (N0 * N1), wk2)

    def _planes(self, frames, keep=True):
        """Frames ``(T, H, W, C)`` as the CPU kernels read them: ``(T * C, H, Wp / 8, 8)``, plane
        after plane, each row padded with zeros to ``Wp``, a multiple of 8, so that 8 columns are
        one vector load. Gray frames of such a width whose data is aligned to 64 bytes are a view
        (the vector loads may be aligned ones, which fault on a misaligned address); others are
        copied (colour de-interleaved by ``cv2.split``: 0.09 ms a 640x480 frame here, NumPy's
        strided copy 0.38) into a kept buffer (``keep``) whose padding stays 0."""
        T, H, W, C = frames.shape
        Wp = -(-W // _LV) * _LV
        if C == 1 and Wp == W and frames.ctypes.data % _ALIGN == 0:
            return frames.reshape(T, H, Wp // _LV, _LV)
        key = ("planes", T, H, W, C, frames.dtype.str)
        buf = self._bufs.get(key) if keep else None
        if buf is None:
            buf = _aligned_zeros((T * C, H, Wp), frames.dtype)
            if keep:
                self._bufs[key] = buf
        if C == 1:
            buf[:, :, :W] = frames[..., 0]
        elif Wp == W:
            for t in range(T):
                cv2.split(frames[t], [buf[t * C + c] for c in range(C)])
        else:
            buf[:, :, :W] = frames.transpose(0, 3, 1, 2).reshape(T * C, H, W)
        return buf.reshape(T * C, H, Wp // _LV, _LV)

    # ---------------------------------------------------------------- matching
    def _check(self, image):
        batched, T, H, W, C = check_match_inputs(image, self.template)
        got = (H, W) if C == 1 else (H, W, 3)
        if got != self.image_shape:
            raise ValueError(f"image must have shape {self.image_shape} (or a batch of them), as given to "
                             f"TemplateMatcher; got {image.shape}")
        return batched, T

    def surface(self, image):
        """Correlation surface of one image ``(sh, sw)`` or of a batch ``(T, sh, sw)``, float32."""
        return self._surface(image)

    def _surface(self, image, partials=None):
        """:meth:`surface`; ``partials = (rmax, rarg, rsum, rsq, x0, x1)`` (``(T, sh)`` arrays) are
        filled with the per-row statistics by the CPU FFT path when given."""
        ensure_init()
        batched, T = self._check(image)
        H, W, C = self._H, self._W, self._C
        oh, ow = self.surface_shape
        frames = np.ascontiguousarray(image).reshape(T, H, W, C)
        if current_arch() != "cpu" and frames.dtype != np.float32:
            # exact for uint8/uint16; saves compiling every kernel once per dtype on slow-compiling
            # backends (the CPU backend reads the narrow dtypes directly: less memory traffic)
            frames = frames.astype(np.float32)
        if self.method == "constant":
            out = np.zeros((T, oh, ow), np.float32)
            return out if batched else out[0]
        out = np.empty((T, oh, ow), np.float32)
        if self.method == "fft":
            budget = _CPU_PLANE_ELEMS if self._vec else _MAX_PLANE_ELEMS
            per = max(1, budget // (C * self._g["N0"] * self._g["N1"]))
        else:
            per = max(1, _MAX_PLANE_ELEMS // (C * oh * ow))
        per = min(per, T)
        for t0 in range(0, T, per):
            t1 = min(T, t0 + per)
            chunk = frames[t0:t1]
            res = out[t0:t1] if current_arch() == "cpu" else np.empty((t1 - t0, oh, ow), np.float32)
            part = None if partials is None else tuple(a[t0:t1] for a in partials[:4]) + tuple(partials[4:])
            self._run(chunk, res, part)
            if res is not out[t0:t1]:
                out[t0:t1] = res
        return out if batched else out[0]

    def _inv_std(self, frames, Tn, planes=None, launch=True, workers=None):
        """Denominators ``1 / sqrt(window variance sum)`` of ``Tn`` frames ``(Tn, H, W, C)``; on CPU
        with the FFT path from ``planes`` (``_planes``) in the row-group layout, and with
        ``launch=False`` only its buffers (``workers`` scratch rows), chunks per plane and variant
        are returned (for the single-launch kernel)."""
        H, W, C, h, w = self._H, self._W, self._C, self._h, self._w
        oh, ow = self.surface_shape
        P = Tn * C
        vec = self._vec and self.method == "fft"  # the row-group layout the CPU FFT kernels read
        if vec:
            key = ("invv", P, oh, ow)
            if key not in self._bufs:
                self._bufs[key] = ti.Vector.ndarray(_LV, ti.f32, shape=(P, -(-oh // _LV), ow))
            inv = self._bufs[key]
        else:
            inv = self._buf("inv", ti.f32, (P, oh, ow))
        if current_arch() != "cpu":
            rows = max(1, min(oh, _MAX_ITEM_ITERATIONS // 4 - h))
            cols = max(1, min(ow, _MAX_ITEM_ITERATIONS // 4 - w))
            c1 = self._buf("c1g", ti.f64, (P, oh, W))
            c2 = self._buf("c2g", ti.f64, (P, oh, W))
            _col_sums_kernel(frames, c1, c2, Tn, H, W, C, h, rows)
            _row_sums_kernel(c1, c2, inv, P, oh, ow, w, cols, float(h * w), ZERO_VARIANCE_RTOL)
            return inv
        # chunks per plane; each restarts the column sums (h rows of reads). The one-launch kernel
        # claims them one at a time beside the other stages' items, so 2 per CPU thread balance
        # the load there.
        threads = ti.lang.impl.current_cfg().cpu_max_num_threads
        per = 4 if launch else 2
        nch = max(1, min(-(-oh // 8), -(-per * threads // P)))
        wk = _workers(P * nch) if workers is None else workers
        if vec:
            wb = -(-W // _LV)
            integer = frames.dtype == np.uint8 and h * w * 255 * 255 < 2**32
            st = ti.u32 if integer else ti.f64
            key = ("denv", wk, W, ow, integer)
            if key not in self._bufs:
                mk = ti.Vector.ndarray
                self._bufs[key] = (mk(_LV, st, shape=(wk, wb)), mk(_LV, st, shape=(wk, wb)),
                                   mk(_LV, st, shape=(wk, wb + 2)), mk(_LV, st, shape=(wk, wb + 2)),
                                   mk(_LV, ti.f32, shape=(wk, _LV * -(-ow // _LV))))
            c1, c2, p1, p2, rbuf = self._bufs[key]
            variant = (w % _LV, integer, frames.dtype.str)
            if not launch:  # the arguments of the single-launch pipeline
                return inv, (c1, c2, p1, p2, rbuf), nch, variant
            with _fft.vector_codegen():
                _inv_std_kernel_x(*variant)(planes, inv, c1, c2, p1, p2, rbuf, Tn, H, W, C, h, w, nch, wk,
                                            ZERO_VARIANCE_RTOL)
            return inv
        c1 = self._buf("c1", ti.f64, (wk, W))
        c2 = self._buf("c2", ti.f64, (wk, W))
        _inv_std_kernel(frames, inv, c1, c2, Tn, H, W, C, h, w, nch, wk, ZERO_VARIANCE_RTOL)
        return inv

    def _run(self, frames, out, partials=None):
        Tn = frames.shape[0]
        C, h, w, H = self._C, self._h, self._w, self._H
        oh, ow = self.surface_shape
        planes = None
        if self._vec and self.method == "fft":
            planes = self._planes(frames)
            if H * self._W >= _PIPELINE_MIN_PIXELS:
                self._run_pipeline(frames, planes, Tn, out, partials)
                return
        inv = self._inv_std(frames, Tn, planes)
        if self.method == "direct":
            _direct_kernel(frames, self._tz, self._mu, inv, self._rinv, out, Tn, C, h, w, oh, ow)
            return
        g = self._g
        N0, N1, P = g["N0"], g["N1"], Tn * C
        Z = self._spectrum_bufs(P)
        L = self._L
        wk1 = _workers(P * ((H + L - 1) // L))
        wk2 = _workers(P * (N1 // L))
        S2 = self._scratch("s2", wk2, N0)
        wk3 = _workers(Tn * ((oh + L - 1) // L))
        S1 = S3 = ()  # the CPU forms transform the rows in place in Z
        if not self._vec:
            S1 = (self._scratch("s1", wk1, N1),)
            S3 = (self._scratch("s3", wk3, N1),)
        rows_fwd, cols, rows_inv, ctx = self._fft_kernels(elem=frames.dtype.str, stats=partials is not None)
        with ctx:
            rows_fwd(frames if planes is None else planes, self._mu, *Z, *S1, *self._tw1, Tn, H, C, g["Wa"], g["xb"], g["Wb"], wk1)
            cols(*Z, self._Tre, self._Tim, S2, *self._tw0, P, C, H, oh, 1.0, wk2)
            if self._vec:
                rows_inv(*Z, *self._tw1, inv, self._rinv, out, Tn, oh, ow, g["owa"], wk3, *self._stats_args(partials))
            else:
                rows_inv(*Z, *S3, *self._tw1, inv, self._rinv, out, Tn, C, oh, ow, g["owa"], wk3)

    def _stats_args(self, partials):
        """The per-row statistics arguments of the CPU inverse row pass: ``partials`` or dummies."""
        if partials is not None:
            return tuple(np.ascontiguousarray(a) for a in partials[:4]) + tuple(partials[4:])
        if "nostats" not in self._bufs:
            self._bufs["nostats"] = (np.zeros((1, 1), np.float32), np.zeros((1, 1), np.int32),
                                     np.zeros((1, 1)), np.zeros((1, 1)), 0, 1)
        return self._bufs["nostats"]

    def _run_pipeline(self, frames, img, Tn, out, partials):
        """CPU FFT path: denominators, the three transform passes and (optionally) the per-row
        statistics in one kernel launch (see :func:`_fft_pipeline_kernel_v`); ``img``: the frames
        as ``_planes``."""
        C, H, W, h, w = self._C, self._H, self._W, self._h, self._w
        oh, ow = self.surface_shape
        g = self._g
        N0, N1, P = g["N0"], g["N1"], Tn * C
        threads = ti.lang.impl.current_cfg().cpu_max_num_threads
        workers = _PIPELINE_WORKERS or threads  # participants (scratch rows)
        inv, sums, nch, variant = self._inv_std(frames, Tn, img, launch=False, workers=workers)
        Z = self._spectrum_bufs(P)
        pending, self._pending = self._pending, None
        S2 = self._scratch("s2", workers, N0)
        part = self._stats_args(partials)
        kern = _fft_pipeline_kernel_v(N0, N1, C, *variant, partials is not None, pending is not None, threads == 1)
        geom = np.zeros(_GEOM_LEN, np.int32)
        geom[:15] = (Tn, H, W, h, w, nch, workers, g["Wa"], g["xb"], g["Wb"], oh, ow, g["owa"], *part[4:])
        if "notemplate" not in self._bufs:
            self._bufs["notemplate"] = (_aligned_zeros((1, 1, 1, _LV), np.float32), 0.0)
        extra = self._bufs["notemplate"]
        if pending is not None:  # the template's spectrum first, in the same launch
            extra = pending
        with _fft.vector_codegen():
            kern(img, inv, *sums, self._mu, *Z, S2, *self._tw1, *self._tw0, self._Tre, self._Tim,
                 self._rinv, out, *part[:4], geom, ZERO_VARIANCE_RTOL, *extra)

    def stats(self, image, region=None):
        """``(surface, SurfaceStats)`` for one image or a batch (see :func:`surface_stats`).

        On CPU with the FFT path the per-row statistics come out of the last surface pass (the same
        numbers, one pass over the surface fewer)."""
        if not (self._vec and self.method == "fft"):
            s = self.surface(image)
            return s, surface_stats(s, region)
        batched, T = self._check(image)
        sh, sw = self.surface_shape
        x0, y0, x1, y1 = check_region(region, sh, sw)
        partials = (np.empty((T, sh), np.float32), np.empty((T, sh), np.int32),
                    np.empty((T, sh), np.float64), np.empty((T, sh), np.float64), x0, x1)
        s = self._surface(image, partials)
        return s, _combine_stats(*partials[:4], sh, sw, y0, y1, batched)


def match_template(image, template, *, method="auto"):
    """Zero-mean normalised cross-correlation surface (OpenCV ``TM_CCOEFF_NORMED``), in Taichi.

    Parameters
    ----------
    image : ndarray, shape (H, W), (H, W, 3), (T, H, W) or (T, H, W, 3)
        uint8, uint16 or float32; with a gray ``(h, w)`` template a 3-D image is a batch of gray
        frames, with a colour ``(h, w, 3)`` template it is one colour image.
    template : ndarray, shape (h, w) or (h, w, 3)
        uint8, uint16 or float32, ``h <= H``, ``w <= W``.
    method : {"auto", "direct", "fft"}
        Numerator path (same result; ``"auto"`` takes the cheaper one).

    Returns
    -------
    ndarray, float32, shape (H - h + 1, W - w + 1) or (T, H - h + 1, W - w + 1)
        Scores in [-1, 1]; 0 where the window or the template has zero variance. For colour, the
        mean of the three per-channel surfaces.
    """
    ensure_init()
    batched, T, H, W, C = check_match_inputs(image, template)
    shape = (H, W) if C == 1 else (H, W, 3)
    return TemplateMatcher(template, shape, method=method, _shared=True).surface(image)
