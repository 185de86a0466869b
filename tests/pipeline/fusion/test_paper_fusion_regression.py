"""``FusionTracker(fusion="paper")`` reproduces the paper's rule bit for bit (docs/method.md §2).

``tests/data/paper_fusion_regression.npz`` holds a fixed 14-frame scene (48 x 64 RGB video and a
48 x 64 acoustic stream: a textured target that is occluded while a copy of it shows elsewhere,
a look-alike, the target falling silent while another source sounds) and the outputs of the
paper-rule tracker on it, in several configurations (:data:`CONFIGS`), for the OpenCV twin matcher
(``kernels.reference.TemplateMatcher``) and the default Taichi matcher. Positions and gate decisions
are compared exactly; scores, spreads, weights and boxes to float32 rounding: the Taichi kernel's
summation order depends on the arch, and OpenCV picks its SIMD code by the CPU (the twin's numbers
differ in the last float32 bits between a Xeon with AVX-512, where the file was written, and an AMD
EPYC with AVX2: boxes by up to 1.3e-6 px, weights by 1.3e-7).

The file was written by :func:`expected` (``python tests/pipeline/fusion/test_paper_fusion_regression.py``) from
the tracker of docs/method.md §2 before the adaptive rule was added beside it; regenerate it only
when the paper's rule itself is meant to change.
"""

from pathlib import Path

import numpy as np
import pytest

from vibrotrack.pipeline.fusion.trackers import FusionTracker

DATA = Path(__file__).parents[2] / "data" / "paper_fusion_regression.npz"

#: Tracker options exercised: the paper's defaults, the fused estimate fed back, a blended template
#: update, a restricted search, the acoustic map matched on a half-size grid.
CONFIGS = {
    "paper": {},
    "feedback": {"feedback": True},
    "update": {"update": "score", "update_threshold": 0.6, "update_rate": 0.5},
    "search": {"search_radius": 6},
    "acoustic-half": {"modality_options": {"acoustic": {"scale": 0.5}}},
}


def scene(T=14, H=48, W=64, bw=10, bh=8, seed=4):
    """Visible ``(T, H, W, 3)`` uint8, acoustic ``(T, H, W)`` float32, initial box."""
    r = np.random.default_rng(seed)
    tex = r.integers(60, 255, (bh, bw, 3)).astype(np.uint8)
    vis = r.integers(0, 30, (T, H, W, 3)).astype(np.uint8)
    ac = (0.02 * r.random((T, H, W))).astype(np.float32)
    yy, xx = np.mgrid[:H, :W]
    for t in range(T):
        x, y = 6 + 2 * t, 10 + (t % 4)
        vis[t, y:y + bh, x:x + bw] = 120 if t in (5, 6, 7) else tex
        if t in (5, 6, 7, 10):
            vis[t, 32:32 + bh, 46:46 + bw] = tex  # a copy far away
        if t in (3, 4):
            vis[t, 30:30 + bh, 40:40 + bw] = tex // 2 + 40  # a weaker look-alike
        if t in (8, 9, 10):
            ac[t] += 2.0 * np.exp(-((xx - 52) ** 2 + (yy - 38) ** 2) / 18.0)
        else:
            ac[t] += np.exp(-((xx - x - bw / 2) ** 2 + (yy - y - bh / 2) ** 2) / 18.0)
    return vis, ac, (6, 10, bw, bh)


def run(matcher, options, vis, ac, box):
    """Boxes ``(T, 4)``, weights ``(T, 2)`` and per-modality ``(T, 2, 6)`` records
    (x, y, score, std, peak score, gated) of the tracker on the scene."""
    kw = dict(options)
    if matcher is not None:
        kw["matcher"] = matcher
    fz = FusionTracker({"visible": vis[0], "acoustic": ac[0]}, box, **kw)
    steps = [fz.start({"visible": vis[0], "acoustic": ac[0]})]
    steps += [fz.step({"visible": vis[t], "acoustic": ac[t]}) for t in range(1, len(vis))]
    boxes = np.stack([s.box for s in steps])
    weights = np.stack([s.weights for s in steps])
    mods = np.array([[[m.x, m.y, m.score, m.std, m.peak_score, float(m.gated)] for m in s.modalities]
                     for s in steps], np.float64)
    return boxes, weights, mods


