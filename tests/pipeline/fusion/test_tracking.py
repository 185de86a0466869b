"""Template trackers, the chaotic-movement gate, fusion weights and the baselines (docs/method.md §2).

Synthetic streams are built here with NumPy (small frames): a textured target on a faint noise
background in the visible stream, a Gaussian blob of sound power in the acoustic stream.
"""


import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from vibrotrack.kernels import reference as ref
from vibrotrack.pipeline.fusion.baselines import VisibleParticleFilter, available_trackers, make_tracker
from vibrotrack.pipeline.errors import InputError
from vibrotrack.pipeline.fusion.trackers import FusionTracker, TemplateTracker, check_box, fusion_weights

H, W, BW, BH = 48, 64, 10, 8


def _texture(seed, h=BH, w=BW, channels=None):
    r = np.random.default_rng(seed)
    shape = (h, w) if channels is None else (h, w, channels)
    return r.integers(60, 255, shape).astype(np.uint8)


def _scene(T=12, seed=0, path=None, occlude=(), visible_distractor=(), acoustic_distractor=()):
    """Visible RGB (T, H, W, 3) uint8, acoustic (T, H, W) float32 and the true boxes (T, 4).

    ``occlude``: frames where the visible target is covered by a flat patch and a copy of it appears
    at (44, 30) (a distractor far away); ``visible_distractor``: frames with a degraded copy there;
    ``acoustic_distractor``: frames where the target is silent and
    another source sounds far away.
    """
    r = np.random.default_rng(seed)
    tex = _texture(seed + 1, channels=3)
    vis = r.integers(0, 20, (T, H, W, 3)).astype(np.uint8)
    ac = (0.01 * r.random((T, H, W))).astype(np.float32)
    yy, xx = np.mgrid[:H, :W]
    if path is None:
        path = [(6 + 2 * t, 10 + (t % 3)) for t in range(T)]
    truth = []
    for t, (x, y) in enumerate(path):
        truth.append((x, y, BW, BH))
        if t in occlude:
            vis[t, y:y + BH, x:x + BW] = 120
        else:
            vis[t, y:y + BH, x:x + BW] = tex
        if t in occlude:
            vis[t, 30:30 + BH, 44:44 + BW] = tex
        elif t in visible_distractor:  # a look-alike, less alike than the target itself
            vis[t, 30:30 + BH, 44:44 + BW] = tex
            vis[t, 30:32, 44:44 + BW] = 0
        cx, cy = x + BW / 2 - 0.5, y + BH / 2 - 0.5
        if t not in acoustic_distractor:
            ac[t] += np.exp(-((xx - cx) ** 2 + (yy - cy) ** 2) / (2 * 3.0 ** 2))
        else:
            ac[t] += 2.0 * np.exp(-((xx - 50) ** 2 + (yy - 35) ** 2) / (2 * 3.0 ** 2))
    return vis, ac.astype(np.float32), np.array(truth, np.float64)


def _run(tracker, streams):
    T = len(next(iter(streams.values())))
    first = tracker.start({k: v[0] for k, v in streams.items()})
    steps = [first] + [tracker.step({k: v[t] for k, v in streams.items()}) for t in range(1, T)]
    return steps, np.stack([s.box for s in steps])


# --------------------------------------------------------------------------- fusion weights
@pytest.mark.arch_independent
def test_weights_paper_two_modality_formula():
    s_vi, s_ai, sd_vi, sd_ai = 0.9, 0.6, 0.2, 0.1
    sigma = sd_vi / (sd_vi + sd_ai)  # paper eq. (6)
    w_vi = sigma * s_vi / (sigma * s_vi + (1 - sigma) * s_ai)  # eq. (7)
    w = fusion_weights([sd_vi, sd_ai], [s_vi, s_ai])
    assert w_vi == pytest.approx(0.75)
    np.testing.assert_allclose(w, [w_vi, 1 - w_vi], rtol=1e-12)


