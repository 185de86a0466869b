"""Frames/s of the whole vibration feature (docs/method.md §1) against its SciPy twin, the vibration paper's Table 1.

Usage::

    python bench/vibration.py --arch cpu --out bench/results/vibration-cpu.json [--quick] [--sizes 64 512]

Parameters as in the paper's fan experiment: uint8 frames, fs 2000, f0 110, half-width 10, Butterworth
band-pass with 2 sections, n0 18, nf 72. Each call feeds one chunk to a ``VibrationFeature`` that has
already seen the stream's first chunk (steady streaming, compilation excluded and reported apart).
The twin is timed in the same process on the same frames (fewer frames at big sizes: it is slow).
"""

import argparse
import sys
import time

import numpy as np
import scipy.signal as signal

from _common import document, markdown_table, record, save, time_call

FS, F0, HW, N0, NF = 2000.0, 110.0, 10.0, 18, 72
SIZES = (64, 128, 256, 512, 1024, 2048)
#: the vibration paper, CPU time per frame of the whole feature, i7-4820K, p=4 (docs/method.md §1)
PAPER_MS = {64: 0.16, 128: 0.66, 256: 2.69, 512: 10.47, 1024: 39.78, 2048: 157.38}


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
    """Benchmark records (``bench/_common.record`` schema) for the given frame sizes (default: all;
    2048x2048 only when asked for or not ``quick``)."""
    if sizes is None:
        sizes = [s for s in SIZES if not (quick and s > 512)]
    results = []
    for n in sizes:
        results += _bench_one(int(n), quick)
    return results


def table(results):
    by = {}
    for r in results:
        by.setdefault(r["size"], {})[r["impl"]] = r
    rows = []
    for size, d in by.items():
        n = int(size.split("x")[0])
        ti_r, sp = d.get("taichi"), d.get("scipy")
        paper = PAPER_MS.get(n)
        rows.append([
            size,
            f"{ti_r['ms_per_item']:.3f}" if ti_r else "-",
            f"{ti_r['throughput']:.0f}" if ti_r else "-",
            f"{sp['throughput']:.1f}" if sp else "-",
            f"{ti_r['throughput'] / sp['throughput']:.1f}x" if ti_r and sp else "-",
            f"{paper:.2f} ms ({1e3 / paper:.0f})" if paper else "-",
            f"{ti_r['iqr_s'] / ti_r['median_s'] * 100:.0f}%" if ti_r else "-",
        ])
    headers = ["frame", "taichi ms/frame", "taichi frames/s", "scipy twin frames/s", "speed-up",
               "paper (i7-4820K, p=4) ms (frames/s)", "taichi IQR/median"]
    return markdown_table(rows, headers)


def main(argv=None):
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--arch", default="cpu")
    p.add_argument("--out", default=None, help="JSON file to write")
    p.add_argument("--quick", action="store_true", help="smaller chunks, fewer repeats, sizes up to 512")
    p.add_argument("--sizes", type=int, nargs="+", default=None, help="frame sizes (square), e.g. 64 512 2048")
    args = p.parse_args(argv)
    from vibrotrack import kernels

    kernels.init(args.arch)
    results = run_suite(quick=args.quick, sizes=args.sizes)
    print(table(results))
    import os

    load = os.getloadavg()[0] if hasattr(os, "getloadavg") else None
    notes = [f"load average at the end: {load:.1f} on {os.cpu_count()} cores" if load is not None else ""]
    if args.out:
        path = save(document("vibration", results, notes=notes), args.out)
        print(f"saved {path}")
    print(notes[0])
    return 0


if __name__ == "__main__":
    sys.exit(main())
