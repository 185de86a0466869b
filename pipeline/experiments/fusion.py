"""The fusion paper's experiment (Tables 3-4, Figures 3 and 5) on synthetic audio-visual sequences.

Each sequence of :func:`~vibrotrack.pipeline.synth.av.make_av_sequence` (drone, speaker, motorbike)
is tracked in one pass by the fusion tracker of docs/method.md §2 (the paper's PAVF) and the
visible-only baselines (VTM, VPF, MIL, CamShift); beyond the paper, by template matching on the
acoustic maps alone, the fusion with feedback, with a vibration map stream when the sequence has
one, and by other fusion rules recomputed from the recorded per-modality estimates. RSPEV and the
F-measure (:func:`~vibrotrack.pipeline.fusion.metrics.box_metrics`) are set beside the paper's.
"""

from __future__ import annotations

import json
import os
import shutil
import tempfile
from pathlib import Path

import numpy as np

from vibrotrack.pipeline.experiments.config import PAPER
from vibrotrack.pipeline.experiments.report import fmt, log, md_table, write_csv

__all__ = ["AV_TRACKERS", "fusion_variants", "exp_av"]

#: The paper's trackers, in its tables' order; those installed are run.
AV_TRACKERS = ("fusion", "vtm", "vpf", "mil", "camshift")
#: Their names in the paper's tables.
_LABELS = {"fusion": "PAVF (fusion)", "vtm": "VTM", "vpf": "VPF", "mil": "MIL", "camshift": "CamShift"}
#: The visible-only trackers among them.
_VISIBLE_ONLY = ("vtm", "vpf", "mil", "camshift")
_SECTION = "the fusion paper"


def fusion_variants(steps, gt):
    """Fusion rules evaluated on the recorded per-modality estimates.

    There is no feedback, so each modality's tracker does not depend on the rule: the paper's
    (docs/method.md §2.4), a gate-aware one, winner-take-all and squared weights.

    Parameters
    ----------
    steps : list of FusionStep
        The fusion tracker's steps (``modalities`` with ``x, y, std, score, gated``).
    gt : ndarray (T, 4)
        True boxes ``x, y, w, h``.

    Returns
    -------
    dict
        Rule name -> ``{"rspev", "fmv", "auc"}``.
    """
    from vibrotrack.pipeline.fusion.metrics import box_metrics
    from vibrotrack.pipeline.fusion.trackers import fusion_weights

    P = np.array([[[m.x, m.y] for m in s.modalities] for s in steps], float)  # (T, N, 2)
    sig = np.array([[m.std for m in s.modalities] for s in steps])
    sc = np.array([[m.score for m in s.modalities] for s in steps])
    gated = np.array([[m.gated for m in s.modalities] for s in steps])
    w, h = steps[0].box[2], steps[0].box[3]
    rules = {}
    rules["paper (w ~ sigma S)"] = fusion_weights(sig, sc)
    # a modality whose peak the gate rejected this frame is not trusted (weight from a zero score)
    rules["gate-aware (ours)"] = fusion_weights(sig, np.where(gated, 0.0, sc))
    wp = fusion_weights(sig, sc)
    wta = np.zeros_like(wp)
    wta[np.arange(len(wp)), wp.argmax(axis=1)] = 1.0
    rules["winner-take-all (ours)"] = wta
    rules["squared (w ~ (sigma S)^2, ours)"] = fusion_weights(sig ** 2, np.clip(sc, 0, None) ** 2)
    out = {}
    for name, W in rules.items():
        xy = (W[:, :, None] * P).sum(axis=1)
        bx = np.column_stack([xy, np.full(len(xy), w), np.full(len(xy), h)])
        bx[0] = steps[0].box
        m = box_metrics(bx, gt)
        out[name] = {"rspev": m.mean_rspev, "fmv": m.mean_fmv, "auc": m.auc}
    return out


# --------------------------------------------------------------------------- one sequence
def _synthesise(cfg, kind, work):
    """Write sequence ``kind`` into ``work/kind``; returns that folder and its ``meta.json``."""
    from vibrotrack.pipeline.synth.av import make_av_sequence

    d = work / kind
    opts = {} if cfg.av_duration is None else {"duration": cfg.av_duration}
    make_av_sequence(kind, d, quick=cfg.av_quick, seed=cfg.seed, **opts)
    return d, json.loads((d / "meta.json").read_text())


