"""What the experiments are measured against and with: the papers' numbers, the feature's
parameters and the sizes of one run.

The papers are "Pixel-Level and Robust Vibration Source Sensing in High-Frame-Rate Video Analysis"
(the vibration paper: §3 fan sweeps, §4 multicopter flights) and "Visual Object Tracking by Fusion of
Audio Imaging in Template Matching Framework" (the fusion paper: Tables 3-4). ``docs/method.md``
restates both methods; ``docs/experiments.md`` describes the experiments.
"""

from __future__ import annotations

from dataclasses import dataclass

from vibrotrack.pipeline.errors import InputError

__all__ = ["PAPER", "FAN_PARAMS", "MC_PARAMS", "FILTER_ORDER", "Config", "make_config"]

#: What the papers report: the only numbers of the report that are not measured.
PAPER = {
    "brightness": {"ratio": (0.8, 1.1), "text": "ratio 80-110 %; diameter = the fan's size (except saturated images)"},
    "defocus": {"ratio": (0.7, 0.8), "text": "ratio 70-80 %; diameter = the fan's in focus, grows with blur"},
    "scale": {"ratio": (0.8, 0.8), "text": "ratio around 80 %; diameter follows the fan's apparent size"},
    "orientation": {"ratio": (0.85, 0.85), "text": "ratio around 85 % at 0-90 deg; minor axis follows the fan"},
    "rotation": {"band_rps": (33, 41), "band_hz": (99, 123),
                 "text": "centre fan extracted only at 33-41 rps (99-123 Hz flicker), f0 = 110 +- 10 Hz"},
    "moving-fan": {"ratio": (0.9, 0.9), "text": "ratio around 90 %; count dips when the fan moves fast"},
    "moving-background": {"ratio": (0.9, 0.9), "text": "ratio around 90 %; wallpaper edges not extracted"},
    "multicopter-trees": {
        "count": (7, 75), "max_dev_px": 7,
        "times_s": [0, 3, 6, 9, 12, 15],
        "truth": [(447, 104), (308, 101), (432, 162), (267, 159), (361, 200), (305, 247)],
        "detected": [(445, 105), (313, 106), (434, 163), (266, 162), (356, 200), (312, 247)],
        "text": "centroid within a few px of the red body; 7-75 px extracted; KCF, TLD, MedianFlow, Boosting, "
                "MIL lose the 32x24 target"},
    "multicopter-people": {
        "count": (5, 138), "max_dev_px": 7,
        "times_s": [0, 3, 6, 9, 12, 15],
        "truth": [(51, 199), (345, 208), (114, 128), (268, 245), (295, 205), (54, 262)],
        "detected": [(47, 200), (343, 209), (114, 124), (262, 246), (291, 208), (61, 265)],
        "text": "centroid within ~7 px; 5-138 px extracted; the appearance trackers are almost unable to track"},
    "av": {
        "sequences": ["av-drone", "av-speaker", "av-motorbike"],
        "rspev": {"fusion": [13.24, 18.12, 35.14, 22.17], "vtm": [52.92, 115.77, 135.97, 101.53],
                  "vpf": [45.90, 62.40, 82.40, 63.57], "cgf": [61.84, 83.53, 93.61, 79.66]},
        "fmv": {"fusion": [0.81, 0.78, 0.66, 0.75], "vtm": [0.20, 0.13, 0.10, 0.14],
                "vpf": [0.32, 0.23, 0.19, 0.25], "cgf": [0.22, 0.19, 0.13, 0.18]},
        "weights": {"av-drone": (100, 0.095, 0.905), "av-speaker": (48, 0.36, 0.64)},
    },
}

#: Feature parameters of the fans (docs/method.md §1; the vibration paper §3).
FAN_PARAMS = dict(fps=2000.0, f0=110.0, half_width=10.0, t0=0.009, dtf=0.036, theta1=30.0, theta2=0.5)
#: Feature parameters of the multicopter (the vibration paper §4); ``t0=None`` is one cycle, ``1/f0``.
MC_PARAMS = dict(fps=1000.0, f0=80.0, half_width=20.0, t0=None, dtf=0.044, theta1=20.0, theta2=0.5)
#: Butterworth order of the localiser (2 sections: 4 poles; the paper's "p = 4").
FILTER_ORDER = 2


