"""Compile, once, the Taichi kernels that the commands' defaults use: what ``vibrotrack warmup`` runs.

Taichi compiles a kernel the first time it is called with a new combination of argument dtypes,
array dimensions and compile-time parameters (the vibration feature's section count and windows,
the correlation matcher's transform sizes and channel count...), never per array shape, and keeps
the binary in its offline cache on disk, so the next process loads it in a fraction of the time.
:func:`warm_up` makes those first calls on small arrays, one step per kernel group:

* ``demo``: the vibration feature of ``vibrotrack demo`` (uint8 frames, the demo's band and windows);
* ``locate``: the vibration feature for uint8, uint16 and float32 frames (the dtypes sources hand
  ``vibrotrack locate``) with locate's default order and windows for a frame rate and ``f0``
  (default the demo's 2000 fps and 110 Hz; the windows are compiled in, so give your recording's);
* ``track``: the correlation matcher of ``vibrotrack track`` for gray and RGB frames, uint8 and
  float32, at one frame and template size (default 640x480 and 40x32; the transform sizes are
  compiled in), over the whole frame and over the adaptive rule's search window;
* ``acoustic``: the beamformer with ``vibrotrack acoustic``'s defaults, for every launch size a
  recording can end with.

>>> warm_up(only=["demo"])                      # doctest: +SKIP
[('demo: vibration feature, uint8, 2 sections, n0 = 18, nf = 72', 9.3)]

The binaries reach the cache when the process exits normally.
"""

from __future__ import annotations

import functools
import time

import numpy as np

from vibrotrack.pipeline.errors import InputError

__all__ = ["WARMUP_STEPS", "warm_up", "warmup_plan"]

#: Step names :func:`warm_up` accepts in ``only``, in the order it runs them.
WARMUP_STEPS = ("demo", "locate", "track", "acoustic")

#: The frame dtypes sources hand the vibration localiser (video and gray images: uint8; 16-bit images
#: and raw recordings: uint16; colour as luminance and float arrays: float32).
LOCATE_DTYPES = (np.uint8, np.uint16, np.float32)
#: The frame dtypes the tracker's modalities come in (video: uint8; acoustic and vibration maps: float32).
TRACK_DTYPES = (np.uint8, np.float32)
#: ``(width, height)`` of the frames and of the template the ``track`` step compiles for by default.
TRACK_FRAME_SIZE = (640, 480)
TRACK_TEMPLATE_SIZE = (40, 32)
#: Frame rate and ``f0`` the ``locate`` step compiles the windows for by default (the demo scene's).
LOCATE_DEFAULTS = {"fps": 2000.0, "f0": 110.0}


def _vibration_step(loc, dtype):
    """Run ``loc``'s feature on a few small frames of ``dtype`` (every kernel it launches)."""
    loc.compile_kernels(dtype)


def _vibration_label(what, loc, dtype):
    return (f"{what}: vibration feature, {np.dtype(dtype).name}, {len(loc.sos)} sections, "
            f"n0 = {loc.n0}, nf = {loc.nf}")


