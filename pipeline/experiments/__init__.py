"""The papers' experiments rerun on synthetic analogues: ``vibrotrack experiments``.

The vibration paper ("Pixel-Level and Robust Vibration Source Sensing in High-Frame-Rate Video
Analysis"): the fan sweeps of §3.1-3.7 (brightness, defocus, apparent scale, orientation, rotation
speed, moving fan over blade wallpaper, moving wallpaper) and the multicopter flights of §4
(trees-and-building and walking-persons backgrounds) against OpenCV appearance trackers started on a
32 x 24 box. The fusion paper ("Visual Object Tracking by Fusion of Audio Imaging in Template
Matching Framework"): the three synthetic audio-visual sequences tracked by the fusion (PAVF), VTM,
VPF, MIL and CamShift, in the layout of its Tables 3 and 4; and, marked as ours, N-modality fusion
with the vibration map, other fusion rules, and the adaptive rule against every single-modality
tracker on the analogues and on stress sequences. ``docs/method.md`` restates both methods and
``docs/experiments.md`` describes the experiments.

Every number in the report is measured; only the papers' numbers (:data:`PAPER`) are typed in.

=================  ==========================================================================
``config``         the papers' numbers, the feature's parameters, :class:`Config` presets
``vibration``      the fan experiments (§3): feature runs and measures on the target
``multicopter``    the multicopter flights (§4): the feature against appearance trackers
``fusion``         the audio-visual fusion experiment (Tables 3-4)
``fusion_goals``   beyond the paper: adaptive fusion against every single-modality tracker
``figures``        the experiments' own figures
``report``         tables, CSV, ``experiments.json`` and ``REPORT.md``
=================  ==========================================================================

>>> from vibrotrack.pipeline.experiments import run_experiments, make_config    # doctest: +SKIP
>>> run_experiments(make_config("quick"), "out/")                                # doctest: +SKIP
"""

from __future__ import annotations

import json
import os
import sys
import time
from dataclasses import asdict
from pathlib import Path

from vibrotrack.pipeline.errors import InputError
from vibrotrack.pipeline.experiments.config import PAPER, Config, make_config
from vibrotrack.pipeline.experiments.figures import shrink_pngs
from vibrotrack.pipeline.experiments.fusion import exp_av
from vibrotrack.pipeline.experiments.fusion_goals import exp_fusion_goals
from vibrotrack.pipeline.experiments.multicopter import (appearance_trackers, exp_multicopter_people,
                                                         exp_multicopter_trees)
from vibrotrack.pipeline.experiments.report import clean_json, log, merge_previous, previous_report, to_json, write_report
from vibrotrack.pipeline.experiments.vibration import (exp_brightness, exp_defocus, exp_moving_background,
                                                       exp_moving_fan, exp_orientation, exp_rotation, exp_scale)

__all__ = ["PAPER", "EXPERIMENTS", "Config", "make_config", "run_experiments"]

#: Every experiment, in report order: name -> ``fn(cfg, out) -> result dict``.
EXPERIMENTS = {
    "brightness": exp_brightness,
    "defocus": exp_defocus,
    "scale": exp_scale,
    "orientation": exp_orientation,
    "rotation": exp_rotation,
    "moving-fan": exp_moving_fan,
    "moving-background": exp_moving_background,
    "multicopter-trees": exp_multicopter_trees,
    "multicopter-people": exp_multicopter_people,
    "av": exp_av,
    "fusion-goals": exp_fusion_goals,
}


def _environment():
    """What the run ran on: Taichi arch, which vibration feature, OpenCV, Python, cores, load."""
    from vibrotrack import kernels

    feat = kernels.VibrationFeature
    try:
        import cv2

        cv = cv2.__version__
    except ImportError:  # pragma: no cover
        cv = "missing"
    return {"arch": kernels.current_arch() if kernels.is_initialized() else None,
            "vibration_feature": f"{feat.__module__}.{feat.__qualname__}",
            "taichi_kernel": feat is not kernels.reference.VibrationFeature,
            "opencv": cv, "python": sys.version.split()[0], "cpu_count": os.cpu_count(),
            "load_average_1_5_15": list(os.getloadavg()) if hasattr(os, "getloadavg") else None,
            "appearance_trackers": appearance_trackers()}


