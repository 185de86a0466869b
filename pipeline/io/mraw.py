"""Photron MRAW reader (and writer) with its CIH / CIHX header, written from the format description.

An MRAW recording is two files: a header (``NAME.cih``: ``Key : Value`` text lines, or
``NAME.cihx``: an XML document ``<cih>...</cih>`` inside a small binary wrapper) and the raw frames
(``NAME.mraw``), frame after frame with no padding, row-major, one value per pixel:

* 8 bit: one byte per pixel;
* 16 bit: little-endian ``uint16`` per pixel (an ``EffectiveBit Depth`` below 16 with
  ``EffectiveBit Side : Higher`` means the value sits in the high bits; it is shifted down);
* 12 bit: packed big-endian, two pixels in three bytes: ``p0 = b0 << 4 | b1 >> 4``,
  ``p1 = (b1 & 0x0F) << 8 | b2``.

``Color Type : Mono`` recordings are gray. ``Color Type : Raw`` recordings hold the sensor's Bayer
mosaic, one colour per pixel; the pattern comes from the header's ``Bayer Pattern`` entry (CIHX:
``imageDataInfo/colorInfo/bayerPattern``), one of RGGB, BGGR, GRBG, GBRG, or from the reader's
``bayer=`` argument, and :mod:`.cfa` demosaics the frames to luminance (``raw=True`` keeps the
mosaic plane). Interpolated colour (``Color Type : Color``) is refused. Every header field used is
validated; an error names the file and the key. pyMRAW (GPL) is not used; ``tests/pipeline/io/test_sources.py``
checks this reader bit-exact against it on a real recording.

The frames are memory-mapped: reading frame ``i`` touches only its bytes. A file shorter than the
header's frame count is reported when the first missing frame is read, naming that frame.
"""

from __future__ import annotations

import os
import re
import xml.etree.ElementTree as ET
from dataclasses import dataclass

import numpy as np

from vibrotrack.pipeline.errors import InputError
from vibrotrack.pipeline.io.cfa import check_pattern, demosaic_luminance

__all__ = ["MrawHeader", "read_header", "MrawFile", "map_file", "pack12", "unpack12", "write_mraw"]


@dataclass
class MrawHeader:
    """What the reader needs from a CIH/CIHX header."""

    fps: float
    width: int
    height: int
    n_frames: int
    bits: int  # 8, 12 or 16: bits per pixel in the .mraw file
    effective_bits: int
    effective_side: str  # "Lower" or "Higher"
    mono: bool
    raw: dict
    pattern: str | None = None  # Bayer pattern of a Raw colour recording

    @property
    def frame_bytes(self):
        return self.width * self.height * self.bits // 8



def map_file(path):
    """The bytes of a file as a read-only memory map ``(size,)`` uint8 (an empty file: an empty array).

    Raises
    ------
    InputError
        The file cannot be mapped (an address-space limit, say), naming the file and its size.
    """
    size = os.path.getsize(path)
    if size == 0:
        return np.zeros(0, np.uint8)
    try:
        return np.memmap(path, dtype=np.uint8, mode="r")
    except (OSError, ValueError) as exc:
        reason = getattr(exc, "strerror", None) or str(exc)
        raise InputError(f"{path}: cannot memory-map its {size} bytes ({reason}); "
                         "raise the address-space limit (ulimit -v)") from None

def _cih_text(path):
    raw = {}
    with open(path, "r", encoding="utf-8", errors="replace") as fh:
        for line in fh:
            if " : " not in line:
                continue
            key, _, value = line.partition(" : ")
            raw[key.strip()] = value.strip()
    return raw


