"""Frame sources: one interface over video files, image folders, ``.npy``/``.npz``, Photron MRAW and Phantom cine.

>>> with open_source("scene.npy", fps=2000) as src:          # doctest: +SKIP
...     for chunk in src.chunks(256):
...         chunk.start, chunk.frames.shape, chunk.times[0]

Every source yields :class:`Chunk` ``(start, frames, times)``: ``frames`` is ``(T, H, W)`` gray in
the source's own dtype (uint8, uint16 or float32) — colour is converted to luminance
(``0.299 R + 0.587 G + 0.114 B``, as float32) — or, with ``gray=False``, ``(T, H, W, 3)`` uint8 RGB
(gray sources repeated into three channels; uint16 scaled to 8 bits by their bit depth; float32
clipped to 0..255). ``times`` are seconds, ``frame / fps`` (``NaN`` when the frame rate is unknown).

Memory stays bounded by the chunk size: ``.npy`` files are memory-mapped, MRAW and cine files too,
videos and folders are decoded chunk by chunk. High-speed camera files are never handed to OpenCV
(whose FFmpeg backend would decode a cine file to 8-bit BGR): a cine file is recognised by its
``CI`` signature whatever its name, and a camera format read by nothing here is refused naming what
reads it. Raw colour (Bayer) MRAW and cine frames are demosaiced and converted to luminance, or kept
as the raw mosaic plane with ``raw=True``. Bad input raises :class:`~vibrotrack.pipeline.errors.InputError`
naming the file and, when a source breaks part-way, the frame.

The frame rate comes from ``fps=`` if given, else from the container (video: OpenCV's
``CAP_PROP_FPS``; MRAW: the header's record rate; cine: the setup's frame rate; ``.npy``/``.npz``:
a JSON file of the same stem with an ``"fps"`` entry, as ``vibrotrack synth`` writes), else it is
``None``. A cine source's ``times`` are the header's per-frame timestamps, from its first frame.
"""

from __future__ import annotations

import json
import os
import re
import warnings
from collections import namedtuple

import numpy as np

from vibrotrack.pipeline.errors import InputError
from vibrotrack.pipeline.io.cfa import luminance
from vibrotrack.pipeline.io.cine import CineFile
from vibrotrack.pipeline.io.mraw import MrawFile

__all__ = ["Chunk", "Source", "ArraySource", "FolderSource", "VideoSource", "MrawSource", "CineSource", "open_source",
           "LossyCodecWarning", "IMAGE_EXTENSIONS", "VIDEO_EXTENSIONS", "CAMERA_FORMATS", "luminance"]

Chunk = namedtuple("Chunk", ["start", "frames", "times"])
Chunk.__doc__ = """A run of consecutive frames: ``start`` (index of the first), ``frames``, ``times`` (s)."""

IMAGE_EXTENSIONS = (".png", ".tif", ".tiff", ".bmp")
VIDEO_EXTENSIONS = (".avi", ".mp4", ".mov", ".mkv", ".m4v", ".webm", ".mpg", ".mpeg", ".wmv", ".flv")
# FourCCs of codecs that keep every pixel exactly; anything else blurs frame-to-frame flicker.
_LOSSLESS_FOURCC = {"FFV1", "HFYU", "FFVH", "PNG ", "MPNG", "RAW ", "Y800", "GREY", "Y8  ", "Y16 ", "I420",
                    "IYUV", "YV12", "UYVY", "YUY2", "BGR ", "RGB ", "DIB ", "\x00\x00\x00\x00", "LAGS", "ZLIB",
                    "UTVD", "ULY0", "ULY2", "ULRG", "ULRA", "R210", "V210"}
# High-speed camera formats no reader here reads exactly: extension -> what reads or converts them.
CAMERA_FORMATS = {
    ".raw": "a headerless raw dump: export it from the camera software as MRAW, cine or a TIFF folder",
    ".seq": "a StreamPix/Norpix sequence: export it as a TIFF folder, or read it with pims and save .npy",
}


class LossyCodecWarning(UserWarning):
    """The video uses a lossy codec: compression smooths the pixel flicker the method needs."""


def _natural_key(name):
    return [int(t) if t.isdigit() else t.lower() for t in re.split(r"(\d+)", name)]


