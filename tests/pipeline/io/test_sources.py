"""Every source format round-trips the same frames; bad input names the file and frame."""

import json
import warnings

import cv2
import numpy as np
import pytest

from vibrotrack.pipeline.errors import InputError
from vibrotrack.pipeline.io.mraw import pack12, read_header, unpack12, write_mraw
from vibrotrack.pipeline.io.sources import ArraySource, LossyCodecWarning, luminance, open_source

#: No Taichi kernel, array or process here: these tests run once, in the cpu half (tests/conftest.py).
pytestmark = pytest.mark.arch_independent

T, H, W = 21, 12, 16


@pytest.fixture(scope="module")
def gray8():
    rng = np.random.default_rng(7)
    return rng.integers(0, 256, (T, H, W), dtype=np.uint8)


@pytest.fixture(scope="module")
def gray16():
    rng = np.random.default_rng(8)
    return rng.integers(0, 65536, (T, H, W), dtype=np.uint16)


def read_all(src, size=5):
    chunks = list(src.chunks(size))
    starts = [c.start for c in chunks]
    assert starts == list(range(0, len(starts) * size, size))
    for c in chunks:
        assert c.times.shape == (c.frames.shape[0],)
    return np.concatenate([c.frames for c in chunks]), np.concatenate([c.times for c in chunks])


def test_npy_is_memory_mapped_and_round_trips(tmp_path, gray8):
    p = tmp_path / "a.npy"
    np.save(p, gray8)
    with open_source(p, fps=500) as src:
        assert isinstance(src, ArraySource) and isinstance(src._a, np.memmap)
        assert (src.n_frames, src.frame_shape, src.fps) == (T, (H, W), 500.0)
        got, times = read_all(src)
    np.testing.assert_array_equal(got, gray8)
    np.testing.assert_allclose(times, np.arange(T) / 500.0)


def test_npy_fps_from_sidecar_json(tmp_path, gray8):
    np.save(tmp_path / "s.npy", gray8)
    (tmp_path / "s.json").write_text(json.dumps({"fps": 2000.0}))
    assert open_source(tmp_path / "s.npy").fps == 2000.0
    assert open_source(tmp_path / "s.npy", fps=100).fps == 100.0


def test_npz_round_trips(tmp_path, gray16):
    np.savez(tmp_path / "b.npz", frames=gray16, fps=np.array(1000.0))
    with open_source(tmp_path / "b.npz") as src:
        assert src.fps == 1000.0 and src.dtype == np.uint16
        np.testing.assert_array_equal(read_all(src)[0], gray16)


@pytest.mark.parametrize("ext", [".png", ".tif", ".bmp"])
def test_image_folder_round_trips_in_natural_order(tmp_path, gray8, ext):
    for i, f in enumerate(gray8):  # names f0, f1, ..., f20: natural sort puts f2 before f10
        cv2.imwrite(str(tmp_path / f"f{i}{ext}"), f)
    with open_source(tmp_path, fps=300) as src:
        assert src.n_frames == T and src.dtype == np.uint8
        np.testing.assert_array_equal(read_all(src)[0], gray8)
        np.testing.assert_array_equal(src.read(3, 9), gray8[3:9])


def test_image_folder_16bit_png(tmp_path, gray16):
    for i, f in enumerate(gray16):
        cv2.imwrite(str(tmp_path / f"img_{i:04d}.png"), f)
    with open_source(tmp_path, fps=300) as src:
        assert src.dtype == np.uint16
        np.testing.assert_array_equal(read_all(src)[0], gray16)


