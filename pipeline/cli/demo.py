"""``vibrotrack demo``: the whole vibration-localisation job on a built-in synthetic scene.

Renders a 192x192, 2000 fps, 0.5 s scene of a fan moving over blade wallpaper between two
distractor fans, locates the fan (:func:`vibrotrack.pipeline.vibration.demo.demo_to_folder`), writes
the scene, track, summary, figures and the overlay video to ``--out`` (default ``./vibrotrack-demo``)
and prints what it made and how close the track is to the truth.
"""

from __future__ import annotations

import os
import time

from vibrotrack.pipeline.cli import add_arch_argument
from vibrotrack.pipeline.vibration.demo import demo_to_folder
from vibrotrack.pipeline.vibration.folder import rate_text

__all__ = ["register", "run"]


def register(sub):
    p = sub.add_parser("demo", help="run vibration localisation on a built-in synthetic fan scene")
    p.add_argument("--out", default="vibrotrack-demo", help="output folder (default ./vibrotrack-demo)")
    p.add_argument("--size", type=int, default=192, help="frame size in pixels (default 192)")
    p.add_argument("--duration", type=float, default=0.5, help="seconds of 2000 fps video (default 0.5)")
    p.add_argument("--no-video", action="store_true", help="skip the overlay video")
    add_arch_argument(p)
    p.set_defaults(func=run)


def run(args):
    t0 = time.perf_counter()
    res = demo_to_folder(args.out, args.size, args.duration, video=not args.no_video, arch=args.arch)
    s = res.summary
    size = args.size
    print(f"vibrotrack demo: {res.scene['n_frames']} frames {size}x{size} at 2000 fps (a 37 rps fan moving over "
          f"blade wallpaper, distractors at 44 and 26 rps) rendered in {res.render_s:.1f} s, while the "
          f"localiser's kernels were loaded or compiled ({res.prepare_s:.1f} s)")
    print(f"  localised on {s['arch']} ({s['feature_impl']}): "
          f"{s['frames_detected']} of {s['frames']} frames with a detection, median distance to the true centre "
          f"{res.median_error_px:.2f} px" if res.median_error_px is not None else "  no detection (unexpected)")
    print(f"  {rate_text(s)}")
    print(f"  frames whose box covers a distractor fan: {res.frames_on_distractor}")
    print(f"  wrote {args.out}/: scene.npy (+ .csv truth, .json), track.csv, summary.json, "
          + ", ".join(os.path.basename(p) for p in res.locate.paths.get("figures", []))
          + (", overlay.mp4" if "video" in res.locate.paths else ""))
    print(f"  total {time.perf_counter() - t0:.1f} s")
    return 0