def _sidecar_fps(path):
    side = os.path.splitext(path)[0] + ".json"
    if not os.path.isfile(side):
        return None
    try:
        with open(side, "r", encoding="utf-8") as fh:
            meta = json.load(fh)
        fps = meta.get("fps") if isinstance(meta, dict) else None
        return float(fps) if fps else None
    except (OSError, ValueError, TypeError):
        return None


def _check_fps(fps, what):
    if fps is None:
        return None
    try:
        fps = float(fps)
    except (TypeError, ValueError):
        raise InputError(f"fps must be a number; got {fps!r}") from None
    if not np.isfinite(fps) or fps <= 0:
        raise InputError(f"fps must be a positive number of frames per second; got {fps} for {what}")
    return fps


class Source:
    """Base class: subclasses implement :meth:`_read` (frames ``[start, stop)`` in native form)."""

    path = None
    fps = None
    n_frames = None
    frame_shape = None
    dtype = None  # dtype of gray frames
    channels = 1  # 1 gray, 3 colour (native)
    bit_depth = 8

    def __init__(self, gray=True):
        self.gray = bool(gray)

    # subclasses: native frames (T, H, W) or (T, H, W, 3) RGB uint8
    def _read(self, start, stop):  # pragma: no cover - abstract
        raise NotImplementedError

    def _iter_native(self, size):
        """Native chunks in order; the default reads ranges with :meth:`_read`."""
        if self.n_frames is None:  # pragma: no cover - subclasses without a count override this
            raise NotImplementedError
        for start in range(0, self.n_frames, size):
            yield start, self._read(start, min(self.n_frames, start + size))

    def _convert(self, native):
        if self.gray:
            if native.ndim == 4:
                return luminance(native)
            return native
        # 8-bit colour frames: values with more than 8 significant bits keep their top 8
        # (integers shift, float luminance of a deeper raw plane divides by the same power of two)
        shift = max(self.bit_depth - 8, 0)
        if native.dtype == np.uint8:
            g = native
        elif np.issubdtype(native.dtype, np.integer):
            g = (native >> shift).clip(0, 255).astype(np.uint8)
        else:
            g = np.clip(np.rint(native / (1 << shift)), 0, 255).astype(np.uint8)
        return g if g.ndim == 4 else np.repeat(g[..., None], 3, axis=-1)

    def _times(self, start, T):
        idx = np.arange(start, start + T, dtype=np.float64)
        return idx / self.fps if self.fps else np.full(T, np.nan)

    def chunks(self, size=256):
        """Yield :class:`Chunk` of at most ``size`` frames, in order, from the first frame."""
        if isinstance(size, bool) or not isinstance(size, (int, np.integer)) or size < 1:
            raise InputError(f"chunk size must be an integer >= 1; got {size!r}")
        for start, native in self._iter_native(int(size)):
            frames = self._convert(native)
            yield Chunk(start, frames, self._times(start, frames.shape[0]))

    def read(self, start=0, stop=None):
        """Frames ``start:stop`` as one array (converted as :meth:`chunks` does)."""
        parts = []
        for ch in self.chunks(256):
            end = ch.start + ch.frames.shape[0]
            if end <= start:
                continue
            if stop is not None and ch.start >= stop:
                break
            lo = max(start - ch.start, 0)
            hi = ch.frames.shape[0] if stop is None else min(stop - ch.start, ch.frames.shape[0])
            parts.append(ch.frames[lo:hi])
        if not parts:
            raise InputError(f"{self.path}: no frames in [{start}, {stop})")
        return np.concatenate(parts, axis=0)

    def close(self):
        pass

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()
        return False

    def describe(self):
        """A dict for summaries."""
        return {"path": None if self.path is None else os.fspath(self.path), "kind": type(self).__name__,
                "fps": self.fps, "n_frames": self.n_frames, "frame_shape": list(self.frame_shape),
                "dtype": str(np.dtype(self.dtype)) if self.gray else "uint8 RGB",
                "colour": self.channels == 3}


