"""``vibrotrack bench``: the kernel benchmarks of ``bench/``, on several backends, beside the references.

``bench/`` is not installed with the package: it is found in the source tree the package was
installed from (editable install: the folder above the one holding ``vibrotrack.pipeline``'s
files), or given with ``--bench-dir``. The work is done by ``bench/harness.py`` (method and options
in ``bench/README.md``); each backend runs in its own worker process, so this command never
initialises Taichi itself.
"""

from __future__ import annotations

import argparse
import importlib.util
import shlex
import sys
from pathlib import Path

from vibrotrack.pipeline.errors import InputError


def register(sub):
    p = sub.add_parser(
        "bench",
        help="benchmark the kernels on several backends beside their references (JSON, Markdown, plots)",
        description="Run the benchmark suites of bench/ on every backend asked for (one process each), beside "
                    "their SciPy/OpenCV/Acoular/NumPy references, and write JSON, Markdown tables and plots.",
    )
    p.add_argument("--bench-dir", default=None,
                   help="the bench/ folder of a vibrotrack source tree (default: found beside the installed sources)")
    try:
        harness = _load_harness(None, quiet=True)
    except Exception:  # a broken bench/ must not break the other sub-commands; run() reports it
        harness = None
    if harness is not None:
        harness.add_arguments(p)
    else:  # no bench/ beside the sources: the options are parsed in run(), from --bench-dir's harness
        p.add_argument("rest", nargs=argparse.REMAINDER, help="suites and options (see bench/README.md)")
        p.set_defaults(_missing=True)
    p.set_defaults(func=run)


def find_bench_dir(bench_dir=None):
    """The ``bench/`` folder: ``bench_dir`` if given, else the source tree's.

    Raises
    ------
    InputError
        Not found.
    """
    if bench_dir is not None:
        d = Path(bench_dir).expanduser().resolve()
        if not (d / "harness.py").is_file():
            raise InputError(f"--bench-dir {bench_dir}: no harness.py there (expected the bench/ folder of a "
                             "vibrotrack source tree)")
        return d
    import vibrotrack.pipeline as pipeline

    d = Path(pipeline.__file__).resolve().parent.parent / "bench"
    if not (d / "harness.py").is_file():
        raise InputError(f"cannot find the benchmarks: {d} has no harness.py (bench/ is not installed with the "
                         "package; install from a source checkout with `pip install -e .` or pass --bench-dir)")
    return d


def _load_harness(bench_dir, quiet=False):
    try:
        d = find_bench_dir(bench_dir)
    except InputError:
        if quiet:
            return None
        raise
    if str(d) not in sys.path:
        sys.path.insert(0, str(d))
    name = "_vibrotrack_bench_harness"
    mod = sys.modules.get(name)
    if mod is not None and Path(mod.__file__).resolve() == (d / "harness.py"):
        return mod
    spec = importlib.util.spec_from_file_location(name, d / "harness.py")
    mod = importlib.util.module_from_spec(spec)
    sys.modules[name] = mod
    spec.loader.exec_module(mod)
    return mod


def run(args):
    if getattr(args, "_missing", False):
        harness = _load_harness(args.bench_dir)  # raises the one-line error without --bench-dir
        sub = argparse.ArgumentParser(prog="vibrotrack bench")
        sub.add_argument("--bench-dir", default=args.bench_dir)
        harness.add_arguments(sub)
        args = sub.parse_args(args.rest)
    else:
        harness = _load_harness(args.bench_dir)
    argv = sys.argv[2:] if sys.argv[1:2] == ["bench"] else []
    command = "vibrotrack bench " + " ".join(shlex.quote(a) for a in argv)
    try:
        return harness.run_from_args(args, command=command.strip())
    except harness.HarnessError as exc:
        raise InputError(str(exc)) from None
