"""Fusion tracking of one sequence into an output folder: what ``vibrotrack track`` writes.

>>> res = track_to_folder("visible.npy", "out", init=(6, 12, 10, 8), audio="acoustic.npy",
...                       groundtruth="groundtruth.txt")                          # doctest: +SKIP
>>> res.frames, res.report["metrics"]["rspev"]

Writes into ``out``:

* ``boxes.txt`` — the tracker's box per tracked frame, OTB style (``x,y,w,h``, one line per frame from
  ``start``; the first line is the initial box);
* ``frames.csv`` — per frame (``frame`` counts from the video's first frame): ``frame, time, x, y, w,
  h, score`` (the tracker's box: for ``fusion`` the fused box, and the weighted score) and, for the
  fusion tracker, per modality ``M``: ``M_x, M_y, M_w, M_h`` (its kept box), ``M_score`` (score at
  that box), ``M_peak_x, M_peak_y, M_peak_score`` (the raw peak), ``M_std`` (spread of its whole
  surface), ``M_gated`` (paper rule: 1 where the chaotic-movement gate fired; adaptive rule: 1 where
  no candidate of M passed the innovation gate) and ``M_weight`` (its fusion weight). The adaptive
  rule adds why: ``mode`` (``initial``, ``fused``, ``winner``, ``coast``, ``reacquired``, ``reseeded``),
  ``prediction_x, prediction_y`` (the motion model's predicted top-left corner), ``position_std``
  (its uncertainty, px), ``box_scale``, ``rival`` and ``rival_evidence`` (the modality whose own track
  is tested against the fused one, and the share of the evidence it needs to take over the track
  that it has gathered: 0 to 1; empty and 0 when none), and per modality the confidence terms ``M_level,
  M_sharpness, M_ambiguity, M_motion, M_reliability`` (each in [0, 1]), their product
  ``M_confidence``, the peak height ``M_z`` (in surface standard deviations), the level contrast
  ``M_snr_db`` (level maps; empty for the video) and ``M_innovation`` (squared Mahalanobis distance
  to the prediction) — docs/method.md §2.7;
* ``metrics.json`` with ground truth: RSPEV, PV, RV, FMV, IoU means, OTB success AUC and precision at
  20 px, for the tracker, each fused modality tracked alone, and every ``compare`` tracker;
* ``boxes_NAME.txt`` for every ``compare`` tracker;
* with ``figures``: ``error_per_frame.png``, ``fmv_per_frame.png``, ``success.png``,
  ``precision.png`` (with ground truth) and ``weights.png`` (fusion);
* with ``video``: ``overlay.mp4`` (fused box red, visible blue, acoustic yellow, truth green, the
  acoustic map blended in).

Every parameter and input is checked and the video writer opened before ``out`` is touched; the
files are written into ``out/.partial/`` and moved into place at the end
(:class:`~vibrotrack.pipeline.io.outputs.OutputFolder`): a run that fails or is killed leaves the
earlier result untouched, a second run on the same ``out`` is refused while the first holds it, and
files of an earlier run this one does not write (figures, ``boxes_NAME.txt``) are removed.
"""

from __future__ import annotations

import csv
import json
import os
import time
import warnings
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from vibrotrack.pipeline.errors import InputError
from vibrotrack.pipeline.io.cfa import BAYER_PATTERNS
from vibrotrack.pipeline.parameters import (Parameter, band_choice, box, flag, integer, names, number, text,
                                            texts)

__all__ = ["TRACK_PARAMETERS", "TRACK_OUTPUTS", "ADAPTIVE_MODALITY_COLUMNS", "TrackResult", "track_to_folder",
           "write_frames_csv"]

#: Every file :func:`track_to_folder` can write into its output folder (patterns).
TRACK_OUTPUTS = ("boxes.txt", "frames.csv", "metrics.json", "boxes_*.txt", "overlay.mp4", "weights.png",
                 "error_per_frame.png", "fmv_per_frame.png", "success.png", "precision.png")

