"""Batched radix FFT in Taichi (kernels/_correlation/fft.py) against numpy.fft."""

import numpy as np
import pytest

from vibrotrack.kernels._correlation import fft as _fft


@pytest.mark.parametrize("n", [1, 3, 32, 64, 96, 384])  # 32, 96: a radix-4 stage
def test_fft_matches_numpy(rng, n):
    x = rng.standard_normal((11, n)) + 1j * rng.standard_normal((11, n))
    got = _fft.fft(x)
    assert got.dtype == np.complex64 and got.shape == x.shape
    want = np.fft.fft(x)
    assert np.abs(got - want).max() <= 1e-5 * np.sqrt(n) * np.abs(x).max() * max(np.log2(n), 1)
    back = _fft.fft(got, inverse=True)
    assert np.abs(back - x).max() <= 1e-5 * max(np.log2(n), 1)
    np.testing.assert_allclose(_fft.fft(x, inverse=True), np.fft.ifft(x), atol=1e-5)


def test_fft_batch_shapes_and_real_input(rng):
    x = rng.standard_normal((2, 3, 64)).astype(np.float32)
    keep = x.copy()
    got = _fft.fft(x)
    np.testing.assert_array_equal(x, keep)  # the input is not touched
    assert got.shape == (2, 3, 64)
    np.testing.assert_allclose(got, np.fft.fft(x), atol=1e-4)
    # an impulse gives a flat spectrum; a pure tone a single bin
    imp = np.zeros(16)
    imp[0] = 1
    np.testing.assert_allclose(_fft.fft(imp), np.ones(16), atol=1e-6)
    tone = np.exp(2j * np.pi * 3 * np.arange(16) / 16)
    spec = _fft.fft(tone)
    assert abs(spec[3] - 16) < 1e-4 and np.abs(np.delete(spec, 3)).max() < 1e-4


def test_fft_plan_and_errors():
    assert [r for r, _, _ in _fft.plan(512)] == [8, 8, 8]
    assert [r for r, _, _ in _fft.plan(384)] == [8, 8, 2, 3]
    assert [r for r, _, _ in _fft.plan(96)] == [8, 4, 3]
    assert _fft.next_pow2(480) == 512 and _fft.next_pow2(1) == 1 and _fft.is_pow2(64)
    assert _fft.next_fft_size(328, 8) == 384 and _fft.next_fft_size(720) == 768
    assert _fft.next_fft_size(13, 8) == 16 and _fft.next_fft_size(20, 8) == 24
    with pytest.raises(ValueError, match="power of two"):
        _fft.fft(np.zeros(10))
    with pytest.raises(ValueError, match="non-empty"):
        _fft.fft(np.zeros((3, 0)))
    with pytest.raises(ValueError, match="finite"):
        _fft.fft(np.array([1.0, np.nan]))


@pytest.mark.parametrize("n", [1, 2, 3, 8, 12, 16, 24, 32, 48, 96, 384, 512])
def test_inplace_vector_fft(rng, n, taichi_arch):
    """The CPU kernels' in-place transform of 8 sequences: the forward spectrum in digit-reversed
    order (inplace_order), and the inverse undoes it (unnormalised)."""
    if taichi_arch != "cpu":
        pytest.skip("the vector forms run on the CPU backend only")
    x = rng.standard_normal((n, 8)) + 1j * rng.standard_normal((n, 8))
    got = _fft.inplace_transform(x)
    want = np.fft.fft(x, axis=0)
    pos = _fft.inplace_order(n)
    assert sorted(pos) == list(range(n))
    tol = 1e-6 * np.sqrt(n) * np.abs(x).max() * max(np.log2(n), 1)
    assert np.abs(got[pos] - want).max() <= tol
    back = _fft.inplace_transform(got, inverse=True) / n
    assert np.abs(back - x).max() <= 1e-6 * max(np.log2(n), 1) * np.abs(x).max()