def _track_step(frame_size, template_size, channels, dtype):
    """Track two frames of textured noise with the default template tracker, and correlate the
    adaptive rule's search window (its own transform size) once."""
    from vibrotrack.pipeline.fusion.adaptive import AdaptiveParameters, search_window
    from vibrotrack.pipeline.fusion.trackers import TemplateTracker

    (W, H), (w, h) = frame_size, template_size
    rng = np.random.default_rng(0)
    shape = (2, H, W) if channels == 1 else (2, H, W, 3)
    frames = rng.integers(0, 256, size=shape).astype(dtype)
    tracker = TemplateTracker(frames[0], ((W - w) // 2, (H - h) // 2, w, h))
    tracker.start(frames[0])
    tracker.step(frames[1])
    sh, sw = tracker.surface_shape
    tracker.match(frames[1], search_window((sh, sw), (h, w), sw / 2, sh / 2, AdaptiveParameters().search_boxes))


def _acoustic_step():
    """Beamform with ``vibrotrack acoustic``'s defaults: full launches and every shorter last one."""
    from vibrotrack import kernels

    rng = np.random.default_rng(0)
    mics = np.c_[rng.uniform(-0.5, 0.5, (8, 2)), np.zeros(8)]
    grid = np.c_[rng.uniform(-1, 1, (6, 2)), np.full(6, 3.0)]
    frame = 64
    bf = kernels.Beamformer(mics, grid, 12288.0, frame)
    t = 1
    while t <= bf.chunk:  # a launch of t frames compiles the variant for the next power of two
        bf.process(rng.standard_normal((t * frame, len(mics))).astype(np.float32))
        t *= 2


def warmup_plan(only=None, *, locate=None, track_frame_size=TRACK_FRAME_SIZE,
                track_template_size=TRACK_TEMPLATE_SIZE):
    """The kernel groups :func:`warm_up` compiles, as ``[(name, callable), ...]`` (nothing run yet).

    Parameters are those of :func:`warm_up`.
    """
    from vibrotrack.pipeline.vibration.demo import DEMO_FPS, DEMO_LOCATE
    from vibrotrack.pipeline.vibration.localizer import VibrationLocalizer

    if only is None:
        only = WARMUP_STEPS
    elif isinstance(only, str):
        only = [s.strip() for s in only.split(",") if s.strip()]
    unknown = [s for s in only if s not in WARMUP_STEPS]
    if unknown or not only:
        raise InputError(f"only must name steps among {', '.join(WARMUP_STEPS)}; got {', '.join(only) or 'none'}")
    for name, size in (("track_frame_size", track_frame_size), ("track_template_size", track_template_size)):
        if len(size) != 2 or any(int(v) != v or v < 2 for v in size):
            raise InputError(f"{name} must be (width, height), whole numbers >= 2; got {size!r}")
    (W, H), (w, h) = track_frame_size, track_template_size
    if w > W or h > H:
        raise InputError(f"the template ({w}x{h}) must fit in the frame ({W}x{H})")
    plan = []
    # each step's callable binds its own localiser and dtype (a closure would see the last ones)
    if "demo" in only:
        demo = VibrationLocalizer(DEMO_FPS, **DEMO_LOCATE)
        plan.append((_vibration_label("demo", demo, np.uint8), functools.partial(_vibration_step, demo, np.uint8)))
    if "locate" in only:
        params = {**LOCATE_DEFAULTS, **(locate or {})}
        params.setdefault("half_width", params["f0"] / 10.0)  # the band's width is not compiled in
        loc = VibrationLocalizer(**params)
        for dt in LOCATE_DTYPES:
            plan.append((_vibration_label(f"locate at {loc.fps:g} fps, f0 = {loc.f0:g} Hz", loc, dt),
                         functools.partial(_vibration_step, loc, dt)))
    if "track" in only:
        for channels in (1, 3):
            for dt in TRACK_DTYPES:
                name = (f"track: correlation, {'gray' if channels == 1 else 'RGB'} {np.dtype(dt).name}, "
                        f"frames {W}x{H}, template {w}x{h}")
                plan.append((name, functools.partial(_track_step, (W, H), (w, h), channels, dt)))
    if "acoustic" in only:
        plan.append(("acoustic: beamformer, classic steering, diagonal removed", _acoustic_step))
    return plan


def warm_up(arch=None, only=None, progress=True, *, locate=None, track_frame_size=TRACK_FRAME_SIZE,
            track_template_size=TRACK_TEMPLATE_SIZE, on_step=None):
    """Compile the kernels the commands' defaults use, so that their first result comes without delay.

    Parameters
    ----------
    arch : str, optional
        Taichi backend (default ``$VIBROTRACK_ARCH`` or ``cpu``); the binaries are per arch.
    only : iterable of str or str, optional
        Steps among :data:`WARMUP_STEPS` (a comma-separated string is split); default all.
    progress : bool
        tqdm bar on stderr, one step per kernel group.
    locate : dict, optional
        :class:`~vibrotrack.pipeline.vibration.localizer.VibrationLocalizer` parameters of the
        ``locate`` step (``fps``, ``f0``, ``half_width``, ``order``, ``t0``, ``dtf``); default
        :data:`LOCATE_DEFAULTS` and locate's defaults.
    track_frame_size, track_template_size : (width, height)
        Geometry of the ``track`` step.
    on_step : callable, optional
        ``on_step(name, seconds)`` after each kernel group.

    Returns
    -------
    list of (str, float)
        Each kernel group's name and the seconds its first calls took (compiling, or loading from
        the cache when it was compiled before).

    Raises
    ------
    InputError
        An unknown step or bad parameters (before anything is compiled).
    """
    from vibrotrack import kernels

    plan = warmup_plan(only, locate=locate, track_frame_size=track_frame_size,
                       track_template_size=track_template_size)
    kernels.init(arch)
    bar = None
    if progress:
        from tqdm import tqdm

        bar = tqdm(total=len(plan), unit="group", desc="warmup", leave=False, dynamic_ncols=True)
    done = []
    try:
        for name, run in plan:
            if bar is not None:
                bar.set_postfix_str(name.split(":")[0])
            t = time.perf_counter()
            run()
            kernels.sync()
            done.append((name, time.perf_counter() - t))
            if on_step is not None:
                on_step(*done[-1])
            if bar is not None:
                bar.update(1)
    finally:
        if bar is not None:
            bar.close()
    return done
