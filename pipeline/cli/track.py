"""``vibrotrack track``: audio-visual fusion tracking (docs/method.md §2) and its baselines.

::

    vibrotrack track --visible V [--audio A] [--vibration M ...] --init x,y,w,h [--groundtruth G]
                     [--tracker fusion|vtm|vpf|mil|camshift|...] [--compare vtm,vpf,...] [--arch ARCH]
                     --out DIR [--video] [--figures]

Writes into ``DIR``:

* ``boxes.txt`` — the tracker's box per tracked frame, OTB style (``x,y,w,h``, one line per frame from
  ``--start``, default 0; the first line is the initial box);
* ``frames.csv`` — per frame (``frame`` counts from the video's first frame): ``frame, time, x, y, w,
  h, score`` (the tracker's box: for ``fusion`` the fused box, and the weighted score) and, for the
  fusion tracker, per modality ``M``: ``M_x, M_y, M_w, M_h`` (its kept
  box), ``M_score`` (score at that box), ``M_peak_x, M_peak_y, M_peak_score`` (the raw peak),
  ``M_std`` (spread of its whole surface), ``M_gated`` (1 where the chaotic-movement gate fired) and
  ``M_weight`` (its fusion weight);
* ``metrics.json`` with ground truth: RSPEV, PV, RV, FMV, IoU means, OTB success AUC and precision at
  20 px, for the tracker, each fused modality tracked alone, and every ``--compare`` tracker;
* ``boxes_NAME.txt`` for every ``--compare`` tracker;
* with ``--figures``: ``error_per_frame.png``, ``fmv_per_frame.png``, ``success.png``,
  ``precision.png`` (with ground truth) and ``weights.png`` (fusion);
* with ``--video``: ``overlay.mp4`` (fused box red, visible blue, acoustic yellow, truth green, the
  acoustic map blended in).
"""

from __future__ import annotations

import csv
import json
import time
from pathlib import Path

import numpy as np

from vibrotrack.pipeline.errors import InputError


def register(sub):
    from vibrotrack.pipeline.cli import add_arch_argument

    p = sub.add_parser("track", help="track a target by template matching in visible + acoustic (+ other) images",
                       description="Audio-visual fusion tracking by template matching (docs/method.md §2).")
    p.add_argument("--visible", required=True, help="visible video: video file, image folder, .npy (T,H,W,3) uint8")
    p.add_argument("--audio", help="acoustic maps: .npy/.npz (T,h,w[,bands]), video/folder of maps, or an IIT "
                                   "dataset folder (Data_%%d.mat)")
    p.add_argument("--vibration", action="append", default=[], metavar="MAPS",
                   help="a vibration map stream (G/K or V of `vibrotrack locate`) or any gray stream; repeatable")
    p.add_argument("--vibration-f0", type=float, default=None,
                   help="compute a vibration map modality from the visible video itself (high-frame-rate video): "
                        "centre of the pass band, Hz")
    p.add_argument("--vibration-hw", type=float, default=None, help="half-width of that pass band, Hz")
    p.add_argument("--vibration-map", default="ratio", choices=["ratio", "G", "K", "V"],
                   help="which localiser map is the modality (default ratio = G/K)")
    p.add_argument("--init", required=True, help="initial box x,y,w,h (top-left corner, size) in frame 0")
    p.add_argument("--groundtruth", help="OTB groundtruth.txt (x,y,w,h per frame, commas or whitespace)")
    p.add_argument("--tracker", default="fusion", help="fusion (default), vtm, vpf, mil, camshift, or an OpenCV "
                                                       "contrib tracker where installed (kcf, csrt, ...)")
    p.add_argument("--compare", default="", help="comma-separated trackers to run on the same frames as well")
    p.add_argument("--modalities", default=None,
                   help="comma-separated modalities the fusion uses (default: all given: visible,acoustic,vibration)")
    p.add_argument("--out", required=True, help="output folder")
    p.add_argument("--video", action="store_true", help="write overlay.mp4 with the boxes")
    p.add_argument("--figures", action="store_true", help="write the figures (PNG)")
    p.add_argument("--start", type=int, default=0,
                   help="first tracked frame (the template's frame; --init and the ground truth's line START refer "
                        "to it); default 0")
    p.add_argument("--frames", type=int, default=None, help="track only N frames")
    p.add_argument("--fps", type=float, default=None, help="visible frame rate (overrides the container's)")
    p.add_argument("--audio-fps", type=float, default=None, help="acoustic frame rate (e.g. 12)")
    p.add_argument("--vibration-fps", type=float, default=None, help="frame rate of the --vibration streams")
    p.add_argument("--audio-key", default=None, help=".npz array name, or IIT variable Beam/MFCC")
    p.add_argument("--audio-bands", default=None, help="'sum' or a band index for (T,h,w,bands) maps")
    p.add_argument("--audio-flip", default=None, choices=["none", "lr", "ud", "both"],
                   help="flip the maps (default: both for the IIT layout, whose maps are mirrored; else none)")
    p.add_argument("--time-interp", default="linear", choices=["linear", "nearest", "previous"],
                   help="how maps are resampled onto video frame times (default linear)")
    p.add_argument("--stretch", action="store_true", help="accept maps whose aspect ratio differs from the video's")
    p.add_argument("--no-gate", action="store_true", help="switch off the chaotic-movement gate")
    p.add_argument("--template-update", default="fixed", choices=["fixed", "always", "score"],
                   help="template policy (default fixed: the first frame's box, as in the paper)")
    p.add_argument("--update-threshold", type=float, default=0.8, help="score for --template-update score")
    p.add_argument("--update-rate", type=float, default=1.0, help="template blend rate in (0, 1]")
    p.add_argument("--feedback", action="store_true", help="feed the fused estimate back to every modality's gate")
    p.add_argument("--search-radius", type=int, default=None,
                   help="look for the peak only within this many px of the previous position (default: whole frame)")
    p.add_argument("--scale", type=float, default=1.0,
                   help="match on frames resized by this factor in (0, 1] (faster; positions in steps of 1/scale px); "
                        "default 1: full resolution")
    p.add_argument("--audio-scale", type=float, default=None,
                   help="match the acoustic modality on maps resized by this factor (default: --scale); acoustic maps "
                        "are coarse, so e.g. 0.25 loses little and saves most of its cost")
    p.add_argument("--particles", type=int, default=200, help="vpf: number of particles")
    p.add_argument("--seed", type=int, default=0, help="vpf: random seed")
    p.add_argument("--chunk", type=int, default=32, help="frames matched per batch")
    add_arch_argument(p)
    p.set_defaults(func=run)


