"""How the experiments' results are written: numbers and tables for the text, CSV rows, the JSON
document and ``REPORT.md``; progress lines on stderr.
"""

from __future__ import annotations

import csv
import json
import math
import sys
import time
from dataclasses import asdict
from pathlib import Path

import numpy as np

from vibrotrack.pipeline.experiments.config import FILTER_ORDER, PAPER

__all__ = ["HEADINGS", "log", "fmt", "md_table", "finite_range", "clean_json", "to_json", "write_csv",
           "merge_previous", "previous_report", "write_report"]

#: Report section heading of each experiment.
HEADINGS = {
    "brightness": "§3.1 Brightness (aperture)", "defocus": "§3.2 Defocus blur", "scale": "§3.3 Apparent scale",
    "orientation": "§3.4 Orientation", "rotation": "§3.5 Rotation speed (band selectivity)",
    "moving-fan": "§3.6 Moving fan over blade wallpaper", "moving-background": "§3.7 Moving wallpaper",
    "multicopter-trees": "§4.1 Multicopter over trees and a building",
    "multicopter-people": "§4.2 Multicopter in front of walking people",
    "av": "The fusion paper: audio-visual fusion tracking (Tables 3-4, Figures 3 and 5)",
    "fusion-goals": "Beyond the fusion paper: adaptive fusion against its best input",
}


def log(msg):
    """One time-stamped progress line on stderr."""
    print(f"[experiments {time.strftime('%H:%M:%S')}] {msg}", file=sys.stderr, flush=True)


def fmt(v, nd=2):
    """A number for a table, with ``nd`` decimals: ``-`` for None or NaN, ``str(v)`` for a non-number."""
    if v is None:
        return "-"
    try:
        v = float(v)
    except (TypeError, ValueError):
        return str(v)
    return "-" if not math.isfinite(v) else f"{v:.{nd}f}"


