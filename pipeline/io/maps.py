"""Acoustic (and other map) inputs of the fusion tracker.

An acoustic camera gives maps of sound power registered with the video's pixels (docs/method.md §3),
usually coarser and slower than the video (for example 36 x 48 maps at 12 fps against 640 x 480
video at 15-30 fps). :func:`load_maps` reads them into a :class:`MapStream` ``(Ta, h, w)`` float32.

Accepted inputs
---------------
* ``.npy`` / ``.npz`` stacks ``(T, h, w)``, or ``(T, h, w, bands)`` with the bands (frequency bins)
  summed to broadband power; ``.npz`` takes ``key=`` or its only array (or one named ``acoustic``,
  ``maps`` or ``power``).
* a video file or image folder of maps (read through :func:`vibrotrack.pipeline.io.sources.open_source`,
  colour converted to luminance).
* the IIT acoustic-optical dataset's frame layout: a folder with ``I_%06d.bmp`` video frames and
  ``Data_%d.mat`` acoustic frames (MATLAB files read with :func:`scipy.io.loadmat`), the key ``Beam``
  (``36 x 48 x 512`` power per frequency bin: summed over bins to power) or ``MFCC``
  (``36 x 48 x 12`` mel-cepstral coefficients per pixel: by default coefficient 0 is used — the
  log-energy term, the one coefficient that measures loudness; ``bands="sum"`` sums them instead).
  ``Beam`` is preferred when a file holds both. **That dataset's acoustic maps are flipped
  left-right and up-down relative to its video**, so its maps are rotated by 180 degrees on
  loading (``flip="both"``, the default for that layout; ``flip="none"`` keeps them as stored).
  Its video frames are read from the same folder by :func:`open_source` (which lists the ``.bmp``
  files and ignores the ``.mat`` files).

Their alignment with a video's pixels and frame times is :mod:`vibrotrack.pipeline.fusion.alignment`.
"""

from __future__ import annotations

import os
import re
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from vibrotrack.pipeline.errors import InputError

__all__ = [
    "MapStream",
    "load_maps",
    "load_iit",
    "is_iit_folder",
    "reduce_bands",
    "flip_maps",
    "FLIPS",
    "MAP_MAGNITUDE_RANGE",
]

FLIPS = ("none", "lr", "ud", "both")
_IIT_DATA = re.compile(r"^Data_(\d+)\.mat$", re.IGNORECASE)


@dataclass
class MapStream:
    """A stack of maps and its timing.

    Attributes
    ----------
    maps : ndarray, ``(Ta, h, w)`` float32
    fps : float or None
        Frame rate of the maps (None: unknown).
    path : str
        Where they came from (for messages).
    kind : str
        ``npy``, ``npz``, ``video``, ``folder``, ``iit`` or ``array``.
    """

    maps: np.ndarray
    fps: float | None = None
    path: str = "<array>"
    kind: str = "array"

    @property
    def n_frames(self):
        return int(self.maps.shape[0])

    @property
    def shape(self):
        return tuple(int(s) for s in self.maps.shape[1:])


#: Map magnitudes outside this range are scaled to a peak of 1 on loading: the correlation kernels
#: sum squares of map values over windows in float32 (largest 3.4e38, smallest normal 1.2e-38), so
#: a map of 1e20 (or 1e-20) would overflow (or underflow) to a surface of zeros.
MAP_MAGNITUDE_RANGE = (1e-15, 1e15)


def reduce_bands(arr, bands="sum", name="maps"):
    """Reduce ``(T, h, w, bands)`` to ``(T, h, w)`` float32; ``(T, h, w)`` passes through.

    Parameters
    ----------
    bands : "sum" or int
        ``"sum"``: sum over the last axis (power per frequency bin -> broadband power; complex
        values contribute ``|z|^2``); an int: take that band.
    """
    a = np.asarray(arr)
    if np.iscomplexobj(a):
        a = np.abs(a) ** 2
    if a.ndim == 4:
        if bands == "sum":
            a = a.sum(axis=-1, dtype=np.float64)
        else:
            try:
                b = int(bands)
            except (TypeError, ValueError):
                raise ValueError(f"bands must be 'sum' or a band index; got {bands!r}") from None
            if not -a.shape[-1] <= b < a.shape[-1]:
                raise InputError(f"{name}: band {b} out of range; the maps have {a.shape[-1]} bands")
            a = a[..., b]
    if a.ndim != 3:
        raise InputError(f"{name} must be a stack (T, h, w) or (T, h, w, bands); got shape {a.shape}")
    if a.shape[0] == 0 or a.shape[1] < 1 or a.shape[2] < 1:
        raise InputError(f"{name} holds no maps; got shape {a.shape}")
    if not np.issubdtype(a.dtype, np.number) and a.dtype != np.bool_:
        raise InputError(f"{name} must hold numbers; got dtype {a.dtype}")
    a = a.astype(np.float32)
    if not np.isfinite(a).all():
        raise InputError(f"{name} must be finite; it contains NaN or inf")
    peak = float(np.abs(a).max())
    if peak > MAP_MAGNITUDE_RANGE[1] or 0.0 < peak < MAP_MAGNITUDE_RANGE[0]:
        a /= np.float32(peak)  # a positive scale: no normalised correlation score changes
    return a


def flip_maps(maps, flip):
    """Flip ``(T, h, w)`` maps: ``none``, ``lr`` (columns), ``ud`` (rows) or ``both``."""
    if flip not in FLIPS:
        raise ValueError(f"flip must be one of {', '.join(FLIPS)}; got {flip!r}")
    if flip == "lr":
        maps = maps[:, :, ::-1]
    elif flip == "ud":
        maps = maps[:, ::-1, :]
    elif flip == "both":
        maps = maps[:, ::-1, ::-1]
    return np.ascontiguousarray(maps)


