"""``vibrotrack synth KIND``: synthetic scenes with known truth.

``fan`` and ``multicopter`` (high-frame-rate scenes of the vibration paper, :mod:`vibrotrack.pipeline.synth.hfr`)
write ``--out FILE.npy`` frames ``(T, H, W)`` uint8, ``FILE.csv`` (``frame,cx,cy``) and ``FILE.json``
(the parameters); the same ``--seed`` gives the same files. The audio-visual kinds (``av-drone``,
``av-speaker``, ``av-motorbike``) come from :mod:`vibrotrack.pipeline.synth.av` when it is installed.
"""

from __future__ import annotations

import importlib
import importlib.util

__all__ = ["register", "run_fan", "run_multicopter"]


def _size(text):
    import argparse

    try:
        parts = [int(p) for p in text.lower().replace("x", ",").split(",") if p]
    except ValueError:
        raise argparse.ArgumentTypeError(f"size must be N or HxW; got {text!r}") from None
    if len(parts) == 1:
        parts = parts * 2
    if len(parts) != 2 or min(parts) < 8:
        raise argparse.ArgumentTypeError(f"size must be N or HxW with sides >= 8; got {text!r}")
    return tuple(parts)


def _floats(text):
    import argparse

    if text.strip().lower() in ("", "none"):
        return []
    try:
        return [float(t) for t in text.split(",") if t.strip()]
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected numbers separated by commas; got {text!r}") from None


def _common(p, size, fps, duration):
    p.add_argument("--out", required=True, help="frames file, FILE.npy (FILE.csv and FILE.json are written beside)")
    p.add_argument("--size", type=_size, default=size, help=f"frame size N or HxW (default {size[0]}x{size[1]})")
    p.add_argument("--fps", type=float, default=fps, help=f"frame rate (default {fps:g})")
    p.add_argument("--duration", type=float, default=duration, help=f"seconds (default {duration:g})")
    p.add_argument("--frames", type=int, default=None, help="number of frames (overrides --duration)")
    p.add_argument("--seed", type=int, default=0, help="random seed (textures, noise); default 0")
    p.add_argument("--brightness", type=float, default=1.0, help="gain (aperture), default 1")
    p.add_argument("--blur", type=float, default=0.0, help="Gaussian defocus blur sigma, px (default 0)")
    p.add_argument("--scale", type=float, default=1.0, help="apparent scale (focal length), default 1")
    p.add_argument("--noise", type=float, default=None, help="sensor noise, gray levels (std)")


def register(sub):
    p = sub.add_parser("synth", help="synthetic scenes with ground truth (fans, multicopter, audio-visual)",
                       description="Write a synthetic scene with ground truth.")
    kinds = p.add_subparsers(dest="kind", metavar="KIND")
    kinds.required = True

    f = kinds.add_parser("fan", help="rotating fans at 2000 fps (the vibration paper §3)")
    _common(f, (128, 128), 2000.0, 0.3)
    f.add_argument("--rps", type=float, default=37.0, help="target fan revolutions per second (default 37)")
    f.add_argument("--blades", type=int, default=3, help="blades per fan (default 3)")
    f.add_argument("--radius", type=float, default=None, help="fan radius, px (default 9%% of the frame)")
    f.add_argument("--tilt", type=float, default=0.0, help="target's tilt to the image plane, degrees (0-90)")
    f.add_argument("--axis", type=float, default=90.0, help="orientation of the tilt axis in the image, degrees")
    f.add_argument("--distractors", type=_floats, default=[44.0, 26.0],
                   help="rps of the distractor fans left, right (default 44,26; 'none' for none)")
    f.add_argument("--background", choices=["black", "texture", "wallpaper"], default="black")
    f.add_argument("--background-motion", type=float, default=0.0,
                   help="background sways left-right by this many px (sine, --motion-period)")
    f.add_argument("--fan-motion", type=float, default=0.0,
                   help="target moves left-right by this many px (sine, --motion-period)")
    f.add_argument("--motion-period", type=float, default=1.5, help="period of the motions, s (default 1.5)")
    f.set_defaults(func=run_fan)

    m = kinds.add_parser("multicopter", help="flying quadcopter at 1000 fps over a cluttered scene (the vibration paper §4)")
    _common(m, (192, 192), 1000.0, 0.5)
    m.add_argument("--background", choices=["trees-and-building", "walking-persons", "black"],
                   default="trees-and-building")
    m.add_argument("--people", type=int, default=4, help="walking people (default 4)")
    m.add_argument("--flap-hz", type=_floats, default=[84.0, 88.0, 92.0, 96.0],
                   help="flapping frequency of the 4 propellers, Hz (default 84,88,92,96)")
    m.add_argument("--prop-radius", type=float, default=5.0, help="propeller radius, px (default 5)")
    m.set_defaults(func=run_multicopter)

    if importlib.util.find_spec("vibrotrack.pipeline.synth.av") is not None:
        importlib.import_module("vibrotrack.pipeline.synth.av").register(kinds)


