"""Denominators of the correlation surface: ``1 / sqrt(sum over the window of (I - mean)^2)``.

Window sums of ``I`` and ``I^2`` by sliding sums (down the columns, then along the rows) in float64.
For integer input the partial sums are integers, exact below 2^53 (uint8 at any frame size: a 4K
frame of 255s has sums ~5e11; uint16 windows up to ~2 Mpx), ~1e-16 relative beyond; for float32
input float64 keeps ~1e-16 relative error. A window is constant (score 0) when its variance sum is
<= ``ZERO_VARIANCE_RTOL`` times its sum of squares, as in the reference (float64 is needed: CPU,
CUDA and Vulkan have it; Metal does not). Three forms:

* :func:`inv_std_kernel`: one work item per (plane, chunk of output rows) (CPU, scalar);
* :func:`inv_std_kernel_x`: the CPU form of the FFT path, 8 columns a vector, written in the
  row-group layout the FFT kernels read (compiled under :func:`.fft.vector_codegen`);
* :func:`col_sums_kernel` then :func:`row_sums_kernel`: two short-item kernels for the other archs
  (frames converted to float32 first, exact for uint8/uint16).
"""

import functools

import numpy as np
import taichi as ti

from .. import _parallel
from .core import LANES, arr2d, arr3d, arr3f, planes_arg

__all__ = ["inv_std_kernel", "inv_std_kernel_x", "col_sums_kernel", "row_sums_kernel"]

_TINY = float(np.finfo(np.float32).tiny)  # keeps 1/sqrt finite in lanes that are then zeroed


