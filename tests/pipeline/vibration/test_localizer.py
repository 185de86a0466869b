"""VibrationLocalizer end to end on small synthetic fan scenes (the vibration paper §3), and its validation."""

import numpy as np
import pytest

from vibrotrack.pipeline.errors import InputError
from vibrotrack.pipeline.vibration.localizer import TABLE_COLUMNS, SourceBroke, VibrationLocalizer
from vibrotrack.pipeline.synth.hfr import Fan, render_fan_scene

FPS = 2000.0


def paper_localizer(**kw):
    """the vibration paper §3.1 parameters: f0 = 110 +- 10 Hz, T0 = 9 ms, dTf = 36 ms, theta1 = 30, theta2 = 0.5."""
    args = dict(fps=FPS, f0=110.0, half_width=10.0, t0=0.009, dtf=0.036, theta1=30.0, theta2=0.5)
    args.update(kw)
    return VibrationLocalizer(**args)


@pytest.fixture(scope="module")
def three_fans():
    """Target 37 rps (111 Hz flicker) off the pixel grid, distractors 44 rps (left) and 26 rps (right)."""
    fans = [Fan(center=(40.3, 30.6), radius=8.0, rps=37.0),
            Fan(center=(14.0, 30.0), radius=8.0, rps=44.0, phase_deg=25.0),
            Fan(center=(66.0, 31.0), radius=8.0, rps=26.0, phase_deg=70.0)]
    frames, truth, _ = render_fan_scene((60, 80), fps=FPS, n_frames=300, fans=fans, seed=11)
    return frames, truth, fans


def test_static_fan_centroid_within_one_pixel(three_fans):
    frames, truth, _ = three_fans
    loc = paper_localizer()
    res = loc.run(frames, chunk=70)
    tab = res.table
    assert set(tab) == set(TABLE_COLUMNS) and res.n_frames == 300
    valid = tab["valid"]
    assert not valid[:loc.warmup_frames()].any() and valid[loc.warmup_frames():].all()
    # detected on every valid frame, and nowhere during warm-up
    assert (tab["count"][valid] > 20).all()
    assert (tab["count"][~valid] == 0).all() and np.isnan(tab["cx"][~valid]).all()
    err = np.hypot(tab["cx"][valid] - truth["cx"][valid], tab["cy"][valid] - truth["cy"][valid])
    assert err.max() < 1.0, err.max()
    # the box is the fan's size (diameter 16 px, +-2 px)
    w = tab["x1"][valid] - tab["x0"][valid] + 1
    assert np.all(np.abs(w - 16) <= 2), w


def test_distractor_fans_not_detected(three_fans):
    frames, truth, fans = three_fans
    res = paper_localizer().run(frames, chunk=128, maps=[220, 299])
    for fr in (220, 299):
        V = res.maps[fr]["V"]
        yy, xx = np.mgrid[0:V.shape[0], 0:V.shape[1]]
        for fan in fans[1:]:
            near = np.hypot(xx - fan.center[0], yy - fan.center[1]) <= fan.radius + 2
            assert not V[near].any(), f"distractor at {fan.rps} rps detected at frame {fr}"
        target = np.hypot(xx - fans[0].center[0], yy - fans[0].center[1]) <= fans[0].radius + 2
        assert V[target].sum() > 20
        stray = np.flatnonzero(V & ~target)
        assert stray.size == 0, f"V set away from the target at flat pixel indices {stray[:4]}... ({stray.size} of {V.size})"
        # ratio on the target in the range the paper reports (0.7 .. ~1.3 for a hard-edged flicker)
        r = res.maps[fr]["ratio"][V]
        assert 0.7 < np.median(r) < 1.35


def test_distractor_is_a_real_flicker_source(three_fans):
    """The 26 rps fan (78 Hz) is found when the band is moved to it: the selectivity test above is not vacuous."""
    frames, _, fans = three_fans
    res = paper_localizer(f0=78.0).run(frames, chunk=300)
    v = res.detected()
    assert v.sum() > 50
    assert np.all(np.abs(res.table["cx"][v] - fans[2].center[0]) < 1.0)