def _map_streams(d, meta, frame_shape, n, fps_v, fps_a):
    """The sequence's acoustic maps, and its vibration maps if it has them, aligned to the visible
    frames (:class:`~vibrotrack.pipeline.fusion.alignment.AlignedStream`).

    Returns
    -------
    aligned : dict
        ``"acoustic"`` (and ``"vibration"``) -> AlignedStream.
    acoustic_shape : list of int
        ``[rows, columns]`` of an acoustic map.
    """
    from vibrotrack.pipeline.fusion.alignment import AlignedStream
    from vibrotrack.pipeline.io.maps import MapStream

    ac = np.load(d / "acoustic.npy").astype(np.float32)
    aligned = {"acoustic": AlignedStream(MapStream(ac, fps_a, str(d / "acoustic.npy"), "npy"), frame_shape, n, fps_v,
                                         name="acoustic")}
    vpath = d / "vibration.npy"
    if vpath.exists():
        vm = np.load(vpath).astype(np.float32)
        fps_m = float(meta.get("fps_vibration") or 0) or fps_v
        aligned["vibration"] = AlignedStream(MapStream(vm, fps_m, str(vpath), "npy"), frame_shape, n, fps_v,
                                             name="vibration")
    return aligned, list(ac.shape[1:])


def _trackers(names, box, with_vibration, fps):
    """The trackers of one sequence for :func:`~vibrotrack.pipeline.fusion.run.track_streams`:
    name -> ``(factory, modalities it uses)``."""
    from vibrotrack.pipeline.fusion.baselines import make_tracker
    from vibrotrack.pipeline.fusion.trackers import FusionTracker

    def factory(nm, uses, opts=None):
        return (lambda first: make_tracker(nm, first, box, **(opts or {})), uses)

    paper = {"fusion": "paper"}
    trackers = {nm: factory(nm, ["visible", "acoustic"], paper) if nm == "fusion" else factory(nm, ["visible"])
                for nm in names}
    trackers["fusion+feedback (ours)"] = factory("fusion", ["visible", "acoustic"], {**paper, "feedback": True})
    trackers["adaptive fusion (ours)"] = factory("fusion", ["visible", "acoustic"], {"fusion": "adaptive", "fps": fps})
    trackers["acoustic-tm"] = (lambda first: FusionTracker({"acoustic": first["acoustic"]}, box, fusion="paper"),
                               ["acoustic"])
    if with_vibration:
        trackers["fusion+vibration (ours)"] = factory("fusion", ["visible", "acoustic", "vibration"], paper)
        trackers["adaptive fusion+vibration (ours)"] = factory("fusion", ["visible", "acoustic", "vibration"],
                                                               {"fusion": "adaptive", "fps": fps})
    return trackers


def _measure(steps, gt):
    """Per tracker: mean RSPEV, F, success AUC, precision@20 and the per-frame RSPEV and F."""
    from vibrotrack.pipeline.fusion.metrics import box_metrics

    res = {}
    for nm, st in steps.items():
        m = box_metrics(np.array([s.box for s in st]), gt)
        res[nm] = {"rspev": m.mean_rspev, "fmv": m.mean_fmv, "auc": m.auc, "precision_20": m.precision_20,
                   "per_frame_rspev": m.rspev, "per_frame_fmv": m.fmv}
    return res


def _record_weights(fusion, steps, kind):
    """Add the fusion's per-frame weights ``(T, N)``, their modality names and, where the paper
    quotes a frame's weights, ours at that frame to ``fusion`` (its result dict)."""
    wts = np.array([s.weights for s in steps])
    fusion["weights"] = wts
    fusion["weight_names"] = [mm.name for mm in steps[0].modalities]
    pw = PAPER["av"]["weights"].get(kind)
    if pw and pw[0] < len(wts):
        fusion["weights_at_paper_frame"] = [pw[0], *wts[pw[0]].tolist()]