@pytest.mark.arch_independent
def test_weights_n_modalities_hand_computed():
    w = fusion_weights([0.1, 0.2, 0.3], [0.5, -0.2, 0.4])  # negative score counts as 0
    np.testing.assert_allclose(w, [0.05 / 0.17, 0.0, 0.12 / 0.17], rtol=1e-12)
    # batched over frames
    w2 = fusion_weights([[0.1, 0.2, 0.3], [0.0, 0.0, 0.0]], [[0.5, -0.2, 0.4], [0.3, 0.2, 0.1]])
    np.testing.assert_allclose(w2, [[0.05 / 0.17, 0.0, 0.12 / 0.17], [1 / 3, 1 / 3, 1 / 3]], rtol=1e-12)


@pytest.mark.arch_independent
@pytest.mark.parametrize("stds, scores", [([0, 0], [0.5, 0.9]), ([0.3, 0.2], [0, 0]), ([0.3, 0.2], [-0.4, -1]),
                                          ([0, 0], [0, 0])])
def test_weights_zero_denominator_equal(stds, scores):
    np.testing.assert_array_equal(fusion_weights(stds, scores), [0.5, 0.5])


@pytest.mark.arch_independent
def test_weights_one_flat_surface_gets_zero():
    np.testing.assert_allclose(fusion_weights([0.2, 0.0], [0.9, 0.0]), [1.0, 0.0])


@pytest.mark.arch_independent
@settings(max_examples=200, deadline=None)
@given(st.lists(st.tuples(st.floats(0, 1e3, allow_subnormal=True), st.floats(-1, 1)), min_size=1, max_size=6))
def test_weights_properties(pairs):
    stds, scores = zip(*pairs)
    w = fusion_weights(list(stds), list(scores))
    assert np.isfinite(w).all()
    assert ((w >= 0) & (w <= 1)).all()
    assert w.sum() == pytest.approx(1.0, abs=1e-12)


@pytest.mark.arch_independent
@pytest.mark.parametrize("stds, scores, msg", [([0.1, np.nan], [0.5, 0.5], "finite"), ([-0.1, 0.1], [1, 1], ">= 0"),
                                               ([0.1], [0.1, 0.2], "same shape"), ([], [], "at least one")])
def test_weights_bad_input(stds, scores, msg):
    with pytest.raises(ValueError, match=msg):
        fusion_weights(stds, scores)


# --------------------------------------------------------------------------- template tracker and gate
def test_template_tracker_follows_gray_target():
    vis, _, truth = _scene(T=10)
    gray = vis[..., 0].copy()
    tr = TemplateTracker(gray[0], truth[0], name="gray")
    steps = [tr.start(gray[0])] + [tr.step(gray[t]) for t in range(1, 10)]
    np.testing.assert_array_equal(np.stack([s.box for s in steps]), truth)
    assert not any(s.gated for s in steps)
    assert steps[0].score == pytest.approx(1.0, abs=1e-5)


def test_gate_threshold_is_box_diagonal():
    # box 3 x 4: D = 5. A jump of (3, 4) (= D) is accepted, (4, 4) (> D) is rejected.
    r = np.random.default_rng(3)
    tex = r.integers(50, 250, (4, 3)).astype(np.uint8)
    frames = r.integers(0, 10, (3, 30, 30)).astype(np.uint8)
    frames[0, 10:14, 10:13] = tex
    frames[1, 14:18, 13:16] = tex  # moved by (3, 4)
    frames[2, 22:26, 17:20] = tex  # moved by (4, 8) from there
    tr = TemplateTracker(frames[0], (10, 10, 3, 4))
    assert tr.gate_distance == 5.0
    tr.start(frames[0])
    s1 = tr.step(frames[1])
    assert (s1.x, s1.y, s1.gated) == (13, 14, False)
    s2 = tr.step(frames[2])
    assert s2.gated and (s2.x, s2.y) == (13, 14) and (s2.peak_x, s2.peak_y) == (17, 22)
    surf = ref.match_template(frames[2], tex)
    assert s2.score == pytest.approx(float(surf[14, 13]), abs=1e-4)  # S_t is the score at the kept position
    assert s2.peak_score == pytest.approx(float(surf.max()), abs=1e-4)
    assert s2.std == pytest.approx(float(surf.astype(np.float64).std()), rel=1e-3, abs=1e-5)
    # without the gate the jump is taken
    tr2 = TemplateTracker(frames[0], (10, 10, 3, 4), gate=False)
    tr2.start(frames[0])
    tr2.step(frames[1])
    assert (tr2.step(frames[2]).x, tr2.x) == (17, 17)


