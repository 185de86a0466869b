"""The adaptive fusion rule (pipeline/fusion/adaptive.py), its motion model and the stress sequences.

Scenes are small NumPy streams (a textured target on faint noise, a Gaussian blob of sound power)
or stress sequences of pipeline/synth/stress.py with Gaussian-lobe maps (``maps="psf"``), so that
each test runs in a second or two.
"""

import math

import numpy as np
import pytest

from vibrotrack.pipeline.fusion.adaptive import TERMS, AdaptiveParameters, surface_peaks, weight_terms
from vibrotrack.pipeline.fusion.metrics import box_metrics
from vibrotrack.pipeline.fusion.motion import ConstantVelocity, chi2_gate
from vibrotrack.kernels import reference
from vibrotrack.pipeline.fusion.trackers import FusionTracker

#: The OpenCV twin: these tests check the rule, not the correlation kernel (tests/test_ncc.py does).
MATCHER = reference.TemplateMatcher

H, W, BW, BH = 60, 80, 10, 8


def _streams(T=16, seed=0, silent=(), occluded=(), second=(), speed=(2.0, 0.5)):
    """Visible ``(T, H, W, 3)``, acoustic ``(T, H, W)`` float32, truth ``(T, 4)``.

    ``silent``: frames with no target sound (noise only); ``occluded``: frames where a flat patch
    hides the target; ``second``: frames with a louder source far away.
    """
    r = np.random.default_rng(seed)
    tex = r.integers(60, 255, (BH, BW, 3)).astype(np.uint8)
    vis = r.integers(0, 25, (T, H, W, 3)).astype(np.uint8)
    ac = (0.02 * r.random((T, H, W))).astype(np.float32)
    yy, xx = np.mgrid[:H, :W]
    truth = []
    for t in range(T):
        x, y = 8 + speed[0] * t, 20 + speed[1] * t
        xi, yi = int(round(x)), int(round(y))
        truth.append((xi, yi, BW, BH))
        vis[t, yi:yi + BH, xi:xi + BW] = 120 if t in occluded else tex
        if t not in silent:
            ac[t] += np.exp(-((xx - xi - BW / 2) ** 2 + (yy - yi - BH / 2) ** 2) / (2 * 3.0 ** 2))
        if t in second:
            ac[t] += 3.0 * np.exp(-((xx - 70) ** 2 + (yy - 50) ** 2) / (2 * 3.0 ** 2))
    return {"visible": vis, "acoustic": ac}, np.array(truth, np.float64)


def _run(tracker, streams):
    T = len(next(iter(streams.values())))
    steps = [tracker.start({k: v[0] for k, v in streams.items()})]
    steps += [tracker.step({k: v[t] for k, v in streams.items()}) for t in range(1, T)]
    return steps, np.stack([s.box for s in steps])


def _adaptive(streams, truth, **kw):
    return FusionTracker({k: v[0] for k, v in streams.items()}, truth[0], fusion="adaptive", matcher=MATCHER, **kw)


def _err(boxes, truth):
    return np.hypot(*(boxes[:, :2] - truth[:, :2]).T)


# --------------------------------------------------------------------------- motion model
@pytest.mark.arch_independent
def test_chi2_gate_two_dof():
    assert chi2_gate(0.99) == pytest.approx(9.2103, abs=1e-4)
    with pytest.raises(ValueError):
        chi2_gate(1.0)


@pytest.mark.arch_independent
def test_constant_velocity_learns_velocity_and_coasts_with_decay():
    kf = ConstantVelocity(0, 0, acceleration=0.1, velocity_std=3.0, velocity_decay=0.5)
    for t in range(1, 10):
        kf.predict()
        kf.update([2.0 * t, -1.0 * t], 0.25)
    np.testing.assert_allclose(kf.state[2:], [2.0, -1.0], atol=0.1)
    p1 = kf.predict()
    np.testing.assert_allclose(p1, [20, -10], atol=0.3)
    p2 = kf.predict()  # no measurement since the last prediction: the velocity halves from here on
    np.testing.assert_allclose(p2 - p1, [2.0, -1.0], atol=0.1)
    p3 = kf.predict()
    np.testing.assert_allclose(p3 - p2, [1.0, -0.5], atol=0.1)
    p2 = p3
    near, far = kf.mahalanobis2([[p2[0], p2[1]], [p2[0] + 30, p2[1]]], 0.25)
    assert near == pytest.approx(0.0, abs=1e-9) and far > chi2_gate(0.99)


