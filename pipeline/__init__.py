"""vibrotrack.pipeline: trackers, sources, outputs, metrics, figures and the command line.

Names are loaded on first access, so ``import vibrotrack.pipeline`` is cheap and starts no Taichi.
"""

from importlib import import_module

from .errors import InputError  # noqa: F401

# name -> submodule (PEP 562 lazy loading)
_LAZY = {
    # vibration localisation
    "VibrationLocalizer": ".vibration.localizer",
    "open_source": ".io.sources",
    # template-matching fusion tracking
    "TemplateTracker": ".fusion.trackers",
    "FusionTracker": ".fusion.trackers",
    "fusion_weights": ".fusion.trackers",
    "make_tracker": ".fusion.baselines",
    "available_trackers": ".fusion.baselines",
    "VisibleParticleFilter": ".fusion.baselines",
    "load_maps": ".io.maps",
    "AlignedStream": ".fusion.alignment",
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
    "make_av_sequence": ".synth.av",
    "read_boxes": ".io.boxes",
    "write_boxes": ".io.boxes",
}

__all__ = sorted(["InputError", *_LAZY])


def __getattr__(name):
    mod = _LAZY.get(name)
    if mod is None:
        raise AttributeError(f"module 'vibrotrack.pipeline' has no attribute {name!r}")
    value = getattr(import_module(mod, __name__), name)
    globals()[name] = value
    return value


def __dir__():
    return __all__
