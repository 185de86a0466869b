"""Photron MRAW beyond monochrome: the real recording bit-exact against pyMRAW, Raw (Bayer)
recordings demosaiced or kept raw, and every CIH field the reader uses validated."""

import os
import subprocess
import sys

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from camera_files import smooth_rgb
from vibrotrack.pipeline.errors import InputError
from vibrotrack.pipeline.io.cfa import mosaic
from vibrotrack.pipeline.io.mraw import read_header, write_mraw
from vibrotrack.pipeline.io.sources import MrawSource, luminance, open_source

BEAM = os.path.join(os.path.dirname(__file__), "..", "..", "data", "realdata", "data_showcase.cih")


@pytest.mark.arch_independent
def test_real_mraw_matches_pymraw_bit_exact():
    pyMRAW = pytest.importorskip("pyMRAW", reason="pyMRAW (the `test` extra) is the independent MRAW reader")
    ref, info = pyMRAW.load_video(BEAM)
    with open_source(BEAM) as src:
        ours = src.read()
        assert isinstance(src, MrawSource)
        assert src.fps == info["Record Rate(fps)"] == 15000
        assert ours.dtype == np.uint8 and src.bit_depth == 8
    assert ours.shape == (info["Total Frame"], info["Image Height"], info["Image Width"]) == (75, 40, 640)
    np.testing.assert_array_equal(ours, np.asarray(ref))


@pytest.mark.arch_independent
@pytest.mark.parametrize("pattern", ["RGGB", "BGGR", "GRBG", "GBRG"])
@pytest.mark.parametrize("bits,header", [(8, "cih"), (12, "cihx"), (16, "cih")])
def test_raw_mraw_is_demosaiced_to_luminance(tmp_path, pattern, bits, header):
    top = 255 if bits == 8 else 4000
    rgb = smooth_rgb(4, 24, 32, top).astype(np.uint8 if bits == 8 else np.uint16)
    plane = mosaic(rgb, pattern)
    hdr = write_mraw(tmp_path / "c", plane, 30000, bits=bits, header=header, bayer=pattern)
    assert read_header(hdr).pattern == pattern
    with open_source(hdr) as src:
        y = src.read()
        assert y.dtype == np.float32 and y.shape == plane.shape
    inner = (slice(None), slice(2, -2), slice(2, -2))
    np.testing.assert_allclose(y[inner], luminance(rgb)[inner], rtol=0.03)
    with open_source(hdr, raw=True) as src:
        np.testing.assert_array_equal(src.read(), plane)
    with open_source(hdr, gray=False) as src:  # the 8-bit colour frames a tracker sees: the top 8 bits
        colour = src.read()
    assert colour.dtype == np.uint8 and colour.shape == (*plane.shape, 3)
    scale = 2.0 ** (bits - 8)
    np.testing.assert_allclose(colour[inner][..., 0], np.rint(y[inner] / scale).clip(0, 255), atol=1)


@pytest.mark.arch_independent
def test_raw_mraw_without_pattern_names_the_option(tmp_path):
    plane = np.zeros((2, 4, 4), np.uint16)
    hdr = write_mraw(tmp_path / "c", plane, 1000, bits=16, bayer="RGGB")
    text = open(hdr).read().replace("Bayer Pattern : RGGB\n", "")
    open(hdr, "w").write(text)
    with pytest.raises(InputError, match=r"no 'Bayer Pattern' entry; set it with open_source\(\.\.\., bayer='RGGB'\)"):
        open_source(hdr)
    with open_source(hdr, bayer="gbrg") as src:
        assert src.read().dtype == np.float32
    with pytest.raises(InputError, match="Bayer pattern 'XYZW'"):
        open_source(hdr, bayer="XYZW")


def _edit(hdr, key, value):
    lines = [ln for ln in open(hdr).read().splitlines() if not ln.startswith(key + " :")]
    if value is not None:
        lines.append(f"{key} : {value}")
    open(hdr, "w").write("\n".join(lines) + "\n")


@pytest.mark.arch_independent
@pytest.mark.parametrize("key,value,words", [
    ("EffectiveBit Depth", "0", "'EffectiveBit Depth' is 0; expected 1 to 16"),
    ("EffectiveBit Depth", "-4", "'EffectiveBit Depth' is -4"),
    ("EffectiveBit Depth", "abc", "'EffectiveBit Depth' is not a number: 'abc'"),
    ("EffectiveBit Side", "Middle", "'EffectiveBit Side' is 'Middle'; expected Lower or Higher"),
    ("Record Rate(fps)", "0", "'Record Rate(fps)' is 0.0; expected a positive value"),
    ("Record Rate(fps)", "nan", "'Record Rate(fps)' is not a finite number"),
    ("Record Rate(fps)", "fast", "'Record Rate(fps)' is not a number"),
    ("Image Width", "-640", "'Image Width' is -640"),
    ("Total Frame", None, "no 'Total Frame' entry"),
    ("Color Bit", "10", "'Color Bit' is 10; expected 8, 12 or 16"),
    ("Color Type", "Color", "'Color Type' is 'Color'"),
])
def test_bad_cih_field_names_file_and_key(tmp_path, key, value, words):
    hdr = write_mraw(tmp_path / "m", np.zeros((2, 4, 4), np.uint16), 1000, bits=16)
    _edit(hdr, key, value)
    with pytest.raises(InputError) as err:
        open_source(hdr)
    msg = str(err.value)
    assert "\n" not in msg and str(hdr) in msg and words in msg