def _cihx_xml(path):
    with open(path, "rb") as fh:
        data = fh.read()
    start = data.find(b"<cih>")
    end = data.rfind(b"</cih>")
    if start < 0 or end < 0:
        raise InputError(f"{path}: not a CIHX header (no <cih>...</cih> XML inside)")
    try:
        root = ET.fromstring(data[start:end + len(b"</cih>")].decode("utf-8", errors="replace"))
    except ET.ParseError as exc:
        raise InputError(f"{path}: corrupt CIHX XML ({exc})") from None

    def find(*paths):
        for p in paths:
            el = root.find(p)
            if el is not None and el.text is not None:
                return el.text.strip()
        return None

    raw = {
        "Record Rate(fps)": find("recordInfo/recordRate"),
        "Total Frame": find("frameInfo/totalFrame"),
        "Image Width": find("imageDataInfo/resolution/width"),
        "Image Height": find("imageDataInfo/resolution/height"),
        "Color Bit": find("imageDataInfo/colorInfo/bit"),
        "Color Type": find("imageDataInfo/colorInfo/type"),
        "Bayer Pattern": find("imageDataInfo/colorInfo/bayerPattern"),
        "EffectiveBit Depth": find("imageDataInfo/effectiveBit/depth"),
        "EffectiveBit Side": find("imageDataInfo/effectiveBit/side"),
        "File Format": find("imageFileInfo/fileFormat"),
    }
    return {k: v for k, v in raw.items() if v is not None}


def read_header(path, bayer=None):
    """Parse and validate a ``.cih`` or ``.cihx`` header.

    Parameters
    ----------
    path : path
    bayer : str, optional
        Bayer pattern of a Raw colour recording; overrides the header's ``Bayer Pattern``.

    Returns
    -------
    MrawHeader

    Raises
    ------
    InputError
        Missing file, missing or malformed keys, unsupported bit depth, colour recordings without a
        pattern, interpolated colour.
    """
    path = os.fspath(path)
    if not os.path.isfile(path):
        raise InputError(f"{path}: no such header file")
    raw = _cihx_xml(path) if path.lower().endswith(".cihx") else _cih_text(path)

    def need(key, conv, default=None):
        if key not in raw:
            if default is not None:
                return default
            raise InputError(f"{path}: header has no '{key}' entry")
        try:
            value = conv(re.split(r"\s+", raw[key])[0])
        except (ValueError, IndexError):
            raise InputError(f"{path}: header entry '{key}' is not a number: {raw[key]!r}") from None
        if not np.isfinite(value):
            raise InputError(f"{path}: header entry '{key}' is not a finite number: {raw[key]!r}")
        return value

    fps = need("Record Rate(fps)", float)
    width = need("Image Width", int)
    height = need("Image Height", int)
    n_frames = need("Total Frame", int)
    bits = need("Color Bit", int)
    fmt = raw.get("File Format", "MRaw")
    if fmt.lower() != "mraw":
        raise InputError(f"{path}: header describes file format {fmt!r}; only MRaw is read")
    if bits not in (8, 12, 16):
        raise InputError(f"{path}: header entry 'Color Bit' is {bits}; expected 8, 12 or 16")
    for key, value in (("Record Rate(fps)", fps), ("Image Width", width), ("Image Height", height),
                       ("Total Frame", n_frames)):
        if value <= 0:
            raise InputError(f"{path}: header entry '{key}' is {value}; expected a positive value")
    eff = need("EffectiveBit Depth", int, default=bits)
    if not 1 <= eff <= 16 or (bits == 16 and eff > 16):
        raise InputError(f"{path}: header entry 'EffectiveBit Depth' is {eff}; expected 1 to 16")
    side = raw.get("EffectiveBit Side", "Lower").strip()
    if side.lower() not in ("lower", "higher"):
        raise InputError(f"{path}: header entry 'EffectiveBit Side' is {side!r}; expected Lower or Higher")
    ctype = raw.get("Color Type", "Mono").strip()
    mono = ctype.lower().startswith("mono")
    pattern = None
    if not mono:
        if ctype.lower() != "raw":
            raise InputError(f"{path}: header entry 'Color Type' is {ctype!r}; expected Mono or Raw "
                             "(interpolated colour MRAW is not read)")
        given = bayer if bayer is not None else raw.get("Bayer Pattern")
        if not given:
            raise InputError(f"{path}: a Raw (Bayer) recording whose header has no 'Bayer Pattern' entry; set it "
                             "with open_source(..., bayer='RGGB') (vibrotrack locate / track: --bayer RGGB) or add a line "
                             "'Bayer Pattern : RGGB' "
                             "(or BGGR, GRBG, GBRG) to the header")
        pattern = check_pattern(given, f"{path}: 'Bayer Pattern'" if bayer is None else path)
    return MrawHeader(fps, width, height, n_frames, bits, eff, side, mono, raw, pattern)


