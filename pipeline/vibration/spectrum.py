"""Which frequency flickers where: the brightness spectrum of a recording, and the pass band it suggests.

Users often do not know the frequency of what they filmed. :func:`brightness_spectrum` takes each
pixel's brightness over time, removes its mean and linear drift, applies a Hann window and takes
the amplitude of its discrete Fourier transform (``numpy.fft.rfft``, scaled so that a sinusoid of
amplitude ``a`` gray levels peaks at about ``a``). The mean of these spectra over the pixels shows
the frequencies present; the per-pixel amplitude at the strongest peak shows where it lives.
:func:`suggest_band` turns the most prominent peak of the mean spectrum into ``f0`` and
``half_width`` for :class:`~vibrotrack.pipeline.vibration.localizer.VibrationLocalizer`
(``vibrotrack locate --f0 --half-width``).

Memory stays bounded: at most ``max_frames`` frames are read, and pixels are taken on a regular
grid (every ``stride``-th row and column) so that frames x pixels stays near ``max_values``.
"""

from __future__ import annotations

import math
import os
from dataclasses import dataclass, field

import numpy as np

from vibrotrack.pipeline.errors import InputError

__all__ = ["BrightnessSpectrum", "brightness_spectrum", "suggest_band", "plot_spectrum"]


@dataclass
class BrightnessSpectrum:
    """The amplitude spectra of a recording's pixels.

    Attributes
    ----------
    freqs : ndarray (F,)
        Hz, ``0 .. fps/2`` in steps of ``fps / n_frames``.
    mean_amplitude : ndarray (F,)
        Amplitude (gray levels) averaged over the pixels.
    peak_map : ndarray (h, w)
        Per sampled pixel, the amplitude at the suggested ``f0`` (the strongest peak of the mean).
    dominant_map : ndarray (h, w)
        Per sampled pixel, the frequency (Hz) of its own strongest component above the lowest bins;
        NaN where that component is below three times the median amplitude (noise).
    f0, half_width : float
        The suggested pass band ``[f0 - half_width, f0 + half_width]``.
    peaks : list of (float, float)
        The most prominent peaks of the mean spectrum, ``(Hz, amplitude)``, strongest first.
    contrast : float
        Height of the strongest peak over the median of the mean spectrum: near 1 the "peak" is
        noise and the suggestion means little.
    fps : float
    n_frames : int
        Frames analysed.
    stride : int
        Pixel step of the sampled grid (1: every pixel).
    """

    freqs: np.ndarray
    mean_amplitude: np.ndarray
    peak_map: np.ndarray = field(repr=False)
    dominant_map: np.ndarray = field(repr=False)
    f0: float
    half_width: float
    peaks: list
    contrast: float
    fps: float
    n_frames: int
    stride: int

    @property
    def resolution(self):
        """Frequency step (Hz) of the spectrum: ``fps / n_frames``."""
        return self.fps / self.n_frames


def _frames(source, fps, max_frames, max_values):
    from vibrotrack.pipeline.io.sources import open_source

    own = not hasattr(source, "chunks")
    src = open_source(source, fps=fps) if own else source
    try:
        if src.fps is None:
            raise InputError(f"{src.path or 'the frames'}: no frame rate known; give fps (--fps)")
        H, W = src.frame_shape
        n = max_frames if src.n_frames is None else min(max_frames, src.n_frames)
        stride = max(1, math.ceil(math.sqrt(n * H * W / max_values)))
        parts, got = [], 0
        for ch in src.chunks(256):
            take = ch.frames[: n - got, ::stride, ::stride]
            parts.append(np.asarray(take, dtype=np.float32))
            got += take.shape[0]
            if got >= n:
                break
        return np.concatenate(parts), float(src.fps), stride
    finally:
        if own:
            src.close()


