"""Vibration localisation of one recording into an output folder: what ``vibrotrack locate`` writes.

>>> res = locate_to_folder("fan.npy", "out", f0=110, half_width=10)      # doctest: +SKIP
>>> res.frames, res.summary["frames_detected"], res.paths["track"]

Writes ``OUT/track.csv`` (one row per input frame, :mod:`vibrotrack.pipeline.io.outputs`),
``OUT/summary.json`` and, on request, figures (``figures=True``) and an overlay video
(``video=True``). When the source breaks part-way, ``track.csv`` holds every frame before the break,
``summary.json`` says where it stopped, and :class:`~vibrotrack.pipeline.errors.InputError` is
raised naming the frames kept.

Every parameter is checked and every writer opened before ``out`` is touched; the files are
written into ``out/.partial/`` and moved into place when the run ends
(:class:`~vibrotrack.pipeline.io.outputs.OutputFolder`), so a run that fails, is killed or fills
the disk leaves the earlier result in ``out`` untouched, and a second run on the same ``out`` is
refused while the first holds it. Chunks are sized so that the run stays within ``max_memory``
bytes.
"""

from __future__ import annotations

import os
import time
import warnings
from dataclasses import dataclass, field

import numpy as np

from vibrotrack.pipeline.errors import InputError
from vibrotrack.pipeline.io.cfa import BAYER_PATTERNS
from vibrotrack.pipeline.parameters import (Parameter, byte_size, default_max_memory, flag, integer, integers, number,
                                            text)

__all__ = ["LOCATE_PARAMETERS", "LOCATE_OUTPUTS", "LocateResult", "locate_to_folder", "default_map_frames",
           "memory_plan", "rate_text"]

#: Every file :func:`locate_to_folder` can write into its output folder.
LOCATE_OUTPUTS = ("track.csv", "summary.json", "overlay.mp4", "maps.png", "timeseries.png", "trajectory.png")

#: The keyword parameters of :func:`locate_to_folder` that a command line or a manifest sets.
LOCATE_PARAMETERS = {p.name: p for p in [
    Parameter("fps", number, None, "frame rate (needed for image folders and bare .npy; overrides the container's)"),
    Parameter("bayer", text, None, "Bayer pattern of a raw colour MRAW whose header has none", choices=BAYER_PATTERNS),
    Parameter("f0", number, None, "centre of the pass band, Hz (flicker frequency)", required=True),
    Parameter("half_width", number, None, "half-width of the pass band, Hz", required=True),
    Parameter("order", integer, 2, "Butterworth order (default 2)"),
    Parameter("t0", number, None, "cycle window, s (default 1/f0)"),
    Parameter("dtf", number, None, "averaging window, s (default 4/f0)"),
    Parameter("theta1", number, 20.0, "amplitude threshold on K, gray levels (default 20)"),
    Parameter("theta2", number, 0.5, "threshold on G/K (default 0.5)"),
    Parameter("chunk", integer, 256, "frames per chunk (default 256; fewer where max_memory needs)"),
    Parameter("max_memory", byte_size, None, "memory for the frames and windows in flight, bytes or 512M / 4G "
                                             "(default a quarter of this machine's memory; Python and Taichi "
                                             "themselves take about 0.5 GB more)"),
    Parameter("maps", integers, None,
              "frames for the map figure, comma-separated (default: 5 frames spread over the input)"),
    Parameter("video", flag, False, "write OUT/overlay.mp4 with the detections"),
    Parameter("video_fps", number, 30.0, "playback frame rate of the overlay (default 30)"),
    Parameter("figures", flag, False, "write maps.png, timeseries.png, trajectory.png"),
    Parameter("progress", flag, None, "progress bar on stderr (default: on for inputs over 2000 frames)"),
]}


@dataclass
class LocateResult:
    """What :func:`locate_to_folder` wrote.

    Attributes
    ----------
    out : str
        The output folder.
    paths : dict name -> str
        ``track``, ``summary``, and where written ``video`` and ``figures`` (a list).
    summary : dict
        The content of ``summary.json``.
    localization : LocalizationResult
        The per-frame table and the maps kept.
    """

    out: str
    paths: dict
    summary: dict
    localization: object = field(repr=False, default=None)

    @property
    def frames(self):
        """Input frames processed."""
        return int(self.summary["frames"])


def default_map_frames(n_frames, warmup):
    """Five frames spread from the end of the warm-up to the last frame (``None`` without frames)."""
    if not n_frames:
        return None
    lo = min(warmup, n_frames - 1)
    return sorted({int(round(x)) for x in np.linspace(lo, n_frames - 1, 5)})


def _feature_impl():
    from vibrotrack import kernels

    cls = kernels.VibrationFeature
    return f"{cls.__module__}.{cls.__name__}"