def _sequence_files(out, kind, res, n, adaptive_steps=None):
    """The per-frame error, F and weight figures (the paper rule's, and the adaptive rule's with its
    confidence terms) and ``av_<name>_frames.csv``; returns the figures."""
    from vibrotrack.pipeline.fusion.adaptive import weight_terms
    from vibrotrack.pipeline.fusion.figures import plot_error_per_frame, plot_fmv_per_frame, plot_weights

    base = kind.replace("av-", "")
    wts, wnames = res["fusion"]["weights"], res["fusion"]["weight_names"]
    plot_error_per_frame({k: v["per_frame_rspev"] for k, v in res.items()}, out / f"av_{base}_rspev.png",
                         title=f"{kind}: top-left corner error per frame (cf. the fusion paper Fig. 3 / 5a)")
    plot_fmv_per_frame({k: v["per_frame_fmv"] for k, v in res.items()}, out / f"av_{base}_fmv.png")
    plot_weights(wts, wnames, out / f"av_{base}_weights.png")
    per = [{"frame": i, **{f"{nm}_{k}": float(v[f"per_frame_{k}"][i]) for nm, v in res.items() for k in ("rspev", "fmv")},
            **{f"weight_{wn}": float(wts[i, j]) for j, wn in enumerate(wnames)}}
           for i in range(n)]
    write_csv(out / f"av_{base}_frames.csv", per)
    figs = [f"av_{base}_rspev.png", f"av_{base}_fmv.png", f"av_{base}_weights.png"]
    if adaptive_steps:
        plot_weights(np.array([s.weights for s in adaptive_steps]), [m.name for m in adaptive_steps[0].modalities],
                     out / f"av_{base}_adaptive_weights.png", terms=weight_terms(adaptive_steps),
                     modes=[s.explanation["mode"] for s in adaptive_steps],
                     rival=[s.explanation["rival_evidence"] for s in adaptive_steps])
        figs.append(f"av_{base}_adaptive_weights.png")
    return figs


def _av_one(cfg, kind, work, out, names):
    """Synthesise one AV sequence, track it with every tracker, measure, plot.

    Returns
    -------
    res : dict
        Tracker name -> its measures (:func:`_measure`; the fusion's also its weights).
    variants : dict or None
        :func:`fusion_variants` (None unless ``cfg.fusion_variants``).
    extra : dict
        The sequence's frames, size, rates and map shape.
    figs : list of str
    """
    from vibrotrack.pipeline.fusion.run import track_streams
    from vibrotrack.pipeline.io.boxes import read_boxes
    from vibrotrack.pipeline.io.sources import open_source

    log(f"av: synthesising {kind}")
    d, meta = _synthesise(cfg, kind, work)
    gt = read_boxes(d / "groundtruth.txt")
    vis = np.load(d / "visible.npy", mmap_mode="r")
    n = min(len(vis), len(gt)) if cfg.av_frames is None else min(len(vis), len(gt), cfg.av_frames)
    fps_v = float(meta.get("fps_visible") or 0) or None
    src = open_source(str(d / "visible.npy"), fps=fps_v, gray=False)
    fps_a = float(meta.get("fps_acoustic") or 0) or None
    H, W = src.frame_shape[:2]
    aligned, acoustic_shape = _map_streams(d, meta, (H, W), n, fps_v, fps_a)
    box = [float(v) for v in gt[0]]
    trackers = _trackers(names, box, "vibration" in aligned, fps_v or 25.0)
    log(f"av: tracking {kind} ({n} frames, {W}x{H}) with {', '.join(trackers)}")
    try:
        steps, _ = track_streams(src, aligned, box, trackers, n, chunk=32)
    finally:
        src.close()
    g = gt[:n]
    res = _measure(steps, g)
    _record_weights(res["fusion"], steps["fusion"], kind)
    variants = fusion_variants(steps["fusion"], g) if cfg.fusion_variants else None
    figs = _sequence_files(out, kind, res, n, steps.get("adaptive fusion (ours)"))
    extra = {"frames": n, "size": [W, H], "fps_visible": fps_v, "fps_acoustic": fps_a,
             "acoustic_shape": acoustic_shape, "vibration_stream": "vibration" in aligned}
    return res, variants, extra, figs


def _run_sequences(cfg, out, names):
    """Every sequence of ``cfg.av_sequences``, each synthesised in a temporary folder (they are
    large: never in the report folder); one sequence's failure does not lose the others'."""
    results, figs, variants, extra, failed = {}, [], {}, {}, {}
    for kind in cfg.av_sequences:
        work = Path(tempfile.mkdtemp(prefix="vibrotrack-av-"))
        try:
            res, var, ex, fg = _av_one(cfg, kind, work, out, names)
        except Exception as exc:
            if os.environ.get("VIBROTRACK_DEBUG"):
                raise
            failed[kind] = " ".join(f"{type(exc).__name__}: {exc}".split())[:300]
            log(f"av: {kind} failed: {failed[kind]}")
            continue
        finally:
            shutil.rmtree(work, ignore_errors=True)
        results[kind], extra[kind] = res, ex
        figs += fg
        if var is not None:
            variants[kind] = var
    return results, variants, extra, figs, failed