def brightness_spectrum(source, fps=None, max_frames=4096, max_values=1 << 24, n_peaks=5):
    """Amplitude spectra of the brightness of every (sampled) pixel of ``source``.

    Parameters
    ----------
    source : path, ndarray (T, H, W) or Source
        Anything :func:`~vibrotrack.pipeline.io.sources.open_source` opens.
    fps : float, optional
        Frame rate, when the source does not know it (or to override it).
    max_frames : int
        Frames analysed from the start (default 4096): more frames, finer frequency resolution.
    max_values : int
        Budget of frames x sampled pixels (float32 each); the pixel grid is thinned to fit.
    n_peaks : int
        Peaks of the mean spectrum to report.

    Returns
    -------
    BrightnessSpectrum

    Raises
    ------
    InputError
        Fewer than 8 frames, no frame rate, or a spectrum without any peak above its lowest bins.
    """
    if isinstance(max_frames, bool) or not isinstance(max_frames, (int, np.integer)) or max_frames < 8:
        raise InputError(f"max_frames must be an integer >= 8; got {max_frames!r}")
    x, fps, stride = _frames(source, fps, int(max_frames), int(max_values))
    T = x.shape[0]
    if T < 8:
        raise InputError(f"a spectrum needs at least 8 frames; the source holds {T}")
    h, w = x.shape[1:]
    x = x.reshape(T, -1)
    t = np.arange(T, dtype=np.float32) - (T - 1) / 2.0
    x -= x.mean(axis=0)  # mean and linear drift would leak into the lowest bins
    x -= np.outer(t, (t @ x) / (t @ t))
    window = np.hanning(T).astype(np.float32)
    amp = np.abs(np.fft.rfft(x * window[:, None], axis=0)) * (2.0 / window.sum())
    freqs = np.fft.rfftfreq(T, d=1.0 / fps)
    mean = amp.mean(axis=1)
    f0, hw, peaks = suggest_band(freqs, mean, fps, n_peaks=n_peaks)
    lowest = _lowest_bins(T)
    k0 = int(np.argmin(np.abs(freqs - f0)))
    best = lowest + np.argmax(amp[lowest:], axis=0)
    dominant = np.where(amp[best, np.arange(amp.shape[1])] > 3 * np.median(amp[lowest:]), freqs[best], np.nan)
    contrast = peaks[0][1] / max(float(np.median(mean[lowest:])), np.finfo(np.float32).tiny)
    return BrightnessSpectrum(freqs, mean, amp[k0].reshape(h, w), dominant.reshape(h, w), f0, hw, peaks,
                              contrast, fps, T, stride)


def _lowest_bins(T):
    """Bins left out of peak search: DC and what the drift removal and the window smear into it."""
    return 2 if T >= 16 else 1


def _nice(x):
    """``x`` rounded to three significant digits."""
    if x <= 0:
        return float(x)
    return float(round(x, 2 - int(math.floor(math.log10(x)))))


def suggest_band(freqs, amplitude, fps, n_peaks=5):
    """A pass band around the most prominent peak of a mean amplitude spectrum.

    ``f0`` is the peak (refined by a parabola through the log amplitudes of its bin and their
    neighbours); ``half_width`` is where the peak falls to half its height above the median
    background, but at least 1.5 frequency bins (the Hann window's main lobe), and the band is kept
    inside ``(0, fps/2)``. Both are rounded to three significant digits.

    Parameters
    ----------
    freqs : ndarray (F,)
        Hz, evenly spaced from 0.
    amplitude : ndarray (F,)
    fps : float

    Returns
    -------
    f0, half_width : float
    peaks : list of (float, float)
        Up to ``n_peaks`` peaks ``(Hz, amplitude)``, most prominent first.
    """
    import scipy.signal as signal

    freqs = np.asarray(freqs, dtype=np.float64)
    a = np.asarray(amplitude, dtype=np.float64)
    df = freqs[1] - freqs[0]
    lowest = _lowest_bins(2 * (len(freqs) - 1))
    search = a[lowest:]
    background = float(np.median(search))
    idx, props = signal.find_peaks(search, prominence=0)
    if idx.size == 0:
        raise InputError("the brightness spectrum has no peak above its lowest frequencies (a static scene, or "
                         "too few frames for the frequency resolution)")
    prom = props["prominences"]
    order = np.argsort(prom)[::-1]
    order = order[prom[order] >= 0.1 * prom[order[0]]]  # peaks that stand out, not the noise floor's ripples
    idx = idx[order] + lowest
    peaks = [(float(freqs[i]), float(a[i])) for i in idx[:n_peaks]]
    k = int(idx[0])
    f0 = freqs[k]
    if 0 < k < len(a) - 1 and min(a[k - 1:k + 2]) > 0:
        l0, l1, l2 = np.log(a[k - 1:k + 2])
        den = l0 - 2 * l1 + l2
        if den < 0:
            f0 += 0.5 * (l0 - l2) / den * df
    half = background + (a[k] - background) / 2.0
    lo = k
    while lo > lowest and a[lo - 1] > half:
        lo -= 1
    hi = k
    while hi < len(a) - 1 and a[hi + 1] > half:
        hi += 1
    hw = max((hi - lo + 1) * df / 2.0, 1.5 * df)
    nyq = fps / 2.0
    hw = min(hw, 0.95 * f0, 0.95 * (nyq - f0)) if 0 < f0 < nyq else hw
    f0, hw = _nice(f0), _nice(hw)
    if not (f0 - hw > 0 and f0 + hw < nyq):  # rounding pushed an edge out of (0, fps/2)
        hw = _nice(0.9 * min(f0, nyq - f0))
    return f0, hw, peaks


