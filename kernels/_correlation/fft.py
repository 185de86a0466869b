"""Batched mixed-radix (8, 4, 2, 3) FFT building blocks in Taichi (Taichi has no FFT).

The transforms run inside a kernel on a per-worker scratch buffer in "lane" layout: ``L`` independent
sequences of length ``N`` (``2^a`` or ``3 * 2^a``) are stored as ``N`` vectors of ``L`` lanes, so every
butterfly works on ``L`` sequences at once, and one worker (one CPU thread, one GPU invocation)
transforms its sequences serially through the stages while they stay in cache.

Two forms:

* :func:`stages_func`: Stockham autosort stages (natural order in and out), ping-ponging between the
  two halves of a flat float32 scratch indexed lane by lane. Every arch; the kernels of the archs
  other than CPU use it.
* :func:`inplace_func`: in-place decimation in frequency forward (spectrum in digit-reversed order,
  :func:`inplace_order`) and its stage-by-stage inverse, on a scratch of ``L``-vectors, in kernels
  compiled under :func:`vector_codegen`, where each load and store is one SIMD instruction (on CPU
  Taichi 1.7.4 otherwise splits vector stores into scalar ones and reloads the array pointer after
  each). Half the scratch of the Stockham form, so a transform stays in L1. The CPU kernels use it.

Conventions are NumPy's: forward ``X[k] = sum_n x[n] exp(-2 pi i k n / N)``; the inverse here is
unnormalised (``N * numpy.fft.ifft``), callers fold ``1/N`` into another step.

Public helper: :func:`fft` (batched 1-D transforms of the last axis, used by the tests and as a
stand-alone utility); the stage functions and :func:`twiddles` are what :mod:`.spectral` uses.
"""

import contextlib
import functools

import numpy as np
import taichi as ti

from .._backend import ensure_init
from .core import LANES, worker_count

__all__ = ["fft", "twiddles", "stages_func", "inplace_func", "inplace_scratch", "inplace_order", "vector_codegen",
           "plan", "is_pow2", "next_pow2", "is_fft_size", "next_fft_size"]


_SIN60 = float(np.sin(np.pi / 3))
_RSQRT2 = float(np.sqrt(0.5))


def is_pow2(n):
    return n >= 1 and (n & (n - 1)) == 0


def next_pow2(n):
    return 1 << max(int(n) - 1, 0).bit_length()


@functools.lru_cache(maxsize=None)
def _twiddles_np(n):
    k = np.arange(n)
    ang = -2.0 * np.pi * k / n
    return np.cos(ang).astype(np.float32), np.sin(ang).astype(np.float32)


_tw_cache = {}


def twiddles(n):
    """Forward twiddles ``exp(-2 pi i k / n)``, ``k < n``, as two float32 Taichi ndarrays (cached)."""
    key = n
    if key not in _tw_cache:
        re, im = _twiddles_np(n)
        a = ti.ndarray(ti.f32, shape=re.shape)
        b = ti.ndarray(ti.f32, shape=im.shape)
        a.from_numpy(re)
        b.from_numpy(im)
        _tw_cache[key] = (a, b)
    return _tw_cache[key]


def plan(n):
    """Radix plan of a length-``n`` Stockham transform: ``[(radix, span, stride), ...]``.

    ``n`` must be ``2^a`` or ``3 * 2^a`` (:func:`is_fft_size`).
    """
    if not is_fft_size(n):
        raise ValueError(f"transform length must be 2^a or 3*2^a; got {n}")
    out = []
    span, stride = n, 1
    while span > 1:
        r = 8 if span % 8 == 0 else (4 if span % 4 == 0 else (2 if span % 2 == 0 else 3))
        out.append((r, span, stride))
        span //= r
        stride *= r
    return out