class ArraySource(Source):
    """Frames from an array: an in-memory ndarray, a memory-mapped ``.npy`` or an ``.npz`` member.

    Accepts ``(T, H, W)`` uint8/uint16/float32 (float64 is converted to float32 chunk by chunk),
    or ``(T, H, W, 3)`` uint8 RGB.
    """

    def __init__(self, array, fps=None, gray=True, path=None):
        super().__init__(gray)
        self.path = path
        what = path or "array"
        a = array
        if a.ndim == 4 and a.shape[-1] in (3, 4):
            if a.dtype != np.uint8:
                raise InputError(f"{what}: colour frames must be uint8 (T, H, W, 3); got {a.dtype}")
            self.channels = 3
        elif a.ndim != 3:
            raise InputError(f"{what}: expected frames (T, H, W) or (T, H, W, 3); got an array of shape {a.shape}")
        if a.dtype not in (np.uint8, np.uint16, np.float32, np.float64):
            raise InputError(f"{what}: frames must be uint8, uint16, float32 or float64; got {a.dtype}")
        if a.shape[0] == 0 or a.shape[1] == 0 or a.shape[2] == 0:
            raise InputError(f"{what}: no frames (shape {a.shape})")
        self._a = a
        self.fps = _check_fps(fps, what)
        self.n_frames = int(a.shape[0])
        self.frame_shape = (int(a.shape[1]), int(a.shape[2]))
        self.dtype = np.float32 if (a.dtype == np.float64 or self.channels == 3) else a.dtype
        self.bit_depth = 16 if a.dtype == np.uint16 else 8

    def _load(self, start, stop):
        """Frames ``[start, stop)`` and the index of the first one holding NaN, inf or a value beyond
        +-1e30 (float32 window sums overflow there), ``None`` when all are good."""
        try:
            x = np.asarray(self._a[start:stop])
        except (OSError, ValueError) as exc:
            raise InputError(f"{self.path or 'array'}: cannot read frame {start}: {exc}") from None
        if self.channels == 3:
            x = x[..., :3]
        if x.dtype == np.float64:
            x = x.astype(np.float32)
        bad = None
        if x.dtype == np.float32:
            ok = np.isfinite(x) & (np.abs(x) <= 1e30)
            if not ok.all():
                bad = int(np.argwhere(~ok)[0][0])
        return x, bad

    def _bad_frame(self, frame):
        return InputError(f"{self.path or 'array'}: frame {frame} holds NaN, inf or a value beyond +-1e30")

    def _read(self, start, stop):
        x, bad = self._load(start, stop)
        if bad is not None:
            raise self._bad_frame(start + bad)
        return x

    def _iter_native(self, size):
        """Chunks in order; a bad frame ends the stream after the frames before it."""
        for start in range(0, self.n_frames, size):
            x, bad = self._load(start, min(self.n_frames, start + size))
            if bad is not None:
                if bad:
                    yield start, x[:bad]
                raise self._bad_frame(start + bad)
            yield start, x

    def read(self, start=0, stop=None):
        stop = self.n_frames if stop is None else min(int(stop), self.n_frames)
        if not 0 <= start < stop:
            raise InputError(f"{self.path or 'array'}: no frames in [{start}, {stop}) of {self.n_frames}")
        return self._convert(self._read(int(start), stop))

    def close(self):
        self._a = None