def test_rgb_modality_is_mean_of_channel_scores():
    vis, _, truth = _scene(T=2, visible_distractor=(1,))
    tr = TemplateTracker(vis[0], truth[0])
    tr.start(vis[0])
    s = tr.step(vis[1])
    tpl = vis[0, 10:18, 6:16]
    want = np.mean([ref.match_template(np.ascontiguousarray(vis[1][..., c]), np.ascontiguousarray(tpl[..., c]))
                    for c in range(3)], axis=0)
    assert (s.x, s.y) == tuple(int(v) for v in truth[1][:2])
    assert s.score == pytest.approx(float(want[s.y, s.x]), abs=1e-4)


def test_search_radius_ignores_far_peak_even_without_gate():
    vis, _, truth = _scene(T=3, occlude=(2,))
    free = TemplateTracker(vis[0], truth[0], gate=False)
    near = TemplateTracker(vis[0], truth[0], gate=False, search_radius=4)
    for tr in (free, near):
        tr.start(vis[0])
        tr.step(vis[1])
    assert (free.step(vis[2]).x, free.y) == (44, 30)  # jumped to the copy
    s = near.step(vis[2])
    assert abs(s.x - truth[1][0]) <= 4 and abs(s.y - truth[1][1]) <= 4


def test_template_update_policies():
    vis, _, truth = _scene(T=6)
    fixed = TemplateTracker(vis[0], truth[0])
    always = TemplateTracker(vis[0], truth[0], update="always")
    picky = TemplateTracker(vis[0], truth[0], update="score", update_threshold=1.01)
    t0 = fixed.template.copy()
    for tr in (fixed, always, picky):
        tr.start(vis[0])
        steps = [tr.step(vis[t]) for t in range(1, 6)]
        np.testing.assert_array_equal([s.box for s in steps], truth[1:])
    np.testing.assert_array_equal(fixed.template, t0)
    np.testing.assert_array_equal(picky.template, t0)  # threshold never reached
    x, y = int(truth[5][0]), int(truth[5][1])
    np.testing.assert_array_equal(always.template, vis[5, y:y + BH, x:x + BW])
    blend = TemplateTracker(vis[0], truth[0], update="always", update_rate=0.5)
    blend.start(vis[0])
    blend.step(vis[1])
    assert blend.template.dtype == np.uint8
    with pytest.raises(ValueError, match="update must be"):
        TemplateTracker(vis[0], truth[0], update="sometimes")
    with pytest.raises(ValueError, match="update_rate"):
        TemplateTracker(vis[0], truth[0], update_rate=0)


# --------------------------------------------------------------------------- fusion
def test_fusion_follows_acoustic_when_visible_is_occluded():
    occ = (5, 6, 7, 8)
    vis, ac, truth = _scene(T=12, occlude=occ)
    fz = FusionTracker({"visible": vis[0], "acoustic": ac[0]}, truth[0], fusion="paper")
    steps, boxes = _run(fz, {"visible": vis, "acoustic": ac})
    err = np.hypot(*(boxes[:, :2] - truth[:, :2]).T)
    vis_err = np.hypot(*(np.stack([s.modalities[0].box for s in steps])[:, :2] - truth[:, :2]).T)
    assert err.max() <= 1.5, err
    assert vis_err[list(occ)].max() > 5  # visible alone is lost (held at its last position)
    assert all(steps[t].modalities[0].gated for t in occ)  # the far copy was rejected by the gate
    w = np.stack([s.weights for s in steps])
    assert (w[list(occ), 1] > 0.9).all()
    np.testing.assert_allclose(w.sum(axis=1), 1.0)


