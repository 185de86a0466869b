"""The vibration paper's fan experiments (§3.1-3.7) on synthetic fan scenes.

Each ``exp_*`` function renders its scenes with :mod:`vibrotrack.pipeline.synth.hfr`, runs the
vibration feature (docs/method.md §1) through
:class:`~vibrotrack.pipeline.vibration.localizer.VibrationLocalizer`, measures ``K``, ``G``, ``G/K``
and the extracted region on the target, writes its figures and CSV into ``out`` and returns the
experiment's result dict (``rows``, ``figures``, ``csv``, ``markdown``, ...).
"""

from __future__ import annotations

import math

import numpy as np

from vibrotrack.pipeline.experiments.config import FAN_PARAMS, FILTER_ORDER, PAPER
from vibrotrack.pipeline.experiments.figures import moving_figure, rotation_figure, strip_figure, sweep_figure
from vibrotrack.pipeline.experiments.report import finite_range, fmt, log, md_table, write_csv

__all__ = ["localizer", "run_feature", "region_stats", "disc", "evenly_spaced", "exp_brightness", "exp_defocus",
           "exp_scale", "exp_orientation", "exp_rotation", "exp_moving_fan", "exp_moving_background", "RATIO_REASON",
           "BRIGHT_F2"]

#: Why our ratios exceed the paper's (a known property of the synthetic scenes).
RATIO_REASON = ("The synthetic blades are hard-edged with a duty of 0.4, so an in-focus pixel's brightness is a "
                "rectangular wave; its fundamental (inside the band, the harmonics outside) has a peak-to-peak of "
                "(4/pi) sin(0.4 pi) = 1.21 times the wave's, which is the G/K we measure in focus; blur and "
                "sub-pixel edges soften the flicker and lower it. The real fan's softer, lower-contrast flicker "
                "gives less. The paper's point is the ratio's stability across settings, which the spread above "
                "measures.")

#: Brightness gain at F2.0 in the aperture sweep (F10 then gives 0.2: blade contrast ~40 > theta1 = 30).
BRIGHT_F2 = 5.0

_STAT_KEYS = ("K", "G", "ratio", "count", "count_outside", "width", "height", "eq_diameter", "minor", "major")


# --------------------------------------------------------------------------- the feature and its measures
def localizer(params):
    """A :class:`~vibrotrack.pipeline.vibration.localizer.VibrationLocalizer` of ``params``
    (:data:`~.config.FAN_PARAMS` or :data:`~.config.MC_PARAMS`) and :data:`~.config.FILTER_ORDER`."""
    from vibrotrack.pipeline.vibration.localizer import VibrationLocalizer

    return VibrationLocalizer(params["fps"], params["f0"], params["half_width"], order=FILTER_ORDER,
                              t0=params["t0"], dtf=params["dtf"], theta1=params["theta1"], theta2=params["theta2"])


def run_feature(loc, frames, map_frames=(), chunk=256):
    """Run ``frames`` through ``loc``'s feature and keep the maps of ``map_frames``.

    Parameters
    ----------
    loc : VibrationLocalizer
    frames : ndarray (T, H, W)
        Gray frames.
    map_frames : iterable of int
        Frames whose maps to keep; those outside ``0..T-1`` are ignored.
    chunk : int
        Frames per chunk.

    Returns
    -------
    LocalizationResult
        ``table`` per frame; ``maps`` ``{frame: {"I", "K", "G", "ratio", "V"}}`` (each ``(H, W)``);
        ``elapsed_s`` the time spent in the feature.
    """
    want = sorted({int(m) for m in map_frames if 0 <= int(m) < len(frames)})
    return loc.run(frames, chunk=chunk, maps=want, progress=False)


def evenly_spaced(first, last, n):
    """Up to ``n`` distinct integers spread evenly over ``first..last`` (both included), sorted."""
    return np.unique(np.linspace(first, last, n).round().astype(int))


def disc(shape, cx, cy, r):
    """Boolean ``shape`` mask of the pixels within ``r`` of ``(cx, cy)``."""
    yy, xx = np.mgrid[0:shape[0], 0:shape[1]]
    return (xx - cx) ** 2 + (yy - cy) ** 2 <= r * r