#: The keyword parameters of :func:`track_to_folder` that a command line or a manifest sets.
TRACK_PARAMETERS = {p.name: p for p in [
    Parameter("audio", text, None, "acoustic maps: .npy/.npz (T,h,w[,bands]), video/folder of maps, or an IIT "
                                   "dataset folder (Data_%d.mat)"),
    Parameter("vibration", texts, (), "a vibration map stream (G/K or V of `vibrotrack locate`) or any gray stream; "
                                      "repeatable", repeated=True),
    Parameter("vibration_f0", number, None, "compute a vibration map modality from the visible video itself "
                                            "(high-frame-rate video): centre of the pass band, Hz"),
    Parameter("vibration_hw", number, None, "half-width of that pass band, Hz"),
    Parameter("vibration_map", text, "ratio", "which localiser map is the modality (default ratio = G/K)",
              choices=("ratio", "G", "K", "V")),
    Parameter("init", box, None, "initial box x,y,w,h (top-left corner, size) in frame START", required=True),
    Parameter("groundtruth", text, None, "OTB groundtruth.txt (x,y,w,h per frame, commas or whitespace)"),
    Parameter("tracker", text, "fusion", "fusion (default), vtm, vpf, mil, camshift, or an OpenCV contrib tracker "
                                         "where installed (kcf, csrt, ...)"),
    Parameter("compare", names, (), "comma-separated trackers to run on the same frames as well"),
    Parameter("modalities", names, None,
              "comma-separated modalities the fusion uses (default: all given: visible,acoustic,vibration)"),
    Parameter("fusion", text, "adaptive", "fusion rule: adaptive (default: confidence-aware weights, motion prior, "
                                          "loss recovery, template care) or paper (the fusion paper's rule, "
                                          "bit for bit)", choices=("adaptive", "paper")),
    Parameter("video", flag, False, "write overlay.mp4 with the boxes"),
    Parameter("figures", flag, False, "write the figures (PNG)"),
    Parameter("start", integer, 0, "first tracked frame (the template's frame; init and the ground truth's line "
                                   "START refer to it); default 0"),
    Parameter("frames", integer, None, "track only N frames"),
    Parameter("fps", number, None, "visible frame rate (overrides the container's)"),
    Parameter("bayer", text, None, "Bayer pattern of a raw colour MRAW visible video whose header has none",
              choices=BAYER_PATTERNS),
    Parameter("audio_fps", number, None, "acoustic frame rate (e.g. 12)"),
    Parameter("vibration_fps", number, None, "frame rate of the vibration streams"),
    Parameter("audio_key", text, None, ".npz array name, or IIT variable Beam/MFCC"),
    Parameter("audio_bands", band_choice, None, "'sum' or a band index for (T,h,w,bands) maps"),
    Parameter("audio_flip", text, None,
              "flip the maps (default: both for the IIT layout, whose maps are mirrored; else none)",
              choices=("none", "lr", "ud", "both")),
    Parameter("time_interp", text, "linear", "how maps are resampled onto video frame times (default linear)",
              choices=("linear", "nearest", "previous")),
    Parameter("stretch", flag, False, "accept maps whose aspect ratio differs from the video's"),
    Parameter("gate", flag, True, "the chaotic-movement gate (paper rule and vtm)"),
    Parameter("template_update", text, "fixed", "template policy of the paper rule and vtm (default fixed: the "
                                                "first frame's box, as in the paper)", choices=("fixed", "always", "score")),
    Parameter("update_threshold", number, 0.8, "score for template_update score"),
    Parameter("update_rate", number, 1.0, "template blend rate in (0, 1]"),
    Parameter("feedback", flag, False, "paper rule: feed the fused estimate back to every modality's gate"),
    Parameter("search_radius", integer, None,
              "paper rule and vtm: look for the peak only within this many px of the previous "
              "position (default: whole frame)"),
    Parameter("scale", number, 1.0, "match on frames resized by this factor in (0, 1] (faster; positions in steps "
                                    "of 1/scale px); default 1: full resolution"),
    Parameter("audio_scale", number, None, "match the acoustic modality on maps resized by this factor (default: "
                                           "scale); acoustic maps are coarse, so e.g. 0.25 loses little and saves "
                                           "most of its cost"),
    Parameter("particles", integer, 200, "vpf: number of particles"),
    Parameter("seed", integer, 0, "vpf: random seed"),
    Parameter("chunk", integer, 32, "frames matched per batch"),
]}


