"""Correlation surfaces (docs/method.md §2.1-2.2): Taichi kernels against OpenCV's TM_CCOEFF_NORMED and properties.

Image sizes are chosen so that few FFT sizes are compiled (the direct path takes the template size
at run time: one kernel per dtype). The CPU one-launch kernel's forms take the longest to compile:
the tests of each form set run in one pytest-xdist group (tests/conftest.py), and the groups share
no forms.
"""

import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from vibrotrack import kernels
from vibrotrack.kernels._correlation import core, matcher, spectral
from vibrotrack.kernels import reference as ref

PARITY = 1e-4  # max abs difference to the OpenCV twin
BOUND = 1.0 + 1e-6
H, W = 37, 45  # odd; every template below gives FFT sizes N0 = 64, N1 in {32, 64}


def _image(rng, dtype, shape):
    if dtype == np.uint8:
        return rng.integers(0, 256, shape, dtype=np.uint8)
    if dtype == np.uint16:
        return rng.integers(0, 65536, shape, dtype=np.uint16)
    return (rng.standard_normal(shape) * 40 + 100).astype(np.float32)


def _check_surface(s, shape):
    assert s.dtype == np.float32 and s.shape == shape
    assert np.isfinite(s).all()
    assert s.min() >= -BOUND and s.max() <= BOUND


@pytest.mark.parametrize("dtype", [np.uint8, np.uint16, np.float32])
@pytest.mark.parametrize("method", ["direct", "fft"])
def test_gray_parity_with_cv2(rng, dtype, method):
    img = _image(rng, dtype, (H, W))
    for th, tw in [(1, 1), (1, 7), (5, 3), (12, 17), (36, 1), (H, W), (H - 2, W - 5)]:
        y, x = rng.integers(0, H - th + 1), rng.integers(0, W - tw + 1)
        tpl = img[y:y + th, x:x + tw].copy()
        got = kernels.match_template(img, tpl, method=method)
        want = ref.match_template(img, tpl)
        _check_surface(got, want.shape)
        np.testing.assert_array_less(np.abs(got.astype(np.float64) - want), PARITY,
                                     err_msg=f"{dtype.__name__} {method} template {th}x{tw}")
        assert got[y, x] > 1 - 1e-5 or tpl.std() == 0


def test_denominators_one_form_for_every_template_width(rng, monkeypatch, arch):
    # the CPU window sums shift by w % 8 lanes: the shift is chosen at run time, so templates of
    # eight widths (every shift) take one compiled form and match OpenCV
    variants = []
    real = matcher.inv_std_kernel_x

    def spy(*key):
        variants.append(key)
        return real(*key)

    monkeypatch.setattr(matcher, "inv_std_kernel_x", spy)
    img = _image(rng, np.uint8, (H, W))
    for tw in range(9, 17):
        tpl = img[4:13, 3:3 + tw].copy()
        got = kernels.match_template(img, tpl, method="fft")
        np.testing.assert_array_less(np.abs(got.astype(np.float64) - ref.match_template(img, tpl)), PARITY)
    if arch == "cpu":
        assert len(variants) == 8 and len(set(variants)) == 1, variants


@pytest.mark.parametrize("dtype", [np.uint16, np.float32])
def test_two_pixel_windows_exact(rng, dtype):
    """A 1x2 template scores exactly +-1 wherever the two pixels differ. OpenCV's float32 numerator
    gets some of these wrong on bright uint16/float data, where a window's variance is ~1e-7 of its
    energy; the direct path with exact denominators does not. (An FFT numerator, ours or OpenCV's,
    carries an absolute error ~1e-7 of the whole frame's deviations, too coarse for such windows.)"""
    method = "direct"
    img = _image(rng, dtype, (H, W))
    tpl = np.array([[3, 10]], dtype)
    got = kernels.match_template(img, tpl, method=method)
    a, b = img[:, :-1].astype(np.float64), img[:, 1:].astype(np.float64)
    want = np.sign(b - a)
    assert np.abs(got - want).max() <= PARITY


