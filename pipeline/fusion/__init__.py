"""Fusion tracking by template matching (docs/method.md §2) and its baselines.

* :mod:`.trackers` — :class:`TemplateTracker`, :class:`FusionTracker`, :func:`fusion_weights`;
* :mod:`.baselines` — VPF, MIL, CamShift, OpenCV trackers behind :func:`make_tracker`;
* :mod:`.alignment` — map streams resampled onto the video's frames (:class:`AlignedStream`);
* :mod:`.run` — :func:`track_streams`, the loop over a recording;
* :mod:`.folder` — :func:`track_to_folder` writes what ``vibrotrack track`` writes;
* :mod:`.metrics`, :mod:`.figures` — measures against ground truth and their plots.
"""

from vibrotrack.pipeline.lazy import lazy_exports

_LAZY = {
    "TemplateTracker": ".trackers",
    "FusionTracker": ".trackers",
    "fusion_weights": ".trackers",
    "make_tracker": ".baselines",
    "available_trackers": ".baselines",
    "VisibleParticleFilter": ".baselines",
    "AlignedStream": ".alignment",
    "box_metrics": ".metrics",
    "track_streams": ".run",
    "track_to_folder": ".folder",
    "TrackResult": ".folder",
    "TRACK_PARAMETERS": ".folder",
}

__all__ = sorted(_LAZY)

__getattr__, __dir__ = lazy_exports(__name__, _LAZY)
