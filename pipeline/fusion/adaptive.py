"""The adaptive fusion rule: confidence-aware weights, a motion prior, loss recovery, parting, template care and scale.

The paper's rule (docs/method.md §2.4) weights each modality by ``sigma_i * S_i``. Those numbers are
not comparable across modalities (a textured template gives sharp NCC peaks, an acoustic lobe a
smooth surface), say nothing about whether an acoustic map holds a source at all, and cannot tell the
target from a look-alike or a second source. This rule asks, per modality and frame, five questions,
each answered by a term in ``[0, 1]`` (:class:`AdaptiveParameters` documents the constants):

``level`` (level maps only: acoustic power, vibration amplitude)
    Does the map hold a source at the candidate? The contrast ``10 log10(box mean / map median)``
    (dB) is mapped linearly from :attr:`~AdaptiveParameters.empty_contrast_db` (what a map without a
    source shows: 0) to the contrast this modality had while it agreed with the track (1). Silence
    gives 0. Appearance modalities (the visible video) have no level: the term is 1.
``sharpness``
    How far the candidate stands above its surface, ``z = (s - mean) / std``, relative to the ``z``
    this modality had while it agreed with the track (its own history: a smooth acoustic surface is
    not penalised for being smooth).
``ambiguity``
    Is there a second, distinct place (farther than half the box diagonal) about as good, given the
    motion prior? With ``r`` the ratio of the best competitor's ``z * motion`` to the candidate's,
    ``(1 - r) / (1 - rival_ratio)`` clipped to [0, 1]. Two sources or a look-alike near the
    prediction lower it.
``motion``
    Agreement with the motion model's prediction: ``exp(-d^2 / 2)`` with ``d^2`` the squared
    Mahalanobis distance of the innovation; a candidate outside the gate (``d^2 >`` the chi-square
    radius of :attr:`~AdaptiveParameters.gate_probability`) is no measurement at all.
``reliability``
    How often, lately, this modality's measurement agreed with the fused estimate (an exponential
    average over :attr:`~AdaptiveParameters.reliability_memory_s`).

Each modality offers :attr:`~AdaptiveParameters.candidates` local maxima of its surface (appearance:
the NCC surface of its template; level maps: the mean level in the box at every position, since any
lobe matches a lobe template, and the map's offset from the box, learnt at the first frame and
while it agrees, is subtracted: a source below a face's centre, or a miscalibrated array);
the one with the highest ``z * motion`` inside the gate is its measurement, with confidence
``c_i`` = the product of the five terms. Only the search window around the prediction
(:attr:`~AdaptiveParameters.search_boxes` boxes each side, which holds the gate) is correlated, and
``z``'s mean and standard deviation are those of the window: a peak is judged against its
neighbourhood, at a fraction of the whole frame's cost (at 640 x 480 with a 64 x 48 box, a 320 x 240
crop). Where the gate outgrows the window, and to re-acquire a lost track, the whole frame is.
The weights are those of an inverse-variance mean scaled by confidence, ``w_i = (c_i / v_i) / sum_j (c_j / v_j)``, where ``v_i`` is the modality's measurement
scatter (pixels^2 per axis) learnt from its innovations while it agreed with the track: the squared
distance to the motion prediction, less the prediction's own variance, halved (two axes). The
prediction does not contain the measurement, so a modality cannot vouch for itself; a coarse
acoustic map counts less than a sharp video peak at the same confidence, and the other way round
where the video is the one that wanders. The first samples are averaged equally with a prior that
counts as one, later ones over :attr:`~AdaptiveParameters.reference_memory_s`. A level map's prior is a
quarter of its lobe's half width, which the array's beam sets. An appearance modality's is at least
:attr:`~AdaptiveParameters.appearance_prior_std` of the box diagonal: its template was cut from the
first frame, where the NCC peak is as sharp as the template's texture whatever the target does next
(a template that is mostly background locates the background to a pixel while the target flies off),
so the first frame cannot say how well the template will follow the target. Equal weights,
and no measurement, where every ``c_i`` is 0. Two measurements of one target differ by a Gaussian of
variance ``v_a + v_b`` per axis; where a pair lies outside the gate of that (the same chi-square
radius as the innovation gate) they are not averaged: the most confident one decides and the others
count as disagreeing.
The fused measurement updates a constant-velocity Kalman filter (:mod:`.motion`) with the variance
of an information-weighted mean, ``1 / sum_i (c_i / v_i)``; the filter's posterior is the estimate
(a confident measurement moves it almost all the way, a doubtful one little). With no measurement the
filter coasts on its prediction (the velocity decays), its uncertainty grows, and with it the gate:
a track lost for long is re-acquired from the whole surface once a candidate is confident again
(:attr:`~AdaptiveParameters.reacquire_confidence`), as is one without a confident measurement for
:attr:`~AdaptiveParameters.reacquire_after_s`. Every modality searches around the fused
prediction, never around its own previous peak, so a modality that strayed is re-seeded from the
fused estimate at the next frame.

Parting: every modality also keeps a track of its own (the same motion model, fed only by its own
candidates inside its own gate). Where the candidate a modality's own track follows falls outside
the fused gate, having been inside it the frame before, the target and the track separated
gradually (a jump to a far place leaves the modality's own gate too: a second source that starts
elsewhere is no parting). At that frame the side that shows more alone keeps the track: each own
track's candidate is weighed by level x sharpness x its ambiguity among all the modality's
candidates x reliability x its agreement with its own track's prediction, the fused prediction
left out, since a track that followed one modality's mistake predicts that mistake. If the parting
modality shows more (and at least :attr:`~AdaptiveParameters.reacquire_confidence`), the fused
track continues from its own track (mode ``reseeded``); otherwise its own track is re-seeded from the
fused one. A template that stuck to the background or to an occluder while the sound moved on with
the target is left this way.

Contest: one frame decides a parting, and a fluctuating sound (speech, a weak lobe) often loses it
even where it is right. A level map's own track that lost, or that is farther than half the box
diagonal from the fused estimate, therefore stays a rival hypothesis: on every frame it follows a
candidate of its own, each modality's evidence at both places (level x sharpness of the box there)
adds ``log((e_rival + f) / (e_fused + f))`` to a cumulative sum kept at or above 0 (Page's test for a
change), with ``f`` = :attr:`~AdaptiveParameters.evidence_floor`. A video that sees the target's face
and a look-alike's alike adds nothing; a map that holds the sound at one of them decides. An
appearance modality's evidence at a place farther than half the box diagonal from the first box is
counted above the fit its template had there in the first frame: the target was in the first box
then, so what fitted elsewhere was a look-alike or the background, and where it still fits as well
it is that same static thing, not the target (a decoy standing in the scene). At the first box the
template fits whatever the first frame showed there: a target that stayed cannot be told from the
background it stood on, so where either place is within half the box diagonal of the first box,
appearance modalities abstain. Where the
sum reaches ``log(contest_odds)``, the fused track continues from the rival (mode ``reseeded``).
Only level maps' tracks are rivals: a template can fit a silent background better than the target,
but a source is where the power is.

Template care: the first template is kept as an anchor. An appearance modality's running template
is updated (rate :attr:`~AdaptiveParameters.template_rate`) only on frames where that modality
agreed with the fused estimate with confidence >= :attr:`~AdaptiveParameters.update_confidence` and
no competitor close; the template matched is the blend ``a * anchor + (1 - a) * running``
(:attr:`~AdaptiveParameters.anchor_weight`), so it cannot drift onto a distractor.

Scale (off by default, :attr:`~AdaptiveParameters.scale_step`): on confident frames the appearance
modality's template is matched, resized by ``1 / (1 + step), 1, 1 + step``, in a small region around
the fused box; the box grows or shrinks by one step where a resized template fits better.
"""