@pytest.mark.parametrize("dtype", [np.uint8, np.float32])
def test_parity_with_raw_cv2(rng, dtype):
    """Straight against cv2.matchTemplate (which takes uint8 and float32 as they are)."""
    import cv2

    img = _image(rng, dtype, (H, W))
    for th, tw in [(3, 4), (11, 20), (H, W)]:
        tpl = _image(rng, dtype, (th, tw))
        want = cv2.matchTemplate(img, tpl, cv2.TM_CCOEFF_NORMED)
        for method in ("direct", "fft"):
            assert np.abs(kernels.match_template(img, tpl, method=method) - want).max() <= PARITY


@pytest.mark.parametrize("method", ["direct", "fft"])
@pytest.mark.parametrize("dtype", [np.uint8, np.float32])
def test_rgb_parity_and_channel_mean(rng, method, dtype):
    img = _image(rng, dtype, (H, W, 3))
    for th, tw in [(1, 3), (7, 13), (H, W)]:
        tpl = _image(rng, dtype, (th, tw, 3))
        got = kernels.match_template(img, tpl, method=method)
        want = ref.match_template(img, tpl)
        _check_surface(got, want.shape)
        assert np.abs(got - want).max() <= PARITY
        # the channel mean, as docs/method.md §2.1 says (not OpenCV's pooled 3-channel score)
        per = np.mean([ref.match_template(np.ascontiguousarray(img[..., c]), np.ascontiguousarray(tpl[..., c]))
                       for c in range(3)], axis=0)
        assert np.abs(got - per).max() <= PARITY
    # a flat template channel contributes 0 to the mean
    tpl = _image(rng, dtype, (6, 9, 3))
    tpl[..., 1] = 50
    got = kernels.match_template(img, tpl, method=method)
    assert np.abs(got - ref.match_template(img, tpl)).max() <= PARITY
    assert got.max() <= 2 / 3 + 1e-6


def test_mixed_dtypes_and_batch(rng):
    frames = _image(rng, np.uint8, (3, H, W))
    tpl = frames[1, 4:15, 9:30].astype(np.float32)
    for method in ("direct", "fft"):
        got = kernels.match_template(frames, tpl, method=method)
        assert got.shape == (3, H - 10, W - 20)
        for t in range(3):
            assert np.abs(got[t] - ref.match_template(frames[t], tpl)).max() <= PARITY
    m = kernels.TemplateMatcher(tpl, (H, W))
    np.testing.assert_allclose(m.surface(frames), got, atol=1e-5)
    np.testing.assert_allclose(m.surface(frames[2]), got[2], atol=1e-5)


def test_large_bright_frame_denominators(rng):
    """4K frame of values near 255: exact window sums keep the scores right (float32 prefix sums
    of I^2 would be ~5e11 with a step of ~3e4, far coarser than a window's variance)."""
    img = rng.integers(250, 256, (2160, 3840), dtype=np.uint8)
    y0, x0, th, tw = 1500, 2900, 3, 5
    tpl = img[y0:y0 + th, x0:x0 + tw].copy()
    got = kernels.match_template(img, tpl, method="direct")
    assert got.shape == (2160 - th + 1, 3840 - tw + 1)
    assert np.isfinite(got).all() and np.abs(got).max() <= BOUND
    st = kernels.surface_stats(got)
    assert (st.x, st.y) == (x0, y0) and st.max > 1 - 1e-5
    # exact float64 scores at sample positions
    t = tpl.astype(np.float64) - tpl.mean()
    ys = np.r_[rng.integers(0, got.shape[0], 150), y0, 0, got.shape[0] - 1]
    xs = np.r_[rng.integers(0, got.shape[1], 150), x0, 0, got.shape[1] - 1]
    for y, x in zip(ys, xs):
        win = img[y:y + th, x:x + tw].astype(np.float64)
        wz = win - win.mean()
        exact = (wz * t).sum() / np.sqrt((wz * wz).sum() * (t * t).sum())
        assert abs(got[y, x] - exact) <= PARITY, (y, x, got[y, x], exact)


