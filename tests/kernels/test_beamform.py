"""The Taichi beamformer against its NumPy twin and against Acoular (the external reference)."""

import os

import numpy as np
import pytest

from tolerances import assert_close

from vibrotrack import kernels
from vibrotrack.kernels import reference as ref

STEERS = ("classic", "inverse", "true level", "true location")


def _setup(rng, m=12, shape=(4, 5), depth=1.5):
    mics = np.c_[rng.uniform(-0.25, 0.25, (m, 2)), rng.uniform(-0.01, 0.01, m)]
    gx, gy = np.meshgrid(np.linspace(-0.6, 0.6, shape[1]), np.linspace(-0.4, 0.4, shape[0]))
    grid = np.stack([gx, gy, np.full_like(gx, depth)], -1)
    return mics, grid


def _rel(a, b):
    return float(np.abs(a - b).max() / np.abs(b).max())


@pytest.mark.parametrize("steer", STEERS)
@pytest.mark.parametrize("r_diag", [True, False])
def test_kernel_matches_reference_steer_types(arch, rng, steer, r_diag):
    mics, grid = _setup(rng)
    sig = rng.standard_normal((256 * 5 + 17, len(mics))).astype(np.float32)
    kw = dict(steer=steer, r_diag=r_diag, bins=(3, 90))
    got = kernels.Beamformer(mics, grid, 8000.0, 256, **kw).process(sig)
    want = ref.Beamformer(mics, grid, 8000.0, 256, **kw).process(sig)
    assert got.shape == want.shape == (5, 4, 5) and got.dtype == np.float32
    s = want.max()
    assert_close(got / s, want / s, arch, "float32")


@pytest.mark.parametrize("frames,block,overlap,window,lanes,rows", [
    (1, 128, 0.0, "rectangular", None, None),
    (3, 64, 0.5, "hanning", 1, None),
    (7, 128, 0.0, "blackman", 3, 2),  # 4 groups of 2 frames, the last padded; 3 lanes do not divide G
    (2, 32, 0.75, "hamming", 8, None),
])
def test_kernel_matches_reference_blocks_and_shapes(arch, rng, frames, block, overlap, window, lanes, rows):
    mics, grid = _setup(rng, m=7, shape=(3, 7))
    frame = 128
    sig = rng.standard_normal((frame * frames, len(mics)))
    kw = dict(block_size=block, overlap=overlap, window=window, band=(500.0, 3500.0))
    got = kernels.Beamformer(mics, grid, 8000.0, frame, lanes=lanes, rows=rows, chunk=3, **kw).process(sig)
    want = ref.Beamformer(mics, grid, 8000.0, frame, **kw).process(sig)
    s = want.max()
    assert_close(got / s, want / s, arch, "float32")


def test_full_band_long_recurrence(arch, rng):
    """513 bins: the phasor recurrence (and lavapipe's loop limit) over the whole band."""
    mics, grid = _setup(rng, m=40, shape=(3, 4), depth=2.0)
    sig = rng.standard_normal((1024 * 2, len(mics))).astype(np.float32)
    got = kernels.Beamformer(mics, grid, 12288.0, 1024).process(sig)
    want = ref.Beamformer(mics, grid, 12288.0, 1024).process(sig)
    assert _rel(got, want) < 2e-5


def test_integer_signals_and_db(arch, rng):
    mics, grid = _setup(rng, m=6)
    sig = (rng.standard_normal((512, 6)) * 3000).astype(np.int16)
    got = kernels.Beamformer(mics, grid, 8000.0, 256, db=True).process(sig)
    want = ref.Beamformer(mics, grid, 8000.0, 256, db=True).process(sig)
    np.testing.assert_allclose(got, want, atol=1e-2)  # dB: 1e-2 dB is 0.23% in power
    p = ref.Beamformer(mics, grid, 8000.0, 256).process(sig)
    np.testing.assert_allclose(want, 10 * np.log10(np.maximum(p / 4e-10, np.finfo(np.float32).eps)), atol=1e-4)


