"""Vibration localisation in physical units (docs/method.md §1), streamed through the kernels.

>>> loc = VibrationLocalizer(fps=2000, f0=110, half_width=10)          # doctest: +SKIP
>>> res = loc.run("fan.npy", chunk=256)
>>> res.table["cx"][res.table["valid"]]

:class:`VibrationLocalizer` designs the Butterworth band-pass with :func:`scipy.signal.butter`,
turns the windows from seconds into frames and feeds the source chunk by chunk to
:class:`vibrotrack.kernels.VibrationFeature`. Memory stays constant in the length of the input: the
per-frame table (ten numbers a frame) and the maps asked for are all that is kept.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field

import numpy as np

from vibrotrack.pipeline.errors import InputError
from vibrotrack.pipeline.parameters import number

__all__ = ["VibrationLocalizer", "LocalizationResult", "SourceBroke", "TABLE_COLUMNS", "design_bandpass", "chunk_table"]

#: Columns of the per-frame table, in ``track.csv`` order.
TABLE_COLUMNS = ("frame", "time_s", "valid", "count", "cx", "cy", "x0", "y0", "x1", "y1")


class SourceBroke(InputError):
    """The source failed part-way; ``.frame`` is where, ``.result`` holds the frames before it."""

    def __init__(self, message, frame, result):
        super().__init__(message)
        self.frame = frame
        self.result = result


def design_bandpass(fps, f0, half_width, order=2):
    """Butterworth band-pass ``[f0 - half_width, f0 + half_width]`` as SOS (``order`` sections).

    Raises
    ------
    InputError
        When the band is not inside ``(0, fps/2)``.
    """
    import scipy.signal as signal

    lo, hi = f0 - half_width, f0 + half_width
    nyq = fps / 2.0
    if not (lo > 0 and hi < nyq):
        raise InputError(f"pass band [{lo:g}, {hi:g}] Hz (f0 {f0:g} +- {half_width:g} Hz) must lie inside "
                         f"(0, {nyq:g}) Hz, i.e. above 0 and below the Nyquist frequency fps/2 at {fps:g} fps")
    return signal.butter(order, [lo, hi], btype="bandpass", fs=fps, output="sos")


def _num(x, name, lo=None, lo_open=False, hi=None, hi_open=False):
    try:
        v = number(x)
    except ValueError as exc:
        raise InputError(f"{name} {exc}") from None
    if lo is not None and (v <= lo if lo_open else v < lo):
        raise InputError(f"{name} must be {'>' if lo_open else '>='} {lo:g}; got {v:g}")
    if hi is not None and (v >= hi if hi_open else v > hi):
        raise InputError(f"{name} must be {'<' if hi_open else '<='} {hi:g}; got {v:g}")
    return v


@dataclass
class LocalizationResult:
    """What :meth:`VibrationLocalizer.run` found.

    Attributes
    ----------
    table : dict of ndarray
        Per input frame, keys :data:`TABLE_COLUMNS`: ``frame`` (int64), ``time_s`` (float64),
        ``valid`` (bool), ``count`` (int64), ``cx``, ``cy`` (float64, NaN where no detection),
        ``x0, y0, x1, y1`` (int32, -1 where no detection).
    maps : dict
        ``{frame: {"I", "K", "G", "ratio", "V"}}`` for the frames asked for (``I`` = input frame).
    first_frame : ndarray (H, W)
        The first input frame (for trajectory figures).
    frame_shape : (H, W)
    elapsed_s : float
        Wall time spent in the feature (kernels), excluding reading the source.
    wall_s : float
        Wall time of the whole run.
    stopped_at : int or None
        Frame where the source broke (``None``: it ran to the end).
    error : str or None
    maps_missing : list of int
        Frames asked for in ``maps`` that the input does not have.
    """

    table: dict
    maps: dict = field(default_factory=dict)
    first_frame: np.ndarray | None = None
    frame_shape: tuple = ()
    elapsed_s: float = 0.0
    wall_s: float = 0.0
    stopped_at: int | None = None
    error: str | None = None
    maps_missing: list = field(default_factory=list)

    @property
    def n_frames(self):
        return int(len(self.table["frame"]))

    @property
    def processing_fps(self):
        """Frames per second through the feature (kernels only)."""
        return self.n_frames / self.elapsed_s if self.elapsed_s > 0 else float("nan")

    def detected(self):
        """Boolean (T,): valid frames with at least one vibration pixel."""
        return self.table["valid"] & (self.table["count"] > 0)


def chunk_table(res, times):
    """Per-frame table of one :class:`~vibrotrack.kernels.FeatureResult` chunk.

    Parameters
    ----------
    res : FeatureResult
        Fields ``(T,)``: ``frame``, ``valid``, ``count``, ``cx``, ``cy``, ``x0``, ``y0``, ``x1``, ``y1``.
    times : array_like (T,)
        Frame times in seconds.

    Returns
    -------
    dict of ndarray (T,)
        Keys :data:`TABLE_COLUMNS`; ``cx``/``cy`` NaN and the box -1 where nothing was detected.
    """
    det = res.valid & (res.count > 0)
    cx = np.where(det, res.cx, np.nan)
    cy = np.where(det, res.cy, np.nan)
    box = {k: np.where(det, getattr(res, k), -1).astype(np.int32) for k in ("x0", "y0", "x1", "y1")}
    return {"frame": np.asarray(res.frame, np.int64), "time_s": np.asarray(times, np.float64),
            "valid": np.asarray(res.valid, bool), "count": np.where(res.valid, res.count, 0).astype(np.int64),
            "cx": cx, "cy": cy, **box}


class VibrationLocalizer:
    """Find the pixels that flicker at ``f0`` and follow them, in physical units.

    Parameters
    ----------
    fps : float
        Frame rate of the input (frames per second).
    f0 : float
        Centre of the pass band (Hz): the brightness flicker of the target (an ``n``-blade
        propeller at ``r`` revolutions per second flickers at ``n * r`` Hz).
    half_width : float
        Half-width of the pass band (Hz): the band is ``[f0 - half_width, f0 + half_width]`` and
        must lie inside ``(0, fps/2)``.
    order : int
        Butterworth order (``scipy.signal.butter``; the band-pass has ``2 * order`` poles, in
        ``order`` second-order sections). Default 2.
    t0 : float, optional
        Cycle window (s) for the max - min amplitudes; default ``1/f0``. ``round(t0 * fps)`` must
        be >= 2 frames.
    dtf : float, optional
        Averaging window (s) for ``K`` and ``G``; default ``4/f0``. ``round(dtf * fps)`` >= 1.
    theta1 : float
        Amplitude threshold on ``K`` in gray levels of the input (>= 0). Default 20 (the vibration paper
        used 30 for its fans, 20 for the multicopter).
    theta2 : float
        Threshold on ``G / K`` in [0, 2] (a band-limited square-wave flicker gives up to
        ``4/pi``); default 0.5 as in the vibration paper.
    sos : array_like (n, 6), optional
        Use this filter instead of the Butterworth design (``f0``/``half_width`` still set the
        default windows and are still checked).
    settle : int, optional
        Extra warm-up frames for the filter; default the kernel's ``settling_frames(sos)``.

    Raises
    ------
    InputError
        Parameters out of range, with the reason.
    """

    def __init__(self, fps, f0, half_width, order=2, t0=None, dtf=None, theta1=20.0, theta2=0.5, *,
                 sos=None, settle=None):
        self.fps = _num(fps, "fps", lo=0, lo_open=True)
        self.f0 = _num(f0, "f0", lo=0, lo_open=True)
        self.half_width = _num(half_width, "half_width", lo=0, lo_open=True)
        if isinstance(order, bool) or not isinstance(order, (int, np.integer)) or not 1 <= order <= 12:
            raise InputError(f"order must be an integer in 1..12; got {order!r}")
        self.order = int(order)
        self.t0 = _num(1.0 / self.f0 if t0 is None else t0, "t0", lo=0, lo_open=True)
        self.dtf = _num(4.0 / self.f0 if dtf is None else dtf, "dtf", lo=0, lo_open=True)
        self.theta1 = _num(theta1, "theta1", lo=0)
        self.theta2 = _num(theta2, "theta2", lo=0, hi=2)
        designed = design_bandpass(self.fps, self.f0, self.half_width, self.order)
        self.sos = designed if sos is None else np.asarray(sos, dtype=np.float64)
        self.n0 = int(round(self.t0 * self.fps))
        self.nf = int(round(self.dtf * self.fps))
        if self.n0 < 2:
            raise InputError(f"t0 = {self.t0:g} s is {self.t0 * self.fps:.3g} frames at {self.fps:g} fps; the cycle window "
                             "needs n0 = round(t0 * fps) >= 2 frames")
        if self.nf < 1:
            raise InputError(f"dtf = {self.dtf:g} s is {self.dtf * self.fps:.3g} frames at {self.fps:g} fps; the averaging "
                             "window needs nf = round(dtf * fps) >= 1 frame")
        if settle is not None and (isinstance(settle, bool) or not isinstance(settle, (int, np.integer)) or settle < 0):
            raise InputError(f"settle must be an integer >= 0 frames; got {settle!r}")
        self.settle = settle
        self._feature = None

    # ----------------------------------------------------------------- info
    def parameters(self):
        """The parameters as a JSON-ready dict (seconds and the frames they round to)."""
        return {"fps": self.fps, "f0": self.f0, "half_width": self.half_width, "order": self.order,
                "band_hz": [self.f0 - self.half_width, self.f0 + self.half_width],
                "t0_s": self.t0, "dtf_s": self.dtf, "n0": self.n0, "nf": self.nf,
                "theta1": self.theta1, "theta2": self.theta2, "sos": np.asarray(self.sos).tolist(),
                "warmup_frames": None if self._feature is None else int(self._feature.warmup)}

    @property
    def lag_s(self):
        """Delay of the windows, in seconds: the trailing windows centre ``(n0 - 1 + nf - 1) / 2``
        frames behind the current frame (the filter's own group delay comes on top)."""
        return (self.n0 - 1 + self.nf - 1) / 2.0 / self.fps

    @property
    def filter_delay_s(self):
        """Group delay of the band-pass at ``f0``, in seconds (``scipy.signal.group_delay``).

        A moving source's detections trail it by about ``lag_s`` (the windows) up to
        ``lag_s + filter_delay_s``: ``K`` follows the source after the windows' delay, ``G`` also
        after the filter's, and ``V`` needs both.
        """
        import scipy.signal as signal

        _, gd = signal.group_delay(signal.sos2tf(self.sos), w=[self.f0], fs=self.fps)
        return float(gd[0]) / self.fps

    def warmup_frames(self):
        """Frames reported invalid at the start: ``n0 + nf - 1`` plus the filter's settling."""
        from vibrotrack.kernels import settling_frames

        settle = settling_frames(self.sos) if self.settle is None else self.settle
        return self.n0 + self.nf - 1 + int(settle)

    def feature(self, frame_shape):
        """A fresh :class:`vibrotrack.kernels.VibrationFeature` for frames of ``frame_shape``."""
        from vibrotrack.kernels import VibrationFeature

        self._feature = VibrationFeature(self.sos, tuple(int(s) for s in frame_shape), self.n0, self.nf,
                                         self.theta1, self.theta2, settle=self.settle)
        return self._feature

    def compile_kernels(self, dtype):
        """Load or compile every kernel :meth:`run` launches on frames of ``dtype``, by running the
        feature on a few 4 x 8 frames (the kernels take the frame size at run time)."""
        frames = np.random.default_rng(0).integers(0, 200, size=(4, 4, 8)).astype(dtype)
        self.feature(frames.shape[1:]).process(frames, maps=[0])

    # ----------------------------------------------------------------- run
    def run(self, source, chunk=256, maps=None, progress=None, on_chunk=None):
        """Stream ``source`` through the feature.

        Parameters
        ----------
        source : Source, path or ndarray (T, H, W)
            Anything :func:`vibrotrack.pipeline.io.sources.open_source` opens (opened with this
            localiser's ``fps`` if it has none; a path is closed afterwards).
        chunk : int
            Frames per chunk (memory ~ ``chunk * H * W * 4`` bytes times a few).
        maps : iterable of int, optional
            Frames whose input, ``K``, ``G``, ``G/K`` and ``V`` maps to keep.
        progress : bool, optional
            tqdm bar on stderr; default: on when the source has more than 2000 frames.
        on_chunk : callable, optional
            ``on_chunk(table_chunk, frames)`` after each chunk (``table_chunk`` as
            :attr:`LocalizationResult.table` for those frames; ``frames`` the gray input chunk).
            Writers use it to stream ``track.csv`` and the overlay video.

        Returns
        -------
        LocalizationResult

        Raises
        ------
        SourceBroke
            The source failed part-way: ``.frame`` names where, ``.result`` holds what came before
            (``on_chunk`` has already seen it all).
        InputError
            Unopenable source, frames of another size.
        """
        from vibrotrack.pipeline.io.sources import Source, open_source

        if isinstance(chunk, bool) or not isinstance(chunk, (int, np.integer)) or chunk < 1:
            raise InputError(f"chunk must be an integer >= 1 frames; got {chunk!r}")
        own = not isinstance(source, Source)
        src = open_source(source, fps=self.fps) if own else source
        try:
            return self._run(src, int(chunk), maps, progress, on_chunk)
        finally:
            if own:
                src.close()

    def _run(self, src, chunk, maps, progress, on_chunk):
        want = None if maps is None else sorted({int(m) for m in maps})
        if want is not None and any(m < 0 for m in want):
            raise InputError(f"map frames must be >= 0; got {want}")
        if src.gray is False:
            raise InputError("the localiser needs a gray source (open_source(..., gray=True))")
        feat = self.feature(src.frame_shape)
        parts, maps_out = [], {}
        first_frame = None
        elapsed = 0.0
        t_start = time.perf_counter()
        bar = None
        n_total = src.n_frames
        if progress is None:
            progress = n_total is not None and n_total > 2000
        if progress:
            from tqdm import tqdm

            bar = tqdm(total=n_total, unit="frame", desc="locate", leave=False, dynamic_ncols=True)
        stopped_at = error = None
        seen = 0
        it = src.chunks(chunk)
        try:
            while True:
                try:
                    ch = next(it)
                except StopIteration:
                    break
                except InputError as exc:
                    stopped_at, error = seen, str(exc)
                    break
                frames = ch.frames
                if frames.shape[1:] != tuple(src.frame_shape):
                    stopped_at, error = seen, (f"frame {ch.start} has size {frames.shape[2]}x{frames.shape[1]}; "
                                               f"the first frame {src.frame_shape[1]}x{src.frame_shape[0]}")
                    break
                if first_frame is None:
                    first_frame = np.array(frames[0])
                sel = [] if want is None else [m for m in want if ch.start <= m < ch.start + len(frames)]
                t = time.perf_counter()
                res = feat.process(frames, maps=sel or None)
                elapsed += time.perf_counter() - t
                times = (ch.start + np.arange(len(frames))) / self.fps  # the localiser's fps rules
                tab = chunk_table(res, times)
                for m, mp in res.maps.items():
                    maps_out[int(m)] = {"I": np.array(frames[int(m) - ch.start]), **mp}
                parts.append(tab)
                seen += len(frames)
                if on_chunk is not None:
                    on_chunk(tab, frames)
                if bar is not None:
                    bar.update(len(frames))
        finally:
            if bar is not None:
                bar.close()
        if parts:
            table = {k: np.concatenate([p[k] for p in parts]) for k in TABLE_COLUMNS}
        else:
            table = _empty_table()
        result = LocalizationResult(table, maps_out, first_frame, tuple(src.frame_shape), elapsed,
                                    time.perf_counter() - t_start, stopped_at, error)
        if stopped_at is not None:
            raise SourceBroke(f"{error} (stopped after {seen} frames; frames 0..{seen - 1} were processed)"
                              if seen else error, stopped_at, result)
        if want is not None:
            result.maps_missing = [m for m in want if m >= seen]
        return result


def _empty_table():
    """A per-frame table of no frame."""
    return {"frame": np.zeros(0, np.int64), "time_s": np.zeros(0), "valid": np.zeros(0, bool),
            "count": np.zeros(0, np.int64), "cx": np.zeros(0), "cy": np.zeros(0),
            **{k: np.zeros(0, np.int32) for k in ("x0", "y0", "x1", "y1")}}