@pytest.mark.xdist_group("ncc-720p")
def test_720p_fft_parity(rng, monkeypatch, arch):
    """A frame large enough for 1024-point transforms and long window sums (on lavapipe a shader
    loop past ~65k iterations stops silently: the kernels keep their work items short); on CPU, of
    matcher.PIPELINE_MIN_PIXELS and up, so it takes the one-launch kernel."""
    launched = _spy_pipeline(monkeypatch)
    img = _image(rng, np.uint8, (720, 1280))
    tpl = img[300:364, 500:564].copy()
    got = kernels.match_template(img, tpl, method="fft")
    assert np.abs(got - ref.match_template(img, tpl)).max() <= PARITY
    assert kernels.surface_stats(got).x == 500
    assert bool(launched) == (arch == "cpu")


def test_direct_batch_rgb_matches_fft(rng):
    frames = _image(rng, np.uint8, (2, H, W, 3))
    tpl = frames[0, 3:12, 5:16].copy()
    a = kernels.match_template(frames, tpl, method="direct")
    b = kernels.match_template(frames, tpl, method="fft")
    assert a.shape == (2, H - 8, W - 10)
    assert np.abs(a - b).max() <= PARITY
    assert a[0, 3, 5] > 1 - 1e-5


# --------------------------------------------------------------------------- properties
@pytest.mark.parametrize("method", ["direct", "fft"])
def test_properties(rng, method):
    img = _image(rng, np.uint8, (H, W))
    y, x = 9, 14
    tpl = img[y:y + 10, x:x + 12].copy()
    s = kernels.match_template(img, tpl, method=method)
    st = kernels.surface_stats(s)
    assert (st.x, st.y) == (x, y) and abs(st.max - 1) <= 1e-5
    # the inverted image scores -1 there
    inv = kernels.match_template(255 - img, tpl, method=method)
    assert abs(inv[y, x] + 1) <= 1e-5 and inv.argmin() == np.ravel_multi_index((y, x), inv.shape)
    # shifting the image shifts the argmax
    dy, dx = 3, -5
    shifted = np.roll(img, (dy, dx), axis=(0, 1))
    st2 = kernels.surface_stats(kernels.match_template(shifted, tpl, method=method))
    assert (st2.x, st2.y) == (x + dx, y + dy)
    # constant regions score 0, a constant template scores 0 everywhere
    flat = img.copy()
    flat[:20, :25] = 77
    s3 = kernels.match_template(flat, tpl[:6, :7], method=method)
    assert np.all(s3[:20 - 6 + 1, :25 - 7 + 1] == 0)
    _check_surface(s3, s3.shape)
    assert np.all(kernels.match_template(img, np.full((5, 4), 9, np.uint8), method=method) == 0)
    black = np.zeros((H, W), np.float32)
    assert np.all(kernels.match_template(black, tpl.astype(np.float32), method=method) == 0)


def test_auto_picks_both_paths():
    assert matcher.choose_method((480, 640), (3, 3)) == "direct"
    assert matcher.choose_method((480, 640), (64, 64)) == "fft"
    m = kernels.TemplateMatcher(np.arange(12, dtype=np.uint8).reshape(3, 4), (H, W))
    assert m.method in ("direct", "fft")


