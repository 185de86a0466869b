"""sosfilt_frames / sosfilt_frames_zi against the SciPy twins."""

import numpy as np
import pytest
import scipy.signal as signal

from tolerances import assert_close
from vibrotrack import kernels
from vibrotrack.kernels import reference as ref

# (n_sections, dtype, (T, H, W)): every section count and dtype, 1x1, one row, odd sizes
SWEEP = [
    (1, np.uint8, (40, 1, 1)),
    (2, np.uint8, (64, 7, 5)),
    (2, np.uint16, (33, 1, 19)),
    (3, np.float32, (50, 9, 3)),
    (4, np.uint8, (45, 4, 17)),
    (2, np.float32, (30, 16, 16)),
]


def band_sos(n_sections, fs=2000.0, f0=110.0, hw=10.0):
    return signal.butter(n_sections, [f0 - hw, f0 + hw], btype="bandpass", fs=fs, output="sos")


def lowpass_sos(n_sections):
    return signal.butter(2 * n_sections, 0.2, output="sos")  # 2*n poles -> n sections


def make_frames(rng, shape, dtype):
    if dtype == np.float32:
        return rng.normal(50, 20, shape).astype(np.float32)
    hi = 255 if dtype == np.uint8 else 65535
    return rng.integers(0, hi + 1, shape).astype(dtype)


def scale_of(frames):
    return max(1.0, float(np.abs(frames).max()) / 255.0)


@pytest.mark.parametrize("ns,dtype,shape", SWEEP)
def test_matches_scipy(arch, rng, ns, dtype, shape):
    frames = make_frames(rng, shape, dtype)
    for sos in (band_sos(ns), lowpass_sos(ns)):
        assert sos.shape == (ns, 6)
        zi = ref.sosfilt_frames_zi(sos, frames[0])
        for z in (None, zi):
            g, zf = kernels.sosfilt_frames(sos, frames, z)
            g_ref, zf_ref = ref.sosfilt_frames(sos, frames, z)
            assert g.dtype == np.float32 and g.shape == frames.shape
            assert zf.shape == (ns,) + shape[1:] + (2,)
            assert_close(g, g_ref, arch, dtype, scale=scale_of(frames))
            assert_close(zf, zf_ref, arch, dtype, scale=scale_of(frames))


def test_zi_is_the_steady_state(arch, rng):
    sos = band_sos(2)
    frame = make_frames(rng, (6, 5), np.uint8)
    zi = kernels.sosfilt_frames_zi(sos, frame)
    np.testing.assert_allclose(zi, ref.sosfilt_frames_zi(sos, frame), rtol=1e-6, atol=1e-4)
    g, _ = kernels.sosfilt_frames(sos, np.repeat(frame[None], 50, axis=0), zi)
    assert np.abs(g).max() < 1e-2  # a static scene filters to ~0 from frame 0


@pytest.mark.parametrize("dtype", [np.uint8, np.float32])
def test_chunks_give_the_one_pass_result(arch, rng, dtype):
    sos = band_sos(2)
    frames = make_frames(rng, (90, 3, 21), dtype)
    zi = kernels.sosfilt_frames_zi(sos, frames[0])
    whole, zf_whole = kernels.sosfilt_frames(sos, frames, zi)
    cuts = np.cumsum([1, 1, 2, 7, 1, 30])
    parts, z = [], zi
    for a, b in zip(np.r_[0, cuts], np.r_[cuts, len(frames)]):
        g, z = kernels.sosfilt_frames(sos, frames[a:b], z)
        parts.append(g)
    got = np.concatenate(parts)
    if arch == "cpu":
        assert np.array_equal(got, whole) and np.array_equal(z, zf_whole)
    else:
        assert_close(got, whole, arch, dtype)


def test_bad_input_is_a_clear_error(arch, rng):
    sos = band_sos(2)
    frames = make_frames(rng, (10, 4, 4), np.uint8)
    with pytest.raises(ValueError, match=r"sos must have shape \(n_sections, 6\)"):
        kernels.sosfilt_frames(np.ones((2, 5)), frames)
    with pytest.raises(ValueError, match="unstable"):
        kernels.sosfilt_frames([[1, 0, 0, 1, 0, 1.5]], frames)
    with pytest.raises(ValueError, match=r"must be 3-D \(T, H, W\)"):
        kernels.sosfilt_frames(sos, frames[0])
    with pytest.raises(TypeError, match="dtype uint8, uint16 or float32; got int32"):
        kernels.sosfilt_frames(sos, frames.astype(np.int32))
    bad = frames.astype(np.float32)
    bad[3, 1, 2] = np.nan
    with pytest.raises(ValueError, match="must be finite"):
        kernels.sosfilt_frames(sos, bad)
    bad[3, 1, 2] = np.inf
    with pytest.raises(ValueError, match="must be finite"):
        kernels.sosfilt_frames(sos, bad)
    with pytest.raises(ValueError, match=r"zi must have shape \(2, 4, 4, 2\); got \(2, 4, 5, 2\)"):
        kernels.sosfilt_frames(sos, frames, np.zeros((2, 4, 5, 2), np.float32))
    with pytest.raises(ValueError, match="first_frame must be 2-D"):
        kernels.sosfilt_frames_zi(sos, frames)
