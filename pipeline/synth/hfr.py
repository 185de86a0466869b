"""Synthetic high-frame-rate scenes with a known truth: rotating fans (the vibration paper §3) and a multicopter (§4).

Two entry points, both vectorised with NumPy (frames are rendered in batches, fans only inside their
bounding boxes):

* :func:`render_fan_scene` — n-blade fans with their own rps, radius, tilt/orientation, position or
  motion path; the first fan is the target, the others are distractors. Backgrounds: black, a smooth
  texture, or a wallpaper of static blade shapes like the fan (§3.6–3.7), static or moving. Imaging:
  brightness (aperture), defocus blur, apparent scale (focal length), sensor noise and 8-bit
  quantisation.
* :func:`render_multicopter_scene` — a quadcopter with four 2-blade propellers flapping at 80–100 Hz
  on a flight path over a trees-and-building background that sways, with walking people swinging
  their arms (§4).

Both return ``(frames, truth, params)``: ``frames`` ``(T, H, W)`` uint8, ``truth`` a dict of
per-frame arrays (``frame``, ``time_s``, ``cx``, ``cy`` of the target's centre, and more), ``params``
a JSON-ready dict of everything that made the scene (so ``render_*(**params)`` with the same seed
gives the same frames).

Brightness model
----------------
The scene is composed in linear gray levels (0..255 at ``brightness=1``): background, then fans/props
(blade and hub levels), each pixel the area- and exposure-weighted coverage (``supersample`` x
``supersample`` spatial samples, ``exposure_samples`` samples over the ``exposure`` fraction of the
frame interval, which makes the flicker as smooth as a real shutter does). Then ``brightness``
multiplies, the Gaussian defocus (``blur_sigma`` px) blurs, Gaussian sensor noise (``noise`` gray
levels, from ``seed``) is added, and the result is rounded and clipped to uint8 (saturation included).

A fan's blade passes a pixel ``blades * rps`` times per second: the flicker frequency the localiser's
``f0`` must match (3 blades at 37 rps: 111 Hz).
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass

import numpy as np
import scipy.ndimage as ndi

__all__ = ["Fan", "render_fan_scene", "render_multicopter_scene", "fan_scene_defaults", "write_scene",
           "write_fan_scene", "write_multicopter_scene", "make_background"]


# --------------------------------------------------------------------------- geometry
@dataclass
class Fan:
    """One rotating fan.

    Attributes
    ----------
    center : (x, y)
        Centre in pixels (x = column, y = row) at ``scale=1``, before any motion path.
    radius : float
        Blade tip radius in pixels at ``scale=1``.
    blades : int
    rps : float
        Revolutions per second (negative: the other way round).
    blade_duty : float
        Fraction of each blade period a blade covers (angular width / (2 pi / blades)).
    hub : float
        Hub radius as a fraction of ``radius``.
    tilt_deg : float
        Angle of the rotation plane to the image plane (0: facing the camera, 90: edge-on).
    axis_deg : float
        Orientation in the image of the axis the fan is tilted about.
    blade_level, hub_level : float
        Gray levels of blades and hub.
    phase_deg : float
        Blade angle at t = 0.
    path : None, dict, ndarray (T, 2) or callable
        Motion: ``None`` static; ``{"kind": "sine", "amplitude": (ax, ay), "period_s": P,
        "phase_deg": p}``; ``{"kind": "linear", "velocity": (vx, vy)}`` (px/s); an array of
        absolute centres per frame; or ``f(times) -> (T, 2)``.
    """

    center: tuple = (0.0, 0.0)
    radius: float = 12.0
    blades: int = 3
    rps: float = 37.0
    blade_duty: float = 0.4
    hub: float = 0.25
    tilt_deg: float = 0.0
    axis_deg: float = 90.0
    blade_level: float = 210.0
    hub_level: float = 120.0
    phase_deg: float = 0.0
    path: object = None

    def to_dict(self):
        d = asdict(self)
        d["center"] = [float(c) for c in self.center]
        if isinstance(self.path, np.ndarray):
            d["path"] = "array"
        elif callable(self.path):
            d["path"] = "callable"
        return d


def _path_positions(path, center, times):
    """Centres (T, 2) for a motion spec (see :class:`Fan`)."""
    T = len(times)
    c = np.asarray(center, dtype=np.float64)
    if path is None:
        return np.repeat(c[None], T, axis=0)
    if isinstance(path, np.ndarray):
        p = np.asarray(path, dtype=np.float64)
        if p.shape != (T, 2):
            raise ValueError(f"path array must have shape (T, 2) = {(T, 2)}; got {p.shape}")
        return p
    if callable(path):
        p = np.asarray(path(times), dtype=np.float64)
        if p.shape != (T, 2):
            raise ValueError(f"path callable must return shape (T, 2) = {(T, 2)}; got {p.shape}")
        return p
    if isinstance(path, dict):
        kind = path.get("kind", "sine")
        if kind == "sine":
            amp = np.asarray(path.get("amplitude", (10.0, 0.0)), dtype=np.float64)
            period = float(path.get("period_s", 1.5))
            ph = math.radians(float(path.get("phase_deg", 0.0)))
            return c + amp[None] * np.sin(2 * np.pi * times[:, None] / period + ph)
        if kind == "linear":
            v = np.asarray(path.get("velocity", (0.0, 0.0)), dtype=np.float64)
            return c + v[None] * times[:, None]
        raise ValueError(f"path kind must be 'sine' or 'linear'; got {kind!r}")
    raise TypeError(f"path must be None, a dict, an array (T, 2) or a callable; got {type(path).__name__}")


def _fan_coverage(fan, centers, angles, box, ss):
    """Blade and hub coverage of one fan inside ``box`` for a batch of sample instants.

    Parameters
    ----------
    centers : ndarray (B, S, 2)
        Centre (x, y) per frame and exposure sample, in image pixels.
    angles : ndarray (B, S)
        Rotation angle (rad) per frame and exposure sample.
    box : (x0, y0, x1, y1)
        Pixel rectangle (exclusive end) to render.
    ss : int
        Spatial supersampling per axis.

    Returns
    -------
    blade, hub : ndarray (B, y1 - y0, x1 - x0), float32 in [0, 1]
        The fraction of the ``S * ss * ss`` samples of each pixel that the blades / the hub cover.

    Notes
    -----
    A fan whose centre is the same at every instant has one sample geometry (radius and angle of
    each sample, ``(1, 1, ss * h, ss * w)``) that every instant shares; a moving fan has one per
    instant. The per-axis terms of the rotation into the fan's plane are formed on the small
    ``(B, S, 1, ss * w)`` and ``(B, S, ss * h, 1)`` arrays before they broadcast to the samples.
    """
    x0, y0, x1, y1 = box
    B, S = angles.shape
    off = (np.arange(ss) + 0.5) / ss - 0.5
    xs = (np.arange(x0, x1)[:, None] + off[None]).reshape(-1)
    ys = (np.arange(y0, y1)[:, None] + off[None]).reshape(-1)
    if (centers == centers[:1, :1]).all():
        centers = centers[:1, :1]
    dx = xs[None, None, None, :] - centers[:, :, 0, None, None]
    dy = ys[None, None, :, None] - centers[:, :, 1, None, None]
    psi = math.radians(fan.axis_deg)
    u = dx * math.cos(psi) + dy * math.sin(psi)
    v = -dx * math.sin(psi) + dy * math.cos(psi)
    v /= max(math.cos(math.radians(fan.tilt_deg)), 0.03)
    r = np.hypot(u, v)
    phi = np.arctan2(v, u, out=u)
    R = fan.radius
    hub = r <= fan.hub * R
    annulus = r <= R
    annulus &= ~hub
    # blade phase: the fractional part of (phi - angle) in blade periods below the duty cycle
    pos = phi - angles[:, :, None, None]
    pos *= fan.blades / (2 * np.pi)
    frac = pos - np.floor(pos)
    blade = np.less(frac, fan.blade_duty, out=np.empty(frac.shape, dtype=bool))
    blade &= annulus
    return _pool(blade, B, ss), _pool(hub, B, ss)


def _pool(mask, B, ss):
    """Fraction of the ``S * ss * ss`` true samples per pixel of ``mask`` (b, S, ss * h, ss * w), b in {1, B}.

    The samples are counted in integers (exact in any order) and the count divided once in float32:
    the mean of the samples taken as float32 0 / 1 values.
    """
    _, S, Hs, Ws = mask.shape
    n = S * ss * ss
    count_type = np.uint8 if n < 256 else np.uint32
    m = mask.view(np.uint8)
    rows = m[:, :, 0::ss].astype(count_type)
    for i in range(1, ss):
        rows += m[:, :, i::ss]
    cells = rows[..., 0::ss].copy()
    for j in range(1, ss):
        cells += rows[..., j::ss]
    count = cells.sum(axis=1, dtype=count_type)
    frac = count.astype(np.float32) / np.float32(n)
    return np.broadcast_to(frac, (B,) + frac.shape[1:])


def _fan_box(fan, centers, H, W):
    """Integer bounding box (x0, y0, x1, y1) of a fan over the given centres, clipped to the frame."""
    R = fan.radius + 1.5
    xs, ys = centers[..., 0], centers[..., 1]
    x0 = max(int(math.floor(xs.min() - R)), 0)
    y0 = max(int(math.floor(ys.min() - R)), 0)
    x1 = min(int(math.ceil(xs.max() + R)) + 1, W)
    y1 = min(int(math.ceil(ys.max() + R)) + 1, H)
    return x0, y0, x1, y1


# --------------------------------------------------------------------------- backgrounds
def _smooth_texture(rng, H, W, scale, lo=40.0, hi=190.0):
    tex = np.zeros((H, W))
    for sigma, w in ((1.0, 0.25), (3.0, 0.35), (9.0, 0.4)):
        n = ndi.gaussian_filter(rng.standard_normal((H, W)), sigma * max(scale, 0.2), mode="wrap")
        tex += w * n / (n.std() + 1e-12)
    tex = (tex - tex.min()) / (np.ptp(tex) + 1e-12)
    return lo + (hi - lo) * tex


def _wallpaper(rng, H, W, radius, blades, duty, hub, level, paper_level, spacing=2.6):
    """Static blade shapes like the fan, on a grid with random rotations (the vibration paper §3.6)."""
    img = np.full((H, W), float(paper_level))
    step = spacing * radius
    ny, nx = int(H // step) + 2, int(W // step) + 2
    for iy in range(ny):
        for ix in range(nx):
            cx = (ix + 0.5 * (iy % 2)) * step
            cy = iy * step + 0.5 * step
            f = Fan(center=(cx, cy), radius=radius, blades=blades, blade_duty=duty, hub=hub)
            box = _fan_box(f, np.array([[[cx, cy]]]), H, W)
            if box[0] >= box[2] or box[1] >= box[3]:
                continue
            ang = np.array([[rng.uniform(0, 2 * np.pi)]])
            b, h = _fan_coverage(f, np.array([[[cx, cy]]]), ang, box, 2)
            cov = (b[0] + h[0])
            sl = (slice(box[1], box[3]), slice(box[0], box[2]))
            img[sl] = img[sl] * (1 - cov) + level * cov
    return img


def make_background(kind, H, W, rng, scale=1.0, fan=None, level=None):
    """A background image ``(H, W)`` float64 in gray levels.

    ``kind``: ``"black"`` (level 8, or ``level``), ``"texture"`` (smooth multi-scale noise),
    ``"wallpaper"`` (blade shapes like ``fan``), or an ndarray (used as given, must be at least
    ``(H, W)``).
    """
    if isinstance(kind, np.ndarray):
        img = np.asarray(kind, dtype=np.float64)
        if img.ndim != 2 or img.shape[0] < H or img.shape[1] < W:
            raise ValueError(f"background image must be 2-D and at least {(H, W)}; got {img.shape}")
        return img[:H, :W] if img.shape == (H, W) else img
    if kind == "black":
        return np.full((H, W), 8.0 if level is None else float(level))
    if kind == "texture":
        return _smooth_texture(rng, H, W, scale)
    if kind == "wallpaper":
        f = fan or Fan()
        return _wallpaper(rng, H, W, f.radius, f.blades, f.blade_duty, f.hub, f.blade_level,
                          70.0 if level is None else float(level))
    raise ValueError(f"background must be 'black', 'texture', 'wallpaper' or an image; got {kind!r}")


def _shift_window(big, dx, dy, H, W, pad):
    """``big[pad + dy : pad + dy + H, pad + dx : ...]`` with bilinear fractional shifts."""
    fx, fy = math.floor(dx), math.floor(dy)
    ax, ay = dx - fx, dy - fy
    y0, x0 = pad + fy, pad + fx
    a = big[y0:y0 + H + 1, x0:x0 + W + 1]
    top = a[:H, :W] * (1 - ax) + a[:H, 1:W + 1] * ax
    bot = a[1:H + 1, :W] * (1 - ax) + a[1:H + 1, 1:W + 1] * ax
    return top * (1 - ay) + bot * ay


def _background_offsets(motion, times):
    if motion is None:
        return np.zeros((len(times), 2))
    return _path_positions(motion, (0.0, 0.0), times)


# --------------------------------------------------------------------------- imaging
def _finish(scene, brightness, blur_sigma, noise, rng, out):
    """Brightness, defocus, noise and 8-bit quantisation of a batch ``scene`` (B, H, W) into ``out``.

    ``scene`` (float64) is overwritten on the way.
    """
    x = scene
    x *= brightness
    if blur_sigma and blur_sigma > 0:
        x = ndi.gaussian_filter(x, sigma=(0, blur_sigma, blur_sigma), mode="nearest")
    if noise and noise > 0:
        n = rng.standard_normal(x.shape)
        n *= noise
        x += n
    np.rint(x, out=x)
    np.clip(x, 0, 255, out=x)
    np.copyto(out, x, casting="unsafe")


def _times(fps, duration, n_frames):
    if fps is None or not (float(fps) > 0):
        raise ValueError(f"fps must be > 0; got {fps!r}")
    if n_frames is None:
        if duration is None or not (float(duration) > 0):
            raise ValueError(f"duration must be > 0 s (or give n_frames); got {duration!r}")
        n_frames = int(round(float(duration) * float(fps)))
    if int(n_frames) < 1:
        raise ValueError(f"the scene needs at least one frame; got n_frames={n_frames}")
    return np.arange(int(n_frames)) / float(fps)


def _check_size(size):
    if isinstance(size, (int, np.integer)):
        size = (int(size), int(size))
    H, W = (int(s) for s in size)
    if H < 8 or W < 8:
        raise ValueError(f"size must be at least 8x8 pixels (H, W); got {size}")
    return H, W


def _scaled(fan, scale, cx0, cy0):
    """The fan as seen at apparent ``scale`` about the image centre (cx0, cy0)."""
    f = Fan(**{k: getattr(fan, k) for k in fan.__dataclass_fields__})
    f.center = (cx0 + scale * (fan.center[0] - cx0), cy0 + scale * (fan.center[1] - cy0))
    f.radius = fan.radius * scale
    if isinstance(fan.path, dict):
        p = dict(fan.path)
        for key in ("amplitude", "velocity"):
            if key in p:
                p[key] = tuple(scale * float(a) for a in p[key])
        f.path = p
    return f


def fan_scene_defaults(size):
    """The three fans of the vibration paper §3.1 laid out for a frame ``size``: centre target at 37 rps,
    distractors at 44 rps (left) and 26 rps (right); all 3 blades."""
    H, W = _check_size(size)
    r = 0.09 * min(H, W)
    return [Fan(center=((W - 1) / 2, (H - 1) / 2), radius=r, rps=37.0, phase_deg=0.0),
            Fan(center=((W - 1) / 2 - 0.31 * W, (H - 1) / 2), radius=r, rps=44.0, phase_deg=20.0),
            Fan(center=((W - 1) / 2 + 0.31 * W, (H - 1) / 2), radius=r, rps=26.0, phase_deg=50.0)]


def render_fan_scene(size=(128, 128), fps=2000.0, duration=0.3, *, n_frames=None, fans=None,
                     background="black", background_level=None, background_motion=None,
                     brightness=1.0, blur_sigma=0.0, scale=1.0, noise=1.0, supersample=2,
                     exposure=0.5, exposure_samples=2, seed=0, batch=32, out=None):
    """Render rotating fans (the vibration paper §3).

    Parameters
    ----------
    size : int or (H, W)
    fps : float
        Frame rate (the vibration paper: 2000).
    duration : float
        Seconds (ignored when ``n_frames`` is given).
    fans : list of Fan or dict, optional
        First = target. Default :func:`fan_scene_defaults` (target 37 rps, distractors 44 / 26 rps).
    background : {"black", "texture", "wallpaper"} or ndarray
    background_level : float, optional
        Gray level of a black background / the wallpaper's paper.
    background_motion : None or path spec (see :class:`Fan`)
        Offset (px) of the background over time, e.g. ``{"kind": "sine", "amplitude": (20, 0),
        "period_s": 1.5}`` (the vibration paper §3.7).
    brightness : float
        Gain (aperture): 1 = nominal; > 1 can saturate.
    blur_sigma : float
        Gaussian defocus blur (px).
    scale : float
        Apparent scale (focal length) about the image centre: radii, positions, paths, textures.
    noise : float
        Gaussian sensor noise (gray levels, standard deviation).
    supersample : int
        Spatial samples per pixel per axis (anti-aliasing).
    exposure : float
        Shutter open time as a fraction of the frame interval (0 < exposure <= 1).
    exposure_samples : int
        Time samples over the exposure.
    seed : int
        Textures, noise.
    batch : int
        Frames rendered at once (memory ~ batch * H * W * 8 bytes * a few).
    out : ndarray (T, H, W) uint8, optional
        Write into this array (e.g. ``np.lib.format.open_memmap``) instead of allocating.

    Returns
    -------
    frames : ndarray (T, H, W) uint8
    truth : dict
        ``frame``, ``time_s``, ``cx``, ``cy`` (target centre), ``radius`` (target radius, px, after
        scale), ``flicker_hz`` (target ``blades * |rps|``), ``fans`` (list of per-fan dicts with
        ``cx``, ``cy`` arrays and ``flicker_hz``).
    params : dict
    """
    H, W = _check_size(size)
    times = _times(fps, duration, n_frames)
    T = len(times)
    if not (0 < float(exposure) <= 1):
        raise ValueError(f"exposure must be in (0, 1]; got {exposure}")
    if scale <= 0:
        raise ValueError(f"scale must be > 0; got {scale}")
    fans_in = fan_scene_defaults((H, W)) if fans is None else [f if isinstance(f, Fan) else Fan(**f) for f in fans]
    if not fans_in:
        raise ValueError("fans must hold at least one fan (the target)")
    cx0, cy0 = (W - 1) / 2, (H - 1) / 2
    fans_s = [_scaled(f, scale, cx0, cy0) for f in fans_in]
    rng = np.random.default_rng(seed)
    # background (padded when it moves)
    offs = _background_offsets(background_motion, times) * scale
    pad = int(math.ceil(np.abs(offs).max())) + 2 if background_motion is not None else 0
    bg_fan = fans_s[0]
    bg = make_background(background, H + 2 * pad, W + 2 * pad, rng, scale=scale, fan=bg_fan, level=background_level)
    # per-fan centres at exposure sub-instants
    S = max(int(exposure_samples), 1)
    sub = (np.arange(S) + 0.5) / S * float(exposure) / float(fps)
    t_sub = times[:, None] + sub[None, :]  # (T, S)
    centres = [_path_positions(f.path, f.center, t_sub.reshape(-1)).reshape(T, S, 2) for f in fans_s]
    angles = [2 * np.pi * f.rps * t_sub + math.radians(f.phase_deg) for f in fans_s]
    frames = out if out is not None else np.empty((T, H, W), dtype=np.uint8)
    if frames.shape != (T, H, W) or frames.dtype != np.uint8:
        raise ValueError(f"out must be uint8 of shape {(T, H, W)}; got {frames.dtype} {frames.shape}")
    noise_rng = np.random.default_rng([int(seed), 1])
    for b0 in range(0, T, max(int(batch), 1)):
        b1 = min(T, b0 + max(int(batch), 1))
        if pad:
            scene = np.stack([_shift_window(bg, offs[t, 0], offs[t, 1], H, W, pad) for t in range(b0, b1)])
        else:
            scene = np.repeat(bg[None], b1 - b0, axis=0)
        for f, c, a in zip(fans_s, centres, angles):
            box = _fan_box(f, c[b0:b1], H, W)
            if box[0] >= box[2] or box[1] >= box[3]:
                continue
            blade, hub = _fan_coverage(f, c[b0:b1], a[b0:b1], box, max(int(supersample), 1))
            sl = (slice(None), slice(box[1], box[3]), slice(box[0], box[2]))
            region = scene[sl]
            scene[sl] = region * (1 - blade - hub) + f.blade_level * blade + f.hub_level * hub
        _finish(scene, brightness, blur_sigma, noise, noise_rng, frames[b0:b1])
    fan_truth = []
    for f, c in zip(fans_s, centres):
        mid = c[:, S // 2] if S % 2 else c.mean(axis=1)
        fan_truth.append({"cx": mid[:, 0].copy(), "cy": mid[:, 1].copy(), "radius": f.radius,
                          "flicker_hz": f.blades * abs(f.rps), "rps": f.rps})
    truth = {"frame": np.arange(T), "time_s": times, "cx": fan_truth[0]["cx"], "cy": fan_truth[0]["cy"],
             "radius": fans_s[0].radius, "flicker_hz": fan_truth[0]["flicker_hz"], "fans": fan_truth}
    params = {"kind": "fan", "size": [H, W], "fps": float(fps), "n_frames": T, "duration": T / float(fps),
              "fans": [f.to_dict() for f in fans_in],
              "background": background if isinstance(background, str) else "array",
              "background_level": background_level, "background_motion": _jsonable(background_motion),
              "brightness": brightness, "blur_sigma": blur_sigma, "scale": scale, "noise": noise,
              "supersample": supersample, "exposure": exposure, "exposure_samples": exposure_samples, "seed": seed}
    return frames, truth, params


def _jsonable(x):
    if x is None or isinstance(x, (int, float, str, bool)):
        return x
    if isinstance(x, dict):
        return {k: _jsonable(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [_jsonable(v) for v in x]
    if isinstance(x, np.ndarray):
        return "array"
    if callable(x):
        return "callable"
    return str(x)


# --------------------------------------------------------------------------- multicopter
def _trees_and_building(rng, H, W, scale):
    """Sky, a building with windows on the right, trees in front (canopy texture), ground."""
    yy, xx = np.mgrid[0:H, 0:W].astype(np.float64)
    img = 185.0 - 40.0 * yy / H  # sky, brighter at the top
    # building
    bx0, bx1, by0 = int(0.62 * W), int(0.97 * W), int(0.18 * H)
    img[by0:, bx0:bx1] = 120.0
    wy, wx = max(int(10 * scale), 3), max(int(12 * scale), 3)
    win = ((yy - by0) % wy < 0.55 * wy) & ((xx - bx0) % wx < 0.5 * wx) & (yy > by0 + 3) & (xx >= bx0 + 2) & (xx < bx1 - 2)
    img[win] = 60.0 + 40.0 * rng.random(np.count_nonzero(win))
    # ground
    g0 = int(0.86 * H)
    img[g0:] = 95.0 + 10.0 * rng.standard_normal((H - g0, W))
    return img


def _tree_layer(rng, H, W, scale):
    """Canopy intensity and alpha (H, W): blobs of leafy texture."""
    blob = ndi.gaussian_filter(rng.standard_normal((H, W)), 14 * max(scale, 0.3), mode="wrap")
    yy = np.mgrid[0:H, 0:W][0] / H
    blob = blob / (blob.std() + 1e-12) + 1.6 * (yy - 0.45)  # more canopy low down
    alpha = np.clip((blob - 0.2) * 3.0, 0, 1) * (yy < 0.88)
    leaves = ndi.gaussian_filter(rng.standard_normal((H, W)), 0.8, mode="wrap")
    leaves = 70.0 + 30.0 * leaves / (leaves.std() + 1e-12)
    return leaves, alpha


def _capsules(H, W, segs, width):
    """Coverage (H, W) of thick line segments ``segs`` (N, 4: x0, y0, x1, y1), width px."""
    cov = np.zeros((H, W), dtype=np.float64)
    for x0, y0, x1, y1 in segs:
        m = width / 2 + 1.5
        bx0, bx1 = max(int(min(x0, x1) - m), 0), min(int(max(x0, x1) + m) + 1, W)
        by0, by1 = max(int(min(y0, y1) - m), 0), min(int(max(y0, y1) + m) + 1, H)
        if bx0 >= bx1 or by0 >= by1:
            continue
        yy, xx = np.mgrid[by0:by1, bx0:bx1].astype(np.float64)
        vx, vy = x1 - x0, y1 - y0
        L2 = vx * vx + vy * vy
        t = np.clip(((xx - x0) * vx + (yy - y0) * vy) / L2, 0, 1) if L2 > 0 else 0.0
        d = np.hypot(xx - (x0 + t * vx), yy - (y0 + t * vy))
        c = np.clip(width / 2 - d + 0.5, 0, 1)
        sl = (slice(by0, by1), slice(bx0, bx1))
        cov[sl] = np.maximum(cov[sl], c)
    return cov


def _person_segments(x, ground, height, t, swing_hz, phase):
    """Stick figure: torso, head, two legs, two arms swinging at ``swing_hz``."""
    hip = (x, ground - 0.5 * height)
    neck = (x, ground - 0.85 * height)
    a = 0.6 * math.sin(2 * np.pi * swing_hz * t + phase)
    arm = 0.38 * height
    leg = 0.5 * height
    segs = [(hip[0], hip[1], neck[0], neck[1]),
            (neck[0], neck[1] - 0.02 * height, neck[0], neck[1] - 0.12 * height)]
    for s in (1, -1):
        segs.append((neck[0], neck[1], neck[0] + arm * math.sin(s * a), neck[1] + arm * math.cos(s * a)))
        segs.append((hip[0], hip[1], hip[0] + leg * math.sin(-s * 0.6 * a), hip[1] + leg * math.cos(0.6 * a)))
    return segs


def render_multicopter_scene(size=(192, 192), fps=1000.0, duration=0.5, *, n_frames=None,
                             body=(18.0, 8.0), prop_radius=5.0, arm_span=(22.0, 16.0),
                             flap_hz=(84.0, 88.0, 92.0, 96.0), flap_wander_hz=4.0, blade_duty=0.25,
                             path=None, background="trees-and-building", sway_px=1.5, sway_hz=0.7,
                             people=4, person_height=None, walk_speed=None, swing_hz=1.8,
                             brightness=1.0, blur_sigma=0.0, scale=1.0, noise=1.5, supersample=2,
                             exposure=0.5, exposure_samples=2, seed=0, batch=32, out=None):
    """Render a flying quadcopter over a cluttered moving background (the vibration paper §4).

    Parameters
    ----------
    size : int or (H, W)
    fps : float
        Frame rate (the vibration paper: 1000).
    duration : float
    body : (w, h)
        Body size in px (dark).
    prop_radius : float
        Propeller radius (px).
    arm_span : (dx, dy)
        Distance between the propeller hubs, horizontally and vertically (px).
    flap_hz : 4 floats
        Flapping (brightness flicker) frequency of each 2-blade propeller, Hz (= 2 x rps).
    flap_wander_hz : float
        Each propeller's frequency wanders by up to this much (slow sinusoid, flight commands).
    blade_duty : float
        Angular fraction of a blade period each blade covers.
    path : None or path spec
        Flight path of the body centre; default: the left-right sweep with a climb of the vibration paper
        §4.1 (right and left twice in 15 s, at most ~0.25 W px/s).
    background : "trees-and-building" or "walking-persons" or "black"
        ``walking-persons`` adds more people; both have swaying trees.
    sway_px, sway_hz : float
        Tree canopy sway amplitude (px) and frequency (Hz).
    people : int
        Walking people with swinging arms in front of the background.
    person_height, walk_speed : float, optional
        Defaults 0.3 H px and 0.15 W px/s.
    swing_hz : float
        Arm/leg swing frequency (Hz).
    brightness, blur_sigma, scale, noise, supersample, exposure, exposure_samples, seed, batch, out
        As :func:`render_fan_scene`.

    Returns
    -------
    frames : ndarray (T, H, W) uint8
    truth : dict
        ``frame``, ``time_s``, ``cx``, ``cy`` (body centre), ``props`` (T, 4, 2) hub positions,
        ``flap_hz`` (T, 4), ``box`` (T, 4) ``x0, y0, x1, y1`` of body + propellers.
    params : dict
    """
    H, W = _check_size(size)
    times = _times(fps, duration, n_frames)
    T = len(times)
    if len(flap_hz) != 4:
        raise ValueError(f"flap_hz must give 4 frequencies (one per propeller); got {flap_hz!r}")
    if not (0 < float(exposure) <= 1):
        raise ValueError(f"exposure must be in (0, 1]; got {exposure}")
    rng = np.random.default_rng(seed)
    s = float(scale)
    if path is None:
        # the vibration paper §4.1: right and left twice in 15 s with a climb; at most ~0.25 W per second
        path_spec = None
        xs = (0.5 + 0.3 * np.sin(2 * np.pi * times / 7.5 + 0.4)) * W
        ys = (0.45 - 0.1 * np.sin(2 * np.pi * times / 15.0) + 0.05 * np.sin(2 * np.pi * times / 3.75)) * H
        body_path = np.stack([xs, ys], axis=1)
    else:
        path_spec = path
        body_path = _path_positions(path, ((W - 1) / 2, (H - 1) / 2), times)
    S = max(int(exposure_samples), 1)
    sub = (np.arange(S) + 0.5) / S * float(exposure) / float(fps)
    t_sub = (times[:, None] + sub[None, :]).reshape(-1)
    # body centre at sub-instants: interpolate the per-frame path
    bpx = np.interp(t_sub, times, body_path[:, 0])
    bpy = np.interp(t_sub, times, body_path[:, 1])
    offsets = np.array([[-1, -1], [1, -1], [-1, 1], [1, 1]], dtype=np.float64) * (np.asarray(arm_span) * s / 2)
    # propeller angles: integrate the wandering flap frequency (2 blades: rps = flap / 2)
    wander_phase = rng.uniform(0, 2 * np.pi, 4)
    flap_t = np.asarray(flap_hz, dtype=np.float64)[None] + flap_wander_hz * np.sin(
        2 * np.pi * 0.7 * t_sub[:, None] + wander_phase[None])
    dt = np.diff(np.concatenate([[0.0], t_sub]))
    angle = np.cumsum(2 * np.pi * (flap_t / 2.0) * dt[:, None], axis=0) + rng.uniform(0, 2 * np.pi, 4)[None]
    props = [Fan(center=(0, 0), radius=prop_radius * s, blades=2, rps=0.0, blade_duty=blade_duty, hub=0.18,
                 blade_level=40.0, hub_level=30.0) for _ in range(4)]
    # background layers
    base = _trees_and_building(rng, H, W, s) if background != "black" else np.full((H, W), 8.0)
    pad = int(math.ceil(sway_px)) + 2
    leaves, alpha = _tree_layer(rng, H + 2 * pad, W + 2 * pad, s) if background != "black" else (None, None)
    n_people = int(people) + (4 if background == "walking-persons" else 0)
    ph = 0.3 * H * s if person_height is None else float(person_height)
    vspeed = 0.15 * W if walk_speed is None else float(walk_speed)
    walkers = [(rng.uniform(0, W), rng.choice([-1, 1]) * vspeed * rng.uniform(0.6, 1.4),
                0.86 * H + rng.uniform(-0.04, 0.06) * H, ph * rng.uniform(0.85, 1.1),
                rng.uniform(0, 2 * np.pi), rng.uniform(35, 70)) for _ in range(n_people)]
    frames = out if out is not None else np.empty((T, H, W), dtype=np.uint8)
    if frames.shape != (T, H, W) or frames.dtype != np.uint8:
        raise ValueError(f"out must be uint8 of shape {(T, H, W)}; got {frames.dtype} {frames.shape}")
    noise_rng = np.random.default_rng([int(seed), 1])
    body_w, body_h = body[0] * s, body[1] * s
    for b0 in range(0, T, max(int(batch), 1)):
        b1 = min(T, b0 + max(int(batch), 1))
        scene = np.empty((b1 - b0, H, W))
        for k, t in enumerate(range(b0, b1)):
            img = base.copy()
            if leaves is not None:
                dx = sway_px * math.sin(2 * np.pi * sway_hz * times[t])
                lv = _shift_window(leaves, dx, 0.0, H, W, pad)
                al = _shift_window(alpha, dx, 0.0, H, W, pad)
                img = img * (1 - al) + lv * al
            if walkers:
                segs = []
                cov_all = np.zeros((H, W))
                val = np.zeros((H, W))
                for x0, v, ground, hgt, phase, lev in walkers:
                    x = (x0 + v * times[t]) % (W + 40) - 20
                    cov = _capsules(H, W, _person_segments(x, ground, hgt, times[t], swing_hz, phase), max(2.0, 0.07 * hgt))
                    val = np.where(cov > cov_all, lev, val)
                    cov_all = np.maximum(cov_all, cov)
                img = img * (1 - cov_all) + val * cov_all
            scene[k] = img
        # body: dark rectangle plus arms, at the frame's mid-exposure centre
        bsel = slice(b0 * S, b1 * S)
        cxs = bpx[bsel].reshape(b1 - b0, S)
        cys = bpy[bsel].reshape(b1 - b0, S)
        for k in range(b1 - b0):
            cx, cy = cxs[k].mean(), cys[k].mean()
            segs = [(cx - body_w / 2, cy, cx + body_w / 2, cy)]
            segs += [(cx, cy, cx + ox, cy + oy) for ox, oy in offsets]
            cov = np.maximum(_capsules(H, W, segs[:1], body_h), _capsules(H, W, segs[1:], max(1.5, 0.2 * body_h)))
            scene[k] = scene[k] * (1 - cov) + 25.0 * cov
        for j, p in enumerate(props):
            c = np.stack([cxs + offsets[j, 0], cys + offsets[j, 1]], axis=-1)
            box = _fan_box(p, c, H, W)
            if box[0] >= box[2] or box[1] >= box[3]:
                continue
            a = angle[bsel, j].reshape(b1 - b0, S)
            blade, hub = _fan_coverage(p, c, a, box, max(int(supersample), 1))
            sl = (slice(None), slice(box[1], box[3]), slice(box[0], box[2]))
            scene[sl] = scene[sl] * (1 - blade - hub) + p.blade_level * blade + p.hub_level * hub
        _finish(scene, brightness, blur_sigma, noise, noise_rng, frames[b0:b1])
    cx = bpx.reshape(T, S).mean(axis=1)
    cy = bpy.reshape(T, S).mean(axis=1)
    hubs = np.stack([np.stack([cx + ox, cy + oy], axis=-1) for ox, oy in offsets], axis=1)
    R = prop_radius * s
    box = np.stack([hubs[..., 0].min(1) - R, hubs[..., 1].min(1) - R, hubs[..., 0].max(1) + R, hubs[..., 1].max(1) + R], axis=1)
    truth = {"frame": np.arange(T), "time_s": times, "cx": cx, "cy": cy, "props": hubs,
             "flap_hz": flap_t.reshape(T, S, 4).mean(axis=1), "box": box}
    params = {"kind": "multicopter", "size": [H, W], "fps": float(fps), "n_frames": T, "duration": T / float(fps),
              "body": list(body), "prop_radius": prop_radius, "arm_span": list(arm_span), "flap_hz": list(flap_hz),
              "flap_wander_hz": flap_wander_hz, "blade_duty": blade_duty, "path": _jsonable(path_spec),
              "background": background, "sway_px": sway_px, "sway_hz": sway_hz, "people": people,
              "person_height": person_height, "walk_speed": walk_speed, "swing_hz": swing_hz,
              "brightness": brightness, "blur_sigma": blur_sigma, "scale": scale, "noise": noise,
              "supersample": supersample, "exposure": exposure, "exposure_samples": exposure_samples, "seed": seed}
    return frames, truth, params


# --------------------------------------------------------------------------- files
def write_scene(out_npy, render, **kwargs):
    """Render straight into ``out_npy`` (memory-mapped) and write ``.csv`` truth and ``.json`` params.

    Parameters
    ----------
    out_npy : path ending in ``.npy``
    render : callable
        :func:`render_fan_scene` or :func:`render_multicopter_scene`.
    **kwargs
        Passed to ``render``.

    Returns
    -------
    dict
        ``{"frames": path, "truth": path, "params": path, "n_frames": T, "size": [H, W]}``.
    """
    import json
    import os

    out_npy = os.fspath(out_npy)
    if not out_npy.lower().endswith(".npy"):
        raise ValueError(f"out_npy must end in .npy; got {out_npy}")
    import inspect

    defaults = {k: v.default for k, v in inspect.signature(render).parameters.items()}
    get = lambda k: kwargs.get(k, defaults.get(k))  # noqa: E731
    H, W = _check_size(get("size"))
    T = len(_times(get("fps"), get("duration"), get("n_frames")))
    d = os.path.dirname(os.path.abspath(out_npy))
    os.makedirs(d, exist_ok=True)
    mm = np.lib.format.open_memmap(out_npy, mode="w+", dtype=np.uint8, shape=(T, H, W))
    try:
        _, truth, params = render(out=mm, **kwargs)
        mm.flush()
    finally:
        del mm
    stem = os.path.splitext(out_npy)[0]
    with open(stem + ".csv", "w", encoding="utf-8") as fh:
        fh.write("frame,cx,cy\n")
        for i, x, y in zip(truth["frame"], truth["cx"], truth["cy"]):
            fh.write(f"{int(i)},{x:.3f},{y:.3f}\n")
    with open(stem + ".json", "w", encoding="utf-8") as fh:
        json.dump(params, fh, indent=2)
    return {"frames": out_npy, "truth": stem + ".csv", "params": stem + ".json", "n_frames": T, "size": [H, W]}


def _sine(amplitude_px, period_s):
    """A left-right sine path of ``amplitude_px`` pixels (``None`` for no motion)."""
    if not amplitude_px:
        return None
    return {"kind": "sine", "amplitude": (float(amplitude_px), 0.0), "period_s": float(period_s)}


def write_fan_scene(out_npy, *, size=(128, 128), fps=2000.0, duration=0.3, frames=None, seed=0, brightness=1.0,
                    blur=0.0, scale=1.0, noise=None, rps=37.0, blades=3, radius=None, tilt=0.0, axis=90.0,
                    distractors=(44.0, 26.0), background="black", background_motion=0.0, fan_motion=0.0,
                    motion_period=1.5):
    """Write the fan scene of the vibration paper §3 (:func:`fan_scene_defaults` laid out) to ``out_npy``.

    Parameters
    ----------
    out_npy : path ending in ``.npy``
        Frames ``(T, H, W)`` uint8; ``.csv`` truth and ``.json`` parameters beside it.
    size : int or (H, W)
    fps, duration, frames
        Frame rate, seconds, or a number of frames (overrides ``duration``).
    seed, brightness, blur, scale, noise
        :func:`render_fan_scene`'s ``seed``, ``brightness``, ``blur_sigma``, ``scale``, ``noise``
        (``None``: its default).
    rps, blades, radius, tilt, axis
        The target: revolutions per second, blades, radius in px (default 9 % of the frame, for
        every fan), tilt to the image plane and orientation of the tilt axis in degrees.
    distractors : sequence of float
        Revolutions per second of the distractor fans left and right (at most 2; empty for none).
    background : {"black", "texture", "wallpaper"}
    background_motion, fan_motion : float
        Left-right sine motions of the background / the target, px, of period ``motion_period`` s.

    Returns
    -------
    dict
        :func:`write_scene`'s answer.
    """
    if blades < 1:
        raise ValueError(f"blades must be >= 1; got {blades}")
    if not 0 <= tilt <= 90:
        raise ValueError(f"tilt must be within 0..90 degrees; got {tilt}")
    if fps <= 0:
        raise ValueError(f"fps must be > 0; got {fps}")
    if len(distractors) > 2:
        raise ValueError(f"distractors takes at most 2 fans (left, right); got {len(distractors)}")
    fans = fan_scene_defaults(size)
    target = fans[0]
    target.rps, target.blades, target.tilt_deg, target.axis_deg = rps, blades, tilt, axis
    if radius is not None:
        if radius <= 0:
            raise ValueError(f"radius must be > 0 px; got {radius}")
        for fan in fans:
            fan.radius = radius
    if fan_motion:
        target.path = _sine(fan_motion, motion_period)
    others = []
    for r, fan in zip(distractors, fans[1:]):
        fan.rps, fan.blades = r, blades
        others.append(fan)
    kw = dict(size=size, fps=fps, duration=duration, n_frames=frames, fans=[target, *others], background=background,
              brightness=brightness, blur_sigma=blur, scale=scale, seed=seed)
    if background_motion:
        kw["background_motion"] = _sine(background_motion, motion_period)
    if noise is not None:
        kw["noise"] = noise
    return write_scene(out_npy, render_fan_scene, **kw)


def write_multicopter_scene(out_npy, *, size=(192, 192), fps=1000.0, duration=0.5, frames=None, seed=0,
                            brightness=1.0, blur=0.0, scale=1.0, noise=None, background="trees-and-building",
                            people=4, flap_hz=(84.0, 88.0, 92.0, 96.0), prop_radius=5.0):
    """Write the flying quadcopter of the vibration paper §4 to ``out_npy`` (see :func:`write_fan_scene`).

    ``background`` is ``"trees-and-building"``, ``"walking-persons"`` or ``"black"``; ``people``
    walking people; ``flap_hz`` the 4 propellers' flapping frequencies (Hz); ``prop_radius`` px.
    Returns :func:`write_scene`'s answer.
    """
    if len(flap_hz) != 4:
        raise ValueError(f"flap_hz needs 4 frequencies (one per propeller); got {len(flap_hz)}")
    if fps <= 0:
        raise ValueError(f"fps must be > 0; got {fps}")
    kw = dict(size=size, fps=fps, duration=duration, n_frames=frames, background=background, people=people,
              flap_hz=tuple(flap_hz), prop_radius=prop_radius, brightness=brightness, blur_sigma=blur, scale=scale,
              seed=seed)
    if noise is not None:
        kw["noise"] = noise
    return write_scene(out_npy, render_multicopter_scene, **kw)
