"""Figures in the style of the vibration paper, from a :class:`~vibrotrack.pipeline.vibration.localizer.LocalizationResult`.

* :func:`panel_grid` — one column per chosen frame, rows (a) input, (b) K, (c) G, (d) G/K, (e) V
  (the vibration paper Figures 4, 6, 8, 10, 12, 15, 17, 19, 21);
* :func:`timeseries` — x, y of the centroid and the pixel count against time (Figures 16, 18, 20a);
* :func:`trajectory` — the xy trajectory over the first frame (Figures 20b, 22b);
* :class:`OverlayVideo` — the input with the box and centroid of the detections, via
  ``cv2.VideoWriter``.

Matplotlib runs on the Agg backend (no display needed).
"""

from __future__ import annotations

import os

import numpy as np

__all__ = ["panel_grid", "timeseries", "trajectory", "OverlayVideo", "write_figures"]


def _plt():
    import matplotlib

    matplotlib.use("Agg", force=True)
    import matplotlib.pyplot as plt

    return plt


def panel_grid(maps, path, fps=None, theta2=None, title=None):
    """Rows input / K / G / G/K / V at the frames in ``maps`` (``{frame: {"I","K","G","ratio","V"}}``).

    K and G share one colour scale across the columns (as the paper's rows do); G/K is shown on
    0..1.2 (the paper's ratios stay near 0.7–1.1).
    """
    plt = _plt()
    frames = sorted(maps)
    if not frames:
        raise ValueError("panel_grid needs at least one frame's maps")
    n = len(frames)
    fig, axes = plt.subplots(5, n, figsize=(2.1 * n + 1.2, 10.5), squeeze=False, layout="constrained")
    kmax = max(float(np.max(maps[f]["K"])) for f in frames) or 1.0
    gmax = max(float(np.max(maps[f]["G"])) for f in frames) or 1.0
    vmax = max(kmax, gmax)
    imax = max(float(np.max(maps[f]["I"])) for f in frames)
    rows = [("(a) input", "I", "gray", (0, 255 if imax <= 255 else imax)), ("(b) K", "K", "jet", (0, vmax)), ("(c) G", "G", "jet", (0, vmax)),
            ("(d) G/K", "ratio", "jet", (0, 1.2)), ("(e) V", "V", "gray", (0, 1))]
    ims = {}
    for j, f in enumerate(frames):
        for i, (label, key, cmap, lim) in enumerate(rows):
            ax = axes[i, j]
            img = np.asarray(maps[f][key], dtype=np.float32)
            ims[i] = ax.imshow(img, cmap=cmap, interpolation="nearest", vmin=lim[0], vmax=lim[1])
            ax.set_xticks([])
            ax.set_yticks([])
            if j == 0:
                ax.set_ylabel(label)
            if i == 0:
                ax.set_title(f"t = {f / fps:.3f} s" if fps else f"frame {f}", fontsize=9)
    for i in range(5):  # one colour bar per row keeps the columns aligned
        fig.colorbar(ims[i], ax=axes[i, :].tolist(), shrink=0.9, pad=0.01)
    if title:
        fig.suptitle(title)
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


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
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def trajectory(table, first_frame, path, truth=None, title=None):
    """The xy trajectory of the centroid over the first input frame."""
    plt = _plt()
    H, W = first_frame.shape[:2]
    fig, ax = plt.subplots(figsize=(6, 6 * H / W + 0.3))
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
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


class OverlayVideo:
    """Video of the input with the detections drawn on it (box in green, centroid cross in red).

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

    def _to8(self, frames):
        f = np.asarray(frames)
        if f.dtype == np.uint8:
            return f
        if f.dtype == np.uint16:
            return (f >> 8).astype(np.uint8) if f.max() > 255 else f.astype(np.uint8)
        return np.clip(np.rint(f), 0, 255).astype(np.uint8)

    def write(self, table, frames):
        cv2 = self.cv2
        s = self.scale
        f8 = self._to8(frames)
        for i in range(f8.shape[0]):
            img = f8[i]
            if s > 1:
                img = np.repeat(np.repeat(img, s, axis=0), s, axis=1)
            bgr = cv2.cvtColor(np.ascontiguousarray(img), cv2.COLOR_GRAY2BGR) if img.ndim == 2 else img[..., ::-1].copy()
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
