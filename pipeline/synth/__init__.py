"""Synthetic scenes with known truth.

* :mod:`.hfr` — high-frame-rate fan and multicopter scenes (the vibration paper §3, §4):
  :func:`write_fan_scene`, :func:`write_multicopter_scene`;
* :mod:`.av` — audio-visual sequences (the fusion paper's three kinds): :func:`make_av_sequence`.
"""

from vibrotrack.pipeline.lazy import lazy_exports

_LAZY = {
    "Fan": ".hfr",
    "render_fan_scene": ".hfr",
    "render_multicopter_scene": ".hfr",
    "write_scene": ".hfr",
    "write_fan_scene": ".hfr",
    "write_multicopter_scene": ".hfr",
    "make_av_sequence": ".av",
}

__all__ = sorted(_LAZY)

__getattr__, __dir__ = lazy_exports(__name__, _LAZY)