def test_point_source_peaks_at_its_grid_point(arch, rng):
    """A monochromatic point source at a grid point: the map's maximum is there."""
    mics, grid = _setup(rng, m=24, shape=(5, 7), depth=1.0)
    src = grid[1, 5]
    fs, f = 16000.0, 4000.0
    t = np.arange(2048) / fs
    r = np.linalg.norm(mics - src, axis=1)
    sig = np.sin(2 * np.pi * f * (t[:, None] - r[None, :] / 343.0)) / r[None, :]
    maps = kernels.Beamformer(mics, grid, fs, 512, band=(3900, 4100)).process(sig)
    for m in maps:
        assert np.unravel_index(np.argmax(m), m.shape) == (1, 5)


def test_bad_input(arch, rng):
    mics, grid = _setup(rng)
    bf = kernels.Beamformer(mics, grid, 8000.0, 256)
    with pytest.raises(ValueError, match="channels but the geometry has 12"):
        bf.process(np.zeros((1024, 11), np.float32))
    with pytest.raises(ValueError, match="fewer than one frame block"):
        bf.process(np.zeros((255, 12), np.float32))
    with pytest.raises(ValueError, match="finite"):
        bf.process(np.full((256, 12), np.nan, np.float32))
    with pytest.raises(TypeError, match="NumPy array"):
        bf.process([[0.0] * 12] * 256)
    with pytest.raises(ValueError, match="steer"):
        kernels.Beamformer(mics, grid, 8000.0, 256, steer="loud")
    with pytest.raises(ValueError, match="contains no FFT bin"):
        kernels.Beamformer(mics, grid, 8000.0, 256, band=(10.0, 20.0))
    with pytest.raises(ValueError, match="block_size"):
        kernels.Beamformer(mics, grid, 8000.0, 256, block_size=512)
    with pytest.raises(ValueError, match="sample_rate"):
        kernels.Beamformer(mics, grid, None, 256)
    with pytest.raises(ValueError, match="grid_pos"):
        kernels.Beamformer(mics, np.zeros((4, 2)), 8000.0, 256)
    with pytest.raises(ValueError, match="coincides with a microphone"):
        kernels.Beamformer(mics, mics[:2], 8000.0, 256)


# ---------------------------------------------------------------- Acoular, the external reference
@pytest.fixture(scope="module")
def acoular():
    os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
    ac = pytest.importorskip("acoular")
    ac.config.global_caching = "none"
    return ac


def _acoular_map(ac, sig, fs, mics, grid, block, window, overlap, steer, r_diag, bins):
    ts = ac.TimeSamples(data=np.asarray(sig, float), sample_freq=fs)
    ps = ac.PowerSpectra(source=ts, block_size=block, window=window, overlap=overlap, cached=False)
    g = ac.ImportGrid()
    g.pos = grid.reshape(-1, 3).T
    st = ac.SteeringVector(grid=g, mics=ac.MicGeom(pos_total=mics.T), steer_type=steer)
    bb = ac.BeamformerBase(freq_data=ps, steer=st, r_diag=r_diag, cached=False)
    return np.sum([bb.result[i] for i in range(*bins)], axis=0).reshape(grid.shape[:-1])


@pytest.mark.parametrize("steer,r_diag,window,overlap", [
    ("classic", True, "Rectangular", "None"),
    ("classic", False, "Hanning", "50%"),
    ("true level", True, "Hanning", "None"),
    ("true location", True, "Rectangular", "50%"),
    ("inverse", False, "Blackman", "None"),
])
def test_matches_acoular(arch, rng, acoular, steer, r_diag, window, overlap):
    """Same signals, geometry, grid and bins: Acoular's BeamformerBase map (one frame = the whole
    record, Welch blocks inside it) and ours agree within 1e-3 of the map's maximum."""
    mics, grid = _setup(rng, m=8, shape=(3, 4))
    fs, block, frame = 8000.0, 128, 512
    sig = rng.standard_normal((frame, len(mics)))
    bins = (4, 40)
    want = _acoular_map(acoular, sig, fs, mics, grid, block, window, overlap, steer, r_diag, bins)
    ov = {"None": 0.0, "50%": 0.5}[overlap]
    got = kernels.Beamformer(mics, grid, fs, frame, block_size=block, overlap=ov, window=window.lower(),
                             steer=steer, r_diag=r_diag, bins=bins).process(sig)[0]
    assert got.shape == want.shape
    assert _rel(got, want) < 1e-3
