"""Everything the pipeline reads from and writes to disk: frame sources, camera files, maps, boxes, outputs.

* :mod:`.sources` — :func:`open_source` and the :class:`Source` classes: one chunked interface
  over videos, image folders, ``.npy``/``.npz``, Photron MRAW (:class:`MrawSource`) and Phantom
  cine (:class:`CineSource`);
* :mod:`.mraw`, :mod:`.cine` — the two high-speed camera formats read exactly, memory-mapped,
  every bad header one :class:`~vibrotrack.pipeline.errors.InputError` line;
* :mod:`.cfa` — RGB to luminance, and Bayer mosaics of raw colour frames demosaiced;
* :mod:`.inspect` — :func:`describe_recording`, what ``vibrotrack inspect`` prints;
* :mod:`.maps` — acoustic (and other) map streams the fusion tracker reads (:func:`load_maps`);
* :mod:`.boxes` — OTB ``groundtruth.txt`` box files;
* :mod:`.outputs` — ``track.csv`` and ``summary.json`` writers and readers.

Readers sit at the start of the data flow: they import nothing from the kernels, the trackers
or the command line.
"""

from vibrotrack.pipeline.lazy import lazy_exports

_LAZY = {  # name -> the submodule that defines it
    **dict.fromkeys(["open_source", "Chunk", "Source", "ArraySource", "FolderSource", "VideoSource", "MrawSource",
                     "CineSource", "LossyCodecWarning"], ".sources"),
    **dict.fromkeys(["MrawFile", "read_header", "write_mraw"], ".mraw"),
    **dict.fromkeys(["CineFile", "read_cine_header", "CineTimestampWarning"], ".cine"),
    **dict.fromkeys(["luminance", "demosaic_luminance", "BAYER_PATTERNS"], ".cfa"),
    **dict.fromkeys(["describe_recording"], ".inspect"),
    **dict.fromkeys(["load_maps", "MapStream"], ".maps"),
    **dict.fromkeys(["read_boxes", "write_boxes"], ".boxes"),
    **dict.fromkeys(["TrackWriter", "read_track", "write_summary"], ".outputs"),
}

__all__ = sorted(_LAZY)

__getattr__, __dir__ = lazy_exports(__name__, _LAZY)
