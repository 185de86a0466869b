"""The vibration paper's multicopter flights (§4): the vibration feature against appearance trackers.

A synthetic quadcopter flies over trees and a building, or in front of walking people
(:func:`~vibrotrack.pipeline.synth.hfr.render_multicopter_scene`). The vibration feature
(docs/method.md §1) localises its propellers; OpenCV's appearance trackers, and beyond the paper
template matching on the gray frames, on the vibration map ``G`` and on both fused (docs/method.md
§2), are started on a 32 x 24 box and compared with the truth.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from vibrotrack.pipeline.experiments.config import MC_PARAMS, PAPER
from vibrotrack.pipeline.experiments.figures import trackers_figure
from vibrotrack.pipeline.experiments.report import fmt, log, md_table, write_csv
from vibrotrack.pipeline.experiments.vibration import evenly_spaced, localizer, region_stats, run_feature

__all__ = ["appearance_trackers", "trimmed_centroid", "exp_multicopter_trees", "exp_multicopter_people",
           "BOX_W", "BOX_H"]

#: The trackers' box (px): the paper's 32 x 24 around the multicopter.
BOX_W, BOX_H = 32, 24
#: OpenCV appearance trackers of the paper, in its order; those installed are run.
_APPEARANCE = ("mil", "kcf", "tld", "medianflow", "boosting")


def appearance_trackers():
    """The paper's OpenCV appearance trackers that this OpenCV provides (list of names)."""
    from vibrotrack.pipeline.fusion.baselines import available_trackers

    have = available_trackers()
    return [n for n in _APPEARANCE if n in have]


def trimmed_centroid(xs, ys, half):
    """Mean of the pixels within ``half`` px (per axis) of their per-axis median.

    A centroid that ignores a minority of stray pixels far from the target (one mean-shift step
    from the median).

    Parameters
    ----------
    xs, ys : ndarray (n,)
        Pixel coordinates, ``n >= 1``.
    half : float

    Returns
    -------
    (float, float)
    """
    mx, my = np.median(xs), np.median(ys)
    sel = (np.abs(xs - mx) <= half) & (np.abs(ys - my) <= half)
    return float(xs[sel].mean()), float(ys[sel].mean())


@dataclass
class _Flight:
    """One rendered flight and what the feature found in it.

    Attributes
    ----------
    frames : ndarray (T, S, S)
        Gray frames.
    truth : dict
        The scene's truth (``cx``, ``cy`` ``(T,)``, ``box`` ``(T, 4)`` as ``x0, y0, x1, y1``).
    lag_s : float
        The feature windows' lag (s).
    times : ndarray (T,)
        Frame times (s).
    w0 : int
        First valid frame (after the warm-up).
    tstep : int
        Frames between tracked frames.
    track_frames : list of int
        The frames the trackers see.
    table : dict of ndarray (T,)
        The localiser's per-frame table.
    stats : dict
        Frame -> :func:`region_stats` on the multicopter's box (+4 px), at every mapped frame.
    g_maps : dict
        Tracked frame -> its ``G`` map ``(S, S)`` float32.
    trimmed : dict
        Tracked frame -> :func:`trimmed_centroid` of its vibration pixels (None where there are none).
    panels : dict
        Frame -> ``{"I", "K", "G", "ratio", "V"}`` of the figure's frames.
    feature_s : float
        Time spent in the feature (s).
    """

    frames: np.ndarray
    truth: dict
    lag_s: float
    times: np.ndarray
    w0: int
    tstep: int
    track_frames: list
    table: dict
    stats: dict
    g_maps: dict
    trimmed: dict
    panels: dict
    feature_s: float


