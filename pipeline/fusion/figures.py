"""Figures and the overlay video of a tracking run (``vibrotrack track --figures --video``).

* :func:`plot_error_per_frame` — RSPEV (top-left corner error) per frame, one line per tracker
  (the paper's Fig. 3 and 5a);
* :func:`plot_fmv_per_frame` — F-measure per frame (Fig. 5b);
* :func:`plot_weights` — the fusion weights of every modality over time (with the adaptive rule, each
  modality's confidence terms below them: why the weights moved);
* :func:`plot_success` / :func:`plot_precision` — OTB success (IoU) and precision (centre error)
  curves, with the AUC and the precision at 20 px in the legend;
* :class:`OverlayWriter` — the video with the boxes drawn (and an acoustic map blended in).

All plotting uses matplotlib's Agg backend and writes PNG files.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from vibrotrack.pipeline.fusion.metrics import PRECISION_THRESHOLDS, SUCCESS_THRESHOLDS

__all__ = [
    "plot_error_per_frame",
    "plot_fmv_per_frame",
    "plot_weights",
    "plot_success",
    "plot_precision",
    "OverlayWriter",
    "BOX_COLOURS",
    "MODE_COLOURS",
]

#: Colours (RGB) of the boxes in the overlay: the paper draws the visible estimate blue, the
#: acoustic one yellow and the fused one red; ground truth green.
BOX_COLOURS = {
    "fused": (230, 30, 30),
    "visible": (40, 90, 255),
    "acoustic": (255, 220, 0),
    "groundtruth": (0, 200, 0),
}
_OTHER = [(255, 0, 255), (0, 220, 220), (255, 140, 0), (160, 160, 160)]


def _plt():
    import matplotlib

    matplotlib.use("Agg", force=False)
    import matplotlib.pyplot as plt

    return plt


def _save(fig, path):
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    _plt().close(fig)
    return path


def plot_error_per_frame(errors, path, title="Top-left corner error per frame (RSPEV)", ylabel="RSPEV (px)"):
    """Per-frame error curves; ``errors`` maps a tracker name to an ``(N,)`` array (NaN = no truth)."""
    plt = _plt()
    fig, ax = plt.subplots(figsize=(8, 3.6))
    for name, e in errors.items():
        e = np.asarray(e, dtype=np.float64)
        ax.plot(np.arange(e.size), e, label=f"{name} (mean {np.nanmean(e):.1f})" if np.isfinite(e).any() else name,
                lw=1.2)
    ax.set_xlabel("frame")
    ax.set_ylabel(ylabel)
    ax.set_title(title)
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
    return _save(fig, path)


def plot_fmv_per_frame(fmv, path):
    """Per-frame F-measure curves (``fmv`` maps a tracker name to ``(N,)``)."""
    plt = _plt()
    fig, ax = plt.subplots(figsize=(8, 3.6))
    for name, f in fmv.items():
        f = np.asarray(f, dtype=np.float64)
        ax.plot(np.arange(f.size), f, label=f"{name} (mean {np.nanmean(f):.2f})" if np.isfinite(f).any() else name,
                lw=1.2)
    ax.set_ylim(-0.02, 1.02)
    ax.set_xlabel("frame")
    ax.set_ylabel("FMV")
    ax.set_title("F-measure of box overlap per frame")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
    return _save(fig, path)


#: Colours of the frames where the adaptive rule did not average its modalities (weights figure).
MODE_COLOURS = {"winner": "tab:orange", "coast": "tab:gray", "reacquired": "tab:green", "reseeded": "tab:purple"}


def plot_weights(weights, names, path, terms=None, modes=None, rival=None):
    """Fusion weights over time, and with the adaptive rule why they moved.

    Parameters
    ----------
    weights : array_like ``(T, M)``
        Weights of ``M`` modalities named ``names`` per frame.
    names : list of str
    path : str or path
    terms : mapping name -> ``(T, K)``, optional
        Adaptive rule: each modality's confidence terms per frame
        (:func:`~vibrotrack.pipeline.fusion.adaptive.weight_terms`, columns in the order of
        :data:`~vibrotrack.pipeline.fusion.adaptive.TERMS`); one panel per modality shows them and
        their product, the confidence.
    modes : sequence of str ``(T,)``, optional
        Adaptive rule: how each frame's estimate came about; frames decided by one modality
        (``winner``), coasting on the motion model (``coast``), re-acquired or re-seeded from one
        modality's own track (``reseeded``) are shaded.
    rival : sequence of float ``(T,)``, optional
        Adaptive rule: the share of the evidence a map's own track, away from the fused track, has
        gathered towards taking it over (``rival_evidence`` of each step's explanation); drawn in a
        last panel where it is ever above 0.
    """
    from vibrotrack.pipeline.fusion.adaptive import TERMS

    plt = _plt()
    w = np.asarray(weights, dtype=np.float64)
    T = w.shape[0]
    rival = None if rival is None or not np.any(np.asarray(rival) > 0) else np.asarray(rival, np.float64)
    panels = 1 + (len(terms) if terms else 0) + (rival is not None)
    fig, axes = plt.subplots(panels, 1, figsize=(8, 3.2 + 1.9 * (panels - 1)), sharex=True, squeeze=False)
    ax = axes[0, 0]
    ax.stackplot(np.arange(T), w.T, labels=list(names), alpha=0.85)
    if modes is not None:
        shown = set()
        for t, mode in enumerate(modes):
            if mode in MODE_COLOURS:
                ax.axvspan(t - 0.5, t + 0.5, color=MODE_COLOURS[mode], alpha=0.35, lw=0,
                           label=None if mode in shown else mode)
                shown.add(mode)
    ax.set_ylim(0, 1)
    ax.set_xlim(0, max(T - 1, 1))
    ax.set_ylabel("weight")
    ax.set_title("Fusion weights (stacked; " + ("w ∝ confidence / measurement scatter)" if terms else "w ∝ σ·S)"))
    ax.legend(loc="upper right", fontsize=8, ncol=2)
    for i, (nm, tv) in enumerate((terms or {}).items(), start=1):
        a = axes[i, 0]
        tv = np.asarray(tv, dtype=np.float64)
        for k, term in enumerate(TERMS):
            a.plot(np.arange(T), tv[:, k], lw=1.0, label=term)
        a.plot(np.arange(T), np.prod(tv, axis=1), "k", lw=1.8, label="confidence (product)")
        a.set_ylim(-0.03, 1.03)
        a.set_ylabel(f"{nm}\nterms")
        a.grid(alpha=0.3)
        a.legend(loc="lower left", fontsize=7, ncol=3)
    if rival is not None:
        a = axes[-1, 0]
        a.plot(np.arange(T), rival, "tab:purple", lw=1.5)
        a.axhline(1.0, color="tab:purple", ls=":", lw=1)
        a.set_ylim(0, 1.05)
        a.set_ylabel("rival track:\nevidence gathered")
        a.grid(alpha=0.3)
    axes[-1, 0].set_xlabel("frame")
    return _save(fig, path)


def plot_success(metrics, path):
    """OTB success plots: ``metrics`` maps a tracker name to a :class:`~.metrics.BoxMetrics`."""
    plt = _plt()
    fig, ax = plt.subplots(figsize=(4.8, 4))
    for name, m in metrics.items():
        ax.plot(SUCCESS_THRESHOLDS, m.success, label=f"{name} [{m.auc:.3f}]")
    ax.set_xlim(0, 1)
    ax.set_ylim(0, 1.02)
    ax.set_xlabel("overlap (IoU) threshold")
    ax.set_ylabel("success rate")
    ax.set_title("Success plot (AUC)")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8, loc="lower left")
    return _save(fig, path)


def plot_precision(metrics, path):
    """OTB precision plots (fraction of frames within each centre-error threshold)."""
    plt = _plt()
    fig, ax = plt.subplots(figsize=(4.8, 4))
    for name, m in metrics.items():
        ax.plot(PRECISION_THRESHOLDS, m.precision, label=f"{name} [{m.precision_20:.3f}]")
    ax.axvline(20, color="k", lw=0.6, ls=":")
    ax.set_xlim(0, PRECISION_THRESHOLDS[-1])
    ax.set_ylim(0, 1.02)
    ax.set_xlabel("centre error threshold (px)")
    ax.set_ylabel("precision")
    ax.set_title("Precision plot (at 20 px)")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8, loc="lower right")
    return _save(fig, path)


class OverlayWriter:
    """Write the tracked video with boxes drawn; an acoustic map may be blended in as a heat map.

    Parameters
    ----------
    path : str or Path
        ``.mp4`` (codec ``mp4v``) or ``.avi`` (``MJPG``).
    fps : float
    frame_shape : (H, W)
    """

    def __init__(self, path, fps, frame_shape):
        import cv2

        self.path = Path(path)
        self.path.parent.mkdir(parents=True, exist_ok=True)
        H, W = int(frame_shape[0]), int(frame_shape[1])
        fourcc = "MJPG" if self.path.suffix.lower() == ".avi" else "mp4v"
        self._writer = cv2.VideoWriter(str(self.path), cv2.VideoWriter_fourcc(*fourcc), float(fps or 25.0), (W, H))
        if not self._writer.isOpened():
            raise OSError(f"cannot write video {self.path} (codec {fourcc})")
        self.frame_shape = (H, W)
        self.frames_written = 0

    def write(self, rgb, boxes, heat=None, alpha=0.35, label=None):
        """Draw ``boxes`` (mapping name -> x, y, w, h) on an RGB (or gray) frame and write it."""
        import cv2

        img = np.asarray(rgb)
        if img.dtype != np.uint8:
            f = img.astype(np.float32)
            lo, hi = float(f.min()), float(f.max())
            img = np.zeros(img.shape, np.uint8) if hi <= lo else ((f - lo) * (255 / (hi - lo))).astype(np.uint8)
        if img.ndim == 2:
            img = np.repeat(img[:, :, None], 3, axis=2)
        bgr = np.ascontiguousarray(img[..., ::-1])
        if heat is not None:
            h = np.asarray(heat, dtype=np.float32)
            lo, hi = float(h.min()), float(h.max())
            h8 = np.zeros(h.shape, np.uint8) if hi <= lo else ((h - lo) * (255 / (hi - lo))).astype(np.uint8)
            bgr = cv2.addWeighted(bgr, 1 - alpha, cv2.applyColorMap(h8, cv2.COLORMAP_JET), alpha, 0)
        k = 0
        for name, b in boxes.items():
            if b is None or not np.isfinite(np.asarray(b, dtype=np.float64)).all():
                continue
            col = BOX_COLOURS.get(name)
            if col is None:
                col = _OTHER[k % len(_OTHER)]
                k += 1
            x, y, w, h = (int(round(float(v))) for v in b)
            cv2.rectangle(bgr, (x, y), (x + w - 1, y + h - 1), col[::-1], 2 if name == "fused" else 1)
        if label:
            cv2.putText(bgr, label, (4, 14), cv2.FONT_HERSHEY_SIMPLEX, 0.45, (255, 255, 255), 1, cv2.LINE_AA)
        self._writer.write(bgr)
        self.frames_written += 1

    def close(self):
        self._writer.release()

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()