class FolderSource(Source):
    """A folder of images (png, tif, bmp), in natural sort order (``f2`` before ``f10``).

    Gray images keep their dtype (uint8 or uint16); colour images become float32 luminance (or RGB
    with ``gray=False``). The first image decides; all must have its size.
    """

    def __init__(self, folder, fps=None, gray=True):
        super().__init__(gray)
        import cv2

        self._cv2 = cv2
        self.path = folder = os.fspath(folder)
        names = sorted((n for n in os.listdir(folder) if n.lower().endswith(IMAGE_EXTENSIONS)
                        and os.path.isfile(os.path.join(folder, n))), key=_natural_key)
        if not names:
            raise InputError(f"{folder}: folder holds no images ({', '.join(IMAGE_EXTENSIONS)})")
        self.files = [os.path.join(folder, n) for n in names]
        self.fps = _check_fps(fps, folder)
        self.n_frames = len(self.files)
        first = self._load(0)
        self.frame_shape = first.shape[:2]
        self.channels = 3 if first.ndim == 3 else 1
        self.dtype = np.float32 if self.channels == 3 else first.dtype
        self.bit_depth = 16 if first.dtype == np.uint16 else 8

    def _load(self, i):
        cv2 = self._cv2
        f = self.files[i]
        img = cv2.imread(f, cv2.IMREAD_UNCHANGED)
        if img is None:
            raise InputError(f"{f}: cannot read image (frame {i})")
        if img.ndim == 3:
            if img.shape[2] == 4:
                img = img[:, :, :3]
            if img.shape[2] == 1:
                img = img[:, :, 0]
            else:
                img = img[:, :, ::-1]  # BGR -> RGB
                if img.dtype != np.uint8:
                    img = (img >> 8).astype(np.uint8) if img.dtype == np.uint16 else np.clip(img, 0, 255).astype(np.uint8)
        if img.dtype not in (np.uint8, np.uint16, np.float32):
            img = img.astype(np.float32)
        return img

    def _iter_native(self, size):
        # frame by frame, so that a bad file mid-chunk still delivers the frames before it
        for start in range(0, self.n_frames, size):
            stop = min(self.n_frames, start + size)
            got = []
            try:
                for i in range(start, stop):
                    got.append(self._read(i, i + 1)[0])
            except InputError:
                if got:
                    yield start, np.stack(got)
                raise
            yield start, np.stack(got)

    def _read(self, start, stop):
        out = []
        for i in range(start, stop):
            img = self._load(i)
            if img.shape[:2] != tuple(self.frame_shape):
                raise InputError(f"{self.files[i]}: frame {i} is {img.shape[1]}x{img.shape[0]} pixels; "
                                 f"the first image is {self.frame_shape[1]}x{self.frame_shape[0]}")
            if self.channels == 3 and img.ndim == 2:
                img = np.repeat(np.clip(img, 0, 255).astype(np.uint8)[..., None], 3, axis=-1)
            elif self.channels == 1 and img.ndim == 3:
                img = luminance(img).astype(self.dtype) if self.dtype != np.float32 else luminance(img)
            elif img.dtype != self.dtype and self.channels == 1:
                img = img.astype(self.dtype)
            out.append(img)
        return np.stack(out)


class VideoSource(Source):
    """A video file decoded by OpenCV, chunk by chunk.

    Warns (:class:`LossyCodecWarning`) when the codec is lossy. A video whose frames are all gray
    (R = G = B in the first frame) is read as uint8 gray; otherwise as float32 luminance.
    """

    def __init__(self, path, fps=None, gray=True):
        super().__init__(gray)
        import cv2

        self._cv2 = cv2
        self.path = path = os.fspath(path)
        cap = cv2.VideoCapture(path)
        if not cap.isOpened():
            raise InputError(f"{path}: cannot open as a video (unreadable, or a codec OpenCV lacks)")
        self._cap = cap
        container_fps = cap.get(cv2.CAP_PROP_FPS)
        self.fps = _check_fps(fps, path) if fps is not None else (float(container_fps) if container_fps and container_fps > 0 else None)
        n = int(cap.get(cv2.CAP_PROP_FRAME_COUNT))
        self.n_frames = n if n > 0 else None
        code = int(cap.get(cv2.CAP_PROP_FOURCC))
        self.fourcc = "".join(chr((code >> (8 * k)) & 0xFF) for k in range(4))
        ok, frame = cap.read()
        if not ok or frame is None:
            raise InputError(f"{path}: cannot decode frame 0")
        self._first = frame
        self.frame_shape = frame.shape[:2]
        self.channels = 1 if (frame.ndim == 2 or (np.array_equal(frame[..., 0], frame[..., 1])
                                                  and np.array_equal(frame[..., 1], frame[..., 2]))) else 3
        self.dtype = np.uint8 if self.channels == 1 else np.float32
        if self.fourcc.upper() not in _LOSSLESS_FOURCC:
            warnings.warn(f"{os.path.basename(path)}: codec {self.fourcc.strip()!r} is lossy; compression smooths the "
                          "frame-to-frame flicker vibration localisation measures (prefer raw/lossless: MRAW, "
                          "image folders, npy, FFV1)", LossyCodecWarning, stacklevel=3)
        self._pos = 1

    def _native(self, frame):
        if frame.ndim == 2:
            return frame
        if self.channels == 1:
            return frame[..., 0]
        return frame[..., ::-1]

    def _iter_native(self, size):
        cv2 = self._cv2
        if self._pos != 1:  # rewind for a second pass
            self._cap.release()
            self._cap = cv2.VideoCapture(self.path)
            ok, self._first = self._cap.read()
            self._pos = 1
        buf = [self._native(self._first)]
        start = 0
        i = 1
        while True:
            ok, frame = self._cap.read()
            if not ok or frame is None:
                if self.n_frames is not None and i < self.n_frames:
                    if buf:
                        yield start, np.stack(buf)
                    raise InputError(f"{self.path}: cannot decode frame {i} (the container says {self.n_frames} frames)")
                break
            self._pos += 1
            if frame.shape[:2] != tuple(self.frame_shape):
                if buf:
                    yield start, np.stack(buf)
                raise InputError(f"{self.path}: frame {i} has size {frame.shape[1]}x{frame.shape[0]}, "
                                 f"frame 0 {self.frame_shape[1]}x{self.frame_shape[0]}")
            buf.append(self._native(frame))
            i += 1
            if len(buf) == size:
                yield start, np.stack(buf)
                start += size
                buf = []
        if buf:
            yield start, np.stack(buf)
        self.n_frames = i

    def close(self):
        if getattr(self, "_cap", None) is not None:
            self._cap.release()
            self._cap = None


