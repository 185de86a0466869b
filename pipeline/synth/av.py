"""Synthetic audio-visual sequences like the fusion paper's three (docs/method.md §2).

:func:`make_av_sequence` writes, for ``kind`` in :data:`KINDS`:

* ``visible.npy`` ``(T, H, W, 3)`` uint8 RGB video (default 640 x 480 at 24 fps);
* ``signals.npy`` ``(N, M)`` float32 microphone signals (12288 Hz: 1024 samples per acoustic frame)
  and ``geometry.xml`` (Acoular's format);
* ``acoustic.npy`` ``(Ta, h, w)`` float32 power maps at 12 fps from :class:`vibrotrack.kernels.Beamformer`
  on a grid registered with the video's pixels (``h, w = H / 8, W / 8``);
* ``groundtruth.txt``: the target's box ``x,y,w,h`` (top-left, pixels) in every video frame;
* ``meta.json``: frame rates, sample rate, camera, array, band, seed, sources.

The scenes (all coordinates in the camera's frame: x right, y down, z forward, metres; the array in
``z = 0`` around the camera):

``av-drone``
    a quadcopter flying in a moderately reverberant room, yawing and pitching so that its look goes
    from a bottom view to a side view; its four propellers (blade-passing harmonics plus broadband
    noise) are the only sources; first-order reflections off floor, ceiling, back and side walls are
    image sources.
``av-speaker``
    a speaker's face among three other people who walk, turn their heads, talk intermittently
    (distractor sources) and pass in front of the speaker (occlusions); floor and back-wall images.
``av-motorbike``
    a small motorbike about 50 m away on a road seen from a terrace, behind swaying trees, with
    distant highway traffic (broadband sources in the upper part of the image), wind (strong
    low-frequency noise, uncorrelated between microphones) and a ground reflection. No tree hides the
    bike in the first frame, where a tracker is started (``scene.trees_redrawn`` counts the draws
    that did).

Sound propagation is Acoular's: every source is an ``acoular.MovingPointSource`` on the true
trajectory (a table-driven ``Trajectory``: linear interpolation of a dense path, much cheaper than
Acoular's spline evaluation); uncorrelated sensor noise is added per microphone. Everything random
comes from ``numpy.random.default_rng(seed)``: the same seed gives the same files.
"""

from __future__ import annotations

import json
import math
import os
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from vibrotrack.pipeline.acoustic.imaging import PinholeCamera, default_geometry, focus_grid, iit_like_geometry, read_geometry, write_geometry
from vibrotrack.pipeline.errors import InputError

__all__ = ["KINDS", "make_av_sequence", "rects_overlap", "simulate_array"]

KINDS = ("av-drone", "av-speaker", "av-motorbike")

SAMPLE_RATE = 12288.0
FPS_ACOUSTIC = 12.0
FPS_VISIBLE = 24.0
SPEED_OF_SOUND = 343.0


@dataclass
class _Source:
    """One simulated sound source: its path (dense table) and its emitted signal at 1 m."""

    name: str
    times: np.ndarray  # (K,)
    points: np.ndarray  # (K, 3)
    signal: np.ndarray  # (N,)
    gain: float = 1.0


# ------------------------------------------------------------------ signals
def _bandnoise(rng, n, fs, lo, hi, order=4):
    from scipy.signal import butter, sosfilt

    x = rng.standard_normal(n)
    hi = min(hi, 0.45 * fs)
    sos = butter(order, [lo, hi], btype="band", fs=fs, output="sos") if lo > 0 else \
        butter(order, hi, btype="low", fs=fs, output="sos")
    y = sosfilt(sos, x)
    return y / (np.std(y) + 1e-12)


def _harmonics(f0, fs, n_harm, rolloff=1.0, rng=None):
    """Sum of harmonics of the time-varying fundamental ``f0`` (N,), amplitude ``1 / k**rolloff``."""
    phase = 2 * np.pi * np.cumsum(f0) / fs
    out = np.zeros_like(f0)
    for k in range(1, n_harm + 1):
        ph0 = 0.0 if rng is None else rng.uniform(0, 2 * np.pi)
        out += np.sin(k * phase + ph0) / k ** rolloff * (k * f0 < 0.45 * fs)
    return out / (np.std(out) + 1e-12)


def _smooth_random(rng, n, fs, rate_hz, lo=0.0, hi=1.0):
    """A smooth random curve (N,) in [lo, hi] changing at about ``rate_hz``."""
    k = max(int(n / fs * rate_hz) + 4, 4)
    knots = rng.uniform(lo, hi, k)
    return np.interp(np.arange(n) / fs, np.linspace(-1 / rate_hz, n / fs + 1 / rate_hz, k), knots)


def _propeller_signal(rng, n, fs):
    t = np.arange(n) / fs
    out = np.zeros(n)
    for _ in range(4):  # four rotors, 2 blades, ~80-95 rev/s, slowly varying (the drone manoeuvres)
        rps = rng.uniform(80, 95) * (1 + 0.03 * np.sin(2 * np.pi * rng.uniform(0.1, 0.4) * t + rng.uniform(0, 6)))
        bpf = 2 * rps
        tonal = _harmonics(bpf, fs, 24, rolloff=0.7, rng=rng)
        broad = _bandnoise(rng, n, fs, 1200, 6000) * (1 + 0.5 * np.sin(2 * np.pi * np.cumsum(bpf) / fs))
        out += tonal + 0.9 * broad
    return out / np.std(out)


