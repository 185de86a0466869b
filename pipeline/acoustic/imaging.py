"""Acoustic images from microphone-array recordings (docs/method.md §3).

* :class:`PinholeCamera` and :func:`focus_grid`: the direction of every acoustic pixel, so a map
  registers with the video frame.
* Readers: :func:`read_signals` (multichannel WAV, ``.npy`` ``(T*N, M)``, Acoular's HDF5 time data,
  a folder or glob of the IIT acoustic-optical dataset's raw ``A_%06d.dc`` frames), :func:`read_geometry` (Acoular's XML
  ``<pos Name=... x= y= z=/>``), :func:`write_geometry`, :func:`default_geometry`.
* :func:`acoustic_maps`: signals + geometry + camera -> ``(T, h, w)`` float32 maps on the kernel.

Coordinates are the camera's (OpenCV's convention, right-handed): ``x`` to the right in the image,
``y`` down in the image, ``z`` forward along the optical axis. The array lies in (or near) the plane
``z = 0``; the camera's centre is at ``offset`` from the array's origin, looking along ``+z``. An
Acoular geometry whose ``y`` points up maps onto this frame with ``y -> -y`` (``flip_y=True``).
"""

from __future__ import annotations

import glob
import math
import os
import re
import warnings
import xml.etree.ElementTree as ET
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from vibrotrack.pipeline.errors import InputError

__all__ = [
    "PinholeCamera",
    "focus_grid",
    "read_signals",
    "read_geometry",
    "write_geometry",
    "default_geometry",
    "iit_like_geometry",
    "acoustic_maps",
    "IIT_FRAME_SHAPE",
]

#: one raw IIT ``A_%06d.dc`` frame: 128 microphones x 1024 samples, int32, column-major
IIT_FRAME_SHAPE = (128, 1024)
_DATA = Path(__file__).resolve().parents[1] / "data"


@dataclass
class PinholeCamera:
    """A pinhole camera at the centre of (or offset from) a microphone array.

    Parameters
    ----------
    width, height : int
        Image size in pixels.
    hfov : float, optional
        Horizontal field of view in degrees (square pixels); exclusive with ``fx``.
    fx, fy : float, optional
        Focal lengths in pixels (``fy`` defaults to ``fx``).
    cx, cy : float, optional
        Principal point in pixels (default the image centre, ``(width - 1) / 2``).
    offset : (float, float, float)
        Camera centre in the array's frame, metres.
    """

    width: int
    height: int
    hfov: float | None = None
    fx: float | None = None
    fy: float | None = None
    cx: float | None = None
    cy: float | None = None
    offset: tuple = field(default=(0.0, 0.0, 0.0))

    def __post_init__(self):
        for name in ("width", "height"):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, (int, np.integer)) or v < 1:
                raise InputError(f"camera {name} must be a positive number of pixels; got {v!r}")
        if self.fx is None:
            if self.hfov is None:
                raise InputError("the camera needs a field of view (hfov, degrees) or a focal length (fx, pixels)")
            if not 0 < float(self.hfov) < 180:
                raise InputError(f"camera hfov must lie in (0, 180) degrees; got {self.hfov!r}")
            self.fx = (self.width / 2.0) / math.tan(math.radians(float(self.hfov)) / 2.0)
        elif self.hfov is not None:
            raise InputError("give the camera's hfov or fx, not both")
        if self.fy is None:
            self.fy = self.fx
        if not (self.fx > 0 and self.fy > 0):
            raise InputError(f"camera focal lengths must be positive; got fx={self.fx!r}, fy={self.fy!r}")
        self.fx, self.fy = float(self.fx), float(self.fy)
        self.cx = (self.width - 1) / 2.0 if self.cx is None else float(self.cx)
        self.cy = (self.height - 1) / 2.0 if self.cy is None else float(self.cy)
        self.hfov = math.degrees(2 * math.atan(self.width / 2.0 / self.fx))
        off = np.asarray(self.offset, dtype=np.float64).reshape(-1)
        if off.size != 3 or not np.isfinite(off).all():
            raise InputError(f"camera offset must be three finite numbers (x, y, z metres); got {self.offset!r}")
        self.offset = tuple(float(v) for v in off)

    @property
    def vfov(self):
        return math.degrees(2 * math.atan(self.height / 2.0 / self.fy))

    def project(self, points):
        """Pixel coordinates ``(..., 2)`` (u = column, v = row) of array-frame points ``(..., 3)``."""
        p = np.asarray(points, dtype=np.float64) - np.asarray(self.offset)
        z = p[..., 2]
        return np.stack([self.fx * p[..., 0] / z + self.cx, self.fy * p[..., 1] / z + self.cy], -1)

    def unproject(self, u, v, depth):
        """Array-frame points at pixel ``(u, v)`` and distance ``depth`` along the optical axis."""
        u, v = np.broadcast_arrays(np.asarray(u, np.float64), np.asarray(v, np.float64))
        x = (u - self.cx) / self.fx * depth
        y = (v - self.cy) / self.fy * depth
        return np.stack([x, y, np.full_like(x, float(depth))], -1) + np.asarray(self.offset)

    def to_dict(self):
        return {"width": self.width, "height": self.height, "hfov": self.hfov, "fx": self.fx, "fy": self.fy,
                "cx": self.cx, "cy": self.cy, "offset": list(self.offset)}


