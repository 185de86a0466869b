"""IIR suite: ``kernels.sosfilt_frames`` against ``scipy.signal.sosfilt``.

Per-pixel band-pass of a stack of uint8 frames (Butterworth, fs 2000 Hz, 110 +- 10 Hz, 2 sections,
the parameters of the vibration paper's fan experiment), streaming state carried in ``zi``. References, timed
in the same process on the same frames:

* ``scipy``: the twin ``vibrotrack.kernels.reference.sosfilt_frames`` (``scipy.signal.sosfilt``
  along time in float64, what the tests compare the kernel with);
* ``scipy-f32``: ``scipy.signal.sosfilt`` called directly in float32 along axis 0 (cast included),
  the fastest plain SciPy way to do the same work.

Run with ``vibrotrack bench iir`` (``--quick``, ``--arch``, ``--sizes``).
"""

from __future__ import annotations

import numpy as np
import scipy.signal as signal

from vibrotrack.bench.records import record, references_wanted, size_label, square_sizes, time_call

SUITE = "iir"
DEFAULT_SIZES = [64, 128, 256, 512, 1024]
QUICK_SIZES = [16, 48]
FS, F0, HALF_WIDTH = 2000.0, 110.0, 10.0
#: pixel-samples per call: frames per call shrink as frames grow (capped), so every call does
#: comparable work and big frames still fit in memory beside the float64 reference
SAMPLES_PER_CALL = 1 << 22


def _sos(sections=2):
    # a band-pass of butter order N has N second-order sections
    return signal.butter(sections, [F0 - HALF_WIDTH, F0 + HALF_WIDTH], btype="bandpass", fs=FS, output="sos")


def _frames_per_call(pixels, quick):
    if quick:
        return 8
    return int(min(256, max(8, SAMPLES_PER_CALL // pixels)))


def roofline_work(record):
    """Bytes and operations per pixel-frame of a ``sosfilt_frames`` record (see :mod:`vibrotrack.bench.roofline`).

    Bytes: the input pixel read (its type's size) and the float32 output written (4); the state, two
    float32 delays per section, is moved three times a call (NumPy's transpose into the kernel's
    pixel-group layout, the kernel's own read and write, the transpose back: each a read and a
    write), over the ``frames_per_call`` frames. Operations: the cast to float32 (1) and 9 per section
    (transposed direct form II: ``b0 x + z0`` 2, ``b1 x - a1 y + z1`` 4, ``b2 x - a2 y`` 3; a
    multiply-add counts 2).
    """
    if not record.get("pixels"):
        return None
    p = record["params"]
    itemsize = np.dtype(p.get("dtype", "uint8")).itemsize
    state = 2 * p["sections"] * 4
    return {"unit": "pixel-frame", "units_per_item": record["pixels"],
            "bytes": itemsize + 4 + 3 * 2 * state / p["frames_per_call"], "ops": 1 + 9 * p["sections"]}


def run_suite(quick=False, sizes=None, repeats=5):
    """Time the IIR kernel and its references.

    Parameters
    ----------
    quick : bool
        Tiny sizes and no minimum timed duration (a smoke test; figures not meaningful).
    sizes : list, optional
        ``N`` (N x N frames) or ``"WxH"`` items; default 64^2 .. 1024^2.
    repeats : int
        Timed runs per measurement (>= 5).

    Returns
    -------
    list of dict
        Records of :func:`vibrotrack.bench.records.record`.
    """
    from vibrotrack import kernels
    from vibrotrack.kernels import reference

    sos = _sos()
    rng = np.random.default_rng(7)
    min_time = 0.0 if quick else 0.3
    results = []
    for H, W in square_sizes(sizes, QUICK_SIZES if quick else DEFAULT_SIZES):
        pixels = H * W
        T = _frames_per_call(pixels, quick)
        frames = rng.integers(0, 256, size=(T, H, W), dtype=np.uint8)
        params = {"sections": int(sos.shape[0]), "dtype": "uint8", "frames_per_call": T,
                  "fs": FS, "f0": F0, "half_width": HALF_WIDTH}
        label = size_label((H, W))
        ours = kernels.sosfilt_frames
        zi = kernels.sosfilt_frames_zi(sos, frames[0])
        timing = time_call(lambda: ours(sos, frames, zi), repeats=repeats, warmup=2, min_time=min_time)
        results.append(record(SUITE, "sosfilt_frames", "taichi", label, timing, T, "frames/s", params,
                              pixels=pixels, source=ours))
        if not references_wanted():
            continue
        zi_ref = reference.sosfilt_frames_zi(sos, frames[0])
        timing = time_call(lambda: reference.sosfilt_frames(sos, frames, zi_ref), repeats=repeats,
                           warmup=1, min_time=min_time, sync=False)
        results.append(record(SUITE, "sosfilt_frames", "scipy", label, timing, T, "frames/s", params,
                              pixels=pixels, source=reference.sosfilt_frames))
        z32 = np.ascontiguousarray(np.moveaxis(zi_ref, -1, 1))  # (n_sections, 2, H, W) as scipy wants

        def scipy_f32():
            return signal.sosfilt(sos.astype(np.float32), frames.astype(np.float32), axis=0, zi=z32)

        timing = time_call(scipy_f32, repeats=repeats, warmup=1, min_time=min_time, sync=False)
        results.append(record(SUITE, "sosfilt_frames", "scipy-f32", label, timing, T, "frames/s", params,
                              pixels=pixels, source="scipy.signal.sosfilt"))
    return results