from __future__ import annotations

import copy
import math
from dataclasses import dataclass, fields

import numpy as np

from vibrotrack.pipeline.fusion.motion import ConstantVelocity, chi2_gate

__all__ = ["AdaptiveParameters", "AdaptiveFusion", "TERMS", "weight_terms", "surface_peaks", "search_window"]

#: The confidence terms every adaptive :class:`~.trackers.ModalityStep` carries in ``terms``
#: (their product is ``confidence``), in the order a weights figure lists them.
TERMS = ("level", "sharpness", "ambiguity", "motion", "reliability")


@dataclass(frozen=True)
class AdaptiveParameters:
    """Constants of the adaptive rule; each has a physical meaning, none is fitted to a scene.

    Attributes
    ----------
    fps : float
        Video frame rate (frames/s): turns the times below into frames.
    acceleration : float
        Standard deviation of the target's acceleration in the image, in frame diagonals per
        second^2 (the motion model's process noise). 1: within a second the target's image may
        change its speed by about the frame's diagonal per second (a walking person near the camera,
        a manoeuvring drone, a vehicle crossing the view).
    max_speed : float
        Standard deviation of the target's unknown initial speed, in frame diagonals per second
        (0.5: half the view in a second).
    velocity_memory_s : float
        While no modality sees the target, its velocity decays with this time constant (seconds):
        a moving target keeps moving behind an occluder for a while, not for ever.
    gate_probability : float
        Share of true measurements the innovation gate keeps (0.99: a 3-sigma-like gate).
    candidates : int
        Local maxima taken from each correlation surface (the target and up to ``candidates - 1``
        competitors).
    rival_ratio : float
        A competitor that stands at most this fraction as high above its surface (``z`` times its
        motion likelihood) as the candidate does not make the candidate ambiguous; one as high makes
        it fully ambiguous (linear in between).
    empty_contrast_db : float
        Contrast (dB, box mean over map median) of a level map that holds no source at the box:
        incoherent sensor noise and diffuse reverberation leave a map within a few dB of its median.
    reference_memory_s : float
        Memory (seconds) of a modality's typical contrast and peak height while it agrees with the
        track (the 1-points of the ``level`` and ``sharpness`` terms).
    reliability_memory_s : float
        Memory (seconds) of a modality's agreement record.
    reacquire_confidence : float
        Confidence (level x sharpness x ambiguity, the motion prior left out) a candidate needs to
        re-acquire a lost track.
    reacquire_after_s : float
        A track without any accepted measurement for this long (seconds), or whose position
        uncertainty exceeds the box diagonal, is lost: it is re-acquired from the whole surface.
    update_confidence : float
        Confidence (without the reliability term) an appearance modality needs for a template update.
    template_rate : float
        Share of the patch blended into the running template at an update.
    anchor_weight : float
        Share of the first template in the template matched.
    scale_step : float
        Relative box-size step tried per frame (0.05: +-5 %); 0 (the default) disables scale
        estimation. Matching resized templates cannot tell a change of appearance (a yawing drone, a
        turning head) from a change of size: on the 640 x 480 drone analogue the box shrank to half
        its size and the track left the drone (mean corner error 121 px with steps of 0.05, 14 px
        without). For a target of fixed appearance that approaches or recedes, 0.05 follows it.
    min_measurement_std : float
        Floor on a modality's measurement scatter (pixels): positions are integers on the matching
        grid, refined to sub-pixel; below this they are not believed.
    search_boxes : float
        Half size, in box widths and heights, of the search window around the prediction: each
        surface is computed for the top-left positions within ``+-search_boxes * (w, h)`` of it
        (2: a window of 4 x 4 boxes; 0: always the whole frame). The window is the neighbourhood a
        peak is compared with (the ``mean`` and ``std`` of ``z``), so it holds the gate with room
        for rivals; where the gate reaches beyond it, and while the track is lost, the whole frame is
        searched and each candidate is compared with a window of the same size around itself.
    contest_odds : float
        Likelihood ratio at which a level map's own track that parted from the fused track is taken
        to be the target (20: odds of 20 to 1, the evidence of several frames of a modest source).
    appearance_prior_std : float
        Prior scatter of an appearance modality's positions (per axis, as a fraction of the box
        diagonal) before it has shown its own: the floor of the prior from the first frame's peak
        width (0.1: 8 px for the 67 x 46 px drone in a 640 x 480 view). The prior counts as one
        sample of the running mean of the innovations, so after n frames it is 1/(n + 1) of the
        estimate. Level maps take theirs from the lobe's width alone. 0: the peak width for both.
    evidence_floor : float
        The evidence a modality may fail to show at the target while the target is there (through
        occlusion, a pause of the sound), as a fraction of its typical evidence: no modality's frame
        counts for more than a factor ``(1 + f) / f`` (0.1: 11, below ``contest_odds``, so that one
        modality's one frame, an occluded face or a burst of another talker, never decides alone).
    """

    fps: float = 25.0
    acceleration: float = 1.0
    max_speed: float = 0.5
    velocity_memory_s: float = 1.5
    gate_probability: float = 0.99
    candidates: int = 3
    rival_ratio: float = 0.5
    empty_contrast_db: float = 3.0
    reference_memory_s: float = 2.0
    reliability_memory_s: float = 1.0
    reacquire_confidence: float = 0.5
    reacquire_after_s: float = 0.25
    update_confidence: float = 0.5
    template_rate: float = 0.1
    anchor_weight: float = 0.5
    scale_step: float = 0.0
    min_measurement_std: float = 0.5
    search_boxes: float = 2.0
    contest_odds: float = 20.0
    appearance_prior_std: float = 0.1
    evidence_floor: float = 0.1

    def __post_init__(self):
        positive = ("fps", "acceleration", "max_speed", "velocity_memory_s", "reacquire_after_s", "reference_memory_s", "reliability_memory_s",
                    "min_measurement_std")
        for f in fields(self):
            v = getattr(self, f.name)
            if not (isinstance(v, (int, float)) and math.isfinite(v)):
                raise ValueError(f"adaptive parameter {f.name} must be a finite number; got {v!r}")
            if f.name in positive and v <= 0:
                raise ValueError(f"adaptive parameter {f.name} must be > 0; got {v!r}")
        if not 0.0 <= self.rival_ratio < 1.0:
            raise ValueError(f"adaptive parameter rival_ratio must be in [0, 1); got {self.rival_ratio!r}")
        if not self.contest_odds > 1.0:
            raise ValueError(f"adaptive parameter contest_odds must be > 1; got {self.contest_odds!r}")
        if not 0.0 < self.evidence_floor <= 1.0:
            raise ValueError(f"adaptive parameter evidence_floor must be in (0, 1]; got {self.evidence_floor!r}")
        for name in ("reacquire_confidence", "update_confidence", "template_rate", "anchor_weight"):
            if not 0.0 <= getattr(self, name) <= 1.0:
                raise ValueError(f"adaptive parameter {name} must be in [0, 1]; got {getattr(self, name)!r}")
        if int(self.candidates) != self.candidates or self.candidates < 1:
            raise ValueError(f"adaptive parameter candidates must be an integer >= 1; got {self.candidates!r}")
        if self.appearance_prior_std < 0:
            raise ValueError(f"adaptive parameter appearance_prior_std must be >= 0; got {self.appearance_prior_std!r}")
        if self.search_boxes < 0:
            raise ValueError(f"adaptive parameter search_boxes must be >= 0; got {self.search_boxes!r}")
        if not 0.0 <= self.scale_step < 0.5:
            raise ValueError(f"adaptive parameter scale_step must be in [0, 0.5); got {self.scale_step!r}")
        chi2_gate(self.gate_probability)

    def rate(self, memory_s):
        """Per-frame exponential-average rate of a memory in seconds."""
        return 1.0 - math.exp(-1.0 / (self.fps * memory_s))