def _writers(folder, src, video, video_fps):
    """``track.csv`` writer and, when asked, the overlay video, in ``folder``'s staging folder."""
    from vibrotrack.pipeline.io.outputs import TrackWriter

    track = TrackWriter(folder.path("track.csv"))
    overlay = None
    if video:
        from vibrotrack.pipeline.vibration.figures import OverlayVideo

        try:
            overlay = OverlayVideo(folder.path("overlay.mp4"), src.frame_shape, fps=video_fps)
        except BaseException:
            track.close()
            raise
    return track, overlay


#: Float32 arrays per pixel a chunk frame holds while it is processed (input, filter output, windows).
_CHUNK_ARRAYS = 6
#: Float32 arrays per pixel per window frame the feature keeps between chunks.
_STATE_ARRAYS = 2


def memory_plan(loc, frame_shape, itemsize, chunk, max_memory):
    """The chunk (frames) that keeps the localiser within ``max_memory`` bytes.

    Parameters
    ----------
    loc : VibrationLocalizer
    frame_shape : (H, W)
    itemsize : int
        Bytes per pixel of the source's frames.
    chunk : int
        Frames per chunk asked for.
    max_memory : int
        Bytes.

    Returns
    -------
    int
        ``min(chunk, what fits)``: the window state (``n0 + nf`` frames of float32, a few arrays)
        plus ``chunk`` frames in flight.

    Raises
    ------
    InputError
        Not even one frame fits; the message gives the numbers.
    """
    pixels = int(frame_shape[0]) * int(frame_shape[1])
    state = _STATE_ARRAYS * 4 * pixels * (loc.n0 + loc.nf)
    per_frame = pixels * (int(itemsize) + 4 * _CHUNK_ARRAYS)
    fits = (int(max_memory) - state) // per_frame
    if fits < 1:
        raise InputError(
            f"frames of {frame_shape[1]}x{frame_shape[0]} with windows n0 = {loc.n0} and nf = {loc.nf} frames need "
            f"about {(state + per_frame) / 2**20:.0f} MiB; max_memory is {int(max_memory) / 2**20:.0f} MiB "
            "(raise max_memory, shorten t0 / dtf, or crop the frames)")
    return int(min(chunk, fits))


def _check_windows(loc, src, source):
    """Refuse windows longer than the clip (they would never fill)."""
    n = src.n_frames
    if n is None:
        return
    for name, frames, seconds in (("t0", loc.n0, loc.t0), ("dtf", loc.nf, loc.dtf)):
        if frames > n:
            raise InputError(f"{source}: {name} = {seconds:g} s is {frames} frames at {loc.fps:g} fps, longer than "
                             f"the clip ({n} frames, {n / loc.fps:g} s); shorten {name} or give a longer clip")


def _range_hint(frames, theta1, dtype):
    """A warning when float frames span less than ``theta1`` (gray levels): nothing can pass it."""
    if np.dtype(dtype).kind != "f" or not frames.size:
        return None
    lo, hi = float(frames.min()), float(frames.max())
    if hi - lo >= theta1:
        return None
    return (f"the frames are {np.dtype(dtype).name} from {lo:g} to {hi:g}, a range smaller than theta1 = {theta1:g} "
            "(an amplitude in gray levels): no pixel can be detected; scale the frames to 0..255 or lower theta1")


class _FirstResult:
    """When the first chunk's result came, and the rate of the frames after it (wall clock)."""

    def __init__(self):
        self.t_start = time.perf_counter()
        self.seconds = self.frames = self.t_after = self.t_end = None

    def chunk_done(self, n_frames):
        """Called as each chunk's result arrives (before it is written), with its frame count."""
        now = time.perf_counter()
        if self.seconds is None:
            self.seconds, self.frames = now - self.t_start, int(n_frames)

    def chunk_written(self):
        now = time.perf_counter()
        if self.t_after is None:
            self.t_after = now
        self.t_end = now

    def summary(self, n_frames):
        """``first_result`` (``seconds``, ``frames``) and ``frames_per_second`` (``None``: not measured)."""
        later = n_frames - (self.frames or 0)
        span = None if self.t_after is None else self.t_end - self.t_after
        first = None if self.seconds is None else {"seconds": self.seconds, "frames": self.frames}
        return {"first_result": first, "frames_per_second": later / span if later > 0 and span else None}


#: Seconds of first-result delay beyond the steady rate (and beyond half the first result's time) above
#: which the printed line names compilation: a process that loads cached kernels still spends a few
#: seconds preparing them, more on a busy machine.
_COMPILE_NOTE_S = 5.0


