"""Visible-only baseline trackers behind the fusion tracker's interface.

Every tracker here is built by :func:`make_tracker` from the first frame of each modality (a
mapping name -> frame) and the initial box, and has

* ``start(frames) -> step`` for frame 0 (the initial box) and
* ``step(frames) -> step`` for each following frame,

where ``frames`` maps modality names to frames and ``step.box`` is ``(x, y, w, h)`` (float64).
The fusion tracker (:class:`~vibrotrack.pipeline.fusion.trackers.FusionTracker`) has the same two
methods, so the command line and the benchmark run every tracker alike.

Trackers (``name``):

``fusion``
    :class:`~vibrotrack.pipeline.fusion.trackers.FusionTracker` over every modality given.
``vtm``
    visible-only template matching: the paper's template tracker (per-channel NCC, gate, fixed
    template) on the ``visible`` frames alone.
``vpf``
    visible particle filter with a colour-histogram likelihood (Pérez et al. 2002, the paper's VPF):
    :class:`VisibleParticleFilter`.
``mil``, ``camshift``
    OpenCV's ``TrackerMIL`` and ``CamShift`` (hue back-projection).
``kcf``, ``csrt``, ``medianflow``, ``tld``, ``boosting``
    OpenCV contrib trackers, only where the installed OpenCV has them (``opencv-python-headless``
    5.1 here has none: :func:`available_trackers` says what this installation offers).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Mapping

import numpy as np

from vibrotrack.pipeline.errors import InputError
from vibrotrack.pipeline.fusion.trackers import FusionTracker, TemplateTracker, check_box

__all__ = [
    "BaselineStep",
    "VisibleParticleFilter",
    "make_tracker",
    "available_trackers",
    "TRACKERS",
]

_CONTRIB = {
    "kcf": "TrackerKCF",
    "csrt": "TrackerCSRT",
    "medianflow": "TrackerMedianFlow",
    "tld": "TrackerTLD",
    "boosting": "TrackerBoosting",
}
#: Every tracker name :func:`make_tracker` knows (contrib ones need a cv2 that has them).
TRACKERS = ("fusion", "vtm", "vpf", "mil", "camshift", *_CONTRIB)


@dataclass
class BaselineStep:
    """One frame of a baseline: box ``(x, y, w, h)`` float64 and the tracker's own confidence."""

    frame: int
    box: np.ndarray
    score: float
    ok: bool = True


def _contrib_factory(name):
    import cv2

    cls = _CONTRIB[name]
    for mod in (cv2, getattr(cv2, "legacy", None)):
        if mod is None:
            continue
        f = getattr(mod, f"{cls}_create", None)
        if f is None and hasattr(mod, cls):
            f = getattr(getattr(mod, cls), "create", None)
        if f is not None:
            return f
    return None


def available_trackers():
    """Tracker names usable with the installed OpenCV."""
    return [n for n in TRACKERS if n not in _CONTRIB or _contrib_factory(n) is not None]


def _rgb(frame, name="visible"):
    a = np.asarray(frame)
    if a.ndim == 2:
        a = np.repeat(a[:, :, None], 3, axis=2)
    if a.ndim != 3 or a.shape[2] != 3:
        raise ValueError(f"{name} frame must be (H, W, 3) RGB or (H, W) gray; got shape {a.shape}")
    if a.dtype != np.uint8:
        f = a.astype(np.float32)
        lo, hi = float(f.min()), float(f.max())
        a = np.zeros(a.shape, np.uint8) if hi <= lo else np.round((f - lo) * (255.0 / (hi - lo))).astype(np.uint8)
    return np.ascontiguousarray(a)


def _visible(frames):
    if "visible" not in frames:
        raise ValueError(f"this tracker needs a 'visible' modality; got {list(frames)}")
    return frames["visible"]


class _Adapter:
    """Mapping-of-modalities interface around a one-frame tracker."""

    def __init__(self, impl):
        self.impl = impl
        self.frame_index = 0

    def start(self, frames):
        self.frame_index = 0
        return self.impl.start(_visible(frames))

    def step(self, frames):
        self.frame_index += 1
        s = self.impl.step(_visible(frames))
        s.frame = self.frame_index
        return s


class _TemplateBaseline:
    def __init__(self, frame, box, **options):
        self.tracker = TemplateTracker(frame, box, name="visible", **options)

    def start(self, frame):
        m = self.tracker.start(frame)
        return BaselineStep(0, m.box, m.score)

    def step(self, frame):
        m = self.tracker.step(frame)
        return BaselineStep(-1, m.box, m.score)


