"""Is fusion ever worse than its best input? The adaptive rule against every single-modality tracker.

On the three audio-visual analogues (``av-drone``, ``av-speaker``, ``av-motorbike``; 640 x 480 as in
the ``av`` experiment, or their short 320 x 240 form where ``cfg.goal_analogue_quick``) and the
stress conditions of :mod:`vibrotrack.pipeline.synth.stress` (pauses of the target's sound, a loud
second source, a look-alike crossing, an occluder, a still look-alike the target passes behind, an
approaching target, a miscalibrated array), each for ``cfg.goal_seeds``, the experiment tracks with the video
alone (``vtm``), the acoustic maps alone, the paper's fusion rule and the adaptive rule
(:func:`vibrotrack.pipeline.fusion.evaluate.evaluate_sequences`), and writes the verdicts of
:func:`~vibrotrack.pipeline.fusion.evaluate.goals_table`: adaptive's F at least the best single
modality's minus 0.02 and its RSPEV at most the best's plus 2 px on every sequence, and the mean
over the analogues against the fusion paper's F 0.75 and RSPEV 22 px.
"""

from __future__ import annotations

import shutil
import tempfile
from pathlib import Path

import numpy as np

from vibrotrack.pipeline.experiments.report import log, write_csv

__all__ = ["exp_fusion_goals"]

_SECTION = "beyond the fusion paper"


def _sequences(cfg, work):
    """Synthesise every analogue and stress sequence of ``cfg`` into ``work``; returns their folders."""
    from vibrotrack.pipeline.synth.av import make_av_sequence
    from vibrotrack.pipeline.synth.stress import make_stress_sequence

    folders = []
    for seed in cfg.goal_seeds:
        for kind in cfg.goal_analogues:
            log(f"fusion goals: synthesising {kind} seed {seed}")
            make_av_sequence(kind, work / f"{kind}-{seed}", quick=cfg.goal_analogue_quick, seed=seed)
            folders.append(work / f"{kind}-{seed}")
        for cond in cfg.goal_conditions:
            log(f"fusion goals: synthesising stress-{cond} seed {seed}")
            make_stress_sequence(cond, work / f"stress-{cond}-{seed}", seed=seed, size=cfg.goal_stress_size,
                                 duration=cfg.goal_stress_duration, maps=cfg.goal_stress_maps)
            folders.append(work / f"stress-{cond}-{seed}")
    return folders


def exp_fusion_goals(cfg, out):
    """Adaptive fusion against the best single modality on every analogue and stress sequence."""
    from vibrotrack.pipeline.fusion.evaluate import TRACKERS, evaluate_sequences, goals_table, meets_goals

    work = Path(tempfile.mkdtemp(prefix="vibrotrack-goals-"))
    try:
        rows = evaluate_sequences(_sequences(cfg, work), progress=lambda s: log(f"fusion goals: {s}"))
    finally:
        shutil.rmtree(work, ignore_errors=True)
    write_csv(out / "fusion_goals.csv", [{"sequence": r["name"], "tracker": t, "F": r[t]["F"], "RSPEV": r[t]["RSPEV"],
                                          "s_per_frame": r[t]["s_per_frame"]} for r in rows for t in TRACKERS])
    met = [r for r in rows if all(meets_goals(r))]
    speed = {t: float(np.median([r[t]["s_per_frame"] for r in rows])) for t in TRACKERS}
    md = ["Beyond the paper: is fusion ever worse than its best input? Each sequence is tracked by the video "
          "alone (`visible`, the paper's template tracker), the acoustic maps alone (`acoustic`), the paper's "
          "fusion rule (`paper`) and the adaptive rule (`adaptive`, the default of `vibrotrack track`; "
          "docs/method.md §2.7). The analogues are the "
          + ("short 320x240 form" if cfg.goal_analogue_quick else "640x480, 150-frame form (as in the `av` experiment)")
          + " of the three audio-visual scenes; the stress sequences (320x240 unless configured otherwise) each "
          "hold one condition (`pauses` of the target's sound, a loud `second-source`, a look-alike `crossing`, "
          "an `occlusion`, a still look-alike `decoy` the target passes behind, an `approach`, a 1-2 px "
          "`calibration` offset of the array). "
          f"Seeds {', '.join(str(s) for s in cfg.goal_seeds)}. F is the mean F-measure of the box, RSPEV the mean "
          "top-left corner error (px).", "",
          goals_table(rows), "",
          f"Per sequence, adaptive meets both goals (F >= best single modality - 0.02, RSPEV <= best + 2 px) on "
          f"**{len(met)} of {len(rows)}** sequences. Median tracking time per frame over these sequences: "
          + ", ".join(f"{t} {speed[t] * 1e3:.1f} ms" for t in TRACKERS) + ".", ""]
    return {"name": "fusion-goals", "section": _SECTION, "title": "adaptive fusion against its inputs",
            "rows": rows, "met": len(met), "sequences": len(rows), "figures": [], "markdown": "\n".join(md)}