def focus_grid(camera, shape, distance, region=None):
    """Focus points of an ``(h, w)`` acoustic grid registered with ``camera``'s pixels.

    Acoustic pixel ``(i, j)`` covers the image rectangle ``region`` divided into ``h x w`` cells; its
    focus point is where the ray through the cell's centre meets the plane ``z = offset_z + distance``.

    Parameters
    ----------
    camera : PinholeCamera
    shape : (int, int)
        ``(h, w)`` acoustic pixels.
    distance : float
        Focus distance along the optical axis, metres.
    region : (x0, y0, x1, y1), optional
        Image rectangle in pixels the grid covers (default the whole image ``(0, 0, width, height)``).

    Returns
    -------
    ndarray, shape (h, w, 3), float64
    """
    try:
        h, w = (int(v) for v in shape)
    except (TypeError, ValueError):
        raise InputError(f"grid shape must be (h, w); got {shape!r}") from None
    if h < 1 or w < 1:
        raise InputError(f"grid shape must be positive; got {shape!r}")
    if not (isinstance(distance, (int, float, np.floating)) and np.isfinite(distance) and distance > 0):
        raise InputError(f"focus distance must be a positive number of metres; got {distance!r}")
    if region is None:
        region = (0.0, 0.0, float(camera.width), float(camera.height))
    try:
        x0, y0, x1, y1 = (float(v) for v in region)
    except (TypeError, ValueError):
        raise InputError(f"grid region must be (x0, y0, x1, y1) in pixels; got {region!r}") from None
    if not (0 <= x0 < x1 <= camera.width and 0 <= y0 < y1 <= camera.height):
        raise InputError(f"grid region {region!r} lies outside the camera's field of view "
                         f"(image 0..{camera.width} x 0..{camera.height} pixels)")
    u = x0 + (np.arange(w) + 0.5) * (x1 - x0) / w - 0.5
    v = y0 + (np.arange(h) + 0.5) * (y1 - y0) / h - 0.5
    uu, vv = np.meshgrid(u, v)
    return camera.unproject(uu, vv, float(distance))


