"""Phantom cine reader: bit-exact against pycine-lite on a real recording, every storage on
synthetic files, and every malformed header a one-line InputError that allocates nothing large."""

import os
import struct
import tracemalloc
import warnings

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from camera_files import pack10, smooth_rgb, write_cine
from vibrotrack.pipeline.errors import InputError
from vibrotrack.pipeline.io.cfa import mosaic
from vibrotrack.pipeline.io.cine import LINLUT, CineFile, CineTimestampWarning, unpack10
from vibrotrack.pipeline.io.sources import CineSource, luminance, open_source

#: No Taichi kernel, array or process here: these tests run once, in the cpu half (tests/conftest.py).
pytestmark = pytest.mark.arch_independent

CINE = os.path.join(os.path.dirname(__file__), "..", "..", "data", "realdata", "data_small_cine.cine")


def _open_real():
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", CineTimestampWarning)
        return open_source(CINE)


def test_real_cine_matches_pycine_bit_exact():
    """Frames, in order and orientation, equal pycine-lite's unpacking plus the format's LinLUT.

    pycine-lite then stretches the values between black 64 and white 4064 (np.interp and a cast);
    that display step is not applied here, so it is not compared.
    """
    raw = pytest.importorskip("pycine.raw", reason="pycine-lite (the `test` extra) is the independent cine reader")
    from pycine.file import read_header

    ph = read_header(CINE)
    with _open_real() as src:
        ours = src.read()
        assert isinstance(src, CineSource) and src.bit_depth == 12 and ours.dtype == np.uint16
    assert ours.shape == (ph["cinefileheader"].ImageCount, ph["bitmapinfoheader"].biHeight,
                          ph["bitmapinfoheader"].biWidth) == (235, 32, 256)
    np.testing.assert_array_equal(LINLUT, raw.linLUT)
    with open(CINE, "rb") as fh:
        for i, off in enumerate(ph["pImage"]):
            fh.seek(off)
            ann = struct.unpack("<I", fh.read(4))[0]
            fh.seek(off + ann)
            ref = raw.linLUT[raw.unpack_10bit(fh.read(ph["bitmapinfoheader"].biSizeImage), 256, 32)]
            np.testing.assert_array_equal(ours[i], ref, err_msg=f"frame {i}")


def test_real_cine_rate_timestamps_and_trigger():
    pytest.importorskip("pycine.file", reason="pycine-lite (the `test` extra) is the independent cine reader")
    from pycine.file import read_header

    ph = read_header(CINE)
    with pytest.warns(CineTimestampWarning, match="frame 234"):
        src = open_source(CINE)
    assert src.fps == ph["setup"].FrameRate == 100
    np.testing.assert_array_equal(src.frame_numbers, ph["cinefileheader"].FirstImageNo + np.arange(235))
    times = np.concatenate([c.times for c in src.chunks(100)])
    ref = ph["timestamp"][:234] - ph["timestamp"][0]
    np.testing.assert_allclose(times[:234], ref, rtol=0, atol=1e-6)
    # the file's last timestamp jumps by ~2.5e7 s: that frame is timed by the frame rate instead
    assert times[234] == pytest.approx(times[233] + 1 / 100)
    meta = src._f.header.metadata()
    assert meta["camera serial"] == ph["setup"].Serial
    assert meta["exposure (us)"] == pytest.approx(ph["setup"].ShutterNs / 1000)


def test_cine_is_never_opened_by_opencv(tmp_path):
    """A cine file under another name is still recognised by its signature."""
    renamed = tmp_path / "clip.avi"
    renamed.write_bytes(open(CINE, "rb").read())
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", CineTimestampWarning)
        src = open_source(renamed)
    assert isinstance(src, CineSource)
    assert src.read(0, 1).max() > 255  # 12-bit values, not OpenCV's 8-bit BGR