@dataclass
class TrackResult:
    """What :func:`track_to_folder` wrote.

    Attributes
    ----------
    out : str
        The output folder.
    paths : dict name -> str
        ``boxes``, ``frames``, where written ``metrics``, ``video``, ``figures`` (a list) and
        ``boxes_NAME`` per compared tracker.
    report : dict
        ``tracker``, ``frames``, ``seconds``, ``frames_per_second``, ``modalities``, ``init``,
        ``start``, for the fusion tracker its rule ``fusion`` and, with ground truth, ``metrics`` (the tracker's) and ``others`` (the
        content of ``metrics.json``).
    boxes : dict name -> ndarray (T, 4)
        Boxes of the tracker, each fused modality alone (``"M alone"``) and each compared tracker.
    """

    out: str
    paths: dict
    report: dict
    boxes: dict = field(repr=False, default_factory=dict)

    @property
    def frames(self):
        """Frames tracked (from ``start``, the first one included)."""
        return int(self.report["frames"])


#: Per-modality columns of an adaptive fusion's ``frames.csv`` beyond the paper rule's: the confidence
#: terms (:data:`~vibrotrack.pipeline.fusion.adaptive.TERMS`), their product, and the raw numbers
#: behind them.
ADAPTIVE_MODALITY_COLUMNS = ("level", "sharpness", "ambiguity", "motion", "reliability", "confidence", "z",
                             "snr_db", "innovation")


def _number(v, spec):
    """``v`` formatted, or empty where it is None or NaN (a term that does not apply)."""
    return "" if v is None or (isinstance(v, float) and not np.isfinite(v)) else format(v, spec)


def write_frames_csv(path, steps, times, fused, start=0):
    """Write ``frames.csv`` (see the module docstring) for a tracker's steps.

    Parameters
    ----------
    path : str or path
    steps : list of steps
        One per tracked frame; ``FusionStep`` when ``fused`` (its modalities get columns).
    times : ndarray (T,)
        Frame times in seconds (NaN: unknown, written empty).
    fused : bool
    start : int
        Frame number of ``steps[0]``.
    """
    cols = ["frame", "time", "x", "y", "w", "h", "score"]
    modality_names = [m.name for m in steps[0].modalities] if fused else []
    adaptive = fused and steps[0].explanation is not None
    if adaptive:
        cols += ["mode", "prediction_x", "prediction_y", "position_std", "box_scale", "rival", "rival_evidence"]
    for m in modality_names:
        cols += [f"{m}_{c}" for c in ("x", "y", "w", "h", "score", "peak_x", "peak_y", "peak_score", "std",
                                       "gated", "weight")]
        if adaptive:
            cols += [f"{m}_{c}" for c in ADAPTIVE_MODALITY_COLUMNS]
    with open(path, "w", newline="") as f:
        wr = csv.writer(f)
        wr.writerow(cols)
        for i, s in enumerate(steps):
            t = times[i] if i < len(times) and np.isfinite(times[i]) else ""
            row = [start + i, f"{t:.6f}" if t != "" else "", *(f"{v:.3f}" for v in s.box), f"{s.score:.6f}"]
            if adaptive:
                e = s.explanation
                row += [e["mode"], f"{s.prediction[0]:.3f}", f"{s.prediction[1]:.3f}", f"{e['position_std']:.3f}",
                        f"{e['scale']:.4f}", e["rival"], f"{e['rival_evidence']:.3f}"]
            if fused:
                for m, w in zip(s.modalities, s.weights):
                    row += [f"{m.x:g}", f"{m.y:g}", m.w, m.h, f"{m.score:.6f}", f"{m.peak_x:g}", f"{m.peak_y:g}",
                            f"{m.peak_score:.6f}", f"{m.std:.6f}", int(m.gated), f"{w:.6f}"]
                    if adaptive:
                        row += [_number(m.terms[c], ".4f" if c not in ("snr_db", "innovation", "z") else ".3f")
                                for c in ADAPTIVE_MODALITY_COLUMNS]
            wr.writerow(row)


def _tracker_names(tracker, compare):
    """The primary tracker then the compared ones, lower case, each available here."""
    from vibrotrack.pipeline.fusion.baselines import TRACKERS, available_trackers

    chosen = [str(tracker).lower()] + [c.lower() for c in names(compare)]
    for nm in chosen:
        if nm not in TRACKERS or nm not in available_trackers():
            raise InputError(f"unknown or unavailable tracker {nm!r}; "
                             f"available here: {', '.join(available_trackers())}")
    return chosen


def _check_counts(frames, start, chunk):
    if frames is not None and frames < 1:
        raise InputError(f"frames must be >= 1; got {frames}")
    if start < 0:
        raise InputError(f"start must be >= 0; got {start}")
    if chunk < 1:
        raise InputError(f"chunk must be >= 1; got {chunk}")


