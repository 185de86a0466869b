"""Fusion-tracker suite: frames/s of ``FusionTracker`` on RGB video + acoustic maps (docs/method.md §2).

Per video frame the tracker (i) resamples the acoustic map (36 x 48 at 12 fps) onto the video's grid
and frame time, (ii) correlates the visible RGB frame with the template (three channel surfaces,
averaged) and the acoustic map with its template, over the whole frame, (iii) takes the peaks,
gates them, and fuses (paper rule; the adaptive rule takes a few candidates per surface, weighs them
by its confidence terms and updates a motion model).

Records (``kernel``):

* ``FusionTracker`` — the whole per-frame pipeline under the paper's rule (``fusion="paper"``):
  alignment + both modalities + gate + fusion, frames matched in batches of ``CHUNK``; impl
  ``taichi`` uses ``vibrotrack.kernels.TemplateMatcher`` (the record's ``source`` says whether that
  is the Taichi kernel or the OpenCV twin standing in under its name), impl ``opencv`` the twin
  ``vibrotrack.kernels.reference.TemplateMatcher``, timed on the same frames in rounds alternating
  with it (:func:`~vibrotrack.bench.records.time_interleaved`), as every record below;
* ``FusionTracker-per-frame`` — the same, one frame per call (``step``), as with template updates;
* ``FusionTracker-adaptive`` — ``fusion="adaptive"``, the default of ``vibrotrack track``
  (confidence terms, motion prior, anchored template updates, scale steps), one frame per call
  (its search follows the track), beside the paper rule's figures above;
* ``FusionTracker-scale-0.5``, ``-0.25`` — the option ``scale=``: every modality matched on frames
  resized by that factor (positions in steps of 2 or 4 px), batches as above;
* ``FusionTracker-acoustic-scale-0.25`` — visible at full size, the acoustic map (36 x 48 upsampled)
  matched on a quarter-size grid (``modality_options={"acoustic": {"scale": 0.25}}``); ``--quick``
  measures both kinds at 0.5 only;
* ``FusionTracker-search-radius`` — the option ``search_radius=32``: the peak is looked for near the
  previous estimate only (the surface is still computed on the whole frame, because its standard
  deviation drives the weights, so this is not expected to be faster; measured to show it);
* ``match-visible-rgb``, ``match-acoustic``, ``align-acoustic`` — the three parts on their own.

Run with ``vibrotrack bench fusion`` (``--quick``, ``--arch``, ``--sizes``).
"""

from __future__ import annotations

import numpy as np

from vibrotrack.bench.records import record, references_wanted, size_label, square_sizes, time_call, time_interleaved

SUITE = "fusion"
DEFAULT_SIZES = ["640x480"]
QUICK_SIZES = ["160x120"]
CHUNK = 16
#: Frames tracked per timed call: one period of the scene's motion (:func:`_scene`).
FRAMES_PER_CALL = 64
ACOUSTIC_SHAPE = (36, 48)
FPS_VIDEO, FPS_ACOUSTIC = 30.0, 12.0


