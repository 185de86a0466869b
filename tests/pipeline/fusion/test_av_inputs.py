"""Acoustic inputs (npy/npz/IIT layout), band reduction, flips, and alignment onto the video."""

import cv2
import numpy as np
import pytest
from scipy.io import savemat
from scenes import drifting_flicker

from vibrotrack.pipeline.fusion.alignment import AlignedStream
from vibrotrack.pipeline.io.maps import MapStream, flip_maps, is_iit_folder, load_maps, reduce_bands
from vibrotrack.pipeline.errors import InputError


def _maps(T=5, h=6, w=8, seed=0):
    return np.random.default_rng(seed).random((T, h, w)).astype(np.float32)


@pytest.mark.arch_independent
def test_reduce_bands():
    a = np.random.default_rng(1).random((3, 4, 5, 7))
    np.testing.assert_allclose(reduce_bands(a), a.sum(axis=-1).astype(np.float32), rtol=1e-6)
    np.testing.assert_array_equal(reduce_bands(a, 2), a[..., 2].astype(np.float32))
    z = a + 1j * a
    np.testing.assert_allclose(reduce_bands(z), (2 * a * a).sum(axis=-1), rtol=1e-5)
    assert reduce_bands(a[..., 0]).dtype == np.float32
    with pytest.raises(InputError, match="out of range"):
        reduce_bands(a, 9)
    with pytest.raises(InputError, match=r"\(T, h, w\)"):
        reduce_bands(a[0, 0])
    with pytest.raises(InputError, match="finite"):
        reduce_bands(np.full((2, 3, 3), np.nan))


@pytest.mark.arch_independent
def test_flip_maps():
    m = _maps()
    np.testing.assert_array_equal(flip_maps(m, "lr"), m[:, :, ::-1])
    np.testing.assert_array_equal(flip_maps(m, "ud"), m[:, ::-1, :])
    np.testing.assert_array_equal(flip_maps(m, "both"), np.rot90(m, 2, axes=(1, 2)))
    with pytest.raises(ValueError, match="flip must be"):
        flip_maps(m, "diagonal")


@pytest.mark.arch_independent
def test_load_npy_npz(tmp_path):
    m = _maps()
    np.save(tmp_path / "a.npy", m)
    s = load_maps(tmp_path / "a.npy", fps=12)
    np.testing.assert_array_equal(s.maps, m)
    assert s.fps == 12 and s.kind == "npy" and s.shape == (6, 8)
    bands = np.random.default_rng(2).random((5, 6, 8, 4)).astype(np.float32)
    np.save(tmp_path / "b.npy", bands)
    np.testing.assert_allclose(load_maps(tmp_path / "b.npy").maps, bands.sum(-1), rtol=1e-6)
    np.savez(tmp_path / "one.npz", whatever=m)
    np.testing.assert_array_equal(load_maps(tmp_path / "one.npz").maps, m)
    np.savez(tmp_path / "two.npz", x=m, y=m * 2)
    with pytest.raises(InputError, match="several arrays"):
        load_maps(tmp_path / "two.npz")
    np.testing.assert_array_equal(load_maps(tmp_path / "two.npz", key="y").maps, m * 2)
    np.savez(tmp_path / "named.npz", acoustic=m, other=m * 3)
    np.testing.assert_array_equal(load_maps(tmp_path / "named.npz").maps, m)
    np.testing.assert_array_equal(load_maps(tmp_path / "a.npy", flip="lr").maps, m[:, :, ::-1])


@pytest.mark.arch_independent
def test_load_errors(tmp_path):
    with pytest.raises(InputError, match="does not exist"):
        load_maps(tmp_path / "missing.npy")
    (tmp_path / "bad.npy").write_bytes(b"not an npy file")
    with pytest.raises(InputError, match="cannot read"):
        load_maps(tmp_path / "bad.npy")
    with pytest.raises(InputError, match="fps"):
        np.save(tmp_path / "a.npy", _maps())
        load_maps(tmp_path / "a.npy", fps=0)


def _write_iit(folder, T=3, key="Beam", h=6, w=8, bands=5, seed=0):
    r = np.random.default_rng(seed)
    folder.mkdir(exist_ok=True)
    data = []
    for k in range(1, T + 1):
        a = r.random((h, w, bands))
        data.append(a)
        savemat(folder / f"Data_{k}.mat", {key: a})
        cv2.imwrite(str(folder / f"I_{k:06d}.bmp"), np.full((h * 10, w * 10, 3), 10 * k, np.uint8))
    return np.stack(data)


@pytest.mark.arch_independent
def test_iit_layout_beam_sum_and_flip(tmp_path):
    data = _write_iit(tmp_path / "seq", T=11)  # Data_10.mat, Data_11.mat must sort after Data_2.mat
    assert is_iit_folder(tmp_path / "seq")
    s = load_maps(tmp_path / "seq")
    assert s.kind == "iit" and s.n_frames == 11
    want = data.sum(-1)[:, ::-1, ::-1]  # the dataset's maps are mirrored both ways: undone on loading
    np.testing.assert_allclose(s.maps, want, rtol=1e-5)
    kept = load_maps(tmp_path / "seq", flip="none")
    np.testing.assert_allclose(kept.maps, data.sum(-1), rtol=1e-5)