def is_fft_size(n):
    """Whether ``n`` is a length these kernels transform: ``2^a`` or ``3 * 2^a``."""
    return n >= 1 and (is_pow2(n) or (n % 3 == 0 and is_pow2(n // 3)))


def next_fft_size(n, multiple=1):
    """Smallest ``2^a`` or ``3 * 2^a`` >= ``n`` that is a multiple of ``multiple`` (a power of two)."""
    best = next_pow2(max(n, multiple))
    m3 = 3 * next_pow2(max(-(-n // 3), 1))
    if m3 % multiple == 0 and n <= m3 < best:
        best = m3
    return best


@functools.lru_cache(maxsize=None)
def butterflies(sign):
    """``{r: ti.func(xr, xi) -> (yr, yi)}``: the length-``r`` DFTs (r = 8, 4, 3, 2) of lists of real
    and imaginary parts, outputs in natural order, forward (``sign=1``) or inverse (``-1``:
    conjugate); elements may be vectors (8 sequences at once) or scalars. Both transform forms
    use them."""

    @ti.func
    def dft4(ar, ai, br, bi, cr, ci, dr, di):
        apcr = ar + cr
        apci = ai + ci
        amcr = ar - cr
        amci = ai - ci
        bpdr = br + dr
        bpdi = bi + di
        jr = (di - bi) * sign  # j (b - d), j = +i forward and -i inverse
        ji = (br - dr) * sign
        return [apcr + bpdr, amcr - jr, apcr - bpdr, amcr + jr], [apci + bpdi, amci - ji, apci - bpdi, amci + ji]

    @ti.func
    def bfly8(xr, xi):
        er, ei = dft4(xr[0], xi[0], xr[2], xi[2], xr[4], xi[4], xr[6], xi[6])
        orr, oi = dft4(xr[1], xi[1], xr[3], xi[3], xr[5], xi[5], xr[7], xi[7])
        # W8^k O_k: W8 = (1 - i sign) / sqrt 2, W8^2 = -i sign, W8^3 = (-1 - i sign) / sqrt 2
        tr = [orr[0], (orr[1] + sign * oi[1]) * _RSQRT2, sign * oi[2], (sign * oi[3] - orr[3]) * _RSQRT2]
        tq = [oi[0], (oi[1] - sign * orr[1]) * _RSQRT2, -sign * orr[2],
              (oi[3] + sign * orr[3]) * -_RSQRT2]  # no unary minus on vectors (see jr)
        return ([er[k] + tr[k] for k in ti.static(range(4))] + [er[k] - tr[k] for k in ti.static(range(4))],
                [ei[k] + tq[k] for k in ti.static(range(4))] + [ei[k] - tq[k] for k in ti.static(range(4))])

    @ti.func
    def bfly4(xr, xi):
        return dft4(xr[0], xi[0], xr[1], xi[1], xr[2], xi[2], xr[3], xi[3])

    @ti.func
    def bfly3(xr, xi):
        sr = xr[1] + xr[2]
        si_ = xi[1] + xi[2]
        mr = xr[0] - 0.5 * sr  # a - (b + c) / 2 and -+i sin(2 pi / 3) (b - c)
        mi = xi[0] - 0.5 * si_
        tr = _SIN60 * (xi[1] - xi[2]) * sign
        tq = -_SIN60 * (xr[1] - xr[2]) * sign
        return [xr[0] + sr, mr + tr, mr - tr], [xi[0] + si_, mi + tq, mi - tq]

    @ti.func
    def bfly2(xr, xi):
        return [xr[0] + xr[1], xr[0] - xr[1]], [xi[0] + xi[1], xi[0] - xi[1]]

    return {8: bfly8, 4: bfly4, 3: bfly3, 2: bfly2}


@functools.lru_cache(maxsize=None)
def stages_func(n, lanes, inverse, start):
    """A ``ti.func(S, wkr, twr, twi)`` running all stages of a length-``n`` Stockham transform.

    ``S`` is a flat float32 ndarray (:func:`scratch`), ``4 * n * lanes`` values per worker: two
    halves, each the real parts then the imaginary parts of ``n`` elements of ``lanes`` contiguous
    lanes (flat indexing keeps the address arithmetic simple). The form of the kernels on other
    archs than CPU; the CPU ones use :func:`inplace_func`. The data starts in half ``start``
    and ends in half :func:`end_half` ``(n, start)``. ``twr``/``twi`` are the ``n`` forward
    twiddles of :func:`twiddles`.
    Radix-4 stages while 4 divides the span, then radix-2 and radix-3 ones (:func:`plan`): fewer
    passes over the scratch than radix-2.
    """
    E = lanes  # scratch elements per complex lane group
    half_len = n * E  # offset of the imaginary parts
    blk = 2 * n * E  # one half: real parts then imaginary parts
    sign = -1.0 if inverse else 1.0  # inverse: conjugate twiddles, and -i for +i
    stages = plan(n)

    bfly = butterflies(sign)

    @ti.func
    def twiddled(S: ti.template(), i, xr, xi, wr, wi):
        """``S[i] + j S[i + half_len] = (xr + j xi) (wr + j wi)``: one butterfly output times its twiddle."""
        S[i] = wr * xr - wi * xi
        S[i + half_len] = wr * xi + wi * xr

    @ti.func
    def run(S: ti.template(), wkr, twr: ti.template(), twi: ti.template()):
        b0 = wkr * (2 * blk)
        for si in ti.static(range(len(stages))):
            r, span, stride = ti.static(stages[si])
            src = ti.static(((start + si) % 2) * blk)
            dst = ti.static((1 - (start + si) % 2) * blk)
            step = ti.static(n // span)  # twiddle index step
            sl = ti.static(stride * E)
            nr = ti.static(span // r)
            for p in range(nr):
                w = [(twr[k * p * step], twi[k * p * step] * sign) for k in ti.static(range(1, r))]
                ia = src + p * sl
                io = dst + r * p * sl
                for ql in range(sl):
                    xr = [S[b0 + ia + m * nr * sl + ql] for m in ti.static(range(r))]
                    xi = [S[b0 + half_len + ia + m * nr * sl + ql] for m in ti.static(range(r))]
                    yr, yi = ti.static(bfly[r])(xr, xi)
                    S[b0 + io + ql] = yr[0]
                    S[b0 + half_len + io + ql] = yi[0]
                    for k in ti.static(range(1, r)):
                        twiddled(S, b0 + io + k * sl + ql, yr[k], yi[k], w[k - 1][0], w[k - 1][1])

    return run


def inplace_order(n):
    """Where :func:`inplace_func`'s forward transform leaves each frequency: ``pos[k]`` is the
    position of ``X[k]`` (mixed-radix digit reversal over the radices of :func:`plan`)."""
    radices = [r for r, _, _ in plan(n)]
    pos = np.zeros(n, np.int64)
    for k in range(n):
        rest, span, p = k, n, 0
        for r in radices:
            span //= r
            p += (rest % r) * span
            rest //= r
        pos[k] = p
    return pos


@functools.lru_cache(maxsize=None)
def inplace_func(n, inverse):
    """A ``ti.func(S, b0, twr, twi)``: an in-place length-``n`` transform of vectors (8 sequences
    at once) held as ``S[b0 + i]`` (real parts) and ``S[b0 + n + i]`` (imaginary parts).

    The forward transform is decimation in frequency (Sande-Tukey): natural order in, the spectrum
    out in digit-reversed order (:func:`inplace_order`). The inverse undoes it stage by stage in
    reverse order (untwiddle, then the conjugate butterfly): digit-reversed in, natural order out,
    unnormalised (``n`` times the input of the forward transform). A convolution never needs the
    natural order of the spectrum: both operands of the product come out of the same forward
    transforms. In place, a worker's scratch is half that of the Stockham form (:func:`stages_func`),
    so a 512-point transform of 8 lanes (32 KiB) stays in L1. Same radix plan (8, 4, 2, 3); the
    butterflies are those of :func:`stages_func`. Compile under :func:`vector_codegen`.
    """
    sign = -1.0 if inverse else 1.0
    radices = [r for r, _, _ in plan(n)]
    stages = []
    span = n
    for r in radices:
        stages.append((r, span))
        span //= r
    order = list(range(len(stages)))
    if inverse:
        order.reverse()

    bfly = butterflies(sign)  # length-r DFTs in this direction, natural order

    @ti.func
    def run(S: ti.template(), b0, twr: ti.template(), twi: ti.template()):
        for si in ti.static(order):
            r, span = ti.static(stages[si])
            sub = ti.static(span // r)
            nb = ti.static(n // span)
            step = ti.static(n // span)  # W_span^k = twr[k * step] + i twi[k * step] (forward)
            for j in range(sub):
                for b in range(nb):
                    base = b0 + b * span + j
                    xr = [S[base + m * sub] for m in ti.static(range(r))]
                    xi = [S[base + n + m * sub] for m in ti.static(range(r))]
                    if ti.static(sub == 1):  # the last forward stage: every twiddle is 1
                        yr, yi = ti.static(bfly[r])(xr, xi)
                        for m in ti.static(range(r)):
                            S[base + m] = yr[m]
                            S[base + n + m] = yi[m]
                    elif ti.static(not inverse):  # butterfly, then y_q W_span^(j q)
                        yr, yi = ti.static(bfly[r])(xr, xi)
                        w = [(twr[j * q * step], twi[j * q * step]) for q in ti.static(range(1, r))]
                        S[base] = yr[0]
                        S[base + n] = yi[0]
                        for q in ti.static(range(1, r)):
                            S[base + q * sub] = w[q - 1][0] * yr[q] - w[q - 1][1] * yi[q]
                            S[base + n + q * sub] = w[q - 1][0] * yi[q] + w[q - 1][1] * yr[q]
                    else:  # the inverse of that stage: x_q conj(W_span^(j q)), then the conjugate butterfly
                        w = [(twr[j * q * step], twi[j * q * step]) for q in ti.static(range(1, r))]
                        ur = [xr[0]] + [w[q - 1][0] * xr[q] + w[q - 1][1] * xi[q] for q in ti.static(range(1, r))]
                        ui = [xi[0]] + [w[q - 1][0] * xi[q] - w[q - 1][1] * xr[q] for q in ti.static(range(1, r))]
                        yr, yi = ti.static(bfly[r])(ur, ui)
                        for m in ti.static(range(r)):
                            S[base + m * sub] = yr[m]
                            S[base + n + m * sub] = yi[m]

    return run


def inplace_scratch(workers, n, lanes):
    """The scratch of :func:`inplace_func`: ``(workers * 2 * n,)`` ``lanes``-vectors."""
    return ti.Vector.ndarray(lanes, ti.f32, shape=(workers * 2 * n,))


@functools.lru_cache(maxsize=None)
def _inplace_kernel(n, inverse):
    run = inplace_func(n, inverse)
    V = ti.types.vector(LANES, ti.f32)

    @ti.kernel
    def k(S: ti.types.ndarray(dtype=V, ndim=1), twr: ti.types.ndarray(dtype=ti.f32, ndim=1),
          twi: ti.types.ndarray(dtype=ti.f32, ndim=1)):
        for _ in range(1):
            run(S, 0, twr, twi)

    return k


def inplace_transform(x, inverse=False):
    """Apply :func:`inplace_func` to ``x`` ``(n, LANES)`` complex (``LANES`` sequences along axis 0);
    for tests.

    Returns the scratch's contents as complex ``(n, LANES)``: the forward spectrum in
    :func:`inplace_order`, or (inverse) ``n`` times the natural-order signal."""
    ensure_init()
    x = np.asarray(x, np.complex64)
    n = x.shape[0]
    buf = np.concatenate([x.real, x.imag]).astype(np.float32)  # (2n, LANES)
    S = inplace_scratch(1, n, LANES)
    S.from_numpy(buf)
    with vector_codegen():
        _inplace_kernel(n, bool(inverse))(S, *twiddles(n))
    out = S.to_numpy()
    return out[:n] + 1j * out[n:]


def end_half(n, start):
    """The scratch half a transform started in half ``start`` ends in."""
    return (start + len(plan(n))) % 2


@functools.lru_cache(maxsize=None)
def _fft_kernel(n, lanes, inverse):
    L = lanes
    run = stages_func(n, L, inverse, 0)
    fin = end_half(n, 0) * 2 * n * L
    arr2 = ti.types.ndarray(dtype=ti.f32, ndim=2)

    @ti.kernel
    def k(xre: arr2, xim: arr2, S: ti.types.ndarray(dtype=ti.f32, ndim=1),
          twr: ti.types.ndarray(dtype=ti.f32, ndim=1), twi: ti.types.ndarray(dtype=ti.f32, ndim=1),
          rows: ti.i32, workers: ti.i32):
        groups = (rows + L - 1) // L
        for wkr in range(workers):
            g = wkr
            while g < groups:
                r0 = g * L
                b = wkr * 4 * n * L
                for i in range(n):
                    for l in ti.static(range(L)):
                        r = ti.min(r0 + l, rows - 1)
                        S[b + i * L + l] = xre[r, i]
                        S[b + n * L + i * L + l] = xim[r, i]
                run(S, wkr, twr, twi)
                for i in range(n):
                    for l in ti.static(range(L)):
                        if r0 + l < rows:
                            xre[r0 + l, i] = S[b + fin + i * L + l]
                            xim[r0 + l, i] = S[b + n * L + fin + i * L + l]
                g += workers

    return k


def scratch(workers, n, lanes):
    """The flat float32 scratch array ``(workers * 4 * n * lanes,)`` of :func:`stages_func`."""
    return ti.ndarray(ti.f32, shape=(workers * 4 * n * lanes,))


@contextlib.contextmanager
def vector_codegen():
    """Compile the kernels first launched inside this block with Taichi's matrix scalarisation off.

    Taichi 1.7.4 splits every vector store into scalar stores and reloads the ndarray's data pointer
    after each (it cannot tell that the store does not overwrite the kernel's argument buffer), so
    LLVM cannot merge them back into one SIMD store. With ``real_matrix_scalarize`` off a vector
    store into a vector-typed ndarray is one SIMD store: a radix-2 butterfly loop on 8 lanes ran
    3.4x faster. The setting is read when a kernel compiles, so it is switched only around
    launches of kernels written for it (CPU only: they avoid vector casts from integer types,
    which crash that code path in 1.7.4).

    Taichi's advanced optimisation (its whole-kernel CSE and constant folding) is off too: LLVM's
    own passes make up for it. Measured on a 2-core AMD EPYC family 23 (Zen 1): the one-launch
    kernel compiled in 5.8-7.4 s instead of 25-37 s (320x240 gray to 640x480 RGB), the surfaces
    bit-identical in every configuration tried (gray and RGB, uint8 and float32, both paths), and
    640x480 frames matched as fast or faster (gray uint8 5.3-7.4 against 6.7-6.9 ms, RGB 11.8-13.8
    against 15.1-15.3, float32 5.5-6.6 against 7.0-7.3; two processes of each, 60 calls).
    """
    cfg = ti.lang.impl.current_cfg()
    old = cfg.real_matrix_scalarize, cfg.advanced_optimization
    cfg.real_matrix_scalarize = False
    cfg.advanced_optimization = False
    try:
        yield
    finally:
        cfg.real_matrix_scalarize, cfg.advanced_optimization = old


def fft(x, inverse=False, lanes=LANES):
    """Batched 1-D FFT along the last axis, in Taichi.

    Parameters
    ----------
    x : array_like, shape (..., N)
        Complex (or real) input; ``N`` must be ``2^a`` or ``3 * 2^a``.
    inverse : bool
        Inverse transform, normalised like ``numpy.fft.ifft``.
    lanes : int
        Sequences per SIMD vector.

    Returns
    -------
    ndarray, complex64, shape (..., N)
    """
    ensure_init()
    x = np.asarray(x)
    if x.ndim < 1 or x.shape[-1] == 0:
        raise ValueError(f"x must have a non-empty last axis; got shape {x.shape}")
    n = x.shape[-1]
    if not is_fft_size(n):
        raise ValueError(f"the transform length must be a power of two or three times one; got {n}")
    if not np.isfinite(x).all():
        raise ValueError("x must be finite")
    flat = x.reshape(-1, n)
    re = np.array(flat.real, dtype=np.float32, order="C")  # copies: the kernel works in place
    im = np.array(flat.imag, dtype=np.float32, order="C") if np.iscomplexobj(flat) else np.zeros_like(re)
    rows = re.shape[0]
    if n == 1:
        out = re + 1j * im
    else:
        groups = (rows + lanes - 1) // lanes
        n_workers = worker_count(groups)
        S = scratch(n_workers, n, lanes)
        twr, twi = twiddles(n)
        _fft_kernel(n, lanes, bool(inverse))(re, im, S, twr, twi, rows, n_workers)
        out = re + 1j * im
        if inverse:
            out /= n
    return out.astype(np.complex64).reshape(x.shape)
