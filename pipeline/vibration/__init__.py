"""Vibration localisation (docs/method.md §1): the localiser, its output folder, its figures.

* :mod:`.localizer` — :class:`VibrationLocalizer` streams a source through the kernels;
* :mod:`.folder` — :func:`locate_to_folder` writes what ``vibrotrack locate`` writes;
* :mod:`.demo` — :func:`demo_to_folder`, the built-in synthetic fan scene located end to end;
* :mod:`.figures` — map panels, time series, trajectory, overlay video.
"""

from vibrotrack.pipeline.lazy import lazy_exports

_LAZY = {  # name -> the submodule that defines it
    **dict.fromkeys(["VibrationLocalizer", "LocalizationResult", "SourceBroke"], ".localizer"),
    **dict.fromkeys(["locate_to_folder", "LocateResult", "LOCATE_PARAMETERS"], ".folder"),
    **dict.fromkeys(["demo_to_folder", "DemoResult"], ".demo"),
}

__all__ = sorted(_LAZY)

__getattr__, __dir__ = lazy_exports(__name__, _LAZY)