def _speech_signal(rng, n, fs, talk_fraction=0.8):
    """Speech-like: voiced harmonics (f0 100-220 Hz, jitter) through moving formants, fricative
    noise bursts, syllables at ~4 Hz, pauses."""
    from scipy.signal import butter, sosfilt

    f0 = rng.uniform(100, 220) * (1 + 0.15 * (_smooth_random(rng, n, fs, 3.0) - 0.5))
    voiced = _harmonics(f0, fs, 40, rolloff=1.0, rng=rng)
    formed = np.zeros(n)
    for lo, hi in ((300, 900), (900, 2400), (2400, 3600)):
        sos = butter(2, [lo, hi], btype="band", fs=fs, output="sos")
        formed += sosfilt(sos, voiced) * rng.uniform(0.5, 1.0)
    formed /= np.std(formed) + 1e-12
    fric = _bandnoise(rng, n, fs, 2500, 6000)
    syll = np.clip(np.sin(2 * np.pi * np.cumsum(_smooth_random(rng, n, fs, 2.0, 3.0, 5.5)) / fs), 0, None)
    fric_env = (_smooth_random(rng, n, fs, 6.0) > 0.6).astype(float)
    # talking / pause state, switching every ~0.5-1.5 s
    talk = _smooth_random(rng, n, fs, 1.0) < talk_fraction
    from scipy.ndimage import uniform_filter1d

    env = uniform_filter1d(talk.astype(float), int(0.05 * fs))
    sig = env * (syll * formed + 0.6 * fric_env * fric + 0.15 * fric)
    return sig / (np.std(sig) + 1e-12), talk


def _engine_signal(rng, n, fs):
    t = np.arange(n) / fs
    rpm = 3000 + 2500 * _smooth_random(rng, n, fs, 0.5)
    fire = rpm / 60.0  # single cylinder, 4-stroke: firing at rpm / 120; use rpm / 60 for a twin
    tonal = _harmonics(fire, fs, 60, rolloff=0.6, rng=rng)
    broad = _bandnoise(rng, n, fs, 800, 6000) * (1 + 0.8 * np.sin(2 * np.pi * np.cumsum(fire) / fs))
    sig = tonal + 1.2 * broad + 0.1 * np.sin(2 * np.pi * 0.3 * t)
    return sig / np.std(sig)


# ------------------------------------------------------------------ propagation (Acoular)
def _table_trajectory_class():
    import acoular as ac
    from traits.api import CArray

    class TableTrajectory(ac.Trajectory):
        """Acoular trajectory from a dense table of positions (linear interpolation)."""

        table_t = CArray(dtype=float)
        table_p = CArray(dtype=float)
        table_v = CArray(dtype=float)

        def location(self, t, der=0):
            t = np.asarray(t, dtype=float)
            tab = self.table_p if der == 0 else self.table_v if der == 1 else np.zeros_like(self.table_p)
            return [np.interp(t, self.table_t, tab[:, i]) for i in range(3)]

    return TableTrajectory


def simulate_array(sources, mic_pos, fs, n_samples, rng, noise_rms=0.0, c=SPEED_OF_SOUND, up=16):
    """Microphone signals ``(N, M)`` float32 of moving point sources, with Acoular.

    Parameters
    ----------
    sources : list of _Source
        Dense trajectory tables (times ``(K,)`` covering ``[-0.5 s, duration + 0.5 s]``, points
        ``(K, 3)``) and emitted signals ``(N,)`` (pressure at 1 m).
    mic_pos : ndarray, shape (M, 3)
    noise_rms : float
        Uncorrelated Gaussian noise per microphone (sensor noise).
    up : int
        Acoular's oversampling of the signals for the fractional delays.
    """
    import acoular as ac

    ac.config.global_caching = "none"
    Traj = _table_trajectory_class()
    mg = ac.MicGeom(pos_total=np.asarray(mic_pos, dtype=float).T)
    env = ac.Environment(c=c)
    out = np.zeros((n_samples, len(mic_pos)), np.float64)
    for s in sources:
        # sound reaching the array at t >= 0 left the source up to r / c earlier: the emitted signal
        # starts that much before 0 (Acoular's start_t), a continuation of the same process
        delay = float(np.linalg.norm(s.points - np.asarray(mic_pos).mean(0), axis=1).max()) / c + 0.05
        pre = int(math.ceil(delay * fs))
        emitted = np.asarray(s.signal, float)
        reps = int(math.ceil((pre + n_samples) / emitted.size))
        emitted = np.tile(emitted, reps)[-(pre + n_samples):] if reps > 1 else emitted
        emitted = np.concatenate([emitted[-pre:], emitted[:n_samples]]) if reps == 1 else emitted
        ts = ac.TimeSamples(data=emitted[:, None], sample_freq=fs)
        gen = ac.GenericSignalGenerator(source=ts)
        vel = np.gradient(s.points, s.times, axis=0)
        tr = Traj(table_t=s.times, table_p=s.points, table_v=vel)
        tr.points = {float(t): tuple(float(v) for v in p) for t, p in zip(s.times[::25], s.points[::25])}
        src = ac.MovingPointSource(signal=gen, mics=mg, trajectory=tr, env=env, up=up, start_t=-pre / fs)
        res = ac.tools.return_result(src, num=4096)[:n_samples]
        out[: res.shape[0]] += s.gain * res
    if noise_rms > 0:
        out += noise_rms * rng.standard_normal(out.shape)
    return out.astype(np.float32)