# --------------------------------------------------------------------------- candidates
@pytest.mark.arch_independent
def test_surface_peaks_finds_two_lobes_and_skips_flanks():
    yy, xx = np.mgrid[:40, :50]
    s = (np.exp(-((xx - 10) ** 2 + (yy - 12) ** 2) / 20.0) + 0.7 * np.exp(-((xx - 38) ** 2 + (yy - 30) ** 2) / 20.0))
    s = s.astype(np.float32)
    peaks = surface_peaks(s, 3, 3, 3)
    assert [(x, y) for x, y, _ in peaks[:2]] == [(10, 12), (38, 30)]
    assert len(peaks) == 2  # nothing else is a local maximum: the lobes' flanks are not candidates


# --------------------------------------------------------------------------- properties
@pytest.mark.arch_independent
@pytest.mark.parametrize("seed", [0, 1, 2])
def test_weights_in_unit_interval_sum_to_one(seed):
    streams, truth = _streams(seed=seed, silent=range(5, 9), occluded=range(9, 12), second=range(6, 8))
    steps, _ = _run(_adaptive(streams, truth), streams)
    w = np.stack([s.weights for s in steps])
    assert np.isfinite(w).all() and ((w >= 0) & (w <= 1)).all()
    np.testing.assert_allclose(w.sum(axis=1), 1.0, atol=1e-12)
    for s in steps:
        for m in s.modalities:
            assert set(TERMS) <= set(m.terms)
            assert all(0.0 <= m.terms[k] <= 1.0 for k in TERMS)
            assert m.terms["confidence"] == pytest.approx(np.prod([m.terms[k] for k in TERMS]))


@pytest.mark.arch_independent
def test_silence_gives_acoustic_weight_zero():
    silent = range(6, 12)
    streams, truth = _streams(silent=silent)
    steps, boxes = _run(_adaptive(streams, truth), streams)
    ac = np.array([s.weights[1] for s in steps])
    level = np.array([s.modalities[1].terms["level"] for s in steps])
    assert (ac[list(silent)] < 0.02).all(), ac
    assert (level[list(silent)] < 0.05).all(), level
    assert (ac[1:6] > 0.1).all()  # it counts while it sounds
    assert _err(boxes, truth).max() <= 1.5


@pytest.mark.arch_independent
def test_pure_noise_modality_is_ignored():
    streams, truth = _streams(T=16)
    r = np.random.default_rng(9)
    streams["noise"] = r.random((16, H, W)).astype(np.float32)
    steps, boxes = _run(_adaptive(streams, truth), streams)
    w = np.stack([s.weights for s in steps])
    assert w[1:, 2].mean() < 0.05, w[:, 2]
    assert _err(boxes, truth).max() <= 1.5
    ref_steps, ref_boxes = _run(_adaptive({k: streams[k] for k in ("visible", "acoustic")}, truth),
                                {k: streams[k] for k in ("visible", "acoustic")})
    assert np.abs(boxes - ref_boxes).max() <= 1.0


@pytest.mark.arch_independent
def test_occlusion_and_silence_together_coast_on_the_motion_model():
    gap = range(8, 12)
    streams, truth = _streams(T=18, silent=gap, occluded=gap)
    steps, boxes = _run(_adaptive(streams, truth), streams)
    assert [steps[t].explanation["mode"] for t in gap] == ["coast"] * len(gap)
    assert _err(boxes, truth)[list(gap)].max() <= 4.0  # carried on at the learnt velocity
    assert _err(boxes, truth)[12:].max() <= 1.5
    paper = FusionTracker({k: v[0] for k, v in streams.items()}, truth[0], fusion="paper", matcher=MATCHER)
    assert _err(_run(paper, streams)[1], truth)[list(gap)].max() > 4.0


