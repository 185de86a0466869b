"""``vibrotrack experiments``: rerun the experiments of the vibration and the fusion papers on synthetic analogues.

::

    vibrotrack experiments [--only NAME ...] [--quick] [--arch ARCH] --out DIR

Writes ``DIR/REPORT.md`` (tables beside the papers' numbers, figures inline), the PNG figures,
``DIR/experiments.json`` (every number) and one CSV per experiment. Progress goes to stderr.
"""

from __future__ import annotations

import argparse


def register(sub):
    from vibrotrack.pipeline.cli import add_arch_argument
    from vibrotrack.pipeline.experiments import EXPERIMENTS

    p = sub.add_parser("experiments", help="rerun the papers' experiments on synthetic scenes; write a report",
                       description="Rerun every experiment of the vibration-source sensing paper and the "
                                   "audio-visual fusion tracking paper on synthetic analogues and write "
                                   "DIR/REPORT.md with tables and figures beside the papers' numbers.")
    p.add_argument("--only", nargs="+", metavar="NAME", choices=list(EXPERIMENTS),
                   help="run only these experiments: " + ", ".join(EXPERIMENTS))
    p.add_argument("--quick", action="store_true",
                   help="smaller frames, shorter scenes, coarser orientation sweep (under 10 minutes on 2 cores)")
    p.add_argument("--tiny", action="store_true", help=argparse.SUPPRESS)  # seconds-long smoke configuration (tests)
    p.add_argument("--seed", type=int, default=0, help="random seed of the synthetic scenes (default 0)")
    p.add_argument("--out", required=True, help="output folder")
    add_arch_argument(p)
    p.set_defaults(func=run)


def run(args):
    from dataclasses import replace

    from vibrotrack.pipeline.cli import init_arch
    from vibrotrack.pipeline.errors import InputError
    from vibrotrack.pipeline.experiments import make_config, run_experiments

    if args.quick and args.tiny:
        raise InputError("--quick and --tiny are exclusive")
    cfg = make_config("tiny" if args.tiny else "quick" if args.quick else "full")
    cfg = replace(cfg, seed=int(args.seed))
    init_arch(args.arch)
    results = run_experiments(cfg, args.out, only=args.only)
    failed = [n for n, r in results.items() if r.get("error")]
    return 1 if failed else 0