def _open_visible(visible, fps, bayer):
    """The visible source (RGB) with a known length: a container that does not say how long it is
    is decoded whole."""
    from vibrotrack.pipeline.io.sources import open_source

    src = open_source(visible, fps=fps, gray=False, bayer=bayer)
    if src.n_frames is None:
        frames = src.read()
        fps = src.fps
        src.close()
        src = open_source(frames, fps=fps, gray=False)
    return src


def _aligned_streams(visible, src, n, arch, *, bayer, audio, audio_fps, audio_key, audio_bands, audio_flip,
                     vibration, vibration_fps, vibration_f0, vibration_hw, vibration_map, time_interp, stretch):
    """Map streams (name -> AlignedStream) on the visible video's frames ``0 .. n - 1``."""
    from vibrotrack.pipeline.fusion.alignment import AlignedStream
    from vibrotrack.pipeline.io.maps import load_maps

    shape = tuple(src.frame_shape[:2])
    aligned = {}
    if audio:
        bands = None if audio_bands is None else band_choice(audio_bands)
        stream = load_maps(audio, fps=audio_fps, key=audio_key, bands=bands, flip=audio_flip)
        aligned["acoustic"] = AlignedStream(stream, shape, n, src.fps, interp=time_interp, stretch=stretch,
                                            name="acoustic")
    for i, path in enumerate(texts(vibration)):
        nm = "vibration" if i == 0 else f"vibration{i + 1}"
        stream = load_maps(path, fps=vibration_fps)
        aligned[nm] = AlignedStream(stream, shape, n, src.fps, interp=time_interp, stretch=stretch, name=nm)
    if vibration_f0 is not None or vibration_hw is not None:
        from vibrotrack import kernels
        from vibrotrack.pipeline.fusion.alignment import vibration_maps
        from vibrotrack.pipeline.io.sources import open_source
        from vibrotrack.pipeline.vibration.localizer import VibrationLocalizer

        if vibration_f0 is None or vibration_hw is None:
            raise InputError("vibration_f0 and vibration_hw go together")
        if not src.fps:
            raise InputError("the vibration map needs the visible video's frame rate: give fps")
        loc = VibrationLocalizer(src.fps, vibration_f0, vibration_hw)
        kernels.init(arch)
        with open_source(visible, fps=src.fps, gray=True, bayer=bayer) as gsrc:
            stream = vibration_maps(gsrc, loc, which=vibration_map, n_frames=n)
        nm = "vibration" if "vibration" not in aligned else "vibration_hfr"
        aligned[nm] = AlignedStream(stream, shape, n, src.fps, interp=time_interp, name=nm)
    return aligned


def _fused_modalities(modalities, available):
    if modalities is None:
        return list(available)
    fuse = names(modalities)
    bad = [m for m in fuse if m not in available]
    if bad or not fuse:
        raise InputError(f"modalities {','.join(fuse) or modalities!r}: the modalities given are "
                         f"{', '.join(available)}")
    return fuse


def _ground_truth(groundtruth, n, start):
    """The ground-truth boxes of frames ``start .. n - 1`` (``None`` without a file)."""
    from vibrotrack.pipeline.io.boxes import read_boxes

    if not groundtruth:
        return None
    gt = read_boxes(groundtruth)
    if gt.shape[0] < n:
        raise InputError(f"{groundtruth}: {gt.shape[0]} boxes for {n} frames; the ground truth must "
                         "have one box per frame (or track fewer frames)")
    return gt[start:n]


#: Options of the paper's fusion rule (and of ``vtm``, but ``feedback``) with their defaults; the
#: adaptive rule has its own gate, search and template care.
_PAPER_RULE_DEFAULTS = {k: TRACK_PARAMETERS[k].default for k in ("gate", "template_update", "update_threshold",
                                                                 "update_rate", "feedback", "search_radius")}


def _check_rule_options(fusion, chosen, given):
    """Under the adaptive rule, a paper-rule option set to other than its default must have a tracker
    that uses it (``vtm``; ``feedback`` only the paper rule): never silently ignored."""
    if fusion != "adaptive" or "fusion" not in chosen:
        return
    unused = [k for k, d in _PAPER_RULE_DEFAULTS.items() if given[k] != d and (k == "feedback" or "vtm" not in chosen)]
    if unused:
        raise InputError(f"{', '.join(unused)}: option{'s' if len(unused) > 1 else ''} of the paper's fusion rule "
                         "(fusion paper); the adaptive rule has its own gate, search and template care")