class VisibleParticleFilter:
    """Colour-histogram particle filter (the paper's VPF baseline; Pérez et al., ECCV 2002).

    State: the box centre, with a Gaussian random walk of ``motion_std`` pixels per frame; the
    box keeps the initial size. Likelihood ``exp(-lam * d^2)`` of the Bhattacharyya distance ``d``
    between the HSV histogram (8 hue x 8 saturation x 4 value bins) of the particle's box and that
    of the initial box. Estimate: the weighted mean of the particles; then systematic resampling.
    The histograms of all particles are built at once (one ``np.bincount`` over the gathered
    patches; patches larger than ~1024 pixels are subsampled on a regular grid). Deterministic for
    a given ``seed``.

    Parameters
    ----------
    frame : ndarray ``(H, W, 3)`` uint8 RGB (gray is replicated)
    box : x, y, w, h
    n_particles : int
    motion_std : float, optional
        Default: 15% of the box diagonal.
    lam : float
        Likelihood sharpness.
    seed : int
    """

    H_BINS, S_BINS, V_BINS = 8, 8, 4

    def __init__(self, frame, box, *, n_particles=200, motion_std=None, lam=20.0, seed=0):
        rgb = _rgb(frame)
        self.frame_shape = rgb.shape[:2]
        self.x, self.y, self.w, self.h = check_box(box, self.frame_shape)
        if int(n_particles) < 1:
            raise ValueError(f"n_particles must be >= 1; got {n_particles}")
        self.n = int(n_particles)
        self.motion_std = float(np.hypot(self.w, self.h) * 0.15 if motion_std is None else motion_std)
        self.lam = float(lam)
        self.rng = np.random.default_rng(seed)
        self.stride = max(1, int(np.sqrt(self.w * self.h / 1024.0)))
        self.n_bins = self.H_BINS * self.S_BINS * self.V_BINS
        bins = self.bin_image(rgb)
        self.reference = self.histograms(bins, np.array([self.x]), np.array([self.y]))[0]
        c = np.array([self.x + self.w / 2.0, self.y + self.h / 2.0])
        self.particles = np.repeat(c[None, :], self.n, axis=0)

    def bin_image(self, rgb):
        """Histogram bin of every pixel, ``(H, W)`` int64."""
        import cv2

        hsv = cv2.cvtColor(rgb, cv2.COLOR_RGB2HSV)  # H in 0..179, S and V in 0..255
        hb = (hsv[..., 0].astype(np.int64) * self.H_BINS) // 180
        sb = (hsv[..., 1].astype(np.int64) * self.S_BINS) // 256
        vb = (hsv[..., 2].astype(np.int64) * self.V_BINS) // 256
        return (hb * self.S_BINS + sb) * self.V_BINS + vb

    def histograms(self, bins, x0, y0):
        """Normalised histograms ``(N, n_bins)`` of the boxes with top-left corners ``x0, y0`` (ints)."""
        rows = y0[:, None] + np.arange(0, self.h, self.stride)[None, :]
        cols = x0[:, None] + np.arange(0, self.w, self.stride)[None, :]
        patch = bins[rows[:, :, None], cols[:, None, :]]
        n = x0.shape[0]
        flat = (patch + (np.arange(n) * self.n_bins)[:, None, None]).ravel()
        counts = np.bincount(flat, minlength=n * self.n_bins).reshape(n, self.n_bins).astype(np.float64)
        return counts / counts.sum(axis=1, keepdims=True)

    def _corners(self, centres):
        H, W = self.frame_shape
        x0 = np.clip(np.round(centres[:, 0] - self.w / 2.0), 0, W - self.w).astype(np.int64)
        y0 = np.clip(np.round(centres[:, 1] - self.h / 2.0), 0, H - self.h).astype(np.int64)
        return x0, y0

    def start(self, frame):
        return BaselineStep(0, np.array([self.x, self.y, self.w, self.h], np.float64), 1.0)

    def step(self, frame):
        bins = self.bin_image(_rgb(frame))
        H, W = self.frame_shape
        p = self.particles + self.rng.normal(0.0, self.motion_std, self.particles.shape)
        p[:, 0] = np.clip(p[:, 0], self.w / 2.0, W - self.w / 2.0)
        p[:, 1] = np.clip(p[:, 1], self.h / 2.0, H - self.h / 2.0)
        x0, y0 = self._corners(p)
        hist = self.histograms(bins, x0, y0)
        bc = np.sqrt(hist * self.reference[None, :]).sum(axis=1)
        d2 = np.clip(1.0 - bc, 0.0, None)
        logw = -self.lam * d2
        wts = np.exp(logw - logw.max())
        wts /= wts.sum()
        c = (wts[:, None] * p).sum(axis=0)
        # systematic resampling
        u = (self.rng.random() + np.arange(self.n)) / self.n
        idx = np.minimum(np.searchsorted(np.cumsum(wts), u), self.n - 1)
        self.particles = p[idx]
        x = float(np.clip(c[0] - self.w / 2.0, 0, W - self.w))
        y = float(np.clip(c[1] - self.h / 2.0, 0, H - self.h))
        return BaselineStep(-1, np.array([x, y, self.w, self.h], np.float64), float(bc.max()))