def _fly(cfg, name, background, people):
    """Render the flight and run the feature, keeping the measures the experiment needs."""
    from vibrotrack.pipeline.synth.hfr import render_multicopter_scene

    S = cfg.mc_size
    fps = MC_PARAMS["fps"]
    log(f"{name}: rendering {cfg.mc_duration:g} s at {S}x{S}")
    frames, truth, _ = render_multicopter_scene(size=S, fps=fps, duration=cfg.mc_duration, background=background,
                                                people=people, seed=cfg.seed)
    loc = localizer(MC_PARAMS)
    T = len(frames)
    w0 = min(loc.warmup_frames(), T - 1)
    tstep = max(1, int(round(fps / cfg.tracker_fps)))
    track_frames = list(range(w0, T, tstep))
    panel_frames = set(evenly_spaced(w0, T - 1, cfg.n_panels).tolist())
    log(f"{name}: feature")
    res = run_feature(loc, frames, sorted(set(track_frames) | panel_frames), chunk=cfg.chunk)
    stats, g_maps, trimmed, panels = {}, {}, {}, {}
    for m, mp in res.maps.items():
        if m in panel_frames:
            panels[m] = {k: np.array(v) for k, v in mp.items()}
        if m in track_frames:
            g_maps[m] = np.array(mp["G"], np.float32)
            ys, xs = np.nonzero(mp["V"])
            trimmed[m] = trimmed_centroid(xs, ys, BOX_W) if xs.size else None
        x0, y0, x1, y1 = truth["box"][m]
        region = np.zeros(frames.shape[1:], bool)
        region[max(int(y0) - 4, 0):int(y1) + 5, max(int(x0) - 4, 0):int(x1) + 5] = True
        stats[m] = region_stats(mp, region)
    return _Flight(frames, truth, loc.lag_s, np.arange(T) / fps, w0, tstep, track_frames, res.table, stats, g_maps,
                   trimmed, panels, res.elapsed_s)


def _appearance_boxes(name, frames, track_frames, box0):
    """Each installed appearance tracker's boxes ``(N, 4)`` on the tracked frames."""
    from vibrotrack.pipeline.fusion.baselines import make_tracker

    f0 = track_frames[0]
    boxes = {}
    for tn in appearance_trackers():
        log(f"{name}: tracker {tn} on {len(track_frames)} frames")
        trk = make_tracker(tn, {"visible": frames[f0]}, box0)
        bx = [trk.start({"visible": frames[f0]}).box]
        for m in track_frames[1:]:
            bx.append(trk.step({"visible": frames[m]}).box)
        boxes[tn] = np.array(bx)
    return boxes


def _template_boxes(name, fl, box0):
    """Template matching on the gray frames (``vtm``), on ``G`` (``vibration-tm``) and both fused."""
    from vibrotrack.pipeline.fusion.trackers import FusionTracker

    log(f"{name}: template matching and fusion (visible + vibration)")
    vis = np.stack([fl.frames[m] for m in fl.track_frames])
    vib = np.stack([fl.g_maps[m] for m in fl.track_frames])
    boxes = {}
    for tn, mods in (("vtm", {"visible": vis}), ("vibration-tm", {"vibration": vib}),
                     ("fusion visible+vibration", {"visible": vis, "vibration": vib})):
        ft = FusionTracker({k: v[0] for k, v in mods.items()}, box0, fusion="paper")
        st = [ft.start({k: v[0] for k, v in mods.items()})] + ft.step_batch({k: v[1:] for k, v in mods.items()})
        boxes[tn] = np.array([s.box for s in st])
    return boxes


def _centre_boxes(centres, box0):
    """Boxes ``(N, 4)`` of the tracker's size around ``centres`` (``(cx, cy)`` or None), the last
    box held (``box0`` before the first) where a frame has no centre."""
    bxs = np.array([[c[0] - BOX_W / 2, c[1] - BOX_H / 2, BOX_W, BOX_H] if c else [np.nan] * 4 for c in centres])
    last = np.array(box0, float)
    for i in range(len(bxs)):
        if np.isfinite(bxs[i]).all():
            last = bxs[i]
        else:
            bxs[i] = last
    return bxs