def _tracker_factories(chosen, init_box, fuse, matching, audio_scale, has_audio, vpf, fusion, fps):
    """name -> (factory(first_frames) -> tracker, the modalities it uses)."""
    from vibrotrack.pipeline.fusion.baselines import make_tracker

    out = {}
    for nm in chosen:
        if nm in ("fusion", "vtm"):
            opts = dict(matching)
            if nm == "fusion":
                if fusion == "adaptive":
                    opts = {"fusion": "adaptive", "fps": fps, "scale": matching["scale"]}
                else:
                    opts["fusion"] = "paper"
                if audio_scale is not None and has_audio:
                    opts["modality_options"] = {"acoustic": {"scale": audio_scale}}
            else:
                opts.pop("feedback")
        elif nm == "vpf":
            opts = dict(vpf)
        else:
            opts = {}
        uses = fuse if nm == "fusion" else ["visible"]
        out[nm] = (lambda f, nm=nm, opts=opts: make_tracker(nm, f, init_box, **opts), uses)
    return out


def _overlay(path, fps, shape, primary, gt, start):
    """The overlay video writer and the ``on_frame`` callback that draws every tracker's box."""
    from vibrotrack.pipeline.fusion.figures import OverlayWriter
    from vibrotrack.pipeline.fusion.trackers import FusionStep

    writer = OverlayWriter(path, fps, shape)

    def on_frame(i, frames, steps):
        s = steps[primary]
        drawn = {}
        if gt is not None:
            drawn["groundtruth"] = gt[i - start]
        if isinstance(s, FusionStep):
            for m in s.modalities:
                drawn[m.name] = m.box
        for nm, other in steps.items():
            if nm != primary:
                drawn[nm] = other.box
        drawn["fused" if isinstance(s, FusionStep) else primary] = s.box
        writer.write(frames["visible"], drawn, heat=frames.get("acoustic"), label=f"{primary} frame {i}")

    return writer, on_frame


def _all_boxes(chosen, steps, fused):
    """Boxes per tracker, and per fused modality alone when more than one is fused."""
    primary, main = chosen[0], steps[chosen[0]]
    out = {primary: np.stack([s.box for s in main])}
    if fused and len(main[0].modalities) > 1:
        for j, m in enumerate(main[0].modalities):
            out[f"{m.name} alone"] = np.stack([s.modalities[j].box for s in main])
    for nm in chosen[1:]:
        out[nm] = np.stack([s.box for s in steps[nm]])
    return out


def _write_figures(out, main, fused, metrics):
    from vibrotrack.pipeline.fusion import figures as ft

    written = []
    if fused:
        terms = modes = rival = None
        if main[0].explanation is not None:
            from vibrotrack.pipeline.fusion.adaptive import weight_terms

            terms, modes = weight_terms(main), [s.explanation["mode"] for s in main]
            rival = [s.explanation["rival_evidence"] for s in main]
        written.append(ft.plot_weights(np.stack([s.weights for s in main]), [m.name for m in main[0].modalities],
                                       out / "weights.png", terms=terms, modes=modes, rival=rival))
    if metrics:
        written.append(ft.plot_error_per_frame({nm: m.rspev for nm, m in metrics.items()}, out / "error_per_frame.png"))
        written.append(ft.plot_fmv_per_frame({nm: m.fmv for nm, m in metrics.items()}, out / "fmv_per_frame.png"))
        written.append(ft.plot_success(metrics, out / "success.png"))
        written.append(ft.plot_precision(metrics, out / "precision.png"))
    return [str(p) for p in written]