def _clip01(x):
    """``x`` (a Python float) clipped to ``[0, 1]``; NaN stays NaN, as with ``np.clip``."""
    return min(max(float(x), 0.0), 1.0)


def surface_peaks(surface, k, rx, ry, first=None):
    """Up to ``k`` local maxima of a correlation surface, best first, at least ``rx, ry`` apart.

    Parameters
    ----------
    surface : ndarray ``(sh, sw)`` float32
    k : int
    rx, ry : int
        Half sizes of the window suppressed around a taken peak (Chebyshev).
    first : (x, y, value), optional
        The global maximum, when already known.

    Returns
    -------
    list of (x, y, value)
        Integer positions in the surface's grid. A maximum of the remaining surface that is not a
        local maximum of the whole surface (the flank of a suppressed lobe) is skipped.
    """
    sh, sw = surface.shape
    if first is None:
        i = int(np.argmax(surface))
        first = (i % sw, i // sw, float(surface.flat[i]))
    out = [(int(first[0]), int(first[1]), float(first[2]))]
    if k <= 1:
        return out
    rest = surface.copy()
    x, y = out[0][:2]
    rest[max(y - ry, 0):y + ry + 1, max(x - rx, 0):x + rx + 1] = -np.inf
    for _ in range(4 * k):
        if len(out) >= k:
            break
        i = int(np.argmax(rest))
        y, x = divmod(i, sw)
        v = float(rest[y, x])
        if not math.isfinite(v):
            break
        nb = surface[max(y - 1, 0):y + 2, max(x - 1, 0):x + 2]
        if v >= float(nb.max()):
            out.append((x, y, v))
            rest[max(y - ry, 0):y + ry + 1, max(x - rx, 0):x + rx + 1] = -np.inf
        else:
            rest[y, x] = -np.inf
    return out


def search_window(surface_shape, template_hw, cx, cy, search_boxes):
    """The search window ``(x0, y0, w, h)`` of top-left positions around ``(cx, cy)``.

    Parameters
    ----------
    surface_shape : (sh, sw)
        The whole correlation surface's shape (matching grid).
    template_hw : (h, w)
        The template's size on that grid.
    cx, cy : float
        The window's centre (a top-left position on the grid).
    search_boxes : float
        Half size in template widths and heights (0: the whole surface).

    Returns
    -------
    (x0, y0, w, h) : tuple of int
        ``+-ceil(search_boxes * (w, h))`` positions about the centre, shifted to lie inside the
        surface: one size for every centre (the whole surface along an axis where it is smaller).
    """
    sh, sw = surface_shape
    if search_boxes <= 0:
        return (0, 0, sw, sh)
    rx, ry = int(math.ceil(search_boxes * template_hw[1])), int(math.ceil(search_boxes * template_hw[0]))
    ww, wh = min(2 * rx + 1, sw), min(2 * ry + 1, sh)
    x0 = int(min(max(round(cx) - rx, 0), sw - ww))
    y0 = int(min(max(round(cy) - ry, 0), sh - wh))
    return (x0, y0, ww, wh)


def _half_width(surface, x, y, floor):
    """Mean half width (surface pixels) at which the peak at ``(x, y)`` falls halfway to ``floor``."""
    half = floor + 0.5 * (float(surface[y, x]) - floor)
    sh, sw = surface.shape
    widths = []
    for dx, dy in ((1, 0), (-1, 0), (0, 1), (0, -1)):
        k, cx, cy = 0, x, y
        while 0 <= cx + dx < sw and 0 <= cy + dy < sh and surface[cy + dy, cx + dx] > half:
            cx, cy, k = cx + dx, cy + dy, k + 1
        widths.append(k + 0.5)
    return float(np.mean(widths))


def _subpixel(surface, x, y):
    """Parabolic refinement of an integer peak ``(x, y)``; offsets within +-0.5."""
    sh, sw = surface.shape

    def off(a, b, c):
        den = a - 2.0 * b + c
        return 0.0 if den >= 0 else float(np.clip(0.5 * (a - c) / den, -0.5, 0.5))

    dx = off(float(surface[y, x - 1]), float(surface[y, x]), float(surface[y, x + 1])) if 0 < x < sw - 1 else 0.0
    dy = off(float(surface[y - 1, x]), float(surface[y, x]), float(surface[y + 1, x])) if 0 < y < sh - 1 else 0.0
    return x + dx, y + dy


class _Modality:
    """Per-modality state of the adaptive rule."""

    def __init__(self, tracker, level, params, diag):
        self.tracker = tracker
        self.level = bool(level)
        self.anchor = tracker.template.astype(np.float32)
        self.running = self.anchor.copy()
        self.reliability = 1.0
        # measurement scatter per axis (pixels^2): a prior from the first frame's peak width, then
        # learnt from the innovations while the modality agrees with the track
        self.variance = max((0.1 * diag) ** 2, params.min_measurement_std ** 2)
        self.variance_samples = 1  # the prior counts as one sample
        self.z_ref = None
        self.snr_ref = None
        self.bias = np.zeros(2)  # level maps: where the map's peak lies relative to the box (pixels)
        # this modality's own track (the fused motion model's twin, fed only by this modality's
        # candidates, gated by its own prediction): where this modality alone says the target is
        self.own = None
        self.with_track = True  # whether, last frame, the own track's candidate was inside the fused gate


class AdaptiveFusion:
    """The adaptive rule over prepared per-modality template trackers (see the module docstring).

    Parameters
    ----------
    trackers : list of TemplateTracker
        One per modality, started on the first frames (their templates are the anchors).
    level : list of bool
        Whether each modality is a level map (power, amplitude: larger = more source).
    params : AdaptiveParameters
    """

    def __init__(self, trackers, level, params):
        self.params = params
        t0 = trackers[0]
        self.w0, self.h0 = t0.box_w, t0.box_h
        self.diag = math.hypot(self.w0, self.h0)
        self.frame_shape = t0.frame_shape[:2]
        self.mods = [_Modality(t, lv, params, self.diag) for t, lv in zip(trackers, level)]
        self.gate2 = chi2_gate(params.gate_probability)
        frame_diag = math.hypot(*self.frame_shape)
        acc = params.acceleration * frame_diag / params.fps ** 2  # pixels per frame^2
        self.motion = ConstantVelocity(*t0.box_full[:2], acceleration=acc,
                                       velocity_std=params.max_speed * frame_diag / params.fps,
                                       velocity_decay=math.exp(-1.0 / (params.fps * params.velocity_memory_s)),
                                       position_std=params.min_measurement_std,
                                       max_std=float(max(self.frame_shape)))
        self._restart_own_tracks()
        self.scale = 1.0
        self.position = self.motion.position
        self.unmeasured = 0  # frames since the last accepted measurement
        self.ref_rate = params.rate(params.reference_memory_s)
        self.rel_rate = params.rate(params.reliability_memory_s)
        self.contest = None  # [modality index, log likelihood ratio of its own track over the fused one]

    # ------------------------------------------------------------ measurements
    @staticmethod
    def _level_contrast(a, box_mean, med=None):
        """Contrast (dB) of a box's mean level over the map's median (``med``, if already computed
        for this map); None if the map has no positive median (not a power-like map)."""
        med = float(np.median(a[::4, ::4])) if med is None else med
        if not med > 0:
            return None
        return 10.0 * math.log10(max(float(box_mean), 1e-30) / med)

    def _window(self, m, cx, cy):
        """The search window of modality ``m`` around its surface position ``(cx, cy)``."""
        tr = m.tracker
        return search_window(tr.surface_shape, (tr.h, tr.w), cx, cy, self.params.search_boxes)

    def _surface(self, m, frame, window=None):
        """``(work, surface, first peak (x, y, value), offset (x0, y0), mean, std, grid scale, half
        window (rx, ry))`` over ``window`` (see :meth:`_window`; None: the whole surface).

        Appearance modalities: the NCC surface of the template. Level maps: the mean level in the
        box at every top-left position (on the tracker's matching grid): an acoustic lobe's identity
        is where its power is, not its shape, which any lobe matches. ``work`` is the whole frame on
        the matching grid; ``first`` is in the returned surface's coordinates.
        """
        tr = m.tracker
        rx, ry = max(int(math.ceil(tr.w / 2)), 1), max(int(math.ceil(tr.h / 2)), 1)
        if m.level:
            import cv2

            # on the tracker's matching grid (resized by its scale), with its box size there
            a = tr._check(frame)
            a = np.ascontiguousarray(a if a.ndim == 2 else a.mean(axis=2), dtype=np.float32)
            sh, sw = tr.surface_shape
            x0, y0, ww, wh = window if window is not None else (0, 0, sw, sh)
            # the box mean at top-left (x, y) reads a[y:y + h, x:x + w] (anchor 0): inside the crop
            crop = a[y0:y0 + wh + tr.h - 1, x0:x0 + ww + tr.w - 1]
            surface = cv2.boxFilter(crop, -1, (tr.w, tr.h), anchor=(0, 0), normalize=True,
                                    borderType=cv2.BORDER_REPLICATE)[:wh, :ww]
            i = int(np.argmax(surface))
            y, x = divmod(i, surface.shape[1])
            first = (x, y, float(surface[y, x]))
            return a, surface, first, (x0, y0), float(surface.mean()), float(surface.std()), tr.scale, (rx, ry)
        work, surface, st, offset = tr.match(frame, window)
        return work, surface, (st.x, st.y, st.max), offset, float(st.mean), float(st.std), tr.scale, (rx, ry)

    @staticmethod
    def _window_stats(surface, offset, window, whole):
        """``mean, std`` of the part of ``surface`` (at ``offset``) under ``window``; ``whole`` (the
        statistics computed with the surface) where the window is all of it."""
        x0, y0, ww, wh = window
        if (ww, wh) == surface.shape[::-1]:
            return whole
        ox, oy = offset
        part = surface[y0 - oy:y0 - oy + wh, x0 - ox:x0 - ox + ww]
        return float(part.mean()), float(part.std())

    def _gate_window(self, m, lost):
        """The window to compute this frame's surface over: the search window around the prediction
        when it holds the innovation gate, else None (the whole surface); and that search window."""
        tr = m.tracker
        s = tr.scale
        centre = (self.motion.position + m.bias) * s  # where this modality's surface peaks for the prediction
        win = self._window(m, *centre)
        if lost:
            return None, win
        sh, sw = tr.surface_shape
        cov = self.motion.position_cov
        ext = np.sqrt(self.gate2 * (np.diag(cov) + m.variance)) * s  # the gate's half extent per axis
        x0, y0, ww, wh = win
        inside_x = (x0 == 0 or centre[0] - ext[0] >= x0) and (x0 + ww == sw or centre[0] + ext[0] <= x0 + ww - 1)
        inside_y = (y0 == 0 or centre[1] - ext[1] >= y0) and (y0 + wh == sh or centre[1] + ext[1] <= y0 + wh - 1)
        return (win if inside_x and inside_y else None), win

    def _measure(self, m, frame, lost):
        """One modality's candidates -> its measurement and confidence terms (:meth:`_choose`)."""
        cand = self._candidates(m, frame, lost)
        return self._choose(m, cand, lost), cand

    def _candidates(self, m, frame, lost):
        """One modality's surface this frame, reduced to its candidates: a dict of the peaks (surface
        coordinates and value), their input-pixel positions ``pos`` (K, 2), their ``z`` (K,), the
        window statistics each is judged by, the squared Mahalanobis distances ``d2`` (K,) from the
        prediction and the matching-grid frame ``work``."""
        p = self.params
        region, win = self._gate_window(m, lost)
        work, surface, first, (ox, oy), mean, std, s, (rx, ry) = self._surface(m, frame, region)
        peaks = surface_peaks(surface, p.candidates, rx, ry, first=first)
        pos = (np.array([_subpixel(surface, px, py) for px, py, _ in peaks], np.float64) + (ox, oy)) / s - m.bias
        if region is None:
            # the whole surface: each candidate is compared with a search window's worth of it, around
            # the prediction (tracking) or around itself (re-acquisition)
            if lost:
                wins = [self._window(m, px + ox, py + oy) for px, py, _ in peaks]
            else:
                wins = [win] * len(peaks)
            ms = [self._window_stats(surface, (ox, oy), w, (mean, std)) for w in wins]
        else:
            ms = [(mean, std)] * len(peaks)
        zs = np.array([(v - mu) / sd if sd > 0 else 0.0 for (_, _, v), (mu, sd) in zip(peaks, ms)])
        d2 = self.motion.mahalanobis2(pos, m.variance)
        median = float(np.median(work[::4, ::4])) if m.level else None  # for _level_contrast, once a frame
        return {"peaks": peaks, "pos": pos, "ms": ms, "z": zs, "d2": d2, "work": work, "median": median}

    def _choose(self, m, cand, lost):
        """A modality's measurement among its candidates (:meth:`_candidates`) and its confidence terms."""
        peaks, pos, ms, zs, d2, work = (cand[k] for k in ("peaks", "pos", "ms", "z", "d2", "work"))
        g = np.exp(-0.5 * np.minimum(d2, 50.0))
        if lost:  # the whole surface; the prior only breaks ties, and every distinct rival counts
            inside = np.ones(len(peaks), bool)
            merit = np.clip(zs, 0, None) * (1.0 + 1e-6 * g)
            g_rival = np.ones(len(peaks))
        else:
            inside = d2 <= self.gate2
            merit = np.where(inside, np.clip(zs, 0, None) * g, -1.0)
            g_rival = g
        c = int(np.argmax(merit))
        terms = dict.fromkeys(TERMS, 0.0)
        info = {"x": float(pos[c, 0]), "y": float(pos[c, 1]), "score": float(peaks[c][2]), "std": ms[c][1],
                "peak": (float(pos[0, 0]), float(pos[0, 1]), float(peaks[0][2])), "z": float(zs[c]),
                "innovation": float(d2[c]), "snr_db": float("nan"), "measured": bool(merit[c] > 0), "index": c}
        if not info["measured"]:
            return info, terms, work
        snr, terms["level"], terms["sharpness"] = self._level_and_sharpness(m, cand, c)
        if snr is not None:
            info["snr_db"] = snr
        terms["ambiguity"] = self._ambiguity(cand, c, inside, g_rival)
        terms["motion"] = float(g[c])
        terms["reliability"] = float(m.reliability)
        return info, terms, work

    # ------------------------------------------------------------ template and scale
    def _patch(self, work, m, x, y, scale):
        """The box at input top-left ``(x, y)`` (template size times ``scale``, same centre), cut from the
        matching-grid frame and resized to the template's size; None where it leaves the frame."""
        import cv2

        tr = m.tracker
        s = tr.scale
        cx, cy = (x + self.w0 / 2) * s, (y + self.h0 / 2) * s
        w, h = tr.w * scale, tr.h * scale
        x0, y0 = int(round(cx - w / 2)), int(round(cy - h / 2))
        x1, y1 = x0 + max(int(round(w)), 2), y0 + max(int(round(h)), 2)
        H, W = work.shape[:2]
        if x0 < 0 or y0 < 0 or x1 > W or y1 > H:
            return None
        patch = work[y0:y1, x0:x1].astype(np.float32)
        if patch.shape[:2] != (tr.h, tr.w):
            patch = cv2.resize(patch, (tr.w, tr.h), interpolation=cv2.INTER_AREA)
        return patch

    def _update_template(self, work, m, x, y):
        p = self.params
        patch = self._patch(work, m, x, y, self.scale)
        if patch is None:
            return
        m.running = (1 - p.template_rate) * m.running + p.template_rate * patch
        mix = p.anchor_weight * m.anchor + (1 - p.anchor_weight) * m.running
        dt = m.tracker.template.dtype
        m.tracker.replace_template(mix.astype(np.float32) if dt == np.float32 else np.round(mix).astype(dt))

    def _update_scale(self, work, m, x, y):
        """One step of the box size: the best of three resized templates around the fused box."""
        import cv2

        step = self.params.scale_step
        tr = m.tracker
        tpl = tr.template.astype(np.float32)
        s = tr.scale
        cx, cy = (x + self.w0 / 2) * s, (y + self.h0 / 2) * s
        H, W = work.shape[:2]
        best, best_f = None, 1.0
        for f in (1.0 / (1.0 + step), 1.0, 1.0 + step):
            k = self.scale * f
            w, h = max(int(round(tr.w * k)), 2), max(int(round(tr.h * k)), 2)
            mx, my = max(2, int(0.15 * w)), max(2, int(0.15 * h))
            x0, y0 = int(round(cx - w / 2)) - mx, int(round(cy - h / 2)) - my
            x1, y1 = x0 + w + 2 * mx, y0 + h + 2 * my
            if x0 < 0 or y0 < 0 or x1 > W or y1 > H or not 0.5 <= k <= 2.0:
                continue
            roi = work[y0:y1, x0:x1].astype(np.float32)
            t = cv2.resize(tpl, (w, h), interpolation=cv2.INTER_LINEAR if k > 1 else cv2.INTER_AREA)
            v = float(cv2.matchTemplate(roi, t, cv2.TM_CCOEFF_NORMED).max())
            if best is None or v > best + 1e-3 * (f == 1.0):
                best, best_f = v, f
        self.scale *= best_f

    # ------------------------------------------------------------ one frame
    def start(self, frames):
        """Frame 0: reference contrasts and peak heights of every modality at the initial box."""
        x0, y0 = self.motion.position
        self.first_box = (float(x0), float(y0))  # top-left, input pixels
        out = []
        for m, f in zip(self.mods, frames):
            work, surface, first, _, mean, std, s, (rx, ry) = self._surface(m, f)
            bx, by = int(round(x0 * s)), int(round(y0 * s))
            if not m.level:  # what the template could fit in the first frame (_point_evidence); a
                # copy, since the matching grid may be the caller's own frame buffer
                m.first_work = np.array(work, np.float32)
            snr = None
            if m.level:
                # the lobe's peak nearest the box: where this map puts the target (its offset from the
                # box is the map's bias, e.g. a mouth below a face's centre, or a calibration error)
                peaks = surface_peaks(surface, self.params.candidates, rx, ry, first=first)
                near = [q for q in peaks if math.hypot(q[0] - bx, q[1] - by) / s <= 0.5 * self.diag]
                if near:
                    q = max(near, key=lambda q: q[2])
                    m.bias = (np.array(_subpixel(surface, q[0], q[1])) - (bx, by)) / s  # input pixels
                    bx, by = q[0], q[1]
                snr = self._level_contrast(work, surface[by, bx])
            v = float(surface[by, bx])
            # prior scatter of this modality's positions: a quarter of its peak's half width (halfway
            # down to the whole surface's mean), squared: a broad acoustic lobe locates to a fraction of
            # its width; an appearance modality's at least appearance_prior_std of the box diagonal,
            # since its peak on the template's own frame is sharp whatever the template holds
            hw = _half_width(surface, bx, by, mean) / s
            # z: compared with the search window around the target
            mean, std = self._window_stats(surface, (0, 0), self._window(m, bx, by), (mean, std))
            m.z_ref = (v - mean) / std if std > 0 else 0.0
            floor = 0.0 if m.level else self.params.appearance_prior_std * self.diag
            m.variance = max((0.25 * hw) ** 2, self.params.min_measurement_std ** 2, floor ** 2)
            m.snr_ref = snr
            terms = dict.fromkeys(TERMS, 1.0)
            if snr is not None:
                terms["level"] = float(np.clip((snr - self.params.empty_contrast_db) /
                                               max(snr - self.params.empty_contrast_db, 1.0), 0, 1))
            info = {"x": float(x0), "y": float(y0), "score": v, "std": std,
                    "peak": (first[0] / s, first[1] / s, float(first[2])), "z": m.z_ref,
                    "innovation": 0.0, "snr_db": float("nan") if snr is None else snr, "measured": True}
            out.append((info, terms))
        n = len(self.mods)
        return out, np.full(n, 1.0 / n), {"mode": "initial", "prediction": (float(x0), float(y0)),
                                          "position_std": 0.0, "scale": 1.0, "rival": -1, "rival_evidence": 0.0}

    def _restart_own_tracks(self, only_unset=False):
        for m in self.mods:
            if not only_unset or m.own is None:
                m.own = copy.deepcopy(self.motion)
                m.with_track = True

    def _level_term(self, m, snr):
        """The level term of a contrast ``snr`` (dB; None: not a power-like map, term 1): linear from
        ``empty_contrast_db`` (0) to the modality's reference contrast (1)."""
        if snr is None:
            return 1.0
        p = self.params
        ref = max(m.snr_ref if m.snr_ref is not None else snr, p.empty_contrast_db + 1.0)
        return _clip01((snr - p.empty_contrast_db) / (ref - p.empty_contrast_db))

    def _level_and_sharpness(self, m, cand, c):
        """``(contrast dB or None, level term, sharpness term)`` of candidate ``c`` of ``cand``: the
        contrast mapped from ``empty_contrast_db`` (0) to the modality's reference (1), level 1 for an
        appearance modality or a map without a positive median; ``z`` over the reference ``z``."""
        snr, level = None, 1.0
        if m.level:
            snr = self._level_contrast(cand["work"], cand["peaks"][c][2], cand["median"])
            level = self._level_term(m, snr)
        return snr, level, self._sharpness(m, cand["z"][c])

    @staticmethod
    def _sharpness(m, z):
        """The sharpness term of a peak height ``z``: over the modality's reference ``z`` (before
        there is one, ``z`` is its own reference), clipped to ``[0, 1]``."""
        zref = m.z_ref if m.z_ref is not None else max(z, 1e-6)
        return _clip01(z / zref) if zref > 0 else 0.0

    def _ambiguity(self, cand, c, rivals, weight):
        """The ambiguity term of candidate ``c``: the best distinct competitor (farther than half the box
        diagonal, among ``rivals`` (K,) bool) against it, each ``z`` times its ``weight`` (K,)."""
        zs, pos = np.clip(cand["z"], 0, None), cand["pos"]
        far = np.hypot(*(pos - pos[c]).T) > 0.5 * self.diag
        r = float(np.max(np.where(far & rivals, zs * weight, 0.0))) / (zs[c] * weight[c])
        return _clip01((1.0 - r) / (1.0 - self.params.rival_ratio))

    def _evidence(self, m, cand, c):
        """What candidate ``c`` of ``cand`` shows, the motion prior aside: ``level x sharpness x
        ambiguity`` with every distinct candidate a rival (0 where it makes no claim)."""
        _, level, sharp = self._level_and_sharpness(m, cand, c)
        if level < 0.1 or sharp < 0.1:
            return 0.0
        every = np.ones(len(cand["z"]))
        return level * sharp * self._ambiguity(cand, c, every.astype(bool), every)

    def _own_opinion(self, m, cand):
        """Advance ``m``'s own track by one frame and feed it this modality's candidate inside its
        own gate; returns ``(index of that candidate, its evidence x reliability x its agreement with
        the own prediction)`` or None."""
        own = m.own
        own.predict()
        if float(np.trace(own.position_cov)) / 2.0 > self.diag ** 2:  # lost on its own: no opinion
            own.state, own.cov = self.motion.state.copy(), self.motion.cov.copy()
            return None
        d2 = own.mahalanobis2(cand["pos"], m.variance)
        merit = np.where(d2 <= self.gate2, np.clip(cand["z"], 0, None) * np.exp(-0.5 * np.minimum(d2, 50.0)), -1.0)
        c = int(np.argmax(merit))
        if merit[c] <= 0:
            return None
        e = self._evidence(m, cand, c)
        if e <= 0:
            return None
        own.update(cand["pos"][c], m.variance)
        return c, e * m.reliability * float(np.exp(-0.5 * min(float(d2[c]), 50.0)))

    def _parting(self, res, cands, opinions):
        """Settle where a modality's own track parts from the fused track; returns the modality to
        re-seed the fused track from, or None.

        A modality parts from the track when the candidate its own track follows, inside the fused
        gate last frame, falls outside it now: the target and the track separated gradually (a
        jump to a far place, a second source that starts elsewhere, leaves the own gate too and is
        no parting). At that frame the side that shows more, alone, keeps the track: what each own
        track's candidate shows without the fused prediction (:meth:`_evidence` x reliability x
        agreement with its own track's prediction, :meth:`_own_opinion`), since a track that
        followed one modality's mistake predicts that mistake. If the parting modality shows more
        (and at least ``reacquire_confidence``), the fused track continues from its own track;
        otherwise its own track is re-seeded from the fused one.
        """
        parting = []
        for k, (m, op) in enumerate(zip(self.mods, opinions)):
            inside = op is not None and cands[k]["d2"][op[0]] <= self.gate2
            if m.with_track and op is not None and not inside:
                parting.append(k)
            m.with_track = inside or op is None
        if not parting:
            return None
        j = max(parting, key=lambda k: opinions[k][1])
        others = [op[1] for k, op in enumerate(opinions)
                  if k not in parting and op is not None and cands[k]["d2"][op[0]] <= self.gate2]
        if opinions[j][1] >= self.params.reacquire_confidence and opinions[j][1] > max(others, default=0.0):
            return j
        for k in parting:
            if not self.mods[k].level:  # a level map's own track stays, the rival of :meth:`_contest`
                self.mods[k].own = None  # re-seeded from the fused track after this frame's update
        return None

    def _point_evidence(self, m, cand, places):
        """What modality ``m`` shows this frame with the box's top-left at each input ``(x, y)`` of
        ``places``, each in ``[0, 1]``: the level x sharpness of :meth:`_level_and_sharpness` for the
        box there instead of a candidate (level maps: the box mean's contrast and ``z``; appearance:
        the template's NCC there, its ``z`` over the reference ``z``), ``z`` judged by this frame's
        search-window statistics. Appearance, farther than half the box diagonal from the first box:
        ``z`` counts from the template's fit there in the first frame where that is above the window
        mean (a static look-alike shows nothing new). ``cand``: the modality's :meth:`_candidates`
        this frame."""
        import cv2

        tr = m.tracker
        s = tr.scale
        sh, sw = tr.surface_shape
        work = cand["work"]
        mean, std = cand["ms"][0]
        template = None if m.level else tr.template.astype(np.float32)
        out = []
        for x, y in places:
            gx = int(min(max(round((x + m.bias[0]) * s), 0), sw - 1))
            gy = int(min(max(round((y + m.bias[1]) * s), 0), sh - 1))
            patch = work[gy:gy + tr.h, gx:gx + tr.w]
            level, base = 1.0, mean  # base: the value z counts from
            if m.level:
                value = float(patch.mean())
                level = self._level_term(m, self._level_contrast(work, value, cand["median"]))
            else:
                value = float(cv2.matchTemplate(np.ascontiguousarray(patch, np.float32), template,
                                                cv2.TM_CCOEFF_NORMED)[0, 0])
                if not self._at_first_box((x, y)):
                    # away from the first box, a fit the first frame already had here was a static
                    # look-alike's or the background's: only a fit above it shows the target
                    first = m.first_work[gy:gy + tr.h, gx:gx + tr.w]
                    base = max(base, float(cv2.matchTemplate(first, template, cv2.TM_CCOEFF_NORMED)[0, 0]))
            out.append(level * self._sharpness(m, (value - base) / std if std > 0 else 0.0))
        return out

    def _at_first_box(self, xy):
        """Whether top-left ``xy`` (input pixels) lies within half the box diagonal of the first box."""
        return math.hypot(xy[0] - self.first_box[0], xy[1] - self.first_box[1]) <= 0.5 * self.diag

    def _contest(self, cands, opinions):
        """One frame of the test between the fused track and a level map's own track that parted from
        it; returns the modality whose own track the fused track continues from, or None.

        A level map's own track (where the sound is) farther than half the box diagonal from the
        fused estimate is a rival hypothesis of where the target is. On every frame where that own
        track follows a candidate of its own, every modality's :meth:`_point_evidence` at both
        places adds ``log((e_rival + f) / (e_fused + f))`` (``f`` =
        :attr:`~AdaptiveParameters.evidence_floor`; appearance modalities abstain where either place
        lies within half the box diagonal of the first box, where a template cannot tell a target
        that stayed from its background) to a log likelihood ratio kept as Page's
        cumulative sum (never below 0, so evidence for the fused track in the past does not outweigh a
        change now). At ``log(contest_odds)`` the rival is the target: the fused track continues from
        it. The test ends where the two tracks come together again or the own track is lost.
        """
        p = self.params
        est = self.motion.position

        def apart(own):  # a rival: an own track farther than half the box diagonal from the estimate
            return own is not None and math.hypot(*(own.position - est)) > 0.5 * self.diag

        if self.contest is None:
            away = [k for k, (m, op) in enumerate(zip(self.mods, opinions)) if m.level and op is not None and apart(m.own)]
            if not away:
                return None
            self.contest = [max(away, key=lambda k: opinions[k][1]), 0.0]
        k, llr = self.contest
        own = self.mods[k].own
        if not apart(own):
            self.contest = None
            return None
        if opinions[k] is None:
            return None  # the rival is only a prediction this frame: nothing observed
        f = p.evidence_floor
        # where either place is the first box, a template cannot tell the target that stayed from the
        # background it stood on: appearance modalities abstain
        at_first = self._at_first_box(own.position) or self._at_first_box(est)
        for m, cand in zip(self.mods, cands):
            if at_first and not m.level:
                continue
            rival, fused = self._point_evidence(m, cand, (own.position, est))
            llr += math.log((rival + f) / (fused + f))
        self.contest[1] = llr = max(llr, 0.0)
        if llr >= math.log(p.contest_odds):
            self.contest = None
            return k
        return None

    def _continue_from(self, k):
        """The fused track continues from modality ``k``'s own track (position, velocity and their
        uncertainty), and every modality's own track from there; returns the new position."""
        own = self.mods[k].own
        self.motion.state, self.motion.cov = own.state.copy(), own.cov.copy()
        self._restart_own_tracks()
        return self.motion.position

    def step(self, frames):
        """Track one frame; returns ``(per-modality (info, terms), weights (N,), explanation)``."""
        p = self.params
        pred = self.motion.predict()
        pred_trace = float(np.trace(self.motion.position_cov))
        pstd = float(math.sqrt(max(pred_trace / 2, 0.0)))
        lost = pstd > self.diag or self.unmeasured >= p.reacquire_after_s * p.fps
        measured = [self._measure(m, f, lost) for m, f in zip(self.mods, frames)]
        res, cands = [r for r, _ in measured], [c for _, c in measured]
        opinions = [self._own_opinion(m, c) for m, c in zip(self.mods, cands)]
        reseed = None if lost else self._parting(res, cands, opinions)
        conf = np.array([math.prod(t[k] for k in TERMS) for _, t, _ in res], np.float64)
        if reseed is not None:  # the parting modality alone, weight 1 (its state replaces the update below)
            conf = np.where(np.arange(len(conf)) == reseed, max(conf[reseed], 1e-12), 0.0)
        if lost:  # re-acquisition: only a confident candidate, the reliability record aside
            own = np.array([math.prod(t[k] for k in TERMS if k not in ("reliability", "motion"))
                            for _, t, _ in res], np.float64)
            conf = np.where(own >= p.reacquire_confidence, own, 0.0)
        mode = "fused"
        pos = np.array([[i["x"], i["y"]] for i, _, _ in res])
        live = np.flatnonzero(conf > 0)
        if len(live) > 1:
            # two measurements of one target differ by a 2-D Gaussian of variance v_a + v_b per axis:
            # outside the gate they cannot both be the target
            var = [m.variance for m in self.mods]
            worst = max(float(np.sum((pos[a] - pos[b]) ** 2)) / (var[a] + var[b]) for a in live for b in live)
            if worst > self.gate2:
                keep = live[np.argmax(conf[live])]
                conf = np.where(np.arange(len(conf)) == keep, conf, 0.0)
                mode = "winner"
        precision = conf / np.array([m.variance for m in self.mods])
        total = float(precision.sum())
        n = len(self.mods)
        if total > 0:
            w = precision / total
            z = w @ pos
            var = 1.0 / total
            if lost:
                est = self.motion.reset(z[0], z[1], math.sqrt(var))
                self._restart_own_tracks()
                mode = "reacquired"
            elif reseed is not None:
                est, mode = self._continue_from(reseed), "reseeded"
            else:
                est = self.motion.update(z, var)
            confident = conf.max() >= p.reacquire_confidence or reseed is not None
            self.unmeasured = 0 if confident else self.unmeasured + 1
        else:
            w = np.full(n, 1.0 / n)
            mode = "coast"
            est = pred
            self.unmeasured += 1
        if reseed is not None or lost:
            self.contest = None
        else:
            rival = self._contest(cands, opinions)
            if rival is not None:
                est, mode = self._continue_from(rival), "reseeded"
        est = np.asarray(est, np.float64)
        self.position = est
        self._restart_own_tracks(only_unset=True)
        for (info, terms, work), m, c in zip(res, self.mods, conf):
            if not info["measured"] or terms["level"] < 0.1 or terms["sharpness"] < 0.1:
                continue  # silence or no peak: no claim, no verdict on reliability
            err = math.hypot(info["x"] - est[0], info["y"] - est[1])
            agree = err < 0.5 * self.diag
            m.reliability += self.rel_rate * (float(agree) - m.reliability)
            if agree and c > 0:
                if not lost:
                    # innovation z - prediction has variance 2 v (two axes) + trace of the prediction's
                    # covariance; the prediction does not contain z, so this does not learn from itself.
                    # A running mean over the first samples, then over reference_memory_s.
                    innovation2 = float(np.sum((np.array([info["x"], info["y"]]) - pred) ** 2))
                    sample = max((innovation2 - pred_trace) / 2.0, p.min_measurement_std ** 2)
                    m.variance_samples += 1
                    rate = max(self.ref_rate, 1.0 / m.variance_samples)
                    m.variance += rate * (sample - m.variance)
                m.z_ref += self.ref_rate * (info["z"] - m.z_ref)
                if m.level:
                    m.bias += self.ref_rate * (np.array([info["x"], info["y"]]) - est)
                if m.level and not math.isnan(info["snr_db"]) and m.snr_ref is not None:
                    m.snr_ref += self.ref_rate * (info["snr_db"] - m.snr_ref)
                own = terms["level"] * terms["sharpness"] * terms["ambiguity"] * terms["motion"]
                if not m.level and own >= p.update_confidence and terms["ambiguity"] >= 0.5:
                    if p.scale_step > 0:
                        self._update_scale(work, m, est[0], est[1])
                    if p.template_rate > 0:
                        self._update_template(work, m, est[0], est[1])
        expl = {"mode": mode, "prediction": (float(pred[0]), float(pred[1])), "position_std": pstd,
                "scale": float(self.scale), "rival": -1 if self.contest is None else self.contest[0],
                "rival_evidence": 0.0 if self.contest is None else float(self.contest[1]) / math.log(p.contest_odds)}
        return [(i, t) for i, t, _ in res], w, expl

    def box(self):
        """The current box ``(x, y, w, h)``: the motion model's posterior position (the prediction while
        coasting), the box size times the scale (about the same centre)."""
        x, y = self.position
        w, h = self.w0 * self.scale, self.h0 * self.scale
        return np.array([x + (self.w0 - w) / 2, y + (self.h0 - h) / 2, w, h], np.float64)


def weight_terms(steps):
    """Every adaptive step's confidence terms, for a weights figure: name -> ``(T, len(TERMS))``.

    Parameters
    ----------
    steps : list of FusionStep
        Steps of a ``FusionTracker(fusion="adaptive")``.
    """
    names = [m.name for m in steps[0].modalities]
    return {nm: np.array([[s.modalities[j].terms[k] for k in TERMS] for s in steps], np.float64)
            for j, nm in enumerate(names)}