def _mirror(points, axis, plane):
    p = points.copy()
    p[:, axis] = 2 * plane - p[:, axis]
    return p


# ------------------------------------------------------------------ drawing helpers
def _rot(yaw, pitch, roll):
    cy, sy, cp, sp, cr, sr = math.cos(yaw), math.sin(yaw), math.cos(pitch), math.sin(pitch), math.cos(roll), math.sin(roll)
    ry = np.array([[cy, 0, sy], [0, 1, 0], [-sy, 0, cy]])  # about the vertical (y) axis
    rx = np.array([[1, 0, 0], [0, cp, -sp], [0, sp, cp]])  # tilt towards / away from the camera
    rz = np.array([[cr, -sr, 0], [sr, cr, 0], [0, 0, 1]])
    return rz @ rx @ ry


def _room_background(rng, w, h, wall=(178, 170, 158), floor=(120, 104, 90), horizon=0.62):
    import cv2

    img = np.empty((h, w, 3), np.uint8)
    yy = np.arange(h)[:, None, None]
    split = int(horizon * h)
    shade = (1 - 0.25 * np.abs(np.linspace(-1, 1, w)))[None, :, None]
    img[:] = (np.array(wall)[None, None] * shade).astype(np.uint8)
    img[split:] = (np.array(floor)[None, None] * shade * (0.8 + 0.4 * (yy[split:] - split) / h)).clip(0, 255).astype(np.uint8)
    for _ in range(7):  # posters, cupboards, a door, shelves
        x0, y0 = int(rng.uniform(0, w * 0.9)), int(rng.uniform(0.05 * h, split * 0.8))
        ww, hh = int(rng.uniform(0.05, 0.18) * w), int(rng.uniform(0.08, 0.35) * h)
        col = tuple(int(v) for v in rng.uniform(40, 230, 3))
        cv2.rectangle(img, (x0, y0), (x0 + ww, min(y0 + hh, split + 20)), col, -1)
        cv2.rectangle(img, (x0, y0), (x0 + ww, min(y0 + hh, split + 20)), (30, 30, 30), 2)
    return img


def _noise_bank(rng, h, w, k=6, sigma=4.0):
    return [rng.normal(0, sigma, (h, w, 3)).astype(np.int16) for _ in range(k)]


def _add_noise(frame, bank, i):
    return np.clip(frame.astype(np.int16) + bank[i % len(bank)], 0, 255).astype(np.uint8)


def rects_overlap(a, b):
    """Whether rectangles ``a`` and ``b``, each ``(x0, y0, x1, y1)``, overlap (touching is not)."""
    return a[0] < b[2] and a[1] < b[3] and a[2] > b[0] and a[3] > b[1]


def _box_of(pts2d):
    x0, y0 = pts2d.min(0)
    x1, y1 = pts2d.max(0)
    return np.array([x0, y0, x1 - x0, y1 - y0])