def _write_results(folder, paths, chosen, steps, times, start, gt, figures, init_box, fuse, elapsed):
    """Boxes, ``frames.csv``, metrics and figures into ``folder``'s staging folder; ``paths`` gets
    their final paths. Returns the report and the boxes per tracker."""
    from vibrotrack.pipeline.fusion.metrics import box_metrics
    from vibrotrack.pipeline.fusion.trackers import FusionStep
    from vibrotrack.pipeline.io.boxes import write_boxes
    from vibrotrack.pipeline.io.outputs import write_errors_named

    primary = chosen[0]
    main = steps[primary]
    fused = isinstance(main[0], FusionStep)
    boxes = _all_boxes(chosen, steps, fused)
    written = {"boxes": "boxes.txt", "frames": "frames.csv", **{f"boxes_{nm}": f"boxes_{nm}.txt" for nm in chosen[1:]}}
    with write_errors_named(folder.path("boxes.txt")):
        write_boxes(folder.path("boxes.txt"), boxes[primary])
    with write_errors_named(folder.path("frames.csv")):
        write_frames_csv(folder.path("frames.csv"), main, times, fused, start)
    for nm in chosen[1:]:
        with write_errors_named(folder.path(f"boxes_{nm}.txt")):
            write_boxes(folder.path(f"boxes_{nm}.txt"), boxes[nm])
    report = {"tracker": primary, "frames": len(main), "seconds": elapsed,
              "frames_per_second": len(main) / elapsed if elapsed > 0 else None,
              "modalities": fuse if primary == "fusion" else ["visible"], "init": init_box, "start": start}
    if primary == "fusion":
        report["fusion"] = "adaptive" if main[0].explanation is not None else "paper"
    metrics = {}
    if gt is not None:
        metrics = {nm: box_metrics(b, gt) for nm, b in boxes.items()}
        report["metrics"] = metrics[primary].summary()
        report["others"] = {nm: m.summary() for nm, m in metrics.items() if nm != primary}
        written["metrics"] = "metrics.json"
        with write_errors_named(folder.path("metrics.json")):
            Path(folder.path("metrics.json")).write_text(json.dumps(report, indent=2))
    paths.update({k: folder.final(v) for k, v in written.items()})
    if figures:
        paths["figures"] = [folder.final(Path(p).name)
                            for p in _write_figures(Path(folder.staging), main, fused, metrics)]
    return report, boxes


