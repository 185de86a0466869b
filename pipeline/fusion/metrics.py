"""Tracking accuracy: the fusion paper's measures (RSPEV, PV, RV, FMV) and the OTB measures.

Boxes are ``(x, y, w, h)`` with ``(x, y)`` the top-left corner, in pixels, continuous
coordinates: a box covers ``[x, x + w) x [y, y + h)`` and has area ``w * h`` (for integer boxes
this equals the OTB toolkit's pixel-inclusive convention).

Per frame (docs/method.md §2), with ground truth ``G`` and estimate ``P``:

- RSPEV: Euclidean distance between the top-left corners of ``G`` and ``P``;
- PV = area(G ∩ P) / area(P), RV = area(G ∩ P) / area(G), FMV = 2 PV RV / (PV + RV) (0 if both 0);
- IoU = area(G ∩ P) / area(G ∪ P) and the centre error (distance between box centres).

Summaries: the means over frames; the OTB success curve (fraction of frames with IoU above each
of 21 thresholds 0, 0.05, ..., 1) and its area under the curve (the mean of the curve, as the OTB
toolkit reports it); the precision curve (fraction of frames with centre error <= 0..50 px) and
the precision at 20 px.

Frames whose ground truth is missing (non-finite values, or a width or height <= 0, as OTB writes
for an absent target) are excluded from every mean and curve; their per-frame values are NaN and
``valid`` is False there.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from vibrotrack.pipeline.io.boxes import as_boxes

__all__ = [
    "SUCCESS_THRESHOLDS",
    "PRECISION_THRESHOLDS",
    "BoxMetrics",
    "box_metrics",
    "box_overlap",
]

#: IoU thresholds of the OTB success curve (21 values).
SUCCESS_THRESHOLDS = np.linspace(0.0, 1.0, 21)
#: Centre-error thresholds (pixels) of the OTB precision curve.
PRECISION_THRESHOLDS = np.arange(0, 51, dtype=np.float64)


def box_overlap(pred, gt):
    """Intersection, prediction area and ground-truth area per row, for ``(N, 4)`` boxes."""
    px, py, pw, ph = pred.T
    gx, gy, gw, gh = gt.T
    iw = np.clip(np.minimum(px + pw, gx + gw) - np.maximum(px, gx), 0.0, None)
    ih = np.clip(np.minimum(py + ph, gy + gh) - np.maximum(py, gy), 0.0, None)
    return iw * ih, np.clip(pw, 0, None) * np.clip(ph, 0, None), np.clip(gw, 0, None) * np.clip(gh, 0, None)


@dataclass
class BoxMetrics:
    """Per-frame and summary tracking measures (see the module docstring).

    Per-frame arrays have shape ``(N,)`` and are NaN where ``valid`` is False.
    """

    rspev: np.ndarray
    pv: np.ndarray
    rv: np.ndarray
    fmv: np.ndarray
    iou: np.ndarray
    center_error: np.ndarray
    valid: np.ndarray
    success: np.ndarray = field(repr=False)
    precision: np.ndarray = field(repr=False)

    @property
    def n_frames(self):
        return int(self.valid.size)

    @property
    def n_valid(self):
        return int(self.valid.sum())

    def _mean(self, a):
        return float(np.mean(a[self.valid])) if self.n_valid else float("nan")

    @property
    def mean_rspev(self):
        return self._mean(self.rspev)

    @property
    def mean_pv(self):
        return self._mean(self.pv)

    @property
    def mean_rv(self):
        return self._mean(self.rv)

    @property
    def mean_fmv(self):
        return self._mean(self.fmv)

    @property
    def mean_iou(self):
        return self._mean(self.iou)

    @property
    def auc(self):
        """Area under the OTB success curve (mean success rate over the 21 thresholds)."""
        return float(np.mean(self.success)) if self.n_valid else float("nan")

    @property
    def precision_20(self):
        """Fraction of frames with centre error <= 20 px."""
        return float(self.precision[20]) if self.n_valid else float("nan")

    def summary(self):
        """The means and curve summaries as a JSON-ready dict (NaN written as None)."""

        def clean(v):
            return None if not np.isfinite(v) else float(v)

        return {
            "frames": self.n_frames,
            "frames_with_groundtruth": self.n_valid,
            "rspev": clean(self.mean_rspev),
            "pv": clean(self.mean_pv),
            "rv": clean(self.mean_rv),
            "fmv": clean(self.mean_fmv),
            "iou": clean(self.mean_iou),
            "success_auc": clean(self.auc),
            "precision_20px": clean(self.precision_20),
            "success_thresholds": SUCCESS_THRESHOLDS.tolist(),
            "success_curve": [clean(v) for v in self.success],
            "precision_thresholds_px": PRECISION_THRESHOLDS.tolist(),
            "precision_curve": [clean(v) for v in self.precision],
        }


def box_metrics(pred, gt):
    """All per-frame measures and summaries of estimated boxes against ground truth.

    Parameters
    ----------
    pred, gt : array_like
        ``(N, 4)`` boxes ``x, y, w, h``, one per frame. Ground-truth rows that are non-finite or
        have ``w <= 0`` or ``h <= 0`` mark frames without a target (excluded).

    Returns
    -------
    BoxMetrics

    Raises
    ------
    ValueError
        Shapes differ, or an estimate is not finite or has a negative size.
    """
    pred = as_boxes(pred, "pred")
    gt = as_boxes(gt, "gt")
    if pred.shape != gt.shape:
        raise ValueError(f"pred and gt must hold one box per frame each; got {pred.shape[0]} and {gt.shape[0]} boxes")
    if not np.isfinite(pred).all():
        bad = int(np.argwhere(~np.isfinite(pred).all(axis=1))[0, 0])
        raise ValueError(f"pred must be finite; row {bad} is {pred[bad].tolist()}")
    if (pred[:, 2:] < 0).any():
        bad = int(np.argwhere((pred[:, 2:] < 0).any(axis=1))[0, 0])
        raise ValueError(f"pred widths and heights must be >= 0; row {bad} is {pred[bad].tolist()}")
    valid = np.isfinite(gt).all(axis=1) & (gt[:, 2] > 0) & (gt[:, 3] > 0)
    g = np.where(valid[:, None], gt, 0.0)
    inter, area_p, area_g = box_overlap(pred, g)
    with np.errstate(divide="ignore", invalid="ignore"):
        pv = np.where(area_p > 0, inter / np.where(area_p > 0, area_p, 1.0), 0.0)
        rv = inter / np.where(area_g > 0, area_g, 1.0)
        fmv = np.where(pv + rv > 0, 2 * pv * rv / np.where(pv + rv > 0, pv + rv, 1.0), 0.0)
        union = area_p + area_g - inter
        iou = np.where(union > 0, inter / np.where(union > 0, union, 1.0), 0.0)
    rspev = np.hypot(g[:, 0] - pred[:, 0], g[:, 1] - pred[:, 1])
    cerr = np.hypot(g[:, 0] + g[:, 2] / 2 - pred[:, 0] - pred[:, 2] / 2,
                    g[:, 1] + g[:, 3] / 2 - pred[:, 1] - pred[:, 3] / 2)
    nan = np.full(pred.shape[0], np.nan)
    per = {k: np.where(valid, v, nan) for k, v in
           dict(rspev=rspev, pv=pv, rv=rv, fmv=fmv, iou=iou, center_error=cerr).items()}
    if valid.any():
        iv = iou[valid]
        ce = cerr[valid]
        # OTB: success(th) = fraction with IoU > th; precision(th) = fraction with error <= th
        success = (iv[None, :] > SUCCESS_THRESHOLDS[:, None]).mean(axis=1)
        precision = (ce[None, :] <= PRECISION_THRESHOLDS[:, None]).mean(axis=1)
    else:
        success = np.full(SUCCESS_THRESHOLDS.size, np.nan)
        precision = np.full(PRECISION_THRESHOLDS.size, np.nan)
    return BoxMetrics(valid=valid, success=success, precision=precision, **per)