@ti.kernel
def inv_std_kernel(img: ti.types.ndarray(ndim=4), inv: arr3f, c1: arr2d, c2: arr2d,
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
    spread = _parallel.spread(workers)
    for task in range(workers * spread):
        wkr, it = _parallel.spread_task(task, spread, items)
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


@functools.lru_cache(maxsize=None)
def inv_std_kernel_x(integer, elem):
    """CPU denominators with lanes over 8 consecutive columns.

    Per output row: the column sums of I and I^2 slide down one row (vector over x), an exclusive
    prefix sum along the row turns them into ``P`` (``P[x]`` = sum of the column sums left of x),
    and a window sum is ``P[x + w] - P[x]``: the second term is the aligned block, the first a
    funnel shift by ``s = w % 8`` lanes of two blocks. The shift is a compile-time constant of the
    shuffle, so the loop over a row's output blocks is compiled once for each of the 8 shifts and
    the row takes the one for its template's width (a branch per row, on a value that is the same
    for the whole launch): one compiled form serves every template width instead of eight (each
    ~2 s to compile, and the one-launch kernel that contains this one ~10-25 s). Eight output rows
    are then transposed into the row-group layout ``inv[p, rg, x]`` the FFT kernels read. The image
    is one plane after the other in 8-column vectors (``_planes``: colour de-interleaved, rows
    padded to a multiple of 8), so a block of a row is one load. Sums in float64; sums of integer
    input are exact, as in the scalar form (float input may differ from it in the last bits: the
    sums are grouped differently).
    ``integer`` (uint8 input with ``h * w * 255^2 < 2^32``): the column and prefix sums are uint32,
    eight to a register, in wrapping arithmetic. The prefix sums overflow, but every window sum
    (a difference of two of them) is exact modulo 2^32 and smaller than 2^32, so it is the exact
    integer. The variance sum is formed as ``(n * S2 - S1^2) / n`` in float64: the difference is
    exact for these integer sums (both products stay below 2^53), and the division is one
    multiplication by ``1 / n``, not one per pixel.
    """
    ST = ti.u32 if integer else ti.f64  # type of the sums
    VS = ti.types.vector(LANES, ST)
    V32 = ti.types.vector(LANES, ti.f32)

    @ti.func
    def shifted(v, d: ti.template()):
        """``v`` moved up by ``d`` lanes, zeros below (lists built at compile time)."""
        return ti.Vector([ti.cast(0, ST)] * d + [v[l] for l in ti.static(range(LANES - d))], ST)

    @ti.func
    def scan_excl(v):
        """Exclusive prefix sum across the 8 lanes (log-step)."""
        a = shifted(v, 1)
        a = a + shifted(a, 1)
        a = a + shifted(a, 2)
        a = a + shifted(a, 4)
        return a

    @ti.func
    def funnel(a, b, s: ti.template()):
        """Lanes s .. s+7 of the 16 lanes (a, b)."""
        return ti.Vector([a[l + s] for l in ti.static(range(LANES - s))] + [b[l] for l in ti.static(range(s))], ST)

    @ti.func
    def row8(img: ti.template(), p, y, xb):
        """Columns 8 xb .. 8 xb + 7 of row y of plane p in the sums' type (one vector load; lane by
        lane casts: a whole-vector integer cast does not compile under vector_codegen)."""
        u = img[p, y, xb]
        return ti.Vector([ti.cast(u[l], ST) for l in ti.static(range(LANES))], ST)

    @ti.func
    def item(img: ti.template(), inv: ti.template(), c1: ti.template(), c2: ti.template(), p1: ti.template(), p2: ti.template(), rbuf: ti.template(), H, W, h, w, nch, rtol, wkr, it):
        # work item it: chunk it % nch of the output row groups of plane it // nch (scratch row wkr)
        oh = H - h + 1
        ow = W - w + 1
        n = ti.f64(h * w)
        rn = 1.0 / n
        wb = (W + LANES - 1) // LANES  # column blocks
        ob_n = (ow + LANES - 1) // LANES  # output blocks
        q0 = w // LANES
        s = w % LANES
        n_rg = (oh + LANES - 1) // LANES
        p = it // nch
        ch = it % nch
        rg0 = ch * n_rg // nch
        rg1 = (ch + 1) * n_rg // nch
        for rg in range(rg0, rg1):
            for i in range(LANES):  # the group's rows (not unrolled: with the 8 shifts below, 64 copies)
                y = rg * LANES + i
                if y < oh:
                    for xb in range(wb):
                        if y == rg0 * LANES:
                            s1 = ti.Vector.zero(ST, LANES)
                            s2 = ti.Vector.zero(ST, LANES)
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
                        carry1 += e1[LANES - 1] + v1[LANES - 1]
                        carry2 += e2[LANES - 1] + v2[LANES - 1]
                    p1[wkr, wb] = ti.Vector.zero(ST, LANES) + carry1
                    p2[wkr, wb] = ti.Vector.zero(ST, LANES) + carry2
                    p1[wkr, wb + 1] = ti.Vector.zero(ST, LANES) + carry1
                    p2[wkr, wb + 1] = ti.Vector.zero(ST, LANES) + carry2
                    for sv in ti.static(range(LANES)):
                        if s == sv:
                            for ob in range(ob_n):
                                q = ob + q0
                                w1 = funnel(p1[wkr, q], p1[wkr, q + 1], sv) - p1[wkr, ob]
                                w2 = funnel(p2[wkr, q], p2[wkr, q + 1], sv) - p2[wkr, ob]
                                a1 = ti.Vector([ti.cast(w1[l], ti.f64) for l in ti.static(range(LANES))])
                                a2 = ti.Vector([ti.cast(w2[l], ti.f64) for l in ti.static(range(LANES))])
                                nvar = n * a2 - a1 * a1  # n times the variance sum
                                ok = (nvar > rtol * n * a2) & (nvar > 0.0)
                                var = nvar * rn
                                vf = ti.Vector([ti.cast(var[l], ti.f32) for l in ti.static(range(LANES))])
                                rbuf[wkr, i * ob_n + ob] = ti.select(ok, 1.0 / ti.sqrt(ti.max(vf, _TINY)), 0.0)
            # transpose the group's 8 rows (lanes over x) into lanes over rows
            for ob in range(ob_n):
                rows = [rbuf[wkr, i * ob_n + ob] for i in ti.static(range(LANES))]
                for j in ti.static(range(LANES)):
                    x = ob * LANES + j
                    if x < ow:
                        inv[p, rg, x] = ti.Vector([rows[i][j] for i in ti.static(range(LANES))])

    @ti.func
    def body(img: ti.template(), inv: ti.template(), c1: ti.template(), c2: ti.template(), p1: ti.template(), p2: ti.template(), rbuf: ti.template(), T, H, W, C, h, w, nch, workers, rtol):
        items = T * C * nch
        spread = _parallel.spread(workers)
        for task in range(workers * spread):
            wkr, it = _parallel.spread_task(task, spread, items)
            while it < items:
                item(img, inv, c1, c2, p1, p2, rbuf, H, W, h, w, nch, rtol, wkr, it)
                it += workers

    @ti.kernel
    def k(img: planes_arg(elem), inv: ti.types.ndarray(dtype=V32, ndim=3),
          c1: ti.types.ndarray(dtype=VS, ndim=2), c2: ti.types.ndarray(dtype=VS, ndim=2),
          p1: ti.types.ndarray(dtype=VS, ndim=2), p2: ti.types.ndarray(dtype=VS, ndim=2),
          rbuf: ti.types.ndarray(dtype=V32, ndim=2),
          T: ti.i32, H: ti.i32, W: ti.i32, C: ti.i32, h: ti.i32, w: ti.i32,
          nch: ti.i32, workers: ti.i32, rtol: ti.f64):
        body(img, inv, c1, c2, p1, p2, rbuf, T, H, W, C, h, w, nch, workers, rtol)

    k.item = item  # for the single-launch pipeline (fft_pipeline_kernel_v)
    return k


@ti.kernel
def col_sums_kernel(img: ti.types.ndarray(ndim=4), c1: arr3d, c2: arr3d, T: ti.i32, H: ti.i32, W: ti.i32,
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
def row_sums_kernel(c1: arr3d, c2: arr3d, inv: arr3f, P: ti.i32, oh: ti.i32, ow: ti.i32, w: ti.i32,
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