# ------------------------------------------------------------------ scenes
def _scene_drone(rng, cam, tv, dense_t, n, fs):
    """Drone: the path, the renderer, the sources."""
    import cv2

    w, h = cam.width, cam.height
    ph = rng.uniform(0, 2 * np.pi, 4)
    dur = max(tv[-1], 1.0)

    def path(t):
        t = np.asarray(t, float)
        x = 0.75 * np.sin(2 * np.pi * t / (0.9 * dur + 4) * 1.5 + ph[0])
        y = -0.15 + 0.35 * np.sin(2 * np.pi * t / (0.7 * dur + 3) + ph[1])
        z = 3.2 + 0.6 * np.sin(2 * np.pi * t / (1.1 * dur + 5) + ph[2])
        return np.stack([x, y, z], -1)

    def pose(t):
        yaw = 2 * np.pi * t / 5.0 + ph[3]  # one turn in 5 s
        pitch = -0.2 - 0.55 * (1 + np.sin(2 * np.pi * t / 6.0 + ph[0])) / 2 * 2  # -0.2 .. -1.3 rad: side -> bottom view
        roll = 0.25 * np.sin(2 * np.pi * t / 3.3 + ph[1])
        return yaw, pitch, roll

    # body-frame model (metres): arms, rotors, body, legs
    arm = 0.17
    ang = np.deg2rad([45, 135, 225, 315])
    hubs = np.stack([arm * np.cos(ang), np.zeros(4), arm * np.sin(ang)], -1)
    circ = np.stack([np.cos(np.linspace(0, 2 * np.pi, 20, endpoint=False)), np.zeros(20),
                     np.sin(np.linspace(0, 2 * np.pi, 20, endpoint=False))], -1)
    body = np.array([[sx * 0.06, sy * 0.03, sz * 0.06] for sx in (-1, 1) for sy in (-1, 1) for sz in (-1, 1)])
    legs = np.array([[0.05, 0.03, 0.04], [0.05, 0.1, 0.06], [-0.05, 0.03, 0.04], [-0.05, 0.1, 0.06]])
    bg = _room_background(rng, w, h)
    bank = _noise_bank(rng, h, w)
    colors = [(200, 40, 40), (200, 40, 40), (230, 230, 230), (230, 230, 230)]  # front arms red, rear white

    def render(i, t):
        img = bg.copy()
        c = path(t)
        r = _rot(*pose(t))
        parts = []
        for k in range(4):
            hub = c + r @ hubs[k]
            ring = c + (r @ (hubs[k] + 0.075 * circ).T).T
            parts.append((hub[2], "arm", (c, hub), colors[k]))
            parts.append((hub[2] - 0.01, "rotor", ring, (150, 150, 160)))
        bpts = c + (r @ body.T).T
        parts.append((c[2], "body", bpts, (35, 35, 40)))
        lp = c + (r @ legs.T).T
        parts.append((c[2] + 0.01, "legs", lp, (20, 20, 20)))
        allpts = []
        for _, kind, pts, col in sorted(parts, key=lambda p: -p[0]):
            uv = cam.project(np.asarray(pts).reshape(-1, 3))
            allpts.append(uv)
            q = np.round(uv * 8).astype(np.int32)
            if kind == "arm":
                cv2.line(img, tuple(q[0]), tuple(q[1]), col, max(2, int(600 / (c[2] * 100) * 2)), cv2.LINE_AA, shift=3)
            elif kind == "rotor":
                x0, y0 = np.floor(uv.min(0)).astype(int) - 1
                x1, y1 = np.ceil(uv.max(0)).astype(int) + 2
                x0, y0, x1, y1 = max(x0, 0), max(y0, 0), min(x1, w), min(y1, h)
                if x1 > x0 and y1 > y0:
                    roi = img[y0:y1, x0:x1]
                    ov = roi.copy()
                    cv2.fillPoly(ov, [q - np.array([x0, y0]) * 8], col, cv2.LINE_AA, shift=3)
                    img[y0:y1, x0:x1] = cv2.addWeighted(ov, 0.6, roi, 0.4, 0)
            elif kind == "body":
                hull = cv2.convexHull(q)
                cv2.fillConvexPoly(img, hull, col, cv2.LINE_AA, shift=3)
            else:
                cv2.line(img, tuple(q[0]), tuple(q[1]), col, 2, cv2.LINE_AA, shift=3)
                cv2.line(img, tuple(q[2]), tuple(q[3]), col, 2, cv2.LINE_AA, shift=3)
        box = _box_of(np.concatenate(allpts, 0))
        return _add_noise(img, bank, i), box

    sig = _propeller_signal(rng, n, fs)
    p = path(dense_t)
    room = {"floor_y": 1.3, "ceiling_y": -1.5, "back_z": 7.0, "left_x": -3.0, "right_x": 3.0}
    sources = [_Source("drone propellers", dense_t, p, sig, 1.0)]
    refl = 0.5
    sources += [
        _Source("floor reflection", dense_t, _mirror(p, 1, room["floor_y"]), sig, refl),
        _Source("ceiling reflection", dense_t, _mirror(p, 1, room["ceiling_y"]), sig, refl * 0.8),
        _Source("back-wall reflection", dense_t, _mirror(p, 2, room["back_z"]), sig, refl),
        _Source("left-wall reflection", dense_t, _mirror(p, 0, room["left_x"]), sig, refl * 0.8),
        _Source("right-wall reflection", dense_t, _mirror(p, 0, room["right_x"]), sig, refl * 0.8),
    ]
    info = {"room": room, "reflection_gain": refl, "target": "drone (4 propellers)"}
    return render, sources, info, 3.2, (1500.0, 6000.0)


def _draw_person(img, cam, head_c, yaw, shirt, hair, skin=(214, 170, 140)):
    """A person: torso and head at ``head_c`` (metres); returns the head box."""
    import cv2

    z = head_c[2]
    f = cam.fx
    hw, hh = 0.085 * f / z, 0.115 * f / z  # head half-width / half-height in px
    u, v = cam.project(head_c)
    torso_c = (u, v + hh + 0.3 * f / z)
    cv2.ellipse(img, (int(round(u * 8)), int(round((v + hh + 0.45 * f / z) * 8))),
                (int(0.2 * f / z * 8), int(0.42 * f / z * 8)), 0, 0, 360, shirt, -1, cv2.LINE_AA, 3)
    cv2.rectangle(img, (int(torso_c[0] - 0.06 * f / z), int(v + hh * 0.8)), (int(torso_c[0] + 0.06 * f / z), int(v + hh * 1.3)),
                  skin, -1)
    cu, cv_ = int(round(u * 8)), int(round(v * 8))
    facing = math.cos(yaw)  # 1: towards the camera, -1: away
    cv2.ellipse(img, (cu, cv_), (int(hw * 8), int(hh * 8)), 0, 0, 360, skin if facing > -0.3 else hair, -1, cv2.LINE_AA, 3)
    # hair: the top of the head, the whole back when turned away
    cv2.ellipse(img, (cu, cv_ - int(hh * 0.35 * 8)), (int(hw * 1.02 * 8), int(hh * 0.7 * 8)), 0, 180, 360, hair, -1,
                cv2.LINE_AA, 3)
    if facing > -0.3:
        s = math.sin(yaw)
        for ex in (-0.4, 0.4):
            vis = facing > 0.2 or (ex * s < 0)
            if vis:
                cx = u + (ex * math.cos(yaw) + 0.6 * s) * hw
                cv2.circle(img, (int(cx * 8), int((v - 0.1 * hh) * 8)), max(int(0.12 * hw * 8), 8), (40, 30, 30), -1,
                           cv2.LINE_AA, 3)
        mx = u + 0.6 * s * hw
        cv2.ellipse(img, (int(mx * 8), int((v + 0.45 * hh) * 8)), (max(int(0.3 * hw * 8 * max(facing, 0.3)), 8),
                                                                   max(int(0.08 * hh * 8), 8)),
                    0, 0, 360, (150, 60, 60), -1, cv2.LINE_AA, 3)
    return np.array([u - hw, v - hh, 2 * hw, 2 * hh])


