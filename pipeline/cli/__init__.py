"""The ``vibrotrack`` command line.

Each sub-command lives in ``vibrotrack.pipeline.cli.<name>`` (see that package). Errors the user
can fix (:class:`~vibrotrack.pipeline.errors.InputError`, ``ValueError``, ``TypeError``,
``OSError``, backend errors) are printed as one line ``vibrotrack <command>: error: ...`` and give
exit status 2; set ``VIBROTRACK_DEBUG=1`` to see the traceback instead.
"""

from __future__ import annotations

import argparse
import contextlib
import importlib
import os
import sys
import warnings

# Sub-command modules, in the order `vibrotrack --help` lists them.
COMMANDS = ["demo", "locate", "track", "acoustic", "synth", "inspect", "bench", "batch", "experiments", "warmup", "info"]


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
        importlib.import_module(f"vibrotrack.pipeline.cli.{name}").register(sub)
    return parser


def add_arch_argument(parser):
    """The ``--arch`` option every computing command takes."""
    parser.add_argument(
        "--arch",
        default=None,
        help="Taichi backend: cpu, cuda, vulkan, metal, gpu or auto (default: $VIBROTRACK_ARCH or cpu)",
    )


def add_parameters(parser, table, optional=False):
    """Add an option per :class:`~vibrotrack.pipeline.parameters.Parameter` of ``table``.

    Values stay text (flags are bools) and are converted by :func:`parameter_values`, so a bad value
    is reported on one line like any other input error. A flag whose default is ``True`` becomes
    ``--no-NAME``; one whose default is ``None`` gets both ``--NAME`` and ``--no-NAME``.
    ``optional``: nothing required and nothing set unless given (a batch's options, which
    manifest columns complete).
    """
    for p in table.values():
        absent = argparse.SUPPRESS if optional else None
        text = p.help.replace("%", "%%")  # argparse formats help with %
        if p.is_flag:
            negative = "--no-" + p.option[2:]
            if p.default is not True:
                parser.add_argument(p.option, dest=p.name, action="store_true", help=text,
                                    default=absent if optional else p.default)
            if p.default is not False:
                parser.add_argument(negative, dest=p.name, action="store_false",
                                    help=f"the opposite of {p.option}" if p.default is None else f"switch off: {text}",
                                    default=absent if optional else p.default)
            continue
        kwargs = {"dest": p.name, "help": text, "default": absent}
        if p.choices is not None:
            kwargs["choices"] = p.choices
        if p.repeated:
            kwargs.update(action="append", metavar=p.name.upper())
        parser.add_argument(p.option, required=p.required and not optional, **kwargs)


def parameter_values(args, table):
    """The keyword arguments of ``table`` that ``args`` gives, converted (errors name the option)."""
    from vibrotrack.pipeline.parameters import parse_parameters

    given = {name: getattr(args, name) for name in table if getattr(args, name, None) is not None}
    return parse_parameters(table, given, label=lambda key, p: table[key].option if p else repr(key))


@contextlib.contextmanager
def warnings_printed(command):
    """Print each ``UserWarning`` raised inside as ``vibrotrack COMMAND: warning: ...`` on stderr.

    Other categories (a library's ``DeprecationWarning``...) keep the interpreter's filters and
    display.
    """
    caught = []
    try:
        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always", UserWarning)
            yield
    finally:
        for w in caught:
            if issubclass(w.category, UserWarning):
                print(f"vibrotrack {command}: warning: {w.message}", file=sys.stderr)
            else:
                warnings.showwarning(w.message, w.category, w.filename, w.lineno)


def pair(text, sep, option, conv):
    """``"A<sep>B"`` -> ``(conv(A), conv(B))``; ``None`` stays ``None``; InputError naming ``option``."""
    from vibrotrack.pipeline.errors import InputError

    if text is None:
        return None
    try:
        a, b = (conv(v) for v in str(text).lower().replace(sep, ",").split(","))
    except ValueError:
        raise InputError(f"{option} must be two numbers like A{sep}B; got {text!r}") from None
    return a, b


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