def rate_text(summary):
    """The time to the first result and the rate after it, for the commands' printed line.

    Parameters
    ----------
    summary : dict
        ``summary.json`` of :func:`locate_to_folder` (``first_result``, ``frames_per_second``).

    Returns
    -------
    str
        For example ``"first result (256 frames) after 9.1 s, about 8.3 s of it most likely kernel
        compilation on first use (`vibrotrack warmup` does it once); then 1250 frames/s"``. The delay
        is what the first chunk took beyond the rate of the frames after it, named compilation when
        it exceeds :data:`_COMPILE_NOTE_S` and half the first result's time.
    """
    if not summary.get("first_result"):
        return "no frame processed"
    first, n = summary["first_result"]["seconds"], summary["first_result"]["frames"]
    rate = summary.get("frames_per_second")
    text = f"first result ({n} frames) after {first:.1f} s"
    hint = "kernel compilation on first use (`vibrotrack warmup` does it once)"
    if rate:
        extra = first - n / rate
        if extra > max(_COMPILE_NOTE_S, first / 2):
            text += f", about {extra:.1f} s of it most likely {hint}"
        return text + f"; then {rate:.0f} frames/s (reading, computing and writing)"
    if first > _COMPILE_NOTE_S:
        text += f", including any {hint}"
    return text


def _run_summary(result, loc, broke, wall, first):
    """The measured part of ``summary.json``; ``first``: :class:`_FirstResult` of the run."""
    from vibrotrack import kernels
    from vibrotrack.pipeline.io.outputs import versions

    det = result.detected()
    return {
        "frames": result.n_frames,
        "frames_valid": int(result.table["valid"].sum()),
        "frames_detected": int(det.sum()),
        "mean_count": float(result.table["count"][det].mean()) if det.any() else 0.0,
        "processing_fps": result.processing_fps,
        **first.summary(result.n_frames),
        "wall_s": wall,
        "feature_s": result.elapsed_s,
        "arch": kernels.current_arch(),
        "feature_impl": _feature_impl(),
        "versions": versions(),
        "complete": broke is None,
        "stopped_at_frame": None if broke is None else int(broke.frame),
        "error": None if broke is None else str(broke),
    }


def locate_to_folder(source, out, *, fps=None, bayer=None, f0, half_width, order=2, t0=None, dtf=None, theta1=20.0,
                     theta2=0.5, chunk=256, max_memory=None, maps=None, video=False, video_fps=30.0, figures=False,
                     progress=None, arch=None, truth=None, title=None, folder=None):
    """Run the localiser on ``source`` and write ``out/track.csv``, ``out/summary.json`` (+ figures, video).

    Parameters
    ----------
    source : str, path, ndarray (T, H, W) or Source
        Anything :func:`~vibrotrack.pipeline.io.sources.open_source` opens (gray).
    out : str or path
        Output folder, created if missing.
    fps, f0, half_width, order, t0, dtf, theta1, theta2
        :class:`~vibrotrack.pipeline.vibration.localizer.VibrationLocalizer`'s parameters
        (``fps`` overrides the source's frame rate).
    bayer : {"RGGB", "BGGR", "GRBG", "GBRG"}, optional
        Mosaic pattern of a raw colour MRAW recording whose header lacks it.
    chunk : int
        Frames per chunk (at most; :func:`memory_plan` lowers it to fit ``max_memory``).
    max_memory : int or str, optional
        Bytes for the frames and window state in flight (``"4G"`` works too); default a quarter of
        the machine's memory (or of ``ulimit -v``). The interpreter and Taichi come on top.
    maps : list of int or str, optional
        Frames for the map figure (``"210,259"`` works too); default five frames spread over the
        input when ``figures``.
    video : bool
        Write ``out/overlay.mp4`` at ``video_fps`` frames per second of playback.
    figures : bool
        Write ``maps.png``, ``timeseries.png``, ``trajectory.png``.
    progress : bool, optional
        Progress bar on stderr (default: on for inputs over 2000 frames).
    arch : str, optional
        Taichi backend (``None``: ``$VIBROTRACK_ARCH`` or cpu), initialised once the source and
        parameters have been checked.
    truth : dict, optional
        ``{"time_s", "cx", "cy"}`` arrays drawn in the figures.
    title : str, optional
        Title of the figures.
    folder : OutputFolder, optional
        An open :class:`~vibrotrack.pipeline.io.outputs.OutputFolder` on ``out`` to write into
        (its owner commits it); default one of this call's own.

    Returns
    -------
    LocateResult

    Raises
    ------
    InputError
        Bad input or parameters, before anything is written; ``out`` held by another run; or the
        source broke part-way, after ``track.csv`` and ``summary.json`` were completed with the
        frames before the break.
    OSError
        A write failed (a full disk): the earlier result in ``out`` is untouched, the message
        names the file.

    Warns
    -----
    UserWarning
        What the source's reader warned about; a clip shorter than the warm-up, float frames whose
        range is below ``theta1`` (also in the summary).
    """
    from vibrotrack import kernels
    from vibrotrack.pipeline.io.outputs import OutputFolder
    from vibrotrack.pipeline.io.sources import open_source
    from vibrotrack.pipeline.vibration.localizer import VibrationLocalizer

    out = os.fspath(out)
    if maps is not None:
        maps = LOCATE_PARAMETERS["maps"].convert(maps)
    chunk = _positive("chunk", chunk, integer)
    video_fps = _positive("video_fps", video_fps, number)
    max_memory = default_max_memory() if max_memory is None else _positive("max_memory", max_memory, byte_size)
    src = open_source(source, fps=fps, bayer=bayer)
    try:
        if src.fps is None:
            raise InputError(f"{source}: the frame rate is not known for this input; give it with fps")
        loc = VibrationLocalizer(src.fps, f0, half_width, order=order, t0=t0, dtf=dtf, theta1=theta1, theta2=theta2)
        _check_windows(loc, src, source)
        chunk = memory_plan(loc, src.frame_shape, np.dtype(src.dtype).itemsize, chunk, max_memory)
        kernels.init(arch)  # after the checks above: bad input is reported without starting Taichi
        if maps is None and figures:
            maps = default_map_frames(src.n_frames, loc.warmup_frames())
        run = dict(chunk=chunk, maps=maps, video=video, video_fps=video_fps, figures=figures, progress=progress,
                   truth=truth, title=title)
        if folder is not None:
            return _locate(src, loc, folder, **run)
        with OutputFolder(out, LOCATE_OUTPUTS) as own:
            res = _locate(src, loc, own, **run)
            own.commit()
        _raise_if_broke(res)
        return res
    finally:
        src.close()