class _CameraFileSource(Source):
    """Frames of a memory-mapped camera file: ``reader`` is an MRAW or cine reader (``header``
    with ``width``, ``height``, ``n_frames``, ``fps``; ``dtype``, ``frames_in_file``, ``read``)."""

    def __init__(self, reader, path, fps, gray, bit_depth):
        super().__init__(gray)
        self._f = reader
        h = reader.header
        self.path = os.fspath(path)
        self.fps = _check_fps(fps, self.path) if fps is not None else h.fps
        self.n_frames = h.n_frames
        self.frame_shape = (h.height, h.width)
        self.dtype = reader.dtype
        self.bit_depth = bit_depth

    def _read(self, start, stop):
        return self._f.read(start, stop)

    def _iter_native(self, size):
        # a truncated file: the whole frames before the break come first, then the error
        for start in range(0, self.n_frames, size):
            stop = min(self.n_frames, start + size)
            have = self._f.frames_in_file
            if stop > have and start < have:
                yield start, self._f.read(start, have)
            yield start, self._f.read(start, stop)

    def close(self):
        self._f.close()


class MrawSource(_CameraFileSource):
    """A Photron MRAW recording (see :mod:`vibrotrack.pipeline.io.mraw`).

    ``bayer`` sets the mosaic pattern of a raw colour recording whose header lacks it; ``raw=True``
    keeps the mosaic plane instead of demosaicing it.
    """

    def __init__(self, header_path, fps=None, gray=True, mraw_path=None, bayer=None, raw=False):
        f = MrawFile(header_path, mraw_path, bayer=bayer, raw=raw)
        h = f.header
        super().__init__(f, header_path, fps, gray, h.effective_bits if h.bits > 8 else 8)


class CineSource(_CameraFileSource):
    """A Phantom cine recording (see :mod:`vibrotrack.pipeline.io.cine`).

    ``times`` come from the header's per-frame timestamps (from the first saved frame);
    :attr:`frame_numbers` are relative to the trigger. ``raw=True`` keeps the mosaic plane of a raw
    colour recording instead of demosaicing it.
    """

    def __init__(self, path, fps=None, gray=True, raw=False):
        f = CineFile(path, raw=raw)
        super().__init__(f, path, fps, gray, f.header.bit_depth)
        self._header_times = fps is None

    @property
    def frame_numbers(self):
        """``(n_frames,)`` frame numbers relative to the trigger (0: the trigger frame)."""
        return self._f.header.frame_numbers

    def _times(self, start, T):
        if self._header_times:
            return self._f.times[start:start + T].copy()
        return super()._times(start, T)


def _is_cine(path):
    try:
        with open(path, "rb") as fh:
            head = fh.read(4)
    except OSError:
        return False
    return len(head) == 4 and head[:2] == b"CI" and int.from_bytes(head[2:], "little") == 44


def _open_npy(path, fps, gray):
    try:
        a = np.load(path, mmap_mode="r", allow_pickle=False)
    except (ValueError, OSError, EOFError) as exc:
        raise InputError(f"{path}: not a readable .npy file ({' '.join(str(exc).split())})") from None
    return ArraySource(a, fps if fps is not None else _sidecar_fps(path), gray, path=path)


