"""The fused streaming vibration feature (docs/method.md §1): one kernel launch per chunk.

Each thread owns ``L`` consecutive pixels (SIMD lanes) and walks the chunk in time doing the IIR,
both trailing ranges, both trailing means, the ratio, the thresholds and its share of the per-frame
reductions; see :mod:`.core` for the layout and the window scheme. The per-frame count and
coordinate sums go into int32 partials per stripe of pixel groups (small enough never to overflow,
summed in int64 by NumPy), the box into int32 atomic min/max; a group touches them only on frames
where it holds a vibration pixel, so the reductions cost nothing on empty frames and never
serialise the threads.

On CPU, ``process`` launches the fused kernel. On other archs it chains the per-stage kernels
(:func:`sosfilt_frames`, :func:`move_range`, :func:`move_mean`) and reduces with NumPy: on Vulkan
(Mesa lavapipe) the fused kernel loses the map writes of pixels past the first 256 and gives empty
results for float32 input; the numbers are the same contract either way (the tests check both paths
against the twins).
"""

import functools

import numpy as np
import taichi as ti

from .. import _parallel
from .._backend import compile_options, cpu_vector_bits, ensure_init
from . import core
from .contract import FeatureResult, FeatureStream, feature_from_averages, maps_wanted
from .iir import sosfilt_frames, sosfilt_frames_zi
from .window import move_mean, move_range

__all__ = ["VibrationFeature"]


_ITEMSIZE = {ti.u8: 1, ti.u16: 2, ti.f32: 4}


def _state_words(L, dtype, rows):
    """A flat uint64 state buffer for ``rows`` rows of ``L`` lanes of ``dtype`` per pixel group:
    each row is ``L * itemsize / 8`` words, lane ``i`` in bits ``[b i, b (i + 1))`` of word
    ``i // (64 / b)`` (``b`` the lane's bits), the layout of NumPy's little-endian ``view(uint64)``."""
    return L * np.dtype(dtype).itemsize // 8 * rows


def _int_k(dtype, nf):
    """Whether the kernel keeps K's window as integers (see ``INT_K`` in :func:`_feature_kernel`)."""
    dtype = np.dtype(dtype)
    return dtype != np.float32 and nf * np.iinfo(dtype).max < 2**24


#: Pixels per thread of the fused CPU kernel and Taichi compile options, by the host's widest vector
#: register (:func:`~vibrotrack.kernels._backend.cpu_vector_bits`). Compile time grows faster than
#: the lane count: the thread-local window buffers are ``(2 n0 + ... + nf)`` rows of ``L`` lanes, and
#: Taichi's passes over their ``L``-times longer initialisation are superlinear (n0 = 18, nf = 72,
#: uint8: 7.5 s at 8 lanes, 24 s at 16, of which 13 s come from the buffers' rows).
#:
#: * 256 (AVX2): 8 float32 lanes, one ymm register, ran faster than 16 (2241 vs 2152 frames/s at
#:   512x512) and compiles in a third of the time.
#: * 512 (AVX-512): 16 lanes ran 1.36x faster than 8 at 512x512 uint8 on a 2-core Xeon (family 6
#:   model 85; 772 vs 567 frames/s, each the median of 7 calls of 256 frames).
#:
#: Both with two of Taichi's passes off, which LLVM's own passes make up for:
#:
#: * its control-flow-graph optimisation (store-to-load forwarding and dead-store elimination over
#:   every local variable): on this kernel's many thread-local buffers it took 13 of the 24 s that
#:   compiling n0=16, nf=48 for uint8 took; without it the kernel ran as fast (0.97-1.0x the
#:   frames/s at 512x512 in an interleaved A/B) with bit-identical results;
#: * its advanced optimisation (whole-kernel CSE and constant folding): on the Xeon the 16-lane
#:   kernel compiled in 10.7 s instead of 24 s. On a 2-core AMD EPYC (Zen 3, AVX2) the 8-lane
#:   kernel compiles in ~2.3 s instead of ~3.4 s and, with the frame loop software-pipelined
#:   (see ``feature``), runs as fast (512x512 uint8, 256-frame chunks: 2574 vs 2558 frames/s, medians
#:   of 25 alternating calls; 256x256 in 1024-frame chunks: 13,133 vs 13,173); before the
#:   pipelining it cost ~7 %.
#:
#: The correlation kernels keep the CFG pass (without it they compile no faster and run up to 2.2x
#: slower) and turn the advanced optimisation off too (see ``vector_codegen`` in ``_correlation.fft``).
#:
#: Both compile without fast math (:data:`~.core.EXACT_MATH`), like the per-stage kernels, so that
#: their numbers are the per-stage kernels' on every host and any chunking.
_LAYOUTS = {
    256: (8, {"cfg_optimization": False, "advanced_optimization": False, **core.EXACT_MATH}),
    512: (16, {"cfg_optimization": False, "advanced_optimization": False, **core.EXACT_MATH}),
}


