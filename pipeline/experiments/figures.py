"""The experiments' own figures (PNG, matplotlib's Agg backend): sweep curves, map strips, the
rotation band, a moving scene's series and the §4 trackers; and shrinking the PNGs for the report.

Every function writes one file and returns its name (relative to the output folder).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

__all__ = ["sweep_figure", "strip_figure", "rotation_figure", "moving_figure", "trackers_figure", "shrink_pngs"]


def _plt():
    import matplotlib

    matplotlib.use("Agg", force=True)
    import matplotlib.pyplot as plt

    return plt


def _savefig(fig, path, dpi=80):
    fig.savefig(path, dpi=dpi)
    _plt().close(fig)
    return Path(path).name


def _finish(fig, axes, title, path):
    """Grid the ``axes``, title the figure, lay it out and save it."""
    for ax in axes:
        ax.grid(alpha=0.3)
    fig.suptitle(title, fontsize=10)
    fig.tight_layout()
    return _savefig(fig, path)


def sweep_figure(path, title, xs, xlabel, rows, size_key, size_label, expected=None, paper=None, logx=False):
    """(a) K, G and G/K against a sweep's setting, (b) the extracted size against the truth.

    Parameters
    ----------
    path : path
    title : str
    xs : sequence of float
        The settings, one per row.
    xlabel : str
    rows : list of dict
        Per setting: ``K``, ``G``, ``ratio`` and ``size_key``.
    size_key, size_label : str
        Which size to plot in (b), and its axis label.
    expected : sequence of float, optional
        The target's true size per setting.
    paper : (float, float), optional
        The paper's G/K range, shaded.
    logx : bool
        Logarithmic setting axis.

    Returns
    -------
    str
    """
    plt = _plt()
    fig, (a, b) = plt.subplots(1, 2, figsize=(9.5, 3.4))
    a.plot(xs, [r["K"] for r in rows], "o-", label="K (input)")
    a.plot(xs, [r["G"] for r in rows], "s-", label="G (filtered)")
    a.set_xlabel(xlabel)
    a.set_ylabel("averaged amplitude [gray levels]")
    a2 = a.twinx()
    a2.plot(xs, [r["ratio"] for r in rows], "^-", color="tab:red", label="G/K")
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
    if logx:
        a.set_xscale("log")
        b.set_xscale("log")
    return _finish(fig, (a, b), title, path)


def strip_figure(path, title, labels, maps_list):
    """Rows input / K / G / G/K / V, one column per sweep setting (the vibration paper's Figures 4,
    6, 8, 10, 12).

    Parameters
    ----------
    path : path
    title : str
    labels : list of str
        Column titles.
    maps_list : list of dict
        Per column ``{"I", "K", "G", "ratio", "V"}``, each ``(H, W)``.

    Returns
    -------
    str
    """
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


def rotation_figure(path, rows, theta2, paper_band):
    """(a) K, G, G/K on the pixels extracted at 37 rps, (b) extracted pixels, against the centre
    fan's speed.

    Parameters
    ----------
    path : path
    rows : list of dict
        Per speed: ``value`` (rps), ``K``, ``G``, ``ratio``, ``count``.
    theta2 : float
        The ratio threshold, drawn as a line.
    paper_band : (int, int)
        The speeds (rps) at which the paper extracts the centre fan, shaded.

    Returns
    -------
    str
    """
    plt = _plt()
    fig, (a, b) = plt.subplots(1, 2, figsize=(9.5, 3.4))
    xs = [r["value"] for r in rows]
    a.plot(xs, [r["K"] for r in rows], "o-", label="K")
    a.plot(xs, [r["G"] for r in rows], "s-", label="G")
    a2 = a.twinx()
    a2.plot(xs, [r["ratio"] for r in rows], "^-", color="tab:red", label="G/K")
    a2.axhline(theta2, color="tab:red", ls=":", lw=0.8)
    a2.set_ylim(0, 1.5)
    a.set_xlabel("centre fan [rps]")
    a.set_ylabel("amplitude on the 37-rps pixels")
    a.legend(fontsize=7, loc="upper left")
    a2.legend(fontsize=7, loc="upper right")
    a.set_title("(a) K, G, G/K on the pixels extracted at 37 rps", fontsize=9)
    b.bar(xs, [r["count"] for r in rows], color="tab:blue", label="ours")
    b.axvspan(paper_band[0] - 0.5, paper_band[1] + 0.5, color="tab:green", alpha=0.15,
              label=f"paper: extracted {paper_band[0]}-{paper_band[1]} rps")
    b.set_xlabel("centre fan [rps]")
    b.set_ylabel("extracted pixels on the centre fan")
    b.legend(fontsize=7)
    b.set_title("(b) number of extracted pixels", fontsize=9)
    return _finish(fig, (a, b), "the vibration paper §3.5 (rotation speed, band selectivity), ours", path)


def moving_figure(path, title, rows, times, table, speed, mover):
    """(a) K, G and G/K on the target over time, (b) extracted pixels and the mover's speed.

    Parameters
    ----------
    path : path
    title : str
    rows : list of dict
        Per measured frame: ``time_s``, ``K``, ``G``, ``ratio``, ``count`` (on the target).
    times : ndarray (T,)
        Every frame's time (s).
    table : dict of ndarray (T,)
        The localiser's per-frame table (``valid``, ``count``).
    speed : ndarray (T,)
        The mover's speed (m/s).
    mover : str
        What moves (``fan`` or ``wallpaper``), for the legend.

    Returns
    -------
    str
    """
    plt = _plt()
    valid = table["valid"]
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
    b2.plot(times, speed, "k--", lw=0.8, label=f"{mover} speed [m/s]")
    b.set_ylabel("pixels")
    b2.set_ylabel("speed [m/s]")
    b.set_xlabel("time [s]")
    b.legend(loc="upper left", fontsize=7)
    b2.legend(loc="upper right", fontsize=7)
    b.set_title("(b) number of extracted pixels and speed", fontsize=9)
    return _finish(fig, (a, b), title, path)


def trackers_figure(path, times, errors, boxes, truth, frame, lost_px):
    """Each tracker's centre error over time, and every tracker's last box on the last frame.

    Parameters
    ----------
    path : path
    times : ndarray (N,)
        Times of the tracked frames (s).
    errors : dict of str -> ndarray (N,)
        Centre error (px) per tracker.
    boxes : dict of str -> ndarray (N, 4)
        ``x, y, w, h`` per tracker.
    truth : ndarray (4,)
        The true box on the last tracked frame.
    frame : ndarray (H, W)
        The last tracked frame.
    lost_px : float
        The centre error beyond which a tracker counts as lost, drawn as a line.

    Returns
    -------
    str
    """
    plt = _plt()
    fig, (a, b) = plt.subplots(1, 2, figsize=(10, 3.8))
    for tn, e in errors.items():
        a.plot(times, e, lw=1.0, label=tn)
    a.axhline(lost_px, color="k", ls=":", lw=0.8)
    a.set_yscale("symlog", linthresh=10)
    a.set_xlabel("time [s]")
    a.set_ylabel("centre error [px]")
    a.set_title("distance from the multicopter's centre", fontsize=9)
    a.legend(fontsize=6)
    a.grid(alpha=0.3)
    b.imshow(frame, cmap="gray")
    cols = plt.rcParams["axes.prop_cycle"].by_key()["color"]
    for i, (tn, bx) in enumerate(boxes.items()):
        x, y, w, h = bx[-1]
        b.add_patch(plt.Rectangle((x, y), w, h, fill=False, color=cols[i % len(cols)], lw=1.2, label=tn))
    b.add_patch(plt.Rectangle((truth[0], truth[1]), truth[2], truth[3], fill=False, color="lime", lw=1.5, ls="--",
                              label="truth"))
    b.set_title(f"boxes at t = {times[-1]:.2f} s", fontsize=9)
    b.set_xticks([])
    b.set_yticks([])
    b.legend(fontsize=5, loc="lower left")
    fig.tight_layout()
    return _savefig(fig, path)


def shrink_pngs(paths, max_width=1000, colors=256):
    """Re-save PNG figures with an adaptive palette, at most ``max_width`` px wide, so that the
    committed report stays small.

    Parameters
    ----------
    paths : iterable of path
        Missing files are skipped.
    max_width : int
    colors : int
        Palette size.

    Returns
    -------
    int
        The files' total size in bytes.
    """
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