def region_stats(maps, region=None, mask=None):
    """The feature's measures on a target.

    Parameters
    ----------
    maps : dict
        ``V`` (bool), ``K``, ``G``, ``ratio`` (float), each ``(H, W)``.
    region : ndarray (H, W) of bool, optional
        The target's region (default: the whole frame).
    mask : ndarray (H, W) of bool, optional
        Average ``K``, ``G``, ``ratio`` over these pixels instead of the extracted ones in ``region``.

    Returns
    -------
    dict
        ``K``, ``G``, ``ratio`` (NaN when there are no pixels to average), ``count`` (extracted pixels
        in ``region``), ``count_outside`` (extracted pixels outside it), and the extracted region's
        bounding-box ``width`` and ``height``, ``eq_diameter`` (of the disc of that area), ``minor``
        and ``major`` axes (4 sqrt of the eigenvalues of the pixels' covariance, plus one pixel: the
        axes of an equivalent uniform ellipse).
    """
    V = np.asarray(maps["V"], bool)
    inside = V if region is None else V & region
    sel = inside if mask is None else mask
    n = int(inside.sum())
    out = {"count": n, "count_outside": int((V & ~region).sum()) if region is not None else 0}
    if sel.any():
        out.update(K=float(maps["K"][sel].mean()), G=float(maps["G"][sel].mean()),
                   ratio=float(maps["ratio"][sel].mean()))
    else:
        out.update(K=np.nan, G=np.nan, ratio=np.nan)
    if n:
        ys, xs = np.nonzero(inside)
        out.update(width=float(xs.max() - xs.min() + 1), height=float(ys.max() - ys.min() + 1),
                   eq_diameter=2.0 * math.sqrt(n / math.pi))
        if n >= 3:
            ev = np.linalg.eigvalsh(np.cov(np.stack([xs, ys]).astype(np.float64)))
            out.update(minor=4.0 * math.sqrt(max(ev[0], 0.0)) + 1.0, major=4.0 * math.sqrt(max(ev[1], 0.0)) + 1.0)
        else:
            out.update(minor=float(n), major=float(n))
    else:
        out.update(width=0.0, height=0.0, eq_diameter=0.0, minor=0.0, major=0.0)
    return out


def _mean_stats(stats):
    """The NaN-ignoring mean of each :func:`region_stats` measure over several frames."""
    return {k: float(np.nanmean([s[k] for s in stats])) if stats and np.isfinite([s[k] for s in stats]).any()
            else np.nan for k in _STAT_KEYS}


def _copy_maps(maps):
    return {k: np.array(v) for k, v in maps.items()}


# --------------------------------------------------------------------------- fan sweeps (§3.1-3.5)
def _fan_sweep_point(cfg, fans=None, region_scale=1.0, blur=0.0, mask_from=None, keep_maps=False, **scene):
    """Render one fan scene, run the feature, measure on the target.

    Parameters
    ----------
    cfg : Config
    fans : list of Fan, optional
        The scene's fans (default: the synthesiser's).
    region_scale : float
        The target region is a disc of ``region_scale`` times the fan's radius, plus 3 blur sigmas
        and 3 px, around the fan.
    blur : float
        Defocus sigma (px).
    mask_from : ndarray (H, W) of bool, optional
        Average K, G, G/K on these pixels (see :func:`region_stats`).
    keep_maps : bool
        Return the last measured frame's maps.
    **scene
        More arguments of :func:`~vibrotrack.pipeline.synth.hfr.render_fan_scene`.

    Returns
    -------
    stats : dict
        :func:`region_stats` averaged over ``cfg.n_maps`` frames after the warm-up, and the whole
        run's ``frames``, ``valid_frames``, ``detected_frames``, ``count_all`` (mean extracted pixels
        a valid frame), ``centroid_err`` (median, px), ``radius`` and ``flicker_hz`` of the fan.
    union : ndarray (H, W) of bool
        The pixels extracted in the target region in any measured frame.
    kept : dict
        The last measured frame's ``{"I", "K", "G", "ratio", "V"}``; empty unless ``keep_maps``.
    truth : dict
        The scene's truth.
    """
    from vibrotrack.pipeline.synth.hfr import render_fan_scene

    frames, truth, _ = render_fan_scene(size=cfg.fan_size, fps=FAN_PARAMS["fps"], duration=cfg.fan_duration,
                                        fans=fans, blur_sigma=blur, seed=cfg.seed, **scene)
    loc = localizer(FAN_PARAMS)
    T = len(frames)
    map_frames = evenly_spaced(min(loc.warmup_frames(), T - 1), T - 1, cfg.n_maps)
    r = float(truth["radius"])
    region = disc(frames.shape[1:], float(truth["cx"][-1]), float(truth["cy"][-1]), region_scale * r + 3 * blur + 3)
    res = run_feature(loc, frames, map_frames, chunk=cfg.chunk)
    table = res.table
    st = _mean_stats([region_stats(mp, region, mask_from) for mp in res.maps.values()])
    union = np.any([np.array(mp["V"]) & region for mp in res.maps.values()], axis=0)
    kept = _copy_maps(res.maps[int(map_frames[-1])]) if keep_maps else {}
    valid = table["valid"]
    det = valid & (table["count"] > 0)
    err = np.hypot(table["cx"] - truth["cx"], table["cy"] - truth["cy"])
    st.update(frames=T, valid_frames=int(valid.sum()), detected_frames=int(det.sum()),
              count_all=float(table["count"][valid].mean()) if valid.any() else np.nan,
              centroid_err=float(np.nanmedian(err[det])) if det.any() else np.nan,
              radius=r, flicker_hz=float(truth["flicker_hz"]))
    return st, union, kept, truth