def _tracker_rows(boxes, gt):
    """Per tracker: the measures of the report's table, and its centre error ``(N,)``."""
    from vibrotrack.pipeline.fusion.metrics import box_metrics

    rows, errors = [], {}
    for tn, bx in boxes.items():
        mt = box_metrics(bx, gt)
        ce = mt.center_error
        errors[tn] = ce
        rows.append({"tracker": tn, "median_err_px": float(np.median(ce)), "final_err_px": float(ce[-1]),
                     "lost_fraction": float(np.mean(ce > BOX_W / 2)), "iou": mt.mean_iou, "auc": mt.auc,
                     "precision_20": mt.precision_20})
    return rows, errors


def _figures(out, name, background, fl, boxes, errors, gt):
    """The centroid against the truth, the trajectory, the maps and the trackers' errors."""
    from vibrotrack.pipeline.vibration.figures import panel_grid, timeseries, trajectory

    truth, times = fl.truth, fl.times
    ttab = {"time_s": times, "cx": fl.table["cx"], "cy": fl.table["cy"], "valid": fl.table["valid"],
            "count": fl.table["count"]}
    timeseries(ttab, out / f"{name}_xy.png", truth={"time_s": times, "cx": truth["cx"], "cy": truth["cy"]},
               title=f"the vibration paper §4 ({background}): centroid vs truth, extracted pixels (ours)")
    figs = [f"{name}_xy.png"]
    trajectory(ttab, fl.frames[0], out / f"{name}_trajectory.png", truth={"cx": truth["cx"], "cy": truth["cy"]},
               title=f"xy trajectory over frame 0 ({background})")
    figs.append(f"{name}_trajectory.png")
    if fl.panels:
        panel_grid(fl.panels, out / f"{name}_maps.png", fps=MC_PARAMS["fps"],
                   title=f"multicopter ({background}): input, K, G, G/K, V")
        figs.append(f"{name}_maps.png")
    figs.append(trackers_figure(out / f"{name}_trackers.png", times[fl.track_frames], errors, boxes, gt[-1],
                                fl.frames[fl.track_frames[-1]], BOX_W / 2))
    return figs


def _summary(fl, err, err_lag, det):
    """The feature's numbers over the flight: detections, pixel counts and centroid errors."""
    valid = fl.table["valid"]
    cnt = fl.table["count"][valid]
    T = len(fl.frames)
    fps = MC_PARAMS["fps"]
    return {"frames": T, "valid_frames": int(valid.sum()), "detected_fraction": float(det.sum() / max(valid.sum(), 1)),
            "count_min": int(cnt[cnt > 0].min()) if (cnt > 0).any() else 0, "count_max": int(cnt.max()) if cnt.size else 0,
            "count_median": float(np.median(cnt)) if cnt.size else np.nan,
            "err_median": float(np.nanmedian(err[det])) if det.any() else np.nan,
            "err_p95": float(np.nanpercentile(err[det], 95)) if det.any() else np.nan,
            "err_max": float(np.nanmax(err[det])) if det.any() else np.nan,
            "err_lag_median": float(np.nanmedian(err_lag[det])) if det.any() else np.nan,
            "lag_s": fl.lag_s, "feature_s": fl.feature_s, "tracker_frames": len(fl.track_frames),
            "tracker_fps": fps / fl.tstep, "size": fl.frames.shape[1], "duration_s": T / fps}