# --------------------------------------------------------------------------- statistics
def test_surface_stats_ties_region_batch(rng):
    s = rng.uniform(-1, 1, (2, 20, 30)).astype(np.float32)
    s[0, 5, 7] = s[0, 5, 3] = s[0, 12, 1] = 1.0  # ties: minMaxLoc takes the first in row-major order
    s[1, 2, 2] = 0.99
    for region in (None, (4, 4, 10, 10), (-3, -3, 9, 8), (25, 15, 100, 100), (0, 6, 30, 14)):
        got = kernels.surface_stats(s, region)
        want = ref.surface_stats(s, region)
        np.testing.assert_array_equal(got.x, want.x)
        np.testing.assert_array_equal(got.y, want.y)
        np.testing.assert_array_equal(got.max, want.max)
        np.testing.assert_allclose(got.mean, want.mean, atol=1e-9)
        np.testing.assert_allclose(got.std, want.std, atol=1e-9)
        one = kernels.surface_stats(s[0], region)
        assert (one.x, one.y, one.max) == (int(want.x[0]), int(want.y[0]), float(want.max[0]))
        assert isinstance(one.x, int) and isinstance(one.mean, float)
    assert (kernels.surface_stats(s[0]).x, kernels.surface_stats(s[0]).y) == (3, 5)
    surf, st = kernels.TemplateMatcher(np.eye(5, dtype=np.uint8) * 200, (H, W)).stats(
        _image(rng, np.uint8, (H, W)), region=(1, 2, 5, 5))
    assert 1 <= st.x < 6 and 2 <= st.y < 7 and st.max == surf[2:7, 1:6].max()


# --------------------------------------------------------------------------- errors
@pytest.mark.parametrize("impl", ["kernel", "reference"])
def test_errors(rng, impl):
    mod = kernels if impl == "kernel" else ref
    img = _image(rng, np.uint8, (H, W))
    tpl = img[:5, :5].copy()
    mt = mod.match_template
    cases = [
        (ValueError, "larger", lambda: mt(img[:4], tpl)),
        (ValueError, "empty", lambda: mt(np.zeros((0, 5), np.uint8), tpl[:0, :0])),
        (ValueError, "empty", lambda: mt(img, tpl[:0])),
        (ValueError, "channel", lambda: mt(img, np.stack([tpl] * 3, -1))),
        (ValueError, "channel", lambda: mt(np.stack([img] * 3, -1), tpl)),
        (ValueError, "finite", lambda: mt(np.full((H, W), np.nan, np.float32), tpl)),
        (ValueError, "finite", lambda: mt(img, np.full((3, 3), np.inf, np.float32))),
        (TypeError, "dtype", lambda: mt(img.astype(np.float64), tpl)),
        (TypeError, "dtype", lambda: mt(img, tpl.astype(np.int32))),
        (TypeError, "NumPy", lambda: mt(img.tolist(), tpl)),
        (ValueError, "(h, w)", lambda: mt(img, tpl[0])),
        (ValueError, "(H, W)", lambda: mt(img[None, None], tpl)),
        (ValueError, "method", lambda: mt(img, tpl, method="dft")),
        (ValueError, "shape", lambda: mod.TemplateMatcher(tpl, (H, W)).surface(img[:-1])),
        (ValueError, "larger", lambda: mod.TemplateMatcher(tpl, (4, 4))),
        (ValueError, "overlap", lambda: mod.surface_stats(np.zeros((4, 4), np.float32), (10, 10, 2, 2))),
        (ValueError, "finite", lambda: mod.surface_stats(np.full((4, 4), np.nan, np.float32))),
        (TypeError, "region", lambda: mod.surface_stats(np.zeros((4, 4), np.float32), (1, 2))),
        (ValueError, "(sh, sw)", lambda: mod.surface_stats(np.zeros(4, np.float32))),
    ]
    for exc, words, fn in cases:
        with pytest.raises(exc) as info:
            fn()
        assert words.lower() in str(info.value).lower(), (words, str(info.value))