def _ratio_verdict(rows, paper_rng, label):
    """A sentence comparing the sweep's G/K range with the paper's."""
    lo, hi = finite_range([r["ratio"] for r in rows])
    if not np.isfinite(lo):
        return f"Nothing was extracted in any {label} setting, so no ratio could be measured."
    plo, phi = paper_rng
    same = lo >= plo - 0.1 and hi <= phi + 0.1
    s = (f"Our G/K on the extracted pixels spans {lo:.2f}-{hi:.2f}; the paper reports "
         f"{plo:.2f}-{phi:.2f}" if plo != phi else
         f"Our G/K on the extracted pixels spans {lo:.2f}-{hi:.2f}; the paper reports about {plo:.2f}")
    s += (" — in agreement (within 0.1)" if same else " — ours differs")
    s += f"; our spread across the settings is {hi - lo:.2f}. " + ("" if same else RATIO_REASON)
    return s


def _sweep_experiment(cfg, out, name, title, section, values, scene_fn, xlabel, size_key, size_label,
                      expected_fn, label_fn, paper_key, logx=False, extra_md=None):
    """One sweep of §3.1-3.4: a fan scene per value, its measures, figures, CSV and text.

    Parameters
    ----------
    cfg : Config
    out : Path
    name, title, section : str
        File stem, human title, the paper's section.
    values : list
        The swept settings.
    scene_fn : callable
        ``scene_fn(value) -> dict`` of :func:`_fan_sweep_point` arguments.
    xlabel : str
    size_key, size_label : str
        The :func:`region_stats` size to compare with the truth, and its label.
    expected_fn : callable
        ``expected_fn(value, truth) -> float``: the fan's true size.
    label_fn : callable
        ``label_fn(value) -> str`` for tables and panels.
    paper_key : str
        Key of :data:`~.config.PAPER`.
    logx : bool
    extra_md : callable, optional
        ``extra_md(rows) -> str``, appended to the text.

    Returns
    -------
    dict
    """
    rows, strips, labels = [], [], []
    keep = set(evenly_spaced(0, len(values) - 1, min(cfg.n_panels, len(values))).tolist())
    for i, v in enumerate(values):
        log(f"{name}: {xlabel} = {v}")
        st, _, kept, truth = _fan_sweep_point(cfg, keep_maps=i in keep, **scene_fn(v))
        rows.append({"value": v, **st, "expected": expected_fn(v, truth)})
        if kept:
            strips.append(kept)
            labels.append(label_fn(v))
    figs = [sweep_figure(out / f"{name}.png", f"the vibration paper {section} ({title}), ours", list(values), xlabel,
                         rows, size_key, size_label, [r["expected"] for r in rows], PAPER[paper_key].get("ratio"), logx),
            strip_figure(out / f"{name}_maps.png", f"{title}: input, K, G, G/K, V", labels, strips)]
    csvf = write_csv(out / f"{name}.csv", rows)
    md = [f"Paper: {PAPER[paper_key]['text']}.", "",
          md_table([xlabel, "K", "G", "G/K", f"{size_label} (ours)", "truth", "px in target", "px elsewhere",
                    "frames detected"],
                   [[label_fn(r["value"]), fmt(r["K"], 1), fmt(r["G"], 1), fmt(r["ratio"]), fmt(r[size_key], 1),
                     fmt(r["expected"], 1), fmt(r["count"], 0), fmt(r["count_outside"], 0),
                     f"{r['detected_frames']}/{r['valid_frames']}"] for r in rows]),
          "", _ratio_verdict(rows, PAPER[paper_key]["ratio"], title)]
    if extra_md:
        md += ["", extra_md(rows)]
    return {"name": name, "section": section, "title": title, "rows": rows, "figures": figs, "csv": csvf,
            "markdown": "\n".join(md)}


