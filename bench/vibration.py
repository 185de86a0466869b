"""Frames/s of the whole vibration feature (docs/method.md §1) against its SciPy twin, the vibration paper's Table 1.

Parameters as in the paper's fan experiment: uint8 frames, fs 2000, f0 110, half-width 10, Butterworth
band-pass with 2 sections, n0 18, nf 72. Each call feeds one chunk to a ``VibrationFeature`` that has
already seen the stream's first chunk (steady streaming, compilation excluded and reported apart).
The twin is timed in the same process on the same frames (fewer frames at big sizes: it is slow).

Run with ``vibrotrack bench vibration`` (``--quick``, ``--arch``, ``--sizes``).
"""

import time

import numpy as np
import scipy.signal as signal

from vibrotrack.bench.records import record, time_call

FS, F0, HW, N0, NF = 2000.0, 110.0, 10.0, 18, 72
SIZES = (64, 128, 256, 512, 1024, 2048)


def _frames(n, T, seed=0):
    rng = np.random.default_rng(seed)
    t = np.arange(T) / FS
    f = 100 + 10 * rng.standard_normal((T, n, n), dtype=np.float32)
    c = n // 2
    r = max(1, n // 16)
    f[:, c - r:c + r, c - r:c + r] += (60 * np.sin(2 * np.pi * 111 * t)).astype(np.float32)[:, None, None]
    return np.clip(f, 0, 255).astype(np.uint8)


def _chunk_frames(n, quick):
    """Frames per timed call. Long chunks matter: each call streams every pixel's state (~0.9 kB)
    through memory once, so short chunks at big frames are memory-bound (measured: 32-frame chunks
    at 512x512 ran at about half the speed of 256-frame ones)."""
    if quick:
        return 64 if n <= 512 else 16
    return 256 if n <= 1024 else 64


def _bench_one(n, quick, with_ref=True):
    from vibrotrack import kernels
    from vibrotrack.kernels import reference as ref

    sos = signal.butter(2, [F0 - HW, F0 + HW], btype="bandpass", fs=FS, output="sos")
    T = _chunk_frames(n, quick)
    frames = _frames(n, 2 * T)
    params = {"dtype": "uint8", "fs": FS, "f0": F0, "half_width": HW, "sections": 2, "n0": N0, "nf": NF,
              "chunk_frames": T}
    out = []
    feat = kernels.VibrationFeature(sos, (n, n), N0, NF, 30, 0.5)
    t0 = time.perf_counter()
    feat.process(frames[:T])  # first chunk: compilation, allocation, fresh state
    first = time.perf_counter() - t0
    chunk = frames[T:]
    timing = time_call(lambda: feat.process(chunk), repeats=5, warmup=1,
                       min_time=0.5 if quick else 2.0)
    out.append(record("vibration", "VibrationFeature", "taichi", f"{n}x{n}", timing, T, "frames/s",
                      params=params, compile_s=max(first - timing["median_s"], 0.0), pixels=n * n))
    if with_ref:
        Tr = int(max(4, min(T, (2**19 if quick else 2**21) // (n * n))))
        twin = ref.VibrationFeature(sos, (n, n), N0, NF, 30, 0.5)
        twin.process(frames[:Tr])
        rchunk = frames[T:T + Tr]
        rt = time_call(lambda: twin.process(rchunk), repeats=5, warmup=0 if n >= 1024 else 1)
        out.append(record("vibration", "VibrationFeature", "scipy", f"{n}x{n}", rt, Tr, "frames/s",
                          params={**params, "chunk_frames": Tr}, pixels=n * n))
    return out


def run_suite(quick=False, sizes=None):
    """Benchmark records (:func:`vibrotrack.bench.records.record`) for the given frame sizes (default: all;
    2048x2048 only when asked for or not ``quick``)."""
    if sizes is None:
        sizes = [s for s in SIZES if not (quick and s > 512)]
    results = []
    for n in sizes:
        results += _bench_one(int(n), quick)
    return results