class _OpenCVTracker:
    """``cv2.Tracker*`` (MIL and contrib): frames converted to BGR; a lost target keeps the last box."""

    def __init__(self, factory, frame, box):
        import cv2

        rgb = _rgb(frame)
        self.x, self.y, self.w, self.h = check_box(box, rgb.shape[:2])
        self.box = np.array([self.x, self.y, self.w, self.h], np.float64)
        self.tracker = factory()
        self.tracker.init(cv2.cvtColor(rgb, cv2.COLOR_RGB2BGR), (self.x, self.y, self.w, self.h))

    def start(self, frame):
        return BaselineStep(0, self.box.copy(), 1.0)

    def step(self, frame):
        import cv2

        ok, rect = self.tracker.update(cv2.cvtColor(_rgb(frame), cv2.COLOR_RGB2BGR))
        if ok and rect[2] > 0 and rect[3] > 0:
            self.box = np.array(rect, np.float64)
        return BaselineStep(-1, self.box.copy(), 1.0 if ok else 0.0, bool(ok))


class _CamShift:
    """OpenCV CamShift on the back-projection of the initial box's hue histogram (16 bins; pixels
    with saturation < 60 or value < 32 left out of the histogram and the back-projection, as in
    OpenCV's sample)."""

    def __init__(self, frame, box):
        import cv2

        rgb = _rgb(frame)
        self.frame_shape = rgb.shape[:2]
        self.x, self.y, self.w, self.h = check_box(box, self.frame_shape)
        hsv = cv2.cvtColor(rgb, cv2.COLOR_RGB2HSV)
        roi = hsv[self.y:self.y + self.h, self.x:self.x + self.w]
        mask = cv2.inRange(roi, np.array((0, 60, 32)), np.array((180, 255, 255)))
        hist = cv2.calcHist([roi], [0], mask, [16], [0, 180])
        cv2.normalize(hist, hist, 0, 255, cv2.NORM_MINMAX)
        self.hist = hist
        self.window = (self.x, self.y, self.w, self.h)
        self.criteria = (cv2.TERM_CRITERIA_EPS | cv2.TERM_CRITERIA_COUNT, 10, 1)

    def start(self, frame):
        return BaselineStep(0, np.array(self.window, np.float64), 1.0)

    def step(self, frame):
        import cv2

        hsv = cv2.cvtColor(_rgb(frame), cv2.COLOR_RGB2HSV)
        back = cv2.calcBackProject([hsv], [0], self.hist, [0, 180], 1)
        back &= cv2.inRange(hsv, np.array((0, 60, 32)), np.array((180, 255, 255)))
        ok = True
        try:
            _, win = cv2.CamShift(back, self.window, self.criteria)
        except cv2.error:
            ok, win = False, self.window
        if win[2] < 1 or win[3] < 1:
            ok, win = False, self.window
        self.window = tuple(int(v) for v in win)
        x, y, w, h = self.window
        score = float(back[y:y + h, x:x + w].mean() / 255.0) if w and h else 0.0
        return BaselineStep(-1, np.array(self.window, np.float64), score, ok)


def make_tracker(name, frames: Mapping, box, **options):
    """Build tracker ``name`` from the first frames (mapping modality -> frame) and the initial box.

    Parameters
    ----------
    name : str
        One of :data:`TRACKERS` (see :func:`available_trackers`).
    frames : mapping
        First frame of each modality; the visible baselines use ``frames["visible"]``.
    box : x, y, w, h
    **options
        ``fusion``: :class:`FusionTracker` options; ``vtm``: :class:`TemplateTracker` options;
        ``vpf``: :class:`VisibleParticleFilter` options. Others take none.

    Returns
    -------
    object with ``start(frames)`` and ``step(frames)``.
    """
    name = str(name).lower()
    if name not in TRACKERS:
        raise InputError(f"unknown tracker {name!r}; choose from {', '.join(available_trackers())}")
    if name == "fusion":
        return FusionTracker(frames, box, **options)
    vis = _visible(frames)
    if name == "vtm":
        return _Adapter(_TemplateBaseline(vis, box, **options))
    if name == "vpf":
        return _Adapter(VisibleParticleFilter(vis, box, **options))
    if options:
        raise TypeError(f"tracker {name!r} takes no options; got {sorted(options)}")
    if name == "camshift":
        return _Adapter(_CamShift(vis, box))
    if name == "mil":
        import cv2

        return _Adapter(_OpenCVTracker(cv2.TrackerMIL.create, vis, box))
    factory = _contrib_factory(name)
    if factory is None:
        raise InputError(f"tracker {name!r} needs OpenCV's contrib modules, which this OpenCV does not have; "
                         f"available: {', '.join(available_trackers())}")
    return _Adapter(_OpenCVTracker(factory, vis, box))
