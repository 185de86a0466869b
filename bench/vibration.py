"""Frames/s of the whole vibration feature (docs/method.md §1) against SciPy, the vibration paper's Table 1.

Parameters as in the paper's fan experiment: uint8 frames, fs 2000, f0 110, half-width 10, Butterworth
band-pass with 2 sections, n0 18, nf 72. Each call feeds one chunk to a ``VibrationFeature`` that has
already seen the stream's first chunk (steady streaming, compilation excluded and reported apart).
Two references are timed in the same process on the same frames (at big sizes on a strip of them,
:func:`peer_shape`: they are slow):

* ``scipy``: the streaming twin ``vibrotrack.kernels.reference.VibrationFeature`` (float64 filter and
  means, what the tests compare the kernel with);
* ``scipy-f32``: :class:`WholeArrayFeature`, the fastest plain formulation of the same work: whole
  chunks in float32 through ``scipy.signal.sosfilt`` along axis 0 and ``scipy.ndimage``
  ``maximum/minimum_filter1d`` / ``uniform_filter1d`` over trailing windows, the per-frame count,
  centroid and box in NumPy.

Ours is timed at the sizes from :data:`INTERLEAVE_FROM` up in alternating rounds (one call of each
size per round), so that their pixels/s compare; smaller sizes alone.

Run with ``vibrotrack bench vibration`` (``--quick``, ``--arch``, ``--sizes``).
"""

import time

import numpy as np
import scipy.ndimage as ndi
import scipy.signal as signal

from vibrotrack.bench.records import record, references_wanted, time_call, time_interleaved

FS, F0, HW, N0, NF = 2000.0, 110.0, 10.0, 18, 72
SIZES = (64, 128, 256, 512, 1024, 2048)
#: ``--quick``: a smoke test of the suite (figures not meaningful): a frame under 4 KiB and one of
#: 4 KiB
QUICK_SIZES = (48, 64)