def test_colour_becomes_luminance(tmp_path):
    rng = np.random.default_rng(1)
    rgb = rng.integers(0, 256, (6, H, W, 3), dtype=np.uint8)
    want = (0.299 * rgb[..., 0].astype(np.float64) + 0.587 * rgb[..., 1] + 0.114 * rgb[..., 2])
    np.save(tmp_path / "c.npy", rgb)
    got = open_source(tmp_path / "c.npy", fps=10).read()
    assert got.dtype == np.float32 and got.shape == (6, H, W)
    np.testing.assert_allclose(got, want, atol=1e-3)
    np.testing.assert_allclose(luminance(rgb), want, atol=1e-3)
    d = tmp_path / "folder"
    d.mkdir()
    for i, f in enumerate(rgb):
        cv2.imwrite(str(d / f"{i}.png"), f[..., ::-1])  # OpenCV writes BGR
    np.testing.assert_allclose(open_source(d, fps=10).read(), want, atol=1e-3)
    # gray=False gives RGB uint8 back
    np.testing.assert_array_equal(open_source(d, fps=10, gray=False).read(), rgb)
    np.testing.assert_array_equal(open_source(tmp_path / "c.npy", fps=10, gray=False).read(), rgb)


def test_gray_false_on_gray_sources(tmp_path, gray8, gray16):
    a = open_source(gray8, fps=10, gray=False).read()
    assert a.shape == (T, H, W, 3) and a.dtype == np.uint8
    np.testing.assert_array_equal(a[..., 1], gray8)
    b = open_source(gray16, fps=10, gray=False).read()
    np.testing.assert_array_equal(b[..., 0], (gray16 >> 8).astype(np.uint8))


def test_lossless_video_round_trips(tmp_path, gray8):
    p = str(tmp_path / "v.avi")
    w = cv2.VideoWriter(p, cv2.VideoWriter_fourcc(*"FFV1"), 250.0, (W, H), False)
    assert w.isOpened()
    for f in gray8:
        w.write(f)
    w.release()
    with warnings.catch_warnings():
        warnings.simplefilter("error", LossyCodecWarning)
        src = open_source(p)
    assert src.fps == pytest.approx(250.0) and src.dtype == np.uint8 and src.frame_shape == (H, W)
    got, times = read_all(src, size=8)
    np.testing.assert_array_equal(got, gray8)
    np.testing.assert_allclose(times, np.arange(T) / 250.0)
    # a second pass rewinds
    np.testing.assert_array_equal(src.read(), gray8)
    src.close()


def test_lossy_video_warns(tmp_path):
    p = str(tmp_path / "v.mp4")
    w = cv2.VideoWriter(p, cv2.VideoWriter_fourcc(*"mp4v"), 100.0, (32, 32))
    for i in range(5):
        w.write(np.full((32, 32, 3), 40 * i, np.uint8))
    w.release()
    with pytest.warns(LossyCodecWarning, match="lossy"):
        src = open_source(p, fps=1000)
    assert src.fps == 1000.0
    assert src.read().shape == (5, 32, 32)


def test_pack12_layout():
    # two pixels 0xABC, 0x123 -> bytes AB C1 23 (big-endian nibbles)
    np.testing.assert_array_equal(pack12(np.array([0xABC, 0x123])), [0xAB, 0xC1, 0x23])
    v = np.random.default_rng(2).integers(0, 4096, 1000).astype(np.uint16)
    np.testing.assert_array_equal(unpack12(pack12(v), v.size), v)


@pytest.mark.parametrize("bits", [8, 12, 16])
@pytest.mark.parametrize("header", ["cih", "cihx"])
def test_mraw_round_trips(tmp_path, gray8, gray16, bits, header):
    frames = gray8 if bits == 8 else (gray16 >> 4 if bits == 12 else gray16)
    hp = write_mraw(str(tmp_path / "rec"), frames, fps=20000, bits=bits, header=header)
    h = read_header(hp)
    assert (h.width, h.height, h.n_frames, h.bits, h.fps) == (W, H, T, bits, 20000.0)
    for path in (hp, str(tmp_path / "rec.mraw")):
        with open_source(path) as src:
            assert src.fps == 20000.0 and src.frame_shape == (H, W)
            got, _ = read_all(src, size=6)
            assert got.dtype == (np.uint8 if bits == 8 else np.uint16)
            np.testing.assert_array_equal(got, frames)