@pytest.mark.parametrize("channels", [1, 3])
def test_matcher_stats_equal_surface_stats(rng, channels):
    # on CPU the FFT path takes the statistics from its last pass; they must be surface_stats' numbers
    shape = (40, 52) if channels == 1 else (40, 52, 3)
    img = rng.integers(0, 256, (3,) + shape, dtype=np.uint8)
    tpl = np.ascontiguousarray(img[1, 5:17, 9:22])
    m = kernels.TemplateMatcher(tpl, shape, method="fft")
    for region in (None, (3, 2, 11, 9)):
        s, st = m.stats(img, region)
        want = kernels.surface_stats(s, region)
        np.testing.assert_array_equal(s, m.surface(img))
        for name in ("max", "x", "y"):
            np.testing.assert_array_equal(getattr(st, name), getattr(want, name), err_msg=name)
        np.testing.assert_allclose(st.mean, want.mean, rtol=0, atol=1e-12)
        np.testing.assert_allclose(st.std, want.std, rtol=0, atol=1e-12)
    assert (st.x[1], st.y[1]) == (9, 5) and st.max[1] > 1 - 1e-5


#: Frames for the CPU one-launch kernel (fft_pipeline_kernel_v). It serves frames of
#: matcher.PIPELINE_MIN_PIXELS (256x256) and up; the tests below lower that threshold to these
#: frames (the kernel takes the frame and template sizes at run time, its transform sizes N0 x N1 =
#: 48 x 48 at compile time), so its variants compile in seconds, and share one geometry: the gray
#: template's width leaves 1 column past a multiple of 8, the colour one's none (two of the eight
#: shifts of the denominators' window sums, compiled into every form and chosen at run time).
#: test_720p_fft_parity runs the kernel at the default threshold.
ONE_LAUNCH_HW = (40, 52)
GRAY_TPL, RGB_TPL = (11, 17), (10, 16)
#: pytest-xdist groups of the tests that compile the kernel's forms for these frames: gray and colour
#: uint8 (and the serial gray form, in a subprocess), and colour float32. Taichi writes what a process
#: compiled to its cache only when the process exits, so two workers that need one form both compile it.
ONE_LAUNCH_GRAY = pytest.mark.xdist_group("ncc-one-launch-gray")
ONE_LAUNCH_RGB = pytest.mark.xdist_group("ncc-one-launch-rgb")


@pytest.fixture
def one_launch(monkeypatch):
    """On CPU frames of ONE_LAUNCH_HW take the one-launch kernel (other archs have no such kernel
    and run the same tests on their FFT kernels); returns the list of the one-launch kernel's
    variants launched, so that each test checks that it ran that path."""
    monkeypatch.setattr(matcher, "PIPELINE_MIN_PIXELS", ONE_LAUNCH_HW[0] * ONE_LAUNCH_HW[1])
    return _spy_pipeline(monkeypatch)


def _spy_pipeline(monkeypatch):
    """Records ``(key, with_stats, with_template)`` for every launch of the one-launch kernel:
    the compiled form's factory key and the launch's run-time flags."""
    launched = []
    real = matcher.fft_pipeline_kernel_v

    def spy(*key):
        kern = real(*key)

        def launch(*args):
            flags = int(args[-4][spectral.PIPELINE_FLAGS])  # geom
            launched.append((key, bool(flags & spectral.FLAG_STATS), bool(flags & spectral.FLAG_TEMPLATE)))
            return kern(*args)

        return launch

    monkeypatch.setattr(matcher, "fft_pipeline_kernel_v", spy)
    return launched


@pytest.mark.parametrize("channels,dtype", [pytest.param(1, np.uint8, marks=ONE_LAUNCH_GRAY),
                                            pytest.param(3, np.float32, marks=ONE_LAUNCH_RGB)])
