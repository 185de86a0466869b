"""Fusion against its inputs: every sequence through each single-modality tracker and both fusion rules.

:func:`evaluate_sequences` runs, on sequences in the layout of
:func:`vibrotrack.pipeline.synth.av.make_av_sequence` (``visible.npy``, ``acoustic.npy``,
``groundtruth.txt``, ``meta.json``; the stress sequences of :mod:`vibrotrack.pipeline.synth.stress`
too):

``visible``
    the paper's template tracker on the video alone (``vtm``);
``acoustic``
    the paper's template tracker on the acoustic maps alone (aligned onto the video);
``paper``
    ``FusionTracker(fusion="paper")`` (docs/method.md §2.4);
``adaptive``
    ``FusionTracker(fusion="adaptive")`` (:mod:`.adaptive`),

and measures mean F (FMV) and RSPEV of each. :func:`goals_table` writes the comparison: adaptive
against the best single-modality tracker on each sequence (F within 0.02, RSPEV within 2 px) and the
mean over the analogues.
"""

from __future__ import annotations

import json
import time
from pathlib import Path

import numpy as np

__all__ = ["TRACKERS", "load_sequence", "track_sequence", "evaluate_sequences", "meets_goals", "goals_table"]

#: Trackers compared, in table order.
TRACKERS = ("visible", "acoustic", "paper", "adaptive")


def load_sequence(folder, n_frames=None):
    """Video, acoustic maps aligned onto it, true boxes and frame rate of one sequence folder.

    Returns
    -------
    dict
        ``visible`` ``(T, H, W, 3)`` uint8, ``acoustic`` ``(T, H, W)`` float32, ``truth`` ``(T, 4)``,
        ``fps`` (video), ``name`` (the meta's ``kind`` and seed).
    """
    from vibrotrack.pipeline.fusion.alignment import AlignedStream
    from vibrotrack.pipeline.io.boxes import read_boxes
    from vibrotrack.pipeline.io.maps import MapStream

    d = Path(folder)
    meta = json.loads((d / "meta.json").read_text())
    vis = np.load(d / "visible.npy")
    truth = read_boxes(d / "groundtruth.txt")
    n = min(len(vis), len(truth)) if n_frames is None else min(len(vis), len(truth), int(n_frames))
    ac = np.load(d / "acoustic.npy").astype(np.float32)
    fps_v, fps_a = float(meta["fps_visible"]), float(meta["fps_acoustic"])
    al = AlignedStream(MapStream(ac, fps_a, str(d / "acoustic.npy"), "npy"), vis.shape[1:3], n, fps_v)
    return {"visible": vis[:n], "acoustic": al.frames(0, n), "truth": np.asarray(truth[:n], np.float64),
            "fps": fps_v, "name": f"{meta['kind']} seed {meta.get('seed', 0)}"}


def _run(tracker, streams, n):
    first = tracker.start({k: v[0] for k, v in streams.items()})
    steps = [first] + [tracker.step({k: v[t] for k, v in streams.items()}) for t in range(1, n)]
    return np.stack([s.box for s in steps])


def track_sequence(seq, trackers=TRACKERS, matcher=None):
    """Boxes ``(T, 4)`` of each tracker on one loaded sequence, and its time per frame (seconds).

    ``matcher``: the correlation class every tracker uses (default the Taichi kernel;
    ``vibrotrack.kernels.reference.TemplateMatcher`` for the OpenCV twin)."""
    from vibrotrack.pipeline.fusion.baselines import make_tracker
    from vibrotrack.pipeline.fusion.trackers import FusionTracker

    box = seq["truth"][0]
    opt = {} if matcher is None else {"matcher": matcher}
    vis, ac = seq["visible"], seq["acoustic"]
    n = len(vis)
    both = {"visible": vis, "acoustic": ac}
    build = {
        "visible": lambda: (make_tracker("vtm", {"visible": vis[0]}, box, **opt), {"visible": vis}),
        "acoustic": lambda: (FusionTracker({"acoustic": ac[0]}, box, fusion="paper", **opt), {"acoustic": ac}),
        "paper": lambda: (FusionTracker({"visible": vis[0], "acoustic": ac[0]}, box, fusion="paper", **opt), both),
        "adaptive": lambda: (FusionTracker({"visible": vis[0], "acoustic": ac[0]}, box, fusion="adaptive",
                                           adaptive={"fps": seq["fps"]}, **opt), both),
    }
    out, secs = {}, {}
    for name in trackers:
        tr, streams = build[name]()
        t0 = time.perf_counter()
        out[name] = _run(tr, streams, n)
        secs[name] = (time.perf_counter() - t0) / max(n - 1, 1)
    return out, secs