def _size_match_text(rows, key, label, tol=0.25):
    """A sentence: in how many settings the extracted ``key`` is within ``tol`` (+1.5 px) of the truth."""
    good = [r for r in rows if r["expected"] and np.isfinite(r[key]) and r["count"] > 0
            and abs(r[key] - r["expected"]) <= tol * r["expected"] + 1.5]
    det = [r for r in rows if r["count"] > 0]
    return (f"The extracted {label} is within 25 % (+1.5 px) of the fan's in {len(good)} of {len(det)} settings "
            f"with detections ({len(rows) - len(det)} settings extracted nothing).")


def _fan_diameter(value, truth):
    return 2 * truth["radius"]


def exp_brightness(cfg, out):
    """§3.1: aperture F2.0-F10 (and F14, beyond the paper's range) as brightness ~ 1/F^2.

    Scaled so that F2.0 saturates the blades (as at the paper's F2) and F10 still leaves them
    above theta1, as the paper's fan was extracted at F10.
    """
    def scene(F):
        return {"brightness": BRIGHT_F2 * (2.0 / F) ** 2}

    def extra_md(rows):
        return _size_match_text(rows, "width", "diameter") + (
            f" Brightness is modelled as {BRIGHT_F2:g} (2/F)^2 times the scene's gray levels (F14 is beyond the "
            "paper's F2-F10); theta1 = 30 is an absolute gray-level threshold, so the darkest apertures fall below "
            "it when the blade contrast times the brightness drops under ~30.")

    return _sweep_experiment(cfg, out, "brightness", "brightness (aperture)", "§3.1", list(cfg.apertures), scene,
                             "aperture F", "width", "diameter [px]", _fan_diameter,
                             lambda v: f"F{v:g} (x{BRIGHT_F2 * (2.0 / v) ** 2:.2f})", "brightness", extra_md=extra_md)


def exp_defocus(cfg, out):
    """§3.2: Gaussian defocus sigma 0-6 px (given for 256 px frames; scaled with the frame)."""
    def scene(s):
        return {"blur": s}

    def extra_md(rows):
        return ("Extracted diameters by blur: " + ", ".join(f"{r['value']:.1f} px -> {r['width']:.0f} px" for r in rows)
                + f" (fan diameter {2 * rows[0]['radius']:.0f} px).")

    return _sweep_experiment(cfg, out, "defocus", "defocus blur", "§3.2", [cfg.scaled(b) for b in cfg.blurs], scene,
                             "blur sigma [px]", "width", "diameter [px]", _fan_diameter, lambda v: f"sigma {v:.1f}",
                             "defocus", extra_md=extra_md)


def exp_scale(cfg, out):
    """§3.3: focal length 20-160 mm as apparent scale f / 120 mm."""
    def scene(f):
        return {"scale": f / 120.0}

    return _sweep_experiment(cfg, out, "scale", "apparent scale (focal length)", "§3.3", list(cfg.focals), scene,
                             "focal length [mm]", "width", "diameter [px]", _fan_diameter,
                             lambda v: f"{v} mm (x{v / 120:.2f})", "scale",
                             extra_md=lambda rows: _size_match_text(rows, "width", "diameter"))


