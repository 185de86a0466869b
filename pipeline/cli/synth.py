"""``vibrotrack synth KIND``: synthetic scenes with known truth.

``fan`` and ``multicopter`` (high-frame-rate scenes of the vibration paper,
:func:`vibrotrack.pipeline.synth.hfr.write_fan_scene` / ``write_multicopter_scene``) write
``--out FILE.npy`` frames ``(T, H, W)`` uint8, ``FILE.csv`` (``frame,cx,cy``) and ``FILE.json``
(the parameters); the same ``--seed`` gives the same files. The audio-visual kinds (``av-drone``,
``av-speaker``, ``av-motorbike``, :func:`vibrotrack.pipeline.synth.av.make_av_sequence`) write a
sequence folder.
"""

from __future__ import annotations

import argparse

from vibrotrack.pipeline.cli import add_arch_argument, init_arch, pair

__all__ = ["register", "run_fan", "run_multicopter", "run_av"]

#: ``vibrotrack synth`` options that are not keyword arguments of the scene writers.
_OWN = ("command", "kind", "func", "out", "arch")


def _size(text):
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

    f = kinds.add_parser("fan", help="rotating fans at 2000 fps (the vibration paper §3)",
                         argument_default=argparse.SUPPRESS)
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

    m = kinds.add_parser("multicopter", help="flying quadcopter at 1000 fps over a cluttered scene (the vibration paper §4)",
                         argument_default=argparse.SUPPRESS)
    _common(m, (192, 192), 1000.0, 0.5)
    m.add_argument("--background", choices=["trees-and-building", "walking-persons", "black"],
                   default="trees-and-building")
    m.add_argument("--people", type=int, default=4, help="walking people (default 4)")
    m.add_argument("--flap-hz", type=_floats, default=[84.0, 88.0, 92.0, 96.0],
                   help="flapping frequency of the 4 propellers, Hz (default 84,88,92,96)")
    m.add_argument("--prop-radius", type=float, default=5.0, help="propeller radius, px (default 5)")
    m.set_defaults(func=run_multicopter)

    _register_av(kinds)


def _register_av(kinds):
    from vibrotrack.pipeline.synth.av import KINDS

    helps = {"av-drone": "drone in a reverberant room, propellers the only sound (the fusion paper seq. 1)",
             "av-speaker": "speaker's face among other talking people, occlusions (the fusion paper seq. 2)",
             "av-motorbike": "small far motorbike behind trees, wind and traffic (the fusion paper seq. 3)"}
    for kind in KINDS:
        p = kinds.add_parser(kind, help=helps[kind], description=f"Write the synthetic audio-visual sequence {kind}: "
                             "visible.npy, acoustic.npy, signals.npy, geometry.xml, groundtruth.txt, meta.json.")
        p.add_argument("--out", required=True, help="output folder")
        p.add_argument("--quick", action="store_true", help="small and short (320x240, 1.5 s, 32 mics), for tests")
        p.add_argument("--seed", type=int, default=0, help="random seed (default 0)")
        p.add_argument("--array", default=None, help="64 (Acoular array_64, default), 128 (IIT-like) or an XML file")
        p.add_argument("--duration", type=float, default=None, help="seconds (default 6.25; quick 1.5)")
        p.add_argument("--size", default=None, help="video size WxH (default 640x480; quick 320x240)")
        p.add_argument("--map-shape", default=None, help="acoustic grid HxW (default video size / 8)")
        p.add_argument("--band", default=None, help="beamforming band FMIN,FMAX in Hz (default per kind)")
        p.add_argument("--db", action="store_true", help="store the maps in dB")
        add_arch_argument(p)
        p.set_defaults(func=run_av, kind=kind)


def _report(kind, info):
    H, W = info["size"]
    print(f"vibrotrack synth {kind}: wrote {info['frames']} ({info['n_frames']} frames {H}x{W} uint8), "
          f"{info['truth']}, {info['params']}")


def _given(args):
    """The scene writer's keyword arguments the command line gave."""
    return {k: v for k, v in vars(args).items() if k not in _OWN}


def run_fan(args):
    from vibrotrack.pipeline.synth.hfr import write_fan_scene

    _report("fan", write_fan_scene(args.out, **_given(args)))
    return 0


def run_multicopter(args):
    from vibrotrack.pipeline.synth.hfr import write_multicopter_scene

    _report("multicopter", write_multicopter_scene(args.out, **_given(args)))
    return 0


def run_av(args):
    from vibrotrack.pipeline.synth.av import make_av_sequence

    init_arch(args.arch)
    res = make_av_sequence(args.kind, args.out, quick=args.quick, seed=args.seed, array=args.array,
                           size=pair(args.size, "x", "--size", int), duration=args.duration,
                           map_shape=pair(args.map_shape, "x", "--map-shape", int),
                           band=pair(args.band, ",", "--band", float), db=args.db)
    m = res["meta"]
    print(f"vibrotrack synth {args.kind}: wrote {args.out} ({m['n_visible']} frames {m['video_size'][0]}x"
          f"{m['video_size'][1]}, {m['n_acoustic']} maps {m['map_shape'][0]}x{m['map_shape'][1]}, "
          f"{m['array']['n_mics']} mics; {sum(m['timing_s'].values()):.1f} s)")
    return 0