def fused_layout():
    """``(lanes, compile options)`` of the fused CPU kernel on this host (see ``_LAYOUTS``)."""
    return _LAYOUTS[512 if cpu_vector_bits() >= 512 else 256]


#: Frames whose size in bytes is a multiple of this are copied into rows one page and one cache line
#: longer before the kernel reads them (see :func:`frame_padding`).
TLB_CONFLICT_BYTES = 8 * 4096
#: The padding: 4096 + 64 bytes, a whole number of groups for every layout (8 to 64 bytes a group).
FRAME_PADDING_BYTES = 4096 + 64


def frame_padding(frame_bytes):
    """Bytes of padding after each frame of ``frame_bytes`` bytes in the chunk the kernel reads.

    The kernel takes one group of pixels through frame after frame of the chunk, so that a group's
    reads lie one frame apart: one 4 KiB page each, 256 pages for a 256-frame chunk, shared with the
    next groups of the same page. Where a frame is a multiple of 8 pages those pages fall in an
    eighth of a set-associative TLB's sets (or fewer) and evict each other before the next group
    needs them, so that every read walks the page table (slow in a virtual machine). Measured on a
    2-core AMD EPYC family 23 model 1 (Zen 1, KVM, 4 KiB pages only), 256-frame uint8 chunks:
    256x256, 512x512, 512x576 and 1024x1024 ran 1.7-2.3x faster copied into padded rows (copy
    included), while 512x528, 512x544 and 640x480 (2, 4 and 75 pages: odd multiples of at most 4)
    ran as fast either way. Returns 0 for frames that need no padding.
    """
    return FRAME_PADDING_BYTES if frame_bytes % TLB_CONFLICT_BYTES == 0 else 0


def chunk_is_copied(n_pixels, L, itemsize):
    """Whether ``VibrationFeature.process`` copies a chunk of frames of ``n_pixels`` pixels of
    ``itemsize`` bytes before the fused kernel (``L`` lanes) reads it: where the pixels do not fill
    whole groups (the last group is padded) or the frames need padded rows (:func:`frame_padding`);
    either way in one copy."""
    G = core.n_groups(n_pixels, L)
    return n_pixels != G * L or frame_padding(G * L * itemsize) != 0