def _scene(H, W, T, rng):
    """RGB frames with a textured target moving over a textured background, and coarse acoustic maps.

    ``T`` frames of which frames ``1..T-1`` are one period of the motion (target and camera), so that
    frame 1 follows frame ``T-1`` as frame ``T-1`` follows ``T-2``: the timed calls track frames
    ``1..T-1`` again and again, and the tracker sees one continuous stream. At 640 x 480 and
    ``T - 1 = 64`` the target moves at up to ~10 px a frame (0.37 frame diagonals per second at 30
    fps) and accelerates by up to ~0.9 px a frame^2, inside the adaptive rule's default motion
    envelope (``max_speed`` 0.5, ``acceleration`` 1.0), so that the timings are those of tracking.
    (A scene whose target crossed the frame at 20 px a frame within each 16-frame call, then jumped
    back, was outside it: the adaptive rule lagged, coasted and re-acquired over the whole frame,
    10-22 ms a frame against 4-5 ms while tracking, measured on a 2-core AMD EPYC.)
    """
    bw, bh = max(8, W // 10), max(6, H // 10)
    base = rng.integers(0, 120, (H + 64, W + 64, 3), dtype=np.uint8)
    tex = rng.integers(80, 256, (bh, bw, 3), dtype=np.uint8)
    vis = np.empty((T, H, W, 3), np.uint8)
    path = []
    period = max(T - 1, 1)
    for t in range(T):
        ph = 2 * np.pi * (t - 1) / period
        dx, dy = int(round(8 * np.sin(ph))), int(round(6 * np.cos(ph)))  # camera wobble
        vis[t] = base[32 + dy:32 + dy + H, 32 + dx:32 + dx + W]
        x = int(round(W * 0.45 + W * 0.125 * np.sin(ph)))
        y = int(round(H * 0.4 + H * 0.05 * np.sin(2 * ph)))
        vis[t, y:y + bh, x:x + bw] = tex
        path.append((x, y))
    Ta = int(np.ceil(T * FPS_ACOUSTIC / FPS_VIDEO)) + 1
    h, w = ACOUSTIC_SHAPE
    yy, xx = np.mgrid[:h, :w]
    ac = np.empty((Ta, h, w), np.float32)
    for k in range(Ta):
        t = min(int(round(k * FPS_VIDEO / FPS_ACOUSTIC)), T - 1)
        x, y = path[t]
        cx, cy = (x + bw / 2) * w / W, (y + bh / 2) * h / H
        ac[k] = np.exp(-((xx - cx) ** 2 + (yy - cy) ** 2) / 4.0) + 0.05 * rng.random((h, w))
    return vis, ac, (path[0][0], path[0][1], bw, bh)


def _measurements(FusionTracker, matcher, vis, ac_full, aligned, box, T, params, quick=False):
    """``[(kernel, params, callable), ...]``: the suite's measurements of the tracker on ``matcher``
    (each callable tracks frames 1..T once; the trackers are made here, started on frame 0).
    ``quick``: one scale, 0.5, for every modality and for the acoustic one alone (the code of every
    record, on one resized geometry fewer to compile than 0.25 adds)."""
    def fresh(**opts):
        opts = {"fusion": "paper", **opts}
        fz = FusionTracker({"visible": vis[0], "acoustic": ac_full[0]}, box, matcher=matcher, **opts)
        fz.start({"visible": vis[0], "acoustic": ac_full[0]})
        return fz

    def batched(tracker):
        def run():
            for s in range(1, T + 1, CHUNK):
                e = min(s + CHUNK, T + 1)
                tracker.step_batch({"visible": vis[s:e], "acoustic": aligned.frames(s, e)})
        return run

    def stepped(tracker):
        """One ``step`` call per frame (the path of template updates and of the adaptive rule)."""
        def run():
            for t in range(1, T + 1):
                tracker.step({"visible": vis[t], "acoustic": aligned.frame(t)})
        return run

    out = [("FusionTracker", params, batched(fresh())),
           ("FusionTracker-per-frame", params, stepped(fresh())),
           ("FusionTracker-adaptive", params, stepped(fresh(fusion="adaptive", fps=FPS_VIDEO)))]
    for scale in (0.5,) if quick else (0.5, 0.25):
        out.append((f"FusionTracker-scale-{scale:g}", {**params, "scale": scale}, batched(fresh(scale=scale))))
    ac_scale = 0.5 if quick else 0.25
    out.append((f"FusionTracker-acoustic-scale-{ac_scale:g}", {**params, "acoustic_scale": ac_scale},
                batched(fresh(modality_options={"acoustic": {"scale": ac_scale}}))))
    out.append(("FusionTracker-search-radius", {**params, "search_radius": 32}, stepped(fresh(search_radius=32))))
    tv = matcher(np.ascontiguousarray(vis[0, box[1]:box[1] + box[3], box[0]:box[0] + box[2]]), vis[0].shape)
    ta = matcher(np.ascontiguousarray(ac_full[0, box[1]:box[1] + box[3], box[0]:box[0] + box[2]]), ac_full[0].shape)
    vis_b, ac_b = vis[1:T + 1], ac_full[1:T + 1]
    out.append(("match-visible-rgb", params, lambda: tv.stats(vis_b)))
    out.append(("match-acoustic", params, lambda: ta.stats(ac_b)))
    return out


def run_suite(quick=False, sizes=None, repeats=5):
    """Time the fusion tracker and its parts at each frame size.

    Parameters
    ----------
    quick : bool
        Small frames and few frames per call (a smoke test; figures not meaningful).
    sizes : list, optional
        ``"WxH"`` items (default ``640x480``).
    repeats : int
        Timed runs per measurement (>= 5).

    Returns
    -------
    list of dict
        Records of :func:`vibrotrack.bench.records.record`.
    """
    from vibrotrack import kernels
    from vibrotrack.kernels import reference
    from vibrotrack.pipeline.fusion.alignment import AlignedStream
    from vibrotrack.pipeline.io.maps import MapStream
    from vibrotrack.pipeline.fusion.trackers import FusionTracker

    rng = np.random.default_rng(5)
    results = []
    T = 8 if quick else FRAMES_PER_CALL
    min_time = 0.0 if quick else 1.0
    for H, W in square_sizes(sizes, QUICK_SIZES if quick else DEFAULT_SIZES):
        vis, ac_small, box = _scene(H, W, T + 1, rng)
        aligned = AlignedStream(MapStream(ac_small, fps=FPS_ACOUSTIC), (H, W), T + 1, FPS_VIDEO)
        ac_full = aligned.frames(0, T + 1)
        label = size_label((H, W))
        params = {"template": f"{box[2]}x{box[3]}", "acoustic": f"{ACOUSTIC_SHAPE[1]}x{ACOUSTIC_SHAPE[0]}",
                  "fps_video": FPS_VIDEO, "fps_acoustic": FPS_ACOUSTIC, "frames_per_call": T, "chunk": CHUNK,
                  "modalities": ["visible-rgb", "acoustic"]}
        impls = {"taichi": kernels.TemplateMatcher}
        if references_wanted():
            impls["opencv"] = reference.TemplateMatcher
        # every measurement of ours and of the OpenCV twin's tracker, timed in alternating rounds
        measures = {}
        for impl, matcher in impls.items():
            for kernel, prm, fn in _measurements(FusionTracker, matcher, vis, ac_full, aligned, box, T, params, quick):
                measures.setdefault(kernel, (prm, {}))[1][impl] = fn
        for kernel, (prm, fns) in measures.items():
            timing = time_interleaved(fns, repeats=repeats, warmup=1, min_time=min_time)
            for impl in fns:
                results.append(record(SUITE, kernel, impl, label, timing[impl], T, "frames/s", prm, pixels=H * W,
                                      source=impls[impl]))
        if references_wanted():
            timing = time_call(lambda: aligned.frames(1, T + 1), repeats=repeats, warmup=1, min_time=min_time,
                               sync=False)
            results.append(record(SUITE, "align-acoustic", "opencv", label, timing, T, "frames/s", params,
                                  pixels=H * W, source=AlignedStream))
    return results