def _run_one(name, cfg, out):
    """Experiment ``name``'s result dict; a missing module makes it ``skipped``, any other failure
    an ``error`` (so one experiment's failure does not lose the others'; ``VIBROTRACK_DEBUG`` set:
    raised instead)."""
    try:
        return EXPERIMENTS[name](cfg, out)
    except ImportError as exc:
        msg = f"Skipped: a module it needs is missing ({exc})."
        return {"name": name, "skipped": msg, "figures": [], "markdown": msg}
    except Exception as exc:
        if os.environ.get("VIBROTRACK_DEBUG"):
            raise
        msg = " ".join(f"{type(exc).__name__}: {exc}".split())
        return {"name": name, "error": msg if len(msg) <= 300 else msg[:297] + "...", "figures": []}


def run_experiments(cfg, out, only=None):
    """Run experiments and write their report.

    Writes ``out/REPORT.md``, the figures (PNG), ``experiments.json`` and one CSV per experiment.
    With ``only``, the other experiments of a report already in ``out`` with the same
    configuration are kept; a report there of another configuration is never replaced by a partial
    run (InputError before anything runs).

    Parameters
    ----------
    cfg : Config
        From :func:`make_config` (``full``, ``quick``, ``tiny``), or built directly.
    out : path
        Output folder (created).
    only : iterable of str, optional
        Names of :data:`EXPERIMENTS` to run (default all).

    Returns
    -------
    dict
        Experiment name -> its results (``rows``/``summary``, ``figures``, ``markdown``; ``error`` where
        it failed, ``skipped`` where a module it needs is missing). Progress goes to stderr.

    Raises
    ------
    InputError
        An unknown experiment name, or with ``only`` a report of another configuration in ``out``.
    """
    names = list(EXPERIMENTS) if not only else list(only)
    bad = [n for n in names if n not in EXPERIMENTS]
    if bad:
        raise InputError(f"unknown experiment(s) {', '.join(bad)}; choose from {', '.join(EXPERIMENTS)}")
    out = Path(out)
    if only:
        # a partial run merges into the report already there; one of another configuration would be
        # replaced by this run's few sections, so it is refused before anything runs
        prev, differs = previous_report(out, cfg)
        lost = [n for n in (prev or {}).get("results", {}) if n not in names]
        if differs is not None and lost:
            raise InputError(f"{out / 'experiments.json'}: its report ({', '.join(lost)}) was made with another "
                             f"configuration (field {differs}: {prev.get('config', {}).get(differs)!r}, here "
                             f"{clean_json(asdict(cfg))[differs]!r}); run every experiment, or give another --out")
    out.mkdir(parents=True, exist_ok=True)
    t0 = time.perf_counter()
    results, timings = {}, {}
    for n in names:
        t = time.perf_counter()
        log(f"--- {n}")
        results[n] = _run_one(n, cfg, out)
        timings[n] = time.perf_counter() - t
        log(f"{n}: {timings[n]:.1f} s")
    wall = time.perf_counter() - t0
    env = _environment()
    fresh = list(results)
    if only:
        results, timings = merge_previous(out, cfg, list(EXPERIMENTS), results, timings)
    env["sections_from_previous_run"] = [n for n in results if n not in fresh]
    doc = {"config": asdict(cfg), "environment": env, "wall_s": float(sum(timings.values())), "timings_s": timings,
           "paper": PAPER, "results": to_json(results, keep_markdown=True)}
    (out / "experiments.json").write_text(json.dumps(clean_json(doc), indent=1))
    figs = [out / f for n in fresh for f in results[n].get("figures", [])]
    size = shrink_pngs(figs)
    log(f"{len(figs)} figures, {size / 1e6:.1f} MB")
    write_report(out, cfg, results, env, float(sum(timings.values())), timings)
    log(f"done in {wall:.1f} s: {out / 'REPORT.md'}")
    return results
