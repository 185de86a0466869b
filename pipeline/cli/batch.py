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

from vibrotrack.pipeline.cli import add_arch_argument, add_parameters, parameter_values
from vibrotrack.pipeline.errors import InputError
from vibrotrack.pipeline.fusion.folder import TRACK_PARAMETERS
from vibrotrack.pipeline.scaleout.batch import run_batch
from vibrotrack.pipeline.vibration.folder import LOCATE_PARAMETERS

__all__ = ["register", "run"]

_TABLES = {"locate": LOCATE_PARAMETERS, "track": TRACK_PARAMETERS}


def register(sub):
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
        add_parameters(q, _TABLES[name], optional=True)
        q.set_defaults(func=run)


def run(args):
    if args.workers is not None and args.workers < 1:
        raise InputError(f"--workers must be >= 1; got {args.workers}")
    options = parameter_values(args, _TABLES[args.batch_command])
    rows = run_batch(args.manifest, args.out, args.batch_command, options=options, scheduler=args.scheduler,
                     workers=args.workers, arch=args.arch, progress=not args.quiet)
    counts = {s: sum(r["status"] == s for r in rows) for s in ("done", "skipped", "failed")}
    print(f"vibrotrack batch {args.batch_command}: {len(rows)} recordings: {counts['done']} done, "
          f"{counts['skipped']} skipped (already complete), {counts['failed']} failed; index: {args.out}/index.csv")
    return 1 if counts["failed"] else 0