def _scene_speaker(rng, cam, tv, dense_t, n, fs):
    w, h = cam.width, cam.height
    dur = max(tv[-1], 1.0)
    n_people = 4
    ph = rng.uniform(0, 2 * np.pi, (n_people, 3))
    depth = np.array([3.2, 2.2, 3.8, 2.6])  # target at 3.2 m; two walk in front of it
    span = np.array([0.7, 1.4, 1.2, 1.1])
    period = np.array([7.0, 5.0, 9.0, 6.0]) * max(dur / 6.0, 0.5)
    shirts = [(40, 80, 160), (160, 50, 50), (60, 130, 60), (120, 100, 40)]
    hairs = [(50, 35, 25), (40, 30, 20), (60, 45, 30), (30, 25, 20)]  # similar people: dark hair, same skin

    def path(k, t):
        t = np.asarray(t, float)
        x = span[k] * np.sin(2 * np.pi * t / period[k] + ph[k, 0])
        y = -0.12 + 0.02 * np.sin(2 * np.pi * t * 1.8 + ph[k, 1])  # head height, a little bob when walking
        z = depth[k] + 0.3 * np.sin(2 * np.pi * t / (period[k] * 1.3) + ph[k, 2])
        return np.stack([x, y, z], -1)

    def yaw(k, t):
        return 1.3 * np.sin(2 * np.pi * t / (3.0 + k) + ph[k, 1]) + (0.0 if k == 0 else 0.4)

    def hides_target(k, t):
        """Whether person ``k`` stands in front of the target's head at time ``t``: its head box or the
        bounding box of its torso (as :func:`_draw_person` draws them) overlaps the target's head box."""
        f = cam.fx
        c0, c = path(0, t), path(k, t)
        if c[2] >= c0[2]:
            return False
        (u0, v0), (u, v) = cam.project(c0), cam.project(c)
        hw0, hh0 = 0.085 * f / c0[2], 0.115 * f / c0[2]
        hw, hh, m = 0.085 * f / c[2], 0.115 * f / c[2], f / c[2]
        parts = [(u - hw, v - hh, u + hw, v + hh),  # head; torso ellipse: centre v + hh + 0.45 m, axes 0.2 m, 0.42 m
                 (u - 0.2 * m, v + hh + 0.03 * m, u + 0.2 * m, v + hh + 0.87 * m)]
        return any(rects_overlap(part, (u0 - hw0, v0 - hh0, u0 + hw0, v0 + hh0)) for part in parts)

    # A tracker is started on the target's box in the first frame, so the target must be in view
    # there: with someone in front of it, the first box shows that person and a visible tracker
    # correctly follows them. Draw the walks again until nobody hides the target at t = 0 (a seed
    # whose first draw shows the target gives the same sequence as without this rule).
    redraws = 0
    while any(hides_target(k, 0.0) for k in range(1, n_people)):
        ph = rng.uniform(0, 2 * np.pi, (n_people, 3))
        redraws += 1

    bg = _room_background(rng, w, h, wall=(190, 186, 176))
    bank = _noise_bank(rng, h, w)

    def render(i, t):
        img = bg.copy()
        order = sorted(range(n_people), key=lambda k: -path(k, t)[2])
        box = None
        for k in order:
            b = _draw_person(img, cam, path(k, t), float(yaw(k, t)), shirts[k], hairs[k])
            if k == 0:
                box = b
        return _add_noise(img, bank, i), box

    sources, talk_info = [], []
    for k in range(n_people):
        sig, talk = _speech_signal(rng, n, fs, talk_fraction=0.9 if k == 0 else 0.4)
        p = path(k, dense_t) + np.array([0.0, 0.06, 0.09])  # the mouth: below the head centre, in front
        sources.append(_Source("target speaker" if k == 0 else f"person {k}", dense_t, p, sig, 1.0 if k == 0 else 0.6))
        talk_info.append(float(talk.mean()))
    floor_y, back_z = 1.55, 6.0
    sources += [_Source(f"{s.name} floor reflection", dense_t, _mirror(s.points, 1, floor_y), s.signal, 0.35 * s.gain)
                for s in sources[:n_people]]
    sources += [_Source(f"{s.name} back-wall reflection", dense_t, _mirror(s.points, 2, back_z), s.signal, 0.45 * s.gain)
                for s in sources[:n_people]]
    info = {"people": n_people, "talk_fraction": talk_info, "room": {"floor_y": floor_y, "back_z": back_z},
            "target": "face of person 0", "walks_redrawn": redraws}
    return render, sources, info, 3.2, (1000.0, 6000.0)