def _positive(name, value, parse):
    try:
        v = parse(value)
    except ValueError as exc:
        raise InputError(f"{name} {exc}") from None
    if not v > 0:
        raise InputError(f"{name} must be > 0; got {value!r}")
    return v


def _raise_if_broke(res):
    """After the commit: a source that broke part-way is an error naming what was kept."""
    if res.summary["complete"]:
        return
    n = res.summary["frames"]
    held = f"frames 0..{n - 1}" if n else "no frames"
    raise InputError(f"{res.summary['error']} — {res.paths['track']} holds {held}")


def _locate(src, loc, folder, *, chunk, maps, video, video_fps, figures, progress, truth, title):
    """Run ``loc`` on ``src`` into ``folder``'s staging files; the result names the final paths."""
    from vibrotrack.pipeline.io.outputs import write_summary
    from vibrotrack.pipeline.vibration.localizer import SourceBroke

    track, overlay = _writers(folder, src, video, video_fps)
    hints = []
    first = _FirstResult()

    def on_chunk(tab, frames):
        first.chunk_done(len(frames))
        if not hints:
            hints.append(_range_hint(frames, loc.theta1, src.dtype))
        track.write(tab)
        if overlay is not None:
            overlay.write(tab, frames)
        first.chunk_written()

    paths = {"track": folder.final("track.csv")}
    t_start = first.t_start
    broke = None
    try:
        try:
            result = loc.run(src, chunk=chunk, maps=maps, progress=progress, on_chunk=on_chunk)
        except SourceBroke as exc:
            broke = exc
            result = exc.result
        finally:
            track.close()
        summary = {"input": src.describe(), "parameters": {**loc.parameters(), "chunk": chunk}, "outputs": paths,
                   **_run_summary(result, loc, broke, time.perf_counter() - t_start, first)}
        if overlay is not None:
            paths["video"] = folder.final("overlay.mp4")
        if broke is None and result.n_frames and summary["frames_valid"] == 0:
            # the windows never filled: every row of track.csv is a warm-up row
            summary["warning"] = (f"the clip has {result.n_frames} frames, fewer than the {loc.warmup_frames()} "
                                  f"frames of warm-up these parameters need (filter settling + n0 + nf - 1): "
                                  f"no frame could be evaluated; record longer or shorten dtf / widen the band")
            warnings.warn(summary["warning"], stacklevel=3)
        if hints and hints[0]:
            summary["dtype_hint"] = hints[0]
            warnings.warn(hints[0], stacklevel=3)
        if figures and broke is None:
            from vibrotrack.pipeline.vibration.figures import write_figures

            written = write_figures(result, folder.staging, loc.fps, truth=truth, title=title)
            paths["figures"] = [folder.final(os.path.basename(p)) for p in written]
            if result.maps_missing:
                summary["maps_missing"] = result.maps_missing
    finally:
        if overlay is not None:
            overlay.close()  # the video's last frames are encoded while the figures are drawn
    write_summary(folder.path("summary.json"), summary)
    return LocateResult(folder.out, {**paths, "summary": folder.final("summary.json")}, summary, result)
