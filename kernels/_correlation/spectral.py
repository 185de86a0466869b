"""FFT numerator of the correlation surface: circular cross-correlation through a 2-D FFT.

Sizes ``2^a`` or ``3 * 2^a`` at least the frame (:mod:`.fft`). Each real plane is cut into a left
and a right half (overlapping by ``w - 1`` columns; the split is a multiple of ``LANES`` columns,
:func:`fft_geometry`) packed as the real and imaginary parts of one complex image: because the
template is real, ``IFFT(FFT(left + i right) * conj(FFT(R)))`` is ``corr(left) + i corr(right)``,
so one complex transform of half the width does the work of a real one. The forward transform
along columns, the product with the template's spectrum and the inverse along columns run in one
kernel while the data is in cache; the inverse along rows is fused with the normalisation and the
channel mean.

Two forms of the three passes (rows forward, columns, rows inverse):

* the scalar forms (:func:`rows_fwd_kernel`, :func:`cols_kernel`, :func:`rows_inv_kernel`), on a
  flat scratch (:func:`.fft.stages_func`), for archs other than CPU;
* the CPU forms (``*_v``): ``LANES``-lane vector-typed arrays in kernels compiled under
  :func:`.fft.vector_codegen`, so their loads and stores are SIMD instructions (Taichi 1.7.4
  scalarises vector stores otherwise):

  - frames are read as planes of ``LANES``-column vectors (``TemplateMatcher._planes``: colour
    de-interleaved, rows padded to a multiple of ``LANES``, data 64-byte aligned), one load per
    ``LANES`` pixels;
  - the spectrum between the passes is one array of ``LANES``-row vectors (row-group layout), in
    which the row transforms run in place (:func:`.fft.inplace_func`: decimation in frequency
    forward, its stage-by-stage inverse back, the spectrum in digit-reversed order in between,
    which the template's spectrum shares);
  - for frames of :data:`PIPELINE_MIN_PIXELS` and up the denominators and the three passes run as
    one launch with one parallel loop (its threads claim work items from atomic counters and wait
    for each other between passes: :func:`fft_pipeline_kernel_v`).
"""

import functools

import taichi as ti

from .. import _parallel
from .._backend import CPU_TASK
from . import fft as _fft
from .core import LANES, arr1f, arr2d, arr2f, arr3f, planes_arg, vec_arr
from .denominators import inv_std_kernel_x

__all__ = ["fft_geometry", "rows_fwd_kernel", "cols_kernel", "rows_inv_kernel", "rows_fwd_kernel_v", "cols_kernel_v",
           "rows_inv_kernel_v", "template_kernel_v", "fft_pipeline_kernel_v", "PIPELINE_MIN_PIXELS", "GEOM_LEN",
           "PIPELINE_FLAGS", "FLAG_STATS", "FLAG_TEMPLATE"]