@functools.cache
def _feature_kernel(NS, L, in_dtype, n0, nf):
    """The fused CPU kernel for ``NS`` sections, ``L`` lanes, input dtype and windows ``n0``, ``nf``.

    Every window buffer lives in thread-local arrays for the whole chunk (copied in from and out to
    the state ndarrays once per chunk). Taichi 1.7.4 reloads an ndarray's data pointer and shape
    after every store to any ndarray, which turns each 16-lane store into 16 scalar stores (measured:
    one ndarray vector store per frame cut a 14,000 frames/s loop at 512x512 to 4,000); stores
    to local arrays stay single SIMD stores. The raw window keeps the input's integer type (one
    16-byte register for 16 uint8 pixels, no NaN handling in max/min), and max/min are written as
    selects so LLVM emits plain vmaxps/vminps instead of NaN-aware ``maxnum`` sequences.
    """
    XT = in_dtype
    VF = core.vec(L, ti.f32)
    VX = core.vec(L, XT)
    if XT == ti.f32:
        x_lo, x_hi = -core.BIG, core.BIG
    else:
        x_lo, x_hi = 0, (255 if XT == ti.u8 else 65535)

    @ti.func
    def xconst(c):
        return ti.cast(ti.Vector.zero(ti.f32, L) + c, XT)
    # Integer input: I_A is an integer of the input type, so K's window keeps a ring of I_A in that
    # type and an exact int32 running sum (a quarter of the float state; equal to move_mean's float32
    # sums, which are exact while nf * max < 2^24). Otherwise K uses the float block sums like G.
    INT_K = XT != ti.f32 and nf * x_hi < 2**24
    KR = nf if INT_K else 1  # rows of the I_A ring
    GOFF = 0 if INT_K else nf  # first row of G's block sums in bm
    R0, RF = 2 * n0, (nf if INT_K else 2 * nf)

    @ti.func
    def vmax(a, b):
        return ti.select(a > b, a, b)

    @ti.func
    def vmin(a, b):
        # the same comparison as vmax (``b > a`` is ``a < b`` for every input, NaN included): with
        # ``a < b`` LLVM's SLP vectoriser fused the filtered signal's running max and min into one
        # 16-lane operation of mixed predicates, about 25 shuffle instructions a frame (AVX2 code
        # read with llc -mcpu=znver3); with one predicate the min is one vminps and the max a
        # compare, a blend and a few shuffles
        return ti.select(b > a, a, b)

    @ti.func
    def iir(z: ti.template(), cf: ti.template(), x):
        """``x`` through the cascade, advancing its delays ``z`` (transposed direct form II, in the
        order of scipy.signal.sosfilt and :func:`sosfilt_frames`)."""
        g = ti.cast(x, ti.f32)
        for s_ in ti.static(range(NS)):
            out = cf[s_, 0] * g + getr(z, 2 * s_)
            setr(z, 2 * s_, cf[s_, 1] * g - cf[s_, 3] * out + getr(z, 2 * s_ + 1))
            setr(z, 2 * s_ + 1, cf[s_, 2] * g - cf[s_, 4] * out)
            g = out
        return g

    @ti.func
    def getr(m: ti.template(), r):
        return ti.Vector([m[r, l] for l in ti.static(range(L))])

    @ti.func
    def setr(m: ti.template(), r, v):
        for l in ti.static(range(L)):
            m[r, l] = v[l]

    # The state between chunks is read as rows of L-lane vectors and written back through a second
    # view of the same memory as flat uint64 words, each row packed into whole words (see
    # :func:`_state_words`). Taichi 1.7.4 stores an ndarray vector lane by lane and reloads the
    # array's data pointer and shape after each store: written as L-lane rows, the state took ~8
    # instructions a byte (at 512x512 uint8 in 256-frame chunks, 48 of the 127 ms of a call);
    # packed, a row of 8 uint8 lanes is one 8-byte store and a row of 8 float32 lanes four.
    def packing(DT):
        nbits = 8 * _ITEMSIZE[DT]
        per = 64 // nbits  # lanes per word
        words = L // per

        # One function, each lane's bits taken under a static if: Taichi 1.7.4 parses a function's
        # source again at every call it inlines, in every process that loads the kernel (from the
        # offline cache too). Helpers per lane and per row made 126 of the kernel's 270 inlined
        # calls; the LLVM IR is the same either way.
        @ti.func
        def store(word: ti.template(), base, v):
            packed = ti.Vector.zero(ti.u64, words)  # every word first, then the stores
            for w in ti.static(range(words)):
                acc = ti.u64(0)
                for q in ti.static(range(per)):
                    if ti.static(DT == ti.f32):  # a float32 lane's bits
                        acc |= ti.cast(ti.bit_cast(v[w * per + q], ti.u32), ti.u64) << ti.static(nbits * q)
                    else:  # an integer lane as it is
                        acc |= ti.cast(v[w * per + q], ti.u64) << ti.static(nbits * q)
                packed[w] = acc
            for w in ti.static(range(words)):
                word[base + w] = packed[w]

        return words, store

    WX, store_x = packing(XT)  # rows of the input type
    WF, store_f = packing(ti.f32)  # float32 rows

    @ti.kernel
    def feature(frames: ti.types.ndarray(dtype=VX, ndim=2),  # (T, G' >= G): padding groups unread
                coef: ti.types.ndarray(dtype=ti.f32, ndim=2),  # (NS, 5)
                # the state, read as rows of lanes:
                zi: ti.types.ndarray(dtype=VF, ndim=2),  # (G, 2 NS)
                wx: ti.types.ndarray(dtype=VX, ndim=2),  # (G, 2 n0): I max block | I min block
                wg: ti.types.ndarray(dtype=VF, ndim=2),  # (G, 2 n0): g max block | g min block
                wm: ti.types.ndarray(dtype=VF, ndim=2),  # (G, RF): [K sums |] G sums
                wk: ti.types.ndarray(dtype=VX, ndim=2),  # (G, KR): ring of I_A (integer input)
                px: ti.types.ndarray(dtype=VX, ndim=2),  # (G, 2): running I max, I min of the block
                pg: ti.types.ndarray(dtype=VF, ndim=2),  # (G, 4): running g max, g min, K sum*, G sum
                # ... and the same memory written as packed words (WX or WF words a row):
                zi_w: ti.types.ndarray(dtype=ti.u64, ndim=1), wx_w: ti.types.ndarray(dtype=ti.u64, ndim=1),
                wg_w: ti.types.ndarray(dtype=ti.u64, ndim=1), wm_w: ti.types.ndarray(dtype=ti.u64, ndim=1),
                wk_w: ti.types.ndarray(dtype=ti.u64, ndim=1), px_w: ti.types.ndarray(dtype=ti.u64, ndim=1),
                pg_w: ti.types.ndarray(dtype=ti.u64, ndim=1),
                lane: ti.types.ndarray(dtype=core.vec(L, ti.i32), ndim=2),  # (G, 3): x, y, is-a-pixel
                n_g: ti.i32, j0: ti.i32, jf0: ti.i32, fresh: ti.i32, valid_from: ti.i32, nf_div: ti.f32,
                theta1: ti.f32, theta2: ti.f32, stripe: ti.i32,
                acc: ti.types.ndarray(dtype=ti.i32, ndim=3),  # (T, n_stripes, 3): count, sum x, sum y
                box: ti.types.ndarray(dtype=ti.i32, ndim=2),  # (T, 4): x0, y0, -x1, -y1 (all min)
                map_slot: ti.types.ndarray(dtype=ti.i32, ndim=1),  # (T,) map index or -1
                map_f: ti.types.ndarray(dtype=ti.f32, ndim=1)):  # flat (M, 3, G, L): K, G, ratio
        spread = _parallel.spread(n_g)  # small frames on every CPU thread
        for task in range(n_g * spread):
            if task % spread != 0:
                continue
            gi = task // spread
            lx = lane[gi, 0]
            ly = lane[gi, 1]
            ok = lane[gi, 2]
            st = gi // stripe
            z = ti.Matrix.zero(ti.f32, 2 * NS, L)
            for r in ti.static(range(2 * NS)):
                setr(z, r, zi[gi, r])
            bx = ti.Matrix.zero(XT, R0, L)
            bg = ti.Matrix.zero(ti.f32, R0, L)
            bm = ti.Matrix.zero(ti.f32, RF, L)
            bk = ti.Matrix.zero(XT, KR, L)
            pxmax = xconst(x_lo)
            pxmin = xconst(x_hi)
            pgmax = ti.Vector.zero(ti.f32, L) - core.BIG
            pgmin = ti.Vector.zero(ti.f32, L) + core.BIG
            pk = ti.Vector.zero(ti.f32, L)
            pG = ti.Vector.zero(ti.f32, L)
            if fresh == 0:
                for k in range(R0):
                    setr(bx, k, wx[gi, k])
                    setr(bg, k, wg[gi, k])
                for k in range(RF):
                    setr(bm, k, wm[gi, k])
                if ti.static(INT_K):
                    for k in range(KR):
                        setr(bk, k, wk[gi, k])
                pxmax = px[gi, 0]
                pxmin = px[gi, 1]
                pgmax = pg[gi, 0]
                pgmin = pg[gi, 1]
                pk = pg[gi, 2]
                pG = pg[gi, 3]
            # * with INT_K the K slot holds the exact integer running sum (exact in float32 too)
            sKi = ti.cast(pk, ti.i32)
            j = j0
            jf = jf0
            # Loop-invariant arguments in locals: read inside the frame loop, LLVM reloads them (and
            # the filter coefficients) every frame, since the loop's stores to ndarrays might alias them.
            cf = ti.Matrix.zero(ti.f32, NS, 5)
            for s_ in ti.static(range(NS)):
                for c_ in ti.static(range(5)):
                    cf[s_, c_] = coef[s_, c_]
            n_frames = frames.shape[0]
            fill_first = fresh
            first_valid = valid_from
            nfd = nf_div
            th1 = theta1
            th2 = theta2
            # Software-pipelined: the frame and its band-pass are computed one iteration ahead, so
            # that the load and the filter's ~25 cycles of latency are not at the head of every
            # frame's chain of dependent operations (extrema, sums, divisions, count). On a Zen 3
            # the load ahead also hid the cache-set conflicts of frames of 4 KiB multiples (a
            # thread's reads of one group from frame after frame in one L1 and L2 set); the TLB
            # conflicts of frames of 32 KiB multiples it does not hide on every host, so process()
            # copies such chunks into padded rows (see frame_padding).
            x_next = xconst(0)
            g_next = ti.Vector.zero(ti.f32, L)
            if n_frames > 0:
                x_next = frames[0, gi]
                g_next = iir(z, cf, x_next)
            # ... and the frame's end (the means, their ratio, the thresholds, the count and the
            # reductions) one iteration behind: step s runs frame s's windows and sums, then frame
            # s - 1's end from the sums it left, which the out-of-order core overlaps with the
            # next frame's work (3,164 vs 3,051 frames/s at 512x512 uint8, medians of 20
            # alternating calls; 13,494 vs 13,223 at 256x256 in 1024-frame chunks).
            sk_prev = ti.Vector.zero(ti.f32, L)
            sg_prev = ti.Vector.zero(ti.f32, L)
            for step in range(n_frames + 1):
                sk = ti.Vector.zero(ti.f32, L)
                sg = ti.Vector.zero(ti.f32, L)
                if step < n_frames:
                    t = step
                    x = x_next
                    g = g_next
                    if t + 1 < n_frames:
                        x_next = frames[t + 1, gi]
                        g_next = iir(z, cf, x_next)
                    if fill_first != 0 and t == 0:
                        # history = copies of the first values; I_A = g_A = 0 there, so K and G sums are 0
                        for k in range(n0):
                            setr(bx, k, x)
                            setr(bx, n0 + k, x)
                            setr(bg, k, g)
                            setr(bg, n0 + k, g)
                    # trailing extrema over n0 frames (van Herk blocks, see .core)
                    hx = vmax(pxmax, x)
                    lo_x = vmin(pxmin, x)
                    hg = vmax(pgmax, g)
                    lo_g = vmin(pgmin, g)
                    setr(bx, j, x)
                    setr(bx, n0 + j, x)
                    setr(bg, j, g)
                    setr(bg, n0 + j, g)
                    if j == n0 - 1:
                        ax, ix, ag, ig = x, x, g, g
                        k = n0 - 2
                        while k >= 0:
                            ax = vmax(getr(bx, k), ax)
                            ix = vmin(getr(bx, n0 + k), ix)
                            ag = vmax(getr(bg, k), ag)
                            ig = vmin(getr(bg, n0 + k), ig)
                            setr(bx, k, ax)
                            setr(bx, n0 + k, ix)
                            setr(bg, k, ag)
                            setr(bg, n0 + k, ig)
                            k -= 1
                        pxmax = xconst(x_lo)
                        pxmin = xconst(x_hi)
                        pgmax = ti.Vector.zero(ti.f32, L) - core.BIG
                        pgmin = ti.Vector.zero(ti.f32, L) + core.BIG
                    else:
                        pxmax, pxmin, pgmax, pgmin = hx, lo_x, hg, lo_g
                        hx = vmax(getr(bx, j + 1), hx)
                        lo_x = vmin(getr(bx, n0 + j + 1), lo_x)
                        hg = vmax(getr(bg, j + 1), hg)
                        lo_g = vmin(getr(bg, n0 + j + 1), lo_g)
                    ga = hg - lo_g
                    if ti.static(INT_K):
                        ia_x = hx - lo_x
                        sKi = sKi + ti.cast(ia_x, ti.i32) - ti.cast(getr(bk, jf), ti.i32)
                        setr(bk, jf, ia_x)
                        sk = ti.cast(sKi, ti.f32)
                    # trailing sums over nf frames, the same operations as move_mean (bit-identical)
                    ia = ti.cast(hx - lo_x, ti.f32)
                    if ti.static(not INT_K):
                        sk = pk + ia
                        setr(bm, jf, ia)
                    sg = pG + ga
                    setr(bm, GOFF + jf, ga)
                    if jf == nf - 1:
                        ak, agg = ia, ga
                        k = nf - 2
                        while k >= 0:
                            if ti.static(not INT_K):
                                ak = getr(bm, k) + ak
                                setr(bm, k, ak)
                            agg = getr(bm, GOFF + k) + agg
                            setr(bm, GOFF + k, agg)
                            k -= 1
                        if ti.static(not INT_K):
                            pk = ti.Vector.zero(ti.f32, L)
                        pG = ti.Vector.zero(ti.f32, L)
                    else:
                        if ti.static(not INT_K):
                            pk = sk
                            sk = getr(bm, jf + 1) + sk
                        pG = sg
                        sg = getr(bm, GOFF + jf + 1) + sg
                    j += 1
                    if j == n0:
                        j = 0
                    jf += 1
                    if jf == nf:
                        jf = 0
                if step > 0:
                    t = step - 1
                    # divide by a runtime value, as move_mean does (the same quotients bit for bit; a
                    # compile-time constant could become a multiplication by its reciprocal)
                    kk = sk_prev / nfd
                    gg = sg_prev / nfd
                    pos = kk > 0.0
                    ratio = ti.select(pos, gg / ti.select(pos, kk, 1.0), 0.0)
                    v = (kk > th1) & (ratio > th2) & ok
                    if t < first_valid:
                        v = ti.Vector.zero(ti.i32, L)
                    cnt = v.sum()
                    if cnt > 0:
                        ti.atomic_add(acc[t, st, 0], cnt)
                        ti.atomic_add(acc[t, st, 1], (v * lx).sum())
                        ti.atomic_add(acc[t, st, 2], (v * ly).sum())
                        ti.atomic_min(box[t, 0], ti.select(v, lx, core.BIG_I).min())
                        ti.atomic_min(box[t, 1], ti.select(v, ly, core.BIG_I).min())
                        ti.atomic_min(box[t, 2], ti.select(v, -lx, core.BIG_I).min())
                        ti.atomic_min(box[t, 3], ti.select(v, -ly, core.BIG_I).min())
                    m = map_slot[t]
                    if m >= 0:
                        n_groups = n_g
                        for l in ti.static(range(L)):
                            map_f[((m * 3 + 0) * n_groups + gi) * L + l] = kk[l]
                            map_f[((m * 3 + 1) * n_groups + gi) * L + l] = gg[l]
                            map_f[((m * 3 + 2) * n_groups + gi) * L + l] = ratio[l]
                sk_prev = sk
                sg_prev = sg
            for r in ti.static(range(2 * NS)):
                store_f(zi_w, (gi * 2 * NS + r) * WF, getr(z, r))
            for k in range(R0):
                store_x(wx_w, (gi * R0 + k) * WX, getr(bx, k))
                store_f(wg_w, (gi * R0 + k) * WF, getr(bg, k))
            for k in range(RF):
                store_f(wm_w, (gi * RF + k) * WF, getr(bm, k))
            if ti.static(INT_K):
                for k in range(KR):
                    store_x(wk_w, (gi * KR + k) * WX, getr(bk, k))
                pk = ti.cast(sKi, ti.f32)
            store_x(px_w, (gi * 2 + 0) * WX, pxmax)
            store_x(px_w, (gi * 2 + 1) * WX, pxmin)
            store_f(pg_w, (gi * 4 + 0) * WF, pgmax)
            store_f(pg_w, (gi * 4 + 1) * WF, pgmin)
            store_f(pg_w, (gi * 4 + 2) * WF, pk)
            store_f(pg_w, (gi * 4 + 3) * WF, pG)

    return feature


