"""``vibrotrack inspect``: describing recordings, and the brightness spectrum choosing the band."""

import json
import os
import warnings

import numpy as np
import pytest

from vibrotrack.pipeline.cli import main
from vibrotrack.pipeline.errors import InputError
from vibrotrack.pipeline.io.cine import CineTimestampWarning
from vibrotrack.pipeline.io.inspect import describe_recording
from vibrotrack.pipeline.vibration.spectrum import brightness_spectrum, suggest_band

#: No Taichi kernel, array or process here: these tests run once, in the cpu half (tests/conftest.py).
pytestmark = pytest.mark.arch_independent

DATA = os.path.join(os.path.dirname(__file__), "..", "..", "data", "realdata")
BEAM = os.path.join(DATA, "data_showcase.cih")
CINE = os.path.join(DATA, "data_small_cine.cine")


def test_inspect_spectrum_on_the_beam_suggests_a_band_with_its_peak(tmp_path, capsys):
    plot = tmp_path / "beam.png"
    assert main(["inspect", BEAM, "--spectrum", "--plot", str(plot), "--json"]) == 0
    info = json.loads(capsys.readouterr().out)
    assert (info["format"], info["frames"], info["width"], info["height"]) == ("Photron MRAW (CIH header)", 75, 640, 40)
    assert info["fps"] == 15000 and info["duration_s"] == pytest.approx(0.005)
    assert info["metadata"]["Camera Type"].startswith("FASTCAM")
    band = info["spectrum"]["suggested"]
    lo, hi = band["f0"] - band["half_width"], band["f0"] + band["half_width"]
    assert lo < 1800 < hi and lo > 0 and hi < 7500
    # the band holds the strongest peak of the mean spectrum, and only that one
    spec = brightness_spectrum(BEAM)
    top = spec.freqs[2 + np.argmax(spec.mean_amplitude[2:])]
    assert lo <= top <= hi and not lo <= 3600 <= hi
    assert plot.stat().st_size > 10_000 and plot.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    # where the 1.8 kHz flicker lives: on the beam's edges, far above the background
    assert np.percentile(spec.peak_map, 99) > 5 * np.median(spec.peak_map)


def test_inspect_text_names_the_suggestion(tmp_path, capsys, monkeypatch):
    monkeypatch.chdir(tmp_path)
    assert main(["inspect", BEAM, "--spectrum"]) == 0
    out = capsys.readouterr().out
    assert "Photron MRAW" in out and "15000 fps" in out and "640 x 40 pixels" in out
    assert "--f0 1800 --half-width 300" in out
    assert (tmp_path / "data_showcase_spectrum.png").is_file()


def test_describe_cine_metadata():
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", CineTimestampWarning)
        info = describe_recording(CINE)
    assert info["format"] == "Phantom cine" and info["frames"] == 235 and info["bit_depth"] == 12
    assert info["duration_s"] == pytest.approx(2.35)
    meta = info["metadata"]
    assert meta["first frame after trigger"] == 0 and meta["last frame after trigger"] == 234
    assert meta["camera serial"] == 34497 and "trigger time (UTC)" in meta


def _flicker(f, fps=2000.0, T=400, seed=0):
    """Noise everywhere, a 12x12 patch flickering at ``f`` Hz, and a slow drift of the whole frame."""
    rng = np.random.default_rng(seed)
    t = np.arange(T) / fps
    x = 100 + 3 * rng.standard_normal((T, 48, 64)) + 20 * t[:, None, None]
    x[:, 10:22, 30:42] += 15 * np.sign(np.sin(2 * np.pi * f * t))[:, None, None]
    return x.astype(np.float32)


@pytest.mark.parametrize("f", [37.0, 111.0, 640.0])
def test_spectrum_finds_the_flicker_and_where_it_is(f):
    spec = brightness_spectrum(_flicker(f), fps=2000.0)
    assert spec.f0 - spec.half_width < f < spec.f0 + spec.half_width
    assert spec.half_width < 0.5 * f
    iy, ix = np.unravel_index(np.argmax(spec.peak_map), spec.peak_map.shape)
    assert 10 <= iy < 22 and 30 <= ix < 42
    assert spec.contrast > 2


def test_spectrum_thins_the_pixel_grid_to_its_budget():
    spec = brightness_spectrum(_flicker(111.0), fps=2000.0, max_values=400 * 16 * 22)
    assert spec.stride == 3 and spec.peak_map.shape == (16, 22)
    assert spec.f0 - spec.half_width < 111 < spec.f0 + spec.half_width


def test_suggested_band_stays_inside_nyquist():
    freqs = np.linspace(0, 500, 101)
    amp = np.ones_like(freqs)
    amp[98] = 50.0  # a peak next to fps/2
    f0, hw, peaks = suggest_band(freqs, amp, fps=1000.0)
    assert peaks[0][0] == 490 and 0 < f0 - hw and f0 + hw < 500


def test_spectrum_errors(tmp_path):
    with pytest.raises(InputError, match="at least 8 frames"):
        brightness_spectrum(np.zeros((5, 4, 4), np.float32), fps=100)
    with pytest.raises(InputError, match="no frame rate"):
        brightness_spectrum(np.zeros((20, 4, 4), np.float32))
    with pytest.raises(InputError, match="no peak"):
        brightness_spectrum(np.zeros((20, 4, 4), np.float32), fps=100)
    assert main(["inspect", str(tmp_path / "missing.cine")]) == 2