def test_fusion_follows_visible_when_acoustic_has_distractor():
    dis = (4, 5, 6, 7, 8)
    vis, ac, truth = _scene(T=12, acoustic_distractor=dis)
    fz = FusionTracker({"visible": vis[0], "acoustic": ac[0]}, truth[0], fusion="paper")
    steps, boxes = _run(fz, {"visible": vis, "acoustic": ac})
    ac_err = np.hypot(*(np.stack([s.modalities[1].box for s in steps])[:, :2] - truth[:, :2]).T)
    err = np.hypot(*(boxes[:, :2] - truth[:, :2]).T)
    assert all(steps[t].modalities[1].gated for t in dis)  # the far source is rejected...
    assert ac_err[list(dis)].max() > 8  # ...and the acoustic estimate alone is held behind the target
    assert err.max() <= 1.5, err
    w = np.stack([s.weights for s in steps])
    assert (w[list(dis), 0] > 0.7).all()
    assert ac_err[-1] <= 1.5  # the acoustic tracker finds the target again when it sounds again
    # without the gate the acoustic tracker jumps to the other source, and pulls the fusion towards it
    nogate = FusionTracker({"visible": vis[0], "acoustic": ac[0]}, truth[0], gate=False, fusion="paper")
    steps2, _ = _run(nogate, {"visible": vis, "acoustic": ac})
    for t in dis:
        m = steps2[t].modalities[1]
        assert abs(m.x - 45.5) <= 1 and abs(m.y - 31.5) <= 1, (t, m)


def test_fusion_three_modalities_and_batch_equals_steps():
    vis, ac, truth = _scene(T=9, occlude=(4, 5))
    vib = (ac > 0.5).astype(np.uint8) * 255  # a V-like binary map
    streams = {"visible": vis, "acoustic": ac, "vibration": vib}
    a = FusionTracker({k: v[0] for k, v in streams.items()}, truth[0], fusion="paper")
    steps_a, boxes_a = _run(a, streams)
    b = FusionTracker({k: v[0] for k, v in streams.items()}, truth[0], fusion="paper")
    assert b.batchable
    b.start({k: v[0] for k, v in streams.items()})
    steps_b = b.step_batch({k: v[1:5] for k, v in streams.items()})
    steps_b += b.step_batch({k: v[5:] for k, v in streams.items()})
    np.testing.assert_allclose(np.stack([s.box for s in steps_b]), boxes_a[1:])
    np.testing.assert_allclose(np.stack([s.weights for s in steps_b]), np.stack([s.weights for s in steps_a[1:]]))
    assert [m.gated for s in steps_b for m in s.modalities] == [m.gated for s in steps_a[1:] for m in s.modalities]
    assert len(steps_a[0].weights) == 3


def test_feedback_sets_every_gate_to_fused_estimate():
    vis, ac, truth = _scene(T=4)
    fz = FusionTracker({"visible": vis[0], "acoustic": ac[0]}, truth[0], feedback=True, fusion="paper")
    assert not fz.batchable
    fz.start({"visible": vis[0], "acoustic": ac[0]})
    s = fz.step({"visible": vis[1], "acoustic": ac[1]})
    for tr in fz.trackers:
        assert (tr.x, tr.y) == (round(s.box[0]), round(s.box[1]))


def test_constant_frames_give_finite_equal_weights():
    vis = np.full((3, H, W, 3), 77, np.uint8)
    ac = np.zeros((3, H, W), np.float32)
    fz = FusionTracker({"visible": vis[0], "acoustic": ac[0]}, (30, 20, BW, BH), fusion="paper")
    steps, boxes = _run(fz, {"visible": vis, "acoustic": ac})
    for s in steps:
        np.testing.assert_array_equal(s.weights, [0.5, 0.5])
        assert all(m.std == 0 and m.score == 0 for m in s.modalities)
    assert np.isfinite(boxes).all()
    # the gate keeps the initial position against the arbitrary argmax (0, 0) of a flat surface
    np.testing.assert_array_equal(boxes[-1], [30, 20, BW, BH])


