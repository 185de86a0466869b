"""Template-matching trackers and their fusion (docs/method.md §2).

:class:`TemplateTracker` tracks one image modality — visible RGB (the correlation is computed per
channel and the three surfaces are averaged), an acoustic power map, a vibration map (``G/K`` or
``V`` of the localiser) or any gray stream — by zero-mean normalised cross-correlation with a
template (OpenCV's ``TM_CCOEFF_NORMED``; computed by :class:`vibrotrack.kernels.TemplateMatcher`).
Per frame it takes the peak ``S_t = max s`` at ``P_t = argmax s`` (the box's top-left corner),
applies the chaotic-movement gate (a jump ``|P_t - P_{t-1}| > sqrt(w^2 + h^2)`` is rejected:
``P_t = P_{t-1}`` and ``S_t`` becomes the score at that kept position) and reports the standard
deviation of the whole surface.

:class:`FusionTracker` runs one :class:`TemplateTracker` per pixel-aligned modality (1..N; the paper
uses two, visible and acoustic) and fuses their corners with :func:`fusion_weights`:
``w_i ∝ sigma_i * max(S_i, 0)`` — for two modalities exactly the paper's equations (6)-(8) — and
``P_F = sum_i w_i P_i``. The fused box has the size of the initial box.

Under the paper's rule the defaults follow the paper: the template is the initial box cut from the
first frame and is kept fixed; every modality's gate compares with that modality's own previous estimate; the whole frame
is searched. Options (off by default): a template-update policy (``update=``), feeding the fused
estimate back as every modality's previous position (``feedback=True``), and a search restricted to
a square around the previous position (``search_radius=``; the surface is still computed on the
whole frame, because its standard deviation drives the weights), and matching on resized frames for
speed (``scale=``, per modality through ``FusionTracker(modality_options=...)``).

Frame 0 (the frame the template was cut from) reports the initial box; its per-modality score and
surface spread are measured at the initial position.

``FusionTracker(fusion="paper")`` is the rule above, bit for bit the paper's. The default,
``fusion="adaptive"``, replaces the weights, the gate, the template policy and the fixed box by the
rule of :mod:`.adaptive` (confidence terms per modality, a motion prior, loss recovery, anchored
template updates, optionally scale), on the same per-modality template trackers.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field
from typing import Mapping

import numpy as np

from vibrotrack.pipeline.errors import InputError

__all__ = [
    "fusion_weights",
    "check_box",
    "ModalityStep",
    "FusionStep",
    "TemplateTracker",
    "FusionTracker",
    "UPDATE_POLICIES",
    "FUSION_RULES",
]

#: Template-update policies: keep the first template (the paper), replace it every frame, or
#: replace it when the kept score reaches ``update_threshold``.
UPDATE_POLICIES = ("fixed", "always", "score")


def fusion_weights(stds, scores):
    """Fusion weights from each modality's surface spread and peak score (docs/method.md §2.4).

    ``w_i = sigma_i * max(S_i, 0) / sum_j sigma_j * max(S_j, 0)``; equal weights ``1/N`` where the
    denominator is 0 (all surfaces flat, or no positive score). For two modalities this is the
    paper's ``sigma = sigma_1 / (sigma_1 + sigma_2)``, ``W_1 = sigma S_1 / (sigma S_1 + (1 - sigma) S_2)``
    (multiply numerator and denominator by ``sigma_1 + sigma_2``).

    Parameters
    ----------
    stds : array_like, shape ``(..., N)``
        Standard deviation of each modality's whole correlation surface (>= 0).
    scores : array_like, shape ``(..., N)``
        Peak score of each modality (any real; values below 0 count as 0).

    Returns
    -------
    ndarray, shape ``(..., N)``, float64
        Weights in ``[0, 1]`` summing to 1 along the last axis; never NaN.

    Raises
    ------
    ValueError
        Shapes differ, N is 0, a value is not finite, or a standard deviation is negative.
    """
    sig = np.asarray(stds, dtype=np.float64)
    sc = np.asarray(scores, dtype=np.float64)
    if sig.shape != sc.shape:
        raise ValueError(f"stds and scores must have the same shape (..., N); got {sig.shape} and {sc.shape}")
    if sig.ndim == 0 or sig.shape[-1] == 0:
        raise ValueError(f"stds and scores need at least one modality on the last axis; got shape {sig.shape}")
    if not (np.isfinite(sig).all() and np.isfinite(sc).all()):
        raise ValueError("stds and scores must be finite (a correlation surface has no NaN scores)")
    if (sig < 0).any():
        raise ValueError(f"stds must be >= 0; got {sig[sig < 0].ravel()[0]}")
    n = sig.shape[-1]
    num = sig * np.clip(sc, 0.0, None)
    den = num.sum(axis=-1, keepdims=True)
    ok = den > 0
    w = np.where(ok, num / np.where(ok, den, 1.0), 1.0 / n)
    return np.clip(w, 0.0, 1.0)


def check_box(box, frame_shape, name="init box"):
    """Validate an ``(x, y, w, h)`` box against a frame ``(H, W)``; return it as ints, clipped.

    A box that reaches past the frame is clipped to it (and the clipped box is the template);
    a box with no area, non-finite values, or less than 2 x 2 pixels inside the frame is an error.

    Raises
    ------
    InputError
    """
    try:
        vals = [float(v) for v in box]
    except (TypeError, ValueError):
        raise InputError(f"{name} must be four numbers x,y,w,h; got {box!r}") from None
    if len(vals) != 4:
        raise InputError(f"{name} must be four numbers x,y,w,h; got {len(vals)}: {box!r}")
    if not all(math.isfinite(v) for v in vals):
        raise InputError(f"{name} must be finite; got {vals}")
    x, y, w, h = vals
    H, W = int(frame_shape[0]), int(frame_shape[1])
    if w <= 0 or h <= 0:
        raise InputError(f"{name} is empty: width and height must be > 0; got w={w:g}, h={h:g}")
    x0, y0 = max(int(round(x)), 0), max(int(round(y)), 0)
    x1, y1 = min(int(round(x + w)), W), min(int(round(y + h)), H)
    if x1 - x0 < 2 or y1 - y0 < 2:
        raise InputError(
            f"{name} {x:g},{y:g},{w:g},{h:g} lies outside the {W}x{H} frame (needs at least 2x2 pixels inside it)")
    return x0, y0, x1 - x0, y1 - y0


def _as_image(frame, name):
    """One frame as (H, W) or (H, W, 3) in a dtype the matcher takes (uint8, uint16, float32)."""
    if not isinstance(frame, np.ndarray):
        raise TypeError(f"{name} frame must be a NumPy array; got {type(frame).__name__}")
    a = frame
    if a.ndim == 3 and a.shape[2] == 1:
        a = a[..., 0]
    if a.ndim not in (2, 3) or (a.ndim == 3 and a.shape[2] != 3):
        raise ValueError(f"{name} frame must be (H, W) gray or (H, W, 3) RGB; got shape {frame.shape}")
    if a.dtype == np.bool_:
        a = a.astype(np.uint8)
    elif a.dtype not in (np.uint8, np.uint16, np.float32):
        if not np.issubdtype(a.dtype, np.number):
            raise TypeError(f"{name} frame must be numeric; got dtype {a.dtype}")
        a = a.astype(np.float32)
    if a.dtype == np.float32 and not np.isfinite(a).all():
        raise ValueError(f"{name} frame must be finite (found NaN or inf)")
    return np.ascontiguousarray(a)


def _default_matcher():
    from vibrotrack import kernels

    return kernels.TemplateMatcher


@dataclass
class ModalityStep:
    """One modality's estimate in one frame.

    ``x, y`` is the kept top-left corner (after the gate), ``score`` the correlation there,
    ``std`` the standard deviation of the whole surface, ``peak_x, peak_y, peak_score`` the raw
    argmax before the gate, ``gated`` whether the gate rejected the peak. Under the adaptive rule
    (:mod:`.adaptive`) ``x, y, score`` are the chosen candidate, ``gated`` says that no candidate
    passed the innovation gate, and ``terms`` holds the confidence terms (:data:`.adaptive.TERMS`,
    their product ``confidence``, and the raw ``z``, ``snr_db`` and ``innovation``); None under the
    paper's rule.
    """

    name: str
    x: float  # an int at scale 1
    y: float
    w: int
    h: int
    score: float
    std: float
    peak_x: float
    peak_y: float
    peak_score: float
    gated: bool
    terms: dict | None = None

    @property
    def box(self):
        return np.array([self.x, self.y, self.w, self.h], dtype=np.float64)


@dataclass
class FusionStep:
    """The fused estimate of one frame: box ``(x, y, w, h)`` (float), weights ``(N,)``, modalities.

    Under the adaptive rule ``prediction`` is the motion model's predicted top-left ``(x, y)`` and
    ``explanation`` says how the estimate came about: ``mode`` (``initial``, ``fused``, ``winner``
    when disagreeing modalities were not averaged, ``coast`` when no modality was trusted,
    ``reacquired``, ``reseeded`` when the track continued from one modality's own track where the
    two parted), ``position_std`` (pixels), the box ``scale``, and ``rival`` (the modality whose own
    track is being tested against the fused one, or "") with ``rival_evidence`` (that test's
    cumulative log likelihood ratio over the one at which the track continues from the rival,
    ``log(contest_odds)``: 0 to 1); both None under the paper's rule.
    """

    frame: int
    box: np.ndarray
    weights: np.ndarray
    modalities: list = field(default_factory=list)
    prediction: tuple | None = None
    explanation: dict | None = None

    @property
    def score(self):
        return float(sum(w * max(m.score, 0.0) for w, m in zip(self.weights, self.modalities)))


class TemplateTracker:
    """Template-matching tracker of one modality, with the chaotic-movement gate.

    Parameters
    ----------
    frame : ndarray, ``(H, W)`` or ``(H, W, 3)``
        The first frame; the template is cut from it at ``box``.
    box : sequence of 4 numbers
        ``x, y, w, h`` of the target in ``frame`` (clipped to the frame; see :func:`check_box`).
    name : str
        Modality name (``visible``, ``acoustic``, ...), used in results.
    gate : bool
        Apply the chaotic-movement gate (default True, as in the paper).
    update : {"fixed", "always", "score"}
        Template policy: keep the first template (default), replace it by the patch at every kept
        estimate, or only when the kept score is >= ``update_threshold`` and the gate did not fire.
    update_threshold : float
        For ``update="score"``.
    update_rate : float in (0, 1]
        New template = ``(1 - rate) * old + rate * patch`` (1 replaces it).
    search_radius : int, optional
        Look for the peak only among top-left positions within this many input pixels (Chebyshev) of
        the previous position. Default None: the whole frame, as in the paper.
    scale : float in (0, 1]
        Match on frames resized by this factor (``cv2.resize``, area averaging; the template is cut
        from the resized first frame), reporting positions in full-resolution pixels (``x / scale``,
        so steps of ``1 / scale`` pixels). Default 1: full resolution, as in the paper. A speed option:
        the correlation costs about ``scale^2`` (FFT) to ``scale^4`` (direct) of the full-size one.
    matcher : class, optional
        ``TemplateMatcher``-like class (default :class:`vibrotrack.kernels.TemplateMatcher`; pass
        ``vibrotrack.kernels.reference.TemplateMatcher`` for the OpenCV twin). A template update
        calls its ``set_template`` where it has one, and builds a new matcher otherwise.

    Notes
    -----
    ``x, y, w, h`` attributes are in the matching grid (equal to the input's at ``scale=1``); the
    :class:`ModalityStep` results are always in input pixels.
    """

    def __init__(self, frame, box, *, name="visible", gate=True, update="fixed", update_threshold=0.8,
                 update_rate=1.0, search_radius=None, scale=1.0, matcher=None):
        frame = _as_image(frame, name)
        if update not in UPDATE_POLICIES:
            raise ValueError(f"update must be one of {', '.join(UPDATE_POLICIES)}; got {update!r}")
        if not (0.0 < float(update_rate) <= 1.0):
            raise ValueError(f"update_rate must be in (0, 1]; got {update_rate}")
        if search_radius is not None and (int(search_radius) != search_radius or search_radius < 0):
            raise ValueError(f"search_radius must be a non-negative integer or None; got {search_radius!r}")
        try:
            scale = float(scale)
        except (TypeError, ValueError):
            raise TypeError(f"scale must be a number in (0, 1]; got {scale!r}") from None
        if not (0.0 < scale <= 1.0):
            raise ValueError(f"scale must be in (0, 1]; got {scale}")
        self.name = str(name)
        self.frame_shape = frame.shape
        self.box_full = check_box(box, frame.shape[:2])
        self.box_w, self.box_h = self.box_full[2], self.box_full[3]
        self.scale = scale
        if scale == 1.0:
            self.work_shape = frame.shape
        else:
            H, W = frame.shape[:2]
            self.work_shape = (max(int(round(H * scale)), 2), max(int(round(W * scale)), 2)) + frame.shape[2:]
            frame = self._resize(frame)
        if scale == 1.0:
            self.x, self.y, self.w, self.h = self.box_full
        else:
            self.x, self.y, self.w, self.h = check_box([v * scale for v in self.box_full], self.work_shape[:2],
                                                       name=f"init box scaled by {scale:g}")
        self.gate = bool(gate)
        self.gate_distance = math.hypot(self.w, self.h)
        self.update = update
        self.update_threshold = float(update_threshold)
        self.update_rate = float(update_rate)
        self.search_radius = None if search_radius is None else int(search_radius)
        self._matcher_cls = matcher or _default_matcher()
        self.template = frame[self.y:self.y + self.h, self.x:self.x + self.w].copy()
        self._matcher = self._matcher_cls(self.template, self.work_shape)
        self._window_matchers = {}  # crop shape -> matcher (see match)
        self._stale = set()  # matchers (None: the whole frame's; crop shapes) not given the current template
        self.frames_seen = 0
        self.last_surface = None

    def _whole_matcher(self):
        """The whole frame's matcher, given the current template."""
        if None in self._stale:
            self._matcher.set_template(self.template)
            self._stale.discard(None)
        return self._matcher

    def _resize(self, frame):
        import cv2

        H, W = self.work_shape[:2]
        return np.ascontiguousarray(cv2.resize(frame, (W, H), interpolation=cv2.INTER_AREA))

    @property
    def surface_shape(self):
        return (self.work_shape[0] - self.h + 1, self.work_shape[1] - self.w + 1)

    @property
    def position(self):
        """The previous position (top-left) in input pixels."""
        return (self.x, self.y) if self.scale == 1.0 else (self.x / self.scale, self.y / self.scale)

    def set_position(self, x, y):
        """Set the previous position (input pixels) the gate compares with (to feed a fused estimate back)."""
        sh = self.surface_shape
        self.x = int(min(max(round(float(x) * self.scale), 0), sh[1] - 1))
        self.y = int(min(max(round(float(y) * self.scale), 0), sh[0] - 1))

    def _report(self, x, y, score, std, px, py, pmax, gated):
        if self.scale == 1.0:
            return ModalityStep(self.name, int(x), int(y), self.w, self.h, float(score), float(std), int(px),
                                int(py), float(pmax), bool(gated))
        s = self.scale
        return ModalityStep(self.name, x / s, y / s, self.box_w, self.box_h, float(score), float(std), px / s,
                            py / s, float(pmax), bool(gated))

    def _region(self):
        if self.search_radius is None:
            return None
        r = int(math.ceil(self.search_radius * self.scale))  # input pixels -> matching grid
        return (self.x - r, self.y - r, 2 * r + 1, 2 * r + 1)

    def _check(self, frame):
        frame = _as_image(frame, self.name)
        if frame.shape != self.frame_shape:
            raise ValueError(f"{self.name} frame has shape {frame.shape}; this tracker was started on "
                             f"{self.frame_shape}")
        if frame.dtype != self.template.dtype:
            if self.template.dtype != np.float32:
                raise ValueError(f"{self.name} frame has dtype {frame.dtype}; this tracker was started on "
                                 f"{self.template.dtype} frames")
            frame = frame.astype(np.float32)
        return frame if self.scale == 1.0 else self._resize(frame)

    def start(self, frame):
        """Frame-0 record: the initial position, with the score and spread measured there."""
        frame = self._check(frame)
        surface, st = self._whole_matcher().stats(frame)
        self.last_surface = surface
        self.frames_seen = 1
        return self._report(self.x, self.y, surface[self.y, self.x], st.std, int(st.x), int(st.y), st.max, False)

    def _decide(self, surface, px, py, pmax, std):
        gated = False
        x, y, score = int(px), int(py), float(pmax)
        if self.gate and self.frames_seen > 0 and math.hypot(x - self.x, y - self.y) > self.gate_distance:
            gated = True
            x, y = self.x, self.y
            score = float(surface[y, x])
        step = self._report(x, y, score, std, int(px), int(py), pmax, gated)
        self.x, self.y = x, y
        self.frames_seen += 1
        return step

    def replace_template(self, template):
        """Match with ``template`` (same shape and dtype as the current one) from the next frame on."""
        self.template = np.ascontiguousarray(template)
        if hasattr(self._matcher, "set_template"):  # keeps the matcher's work buffers
            self._stale = {None, *self._window_matchers}  # each is given the template when next used
        else:
            self._matcher = self._matcher_cls(self.template, self.work_shape)
            self._window_matchers = {}

    def _maybe_update(self, frame, step):
        if self.update == "fixed":
            return
        if self.update == "score" and (step.gated or step.score < self.update_threshold):
            return
        patch = frame[self.y:self.y + self.h, self.x:self.x + self.w]  # the kept box, matching grid
        if self.update_rate >= 1.0:
            new = patch.copy()
        else:
            mix = (1 - self.update_rate) * self.template.astype(np.float32) + self.update_rate * patch
            new = mix.astype(np.float32) if self.template.dtype == np.float32 else \
                np.round(mix).astype(self.template.dtype)
        self.replace_template(new)

    def match(self, frame, window=None):
        """The correlation surface of one frame (whole, or over a window of top-left positions),
        without the gate or any state change but ``last_surface``.

        Parameters
        ----------
        frame : ndarray
            One frame of this modality (input grid).
        window : (x0, y0, w, h), optional
            Top-left positions ``x0 <= x < x0 + w``, ``y0 <= y < y0 + h`` on the matching grid, inside
            :attr:`surface_shape`. Only the frame's part under them is correlated (the values are those
            of the whole surface there, to float32 rounding); matchers for a window shape are kept for
            the next frames.

        Returns
        -------
        (work, surface, SurfaceStats, (x0, y0))
            The frame as matched (resized at ``scale != 1``), the surface ``(h, w)`` (whole: ``(sh,
            sw)``) on the matching grid, its statistics (``max``, ``x``, ``y`` in the returned
            surface, ``mean``, ``std``) and the surface's offset on the matching grid.
        """
        work = self._check(frame)
        sh, sw = self.surface_shape
        if window is None or (window[2], window[3]) == (sw, sh):
            surface, st = self._whole_matcher().stats(work)
            self.last_surface = surface
            return work, surface, st, (0, 0)
        x0, y0, ww, wh = (int(v) for v in window)
        if not (0 <= x0 and 0 <= y0 and ww >= 1 and wh >= 1 and x0 + ww <= sw and y0 + wh <= sh):
            raise ValueError(f"window {window} leaves the {sw}x{sh} surface of {self.name}")
        crop = np.ascontiguousarray(work[y0:y0 + wh + self.h - 1, x0:x0 + ww + self.w - 1])
        matcher = self._window_matchers.get(crop.shape)
        if matcher is None:
            matcher = self._window_matchers[crop.shape] = self._matcher_cls(self.template, crop.shape)
        elif crop.shape in self._stale:
            matcher.set_template(self.template)
        self._stale.discard(crop.shape)
        surface, st = matcher.stats(crop)
        self.last_surface = surface
        return work, surface, st, (x0, y0)

    def step(self, frame):
        """Track one frame; returns its :class:`ModalityStep`."""
        frame = self._check(frame)
        surface, st = self._whole_matcher().stats(frame, region=self._region())
        self.last_surface = surface
        step = self._decide(surface, st.x, st.y, st.max, st.std)
        self._maybe_update(frame, step)
        return step

    @property
    def batchable(self):
        """Whether frames can be matched in batches (fixed template, whole-frame search)."""
        return self.update == "fixed" and self.search_radius is None

    def step_batch(self, frames):
        """Track a stack ``(T, H, W[, 3])`` of consecutive frames; same result as T calls of :meth:`step`.

        Only for :attr:`batchable` trackers (the surfaces do not depend on earlier estimates then);
        the gate is still applied frame by frame.
        """
        if not self.batchable:
            return [self.step(f) for f in frames]
        frames = np.asarray(frames)
        if frames.shape[1:] != self.frame_shape or frames.dtype != self.template.dtype or self.scale != 1.0:
            frames = np.stack([self._check(f) for f in frames])
        surfaces, st = self._whole_matcher().stats(np.ascontiguousarray(frames))
        out = []
        for t in range(surfaces.shape[0]):
            out.append(self._decide(surfaces[t], st.x[t], st.y[t], st.max[t], st.std[t]))
        self.last_surface = surfaces[-1]
        return out


#: Fusion rules of :class:`FusionTracker`: the paper's (docs/method.md §2.4) and the adaptive one
#: (:mod:`.adaptive`).
FUSION_RULES = ("paper", "adaptive")
_PAPER_ONLY = ("gate", "update", "update_threshold", "update_rate", "search_radius")


class FusionTracker:
    """Fusion of pixel-aligned template trackers (docs/method.md §2.4), for 1..N modalities.

    Parameters
    ----------
    frames : mapping name -> ndarray
        The first frame of every modality, ``(H, W, 3)`` RGB or ``(H, W)`` gray, all with the same
        ``(H, W)`` (resample acoustic maps onto the video grid first: :mod:`.alignment`).
    box : sequence of 4 numbers
        Initial ``x, y, w, h``.
    fusion : {"adaptive", "paper"}
        ``adaptive`` (default): confidence-aware weights, a motion prior, loss recovery, template
        care and, optionally, scale (:mod:`.adaptive`); ``paper``: the paper's weights ``sigma_i S_i``,
        per-modality gates and a fixed box (docs/method.md §2.4).
    fps : float, optional
        Adaptive rule: the video's frame rate (frames/s), which turns the rule's time constants into
        frames; overrides ``adaptive``'s ``fps`` (default 25 where neither gives it).
    feedback : bool
        Paper rule: feed the fused estimate back as every modality's previous position (default False).
    modality_options : mapping name -> dict, optional
        Options for one modality's tracker that override ``options``, e.g.
        ``{"acoustic": {"scale": 0.25}}`` (an acoustic map upsampled from 36 x 48 loses nothing when
        matched on a quarter-size grid, and costs ~1/16 of the full-size correlation).
    adaptive : AdaptiveParameters or mapping, optional
        Adaptive rule: its constants (:class:`~.adaptive.AdaptiveParameters`).
    levels : sequence of str, optional
        Adaptive rule: the modalities whose values are levels (acoustic power, vibration amplitude),
        judged against their noise floor. Default: every gray modality not named ``visible``.
    **options
        Passed to every :class:`TemplateTracker`: ``scale``, ``matcher``; paper rule also ``gate``,
        ``update``, ``update_threshold``, ``update_rate``, ``search_radius``.
    """

    def __init__(self, frames: Mapping, box, *, fusion="adaptive", feedback=False, modality_options=None,
                 adaptive=None, levels=None, fps=None, **options):
        if fusion not in FUSION_RULES:
            raise ValueError(f"fusion must be one of {', '.join(FUSION_RULES)}; got {fusion!r}")
        self.fusion = fusion
        if fusion == "adaptive":
            bad = sorted(k for k in (*options, *(k for o in (modality_options or {}).values() for k in o))
                         if k in _PAPER_ONLY)
            if bad or feedback:
                raise ValueError(f"options {', '.join(bad or ['feedback'])} belong to the paper's rule "
                                 "(fusion='paper'); the adaptive rule has its own gate, search and template care")
            options = {**options, "gate": False}
        elif adaptive is not None or levels is not None or fps is not None:
            raise ValueError("adaptive=, levels= and fps= are options of fusion='adaptive'")
        if not isinstance(frames, Mapping) or not frames:
            raise ValueError("frames must be a non-empty mapping modality name -> first frame")
        shapes = {name: np.shape(f)[:2] for name, f in frames.items()}
        if len(set(shapes.values())) != 1:
            raise InputError("modalities must share one pixel grid; got "
                             + ", ".join(f"{n} {s[1]}x{s[0]}" for n, s in shapes.items())
                             + " (resample them onto the video grid first)")
        self.names = list(frames)
        modality_options = dict(modality_options or {})
        unknown = sorted(set(modality_options) - set(self.names))
        if unknown:
            raise ValueError(f"modality_options names {unknown}, which are not among the modalities {self.names}")
        self.trackers = [TemplateTracker(frames[n], box, name=n, **{**options, **modality_options.get(n, {})})
                         for n in self.names]
        t0 = self.trackers[0]
        self.w, self.h = t0.box_w, t0.box_h
        self.feedback = bool(feedback)
        self.frame_index = -1
        self.rule = None
        if fusion == "adaptive":
            from vibrotrack.pipeline.fusion.adaptive import AdaptiveFusion, AdaptiveParameters

            params = adaptive if isinstance(adaptive, AdaptiveParameters) else AdaptiveParameters(**(adaptive or {}))
            if fps is not None:
                params = dataclasses.replace(params, fps=fps)
            if levels is None:
                levels = [n for n in self.names if n != "visible" and np.ndim(frames[n]) == 2]
            unknown = sorted(set(levels) - set(self.names))
            if unknown:
                raise ValueError(f"levels names {unknown}, which are not among the modalities {self.names}")
            self.rule = AdaptiveFusion(self.trackers, [n in levels for n in self.names], params)

    @property
    def batchable(self):
        return self.rule is None and not self.feedback and all(t.batchable for t in self.trackers)

    def _frames(self, frames):
        missing = [n for n in self.names if n not in frames]
        if missing:
            raise ValueError(f"missing modalities {missing}; this tracker fuses {self.names}")
        return [frames[n] for n in self.names]

    def _fuse(self, steps):
        weights = fusion_weights([s.std for s in steps], [s.score for s in steps])
        x = float(sum(w * s.x for w, s in zip(weights, steps)))
        y = float(sum(w * s.y for w, s in zip(weights, steps)))
        self.frame_index += 1
        if self.feedback:
            for t in self.trackers:
                t.set_position(x, y)
        return FusionStep(self.frame_index, np.array([x, y, self.w, self.h], dtype=np.float64), weights, steps)

    def _adaptive_step(self, result):
        per, weights, expl = result
        steps = []
        for (info, terms), t in zip(per, self.trackers):
            terms = {**terms, "confidence": float(np.prod([terms[k] for k in terms])), "z": info["z"],
                     "snr_db": info["snr_db"], "innovation": info["innovation"]}
            px, py, ps = info["peak"]
            steps.append(ModalityStep(t.name, info["x"], info["y"], t.box_w, t.box_h, info["score"], info["std"],
                                      px, py, ps, not info["measured"], terms))
        box = self.rule.box() if self.frame_index > 0 else \
            np.array([*self.trackers[0].box_full[:2], self.w, self.h], dtype=np.float64)
        expl = {**expl, "rival": self.trackers[expl["rival"]].name if expl["rival"] >= 0 else ""}
        return FusionStep(self.frame_index, box, np.asarray(weights, np.float64), steps, expl["prediction"], expl)

    def start(self, frames):
        """Frame 0: the initial box (weights from the surfaces measured there)."""
        if self.rule is not None:
            self.frame_index = 0
            return self._adaptive_step(self.rule.start(self._frames(frames)))
        steps = [t.start(f) for t, f in zip(self.trackers, self._frames(frames))]
        weights = fusion_weights([s.std for s in steps], [s.score for s in steps])
        self.frame_index = 0
        t0 = self.trackers[0]
        x0, y0 = t0.box_full[:2]
        return FusionStep(0, np.array([x0, y0, self.w, self.h], dtype=np.float64), weights, steps)

    def step(self, frames):
        """Track one frame (mapping name -> frame); returns its :class:`FusionStep`."""
        if self.rule is not None:
            self.frame_index += 1
            return self._adaptive_step(self.rule.step(self._frames(frames)))
        return self._fuse([t.step(f) for t, f in zip(self.trackers, self._frames(frames))])

    def step_batch(self, frames):
        """Track stacks (mapping name -> ``(T, ...)``); same result as T calls of :meth:`step`."""
        stacks = self._frames(frames)
        n = {len(s) for s in stacks}
        if len(n) != 1:
            raise ValueError(f"modality stacks must have the same length; got {sorted(n)}")
        if not self.batchable:
            T = n.pop()
            return [self.step({nm: s[t] for nm, s in zip(self.names, stacks)}) for t in range(T)]
        per = [t.step_batch(s) for t, s in zip(self.trackers, stacks)]
        return [self._fuse(list(steps)) for steps in zip(*per)]