def _claim_check(trk_rows, stray_mean):
    """The paragraph testing the paper's claim that the appearance trackers lose the target more
    often than the vibration feature (empty when no appearance tracker ran)."""
    app = [r for r in trk_rows if r["tracker"] in appearance_trackers()]
    if not app:
        return []
    vib_lost = trk_rows[0]["lost_fraction"]
    med_lost = trk_rows[1]["lost_fraction"]
    worse = [r["tracker"] for r in app if r["lost_fraction"] > vib_lost]
    return ["", f"Claim check: the vibration centroid (the paper's mean) is lost in {vib_lost * 100:.0f} % of the "
            f"tracked frames (our trimmed centroid: {med_lost * 100:.0f} %); "
            + ", ".join(f"{r['tracker']} in {r['lost_fraction'] * 100:.0f} %" for r in app) + ". "
            + (f"{', '.join(worse)} lose the target more often than the vibration feature, as the paper says."
               if len(worse) == len(app) else
               "Here the paper's claim does not hold: not every appearance tracker loses the target more often. "
               "The synthetic multicopter is a dark, high-contrast shape, often on a smooth sky, easier for "
               "appearance trackers than the paper's low-resolution footage"
               + ("; and the mean centroid is pulled off by stray vibration pixels on the walkers' moving edges "
                  "(a hard edge crossing a pixel is a step, with energy in the 60-100 Hz band)"
                  if stray_mean > 0.5 else "") + ".")]


def _markdown(name, background, people, fl, summary, pos_rows, trk_rows):
    p = PAPER[name]
    S, T, fps = fl.frames.shape[1], len(fl.frames), MC_PARAMS["fps"]
    pdev = max(max(abs(a_[0] - b_[0]), abs(a_[1] - b_[1])) for a_, b_ in zip(p["truth"], p["detected"]))
    n_people = people + (4 if background == "walking-persons" else 0)
    md = [f"Paper: {p['text']}. Its six positions deviate from the red body's by at most {pdev} px per axis.", "",
          f"Ours: a synthetic quadcopter (four 2-blade propellers flickering at 80-100 Hz) over {background} with "
          f"{n_people} walking people swinging their arms and trees swaying.", "",
          md_table(["measure", "paper (512x512, 15 s)", f"ours ({S}x{S}, {T / fps:g} s)"],
                   [["extracted pixels per frame (min-max)", f"{p['count'][0]}-{p['count'][1]}",
                     f"{summary['count_min']}-{summary['count_max']} (median {fmt(summary['count_median'], 0)})"],
                    ["valid frames with a detection", "-", f"{summary['detected_fraction'] * 100:.1f} %"],
                    ["centroid error [px] median / 95 % / max", f"<= ~{p['max_dev_px']} (6 samples)",
                     f"{fmt(summary['err_median'], 1)} / {fmt(summary['err_p95'], 1)} / {fmt(summary['err_max'], 1)}"],
                    ["median error vs truth delayed by the window lag", "-", fmt(summary["err_lag_median"], 1)]]),
          "", "Sampled positions (truth = body centre; ours = centroid of the vibration pixels):", "",
          md_table(["t [s]", "truth", "ours", "error [px]"], pos_rows), "",
          f"Trackers initialised on a 32x24 box at t = {fl.times[fl.track_frames[0]]:.3f} s (the first valid frame) "
          f"and stepped at {fps / fl.tstep:g} fps (every {fl.tstep}th frame: OpenCV's MIL costs ~0.1 s a frame here, "
          "too slow for every 1000-fps frame). Lost = centre error > 16 px. The OpenCV trackers available here: "
          f"{', '.join(appearance_trackers()) or 'none'} (KCF, TLD, MedianFlow and Boosting need opencv-contrib, "
          "not installed). Beyond the paper (ours): `vibration trimmed centroid` is the mean of the vibration pixels "
          "within 32 px of their per-axis median (it ignores a minority of stray pixels far from the target); `vtm`, "
          "`vibration-tm` and `fusion visible+vibration` are the fusion paper's template matching on the gray frames, "
          "on the vibration map G, and the two fused (N-modality fusion with the vibration map).", "",
          md_table(["tracker", "median error [px]", "final error [px]", "lost (fraction of frames)", "mean IoU",
                    "success AUC", "precision@20"],
                   [[r["tracker"], fmt(r["median_err_px"], 1), fmt(r["final_err_px"], 1), fmt(r["lost_fraction"]),
                     fmt(r["iou"]), fmt(r["auc"]), fmt(r["precision_20"])] for r in trk_rows]),
          "", f"Vibration pixels away from the multicopter (outside its box + 4 px): {fmt(summary['stray_mean'], 1)} "
          f"per mapped frame on average, in {fmt(summary['stray_frames'] * 100, 0)} % of the mapped frames."]
    return md + _claim_check(trk_rows, summary["stray_mean"])


