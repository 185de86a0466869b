"""``vibrotrack locate``: find and follow what flickers at f0 in a high-frame-rate video.

Writes ``OUT/track.csv`` (one row per input frame), ``OUT/summary.json`` and, on request, figures
(``--figures``) and an overlay video (``--video``). When the source breaks part-way, ``track.csv``
holds every frame before the break, ``summary.json`` says where it stopped, and the command exits
with status 2 and the error on one line.
"""

from __future__ import annotations

import os
import sys
import time
import warnings

__all__ = ["register", "run", "locate"]


def register(sub):
    from vibrotrack.pipeline.cli import add_arch_argument

    p = sub.add_parser(
        "locate", help="vibration localisation in high-frame-rate video (the vibration paper)",
        description="Band-pass every pixel around f0, compare the filtered and raw amplitudes, and report per "
                    "frame the number, centroid and box of the vibration pixels.")
    p.add_argument("input", help="video file, image folder (png/tif/bmp), .npy, .npz, or Photron .cih/.cihx/.mraw")
    p.add_argument("--fps", type=float, default=None,
                   help="frame rate (needed for image folders and bare .npy; overrides the container's)")
    p.add_argument("--f0", type=float, required=True, help="centre of the pass band, Hz (flicker frequency)")
    p.add_argument("--half-width", type=float, required=True, help="half-width of the pass band, Hz")
    p.add_argument("--order", type=int, default=2, help="Butterworth order (default 2)")
    p.add_argument("--t0", type=float, default=None, help="cycle window, s (default 1/f0)")
    p.add_argument("--dtf", type=float, default=None, help="averaging window, s (default 4/f0)")
    p.add_argument("--theta1", type=float, default=20.0, help="amplitude threshold on K, gray levels (default 20)")
    p.add_argument("--theta2", type=float, default=0.5, help="threshold on G/K (default 0.5)")
    add_arch_argument(p)
    p.add_argument("--chunk", type=int, default=256, help="frames per chunk (default 256)")
    p.add_argument("--out", required=True, help="output folder")
    p.add_argument("--maps", default=None,
                   help="frames for the map figure, comma-separated (default: 5 frames spread over the input)")
    p.add_argument("--video", action="store_true", help="write OUT/overlay.mp4 with the detections")
    p.add_argument("--video-fps", type=float, default=30.0, help="playback frame rate of the overlay (default 30)")
    p.add_argument("--figures", action="store_true", help="write maps.png, timeseries.png, trajectory.png")
    p.add_argument("--progress", dest="progress", action="store_true", default=None, help="always show progress")
    p.add_argument("--no-progress", dest="progress", action="store_false", help="never show progress")
    p.set_defaults(func=run)


def _parse_maps(text):
    from vibrotrack.pipeline.errors import InputError

    if text is None:
        return None
    try:
        vals = [int(t) for t in text.split(",") if t.strip()]
    except ValueError:
        raise InputError(f"--maps must be frame numbers separated by commas; got {text!r}") from None
    if not vals or any(v < 0 for v in vals):
        raise InputError(f"--maps must be frame numbers >= 0; got {text!r}")
    return vals


def _default_maps(n_frames, warmup):
    if not n_frames:
        return None
    lo = min(warmup, n_frames - 1)
    import numpy as np

    return sorted({int(round(x)) for x in np.linspace(lo, n_frames - 1, 5)})


