"""vibrotrack.pipeline: trackers, sources, outputs, metrics, figures and the command line.

Names are loaded on first access, so ``import vibrotrack.pipeline`` is cheap and starts no Taichi.
"""

from .lazy import lazy_exports
from .errors import InputError  # noqa: F401

# name -> submodule (PEP 562 lazy loading)
_LAZY = {
    # vibration localisation
    "VibrationLocalizer": ".vibration.localizer",
    "locate_to_folder": ".vibration.folder",
    "LocateResult": ".vibration.folder",
    # frame sources: videos, image folders, arrays, Photron MRAW, Phantom cine
    "open_source": ".io.sources",
    "Source": ".io.sources",
    "MrawSource": ".io.sources",
    "CineSource": ".io.sources",
    # template-matching fusion tracking
    "TemplateTracker": ".fusion.trackers",
    "FusionTracker": ".fusion.trackers",
    "AdaptiveParameters": ".fusion.adaptive",
    "fusion_weights": ".fusion.trackers",
    "make_tracker": ".fusion.baselines",
    "available_trackers": ".fusion.baselines",
    "VisibleParticleFilter": ".fusion.baselines",
    "load_maps": ".io.maps",
    "AlignedStream": ".fusion.alignment",
    "track_to_folder": ".fusion.folder",
    "TrackResult": ".fusion.folder",
    # scale-out on Dask (batches of recordings, tiles of one recording)
    "run_batch": ".scaleout.batch",
    "locate_recording": ".scaleout.batch",
    "track_recording": ".scaleout.batch",
    "dask_client": ".scaleout.workers",
    "local_cluster": ".scaleout.workers",
    "worker_init": ".scaleout.workers",
    "tiled_feature": ".scaleout.tiling",
    "locate_tiled": ".scaleout.tiling",
    "surfaces_parallel": ".scaleout.tiling",
    "track_parallel": ".scaleout.tiling",
    # metrics
    "box_metrics": ".fusion.metrics",
    # acoustic images and synthetic audio-visual sequences
    "PinholeCamera": ".acoustic.imaging",
    "focus_grid": ".acoustic.imaging",
    "acoustic_maps": ".acoustic.imaging",
    "read_signals": ".acoustic.imaging",
    "read_geometry": ".acoustic.imaging",
    "acoustic_to_folder": ".acoustic.folder",
    "AcousticResult": ".acoustic.folder",
    "make_av_sequence": ".synth.av",
    "make_stress_sequence": ".synth.stress",
    "read_boxes": ".io.boxes",
    "write_boxes": ".io.boxes",
    # compiling the kernels ahead of the first run
    "warm_up": ".warmup",
}

__all__ = sorted(["InputError", *_LAZY])


__getattr__ = lazy_exports(__name__, _LAZY)[0]


def __dir__():
    return __all__
