"""Figures in the style of the vibration paper, from a :class:`~vibrotrack.pipeline.vibration.localizer.LocalizationResult`.

* :func:`panel_grid` — one column per chosen frame, rows (a) input, (b) K, (c) G, (d) G/K, (e) V
  (the vibration paper Figures 4, 6, 8, 10, 12, 15, 17, 19, 21); very wide or very tall frames are
  laid out to fill the page instead (:func:`panel_layout`);
* :func:`timeseries` — x, y of the centroid and the pixel count against time (Figures 16, 18, 20a);
* :func:`trajectory` — the xy trajectory over the first frame (Figures 20b, 22b);
* :class:`OverlayVideo` — the input with the box and centroid of the detections, via
  ``cv2.VideoWriter``.

Matplotlib runs on the Agg backend (no display needed).
"""

from __future__ import annotations

import math
import os

import numpy as np

__all__ = ["panel_layout", "panel_grid", "frame_label", "timeseries", "trajectory", "trajectory_figsize",
           "OverlayVideo", "write_figures"]


def _plt():
    import matplotlib

    matplotlib.use("Agg", force=True)
    import matplotlib.pyplot as plt

    return plt


#: The maps of :func:`panel_grid`: label, map key, colour map.
_PANELS = (("(a) input", "I", "gray"), ("(b) K", "K", "jet"), ("(c) G", "G", "jet"), ("(d) G/K", "ratio", "jet"),
           ("(e) V", "V", "gray"))
#: Frames whose width / height lies within these bounds keep the paper's grid.
_SQUARE_ISH = (1 / 3, 3.0)
#: The largest figure, inches (width, height); the panels are scaled to fit it.
_PAGE = (11.0, 13.0)
#: The longest side of one panel, inches.
_PANEL_MAX = 6.0
#: PNG writing: zlib's fastest level (the figures' pixels are the same; the files are larger).
_PNG = {"compress_level": 1}