def test_mraw_12bit_file_bytes(tmp_path):
    frames = np.array([[[0xABC, 0x123]]], dtype=np.uint16)  # (1, 1, 2)
    write_mraw(str(tmp_path / "x"), frames, fps=1000, bits=12)
    assert (tmp_path / "x.mraw").read_bytes() == bytes([0xAB, 0xC1, 0x23])


def test_truncated_mraw_names_the_missing_frame(tmp_path, gray8):
    write_mraw(str(tmp_path / "t"), gray8, fps=1000)
    data = (tmp_path / "t.mraw").read_bytes()
    (tmp_path / "t.mraw").write_bytes(data[: 13 * H * W + 5])
    src = open_source(tmp_path / "t.cih")
    got = []
    with pytest.raises(InputError, match="frame 13 is missing"):
        for c in src.chunks(5):
            got.append(c.frames)
    np.testing.assert_array_equal(np.concatenate(got), gray8[:13])


def _put(path, data):
    path.write_bytes(data) if isinstance(data, bytes) else path.write_text(data)
    return path


def _mkdir(path):
    path.mkdir()
    return path


def _save(path, array):
    np.save(path, array)
    return path


@pytest.mark.parametrize("make, words", [
    (lambda d: d / "nope.npy", "no such file"),
    (lambda d: _mkdir(d / "empty"), "holds no images"),
    (lambda d: _put(d / "c.npy", b"\x93NUMPY garbage"), "not a readable .npy"),
    (lambda d: _put(d / "v.avi", b"\x00" * 100), "cannot open as a video"),
    (lambda d: _put(d / "h.cih", "Image Width : 4\n"), "no 'Record Rate(fps)' entry"),
    (lambda d: _put(d / "z.npz", b"PK\x03\x04broken"), "not a readable .npz"),
    (lambda d: _save(d / "b.npy", np.zeros((4, 4), np.uint8)), "expected frames (T, H, W)"),
    (lambda d: _save(d / "i.npy", np.zeros((2, 4, 4), np.int32)), "must be uint8, uint16"),
    (lambda d: _put(d / "one.png", b"x"), "a single image"),
])
def test_bad_inputs(tmp_path, make, words):
    with pytest.raises(InputError) as e:
        open_source(make(tmp_path), fps=100)
    assert words in str(e.value)


def test_truncated_npy(tmp_path, gray8):
    np.save(tmp_path / "t.npy", gray8)
    data = (tmp_path / "t.npy").read_bytes()
    (tmp_path / "t.npy").write_bytes(data[: len(data) // 2])
    with pytest.raises(InputError, match="not a readable .npy"):
        open_source(tmp_path / "t.npy", fps=100)


def test_folder_with_a_frame_of_another_size(tmp_path, gray8):
    for i in range(6):
        cv2.imwrite(str(tmp_path / f"{i}.png"), gray8[i] if i != 4 else np.zeros((H + 1, W), np.uint8))
    src = open_source(tmp_path, fps=100)
    with pytest.raises(InputError, match="frame 4 is 16x13 pixels; the first image is 16x12"):
        src.read()


@pytest.mark.parametrize("ext,words", [(".raw", "export it from the camera software"), (".seq", "StreamPix")])
def test_camera_formats_not_read_exactly_are_refused_by_name(tmp_path, ext, words):
    """Never handed to OpenCV's FFmpeg backend, which would decode them to 8-bit BGR or fail vaguely."""
    path = tmp_path / f"clip{ext}"
    path.write_bytes(b"\0" * 4096)
    with pytest.raises(InputError, match=rf"high-speed camera format \({ext}\).*{words}"):
        open_source(path)


def test_mraw_without_header_and_cine_without_signature(tmp_path):
    (tmp_path / "a.mraw").write_bytes(b"\0" * 64)
    with pytest.raises(InputError, match=r"no a\.cih or \.cihx header beside it"):
        open_source(tmp_path / "a.mraw")
    (tmp_path / "b.cine").write_bytes(b"RIFF" + b"\0" * 200)
    with pytest.raises(InputError, match="a Phantom cine file starts with b'CI'"):
        open_source(tmp_path / "b.cine")
