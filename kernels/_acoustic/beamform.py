"""Conventional frequency-domain beamforming (steered response power) in Taichi.

Same signature and conventions as the twin in :mod:`.reference` (Acoular's ``BeamformerBase``
with ``PowerSpectra``; every formula is in :mod:`.contract`). The block spectra come from NumPy's
``rfft``; the kernel does the sum over bins x blocks x microphones for every grid point.

Formulation. Each frame's cross-spectral matrix of one block is rank one (``X X^H``), so
``h^H C h = |h^H X|**2`` and the map costs ``M`` complex multiply-adds per grid point, bin and block
instead of ``M**2``; the diagonal removal subtracts ``sum_m |h_m|**2 |X_m|**2``. Bins are equally
spaced, so the steering phasor of bin ``f + 1`` is that of bin ``f`` times the fixed
``exp(j dk r_gm)``: the kernel keeps one phasor per (grid point, microphone) and rotates it bin by
bin (one complex multiply, no ``sin``/``cos`` in the kernel). The start phasors and the rotations are
computed in float64 on the host; the float32 recurrence drifts by less than ``n_bins * 1.2e-7``
relative (at most ~6e-5 for 513 bins; ~5e-6 measured), far inside the 1e-3 agreement with Acoular.
A thread handles up to :data:`ROWS` frames (they share every phasor load and rotation) and, on the
CPU, ``lanes`` neighbouring grid points as one vector; ``bench/acoustic.py`` measures the same kernel
with one frame per thread (``rows=1``) beside it.
"""

import functools

import numpy as np
import taichi as ti

from .._backend import current_arch, ensure_init
from .contract import BeamformerBase, power_to_db

__all__ = ["Beamformer", "beamform"]

#: grid points per CPU thread iteration (one ti.Vector); GPUs take one point per thread
CPU_LANES = 2
#: most frames per thread iteration (they share the phasor loads and rotations); fewer frames in a
#: call take the next power of two
ROWS = 16
#: inner-loop iterations per thread and launch on GPU backends (lavapipe ends a loop after 65535)
VULKAN_LOOP_LIMIT = 32768


@functools.lru_cache(maxsize=None)
def _srp_kernel(lanes, rows, r_diag, uniform_diag, single_block):
    """Kernel for ``rows`` frames and ``lanes`` grid points per item.

    Every item (frame group, grid group) keeps its ``M x lanes`` phasors in scratch and rotates them
    once per bin (after the frame's last block) for all its ``rows`` frames: the phasor loads and the
    rotation are shared by ``rows`` frames, the spectrum loads by ``lanes`` grid points.
    """
    vrow = ti.types.vector(rows, ti.f32)
    vlane = ti.types.vector(lanes, ti.f32)
    mout = ti.types.matrix(rows, lanes, ti.f32)
    x_t = ti.types.ndarray(dtype=vrow, ndim=4)
    g_t = ti.types.ndarray(dtype=vlane, ndim=2)
    s_t = ti.types.ndarray(dtype=vlane, ndim=3)

    @ti.kernel
    def srp(xr: x_t, xi: x_t, diag: ti.types.ndarray(dtype=vrow, ndim=3), z0r: g_t, z0i: g_t,
            dzr: g_t, dzi: g_t, amp2: g_t, zsr: s_t, zsi: s_t, out: ti.types.ndarray(dtype=mout, ndim=2),
            gain: ti.f32, f0: ti.i32, f1: ti.i32):
        n_b, n_m = xr.shape[1], xr.shape[3]
        for tg, g in ti.ndrange(xr.shape[0], z0r.shape[0]):
            total = ti.Matrix.zero(ti.f32, rows, lanes)
            if f0 == 0:
                for m in range(n_m):
                    zsr[tg, g, m] = z0r[g, m]
                    zsi[tg, g, m] = z0i[g, m]
            else:  # continuing a launch that stopped at bin f0
                total = out[tg, g]
            for f in range(f0, f1):
                p = ti.Matrix.zero(ti.f32, rows, lanes)
                for b in range(n_b):
                    ar = ti.Matrix.zero(ti.f32, rows, lanes)
                    ai = ti.Matrix.zero(ti.f32, rows, lanes)
                    d = ti.Matrix.zero(ti.f32, rows, lanes)
                    last = True if ti.static(single_block) else b == n_b - 1
                    for m in range(n_m):
                        x_r = xr[tg, b, f, m]
                        x_i = xi[tg, b, f, m]
                        zr = zsr[tg, g, m]
                        zi = zsi[tg, g, m]
                        ar += x_r.outer_product(zr) - x_i.outer_product(zi)
                        ai += x_i.outer_product(zr) + x_r.outer_product(zi)
                        if ti.static(r_diag and not uniform_diag):
                            d += (x_r * x_r + x_i * x_i).outer_product(amp2[g, m])
                        if last:  # rotate the phasor to the next bin: z *= exp(j dk r)
                            wr = dzr[g, m]
                            wi = dzi[g, m]
                            zsr[tg, g, m] = zr * wr - zi * wi
                            zsi[tg, g, m] = zr * wi + zi * wr
                    p += ar * ar + ai * ai
                    if ti.static(r_diag and uniform_diag):
                        dv = diag[tg, b, f]
                        for r in ti.static(range(rows)):
                            for ln in ti.static(range(lanes)):
                                p[r, ln] -= dv[r]
                    if ti.static(r_diag and not uniform_diag):
                        p -= d
                p *= gain
                if ti.static(r_diag):
                    p = ti.max(p, 0.0)
                total += p
            out[tg, g] = total

    return srp