def panel_layout(frame_shape, n_frames):
    """Where :func:`panel_grid` puts its panels, from the frames' aspect ratio.

    Each map (input, K, G, G/K, V) gets a block of ``r x c`` panels holding its ``n_frames``
    frames in row-major order. Square-ish frames keep the paper's grid: the blocks are rows of
    ``c = n_frames`` panels, stacked. Wide frames stack the blocks too, tall frames put them side
    by side, and ``c`` is chosen to bring the figure closest to a square page (a 640 x 40 strip
    gets one column of 25 panels, a 40 x 640 one a row of 25).

    Parameters
    ----------
    frame_shape : (H, W)
    n_frames : int

    Returns
    -------
    dict
        ``orientation`` (``"rows"``: blocks stacked, ``"columns"``: side by side), ``square_ish``
        (the paper's grid), ``block`` (``(r, c)``), ``rows``, ``cols`` (the panel grid),
        ``aspect`` (W / H) and ``figsize`` (inches).
    """
    H, W = (int(v) for v in frame_shape[:2])
    aspect = W / H
    m = len(_PANELS)
    square_ish = _SQUARE_ISH[0] <= aspect <= _SQUARE_ISH[1]
    stacked = aspect >= 1

    def grid(c):
        r = -(-n_frames // c)
        return (m * r, c) if stacked else (r, m * c)

    if square_ish:
        c = n_frames
    else:  # log of the grid's width / height: 0 is a square page
        c = min(range(1, n_frames + 1), key=lambda c: abs(np.log(grid(c)[1] * aspect / grid(c)[0])))
    rows, cols = grid(c)
    r = -(-n_frames // c)
    # inches per panel height: fit the page, no panel side over _PANEL_MAX
    unit = min(_PAGE[0] / (cols * aspect), _PAGE[1] / rows, _PANEL_MAX / max(aspect, 1.0), 2.1 if square_ish else 9)
    if square_ish:
        figsize = (cols * aspect * unit + 1.2, rows * unit)
    elif stacked:  # labels left of the blocks, colour bars right
        figsize = (cols * (aspect * unit + 0.1) + 1.6, rows * (unit + 0.08) + 0.5 * m + 0.4)
    else:  # time labels under the panels, colour bars under the blocks
        figsize = (cols * (aspect * unit + 0.08) + 0.4, rows * (unit + 0.6) + 1.2)
    return {"orientation": "rows" if stacked else "columns", "square_ish": square_ish, "block": (r, c),
            "rows": rows, "cols": cols, "aspect": aspect, "figsize": figsize}


def _cell(layout, j, i):
    """Panel grid position ``(row, col)`` of frame ``j`` in map ``i``'s block."""
    r, c = layout["block"]
    br, bc = divmod(j, c)
    if layout["orientation"] == "rows":
        return i * r + br, bc
    return br, i * c + bc


def frame_label(frame, fps):
    """``"t = 0.00507 s"`` for ``frame`` at ``fps`` (``"frame N"`` when the rate is unknown).

    The time has as many decimals as the frame interval needs, at least 3: ``10**-decimals`` is at
    most ``1 / fps``, so distinct frames get distinct labels.
    """
    if not fps:
        return f"frame {frame}"
    decimals = max(3, math.ceil(math.log10(fps)))
    return f"t = {frame / fps:.{decimals}f} s"


def panel_grid(maps, path, fps=None, theta2=None, title=None):
    """Input / K / G / G/K / V at the frames in ``maps`` (``{frame: {"I","K","G","ratio","V"}}``).

    K and G share one colour scale across the frames (as the paper's rows do); G/K is shown on
    0..1.2 (the paper's ratios stay near 0.7–1.1). The panels are laid out by
    :func:`panel_layout` from the frames' aspect ratio; each map has one colour bar.
    """
    plt = _plt()
    frames = sorted(maps)
    if not frames:
        raise ValueError("panel_grid needs at least one frame's maps")
    lay = panel_layout(np.shape(maps[frames[0]]["I"])[:2], len(frames))
    kmax = max(float(np.max(maps[f]["K"])) for f in frames) or 1.0
    gmax = max(float(np.max(maps[f]["G"])) for f in frames) or 1.0
    vmax = max(kmax, gmax)
    imax = max(float(np.max(maps[f]["I"])) for f in frames)
    limits = {"I": (0, 255 if imax <= 255 else imax), "K": (0, vmax), "G": (0, vmax), "ratio": (0, 1.2), "V": (0, 1)}
    if lay["square_ish"]:
        fig = _panel_rows(plt, maps, frames, lay, limits, fps, title=title)
    else:
        fig = _panel_blocks(plt, maps, frames, lay, limits, fps)
        if title:
            fig.suptitle(title)
    fig.savefig(path, dpi=110, pil_kwargs=_PNG)
    plt.close(fig)
    return path


#: Margins of :func:`_panel_rows`, inches: left of the rows (their labels), right of them (the colour
#: bar, its gap and its tick labels), above (the frames' times; the title), below, between rows.
_ROWS_MARGINS = {"left": 0.45, "right": 0.72, "top": 0.32, "title": 0.3, "bottom": 0.1, "gap": 0.12}


def _panel_rows(plt, maps, frames, lay, limits, fps, title=None):
    """The paper's grid: one row per map, its frames side by side in one image (frames at the top).

    Each row is a single image of the frames with white gaps between them and a frame drawn around
    each, which looks like a row of panels. The axes are placed by hand, in inches from the
    figure's width: a layout engine measuring every label took half of the figure's time (0.5 of
    1.0 s at 192 x 192 on a 2-core AMD EPYC family 23).
    """
    from matplotlib.patches import Rectangle

    H, W = np.shape(maps[frames[0]]["I"])[:2]
    gap = max(1, round(0.06 * W))
    step = W + gap
    m = _ROWS_MARGINS
    n = len(_PANELS)
    top = m["top"] + (m["title"] if title else 0.0)
    aspect = (len(frames) * step - gap) / H  # of a row image, pixels square
    row_w = lay["figsize"][0] - m["left"] - m["right"]
    # as wide as the layout's figure, or shorter where the rows would not fit the page's height
    row_h = min(row_w / aspect, (_PAGE[1] - top - m["bottom"] - (n - 1) * m["gap"]) / n)
    row_w = row_h * aspect
    fig_w = m["left"] + row_w + m["right"]
    fig_h = top + n * row_h + (n - 1) * m["gap"] + m["bottom"]
    fig = plt.figure(figsize=(fig_w, fig_h))
    for i, (label, key, cmap) in enumerate(_PANELS):
        y0 = fig_h - top - (i + 1) * row_h - i * m["gap"]
        ax = fig.add_axes((m["left"] / fig_w, y0 / fig_h, row_w / fig_w, row_h / fig_h))
        row = np.full((H, len(frames) * step - gap), np.nan, dtype=np.float32)  # NaN: the white gaps
        for j, f in enumerate(frames):
            row[:, j * step:j * step + W] = maps[f][key]
        lo, hi = limits[key]
        im = ax.imshow(row, cmap=plt.get_cmap(cmap).with_extremes(bad="white"), interpolation="nearest",
                       vmin=lo, vmax=hi, aspect="auto")
        ax.set_frame_on(False)
        for j in range(len(frames)):
            ax.add_patch(Rectangle((j * step - 0.5, -0.5), W, H, fill=False, lw=0.8, ec="black"))
        ax.set_yticks([])
        ax.set_ylabel(label)
        first = i == 0
        ax.set_xticks([j * step + (W - 1) / 2 for j in range(len(frames))] if first else [],
                      [frame_label(f, fps) for f in frames] if first else [])
        ax.tick_params(axis="x", top=first, labeltop=first, bottom=False, labelbottom=False, length=0, labelsize=9)
        cax = fig.add_axes(((m["left"] + row_w + 0.08) / fig_w, (y0 + 0.05 * row_h) / fig_h, 0.13 / fig_w,
                            0.9 * row_h / fig_h))
        fig.colorbar(im, cax=cax)
    if title:
        fig.suptitle(title, y=1 - 0.06 / fig_h, va="top")
    return fig


def _panel_blocks(plt, maps, frames, lay, limits, fps):
    """Wide or tall frames: one axes per panel, each map's block of panels stacked or side by side."""
    fig, axes = plt.subplots(lay["rows"], lay["cols"], figsize=lay["figsize"], squeeze=False, layout="constrained")
    for ax in axes.flat:
        ax.set_axis_off()
    for i, (label, key, cmap) in enumerate(_PANELS):
        block = []
        for j, f in enumerate(frames):
            ax = axes[_cell(lay, j, i)]
            ax.set_axis_on()
            ax.set_xticks([])
            ax.set_yticks([])
            block.append(ax)
            lo, hi = limits[key]
            im = ax.imshow(np.asarray(maps[f][key], dtype=np.float32), cmap=cmap, interpolation="nearest",
                           vmin=lo, vmax=hi)
            when = frame_label(f, fps)
            if lay["orientation"] == "rows":
                ax.set_ylabel(when, fontsize=7, rotation=0, ha="right", va="center")
                ax.xaxis.set_visible(False)  # no ticks, no label: nothing for the layout to measure
            else:
                ax.set_xlabel(when, fontsize=7, rotation=90)
                ax.yaxis.set_visible(False)
            if j == 0:
                ax.set_title(label, fontsize=9, loc="left")
        # one colour bar per map keeps the frames comparable
        if lay["orientation"] == "rows":
            fig.colorbar(im, ax=block, shrink=0.9, pad=0.01, aspect=8)
        else:
            fig.colorbar(im, ax=block, location="bottom", shrink=0.9, pad=0.01)
    return fig


def timeseries(table, path, truth=None, title=None):
    """x and y of the centroid and the number of vibration pixels against time."""
    plt = _plt()
    t = table["time_s"]
    fig, axes = plt.subplots(3, 1, figsize=(7, 6.5), sharex=True)
    for ax, key, label in ((axes[0], "cx", "x [pixel]"), (axes[1], "cy", "y [pixel]")):
        ax.plot(t, table[key], ".", ms=2, color="tab:blue", label="detected")
        if truth is not None and key in truth:
            ax.plot(truth["time_s"], truth[key], "-", lw=0.8, color="tab:red", label="truth")
            ax.legend(loc="best", fontsize=8)
        ax.set_ylabel(label)
        ax.grid(alpha=0.3)
    axes[2].plot(t, np.where(table["valid"], table["count"], np.nan), "-", lw=0.8, color="k")
    axes[2].set_ylabel("pixels")
    axes[2].set_xlabel("time [s]")
    axes[2].grid(alpha=0.3)
    if title:
        fig.suptitle(title)
    fig.tight_layout()
    fig.savefig(path, dpi=110, pil_kwargs=_PNG)
    plt.close(fig)
    return path


def trajectory_figsize(frame_shape, side=6.0):
    """Figure size (inches) of :func:`trajectory`: the frame's longer side ``side`` inches, plus
    room for the axis labels and the title (a 640 x 40 frame gives a wide strip, never a page of
    white)."""
    H, W = (int(v) for v in frame_shape[:2])
    scale = side / max(H, W)
    return (max(W * scale, 0.3) + 1.2, max(H * scale, 0.3) + 1.1)


def trajectory(table, first_frame, path, truth=None, title=None):
    """The xy trajectory of the centroid over the first input frame."""
    plt = _plt()
    H, W = first_frame.shape[:2]
    fig, ax = plt.subplots(figsize=trajectory_figsize((H, W)))
    ax.imshow(first_frame, cmap="gray", interpolation="nearest")
    ok = np.isfinite(table["cx"])
    ax.plot(table["cx"][ok], table["cy"][ok], "-", lw=1.0, color="tab:cyan", label="detected")
    if truth is not None:
        ax.plot(truth["cx"], truth["cy"], "--", lw=0.8, color="tab:red", label="truth")
    if ok.any():
        ax.plot(table["cx"][ok][0], table["cy"][ok][0], "+", ms=10, color="tab:blue")
    ax.set_xlim(-0.5, W - 0.5)
    ax.set_ylim(H - 0.5, -0.5)
    ax.set_xlabel("x [pixel]")
    ax.set_ylabel("y [pixel]")
    ax.legend(loc="lower right", fontsize=8)
    if title:
        ax.set_title(title)
    fig.tight_layout()
    fig.savefig(path, dpi=110, pil_kwargs=_PNG)
    plt.close(fig)
    return path


def _upscaled_bgr(img, scale, out=None):
    """``img`` (H, W) gray or (H, W, 3) RGB uint8 as BGR with each pixel repeated into a ``scale`` x
    ``scale`` block: ``out`` (H * scale, W * scale, 3) uint8, written in place when given.

    OpenCV's nearest-neighbour resize maps output pixel ``x`` to input pixel ``floor(x / scale)``,
    which at an integer factor is exact pixel repetition (the same array as ``np.repeat`` along both
    axes), and runs outside the interpreter lock: about 8 times faster than a broadcast copy into a
    block view at 192x192 and scale 2.
    """
    import cv2

    H, W = img.shape[:2]
    big = cv2.resize(img, (W * scale, H * scale), interpolation=cv2.INTER_NEAREST) if scale != 1 else img
    code = cv2.COLOR_GRAY2BGR if img.ndim == 2 else cv2.COLOR_RGB2BGR
    if out is None:
        return cv2.cvtColor(big, code)
    cv2.cvtColor(big, code, dst=out)
    return out


class OverlayVideo:
    """Video of the input with the detections drawn on it (box in green, centroid cross in red).

    The frames of a :meth:`write` call are drawn and encoded on a worker thread (OpenCV releases
    the interpreter meanwhile) while the caller goes on; the next :meth:`write` first waits for the
    previous batch, so at most one batch is in flight. :meth:`close` waits for the last one and
    raises what the worker raised.

    Parameters
    ----------
    path : str
        ``.mp4`` (``mp4v``) or ``.avi`` (``MJPG``).
    frame_shape : (H, W)
    fps : float
        Playback frame rate of the file (high-speed input plays in slow motion).
    scale : int
        Pixel repetition, so small frames stay visible.
    """

    def __init__(self, path, frame_shape, fps=30.0, scale=None):
        import cv2

        self.cv2 = cv2
        H, W = frame_shape
        self.scale = int(scale or max(1, min(4, 512 // max(H, W))))
        self.size = (W * self.scale, H * self.scale)
        codec = "MJPG" if path.lower().endswith(".avi") else "mp4v"
        self.path = path
        self._w = cv2.VideoWriter(path, cv2.VideoWriter_fourcc(*codec), float(fps), self.size)
        if not self._w.isOpened():
            raise OSError(f"{path}: OpenCV cannot write this video ({codec})")
        self.frames = 0
        self._worker = None
        self._pending = None

    def _to8(self, frames):
        f = np.asarray(frames)
        if f.dtype == np.uint8:
            return f
        if f.dtype == np.uint16:
            return (f >> 8).astype(np.uint8) if f.max() > 255 else f.astype(np.uint8)
        return np.clip(np.rint(f), 0, 255).astype(np.uint8)

    def write(self, table, frames):
        """Queue ``frames`` (n, H, W) gray or (n, H, W, 3) RGB with their ``table`` rows (n)."""
        from concurrent.futures import ThreadPoolExecutor

        f8 = self._to8(frames)
        if np.may_share_memory(f8, frames):
            f8 = f8.copy()  # the caller may reuse its buffer
        rows = {k: np.array(table[k][:len(f8)]) for k in ("valid", "count", "x0", "y0", "x1", "y1", "cx", "cy",
                                                           "frame", "time_s")}
        self._wait()
        if self._worker is None:
            self._worker = ThreadPoolExecutor(1, thread_name_prefix="overlay-video")
        self._pending = self._worker.submit(self._encode, rows, f8)

    def _wait(self):
        pending, self._pending = self._pending, None
        if pending is not None:
            pending.result()

    def _encode(self, table, f8):
        cv2 = self.cv2
        s = self.scale
        H, W = f8.shape[1:3]
        bgr = np.empty((H * s, W * s, 3), dtype=np.uint8)
        for i in range(f8.shape[0]):
            _upscaled_bgr(f8[i], s, bgr)
            if table["valid"][i] and table["count"][i] > 0:
                x0, y0, x1, y1 = (int(table[k][i]) for k in ("x0", "y0", "x1", "y1"))
                cv2.rectangle(bgr, (x0 * s, y0 * s), ((x1 + 1) * s - 1, (y1 + 1) * s - 1), (0, 255, 0), 1)
                cx, cy = table["cx"][i], table["cy"][i]
                c = (int(round((cx + 0.5) * s)), int(round((cy + 0.5) * s)))
                cv2.drawMarker(bgr, c, (0, 0, 255), cv2.MARKER_CROSS, max(8, 3 * s), 1)
            label = f"{int(table['frame'][i])}  {table['time_s'][i]:.4f}s  n={int(table['count'][i])}"
            cv2.putText(bgr, label, (3, 12), cv2.FONT_HERSHEY_PLAIN, 0.8, (255, 255, 0), 1, cv2.LINE_AA)
            self._w.write(bgr)
            self.frames += 1

    def __call__(self, table, frames):
        self.write(table, frames)

    def close(self):
        """Wait for the frames in flight and finish the file."""
        try:
            self._wait()
        finally:
            if self._worker is not None:
                self._worker.shutdown(wait=True)
                self._worker = None
            if self._w is not None:
                self._w.release()
                self._w = None

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()
        return False


def write_figures(result, out_dir, fps, truth=None, title=None):
    """All figures of a result into ``out_dir``; returns the paths written."""
    paths = []
    if result.maps:
        paths.append(panel_grid(result.maps, os.path.join(out_dir, "maps.png"), fps=fps, title=title))
    if result.n_frames:
        paths.append(timeseries(result.table, os.path.join(out_dir, "timeseries.png"), truth=truth, title=title))
        if result.first_frame is not None:
            paths.append(trajectory(result.table, result.first_frame, os.path.join(out_dir, "trajectory.png"),
                                    truth=truth, title=title))
    return paths
