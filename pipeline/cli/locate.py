"""``vibrotrack locate``: find and follow what flickers at f0 in a high-frame-rate video.

Writes ``OUT/track.csv`` (one row per input frame), ``OUT/summary.json`` and, on request, figures
(``--figures``) and an overlay video (``--video``): see
:func:`vibrotrack.pipeline.vibration.folder.locate_to_folder`. When the source breaks part-way,
``track.csv`` holds every frame before the break, ``summary.json`` says where it stopped, and the
command exits with status 2 and the error on one line.
"""

from __future__ import annotations

from vibrotrack.pipeline.cli import add_arch_argument, add_parameters, parameter_values, warnings_printed
from vibrotrack.pipeline.vibration.folder import LOCATE_PARAMETERS, locate_to_folder, rate_text

__all__ = ["register", "run"]


def register(sub):
    p = sub.add_parser(
        "locate", help="vibration localisation in high-frame-rate video (the vibration paper)",
        description="Band-pass every pixel around f0, compare the filtered and raw amplitudes, and report per "
                    "frame the number, centroid and box of the vibration pixels.")
    p.add_argument("input", help="video file, image folder (png/tif/bmp), .npy, .npz, Photron .cih/.cihx/.mraw "
                                 "(mono or raw Bayer colour) or Phantom .cine")
    p.add_argument("--out", required=True, help="output folder")
    add_parameters(p, LOCATE_PARAMETERS)
    add_arch_argument(p)
    p.set_defaults(func=run)


def run(args):
    with warnings_printed("locate"):
        res = locate_to_folder(args.input, args.out, arch=args.arch, **parameter_values(args, LOCATE_PARAMETERS))
    s = res.summary
    print(f"vibrotrack locate: {s['frames']} frames ({s['frames_detected']} with a detection) on {s['arch']}; "
          f"wrote {args.out}/track.csv, summary.json"
          + (", overlay.mp4" if "video" in res.paths else "") + (", figures" if "figures" in res.paths else ""))
    print(f"  {rate_text(s)}")
    return 0
