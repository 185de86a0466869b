"""Stress sequences for the fusion tracker: one condition each, on top of a plain audio-visual scene.

A textured, sounding target (a panel 0.30 x 0.24 m with a loudspeaker behind it) moves on a smooth
path about 3 m in front of a camera with a microphone array around it, before a cluttered wall.
:func:`make_stress_sequence` writes the files of :func:`vibrotrack.pipeline.synth.av.make_av_sequence`
(``visible.npy``, ``acoustic.npy``, ``groundtruth.txt``, ``meta.json``) for one ``condition`` of
:data:`CONDITIONS`:

``pauses``
    the target's sound stops and starts again (speech-like pauses, ~40 % of the time silent);
``second-source``
    the target pauses, and a second source 6 dB louder sounds elsewhere, mostly while the target is
    silent;
``crossing``
    a perfect visible look-alike of the target (silent) crosses its path;
``occlusion``
    an opaque panel nearer the camera hides the target for about a third of the sequence;
``decoy``
    a perfect visible look-alike of the target (silent) stands still in the target's path, nearer
    the camera: the target passes behind it, and for a while the video shows the look-alike where
    the target was (the trap a tree trunk sets a template of a dark motorbike);
``approach``
    the target comes towards the camera: its box grows by 1.4;
``calibration``
    the acoustic maps are offset from the video by 1-2 acoustic pixels (a miscalibrated array).

Sound: ``maps="beamformed"`` (default) simulates the array signals with
:func:`~vibrotrack.pipeline.synth.av.simulate_array` (Acoular) and images them with
:class:`vibrotrack.kernels.Beamformer`, as the analogues do; ``maps="psf"`` draws each source as a
Gaussian lobe of the array's resolution (``lambda / aperture`` at the band's centre) on a noise floor,
scaled by its power in each acoustic frame: fast, for tests. Everything random comes from ``seed``.
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from vibrotrack.pipeline.errors import InputError

__all__ = ["CONDITIONS", "make_stress_sequence"]

CONDITIONS = ("pauses", "second-source", "crossing", "occlusion", "decoy", "approach", "calibration")

_BAND = (1500.0, 5000.0)
_TARGET_SIZE = (0.30, 0.24)  # metres
_DEPTH = 3.0


@dataclass
class _Source:
    """A sound source for :func:`simulate_array`: its path (dense table) and its signal at 1 m."""

    name: str
    times: np.ndarray
    points: np.ndarray
    signal: np.ndarray
    gain: float = 1.0


def _noise(rng, n, fs, band=_BAND):
    from scipy.signal import butter, sosfilt

    sos = butter(4, band, btype="band", fs=fs, output="sos")
    y = sosfilt(sos, rng.standard_normal(n))
    return y / (np.std(y) + 1e-12)


def _gates(rng, t, on_s=(0.4, 0.8), off_s=(0.25, 0.5), start_on=True):
    """On/off envelope ``(len(t),)`` in {0, 1} with random on and off spells (seconds), 20 ms ramps."""
    env = np.zeros(t.size)
    s, on = float(t[0]), start_on
    while s < t[-1]:
        d = rng.uniform(*(on_s if on else off_s))
        if on:
            env[(t >= s) & (t < s + d)] = 1.0
        s, on = s + d, not on
    k = max(int(0.02 * (t.size / max(t[-1] - t[0], 1e-9))), 1)
    return np.convolve(env, np.ones(k) / k, mode="same")


def _background(rng, w, h):
    import cv2

    img = np.empty((h, w, 3), np.uint8)
    img[:] = (170, 165, 150)
    for _ in range(14):
        x0, y0 = int(rng.uniform(0, w)), int(rng.uniform(0, h))
        ww, hh = int(rng.uniform(0.04, 0.2) * w), int(rng.uniform(0.05, 0.3) * h)
        cv2.rectangle(img, (x0, y0), (x0 + ww, y0 + hh), tuple(int(v) for v in rng.uniform(40, 230, 3)), -1)
    return img


def _texture(rng, size=64):
    import cv2

    tex = np.empty((size, size, 3), np.uint8)
    tex[:] = rng.integers(60, 200, 3)
    for _ in range(10):
        c = tuple(int(v) for v in rng.integers(0, 256, 3))
        p = rng.integers(0, size, 2)
        cv2.circle(tex, (int(p[0]), int(p[1])), int(rng.integers(4, 16)), c, -1)
    return tex


def _paste(img, tex, box):
    """Draw ``tex`` resized into ``box`` (x, y, w, h float; clipped to the image)."""
    import cv2

    x, y, w, h = box
    x0, y0, x1, y1 = int(round(x)), int(round(y)), int(round(x + w)), int(round(y + h))
    if x1 - x0 < 2 or y1 - y0 < 2:
        return
    patch = cv2.resize(tex, (x1 - x0, y1 - y0), interpolation=cv2.INTER_AREA)
    H, W = img.shape[:2]
    cx0, cy0, cx1, cy1 = max(x0, 0), max(y0, 0), min(x1, W), min(y1, H)
    if cx1 > cx0 and cy1 > cy0:
        img[cy0:cy1, cx0:cx1] = patch[cy0 - y0:cy1 - y0, cx0 - x0:cx1 - x0]


def _psf_maps(cam, map_shape, sources, levels, band, aperture, noise_floor, rng):
    """Gaussian-lobe maps ``(Ta, h, w)``: each source's power ``levels[k, a]`` at its projected
    position in acoustic frame ``a``, lobe width ``lambda / aperture`` (radians) at the band's centre."""
    h, w = map_shape
    Ta = levels.shape[1]
    lam = 343.0 / math.sqrt(band[0] * band[1])
    sigma_px = 0.5 * (lam / aperture) * cam.fx * w / cam.width  # half-width of the main lobe, map cells
    yy, xx = np.mgrid[:h, :w]
    maps = np.full((Ta, h, w), noise_floor, np.float64)
    for k, (times, pts) in enumerate(sources):
        for a in range(Ta):
            u, v = cam.project(pts[a])
            cu, cv_ = u * w / cam.width - 0.5, v * h / cam.height - 0.5
            maps[a] += levels[k, a] * np.exp(-((xx - cu) ** 2 + (yy - cv_) ** 2) / (2 * sigma_px ** 2))
    # estimation scatter of a power over one acoustic frame (~64 independent snapshots per cell)
    maps *= rng.chisquare(64, maps.shape) / 64
    return maps.astype(np.float32)