def test_fusion_bad_inputs():
    vis, ac, truth = _scene(T=2)
    with pytest.raises(InputError, match="one pixel grid"):
        FusionTracker({"visible": vis[0], "acoustic": ac[0, :40]}, truth[0])
    fz = FusionTracker({"visible": vis[0], "acoustic": ac[0]}, truth[0], fusion="paper")
    fz.start({"visible": vis[0], "acoustic": ac[0]})
    with pytest.raises(ValueError, match="missing modalities"):
        fz.step({"visible": vis[1]})
    with pytest.raises(ValueError, match="shape"):
        fz.step({"visible": vis[1, :40], "acoustic": ac[1]})
    with pytest.raises(ValueError, match="non-empty mapping"):
        FusionTracker({}, truth[0])


@pytest.mark.arch_independent
@pytest.mark.parametrize("box, msg", [((5, 5, 0, 4), "empty"), ((5, 5, -3, 4), "empty"), ((100, 5, 10, 10), "outside"),
                                      ((-20, -20, 10, 10), "outside"), ((1, 2, 3), "four numbers"),
                                      ((np.nan, 1, 2, 3), "finite")])
def test_check_box_bad(box, msg):
    with pytest.raises(InputError, match=msg):
        check_box(box, (H, W))


@pytest.mark.arch_independent
def test_check_box_clips_partly_outside():
    assert check_box((-3, 40, 10, 20), (H, W)) == (0, 40, 7, 8)


# --------------------------------------------------------------------------- baselines
@pytest.mark.arch_independent
def test_vpf_tracks_and_is_deterministic():
    r = np.random.default_rng(0)
    T = 10
    vis = np.full((T, H, W, 3), 40, np.uint8) + r.integers(0, 10, (T, H, W, 3)).astype(np.uint8)
    truth = []
    for t in range(T):
        x, y = 8 + 2 * t, 12 + t
        vis[t, y:y + BH, x:x + BW] = (220, 30, 30)
        vis[t, y + 2:y + 6, x + 3:x + 7] = (30, 30, 220)
        truth.append((x, y, BW, BH))
    truth = np.array(truth, float)
    runs = []
    for _ in range(2):
        tr = make_tracker("vpf", {"visible": vis[0]}, truth[0], n_particles=300, seed=7)
        runs.append(_run(tr, {"visible": vis})[1])
    np.testing.assert_array_equal(runs[0], runs[1])
    assert np.hypot(*(runs[0][:, :2] - truth[:, :2]).T).max() < 4
    other = _run(make_tracker("vpf", {"visible": vis[0]}, truth[0], n_particles=300, seed=8), {"visible": vis})[1]
    assert not np.array_equal(other, runs[0])


@pytest.mark.arch_independent
def test_vpf_histograms_match_opencv_bhattacharyya():
    import cv2

    r = np.random.default_rng(1)
    rgb = r.integers(0, 256, (H, W, 3)).astype(np.uint8)
    pf = VisibleParticleFilter(rgb, (4, 4, BW, BH))
    bins = pf.bin_image(rgb)
    hist = pf.histograms(bins, np.array([4, 20, 30]), np.array([4, 10, 30]))
    np.testing.assert_allclose(hist.sum(axis=1), 1.0)
    hsv = cv2.cvtColor(rgb, cv2.COLOR_RGB2HSV)
    roi = hsv[10:10 + BH, 20:20 + BW]
    cvh = cv2.calcHist([roi], [0, 1, 2], None, [8, 8, 4], [0, 180, 0, 256, 0, 256]).ravel()
    np.testing.assert_allclose(hist[1], cvh / cvh.sum(), atol=1e-12)
    d_ours = np.sqrt(max(1 - np.sqrt(hist[0] * hist[1]).sum(), 0))
    d_cv = cv2.compareHist(hist[0].astype(np.float32), hist[1].astype(np.float32), cv2.HISTCMP_BHATTACHARYYA)
    assert d_ours == pytest.approx(d_cv, abs=1e-5)


