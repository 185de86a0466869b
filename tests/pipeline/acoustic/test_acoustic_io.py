"""Readers, camera grid and the ``vibrotrack acoustic`` command."""

import numpy as np
import pytest
from scipy.io import wavfile

from vibrotrack import kernels
from vibrotrack.pipeline.acoustic import imaging as A
from vibrotrack.pipeline.cli import main
from vibrotrack.pipeline.errors import InputError


# ---------------------------------------------------------------- geometry
@pytest.mark.arch_independent
def test_read_acoular_bundled_geometry_matches_acoular():
    ac = pytest.importorskip("acoular")
    import os

    path = os.path.join(os.path.dirname(ac.__file__), "xml", "array_64.xml")
    got = A.read_geometry(path)
    want = ac.MicGeom(file=path).pos.T
    np.testing.assert_allclose(got, want)
    np.testing.assert_allclose(A.default_geometry(), want)
    assert A.iit_like_geometry().shape == (128, 3)


@pytest.mark.arch_independent
def test_geometry_roundtrip_and_errors(tmp_path, rng):
    pos = rng.uniform(-0.3, 0.3, (9, 3))
    p = A.write_geometry(tmp_path / "g.xml", pos)
    np.testing.assert_allclose(A.read_geometry(p), pos, atol=1e-6)
    np.testing.assert_allclose(A.read_geometry(p, flip_y=True)[:, 1], -pos[:, 1], atol=1e-6)
    (tmp_path / "bad.xml").write_text("<MicArray><pos x='1' y='2'/></MicArray>")
    with pytest.raises(InputError, match="no 'z' attribute"):
        A.read_geometry(tmp_path / "bad.xml")
    (tmp_path / "broken.xml").write_text("<MicArray><pos")
    with pytest.raises(InputError, match="not valid XML"):
        A.read_geometry(tmp_path / "broken.xml")
    with pytest.raises(InputError, match="does not exist"):
        A.read_geometry(tmp_path / "missing.xml")


# ---------------------------------------------------------------- signals
@pytest.mark.arch_independent
def test_read_wav_int16_and_float(tmp_path, rng):
    x = (rng.standard_normal((500, 4)) * 5000).astype(np.int16)
    wavfile.write(tmp_path / "a.wav", 16000, x)
    sig, rate = A.read_signals(tmp_path / "a.wav")
    assert rate == 16000.0 and sig.shape == (500, 4) and sig.dtype == np.float32
    np.testing.assert_allclose(sig, x / 32767.0, rtol=1e-6)
    y = rng.standard_normal((300, 3)).astype(np.float32)
    wavfile.write(tmp_path / "b.wav", 8000, y)
    sig, rate = A.read_signals(tmp_path / "b.wav")
    np.testing.assert_array_equal(sig, y)
    with pytest.raises(InputError, match="sampled at 8000"):
        A.read_signals(tmp_path / "b.wav", sample_rate=16000)


@pytest.mark.arch_independent
def test_read_npy_needs_rate(tmp_path, rng):
    x = rng.standard_normal((64, 5)).astype(np.float32)
    np.save(tmp_path / "s.npy", x)
    with pytest.raises(InputError, match="no sample rate"):
        A.read_signals(tmp_path / "s.npy")
    sig, rate = A.read_signals(tmp_path / "s.npy", sample_rate=1000)
    np.testing.assert_array_equal(sig, x)
    np.save(tmp_path / "t.npy", x.ravel())
    with pytest.raises(InputError, match="samples, microphones"):
        A.read_signals(tmp_path / "t.npy", sample_rate=1000)


def _write_acoular_h5(path, data, rate):
    ac = pytest.importorskip("acoular")
    ac.WriteH5(source=ac.TimeSamples(data=data, sample_freq=rate), file=str(path)).save()
    return path


