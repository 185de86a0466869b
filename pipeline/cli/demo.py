"""``vibrotrack demo``: the whole vibration-localisation job on a built-in synthetic scene.

Renders a 192x192, 2000 fps, 0.5 s scene (the vibration paper §3.1, §3.6): a 3-blade fan at 37 rps (111 Hz
flicker) moving left and right over a wallpaper of blade shapes, with distractor fans at 44 and
26 rps; runs ``locate`` with f0 = 110 +- 10 Hz; writes the scene, track, summary, figures and the
overlay video to ``--out`` (default ``./vibrotrack-demo``) and prints what it made and how close
the track is to the truth.
"""

from __future__ import annotations

import os
import time

__all__ = ["register", "run", "demo"]


def register(sub):
    from vibrotrack.pipeline.cli import add_arch_argument

    p = sub.add_parser("demo", help="run vibration localisation on a built-in synthetic fan scene")
    p.add_argument("--out", default="vibrotrack-demo", help="output folder (default ./vibrotrack-demo)")
    p.add_argument("--size", type=int, default=192, help="frame size in pixels (default 192)")
    p.add_argument("--duration", type=float, default=0.5, help="seconds of 2000 fps video (default 0.5)")
    p.add_argument("--no-video", action="store_true", help="skip the overlay video")
    add_arch_argument(p)
    p.set_defaults(func=run)


def demo(out="vibrotrack-demo", size=192, duration=0.5, video=True, arch=None, quiet=False):
    """Render the demo scene, locate the fan, write everything to ``out``; returns the summary."""
    import numpy as np

    from vibrotrack import kernels

    from vibrotrack.pipeline.errors import InputError
    from vibrotrack.pipeline.synth.hfr import fan_scene_defaults, render_fan_scene, write_scene
    from vibrotrack.pipeline.cli.locate import locate

    if size < 64:
        raise InputError(f"--size must be >= 64 pixels; got {size}")
    if not duration > 0.1:
        raise InputError(f"--duration must be > 0.1 s (the windows need ~0.06 s to fill); got {duration}")
    kernels.init(arch)
    os.makedirs(out, exist_ok=True)
    say = (lambda *a: None) if quiet else print
    t0 = time.perf_counter()
    fans = fan_scene_defaults((size, size))
    fans[0].path = {"kind": "sine", "amplitude": (0.12 * size, 0.0), "period_s": 1.0}
    scene = os.path.join(out, "scene.npy")
    info = write_scene(scene, render_fan_scene, size=(size, size), fps=2000.0, duration=duration, fans=fans,
                       background="wallpaper", background_level=60.0, seed=0)
    t_render = time.perf_counter() - t0
    truth_tab = np.genfromtxt(info["truth"], delimiter=",", names=True)
    truth = {"time_s": truth_tab["frame"] / 2000.0, "cx": truth_tab["cx"], "cy": truth_tab["cy"]}
    summary = locate(scene, out, f0=110.0, half_width=10.0, t0=0.009, dtf=0.036, theta1=30.0, theta2=0.5,
                     figures=True, video=video, truth=truth, title="demo: 37 rps fan, f0 = 110 +- 10 Hz",
                     progress=False, arch=arch)
    from vibrotrack.pipeline.io.outputs import read_track

    tab = read_track(os.path.join(out, "track.csv"))
    det = tab["valid"] & (tab["count"] > 0)
    err = np.hypot(tab["cx"][det] - truth["cx"][det], tab["cy"][det] - truth["cy"][det])
    # distractors: is any detection box over a distractor fan?
    left = fans[1].center
    right = fans[2].center
    on_distractor = 0
    for c in (left, right):
        inside = det & (tab["x0"] <= c[0]) & (tab["x1"] >= c[0]) & (tab["y0"] <= c[1]) & (tab["y1"] >= c[1])
        on_distractor += int(inside.sum())
    summary["demo"] = {"render_s": t_render, "median_error_px": float(np.median(err)) if err.size else None,
                       "frames_with_box_over_a_distractor": on_distractor}
    from vibrotrack.pipeline.io.outputs import write_summary

    write_summary(os.path.join(out, "summary.json"), summary)
    say(f"vibrotrack demo: {info['n_frames']} frames {size}x{size} at 2000 fps (a 37 rps fan moving over "
        f"blade wallpaper, distractors at 44 and 26 rps) rendered in {t_render:.1f} s")
    say(f"  localised on {summary['arch']} at {summary['processing_fps']:.0f} frames/s "
        f"({summary['feature_impl']}); {summary['frames_detected']} of {summary['frames']} frames with a detection, "
        f"median distance to the true centre {summary['demo']['median_error_px']:.2f} px"
        if err.size else "  no detection (unexpected)")
    say(f"  frames whose box covers a distractor fan: {on_distractor}")
    say(f"  wrote {out}/: scene.npy (+ .csv truth, .json), track.csv, summary.json, "
        + ", ".join(os.path.basename(p) for p in summary["outputs"].get("figures", []))
        + (", overlay.mp4" if video else ""))
    say(f"  total {time.perf_counter() - t0:.1f} s")
    return summary


def run(args):
    demo(args.out, args.size, args.duration, video=not args.no_video, arch=args.arch)
    return 0
