"""Direct numerator of the correlation surface, normalised and averaged over the channels.

``sum (I - mu)(R - mean_R)`` with the zero-mean template (any constant ``mu`` gives the same value
because the template is zero-mean; ``mu = mean_R`` so float32 sees deviations, not raw brightness).
The template size is a runtime argument: one compiled kernel for all sizes. The path for small
templates (:func:`.matcher.choose_method`).
"""

import taichi as ti

from .core import arr1f, arr3f

__all__ = ["TILE", "direct_kernel"]

TILE = 8  # output pixels per work item


@ti.kernel
def direct_kernel(img: ti.types.ndarray(ndim=4), tz: arr3f, mu: arr1f, inv: arr3f, rinv: arr1f, out: arr3f,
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