class VibrationFeature(FeatureStream):
    """Streaming vibration feature of the vibration paper (docs/method.md §1), one fused Taichi kernel per chunk.

    Per pixel: band-pass ``g`` of the brightness ``I``; ranges ``I_A``, ``g_A`` over the trailing
    ``n0`` frames; their trailing means ``K``, ``G`` over ``nf`` frames; vibration pixel
    ``V = (K > theta1) & (G / K > theta2)``. Per frame: count, centroid and box of ``V``.
    Same contract as :class:`vibrotrack.kernels.reference.VibrationFeature`, and the same numbers as
    chaining :func:`sosfilt_frames` (from :func:`sosfilt_frames_zi` of the first frame),
    :func:`move_range` and :func:`move_mean`.

    Parameters
    ----------
    sos : array_like, shape (n_sections, 6)
        Band-pass filter.
    frame_shape : (H, W)
    n0 : int
        Cycle window in frames (>= 1).
    nf : int
        Averaging window in frames (>= 1).
    theta1 : float
        Amplitude threshold on ``K`` (>= 0).
    theta2 : float
        Threshold on the ratio ``G / K`` (>= 0).
    settle : int, optional
        Extra warm-up frames for the filter to settle; default :func:`settling_frames` of ``sos``.

    Notes
    -----
    The filter starts in the steady state of the first frame and the windows start filled with the
    first frame's values, so a static scene reports nothing from frame 0. ``G / K`` is 0 where
    ``K == 0``. The first :attr:`warmup` frames are reported invalid and empty. Per-pixel state
    (about ``4 * (2 n_sections + 4 n0 + 2 nf + 6)`` bytes a pixel) is kept between calls.
    """

    def __init__(self, sos, frame_shape, n0, nf, theta1, theta2, *, settle=None):
        super().__init__(sos, frame_shape, n0, nf, theta1, theta2, settle=settle)
        self._coef = core.sos_coefficients(self.sos)
        self._state = None  # per-pixel state buffers, kept for reuse by the next stream
        self._lanes, self._compile_options = fused_layout()

    def _allocate(self, L, dtype):
        H, W = self.frame_shape
        P = H * W
        G = core.n_groups(P, L)
        ns = self.sos.shape[0]
        p = np.minimum(np.arange(G * L), P - 1)
        lane = np.stack([p % W, p // W, (np.arange(G * L) < P).astype(np.int64)], axis=0)
        lane = np.ascontiguousarray(lane.reshape(3, G, L).transpose(1, 0, 2), dtype=np.int32)
        stripe = max(1, (2**30) // (L * max(H, W)))
        n_stripes = -(-G // stripe)
        int_k = _int_k(dtype, self.nf)

        f32 = np.float32
        rows = {"zi": (f32, 2 * ns), "wx": (dtype, 2 * self.n0), "wg": (f32, 2 * self.n0),
                "wm": (f32, self.nf if int_k else 2 * self.nf), "wk": (dtype, self.nf if int_k else 1),
                "px": (dtype, 2), "pg": (f32, 4)}
        st = {"L": L, "G": G, "stripe": stripe, "n_stripes": n_stripes, "dtype": np.dtype(dtype),
              "lane": lane, "args": []}
        # NumPy arrays: the CPU backend passes them to the kernel in place. Each buffer goes in twice,
        # as (G, rows, L) lanes to read and as the flat words the kernel writes (see _feature_kernel).
        for name, (dt, n) in rows.items():
            words = np.zeros(G * _state_words(L, dt, n), np.uint64)
            st[name] = words.view(dt).reshape(G, n, L)
            st["args"].append(st[name])
        st["args"] += [st[name].reshape(-1).view(np.uint64) for name in rows]
        self._state = st

    def _groups(self, frames, L):
        """The chunk ``(T, H, W)`` as the kernel reads it, ``(T, G', L)`` pixel groups, ``G' >= G``:
        a view where the frames need no padding (:func:`frame_padding`) and fill whole groups, else
        a copy (:func:`chunk_is_copied`), into a buffer kept for the next chunk where padded rows
        are needed, whose padding groups the kernel never reads."""
        T = frames.shape[0]
        G = core.n_groups(frames.shape[1] * frames.shape[2], L)
        unit = L * frames.dtype.itemsize
        pad = frame_padding(G * unit)
        if pad == 0:
            return core.to_groups(frames, L)  # a view unless the last group needs padding lanes
        Gp = G + pad // unit
        buf = self._state.get("padded")
        if buf is None or buf.shape[0] < T or buf.shape[1:] != (Gp, L) or buf.dtype != frames.dtype:
            buf = self._state["padded"] = np.empty((T, Gp, L), frames.dtype)
        return core.to_groups(frames, L, out=buf[:T])  # one copy, the last group's padding lanes included

    def _process_staged(self, frames, maps):
        """Non-CPU archs: the per-stage kernels chained, state carried, reductions by NumPy.

        On Vulkan (lavapipe) the fused kernel loses map writes and float32-input results; the same
        numbers come from the per-stage kernels (which pass every parity and chunking test there).
        """
        T = frames.shape[0]
        first = self.frames_seen
        if first == 0:
            self._staged = {"zi": sosfilt_frames_zi(self.sos, frames[0]), "i": None, "g": None, "k": None, "G": None}
        s = self._staged
        g, s["zi"] = sosfilt_frames(self.sos, frames, s["zi"])
        ia, s["i"] = move_range(frames, self.n0, s["i"])
        ga, s["g"] = move_range(g, self.n0, s["g"])
        K, s["k"] = move_mean(ia.astype(np.float32), self.nf, s["k"])
        G, s["G"] = move_mean(ga, self.nf, s["G"])
        self.frames_seen += T
        return feature_from_averages(K, G, first, self.warmup, self.theta1, self.theta2, maps)

    def process(self, frames, maps=None):
        """Feed the next chunk of the stream.

        Parameters
        ----------
        frames : ndarray, shape (T, H, W)
            uint8, uint16 or float32; ``(H, W)`` must equal ``frame_shape``.
        maps : iterable of int or "all", optional
            Stream frame indices whose ``K``, ``G``, ``ratio`` and ``V`` maps to return.

        Returns
        -------
        FeatureResult
        """
        frames = self._check_chunk(frames)
        arch = ensure_init()
        if arch != "cpu":
            return self._process_staged(frames, maps)
        T = frames.shape[0]
        limit = core.launch_frames()
        if limit is not None and T > limit:
            parts = [self.process(frames[a:a + limit], maps) for a in range(0, T, limit)]
            merged = {name: np.concatenate([getattr(r, name) for r in parts])
                      for name in ("frame", "count", "cx", "cy", "x0", "y0", "x1", "y1", "valid")}
            return FeatureResult(**merged, maps={k: v for r in parts for k, v in r.maps.items()})
        H, W = self.frame_shape
        L = self._lanes
        first = self.frames_seen
        if self._state is None or self._state["dtype"] != frames.dtype:
            self._allocate(L, frames.dtype)  # a new stream (the dtype check above) of another dtype
        st = self._state
        G = st["G"]
        fresh = 1 if first == 0 else 0
        if fresh:
            zi = sosfilt_frames_zi(self.sos, frames[0])
            st["zi"][...] = core.state_to_groups(zi, L).reshape(G, -1, L)
        fr = self._groups(frames, L)
        want = maps_wanted(maps, first, T)
        slot = np.full(T, -1, np.int32)
        slot[want] = np.arange(len(want), dtype=np.int32)
        acc = np.zeros((T, st["n_stripes"], 3), np.int32)
        box = np.full((T, 4), core.BIG_I, np.int32)
        valid_from = max(0, min(T, self.warmup - first))
        kern = _feature_kernel(self.sos.shape[0], L, core.ti_dtype(fr.dtype), self.n0, self.nf)
        # the fused kernel runs on CPU only, where NumPy outputs are written in place (no copies)
        mf = np.empty((len(want), 3, G, L) if want else (1, 1, 1, 1), np.float32)
        with compile_options(**self._compile_options):
            kern(fr, self._coef, *st["args"], st["lane"],
                 G, first % self.n0, first % self.nf, fresh, valid_from, np.float32(self.nf),
                 np.float32(self.theta1), np.float32(self.theta2), st["stripe"],
                 acc, box, slot, mf.reshape(-1))
        self.frames_seen += T
        count = acc[:, :, 0].sum(axis=1, dtype=np.int64)
        sx = acc[:, :, 1].sum(axis=1, dtype=np.int64)
        sy = acc[:, :, 2].sum(axis=1, dtype=np.int64)
        has = count > 0
        safe = np.maximum(count, 1)
        cx = np.where(has, sx / safe, -1.0)
        cy = np.where(has, sy / safe, -1.0)
        x0 = np.where(has, box[:, 0], -1).astype(np.int32)
        y0 = np.where(has, box[:, 1], -1).astype(np.int32)
        x1 = np.where(has, -box[:, 2], -1).astype(np.int32)
        y1 = np.where(has, -box[:, 3], -1).astype(np.int32)
        idx = first + np.arange(T, dtype=np.int64)
        valid = idx >= self.warmup
        maps_out = {}
        for s, i in enumerate(want):
            def crop(a):
                return a[s].reshape(-1)[: H * W].reshape(H, W)
            K, ratio = crop(mf[:, 0]), crop(mf[:, 2])
            # V from the returned maps with the kernel's float32 comparisons (same as its counts)
            V = (K > np.float32(self.theta1)) & (ratio > np.float32(self.theta2)) & bool(valid[i])
            maps_out[int(first + i)] = {"K": K, "G": crop(mf[:, 1]), "ratio": ratio, "V": V}
        return FeatureResult(idx, count, cx, cy, x0, y0, x1, y1, valid, maps_out)
