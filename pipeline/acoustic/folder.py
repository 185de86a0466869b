"""Acoustic images of one recording into a file: what ``vibrotrack acoustic`` writes.

>>> res = acoustic_to_folder("s.wav", "maps.npy", geometry="g.xml", fps=12)     # doctest: +SKIP
>>> res.maps.shape, res.paths["maps"]

Reads the microphone signals (:func:`~vibrotrack.pipeline.acoustic.imaging.read_signals`) and the
array geometry (an Acoular XML file, or ``"64"`` / ``"128"`` for the bundled arrays), beamforms one
map per video frame onto a grid registered with the camera's pixels (docs/method.md §3) and writes
``OUT.npy`` ``(T, h, w)`` float32 and, with ``video``, ``OUT.mp4`` (the maps in false colour).
Every input is checked before anything is written; each file is written into a temporary sibling
and renamed into place, so a run that fails or is killed leaves an earlier result untouched.
"""

from __future__ import annotations

import os
import uuid
from dataclasses import dataclass, field

import numpy as np

from vibrotrack.pipeline.errors import InputError

__all__ = ["AcousticResult", "acoustic_to_folder", "choose_geometry"]


@dataclass
class AcousticResult:
    """What :func:`acoustic_to_folder` wrote.

    Attributes
    ----------
    paths : dict name -> str
        ``maps`` and, where written, ``video``.
    maps : ndarray (T, h, w) float32
    sample_rate : float
    """

    paths: dict
    maps: np.ndarray = field(repr=False)
    sample_rate: float = 0.0


def choose_geometry(geometry, flip_y=False):
    """Microphone positions ``(M, 3)``: ``"64"`` (Acoular's array_64), ``"128"`` (IIT-like) or an
    Acoular XML file."""
    from vibrotrack.pipeline.acoustic import imaging as A

    if str(geometry) == "64":
        return A.default_geometry()
    if str(geometry) == "128":
        return A.iit_like_geometry()
    return A.read_geometry(geometry, flip_y=flip_y)


def _finite_signals(signals, path, block=1 << 18):
    """Refuse NaN or inf samples, naming the first one (sample, channel); checked block by block
    (the signals may be memory-mapped)."""
    if signals.dtype.kind not in "fc":
        return
    for start in range(0, len(signals), block):
        ok = np.isfinite(signals[start:start + block])
        if not ok.all():
            i, j = (int(v) for v in np.argwhere(~ok)[0])
            raise InputError(f"{path}: sample {start + i} of channel {j} is {signals[start + i, j]}; "
                             "the signals must be finite")


def _temporary(path):
    d, name = os.path.split(os.path.abspath(path))
    return os.path.join(d, f".{name}.{uuid.uuid4().hex[:8]}.partial{os.path.splitext(name)[1]}")


def write_video(path, maps, fps, size):
    """The maps in false colour (JET), scaled to their common range, resized to ``size`` (w, h)."""
    import cv2

    lo, hi = float(np.min(maps)), float(np.max(maps))
    scale = 255.0 / (hi - lo) if hi > lo else 0.0
    writer = cv2.VideoWriter(path, cv2.VideoWriter_fourcc(*"mp4v"), float(fps), tuple(int(v) for v in size))
    if not writer.isOpened():
        raise InputError(f"{path}: OpenCV cannot write an mp4v video here")
    try:
        for m in maps:
            g = ((m - lo) * scale).astype(np.uint8)
            g = cv2.resize(g, tuple(int(v) for v in size), interpolation=cv2.INTER_LINEAR)
            writer.write(cv2.applyColorMap(g, cv2.COLORMAP_JET))
    finally:
        writer.release()


def acoustic_to_folder(signals, out, *, geometry, fps, sample_rate=None, image_size=(640, 480), hfov=60.0,
                       camera_offset=(0.0, 0.0, 0.0), grid=(60, 80), region=None, distance=3.0, band=None,
                       block_size=None, window="rectangular", steer="classic", keep_diagonal=False, flip_y=False,
                       db=False, video=False, reference=False, arch=None):
    """Beamform ``signals`` into maps and write ``out`` (``.npy`` added when missing) and its video.

    Parameters
    ----------
    signals : str or path
        WAV, ``.npy`` ``(samples, mics)`` (with ``sample_rate``), Acoular HDF5 time data or a
        folder of IIT ``A_*.dc`` frames.
    out : str or path
        The maps file, ``FILE.npy``; ``FILE.mp4`` beside it with ``video``.
    geometry : str
        ``"64"``, ``"128"`` or an Acoular XML file (``flip_y`` negates its y).
    fps : float
        Maps (video frames) per second, > 0.
    sample_rate : float, optional
        Samples per second (required for ``.npy``).
    image_size : (w, h)
        Camera image in pixels; ``hfov`` its horizontal field of view (degrees), ``camera_offset``
        its centre in the array frame (metres).
    grid : (h, w)
        The acoustic grid; ``region`` the image rectangle ``(x0, y0, x1, y1)`` it covers (default all).
    distance : float
        Focus distance along the optical axis, metres.
    band, block_size, window, steer, keep_diagonal, db
        Beamformer options (:class:`vibrotrack.kernels.Beamformer`; ``keep_diagonal`` keeps the
        CSM diagonal).
    video : bool
    reference : bool
        Use the NumPy twin instead of the Taichi kernel.
    arch : str, optional
        Taichi backend, initialised once the inputs have been checked.

    Returns
    -------
    AcousticResult

    Raises
    ------
    InputError
        Bad input or parameters (naming the file and the field), before anything is written.
    """
    from vibrotrack import kernels
    from vibrotrack.pipeline.acoustic import imaging as A

    if not (isinstance(fps, (int, float)) and np.isfinite(fps) and fps > 0):
        raise InputError(f"fps must be a positive number of maps per second; got {fps!r}")
    out = os.fspath(out)
    out = out if out.endswith(".npy") else out + ".npy"
    out_dir = os.path.dirname(os.path.abspath(out))
    if not os.path.isdir(out_dir):
        raise InputError(f"{out}: the folder {out_dir} does not exist")
    mics = choose_geometry(geometry, flip_y=flip_y)
    data, rate = A.read_signals(signals, sample_rate=sample_rate, fps=fps)
    if data.ndim == 2 and data.shape[1] != len(mics):
        raise InputError(f"{signals}: the signals have {data.shape[1]} channels but the geometry has "
                         f"{len(mics)} microphones ({geometry})")
    _finite_signals(data, signals)
    w, h = (int(v) for v in image_size)
    cam = A.PinholeCamera(w, h, hfov=hfov, offset=tuple(camera_offset))
    if not reference:
        kernels.init(arch)
    maps = A.acoustic_maps(data, mics, rate, fps, cam, tuple(int(v) for v in grid), distance, region=region, db=db,
                           reference=reference, band=band, block_size=block_size, window=window, steer=steer,
                           r_diag=not keep_diagonal)
    paths = {"maps": out}
    written = []
    try:
        tmp = _temporary(out)
        written.append(tmp)
        np.save(tmp, maps)
        if video:
            vid = out[:-4] + ".mp4"
            tmp_vid = _temporary(vid)
            written.append(tmp_vid)
            write_video(tmp_vid, maps, fps, (w, h))
            os.replace(tmp_vid, vid)
            paths["video"] = vid
        os.replace(tmp, out)
    finally:
        for p in written:
            if os.path.exists(p):
                os.remove(p)
    return AcousticResult(paths, maps, rate)
