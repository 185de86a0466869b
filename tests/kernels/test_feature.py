"""The fused VibrationFeature: twin parity, per-stage exactness, chunking, properties, errors."""

import numpy as np
import pytest
import scipy.signal as signal

from tolerances import tol
from vibrotrack import kernels
from vibrotrack.kernels import reference as ref

FS, F0, HW = 2000.0, 110.0, 10.0
SOS2 = signal.butter(2, [F0 - HW, F0 + HW], btype="bandpass", fs=FS, output="sos")
FIELDS = ("count", "cx", "cy", "x0", "y0", "x1", "y1", "valid")


def scene(T=260, H=13, W=21, dtype=np.uint8, seed=0, freqs=((F0, (3, 8, 4, 10)),), amp=60.0, noise=8.0):
    """Noisy gray frames with sinusoidal patches: freqs = ((f, (y0, y1, x0, x1)), ...)."""
    rng = np.random.default_rng(seed)
    t = np.arange(T) / FS
    f = 100 + noise * rng.standard_normal((T, H, W))
    for freq, (y0, y1, x0, x1) in freqs:
        f[:, y0:y1, x0:x1] += (amp * np.sin(2 * np.pi * freq * t + 0.3))[:, None, None]
    if dtype == np.uint8:
        return np.clip(np.round(f), 0, 255).astype(np.uint8)
    if dtype == np.uint16:
        return np.clip(np.round(f * 200), 0, 65535).astype(np.uint16)
    return f.astype(np.float32)


def cat(results, name):
    return np.concatenate([getattr(r, name) for r in results])


def per_stage(sos, frames, n0, nf, theta1, theta2, warmup):
    """The feature chained from the public per-stage kernels (and the reference's reduction)."""
    g, _ = kernels.sosfilt_frames(sos, frames, kernels.sosfilt_frames_zi(sos, frames[0]))
    ia, _ = kernels.move_range(frames, n0)
    ga, _ = kernels.move_range(g, n0)
    K, _ = kernels.move_mean(ia.astype(np.float32), nf)
    G, _ = kernels.move_mean(ga, nf)
    ratio = np.where(K > 0, G / np.where(K > 0, K, 1), 0).astype(np.float32)
    V = (K > np.float32(theta1)) & (ratio > np.float32(theta2))
    V &= (np.arange(len(frames)) >= warmup)[:, None, None]
    return K, G, ratio, V, ref.reduce_mask(V)


# (sos sections, dtype, (T, H, W), n0, nf, theta1): the paper's setting plus edges
CASES = [
    (2, np.uint8, (260, 13, 21), 18, 72, 30.0),
    (1, np.float32, (90, 1, 1), 2, 1, 5.0),
    # uint16 with nf * 65535 >= 2^24: K's window in float32 block sums instead of exact integers
    # (n0 and nf are compile-time, so each case compiles the fused kernel once: uint16, 3 sections
    # and one row share this case; uint8 covers K's exact integer window)
    (3, np.uint16, (420, 1, 37), 5, 260, 30.0 * 200),
]


