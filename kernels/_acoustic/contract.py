"""The contract of the beamforming kernel and its twin (docs/method.md §3).

Both the Taichi kernel (:mod:`.beamform`) and its NumPy twin (:mod:`.reference`) import this
module; they never import each other. It holds the parameter checks, the geometry (distances,
steering amplitudes, scaling) in :class:`BeamformerBase`, from which both ``Beamformer`` twins
derive, and :func:`power_to_db`. Acoular's ``BeamformerBase`` is the external reference in the
tests. The conventions are Acoular's (``acoular.spectra.PowerSpectra``,
``acoular.fbeamform.BeamformerBase``, ``acoular.fastFuncs.beamformerFreq``):

* every map is one *frame* of ``frame_size`` consecutive samples (one video frame's block); inside a
  frame, blocks of ``block_size`` samples with the given overlap are windowed and transformed with
  ``rfft``;
* cross-spectral matrix ``C_f = (2 / (block_size * sum(window**2) * n_blocks)) * sum_b X_bf X_bf^H``
  (Acoular's one-sided scaling, also on the DC and Nyquist bins);
* steering vector ``h_gm = a_gm exp(-j k r_gm)`` with ``r_gm`` the distance from grid point ``g`` to
  microphone ``m`` and, for the four formulations of Sarradj (2012), ``a_gm`` and the map
  normalisation ``c_g`` (``r0 = |grid point - ref|``)::

      classic        a = 1        c = 1 / M**2
      inverse        a = r_gm     c = 1 / (M r0)**2
      true level     a = 1 / r_gm c = 1 / (r0 sum_m 1/r_gm**2)**2
      true location  a = 1 / r_gm c = 1 / (M sum_m 1/r_gm**2)

* power per bin ``B_gf = c_g h^H C_f h = c_g scale sum_b |sum_m a_gm exp(+j k_f r_gm) X_bfm|**2``;
  with ``r_diag`` the diagonal of ``C_f`` is removed (``B -= c_g scale sum_b sum_m a_gm**2 |X_bfm|**2``),
  the result is multiplied by ``M / (M - 1)`` and negative values are set to 0 *per bin*;
* the map is the sum of ``B_gf`` over the selected bins (Acoular's ``result[i0:i1].sum(0)``), as
  float32; in dB it is Acoular's ``L_p`` (``10 log10(p / 4e-10)``, floored at float32 eps).
"""

from __future__ import annotations

import numbers

import numpy as np

__all__ = ["BeamformerBase", "STEER_TYPES", "WINDOWS", "OVERLAPS", "power_to_db"]

STEER_TYPES = ("classic", "inverse", "true level", "true location")
#: Window names as in Acoular's ``PowerSpectra.window`` (case-insensitive here).
WINDOWS = {
    "rectangular": np.ones,
    "hanning": np.hanning,
    "hamming": np.hamming,
    "bartlett": np.bartlett,
    "blackman": np.blackman,
}
#: Acoular's block overlaps.
OVERLAPS = (0.0, 0.5, 0.75, 0.875)


def power_to_db(p):
    """Squared sound pressure to level in dB re (20 uPa)**2, as Acoular's ``L_p`` (float32)."""
    p = np.asarray(p, dtype=np.float32)
    return (10.0 * np.log10(np.maximum(p / np.float32(4e-10), np.finfo(np.float32).eps))).astype(np.float32)


def _positions(a, name, last=3):
    try:
        arr = np.array(a, dtype=np.float64)
    except (TypeError, ValueError):
        raise TypeError(f"{name} must be an array of numbers with last axis {last} (x, y, z); "
                        f"got {type(a).__name__}") from None
    if arr.ndim < 2 or arr.shape[-1] != last or arr.size == 0:
        raise ValueError(f"{name} must have shape (..., 3) with x, y, z in metres; got shape {arr.shape}")
    if not np.isfinite(arr).all():
        raise ValueError(f"{name} must be finite; it contains NaN or inf")
    return arr