def md_table(header, rows):
    """A Markdown table of ``header`` (list of str) and ``rows`` (lists of cells)."""
    out = ["| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
    out += ["| " + " | ".join(str(c) for c in r) + " |" for r in rows]
    return "\n".join(out)


def finite_range(vals):
    """``(min, max)`` of the finite values among ``vals`` (None skipped); ``(nan, nan)`` if none."""
    v = np.asarray([x for x in vals if x is not None and np.isfinite(x)], float)
    return (float(v.min()), float(v.max())) if v.size else (np.nan, np.nan)


def clean_json(o):
    """``o`` with NumPy arrays and scalars as Python lists and numbers, dict keys as str, and
    non-finite floats as None (JSON has no NaN)."""
    if isinstance(o, dict):
        return {str(k): clean_json(v) for k, v in o.items()}
    if isinstance(o, (list, tuple)):
        return [clean_json(v) for v in o]
    if isinstance(o, np.ndarray):
        return clean_json(o.tolist())
    if isinstance(o, (np.integer,)):
        return int(o)
    if isinstance(o, (float, np.floating)):
        return None if not math.isfinite(float(o)) else float(o)
    return o


def to_json(results, keep_markdown=False):
    """The experiments' results ready for ``experiments.json``.

    Parameters
    ----------
    results : dict
        Experiment name -> its result dict.
    keep_markdown : bool
        Keep each experiment's ``markdown`` (so a later ``--only`` run can rebuild the report);
        without it every ``markdown`` key is dropped.

    Returns
    -------
    dict
    """
    def strip(o, top=True):
        if isinstance(o, dict):
            return {k: strip(v, False) for k, v in o.items() if k != "markdown" or (keep_markdown and not top)}
        return o

    return clean_json({k: strip(v, False) for k, v in results.items()} if keep_markdown else strip(results))


def write_csv(path, rows):
    """Write ``rows`` (dicts with the first row's keys) as CSV; None and non-finite floats become
    empty cells. Returns the file's name, or None (nothing written) when there are no rows."""
    if not rows:
        return None
    keys = list(rows[0])
    with open(path, "w", newline="") as fh:
        wr = csv.DictWriter(fh, fieldnames=keys)
        wr.writeheader()
        for r in rows:
            wr.writerow({k: ("" if r.get(k) is None or (isinstance(r.get(k), float) and not math.isfinite(r[k]))
                             else r[k]) for k in keys})
    return Path(path).name


def _report_sections(path):
    """``{heading: text}`` of an existing REPORT.md (figure links dropped: the report re-adds them)."""
    sections, cur = {}, None
    for line in Path(path).read_text().splitlines():
        if line.startswith("## "):
            cur = line[3:].strip()
            sections[cur] = []
        elif cur is not None and not line.startswith("!["):
            sections[cur].append(line)
    return {k: "\n".join(v).strip() for k, v in sections.items()}


def previous_report(out, cfg):
    """The report already in ``out``: ``(its experiments.json, the first configuration field that
    differs from ``cfg`` or None)``; ``(None, None)`` where there is none or it cannot be read."""
    prev_path = Path(out) / "experiments.json"
    if not prev_path.exists():
        return None, None
    try:
        prev = json.loads(prev_path.read_text())
    except (OSError, ValueError):
        return None, None
    mine = clean_json(asdict(cfg))
    theirs = prev.get("config", {})
    differs = next((k for k in mine if theirs.get(k) != mine[k]), None)
    return prev, differs


def merge_previous(out, cfg, names, results, timings):
    """Keep the other experiments of a report already in ``out``, so that one experiment can be rerun.

    Parameters
    ----------
    out : Path
        The output folder; its ``experiments.json`` (and ``REPORT.md``, for sections that the JSON
        lacks) is read if present.
    cfg : Config
        The previous report is merged only if it was made with the same configuration.
    names : sequence of str
        Every experiment, in report order.
    results, timings : dict
        This run's results and wall times (s) by experiment name.

    Returns
    -------
    results, timings : dict
        In report order: this run's experiments, and the previous report's others (their numbers,
        sections, figures and timings).
    """
    prev, differs = previous_report(out, cfg)
    if prev is None:
        return results, timings
    if differs is not None:
        log("the report already in the output folder has another configuration: not merged")
        return results, timings
    sections = _report_sections(out / "REPORT.md") if (out / "REPORT.md").exists() else {}
    merged, mtimes = {}, {}
    for n in names:
        if n in results:
            merged[n], mtimes[n] = results[n], timings[n]
        elif n in prev.get("results", {}):
            r = dict(prev["results"][n])
            if "markdown" not in r:
                r["markdown"] = sections.get(HEADINGS.get(n, n), "")
            if r.get("error") or r["markdown"]:
                merged[n] = r
                mtimes[n] = float(prev.get("timings_s", {}).get(n, 0.0))
    log(f"merged with the previous report's {', '.join(k for k in merged if k not in results) or 'nothing'}")
    return merged, mtimes


def _header(cfg, env, wall_s):
    """The report's opening paragraphs: how, where and with what it was made."""
    return ["# vibrotrack: the papers' experiments on synthetic analogues", "",
            f"Generated by `vibrotrack experiments` (configuration `{cfg.name}`) on {time.strftime('%Y-%m-%d %H:%M UTC', time.gmtime())}. "
            f"Wall time {wall_s / 60:.1f} min"
            + (f" (summed over two runs: {', '.join(env['sections_from_previous_run'])} from an earlier run of the "
               "same configuration)" if env.get("sections_from_previous_run") else "")
            + f" on {env['cpu_count']} CPU cores shared with other jobs; Taichi arch "
            f"`{env['arch']}`; vibration feature `{env['vibration_feature']}`"
            + ("" if env["taichi_kernel"] else " (the NumPy reference twin: the Taichi kernel was not wired in)")
            + f"; OpenCV {env['opencv']}"
            + (f"; load average at the end {env['load_average_1_5_15'][1]:.1f} (5 min) on {env['cpu_count']} cores"
               if env.get("load_average_1_5_15") else "") + ".", "",
            ("" if cfg.name == "full" else
             f"This is the `{cfg.name}` configuration (smaller frames, shorter scenes"
             + (f", orientation at {', '.join(str(a) for a in cfg.angles)} degrees"
                if tuple(cfg.angles) != tuple(range(0, 91, 5)) else "")
             + (f", rotation at {', '.join(str(v) for v in cfg.rps)} rps" if tuple(cfg.rps) != tuple(range(26, 45)) else "")
             + "), not the full one; `vibrotrack experiments --out DIR` runs the full one."), "",
            "Every number and figure below is measured by the command; only the papers' numbers are typed in "
            "(\"Pixel-Level and Robust Vibration Source Sensing in High-Frame-Rate Video Analysis\", the vibration "
            "paper; \"Visual Object Tracking by Fusion of Audio Imaging in Template Matching Framework\", the fusion "
            "paper). **The scenes are synthetic analogues rendered by `vibrotrack.pipeline.synth` (`hfr` and `av`), "
            "not the papers' footage**: where our numbers differ from the papers', that is the first reason, and the "
            "text says so where the cause is known. `docs/experiments.md` describes the experiments and "
            "`docs/method.md` the methods.", "",
            f"Frames: fans {cfg.fan_size}x{cfg.fan_size} (the paper: 512x512) for {cfg.fan_duration:g} s per setting "
            f"(moving scenes {cfg.moving_duration:g} s), multicopter {cfg.mc_size}x{cfg.mc_size} for "
            f"{cfg.mc_duration:g} s (the paper: 512x512, 15 s): reduced to fit the run time, so pixel counts are "
            "smaller than the paper's by about the square of the size ratio.", "",
            "Feature parameters (docs/method.md §1): fans fs 2000, f0 110, hw 10, T0 9 ms, dTf 36 ms, theta1 30, theta2 0.5; "
            "multicopter fs 1000, f0 80, hw 20, T0 1/f0, dTf 44 ms, theta1 20, theta2 0.5; Butterworth band-pass of "
            f"order {FILTER_ORDER} (2 second-order sections). K, G and G/K are averaged over the extracted pixels "
            f"on the target (a disc around the true fan) at {cfg.n_maps} frames after the warm-up; 'px elsewhere' "
            "counts vibration pixels away from the target (distractor fans, wallpaper).", ""]


def _summary_line(name, r):
    """The ``ours (measured)`` cell of experiment ``name``'s row in the summary table."""
    if "rows" in r and name in ("brightness", "defocus", "scale", "orientation"):
        lo, hi = finite_range([x["ratio"] for x in r["rows"]])
        det = sum(1 for x in r["rows"] if x["count"] > 0)
        return f"G/K {fmt(lo)}-{fmt(hi)}; target extracted in {det}/{len(r['rows'])} settings"
    if name == "rotation":
        b = r["band_rps"]
        return f"centre fan extracted at {b[0]}-{b[1]} rps (paper 33-41)" if b[0] is not None else "never extracted"
    if "summary" in r and name.startswith("moving"):
        s = r["summary"]
        return f"G/K mean {fmt(s['ratio_mean'])}; detected in {s['detected_fraction'] * 100:.0f} % of frames"
    if name.startswith("multicopter"):
        s = r["summary"]
        lost = ", ".join(f"{t['tracker']} {t['lost_fraction'] * 100:.0f} %" for t in r["trackers"])
        return (f"median centroid error {fmt(s['err_median'], 1)} px, {s['count_min']}-{s['count_max']} px; lost: {lost}")
    if name == "av":
        seqs = list(r.get("results") or ())
        if not seqs:
            return "no sequence ran"
        m = {nm: (np.mean([r["results"][k][nm]["rspev"] for k in seqs]), np.mean([r["results"][k][nm]["fmv"] for k in seqs]))
             for nm in ("fusion", "vtm", "vpf") if nm in r["results"][seqs[0]]}
        return "mean RSPEV / F: " + ", ".join(f"{k} {v[0]:.1f} / {v[1]:.2f}" for k, v in m.items())
    if name == "fusion-goals":
        return f"adaptive fusion at least as good as its best input on {r['met']} of {r['sequences']} sequences"
    return ""


def _summary(results):
    """The summary table: each experiment, the paper's finding and ours."""
    rows = []
    for name, r in results.items():
        paper = PAPER.get(name, {}).get("text", "Tables 3-4: fusion best on both measures (RSPEV 22.17, F 0.75 mean)"
                                        if name == "av" else "not in the paper" if name == "fusion-goals" else "")
        if r.get("error"):
            ours = f"FAILED: {r['error']}"
        elif r.get("skipped"):
            ours = r["skipped"]
        else:
            ours = _summary_line(name, r)
        rows.append([HEADINGS.get(name, name), paper, ours])
    return md_table(["experiment", "paper", "ours (measured)"], rows)


def write_report(out, cfg, results, env, wall_s, timings=None):
    """Write ``out/REPORT.md`` from the experiments' results.

    Parameters
    ----------
    out : Path
        Output folder (the figures the results name are already in it).
    cfg : Config
    results : dict
        Experiment name -> its result dict (``markdown``, ``figures``; ``error`` or ``skipped``).
    env : dict
        The run's environment (arch, feature, OpenCV, cores, load, ``sections_from_previous_run``).
    wall_s : float
        Total wall time (s).
    timings : dict, optional
        Wall time (s) by experiment, for the run-time table.

    Returns
    -------
    Path
        The report.
    """
    lines = _header(cfg, env, wall_s) + ["## Summary", "", _summary(results), ""]
    for name, r in results.items():
        lines += [f"## {HEADINGS.get(name, name)}", ""]
        if r.get("error"):
            lines += [f"This experiment failed: `{r['error']}`.", ""]
            continue
        lines += [r["markdown"], ""]
        for fgr in r.get("figures", []):
            lines += [f"![{fgr}]({fgr})", ""]
    if timings:
        lines += ["## Run time", "", md_table(["experiment", "wall time [s]"],
                                              [[n, f"{t:.1f}"] for n, t in timings.items()]
                                              + [["total", f"{wall_s:.1f}"]]), ""]
    lines += ["## Files", "", "`experiments.json` holds every number above (and the per-frame series); one CSV per "
              "experiment holds its rows.", ""]
    (out / "REPORT.md").write_text("\n".join(lines))
    return out / "REPORT.md"
