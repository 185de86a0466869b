"""Synthetic scenes with known truth.

* :mod:`.hfr` — high-frame-rate fan and multicopter scenes (the vibration paper §3, §4):
  :func:`write_fan_scene`, :func:`write_multicopter_scene`;
* :mod:`.av` — audio-visual sequences (the fusion paper's three kinds): :func:`make_av_sequence`.
"""

from vibrotrack.pipeline.lazy import lazy_exports

_LAZY = {  # name -> the submodule that defines it
    **dict.fromkeys(["Fan", "render_fan_scene", "render_multicopter_scene", "write_scene", "write_fan_scene",
                     "write_multicopter_scene"], ".hfr"),
    **dict.fromkeys(["make_av_sequence"], ".av"),
}

__all__ = sorted(_LAZY)

__getattr__, __dir__ = lazy_exports(__name__, _LAZY)
