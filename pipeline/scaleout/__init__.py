"""Scale-out on Dask: worker set-up, batches of recordings, tiles of one recording.

* :mod:`.workers` — :func:`dask_client`, :func:`local_cluster`, :func:`worker_init`;
* :mod:`.batch` — :func:`run_batch` over a manifest, one task per recording
  (:func:`locate_recording`, :func:`track_recording`);
* :mod:`.tiling` — :func:`tiled_feature`, :func:`locate_tiled`, :func:`surfaces_parallel`,
  :func:`track_parallel`.
"""

from vibrotrack.pipeline.lazy import lazy_exports

_LAZY = {  # name -> the submodule that defines it
    **dict.fromkeys(["dask_client", "local_cluster", "worker_init"], ".workers"),
    **dict.fromkeys(["run_batch", "locate_recording", "track_recording"], ".batch"),
    **dict.fromkeys(["tiled_feature", "locate_tiled", "surfaces_parallel", "track_parallel"], ".tiling"),
}

__all__ = sorted(_LAZY)

__getattr__, __dir__ = lazy_exports(__name__, _LAZY)