# ---------------------------------------------------------------- geometry
def read_geometry(path, flip_y=False):
    """Microphone positions ``(M, 3)`` float64 from an Acoular XML file (``<pos x= y= z=/>``).

    Parameters
    ----------
    path : str or Path
    flip_y : bool
        Negate ``y`` (Acoular's plots have ``y`` up; this package's frame has ``y`` down).
    """
    path = Path(path)
    if not path.is_file():
        raise InputError(f"geometry file {str(path)!r} does not exist")
    try:
        root = ET.parse(path).getroot()
    except ET.ParseError as exc:
        raise InputError(f"geometry file {str(path)!r} is not valid XML: {exc}") from None
    pos = []
    for i, el in enumerate(root.iter("pos")):
        try:
            pos.append([float(el.attrib[k].strip()) for k in ("x", "y", "z")])
        except KeyError as exc:
            raise InputError(f"geometry file {str(path)!r}: <pos> element {i + 1} has no {exc.args[0]!r} "
                             "attribute (Acoular's format is <pos Name=... x=... y=... z=.../>)") from None
        except ValueError:
            raise InputError(f"geometry file {str(path)!r}: <pos> element {i + 1} has a coordinate that is "
                             f"not a number: {el.attrib}") from None
    if len(pos) < 2:
        raise InputError(f"geometry file {str(path)!r} holds {len(pos)} microphone positions; need at least 2 "
                         "<pos x= y= z=/> elements")
    arr = np.array(pos, dtype=np.float64)
    if not np.isfinite(arr).all():
        raise InputError(f"geometry file {str(path)!r} has non-finite coordinates")
    if flip_y:
        arr[:, 1] *= -1
    return arr


def write_geometry(path, mic_pos, name="array"):
    """Write ``(M, 3)`` positions in Acoular's XML format; returns the path."""
    mic_pos = np.asarray(mic_pos, dtype=np.float64)
    lines = ['<?xml version="1.0" encoding="utf-8"?>', f'<MicArray name="{name}">']
    lines += [f'  <pos Name="Point {i + 1}" x="{x:.6f}" y="{y:.6f}" z="{z:.6f}"/>'
              for i, (x, y, z) in enumerate(mic_pos)]
    lines.append("</MicArray>")
    Path(path).write_text("\n".join(lines) + "\n")
    return Path(path)


def default_geometry():
    """Acoular's bundled 64-microphone array (``array_64.xml``, aperture 0.37 m), ``(64, 3)``.

    Falls back to the copy in ``vibrotrack/pipeline/data`` when Acoular is not installed.
    """
    try:
        import importlib.util

        spec = importlib.util.find_spec("acoular")
        if spec and spec.submodule_search_locations:
            p = Path(list(spec.submodule_search_locations)[0]) / "xml" / "array_64.xml"
            if p.is_file():
                return read_geometry(p)
    except (ImportError, ValueError):
        pass
    return read_geometry(_DATA / "array_64.xml")


def iit_like_geometry():
    """An IIT-like planar 128-microphone array (``pipeline/data/iit_like_128.xml``), ``(128, 3)``.

    A sunflower (Fermat spiral) layout of 0.5 m aperture, like the IIT acoustic camera's 0.45 m
    planar array in size and count; it is *not* the real IIT geometry, which ships with that dataset.
    """
    return read_geometry(_DATA / "iit_like_128.xml")


# ---------------------------------------------------------------- signals
def _dc_files(path):
    p = str(path)
    if os.path.isdir(p):
        files = sorted(glob.glob(os.path.join(p, "A_*.dc")))
    else:
        files = sorted(glob.glob(p))
    key = re.compile(r"A_(\d+)\.dc$")

    def num(f):
        m = key.search(os.path.basename(f))
        return int(m.group(1)) if m else -1

    return sorted((f for f in files if f.endswith(".dc")), key=num)