@pytest.mark.arch_independent
def test_second_source_is_not_followed():
    streams, truth = _streams(T=16, silent=range(6, 10), second=range(6, 10))
    steps, boxes = _run(_adaptive(streams, truth), streams)
    assert _err(boxes, truth).max() <= 1.5
    assert all(steps[t].weights[1] < 0.02 for t in range(6, 10))


@pytest.mark.arch_independent
def test_lost_track_is_reacquired_elsewhere():
    T = 40
    streams, truth = _streams(T=T, speed=(1.0, 0.0))
    vis, ac = streams["visible"], streams["acoustic"]
    r = np.random.default_rng(3)
    tex = vis[0, 20:20 + BH, 8:8 + BW].copy()
    # frames 10..29: the target is gone from both modalities; from 30 on it is back far away
    for t in range(10, T):
        vis[t] = r.integers(0, 25, (H, W, 3)).astype(np.uint8)
        ac[t] = 0.02 * r.random((H, W))
    yy, xx = np.mgrid[:H, :W]
    for t in range(30, T):
        vis[t, 44:44 + BH, 60:60 + BW] = tex
        ac[t] += np.exp(-((xx - 65) ** 2 + (yy - 48) ** 2) / 18.0)
        truth[t] = (60, 44, BW, BH)
    steps, boxes = _run(_adaptive(streams, truth), streams)
    modes = [s.explanation["mode"] for s in steps]
    assert modes[12:28].count("coast") >= 12, modes  # nothing to measure: the track coasts
    assert _err(boxes, truth)[-5:].max() <= 1.5, modes



