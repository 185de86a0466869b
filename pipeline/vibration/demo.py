"""The whole vibration-localisation job on a built-in synthetic scene: what ``vibrotrack demo`` runs.

The scene is ``size`` x ``size`` pixels at 2000 fps (the vibration paper §3.1, §3.6): a 3-blade fan
at 37 rps (111 Hz flicker) moving left and right over a wallpaper of blade shapes, with distractor
fans at 44 and 26 rps. :func:`demo_to_folder` renders it, locates the fan with f0 = 110 +- 10 Hz
(:func:`~vibrotrack.pipeline.vibration.folder.locate_to_folder`) and measures how close the track
is to the truth.
"""

from __future__ import annotations

import json
import os
import time
from dataclasses import dataclass

import numpy as np

from vibrotrack.pipeline.errors import InputError

__all__ = ["DemoResult", "demo_to_folder"]

#: Frame rate of the demo scene, frames per second.
DEMO_FPS = 2000.0
#: The localiser's parameters for the demo scene: the fan's 111 Hz flicker, short windows.
DEMO_LOCATE = {"f0": 110.0, "half_width": 10.0, "t0": 0.009, "dtf": 0.036, "theta1": 30.0, "theta2": 0.5}
#: The scene files :func:`demo_to_folder` writes beside the localisation's.
DEMO_SCENE_FILES = ("scene.npy", "scene.csv", "scene.json")


@dataclass
class DemoResult:
    """What :func:`demo_to_folder` wrote and measured.

    Attributes
    ----------
    out : str
    scene : dict
        :func:`~vibrotrack.pipeline.synth.hfr.write_scene`'s answer (paths, ``n_frames``, ``size``).
    locate : LocateResult
    render_s : float
        Seconds spent rendering the scene.
    prepare_s : float
        Seconds spent, while the scene rendered, loading or compiling the localiser's kernels and
        importing what the figures need (in this process; the scene renders in another).
    median_error_px : float or None
        Median distance of the detected centroid to the true centre (``None``: no detection).
    frames_on_distractor : int
        Frames whose detection box covers a distractor fan's centre.
    """

    out: str
    scene: dict
    locate: object
    render_s: float
    prepare_s: float
    median_error_px: float | None
    frames_on_distractor: int

    @property
    def summary(self):
        return self.locate.summary


def _frames_on(tab, det, centers):
    """Detections whose inclusive box holds any of ``centers`` (x, y), counted per centre and summed."""
    n = 0
    for cx, cy in centers:
        inside = det & (tab["x0"] <= cx) & (tab["x1"] >= cx) & (tab["y0"] <= cy) & (tab["y1"] >= cy)
        n += int(inside.sum())
    return n


def _prepare_locate():
    """Load or compile the demo localiser's kernels for the scene's uint8 frames (as ``vibrotrack
    warmup --only demo``) and import the figures' matplotlib, in Taichi's thread."""
    from vibrotrack.pipeline.vibration.figures import _plt
    from vibrotrack.pipeline.vibration.localizer import VibrationLocalizer

    VibrationLocalizer(DEMO_FPS, **DEMO_LOCATE).compile_kernels(np.uint8)
    _plt()


def demo_to_folder(out="vibrotrack-demo", size=192, duration=0.5, video=True, arch=None):
    """Render the demo scene, locate the fan and write everything to ``out``.

    Parameters
    ----------
    out : str or path
        Output folder: ``scene.npy`` (+ ``.csv`` truth, ``.json``), ``track.csv``, ``summary.json``
        (with a ``demo`` section), the figures and, with ``video``, ``overlay.mp4``.
    size : int
        Frame side in pixels, >= 64.
    duration : float
        Seconds of 2000 fps video, > 0.1 (the windows need ~0.06 s to fill).
    video : bool
    arch : str, optional
        Taichi backend.

    Returns
    -------
    DemoResult
    """
    from vibrotrack import kernels
    from vibrotrack.pipeline.io.outputs import OutputFolder, read_track, write_summary
    from vibrotrack.pipeline.synth.hfr import fan_scene_defaults
    from vibrotrack.pipeline.synth.render_process import start_fan_scene
    from vibrotrack.pipeline.vibration.folder import LOCATE_OUTPUTS, locate_to_folder

    if size < 64:
        raise InputError(f"size must be >= 64 pixels; got {size}")
    if not duration > 0.1:
        raise InputError(f"duration must be > 0.1 s (the windows need ~0.06 s to fill); got {duration}")
    out = os.fspath(out)
    kernels.init(arch)
    with OutputFolder(out, LOCATE_OUTPUTS + DEMO_SCENE_FILES) as folder:
        fans = fan_scene_defaults((size, size))
        fans[0].path = {"kind": "sine", "amplitude": (0.12 * size, 0.0), "period_s": 1.0}
        # the scene renders in a child process while this one loads or compiles the kernels and
        # imports matplotlib (render_process says why not a thread)
        with start_fan_scene(folder.path("scene.npy"), fans, size=[size, size], fps=DEMO_FPS, duration=duration,
                             background="wallpaper", background_level=60.0, seed=0) as rendering:
            t0 = time.perf_counter()
            _prepare_locate()
            prepare_s = time.perf_counter() - t0
            scene = rendering.result()
        render_s = scene.pop("render_s")
        truth_tab = np.genfromtxt(scene["truth"], delimiter=",", names=True)
        truth = {"time_s": truth_tab["frame"] / DEMO_FPS, "cx": truth_tab["cx"], "cy": truth_tab["cy"]}
        located = locate_to_folder(scene["frames"], out, **DEMO_LOCATE, figures=True, video=video, truth=truth,
                                   title="demo: 37 rps fan, f0 = 110 +- 10 Hz", progress=False, arch=arch,
                                   folder=folder)
        tab = read_track(folder.path("track.csv"))  # the centroids as written (3 decimals)
        det = tab["valid"] & (tab["count"] > 0)
        err = np.hypot(tab["cx"][det] - truth["cx"][det], tab["cy"][det] - truth["cy"][det])
        on_distractor = _frames_on(tab, det, [fans[1].center, fans[2].center])
        median = float(np.median(err)) if err.size else None
        located.summary["demo"] = {"render_s": render_s, "prepare_s": prepare_s, "median_error_px": median,
                                   "frames_with_box_over_a_distractor": on_distractor}
        write_summary(folder.path("summary.json"), located.summary)
        folder.commit()
    with open(located.paths["summary"], encoding="utf-8") as fh:
        located.summary = json.load(fh)  # the paths as committed
    scene = {k: (folder.final(os.path.basename(v)) if k in ("frames", "truth", "params") else v)
             for k, v in scene.items()}
    return DemoResult(out, scene, located, render_s, prepare_s, median, on_distractor)
