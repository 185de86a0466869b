"""The synthetic HFR renderer: shapes, determinism, flicker frequencies and the imaging knobs."""

import json

import numpy as np
import pytest

from vibrotrack.pipeline.synth.hfr import Fan, render_fan_scene, render_multicopter_scene, write_scene

#: No Taichi kernel, array or process here: these tests run once, in the cpu half (tests/conftest.py).
pytestmark = pytest.mark.arch_independent


def dominant_hz(series, fps):
    x = series.astype(np.float64) - series.mean()
    spec = np.abs(np.fft.rfft(x * np.hanning(len(x))))
    return np.fft.rfftfreq(len(x), 1 / fps)[np.argmax(spec)]


def test_fan_scene_shapes_truth_and_determinism():
    a, ta, pa = render_fan_scene((40, 56), fps=2000, n_frames=50, seed=3, background="texture")
    b, _, _ = render_fan_scene((40, 56), fps=2000, n_frames=50, seed=3, background="texture")
    c, _, _ = render_fan_scene((40, 56), fps=2000, n_frames=50, seed=4, background="texture")
    assert a.shape == (50, 40, 56) and a.dtype == np.uint8
    np.testing.assert_array_equal(a, b)
    assert not np.array_equal(a, c)
    assert ta["cx"].shape == (50,) and ta["flicker_hz"] == pytest.approx(111.0)
    assert [f["flicker_hz"] for f in ta["fans"]] == pytest.approx([111.0, 132.0, 78.0])
    assert pa["kind"] == "fan" and pa["n_frames"] == 50
    json.dumps(pa)  # JSON-ready
    # the params reproduce the scene
    kw = {k: v for k, v in pa.items() if k not in ("kind", "duration")}
    kw["size"] = tuple(kw["size"])
    np.testing.assert_array_equal(render_fan_scene(**kw)[0], a)


@pytest.mark.parametrize("blades, rps", [(3, 37.0), (2, 45.0), (4, 20.0)])
def test_blade_pass_frequency(blades, rps):
    fan = Fan(center=(20, 20), radius=14, blades=blades, rps=rps)
    frames, truth, _ = render_fan_scene((40, 40), fps=2000, n_frames=400, fans=[fan], noise=0.0)
    px = frames[:, 20, 20 + 9]  # inside the blade annulus
    assert dominant_hz(px, 2000) == pytest.approx(blades * rps, abs=5.0)


def test_imaging_knobs():
    fan = Fan(center=(24, 24), radius=12, rps=37)
    base, _, _ = render_fan_scene((48, 48), n_frames=20, fans=[fan], noise=0.0)
    dark, _, _ = render_fan_scene((48, 48), n_frames=20, fans=[fan], noise=0.0, brightness=0.5)
    bright, _, _ = render_fan_scene((48, 48), n_frames=20, fans=[fan], noise=0.0, brightness=3.0)
    blur, _, _ = render_fan_scene((48, 48), n_frames=20, fans=[fan], noise=0.0, blur_sigma=3.0)
    noisy, _, _ = render_fan_scene((48, 48), n_frames=20, fans=[fan], noise=5.0)
    assert abs(dark.astype(float).mean() - 0.5 * base.astype(float).mean()) < 1.0
    assert bright.max() == 255  # saturates
    assert blur.std(axis=0).mean() < base.std(axis=0).mean()
    assert 3.5 < (noisy.astype(float) - base).std() < 6.5
    # tilt squashes the fan across its tilt axis (axis 0 deg: squashed vertically)
    tilted, _, _ = render_fan_scene((48, 48), n_frames=40, fans=[Fan(center=(24, 24), radius=12, tilt_deg=60, axis_deg=0)], noise=0.0)
    on = tilted.max(axis=0) > 60
    rows, cols = np.nonzero(on)
    assert np.ptp(rows) + 1 == pytest.approx(24 * 0.5, abs=2) and np.ptp(cols) + 1 == pytest.approx(24, abs=2)
    # scale grows the fan about the image centre
    big, tb, _ = render_fan_scene((48, 48), n_frames=40, fans=[Fan(center=(23.5, 23.5), radius=8)], noise=0.0, scale=1.5)
    cols = np.nonzero((big.max(axis=0) > 60).any(axis=0))[0]
    assert np.ptp(cols) + 1 == pytest.approx(24, abs=2) and tb["radius"] == 12