def plot_spectrum(result, path, title=None):
    """Write a figure of ``result``: the mean spectrum with the suggested band, and two maps.

    Top: mean amplitude spectrum (gray levels) against frequency, the suggested band shaded and the
    reported peaks marked. Middle: where the suggested ``f0`` lives (per-pixel amplitude). Bottom:
    each pixel's own dominant frequency. Wide or tall frames keep their aspect ratio. The file is
    written beside ``path`` and renamed into place.
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    path = os.fspath(path)
    h, w = result.peak_map.shape
    width = 9.0
    wide = w >= 3 * h
    # maps keep the frame's aspect ratio: their height follows from the width they get
    map_h = min(max((width - (0.8 if wide else 2.0)) * h / w, 0.5), 5.0) + (1.2 if wide else 0.6)
    fig, axes = plt.subplots(3, 1, figsize=(width, 3.4 + 2 * map_h),
                             gridspec_kw={"height_ratios": [3.4, map_h, map_h]}, constrained_layout=True)
    ax = axes[0]
    ax.plot(result.freqs, result.mean_amplitude, color="k", lw=1.2)
    lo, hi = result.f0 - result.half_width, result.f0 + result.half_width
    ax.axvspan(lo, hi, color="tab:orange", alpha=0.25,
               label=f"suggested band: --f0 {result.f0:g} --half-width {result.half_width:g}")
    for f, a in result.peaks:
        ax.plot([f], [a], "v", color="tab:red", ms=6)
    ax.set_xlabel("frequency (Hz)")
    ax.set_ylabel("mean amplitude (gray levels)")
    ax.set_xlim(0, result.fps / 2)
    ax.legend(loc="upper right", fontsize=9)
    ax.set_title(title or f"brightness spectrum: {result.n_frames} frames at {result.fps:g} fps "
                          f"(resolution {result.resolution:.3g} Hz)", fontsize=10)
    extent = (0, w * result.stride, h * result.stride, 0)
    for ax, data, label, cmap in (
        (axes[1], result.peak_map, f"where {result.f0:g} Hz lives: amplitude (gray levels)", "magma"),
        (axes[2], result.dominant_map, "each pixel's dominant frequency (Hz; blank: noise)", "viridis"),
    ):
        im = ax.imshow(data, cmap=cmap, extent=extent, interpolation="nearest", aspect="equal")
        ax.set_title(label, fontsize=10)
        ax.set_xlabel("x (pixels)")
        ax.set_ylabel("y")
        fig.colorbar(im, ax=ax, orientation="horizontal" if wide else "vertical", shrink=0.6 if wide else 0.9,
                     pad=0.02, aspect=40 if wide else 20)
    tmp = os.path.join(os.path.dirname(path) or ".", "." + os.path.basename(path) + ".partial.png")
    try:
        fig.savefig(tmp, dpi=110)
        os.replace(tmp, path)
    finally:
        plt.close(fig)
        if os.path.exists(tmp):
            os.remove(tmp)
    return path
