"""Fusion tracking by template matching (docs/method.md §2) and its baselines.

* :mod:`.trackers` — :class:`TemplateTracker`, :class:`FusionTracker`, :func:`fusion_weights`;
* :mod:`.baselines` — VPF, MIL, CamShift, OpenCV trackers behind :func:`make_tracker`;
* :mod:`.alignment` — map streams resampled onto the video's frames (:class:`AlignedStream`);
* :mod:`.run` — :func:`track_streams`, the loop over a recording;
* :mod:`.folder` — :func:`track_to_folder` writes what ``vibrotrack track`` writes;
* :mod:`.metrics`, :mod:`.figures` — measures against ground truth and their plots.
"""

from vibrotrack.pipeline.lazy import lazy_exports

_LAZY = {  # name -> the submodule that defines it
    **dict.fromkeys(["TemplateTracker", "FusionTracker", "fusion_weights"], ".trackers"),
    **dict.fromkeys(["make_tracker", "available_trackers", "VisibleParticleFilter"], ".baselines"),
    **dict.fromkeys(["AlignedStream"], ".alignment"),
    **dict.fromkeys(["box_metrics"], ".metrics"),
    **dict.fromkeys(["track_streams"], ".run"),
    **dict.fromkeys(["track_to_folder", "TrackResult", "TRACK_PARAMETERS"], ".folder"),
}

__all__ = sorted(_LAZY)

__getattr__, __dir__ = lazy_exports(__name__, _LAZY)