def test_motion_paths_and_moving_background():
    fan = Fan(center=(20, 20), radius=6, path={"kind": "linear", "velocity": (200.0, 0.0)})
    frames, truth, _ = render_fan_scene((40, 60), fps=2000, n_frames=100, fans=[fan], noise=0.0)
    np.testing.assert_allclose(truth["cx"][-1] - truth["cx"][0], 200.0 * 99 / 2000, atol=1e-6)
    cols = np.nonzero(frames[-1].max(axis=0) > 60)[0]
    assert abs(cols.mean() - truth["cx"][-1]) < 1.5
    still, _, _ = render_fan_scene((40, 60), n_frames=30, fans=[Fan(center=(-50, -50), radius=4)],
                                   background="wallpaper", noise=0.0)
    moving, _, _ = render_fan_scene((40, 60), n_frames=30, fans=[Fan(center=(-50, -50), radius=4)], background="wallpaper",
                                    background_motion={"kind": "linear", "velocity": (400.0, 0.0)}, noise=0.0)
    assert np.ptp(still.astype(int), axis=0).max() == 0  # a static wallpaper does not change
    assert np.ptp(moving.astype(int), axis=0).max() > 50


def test_multicopter_scene():
    frames, truth, params = render_multicopter_scene((96, 128), fps=1000, n_frames=200, seed=2, people=3)
    assert frames.shape == (200, 96, 128) and frames.dtype == np.uint8
    assert truth["props"].shape == (200, 4, 2) and truth["box"].shape == (200, 4)
    assert np.all((truth["flap_hz"] >= 76) & (truth["flap_hz"] <= 100))
    # the propeller discs flicker in the 80-100 Hz band
    hub = truth["props"][100, 1]
    px = frames[:, int(round(hub[1])), int(round(hub[0] + 3))]
    assert 75 <= dominant_hz(px, 1000) <= 105
    # the background moves (people walk, trees sway): frames differ away from the drone
    far = np.ones((96, 128), bool)
    x0, y0, x1, y1 = truth["box"].min(0)[0], truth["box"].min(0)[1], truth["box"].max(0)[2], truth["box"].max(0)[3]
    far[max(int(y0) - 2, 0):int(y1) + 3, max(int(x0) - 2, 0):int(x1) + 3] = False
    assert (np.abs(frames[199].astype(int) - frames[0].astype(int))[far] > 20).sum() > 30
    again, _, _ = render_multicopter_scene((96, 128), fps=1000, n_frames=200, seed=2, people=3)
    np.testing.assert_array_equal(frames, again)
    json.dumps(params)


def test_write_scene(tmp_path):
    info = write_scene(tmp_path / "s.npy", render_fan_scene, size=(32, 32), n_frames=12, seed=1)
    a = np.load(info["frames"])
    b, truth, _ = render_fan_scene((32, 32), n_frames=12, seed=1)
    np.testing.assert_array_equal(a, b)
    lines = (tmp_path / "s.csv").read_text().splitlines()
    assert lines[0] == "frame,cx,cy" and len(lines) == 13
    assert json.loads((tmp_path / "s.json").read_text())["fps"] == 2000.0
    with pytest.raises(ValueError, match=".npy"):
        write_scene(tmp_path / "s.avi", render_fan_scene, n_frames=2)


@pytest.mark.parametrize("moving", [False, True])
def test_fan_coverage_is_the_fraction_of_covered_samples(moving):
    """Each pixel's blade / hub value is the share of its S x ss x ss samples inside a blade / the hub."""
    import math

    from vibrotrack.pipeline.synth.hfr import _fan_coverage

    fan = Fan(center=(6.0, 5.0), radius=5.0, blades=3, blade_duty=0.4, hub=0.3, tilt_deg=30.0, axis_deg=60.0)
    B, S, ss, box = 2, 3, 2, (0, 0, 12, 11)
    centers = np.tile(np.array(fan.center), (B, S, 1))
    if moving:
        centers[..., 0] += 0.37 * np.arange(B * S).reshape(B, S)
    angles = np.linspace(0.0, 1.3, B * S).reshape(B, S)
    blade, hub = _fan_coverage(fan, centers, angles, box, ss)
    psi, squash = math.radians(fan.axis_deg), math.cos(math.radians(fan.tilt_deg))
    for b, y, x in [(0, 5, 6), (1, 5, 9), (0, 2, 4), (1, 8, 3), (0, 5, 7), (1, 0, 0)]:
        n_blade = n_hub = 0
        for s in range(S):
            for oy in ((np.arange(ss) + 0.5) / ss - 0.5):
                for ox in ((np.arange(ss) + 0.5) / ss - 0.5):
                    dx, dy = x + ox - centers[b, s, 0], y + oy - centers[b, s, 1]
                    u = dx * math.cos(psi) + dy * math.sin(psi)
                    v = (-dx * math.sin(psi) + dy * math.cos(psi)) / squash
                    r, turn = math.hypot(u, v), (math.atan2(v, u) - angles[b, s]) * fan.blades / (2 * math.pi)
                    n_hub += r <= fan.hub * fan.radius
                    n_blade += fan.hub * fan.radius < r <= fan.radius and turn - math.floor(turn) < fan.blade_duty
        n = S * ss * ss
        assert (blade[b, y, x], hub[b, y, x]) == pytest.approx((n_blade / n, n_hub / n)), (b, y, x)
    assert blade.shape == hub.shape == (B, 11, 12) and blade.dtype == np.float32
    assert 0 < blade.max() <= 1 and hub.max() == 1