class BeamformerBase:
    """Parameters, geometry and signal checks shared by both ``Beamformer`` twins (no beamforming).

    Parameters
    ----------
    mic_pos : array_like, shape (M, 3)
        Microphone positions in metres (the array's frame; Acoular's ``MicGeom.pos`` transposed).
    grid_pos : array_like, shape (h, w, 3) or (G, 3)
        Focus points in metres, in the same frame; the maps have the grid's leading shape.
    sample_rate : float
        Samples per second.
    frame_size : int
        Samples per map (one video frame's block; e.g. ``sample_rate / fps``). Maps do not overlap.
    block_size : int, optional
        FFT block length inside a frame (default ``frame_size``); ``<= frame_size``.
    overlap : {0, 0.5, 0.75, 0.875}
        Overlap of the blocks inside a frame.
    window : str
        ``rectangular`` (default), ``hanning``, ``hamming``, ``bartlett`` or ``blackman``.
    band : (float, float), optional
        Frequency band ``(fmin, fmax)`` in Hz, inclusive; bins whose centre frequency lies inside are
        summed. Exclusive with ``bins``. Default: all bins ``0 .. block_size // 2``.
    bins : (int, int), optional
        Half-open range of rfft bin indices ``[i0, i1)``.
    steer : str
        Steering-vector formulation, one of :data:`STEER_TYPES` (Acoular's ``steer_type``).
    r_diag : bool
        Remove the cross-spectral matrix's diagonal (Acoular's default, ``True``).
    c : float
        Speed of sound in m/s (Acoular's default 343).
    ref : array_like, shape (3,)
        Reference position for ``r0`` (Acoular's ``SteeringVector.ref``; default the origin).
    db : bool
        Return levels in dB (Acoular's ``L_p``) instead of squared pressure.
    """

    def __init__(self, mic_pos, grid_pos, sample_rate, frame_size, *, block_size=None, overlap=0.0,
                 window="rectangular", band=None, bins=None, steer="classic", r_diag=True, c=343.0,
                 ref=(0.0, 0.0, 0.0), db=False):
        mics = _positions(mic_pos, "mic_pos")
        if mics.ndim != 2:
            raise ValueError(f"mic_pos must have shape (M, 3); got shape {mics.shape}")
        if mics.shape[0] < 2:
            raise ValueError(f"mic_pos must hold at least 2 microphones; got {mics.shape[0]}")
        grid = _positions(grid_pos, "grid_pos")
        self.grid_shape = grid.shape[:-1]
        grid = grid.reshape(-1, 3)
        if not isinstance(sample_rate, numbers.Real) or isinstance(sample_rate, bool) or not sample_rate > 0 \
                or not np.isfinite(sample_rate):
            raise ValueError(f"sample_rate must be a positive number of samples per second; got {sample_rate!r}")
        self.sample_rate = float(sample_rate)
        self.frame_size = _count(frame_size, "frame_size")
        self.block_size = self.frame_size if block_size is None else _count(block_size, "block_size")
        if self.block_size > self.frame_size:
            raise ValueError(f"block_size ({self.block_size}) must be <= frame_size ({self.frame_size})")
        if self.block_size < 2:
            raise ValueError(f"block_size must be >= 2 samples; got {self.block_size}")
        if overlap not in OVERLAPS:
            raise ValueError(f"overlap must be one of {OVERLAPS} (Acoular's choices); got {overlap!r}")
        self.overlap = float(overlap)
        wname = str(window).strip().lower()
        if wname not in WINDOWS:
            raise ValueError(f"window must be one of {', '.join(WINDOWS)}; got {window!r}")
        self.window_name = wname
        self.window = WINDOWS[wname](self.block_size).astype(np.float64)
        self.hop = max(int(round(self.block_size * (1.0 - self.overlap))), 1)
        self.n_blocks = 1 + (self.frame_size - self.block_size) // self.hop
        if steer not in STEER_TYPES:
            raise ValueError(f"steer must be one of {', '.join(STEER_TYPES)}; got {steer!r}")
        self.steer = steer
        self.r_diag = bool(r_diag)
        if not isinstance(c, numbers.Real) or not c > 0:
            raise ValueError(f"c (speed of sound) must be a positive number in m/s; got {c!r}")
        self.c = float(c)
        self.db = bool(db)
        n_freq = self.block_size // 2 + 1
        self.freqs = np.fft.rfftfreq(self.block_size, 1.0 / self.sample_rate)
        if band is not None and bins is not None:
            raise ValueError("give band (Hz) or bins (indices), not both")
        if band is not None:
            try:
                fmin, fmax = (float(v) for v in band)
            except (TypeError, ValueError):
                raise TypeError(f"band must be (fmin, fmax) in Hz; got {band!r}") from None
            if not fmin <= fmax:
                raise ValueError(f"band must have fmin <= fmax; got {band!r}")
            idx = np.nonzero((self.freqs >= fmin) & (self.freqs <= fmax))[0]
            if idx.size == 0:
                raise ValueError(f"band {fmin:g}..{fmax:g} Hz contains no FFT bin (bins are "
                                 f"{self.freqs[1]:g} Hz apart, up to {self.freqs[-1]:g} Hz)")
            i0, i1 = int(idx[0]), int(idx[-1]) + 1
        elif bins is not None:
            try:
                i0, i1 = (int(v) for v in bins)
            except (TypeError, ValueError):
                raise TypeError(f"bins must be (i0, i1) rfft bin indices; got {bins!r}") from None
            if not 0 <= i0 < i1 <= n_freq:
                raise ValueError(f"bins must satisfy 0 <= i0 < i1 <= {n_freq}; got {bins!r}")
        else:
            i0, i1 = 0, n_freq
        self.bins = (i0, i1)
        self.mic_pos = mics
        self.grid_pos = grid
        self.num_mics = mics.shape[0]
        self.ref = np.array(ref, dtype=np.float64).reshape(3)
        # geometry terms, float64: distances grid -> mics, amplitude a_gm * sqrt(c_g)
        self.rm = np.sqrt(((grid[:, None, :] - mics[None, :, :]) ** 2).sum(-1))  # (G, M)
        if np.any(self.rm <= 0):
            raise ValueError("a grid point coincides with a microphone; focus points must be away from the array")
        self.r0 = np.sqrt(((grid - self.ref) ** 2).sum(-1))  # (G,)
        self.amp = _steer_amplitudes(self.steer, self.rm, self.r0)  # (G, M)
        self.scale = 2.0 / (self.block_size * float(np.dot(self.window, self.window)) * self.n_blocks)
        m = float(self.num_mics)
        self.norm = m / (m - 1.0) if self.r_diag else 1.0

    # ---- signals -> per-frame block spectra
    def n_maps(self, n_samples):
        """Number of maps ``n_samples`` samples give (whole frames only)."""
        return int(n_samples) // self.frame_size

    def check_signals(self, signals):
        """Validate ``(N, M)`` signals; returns float64 C-contiguous array cut to whole frames."""
        if not isinstance(signals, np.ndarray):
            raise TypeError(f"signals must be a NumPy array of shape (N, M); got {type(signals).__name__}")
        if signals.ndim != 2:
            raise ValueError(f"signals must have shape (N samples, M channels); got shape {signals.shape}")
        if signals.shape[1] != self.num_mics:
            raise ValueError(f"signals have {signals.shape[1]} channels but the geometry has "
                             f"{self.num_mics} microphones")
        if not (np.issubdtype(signals.dtype, np.floating) or np.issubdtype(signals.dtype, np.integer)):
            raise TypeError(f"signals must have a numeric dtype; got {signals.dtype}")
        t = self.n_maps(signals.shape[0])
        if t == 0:
            raise ValueError(f"signals hold {signals.shape[0]} samples, fewer than one frame block "
                             f"(frame_size = {self.frame_size} samples)")
        sig = signals[: t * self.frame_size]
        if np.issubdtype(sig.dtype, np.floating) and not np.isfinite(sig).all():
            raise ValueError("signals must be finite; they contain NaN or inf")
        return sig

    def spectra(self, signals):
        """Windowed block spectra of the selected bins, ``(T, n_blocks, F, M)`` complex128."""
        sig = self.check_signals(signals).astype(np.float64, copy=False)
        t = sig.shape[0] // self.frame_size
        frames = sig.reshape(t, self.frame_size, self.num_mics)
        starts = np.arange(self.n_blocks) * self.hop
        idx = starts[:, None] + np.arange(self.block_size)[None, :]  # (B, bs)
        blocks = frames[:, idx, :] * self.window[None, None, :, None]  # (T, B, bs, M)
        spec = np.fft.rfft(blocks, axis=2)
        i0, i1 = self.bins
        return spec[:, :, i0:i1, :]

    def wavenumbers(self):
        i0, i1 = self.bins
        return 2.0 * np.pi * self.freqs[i0:i1] / self.c


def _count(n, name):
    if isinstance(n, bool) or not isinstance(n, numbers.Integral):
        raise TypeError(f"{name} must be an integer number of samples; got {n!r}")
    if n < 1:
        raise ValueError(f"{name} must be >= 1 sample; got {n}")
    return int(n)


def _steer_amplitudes(steer, rm, r0):
    """``a_gm * sqrt(c_g)`` for Acoular's four steering formulations (see module docstring)."""
    m = rm.shape[1]
    if steer == "classic":
        return np.full_like(rm, 1.0 / m)
    if steer == "inverse":
        return rm / (m * r0[:, None])
    inv2 = (1.0 / rm ** 2).sum(1)  # (G,)
    if steer == "true level":
        return (1.0 / rm) / (r0 * inv2)[:, None]
    return (1.0 / rm) / np.sqrt(m * inv2)[:, None]  # true location