@pytest.mark.parametrize("storage,top", [("8", 255), ("16", 4095), ("p12", 4095)])
def test_uncompressed_and_packed_round_trip(tmp_path, storage, top):
    rng = np.random.default_rng(1)
    frames = rng.integers(0, top + 1, size=(5, 6, 8)).astype(np.uint8 if storage == "8" else np.uint16)
    stamps = 0.25 + np.arange(5) / 1000.0
    path = write_cine(tmp_path / "a.cine", frames, 1000.0, storage=storage, first_image_no=-2, timestamps=stamps)
    with open_source(path) as src:
        np.testing.assert_array_equal(src.read(), frames)
        assert src.read().dtype == frames.dtype
        np.testing.assert_array_equal(src.frame_numbers, [-2, -1, 0, 1, 2])
        np.testing.assert_allclose(np.concatenate([c.times for c in src.chunks(2)]), np.arange(5) / 1000.0, atol=1e-9)
        assert src.fps == 1000.0


def test_packed_10_bit_is_linearised(tmp_path):
    codes = np.arange(5 * 4 * 8 * 6, dtype=np.uint16).reshape(5, 4 * 8, 6) % 1024
    np.testing.assert_array_equal(unpack10(pack10(codes), codes.size), codes.reshape(-1))
    path = write_cine(tmp_path / "p10.cine", codes, 500.0, storage="p10")
    with open_source(path) as src:
        assert src.bit_depth == 12
        np.testing.assert_array_equal(src.read(), LINLUT[codes])


@pytest.mark.parametrize("pattern", ["RGGB", "BGGR", "GRBG", "GBRG"])
def test_colour_cine_is_demosaiced_to_luminance(tmp_path, pattern):
    rgb = smooth_rgb(3, 24, 32, 4000).astype(np.uint16)
    plane = mosaic(rgb, pattern)
    path = write_cine(tmp_path / "c.cine", plane, 2000.0, storage="16", pattern=pattern)
    with open_source(path) as src:
        y = src.read()
        assert y.dtype == np.float32
    inner = (slice(None), slice(2, -2), slice(2, -2))
    np.testing.assert_allclose(y[inner], luminance(rgb)[inner], rtol=0.02)
    with open_source(path, raw=True) as src:  # the mosaic plane itself
        np.testing.assert_array_equal(src.read(), plane)


def test_interpolated_rgb_cine(tmp_path):
    rgb = smooth_rgb(2, 8, 8, 200).astype(np.uint8)
    path = write_cine(tmp_path / "rgb.cine", rgb, 100.0, storage="24")
    with open_source(path) as src:
        np.testing.assert_allclose(src.read(), luminance(rgb), atol=1e-4)
    with open_source(path, gray=False) as src:
        assert src.read().shape == (2, 8, 8, 3)


def test_truncated_cine_keeps_the_frames_before_the_break(tmp_path):
    frames = np.arange(4 * 6 * 8, dtype=np.uint8).reshape(4, 6, 8)
    path = write_cine(tmp_path / "t.cine", frames, 100.0)
    size = os.path.getsize(path)
    with open(path, "r+b") as fh:
        fh.truncate(size - 10)
    src = open_source(path)
    got = []
    with pytest.raises(InputError, match=r"t\.cine: frame 3 is missing"):
        for ch in src.chunks(2):
            got.append(ch.frames)
    np.testing.assert_array_equal(np.concatenate(got), frames[:3])


# -- malformed headers -------------------------------------------------------------------------
def _patch(path, offset, fmt, value):
    with open(path, "r+b") as fh:
        fh.seek(offset)
        fh.write(struct.pack("<" + fmt, value))


@pytest.fixture
def good(tmp_path):
    frames = np.arange(3 * 8 * 8, dtype=np.uint16).reshape(3, 8, 8)
    return write_cine(tmp_path / "g.cine", frames, 100.0, storage="16")


BITMAP, SETUP = 44, 84


