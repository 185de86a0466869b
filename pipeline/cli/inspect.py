"""``vibrotrack inspect``: what a recording is and, with ``--spectrum``, which frequency flickers where.

Prints format, frame count, size, bit depth, frame rate, duration and the camera's metadata
(:func:`vibrotrack.pipeline.io.inspect.describe_recording`). With ``--spectrum`` it also prints the
strongest peaks of the mean brightness spectrum over the pixels, writes a figure of it with a map
of where the peak lives (:mod:`vibrotrack.pipeline.vibration.spectrum`), and suggests ``--f0`` and
``--half-width`` for ``vibrotrack locate``.
"""

from __future__ import annotations

import json
import os
import shlex

from vibrotrack.pipeline.cli import warnings_printed

__all__ = ["register", "run"]


def register(sub):
    p = sub.add_parser("inspect", help="what a recording holds (format, size, rate, camera metadata); "
                                       "--spectrum finds the frequency for locate",
                       description="Describe a recording without processing it. With --spectrum, analyse the "
                                   "brightness flicker of its pixels and suggest --f0/--half-width for locate.")
    p.add_argument("input", help="video file, image folder, .npy/.npz, Photron .cih/.cihx/.mraw or Phantom .cine")
    p.add_argument("--fps", type=float, default=None, help="frame rate, when the file has none (or to override it)")
    p.add_argument("--bayer", default=None, help="Bayer pattern (RGGB, BGGR, GRBG, GBRG) of a raw colour MRAW "
                                                 "whose header has none")
    p.add_argument("--spectrum", action="store_true", help="print and plot the brightness spectrum, suggest a band")
    p.add_argument("--max-frames", type=int, default=4096,
                   help="frames the spectrum analyses from the start (default 4096; more: finer resolution)")
    p.add_argument("--plot", default=None,
                   help="figure of the spectrum (default: INPUT's name + _spectrum.png, in the current folder)")
    p.add_argument("--json", action="store_true", help="print JSON instead of text")
    p.set_defaults(func=run)


def _text(info):
    lines = [f"{'file':>25}: {info['file']}", f"{'format':>25}: {info['format']}"]
    frames = info["frames"]
    lines.append(f"{'frames':>25}: {frames if frames is not None else 'unknown (the container does not say)'}")
    lines.append(f"{'size':>25}: {info['width']} x {info['height']} pixels")
    lines.append(f"{'bit depth':>25}: {info['bit_depth']} ({info['colour']}; frames read as {info['pixel_type']})")
    lines.append(f"{'frame rate':>25}: " + (f"{info['fps']:g} fps" if info["fps"] else "unknown (give --fps)"))
    if info["duration_s"] is not None:
        lines.append(f"{'duration':>25}: {info['duration_s']:.6g} s")
    for k, v in info["metadata"].items():
        lines.append(f"{k:>25}: {v}")
    return lines


def run(args):
    from vibrotrack.pipeline.io.inspect import describe_recording

    with warnings_printed("inspect"):
        info = describe_recording(args.input, fps=args.fps, bayer=args.bayer)
        spec = None
        if args.spectrum:
            from vibrotrack.pipeline.vibration.spectrum import brightness_spectrum, plot_spectrum

            spec = brightness_spectrum(args.input, fps=info["fps"], max_frames=args.max_frames)
            stem = os.path.basename(os.path.normpath(os.fspath(args.input)))
            plot = args.plot or os.path.splitext(stem)[0] + "_spectrum.png"
            plot_spectrum(spec, plot, title=f"{stem}: brightness spectrum, {spec.n_frames} frames at {spec.fps:g} fps")
    if spec is not None:
        info["spectrum"] = {
            "frames": spec.n_frames, "resolution_hz": spec.resolution, "pixel_stride": spec.stride,
            "peaks": [{"hz": f, "amplitude": a} for f, a in spec.peaks], "peak_contrast": spec.contrast,
            "suggested": {"f0": spec.f0, "half_width": spec.half_width}, "plot": plot,
        }
    if args.json:
        print(json.dumps(info, indent=2, default=str))
        return 0
    print("\n".join(_text(info)))
    if spec is not None:
        print(f"\nbrightness spectrum of {spec.n_frames} frames (resolution {spec.resolution:.3g} Hz"
              + (f", every {spec.stride}th pixel" if spec.stride > 1 else "") + "); strongest peaks:")
        for f, a in spec.peaks:
            print(f"  {f:10.6g} Hz  {a:.3g} gray levels")
        if spec.contrast < 1.5:
            print(f"  (the strongest peak is only {spec.contrast:.2f} x the median level: it may be noise)")
        print(f"wrote {plot}")
        print(f"suggested: vibrotrack locate {shlex.quote(os.fspath(args.input))} --f0 {spec.f0:g} "
              f"--half-width {spec.half_width:g} --out OUT")
    return 0