def exp_orientation(cfg, out):
    """§3.4: one 37 rps fan tilted 0-90 deg (rotation plane to the image plane)."""
    from vibrotrack.pipeline.synth.hfr import Fan

    S = cfg.fan_size
    r = 0.12 * S

    def scene(a):
        return {"fans": [Fan(center=((S - 1) / 2, (S - 1) / 2), radius=r, rps=37.0, tilt_deg=float(a), axis_deg=90.0)]}

    def expected(a, truth):
        return 2 * truth["radius"] * max(math.cos(math.radians(a)), 0.03)

    return _sweep_experiment(cfg, out, "orientation", "orientation", "§3.4", list(cfg.angles), scene,
                             "angle [deg]", "minor", "minor axis [px]", expected, lambda v: f"{v} deg", "orientation",
                             extra_md=lambda rows: _size_match_text(rows, "minor", "minor axis"))


#: Centre-fan speeds (rps) whose maps the rotation figure shows.
_ROTATION_PANELS = {31, 35, 37, 39, 43}


def _rotation_rows(cfg):
    """Measure the centre fan at every speed of ``cfg.rps`` on the pixels it covers at 37 rps.

    Returns
    -------
    rows : list of dict
    mask : ndarray (H, W) of bool
        The target pixels extracted at 37 rps.
    strips, labels : list
        Maps and titles of the panel speeds.
    """
    from vibrotrack.pipeline.synth.hfr import fan_scene_defaults

    def fans(rps):
        fs = fan_scene_defaults(cfg.fan_size)
        fs[0].rps = float(rps)
        return fs

    log("rotation: reference mask at 37 rps")
    _, mask, _, _ = _fan_sweep_point(cfg, fans=fans(37.0))
    rows, strips, labels = [], [], []
    for v in cfg.rps:
        log(f"rotation: {v} rps")
        st, _, kept, _ = _fan_sweep_point(cfg, fans=fans(v), mask_from=mask, keep_maps=v in _ROTATION_PANELS)
        rows.append({"value": v, "flicker_hz": 3 * v, **st})
        if kept:
            strips.append(kept)
            labels.append(f"{v} rps")
    return rows, mask, strips, labels


def _rotation_band_text(lo_b, hi_b, contiguous, mask_px):
    """The sentence comparing our extracted band (rps) with the paper's."""
    p = PAPER["rotation"]["band_rps"]
    band_hz = f"{FAN_PARAMS['f0'] - FAN_PARAMS['half_width']:g}-{FAN_PARAMS['f0'] + FAN_PARAMS['half_width']:g} Hz"
    return (f"Ours: the centre fan is extracted (at least a quarter of the {mask_px} pixels extracted at 37 rps) "
            f"for {lo_b}-{hi_b} rps ({3 * lo_b}-{3 * hi_b} Hz){'' if contiguous else ' (not contiguously)'}; "
            f"the paper: {p[0]}-{p[1]} rps. "
            + ("Same band." if (lo_b, hi_b) == tuple(p) else
               f"The band edges differ by {lo_b - p[0]:+d} / {hi_b - p[1]:+d} rps: the edge depends on the filter "
               f"(here a Butterworth of order {FILTER_ORDER}, 2 sections, over {band_hz}; the paper's p = 4 taps are "
               "not given) and on the flicker's harmonic content, which differ from the paper's."))


def exp_rotation(cfg, out):
    """§3.5: centre fan at 26-44 rps, distractors fixed at 44 (left) and 26 rps (right).

    The centre fan counts as extracted at a speed when at least a quarter of the pixels extracted at
    37 rps are extracted again.
    """
    rows, mask, strips, labels = _rotation_rows(cfg)
    mask_px = int(mask.sum())
    band = [r["value"] for r in rows if r["count"] >= 0.25 * mask_px]
    lo_b, hi_b = (min(band), max(band)) if band else (None, None)
    contiguous = bool(band) and len(band) == len([v for v in cfg.rps if lo_b <= v <= hi_b])
    figs = [rotation_figure(out / "rotation.png", rows, FAN_PARAMS["theta2"], PAPER["rotation"]["band_rps"]),
            strip_figure(out / "rotation_maps.png", "rotation speed: input, K, G, G/K, V", labels, strips)]
    csvf = write_csv(out / "rotation.csv", rows)
    md = [f"Paper: {PAPER['rotation']['text']}.", "",
          md_table(["rps", "flicker Hz", "K", "G", "G/K", "px on centre fan", "px elsewhere (distractors)"],
                   [[r["value"], r["flicker_hz"], fmt(r["K"], 1), fmt(r["G"], 1), fmt(r["ratio"]), fmt(r["count"], 0),
                     fmt(r["count_outside"], 0)] for r in rows]), "",
          _rotation_band_text(lo_b, hi_b, contiguous, mask_px) if band else
          "Ours: the centre fan was not extracted at any speed."]
    return {"name": "rotation", "section": "§3.5", "title": "rotation speed", "rows": rows, "figures": figs,
            "csv": csvf, "band_rps": [lo_b, hi_b], "mask_px": mask_px, "markdown": "\n".join(md)}