def read_signals(path, sample_rate=None, fps=None, mmap=True):
    """Microphone signals ``(N, M)`` and the sample rate.

    Parameters
    ----------
    path : str or Path
        A multichannel ``.wav`` (``scipy.io.wavfile``; the rate comes from the file), a ``.npy``
        ``(T*N, M)`` array (needs ``sample_rate``), Acoular's HDF5 time data (``.h5`` / ``.hdf5``:
        a ``time_data`` array ``(samples, channels)`` with a ``sample_freq`` attribute, read with
        h5py), or an IIT folder / glob of ``A_%06d.dc`` raw frames (int32 128 x 1024 column-major
        per video frame; the rate is ``sample_rate`` or ``1024 * fps``).
    sample_rate : float, optional
        Samples per second (required for ``.npy``; overrides nothing for WAV and HDF5, where it must
        agree).
    fps : float, optional
        Video frame rate (lets ``.dc`` frames imply the sample rate).

    Returns
    -------
    signals : ndarray, shape (N, M)
        float32 for WAV/``.dc``; the stored dtype for ``.npy`` (memory-mapped) and HDF5.
    sample_rate : float
    """
    p = Path(path)
    suffix = p.suffix.lower()
    if suffix == ".wav":
        if not p.is_file():
            raise InputError(f"signals file {str(p)!r} does not exist")
        from scipy.io import wavfile

        with warnings.catch_warnings(record=True) as said:  # scipy's chunk warnings name no file
            warnings.simplefilter("always", wavfile.WavFileWarning)
            try:
                rate, data = wavfile.read(p, mmap=False)
            except ValueError as exc:
                raise InputError(f"{str(p)!r} is not a readable WAV file: {exc}") from None
        for w in said:
            warnings.warn(f"{p}: {w.message}", UserWarning, stacklevel=2)
        if sample_rate is not None and abs(float(sample_rate) - rate) > 1e-6 * rate:
            raise InputError(f"{str(p)!r} is sampled at {rate} Hz but sample_rate={sample_rate} was given")
        data = data[:, None] if data.ndim == 1 else data
        if data.dtype.kind in "iu":
            data = data.astype(np.float32) / np.float32(np.iinfo(data.dtype).max)
        return np.ascontiguousarray(data, dtype=np.float32), float(rate)
    if suffix == ".npy":
        if not p.is_file():
            raise InputError(f"signals file {str(p)!r} does not exist")
        if sample_rate is None:
            raise InputError(f"{str(p)!r} holds no sample rate: give one (--sample-rate HZ)")
        try:
            data = np.load(p, mmap_mode="r" if mmap else None)
        except (ValueError, OSError) as exc:
            raise InputError(f"{str(p)!r} is not a readable .npy file: {exc}") from None
        if data.ndim != 2:
            raise InputError(f"{str(p)!r} must hold a (samples, microphones) array; got shape {data.shape}")
        return data, _rate(sample_rate)
    if suffix in (".h5", ".hdf5"):
        return _read_acoular_h5(p, sample_rate)
    files = _dc_files(p)
    if files:
        if sample_rate is None:
            if fps is None:
                raise InputError(f"the IIT .dc frames in {str(p)!r} hold no sample rate: give --sample-rate "
                                 "or --fps (one .dc file is one video frame of 1024 samples)")
            sample_rate = IIT_FRAME_SHAPE[1] * float(fps)
        n = IIT_FRAME_SHAPE[0] * IIT_FRAME_SHAPE[1]
        out = np.empty((len(files) * IIT_FRAME_SHAPE[1], IIT_FRAME_SHAPE[0]), np.float32)
        for i, f in enumerate(files):
            raw = np.fromfile(f, dtype="<i4")
            if raw.size != n:
                raise InputError(f"IIT frame {f!r} holds {raw.size} int32 values; expected 128 x 1024 = {n}")
            # column-major 128 x 1024: the 128 microphones of one sample are consecutive
            out[i * IIT_FRAME_SHAPE[1]:(i + 1) * IIT_FRAME_SHAPE[1]] = raw.reshape(IIT_FRAME_SHAPE[1], IIT_FRAME_SHAPE[0])
        return out, _rate(sample_rate)
    if p.exists():
        raise InputError(f"cannot read signals from {str(p)!r}: expected a .wav, a .npy, an Acoular .h5 or a folder "
                         "of A_*.dc frames")
    raise InputError(f"signals {str(p)!r} do not exist")