def parse_box(text):
    """``"x,y,w,h"`` (commas or spaces) -> four floats; InputError otherwise."""
    parts = [s for s in str(text).replace(",", " ").split() if s]
    try:
        vals = [float(s) for s in parts]
    except ValueError:
        raise InputError(f"--init must be four numbers x,y,w,h; got {text!r}") from None
    if len(vals) != 4:
        raise InputError(f"--init must be four numbers x,y,w,h; got {len(vals)} in {text!r}")
    return vals


def _tracker_options(name, args):
    if name in ("fusion", "vtm"):
        opts = dict(gate=not args.no_gate, update=args.template_update, update_threshold=args.update_threshold,
                    update_rate=args.update_rate, search_radius=args.search_radius, scale=args.scale)
        if name == "fusion":
            opts["feedback"] = args.feedback
            if args.audio_scale is not None and args.audio:
                opts["modality_options"] = {"acoustic": {"scale": args.audio_scale}}
        return opts
    if name == "vpf":
        return dict(n_particles=args.particles, seed=args.seed)
    return {}


def _write_frames_csv(path, steps, times, fused, start=0):
    cols = ["frame", "time", "x", "y", "w", "h", "score"]
    names = [m.name for m in steps[0].modalities] if fused else []
    for m in names:
        cols += [f"{m}_{c}" for c in ("x", "y", "w", "h", "score", "peak_x", "peak_y", "peak_score", "std",
                                       "gated", "weight")]
    with open(path, "w", newline="") as f:
        wr = csv.writer(f)
        wr.writerow(cols)
        for i, s in enumerate(steps):
            t = times[i] if i < len(times) and np.isfinite(times[i]) else ""
            row = [start + i, f"{t:.6f}" if t != "" else "", *(f"{v:.3f}" for v in s.box), f"{s.score:.6f}"]
            if fused:
                for m, w in zip(s.modalities, s.weights):
                    row += [f"{m.x:g}", f"{m.y:g}", m.w, m.h, f"{m.score:.6f}", f"{m.peak_x:g}", f"{m.peak_y:g}",
                            f"{m.peak_score:.6f}", f"{m.std:.6f}", int(m.gated), f"{w:.6f}"]
            wr.writerow(row)