@pytest.mark.parametrize("velocity", [150.0, -150.0])
def test_moving_fan_tracked_with_window_lag(velocity):
    loc = paper_localizer()
    fan = Fan(center=(40.0 - velocity * 0.1, 30.0), radius=8.0, rps=37.0, path={"kind": "linear", "velocity": (velocity, 0.0)})
    frames, truth, _ = render_fan_scene((60, 80), fps=FPS, n_frames=360, fans=[fan], seed=5)
    res = loc.run(frames, chunk=100)
    tab = res.table
    det = res.detected()
    assert det.sum() == 360 - loc.warmup_frames()
    # best lag (frames) between the detections and the truth
    lags = np.arange(0, 121)
    resid = [np.median(np.abs(np.interp(tab["frame"][det] - k, truth["frame"], truth["cx"]) - tab["cx"][det]))
             for k in lags]
    best = int(lags[np.argmin(resid)])
    window_lag = loc.lag_s * FPS  # 44 frames for n0 = 18, nf = 72
    filter_lag = loc.filter_delay_s * FPS  # ~45 frames for the 4-pole band-pass
    assert window_lag <= best <= window_lag + filter_lag, (best, window_lag, filter_lag)
    assert min(resid) < 0.5
    # y is not disturbed by the horizontal motion
    assert np.abs(tab["cy"][det] - 30.0).max() < 0.5


def test_chunking_does_not_change_the_result(three_fans):
    frames = three_fans[0][:240]
    a = paper_localizer().run(frames, chunk=240).table
    b = paper_localizer().run(frames, chunk=37).table
    for k in TABLE_COLUMNS:
        np.testing.assert_array_equal(a[k], b[k], err_msg=k)


def test_on_chunk_streams_every_frame(three_fans):
    seen = []
    paper_localizer().run(three_fans[0][:100], chunk=30, on_chunk=lambda tab, fr: seen.append((tab["frame"][0], fr.shape[0])))
    assert seen == [(0, 30), (30, 30), (60, 30), (90, 10)]


def test_source_breaking_midway_keeps_what_came_before(tmp_path):
    import cv2

    frames, _, _ = render_fan_scene((32, 32), fps=FPS, n_frames=30, fans=[Fan(center=(16, 16), radius=6)])
    for i, f in enumerate(frames):
        cv2.imwrite(str(tmp_path / f"f{i:03d}.png"), f)
    (tmp_path / "f017.png").write_bytes(b"not a png")
    with pytest.raises(SourceBroke) as e:
        paper_localizer().run(str(tmp_path), chunk=8)
    assert e.value.frame == 17 and "f017.png" in str(e.value) and "frame 17" in str(e.value)
    assert e.value.result.n_frames == 17
    np.testing.assert_array_equal(e.value.result.table["frame"], np.arange(17))


@pytest.mark.arch_independent
@pytest.mark.parametrize("kw, words", [
    (dict(f0=990.0, half_width=20.0), "Nyquist"),
    (dict(f0=5.0, half_width=10.0), "inside (0, 1000)"),
    (dict(half_width=0.0), "half_width must be > 0"),
    (dict(fps=-1.0), "fps must be > 0"),
    (dict(t0=0.0004), "n0 = round(t0 * fps) >= 2"),
    (dict(dtf=0.0001), "nf = round(dtf * fps) >= 1"),
    (dict(theta1=-1.0), "theta1 must be >= 0"),
    (dict(theta2=3.0), "theta2 must be <= 2"),
    (dict(theta2=float("nan")), "theta2 must be finite"),
    (dict(order=0), "order must be an integer"),
    (dict(f0="abc"), "f0 must be a number"),
])
def test_parameter_validation(kw, words):
    with pytest.raises(InputError) as e:
        paper_localizer(**kw)
    assert words in str(e.value)


@pytest.mark.arch_independent
def test_defaults_in_physical_units():
    loc = VibrationLocalizer(1000.0, 80.0, 20.0)
    assert loc.t0 == pytest.approx(1 / 80) and loc.dtf == pytest.approx(4 / 80)
    assert (loc.n0, loc.nf) == (12, 50) and loc.order == 2 and loc.sos.shape == (2, 6)
    p = loc.parameters()
    assert p["band_hz"] == [60.0, 100.0] and p["n0"] == 12


def test_fan_in_the_last_pixels_of_the_frame(arch):
    """A fan over the frame's last rows and columns (60x80: 4800 pixels, not a multiple of 128)
    is found in full: every pixel is processed, up to the last one (compared with the NumPy twin)."""
    from tolerances import assert_close
    from vibrotrack.kernels import reference

    fan = Fan(center=(74.0, 57.0), radius=8.0, rps=37.0)
    frames, _, _ = render_fan_scene((60, 80), fps=FPS, n_frames=260, fans=[fan], seed=11)
    loc = paper_localizer()
    res = loc.run(frames, chunk=130, maps=[259])
    ref = reference.VibrationFeature(loc.sos, (60, 80), loc.n0, loc.nf, loc.theta1, loc.theta2).process(frames, maps=[259])
    w = loc.warmup_frames()
    np.testing.assert_array_equal(res.table["count"][w:], ref.count[w:])
    assert_close(res.maps[259]["K"], ref.maps[259]["K"], arch, "uint8", err_msg="K map")
