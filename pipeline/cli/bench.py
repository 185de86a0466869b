"""``vibrotrack bench``: the kernel benchmarks of :mod:`vibrotrack.bench`, on several backends, beside
the references.

The harness (:func:`vibrotrack.bench.runner.run`) runs each suite on each backend in a worker process
of its own, so this command never initialises Taichi itself; it is imported only when the command
runs, so ``vibrotrack --help`` does not load it. Method and options: ``bench/README.md`` in the
source tree.
"""

from __future__ import annotations

import os
import shlex
import sys
from pathlib import Path

from vibrotrack.pipeline.errors import InputError


def register(sub):
    p = sub.add_parser(
        "bench",
        help="benchmark the kernels on several backends beside their references (JSON, Markdown, plots)",
        description="Run the benchmark suites on every backend asked for (one process each), beside their "
                    "SciPy/OpenCV/Acoular/NumPy references, and write JSON, Markdown tables and plots.",
    )
    p.add_argument("suites", nargs="*", metavar="SUITE",
                   help="suites to run (default: all but the opt-in ones such as batch; --list names them)")
    p.add_argument("--arch", default=None,
                   help="comma list of backends, each run in its own process (default: $VIBROTRACK_ARCH or cpu)")
    p.add_argument("--sizes", action="append", default=[], metavar="[SUITE=]LIST",
                   help="comma list of sizes: N (N x N frames) or WxH; prefix SUITE= for one suite only; repeatable")
    p.add_argument("--quick", action="store_true", help="tiny configuration of every suite (a smoke test)")
    p.add_argument("--out", default=None,
                   help="output folder (default: bench/results/ of a source checkout, else ./vibrotrack-bench/; "
                        "a quick/ folder inside with --quick)")
    p.add_argument("--variant", action="append", default=[], metavar="SPEC",
                   help="register variants to measure beside the current kernels: FILE.py or MODULE (using "
                        "@register_variant), or KERNEL=MODULE:CALLABLE[@NAME]; repeatable")
    p.add_argument("--timeout", type=float, default=None,
                   help="seconds per suite and backend (each in its own worker process) before it is killed")
    p.add_argument("--no-plot", action="store_true", help="skip the matplotlib plots")
    p.add_argument("--write-docs", action="store_true",
                   help="write the performance page (docs/performance.md of the source checkout, or --docs-file) "
                        "from this run or from --from")
    p.add_argument("--docs-file", default=None, help="the page --write-docs writes (default: docs/performance.md "
                                                     "of the source checkout)")
    p.add_argument("--from", dest="from_json", action="append", default=[], metavar="JSON",
                   help="do not run: render tables/plots/the page from an earlier run's bench.json (or its folder); "
                        "repeat to merge runs (a later run's suite on the same backend and machine wins)")
    p.add_argument("--note", action="append", default=[], metavar="TEXT",
                   help="a remark to record with the run and print with its tables (e.g. 'machine shared'); "
                        "repeatable")
    p.add_argument("--list", action="store_true", help="list the suites and exit")
    p.add_argument("--quiet", action="store_true", help="do not relay the workers' output")
    p.set_defaults(func=run)


def _docs_target(args):
    """The performance page to write, checked before anything runs."""
    from vibrotrack.bench.runner import source_checkout

    if args.docs_file:
        return Path(args.docs_file)
    root = source_checkout()
    if root is None:
        raise InputError("--write-docs: no source checkout here (vibrotrack runs from an installed package, whose "
                         "docs/ is not installed); pass --docs-file PATH to write the page elsewhere")
    return root / "docs" / "performance.md"


def _rendered_from(args):
    """Run document and output paths of ``--from`` (no benchmark runs)."""
    from vibrotrack.bench.records import save
    from vibrotrack.bench.runner import load_run, merge_runs, render

    run_doc = merge_runs([load_run(f) for f in args.from_json])
    src = Path(args.from_json[-1])
    out = Path(args.out) if args.out else (src if src.is_dir() else src.parent)
    if len(args.from_json) > 1:  # keep the merged document beside its tables
        src = save(run_doc, out / ("bench.json" if args.out else "bench-merged.json"))
    paths = {"json": src if src.is_file() else src / "bench.json", **render(run_doc, out, plot=not args.no_plot)}
    return run_doc, paths


def run(args):
    from vibrotrack.bench import runner

    if args.list:
        default = runner.discover_suites(opt_in=False)
        for s in runner.discover_suites():
            print(s if s in default else f"{s} (runs only when named)")
        return 0
    docs = _docs_target(args) if args.write_docs else None
    if args.from_json:
        run_doc, paths = _rendered_from(args)
    else:
        arch = args.arch or os.environ.get("VIBROTRACK_ARCH", "").strip() or "cpu"
        argv = sys.argv[2:] if sys.argv[1:2] == ["bench"] else []
        command = ("vibrotrack bench " + " ".join(shlex.quote(a) for a in argv)).strip()
        run_doc, paths = runner.run(args.suites, runner.parse_archs(arch), args.sizes, args.quick, args.out,
                                    args.variant, args.timeout, log=None if args.quiet else sys.stderr,
                                    plot=not args.no_plot, command=command, notes=args.note)
    print(Path(paths["markdown"]).read_text())
    if docs is not None:
        from vibrotrack.bench.report import write_performance_page

        try:
            source = os.path.relpath(paths["json"], docs.parent)
        except ValueError:  # another drive
            source = str(paths["json"])
        write_performance_page(run_doc, docs, source=source)
        print(f"wrote {docs}", file=sys.stderr)
    plots = paths["plots"]
    written = ([] if args.from_json and len(args.from_json) == 1 else [str(paths["json"])]) + [str(paths["markdown"])]
    print(f"wrote {', '.join(written)}" + (f", {len(plots)} plot(s)" if plots else ""), file=sys.stderr)
    for e in run_doc["errors"]:
        print(f"bench: {e['arch']}, {e['suite'] or 'all suites'}: {e['error']}", file=sys.stderr)
    return 1 if run_doc["errors"] and not args.from_json else 0