# --------------------------------------------------------------------------- moving scenes (§3.6-3.7)
#: Period (s) of the moving scenes' left-right motion.
_MOVING_PERIOD_S = 1.5


def _sine_speed(amp_px, period_s, times):
    """Velocity (px/s) of ``amp_px * sin(2 pi t / period_s)`` at ``times``."""
    return amp_px * 2 * np.pi / period_s * np.cos(2 * np.pi * times / period_s)


def _moving_scene(cfg, moving_fan):
    """Render a 37 rps fan over blade wallpaper, the fan or the wallpaper moving left-right.

    Returns
    -------
    frames : ndarray (T, S, S)
    truth : dict
    radius, amp : float
        The fan's radius and the motion's amplitude (px).
    """
    from vibrotrack.pipeline.synth.hfr import Fan, render_fan_scene

    S = cfg.fan_size
    r = 0.1 * S
    amp = 0.22 * S
    motion = {"kind": "sine", "amplitude": (amp, 0.0), "period_s": _MOVING_PERIOD_S}
    centre = ((S - 1) / 2, (S - 1) / 2)
    if moving_fan:
        fan = Fan(center=centre, radius=r, rps=37.0, path=motion)
        scene = dict(background="wallpaper")
    else:
        fan = Fan(center=centre, radius=r, rps=37.0)
        scene = dict(background="wallpaper", background_motion=motion)
    frames, truth, _ = render_fan_scene(size=S, fps=FAN_PARAMS["fps"], duration=cfg.moving_duration, fans=[fan],
                                        seed=cfg.seed, **scene)
    return frames, truth, r, amp


def _moving_summary(rows, table, truth, speed, series_frames, loc, elapsed):
    """The moving scene's numbers: G/K, pixels on the fan in the slow and fast halves of the
    cycle, stray pixels, detections and centroid error."""
    valid = table["valid"]
    det = valid & (table["count"] > 0)
    err = np.hypot(table["cx"] - truth["cx"], table["cy"] - truth["cy"])
    rr = [x["ratio"] for x in rows if np.isfinite(x["ratio"])]
    fast = np.abs(speed[series_frames]) > 0.5 * np.abs(speed).max()
    cnt = np.array([x["count"] for x in rows], float)
    outside = np.array([x["count_outside"] for x in rows], float)
    return {"ratio_mean": float(np.mean(rr)) if rr else np.nan, "ratio_range": finite_range(rr),
            "count_slow": float(cnt[~fast].mean()) if (~fast).any() else np.nan,
            "count_fast": float(cnt[fast].mean()) if fast.any() else np.nan,
            "count_outside_mean": float(outside.mean()) if outside.size else np.nan,
            "frames_with_outside": int((outside > 0).sum()), "series_frames": len(rows),
            "detected_fraction": float(det.sum() / max(valid.sum(), 1)),
            "centroid_err_median": float(np.nanmedian(err[det])) if det.any() else np.nan,
            "lag_s": loc.lag_s, "filter_delay_s": loc.filter_delay_s, "feature_s": elapsed}