# --------------------------------------------------------------------------- the report's text
def _intro(extra, failed):
    md = ["Synthetic analogues of the paper's three acoustic-optical sequences (drone in a room; speaker with "
          "disturbing people and occlusions; small distant motorbike with wind, trees and traffic), from "
          "`vibrotrack.pipeline.synth.av`: "
          + "; ".join(f"{k}: {e['frames']} frames {e['size'][0]}x{e['size'][1]} at {fmt(e['fps_visible'], 0)} fps, "
                      f"acoustic maps {e['acoustic_shape'][1]}x{e['acoustic_shape'][0]} at {fmt(e['fps_acoustic'], 0)} fps"
                      for k, e in extra.items()) + ".", ""]
    if failed:
        md += ["**Failed sequences** (not in the means below): "
               + "; ".join(f"{k}: `{v}`" for k, v in failed.items()), ""]
    return md


def _paper_tables(results, cols, seqs, order):
    """Tables 3 (RSPEV) and 4 (F-measure): ours per sequence and their mean, the paper's in brackets."""
    allseq = PAPER["av"]["sequences"]
    md = []
    for metric, title, nd in (("rspev", "Table 3: RSPEV (px, lower is better)", 2),
                              ("fmv", "Table 4: F-measure (higher is better)", 2)):
        rows = []
        for nm in [n for n in order if n in AV_TRACKERS]:
            pv = PAPER["av"][metric].get(nm) if nm in ("fusion", "vtm", "vpf") else None
            cells = []
            for k in cols:
                i = allseq.index(k) if k in allseq else None
                ours = fmt(results[k][nm][metric], nd) if k in results else "failed"
                cells.append(ours + (f" ({pv[i]:.2f})" if pv and i is not None else ""))
            mean = float(np.mean([results[k][nm][metric] for k in seqs]))
            cells.append(f"**{fmt(mean, nd)}**" + (f" ({pv[3]:.2f})" if pv else ""))
            rows.append([_LABELS.get(nm, nm), *cells])
        pc = PAPER["av"][metric]["cgf"]
        rows.append(["CGF (paper only; not implemented)",
                     *[f"- ({pc[allseq.index(k)]:.2f})" if k in allseq else "-" for k in cols], f"- ({pc[3]:.2f})"])
        md += [f"**{title}** — ours (paper's in brackets)" + ("" if len(seqs) == len(cols) else
                                                             "; our mean over the sequences that ran"), "",
               md_table(["tracker", *cols, "mean"], rows), ""]
    return md


def _claim_check(means):
    """The paragraph testing the paper's claim: fusion beats the visible-only trackers on both measures."""
    best_r = min(means, key=lambda k: means[k][0])
    best_f = max(means, key=lambda k: means[k][1])
    vis_only = [n for n in _VISIBLE_ONLY if n in means]
    beats = [n for n in vis_only if means["fusion"][0] < means[n][0] and means["fusion"][1] > means[n][1]]
    return [f"Claim check (fusion beats the visible-only trackers on both measures): the fusion's mean RSPEV is "
            f"{means['fusion'][0]:.2f} and F {means['fusion'][1]:.2f}; it beats {len(beats)} of {len(vis_only)} "
            f"visible-only trackers on both ({', '.join(beats) or 'none'}). Lowest mean RSPEV: {best_r}; highest "
            f"mean F: {best_f}. Our numbers are not the paper's: the sequences are synthetic analogues, not the "
            "paper's footage (their difficulty is set by the synthesiser), so only the ordering can be compared.", ""]


def _weights_text(results, seqs):
    """The fusion's mean weights per sequence, and its weights at the frames the paper quotes."""
    wl = []
    for k in seqs:
        f = results[k]["fusion"]
        wm = np.asarray(f["weights"]).mean(axis=0)
        line = f"{k}: mean weights " + ", ".join(f"{nm} {v:.2f}" for nm, v in zip(f["weight_names"], wm))
        if "weights_at_paper_frame" in f:
            fr, *wv = f["weights_at_paper_frame"]
            pw = PAPER["av"]["weights"][k]
            line += (f"; at frame {fr}: " + ", ".join(f"{nm} {v:.3f}" for nm, v in zip(f["weight_names"], wv))
                     + f" (paper: visible {pw[1]}, audio {pw[2]})")
        wl.append("- " + line)
    return ["Fusion weights:", "", *wl, ""]


