"""Moving-window suite: ``kernels.move_max`` / ``move_min`` / ``move_mean`` against ``scipy.ndimage``.

Trailing windows along time of every pixel, streaming state carried between calls, with the window
lengths of the vibration feature at the vibration paper's fan parameters (fs 2000 Hz: cycle window n0 = 18
frames for the extrema, averaging window nf = 72 frames for the mean). Extrema run on uint8 frames
(the raw brightness), the mean on float32 frames (it averages float ranges in the feature).

References, timed in the same process on the same frames:

* ``scipy``: the twins in ``vibrotrack.kernels.reference`` (``scipy.ndimage`` ``maximum_filter1d`` /
  ``minimum_filter1d`` / ``uniform_filter1d`` along time, with the history prepended). For the
  extrema this is already the plainest whole-array formulation (uint8 in, uint8 out);
* ``scipy-f32`` (``move_mean``): ``uniform_filter1d`` called directly on the float32 frames with
  the history prepended, without the twin's float64 cast: the fastest plain SciPy mean.

Run with ``vibrotrack bench window`` (``--quick``, ``--arch``, ``--sizes``).
"""

from __future__ import annotations

import numpy as np
import scipy.ndimage as ndi

from vibrotrack.bench.records import kernel_wanted, record, references_wanted, size_label, square_sizes, time_call

SUITE = "window"
DEFAULT_SIZES = [64, 128, 256, 512]  # 1024^2 with --sizes: the reference takes ~1 s per call there
QUICK_SIZES = [16, 48]
N_EXTREMA, N_MEAN = 18, 72
SAMPLES_PER_CALL = 1 << 22

#: kernel name -> (window length, input dtype)
KERNELS = {"move_max": (N_EXTREMA, np.uint8), "move_min": (N_EXTREMA, np.uint8), "move_mean": (N_MEAN, np.float32)}


def roofline_work(record):
    """Bytes and operations per pixel-frame of a ``move_max``/``move_min``/``move_mean`` record
    (see :mod:`vibrotrack.bench.roofline`).

    Bytes: the input pixel read (its type's size) and the kernel's float32 output written (4); for
    integer input the extrema are cast back to the input type (4 read, the type's size written). The
    state, a block of ``n`` float32 and a running prefix per pixel, is copied by the wrapper (the
    caller's state stays valid) and read and written by the kernel: ``4 * 4 (n + 1)`` bytes a call,
    over the ``frames_per_call`` frames. Operations: the cast to float32 (1); the running aggregate
    and its combination with the previous block's suffix (2) and the suffixes rebuilt once a block
    (``(n - 1) / n`` a frame); the mean's division (1); the cast back of integer extrema (1).
    """
    if not record.get("pixels") or record["kernel"] not in KERNELS:
        return None
    p = record["params"]
    n, itemsize = p["n"], np.dtype(p["dtype"]).itemsize
    cast_back = record["kernel"] != "move_mean" and itemsize < 4
    nbytes = itemsize + 4 + (4 + itemsize if cast_back else 0) + 4 * 4 * (n + 1) / p["frames_per_call"]
    ops = 1 + 2 + (n - 1) / n + (1 if record["kernel"] == "move_mean" else 0) + (1 if cast_back else 0)
    return {"unit": "pixel-frame", "units_per_item": record["pixels"], "bytes": nbytes, "ops": ops}


def _frames_per_call(pixels, quick):
    if quick:
        return 8
    return int(min(256, max(8, SAMPLES_PER_CALL // pixels)))


def run_suite(quick=False, sizes=None, repeats=5, kernels_wanted=None):
    """Time the moving-window kernels and their references.

    Parameters
    ----------
    quick : bool
        Tiny sizes and no minimum timed duration (a smoke test; figures not meaningful).
    sizes : list, optional
        ``N`` (N x N frames) or ``"WxH"`` items; default 64^2 .. 1024^2.
    repeats : int
        Timed runs per measurement (>= 5).
    kernels_wanted : iterable of str, optional
        Subset of ``move_max``, ``move_min``, ``move_mean``.

    Returns
    -------
    list of dict
        Records of :func:`vibrotrack.bench.records.record`.
    """
    from vibrotrack import kernels
    from vibrotrack.kernels import reference

    names = [k for k in (KERNELS if kernels_wanted is None else kernels_wanted) if kernel_wanted(k)]
    rng = np.random.default_rng(11)
    min_time = 0.0 if quick else 0.3
    results = []
    for H, W in square_sizes(sizes, QUICK_SIZES if quick else DEFAULT_SIZES):
        pixels = H * W
        T = _frames_per_call(pixels, quick)
        label = size_label((H, W))
        for name in names:
            n, dtype = KERNELS[name]
            if dtype == np.uint8:
                frames = rng.integers(0, 256, size=(T, H, W), dtype=np.uint8)
                head = rng.integers(0, 256, size=(n, H, W), dtype=np.uint8)
            else:
                frames = rng.random((T, H, W), dtype=np.float32) * 255
                head = rng.random((n, H, W), dtype=np.float32) * 255
            params = {"n": n, "dtype": np.dtype(dtype).name, "frames_per_call": T}
            ours = getattr(kernels, name)
            _, state = ours(head, n)  # a stream in progress: the window's history is real frames
            timing = time_call(lambda: ours(frames, n, state), repeats=repeats, warmup=2, min_time=min_time)
            results.append(record(SUITE, name, "taichi", label, timing, T, "frames/s", params,
                                  pixels=pixels, source=ours))
            if not references_wanted():
                continue
            ref = getattr(reference, name)
            _, ref_state = ref(head, n)
            timing = time_call(lambda: ref(frames, n, ref_state), repeats=repeats, warmup=1,
                               min_time=min_time, sync=False)
            results.append(record(SUITE, name, "scipy", label, timing, T, "frames/s", params,
                                  pixels=pixels, source=ref))
            if name == "move_mean":
                history = head[len(head) - (n - 1):]

                def plain_mean():  # origin shifts ndimage's centred window to end on each frame
                    x = np.concatenate([history, frames])
                    return ndi.uniform_filter1d(x, n, axis=0, origin=(n - 1) // 2)[n - 1:]

                timing = time_call(plain_mean, repeats=repeats, warmup=1, min_time=min_time, sync=False)
                results.append(record(SUITE, name, "scipy-f32", label, timing, T, "frames/s", params,
                                      pixels=pixels, source="scipy.ndimage.uniform_filter1d"))
    return results