def is_iit_folder(path):
    """Whether ``path`` is a folder holding ``Data_%d.mat`` acoustic frames (the IIT layout)."""
    p = Path(path)
    return p.is_dir() and any(_IIT_DATA.match(n) for n in os.listdir(p))


def load_iit(folder, key=None, bands=None, flip="both", fps=None):
    """Read the IIT acoustic-optical layout's ``Data_%d.mat`` files into a :class:`MapStream`.

    Parameters
    ----------
    key : {"Beam", "MFCC"}, optional
        Variable to read (default: ``Beam`` if present, else ``MFCC``).
    bands : "sum" or int, optional
        Default ``"sum"`` for ``Beam``, ``0`` for ``MFCC`` (see the module notes).
    flip : str
        Default ``"both"``: undo the dataset's left-right and up-down flip.
    """
    from scipy.io import loadmat

    folder = Path(folder)
    files = sorted(((int(m.group(1)), n) for n in os.listdir(folder) if (m := _IIT_DATA.match(n))))
    if not files:
        raise InputError(f"{folder}: no Data_%d.mat acoustic frames found")
    maps = []
    used_key = key
    for _, name in files:
        path = folder / name
        try:
            mat = loadmat(path)
        except NotImplementedError:
            raise InputError(f"{path}: MATLAB v7.3 (HDF5) files are not supported by scipy.io.loadmat; "
                             "save the frames with -v7 or convert them to one .npy stack") from None
        except Exception as exc:
            raise InputError(f"cannot read acoustic frame {str(path)!r}: {exc}") from None
        if used_key is None:
            used_key = next((k for k in ("Beam", "MFCC") if k in mat), None)
            if used_key is None:
                names = [k for k in mat if not k.startswith("__")]
                raise InputError(f"{path}: holds neither 'Beam' nor 'MFCC' (variables: {names}); pass key=")
        if used_key not in mat:
            raise InputError(f"{path}: has no variable {used_key!r}")
        a = np.asarray(mat[used_key])
        if a.ndim == 2:
            a = a[:, :, None]
        if a.ndim != 3:
            raise InputError(f"{path}: {used_key} must be (h, w, bands); got shape {a.shape}")
        maps.append(a)
    shapes = {m.shape for m in maps}
    if len(shapes) != 1:
        raise InputError(f"{folder}: acoustic frames have different shapes {sorted(shapes)}")
    if bands is None:
        bands = 0 if used_key.upper() == "MFCC" else "sum"
    stack = reduce_bands(np.stack(maps), bands, name=str(folder))
    return MapStream(flip_maps(stack, flip), fps, str(folder), "iit")


def load_maps(path, *, fps=None, key=None, bands=None, flip=None):
    """Read a stack of maps (acoustic power maps, vibration maps, any gray stream).

    Parameters
    ----------
    path : str or Path
        ``.npy``, ``.npz``, a video file, an image folder, or an IIT layout folder.
    fps : float, optional
        Frame rate of the maps (else read from the source where it has one).
    key : str, optional
        ``.npz`` array name or IIT variable (``Beam``/``MFCC``).
    bands : "sum" or int, optional
        How ``(T, h, w, bands)`` stacks are reduced (default ``"sum"``; IIT ``MFCC``: 0).
    flip : {"none", "lr", "ud", "both"}, optional
        Default ``"both"`` for the IIT layout, else ``"none"``.

    Returns
    -------
    MapStream

    Raises
    ------
    InputError
        Missing or unreadable file, wrong shape, non-finite values.
    """
    p = Path(path)
    if fps is not None:
        fps = float(fps)
        if not (np.isfinite(fps) and fps > 0):
            raise InputError(f"fps of {p} must be > 0; got {fps}")
    if not p.exists():
        raise InputError(f"map file {str(p)!r} does not exist")
    if p.is_dir() and is_iit_folder(p):
        return load_iit(p, key=key, bands=bands, flip=flip or "both", fps=fps)
    flip = flip or "none"
    ext = p.suffix.lower()
    if ext in (".npy", ".npz"):
        try:
            if ext == ".npy":
                arr = np.load(p, mmap_mode="r", allow_pickle=False)
            else:
                with np.load(p, allow_pickle=False) as z:
                    names = list(z.files)
                    if key is None:
                        cand = [n for n in ("acoustic", "maps", "power") if n in names]
                        if len(names) == 1:
                            key = names[0]
                        elif cand:
                            key = cand[0]
                        else:
                            raise InputError(f"{p}: holds several arrays {names}; choose one with key=")
                    if key not in names:
                        raise InputError(f"{p}: has no array {key!r} (arrays: {names})")
                    arr = z[key]
        except InputError:
            raise
        except Exception as exc:
            raise InputError(f"cannot read map file {str(p)!r}: {exc}") from None
        stack = reduce_bands(arr, "sum" if bands is None else bands, name=str(p))
        return MapStream(flip_maps(stack, flip), fps, str(p), ext[1:])
    from vibrotrack.pipeline.io.sources import open_source

    with open_source(p, fps=fps, gray=True) as src:
        frames = src.read()
        src_fps = src.fps
    stack = reduce_bands(frames, name=str(p))
    return MapStream(flip_maps(stack, flip), fps if fps is not None else src_fps, str(p),
                     "folder" if p.is_dir() else "video")
