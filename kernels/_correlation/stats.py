"""Statistics of correlation surfaces: maximum, first argmax (``cv2.minMaxLoc`` ties), mean, std.

One kernel pass computes per-row partials (max and first argmax over the region's columns, float64
sum and sum of squares over the whole row); :func:`combine_stats` combines the rows with NumPy.
The CPU FFT path of :class:`.matcher.TemplateMatcher` fills the same partials in its last pass.
"""

import numpy as np
import taichi as ti

from .._backend import current_arch, ensure_init
from . import fft as _fft
from .contract import SurfaceStats, check_region, check_surface
from .core import LANES, arr2d, arr2f, arr3f

__all__ = ["surface_stats", "combine_stats", "stats_kernel", "stats_kernel_v"]


@ti.kernel
def stats_kernel(s: arr3f, rmax: arr2f, rarg: ti.types.ndarray(dtype=ti.i32, ndim=2), rsum: arr2d, rsq: arr2d,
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
def stats_kernel_v(s: arr3f, rmax: arr2f, rarg: ti.types.ndarray(dtype=ti.i32, ndim=2), rsum: arr2d, rsq: arr2d,
                    T: ti.i32, sh: ti.i32, sw: ti.i32, x0: ti.i32, x1: ti.i32):
    """CPU form of :func:`stats_kernel` (compiled under ``_fft.vector_codegen``): ``LANES`` columns
    per vector. Each lane keeps its first maximum (strict ``>``), the lanes are merged by value and then
    by the smaller column, and the tail columns after them, so the argmax is the row's first
    maximum exactly as in the scalar form; the float64 sums are grouped by lane."""
    for it in range(T * sh):
        t = it // sh
        y = it % sh
        nb = sw // LANES
        vs = ti.Vector.zero(ti.f64, LANES)
        vq = ti.Vector.zero(ti.f64, LANES)
        vbest = ti.Vector.zero(ti.f32, LANES) - 3.0e38
        varg = ti.Vector.zero(ti.i32, LANES) + sw
        lane = ti.Vector([l for l in ti.static(range(LANES))], ti.i32)
        for b in range(nb):
            v = ti.Vector([s[t, y, b * LANES + l] for l in ti.static(range(LANES))])
            d = ti.Vector([ti.cast(v[l], ti.f64) for l in ti.static(range(LANES))])
            vs = vs + d
            vq = vq + d * d
            xs = lane + b * LANES
            better = (xs >= x0) & (xs < x1) & (v > vbest)
            vbest = ti.select(better, v, vbest)
            varg = ti.select(better, xs, varg)
        best = ti.f32(-3.0e38)
        arg = sw
        for l in ti.static(range(LANES)):
            if vbest[l] > best or (vbest[l] == best and varg[l] < arg):
                best = vbest[l]
                arg = varg[l]
        a = vs.sum()
        q = vq.sum()
        for x in range(nb * LANES, sw):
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
            stats_kernel_v(s, rmax, rarg, rsum, rsq, T, sh, sw, x0, x1)
    else:
        stats_kernel(s, rmax, rarg, rsum, rsq, T, sh, sw, x0, x1)
    return combine_stats(rmax, rarg, rsum, rsq, sh, sw, y0, y1, batched)


def combine_stats(rmax, rarg, rsum, rsq, sh, sw, y0, y1, batched):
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