@pytest.mark.parametrize("offset,fmt,value,words", [
    (0, "2s", b"XX", "starts with b'XX'"),
    (4, "H", 1, "Compression 1 (JPEG)"),
    (4, "H", 7, "Compression 7 (unknown)"),
    (BITMAP + 4, "i", 1 << 30, "biWidth x biHeight"),
    (BITMAP + 8, "i", 0, "biWidth x biHeight"),
    (BITMAP + 16, "I", 4, "biCompression 4 is unknown"),
    (BITMAP + 14, "H", 12, "biBitCount 12"),
    (BITMAP + 20, "I", 999, "biSizeImage 999"),
    (20, "I", 10 ** 9, "ImageCount 1000000000"),
    (20, "I", 0, "ImageCount 0"),
    (28, "I", 10 ** 9, "OffSetup 1000000000"),
    (SETUP + 140, "2s", b"ZZ", "Mark b'ZZ'"),
    (SETUP + 768, "I", 0, None),  # dFrameRate still gives the rate
    (SETUP + 896, "I", 40, "RealBPP 40"),
])
def test_malformed_header_is_one_line(good, offset, fmt, value, words):
    _patch(good, offset, fmt, value)
    if words is None:
        assert open_source(good).fps == 100.0
        return
    with pytest.raises(InputError) as err:
        open_source(good)
    msg = str(err.value)
    assert "\n" not in msg and str(good) in msg and words in msg


def test_zero_frame_rate_names_the_field(tmp_path):
    path = write_cine(tmp_path / "r.cine", np.zeros((2, 4, 4), np.uint8), 0.0, setup_length=900)
    with pytest.raises(InputError, match="FrameRate 0"):
        open_source(path)


def test_colour_without_a_bayer_code_is_refused(good):
    _patch(good, 4, "H", 2)  # raw colour filter array, CFA code still 0
    with pytest.raises(InputError, match="CFA 0x0 is not a Bayer mosaic"):
        open_source(good)


def test_image_size_in_annotation_is_checked(good):
    off = struct.unpack_from("<q", open(good, "rb").read(), struct.unpack_from("<I", open(good, "rb").read(), 32)[0])[0]
    _patch(good, off + 4, "I", 12)
    with pytest.raises(InputError, match="image 0 says it holds 12 bytes; expected 128"):
        CineFile(good)


# byte offset -> field, for fuzzing: every field the reader trusts
FIELDS = [(4, "H"), (16, "i"), (20, "I"), (24, "I"), (28, "I"), (32, "I"), (BITMAP + 4, "i"), (BITMAP + 8, "i"),
          (BITMAP + 14, "H"), (BITMAP + 16, "I"), (BITMAP + 20, "I"), (SETUP + 142, "H"), (SETUP + 768, "I"),
          (SETUP + 808, "I"), (SETUP + 896, "I"), (SETUP + 13472, "d")]


@settings(max_examples=150, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(field=st.sampled_from(FIELDS), value=st.integers(-2 ** 31, 2 ** 32 - 1) | st.sampled_from([0, 1, 2, 4, 8, 256, 1024]))
def test_fuzzed_header_reads_or_refuses_small(tmp_path, field, value):
    frames = np.arange(3 * 8 * 8, dtype=np.uint16).reshape(3, 8, 8)
    path = write_cine(tmp_path / "f.cine", frames, 100.0, storage="16")
    off, fmt = field
    if fmt == "d":
        value = float(value)
    elif fmt in ("H",):
        value %= 1 << 16
    elif fmt == "I":
        value %= 1 << 32
    else:
        value = (value + (1 << 31)) % (1 << 32) - (1 << 31)
    _patch(path, off, fmt, value)
    tracemalloc.start()
    try:
        with open_source(path) as src:
            src.read()
    except InputError as exc:
        assert "\n" not in str(exc) and str(path) in str(exc)
    finally:
        peak = tracemalloc.get_traced_memory()[1]
        tracemalloc.stop()
    assert peak < 4 << 20  # bytes: nothing sized by a corrupt field is allocated


def test_images_beyond_the_file_are_refused_at_open(good):
    data = open(good, "rb").read()
    table = struct.unpack_from("<I", data, 32)[0]
    _patch(good, table, "q", len(data) + 10)
    with pytest.raises(InputError, match=r"image 0 \(offset \d+, 128 bytes\) lies beyond the end"):
        open_source(good)