class Beamformer(BeamformerBase):
    """Conventional frequency-domain beamformer on Taichi: signals to one power map per frame.

    Parameters are those of :class:`vibrotrack.kernels.reference.Beamformer` (same defaults and
    conventions), plus:

    chunk : int
        Frames per kernel launch (bounds the scratch memory: ``chunk * G * M * 8`` bytes).
    lanes : int, optional
        Grid points per thread as one vector (default :data:`CPU_LANES` on the CPU, 1 on GPUs).
    rows : int, optional
        Most frames per thread (default :data:`ROWS`); a launch with fewer frames takes the next
        power of two.

    Examples
    --------
    >>> bf = Beamformer(mic_pos, grid_pos, 12288.0, frame_size=1024, band=(500, 4000))  # doctest: +SKIP
    >>> maps = bf.process(signals)   # (T, h, w) float32                              # doctest: +SKIP
    """

    def __init__(self, mic_pos, grid_pos, sample_rate, frame_size, *, chunk=16, lanes=None, rows=None, **options):
        super().__init__(mic_pos, grid_pos, sample_rate, frame_size, **options)
        if isinstance(chunk, bool) or not isinstance(chunk, (int, np.integer)) or chunk < 1:
            raise ValueError(f"chunk must be a positive number of frames; got {chunk!r}")
        self.chunk = int(chunk)
        if lanes is not None and (isinstance(lanes, bool) or not isinstance(lanes, (int, np.integer))
                                  or not 1 <= lanes <= 32):
            raise ValueError(f"lanes must be an integer in 1..32; got {lanes!r}")
        self._lanes_opt = lanes
        if rows is not None and (isinstance(rows, bool) or not isinstance(rows, (int, np.integer))
                                 or not 1 <= rows <= 64):
            raise ValueError(f"rows must be an integer in 1..64; got {rows!r}")
        self.rows = int(rows or ROWS)
        self._tables = None
        self._scratch = {}

    def _prepare(self):
        ensure_init()
        if self._tables is not None:
            return self._tables
        lanes = self._lanes_opt or (CPU_LANES if current_arch() == "cpu" else 1)
        g, m = self.rm.shape
        gp = -(-g // lanes) * lanes
        pad = np.r_[np.arange(g), np.full(gp - g, g - 1)]  # pad with copies of the last point
        rm = self.rm[pad]
        amp = self.amp[pad]
        k = self.wavenumbers()
        dk = k[1] - k[0] if k.size > 1 else 0.0
        z0 = amp * np.exp(1j * k[0] * rm)
        dz = np.exp(1j * dk * rm)

        def lanes_of(a):  # (Gp, M) -> (Gp/lanes, M, lanes) float32
            return np.ascontiguousarray(a.reshape(gp // lanes, lanes, m).transpose(0, 2, 1), dtype=np.float32)

        vec = ti.types.vector(lanes, ti.f32)
        tables = {}
        for name, a in (("z0r", z0.real), ("z0i", z0.imag), ("dzr", dz.real), ("dzi", dz.imag),
                        ("amp2", amp ** 2)):
            arr = ti.ndarray(dtype=vec, shape=(gp // lanes, m))
            arr.from_numpy(lanes_of(a))
            tables[name] = arr
        # classic steering: |h| is the same everywhere, the diagonal term is one number per bin
        uniform = self.steer == "classic"
        self._tables = dict(tables=tables, lanes=lanes, n_groups=gp // lanes, g=g, uniform=uniform,
                            amp2=float(self.amp[0, 0] ** 2))
        return self._tables

    def _scratch_for(self, n_groups, rows, tab):
        key = (n_groups, rows)
        if key not in self._scratch:
            lane_vec = ti.types.vector(tab["lanes"], ti.f32)
            shape = (n_groups, tab["n_groups"], self.num_mics)
            self._scratch[key] = (
                ti.ndarray(dtype=lane_vec, shape=shape), ti.ndarray(dtype=lane_vec, shape=shape),
                ti.ndarray(dtype=ti.types.matrix(rows, tab["lanes"], ti.f32), shape=(n_groups, tab["n_groups"])))
        return self._scratch[key]

    def _power_chunk(self, sig, tab):
        t = sig.shape[0] // self.frame_size
        frames = sig.reshape(t, self.frame_size, self.num_mics)
        starts = np.arange(self.n_blocks) * self.hop
        idx = starts[:, None] + np.arange(self.block_size)[None, :]
        blocks = frames[:, idx, :] * self.window.astype(np.float32)[None, None, :, None]
        i0, i1 = self.bins
        spec = np.fft.rfft(blocks, axis=2)[:, :, i0:i1, :]  # (T, B, F, M) complex64
        rows = min(self.rows, 1 << (t - 1).bit_length())
        n_groups = -(-t // rows)
        tp = n_groups * rows
        if tp != t:  # zero frames pad the last group; their maps are dropped
            spec = np.concatenate([spec, np.zeros((tp - t, *spec.shape[1:]), spec.dtype)], 0)
        # (T, B, F, M) -> (T / rows, B, F, M, rows): the frames of a group are one vector
        spec = spec.reshape(n_groups, rows, *spec.shape[1:]).transpose(0, 2, 3, 4, 1)
        xr = np.ascontiguousarray(spec.real, dtype=np.float32)
        xi = np.ascontiguousarray(spec.imag, dtype=np.float32)
        if tab["uniform"] and self.r_diag:
            diag = np.ascontiguousarray((xr * xr + xi * xi).sum(3) * tab["amp2"], dtype=np.float32)
        else:
            diag = np.zeros((1, 1, 1, rows), np.float32)
        zsr, zsi, out = self._scratch_for(n_groups, rows, tab)
        tb = tab["tables"]
        kernel = _srp_kernel(tab["lanes"], rows, self.r_diag, tab["uniform"], self.n_blocks == 1)
        n_f = xr.shape[2]
        # Mesa's software Vulkan (lavapipe) stops any one shader loop after 65535 iterations: there,
        # split the bins over launches (phasors and sums carry over in the scratch and out arrays)
        per = n_f if current_arch() == "cpu" else max(1, VULKAN_LOOP_LIMIT // (self.num_mics * self.n_blocks))
        for f0 in range(0, n_f, per):
            kernel(xr, xi, diag, tb["z0r"], tb["z0i"], tb["dzr"], tb["dzi"], tb["amp2"], zsr, zsi, out,
                   float(self.scale * self.norm), f0, min(f0 + per, n_f))
        res = out.to_numpy()  # (T / rows, G / lanes, rows, lanes)
        res = res.transpose(0, 2, 1, 3).reshape(tp, -1)
        return res[:t, : tab["g"]]

    def process(self, signals):
        """Power maps of every whole frame in ``signals``.

        Parameters
        ----------
        signals : ndarray, shape (N, M)
            ``N`` samples of ``M`` microphones (any float or integer dtype); samples past the last
            whole frame are ignored.

        Returns
        -------
        ndarray, shape (T, *grid_shape), float32
            ``T = N // frame_size`` maps of squared sound pressure (or dB with ``db=True``).
        """
        sig = self.check_signals(signals)
        tab = self._prepare()
        sig = np.ascontiguousarray(sig, dtype=np.float32)
        n_t = sig.shape[0] // self.frame_size
        step = self.chunk * self.frame_size
        parts = [self._power_chunk(sig[s: s + step], tab) for s in range(0, n_t * self.frame_size, step)]
        maps = np.concatenate(parts, 0).astype(np.float32).reshape((n_t, *self.grid_shape))
        return power_to_db(maps) if self.db else maps

    __call__ = process


def beamform(signals, mic_pos, grid_pos, sample_rate, frame_size, **options):
    """One power map per frame on Taichi: ``Beamformer(mic_pos, grid_pos, sample_rate, frame_size,
    **options)(signals)``.

    Returns
    -------
    ndarray, shape (T, *grid_shape), float32
    """
    return Beamformer(mic_pos, grid_pos, sample_rate, frame_size, **options).process(signals)
