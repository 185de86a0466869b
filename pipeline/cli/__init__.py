"""The ``vibrotrack`` command line.

Each sub-command lives in ``vibrotrack.pipeline.cli.<name>`` (see that package). Errors the user
can fix (:class:`~vibrotrack.pipeline.errors.InputError`, ``ValueError``, ``TypeError``,
``OSError``, backend errors) are printed as one line ``vibrotrack <command>: error: ...`` and give
exit status 2; set ``VIBROTRACK_DEBUG=1`` to see the traceback instead.
"""

from __future__ import annotations

import argparse
import importlib
import importlib.util
import os
import sys

# Sub-command modules, in the order `vibrotrack --help` lists them.
COMMANDS = ["demo", "locate", "track", "acoustic", "synth", "bench", "batch", "experiments", "info"]


def _version():
    from importlib.metadata import PackageNotFoundError, version

    try:
        return version("vibrotrack")
    except PackageNotFoundError:
        return "unknown"


def build_parser():
    parser = argparse.ArgumentParser(
        prog="vibrotrack",
        description="Find and track things that vibrate or make sound in video, on Taichi kernels.",
    )
    parser.add_argument("--version", action="version", version=f"vibrotrack {_version()}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    for name in COMMANDS:
        modname = f"vibrotrack.pipeline.cli.{name}"
        if importlib.util.find_spec(modname) is None:
            continue
        importlib.import_module(modname).register(sub)
    return parser


def add_arch_argument(parser):
    """The ``--arch`` option every computing command takes."""
    parser.add_argument(
        "--arch",
        default=None,
        help="Taichi backend: cpu, cuda, vulkan, metal, gpu or auto (default: $VIBROTRACK_ARCH or cpu)",
    )


def init_arch(arch):
    """Initialise the backend named by ``--arch`` (or the environment); returns the arch in use."""
    from vibrotrack import kernels

    return kernels.init(arch)


def main(argv=None):
    parser = build_parser()
    args = parser.parse_args(argv)
    if not getattr(args, "func", None):
        parser.print_help(sys.stderr)
        return 2
    from vibrotrack.kernels import BackendError

    from vibrotrack.pipeline.errors import InputError

    try:
        rc = args.func(args)
    except KeyboardInterrupt:
        print(f"vibrotrack {args.command}: interrupted", file=sys.stderr)
        return 130
    except (InputError, ValueError, TypeError, OSError, BackendError) as exc:
        if os.environ.get("VIBROTRACK_DEBUG"):
            raise
        msg = " ".join(str(exc).split()) or type(exc).__name__
        print(f"vibrotrack {args.command}: error: {msg}", file=sys.stderr)
        return 2
    return 0 if rc is None else int(rc)


if __name__ == "__main__":
    sys.exit(main())