def _mc_experiment(cfg, out, name, background, people):
    """§4 on one background: the feature's centroid and the trackers against the truth."""
    fl = _fly(cfg, name, background, people)
    truth, table, times = fl.truth, fl.table, fl.times
    valid = table["valid"]
    det = valid & (table["count"] > 0)
    err = np.hypot(table["cx"] - truth["cx"], table["cy"] - truth["cy"])
    # truth delayed by the windows' lag: where the detections are centred in time
    err_lag = np.hypot(table["cx"] - np.interp(times - fl.lag_s, times, truth["cx"]),
                       table["cy"] - np.interp(times - fl.lag_s, times, truth["cy"]))
    tf = fl.track_frames
    box0 = (truth["cx"][tf[0]] - BOX_W / 2, truth["cy"][tf[0]] - BOX_H / 2, BOX_W, BOX_H)
    gt = np.array([[truth["cx"][m] - BOX_W / 2, truth["cy"][m] - BOX_H / 2, BOX_W, BOX_H] for m in tf])
    appearance = _appearance_boxes(name, fl.frames, tf, box0)
    templates = _template_boxes(name, fl, box0)
    boxes = {"vibration centroid (paper's)": _centre_boxes([(table["cx"][m], table["cy"][m]) if det[m] else None
                                                            for m in tf], box0),
             "vibration trimmed centroid (ours)": _centre_boxes([fl.trimmed.get(m) for m in tf], box0),
             **appearance, **templates}
    trk_rows, errors = _tracker_rows(boxes, gt)
    figs = _figures(out, name, background, fl, boxes, errors, gt)
    T = len(fl.frames)
    sample = evenly_spaced(fl.w0, T - 1, 6)  # six sample times like the paper's list of positions
    pos_rows = [[f"{times[m]:.2f}", f"({truth['cx'][m]:.0f},{truth['cy'][m]:.0f})",
                 f"({table['cx'][m]:.0f},{table['cy'][m]:.0f})" if det[m] else "none", fmt(err[m], 1)] for m in sample]
    series = [{"frame": int(i), "time_s": float(times[i]), "valid": bool(valid[i]), "count": int(table["count"][i]),
               "cx": float(table["cx"][i]), "cy": float(table["cy"][i]), "truth_cx": float(truth["cx"][i]),
               "truth_cy": float(truth["cy"][i])} for i in range(0, T, max(1, T // 2000))]
    csvf = write_csv(out / f"{name}.csv", series)
    write_csv(out / f"{name}_trackers.csv", trk_rows)
    summary = _summary(fl, err, err_lag, det)
    stray = np.array([fl.stats[m]["count_outside"] for m in sorted(fl.stats)], float)
    summary.update(stray_mean=float(stray.mean()) if stray.size else np.nan,
                   stray_frames=float((stray > 0).mean()) if stray.size else np.nan)
    md = _markdown(name, background, people, fl, summary, pos_rows, trk_rows)
    return {"name": name, "section": "§4", "title": f"multicopter over {background}", "summary": summary,
            "trackers": trk_rows, "figures": figs, "csv": csvf, "markdown": "\n".join(md)}


def exp_multicopter_trees(cfg, out):
    """§4.1: the multicopter over trees and a building."""
    return _mc_experiment(cfg, out, "multicopter-trees", "trees-and-building", people=0)


def exp_multicopter_people(cfg, out):
    """§4.2: the multicopter in front of walking people."""
    return _mc_experiment(cfg, out, "multicopter-people", "walking-persons", people=4)
