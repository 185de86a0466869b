"""Acoustic suite: ``kernels.Beamformer`` (maps per second) beside Acoular on the same configuration.

The IIT acoustic camera's scale: 128 microphones (the bundled IIT-like planar array), a 36 x 48
grid at 2 m registered with a 60-degree camera, one map per 1024-sample frame at 12288 Hz
(12 maps/s is real time), classic steering, CSM diagonal removed, rectangular window, one block per
frame. Two bands: all 513 rfft bins, and 64 bins (1500 .. 2256 Hz). Measured in the same process:

* ``taichi``: :class:`vibrotrack.kernels.Beamformer` (rfft in NumPy + the Taichi kernel), 32 frames
  per call (``process`` of 32 frames of signals);
* ``taichi-rows1``: the same kernel with one frame per thread (``rows=1``): what sharing the phasor
  rotation across frames buys (the formulation choice, see README "Beamformer");
* ``acoular``: ``acoular.BeamformerBase`` on ``PowerSpectra`` of one frame (block 1024), the
  result summed over the band's bins, with numba's parallel threads enabled; per map (64-bin band
  only: a full-band map takes it tens of seconds here);
* ``acoular-fastfuncs``: Acoular's compiled core alone (``fastFuncs.calcCSM`` and
  ``fastFuncs.beamformerFreq`` per bin, what BeamformerBase calls), without its object layer: the
  fastest way to get Acoular's maps, and the one the 20x goal is measured against;
* ``numpy``: the reference twin (64-bin band only, 2 frames per call).

Run with ``vibrotrack bench acoustic`` (``--quick``, ``--arch``, ``--sizes``). ``--sizes`` items are grids ``WxH``.
"""

from __future__ import annotations

import os

import numpy as np

from vibrotrack.bench.records import record, references_wanted, size_label, square_sizes, time_call

SUITE = "acoustic"
DEFAULT_SIZES = [(36, 48)]
QUICK_SIZES = [(6, 8)]
FS = 12288.0
FRAME = 1024
DEPTH = 2.0
BAND_64 = (125, 189)  # 64 bins: 1500 .. 2256 Hz


def _geometry(quick):
    from vibrotrack.pipeline.acoustic.imaging import iit_like_geometry

    mics = iit_like_geometry()
    return mics[::8] if quick else mics


def _grid(shape):
    from vibrotrack.pipeline.acoustic.imaging import PinholeCamera, focus_grid

    cam = PinholeCamera(640, 480, hfov=60.0)
    return focus_grid(cam, shape, DEPTH)


def _acoular():
    """Acoular with numba's parallel threads (it turns them off when NumPy is loaded before it)."""
    os.environ["OPENBLAS_NUM_THREADS"] = os.environ.get("OPENBLAS_NUM_THREADS", "1")
    try:
        import acoular as ac
    except ImportError:
        return None, 0
    import numba

    numba.set_num_threads(numba.config.NUMBA_NUM_THREADS)
    ac.config.global_caching = "none"
    return ac, numba.get_num_threads()


def _acoular_maps(ac, frames, mics, grid, bins):
    """One Acoular map per frame: CSM of the frame (one 1024 block), BeamformerBase, bins summed."""
    g = ac.ImportGrid()
    g.pos = grid.reshape(-1, 3).T
    mg = ac.MicGeom(pos_total=mics.T)
    out = []
    for fr in frames:
        ts = ac.TimeSamples(data=np.asarray(fr, float), sample_freq=FS)
        ps = ac.PowerSpectra(source=ts, block_size=FRAME, window="Rectangular", cached=False)
        st = ac.SteeringVector(grid=g, mics=mg, steer_type="classic")
        bb = ac.BeamformerBase(freq_data=ps, steer=st, r_diag=True, cached=False)
        out.append(np.asarray(bb.result[bins[0]:bins[1]]).sum(0))
    return np.array(out)


def _acoular_fastfuncs_maps(ac, frames, mics, grid, bins):
    """Acoular's compiled core without its object layer: ``fastFuncs.calcCSM`` for the CSM (with
    PowerSpectra's scaling), ``fastFuncs.beamformerFreq`` per bin (what BeamformerBase calls)."""
    from acoular.fastFuncs import beamformerFreq, calcCSM

    rm = np.sqrt(((grid.reshape(-1, 1, 3) - mics[None]) ** 2).sum(-1))
    r0 = np.sqrt((grid.reshape(-1, 3) ** 2).sum(-1))
    freqs = np.fft.rfftfreq(FRAME, 1.0 / FS)
    m = len(mics)
    out = []
    for fr in frames:
        ft = np.fft.rfft(np.asarray(fr, float), axis=0)
        csm = np.zeros((ft.shape[0], m, m), np.complex128)
        calcCSM(csm, ft)
        csm = (csm + csm.conj().transpose(0, 2, 1) * (1 - np.eye(m))) * (2.0 / FRAME / FRAME)
        acc = np.zeros(len(r0))
        for i in range(*bins):
            b = beamformerFreq("classic", True, m / (m - 1.0), (r0, rm, 2 * np.pi * freqs[i] / 343.0), csm[i])[0]
            acc += np.maximum(b, 0.0)
        out.append(acc)
    return np.array(out)