def fft_geometry(H, W, h, w):
    """Transform sizes and the split of each plane into a left half (output columns [0, owa),
    image columns [0, Wa)) and a right half (outputs [owa, ow), image columns [owa, owa + Wb)).
    ``owa`` is a multiple of ``LANES`` (the CPU kernels load the right half as whole blocks of
    ``LANES`` columns),
    the one nearest ``ow / 2`` that needs the shorter transform."""
    oh, ow = H - h + 1, W - w + 1

    def halves(owa):
        owb = ow - owa
        return owa + w - 1, (owb + w - 1 if owb > 0 else 0)

    owa = ow
    if ow > LANES:
        owa = min((LANES * (ow // (2 * LANES)), LANES * -(-ow // (2 * LANES))), key=lambda a: (max(halves(a)), -a))
        owa = max(owa, LANES)
    Wa, Wb = halves(owa)
    N0 = _fft.next_fft_size(H)
    N1 = _fft.next_fft_size(max(Wa, Wb, LANES), LANES)  # column groups of LANES lanes on CPU
    return dict(oh=oh, ow=ow, owa=owa, Wa=Wa, xb=owa, Wb=Wb, N0=N0, N1=N1)


@functools.lru_cache(maxsize=None)
def rows_fwd_kernel(N1, L):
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
def cols_kernel(N0, N1, template_mode, L):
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
def rows_inv_kernel(N1, L):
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


@functools.lru_cache(maxsize=None)
def rows_fwd_kernel_v(N0, N1, L, elem):
    """CPU form of :func:`rows_fwd_kernel`: the image is read as planes of 8-column vectors
    (``_planes``), a block of 8 rows x 8 columns at a time, transposed in registers into the 8
    column vectors (lanes over rows) the transform takes, straight into the row group's place in
    the spectrum ``Z`` (:meth:`TemplateMatcher._spectrum_bufs`), where it is transformed in place.
    Columns past ``Wa`` (``Wb``) are zeroed after the blocks: the blocks may reach into them, and
    a template's padding must be 0."""
    assert L == LANES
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
        spread = _parallel.spread(workers)
        for task in range(workers * spread):
            wkr, it = _parallel.spread_task(task, spread, items)
            while it < items:
                item(img, mu, Z, twr, twi, H, C, Wa, xb, Wb, it)
                it += workers

    @ti.kernel
    def k(img: planes_arg(elem), mu: arr1f, Z: vec_arr(1),
          twr: arr1f, twi: arr1f, T: ti.i32, H: ti.i32, C: ti.i32, Wa: ti.i32, xb: ti.i32, Wb: ti.i32,
          workers: ti.i32):
        body(img, mu, Z, twr, twi, T, H, C, Wa, xb, Wb, workers)

    k.body = body
    k.item = item  # for the single-launch pipeline (fft_pipeline_kernel_v)
    return k


@functools.lru_cache(maxsize=None)
def cols_kernel_v(N0, N1, template_mode, L):
    assert L == LANES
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
        spread = _parallel.spread(workers)
        for task in range(workers * spread):
            wkr, it = _parallel.spread_task(task, spread, items)
            while it < items:
                item(Z, Tre, Tim, S, twr, twi, C, Hsrc, oh, scale, wkr, it)
                it += workers

    @ti.kernel
    def k(Z: vec_arr(1), Tre: vec_arr(3), Tim: vec_arr(3), S: vec_arr(1),
          twr: arr1f, twi: arr1f, P: ti.i32, C: ti.i32, Hsrc: ti.i32, oh: ti.i32, scale: ti.f32,
          workers: ti.i32):
        body(Z, Tre, Tim, S, twr, twi, P, C, Hsrc, oh, scale, workers)

    k.body = body
    k.item = item  # for the single-launch pipeline (fft_pipeline_kernel_v)
    return k


@functools.lru_cache(maxsize=None)
def rows_inv_kernel_v(N0, N1, L, C):
    """CPU form of :func:`rows_inv_kernel` for ``C`` channels: each channel's row group is
    transformed in place in ``Z``, then normalisation, clipping and the channel mean run on whole vectors (``inv`` in
    row-group layout), and each output row group is written once. ``stats`` (a run-time flag, so
    that one compiled form serves surfaces with and without statistics): also the per-row
    partials of :func:`stats_kernel` (max and first argmax over columns [x0, x1), float64 sum and
    sum of squares in column order), from the values while they are in registers: the same numbers
    as running that kernel on the surface afterwards (scores are finite, so every row's range has a
    maximum above the start value). Without ``stats`` the ``rmax`` ... ``rsq`` arguments are not
    touched (any ``(1, 1)`` arrays do)."""
    assert L == LANES
    run = _fft.inplace_func(N1, True)
    G0 = -(-N0 // L)  # row groups of a plane in Z

    @ti.func
    def item(Z: ti.template(), twr: ti.template(), twi: ti.template(), inv: ti.template(), rinv: ti.template(), out: ti.template(), oh, ow, owa, rmax: ti.template(), rarg: ti.template(), rsum: ti.template(), rsq: ti.template(), x0, x1, stats, it):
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
            if stats:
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
        if stats:
            for l in ti.static(range(L)):
                if y0 + l < oh:
                    rmax[t, y0 + l] = vbest[l]
                    rarg[t, y0 + l] = varg[l]
                    rsum[t, y0 + l] = vs[l]
                    rsq[t, y0 + l] = vq[l]

    @ti.func
    def body(Z: ti.template(), twr: ti.template(), twi: ti.template(), inv: ti.template(), rinv: ti.template(), out: ti.template(), T, oh, ow, owa, workers, rmax: ti.template(), rarg: ti.template(), rsum: ti.template(), rsq: ti.template(), x0, x1, stats):
        G = (oh + L - 1) // L
        items = T * G
        spread = _parallel.spread(workers)
        for task in range(workers * spread):
            wkr, it = _parallel.spread_task(task, spread, items)
            while it < items:
                item(Z, twr, twi, inv, rinv, out, oh, ow, owa, rmax, rarg, rsum, rsq, x0, x1, stats, it)
                it += workers

    @ti.kernel
    def k(Z: vec_arr(1), twr: arr1f, twi: arr1f, inv: vec_arr(3),
          rinv: arr1f, out: arr3f, T: ti.i32, oh: ti.i32, ow: ti.i32, owa: ti.i32, workers: ti.i32,
          rmax: arr2f, rarg: ti.types.ndarray(dtype=ti.i32, ndim=2), rsum: arr2d, rsq: arr2d,
          x0: ti.i32, x1: ti.i32, stats: ti.i32):
        body(Z, twr, twi, inv, rinv, out, T, oh, ow, owa, workers, rmax, rarg, rsum, rsq, x0, x1, stats)

    k.item = item  # for the single-launch pipeline (fft_pipeline_kernel_v)
    return k


@functools.lru_cache(maxsize=None)
def template_kernel_v(N0, N1):
    """The template's spectrum on CPU (rows forward, then columns in template mode) as one launch
    (:class:`TemplateMatcher`'s constructor; a one-shot call does it in the frame's launch)."""
    rows_fwd = rows_fwd_kernel_v(N0, N1, LANES, "<f4").body
    cols = cols_kernel_v(N0, N1, True, LANES).body

    @ti.func
    def body(timg: ti.template(), mu: ti.template(), Z: ti.template(), Tre: ti.template(), Tim: ti.template(), S2: ti.template(), tw1r: ti.template(), tw1i: ti.template(), tw0r: ti.template(), tw0i: ti.template(), C, h, w, wk1, wk2, scale):
        rows_fwd(timg, mu, Z, tw1r, tw1i, 1, h, C, w, 0, 0, wk1)
        cols(Z, Tre, Tim, S2, tw0r, tw0i, C, C, h, 0, scale, wk2)

    @ti.kernel
    def k(timg: planes_arg("<f4"), mu: arr1f, Z: vec_arr(1), Tre: vec_arr(3), Tim: vec_arr(3), S2: vec_arr(1),
          tw1r: arr1f, tw1i: arr1f, tw0r: arr1f, tw0i: arr1f, C: ti.i32, h: ti.i32, w: ti.i32, wk1: ti.i32,
          wk2: ti.i32, scale: ti.f32):
        body(timg, mu, Z, Tre, Tim, S2, tw1r, tw1i, tw0r, tw0i, C, h, w, wk1, wk2, scale)

    return k


#: Frames from this size up run the CPU FFT path as one launch (:func:`fft_pipeline_kernel_v`). It
#: compiles once per transform size, channel count and dtype in ~10-25 s on a 2-core host (then
#: Taichi's offline cache keeps it), so small frames, where many geometries are common and the
#: work is short, keep the separately compiled kernels.
PIPELINE_MIN_PIXELS = 256 * 256

#: ``geom`` of the one-launch kernel: parameters in ``[0, _GEOM_CTR)`` (the run-time flags at
#: ``PIPELINE_FLAGS``), then per stage a claim counter (``_GEOM_CTR + s``) and a done counter
#: (``_GEOM_CTR + _STAGES + s``).
_GEOM_CTR = 16
PIPELINE_FLAGS = 15
#: bits of ``geom[PIPELINE_FLAGS]``: the per-row statistics; the template's spectrum in the launch
FLAG_STATS, FLAG_TEMPLATE = 1, 2
_STAGES = 8
GEOM_LEN = _GEOM_CTR + 2 * _STAGES


@ti.func
def _claim(ctr: ti.template(), s: ti.template()):
    """The next work item of stage ``s`` (counters in ``ctr``; see fft_pipeline_kernel_v)."""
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
def fft_pipeline_kernel_v(N0, N1, C, integer, elem, serial=False):
    """The CPU FFT path (denominators, rows forward, columns, rows inverse) as one launch with one
    parallel loop. Each parallel loop costs ~75-250 us (Taichi's thread pool wakes its
    threads and the caller waits on a condition variable; on a VM a sleeping vCPU can be slow
    to wake), more than a stage's work for one 640x480 frame, so the stages run inside one loop:

    * the loop has ``workers`` participants (one per CPU thread; iteration ``wkr * CPU_TASK``,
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
    the rows), rows inverse (after the columns and the denominators). With ``FLAG_TEMPLATE``: the
    template's spectrum first, rows then columns (one-shot :func:`match_template` and template
    updates; ``timg`` and ``tscale`` describe it), which the frame's stages wait for. With
    ``FLAG_STATS``: the per-row statistics of the surface (:func:`rows_inv_kernel_v`).
    ``serial``: one participant, the loop in the calling thread (``cpu_max_num_threads=1``: no
    thread pool at all).

    The two flags (``geom[PIPELINE_FLAGS]``) are read at run time, not compiled in: a form of this
    kernel takes ~10-25 s to compile, and ~4 s of Taichi's Python frontend in every process (the
    frontend runs even when the offline cache holds the compiled kernel), so one form serves a
    tracker's surfaces, statistics and template updates instead of four. The branches are taken
    once per stage or per output column, on a flag that is the same for the whole launch."""
    L = LANES
    den = inv_std_kernel_x(integer, elem).item
    rows_fwd = rows_fwd_kernel_v(N0, N1, L, elem).item
    cols = cols_kernel_v(N0, N1, False, L).item
    rows_inv = rows_inv_kernel_v(N0, N1, L, C).item
    t_rows = rows_fwd_kernel_v(N0, N1, L, "<f4").item
    t_cols = cols_kernel_v(N0, N1, True, L).item
    VS = ti.types.vector(LANES, ti.u32 if integer else ti.f64)
    V32 = ti.types.vector(LANES, ti.f32)
    sums = ti.types.ndarray(dtype=VS, ndim=2)
    T_ROWS, T_COLS, DEN, ROWS, COLS, INV = range(6)

    @ti.kernel
    def k(img: planes_arg(elem), inv: ti.types.ndarray(dtype=V32, ndim=3),
          c1: sums, c2: sums, p1: sums, p2: sums, rbuf: ti.types.ndarray(dtype=V32, ndim=2),
          mu: arr1f, Z: vec_arr(1), S2: vec_arr(1),
          tw1r: arr1f, tw1i: arr1f, tw0r: arr1f, tw0i: arr1f, Tre: vec_arr(3), Tim: vec_arr(3), rinv: arr1f,
          out: arr3f, rmax: arr2f, rarg: ti.types.ndarray(dtype=ti.i32, ndim=2), rsum: arr2d, rsq: arr2d,
          geom: ti.types.ndarray(dtype=ti.i32, ndim=1), rtol: ti.f64, timg: planes_arg("<f4"), tscale: ti.f32):
        for i in ti.static(range(_GEOM_CTR, GEOM_LEN)):  # a serial task before the loop
            geom[i] = 0
        # the integer parameters come in one array: Taichi's Python side costs ~5-10 us per argument
        T, H, W, h, w, nch, workers = geom[0], geom[1], geom[2], geom[3], geom[4], geom[5], geom[6]
        Wa, xb, Wb, oh, ow, owa, x0, x1 = geom[7], geom[8], geom[9], geom[10], geom[11], geom[12], geom[13], geom[14]
        with_stats = geom[PIPELINE_FLAGS] & FLAG_STATS
        with_template = geom[PIPELINE_FLAGS] & FLAG_TEMPLATE
        P = T * C
        n_den = P * nch
        n_rows = P * ((H + L - 1) // L)
        n_cols = P * (N1 // L)
        n_inv = T * ((oh + L - 1) // L)
        n_trows = C * ((h + L - 1) // L)
        n_tcols = C * (N1 // L)
        if ti.static(serial):
            ti.loop_config(serialize=True)
        for task in range(workers * CPU_TASK):
            if task % CPU_TASK == 0:
                wkr = task // CPU_TASK
                if with_template:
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
                if with_template:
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
                    rows_inv(Z, tw1r, tw1i, inv, rinv, out, oh, ow, owa, rmax, rarg, rsum, rsq, x0, x1, with_stats, it)
                    _done(geom, INV)
                    it = _claim(geom, INV)

    return k