def test_single_launch_path(rng, one_launch, arch, channels, dtype):
    # the one-launch CPU pipeline: same surfaces (cv2) and same statistics
    shape = ONE_LAUNCH_HW if channels == 1 else ONE_LAUNCH_HW + (3,)
    region = (4, 2, 20, 15) if channels == 1 else None
    img = _image(rng, dtype, (2,) + shape)
    th, tw = GRAY_TPL
    tpl = np.ascontiguousarray(img[1, 5:5 + th, 9:9 + tw])
    m = kernels.TemplateMatcher(tpl, shape, method="fft")
    s, st = m.stats(img, region)
    for t in range(2):
        want = np.mean([ref.match_template(np.ascontiguousarray(img[t][..., c]), np.ascontiguousarray(tpl[..., c]))
                        for c in range(channels)], axis=0) if channels == 3 else ref.match_template(img[t], tpl)
        np.testing.assert_allclose(s[t], want, atol=1e-4)
    np.testing.assert_array_equal(s, m.surface(img))
    # one-shot calls transform the template inside the frames' launch: the same numbers, on a
    # batch (the first launch group carries the template) and on one frame
    np.testing.assert_array_equal(kernels.match_template(img, tpl, method="fft"), s)
    np.testing.assert_array_equal(kernels.match_template(img[1], tpl, method="fft"), s[1])
    again = kernels.surface_stats(s, region)
    np.testing.assert_array_equal(st.x, again.x)
    np.testing.assert_array_equal(st.y, again.y)
    np.testing.assert_array_equal(st.max, again.max)
    np.testing.assert_allclose(st.std, again.std, rtol=0, atol=1e-12)
    assert (st.x[1], st.y[1]) == (9, 5)
    if arch != "cpu":
        return
    # stats (the matcher's first launch, which also transforms its template), surface, one-shot
    # (the template in the launch again): one compiled form (N0, N1, C, ..., serial), the launches
    # told apart by their run-time flags
    assert [(st, tp) for _, st, tp in one_launch][:2] == [(True, True), (False, False)]
    assert {(st, tp) for _, st, tp in one_launch[2:]} == {(False, True)}
    [key] = {k for k, _, _ in one_launch}
    assert key[:3] == (48, 48, channels) and not key[-1]


@pytest.mark.parametrize("path,shape,method", [pytest.param("one-launch", ONE_LAUNCH_HW, "fft", marks=ONE_LAUNCH_GRAY),
                                               pytest.param("one-launch", ONE_LAUNCH_HW + (3,), "fft", marks=ONE_LAUNCH_RGB),
                                               ("separate", (H, W), "fft"), ("separate", (H, W, 3), "direct")])
def test_set_template_equals_new_matcher(rng, request, arch, path, shape, method):
    # a tracker's template update: set_template gives the surfaces of a new matcher, bit for bit,
    # through flat (all-zero surface) templates and back, on the one-launch path (the template's
    # transform then runs in the next launch), the separate FFT kernels and the direct path
    launched = request.getfixturevalue("one_launch") if path == "one-launch" else None
    # colour frames on the one-launch path in float32: that group's form (see ONE_LAUNCH_RGB)
    dtype = np.float32 if path == "one-launch" and len(shape) == 3 else np.uint8
    img = _image(rng, dtype, (2,) + shape)
    h, w = (GRAY_TPL if len(shape) == 2 else RGB_TPL) if path == "one-launch" else (9, 7)
    tpls = [np.ascontiguousarray(img[0, 5:5 + h, 9:9 + w]), np.ascontiguousarray(img[1, 20:20 + h, 3:3 + w]),
            np.full(img[0, :h, :w].shape, 7, dtype), np.ascontiguousarray(img[1, 2:2 + h, 30:30 + w])]
    m = kernels.TemplateMatcher(tpls[0], shape, method=method)
    for i, tpl in enumerate(tpls):
        if i:
            m.set_template(tpl)
        fresh = kernels.TemplateMatcher(tpl, shape, method=method)
        assert m.method == fresh.method == ("constant" if i == 2 else method)
        # after an update: one frame with the statistics pass, a batch (its first launch group
        # carries the template), and a flat template's zeros
        frames = img[1] if i in (1, 2) else img
        got = m.stats(frames)[0] if i == 1 else m.surface(frames)
        np.testing.assert_array_equal(got, fresh.surface(frames))
    if launched is not None and arch == "cpu":  # the updates' transforms ran in the frames' launches (with and without stats)
        assert {(st, tp) for _, st, tp in launched} >= {(True, True), (False, True)}
    twin = ref.TemplateMatcher(tpls[0], shape)
    twin.set_template(tpls[1])
    np.testing.assert_allclose(twin.surface(img[0]), kernels.TemplateMatcher(tpls[1], shape).surface(img[0]),
                               atol=PARITY)
    for bad in (m, twin):
        with pytest.raises(ValueError, match="shape of the current one"):
            bad.set_template(tpls[0][:-1])