def unpack12(packed, n_pixels):
    """Unpack Photron 12-bit data (two pixels in three bytes, big-endian) to ``uint16``."""
    b = np.asarray(packed, dtype=np.uint8).reshape(-1, 3).astype(np.uint16)
    out = np.empty((b.shape[0], 2), dtype=np.uint16)
    out[:, 0] = (b[:, 0] << 4) | (b[:, 1] >> 4)
    out[:, 1] = ((b[:, 1] & 0x0F) << 8) | b[:, 2]
    return out.reshape(-1)[:n_pixels]


def pack12(values):
    """Pack ``uint16`` values < 4096 into Photron 12-bit bytes (even number of values)."""
    v = np.asarray(values, dtype=np.uint16).reshape(-1)
    if v.size % 2:
        raise ValueError("12-bit packing needs an even number of pixels")
    if v.size and v.max() > 4095:
        raise ValueError(f"12-bit values must be < 4096; got {int(v.max())}")
    p = v.reshape(-1, 2)
    out = np.empty((p.shape[0], 3), dtype=np.uint8)
    out[:, 0] = p[:, 0] >> 4
    out[:, 1] = ((p[:, 0] & 0x0F) << 4) | (p[:, 1] >> 8)
    out[:, 2] = p[:, 1] & 0xFF
    return out.reshape(-1)


class MrawFile:
    """Memory-mapped frames of an MRAW recording.

    Parameters
    ----------
    header_path : path
        ``.cih`` or ``.cihx``; the frames are in the ``.mraw`` file of the same stem (or
        ``mraw_path``).
    bayer : str, optional
        Bayer pattern of a Raw colour recording whose header has none.
    raw : bool
        Raw colour recordings: ``True`` keeps the mosaic plane, ``False`` demosaics to luminance.
    """

    def __init__(self, header_path, mraw_path=None, bayer=None, raw=False):
        self.header = h = read_header(header_path, bayer=bayer)
        self.raw = bool(raw)
        self.header_path = os.fspath(header_path)
        self.path = os.fspath(mraw_path) if mraw_path else os.path.splitext(self.header_path)[0] + ".mraw"
        if not os.path.isfile(self.path):
            raise InputError(f"{self.path}: no such file (the frames that go with {self.header_path})")
        if (h.width * h.height * h.bits) % 8:
            raise InputError(f"{self.header_path}: {h.width}x{h.height} {h.bits}-bit frames are not a whole number of bytes")
        size = os.path.getsize(self.path)
        self.frames_in_file = size // h.frame_bytes
        if self.frames_in_file == 0:
            raise InputError(f"{self.path}: {size} bytes, not one whole frame of the {h.frame_bytes} bytes that "
                             f"{self.header_path} gives ({h.width} x {h.height} pixels at {h.bits} bit)")
        self._map = map_file(self.path)
        self.dtype = np.dtype(np.uint8 if h.bits == 8 else np.uint16)
        if h.pattern and not self.raw:
            self.dtype = np.dtype(np.float32)

    @property
    def n_frames(self):
        return self.header.n_frames

    def read(self, start, stop):
        """Frames ``start:stop`` as ``(T, H, W)`` uint8 (8 bit) or uint16 (12/16 bit); float32
        luminance for a Raw colour recording read without ``raw=True``."""
        h = self.header
        if stop > self.frames_in_file:
            raise InputError(
                f"{self.path}: frame {max(start, self.frames_in_file)} is missing: the file holds "
                f"{self.frames_in_file} whole frames but the header says {h.n_frames}")
        fb = h.frame_bytes
        chunk = self._map[start * fb: stop * fb]
        T = stop - start
        if h.bits == 8:
            out = np.array(chunk).reshape(T, h.height, h.width)
        elif h.bits == 16:
            out = chunk.view("<u2").astype(np.uint16).reshape(T, h.height, h.width)
            if h.effective_side.lower().startswith("h") and h.effective_bits < 16:
                out >>= 16 - h.effective_bits
        else:
            n = h.width * h.height
            if n % 2:  # frames with an odd pixel count would straddle a byte: unpack frame by frame
                raise InputError(f"{self.header_path}: 12-bit frames with an odd number of pixels are not supported")
            out = unpack12(chunk, T * n).reshape(T, h.height, h.width)
        if h.pattern and not self.raw:
            return demosaic_luminance(out, h.pattern)
        return out

    def close(self):
        self._map = None