def _moving_markdown(name, title, rows, summary, moving_fan):
    p = PAPER[name]
    s = summary
    md = [f"Paper: {p['text']}.", "",
          md_table(["measure", "ours"],
                   [["G/K mean (range) on extracted pixels", f"{fmt(s['ratio_mean'])} "
                     f"({fmt(s['ratio_range'][0])}-{fmt(s['ratio_range'][1])})"],
                    ["pixels on the fan, slow half / fast half of the cycle",
                     f"{fmt(s['count_slow'], 1)} / {fmt(s['count_fast'], 1)}"],
                    ["pixels extracted away from the fan (mean; frames with any)",
                     f"{fmt(s['count_outside_mean'], 1)}; {s['frames_with_outside']}/{len(rows)}"],
                    ["valid frames with a detection", f"{s['detected_fraction'] * 100:.1f} %"],
                    ["median centroid error vs the fan's centre [px]", fmt(s["centroid_err_median"], 1)],
                    ["window lag + filter delay [ms]", f"{s['lag_s'] * 1e3:.1f} + {s['filter_delay_s'] * 1e3:.1f}"]]),
          "", _ratio_verdict(rows, p["ratio"], title)]
    if moving_fan:
        md.append(f"The fan's pixel count is {fmt(s['count_fast'], 1)} in the fast half of the cycle against "
                  f"{fmt(s['count_slow'], 1)} in the slow half ("
                  + ("it dips when the fan moves fast, as in the paper" if s["count_fast"] < s["count_slow"]
                     else "no dip, unlike the paper") + "); the windows trail the fan by the lag above.")
    return md


def _moving_experiment(cfg, out, name, section, title, moving_fan):
    """§3.6 (``moving_fan``) or §3.7: measures every ``cfg.series_step_s`` on the fan, which the
    detections trail by the windows' lag and the filter's delay (the target region grows by the
    distance the fan covers in that time)."""
    from vibrotrack.pipeline.vibration.figures import panel_grid

    S = cfg.fan_size
    log(f"{name}: rendering {cfg.moving_duration:g} s at {S}x{S}")
    frames, truth, r, amp = _moving_scene(cfg, moving_fan)
    loc = localizer(FAN_PARAMS)
    T = len(frames)
    times = np.arange(T) / FAN_PARAMS["fps"]
    w0 = min(loc.warmup_frames(), T - 1)
    step = max(1, int(round(cfg.series_step_s * FAN_PARAMS["fps"])))
    series_frames = list(range(w0, T, step))
    panel_frames = set(evenly_spaced(w0, T - 1, cfg.n_panels).tolist())
    log(f"{name}: feature")
    res = run_feature(loc, frames, sorted(set(series_frames) | panel_frames), chunk=cfg.chunk)
    margin = r + 4
    stats, panels = {}, {}
    for m, mp in res.maps.items():
        trail = abs(_sine_speed(amp, _MOVING_PERIOD_S, times[m:m + 1])[0]) * (loc.lag_s + loc.filter_delay_s)
        region = disc(frames.shape[1:], truth["cx"][m], truth["cy"][m], margin + trail * (1 if moving_fan else 0) + 2)
        if m in panel_frames:
            panels[m] = _copy_maps(mp)
        stats[m] = region_stats(mp, region)
    speed = _sine_speed(amp, _MOVING_PERIOD_S, times) / S * 0.5  # m/s: the paper's field of view is 0.5 m wide
    rows = [{"frame": m, "time_s": float(times[m]), "speed_m_s": float(speed[m]), **stats[m]} for m in series_frames]
    figs = [moving_figure(out / f"{name}.png", f"the vibration paper {section} ({title}), ours", rows, times,
                          res.table, speed, "fan" if moving_fan else "wallpaper")]
    if panels:
        panel_grid(panels, out / f"{name}_maps.png", fps=FAN_PARAMS["fps"], title=f"{title}: input, K, G, G/K, V")
        figs.append(f"{name}_maps.png")
    csvf = write_csv(out / f"{name}.csv", rows)
    summary = _moving_summary(rows, res.table, truth, speed, series_frames, loc, res.elapsed_s)
    return {"name": name, "section": section, "title": title, "rows": rows, "summary": summary, "figures": figs,
            "csv": csvf, "markdown": "\n".join(_moving_markdown(name, title, rows, summary, moving_fan))}


def exp_moving_fan(cfg, out):
    """§3.6: a 37 rps fan moving left-right (period 1.5 s) over a wallpaper of static blade shapes."""
    return _moving_experiment(cfg, out, "moving-fan", "§3.6", "moving fan over blade wallpaper", True)


def exp_moving_background(cfg, out):
    """§3.7: a fixed 37 rps fan in front of the blade wallpaper moving left-right (period 1.5 s)."""
    return _moving_experiment(cfg, out, "moving-background", "§3.7", "moving blade wallpaper", False)
