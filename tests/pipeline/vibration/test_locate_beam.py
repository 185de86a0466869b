"""``vibrotrack locate`` on a real recording (a beam vibrating near 1.8 kHz, filmed at 15,000 fps)
agrees exactly with an independent SciPy implementation of docs/method.md §1."""

import os

import numpy as np
import pytest
import scipy.signal as signal
from scipy import ndimage

from vibrotrack.pipeline.cli import main
from vibrotrack.pipeline.io.outputs import read_track
from vibrotrack.pipeline.io.sources import open_source
from vibrotrack.pipeline.vibration.localizer import VibrationLocalizer

BEAM = os.path.join(os.path.dirname(__file__), "..", "..", "data", "realdata", "data_showcase.cih")


def _trailing(filt, x, n):
    """``filt`` over the trailing window ``(t - n, t]`` of axis 0."""
    return filt(x, n, axis=0, origin=(n - 1) // 2)


def scipy_vibration_pixels(frames, sos, n0, nf, theta1, theta2):
    """V (T, H, W) from docs/method.md §1 with scipy.signal / scipy.ndimage, in float64.

    The band-pass starts in the steady state of the first frame, as the localiser's does; frames
    whose windows are not yet full are warm-up, and not compared.
    """
    x = frames.astype(np.float64)
    zi = signal.sosfilt_zi(sos)[:, :, None, None] * x[0]
    g, _ = signal.sosfilt(sos, x, axis=0, zi=zi)

    def amplitude(s):
        return _trailing(ndimage.maximum_filter1d, s, n0) - _trailing(ndimage.minimum_filter1d, s, n0)

    K = _trailing(ndimage.uniform_filter1d, amplitude(x), nf)
    G = _trailing(ndimage.uniform_filter1d, amplitude(g), nf)
    return (K > theta1) & (G > theta2 * K)


@pytest.mark.parametrize("theta1", [20.0, 8.0])
def test_locate_on_the_beam_matches_scipy(tmp_path, arch, theta1):
    out = tmp_path / "beam"
    rc = main(["locate", BEAM, "--f0", "1800", "--half-width", "300", "--theta1", str(theta1), "--out", str(out),
               "--arch", arch])
    assert rc == 0
    track = read_track(out / "track.csv")
    loc = VibrationLocalizer(15000, 1800, 300, theta1=theta1)
    with open_source(BEAM) as src:
        V = scipy_vibration_pixels(src.read(), loc.sos, loc.n0, loc.nf, theta1, loc.theta2)
    valid = track["valid"]
    assert valid.sum() == 75 - loc.warmup_frames() > 0
    count = V.sum(axis=(1, 2))
    np.testing.assert_array_equal(track["count"][valid], count[valid])
    if theta1 == 20.0:  # the beam's K peaks near 18 gray levels: nothing passes the default threshold
        assert count[valid].max() == 0
        return
    ys, xs = np.mgrid[0:V.shape[1], 0:V.shape[2]]
    for t in np.flatnonzero(valid):
        assert count[t] > 1000
        assert track["cx"][t] == pytest.approx(xs[V[t]].mean(), abs=1e-3)
        assert track["cy"][t] == pytest.approx(ys[V[t]].mean(), abs=1e-3)
        assert (track["x0"][t], track["y0"][t]) == (xs[V[t]].min(), ys[V[t]].min())
        assert (track["x1"][t], track["y1"][t]) == (xs[V[t]].max(), ys[V[t]].max())
