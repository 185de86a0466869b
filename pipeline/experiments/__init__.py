"""Both seed papers' experiments rerun on synthetic analogues: ``vibrotrack experiments``.

Seed 001 (vibration localisation): the fan sweeps of §3.1-3.7 (brightness, defocus, apparent scale,
orientation, rotation speed, moving fan over blade wallpaper, moving wallpaper) and the multicopter
flights of §4 (trees-and-building and walking-persons backgrounds) with OpenCV appearance trackers
started on a 32 x 24 box. Seed 000 (audio-visual fusion): the three synthetic audio-visual sequences
tracked by the fusion (PAVF), VTM, VPF, MIL and CamShift, in the layout of its Tables 3 and 4; and,
marked as ours, N-modality fusion with the vibration map and fusion-rule variants.

Every number in the report is measured here; only the papers' numbers (:data:`PAPER`, from
``SPEC.md`` and the seed texts) are typed in. Scenes come from :mod:`.synth_hfr` and :mod:`.synth_av`,
the feature from :class:`.localizer.VibrationLocalizer` (kernels of :mod:`vibrotrack.kernels`),
the trackers from :mod:`.tracking` / :mod:`.baselines`, the measures from :mod:`.metrics`.

>>> from vibrotrack.pipeline.experiments import run_experiments, make_config    # doctest: +SKIP
>>> run_experiments(make_config("quick"), "out/")                                # doctest: +SKIP
"""

from __future__ import annotations

import csv
import json
import math
import os
import sys
import time
from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np

from vibrotrack.pipeline.errors import InputError

__all__ = ["PAPER", "EXPERIMENTS", "Config", "make_config", "run_experiments"]

# --------------------------------------------------------------------------- the papers' numbers
#: What the papers report (SPEC.md and the seed texts); the only numbers not measured here.
PAPER = {
    "brightness": {"ratio": (0.8, 1.1), "text": "ratio 80-110 %; diameter = the fan's size (except saturated images)"},
    "defocus": {"ratio": (0.7, 0.8), "text": "ratio 70-80 %; diameter = the fan's in focus, grows with blur"},
    "scale": {"ratio": (0.8, 0.8), "text": "ratio around 80 %; diameter follows the fan's apparent size"},
    "orientation": {"ratio": (0.85, 0.85), "text": "ratio around 85 % at 0-90 deg; minor axis follows the fan"},
    "rotation": {"band_rps": (33, 41), "band_hz": (99, 123),
                 "text": "centre fan extracted only at 33-41 rps (99-123 Hz flicker), f0 = 110 +- 10 Hz"},
    "moving-fan": {"ratio": (0.9, 0.9), "text": "ratio around 90 %; count dips when the fan moves fast"},
    "moving-background": {"ratio": (0.9, 0.9), "text": "ratio around 90 %; wallpaper edges not extracted"},
    "multicopter-trees": {
        "count": (7, 75), "max_dev_px": 7,
        "times_s": [0, 3, 6, 9, 12, 15],
        "truth": [(447, 104), (308, 101), (432, 162), (267, 159), (361, 200), (305, 247)],
        "detected": [(445, 105), (313, 106), (434, 163), (266, 162), (356, 200), (312, 247)],
        "text": "centroid within a few px of the red body; 7-75 px extracted; KCF, TLD, MedianFlow, Boosting, "
                "MIL lose the 32x24 target"},
    "multicopter-people": {
        "count": (5, 138), "max_dev_px": 7,
        "times_s": [0, 3, 6, 9, 12, 15],
        "truth": [(51, 199), (345, 208), (114, 128), (268, 245), (295, 205), (54, 262)],
        "detected": [(47, 200), (343, 209), (114, 124), (262, 246), (291, 208), (61, 265)],
        "text": "centroid within ~7 px; 5-138 px extracted; the appearance trackers are almost unable to track"},
    "av": {
        "sequences": ["av-drone", "av-speaker", "av-motorbike"],
        "rspev": {"fusion": [13.24, 18.12, 35.14, 22.17], "vtm": [52.92, 115.77, 135.97, 101.53],
                  "vpf": [45.90, 62.40, 82.40, 63.57], "cgf": [61.84, 83.53, 93.61, 79.66]},
        "fmv": {"fusion": [0.81, 0.78, 0.66, 0.75], "vtm": [0.20, 0.13, 0.10, 0.14],
                "vpf": [0.32, 0.23, 0.19, 0.25], "cgf": [0.22, 0.19, 0.13, 0.18]},
        "weights": {"av-drone": (100, 0.095, 0.905), "av-speaker": (48, 0.36, 0.64)},
    },
}

#: Fan parameters of docs/method.md §1 (the vibration paper §3) and multicopter parameters (§4).
FAN_PARAMS = dict(fps=2000.0, f0=110.0, half_width=10.0, t0=0.009, dtf=0.036, theta1=30.0, theta2=0.5)
MC_PARAMS = dict(fps=1000.0, f0=80.0, half_width=20.0, t0=None, dtf=0.044, theta1=20.0, theta2=0.5)
#: Butterworth order of the localiser (2 sections: 4 poles; the paper's "p = 4").
FILTER_ORDER = 2


# --------------------------------------------------------------------------- configuration
@dataclass
class Config:
    """Sizes, durations and sweep values of one run (see :func:`make_config`)."""

    name: str = "full"
    fan_size: int = 256
    fan_duration: float = 0.2
    moving_duration: float = 1.5
    mc_size: int = 256
    mc_duration: float = 4.0
    apertures: tuple = (2.0, 2.8, 4.0, 5.6, 8.0, 10.0, 14.0)
    blurs: tuple = (0.0, 1.0, 2.0, 3.0, 4.0, 6.0)
    focals: tuple = (20, 35, 50, 70, 90, 120, 160)
    angles: tuple = tuple(range(0, 91, 5))
    rps: tuple = tuple(range(26, 45))
    n_maps: int = 6
    series_step_s: float = 0.005
    tracker_fps: float = 50.0
    av_quick: bool = False
    av_frames: int | None = None
    av_duration: float | None = None
    av_sequences: tuple = ("av-drone", "av-speaker", "av-motorbike")
    n_panels: int = 5
    fusion_variants: bool = True
    chunk: int = 256
    seed: int = 0

    def scaled(self, px):
        """A length given for a 256-pixel frame, at this run's fan frame size."""
        return px * self.fan_size / 256.0


def make_config(preset="full"):
    """``full`` (the committed report), ``quick`` (under 10 min on 2 cores) or ``tiny`` (tests)."""
    if preset == "full":
        return Config()
    if preset == "quick":
        return Config(name="quick", fan_size=128, fan_duration=0.15, moving_duration=1.0, mc_size=160, mc_duration=1.5,
                      angles=tuple(range(0, 91, 10)), n_maps=4, series_step_s=0.01, tracker_fps=25.0, av_quick=True)
    if preset == "tiny":
        return Config(name="tiny", fan_size=48, fan_duration=0.115, moving_duration=0.14, mc_size=96, mc_duration=0.2,
                      apertures=(2.0, 8.0), blurs=(0.0, 2.0), focals=(60, 160), angles=(0, 60), rps=(30, 37),
                      n_maps=2, series_step_s=0.01, tracker_fps=50.0, av_quick=True, av_frames=8,
                      av_duration=0.7, n_panels=2, fusion_variants=True, chunk=64)
    raise InputError(f"unknown configuration {preset!r}; choose full, quick or tiny")


def _log(msg):
    print(f"[experiments {time.strftime('%H:%M:%S')}] {msg}", file=sys.stderr, flush=True)


def _plt():
    import matplotlib

    matplotlib.use("Agg", force=True)
    import matplotlib.pyplot as plt

    return plt


def _savefig(fig, path, dpi=80):
    fig.savefig(path, dpi=dpi)
    _plt().close(fig)
    return Path(path).name


def _f(v, nd=2):
    """Number for a table: ``-`` for None/NaN."""
    if v is None:
        return "-"
    try:
        v = float(v)
    except (TypeError, ValueError):
        return str(v)
    return "-" if not math.isfinite(v) else f"{v:.{nd}f}"