def _one_launch_case(rng):
    """A gray batch, a colour frame and their templates for the one-launch kernel (ONE_LAUNCH_HW)."""
    gray = _image(rng, np.uint8, (3,) + ONE_LAUNCH_HW)
    rgb = _image(rng, np.uint8, ONE_LAUNCH_HW + (3,))
    (gh, gw), (ch, cw) = GRAY_TPL, RGB_TPL
    return gray, gray[1, 4:4 + gh, 10:10 + gw].copy(), rgb, rgb[3:3 + ch, 5:5 + cw].copy()


def _one_launch_results(gray, tg, rgb=None, tc=None):
    """Surfaces and statistics from two forms of the one-launch kernel: a gray batch with the
    statistics and a template update transformed in the same launch, and (given) a colour frame."""
    m = kernels.TemplateMatcher(np.ascontiguousarray(tg[::-1]), gray.shape[1:], method="fft")
    m.set_template(tg)
    s, st = m.stats(gray, (2, 3, 9, 8))
    out = [s, st.x, st.y, st.max]
    if rgb is not None:
        out.append(kernels.TemplateMatcher(tc, rgb.shape, method="fft").surface(rgb))
    return out


@ONE_LAUNCH_GRAY
def test_single_launch_participants(rng, monkeypatch, one_launch, arch):
    # the one-launch kernel's participants claim work items from shared counters and wait only for
    # items another participant claimed: more participants than threads (those past the threads
    # run after the others and find every item taken) give the same numbers, bit for bit
    if arch != "cpu":
        pytest.skip("the CPU one-launch kernel")
    case = _one_launch_case(rng)
    want = _one_launch_results(*case)
    for workers in (1, 5):
        monkeypatch.setattr(matcher, "_PIPELINE_WORKERS", workers)
        for a, b in zip(_one_launch_results(*case), want):
            np.testing.assert_array_equal(a, b)
    assert {k[2] for k, _, _ in one_launch} == {1, 3}