def make_stress_sequence(condition, out_dir, seed=0, *, size=(320, 240), duration=2.0, fps_visible=24.0,
                         fps_acoustic=12.0, maps="beamformed", map_shape=None):
    """Write one stress sequence; see the module docstring.

    Parameters
    ----------
    condition : str
        One of :data:`CONDITIONS`.
    out_dir : str or Path
        Created if missing; its files are overwritten.
    seed : int
    size : (W, H)
        Video size.
    duration : float
        Seconds.
    maps : {"beamformed", "psf"}
        Acoustic maps from simulated array signals and the beamformer, or Gaussian lobes (fast).
    map_shape : (h, w), optional
        Acoustic grid (default video size / 8).

    Returns
    -------
    dict
        ``paths`` (name -> path) and ``meta``.
    """
    from vibrotrack.pipeline.acoustic.imaging import PinholeCamera, default_geometry, focus_grid
    from vibrotrack.pipeline.io.boxes import write_boxes
    from vibrotrack.pipeline.synth import av

    if condition not in CONDITIONS:
        raise InputError(f"condition must be one of {', '.join(CONDITIONS)}; got {condition!r}")
    if maps not in ("beamformed", "psf"):
        raise InputError(f"maps must be 'beamformed' or 'psf'; got {maps!r}")
    rng = np.random.default_rng(seed)
    W, H = (int(v) for v in size)
    cam = PinholeCamera(W, H, hfov=60.0)
    map_shape = tuple(map_shape) if map_shape is not None else (max(H // 8, 4), max(W // 8, 4))
    fs = av.SAMPLE_RATE
    frame_size = int(round(fs / fps_acoustic))
    n_ac = int(math.floor(duration * fps_acoustic + 1e-9))
    n_vis = int(math.floor(duration * fps_visible + 1e-9))
    n = n_ac * frame_size
    if n_ac < 2 or n_vis < 2:
        raise InputError(f"duration {duration} s is shorter than two frames")
    dense_t = np.arange(-1.0, duration + 1.0, 1.0 / 200.0)
    ph = rng.uniform(0, 2 * np.pi, 4)
    half_w = math.tan(math.radians(30.0)) * _DEPTH  # half the view's width at the target's depth

    def target_path(t):
        t = np.asarray(t, float)
        x = 0.5 * half_w * np.sin(2 * np.pi * t / (2.2 * duration) + ph[0])
        y = 0.25 * half_w * np.sin(2 * np.pi * t / (1.7 * duration) + ph[1])
        z = np.full_like(x, _DEPTH)
        if condition == "approach":  # box x 1.4 over the sequence
            z = _DEPTH / (1.0 + 0.4 * np.clip(t / duration, 0, 1))
        return np.stack([x, y, z], -1)

    def box_of(c):
        u, v = cam.project(c)
        f = cam.fx / c[2]
        return np.array([u - _TARGET_SIZE[0] * f / 2, v - _TARGET_SIZE[1] * f / 2, _TARGET_SIZE[0] * f,
                         _TARGET_SIZE[1] * f])

    tex = _texture(rng)
    bg = _background(rng, W, H)
    bank = [rng.normal(0, 4.0, (H, W, 3)).astype(np.int16) for _ in range(4)]
    occluder = _texture(rng)
    tv = np.arange(n_vis) / fps_visible
    frames = np.empty((n_vis, H, W, 3), np.uint8)
    boxes = np.empty((n_vis, 4))
    occ_t = (rng.uniform(0.25, 0.4) * duration, 0.33 * duration)  # start, length
    cross_t = rng.uniform(0.35, 0.55) * duration  # when the look-alike passes the target
    if condition == "decoy":
        # the target starts in view (a tracker is started on it) and leaves the look-alike before the
        # end, a quarter of its width clear of it: draw the path again until it does (at most 100 times)
        def clear(t):
            a, b = box_of(target_path(t)), box_of(target_path(cross_t))
            pad = 0.25 * a[2]
            return not av.rects_overlap((a[0] - pad, a[1] - pad, a[0] + a[2] + pad, a[1] + a[3] + pad),
                                        (b[0], b[1], b[0] + b[2], b[1] + b[3]))

        for _ in range(100):
            if clear(0.0) and clear(tv[-1]):
                break
            ph = rng.uniform(0, 2 * np.pi, 4)
            cross_t = rng.uniform(0.35, 0.55) * duration
        decoy = box_of(target_path(cross_t))  # where the target is at cross_t, drawn over it
    for i, t in enumerate(tv):
        img = bg.copy()
        c = target_path(t)
        boxes[i] = box_of(c)
        if condition == "crossing":  # look-alike at the same depth, crossing at 1.5x the target's width per 0.1 s
            cc = target_path(cross_t) + np.array([(t - cross_t) * 1.2, 0.04 * np.sign(ph[2] - np.pi), 0.0])
            _paste(img, tex, box_of(cc))
        _paste(img, tex, boxes[i])
        if condition == "decoy":
            _paste(img, tex, decoy)
        if condition == "occlusion" and occ_t[0] <= t < occ_t[0] + occ_t[1]:
            b = boxes[i]
            pad = 0.25 * b[2]
            _paste(img, occluder, (b[0] - pad, b[1] - pad, b[2] + 2 * pad, b[3] + 2 * pad))
        frames[i] = np.clip(img.astype(np.int16) + bank[i % len(bank)], 0, 255).astype(np.uint8)
    # sound
    st = np.arange(n) / fs
    tgt_env = np.ones(n)
    if condition in ("pauses", "second-source"):
        tgt_env = _gates(rng, st)
    sig_t = _noise(rng, n, fs) * tgt_env
    sources = [_Source("target", dense_t, target_path(dense_t) + np.array([0.0, 0.0, 0.02]), sig_t, 1.0)]
    if condition == "second-source":
        p2 = target_path(dense_t) * np.array([-1.0, -1.0, 1.0]) + np.array([0.0, 0.0, 0.3])
        sig2 = _noise(rng, n, fs) * np.clip(1.2 - tgt_env, 0, 1)
        sources.append(_Source("second source", dense_t, p2, sig2, 2.0))  # +6 dB
    mics = default_geometry()[::2]
    focus = _DEPTH
    ta = (np.arange(n_ac) + 0.5) / fps_acoustic
    if maps == "beamformed":
        from vibrotrack import kernels

        level = 1.0 / _DEPTH
        sig = av.simulate_array(sources, mics, fs, n, rng, noise_rms=0.05 * level)
        grid = focus_grid(cam, map_shape, focus)
        acoustic = kernels.Beamformer(mics, grid, fs, frame_size, band=_BAND).process(sig)
    else:
        pts = [(ta, np.stack([np.interp(ta, s.times, s.points[:, k]) for k in range(3)], -1)) for s in sources]
        lv = np.array([[np.mean((s.gain * s.signal[a * frame_size:(a + 1) * frame_size]) ** 2) /
                        np.sum(pts[j][1][a] ** 2) for a in range(n_ac)] for j, s in enumerate(sources)])
        aperture = float(np.ptp(mics[:, 0]))
        acoustic = _psf_maps(cam, map_shape, pts, lv, _BAND, aperture, 0.02 / _DEPTH ** 2, rng)
    offset = (0.0, 0.0)
    if condition == "calibration":
        from scipy.ndimage import shift

        offset = tuple(float(v) for v in rng.choice([-1, 1], 2) * rng.uniform(1.0, 2.0, 2))  # (dy, dx) cells
        acoustic = np.stack([shift(m, offset, order=1, mode="nearest") for m in acoustic]).astype(np.float32)
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    paths = {"visible": out / "visible.npy", "acoustic": out / "acoustic.npy", "groundtruth": out / "groundtruth.txt",
             "meta": out / "meta.json"}
    np.save(paths["visible"], frames)
    np.save(paths["acoustic"], np.asarray(acoustic, np.float32))
    write_boxes(paths["groundtruth"], boxes)
    meta = {"kind": f"stress-{condition}", "condition": condition, "seed": int(seed), "duration_s": float(duration),
            "fps_visible": float(fps_visible), "fps_acoustic": float(fps_acoustic), "n_visible": n_vis,
            "n_acoustic": n_ac, "video_size": [W, H], "map_shape": list(map_shape), "band_hz": list(_BAND),
            "maps": maps, "calibration_offset_cells": list(offset), "sources": [s.name for s in sources],
            "camera": cam.to_dict(), "files": {k: v.name for k, v in paths.items()}}
    paths["meta"].write_text(json.dumps(meta, indent=2))
    return {"paths": {k: str(v) for k, v in paths.items()}, "meta": meta}