def evaluate_sequences(folders, n_frames=None, progress=None, matcher=None):
    """F and RSPEV of every tracker on every sequence.

    Parameters
    ----------
    folders : list of path
    n_frames : int, optional
        Track only the first frames.
    progress : callable(str), optional
    matcher : class, optional
        See :func:`track_sequence`.

    Returns
    -------
    list of dict
        One per sequence: ``name``, ``analogue`` (bool: one of the three av kinds), and per tracker
        ``{"F": ..., "RSPEV": ..., "s_per_frame": ...}`` under its name.
    """
    from vibrotrack.pipeline.fusion.metrics import box_metrics
    from vibrotrack.pipeline.synth.av import KINDS

    rows = []
    for f in folders:
        seq = load_sequence(f, n_frames)
        boxes, secs = track_sequence(seq, matcher=matcher)
        row = {"name": seq["name"], "analogue": seq["name"].split(" ")[0] in KINDS}
        for name, b in boxes.items():
            m = box_metrics(b, seq["truth"])
            row[name] = {"F": float(m.mean_fmv), "RSPEV": float(m.mean_rspev), "s_per_frame": secs[name]}
        rows.append(row)
        if progress:
            progress(" ".join([row["name"]] + [f"{k} F {row[k]['F']:.2f} R {row[k]['RSPEV']:.1f}" for k in boxes]))
    return rows


def meets_goals(row, f_margin=0.02, rspev_margin=2.0):
    """``(F goal met, RSPEV goal met)`` of one row of :func:`evaluate_sequences`: adaptive's F >= the
    best single modality's F - ``f_margin``, its RSPEV <= the best single modality's + ``rspev_margin``."""
    best_f = max(row["visible"]["F"], row["acoustic"]["F"])
    best_r = min(row["visible"]["RSPEV"], row["acoustic"]["RSPEV"])
    return row["adaptive"]["F"] >= best_f - f_margin, row["adaptive"]["RSPEV"] <= best_r + rspev_margin


def goals_table(rows, f_margin=0.02, rspev_margin=2.0):
    """Markdown table of the rows of :func:`evaluate_sequences` with the goals' verdicts.

    Per sequence: adaptive's F >= best single modality's F - ``f_margin`` and RSPEV <= best single
    modality's RSPEV + ``rspev_margin``; then the mean over the analogues (goal F >= 0.75, RSPEV <= 22).
    """
    head = "| sequence | " + " | ".join(f"{t} F / RSPEV" for t in TRACKERS) + " | F goal | RSPEV goal |"
    lines = [head, "|" + "---|" * (len(TRACKERS) + 3)]
    for r in rows:
        ok_f, ok_r = meets_goals(r, f_margin, rspev_margin)
        cells = " | ".join(f"{r[t]['F']:.2f} / {r[t]['RSPEV']:.1f}" for t in TRACKERS)
        lines.append(f"| {r['name']} | {cells} | {'met' if ok_f else 'MISSED'} | {'met' if ok_r else 'MISSED'} |")
    ana = [r for r in rows if r["analogue"]]
    if ana:
        mean = {t: (np.mean([r[t]["F"] for r in ana]), np.mean([r[t]["RSPEV"] for r in ana])) for t in TRACKERS}
        cells = " | ".join(f"{mean[t][0]:.2f} / {mean[t][1]:.1f}" for t in TRACKERS)
        fa, ra = mean["adaptive"]
        lines.append(f"| mean of {len(ana)} analogue runs | {cells} | {'met' if fa >= 0.75 else 'MISSED'} (>= 0.75) | "
                     f"{'met' if ra <= 22 else 'MISSED'} (<= 22) |")
    return "\n".join(lines)
