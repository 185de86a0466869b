"""``vibrotrack warmup``: compile the Taichi kernels the commands' defaults use, once.

Taichi compiles each kernel on first use and caches the binary on disk; after this command the
first ``vibrotrack demo``, ``locate`` or ``track`` in a new process starts computing at once. See
:func:`vibrotrack.pipeline.warmup.warm_up` for what each step compiles.
"""

from __future__ import annotations

from vibrotrack.pipeline.cli import add_arch_argument, add_parameters, pair, parameter_values

__all__ = ["register", "run"]

#: The localiser parameters that decide which vibration kernel ``locate`` compiles.
_LOCATE_KEYS = ("fps", "f0", "half_width", "order", "t0", "dtf")


def _locate_table():
    from vibrotrack.pipeline.vibration.folder import LOCATE_PARAMETERS

    return {k: LOCATE_PARAMETERS[k] for k in _LOCATE_KEYS}


def register(sub):
    from vibrotrack.pipeline.warmup import TRACK_FRAME_SIZE, TRACK_TEMPLATE_SIZE, WARMUP_STEPS

    p = sub.add_parser(
        "warmup", help="compile the kernels the commands' defaults use (once; later first runs start at once)",
        description="Compile the Taichi kernels of vibrotrack demo, locate, track and acoustic on small arrays, so "
                    "that a later run does not spend its first seconds compiling. The vibration windows (locate) "
                    "and the correlation transform sizes (track) are compiled in: give your recording's values.")
    p.add_argument("--only", default=",".join(WARMUP_STEPS),
                   help=f"comma-separated steps among {', '.join(WARMUP_STEPS)} (default all)")
    group = p.add_argument_group("locate step (default: 2000 fps, f0 = 110 Hz, locate's default windows)")
    add_parameters(group, _locate_table(), optional=True)
    p.add_argument("--frame-size", default="{}x{}".format(*TRACK_FRAME_SIZE),
                   help="track step: visible frame size WxH (default %(default)s)")
    p.add_argument("--template-size", default="{}x{}".format(*TRACK_TEMPLATE_SIZE),
                   help="track step: template (init box) size WxH (default %(default)s)")
    p.add_argument("--no-progress", dest="progress", action="store_false", help="no progress bar")
    add_arch_argument(p)
    p.set_defaults(func=run)


def run(args):
    from tqdm import tqdm

    from vibrotrack import kernels
    from vibrotrack.pipeline.warmup import warm_up

    def report(name, seconds):
        tqdm.write(f"  {seconds:6.1f} s  {name}")

    steps = warm_up(args.arch, args.only, progress=args.progress, locate=parameter_values(args, _locate_table()),
                    track_frame_size=pair(args.frame_size, "x", "--frame-size", int),
                    track_template_size=pair(args.template_size, "x", "--template-size", int), on_step=report)
    print(f"vibrotrack warmup: {len(steps)} kernel groups ready on {kernels.current_arch()} "
          f"in {sum(s for _, s in steps):.1f} s (kept in Taichi's kernel cache when this process exits)")
    return 0
