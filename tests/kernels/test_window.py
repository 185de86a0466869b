"""move_max / move_min / move_range / move_mean against the SciPy twins, chunking, properties."""

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from tolerances import assert_close
from vibrotrack import kernels
from vibrotrack.kernels import reference as ref

KINDS = ("max", "min", "range", "mean")
# (dtype, (T, H, W), windows): 1x1, one row, odd sizes; windows 1..100, also longer than the chunk
SWEEP = [
    (np.uint8, (30, 1, 1), (1, 2, 30, 100)),
    (np.uint16, (57, 1, 23), (3, 17)),
    (np.float32, (41, 5, 7), (1, 18, 72)),
    (np.uint8, (120, 4, 9), (18, 72, 100)),
]


def make_frames(rng, shape, dtype):
    if dtype == np.float32:
        return rng.normal(0, 30, shape).astype(np.float32)
    hi = 255 if dtype == np.uint8 else 65535
    return rng.integers(0, hi + 1, shape).astype(dtype)


def call(kind, *args):
    return getattr(kernels, f"move_{kind}")(*args)


@pytest.mark.parametrize("dtype,shape,windows", SWEEP)
def test_matches_scipy(arch, rng, dtype, shape, windows):
    frames = make_frames(rng, shape, dtype)
    for n in windows:
        for kind in KINDS:
            got, _ = call(kind, frames, n)
            want, _ = getattr(ref, f"move_{kind}")(frames, n)
            assert got.shape == frames.shape
            if kind == "mean":
                assert got.dtype == np.float32
                scale = max(1.0, float(np.abs(frames).max()) / 255.0)
                assert_close(got, want, arch, dtype, scale=scale, err_msg=f"{kind} n={n}")
            else:
                assert got.dtype == frames.dtype
                assert np.array_equal(got, want), f"{kind} n={n}"  # extrema are exact


@pytest.mark.parametrize("dtype", [np.uint8, np.float32])
def test_chunks_give_the_one_pass_result(arch, dtype):
    rng = np.random.default_rng(7)
    frames = make_frames(rng, (150, 3, 5), dtype)
    for n in (1, 5, 18, 72):
        # random cuts, including 1-frame chunks and chunks shorter than the window
        sizes = list(rng.integers(1, 2 * n + 3, 40))
        cuts = np.cumsum([1, 1] + sizes)
        cuts = cuts[cuts < len(frames)]
        for kind in KINDS:
            whole, _ = call(kind, frames, n)
            parts, state = [], None
            for a, b in zip(np.r_[0, cuts], np.r_[cuts, len(frames)]):
                out, state = call(kind, frames[a:b], n, state)
                parts.append(out)
            got = np.concatenate(parts)
            if arch == "cpu" or kind != "mean":
                assert np.array_equal(got, whole), f"{kind} n={n}"
            else:
                assert_close(got, whole, arch, dtype)
            assert state.frames_seen == len(frames)


@settings(max_examples=25, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(T=st.integers(1, 40), H=st.integers(1, 4), W=st.integers(1, 19), n=st.integers(1, 40),
       seed=st.integers(0, 2**31 - 1), dtype=st.sampled_from([np.uint8, np.uint16, np.float32]))
def test_order_properties(arch, T, H, W, n, seed, dtype):
    frames = make_frames(np.random.default_rng(seed), (T, H, W), dtype)
    mx, _ = kernels.move_max(frames, n)
    mn, _ = kernels.move_min(frames, n)
    rg, _ = kernels.move_range(frames, n)
    me, _ = kernels.move_mean(frames, n)
    slack = 1e-4 * max(1.0, float(np.abs(frames).max()))
    assert (rg >= 0).all() and np.array_equal(rg, mx - mn)
    assert (mx.astype(np.float64) >= me - slack).all() and (me + slack >= mn.astype(np.float64)).all()
    assert np.isfinite(me).all()


def test_moving_mean_does_not_drift_over_a_million_frames(arch):
    rng = np.random.default_rng(3)
    T, n = 1_000_000, 72
    frames = rng.integers(0, 256, (T, 1, 8)).astype(np.uint8)
    out, state = [], None
    for a in range(0, T, 250_000):
        o, state = kernels.move_mean(frames[a:a + 250_000], n, state)
        out.append(o)
    got = np.concatenate(out)
    # exact trailing mean in float64 (integer cumulative sums), history = copies of frame 0
    x = np.concatenate([np.repeat(frames[:1], n - 1, axis=0), frames]).astype(np.int64)
    c = np.concatenate([np.zeros((1, 1, 8), np.int64), np.cumsum(x, axis=0)])
    exact = (c[n:] - c[:-n]) / n
    err = np.abs(got - exact)
    # float32 rounding of a sum of n values of <= 255, at the start and at the end alike
    assert err.max() < 255 * n * 2 ** -23
    assert err[-1000:].max() <= 2 * err[:1000].max() + 1e-4


def test_bad_input_is_a_clear_error(arch, rng):
    frames = make_frames(rng, (10, 4, 4), np.uint8)
    with pytest.raises(ValueError, match="n must be >= 1 frame; got 0"):
        kernels.move_max(frames, 0)
    with pytest.raises(TypeError, match="n must be an integer"):
        kernels.move_mean(frames, 2.5)
    with pytest.raises(ValueError, match=r"must be 3-D \(T, H, W\)"):
        kernels.move_min(frames[0], 3)
    with pytest.raises(TypeError, match="got float64"):
        kernels.move_range(frames.astype(np.float64), 3)
    bad = frames.astype(np.float32)
    bad[0, 0, 0] = np.nan
    with pytest.raises(ValueError, match="must be finite"):
        kernels.move_mean(bad, 3)
    _, state = kernels.move_max(frames, 3)
    with pytest.raises(ValueError, match="made by move_max"):
        kernels.move_min(frames, 3, state)
    with pytest.raises(ValueError, match="n=3 frames; got n=4"):
        kernels.move_max(frames, 4, state)
    with pytest.raises(ValueError, match=r"must have shape \(4, 4\); got \(4, 5\)"):
        kernels.move_max(make_frames(rng, (3, 4, 5), np.uint8), 3, state)
    with pytest.raises(TypeError, match="dtype uint8; got frames of dtype uint16"):
        kernels.move_max(frames.astype(np.uint16), 3, state)
    with pytest.raises(TypeError, match="state must be the state returned"):
        kernels.move_max(frames, 3, {"n": 3})