@ONE_LAUNCH_GRAY
def test_single_launch_one_thread(rng, tmp_path, one_launch, arch):
    # with cpu_max_num_threads=1 the one-launch kernel runs serially in the calling thread (another
    # compiled form, so another process): the same results as with the thread pool, to float32
    # rounding (LLVM compiles the serial loop's arithmetic a little differently: ~1 ulp). The gray
    # batch with statistics and a template update covers the serial loop; the channel count is
    # another compile-time size of the same code, which test_single_launch_participants runs.
    if arch != "cpu":
        pytest.skip("the CPU one-launch kernel")
    case = _one_launch_case(rng)[:2]
    np.savez(tmp_path / "case.npz", *case)
    code = (
        "import sys, numpy as np\n"
        "sys.path[:0] = sys.argv[1].split('|')\n"
        "from vibrotrack import kernels\n"
        "from vibrotrack.kernels._correlation import matcher\n"
        "from test_ncc import ONE_LAUNCH_HW, _one_launch_results, _spy_pipeline\n"
        "kernels.init('cpu', cpu_max_num_threads=1)\n"
        "matcher.PIPELINE_MIN_PIXELS = ONE_LAUNCH_HW[0] * ONE_LAUNCH_HW[1]\n"
        "import pytest\n"
        "with pytest.MonkeyPatch.context() as mp:\n"
        "    launched = _spy_pipeline(mp)\n"
        "    z = np.load(sys.argv[2])\n"
        "    out = _one_launch_results(*[z[f'arr_{i}'] for i in range(2)])\n"
        "assert launched and all(k[-1] for k, _, _ in launched), launched  # the serial form\n"
        "np.savez(sys.argv[3], *out)\n"
    )
    subprocess.run([sys.executable, "-c", code, f"{Path(__file__).parent}|{Path(__file__).parents[1]}", str(tmp_path / "case.npz"),
                    str(tmp_path / "out.npz")], check=True, capture_output=True, timeout=600)
    got = np.load(tmp_path / "out.npz")
    for i, b in enumerate(_one_launch_results(*case)):
        if b.dtype.kind == "f":
            np.testing.assert_allclose(got[f"arr_{i}"], b, rtol=0, atol=1e-6)
        else:
            np.testing.assert_array_equal(got[f"arr_{i}"], b)
    assert one_launch and not any(k[-1] for k, _, _ in one_launch)  # the thread-pool form


def test_fft_geometry_split():
    """The plane is split at a multiple of 8 output columns (the CPU kernels load the right half in
    whole 8-column blocks), and both halves fit the transform."""
    rng = np.random.default_rng(7)
    for _ in range(300):
        H, W = rng.integers(1, 700, 2)
        h, w = rng.integers(1, H + 1), rng.integers(1, W + 1)
        g = spectral.fft_geometry(H, W, h, w)
        ow = W - w + 1
        assert g["ow"] == ow and 0 < g["owa"] <= ow
        assert g["owa"] == ow or g["owa"] % 8 == 0
        assert g["Wa"] == g["owa"] + w - 1 <= W and g["xb"] == g["owa"]
        assert g["Wb"] == (ow - g["owa"] + w - 1 if g["owa"] < ow else 0)
        assert g["xb"] + g["Wb"] <= W and max(g["Wa"], g["Wb"]) <= g["N1"] and g["N0"] >= H


@pytest.mark.parametrize("layout", ["aligned", "misaligned", "odd width"])
@pytest.mark.parametrize("dtype", [np.uint8, np.float32])
def test_frame_layouts(rng, layout, dtype, monkeypatch):
    """On CPU the FFT path reads frames as 8-column vectors: a gray frame of a width divisible by 8
    whose data is 64-byte aligned is read in place, others are copied (misaligned data would fault
    on aligned vector loads). Every layout gives the reference's surfaces, in batches split into
    launch groups of one frame too."""
    W = 45 if layout == "odd width" else 48
    frames = _image(rng, dtype, (3, 37, W))
    if layout == "aligned":
        buf = core.aligned_zeros(frames.shape, dtype)
        buf[...] = frames
        frames = buf
        assert frames.ctypes.data % 64 == 0
    elif layout == "misaligned":
        big = np.zeros(frames.size + 1, dtype)
        big[1:] = frames.ravel()
        frames = big[1:].reshape(frames.shape)
        assert frames.ctypes.data % 64 != 0
    tpl = np.ascontiguousarray(frames[1, 6:19, 10:31])
    m = kernels.TemplateMatcher(tpl, frames.shape[1:], method="fft")
    want = np.stack([ref.match_template(np.ascontiguousarray(f), tpl) for f in frames])
    assert np.abs(m.surface(frames) - want).max() <= PARITY
    assert np.abs(m.surface(frames[2]) - want[2]).max() <= PARITY
    monkeypatch.setattr(matcher, "_CPU_PLANE_ELEMS", 1)  # one frame a launch group
    assert np.abs(m.surface(frames) - want).max() <= PARITY
