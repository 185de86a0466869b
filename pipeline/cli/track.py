"""``vibrotrack track``: audio-visual fusion tracking (docs/method.md §2) and its baselines.

::

    vibrotrack track --visible V [--audio A] [--vibration M ...] --init x,y,w,h [--groundtruth G]
                     [--tracker fusion|vtm|vpf|mil|camshift|...] [--compare vtm,vpf,...] [--arch ARCH]
                     --out DIR [--video] [--figures]

Writes ``boxes.txt``, ``frames.csv`` and, as asked, ``metrics.json``, ``boxes_NAME.txt``, figures
and ``overlay.mp4`` into ``DIR``: see :func:`vibrotrack.pipeline.fusion.folder.track_to_folder`.
"""

from __future__ import annotations

from vibrotrack.pipeline.cli import add_arch_argument, add_parameters, parameter_values, warnings_printed
from vibrotrack.pipeline.fusion.folder import TRACK_PARAMETERS, track_to_folder

__all__ = ["register", "run"]


def register(sub):
    p = sub.add_parser("track", help="track a target by template matching in visible + acoustic (+ other) images",
                       description="Audio-visual fusion tracking by template matching (docs/method.md §2).")
    p.add_argument("--visible", required=True, help="visible video: video file, image folder, .npy (T,H,W,3) uint8, "
                                                    "Photron .cih/.cihx/.mraw or Phantom .cine")
    p.add_argument("--out", required=True, help="output folder")
    add_parameters(p, TRACK_PARAMETERS)
    add_arch_argument(p)
    p.set_defaults(func=run)


def _fmt(v, spec):
    return "n/a" if v is None else format(v, spec)


def run(args):
    with warnings_printed("track"):
        res = track_to_folder(args.visible, args.out, arch=args.arch, **parameter_values(args, TRACK_PARAMETERS))
    rep = res.report
    line = f"tracked {rep['frames']} frames with {rep['tracker']} in {rep['seconds']:.2f} s"
    if "metrics" in rep:
        r = rep["metrics"]
        line += (f"; RSPEV {_fmt(r['rspev'], '.2f')} px, FMV {_fmt(r['fmv'], '.3f')}, "
                 f"AUC {_fmt(r['success_auc'], '.3f')}")
    print(f"{line} -> {res.out}")
    return 0