def _scene_motorbike(rng, cam, tv, dense_t, n, fs):
    import cv2

    w, h = cam.width, cam.height
    dur = max(tv[-1], 1.0)
    height = 9.0  # camera above the road, metres (y down: the road is at y = +9)
    img_bg = np.empty((h, w, 3), np.uint8)
    vv = np.arange(h)[:, None]
    sky = np.array([205, 220, 240])[None, None] * (0.8 + 0.2 * vv[..., None] / h)
    img_bg[:] = sky.clip(0, 255).astype(np.uint8)
    hz_v = int(cam.project(np.array([0.0, height, 500.0]))[1])  # highway at 500 m
    img_bg[hz_v - 6:] = (110, 125, 95)
    cv2.rectangle(img_bg, (0, hz_v - 3), (w, hz_v + 3), (90, 90, 95), -1)  # highway band
    road_z = 50.0
    rv = cam.project(np.array([0.0, height, road_z]))[1]
    rw = 7.0 * cam.fy * height / road_z ** 2  # road depth extent in px (approx.)
    cv2.rectangle(img_bg, (0, int(rv - rw / 2)), (w, int(rv + rw / 2)), (80, 80, 85), -1)
    for _ in range(40):  # field texture
        x0, y0 = int(rng.uniform(0, w)), int(rng.uniform(hz_v, h))
        cv2.ellipse(img_bg, (x0, y0), (int(rng.uniform(5, 40)), int(rng.uniform(2, 8))), 0, 0, 360,
                    tuple(int(c) for c in rng.uniform([80, 100, 60], [130, 150, 100])), -1)
    bank = _noise_bank(rng, h, w, sigma=5.0)
    sway = 9.0  # largest horizontal canopy displacement, px (the two sines in render, 6 + 3 px)

    def draw_trees():
        """Six foreground trees ``(x, canopy centre y, canopy half-width, half-height, sway phase,
        colour)``: canopy blobs that sway with the wind, each on a trunk down to the image's bottom."""
        trees = []
        for k in range(6):
            cx = (k + 0.5) / 6 * w + rng.uniform(-30, 30)
            cy = rng.uniform(0.35, 0.6) * h
            trees.append((cx, cy, rng.uniform(0.06, 0.1) * w, rng.uniform(0.12, 0.2) * h, rng.uniform(0, 6),
                          tuple(int(c) for c in rng.uniform([30, 70, 25], [60, 110, 50]))))
        return trees

    trees = draw_trees()
    ph = rng.uniform(0, 2 * np.pi, 2)

    def path(t):
        t = np.asarray(t, float)
        s = np.sin(2 * np.pi * t / (1.6 * dur) + ph[0])  # goes one way and comes back
        x = 14.0 * s
        z = road_z + 3.0 * np.sin(2 * np.pi * t / (0.8 * dur) + ph[1])
        return np.stack([x, np.full_like(x, height - 0.7), z], -1)

    def heading(t):  # direction of travel: sign of dx/dt, the bike turns when it comes back
        return np.cos(2 * np.pi * t / (1.6 * dur) + ph[0])

    def bike(t):
        """Image position ``(u, v)`` of the bike's reference point, pixels per metre ``f``, heading
        ``hd`` and its box ``(x0, y0, length, height)`` at time ``t``."""
        c = path(t)
        u, v = cam.project(c)
        f = cam.fx / c[2]
        hd = float(heading(t))
        side = abs(hd)  # 1: side view (long), 0: seen from the front (narrow)
        lw = (0.5 + 1.5 * side) * f  # full length in px
        hgt = 1.4 * f
        return u, v, f, hd, (u - lw / 2, v - hgt * 0.6, lw, hgt)

    def hides_target(tree, t):
        """Whether ``tree`` can stand in front of the bike's box at time ``t``: the canopy's bounding
        box over its whole sway, or the trunk, overlaps the box (a 2 px margin around it)."""
        tx, ty, rx, ry = tree[:4]
        bx, by, bw, bh = bike(t)[4]
        parts = [(tx - sway - rx, ty - ry, tx + sway + rx, ty + ry), (tx - 4, ty, tx + 4, h)]
        return any(rects_overlap(part, (bx - 2, by - 2, bx + bw + 2, by + bh + 2)) for part in parts)

    # A tracker is started on the target's box in the first frame, so the target must be in view
    # there: behind a canopy, the first box shows leaves and a visible tracker correctly follows
    # them. Draw the trees again until none can hide the bike at t = 0 (a seed whose first draw
    # leaves the bike in view gives the same sequence as without this rule); at most 100 times, so
    # that an image too small for a clear view still gives a sequence (meta.json counts redraws).
    redraws = 0
    while redraws < 100 and any(hides_target(tree, 0.0) for tree in trees):
        trees = draw_trees()
        redraws += 1

    def render(i, t):
        img = img_bg.copy()
        # traffic on the highway: tiny cars
        for k in range(8):
            u = (k / 8 * w + 60 * t * (1 if k % 2 else -1)) % w
            cv2.rectangle(img, (int(u), hz_v - 2), (int(u) + 3, hz_v), (200, 200, 200) if k % 3 else (180, 40, 40), -1)
        u, v, f, hd, (x0, y0, lw, hgt) = bike(t)
        pts = np.array([[x0, v + 0.4 * hgt * 0.5], [x0 + lw, v + 0.4 * hgt * 0.5], [x0 + lw * 0.8, v - 0.1 * hgt],
                        [x0 + lw * 0.2, v - 0.1 * hgt]])
        cv2.fillPoly(img, [np.round(pts * 8).astype(np.int32)], (30, 30, 35), cv2.LINE_AA, 3)
        rider = (int(u * 8), int((v - 0.35 * hgt) * 8))
        cv2.ellipse(img, rider, (int(0.25 * f * 8), int(0.35 * hgt * 8)), 0, 0, 360, (150, 30, 30), -1, cv2.LINE_AA, 3)
        cv2.circle(img, (int((u + np.sign(hd) * lw / 2) * 8), int(v * 8)), max(int(0.15 * f * 8), 8), (250, 240, 180), -1,
                   cv2.LINE_AA, 3)
        for (tx, ty, rx, ry, tph, col) in trees:
            dx = 6.0 * math.sin(2 * np.pi * 0.35 * t + tph) + 3.0 * math.sin(2 * np.pi * 1.1 * t + 2 * tph)
            cv2.rectangle(img, (int(tx - 4), int(ty)), (int(tx + 4), h), (60, 45, 30), -1)
            cv2.ellipse(img, (int((tx + dx) * 8), int(ty * 8)), (int(rx * 8), int(ry * 8)), 0, 0, 360, col, -1, cv2.LINE_AA, 3)
            cv2.ellipse(img, (int((tx + 0.5 * dx - rx * 0.4) * 8), int((ty - ry * 0.5) * 8)), (int(rx * 0.6 * 8), int(ry * 0.5 * 8)),
                        0, 0, 360, tuple(int(0.85 * cc) for cc in col), -1, cv2.LINE_AA, 3)
        box = np.array([x0, y0, lw, hgt])
        return _add_noise(img, bank, i), box

    sig = _engine_signal(rng, n, fs)
    p = path(dense_t)
    sources = [_Source("motorbike engine", dense_t, p, sig, 40.0),
               _Source("motorbike ground reflection", dense_t, _mirror(p, 1, height), sig, 40.0 * 0.6)]
    for k in range(2 if n < 3 * fs else 5):  # highway traffic: broadband sources at 500 m, moving along it
        x0 = rng.uniform(-250, 250)
        vel = rng.choice([-1, 1]) * rng.uniform(20, 33)
        pk = np.stack([x0 + vel * dense_t, np.full_like(dense_t, height - 0.5), np.full_like(dense_t, 500.0)], -1)
        sources.append(_Source(f"highway vehicle {k}", dense_t, pk, _bandnoise(rng, n, fs, 100, 5000), 180.0))
    info = {"camera_height_m": height, "road_distance_m": road_z, "highway_distance_m": 500.0,
            "target": "motorbike", "wind": "low-frequency noise uncorrelated between microphones",
            "trees_redrawn": redraws}
    return render, sources, info, road_z, (2000.0, 6000.0)


