"""Batch suite: recordings per second on Dask against the number of workers, and tiles.

Opt-in (:data:`RUNS_BY_DEFAULT` is False): ``vibrotrack bench batch`` runs it, a run of every suite
does not, because it starts Dask clusters of its own and needs the ``dask`` extra. Measured in one
worker process, on synthetic uint8 recordings (a square patch blinking at 110 Hz, 2000 fps):

* ``locate`` / ``sequential``: ``locate_recording`` for each recording in this process (what a loop
  over ``vibrotrack locate`` costs without process start-up);
* ``locate`` / ``dask-1``, ``dask-2``: :func:`vibrotrack.pipeline.scaleout.batch.run_batch` on a
  LocalCluster of 1 and 2 worker processes. The cluster is started and warmed (Taichi initialised,
  kernels compiled in every worker) before timing; its start-up is the record's
  ``cluster_start_s``. Every timed run writes a fresh output folder (so nothing is skipped);
* ``tiled_feature`` / ``dask-2-tiles``: one recording's vibration feature in 2 row tiles on the
  2-worker cluster, against ``one-process``: the same feature in one process.

``--sizes batch=N`` sets the frame size (N x N; default 64, quick 32).
"""

from __future__ import annotations

import itertools
import os
import shutil
import tempfile
import time
from pathlib import Path

import numpy as np

from vibrotrack.bench.records import record, time_call

SUITE = "batch"
#: run only when named (``vibrotrack bench batch``)
RUNS_BY_DEFAULT = False

#: the vibration suite's frame rate, band and windows (bench/vibration.py: n0 = 18, nf = 72 frames), so
#: that both run one compiled form of the feature
FPS, F0, HW, T0, DTF = 2000.0, 110.0, 10.0, 0.009, 0.036


def make_recordings(folder, n, T, size, seed=0):
    """``n`` recordings ``recNNN.npy`` of ``T`` uint8 frames ``size`` x ``size`` in ``folder``; their paths."""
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


def run_suite(quick=False, sizes=None, repeats=5):
    """Time sequential and Dask batch processing, and tiled features.

    Parameters
    ----------
    quick : bool
        2 recordings of 240 frames at 32 x 32 (a smoke test; figures not meaningful; the windows and
        the filter's settling take the first 197), else 8 of 600 at 64 x 64.
    sizes : list, optional
        Frame sizes ``N`` (N x N).
    repeats : int
        Timed runs per measurement (>= 5).

    Returns
    -------
    list of dict
        Records of :func:`vibrotrack.bench.records.record`.
    """
    from vibrotrack import kernels
    from vibrotrack.pipeline.scaleout import batch, tiling, workers

    arch = kernels.current_arch()
    n_rec, n_frames = (2, 240) if quick else (8, 600)
    opts = {"fps": FPS, "f0": F0, "half_width": HW, "t0": T0, "dtf": DTF, "theta1": 10.0}
    results = []
    for side in [int(s) for s in (sizes or [32 if quick else 64])]:
        label = f"{side}x{side}"
        params = {"recordings": n_rec, "frames": n_frames, **opts}
        work = Path(tempfile.mkdtemp(prefix="vibrotrack-bench-batch-"))
        try:
            paths = make_recordings(work, n_rec, n_frames, side)
            outs = (work / f"out{i}" for i in itertools.count())  # a fresh output folder per run

            def sequential():
                out = next(outs)
                for p in paths:
                    d = out / Path(p).stem
                    d.mkdir(parents=True)
                    batch.locate_recording(p, d, **opts)

            t = time_call(sequential, repeats=repeats, sync=False)
            results.append(record(SUITE, "locate", "sequential", label, t, n_rec, "recordings/s", params,
                                  pixels=side * side, source=batch.locate_recording))
            frames = np.load(paths[0])
            loc_args = _feature_args()
            for n in (1, 2):
                t0 = time.perf_counter()
                with workers.dask_client(workers=n, arch=arch) as client:
                    start_s = time.perf_counter() - t0
                    t = time_call(lambda: batch.run_batch(paths, next(outs), "locate", options=opts, client=client),
                                  repeats=repeats, sync=False)
                    results.append(record(SUITE, "locate", f"dask-{n}", label, t, n_rec, "recordings/s",
                                          {**params, "workers": n, "cluster_start_s": start_s},
                                          pixels=side * side, source=batch.run_batch))
                    if n == 2:
                        tt = time_call(lambda: tiling.tiled_feature(frames, *loc_args, tiles=2, client=client),
                                       repeats=repeats, sync=False)
            tl = time_call(lambda: tiling.tiled_feature(frames, *loc_args, tiles=1), repeats=repeats)
            fparams = {"frames": n_frames, **opts}
            results.append(record(SUITE, "tiled_feature", "dask-2-tiles", label, tt, n_frames, "frames/s",
                                  fparams, pixels=side * side, source=tiling.tiled_feature))
            results.append(record(SUITE, "tiled_feature", "one-process", label, tl, n_frames, "frames/s",
                                  fparams, pixels=side * side, source=tiling.tiled_feature))
        finally:
            shutil.rmtree(work, ignore_errors=True)
    return results


def _feature_args():
    from vibrotrack.pipeline.vibration.localizer import VibrationLocalizer

    loc = VibrationLocalizer(FPS, F0, HW, t0=T0, dtf=DTF, theta1=10.0)
    return loc.sos, loc.n0, loc.nf, loc.theta1, loc.theta2