def _read_acoular_h5(p, sample_rate):
    """``time_data`` and its ``sample_freq`` from an Acoular HDF5 file (as ``acoular.TimeSamples`` reads it)."""
    if not p.is_file():
        raise InputError(f"signals file {str(p)!r} does not exist")
    try:
        import h5py
    except ImportError:
        raise InputError(f"{str(p)!r}: reading HDF5 time data needs h5py (pip install 'vibrotrack[acoustic]')") from None
    try:
        fh = h5py.File(p, "r")
    except OSError as exc:
        raise InputError(f"{str(p)!r} is not a readable HDF5 file: {' '.join(str(exc).split())}") from None
    with fh:
        node = fh.get("time_data")
        if not isinstance(node, h5py.Dataset):
            raise InputError(f"{str(p)!r} has no 'time_data' array (Acoular's time-data layout); it holds "
                             f"{sorted(fh.keys())}")
        if node.ndim != 2 or node.shape[0] < 1 or node.shape[1] < 1:
            raise InputError(f"{str(p)!r}: 'time_data' must be (samples, channels); got shape {node.shape}")
        if node.dtype.kind not in "fiu":
            raise InputError(f"{str(p)!r}: 'time_data' holds {node.dtype}; expected numbers")
        if "sample_freq" not in node.attrs:
            raise InputError(f"{str(p)!r}: 'time_data' has no 'sample_freq' attribute")
        attr = np.asarray(node.attrs["sample_freq"])
        if attr.size != 1 or attr.dtype.kind not in "fiu":
            raise InputError(f"{str(p)!r}: attribute 'sample_freq' of 'time_data' must be one number; got {attr!r}")
        rate = float(attr.reshape(()))
        if not (np.isfinite(rate) and rate > 0):
            raise InputError(f"{str(p)!r}: attribute 'sample_freq' of 'time_data' is {rate}; expected a positive rate")
        if sample_rate is not None and abs(_rate(sample_rate) - rate) > 1e-6 * rate:
            raise InputError(f"{str(p)!r} is sampled at {rate:g} Hz but sample_rate={sample_rate} was given")
        data = node[()]
    return data, rate


def _rate(sample_rate):
    try:
        r = float(sample_rate)
    except (TypeError, ValueError):
        raise InputError(f"sample rate must be a number of samples per second; got {sample_rate!r}") from None
    if not (np.isfinite(r) and r > 0):
        raise InputError(f"sample rate must be positive; got {sample_rate!r}")
    return r


# ---------------------------------------------------------------- maps
def acoustic_maps(signals, mic_pos, sample_rate, fps, camera, shape, distance, *, region=None,
                  frame_size=None, db=False, reference=False, **options):
    """Power maps ``(T, h, w)`` float32 of ``signals`` registered with ``camera``.

    Parameters
    ----------
    signals : ndarray, shape (N, M)
    mic_pos : ndarray, shape (M, 3)
    sample_rate, fps : float
        Samples per second and maps (video frames) per second; a frame is
        ``frame_size = round(sample_rate / fps)`` samples unless given.
    camera : PinholeCamera
    shape : (int, int)
        Acoustic grid ``(h, w)``.
    distance : float
        Focus distance, metres.
    db : bool
        Levels in dB instead of squared pressure.
    reference : bool
        Use the NumPy twin instead of the Taichi kernel.
    **options
        Passed to :class:`vibrotrack.kernels.Beamformer` (``band``, ``bins``, ``block_size``,
        ``window``, ``steer``, ``r_diag``, ``c``...).
    """
    from vibrotrack import kernels

    if signals.ndim != 2:
        raise InputError(f"signals must have shape (samples, microphones); got shape {signals.shape}")
    if signals.shape[1] != len(mic_pos):
        raise InputError(f"the signals have {signals.shape[1]} channels but the geometry has "
                         f"{len(mic_pos)} microphones")
    sample_rate = _rate(sample_rate)
    if frame_size is None:
        if fps is None or not float(fps) > 0:
            raise InputError(f"fps must be a positive number of maps per second; got {fps!r}")
        frame_size = int(round(sample_rate / float(fps)))
    if signals.shape[0] < frame_size:
        raise InputError(f"the signals hold {signals.shape[0]} samples, fewer than one frame block of "
                         f"{frame_size} samples ({sample_rate:g} Hz / {fps} fps)")
    grid = focus_grid(camera, shape, distance, region)
    cls = kernels.reference.Beamformer if reference else kernels.Beamformer
    bf = cls(mic_pos, grid, sample_rate, frame_size, db=db, **options)
    return bf.process(signals)