def locate(input, out, *, fps=None, f0, half_width, order=2, t0=None, dtf=None, theta1=20.0, theta2=0.5,
           chunk=256, maps=None, video=False, video_fps=30.0, figures=False, progress=None, arch=None,
           truth=None, title=None, log=None):
    """Run the localiser on ``input`` and write ``out/track.csv``, ``out/summary.json`` (+ figures/video).

    ``arch`` (``None``: ``$VIBROTRACK_ARCH`` or cpu) is initialised once the input and parameters
    have been checked. Returns the summary dict. Raises :class:`~vibrotrack.pipeline.errors.InputError` on bad input;
    when the source breaks part-way it first completes ``track.csv`` and ``summary.json``.
    """
    from vibrotrack import kernels

    from vibrotrack.pipeline.errors import InputError
    from vibrotrack.pipeline.vibration.localizer import SourceBroke, VibrationLocalizer
    from vibrotrack.pipeline.io.outputs import TrackWriter, versions, write_summary
    from vibrotrack.pipeline.io.sources import open_source

    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        src = open_source(input, fps=fps)
    for w in caught:
        print(f"vibrotrack locate: warning: {w.message}", file=sys.stderr)
    try:
        if src.fps is None:
            raise InputError(f"{input}: the frame rate is not known for this input; give it with --fps")
        loc = VibrationLocalizer(src.fps, f0, half_width, order=order, t0=t0, dtf=dtf, theta1=theta1, theta2=theta2)
        os.makedirs(out, exist_ok=True)
        if not os.path.isdir(out):
            raise InputError(f"{out}: cannot create the output folder")
        kernels.init(arch)  # after the checks above: bad input is reported without starting Taichi
        if maps is None and figures:
            maps = _default_maps(src.n_frames, loc.warmup_frames())
        video_writer = None
        track_path = os.path.join(out, "track.csv")
        tw = TrackWriter(track_path)
        if video:
            from vibrotrack.pipeline.vibration.figures import OverlayVideo

            video_writer = OverlayVideo(os.path.join(out, "overlay.mp4"), src.frame_shape, fps=video_fps)

        def on_chunk(tab, frames):
            tw.write(tab)
            if video_writer is not None:
                video_writer.write(tab, frames)

        summary = {"input": src.describe(), "parameters": loc.parameters(), "outputs": {"track": track_path}}
        t_start = time.perf_counter()
        result = broke = None
        try:
            result = loc.run(src, chunk=chunk, maps=maps, progress=progress, on_chunk=on_chunk)
        except SourceBroke as exc:
            broke = exc
            result = exc.result
        finally:
            tw.close()
            if video_writer is not None:
                video_writer.close()
        wall = time.perf_counter() - t_start
        summary["parameters"] = loc.parameters()
        det = result.detected()
        summary.update({
            "frames": result.n_frames,
            "frames_valid": int(result.table["valid"].sum()),
            "frames_detected": int(det.sum()),
            "mean_count": float(result.table["count"][det].mean()) if det.any() else 0.0,
            "processing_fps": result.processing_fps,
            "wall_s": wall,
            "feature_s": result.elapsed_s,
            "arch": kernels.current_arch(),
            "feature_impl": _impl_name(),
            "versions": versions(),
            "complete": broke is None,
            "stopped_at_frame": None if broke is None else int(broke.frame),
            "error": None if broke is None else str(broke),
        })
        if video_writer is not None:
            summary["outputs"]["video"] = video_writer.path
        if broke is None and result.n_frames and summary["frames_valid"] == 0:
            # the windows never filled: every row of track.csv is a warm-up row
            summary["warning"] = (f"the clip has {result.n_frames} frames, fewer than the {loc.warmup_frames()} "
                                  f"frames of warm-up these parameters need (filter settling + n0 + nf - 1): "
                                  f"no frame could be evaluated; record longer or shorten --dtf / widen the band")
            print(f"vibrotrack locate: warning: {summary['warning']}", file=sys.stderr)
        if figures and broke is None:
            from vibrotrack.pipeline.vibration.figures import write_figures

            summary["outputs"]["figures"] = write_figures(result, out, loc.fps, truth=truth, title=title)
            if result.maps_missing:
                summary["maps_missing"] = result.maps_missing
        write_summary(os.path.join(out, "summary.json"), summary)
        if broke is not None:
            held = f"frames 0..{result.n_frames - 1}" if result.n_frames else "no frames"
            raise InputError(f"{broke} — {track_path} holds {held}")
        if log is not None:
            log(summary)
        return summary
    finally:
        src.close()


def _impl_name():
    from vibrotrack import kernels

    cls = kernels.VibrationFeature
    return f"{cls.__module__}.{cls.__name__}"


def run(args):
    summary = locate(args.input, args.out, fps=args.fps, f0=args.f0, half_width=args.half_width, order=args.order,
                     t0=args.t0, dtf=args.dtf, theta1=args.theta1, theta2=args.theta2, chunk=args.chunk,
                     maps=_parse_maps(args.maps), video=args.video, video_fps=args.video_fps,
                     figures=args.figures, progress=args.progress, arch=args.arch)
    print(f"vibrotrack locate: {summary['frames']} frames ({summary['frames_detected']} with a detection) at "
          f"{summary['processing_fps']:.0f} frames/s on {summary['arch']}; wrote {args.out}/track.csv, summary.json"
          + (", overlay.mp4" if args.video else "") + (", figures" if args.figures else ""))
    return 0