@pytest.mark.arch_independent
def test_read_acoular_h5_matches_acoular(tmp_path, rng):
    ac = pytest.importorskip("acoular")
    pytest.importorskip("h5py", reason="h5py (the `acoustic` extra) reads HDF5 time data")
    data = rng.standard_normal((3000, 7)).astype(np.float32)
    path = _write_acoular_h5(tmp_path / "rec.h5", data, 51200.0)
    got, rate = A.read_signals(path)
    ts = ac.TimeSamples(file=str(path))
    assert rate == ts.sample_freq == 51200.0
    assert got.shape == (ts.num_samples, ts.num_channels) == (3000, 7)
    np.testing.assert_array_equal(got, ts.data[:])
    assert A.read_signals(path, sample_rate=51200)[1] == 51200.0
    with pytest.raises(InputError, match="sampled at 51200 Hz but sample_rate=48000"):
        A.read_signals(path, sample_rate=48000)


@pytest.mark.arch_independent
def test_read_h5_errors(tmp_path):
    h5py = pytest.importorskip("h5py", reason="h5py (the `acoustic` extra) reads HDF5 time data")
    with h5py.File(tmp_path / "other.h5", "w") as f:
        f["signals"] = np.zeros((10, 2))
    with pytest.raises(InputError, match="no 'time_data' array"):
        A.read_signals(tmp_path / "other.h5")
    with h5py.File(tmp_path / "norate.h5", "w") as f:
        f["time_data"] = np.zeros((10, 2))
    with pytest.raises(InputError, match="no 'sample_freq' attribute"):
        A.read_signals(tmp_path / "norate.h5")
    with h5py.File(tmp_path / "badrate.h5", "w") as f:
        f["time_data"] = np.zeros((10, 2))
        f["time_data"].attrs["sample_freq"] = -5.0
    with pytest.raises(InputError, match="'sample_freq' of 'time_data' is -5.0"):
        A.read_signals(tmp_path / "badrate.h5")
    (tmp_path / "junk.h5").write_bytes(b"not hdf5")
    with pytest.raises(InputError, match="not a readable HDF5 file"):
        A.read_signals(tmp_path / "junk.h5")


@pytest.mark.arch_independent
def test_read_iit_dc_frames_column_major(tmp_path, rng):
    """Each ``A_%06d.dc`` is int32 128 x 1024 column-major: value (mic i, sample j) at i + 128 j."""
    mats = [rng.integers(-2 ** 20, 2 ** 20, (128, 1024), dtype=np.int32) for _ in range(3)]
    for k, m in enumerate(mats):
        m.flatten(order="F").astype("<i4").tofile(tmp_path / f"A_{k + 1:06d}.dc")
    sig, rate = A.read_signals(tmp_path, fps=12)
    assert rate == 12 * 1024 and sig.shape == (3 * 1024, 128)
    np.testing.assert_array_equal(sig, np.concatenate([m.T for m in mats], 0).astype(np.float32))
    with pytest.raises(InputError, match="sample rate"):
        A.read_signals(tmp_path)
    (tmp_path / "A_000009.dc").write_bytes(b"\0" * 100)
    with pytest.raises(InputError, match="expected 128 x 1024"):
        A.read_signals(tmp_path, fps=12)


# ---------------------------------------------------------------- camera
@pytest.mark.arch_independent
def test_camera_grid_registers_with_pixels():
    cam = A.PinholeCamera(640, 480, hfov=60.0, offset=(0.05, -0.02, 0.0))
    grid = A.focus_grid(cam, (60, 80), 3.0)
    assert grid.shape == (60, 80, 3)
    np.testing.assert_allclose(grid[..., 2], 3.0)
    uv = cam.project(grid)
    # acoustic pixel (i, j) centres on image pixel ((j + .5) * 8 - .5, (i + .5) * 8 - .5)
    np.testing.assert_allclose(uv[..., 0], np.broadcast_to((np.arange(80) + 0.5) * 8 - 0.5, (60, 80)), atol=1e-9)
    np.testing.assert_allclose(uv[..., 1], np.broadcast_to(((np.arange(60) + 0.5) * 8 - 0.5)[:, None], (60, 80)), atol=1e-9)
    # the image's left and right edges are hfov apart
    edge = cam.unproject(np.array([-0.5, 639.5]), np.array([239.5, 239.5]), 1.0) - np.array(cam.offset)
    ang = np.degrees(np.arctan2(edge[:, 0], edge[:, 2]))
    np.testing.assert_allclose(ang[1] - ang[0], 60.0, atol=0.1)


