"""Batch throughput on Dask: recordings per minute against the number of workers, and tiles.

    python -m vibrotrack.bench.batch [--recordings 8] [--frames 600] [--size 64] [--repeats 5] [--out FILE.json]

Measured in one run (not a harness suite: it starts Dask clusters of its own; the default output is
``batch.json`` in the harness's default folder):

* ``sequential``: ``locate_recording`` for each recording in this process (the reference: what a
  loop over ``vibrotrack locate`` costs without process start-up);
* ``dask-1``, ``dask-2``: :func:`vibrotrack.pipeline.scaleout.batch.run_batch` on a LocalCluster of 1 and
  2 worker processes (one task thread each). The cluster is started and warmed (Taichi initialised,
  kernels compiled in every worker) before timing; its start-up is reported apart. Every timed run
  writes a fresh output folder (so nothing is skipped);
* ``tiled-2``: one recording's vibration feature in 2 row tiles on the 2-worker cluster against
  the same feature in one process.

Throughput is the median over the timed runs. The machine is shared with other work: compare the
ratios within one run, not absolute figures across runs.
"""

from __future__ import annotations

import argparse
import os
import shutil
import tempfile
import time
from pathlib import Path

import numpy as np

from vibrotrack.bench.records import document, record, save, time_call
from vibrotrack.bench.report import markdown_table

FPS, F0, HW = 1000.0, 100.0, 20.0


def make_recordings(folder, n, T, size, seed=0):
    rng = np.random.default_rng(seed)
    t = np.arange(T) / FPS
    paths = []
    for i in range(n):
        fr = 100 + 10 * rng.standard_normal((T, size, size))
        q = size // 4
        fr[:, q:2 * q, q:3 * q] += 60 * np.sign(np.sin(2 * np.pi * F0 * t + i))[:, None, None]
        p = Path(folder) / f"rec{i:03d}.npy"
        np.save(p, fr.clip(0, 255).astype(np.uint8))
        paths.append(os.fspath(p))
    return paths


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--recordings", type=int, default=8)
    ap.add_argument("--frames", type=int, default=600)
    ap.add_argument("--size", type=int, default=64)
    ap.add_argument("--repeats", type=int, default=5)
    ap.add_argument("--arch", default=None)
    ap.add_argument("--out", default=None, help="JSON file (default: batch.json in the harness's default folder)")
    args = ap.parse_args(argv)

    from vibrotrack import kernels
    from vibrotrack.pipeline.scaleout import batch, tiling, workers

    arch = kernels.init(args.arch)
    impl = f"{kernels.VibrationFeature.__module__}.{kernels.VibrationFeature.__name__}"
    opts = {"fps": FPS, "f0": F0, "half_width": HW, "theta1": 10.0}
    size = f"{args.recordings} x {args.frames} frames {args.size}x{args.size}"
    params = {"recordings": args.recordings, "frames": args.frames, "size": args.size, "feature_impl": impl, **opts}
    results, rows = [], []
    work = Path(tempfile.mkdtemp(prefix="vibrotrack-bench-batch-"))
    try:
        paths = make_recordings(work, args.recordings, args.frames, args.size)
        counter = [0]

        def fresh():
            counter[0] += 1
            return work / f"out{counter[0]}"

        def sequential():
            out = fresh()
            for p in paths:
                d = out / Path(p).stem
                d.mkdir(parents=True)
                batch.locate_recording(p, d, **opts)

        t = time_call(sequential, repeats=args.repeats)
        results.append(record("batch", "locate", "sequential", size, t, args.recordings, "recordings/s", params))
        rows.append(["sequential (this process)", 1, f"{60 * args.recordings / t['median_s']:.1f}", "1.00", "-"])
        ref = t["median_s"]

        for n in (1, 2):
            t0 = time.perf_counter()
            with workers.dask_client(workers=n, arch=arch) as client:
                start_s = time.perf_counter() - t0
                t = time_call(lambda: batch.run_batch(paths, fresh(), "locate", options=opts, client=client),
                              repeats=args.repeats)
                if n == 2:
                    frames = np.load(paths[0])
                    loc_args = _feature_args()
                    tt = time_call(lambda: tiling.tiled_feature(frames, *loc_args, tiles=2, client=client),
                                   repeats=args.repeats)
                    tl = time_call(lambda: tiling.tiled_feature(frames, *loc_args, tiles=1), repeats=args.repeats)
            r = record("batch", "locate", f"dask-{n}", size, t, args.recordings, "recordings/s",
                       {**params, "workers": n, "cluster_start_s": start_s})
            results.append(r)
            rows.append([f"dask LocalCluster, {n} worker(s)", n, f"{60 * args.recordings / t['median_s']:.1f}",
                         f"{ref / t['median_s']:.2f}", f"{start_s:.1f} s start + warm-up {t['first_s']:.1f} s"])
        fsize = f"{args.frames} frames {args.size}x{args.size}"
        results.append(record("batch", "tiled_feature", "dask-2-tiles", fsize, tt, args.frames, "frames/s", params))
        results.append(record("batch", "tiled_feature", "one-process", fsize, tl, args.frames, "frames/s", params))
    finally:
        shutil.rmtree(work, ignore_errors=True)

    table = markdown_table(rows, ["run", "workers", "recordings/min", "vs sequential", "set-up (not timed)"])
    tiles = markdown_table([["1 tile, this process", f"{args.frames / tl['median_s']:.0f}", "1.00"],
                            ["2 row tiles, 2 workers", f"{args.frames / tt['median_s']:.0f}",
                             f"{tl['median_s'] / tt['median_s']:.2f}"]],
                           ["vibration feature of one recording", "frames/s", "vs one process"])
    load = os.getloadavg()[0] if hasattr(os, "getloadavg") else float("nan")
    notes = [f"arch {arch}; feature {impl}; {os.cpu_count()} cores shared with other work (load average "
             f"{load:.1f} at the end); medians of {args.repeats} runs",
             table, tiles]
    if args.out is None:
        from vibrotrack.bench.runner import default_out

        args.out = default_out() / "batch.json"
    path = save(document("batch", results, notes), args.out)
    print(notes[0])
    print(table)
    print()
    print(tiles)
    print(f"\nwrote {path}")


def _feature_args():
    from vibrotrack.pipeline.vibration.localizer import VibrationLocalizer

    loc = VibrationLocalizer(FPS, F0, HW, theta1=10.0)
    return loc.sos, loc.n0, loc.nf, loc.theta1, loc.theta2


if __name__ == "__main__":
    main()