@pytest.mark.arch_independent
def test_iit_layout_mfcc_uses_energy_coefficient(tmp_path):
    data = _write_iit(tmp_path / "seq", T=2, key="MFCC", bands=12)
    s = load_maps(tmp_path / "seq", flip="none")
    np.testing.assert_allclose(s.maps, data[..., 0], rtol=1e-6)
    np.testing.assert_allclose(load_maps(tmp_path / "seq", flip="none", bands="sum").maps, data.sum(-1), rtol=1e-5)
    with pytest.raises(InputError, match="no variable"):
        load_maps(tmp_path / "seq", key="Beam")


@pytest.mark.arch_independent
def test_iit_visible_frames_readable_from_same_folder(tmp_path):
    from vibrotrack.pipeline.io.sources import open_source

    _write_iit(tmp_path / "seq", T=3)
    with open_source(tmp_path / "seq", gray=False) as src:
        frames = src.read()
    assert frames.shape == (3, 60, 80, 3)
    assert frames[2, 0, 0, 0] == 30


@pytest.mark.arch_independent
def test_aligned_space_and_linear_time():
    m = _maps(T=5, h=6, w=8)
    al = AlignedStream(MapStream(m, fps=12.0), (48, 64), n_frames=10, fps=30.0)
    np.testing.assert_allclose(al.positions, np.arange(10) * 0.4)
    up = lambda a: cv2.resize(a, (64, 48), interpolation=cv2.INTER_LINEAR)  # noqa: E731
    np.testing.assert_allclose(al.frame(0), up(m[0]), rtol=1e-6)
    np.testing.assert_allclose(al.frame(1), up(0.6 * m[0] + 0.4 * m[1]), rtol=1e-5, atol=1e-6)
    np.testing.assert_allclose(al.frame(5), up(m[2]), rtol=1e-5, atol=1e-6)
    assert al.frames(2, 4).shape == (2, 48, 64)
    near = AlignedStream(MapStream(m, fps=12.0), (48, 64), 10, 30.0, interp="nearest")
    np.testing.assert_allclose(near.frame(2), up(m[1]), rtol=1e-6)  # 0.8 -> 1
    prev = AlignedStream(MapStream(m, fps=12.0), (48, 64), 10, 30.0, interp="previous")
    np.testing.assert_allclose(prev.frame(2), up(m[0]), rtol=1e-6)  # 0.8 -> 0
    with pytest.raises(IndexError):
        al.frame(10)


@pytest.mark.arch_independent
def test_aligned_one_to_one_without_fps_and_same_grid():
    m = _maps(T=4, h=48, w=64)
    al = AlignedStream(MapStream(m), (48, 64), n_frames=4)
    np.testing.assert_array_equal(al.frame(3), m[3])


@pytest.mark.arch_independent
def test_aligned_errors():
    m = _maps(T=5, h=6, w=8)
    with pytest.raises(InputError, match="aspect"):
        AlignedStream(MapStream(m, fps=12.0), (48, 48), 5, 12.0)
    AlignedStream(MapStream(m, fps=12.0), (48, 48), 5, 12.0, stretch=True)
    with pytest.raises(InputError, match="frame rates"):
        AlignedStream(MapStream(m), (48, 64), 7)
    with pytest.raises(InputError, match="shorter than the video"):
        AlignedStream(MapStream(m, fps=12.0), (48, 64), 30, 30.0)  # 0.42 s of maps, 1 s of video
    with pytest.raises(ValueError, match="interp"):
        AlignedStream(MapStream(m, fps=12.0), (48, 64), 5, 12.0, interp="cubic")


def test_vibration_maps_from_localizer():
    from vibrotrack.pipeline.fusion.alignment import vibration_maps
    from vibrotrack.pipeline.vibration.localizer import VibrationLocalizer

    frames = drifting_flicker()
    loc = VibrationLocalizer(1000.0, 100.0, 20.0)
    s = vibration_maps(frames, loc, which="ratio")
    assert s.maps.shape == frames.shape and s.fps == 1000.0 and s.maps.dtype == np.float32
    last = s.maps[-1]
    assert last[10:14, 17:19].min() > 0.5  # the flickering patch (now at x = 17..22, there for 50+ frames)
    assert last[:, :4].max() == 0  # the still background
    v = vibration_maps(frames, loc, which="V", n_frames=60)
    assert v.n_frames == 60 and set(np.unique(v.maps)) <= {0.0, 1.0}
    with pytest.raises(ValueError, match="which"):
        vibration_maps(frames, loc, which="X")


@pytest.mark.arch_independent
@pytest.mark.parametrize("scale", [3e37, 1e-30])
def test_maps_of_extreme_magnitude_are_scaled_to_a_peak_of_one(scale):
    rng = np.random.default_rng(3)
    maps = rng.random((3, 12, 16)).astype(np.float32) + 0.1
    np.testing.assert_array_equal(reduce_bands(maps), maps)  # ordinary magnitudes: unchanged
    scaled = reduce_bands(maps.astype(np.float64) * scale)
    np.testing.assert_allclose(scaled, maps / maps.max(), rtol=1e-5)
    from vibrotrack.kernels import reference

    tpl = scaled[0, 3:9, 4:12]
    surf = reference.match_template(scaled[1], tpl)
    np.testing.assert_allclose(surf, reference.match_template(maps[1], maps[0, 3:9, 4:12]), atol=1e-4)
    assert np.abs(surf).max() > 0.1