def run(args):
    from vibrotrack.pipeline.fusion.run import track_streams
    from vibrotrack.pipeline.fusion.alignment import AlignedStream
    from vibrotrack.pipeline.io.maps import load_maps
    from vibrotrack.pipeline.fusion.baselines import TRACKERS, available_trackers, make_tracker
    from vibrotrack.pipeline.fusion.metrics import box_metrics
    from vibrotrack.pipeline.io.boxes import read_boxes, write_boxes
    from vibrotrack.pipeline.io.sources import open_source
    from vibrotrack.pipeline.fusion.trackers import FusionStep, check_box

    from vibrotrack.pipeline.cli import init_arch

    box = parse_box(args.init)
    names = [args.tracker.lower()] + [c.strip().lower() for c in args.compare.split(",") if c.strip()]
    for nm in names:
        if nm not in TRACKERS or nm not in available_trackers():
            raise InputError(f"unknown or unavailable tracker {nm!r}; "
                             f"available here: {', '.join(available_trackers())}")
    if args.frames is not None and args.frames < 1:
        raise InputError(f"--frames must be >= 1; got {args.frames}")
    if args.start < 0:
        raise InputError(f"--start must be >= 0; got {args.start}")
    if args.chunk < 1:
        raise InputError(f"--chunk must be >= 1; got {args.chunk}")
    if any(nm in ("fusion", "vtm") for nm in names):
        init_arch(args.arch)
    out = Path(args.out)

    src = open_source(args.visible, fps=args.fps, gray=False)
    try:
        if src.n_frames is None:  # a container that does not say how long it is: decode it whole
            frames = src.read()
            fps = src.fps
            src.close()
            src = open_source(frames, fps=fps, gray=False)
        n = int(src.n_frames)
        start = int(args.start)
        if start >= n:
            raise InputError(f"--start {start} is past the last frame of {args.visible} ({n} frames)")
        if args.frames is not None:
            n = min(n, start + args.frames)
        H, W = src.frame_shape[:2]
        box = list(check_box(box, (H, W), name="--init box"))

        aligned = {}
        if args.audio:
            bands = args.audio_bands
            if bands is not None and bands != "sum":
                try:
                    bands = int(bands)
                except ValueError:
                    raise InputError(f"--audio-bands must be 'sum' or an integer; got {bands!r}") from None
            stream = load_maps(args.audio, fps=args.audio_fps, key=args.audio_key, bands=bands, flip=args.audio_flip)
            aligned["acoustic"] = AlignedStream(stream, (H, W), n, src.fps, interp=args.time_interp,
                                                stretch=args.stretch, name="acoustic")
        for i, path in enumerate(args.vibration):
            nm = "vibration" if i == 0 else f"vibration{i + 1}"
            stream = load_maps(path, fps=args.vibration_fps)
            aligned[nm] = AlignedStream(stream, (H, W), n, src.fps, interp=args.time_interp, stretch=args.stretch,
                                        name=nm)
        if args.vibration_f0 is not None or args.vibration_hw is not None:
            from vibrotrack.pipeline.fusion.alignment import vibration_maps
            from vibrotrack.pipeline.vibration.localizer import VibrationLocalizer

            if args.vibration_f0 is None or args.vibration_hw is None:
                raise InputError("--vibration-f0 and --vibration-hw go together")
            if not src.fps:
                raise InputError("the vibration map needs the visible video's frame rate: give --fps")
            loc = VibrationLocalizer(src.fps, args.vibration_f0, args.vibration_hw)
            init_arch(args.arch)
            with open_source(args.visible, fps=src.fps, gray=True) as gsrc:
                stream = vibration_maps(gsrc, loc, which=args.vibration_map, n_frames=n)
            nm = "vibration" if "vibration" not in aligned else "vibration_hfr"
            aligned[nm] = AlignedStream(stream, (H, W), n, src.fps, interp=args.time_interp, name=nm)
        available = ["visible", *aligned]
        if args.modalities:
            fuse = [m.strip() for m in args.modalities.split(",") if m.strip()]
            bad = [m for m in fuse if m not in available]
            if bad or not fuse:
                raise InputError(f"--modalities {args.modalities!r}: modalities given are {', '.join(available)}")
        else:
            fuse = available

        gt = None
        if args.groundtruth:
            gt = read_boxes(args.groundtruth)
            if gt.shape[0] < n:
                raise InputError(f"{args.groundtruth}: {gt.shape[0]} boxes for {n} frames; the ground truth must "
                                 "have one box per frame (or use --frames)")
            gt = gt[start:n]

        trackers = {}
        for nm in names:
            uses = fuse if nm == "fusion" else ["visible"]
            opts = _tracker_options(nm, args)
            trackers[nm] = (lambda f, nm=nm, opts=opts: make_tracker(nm, f, box, **opts), uses)

        out.mkdir(parents=True, exist_ok=True)
        writer = None
        on_frame = None
        if args.video:
            from vibrotrack.pipeline.fusion.figures import OverlayWriter

            writer = OverlayWriter(out / "overlay.mp4", src.fps, (H, W))
            primary = names[0]

            def on_frame(i, frames, steps):
                s = steps[primary]
                boxes = {}
                if gt is not None:
                    boxes["groundtruth"] = gt[i - start]
                if isinstance(s, FusionStep):
                    for m in s.modalities:
                        boxes[m.name] = m.box
                for nm2, s2 in steps.items():
                    if nm2 != primary:
                        boxes[nm2] = s2.box
                boxes["fused" if isinstance(s, FusionStep) else primary] = s.box
                heat = frames.get("acoustic")
                writer.write(frames["visible"], boxes, heat=heat, label=f"{primary} frame {i}")

        t0 = time.perf_counter()
        try:
            steps, times = track_streams(src, aligned, box, trackers, n, chunk=args.chunk, on_frame=on_frame,
                                         start=start)
        finally:
            if writer is not None:
                writer.close()
        elapsed = time.perf_counter() - t0
    finally:
        src.close()

    primary = names[0]
    main_steps = steps[primary]
    boxes = np.stack([s.box for s in main_steps])
    fused = isinstance(main_steps[0], FusionStep)
    write_boxes(out / "boxes.txt", boxes)
    _write_frames_csv(out / "frames.csv", main_steps, times, fused, start)
    for nm in names[1:]:
        write_boxes(out / f"boxes_{nm}.txt", np.stack([s.box for s in steps[nm]]))

    all_boxes = {primary: boxes}
    if fused and len(main_steps[0].modalities) > 1:
        for j, m in enumerate(main_steps[0].modalities):
            all_boxes[f"{m.name} alone"] = np.stack([s.modalities[j].box for s in main_steps])
    for nm in names[1:]:
        all_boxes[nm] = np.stack([s.box for s in steps[nm]])

    report = {"tracker": primary, "frames": len(main_steps), "seconds": elapsed,
              "frames_per_second": len(main_steps) / elapsed if elapsed > 0 else None,
              "modalities": fuse if primary == "fusion" else ["visible"], "init": box, "start": start}
    metrics = {}
    if gt is not None:
        metrics = {nm: box_metrics(b, gt) for nm, b in all_boxes.items()}
        report["metrics"] = metrics[primary].summary()
        report["others"] = {nm: m.summary() for nm, m in metrics.items() if nm != primary}
        (out / "metrics.json").write_text(json.dumps(report, indent=2))
    if args.figures:
        from vibrotrack.pipeline.fusion import figures as ft

        if fused:
            ft.plot_weights(np.stack([s.weights for s in main_steps]), [m.name for m in main_steps[0].modalities],
                            out / "weights.png")
        if metrics:
            ft.plot_error_per_frame({nm: m.rspev for nm, m in metrics.items()}, out / "error_per_frame.png")
            ft.plot_fmv_per_frame({nm: m.fmv for nm, m in metrics.items()}, out / "fmv_per_frame.png")
            ft.plot_success(metrics, out / "success.png")
            ft.plot_precision(metrics, out / "precision.png")
    line = f"tracked {len(main_steps)} frames with {primary} in {elapsed:.2f} s"
    if gt is not None:
        r = report["metrics"]

        def fmt(v, spec):
            return "n/a" if v is None else format(v, spec)

        line += (f"; RSPEV {fmt(r['rspev'], '.2f')} px, FMV {fmt(r['fmv'], '.3f')}, "
                 f"AUC {fmt(r['success_auc'], '.3f')}")
    print(f"{line} -> {out}")
    return 0