def _frames(n, T, seed=0, block=16):
    """``(T, n, n)`` uint8 frames: noise around 100 and a square patch vibrating at 111 Hz, made
    ``block`` frames at a time (a float32 stack of 256 frames of 2048x2048 would take 4 GB)."""
    rng = np.random.default_rng(seed)
    out = np.empty((T, n, n), np.uint8)
    c = n // 2
    r = max(1, n // 16)
    wave = (60 * np.sin(2 * np.pi * 111 * np.arange(T) / FS)).astype(np.float32)
    for a in range(0, T, block):
        f = 100 + 10 * rng.standard_normal((min(block, T - a), n, n), dtype=np.float32)
        f[:, c - r:c + r, c - r:c + r] += wave[a:a + block, None, None]
        out[a:a + block] = np.clip(f, 0, 255)
    return out


def _chunk_frames(n, quick):
    """Frames per timed call: the same at every size, so that pixels/s compare across sizes. Each call
    reads and writes every pixel's state once (:func:`state_bytes`, ~0.6 kB a pixel for uint8), which
    costs as much as ~100 frames of the kernel's own work at 512x512 on a 2-core host: per-frame cost
    falls with longer chunks (measured on a 2.0 GHz Xeon, one thread: 36, 86 and 124 Mpixel-frames/s
    for chunks of 32, 128 and 512 frames), and a size measured with shorter chunks looks slower per
    pixel. 256 frames of 2048x2048 are 1 GiB and the kernel's state 2.4 GB."""
    if quick:
        return 64 if n <= 512 else 16
    return 256


def _trailing(filter1d, x, history, n):
    """``filter1d`` (a ``scipy.ndimage`` 1-D filter) over the trailing ``n`` frames of each frame of ``x``.

    ``history`` holds the ``n - 1`` frames before ``x`` (None: the first frame repeated). Returns the
    result, shape of ``x``, and the history for the next chunk. ``origin=(n - 1) // 2`` shifts the
    centred window of ``ndimage`` so that it ends on the frame itself.
    """
    if history is None:
        history = np.repeat(x[:1], n - 1, axis=0)
    xx = np.concatenate([history, x])
    out = filter1d(xx, n, axis=0, origin=(n - 1) // 2)[n - 1:]
    return out, xx[len(xx) - (n - 1):]


class WholeArrayFeature:
    """The vibration feature in plain whole-array SciPy, float32: the fair peer of the kernel.

    The same work per chunk as ``VibrationFeature.process`` (band-pass, ranges over ``n0`` frames,
    means over ``nf`` frames, threshold, per-frame count, centroid and box), with the filter state
    and the windows' histories carried between chunks, and no warm-up bookkeeping.

    Parameters
    ----------
    sos : array_like, shape (n_sections, 6)
    n0, nf : int
    theta1, theta2 : float
    """

    def __init__(self, sos, n0, nf, theta1, theta2):
        self.sos = np.asarray(sos, np.float32)
        self.n0, self.nf, self.theta1, self.theta2 = n0, nf, np.float32(theta1), np.float32(theta2)
        self.zi = self.h_i = self.h_g = self.h_k = self.h_gk = None

    def process(self, frames):
        """Feed ``frames`` (T, H, W); returns ``(K, G, count, cx, cy, box)`` with ``box`` (T, 4)
        = x0, y0, x1, y1 (-1 where nothing vibrates)."""
        x = frames.astype(np.float32)
        if self.zi is None:  # steady state of the first frame
            self.zi = (signal.sosfilt_zi(self.sos).astype(np.float32)[:, :, None, None] * x[0])
        g, self.zi = signal.sosfilt(self.sos, x, axis=0, zi=self.zi)
        imax, _ = _trailing(ndi.maximum_filter1d, frames, self.h_i, self.n0)
        imin, self.h_i = _trailing(ndi.minimum_filter1d, frames, self.h_i, self.n0)
        gmax, _ = _trailing(ndi.maximum_filter1d, g, self.h_g, self.n0)
        gmin, self.h_g = _trailing(ndi.minimum_filter1d, g, self.h_g, self.n0)
        K, self.h_k = _trailing(ndi.uniform_filter1d, (imax - imin).astype(np.float32), self.h_k, self.nf)
        G, self.h_gk = _trailing(ndi.uniform_filter1d, gmax - gmin, self.h_gk, self.nf)
        V = (K > self.theta1) & (G > self.theta2 * K)  # K > theta1 >= 0, so G / K > theta2 without a division
        count = V.sum(axis=(1, 2))
        cols, rows = V.any(axis=1), V.any(axis=2)
        W, H = cols.shape[1], rows.shape[1]
        safe = np.maximum(count, 1)
        cx = np.where(count > 0, V.sum(axis=1) @ np.arange(W) / safe, -1.0)
        cy = np.where(count > 0, V.sum(axis=2) @ np.arange(H) / safe, -1.0)
        box = np.stack([cols.argmax(1), rows.argmax(1), W - 1 - cols[:, ::-1].argmax(1),
                        H - 1 - rows[:, ::-1].argmax(1)], axis=1)
        box[count == 0] = -1
        return K, G, count, cx, cy, box


def state_bytes(itemsize, sections, n0, nf):
    """Bytes of per-pixel state of the fused CPU kernel (``VibrationFeature`` of ``kernels/_vibration/feature.py``).

    Filter delays ``2 sections`` float32; the extrema windows of the raw frame (``2 n0`` of the input
    type) and of the band-passed one (``2 n0`` float32); the sums: with integer input whose
    ``nf``-frame sum is exact in float32 a ring of ``nf`` raw ranges (input type) and ``nf`` float32
    block sums of ``G``, otherwise ``2 nf`` float32 block sums (and a one-row ring, unused); running max/min of the block (2 of the
    input type, 4 float32 for ``g`` and the sums) and the lane table (3 int32: x, y, is-a-pixel).
    """
    int_k = itemsize < 4 and nf * (2 ** (8 * itemsize) - 1) < 2 ** 24
    sums = nf * itemsize + nf * 4 if int_k else itemsize + 2 * nf * 4
    return 2 * sections * 4 + 2 * n0 * itemsize + 2 * n0 * 4 + sums + 2 * itemsize + 4 * 4 + 3 * 4


def feature_ops(sections, n0, nf, int_k):
    """Arithmetic operations per pixel-frame of the fused feature, by term (a lane operation each;
    a multiply-add counts 2, as in the peak).

    * cast of the input to float32: 1;
    * band-pass, per section (transposed direct form II): ``b0 g + z0`` (2), ``b1 g - a1 y + z1`` (4),
      ``b2 g - a2 y`` (3): 9;
    * trailing extrema of ``I`` and ``g``: the block's running max and min (4) and the max/min with
      the previous block's suffix (4); the suffixes rebuilt once per block, ``4 (n0 - 1) / n0`` a frame;
    * ranges ``I_A``, ``g_A``: 2;
    * trailing sums: with the integer ring (``int_k``) ``K`` costs add, subtract and three casts (5),
      else 2 adds and the block rebuild ``(nf - 1) / nf``; ``G`` 2 adds and ``(nf - 1) / nf``;
    * the two means (divisions): 2; the ratio (compare, two selects, a division): 4;
    * the thresholds and the count (2 compares, 2 ands, the sum): 5.
    """
    rebuild = (nf - 1) / nf
    k_sum = 5 if int_k else 2 + rebuild
    return 1 + 9 * sections + 8 + 4 * (n0 - 1) / n0 + 2 + k_sum + 2 + rebuild + 2 + 4 + 5


def roofline_work(record):
    """Bytes and operations per pixel-frame of a ``VibrationFeature`` record (see :mod:`vibrotrack.bench.roofline`).

    Bytes: the frame's pixel is read once by the kernel (the input type's size); ``process`` first
    copies the chunk once (read and write: twice more) where the frame's pixels do not fill whole
    groups of lanes (the last group padded) or the frame's size asks for padded rows (512x512 uint8
    and every multiple of 32 KiB: :func:`~vibrotrack.kernels._vibration.feature.chunk_is_copied`);
    and every call reads and writes the whole per-pixel state once (:func:`state_bytes`,
    twice, over the ``chunk_frames`` frames of the call). Only the Taichi records have a roofline
    (the references' own layouts differ).
    """
    if record["kernel"] != "VibrationFeature" or not record.get("pixels"):
        return None
    p = record["params"]
    itemsize = np.dtype(p.get("dtype", "uint8")).itemsize
    from vibrotrack.kernels._vibration.feature import _int_k, chunk_is_copied, fused_layout

    copied = chunk_is_copied(record["pixels"], fused_layout()[0], itemsize)
    state = state_bytes(itemsize, p["sections"], p["n0"], p["nf"])
    nbytes = itemsize * (3 if copied else 1) + 2 * state / p["chunk_frames"]
    ops = feature_ops(p["sections"], p["n0"], p["nf"], _int_k(np.dtype(p.get("dtype", "uint8")), p["nf"]))
    return {"unit": "pixel-frame", "units_per_item": record["pixels"], "bytes": nbytes, "ops": ops}


#: Sizes from which ours is timed in alternating rounds (:func:`~vibrotrack.bench.records.time_interleaved`):
#: their per-pixel state (~0.6 kB a pixel, 155 MB at 512x512) cannot stay in the cache between calls
#: anyway, and alternating lets their pixels/s be compared (2048x2048 against 512x512) without the
#: host's slow spells falling on one size's block of calls. Smaller sizes are timed alone, their
#: state warm in the cache between calls as in a real stream. Alternating is not free for the
#: smallest of them: on a 2-core AMD EPYC (Zen 3) 512x512 ran at 1847 frames/s alternating with
#: 1024x1024 and at 2118 alone (one process, 9 rounds each), so the 512x512 record is a little
#: below what one stream of that size gets.
INTERLEAVE_FROM = 512


def _params(T):
    return {"dtype": "uint8", "fs": FS, "f0": F0, "half_width": HW, "sections": 2, "n0": N0, "nf": NF,
            "chunk_frames": T}


def _sos():
    return signal.butter(2, [F0 - HW, F0 + HW], btype="bandpass", fs=FS, output="sos")


def _time_ours(sizes, quick):
    """``{n: record}`` of ours at each of ``sizes``: each a stream that has seen its first chunk
    (compilation, allocation, fresh state: reported apart), then timed alone (one size) or in
    alternating rounds (several)."""
    from vibrotrack import kernels

    feats, frames, first = {}, {}, {}
    for n in sizes:
        T = _chunk_frames(n, quick)
        frames[n] = _frames(n, T)  # fed again and again: a stream whose content repeats every T frames
        feats[n] = kernels.VibrationFeature(_sos(), (n, n), N0, NF, 30, 0.5)
        t0 = time.perf_counter()
        feats[n].process(frames[n])
        first[n] = time.perf_counter() - t0
    fns = {n: (lambda n=n: feats[n].process(frames[n])) for n in sizes}
    if len(sizes) == 1:
        timings = {sizes[0]: time_call(fns[sizes[0]], repeats=5, warmup=1, min_time=0.0 if quick else 2.0)}
    else:
        timings = {n: {**t, "interleaved": [f"{m}x{m}" for m in sizes if m != n]}
                   for n, t in time_interleaved(fns, repeats=7, warmup=1).items()}
    out = {}
    for n in sizes:
        T = frames[n].shape[0]
        out[n] = record("vibration", "VibrationFeature", "taichi", f"{n}x{n}", timings[n], T, "frames/s",
                        params=_params(T), compile_s=max(first[n] - timings[n]["median_s"], 0.0), pixels=n * n)
    return out


def peer_shape(n, T, quick):
    """``(frames, rows)`` of the references' timed calls at ``n`` x ``n``: chunks of ``T`` frames, as
    ours, of the whole frame where that holds at most the pixel-frame budget (2^21, quick 2^19),
    else of a strip of ``rows`` rows through the frame's centre (all ``n`` columns) that holds it.

    Their work is linear in the pixels (every step is a pixel-wise filter along time or a per-frame
    sum), so a strip's frames/s times ``rows / n`` is the whole frame's, and the strip's smaller
    working set can only favour the reference. Shorter chunks of whole frames would not: each call
    pays the windows' histories (``n0 - 1`` and ``nf - 1`` frames, concatenated before the chunk);
    at 512x512 on an AMD EPYC family 23, ``WholeArrayFeature`` ran 3.3 frames/s in whole 8-frame
    chunks (as the suite timed it before), 5.1 in 256-frame chunks of a 64-row strip and 12.6 of a
    16-row strip, whose arrays stay in cache (medians of 7 calls, each configuration alone).
    """
    budget = 2**19 if quick else 2**21
    rows = n if n * n * T <= budget else int(max(1, budget // (T * n)))
    return T, rows


def _bench_one(n, quick, ours=None):
    """Records of size ``n``: ours (timed here unless ``ours`` is given) and the references, timed on
    :func:`peer_shape`'s chunks and counted in whole ``n`` x ``n`` frames."""
    from vibrotrack.kernels import reference as ref

    sos = _sos()
    T = _chunk_frames(n, quick)
    params = _params(T)
    # ours first, then its state (2.4 GB at 2048x2048) is freed before the references make theirs
    out = [ours if ours is not None else _time_ours([n], quick)[n]]
    if references_wanted():
        Tr, rows = peer_shape(n, T, quick)
        top = max(0, n // 2 - rows // 2)  # the strip through the vibrating patch
        rchunk = np.ascontiguousarray(_frames(n, Tr)[:, top:top + rows])  # of the stream above
        for impl, source in (("scipy", ref.VibrationFeature), ("scipy-f32", WholeArrayFeature)):
            peer = source(sos, (rows, n), N0, NF, 30, 0.5) if impl == "scipy" else source(sos, N0, NF, 30, 0.5)
            peer.process(rchunk)
            rt = time_call(lambda: peer.process(rchunk), repeats=5, warmup=0 if n >= 1024 else 1, sync=False)
            out.append(record("vibration", "VibrationFeature", impl, f"{n}x{n}", rt, Tr * rows / n, "frames/s",
                              params={**params, "chunk_frames": Tr, "strip_rows": rows}, pixels=n * n,
                              source=source))
    return out


def run_suite(quick=False, sizes=None):
    """Benchmark records (:func:`vibrotrack.bench.records.record`) for the given frame sizes (default:
    :data:`SIZES`, or :data:`QUICK_SIZES` when ``quick``); sizes from :data:`INTERLEAVE_FROM` up are
    timed in alternating rounds."""
    if sizes is None:
        sizes = QUICK_SIZES if quick else SIZES
    sizes = [int(n) for n in sizes]
    big = [n for n in sizes if n >= INTERLEAVE_FROM] if not quick else []
    ours = _time_ours(big, quick) if len(big) > 1 else {}
    results = []
    for n in sizes:
        results += _bench_one(n, quick, ours.get(n))
    return results
