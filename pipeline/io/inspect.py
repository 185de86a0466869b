"""What a recording is: format, frames, size, bit depth, frame rate, duration and the camera's metadata.

:func:`describe_recording` opens anything :func:`~vibrotrack.pipeline.io.sources.open_source`
opens, reads no frames, and returns a dict for ``vibrotrack inspect``.
"""

from __future__ import annotations

import os

import numpy as np

__all__ = ["describe_recording", "MRAW_METADATA_KEYS"]

#: CIH entries shown as camera and trigger metadata, where the header has them.
MRAW_METADATA_KEYS = ("Camera Type", "Camera ID", "Date", "Time", "Trigger Mode", "Shutter Speed(s)",
                      "Original Total Frame", "Start Frame", "Correct Trigger Frame", "Save Step",
                      "EffectiveBit Depth", "EffectiveBit Side", "Bayer Pattern")


def _format_name(src):
    from vibrotrack.pipeline.io.sources import ArraySource, CineSource, FolderSource, MrawSource, VideoSource

    if isinstance(src, CineSource):
        return "Phantom cine"
    if isinstance(src, MrawSource):
        return f"Photron MRAW ({os.path.splitext(src.path)[1].lstrip('.').upper()} header)"
    if isinstance(src, VideoSource):
        return f"video decoded by OpenCV (codec {src.fourcc.strip()!r})"
    if isinstance(src, FolderSource):
        return f"image folder ({src.n_frames} files)"
    if isinstance(src, ArraySource):
        return "NumPy array" + (f" ({os.path.splitext(src.path)[1]})" if src.path else "")
    return type(src).__name__


def _colour(src):
    """``"mono"``, ``"RGB"`` or ``"raw Bayer <pattern>"`` (camera files) of the recorded frames."""
    header = getattr(getattr(src, "_f", None), "header", None)
    pattern = getattr(header, "pattern", None)
    if pattern:
        return f"raw Bayer {pattern}"
    return "RGB" if src.channels == 3 or getattr(header, "rgb", False) else "mono"


def _metadata(src):
    from vibrotrack.pipeline.io.sources import CineSource, MrawSource

    if isinstance(src, CineSource):
        return src._f.header.metadata()
    if isinstance(src, MrawSource):
        raw = src._f.header.raw
        return {k: raw[k] for k in MRAW_METADATA_KEYS if raw.get(k)}
    return {}


def describe_recording(path, fps=None, bayer=None, raw=False):
    """Format, frame count, size, bit depth, frame rate, duration and metadata of a recording.

    Parameters
    ----------
    path : path or ndarray
        Anything :func:`~vibrotrack.pipeline.io.sources.open_source` opens.
    fps : float, optional
        Frame rate, overriding the container's.
    bayer, raw
        As for :func:`~vibrotrack.pipeline.io.sources.open_source`.

    Returns
    -------
    dict
        ``file``, ``format``, ``frames``, ``width``, ``height``, ``bit_depth`` (of the stored
        values), ``pixel_type`` (of the frames read), ``colour``, ``fps``, ``duration_s`` (``None`` where unknown), ``metadata`` (a dict of the
        camera's header entries: camera, trigger, exposure; empty for formats without them).

    Raises
    ------
    InputError
        Whatever :func:`open_source` raises for the file.
    """
    from vibrotrack.pipeline.io.sources import open_source

    with open_source(path, fps=fps, bayer=bayer, raw=raw) as src:
        H, W = src.frame_shape
        n = src.n_frames
        info = {
            "file": None if src.path is None else os.fspath(src.path),
            "format": _format_name(src),
            "frames": n,
            "width": int(W),
            "height": int(H),
            "bit_depth": int(src.bit_depth),
            "pixel_type": str(np.dtype(src.dtype)),
            "colour": _colour(src),
            "fps": src.fps,
            "duration_s": n / src.fps if (n and src.fps) else None,
            "metadata": _metadata(src),
        }
    return info