def write_mraw(stem, frames, fps, bits=None, header="cih", effective_bits=None, bayer=None):
    """Write ``(T, H, W)`` frames as ``stem.mraw`` plus a ``stem.cih`` or ``stem.cihx`` header.

    Parameters
    ----------
    stem : path without extension
    frames : ndarray (T, H, W), uint8 or uint16
    fps : float
    bits : {8, 12, 16}, optional
        Default 8 for uint8 and 16 for uint16 frames.
    header : {"cih", "cihx"}
    effective_bits : int, optional
        ``EffectiveBit Depth`` (default ``bits``), with ``EffectiveBit Side : Lower``.
    bayer : str, optional
        Write a Raw colour recording: ``frames`` are the mosaic plane, this its pattern.

    Returns
    -------
    str
        The header's path.
    """
    frames = np.asarray(frames)
    T, H, W = frames.shape
    bits = bits or (8 if frames.dtype == np.uint8 else 16)
    eff = effective_bits or bits
    stem = os.fspath(stem)
    with open(stem + ".mraw", "wb") as fh:
        if bits == 8:
            fh.write(frames.astype(np.uint8).tobytes())
        elif bits == 16:
            fh.write(frames.astype("<u2").tobytes())
        elif bits == 12:
            fh.write(pack12(frames).tobytes())
        else:
            raise ValueError(f"bits must be 8, 12 or 16; got {bits}")
    entries = {
        "Record Rate(fps)": f"{fps:g}", "Total Frame": str(T), "Image Width": str(W), "Image Height": str(H),
        "Color Type": "Raw" if bayer else "Mono", "Color Bit": str(bits), "File Format": "MRaw",
        "EffectiveBit Depth": str(eff), "EffectiveBit Side": "Lower",
    }
    if bayer:
        entries["Bayer Pattern"] = bayer
    if header == "cih":
        path = stem + ".cih"
        with open(path, "w", encoding="utf-8") as fh:
            fh.write("#Camera Information Header\n")
            for k, v in entries.items():
                fh.write(f"{k} : {v}\n")
    elif header == "cihx":
        path = stem + ".cihx"
        xml = (
            "<?xml version=\"1.0\" encoding=\"UTF-8\" ?>\n<cih>\n"
            "<fileInfo><date>2020/01/01</date></fileInfo>\n"
            f"<recordInfo><recordRate>{fps:g}</recordRate><shutterSpeed>{1/fps:g}</shutterSpeed></recordInfo>\n"
            f"<frameInfo><totalFrame>{T}</totalFrame><recordedFrame>{T}</recordedFrame></frameInfo>\n"
            "<imageDataInfo>"
            f"<resolution><width>{W}</width><height>{H}</height></resolution>"
            f"<colorInfo><type>{entries['Color Type']}</type><bit>{bits}</bit>"
            + (f"<bayerPattern>{bayer}</bayerPattern>" if bayer else "") + "</colorInfo>"
            f"<effectiveBit><depth>{eff}</depth><side>Lower</side></effectiveBit>"
            "</imageDataInfo>\n"
            "<imageFileInfo><fileFormat>MRaw</fileFormat></imageFileInfo>\n</cih>\n"
        )
        # CIHX files start with a small binary preamble before the XML
        with open(path, "wb") as fh:
            fh.write(b"\x00\x01\x02\x03" + b"\x00" * 12 + xml.encode("utf-8"))
    else:
        raise ValueError(f"header must be 'cih' or 'cihx'; got {header!r}")
    return path