def _progress(rec):
    import sys

    print(f"  {rec['kernel']} {rec['size']} {rec['impl']}: {rec['throughput']:.4g} {rec['unit']} "
          f"(median {rec['median_s']:.4g} s over {rec['runs']} runs)", file=sys.stderr, flush=True)


def run_suite(quick=False, sizes=None, repeats=5):
    """Time the beamformer and its references.

    Parameters
    ----------
    quick : bool
        Tiny grid, 16 microphones, few frames (a smoke test; figures not meaningful).
    sizes : list, optional
        Grids ``"WxH"`` (or ``N`` for N x N); default 48x36.
    repeats : int
        Timed runs per measurement (>= 5).

    Returns
    -------
    list of dict
        Records of :func:`vibrotrack.bench.records.record`.
    """
    from vibrotrack import kernels
    from vibrotrack.kernels import reference

    rng = np.random.default_rng(11)
    mics = _geometry(quick)
    m = len(mics)
    n_frames = 4 if quick else 32
    sig = rng.standard_normal((n_frames * FRAME, m)).astype(np.float32)
    min_time = 0.0 if quick else 1.0
    results = []
    ac, nb_threads = _acoular() if references_wanted() else (None, 0)
    for shape in square_sizes(sizes, QUICK_SIZES if quick else DEFAULT_SIZES):
        grid = _grid(shape)
        label = size_label(shape)
        pixels = shape[0] * shape[1]
        for band_name, bins in (("64 bins", BAND_64), ("full", (0, FRAME // 2 + 1))):
            params = {"mics": m, "grid": list(shape), "frame_samples": FRAME, "sample_rate": FS,
                      "band": band_name, "bins": list(bins), "steer": "classic", "r_diag": True,
                      "frames_per_call": n_frames}
            kernel = f"Beamformer[{band_name}]"
            for impl, rows in (("taichi", None), ("taichi-rows1", 1)):
                bf = kernels.Beamformer(mics, grid, FS, FRAME, bins=bins, rows=rows, chunk=n_frames)
                timing = time_call(lambda: bf.process(sig), repeats=repeats, warmup=1, min_time=min_time)
                results.append(record(SUITE, kernel, impl, label, timing, n_frames, "maps/s",
                                      {**params, "rows": bf.rows}, pixels=pixels, source=type(bf)))
                _progress(results[-1])
            if not references_wanted():
                continue
            if ac is not None:
                # Acoular takes tens of seconds per full-band map at this scale: one frame per call,
                # and on the full band only its fastest path, without a warm-up run (numba compiled
                # in the 64-bin pass before)
                n_ac = 1
                full = band_name == "full" and not quick
                frames = sig[: n_ac * FRAME].reshape(n_ac, FRAME, m)
                if not full:
                    timing = time_call(lambda: _acoular_maps(ac, frames, mics, grid, bins), repeats=repeats,
                                       warmup=1, sync=False)
                    results.append(record(SUITE, kernel, "acoular", label, timing, n_ac, "maps/s",
                                          {**params, "frames_per_call": n_ac, "numba_threads": nb_threads,
                                           "acoular": ac.__version__}, pixels=pixels,
                                          source="acoular.BeamformerBase"))
                    _progress(results[-1])
                timing = time_call(lambda: _acoular_fastfuncs_maps(ac, frames, mics, grid, bins), repeats=repeats,
                                   warmup=0 if full else 1, sync=False)
                results.append(record(SUITE, kernel, "acoular-fastfuncs", label, timing, n_ac, "maps/s",
                                      {**params, "frames_per_call": n_ac, "numba_threads": nb_threads,
                                       "acoular": ac.__version__}, pixels=pixels,
                                      source="acoular.fastFuncs.beamformerFreq"))
                _progress(results[-1])
            if bins == BAND_64 or quick:
                rb = reference.Beamformer(mics, grid, FS, FRAME, bins=bins)
                part = sig[: 2 * FRAME]
                timing = time_call(lambda: rb.process(part), repeats=repeats, warmup=1, sync=False)
                results.append(record(SUITE, kernel, "numpy", label, timing, 2, "maps/s",
                                      {**params, "frames_per_call": 2}, pixels=pixels, source=reference.Beamformer))
    return results