@pytest.mark.parametrize("name", ["mil", "camshift", "vtm"])
def test_opencv_and_template_baselines_run(name):
    vis, ac, truth = _scene(T=6)
    tr = make_tracker(name, {"visible": vis[0]}, truth[0])
    steps, boxes = _run(tr, {"visible": vis})
    assert boxes.shape == (6, 4) and np.isfinite(boxes).all()
    np.testing.assert_array_equal(boxes[0], truth[0])
    if name == "vtm":
        np.testing.assert_array_equal(boxes, truth)


@pytest.mark.arch_independent
def test_make_tracker_errors():
    vis, _, truth = _scene(T=1)
    with pytest.raises(InputError, match="unknown tracker"):
        make_tracker("nope", {"visible": vis[0]}, truth[0])
    with pytest.raises(ValueError, match="'visible'"):
        make_tracker("vtm", {"acoustic": vis[0, ..., 0]}, truth[0])
    with pytest.raises(TypeError, match="takes no options"):
        make_tracker("mil", {"visible": vis[0]}, truth[0], seed=1)
    missing = [n for n in ("kcf", "csrt", "medianflow", "tld", "boosting") if n not in available_trackers()]
    for n in missing:
        with pytest.raises(InputError, match="contrib"):
            make_tracker(n, {"visible": vis[0]}, truth[0])


def test_scale_option_reports_input_pixels():
    vis, ac, truth = _scene(T=6, occlude=(3, 4))
    H2, W2 = 2 * H, 2 * W  # upsample so that half scale sees the scene as built
    import cv2

    vis2 = np.stack([cv2.resize(f, (W2, H2), interpolation=cv2.INTER_NEAREST) for f in vis])
    ac2 = np.stack([cv2.resize(f, (W2, H2), interpolation=cv2.INTER_LINEAR) for f in ac])
    truth2 = truth * 2
    fz = FusionTracker({"visible": vis2[0], "acoustic": ac2[0]}, truth2[0], scale=0.5, fusion="paper")
    steps, boxes = _run(fz, {"visible": vis2, "acoustic": ac2})
    np.testing.assert_array_equal(boxes[:, 2:], truth2[:, 2:])
    assert np.hypot(*(boxes[:, :2] - truth2[:, :2]).T).max() <= 3.0
    vis_steps = [s.modalities[0] for s in steps]
    np.testing.assert_array_equal([(m.x, m.y) for m in vis_steps[:3]], truth2[:3, :2])
    assert vis_steps[3].gated and vis_steps[3].w == BW * 2
    tr = fz.trackers[0]
    tr.set_position(41, 20)
    assert (tr.x, tr.y) == (20, 10) and tr.position == (40.0, 20.0)
    with pytest.raises(ValueError, match="scale"):
        TemplateTracker(vis[0], truth[0], scale=0)
    with pytest.raises(ValueError, match="scale"):
        TemplateTracker(vis[0], truth[0], scale=1.5)


def test_modality_options_override_per_modality():
    vis, ac, truth = _scene(T=3)
    fz = FusionTracker({"visible": vis[0], "acoustic": ac[0]}, truth[0], modality_options={"acoustic": {"scale": 0.5}})
    assert [t.scale for t in fz.trackers] == [1.0, 0.5]
    steps, boxes = _run(fz, {"visible": vis, "acoustic": ac})
    assert np.hypot(*(boxes[:, :2] - truth[:, :2]).T).max() <= 2.0
    with pytest.raises(ValueError, match="not among the modalities"):
        FusionTracker({"visible": vis[0]}, truth[0], modality_options={"acoustic": {"scale": 0.5}})