def case_frames(dtype, shape):
    T, H, W = shape
    box = (0, H, 0, max(1, W // 3)) if H < 3 else (3, 8, 4, 10)
    return scene(T, H, W, dtype, freqs=((F0, box),))


@pytest.mark.parametrize("ns,dtype,shape,n0,nf,theta1", CASES)
def test_matches_twin_and_per_stage_kernels(arch, ns, dtype, shape, n0, nf, theta1):
    sos = signal.butter(ns, [F0 - HW, F0 + HW], btype="bandpass", fs=FS, output="sos")
    frames = case_frames(dtype, shape)
    settle = 30
    feat = kernels.VibrationFeature(sos, shape[1:], n0, nf, theta1, 0.5, settle=settle)
    twin = ref.VibrationFeature(sos, shape[1:], n0, nf, theta1, 0.5, settle=settle)
    got = feat.process(frames, maps="all")
    want = twin.process(frames, maps="all")
    assert feat.warmup == twin.warmup == n0 + nf - 1 + settle
    assert got.count[feat.warmup:].max() > 0  # the case does detect something

    # exactly the per-stage kernels' numbers. Only the CPU backend runs the fused kernel; elsewhere
    # VibrationFeature chains these same stages (kernels/_vibration/feature.py), so the check would be vacuous
    # there and only the comparison with the twin below applies.
    if arch == "cpu":
        K, G, ratio, V, (count, cx, cy, x0, y0, x1, y1) = per_stage(sos, frames, n0, nf, theta1, 0.5, feat.warmup)
        for name, a in zip(FIELDS, (count, cx, cy, x0, y0, x1, y1)):
            np.testing.assert_array_equal(getattr(got, name), a, err_msg=name)
        for i in range(len(frames)):
            assert np.array_equal(got.maps[i]["K"], K[i]) and np.array_equal(got.maps[i]["G"], G[i])
        np.testing.assert_array_equal(np.stack([got.maps[i]["V"] for i in range(len(frames))]), V)

    # the twin's numbers: maps within the tolerance table, V equal away from the thresholds
    rtol, atol = tol(arch, dtype)
    scale = max(1.0, float(frames.max()) / 255.0)
    for i in range(len(frames)):
        for key in ("K", "G"):
            np.testing.assert_allclose(got.maps[i][key], want.maps[i][key], rtol=rtol, atol=atol * scale)
        np.testing.assert_allclose(got.maps[i]["ratio"], want.maps[i]["ratio"], rtol=rtol, atol=1e-4)
        k_w, r_w = want.maps[i]["K"], want.maps[i]["ratio"]
        clear = (np.abs(k_w - theta1) > 1e-3 * scale + 1e-5 * k_w) & (np.abs(r_w - 0.5) > 1e-4)
        assert np.array_equal(got.maps[i]["V"][clear], want.maps[i]["V"][clear])
    np.testing.assert_array_equal(got.valid, want.valid)
    np.testing.assert_array_equal(got.frame, want.frame)
    if np.array_equal(got.count, want.count):
        np.testing.assert_allclose(got.cx, want.cx, atol=1e-9)
        np.testing.assert_array_equal(got.x0, want.x0)


def test_chunks_give_the_one_pass_result(arch):
    frames = scene()
    feat = kernels.VibrationFeature(SOS2, frames.shape[1:], 18, 72, 30, 0.5, settle=30)
    whole = feat.process(frames, maps=[150, 259])
    rng = np.random.default_rng(11)
    sizes = [1, 1, 5, 17] + list(rng.integers(1, 40, 30))  # 1-frame chunks, chunks shorter than n0, nf
    feat.reset()
    parts, a = [], 0
    for s in sizes:
        if a >= len(frames):
            break
        parts.append(feat.process(frames[a:a + s], maps=[150, 259]))
        a += s
    if a < len(frames):
        parts.append(feat.process(frames[a:], maps=[150, 259]))
    assert feat.frames_seen == len(frames)
    for name in FIELDS + ("frame",):
        np.testing.assert_array_equal(cat(parts, name), getattr(whole, name), err_msg=name)
    maps = {k: v for p in parts for k, v in p.maps.items()}
    assert sorted(maps) == [150, 259]
    for k in maps:
        for key in ("K", "G", "ratio", "V"):
            np.testing.assert_array_equal(maps[k][key], whole.maps[k][key])


def test_warm_up_frames_are_invalid_and_empty(arch):
    frames = scene(T=150)
    feat = kernels.VibrationFeature(SOS2, frames.shape[1:], 18, 72, 30, 0.5)
    assert feat.warmup == kernels.warmup_frames(18, 72, kernels.settling_frames(SOS2))
    res = feat.process(frames)
    w = min(feat.warmup, len(frames))
    assert not res.valid[:w].any() and res.valid[w:].all()
    assert (res.count[:w] == 0).all() and (res.cx[:w] == -1).all() and (res.y1[:w] == -1).all()


def test_constant_video_has_no_vibration_pixel_and_no_nan(arch):
    frames = np.full((200, 6, 7), 143, np.uint8)
    feat = kernels.VibrationFeature(SOS2, (6, 7), 18, 72, 0.0, 0.0, settle=0)
    res = feat.process(frames, maps="all")
    assert (res.count == 0).all() and (res.cx == -1).all() and (res.x0 == -1).all()
    for m in res.maps.values():
        for key in ("K", "G", "ratio"):
            assert np.isfinite(m[key]).all()
        assert (m["K"] == 0).all() and (m["ratio"] == 0).all() and not m["V"].any()


def test_detects_f0_and_not_three_f0(arch):
    # left patch vibrates at f0, right patch at 3 f0 with the same amplitude
    frames = scene(T=400, H=12, W=30, freqs=((F0, (4, 8, 2, 8)), (3 * F0, (4, 8, 20, 26))), amp=50, noise=3)
    feat = kernels.VibrationFeature(SOS2, (12, 30), 18, 72, 30, 0.5)
    res = feat.process(frames)
    ok = res.valid
    assert ok.sum() > 50
    assert (res.count[ok] > 0).all()
    assert (res.x1[ok] < 10).all() and (res.x0[ok] >= 1).all()  # only the f0 patch
    np.testing.assert_allclose(res.cx[ok], 4.5, atol=1.0)
    np.testing.assert_allclose(res.cy[ok], 5.5, atol=1.0)


def test_bad_input_is_a_clear_error(arch):
    feat = kernels.VibrationFeature(SOS2, (6, 7), 18, 72, 30, 0.5)
    frames = scene(T=20, H=6, W=7)
    feat.process(frames)
    with pytest.raises(ValueError, match=r"frame size \(6, 7\).*got \(6, 8\)"):
        feat.process(scene(T=5, H=6, W=8))
    with pytest.raises(ValueError, match=r"must be 3-D \(T, H, W\)"):
        feat.process(frames[0])
    with pytest.raises(TypeError, match="got int16"):
        feat.process(frames.astype(np.int16))
    bad = frames.astype(np.float32)
    bad[2, 1, 1] = np.inf
    with pytest.raises(ValueError, match="must be finite"):
        feat.process(bad)
    bad[2, 1, 1] = 3e37  # finite, but K and G sums would overflow float32
    with pytest.raises(ValueError, match=r"within \+-1e\+30.*got values from"):
        feat.process(bad)
    with pytest.raises(TypeError, match="stream's frames are uint8; got a chunk of float32"):
        feat.process(frames.astype(np.float32))
    twin = ref.VibrationFeature(SOS2, (6, 7), 18, 72, 30, 0.5)
    twin.process(frames)
    with pytest.raises(TypeError, match="stream's frames are uint8; got a chunk of float32"):
        twin.process(frames.astype(np.float32))
    assert feat.frames_seen == twin.frames_seen == 20  # rejected chunks leave the stream alone
    feat.reset()
    assert feat.process(frames.astype(np.float32)).frame[0] == 0  # a new stream may change dtype
    with pytest.raises(ValueError, match="n0 must be >= 1"):
        kernels.VibrationFeature(SOS2, (6, 7), 0, 72, 30, 0.5)
    with pytest.raises(ValueError, match="sos must have shape"):
        kernels.VibrationFeature(SOS2[:, :5], (6, 7), 18, 72, 30, 0.5)
    with pytest.raises(ValueError, match="unstable"):
        kernels.VibrationFeature([[1, 0, 0, 1, 0, 2.0]], (6, 7), 18, 72, 30, 0.5)
    with pytest.raises(ValueError, match="theta1 must be >= 0"):
        kernels.VibrationFeature(SOS2, (6, 7), 18, 72, -1, 0.5)
    with pytest.raises(ValueError, match="frame_shape must be"):
        kernels.VibrationFeature(SOS2, (6,), 18, 72, 30, 0.5)


@pytest.mark.parametrize("H, W, padded", [(64, 64, False), (128, 256, True), (151, 217, True)])
def test_frames_of_4_and_32_kib_multiples_and_chunked(arch, H, W, padded):
    # 64x64 uint8 is one 4 KiB page a frame: the CPU kernel reads the chunk in place; 128x256 is 8
    # pages, whose reads of one group from frame after frame would share a few TLB sets: the
    # chunk is copied into padded rows (kept for the next chunks, longer or shorter); 151x217 is
    # 32,767 pixels, whose last group is padded too, in the same copy
    if padded and arch != "cpu":
        # other archs have no padded copy: their chunking is checked at 64x64 (13 s a size on lavapipe)
        pytest.skip("the padded-rows copy is the CPU kernel's")
    frames = scene(T=200, H=H, W=W, freqs=((F0, (20, 40, 10, 30)),))
    feat = kernels.VibrationFeature(SOS2, (H, W), 18, 72, 30, 0.5, settle=30)
    whole = feat.process(frames, maps=[199])
    assert whole.count[feat.warmup:].min() > 0
    if arch == "cpu":
        assert ("padded" in feat._state) == padded
        K, G, ratio, V, reduced = per_stage(SOS2, frames, 18, 72, 30, 0.5, feat.warmup)
        for name, a in zip(FIELDS, reduced):
            np.testing.assert_array_equal(getattr(whole, name), a, err_msg=name)
        np.testing.assert_array_equal(whole.maps[199]["K"], K[199])
    feat.reset()
    parts = [feat.process(frames[a:a + 50], maps=[199]) for a in range(0, 200, 50)]  # same-size chunks
    for name in FIELDS:
        np.testing.assert_array_equal(cat(parts, name), getattr(whole, name), err_msg=name)
    np.testing.assert_array_equal(parts[-1].maps[199]["G"], whole.maps[199]["G"])
    feat.reset()
    edges = [0, 30, 37, 120, 200]  # shorter, then longer chunks than the kept buffer
    parts = [feat.process(frames[a:b], maps=[199]) for a, b in zip(edges, edges[1:])]
    for name in FIELDS:
        np.testing.assert_array_equal(cat(parts, name), getattr(whole, name), err_msg=name)
    np.testing.assert_array_equal(parts[-1].maps[199]["ratio"], whole.maps[199]["ratio"])


def test_frame_padding_rule():
    from vibrotrack.kernels._vibration.feature import FRAME_PADDING_BYTES, frame_padding

    assert frame_padding(512 * 512) == FRAME_PADDING_BYTES  # 64 pages
    assert frame_padding(128 * 256) == FRAME_PADDING_BYTES and frame_padding(1024 * 1024 * 4) > 0
    assert frame_padding(640 * 480) == 0 and frame_padding(512 * 544) == 0 and frame_padding(4096) == 0
    for unit in (8, 16, 32, 64):  # whole groups of every layout (lanes x bytes a lane)
        assert FRAME_PADDING_BYTES % unit == 0
    assert (FRAME_PADDING_BYTES // 4096) % 2 == 1 and (FRAME_PADDING_BYTES % 4096) // 64 % 2 == 1


@pytest.mark.parametrize("H, W, dtype", [(64, 64, np.uint8), (128, 256, np.uint8), (151, 217, np.uint8),
                                         (151, 217, np.float32), (640, 480, np.uint16), (7, 9, np.float32)])
def test_chunk_is_copied_says_what_process_does(arch, H, W, dtype):
    """The roofline's count of the copy (chunk_is_copied) and what the kernel is given agree: a view
    of the frames, or a copy holding them, the last group's padding lanes the last pixel."""
    from vibrotrack.kernels._vibration import core
    from vibrotrack.kernels._vibration.feature import chunk_is_copied, fused_layout

    L = fused_layout()[0]
    frames = np.arange(3 * H * W, dtype=np.float64).reshape(3, H, W).astype(dtype)
    feat = kernels.VibrationFeature(SOS2, (H, W), 18, 72, 30, 0.5)
    feat._state = {}
    grouped = feat._groups(frames, L)
    assert np.shares_memory(grouped, frames) != chunk_is_copied(H * W, L, frames.itemsize)
    G = core.n_groups(H * W, L)
    np.testing.assert_array_equal(grouped[:, :G], core.to_groups(frames, L))


@pytest.mark.parametrize("vector_bits", [256, 512])
def test_each_host_layout_gives_the_per_stage_numbers(arch, monkeypatch, vector_bits):
    # the CPU kernel's lanes per thread and compile options follow the host's vector width; both
    # layouts are checked on every host
    if arch != "cpu":
        pytest.skip("the fused kernel and its layouts are the CPU path")
    from vibrotrack.kernels._vibration import feature

    layout = feature._LAYOUTS[vector_bits]
    monkeypatch.setattr(feature, "fused_layout", lambda: layout)
    frames = scene(T=200, H=64, W=64, freqs=((F0, (20, 40, 10, 30)),))
    feat = kernels.VibrationFeature(SOS2, (64, 64), 18, 72, 30, 0.5, settle=30)
    assert feat._lanes == layout[0]
    parts = [feat.process(frames[a:a + 70], maps=[199]) for a in range(0, 200, 70)]
    assert feat._state["L"] == layout[0]
    K, G, ratio, V, reduced = per_stage(SOS2, frames, 18, 72, 30, 0.5, feat.warmup)
    assert reduced[0][feat.warmup:].min() > 0
    for name, a in zip(FIELDS, reduced):
        np.testing.assert_array_equal(cat(parts, name), a, err_msg=name)
    for key, a in (("K", K), ("G", G), ("ratio", ratio), ("V", V)):
        np.testing.assert_array_equal(parts[-1].maps[199][key], a[199], err_msg=key)
