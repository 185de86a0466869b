"""Vibration localisation of one recording into an output folder: what ``vibrotrack locate`` writes.

>>> res = locate_to_folder("fan.npy", "out", f0=110, half_width=10)      # doctest: +SKIP
>>> res.frames, res.summary["frames_detected"], res.paths["track"]

Writes ``OUT/track.csv`` (one row per input frame, :mod:`vibrotrack.pipeline.io.outputs`),
``OUT/summary.json`` and, on request, figures (``figures=True``) and an overlay video
(``video=True``). When the source breaks part-way, ``track.csv`` holds every frame before the break,
``summary.json`` says where it stopped, and :class:`~vibrotrack.pipeline.errors.InputError` is
raised naming the frames kept.
"""

from __future__ import annotations

import os
import time
import warnings
from dataclasses import dataclass, field

import numpy as np

from vibrotrack.pipeline.errors import InputError
from vibrotrack.pipeline.parameters import Parameter, flag, integer, integers, number

__all__ = ["LOCATE_PARAMETERS", "LocateResult", "locate_to_folder", "default_map_frames"]

#: The keyword parameters of :func:`locate_to_folder` that a command line or a manifest sets.
LOCATE_PARAMETERS = {p.name: p for p in [
    Parameter("fps", number, None, "frame rate (needed for image folders and bare .npy; overrides the container's)"),
    Parameter("f0", number, None, "centre of the pass band, Hz (flicker frequency)", required=True),
    Parameter("half_width", number, None, "half-width of the pass band, Hz", required=True),
    Parameter("order", integer, 2, "Butterworth order (default 2)"),
    Parameter("t0", number, None, "cycle window, s (default 1/f0)"),
    Parameter("dtf", number, None, "averaging window, s (default 4/f0)"),
    Parameter("theta1", number, 20.0, "amplitude threshold on K, gray levels (default 20)"),
    Parameter("theta2", number, 0.5, "threshold on G/K (default 0.5)"),
    Parameter("chunk", integer, 256, "frames per chunk (default 256)"),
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


def _writers(out, src, video, video_fps):
    """``track.csv`` writer and, when asked, the overlay video; ``on_chunk`` feeds both."""
    from vibrotrack.pipeline.io.outputs import TrackWriter

    track = TrackWriter(os.path.join(out, "track.csv"))
    overlay = None
    if video:
        from vibrotrack.pipeline.vibration.figures import OverlayVideo

        try:
            overlay = OverlayVideo(os.path.join(out, "overlay.mp4"), src.frame_shape, fps=video_fps)
        except BaseException:
            track.close()
            raise
    return track, overlay


def _run_summary(result, loc, broke, wall):
    """The measured part of ``summary.json``."""
    from vibrotrack import kernels
    from vibrotrack.pipeline.io.outputs import versions

    det = result.detected()
    return {
        "frames": result.n_frames,
        "frames_valid": int(result.table["valid"].sum()),
        "frames_detected": int(det.sum()),
        "mean_count": float(result.table["count"][det].mean()) if det.any() else 0.0,
        "processing_fps": result.processing_fps,
        "wall_s": wall,
        "feature_s": result.elapsed_s,
        "arch": kernels.current_arch(),
        "feature_impl": _feature_impl(),
        "versions": versions(),
        "complete": broke is None,
        "stopped_at_frame": None if broke is None else int(broke.frame),
        "error": None if broke is None else str(broke),
    }


def locate_to_folder(source, out, *, fps=None, f0, half_width, order=2, t0=None, dtf=None, theta1=20.0,
                     theta2=0.5, chunk=256, maps=None, video=False, video_fps=30.0, figures=False, progress=None,
                     arch=None, truth=None, title=None):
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
    chunk : int
        Frames per chunk.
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

    Returns
    -------
    LocateResult

    Raises
    ------
    InputError
        Bad input or parameters, before anything is written; or the source broke part-way, after
        ``track.csv`` and ``summary.json`` were completed with the frames before the break.

    Warns
    -----
    UserWarning
        What the source's reader warned about; a clip shorter than the warm-up (also in the summary).
    """
    from vibrotrack import kernels
    from vibrotrack.pipeline.io.outputs import write_summary
    from vibrotrack.pipeline.io.sources import open_source
    from vibrotrack.pipeline.vibration.localizer import SourceBroke, VibrationLocalizer

    out = os.fspath(out)
    if maps is not None:
        maps = LOCATE_PARAMETERS["maps"].convert(maps)
    src = open_source(source, fps=fps)
    try:
        if src.fps is None:
            raise InputError(f"{source}: the frame rate is not known for this input; give it with fps")
        loc = VibrationLocalizer(src.fps, f0, half_width, order=order, t0=t0, dtf=dtf, theta1=theta1, theta2=theta2)
        os.makedirs(out, exist_ok=True)
        if not os.path.isdir(out):
            raise InputError(f"{out}: cannot create the output folder")
        kernels.init(arch)  # after the checks above: bad input is reported without starting Taichi
        if maps is None and figures:
            maps = default_map_frames(src.n_frames, loc.warmup_frames())
        track, overlay = _writers(out, src, video, video_fps)

        def on_chunk(tab, frames):
            track.write(tab)
            if overlay is not None:
                overlay.write(tab, frames)

        paths = {"track": track.path}
        t_start = time.perf_counter()
        broke = None
        try:
            result = loc.run(src, chunk=chunk, maps=maps, progress=progress, on_chunk=on_chunk)
        except SourceBroke as exc:
            broke = exc
            result = exc.result
        finally:
            track.close()
            if overlay is not None:
                overlay.close()
        summary = {"input": src.describe(), "parameters": loc.parameters(), "outputs": paths,
                   **_run_summary(result, loc, broke, time.perf_counter() - t_start)}
        if overlay is not None:
            paths["video"] = overlay.path
        if broke is None and result.n_frames and summary["frames_valid"] == 0:
            # the windows never filled: every row of track.csv is a warm-up row
            summary["warning"] = (f"the clip has {result.n_frames} frames, fewer than the {loc.warmup_frames()} "
                                  f"frames of warm-up these parameters need (filter settling + n0 + nf - 1): "
                                  f"no frame could be evaluated; record longer or shorten dtf / widen the band")
            warnings.warn(summary["warning"], stacklevel=2)
        if figures and broke is None:
            from vibrotrack.pipeline.vibration.figures import write_figures

            paths["figures"] = write_figures(result, out, loc.fps, truth=truth, title=title)
            if result.maps_missing:
                summary["maps_missing"] = result.maps_missing
        summary_path = os.path.join(out, "summary.json")
        write_summary(summary_path, summary)
        if broke is not None:
            held = f"frames 0..{result.n_frames - 1}" if result.n_frames else "no frames"
            raise InputError(f"{broke} — {track.path} holds {held}")
        return LocateResult(out, {**paths, "summary": summary_path}, summary, result)
    finally:
        src.close()