def _background_lock_streams(T=30, seed=0, speed=(2.5, 1.0), bw=24, bh=18, tw=8, th=6, still=0):
    """A small target (``tw x th``) crossing a static, strongly structured background inside a
    box (``bw x bh``) that is mostly background: the first frame's template fits the background it
    started on better than the target that moved on. The target sits still for the first ``still``
    frames. The sound follows the target."""
    h, w = 72, 120
    r = np.random.default_rng(seed)
    bg = np.repeat(np.repeat(r.integers(0, 255, (h // 6, w // 6, 3)), 6, 0), 6, 1).astype(np.uint8)
    tex = r.integers(60, 255, (th, tw, 3)).astype(np.uint8)
    vis = np.empty((T, h, w, 3), np.uint8)
    ac = (0.02 * r.random((T, h, w))).astype(np.float32)
    yy, xx = np.mgrid[:h, :w]
    truth = []
    for t in range(T):
        k = max(t - still, 0)
        cx, cy = 30 + speed[0] * k, 30 + speed[1] * k
        x0, y0 = int(round(cx - tw / 2)), int(round(cy - th / 2))
        vis[t] = np.clip(bg.astype(int) + r.integers(-6, 7, bg.shape), 0, 255)
        vis[t, y0:y0 + th, x0:x0 + tw] = tex
        truth.append((cx - bw / 2, cy - bh / 2, bw, bh))
        ac[t] += np.exp(-((xx - cx) ** 2 + (yy - cy) ** 2) / (2 * 4.0 ** 2))
    return {"visible": vis, "acoustic": ac}, np.array(truth, np.float64)


def _video_error(steps, truth):
    video = np.array([[s.modalities[0].x, s.modalities[0].y] for s in steps])
    return np.hypot(*(video - truth[:, :2]).T)


@pytest.mark.arch_independent
@pytest.mark.parametrize("seed", [0, 1, 2])
def test_a_template_of_background_does_not_lead_the_track_from_the_first_frame(seed):
    """The target moves off from frame 1, and the template, mostly background, stays behind. Its
    NCC peak on the first frame is a pixel wide, but that says how textured the template is, not how
    well it follows the target: with the prior scatter of an appearance modality at a tenth of the
    box diagonal the sound's measurements count from the start and the track never leaves the
    target. With the first frame's peak width as the prior (``appearance_prior_std=0``) the video
    takes all the weight and the track first follows the background (8-16 px off on these seeds)."""
    streams, truth = _background_lock_streams(seed=seed)
    steps, boxes = _run(_adaptive(streams, truth), streams)
    assert _err(boxes, truth).max() <= 3.0, np.round(_err(boxes, truth), 1)
    assert _video_error(steps, truth)[:8].max() > 10.0  # the video alone stays on the background
    steps, boxes = _run(_adaptive(streams, truth, adaptive={"appearance_prior_std": 0.0}), streams)
    assert _err(boxes, truth).max() > 6.0


@pytest.mark.arch_independent
@pytest.mark.parametrize("seed", [0, 1])
def test_track_continues_from_the_modality_that_kept_the_target(seed):
    """The target sits still for 8 frames, long enough for the video to show a scatter of a fraction
    of a pixel, then moves off (from frame 9) while the template stays on the background. The fused
    track stays with the video until the acoustic's own track, the rival, is half a box diagonal
    away; the video abstains from the contest while the fused track is at the first box (there a
    template cannot tell a target that stayed from its background), so the map's evidence alone
    decides within a few frames. Had the video's fit counted there, the track would return only at
    frame 30."""
    streams, truth = _background_lock_streams(T=40, seed=seed, still=8)
    steps, boxes = _run(_adaptive(streams, truth), streams)
    modes = [s.explanation["mode"] for s in steps]
    assert "reseeded" in modes[9:18], modes
    err = _err(boxes, truth)
    assert err[18:].max() <= 3.0, (np.round(err, 1), modes)
    # the video alone stays on the background: the fusion is better than its best-looking input
    assert _video_error(steps, truth)[-8:].min() > 40.0


def _decoy_frames(decoy_from):
    """Two visible frames (``(2, H, W, 3)``) and the truth: the target at (8, 20) moves to (30, 26);
    a copy of it stands at (56, 40) from frame ``decoy_from`` on (0: already in the first frame)."""
    r = np.random.default_rng(5)
    tex = r.integers(60, 255, (BH, BW, 3)).astype(np.uint8)
    vis = r.integers(0, 25, (2, H, W, 3)).astype(np.uint8)
    vis[0, 20:20 + BH, 8:8 + BW] = tex
    vis[1, 26:26 + BH, 30:30 + BW] = tex
    for t in range(decoy_from, 2):
        vis[t, 40:40 + BH, 56:56 + BW] = tex
    return vis, np.array([[8, 20, BW, BH], [30, 26, BW, BH]], np.float64)


@pytest.mark.arch_independent
def test_a_look_alike_that_stood_there_in_the_first_frame_shows_nothing_new():
    """The video's evidence in the contest (``_point_evidence``): the target was in the first box at
    frame 0, so a copy that already stood elsewhere then is a decoy of the scene, and where it still
    fits as well it shows nothing. The same copy arriving later shows as much as the target; at the
    first box, where a still target cannot be told from its background, the fit counts as it is."""
    evidence = {}
    for decoy_from in (0, 1):
        vis, truth = _decoy_frames(decoy_from)
        fz = FusionTracker({"visible": vis[0]}, truth[0], fusion="adaptive", matcher=MATCHER)
        fz.start({"visible": vis[0]})
        rule = fz.rule
        m = rule.mods[0]
        cand = rule._candidates(m, vis[1], lost=True)
        evidence[decoy_from] = rule._point_evidence(m, cand, [(56.0, 40.0), (30.0, 26.0), (8.0, 20.0)])
    (decoy_then, target_then, first_box_then), (decoy_later, target_later, _) = evidence[0], evidence[1]
    assert decoy_then < 0.05 and target_then > 0.8, evidence
    assert decoy_later > 0.8 and abs(target_later - target_then) < 1e-6, evidence
    assert first_box_then < 0.2  # the target left: the background it stood on fits the template little


def test_window_of_the_surface_equals_that_part_of_the_whole_surface():
    from vibrotrack.pipeline.fusion.trackers import TemplateTracker

    streams, truth = _streams(T=3)
    for matcher in (None, MATCHER):  # the Taichi kernel and its OpenCV twin
        tr = TemplateTracker(streams["visible"][0], truth[0], matcher=matcher, gate=False)
        _, whole, _, off = tr.match(streams["visible"][1])
        assert off == (0, 0) and whole.shape == tr.surface_shape
        win = (5, 7, 30, 21)
        _, part, st, off = tr.match(streams["visible"][1], win)
        assert off == (5, 7) and part.shape == (21, 30)
        np.testing.assert_allclose(part, whole[7:28, 5:35], atol=2e-5)
        assert part[st.y, st.x] == part.max()
        # a new template reaches the window's matcher too
        tr.replace_template(streams["visible"][1][0:BH, 0:BW].copy())
        _, whole, _, _ = tr.match(streams["visible"][1])
        _, part, _, _ = tr.match(streams["visible"][1], win)
        np.testing.assert_allclose(part, whole[7:28, 5:35], atol=2e-5)
        with pytest.raises(ValueError, match="leaves the"):
            tr.match(streams["visible"][1], (60, 0, 30, 10))


@pytest.mark.arch_independent
def test_search_window_is_used_while_tracking_and_agrees_with_the_whole_frame():
    streams, truth = _streams(T=16)
    fz = _adaptive(streams, truth)
    steps = [fz.start({k: v[0] for k, v in streams.items()})]
    shapes = []
    for t in range(1, 16):
        steps.append(fz.step({k: v[t] for k, v in streams.items()}))
        shapes.append(fz.trackers[0].last_surface.shape)
    # +-2 boxes of 10 x 8 around the prediction: 41 x 33 top-left positions of the 71 x 53 surface
    assert shapes.count((33, 41)) >= 12, shapes
    boxes = np.stack([s.box for s in steps])
    _, whole = _run(_adaptive(streams, truth, adaptive={"search_boxes": 0}), streams)
    assert _err(boxes, truth).max() <= 1.5 and _err(whole, truth).max() <= 1.5
    np.testing.assert_allclose(boxes, whole, atol=0.5)
    with pytest.raises(ValueError, match="search_boxes"):
        AdaptiveParameters(search_boxes=-1)


@pytest.mark.arch_independent
def test_template_stays_blended_with_the_anchor():
    streams, truth = _streams(T=14)
    fz = _adaptive(streams, truth, adaptive={"template_rate": 1.0, "anchor_weight": 0.5, "scale_step": 0})
    anchor = fz.trackers[0].template.astype(np.float32).copy()
    _run(fz, streams)
    tpl = fz.trackers[0].template.astype(np.float32)
    patch = streams["visible"][13, 20 + 6:20 + 6 + BH, 8 + 26:8 + 26 + BW].astype(np.float32)
    # half anchor, half the last patch (the running template is replaced at rate 1)
    np.testing.assert_allclose(tpl, np.round(0.5 * anchor + 0.5 * patch), atol=1.0)


def test_paper_rule_has_no_terms_and_adaptive_rejects_paper_options():
    streams, truth = _streams(T=3)
    first = {k: v[0] for k, v in streams.items()}
    s = FusionTracker(first, truth[0], fusion="paper").start(first)
    assert s.prediction is None and s.explanation is None and s.modalities[0].terms is None
    with pytest.raises(ValueError, match="paper's rule"):
        FusionTracker(first, truth[0], fusion="adaptive", update="always")
    with pytest.raises(ValueError, match="paper's rule"):
        FusionTracker(first, truth[0], fusion="adaptive", feedback=True)
    with pytest.raises(ValueError, match="fusion must be"):
        FusionTracker(first, truth[0], fusion="mean")
    with pytest.raises(ValueError, match="fusion='adaptive'"):
        FusionTracker(first, truth[0], fusion="paper", adaptive={"fps": 30})
    with pytest.raises(ValueError, match="fusion='adaptive'"):
        FusionTracker(first, truth[0], fusion="paper", fps=30)
    default = FusionTracker(first, truth[0], fps=30, adaptive={"fps": 12, "max_speed": 0.25})
    assert default.fusion == "adaptive" and default.rule.params.fps == 30 and default.rule.params.max_speed == 0.25
    with pytest.raises(ValueError, match="max_speed"):
        AdaptiveParameters(max_speed=0)
    steps, _ = _run(_adaptive(streams, truth), streams)
    terms = weight_terms(steps)
    assert set(terms) == {"visible", "acoustic"} and terms["visible"].shape == (3, len(TERMS))
    assert steps[1].explanation["mode"] in ("fused", "winner") and len(steps[1].prediction) == 2


def test_batch_is_the_same_as_steps_on_the_default_matcher():
    streams, truth = _streams(T=8, silent=(4, 5))
    first = {k: v[0] for k, v in streams.items()}
    a_steps, a_boxes = _run(FusionTracker(first, truth[0], fusion="adaptive"), streams)
    b = FusionTracker(first, truth[0], fusion="adaptive")
    b.start({k: v[0] for k, v in streams.items()})
    b_steps = b.step_batch({k: v[1:] for k, v in streams.items()})
    np.testing.assert_array_equal(np.stack([s.box for s in b_steps]), a_boxes[1:])


# --------------------------------------------------------------------------- stress conditions
def _stress(condition, tmp_path, seed):
    from vibrotrack.pipeline.fusion.evaluate import load_sequence
    from vibrotrack.pipeline.synth.stress import make_stress_sequence

    make_stress_sequence(condition, tmp_path / condition, seed=seed, size=(160, 120), duration=1.5, maps="psf")
    return load_sequence(tmp_path / condition)


@pytest.mark.arch_independent
@pytest.mark.parametrize("condition", ["pauses", "second-source", "crossing", "occlusion", "decoy", "approach",
                                       "calibration"])
def test_stress_condition_adaptive_not_worse_than_best_modality(condition, tmp_path):
    from vibrotrack.pipeline.fusion.evaluate import track_sequence

    seq = _stress(condition, tmp_path, seed=1)
    boxes, _ = track_sequence(seq, matcher=MATCHER)
    m = {k: box_metrics(b, seq["truth"]) for k, b in boxes.items()}
    best_f = max(m["visible"].mean_fmv, m["acoustic"].mean_fmv)
    best_r = min(m["visible"].mean_rspev, m["acoustic"].mean_rspev)
    summary = {k: (round(v.mean_fmv, 3), round(v.mean_rspev, 2)) for k, v in m.items()}
    assert m["adaptive"].mean_fmv >= best_f - 0.02, summary
    assert m["adaptive"].mean_rspev <= best_r + 2.0, summary


@pytest.mark.arch_independent
def test_stress_sequences_are_deterministic_and_the_approach_grows(tmp_path):
    from vibrotrack.pipeline.synth.stress import make_stress_sequence

    a = make_stress_sequence("approach", tmp_path / "a", seed=3, size=(96, 72), duration=0.5, maps="psf")
    b = make_stress_sequence("approach", tmp_path / "b", seed=3, size=(96, 72), duration=0.5, maps="psf")
    for name in ("visible", "acoustic"):
        np.testing.assert_array_equal(np.load(a["paths"][name]), np.load(b["paths"][name]))
    gt = np.loadtxt(a["paths"]["groundtruth"], delimiter=",")
    assert gt[-1, 2] / gt[0, 2] == pytest.approx(1.0 + 0.4 * (len(gt) - 1) / len(gt) * 0.5 / 0.5, rel=0.1)
    assert math.isclose(a["meta"]["fps_visible"], 24.0)


@pytest.mark.arch_independent
def test_goals_table_verdicts():
    from vibrotrack.pipeline.fusion.evaluate import goals_table

    def row(name, analogue, vis, ac, ad):
        r = {"name": name, "analogue": analogue}
        for k, (f, e) in zip(("visible", "acoustic", "paper", "adaptive"), (vis, ac, (0.1, 50.0), ad)):
            r[k] = {"F": f, "RSPEV": e, "s_per_frame": 0.01}
        return r

    text = goals_table([row("av-drone seed 0", True, (0.3, 30.0), (0.8, 5.0), (0.79, 6.5)),
                        row("stress-pauses seed 0", False, (0.9, 1.0), (0.2, 20.0), (0.85, 3.5))])
    lines = text.splitlines()
    assert lines[2].endswith("| met | met |")  # within 0.02 in F and 2 px in RSPEV of the acoustic tracker
    assert lines[3].endswith("| MISSED | MISSED |")
    assert "mean of 1 analogue runs" in lines[4] and "0.79 / 6.5" in lines[4] and "met (<= 22)" in lines[4]


# --------------------------------------------------------------------------- measurement scatter, consistency
def _jittered_acoustic(streams, truth, sigma, seed=3, shift=None):
    """Acoustic maps whose blob centre is the target's plus Gaussian jitter of ``sigma`` px per axis
    (and, on frames in ``shift``, moved by that many px in x)."""
    r = np.random.default_rng(seed)
    T = len(truth)
    yy, xx = np.mgrid[:H, :W]
    ac = (0.02 * r.random((T, H, W))).astype(np.float32)
    for t in range(T):
        cx, cy = truth[t, 0] + BW / 2 + sigma * r.standard_normal(), truth[t, 1] + BH / 2 + sigma * r.standard_normal()
        if t == 0:
            cx, cy = truth[t, 0] + BW / 2, truth[t, 1] + BH / 2
        if shift and t in shift[0]:
            cx += shift[1]
        ac[t] += np.exp(-((xx - cx) ** 2 + (yy - cy) ** 2) / (2 * 3.0 ** 2))
    return {"visible": streams["visible"], "acoustic": ac}


@pytest.mark.arch_independent
def test_measurement_scatter_is_learnt_from_the_innovations():
    streams, truth = _streams(T=40, speed=(1.0, 0.25))
    sigma = 2.0
    fz = _adaptive(_jittered_acoustic(streams, truth, sigma), truth)
    prior = fz.rule.mods[1].variance
    _run(fz, _jittered_acoustic(streams, truth, sigma))
    v_vis, v_ac = (m.variance for m in fz.rule.mods)
    # the acoustic map's learnt scatter is its jitter (per axis), not its lobe's width; the sharp video
    # peak's stays small; neither vouches for itself through the fused estimate it dominates
    assert 0.4 * sigma ** 2 <= v_ac <= 2.5 * sigma ** 2, (prior, v_ac)
    assert v_vis < 1.0 < v_ac


@pytest.mark.arch_independent
def test_a_modality_a_few_pixels_off_the_target_is_not_averaged_in():
    streams, truth = _streams(T=24, speed=(1.0, 0.25))
    moved = (18, 19, 20)
    # 5 px: under half the box diagonal, but far outside both modalities' learnt scatter
    st = _jittered_acoustic(streams, truth, 0.0, shift=(moved, 5.0))
    steps, boxes = _run(_adaptive(st, truth), st)
    assert _err(boxes, truth)[list(moved)].max() <= 1.0
    w = np.stack([s.weights for s in steps])
    assert (w[list(moved), 0] == 1.0).all()


@pytest.mark.arch_independent
def test_weights_figure_shows_the_terms(tmp_path):
    import matplotlib.image as mpimg

    from vibrotrack.pipeline.fusion.figures import plot_weights

    streams, truth = _streams(T=8, silent=(4, 5))
    steps, _ = _run(_adaptive(streams, truth), streams)
    w = np.stack([s.weights for s in steps])
    plain = plot_weights(w, ["visible", "acoustic"], tmp_path / "plain.png")
    why = plot_weights(w, ["visible", "acoustic"], tmp_path / "why.png", terms=weight_terms(steps),
                       modes=[s.explanation["mode"] for s in steps])
    assert mpimg.imread(why).shape[0] > 1.8 * mpimg.imread(plain).shape[0]  # one panel per modality below


@pytest.mark.arch_independent
def test_scale_estimation_is_off_by_default_and_follows_an_approach_when_on(tmp_path):
    from vibrotrack.pipeline.fusion.trackers import FusionTracker

    from vibrotrack.pipeline.fusion.evaluate import load_sequence
    from vibrotrack.pipeline.synth.stress import make_stress_sequence

    assert AdaptiveParameters().scale_step == 0
    # 320 x 240: a box of ~28 px, whose 5 % steps are more than a pixel
    make_stress_sequence("approach", tmp_path / "approach", seed=1, size=(320, 240), duration=1.5, maps="psf")
    seq = load_sequence(tmp_path / "approach")
    vis, ac, truth = seq["visible"], seq["acoustic"], seq["truth"]
    streams = {"visible": vis, "acoustic": ac}
    growth = truth[-1, 2] / truth[0, 2]
    assert growth > 1.15
    scales = {}
    for step in (0.0, 0.05):
        fz = FusionTracker({"visible": vis[0], "acoustic": ac[0]}, truth[0], fps=seq["fps"], matcher=MATCHER,
                           adaptive={"scale_step": step})
        steps, boxes = _run(fz, streams)
        scales[step] = steps[-1].explanation["scale"]
        np.testing.assert_allclose(boxes[-1, 2], fz.trackers[0].box_w * scales[step], rtol=1e-6)
    assert scales[0.0] == 1.0
    assert abs(scales[0.05] - growth) < 0.7 * abs(1.0 - growth)  # a good part of the way to the true size


def _lookalike_streams(seed, T=40, speed=1.0, loudness=(0.2, 1.0), noise=0.15):
    """A still target that makes a fluctuating sound (each frame's loudness drawn from ``loudness``
    times the first's scale, over noise) and an identical look-alike that walks across in front of
    it at ``speed`` px/frame, covering it at frame 10, silent. Where the template follows the
    look-alike, the acoustic map stays with the target, but on any one frame often too weakly to
    win the parting."""
    h, w, bw, bh = 72, 120, 10, 8
    r = np.random.default_rng(seed)
    tex = r.integers(60, 255, (bh, bw, 3)).astype(np.uint8)
    vis = r.integers(0, 25, (T, h, w, 3)).astype(np.uint8)
    ac = (noise * r.random((T, h, w))).astype(np.float32)
    yy, xx = np.mgrid[:h, :w]
    tx, ty = 40, 30
    for t in range(T):
        vis[t, ty:ty + bh, tx:tx + bw] = tex
        lx = int(round(tx + speed * (t - 10)))
        if 0 <= lx and lx + bw <= w:
            vis[t, ty:ty + bh, lx:lx + bw] = tex  # drawn last: in front
        ac[t] += r.uniform(*loudness) * np.exp(-((xx - tx - bw / 2) ** 2 + (yy - ty - bh / 2) ** 2) / (2 * 4.0 ** 2))
    return {"visible": vis, "acoustic": ac}, np.tile([tx, ty, bw, bh], (T, 1)).astype(np.float64)


@pytest.mark.arch_independent
def test_a_track_led_away_by_a_look_alike_returns_to_the_sound():
    """The test between the fused track and the acoustic's own track (``_contest``): frame after
    frame the sound is at the target and the video sees a face at both places, so the evidence adds
    up to the target's side even where no single frame wins the parting. Without the test the track
    ends 29 px off, on the look-alike, for seeds 0, 4, 7 and 8; with it every seed ends on the target."""
    ends, recovered, reported = [], 0, 0
    for seed in range(10):
        streams, truth = _lookalike_streams(seed)
        steps, boxes = _run(_adaptive(streams, truth), streams)
        err = _err(boxes, truth)
        ends.append(float(err[-10:].max()))
        recovered += err.max() > 5.0 and "reseeded" in [s.explanation["mode"] for s in steps[15:]]
        # the test is reported while it runs: the acoustic's own track, and the evidence gathered
        gathered = [s.explanation["rival_evidence"] for s in steps if s.explanation["rival"] == "acoustic"]
        assert all(0.0 <= g < 1.0 for g in gathered)
        reported += any(g > 0.0 for g in gathered)
    assert max(ends) <= 1.5, np.round(ends, 1)
    assert recovered >= 3  # the look-alike did lead the track away, and the test brought it back
    assert reported >= 3


@pytest.mark.arch_independent
def test_a_contest_needs_accumulated_odds():
    with pytest.raises(ValueError, match="contest_odds"):
        AdaptiveParameters(contest_odds=1.0)
    for floor in (0.0, 1.5):
        with pytest.raises(ValueError, match="evidence_floor"):
            AdaptiveParameters(evidence_floor=floor)