def _beyond_paper(results, variants, extra, cols, seqs, order, means):
    """The table of our trackers and fusion rules (RSPEV / F per sequence), and which rule is best."""
    ours_rows = []
    for nm in [n for n in order if "ours" in n or n == "acoustic-tm"]:
        ours_rows.append([nm, *[f"{fmt(results[k][nm]['rspev'])} / {fmt(results[k][nm]['fmv'])}" if k in results
                                else "failed" for k in cols], f"{fmt(means[nm][0])} / {fmt(means[nm][1])}"])
    vseq = [k for k in seqs if k in variants]
    vn = list(variants[vseq[0]]) if vseq else []
    for v in vn:
        r_ = [variants[k][v] for k in vseq]
        ours_rows.append([f"fusion rule: {v}", *[f"{fmt(variants[k][v]['rspev'])} / {fmt(variants[k][v]['fmv'])}"
                                                 if k in variants else "failed" for k in cols],
                          f"{fmt(np.mean([x['rspev'] for x in r_]))} / {fmt(np.mean([x['fmv'] for x in r_]))}"])
    md = ["**Beyond the paper (ours)** — RSPEV / F per sequence. `acoustic-tm`: template matching on the "
          "acoustic maps alone; `fusion+feedback`: the fused estimate fed back as every modality's previous "
          "position (the gate then follows the fused track); `adaptive fusion`: the default rule of "
          "`vibrotrack track` (confidence-aware weights, a motion prior, loss recovery, anchored template "
          "updates; docs/method.md §2.7); fusion rules recomputed from the same per-modality "
          "estimates as `PAVF`: gate-aware (a modality whose peak the gate rejected in this frame gets weight 0), "
          "winner-take-all (the modality with the largest sigma S), squared weights. "
          + ("`fusion+vibration`: N-modality fusion with the sequence's vibration map stream."
             if any(e["vibration_stream"] for e in extra.values()) else
             "The synthetic AV sequences carry no vibration stream (their video is not high-frame-rate), so the "
             "N-modality fusion with the vibration map is evaluated on the multicopter scenes of §4 instead "
             "(`fusion visible+vibration` there)."), "",
          md_table(["variant", *cols, "mean"], ours_rows), ""]
    if vn:
        paper_rule = float(np.mean([variants[k]["paper (w ~ sigma S)"]["rspev"] for k in vseq]))
        best_v = min(vn, key=lambda v: np.mean([variants[k][v]["rspev"] for k in vseq]))
        bv = float(np.mean([variants[k][best_v]["rspev"] for k in vseq]))
        gain = paper_rule - bv
        md.append(f"Best fusion rule by mean RSPEV: {best_v} ({bv:.2f} px against the paper's rule's "
                  f"{paper_rule:.2f} px). " + (
                      "The paper's rule is the best of those tried." if best_v.startswith("paper") else
                      f"The gain, {gain:.2f} px, is under 1 px: no variant helps measurably here." if gain < 1.0 else
                      f"A gain of {gain:.2f} px, measured on these synthetic sequences only; not a general result."))
    return md


def exp_av(cfg, out):
    """The fusion paper's Tables 3-4 and Figures 3/5 on the synthetic AV sequences of ``cfg.av_sequences``."""
    from vibrotrack.pipeline.fusion.baselines import available_trackers

    names = [n for n in AV_TRACKERS if n in available_trackers()]
    results, variants, extra, figs, failed = _run_sequences(cfg, out, names)
    write_csv(out / "av.csv", [{"sequence": k, "tracker": nm, **{m: r[m] for m in ("rspev", "fmv", "auc", "precision_20")}}
                               for k, res in results.items() for nm, r in res.items()])
    allseq = PAPER["av"]["sequences"]
    cols = [k for k in allseq if k in cfg.av_sequences] + [k for k in cfg.av_sequences if k not in allseq]
    seqs = [k for k in cols if k in results]
    md = _intro(extra, failed)
    if not seqs:
        md.append("No sequence could be tracked.")
        return {"name": "av", "section": _SECTION, "title": "audio-visual fusion", "failed": failed,
                "figures": figs, "markdown": "\n".join(md)}
    order = list(results[seqs[0]])
    means = {nm: (float(np.mean([results[k][nm]["rspev"] for k in seqs])),
                  float(np.mean([results[k][nm]["fmv"] for k in seqs]))) for nm in order}
    md += _paper_tables(results, cols, seqs, order)
    md += _claim_check(means)
    md += _weights_text(results, seqs)
    md += _beyond_paper(results, variants, extra, cols, seqs, order, means)
    return {"name": "av", "section": _SECTION, "title": "audio-visual fusion (Tables 3-4)",
            "results": results, "variants": variants, "sequences": extra, "failed": failed, "figures": figs,
            "markdown": "\n".join(md)}