def _report(kind, info):
    H, W = info["size"]
    print(f"vibrotrack synth {kind}: wrote {info['frames']} ({info['n_frames']} frames {H}x{W} uint8), "
          f"{info['truth']}, {info['params']}")


def fan_kwargs(args):
    """Keyword arguments of :func:`render_fan_scene` from the parsed ``synth fan`` options."""
    from vibrotrack.pipeline.errors import InputError
    from vibrotrack.pipeline.synth.hfr import fan_scene_defaults

    if args.blades < 1:
        raise InputError(f"--blades must be >= 1; got {args.blades}")
    if not 0 <= args.tilt <= 90:
        raise InputError(f"--tilt must be within 0..90 degrees; got {args.tilt}")
    if args.fps <= 0:
        raise InputError(f"--fps must be > 0; got {args.fps}")
    fans = fan_scene_defaults(args.size)
    target = fans[0]
    target.rps, target.blades, target.tilt_deg, target.axis_deg = args.rps, args.blades, args.tilt, args.axis
    if args.radius is not None:
        if args.radius <= 0:
            raise InputError(f"--radius must be > 0 px; got {args.radius}")
        for fan in fans:
            fan.radius = args.radius
    if args.fan_motion:
        target.path = {"kind": "sine", "amplitude": (args.fan_motion, 0.0), "period_s": args.motion_period}
    others = []
    for rps, fan in zip(args.distractors, fans[1:]):
        fan.rps, fan.blades = rps, args.blades
        others.append(fan)
    if len(args.distractors) > 2:
        raise InputError(f"--distractors takes at most 2 fans (left, right); got {len(args.distractors)}")
    kw = dict(size=args.size, fps=args.fps, duration=args.duration, n_frames=args.frames, fans=[target, *others],
              background=args.background, brightness=args.brightness, blur_sigma=args.blur, scale=args.scale,
              seed=args.seed)
    if args.background_motion:
        kw["background_motion"] = {"kind": "sine", "amplitude": (args.background_motion, 0.0),
                                   "period_s": args.motion_period}
    if args.noise is not None:
        kw["noise"] = args.noise
    return kw


def run_fan(args):
    from vibrotrack.pipeline.synth.hfr import render_fan_scene, write_scene

    info = write_scene(args.out, render_fan_scene, **fan_kwargs(args))
    _report("fan", info)
    return 0


def run_multicopter(args):
    from vibrotrack.pipeline.errors import InputError
    from vibrotrack.pipeline.synth.hfr import render_multicopter_scene, write_scene

    if len(args.flap_hz) != 4:
        raise InputError(f"--flap-hz needs 4 frequencies (one per propeller); got {len(args.flap_hz)}")
    if args.fps <= 0:
        raise InputError(f"--fps must be > 0; got {args.fps}")
    kw = dict(size=args.size, fps=args.fps, duration=args.duration, n_frames=args.frames,
              background=args.background, people=args.people, flap_hz=tuple(args.flap_hz),
              prop_radius=args.prop_radius, brightness=args.brightness, blur_sigma=args.blur, scale=args.scale,
              seed=args.seed)
    if args.noise is not None:
        kw["noise"] = args.noise
    info = write_scene(args.out, render_multicopter_scene, **kw)
    _report("multicopter", info)
    return 0