@pytest.mark.arch_independent
def test_camera_bad_input():
    with pytest.raises(InputError, match="hfov"):
        A.PinholeCamera(640, 480, hfov=190)
    with pytest.raises(InputError, match="field of view"):
        A.PinholeCamera(640, 480)
    cam = A.PinholeCamera(64, 48, fx=50.0)
    with pytest.raises(InputError, match="outside the camera's field of view"):
        A.focus_grid(cam, (4, 4), 2.0, region=(-10, 0, 30, 20))
    with pytest.raises(InputError, match="focus distance"):
        A.focus_grid(cam, (4, 4), -1.0)


# ---------------------------------------------------------------- command line
@pytest.fixture
def recording(tmp_path, rng):
    mics = A.iit_like_geometry()[::8]  # 16 mics
    A.write_geometry(tmp_path / "g.xml", mics)
    cam = A.PinholeCamera(160, 120, hfov=60.0)
    src = A.focus_grid(cam, (6, 8), 2.0)[2, 6]
    fs, n = 8192.0, 4096
    t = np.arange(n) / fs
    r = np.linalg.norm(mics - src, axis=1)
    sig = np.zeros((n, len(mics)))
    for f in (2000.0, 2600.0, 3100.0):
        sig += np.sin(2 * np.pi * f * (t[:, None] - r / 343.0)) / r
    sig += 0.01 * rng.standard_normal(sig.shape)
    np.save(tmp_path / "s.npy", sig.astype(np.float32))
    wavfile.write(tmp_path / "s.wav", int(fs), sig.astype(np.float32))
    return tmp_path, mics, cam, sig, fs


@pytest.mark.parametrize("signals", ["s.wav", "s.h5"])
def test_cli_acoustic_writes_kernel_maps(recording, arch, signals):
    d, mics, cam, sig, fs = recording
    if signals == "s.h5":
        pytest.importorskip("h5py", reason="h5py (the `acoustic` extra) reads HDF5 time data")
        _write_acoular_h5(d / signals, sig.astype(np.float32), fs)
    out = d / "maps.npy"
    rc = main(["acoustic", "--signals", str(d / signals), "--geometry", str(d / "g.xml"), "--fps", "8",
               "--out", str(out), "--image-size", "160x120", "--grid", "6x8", "--distance", "2",
               "--band", "1500,3500", "--arch", arch])
    assert rc == 0
    maps = np.load(out)
    assert maps.shape == (4, 6, 8) and maps.dtype == np.float32
    want = A.acoustic_maps(sig.astype(np.float32), mics, fs, 8, cam, (6, 8), 2.0, band=(1500, 3500), reference=True)
    np.testing.assert_allclose(maps / want.max(), want / want.max(), atol=1e-4)
    for m in maps:  # the source sits in acoustic pixel (2, 6)
        assert np.unravel_index(np.argmax(m), m.shape) == (2, 6)


@pytest.mark.arch_independent
@pytest.mark.parametrize("extra,message", [
    (["--sample-rate", "8192", "--geometry", "64"], "channels but the geometry has 64"),
    ([], "no sample rate"),
    (["--sample-rate", "8192", "--fps", "1"], "fewer than one frame block"),
    (["--sample-rate", "8192", "--region", "0,0,200,120"], "outside the camera's field of view"),
])
def test_cli_acoustic_bad_input(recording, capsys, extra, message):
    d = recording[0]
    argv = ["acoustic", "--signals", str(d / "s.npy"), "--geometry", str(d / "g.xml"), "--fps", "8",
            "--out", str(d / "x.npy"), "--image-size", "160x120", "--grid", "6x8"]
    # later options override earlier ones in argparse
    rc = main(argv + extra)
    assert rc == 2
    err = capsys.readouterr().err
    assert message in err and "Traceback" not in err
    assert not (d / "x.npy").exists()


@pytest.mark.arch_independent
def test_kernel_names_exported():
    assert kernels.Beamformer.__module__.endswith("_acoustic.beamform")
    assert kernels.reference.Beamformer.__module__.endswith("_acoustic.reference")