def track_to_folder(visible, out, *, init, audio=None, vibration=(), vibration_f0=None, vibration_hw=None,
                    vibration_map="ratio", groundtruth=None, tracker="fusion", compare=(), modalities=None,
                    fusion="adaptive", video=False, figures=False, start=0, frames=None, fps=None, bayer=None, audio_fps=None,
                    vibration_fps=None, audio_key=None, audio_bands=None, audio_flip=None, time_interp="linear",
                    stretch=False, gate=True,
                    template_update="fixed", update_threshold=0.8, update_rate=1.0, feedback=False,
                    search_radius=None, scale=1.0, audio_scale=None, particles=200, seed=0, chunk=32, arch=None):
    """Track a target from ``init`` through ``visible`` (and map streams) and write ``out`` (module docstring).

    Parameters
    ----------
    visible : str, path, ndarray (T, H, W, 3) or Source
        The visible video.
    out : str or path
        Output folder, created if missing.
    init : (x, y, w, h) or str
        Initial box in frame ``start`` (top-left corner and size; ``"x,y,w,h"`` works too).
    audio, audio_fps, audio_key, audio_bands, audio_flip
        Acoustic maps (:func:`~vibrotrack.pipeline.io.maps.load_maps`) and how to read them.
    vibration : list of str
        Vibration map streams (or any gray streams), one modality each, at ``vibration_fps``.
    vibration_f0, vibration_hw, vibration_map
        A vibration modality computed from the visible video itself (band centre and half-width, Hz;
        which localiser map).
    groundtruth : str, optional
        OTB box file, one box per frame: enables ``metrics.json`` and the metric figures.
    tracker : str
        ``fusion``, ``vtm``, ``vpf``, ``mil``, ``camshift`` or an available OpenCV contrib tracker.
    compare : list of str or str
        Trackers run on the same frames as well.
    modalities : list of str or str, optional
        What the fusion uses (default every stream given, and visible).
    fusion : {"adaptive", "paper"}
        The fusion rule (:class:`~vibrotrack.pipeline.fusion.trackers.FusionTracker`): ``adaptive``
        (default; its time constants follow the video's frame rate) or the paper's.
    video, figures : bool
        Write ``overlay.mp4`` / the figures.
    start, frames : int
        Track from frame ``start``, at most ``frames`` frames.
    fps : float, optional
        Visible frame rate (overrides the container's).
    bayer : {"RGGB", "BGGR", "GRBG", "GBRG"}, optional
        Mosaic pattern of a raw colour MRAW visible video whose header lacks it.
    time_interp, stretch
        How map streams are resampled onto the video's frames
        (:class:`~vibrotrack.pipeline.fusion.alignment.AlignedStream`).
    gate, template_update, update_threshold, update_rate, feedback, search_radius
        Template-matching options of the paper's fusion rule and of ``vtm`` (``feedback``: the paper
        rule only); under ``fusion="adaptive"`` one set to other than its default is an error unless
        ``vtm`` runs too.
    scale
        Matching on resized frames, for ``fusion`` and ``vtm``.
    audio_scale : float, optional
        ``scale`` of the acoustic modality (default ``scale``).
    particles, seed : int
        ``vpf`` options.
    chunk : int
        Frames matched per batch.
    arch : str, optional
        Taichi backend for ``fusion`` / ``vtm`` and the vibration map.

    Returns
    -------
    TrackResult

    Raises
    ------
    InputError
        Bad input or parameters, before the output folder is written; ``out`` held by another run.
    """
    from vibrotrack import kernels
    from vibrotrack.pipeline.fusion.run import track_streams
    from vibrotrack.pipeline.fusion.trackers import FUSION_RULES, check_box
    from vibrotrack.pipeline.io.outputs import OutputFolder

    init_box = box(init)
    chosen = _tracker_names(tracker, compare)
    _check_counts(frames, start, chunk)
    if fusion not in FUSION_RULES:
        raise InputError(f"fusion must be one of {', '.join(FUSION_RULES)}; got {fusion!r}")
    _check_rule_options(fusion, chosen, dict(gate=gate, template_update=template_update,
                                             update_threshold=update_threshold, update_rate=update_rate,
                                             feedback=feedback, search_radius=search_radius))
    if any(nm in ("fusion", "vtm") for nm in chosen):
        kernels.init(arch)
    out = Path(out)
    primary = chosen[0]

    src = _open_visible(visible, fps, bayer)
    try:
        n = int(src.n_frames)
        start = int(start)
        if start >= n:
            raise InputError(f"start {start} is past the last frame of {visible} ({n} frames)")
        if frames is not None:
            n = min(n, start + frames)
        H, W = src.frame_shape[:2]
        init_box = list(check_box(init_box, (H, W), name="init box"))
        aligned = _aligned_streams(
            visible, src, n, arch, bayer=bayer, audio=audio, audio_fps=audio_fps, audio_key=audio_key,
            audio_bands=audio_bands, audio_flip=audio_flip, vibration=vibration, vibration_fps=vibration_fps,
            vibration_f0=vibration_f0, vibration_hw=vibration_hw, vibration_map=vibration_map,
            time_interp=time_interp, stretch=stretch)
        fuse = _fused_modalities(modalities, ["visible", *aligned])
        gt = _ground_truth(groundtruth, n, start)
        matching = dict(gate=gate, update=template_update, update_threshold=update_threshold,
                        update_rate=update_rate, search_radius=search_radius, scale=scale, feedback=feedback)
        rule_fps = src.fps
        if fusion == "adaptive" and primary == "fusion" and not (rule_fps and rule_fps > 0):
            rule_fps = 25.0
            warnings.warn(f"{visible}: frame rate unknown; the adaptive fusion assumes 25 frames/s for its "
                          "time constants (give fps)", UserWarning, stacklevel=2)
        trackers = _tracker_factories(chosen, init_box, fuse, matching, audio_scale, bool(audio),
                                      dict(n_particles=particles, seed=seed), fusion, rule_fps)

        if video and not (src.fps and src.fps > 0):
            raise InputError(f"{visible}: the overlay video needs the visible frame rate: give fps")
        with OutputFolder(out, TRACK_OUTPUTS) as folder:
            stage = Path(folder.staging)
            paths = {}
            writer = on_frame = None
            if video:
                writer, on_frame = _overlay(stage / "overlay.mp4", src.fps, (H, W), primary, gt, start)
            t0 = time.perf_counter()
            try:
                steps, times = track_streams(src, aligned, init_box, trackers, n, chunk=chunk, on_frame=on_frame,
                                             start=start)
            finally:
                if writer is not None:
                    writer.close()
            elapsed = time.perf_counter() - t0
            if writer is not None:
                paths["video"] = folder.final("overlay.mp4")
            report, boxes = _write_results(folder, paths, chosen, steps, times, start, gt, figures, init_box, fuse,
                                           elapsed)
            folder.commit()
    finally:
        src.close()
    return TrackResult(os.fspath(out), paths, report, boxes)