def _table(header, rows):
    out = ["| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
    out += ["| " + " | ".join(str(c) for c in r) + " |" for r in rows]
    return "\n".join(out)


def _clean(o):
    if isinstance(o, dict):
        return {str(k): _clean(v) for k, v in o.items()}
    if isinstance(o, (list, tuple)):
        return [_clean(v) for v in o]
    if isinstance(o, np.ndarray):
        return _clean(o.tolist())
    if isinstance(o, (np.integer,)):
        return int(o)
    if isinstance(o, (float, np.floating)):
        return None if not math.isfinite(float(o)) else float(o)
    return o


def _write_csv(path, rows):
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


# --------------------------------------------------------------------------- feature streaming
def _localizer(params):
    from vibrotrack.pipeline.vibration.localizer import VibrationLocalizer

    return VibrationLocalizer(params["fps"], params["f0"], params["half_width"], order=FILTER_ORDER,
                              t0=params["t0"], dtf=params["dtf"], theta1=params["theta1"], theta2=params["theta2"])


def stream_feature(loc, frames, map_frames=(), reduce=None, chunk=256):
    """Run ``frames`` ``(T, H, W)`` through ``loc``'s feature chunk by chunk.

    ``reduce(frame, I, maps)`` is called for every frame in ``map_frames`` with its input frame and
    ``{"K", "G", "ratio", "V"}`` maps; its results are returned in a dict keyed by frame (only those
    are kept, so long streams do not hold every map).

    Returns
    -------
    table : dict of ndarray (the localiser's per-frame table), reduced : dict frame -> object,
    elapsed_s : float (time in the feature)
    """
    from vibrotrack.pipeline.vibration.localizer import TABLE_COLUMNS, chunk_table

    feat = loc.feature(frames.shape[1:])
    want = sorted({int(m) for m in map_frames if 0 <= int(m) < len(frames)})
    parts, reduced, elapsed = [], {}, 0.0
    for a in range(0, len(frames), chunk):
        b = min(a + chunk, len(frames))
        sel = [m for m in want if a <= m < b]
        t = time.perf_counter()
        res = feat.process(frames[a:b], maps=sel or None)
        elapsed += time.perf_counter() - t
        parts.append(chunk_table(res, np.arange(a, b) / loc.fps))
        for m, mp in res.maps.items():
            reduced[int(m)] = reduce(int(m), frames[int(m)], mp) if reduce else mp
    table = {k: np.concatenate([p[k] for p in parts]) for k in TABLE_COLUMNS}
    return table, reduced, elapsed


def region_stats(maps, region=None, mask=None):
    """Averaged K, G, G/K on the extracted pixels (or on ``mask``) inside ``region``, and the
    extracted region's size: count, bounding-box width/height, equivalent diameter, minor/major axis
    (4 sqrt of the eigenvalues of the pixel covariance: the axes of an equivalent uniform ellipse)."""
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


def _disc(shape, cx, cy, r):
    yy, xx = np.mgrid[0:shape[0], 0:shape[1]]
    return (xx - cx) ** 2 + (yy - cy) ** 2 <= r * r


def _mean_stats(stats, keys=("K", "G", "ratio", "count", "count_outside", "width", "height", "eq_diameter",
                             "minor", "major")):
    return {k: float(np.nanmean([s[k] for s in stats])) if stats and np.isfinite([s[k] for s in stats]).any()
            else np.nan for k in keys}


# --------------------------------------------------------------------------- fan sweeps (§3.1-3.5)
def _fan_sweep_point(cfg, fans=None, region_scale=1.0, blur=0.0, mask_from=None, keep_maps=False, **scene):
    """Render one fan scene, run the feature, measure on the target."""
    from vibrotrack.pipeline.synth.hfr import render_fan_scene

    frames, truth, params = render_fan_scene(size=cfg.fan_size, fps=FAN_PARAMS["fps"], duration=cfg.fan_duration,
                                             fans=fans, blur_sigma=blur, seed=cfg.seed, **scene)
    loc = _localizer(FAN_PARAMS)
    T = len(frames)
    w0 = min(loc.warmup_frames(), T - 1)
    map_frames = np.unique(np.linspace(w0, T - 1, cfg.n_maps).round().astype(int))
    cx, cy = float(truth["cx"][-1]), float(truth["cy"][-1])
    r = float(truth["radius"])
    region = _disc(frames.shape[1:], cx, cy, region_scale * r + 3 * blur + 3)
    mask = mask_from
    kept = {}

    def red(m, I, mp):
        if keep_maps and m == map_frames[-1]:
            kept.update(I=np.array(I), **{k: np.array(v) for k, v in mp.items()})
        return region_stats(mp, region, mask), np.array(mp["V"]) & region

    table, red_out, _ = stream_feature(loc, frames, map_frames, red, chunk=cfg.chunk)
    st = _mean_stats([v[0] for v in red_out.values()])
    valid = table["valid"]
    det = valid & (table["count"] > 0)
    err = np.hypot(table["cx"] - truth["cx"], table["cy"] - truth["cy"])
    st.update(frames=T, valid_frames=int(valid.sum()), detected_frames=int(det.sum()),
              count_all=float(table["count"][valid].mean()) if valid.any() else np.nan,
              centroid_err=float(np.nanmedian(err[det])) if det.any() else np.nan,
              radius=r, flicker_hz=float(truth["flicker_hz"]))
    union = np.any([v[1] for v in red_out.values()], axis=0)
    return st, union, kept, truth


def _sweep_figure(path, title, xs, xlabel, rows, size_key, size_label, expected=None, paper=None, logx=False):
    plt = _plt()
    fig, (a, b) = plt.subplots(1, 2, figsize=(9.5, 3.4))
    K = [r["K"] for r in rows]
    G = [r["G"] for r in rows]
    R = [r["ratio"] for r in rows]
    a.plot(xs, K, "o-", label="K (input)")
    a.plot(xs, G, "s-", label="G (filtered)")
    a.set_xlabel(xlabel)
    a.set_ylabel("averaged amplitude [gray levels]")
    a2 = a.twinx()
    a2.plot(xs, R, "^-", color="tab:red", label="G/K")
    if paper:
        a2.axhspan(paper[0] - 0.005, paper[1] + 0.005, color="tab:red", alpha=0.12, label="paper's G/K")
    a2.set_ylim(0, 1.5)
    a2.set_ylabel("G/K")
    h1, l1 = a.get_legend_handles_labels()
    h2, l2 = a2.get_legend_handles_labels()
    a.legend(h1 + h2, l1 + l2, fontsize=7, loc="best")
    a.set_title("(a) amplitudes and ratio on extracted pixels", fontsize=9)
    b.plot(xs, [r[size_key] for r in rows], "o-", label="ours (extracted)")
    if expected is not None:
        b.plot(xs, expected, "k--", lw=0.9, label="fan in the image (truth)")
    b.set_xlabel(xlabel)
    b.set_ylabel(size_label)
    b.legend(fontsize=7)
    b.set_title(f"(b) {size_label}", fontsize=9)
    for ax in (a, b):
        ax.grid(alpha=0.3)
        if logx:
            ax.set_xscale("log")
    fig.suptitle(title, fontsize=10)
    fig.tight_layout()
    return _savefig(fig, path)


def _strip_figure(path, title, labels, maps_list):
    """Input / K / G / G-K / V for a few sweep settings (the paper's Figures 4, 6, 8, 10, 12)."""
    plt = _plt()
    n = len(maps_list)
    fig, axes = plt.subplots(5, n, figsize=(1.6 * n + 0.8, 8.0), squeeze=False)
    vmax = max(max(float(np.max(m["K"])), float(np.max(m["G"]))) for m in maps_list) or 1.0
    rows = [("input", "I", "gray", (0, 255)), ("K", "K", "jet", (0, vmax)), ("G", "G", "jet", (0, vmax)),
            ("G/K", "ratio", "jet", (0, 1.3)), ("V", "V", "gray", (0, 1))]
    for j, (lab, m) in enumerate(zip(labels, maps_list)):
        for i, (name, key, cmap, lim) in enumerate(rows):
            ax = axes[i, j]
            ax.imshow(np.asarray(m[key], np.float32), cmap=cmap, vmin=lim[0], vmax=lim[1], interpolation="nearest")
            ax.set_xticks([])
            ax.set_yticks([])
            if j == 0:
                ax.set_ylabel(name)
            if i == 0:
                ax.set_title(lab, fontsize=8)
    fig.suptitle(title, fontsize=9)
    fig.tight_layout()
    return _savefig(fig, path, dpi=70)


def _range(vals):
    v = np.asarray([x for x in vals if x is not None and np.isfinite(x)], float)
    return (float(v.min()), float(v.max())) if v.size else (np.nan, np.nan)


def _ratio_verdict(rows, paper_rng, label):
    lo, hi = _range([r["ratio"] for r in rows])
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


#: Why our ratios exceed the paper's (a known property of the synthetic scenes).
RATIO_REASON = ("The synthetic blades are hard-edged with a duty of 0.4, so an in-focus pixel's brightness is a "
                "rectangular wave; its fundamental (inside the band, the harmonics outside) has a peak-to-peak of "
                "(4/pi) sin(0.4 pi) = 1.21 times the wave's, which is the G/K we measure in focus; blur and "
                "sub-pixel edges soften the flicker and lower it. The real fan's softer, lower-contrast flicker "
                "gives less. The paper's point is the ratio's stability across settings, which the spread above "
                "measures.")


def _sweep_experiment(cfg, out, name, title, section, values, scene_fn, xlabel, size_key, size_label,
                      expected_fn, label_fn, paper_key, logx=False, extra_md=None):
    rows, strips, labels = [], [], []
    keep = set(np.unique(np.linspace(0, len(values) - 1, min(cfg.n_panels, len(values))).round().astype(int)).tolist())
    for i, v in enumerate(values):
        _log(f"{name}: {xlabel} = {v}")
        kwargs = scene_fn(v)
        st, _, kept, truth = _fan_sweep_point(cfg, keep_maps=i in keep, **kwargs)
        st = {"value": v, **st, "expected": expected_fn(v, truth)}
        rows.append(st)
        if kept:
            strips.append(kept)
            labels.append(label_fn(v))
    figs = [_sweep_figure(out / f"{name}.png", f"the vibration paper {section} ({title}), ours", list(values), xlabel, rows,
                          size_key, size_label, [r["expected"] for r in rows], PAPER[paper_key].get("ratio"), logx),
            _strip_figure(out / f"{name}_maps.png", f"{title}: input, K, G, G/K, V", labels, strips)]
    csvf = _write_csv(out / f"{name}.csv", rows)
    md = [f"Paper: {PAPER[paper_key]['text']}.", "",
          _table([xlabel, "K", "G", "G/K", f"{size_label} (ours)", "truth", "px in target", "px elsewhere",
                  "frames detected"],
                 [[label_fn(r["value"]), _f(r["K"], 1), _f(r["G"], 1), _f(r["ratio"]), _f(r[size_key], 1),
                   _f(r["expected"], 1), _f(r["count"], 0), _f(r["count_outside"], 0),
                   f"{r['detected_frames']}/{r['valid_frames']}"] for r in rows]),
          "", _ratio_verdict(rows, PAPER[paper_key]["ratio"], title)]
    if extra_md:
        md += ["", extra_md(rows)]
    return {"name": name, "section": section, "title": title, "rows": rows, "figures": figs, "csv": csvf,
            "markdown": "\n".join(md)}


def _size_match_text(rows, key, label, tol=0.25):
    good = [r for r in rows if r["expected"] and np.isfinite(r[key]) and r["count"] > 0
            and abs(r[key] - r["expected"]) <= tol * r["expected"] + 1.5]
    det = [r for r in rows if r["count"] > 0]
    return (f"The extracted {label} is within 25 % (+1.5 px) of the fan's in {len(good)} of {len(det)} settings "
            f"with detections ({len(rows) - len(det)} settings extracted nothing).")


#: Brightness gain at F2.0 in the aperture sweep (F10 then gives 0.2: blade contrast ~40 > theta1 = 30).
BRIGHT_F2 = 5.0


def exp_brightness(cfg, out):
    """§3.1: aperture F2.0-F10 (and F14, beyond the paper's range) as brightness ~ 1/F^2, scaled so that
    F2.0 saturates the blades (as at the paper's F2) and F10 still leaves them above theta1, as the paper's
    fan was extracted at F10."""
    def scene(F):
        return {"brightness": BRIGHT_F2 * (2.0 / F) ** 2}

    r = _sweep_experiment(cfg, out, "brightness", "brightness (aperture)", "§3.1", list(cfg.apertures), scene,
                          "aperture F", "width", "diameter [px]", lambda v, t: 2 * t["radius"],
                          lambda v: f"F{v:g} (x{BRIGHT_F2 * (2.0 / v) ** 2:.2f})", "brightness",
                          extra_md=lambda rows: _size_match_text(rows, "width", "diameter") + (
                              f" Brightness is modelled as {BRIGHT_F2:g} (2/F)^2 times the scene's gray levels (F14 is beyond the "
                              "paper's F2-F10); theta1 = 30 is an "
                              "absolute gray-level threshold, so the darkest apertures fall below it when the "
                              "blade contrast times the brightness drops under ~30."))
    return r


def exp_defocus(cfg, out):
    """§3.2: Gaussian defocus sigma 0-6 px (at 256 px frames; scaled with the frame)."""
    vals = [cfg.scaled(b) for b in cfg.blurs]

    def scene(s):
        return {"blur": s}

    return _sweep_experiment(cfg, out, "defocus", "defocus blur", "§3.2", vals, scene, "blur sigma [px]", "width",
                             "diameter [px]", lambda v, t: 2 * t["radius"], lambda v: f"sigma {v:.1f}", "defocus",
                             extra_md=lambda rows: "Extracted diameters by blur: " + ", ".join(
                                 f"{r['value']:.1f} px -> {r['width']:.0f} px" for r in rows)
                             + f" (fan diameter {2 * rows[0]['radius']:.0f} px).")


def exp_scale(cfg, out):
    """§3.3: focal length 20-160 mm as apparent scale f / 120 mm."""
    def scene(f):
        return {"scale": f / 120.0}

    return _sweep_experiment(cfg, out, "scale", "apparent scale (focal length)", "§3.3", list(cfg.focals), scene,
                             "focal length [mm]", "width", "diameter [px]", lambda v, t: 2 * t["radius"],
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


def exp_rotation(cfg, out):
    """§3.5: centre fan at 26-44 rps, distractors fixed at 44 (left) and 26 rps (right)."""
    from vibrotrack.pipeline.synth.hfr import fan_scene_defaults

    def fans(rps):
        fs = fan_scene_defaults(cfg.fan_size)
        fs[0].rps = float(rps)
        return fs

    _log("rotation: reference mask at 37 rps")
    _, mask, _, _ = _fan_sweep_point(cfg, fans=fans(37.0))
    rows, strips, labels = [], [], []
    keep = {31, 35, 37, 39, 43}
    for v in cfg.rps:
        _log(f"rotation: {v} rps")
        st, _, kept, truth = _fan_sweep_point(cfg, fans=fans(v), mask_from=mask, keep_maps=v in keep)
        rows.append({"value": v, "flicker_hz": 3 * v, **st})
        if kept:
            strips.append(kept)
            labels.append(f"{v} rps")
    mask_px = int(mask.sum())
    thr = 0.25 * mask_px
    band = [r["value"] for r in rows if r["count"] >= thr]
    lo_b, hi_b = (min(band), max(band)) if band else (None, None)
    contiguous = bool(band) and len(band) == len([v for v in cfg.rps if lo_b <= v <= hi_b])
    plt = _plt()
    fig, (a, b) = plt.subplots(1, 2, figsize=(9.5, 3.4))
    xs = [r["value"] for r in rows]
    a.plot(xs, [r["K"] for r in rows], "o-", label="K")
    a.plot(xs, [r["G"] for r in rows], "s-", label="G")
    a2 = a.twinx()
    a2.plot(xs, [r["ratio"] for r in rows], "^-", color="tab:red", label="G/K")
    a2.axhline(FAN_PARAMS["theta2"], color="tab:red", ls=":", lw=0.8)
    a2.set_ylim(0, 1.5)
    a.set_xlabel("centre fan [rps]")
    a.set_ylabel("amplitude on the 37-rps pixels")
    a.legend(fontsize=7, loc="upper left")
    a2.legend(fontsize=7, loc="upper right")
    a.set_title("(a) K, G, G/K on the pixels extracted at 37 rps", fontsize=9)
    b.bar(xs, [r["count"] for r in rows], color="tab:blue", label="ours")
    b.axvspan(PAPER["rotation"]["band_rps"][0] - 0.5, PAPER["rotation"]["band_rps"][1] + 0.5, color="tab:green",
              alpha=0.15, label="paper: extracted 33-41 rps")
    b.set_xlabel("centre fan [rps]")
    b.set_ylabel("extracted pixels on the centre fan")
    b.legend(fontsize=7)
    b.set_title("(b) number of extracted pixels", fontsize=9)
    for ax in (a, b):
        ax.grid(alpha=0.3)
    fig.suptitle("the vibration paper §3.5 (rotation speed, band selectivity), ours", fontsize=10)
    fig.tight_layout()
    figs = [_savefig(fig, out / "rotation.png"),
            _strip_figure(out / "rotation_maps.png", "rotation speed: input, K, G, G/K, V", labels, strips)]
    csvf = _write_csv(out / "rotation.csv", rows)
    md = [f"Paper: {PAPER['rotation']['text']}.", "",
          _table(["rps", "flicker Hz", "K", "G", "G/K", "px on centre fan", "px elsewhere (distractors)"],
                 [[r["value"], r["flicker_hz"], _f(r["K"], 1), _f(r["G"], 1), _f(r["ratio"]), _f(r["count"], 0),
                   _f(r["count_outside"], 0)] for r in rows]), ""]
    if band:
        p = PAPER["rotation"]["band_rps"]
        md.append(f"Ours: the centre fan is extracted (at least a quarter of the {mask_px} pixels extracted at 37 rps) "
                  f"for {lo_b}-{hi_b} rps ({3 * lo_b}-{3 * hi_b} Hz){'' if contiguous else ' (not contiguously)'}; "
                  f"the paper: {p[0]}-{p[1]} rps. "
                  + ("Same band." if (lo_b, hi_b) == tuple(p) else
                     f"The band edges differ by {lo_b - p[0]:+d} / {hi_b - p[1]:+d} rps: the edge depends on the filter "
                     f"(here a Butterworth of order {FILTER_ORDER}, 2 sections, over {FAN_PARAMS['f0'] - FAN_PARAMS['half_width']:g}-"
                     f"{FAN_PARAMS['f0'] + FAN_PARAMS['half_width']:g} Hz; the paper's p = 4 taps are not given) and on the "
                     "flicker's harmonic content, which differ from the paper's."))
    else:
        md.append("Ours: the centre fan was not extracted at any speed.")
    return {"name": "rotation", "section": "§3.5", "title": "rotation speed", "rows": rows, "figures": figs,
            "csv": csvf, "band_rps": [lo_b, hi_b], "mask_px": mask_px, "markdown": "\n".join(md)}


# --------------------------------------------------------------------------- moving scenes (§3.6-3.7)
def _sine_speed(amp_px, period_s, times):
    return amp_px * 2 * np.pi / period_s * np.cos(2 * np.pi * times / period_s)


def _moving_experiment(cfg, out, name, section, title, moving_fan):
    from vibrotrack.pipeline.vibration.figures import panel_grid
    from vibrotrack.pipeline.synth.hfr import Fan, render_fan_scene

    S = cfg.fan_size
    r = 0.1 * S
    amp = 0.22 * S
    period = 1.5
    if moving_fan:
        fan = Fan(center=((S - 1) / 2, (S - 1) / 2), radius=r, rps=37.0,
                  path={"kind": "sine", "amplitude": (amp, 0.0), "period_s": period})
        scene = dict(background="wallpaper")
    else:
        fan = Fan(center=((S - 1) / 2, (S - 1) / 2), radius=r, rps=37.0)
        scene = dict(background="wallpaper",
                     background_motion={"kind": "sine", "amplitude": (amp, 0.0), "period_s": period})
    _log(f"{name}: rendering {cfg.moving_duration:g} s at {S}x{S}")
    frames, truth, params = render_fan_scene(size=S, fps=FAN_PARAMS["fps"], duration=cfg.moving_duration, fans=[fan],
                                             seed=cfg.seed, **scene)
    loc = _localizer(FAN_PARAMS)
    T = len(frames)
    times = np.arange(T) / FAN_PARAMS["fps"]
    w0 = min(loc.warmup_frames(), T - 1)
    step = max(1, int(round(cfg.series_step_s * FAN_PARAMS["fps"])))
    series_frames = list(range(w0, T, step))
    panel_frames = set(np.unique(np.linspace(w0, T - 1, cfg.n_panels).round().astype(int)).tolist())
    panels = {}
    margin = r + 4

    def red(m, I, mp):
        region = _disc(frames.shape[1:], truth["cx"][m], truth["cy"][m], margin + abs(_sine_speed(
            amp, period, times[m:m + 1])[0]) * (loc.lag_s + loc.filter_delay_s) * (1 if moving_fan else 0) + 2)
        if m in panel_frames:
            panels[m] = {"I": np.array(I), **{k: np.array(v) for k, v in mp.items()}}
        return region_stats(mp, region)

    _log(f"{name}: feature")
    table, stats, elapsed = stream_feature(loc, frames, sorted(set(series_frames) | panel_frames), red, chunk=cfg.chunk)
    speed = _sine_speed(amp, period, times) / S * 0.5  # m/s: the paper's field of view is 0.5 m wide
    rows = [{"frame": m, "time_s": float(times[m]), "speed_m_s": float(speed[m]), **stats[m]} for m in series_frames]
    valid = table["valid"]
    det = valid & (table["count"] > 0)
    err = np.hypot(table["cx"] - truth["cx"], table["cy"] - truth["cy"])
    plt = _plt()
    fig, (a, b) = plt.subplots(2, 1, figsize=(8, 5.4), sharex=True)
    ts = [x["time_s"] for x in rows]
    a.plot(ts, [x["K"] for x in rows], label="K")
    a.plot(ts, [x["G"] for x in rows], label="G")
    a2 = a.twinx()
    a2.plot(ts, [x["ratio"] for x in rows], color="tab:red", label="G/K")
    a2.set_ylim(0, 1.5)
    a.set_ylabel("amplitude")
    a2.set_ylabel("G/K")
    a.legend(loc="upper left", fontsize=7)
    a2.legend(loc="upper right", fontsize=7)
    a.set_title("(a) averaged K, G and G/K on the extracted pixels", fontsize=9)
    b.plot(times[valid], table["count"][valid], lw=0.8, label="extracted pixels (all)")
    b.plot(ts, [x["count"] for x in rows], ".", ms=3, label="on the fan")
    b2 = b.twinx()
    b2.plot(times, speed, "k--", lw=0.8, label=("fan" if moving_fan else "wallpaper") + " speed [m/s]")
    b.set_ylabel("pixels")
    b2.set_ylabel("speed [m/s]")
    b.set_xlabel("time [s]")
    b.legend(loc="upper left", fontsize=7)
    b2.legend(loc="upper right", fontsize=7)
    b.set_title("(b) number of extracted pixels and speed", fontsize=9)
    for ax in (a, b):
        ax.grid(alpha=0.3)
    fig.suptitle(f"the vibration paper {section} ({title}), ours", fontsize=10)
    fig.tight_layout()
    figs = [_savefig(fig, out / f"{name}.png")]
    if panels:
        panel_grid(panels, out / f"{name}_maps.png", fps=FAN_PARAMS["fps"], title=f"{title}: input, K, G, G/K, V")
        figs.append(f"{name}_maps.png")
    csvf = _write_csv(out / f"{name}.csv", rows)
    rr = [x["ratio"] for x in rows if np.isfinite(x["ratio"])]
    fast = np.abs(speed[series_frames]) > 0.5 * np.abs(speed).max()
    cnt = np.array([x["count"] for x in rows], float)
    outside = np.array([x["count_outside"] for x in rows], float)
    summary = {"ratio_mean": float(np.mean(rr)) if rr else np.nan, "ratio_range": _range(rr),
               "count_slow": float(cnt[~fast].mean()) if (~fast).any() else np.nan,
               "count_fast": float(cnt[fast].mean()) if fast.any() else np.nan,
               "count_outside_mean": float(outside.mean()) if outside.size else np.nan,
               "frames_with_outside": int((outside > 0).sum()), "series_frames": len(rows),
               "detected_fraction": float(det.sum() / max(valid.sum(), 1)),
               "centroid_err_median": float(np.nanmedian(err[det])) if det.any() else np.nan,
               "lag_s": loc.lag_s, "filter_delay_s": loc.filter_delay_s, "feature_s": elapsed}
    p = PAPER[name]
    md = [f"Paper: {p['text']}.", "",
          _table(["measure", "ours"],
                 [["G/K mean (range) on extracted pixels", f"{_f(summary['ratio_mean'])} "
                   f"({_f(summary['ratio_range'][0])}-{_f(summary['ratio_range'][1])})"],
                  ["pixels on the fan, slow half / fast half of the cycle",
                   f"{_f(summary['count_slow'], 1)} / {_f(summary['count_fast'], 1)}"],
                  ["pixels extracted away from the fan (mean; frames with any)",
                   f"{_f(summary['count_outside_mean'], 1)}; {summary['frames_with_outside']}/{len(rows)}"],
                  ["valid frames with a detection", f"{summary['detected_fraction'] * 100:.1f} %"],
                  ["median centroid error vs the fan's centre [px]", _f(summary["centroid_err_median"], 1)],
                  ["window lag + filter delay [ms]", f"{loc.lag_s * 1e3:.1f} + {loc.filter_delay_s * 1e3:.1f}"]]),
          "", _ratio_verdict(rows, p["ratio"], title)]
    if moving_fan:
        md.append(f"The fan's pixel count is {_f(summary['count_fast'], 1)} in the fast half of the cycle against "
                  f"{_f(summary['count_slow'], 1)} in the slow half ("
                  + ("it dips when the fan moves fast, as in the paper" if summary["count_fast"] < summary["count_slow"]
                     else "no dip, unlike the paper") + "); the windows trail the fan by the lag above.")
    return {"name": name, "section": section, "title": title, "rows": rows, "summary": summary, "figures": figs,
            "csv": csvf, "markdown": "\n".join(md)}


def exp_moving_fan(cfg, out):
    """§3.6: a 37 rps fan moving left-right (period 1.5 s) over a wallpaper of static blade shapes."""
    return _moving_experiment(cfg, out, "moving-fan", "§3.6", "moving fan over blade wallpaper", True)


def exp_moving_background(cfg, out):
    """§3.7: a fixed 37 rps fan in front of the blade wallpaper moving left-right (period 1.5 s)."""
    return _moving_experiment(cfg, out, "moving-background", "§3.7", "moving blade wallpaper", False)


# --------------------------------------------------------------------------- multicopter (§4)
def _appearance_trackers():
    from vibrotrack.pipeline.fusion.baselines import available_trackers

    have = available_trackers()
    return [n for n in ("mil", "kcf", "tld", "medianflow", "boosting") if n in have]


def _trimmed_centroid(xs, ys, half):
    """Mean of the pixels within ``half`` px (per axis) of their per-axis median: a centroid that
    ignores a minority of stray pixels far from the target (one mean-shift step from the median)."""
    mx, my = np.median(xs), np.median(ys)
    sel = (np.abs(xs - mx) <= half) & (np.abs(ys - my) <= half)
    return float(xs[sel].mean()), float(ys[sel].mean())


def _mc_experiment(cfg, out, name, background, people):
    from vibrotrack.pipeline.fusion.baselines import make_tracker
    from vibrotrack.pipeline.vibration.figures import panel_grid, trajectory
    from vibrotrack.pipeline.fusion.metrics import box_metrics
    from vibrotrack.pipeline.synth.hfr import render_multicopter_scene
    from vibrotrack.pipeline.fusion.trackers import FusionTracker

    S = cfg.mc_size
    fps = MC_PARAMS["fps"]
    _log(f"{name}: rendering {cfg.mc_duration:g} s at {S}x{S}")
    frames, truth, params = render_multicopter_scene(size=S, fps=fps, duration=cfg.mc_duration, background=background,
                                                     people=people, seed=cfg.seed)
    loc = _localizer(MC_PARAMS)
    T = len(frames)
    times = np.arange(T) / fps
    w0 = min(loc.warmup_frames(), T - 1)
    tstep = max(1, int(round(fps / cfg.tracker_fps)))
    track_frames = list(range(w0, T, tstep))
    panel_frames = set(np.unique(np.linspace(w0, T - 1, cfg.n_panels).round().astype(int)).tolist())
    panels, gmaps, vmed = {}, {}, {}
    bw, bh = 32, 24

    def red(m, I, mp):
        if m in panel_frames:
            panels[m] = {"I": np.array(I), **{k: np.array(v) for k, v in mp.items()}}
        if m in track_frames:
            gmaps[m] = np.array(mp["G"], np.float32)
            ys, xs = np.nonzero(mp["V"])
            vmed[m] = _trimmed_centroid(xs, ys, bw) if xs.size else None
        x0, y0, x1, y1 = truth["box"][m]
        region = np.zeros(frames.shape[1:], bool)
        region[max(int(y0) - 4, 0):int(y1) + 5, max(int(x0) - 4, 0):int(x1) + 5] = True
        return region_stats(mp, region)

    _log(f"{name}: feature")
    table, stats, elapsed = stream_feature(loc, frames, sorted(set(track_frames) | panel_frames), red, chunk=cfg.chunk)
    valid = table["valid"]
    det = valid & (table["count"] > 0)
    err = np.hypot(table["cx"] - truth["cx"], table["cy"] - truth["cy"])
    # truth delayed by the windows' lag: where the detections are centred in time
    lag = loc.lag_s
    tcx = np.interp(times - lag, times, truth["cx"])
    tcy = np.interp(times - lag, times, truth["cy"])
    err_lag = np.hypot(table["cx"] - tcx, table["cy"] - tcy)
    cnt = table["count"][valid]
    # appearance trackers from the first tracked frame on a 32x24 box, at tracker_fps
    f0 = track_frames[0]
    box0 = (truth["cx"][f0] - bw / 2, truth["cy"][f0] - bh / 2, bw, bh)
    gt = np.array([[truth["cx"][m] - bw / 2, truth["cy"][m] - bh / 2, bw, bh] for m in track_frames])
    boxes = {}
    for tn in _appearance_trackers():
        _log(f"{name}: tracker {tn} on {len(track_frames)} frames")
        trk = make_tracker(tn, {"visible": frames[f0]}, box0)
        bx = [trk.start({"visible": frames[f0]}).box]
        for m in track_frames[1:]:
            bx.append(trk.step({"visible": frames[m]}).box)
        boxes[tn] = np.array(bx)
    # ours: template matching on visible, on the vibration map G, and their fusion
    _log(f"{name}: template matching and fusion (visible + vibration)")
    vis = np.stack([frames[m] for m in track_frames])
    vib = np.stack([gmaps[m] for m in track_frames])
    for tn, mods in (("vtm", {"visible": vis}), ("vibration-tm", {"vibration": vib}),
                     ("fusion visible+vibration", {"visible": vis, "vibration": vib})):
        ft = FusionTracker({k: v[0] for k, v in mods.items()}, box0)
        st = [ft.start({k: v[0] for k, v in mods.items()})] + ft.step_batch({k: v[1:] for k, v in mods.items()})
        boxes[tn] = np.array([s.box for s in st])
    vib_boxes = np.array([[table["cx"][m] - bw / 2, table["cy"][m] - bh / 2, bw, bh] if det[m] else [np.nan] * 4
                          for m in track_frames])
    med_boxes = np.array([[vmed[m][0] - bw / 2, vmed[m][1] - bh / 2, bw, bh] if vmed.get(m) else [np.nan] * 4
                          for m in track_frames])
    # last detection held where a frame has none
    for bxs in (vib_boxes, med_boxes):
        last = np.array(box0, float)
        for i in range(len(bxs)):
            if np.isfinite(bxs[i]).all():
                last = bxs[i]
            else:
                bxs[i] = last
    boxes = {"vibration centroid (paper's)": vib_boxes, "vibration trimmed centroid (ours)": med_boxes, **boxes}
    trk_rows = []
    errs = {}
    for tn, bx in boxes.items():
        mt = box_metrics(bx, gt)
        ce = mt.center_error
        errs[tn] = ce
        trk_rows.append({"tracker": tn, "median_err_px": float(np.median(ce)), "final_err_px": float(ce[-1]),
                         "lost_fraction": float(np.mean(ce > bw / 2)), "iou": mt.mean_iou, "auc": mt.auc,
                         "precision_20": mt.precision_20})
    # figures
    from vibrotrack.pipeline.vibration.figures import timeseries

    figs = []
    ttab = {"time_s": times, "cx": table["cx"], "cy": table["cy"], "valid": valid, "count": table["count"]}
    timeseries(ttab, out / f"{name}_xy.png", truth={"time_s": times, "cx": truth["cx"], "cy": truth["cy"]},
               title=f"the vibration paper §4 ({background}): centroid vs truth, extracted pixels (ours)")
    figs.append(f"{name}_xy.png")
    trajectory(ttab, frames[0], out / f"{name}_trajectory.png", truth={"cx": truth["cx"], "cy": truth["cy"]},
               title=f"xy trajectory over frame 0 ({background})")
    figs.append(f"{name}_trajectory.png")
    if panels:
        panel_grid(panels, out / f"{name}_maps.png", fps=fps, title=f"multicopter ({background}): input, K, G, G/K, V")
        figs.append(f"{name}_maps.png")
    plt = _plt()
    fig, (a, b) = plt.subplots(1, 2, figsize=(10, 3.8))
    tt = times[track_frames]
    for tn, e in errs.items():
        a.plot(tt, e, lw=1.0, label=tn)
    a.axhline(bw / 2, color="k", ls=":", lw=0.8)
    a.set_yscale("symlog", linthresh=10)
    a.set_xlabel("time [s]")
    a.set_ylabel("centre error [px]")
    a.set_title("distance from the multicopter's centre", fontsize=9)
    a.legend(fontsize=6)
    a.grid(alpha=0.3)
    b.imshow(frames[track_frames[-1]], cmap="gray")
    cols = plt.rcParams["axes.prop_cycle"].by_key()["color"]
    for i, (tn, bx) in enumerate(boxes.items()):
        x, y, w, h = bx[-1]
        b.add_patch(plt.Rectangle((x, y), w, h, fill=False, color=cols[i % len(cols)], lw=1.2, label=tn))
    g = gt[-1]
    b.add_patch(plt.Rectangle((g[0], g[1]), g[2], g[3], fill=False, color="lime", lw=1.5, ls="--", label="truth"))
    b.set_title(f"boxes at t = {tt[-1]:.2f} s", fontsize=9)
    b.set_xticks([])
    b.set_yticks([])
    b.legend(fontsize=5, loc="lower left")
    fig.tight_layout()
    figs.append(_savefig(fig, out / f"{name}_trackers.png"))
    # six sample times like the paper's list of positions
    sample = np.unique(np.linspace(w0, T - 1, 6).round().astype(int))
    pos_rows = [[f"{times[m]:.2f}", f"({truth['cx'][m]:.0f},{truth['cy'][m]:.0f})",
                 f"({table['cx'][m]:.0f},{table['cy'][m]:.0f})" if det[m] else "none", _f(err[m], 1)] for m in sample]
    series = [{"frame": int(i), "time_s": float(times[i]), "valid": bool(valid[i]), "count": int(table["count"][i]),
               "cx": float(table["cx"][i]), "cy": float(table["cy"][i]), "truth_cx": float(truth["cx"][i]),
               "truth_cy": float(truth["cy"][i])} for i in range(0, T, max(1, T // 2000))]
    csvf = _write_csv(out / f"{name}.csv", series)
    _write_csv(out / f"{name}_trackers.csv", trk_rows)
    summary = {"frames": T, "valid_frames": int(valid.sum()), "detected_fraction": float(det.sum() / max(valid.sum(), 1)),
               "count_min": int(cnt[cnt > 0].min()) if (cnt > 0).any() else 0, "count_max": int(cnt.max()) if cnt.size else 0,
               "count_median": float(np.median(cnt)) if cnt.size else np.nan,
               "err_median": float(np.nanmedian(err[det])) if det.any() else np.nan,
               "err_p95": float(np.nanpercentile(err[det], 95)) if det.any() else np.nan,
               "err_max": float(np.nanmax(err[det])) if det.any() else np.nan,
               "err_lag_median": float(np.nanmedian(err_lag[det])) if det.any() else np.nan,
               "lag_s": lag, "feature_s": elapsed, "tracker_frames": len(track_frames),
               "tracker_fps": fps / tstep, "size": S, "duration_s": T / fps}
    p = PAPER[name]
    pdev = max(max(abs(a_[0] - b_[0]), abs(a_[1] - b_[1])) for a_, b_ in zip(p["truth"], p["detected"]))
    n_people = people + (4 if background == "walking-persons" else 0)
    md = [f"Paper: {p['text']}. Its six positions deviate from the red body's by at most {pdev} px per axis.", "",
          f"Ours: a synthetic quadcopter (four 2-blade propellers flickering at 80-100 Hz) over {background} with "
          f"{n_people} walking people swinging their arms and trees swaying.", "",
          _table(["measure", "paper (512x512, 15 s)", f"ours ({S}x{S}, {T / fps:g} s)"],
                 [["extracted pixels per frame (min-max)", f"{p['count'][0]}-{p['count'][1]}",
                   f"{summary['count_min']}-{summary['count_max']} (median {_f(summary['count_median'], 0)})"],
                  ["valid frames with a detection", "-", f"{summary['detected_fraction'] * 100:.1f} %"],
                  ["centroid error [px] median / 95 % / max", f"<= ~{p['max_dev_px']} (6 samples)",
                   f"{_f(summary['err_median'], 1)} / {_f(summary['err_p95'], 1)} / {_f(summary['err_max'], 1)}"],
                  ["median error vs truth delayed by the window lag", "-", _f(summary["err_lag_median"], 1)]]),
          "", "Sampled positions (truth = body centre; ours = centroid of the vibration pixels):", "",
          _table(["t [s]", "truth", "ours", "error [px]"], pos_rows), "",
          f"Trackers initialised on a 32x24 box at t = {times[f0]:.3f} s (the first valid frame) and stepped at "
          f"{fps / tstep:g} fps (every {tstep}th frame: OpenCV's MIL costs ~0.1 s a frame here, too slow for every "
          f"1000-fps frame). Lost = centre error > 16 px. The OpenCV trackers available here: "
          f"{', '.join(_appearance_trackers()) or 'none'} (KCF, TLD, MedianFlow and Boosting need opencv-contrib, "
          "not installed). Beyond the paper (ours): `vibration trimmed centroid` is the mean of the vibration pixels "
          "within 32 px of their per-axis median (it ignores a minority of stray pixels far from the target); `vtm`, `vibration-tm` and "
          "`fusion visible+vibration` are the fusion paper's template matching on the gray frames, on the vibration map G, "
          "and the two fused (N-modality fusion with the vibration map).", "",
          _table(["tracker", "median error [px]", "final error [px]", "lost (fraction of frames)", "mean IoU",
                  "success AUC", "precision@20"],
                 [[r["tracker"], _f(r["median_err_px"], 1), _f(r["final_err_px"], 1), _f(r["lost_fraction"]),
                   _f(r["iou"]), _f(r["auc"]), _f(r["precision_20"])] for r in trk_rows])]
    vib_lost = trk_rows[0]["lost_fraction"]
    med_lost = trk_rows[1]["lost_fraction"]
    stray = np.array([stats[m]["count_outside"] for m in sorted(stats)], float)
    summary.update(stray_mean=float(stray.mean()) if stray.size else np.nan,
                   stray_frames=float((stray > 0).mean()) if stray.size else np.nan)
    md += ["", f"Vibration pixels away from the multicopter (outside its box + 4 px): {_f(summary['stray_mean'], 1)} "
           f"per mapped frame on average, in {_f(summary['stray_frames'] * 100, 0)} % of the mapped frames."]
    app = [r for r in trk_rows if r["tracker"] in _appearance_trackers()]
    if app:
        worse = [r["tracker"] for r in app if r["lost_fraction"] > vib_lost]
        md += ["", f"Claim check: the vibration centroid (the paper's mean) is lost in {vib_lost * 100:.0f} % of the "
               f"tracked frames (our trimmed centroid: {med_lost * 100:.0f} %); "
               + ", ".join(f"{r['tracker']} in {r['lost_fraction'] * 100:.0f} %" for r in app) + ". "
               + (f"{', '.join(worse)} lose the target more often than the vibration feature, as the paper says."
                  if len(worse) == len(app) else
                  "Here the paper's claim does not hold: not every appearance tracker loses the target more often. "
                  "The synthetic multicopter is a dark, high-contrast shape, often on a smooth sky, easier for "
                  "appearance trackers than the paper's low-resolution footage"
                  + ("; and the mean centroid is pulled off by stray vibration pixels on the walkers' moving edges "
                     "(a hard edge crossing a pixel is a step, with energy in the 60-100 Hz band)"
                     if summary["stray_mean"] > 0.5 else "") + ".")]
    return {"name": name, "section": "§4", "title": f"multicopter over {background}", "summary": summary,
            "trackers": trk_rows, "figures": figs, "csv": csvf, "markdown": "\n".join(md)}


def exp_multicopter_trees(cfg, out):
    """§4.1: the multicopter over trees and a building."""
    return _mc_experiment(cfg, out, "multicopter-trees", "trees-and-building", people=0)


def exp_multicopter_people(cfg, out):
    """§4.2: the multicopter in front of walking people."""
    return _mc_experiment(cfg, out, "multicopter-people", "walking-persons", people=4)


# --------------------------------------------------------------------------- the fusion paper: audio-visual fusion
AV_TRACKERS = ("fusion", "vtm", "vpf", "mil", "camshift")


def _av_sequence(cfg, kind, work):
    from vibrotrack.pipeline.synth import av as synth_av

    d = work / kind
    opts = {} if cfg.av_duration is None else {"duration": cfg.av_duration}
    info = synth_av.make_av_sequence(kind, d, quick=cfg.av_quick, seed=cfg.seed, **opts)
    meta = json.loads((d / "meta.json").read_text())
    return d, info, meta


def _fusion_variants(steps, gt):
    """Fusion rules evaluated on the recorded per-modality estimates (no feedback, so each modality's
    tracker does not depend on the rule): the paper's, a gate-aware one and winner-take-all."""
    from vibrotrack.pipeline.fusion.metrics import box_metrics
    from vibrotrack.pipeline.fusion.trackers import fusion_weights

    P = np.array([[[m.x, m.y] for m in s.modalities] for s in steps], float)  # (T, N, 2)
    sig = np.array([[m.std for m in s.modalities] for s in steps])
    sc = np.array([[m.score for m in s.modalities] for s in steps])
    gated = np.array([[m.gated for m in s.modalities] for s in steps])
    w, h = steps[0].box[2], steps[0].box[3]
    rules = {}
    rules["paper (w ~ sigma S)"] = fusion_weights(sig, sc)
    # ours: a modality whose peak the gate rejected this frame is not trusted (weight from a zero score)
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


def _av_one(cfg, kind, work, out, names):
    """Synthesise one AV sequence, track it with every tracker, measure, plot."""
    from vibrotrack.pipeline.fusion.alignment import AlignedStream
    from vibrotrack.pipeline.io.maps import MapStream
    from vibrotrack.pipeline.fusion.baselines import make_tracker
    from vibrotrack.pipeline.fusion.run import track_streams
    from vibrotrack.pipeline.fusion.figures import plot_error_per_frame, plot_fmv_per_frame, plot_weights
    from vibrotrack.pipeline.fusion.metrics import box_metrics
    from vibrotrack.pipeline.io.boxes import read_boxes
    from vibrotrack.pipeline.io.sources import open_source
    from vibrotrack.pipeline.fusion.trackers import FusionTracker

    _log(f"av: synthesising {kind}")
    d, info, meta = _av_sequence(cfg, kind, work)
    gt = read_boxes(d / "groundtruth.txt")
    vis = np.load(d / "visible.npy", mmap_mode="r")
    n = min(len(vis), len(gt)) if cfg.av_frames is None else min(len(vis), len(gt), cfg.av_frames)
    fps_v = float(meta.get("fps_visible") or 0) or None
    fps_a = float(meta.get("fps_acoustic") or 0) or None
    ac = np.load(d / "acoustic.npy").astype(np.float32)
    src = open_source(str(d / "visible.npy"), fps=fps_v, gray=False)
    H, W = src.frame_shape[:2]
    aligned = {"acoustic": AlignedStream(MapStream(ac, fps_a, str(d / "acoustic.npy"), "npy"), (H, W), n, fps_v,
                                         name="acoustic")}
    vib_stream = False
    vpath = d / "vibration.npy"
    if vpath.exists():  # a vibration map stream of the target, if the synthesiser gives one (N-modality, ours)
        vm = np.load(vpath).astype(np.float32)
        fps_m = float(meta.get("fps_vibration") or 0) or fps_v
        aligned["vibration"] = AlignedStream(MapStream(vm, fps_m, str(vpath), "npy"), (H, W), n, fps_v,
                                             name="vibration")
        vib_stream = True
    box = [float(v) for v in gt[0]]

    def factory(nm, uses, opts=None):
        return (lambda first: make_tracker(nm, first, box, **(opts or {})), uses)

    trackers = {nm: factory(nm, ["visible", "acoustic"] if nm == "fusion" else ["visible"]) for nm in names}
    trackers["fusion+feedback (ours)"] = factory("fusion", ["visible", "acoustic"], {"feedback": True})
    trackers["acoustic-tm"] = (lambda first: FusionTracker({"acoustic": first["acoustic"]}, box), ["acoustic"])
    if vib_stream:
        trackers["fusion+vibration (ours)"] = factory("fusion", ["visible", "acoustic", "vibration"])
    _log(f"av: tracking {kind} ({n} frames, {W}x{H}) with {', '.join(trackers)}")
    try:
        steps, _ = track_streams(src, aligned, box, trackers, n, chunk=32)
    finally:
        src.close()
    g = gt[:n]
    res = {}
    for nm, st in steps.items():
        bx = np.array([s.box for s in st])
        m = box_metrics(bx, g)
        res[nm] = {"rspev": m.mean_rspev, "fmv": m.mean_fmv, "auc": m.auc, "precision_20": m.precision_20,
                   "per_frame_rspev": m.rspev, "per_frame_fmv": m.fmv}
    fus = steps["fusion"]
    wts = np.array([s.weights for s in fus])
    res["fusion"]["weights"] = wts
    res["fusion"]["weight_names"] = [mm.name for mm in fus[0].modalities]
    pw = PAPER["av"]["weights"].get(kind)
    if pw and pw[0] < len(wts):
        res["fusion"]["weights_at_paper_frame"] = [pw[0], *wts[pw[0]].tolist()]
    variants = _fusion_variants(fus, g) if cfg.fusion_variants else None
    base = kind.replace("av-", "")
    plot_error_per_frame({k: v["per_frame_rspev"] for k, v in res.items()}, out / f"av_{base}_rspev.png",
                         title=f"{kind}: top-left corner error per frame (cf. the fusion paper Fig. 3 / 5a)")
    plot_fmv_per_frame({k: v["per_frame_fmv"] for k, v in res.items()}, out / f"av_{base}_fmv.png")
    plot_weights(wts, res["fusion"]["weight_names"], out / f"av_{base}_weights.png")
    figs = [f"av_{base}_rspev.png", f"av_{base}_fmv.png", f"av_{base}_weights.png"]
    per = [{"frame": i, **{f"{nm}_{k}": float(v[f"per_frame_{k}"][i]) for nm, v in res.items() for k in ("rspev", "fmv")},
            **{f"weight_{wn}": float(wts[i, j]) for j, wn in enumerate(res["fusion"]["weight_names"])}}
           for i in range(n)]
    _write_csv(out / f"av_{base}_frames.csv", per)
    extra = {"frames": n, "size": [W, H], "fps_visible": fps_v, "fps_acoustic": fps_a,
             "acoustic_shape": list(ac.shape[1:]), "vibration_stream": vib_stream}
    return res, variants, extra, figs


def exp_av(cfg, out):
    """Seed 000 Tables 3-4 and Figures 3/5 on the three synthetic AV sequences."""
    from vibrotrack.pipeline.fusion.baselines import available_trackers

    try:
        from vibrotrack.pipeline.synth import av as synth_av  # noqa: F401
    except ImportError as exc:
        msg = f"Skipped: the synthetic audio-visual sequences (pipeline/synth_av.py) are not available ({exc})."
        return {"name": "av", "section": "the fusion paper", "title": "audio-visual fusion", "skipped": msg, "figures": [],
                "markdown": msg}
    import shutil
    import tempfile

    names = [n for n in AV_TRACKERS if n in available_trackers()]
    results, figs, variants, extra, failed = {}, [], {}, {}, {}
    for kind in cfg.av_sequences:
        work = Path(tempfile.mkdtemp(prefix="vibrotrack-av-"))  # the sequences are large: never in the report folder
        try:
            res, var, ex, fg = _av_one(cfg, kind, work, out, names)
        except Exception as exc:  # one sequence's failure must not lose the others'
            if os.environ.get("VIBROTRACK_DEBUG"):
                raise
            failed[kind] = " ".join(f"{type(exc).__name__}: {exc}".split())[:300]
            _log(f"av: {kind} failed: {failed[kind]}")
            continue
        finally:
            shutil.rmtree(work, ignore_errors=True)
        results[kind], extra[kind] = res, ex
        figs += fg
        if var is not None:
            variants[kind] = var
    _write_csv(out / "av.csv", [{"sequence": k, "tracker": nm, **{m: r[m] for m in ("rspev", "fmv", "auc", "precision_20")}}
                                for k, res in results.items() for nm, r in res.items()])
    allseq = PAPER["av"]["sequences"]
    cols = [k for k in allseq if k in cfg.av_sequences] + [k for k in cfg.av_sequences if k not in allseq]
    seqs = [k for k in cols if k in results]
    md = ["Synthetic analogues of the paper's three acoustic-optical sequences (drone in a room; speaker with "
          "disturbing people and occlusions; small distant motorbike with wind, trees and traffic), from "
          "`pipeline/synth_av.py`: "
          + "; ".join(f"{k}: {e['frames']} frames {e['size'][0]}x{e['size'][1]} at {_f(e['fps_visible'], 0)} fps, "
                      f"acoustic maps {e['acoustic_shape'][1]}x{e['acoustic_shape'][0]} at {_f(e['fps_acoustic'], 0)} fps"
                      for k, e in extra.items()) + ".", ""]
    if failed:
        md += ["**Failed sequences** (not in the means below): "
               + "; ".join(f"{k}: `{v}`" for k, v in failed.items()), ""]
    if not seqs:
        md.append("No sequence could be tracked.")
        return {"name": "av", "section": "the fusion paper", "title": "audio-visual fusion", "failed": failed,
                "figures": figs, "markdown": "\n".join(md)}
    label = {"fusion": "PAVF (fusion)", "vtm": "VTM", "vpf": "VPF", "mil": "MIL", "camshift": "CamShift"}
    order = list(results[seqs[0]])
    for metric, title, nd in (("rspev", "Table 3: RSPEV (px, lower is better)", 2),
                              ("fmv", "Table 4: F-measure (higher is better)", 2)):
        rows = []
        for nm in [n for n in order if n in AV_TRACKERS]:
            pv = PAPER["av"][metric].get(nm) if nm in ("fusion", "vtm", "vpf") else None
            cells = []
            for k in cols:
                i = allseq.index(k) if k in allseq else None
                ours = _f(results[k][nm][metric], nd) if k in results else "failed"
                cells.append(ours + (f" ({pv[i]:.2f})" if pv and i is not None else ""))
            mean = float(np.mean([results[k][nm][metric] for k in seqs]))
            cells.append(f"**{_f(mean, nd)}**" + (f" ({pv[3]:.2f})" if pv else ""))
            rows.append([label.get(nm, nm), *cells])
        pc = PAPER["av"][metric]["cgf"]
        rows.append(["CGF (paper only; not implemented)",
                     *[f"- ({pc[allseq.index(k)]:.2f})" if k in allseq else "-" for k in cols], f"- ({pc[3]:.2f})"])
        md += [f"**{title}** — ours (paper's in brackets)" + ("" if len(seqs) == len(cols) else
                                                             "; our mean over the sequences that ran"), "",
               _table(["tracker", *cols, "mean"], rows), ""]
    means = {nm: (float(np.mean([results[k][nm]["rspev"] for k in seqs])),
                  float(np.mean([results[k][nm]["fmv"] for k in seqs]))) for nm in order}
    best_r = min(means, key=lambda k: means[k][0])
    best_f = max(means, key=lambda k: means[k][1])
    vis_only = [n for n in ("vtm", "vpf", "mil", "camshift") if n in means]
    beats = [n for n in vis_only if means["fusion"][0] < means[n][0] and means["fusion"][1] > means[n][1]]
    md += [f"Claim check (fusion beats the visible-only trackers on both measures): the fusion's mean RSPEV is "
           f"{means['fusion'][0]:.2f} and F {means['fusion'][1]:.2f}; it beats {len(beats)} of {len(vis_only)} "
           f"visible-only trackers on both ({', '.join(beats) or 'none'}). Lowest mean RSPEV: {best_r}; highest "
           f"mean F: {best_f}. Our numbers are not the paper's: the sequences are synthetic analogues, not the "
           "paper's footage (their difficulty is set by the synthesiser), so only the ordering can be compared.", ""]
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
    md += ["Fusion weights:", "", *wl, ""]
    ours_rows = []
    for nm in [n for n in order if "ours" in n or n == "acoustic-tm"]:
        ours_rows.append([nm, *[f"{_f(results[k][nm]['rspev'])} / {_f(results[k][nm]['fmv'])}" if k in results
                                else "failed" for k in cols], f"{_f(means[nm][0])} / {_f(means[nm][1])}"])
    vseq = [k for k in seqs if k in variants]
    vn = list(variants[vseq[0]]) if vseq else []
    for v in vn:
        r_ = [variants[k][v] for k in vseq]
        ours_rows.append([f"fusion rule: {v}", *[f"{_f(variants[k][v]['rspev'])} / {_f(variants[k][v]['fmv'])}"
                                                 if k in variants else "failed" for k in cols],
                          f"{_f(np.mean([x['rspev'] for x in r_]))} / {_f(np.mean([x['fmv'] for x in r_]))}"])
    md += ["**Beyond the paper (ours)** — RSPEV / F per sequence. `acoustic-tm`: template matching on the "
           "acoustic maps alone; `fusion+feedback`: the fused estimate fed back as every modality's previous "
           "position (the gate then follows the fused track); fusion rules recomputed from the same per-modality "
           "estimates as `PAVF`: gate-aware (a modality whose peak the gate rejected in this frame gets weight 0), "
           "winner-take-all (the modality with the largest sigma S), squared weights. "
           + ("`fusion+vibration`: N-modality fusion with the sequence's vibration map stream."
              if any(e["vibration_stream"] for e in extra.values()) else
              "The synthetic AV sequences carry no vibration stream (their video is not high-frame-rate), so the "
              "N-modality fusion with the vibration map is evaluated on the multicopter scenes of §4 instead "
              "(`fusion visible+vibration` there)."), "",
           _table(["variant", *cols, "mean"], ours_rows), ""]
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
    return {"name": "av", "section": "the fusion paper", "title": "audio-visual fusion (Tables 3-4)",
            "results": results, "variants": variants, "sequences": extra, "failed": failed, "figures": figs,
            "markdown": "\n".join(md)}


# --------------------------------------------------------------------------- registry and report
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
}

_HEADINGS = {
    "brightness": "§3.1 Brightness (aperture)", "defocus": "§3.2 Defocus blur", "scale": "§3.3 Apparent scale",
    "orientation": "§3.4 Orientation", "rotation": "§3.5 Rotation speed (band selectivity)",
    "moving-fan": "§3.6 Moving fan over blade wallpaper", "moving-background": "§3.7 Moving wallpaper",
    "multicopter-trees": "§4.1 Multicopter over trees and a building",
    "multicopter-people": "§4.2 Multicopter in front of walking people",
    "av": "Seed 000: audio-visual fusion tracking (Tables 3-4, Figures 3 and 5)",
}


def _environment():
    from vibrotrack import kernels

    feat = kernels.VibrationFeature
    try:
        import cv2

        cv = cv2.__version__
    except ImportError:  # pragma: no cover
        cv = "missing"
    return {"arch": kernels.current_arch() if kernels.is_initialized() else None,
            "vibration_feature": f"{feat.__module__}.{feat.__qualname__}",
            "taichi_kernel": not feat.__module__.endswith("_ref_vibration"),
            "opencv": cv, "python": sys.version.split()[0], "cpu_count": os.cpu_count(),
            "load_average_1_5_15": list(os.getloadavg()) if hasattr(os, "getloadavg") else None,
            "appearance_trackers": _appearance_trackers()}


def _to_json(results, keep_markdown=False):
    def strip(o, top=True):
        if isinstance(o, dict):
            return {k: strip(v, False) for k, v in o.items() if k != "markdown" or (keep_markdown and not top)}
        return o

    return _clean({k: strip(v, False) for k, v in results.items()} if keep_markdown else strip(results))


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


def _merge_previous(out, cfg, results, timings):
    """With ``--only``: keep the other experiments of a report already in ``out`` made with the same
    configuration (their numbers, sections, figures and timings), so one experiment can be rerun."""
    prev_path = out / "experiments.json"
    if not prev_path.exists():
        return results, timings
    try:
        prev = json.loads(prev_path.read_text())
    except (OSError, ValueError):
        return results, timings
    mine = _clean(asdict(cfg))
    theirs = {k: prev.get("config", {}).get(k) for k in mine}
    if theirs != mine:
        _log("the report already in the output folder has another configuration: not merged")
        return results, timings
    sections = _report_sections(out / "REPORT.md") if (out / "REPORT.md").exists() else {}
    merged, mtimes = {}, {}
    for n in EXPERIMENTS:
        if n in results:
            merged[n], mtimes[n] = results[n], timings[n]
        elif n in prev.get("results", {}):
            r = dict(prev["results"][n])
            if "markdown" not in r:
                r["markdown"] = sections.get(_HEADINGS.get(n, n), "")
            if r.get("error") or r["markdown"]:
                merged[n] = r
                mtimes[n] = float(prev.get("timings_s", {}).get(n, 0.0))
    _log(f"merged with the previous report's {', '.join(k for k in merged if k not in results) or 'nothing'}")
    return merged, mtimes


def write_report(out, cfg, results, env, wall_s, timings=None):
    """``REPORT.md`` from the experiments' results."""
    lines = ["# vibrotrack: the papers' experiments on synthetic analogues", "",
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
             "Every number and figure below is measured by the command; only the papers' numbers (from "
             "SPEC.md and the papers) are typed in. **The scenes are synthetic analogues rendered by "
             "`pipeline/synth_hfr.py` and `pipeline/synth_av.py`, not the papers' footage**: where our numbers "
             "differ from the papers', that is the first reason, and the text says so where the cause is known.", "",
             f"Frames: fans {cfg.fan_size}x{cfg.fan_size} (the paper: 512x512) for {cfg.fan_duration:g} s per setting "
             f"(moving scenes {cfg.moving_duration:g} s), multicopter {cfg.mc_size}x{cfg.mc_size} for "
             f"{cfg.mc_duration:g} s (the paper: 512x512, 15 s): reduced to fit the run time, so pixel counts are "
             "smaller than the paper's by about the square of the size ratio.", "",
             "Feature parameters (docs/method.md §1): fans fs 2000, f0 110, hw 10, T0 9 ms, dTf 36 ms, theta1 30, theta2 0.5; "
             "multicopter fs 1000, f0 80, hw 20, T0 1/f0, dTf 44 ms, theta1 20, theta2 0.5; Butterworth band-pass of "
             f"order {FILTER_ORDER} (2 second-order sections). K, G and G/K are averaged over the extracted pixels "
             f"on the target (a disc around the true fan) at {cfg.n_maps} frames after the warm-up; 'px elsewhere' "
             "counts vibration pixels away from the target (distractor fans, wallpaper).", "", "## Summary", ""]
    summ = []
    for name, r in results.items():
        paper = PAPER.get(name, {}).get("text", "Tables 3-4: fusion best on both measures (RSPEV 22.17, F 0.75 mean)"
                                         if name == "av" else "")
        if r.get("error"):
            summ.append([_HEADINGS.get(name, name), paper, f"FAILED: {r['error']}"])
        elif r.get("skipped"):
            summ.append([_HEADINGS.get(name, name), paper, r["skipped"]])
        else:
            summ.append([_HEADINGS.get(name, name), paper, _summary_line(name, r)])
    lines += [_table(["experiment", "paper", "ours (measured)"], summ), ""]
    for name, r in results.items():
        lines += [f"## {_HEADINGS.get(name, name)}", ""]
        if r.get("error"):
            lines += [f"This experiment failed: `{r['error']}`.", ""]
            continue
        lines += [r["markdown"], ""]
        for fgr in r.get("figures", []):
            lines += [f"![{fgr}]({fgr})", ""]
    if timings:
        lines += ["## Run time", "", _table(["experiment", "wall time [s]"], [[n, f"{t:.1f}"] for n, t in timings.items()]
                                            + [["total", f"{wall_s:.1f}"]]), ""]
    lines += ["## Files", "", "`experiments.json` holds every number above (and the per-frame series); one CSV per "
              "experiment holds its rows.", ""]
    (out / "REPORT.md").write_text("\n".join(lines))
    return out / "REPORT.md"


def _summary_line(name, r):
    if "rows" in r and name in ("brightness", "defocus", "scale", "orientation"):
        lo, hi = _range([x["ratio"] for x in r["rows"]])
        det = sum(1 for x in r["rows"] if x["count"] > 0)
        return f"G/K {_f(lo)}-{_f(hi)}; target extracted in {det}/{len(r['rows'])} settings"
    if name == "rotation":
        b = r["band_rps"]
        return f"centre fan extracted at {b[0]}-{b[1]} rps (paper 33-41)" if b[0] is not None else "never extracted"
    if "summary" in r and name.startswith("moving"):
        s = r["summary"]
        return f"G/K mean {_f(s['ratio_mean'])}; detected in {s['detected_fraction'] * 100:.0f} % of frames"
    if name.startswith("multicopter"):
        s = r["summary"]
        lost = ", ".join(f"{t['tracker']} {t['lost_fraction'] * 100:.0f} %" for t in r["trackers"])
        return (f"median centroid error {_f(s['err_median'], 1)} px, {s['count_min']}-{s['count_max']} px; lost: {lost}")
    if name == "av":
        if not r.get("results"):
            return "no sequence ran"
        seqs = list(r["results"])
        if not seqs:
            return "no sequence ran"
        m = {nm: (np.mean([r["results"][k][nm]["rspev"] for k in seqs]), np.mean([r["results"][k][nm]["fmv"] for k in seqs]))
             for nm in ("fusion", "vtm", "vpf") if nm in r["results"][seqs[0]]}
        return "mean RSPEV / F: " + ", ".join(f"{k} {v[0]:.1f} / {v[1]:.2f}" for k, v in m.items())
    return ""


def shrink_pngs(paths, max_width=1000, colors=256):
    """Re-save PNG figures with an adaptive palette (and at most ``max_width`` px wide) so the
    committed report stays small; returns the total size in bytes."""
    from PIL import Image

    total = 0
    for p in paths:
        p = Path(p)
        if not p.exists():
            continue
        with Image.open(p) as im:
            im = im.convert("RGB")
            if im.width > max_width:
                im = im.resize((max_width, round(im.height * max_width / im.width)), Image.LANCZOS)
            im = im.quantize(colors=colors, method=Image.Quantize.FASTOCTREE)
            im.save(p, optimize=True)
        total += p.stat().st_size
    return total


def run_experiments(cfg, out, only=None):
    """Run the experiments named in ``only`` (default all, see :data:`EXPERIMENTS`) and write
    ``out/REPORT.md``, the figures (PNG), ``experiments.json`` and one CSV per experiment.

    Parameters
    ----------
    cfg : Config
        From :func:`make_config` (``full``, ``quick``, ``tiny``), or built directly.
    out : path
        Output folder (created).
    only : iterable of str, optional

    Returns
    -------
    dict
        Experiment name -> its results (``rows``/``summary``, ``figures``, ``markdown``; ``error`` where
        it failed, ``skipped`` where a module it needs is missing). Progress goes to stderr.

    Raises
    ------
    InputError
        An unknown experiment name.
    """
    names = list(EXPERIMENTS) if not only else list(only)
    bad = [n for n in names if n not in EXPERIMENTS]
    if bad:
        raise InputError(f"unknown experiment(s) {', '.join(bad)}; choose from {', '.join(EXPERIMENTS)}")
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    t0 = time.perf_counter()
    results, timings = {}, {}
    for n in names:
        t = time.perf_counter()
        _log(f"--- {n}")
        try:
            results[n] = EXPERIMENTS[n](cfg, out)
        except (ImportError, ModuleNotFoundError) as exc:
            results[n] = {"name": n, "skipped": f"Skipped: a module it needs is missing ({exc}).", "figures": [],
                          "markdown": f"Skipped: a module it needs is missing ({exc})."}
        except Exception as exc:  # one experiment's failure must not lose the others'
            if os.environ.get("VIBROTRACK_DEBUG"):
                raise
            msg = " ".join(f"{type(exc).__name__}: {exc}".split())
            results[n] = {"name": n, "error": msg if len(msg) <= 300 else msg[:297] + "...", "figures": []}
        timings[n] = time.perf_counter() - t
        _log(f"{n}: {timings[n]:.1f} s")
    wall = time.perf_counter() - t0
    env = _environment()
    fresh = list(results)
    if only:
        results, timings = _merge_previous(out, cfg, results, timings)
    env["sections_from_previous_run"] = [n for n in results if n not in fresh]
    doc = {"config": asdict(cfg), "environment": env, "wall_s": float(sum(timings.values())), "timings_s": timings,
           "paper": PAPER, "results": _to_json(results, keep_markdown=True)}
    (out / "experiments.json").write_text(json.dumps(_clean(doc), indent=1))
    figs = [out / f for n in fresh for f in results[n].get("figures", [])]
    size = shrink_pngs(figs)
    _log(f"{len(figs)} figures, {size / 1e6:.1f} MB")
    write_report(out, cfg, results, env, float(sum(timings.values())), timings)
    _log(f"done in {wall:.1f} s: {out / 'REPORT.md'}")
    return results
