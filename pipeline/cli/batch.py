"""``vibrotrack batch locate|track``: many recordings in parallel on Dask.

::

    vibrotrack batch locate MANIFEST --out DIR [--scheduler ADDRESS | --workers N] [--arch ARCH]
                            [...options of vibrotrack locate]
    vibrotrack batch track  MANIFEST --out DIR [...] [...options of vibrotrack track]

``MANIFEST`` is a CSV file (a ``recording`` column, an optional ``name`` column, any other column an
option of the single command for that row) or a glob pattern. Writes ``DIR/<name>/`` per recording
(exactly the files of the single command) and ``DIR/index.csv`` (recording, status, frames,
seconds, error). Recordings already complete in ``DIR`` are skipped. Exit status 0 when every
recording is done or skipped, 1 when some failed (their errors are in ``index.csv``), 2 on a usage
error.
"""

from __future__ import annotations

import argparse

from vibrotrack.pipeline.errors import InputError

#: Options of the batch itself (not forwarded to the single command).
_OWN = ("manifest", "out", "scheduler", "workers", "arch", "quiet", "batch_command", "func", "command")


def _copy_options(dst, src, skip=("out", "arch", "help")):
    """Add the single command's options to ``dst`` (not required, absent unless given)."""
    forwarded = []
    for action in src._actions:
        if not action.option_strings or action.dest in skip:
            continue
        kwargs = {"dest": action.dest, "default": argparse.SUPPRESS, "help": action.help}
        if isinstance(action, argparse._StoreTrueAction):
            kwargs["action"] = "store_true"
        elif isinstance(action, argparse._StoreFalseAction):
            kwargs["action"] = "store_false"
        elif isinstance(action, argparse._AppendAction):
            kwargs.update(action="append", type=action.type, metavar=action.metavar)
        else:
            kwargs.update(type=action.type, choices=action.choices, metavar=action.metavar, nargs=action.nargs)
        dst.add_argument(*action.option_strings, **kwargs)
        forwarded.append(action.dest)
    return forwarded


def register(sub):
    from vibrotrack.pipeline.scaleout.batch import command_parser
    from vibrotrack.pipeline.cli import add_arch_argument

    p = sub.add_parser("batch", help="run locate or track over many recordings in parallel on Dask",
                       description="Process a manifest of recordings in parallel on a Dask cluster (a LocalCluster "
                                   "on this machine by default), one task per recording; per recording the files "
                                   "of the single command, plus DIR/index.csv.")
    cmds = p.add_subparsers(dest="batch_command", metavar="COMMAND")
    cmds.required = True
    for name, what in (("locate", "vibration localisation of every recording (vibrotrack locate)"),
                       ("track", "fusion tracking of every sequence (vibrotrack track)")):
        q = cmds.add_parser(name, help=what, description=f"{what}. Options after the batch's own are those of "
                            f"`vibrotrack {name}`; a manifest column of the same name overrides them per recording.")
        q.add_argument("manifest", help="CSV file (columns: recording, [name], options...) or a glob pattern "
                                        "(quote it)")
        q.add_argument("--out", required=True, help="output folder: DIR/<name>/ per recording and DIR/index.csv")
        where = q.add_mutually_exclusive_group()
        where.add_argument("--scheduler", default=None,
                           help="address of a running Dask scheduler (workers started with --nthreads 1, seeing the "
                                "same paths); default: a local cluster")
        where.add_argument("--workers", type=int, default=None,
                           help="worker processes of the local cluster (default: this machine's cores)")
        q.add_argument("--quiet", action="store_true", help="no line per finished recording")
        add_arch_argument(q)
        try:
            single = command_parser(name)
        except ImportError:  # the single command is not installed: only the batch's own options
            single = None
        forwarded = _copy_options(q, single) if single is not None else []
        q.set_defaults(func=run, _forwarded=forwarded)


def run(args):
    from vibrotrack.pipeline.scaleout.batch import run_batch

    if args.workers is not None and args.workers < 1:
        raise InputError(f"--workers must be >= 1; got {args.workers}")
    options = {k: v for k, v in vars(args).items() if k in getattr(args, "_forwarded", ()) and k not in _OWN}
    rows = run_batch(args.manifest, args.out, args.batch_command, options=options, scheduler=args.scheduler,
                     workers=args.workers, arch=args.arch, progress=not args.quiet)
    counts = {s: sum(r["status"] == s for r in rows) for s in ("done", "skipped", "failed")}
    print(f"vibrotrack batch {args.batch_command}: {len(rows)} recordings: {counts['done']} done, "
          f"{counts['skipped']} skipped (already complete), {counts['failed']} failed; index: {args.out}/index.csv")
    return 1 if counts["failed"] else 0