KEYS = ["Record Rate(fps)", "Image Width", "Image Height", "Total Frame", "Color Bit", "EffectiveBit Depth",
        "EffectiveBit Side", "Color Type", "File Format"]


@pytest.mark.arch_independent
@settings(max_examples=120, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(key=st.sampled_from(KEYS),
       value=st.one_of(st.integers(-10 ** 12, 10 ** 12).map(str), st.text(max_size=8), st.sampled_from(
           ["0", "1", "8", "12", "16", "Higher", "Lower", "Raw", "Mono", "1e308", "inf"])))
def test_fuzzed_cih_reads_or_refuses_in_one_line(tmp_path, key, value):
    hdr = write_mraw(tmp_path / "z", np.arange(2 * 4 * 4, dtype=np.uint16).reshape(2, 4, 4), 1000, bits=16)
    _edit(hdr, key, value.replace("\n", " ").replace("\r", " "))
    try:
        with open_source(hdr) as src:
            src.read()
    except InputError as exc:
        assert "\n" not in str(exc) and str(tmp_path) in str(exc)


@pytest.mark.arch_independent
def test_absurd_size_is_refused_at_open(tmp_path):
    hdr = write_mraw(tmp_path / "big", np.zeros((2, 4, 4), np.uint8), 1000)
    _edit(hdr, "Image Width", "100000")
    _edit(hdr, "Image Height", "100000")
    with pytest.raises(InputError, match=r"big\.mraw: 32 bytes, not one whole frame of the 10000000000 bytes"):
        open_source(hdr)


def test_locate_reads_a_raw_mraw_with_the_bayer_option(tmp_path, capsys):
    from vibrotrack.pipeline.cli import main
    from vibrotrack.pipeline.io.outputs import read_track
    from vibrotrack.pipeline.synth.hfr import Fan, render_fan_scene

    frames, _, _ = render_fan_scene((48, 64), n_frames=260, fans=[Fan(center=(22, 26), radius=10)], seed=3)  # x, y
    rgb = np.repeat(frames[..., None], 3, axis=-1)  # a gray scene seen through the colour sensor
    hdr = write_mraw(tmp_path / "fan", mosaic(rgb, "RGGB"), 2000, bits=8, bayer="RGGB")
    _edit(hdr, "Bayer Pattern", None)
    locate = ["locate", str(hdr), "--f0", "110", "--half-width", "10", "--t0", "0.009", "--dtf", "0.036",
              "--theta1", "30", "--out"]
    assert main([*locate, str(tmp_path / "no")]) == 2
    assert "--bayer RGGB" in capsys.readouterr().err
    assert main([*locate, str(tmp_path / "o"), "--bayer", "RGGB"]) == 0, capsys.readouterr().err
    tab = read_track(tmp_path / "o" / "track.csv")
    det = tab["valid"] & (tab["count"] > 0)
    assert det.sum() > 40  # of the 63 frames after the warm-up
    assert np.abs(np.median(tab["cx"][det]) - 22) < 2 and np.abs(np.median(tab["cy"][det]) - 26) < 2


@pytest.mark.skipif(sys.platform != "linux", reason="RLIMIT_AS is enforced on Linux")
def test_unmappable_mraw_names_the_file(tmp_path):
    hdr = write_mraw(tmp_path / "huge", np.zeros((1, 4000, 4000), np.uint8), 1000)
    os.truncate(tmp_path / "huge.mraw", 4000 * 4000 * 400)  # 6.4 GB, sparse: no disk used
    code = ("import resource, sys\n"
            "from vibrotrack.pipeline.errors import InputError\n"
            "from vibrotrack.pipeline.io.sources import open_source\n"
            "resource.setrlimit(resource.RLIMIT_AS, (2 << 30, resource.RLIM_INFINITY))\n"
            "try:\n"
            "    open_source(sys.argv[1])\n"
            "except InputError as exc:\n"
            "    print(exc)\n")
    res = subprocess.run([sys.executable, "-c", code, str(hdr)], capture_output=True, text=True, timeout=120)
    assert res.returncode == 0, res.stderr
    assert "huge.mraw: cannot memory-map its 6400000000 bytes" in res.stdout