def _npz_fps(value, path):
    """The frame rate an ``.npz`` stores as its ``fps`` member: one number."""
    v = np.asarray(value)
    if v.size != 1 or v.dtype.kind not in "iuf":
        raise InputError(f"{path}: member 'fps' must be one number (frames per second); got {v.dtype} of shape "
                         f"{v.shape}{f' ({v.item()!r})' if v.size == 1 else ''}")
    return float(v.reshape(()))


def _open_npz(path, fps, gray):
    import zipfile

    try:
        z = np.load(path, allow_pickle=False)
    except (ValueError, OSError, EOFError, zipfile.BadZipFile) as exc:
        raise InputError(f"{path}: not a readable .npz file ({' '.join(str(exc).split())})") from None
    keys = list(z.files)
    key = "frames" if "frames" in keys else (keys[0] if len(keys) == 1 else None)
    if key is None:
        raise InputError(f"{path}: .npz holds {keys}; expected one array or one named 'frames'")
    try:
        a = z[key]  # npz members cannot be memory-mapped: this one is loaded
    except (ValueError, OSError, EOFError, zipfile.BadZipFile) as exc:
        raise InputError(f"{path}: member {key!r} is corrupt ({' '.join(str(exc).split())})") from None
    if fps is None:
        fps = _npz_fps(z["fps"], path) if "fps" in keys else _sidecar_fps(path)
    return ArraySource(a, fps, gray, path=path)


def open_source(path, fps=None, gray=True, bayer=None, raw=False):
    """Open frames from ``path`` (or wrap an array).

    Parameters
    ----------
    path : str, os.PathLike or ndarray
        A video file, a folder of images, ``.npy``, ``.npz``, a Photron ``.cih``/``.cihx`` header
        (or its ``.mraw``, whose header is looked for beside it), a Phantom ``.cine``, or an ndarray
        ``(T, H, W)``.
    fps : float, optional
        Frame rate; overrides what the container says (and a cine file's timestamps).
    gray : bool
        ``True``: ``(T, H, W)`` gray frames; ``False``: ``(T, H, W, 3)`` uint8 RGB.
    bayer : {"RGGB", "BGGR", "GRBG", "GBRG"}, optional
        Mosaic pattern of a raw colour MRAW recording whose header has no ``Bayer Pattern`` entry.
    raw : bool
        Raw colour (Bayer) MRAW or cine: keep the mosaic plane, one raw value per pixel, instead of
        demosaicing to luminance.

    Returns
    -------
    Source

    Raises
    ------
    InputError
        Missing/unreadable file, unknown format, folder without images, corrupt array, a bad
        camera header, a high-speed camera format no reader here reads exactly.
    """
    if isinstance(path, np.ndarray):
        return ArraySource(path, fps, gray)
    if isinstance(path, Source):
        return path
    if not isinstance(path, (str, bytes, os.PathLike)):
        raise InputError(f"expected a path or an array of frames; got {type(path).__name__}")
    path = os.fspath(path)
    if not os.path.exists(path):
        raise InputError(f"{path}: no such file or folder")
    if os.path.isdir(path):
        return FolderSource(path, fps, gray)
    if not os.access(path, os.R_OK):
        raise InputError(f"{path}: not readable (permission denied)")
    ext = os.path.splitext(path)[1].lower()
    if ext == ".npy":
        return _open_npy(path, fps, gray)
    if ext == ".npz":
        return _open_npz(path, fps, gray)
    if ext in (".cih", ".cihx"):
        return MrawSource(path, fps, gray, bayer=bayer, raw=raw)
    if ext == ".mraw":
        stem = os.path.splitext(path)[0]
        for hx in (".cihx", ".cih"):
            if os.path.isfile(stem + hx):
                return MrawSource(stem + hx, fps, gray, mraw_path=path, bayer=bayer, raw=raw)
        raise InputError(f"{path}: no {os.path.basename(stem)}.cih or .cihx header beside it")
    if ext == ".cine" or _is_cine(path):
        return CineSource(path, fps, gray, raw=raw)
    if ext in CAMERA_FORMATS:
        raise InputError(f"{path}: a high-speed camera format ({ext}) this tool does not read exactly; "
                         f"{CAMERA_FORMATS[ext]}")
    if ext in IMAGE_EXTENSIONS:
        raise InputError(f"{path}: a single image; give the folder of images instead")
    return VideoSource(path, fps, gray)