def _matchers():
    from vibrotrack import kernels
    from vibrotrack.kernels import reference

    return {"reference": reference.TemplateMatcher, "default": kernels.TemplateMatcher}


def expected():
    """Every configuration's outputs, keyed ``{matcher}/{config}/{boxes|weights|mods}``."""
    vis, ac, box = scene()
    out = {"visible": vis, "acoustic": ac, "box": np.array(box)}
    for mname, matcher in _matchers().items():
        for cname, opts in CONFIGS.items():
            b, w, m = run(matcher, opts, vis, ac, box)
            out[f"{mname}/{cname}/boxes"], out[f"{mname}/{cname}/weights"], out[f"{mname}/{cname}/mods"] = b, w, m
    return out


@pytest.fixture(scope="module")
def stored():
    with np.load(DATA) as z:
        return dict(z)


@pytest.mark.arch_independent
def test_fixture_scene_is_the_stored_one(stored):
    vis, ac, box = scene()
    np.testing.assert_array_equal(stored["visible"], vis)
    np.testing.assert_array_equal(stored["acoustic"], ac)
    np.testing.assert_array_equal(stored["box"], box)


@pytest.mark.arch_independent
def test_fixture_exercises_the_gate(stored):
    # the gate fires on both modalities somewhere, otherwise the comparison would miss that branch
    gated = stored["reference/paper/mods"][..., 5]
    assert gated[:, 0].any() and gated[:, 1].any()


def test_default_rule_is_adaptive_and_paper_is_asked_for_by_name(stored):
    vis, ac, box = stored["visible"], stored["acoustic"], stored["box"]
    first = {"visible": vis[0], "acoustic": ac[0]}
    default, paper = FusionTracker(first, box), FusionTracker(first, box, fusion="paper")
    assert default.fusion == "adaptive" and default.start(first).explanation is not None
    assert paper.fusion == "paper" and paper.start(first).explanation is None


@pytest.mark.parametrize("config", list(CONFIGS))
@pytest.mark.parametrize("matcher", ["reference", "default"])
def test_paper_rule_reproduces_stored_outputs(stored, matcher, config):
    kw = {**CONFIGS[config], "fusion": "paper"}
    boxes, weights, mods = run(_matchers()[matcher], kw, stored["visible"], stored["acoustic"], stored["box"])
    key = f"{matcher}/{config}"
    np.testing.assert_array_equal(mods[..., [0, 1, 5]], stored[f"{key}/mods"][..., [0, 1, 5]])
    if matcher == "reference":
        np.testing.assert_allclose(boxes, stored[f"{key}/boxes"], rtol=1e-6, atol=1e-5)
        np.testing.assert_allclose(weights, stored[f"{key}/weights"], rtol=1e-5, atol=1e-6)
        np.testing.assert_allclose(mods[..., 2:5], stored[f"{key}/mods"][..., 2:5], rtol=1e-5, atol=1e-6)
    else:
        np.testing.assert_allclose(mods[..., 2:5], stored[f"{key}/mods"][..., 2:5], rtol=1e-4, atol=1e-5)
        np.testing.assert_allclose(weights, stored[f"{key}/weights"], rtol=1e-4, atol=1e-5)
        np.testing.assert_allclose(boxes, stored[f"{key}/boxes"], rtol=0, atol=1e-3)


if __name__ == "__main__":
    from vibrotrack import kernels

    kernels.init("cpu")
    np.savez_compressed(DATA, **expected())
    print(f"wrote {DATA}")