@dataclass
class Config:
    """Sizes, durations and sweep values of one run (see :func:`make_config`).

    Attributes
    ----------
    name : str
        ``full``, ``quick``, ``tiny`` or a caller's own.
    fan_size : int
        Side of the square fan frames (px); lengths given for 256 px scale with it (:meth:`scaled`).
    fan_duration, moving_duration : float
        Seconds rendered per sweep setting, and for each moving scene (§3.6-3.7).
    mc_size : int
        Side of the square multicopter frames (px).
    mc_duration : float
        Seconds of multicopter flight (§4).
    apertures, blurs, focals, angles, rps : tuple
        Sweep values: aperture F-numbers (§3.1), defocus sigmas at 256 px (§3.2), focal lengths in mm
        (§3.3), tilts in degrees (§3.4) and centre-fan speeds in revolutions per second (§3.5).
    n_maps : int
        Frames after the warm-up whose maps are averaged per sweep setting.
    series_step_s : float
        Time between the measured frames of a moving scene (s).
    tracker_fps : float
        Rate at which the trackers of §4 are stepped (frames per second).
    av_quick : bool
        Render the audio-visual sequences in their short, small form.
    av_frames : int or None
        Track at most this many frames of each audio-visual sequence (``None``: all).
    av_duration : float or None
        Seconds of each audio-visual sequence (``None``: the synthesiser's default).
    av_sequences : tuple of str
        Which audio-visual sequences to run.
    n_panels : int
        Settings or frames shown in the map panels of a figure.
    fusion_variants : bool
        Also evaluate the alternative fusion rules on the recorded per-modality estimates.
    goal_seeds : tuple of int
        Seeds of the sequences of the fusion-goals experiment (adaptive fusion against its inputs).
    goal_analogues : tuple of str
        Audio-visual analogues it tracks.
    goal_analogue_quick : bool
        Track the analogues in their short 320 x 240 form (``make_av_sequence(quick=True)``) rather
        than the 640 x 480, 150-frame form of the ``av`` experiment, whose mean the paper's numbers
        are compared with.
    goal_conditions : tuple of str
        Stress conditions it tracks (:data:`vibrotrack.pipeline.synth.stress.CONDITIONS`).
    goal_stress_size : (int, int)
        Video size ``(W, H)`` of its stress sequences.
    goal_stress_duration : float
        Seconds of each stress sequence.
    goal_stress_maps : {"beamformed", "psf"}
        Acoustic maps of the stress sequences: beamformed from simulated array signals, or Gaussian
        lobes (fast, for tests).
    chunk : int
        Frames per chunk through the feature.
    seed : int
        Random seed of the synthetic scenes.
    """

    name: str = "full"
    fan_size: int = 256
    fan_duration: float = 0.2
    moving_duration: float = 1.5
    mc_size: int = 256
    mc_duration: float = 4.0
    apertures: tuple = (2.0, 2.8, 4.0, 5.6, 8.0, 10.0, 14.0)
    blurs: tuple = (0.0, 1.0, 2.0, 3.0, 4.0, 6.0)
    focals: tuple = (20, 35, 50, 70, 90, 120, 160)
    angles: tuple = tuple(range(0, 91, 5))
    rps: tuple = tuple(range(26, 45))
    n_maps: int = 6
    series_step_s: float = 0.005
    tracker_fps: float = 50.0
    av_quick: bool = False
    av_frames: int | None = None
    av_duration: float | None = None
    av_sequences: tuple = ("av-drone", "av-speaker", "av-motorbike")
    n_panels: int = 5
    fusion_variants: bool = True
    goal_seeds: tuple = (0, 1, 2)
    goal_analogues: tuple = ("av-drone", "av-speaker", "av-motorbike")
    goal_analogue_quick: bool = False
    goal_conditions: tuple = ("pauses", "second-source", "crossing", "occlusion", "decoy", "approach", "calibration")
    goal_stress_size: tuple = (320, 240)
    goal_stress_duration: float = 2.0
    goal_stress_maps: str = "beamformed"
    chunk: int = 256
    seed: int = 0

    def scaled(self, px):
        """A length given for a 256-pixel frame, at this run's fan frame size.

        Parameters
        ----------
        px : float

        Returns
        -------
        float
        """
        return px * self.fan_size / 256.0


def make_config(preset="full"):
    """The configuration of a named preset.

    Parameters
    ----------
    preset : {"full", "quick", "tiny"}
        ``full``: the committed report; ``quick``: smaller frames and shorter scenes (under 10 minutes
        on 2 cores); ``tiny``: seconds-long, for tests.

    Returns
    -------
    Config

    Raises
    ------
    InputError
        An unknown preset.
    """
    if preset == "full":
        return Config()
    if preset == "quick":
        return Config(name="quick", fan_size=128, fan_duration=0.15, moving_duration=1.0, mc_size=160, mc_duration=1.5,
                      angles=tuple(range(0, 91, 10)), n_maps=4, series_step_s=0.01, tracker_fps=25.0, av_quick=True,
                      goal_analogue_quick=True)
    if preset == "tiny":
        return Config(name="tiny", fan_size=48, fan_duration=0.115, moving_duration=0.14, mc_size=96, mc_duration=0.2,
                      apertures=(2.0, 8.0), blurs=(0.0, 2.0), focals=(60, 160), angles=(0, 60), rps=(30, 37),
                      n_maps=2, series_step_s=0.01, tracker_fps=50.0, av_quick=True, av_frames=8,
                      av_duration=0.7, n_panels=2, fusion_variants=True, chunk=64, goal_seeds=(0,),
                      goal_analogues=(), goal_conditions=("pauses", "crossing"), goal_stress_size=(160, 120),
                      goal_stress_duration=0.75, goal_stress_maps="psf")
    raise InputError(f"unknown configuration {preset!r}; choose full, quick or tiny")