_SCENES = {"av-drone": _scene_drone, "av-speaker": _scene_speaker, "av-motorbike": _scene_motorbike}


def _array(array):
    if array in (None, "64", 64, "acoular64"):
        return default_geometry(), "acoular array_64 (64 mics, 0.37 m)"
    if array in ("128", 128, "iit128"):
        return iit_like_geometry(), "IIT-like 128 mics (sunflower, 0.5 m; not the real IIT geometry)"
    p = Path(str(array))
    if p.is_file():
        return read_geometry(p), str(p)
    raise InputError(f"array must be 64, 128 (IIT-like) or an Acoular XML file; got {array!r}")


def make_av_sequence(kind, out_dir, quick=False, seed=0, *, array=None, size=None, duration=None,
                     fps_visible=FPS_VISIBLE, fps_acoustic=FPS_ACOUSTIC, map_shape=None, band=None, hfov=60.0,
                     noise=0.05, db=False, progress=False):
    """Write one synthetic audio-visual sequence; see the module docstring for the files.

    Parameters
    ----------
    kind : {"av-drone", "av-speaker", "av-motorbike"}
    out_dir : str or Path
        Created if missing; files in it are overwritten.
    quick : bool
        Small and short (320 x 240, 1.5 s, 32-mic subset of the 64-mic array) for tests.
    seed : int
        Everything random (paths' phases, textures, signals, noise) comes from it.
    array : {None, 64, 128} or path
        64 (Acoular's array_64, default), 128 (IIT-like) or an Acoular XML geometry.
    size : (W, H), optional
        Video size (default 640 x 480; quick 320 x 240).
    duration : float, optional
        Seconds (default 6.25: 150 video frames, 75 acoustic frames; quick 1.5).
    map_shape : (h, w), optional
        Acoustic grid (default ``(H // 8, W // 8)``).
    band : (float, float), optional
        Beamforming band in Hz (default per kind, within 1-6 kHz).
    noise : float
        Sensor noise rms relative to the target's rms at the array.
    db : bool
        Store the maps in dB instead of squared pressure.

    Returns
    -------
    dict
        ``paths`` (name -> path), ``meta`` (the meta.json content).
    """
    if kind not in _SCENES:
        raise InputError(f"kind must be one of {', '.join(KINDS)}; got {kind!r}")
    t_start = time.perf_counter()
    rng = np.random.default_rng(seed)
    w, h = (320, 240) if quick else (640, 480)
    if size is not None:
        w, h = (int(v) for v in size)
    if duration is None:
        duration = 1.5 if quick else 6.25
    if not duration > 0:
        raise InputError(f"duration must be positive; got {duration!r}")
    mics, array_name = _array(array)
    if quick and array is None:
        mics = mics[::2]
        array_name += ", every second mic (quick)"
    cam = PinholeCamera(w, h, hfov=hfov)
    fs = SAMPLE_RATE
    frame_size = int(round(fs / fps_acoustic))
    n_ac = int(math.floor(duration * fps_acoustic + 1e-9))
    n_samples = n_ac * frame_size
    n_vis = int(math.floor(duration * fps_visible + 1e-9))
    if n_ac < 1 or n_vis < 1:
        raise InputError(f"duration {duration} s is shorter than one frame")
    tv = np.arange(n_vis) / fps_visible
    dense_t = np.arange(-2.0, duration + 1.0, 1.0 / 200.0)
    render, sources, info, focus, kind_band = _SCENES[kind](rng, cam, tv, dense_t, n_samples, fs)
    band = tuple(band) if band is not None else kind_band
    # video
    frames = np.empty((n_vis, h, w, 3), np.uint8)
    boxes = np.empty((n_vis, 4))
    for i, t in enumerate(tv):
        frames[i], boxes[i] = render(i, float(t))
    t_video = time.perf_counter()
    # array signals
    target = sources[0]
    r_t = np.linalg.norm(target.points[np.searchsorted(dense_t, 0.0)])
    level = target.gain * np.std(target.signal) / max(r_t, 1e-3)
    sig = simulate_array(sources, mics, fs, n_samples, rng, noise_rms=noise * level)
    if kind == "av-motorbike":  # wind: strong low-frequency noise, uncorrelated between the microphones
        from scipy.signal import butter, sosfilt

        sos = butter(2, 300.0, fs=fs, output="sos")
        wind = sosfilt(sos, rng.standard_normal(sig.shape), axis=0)
        sig += (3.0 * level * wind / (np.std(wind) + 1e-12)).astype(np.float32)
    t_audio = time.perf_counter()
    # acoustic maps on the kernel
    from vibrotrack import kernels

    if map_shape is None:
        map_shape = (max(h // 8, 4), max(w // 8, 4))
    grid = focus_grid(cam, map_shape, focus)
    bf = kernels.Beamformer(mics, grid, fs, frame_size, band=band, db=db)
    maps = bf.process(sig)
    t_maps = time.perf_counter()

    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    from vibrotrack.pipeline.io.boxes import write_boxes

    paths = {"visible": out / "visible.npy", "acoustic": out / "acoustic.npy", "signals": out / "signals.npy",
             "geometry": out / "geometry.xml", "groundtruth": out / "groundtruth.txt", "meta": out / "meta.json"}
    np.save(paths["visible"], frames)
    np.save(paths["acoustic"], maps)
    np.save(paths["signals"], sig)
    write_geometry(paths["geometry"], mics, name=array_name)
    write_boxes(paths["groundtruth"], boxes)
    meta = {
        "kind": kind, "seed": int(seed), "quick": bool(quick), "duration_s": float(duration),
        "fps_visible": float(fps_visible), "fps_acoustic": float(fps_acoustic), "sample_rate": fs,
        "frame_size": frame_size, "n_visible": n_vis, "n_acoustic": int(maps.shape[0]),
        "video_size": [w, h], "map_shape": list(map_shape), "band_hz": list(band), "focus_distance_m": float(focus),
        "maps_unit": "dB re (20 uPa)^2" if db else "squared sound pressure (Pa^2), summed over the band",
        "camera": cam.to_dict(), "array": {"name": array_name, "n_mics": int(len(mics)), "file": "geometry.xml"},
        "coordinates": "camera frame: x right, y down, z forward (metres); array in z = 0",
        "beamformer": {"steer": bf.steer, "r_diag": bf.r_diag, "window": bf.window_name, "block_size": bf.block_size},
        "sources": [{"name": s.name, "gain": float(s.gain)} for s in sources],
        "scene": info, "noise_rms_rel": float(noise), "speed_of_sound": SPEED_OF_SOUND,
        "timing_s": {"video": t_video - t_start, "signals": t_audio - t_video, "maps": t_maps - t_audio},
        "files": {k: os.path.basename(v) for k, v in paths.items()},
    }
    paths["meta"].write_text(json.dumps(meta, indent=2))
    if progress:
        print(f"  video {meta['timing_s']['video']:.1f} s, signals {meta['timing_s']['signals']:.1f} s, "
              f"maps {meta['timing_s']['maps']:.1f} s")
    return {"paths": {k: str(v) for k, v in paths.items()}, "meta": meta}
