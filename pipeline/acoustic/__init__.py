"""Acoustic images from microphone-array recordings (docs/method.md §3): the maps the fusion tracker fuses.

* :mod:`.imaging` — readers of array recordings (:func:`read_signals`: multichannel WAV, ``.npy``,
  Acoular's HDF5 time data, the IIT dataset's ``.dc`` frames) and geometries
  (:func:`read_geometry`, Acoular's XML), the camera model that registers acoustic pixels with
  the video (:class:`PinholeCamera`, :func:`focus_grid`), and :func:`acoustic_maps`, frequency-domain
  beamforming on the kernels to ``(T, h, w)`` maps at the video's frame rate;
* :mod:`.folder` — :func:`acoustic_to_folder` writes what ``vibrotrack acoustic`` writes.
"""

from vibrotrack.pipeline.lazy import lazy_exports

_LAZY = {  # name -> the submodule that defines it
    **dict.fromkeys(["PinholeCamera", "focus_grid", "read_signals", "read_geometry", "write_geometry",
                     "default_geometry", "iit_like_geometry", "acoustic_maps", "IIT_FRAME_SHAPE"], ".imaging"),
    **dict.fromkeys(["acoustic_to_folder", "AcousticResult"], ".folder"),
}

__all__ = sorted(_LAZY)

__getattr__, __dir__ = lazy_exports(__name__, _LAZY)
