"""Phantom ``.cine`` reader, written from Vision Research's description of the Cine file format.

Why not a library: pycine / pycine-lite (GPL / LGPL) read a frame with a seek and a ``read`` per
call, stretch the values between the header's black and white levels (``np.interp`` then a cast,
which merges gray levels), and do not validate the header; ``cinereader`` (the camera maker's, GPL)
needs numba and pandas. Neither memory-maps, neither says what is wrong with a bad file. This module
is small, memory-maps the file like the MRAW reader, returns the values the camera stored, and turns
every inconsistent header field into one :class:`~vibrotrack.pipeline.errors.InputError` line that
names the file and the field, before anything large is allocated. ``tests/pipeline/io/test_cine.py`` checks it
bit-exact against pycine-lite on a real recording.

Layout (all little-endian):

* ``CINEFILEHEADER`` (44 bytes at 0): ``"CI"``, header size, compression (0 gray or interpolated
  colour, 1 JPEG, 2 raw colour filter array), version, first movie image, total image count,
  ``FirstImageNo`` (number of the first saved image relative to the trigger, may be negative),
  ``ImageCount``, offsets of the bitmap header, the setup and the image-offset table, and the
  trigger time (``TIME64``: fractions of a second / 2**32, then seconds since 1970, each uint32).
* ``BITMAPINFOHEADER`` (40 bytes): width, height (positive: rows stored bottom-up), bit count,
  ``biCompression`` (0 uncompressed, 256 packed 10 bit, 1024 packed 12 bit), image size.
* ``SETUP`` (``Length`` bytes, marked ``"ST"``): frame rate, colour flag, CFA code, real bit
  depth, serial, versions, exposure; fields beyond ``Length`` (older files) are absent.
* Tagged blocks up to the offset table: ``1002`` one ``TIME64`` per image, ``1003`` one exposure
  (uint32 / 2**32 s) per image; other tags are skipped.
* The offset table: one int64 file offset per image. Each image starts with an annotation whose
  first uint32 is its size and whose last uint32 is the image's byte count; the pixels follow.

Pixel values:

* 8 / 16 bit uncompressed: as stored (16-bit values hold ``RealBPP`` significant bits); rows
  flipped to top-down when the height is positive.
* packed 10 bit (``biCompression`` 256): four pixels in five bytes, big-endian bit order, top-down;
  the 10-bit codes are companded, and :data:`LINLUT`, the table published with the format,
  maps them to linear 12-bit values (what this reader returns, bit depth 12).
* packed 12 bit (``biCompression`` 1024, "P12L"): two pixels in three bytes, top-down.
* 24 / 48 bit: interpolated colour, B, G, R per pixel, bottom-up.
* Raw colour (compression 2): one colour per pixel through the Bayer mosaic the setup's CFA code
  names (3 GBRG, 4 RGGB, 5 GRBG, 6 BGGR, in the top-down image); :mod:`.cfa` demosaics it.
"""

from __future__ import annotations

import datetime as _dt
import os
import struct
import warnings
from dataclasses import dataclass, field

import numpy as np

from vibrotrack.pipeline.errors import InputError
from vibrotrack.pipeline.io.cfa import demosaic_luminance, luminance
from vibrotrack.pipeline.io.mraw import map_file, unpack12

__all__ = ["CineHeader", "CineFile", "read_cine_header", "unpack10", "LINLUT", "CineTimestampWarning"]

MAX_SIDE = 1 << 16  # pixels: larger widths or heights are corrupt headers
MAX_ANNOTATION = 1 << 20  # bytes of per-image annotation
_FILE_HEADER = struct.Struct("<2sHHHiIiIIIIII")  # the TIME64 trigger time as (fractions, seconds)
_BITMAP = struct.Struct("<IiiHHIIiiII")
# (name, offset in SETUP, struct format): the fields this reader uses
_SETUP_FIELDS = (
    ("Mark", 140, "2s"), ("Length", 142, "H"), ("Serial", 743, "I"), ("FrameRate", 768, "I"),
    ("PostTrigger", 780, "I"), ("bEnableColor", 788, "i"), ("CameraVersion", 792, "I"),
    ("FirmwareVersion", 796, "I"), ("SoftwareVersion", 800, "I"), ("CFA", 808, "I"), ("RealBPP", 896, "I"),
    ("ShutterNs", 1568, "I"), ("BlackLevel", 5732, "i"), ("WhiteLevel", 5736, "i"),
    ("CameraModel", 12432, "256s"), ("dFrameRate", 13472, "d"),
)
_CFA_PATTERNS = {3: "GBRG", 4: "RGGB", 5: "GRBG", 6: "BGGR"}
_COMPRESSION = {0: "gray or interpolated colour", 1: "JPEG", 2: "raw colour filter array"}
_READERS_HINT = "Phantom PCC (export as uncompressed cine or TIFF) or the maker's cinereader"

#: Phantom's linearisation table: packed 10-bit code -> linear 12-bit value.
LINLUT = np.array([
    2, 5, 6, 7, 8, 9, 10, 11, 12, 13, 14, 15, 16, 17, 17, 18,
    19, 20, 21, 22, 23, 24, 25, 26, 27, 28, 29, 30, 31, 32, 33, 33,
    34, 35, 36, 37, 38, 39, 40, 41, 42, 43, 44, 45, 46, 47, 48, 48,
    49, 50, 51, 52, 53, 54, 55, 56, 57, 58, 59, 60, 61, 62, 63, 63,
    64, 65, 66, 67, 68, 69, 70, 71, 72, 73, 74, 75, 76, 77, 78, 79,
    79, 80, 81, 82, 83, 84, 85, 86, 87, 88, 89, 90, 91, 92, 93, 94,
    94, 95, 96, 97, 98, 99, 100, 101, 102, 103, 104, 105, 106, 107, 108, 109,
    110, 110, 111, 112, 113, 114, 115, 116, 117, 118, 119, 120, 121, 122, 123, 124,
    125, 125, 126, 127, 128, 129, 130, 131, 132, 133, 134, 135, 136, 137, 137, 138,
    139, 140, 141, 142, 143, 144, 145, 146, 147, 148, 149, 150, 151, 152, 153, 154,
    156, 157, 158, 159, 160, 161, 162, 163, 164, 165, 167, 168, 169, 170, 171, 172,
    173, 175, 176, 177, 178, 179, 181, 182, 183, 184, 186, 187, 188, 189, 191, 192,
    193, 194, 196, 197, 198, 200, 201, 202, 204, 205, 206, 208, 209, 210, 212, 213,
    215, 216, 217, 219, 220, 222, 223, 225, 226, 227, 229, 230, 232, 233, 235, 236,
    238, 239, 241, 242, 244, 245, 247, 249, 250, 252, 253, 255, 257, 258, 260, 261,
    263, 265, 266, 268, 270, 271, 273, 275, 276, 278, 280, 281, 283, 285, 287, 288,
    290, 292, 294, 295, 297, 299, 301, 302, 304, 306, 308, 310, 312, 313, 315, 317,
    319, 321, 323, 325, 327, 328, 330, 332, 334, 336, 338, 340, 342, 344, 346, 348,
    350, 352, 354, 356, 358, 360, 362, 364, 366, 368, 370, 372, 374, 377, 379, 381,
    383, 385, 387, 389, 391, 394, 396, 398, 400, 402, 404, 407, 409, 411, 413, 416,
    418, 420, 422, 425, 427, 429, 431, 434, 436, 438, 441, 443, 445, 448, 450, 452,
    455, 457, 459, 462, 464, 467, 469, 472, 474, 476, 479, 481, 484, 486, 489, 491,
    494, 496, 499, 501, 504, 506, 509, 511, 514, 517, 519, 522, 524, 527, 529, 532,
    535, 537, 540, 543, 545, 548, 551, 553, 556, 559, 561, 564, 567, 570, 572, 575,
    578, 581, 583, 586, 589, 592, 594, 597, 600, 603, 606, 609, 611, 614, 617, 620,
    623, 626, 629, 632, 635, 637, 640, 643, 646, 649, 652, 655, 658, 661, 664, 667,
    670, 673, 676, 679, 682, 685, 688, 691, 694, 698, 701, 704, 707, 710, 713, 716,
    719, 722, 726, 729, 732, 735, 738, 742, 745, 748, 751, 754, 758, 761, 764, 767,
    771, 774, 777, 781, 784, 787, 790, 794, 797, 800, 804, 807, 811, 814, 817, 821,
    824, 828, 831, 834, 838, 841, 845, 848, 852, 855, 859, 862, 866, 869, 873, 876,
    880, 883, 887, 890, 894, 898, 901, 905, 908, 912, 916, 919, 923, 927, 930, 934,
    938, 941, 945, 949, 952, 956, 960, 964, 967, 971, 975, 979, 982, 986, 990, 994,
    998, 1001, 1005, 1009, 1013, 1017, 1021, 1025, 1028, 1032, 1036, 1040, 1044, 1048, 1052, 1056,
    1060, 1064, 1068, 1072, 1076, 1080, 1084, 1088, 1092, 1096, 1100, 1104, 1108, 1112, 1116, 1120,
    1124, 1128, 1132, 1137, 1141, 1145, 1149, 1153, 1157, 1162, 1166, 1170, 1174, 1178, 1183, 1187,
    1191, 1195, 1200, 1204, 1208, 1212, 1217, 1221, 1225, 1230, 1234, 1238, 1243, 1247, 1251, 1256,
    1260, 1264, 1269, 1273, 1278, 1282, 1287, 1291, 1295, 1300, 1304, 1309, 1313, 1318, 1322, 1327,
    1331, 1336, 1340, 1345, 1350, 1354, 1359, 1363, 1368, 1372, 1377, 1382, 1386, 1391, 1396, 1400,
    1405, 1410, 1414, 1419, 1424, 1428, 1433, 1438, 1443, 1447, 1452, 1457, 1462, 1466, 1471, 1476,
    1481, 1486, 1490, 1495, 1500, 1505, 1510, 1515, 1520, 1524, 1529, 1534, 1539, 1544, 1549, 1554,
    1559, 1564, 1569, 1574, 1579, 1584, 1589, 1594, 1599, 1604, 1609, 1614, 1619, 1624, 1629, 1634,
    1639, 1644, 1649, 1655, 1660, 1665, 1670, 1675, 1680, 1685, 1691, 1696, 1701, 1706, 1711, 1717,
    1722, 1727, 1732, 1738, 1743, 1748, 1753, 1759, 1764, 1769, 1775, 1780, 1785, 1791, 1796, 1801,
    1807, 1812, 1818, 1823, 1828, 1834, 1839, 1845, 1850, 1856, 1861, 1867, 1872, 1878, 1883, 1889,
    1894, 1900, 1905, 1911, 1916, 1922, 1927, 1933, 1939, 1944, 1950, 1956, 1961, 1967, 1972, 1978,
    1984, 1989, 1995, 2001, 2007, 2012, 2018, 2024, 2030, 2035, 2041, 2047, 2053, 2058, 2064, 2070,
    2076, 2082, 2087, 2093, 2099, 2105, 2111, 2117, 2123, 2129, 2135, 2140, 2146, 2152, 2158, 2164,
    2170, 2176, 2182, 2188, 2194, 2200, 2206, 2212, 2218, 2224, 2231, 2237, 2243, 2249, 2255, 2261,
    2267, 2273, 2279, 2286, 2292, 2298, 2304, 2310, 2317, 2323, 2329, 2335, 2341, 2348, 2354, 2360,
    2366, 2373, 2379, 2385, 2392, 2398, 2404, 2411, 2417, 2423, 2430, 2436, 2443, 2449, 2455, 2462,
    2468, 2475, 2481, 2488, 2494, 2501, 2507, 2514, 2520, 2527, 2533, 2540, 2546, 2553, 2559, 2566,
    2572, 2579, 2586, 2592, 2599, 2605, 2612, 2619, 2625, 2632, 2639, 2645, 2652, 2659, 2666, 2672,
    2679, 2686, 2693, 2699, 2706, 2713, 2720, 2726, 2733, 2740, 2747, 2754, 2761, 2767, 2774, 2781,
    2788, 2795, 2802, 2809, 2816, 2823, 2830, 2837, 2844, 2850, 2857, 2864, 2871, 2878, 2885, 2893,
    2900, 2907, 2914, 2921, 2928, 2935, 2942, 2949, 2956, 2963, 2970, 2978, 2985, 2992, 2999, 3006,
    3013, 3021, 3028, 3035, 3042, 3049, 3057, 3064, 3071, 3078, 3086, 3093, 3100, 3108, 3115, 3122,
    3130, 3137, 3144, 3152, 3159, 3166, 3174, 3181, 3189, 3196, 3204, 3211, 3218, 3226, 3233, 3241,
    3248, 3256, 3263, 3271, 3278, 3286, 3294, 3301, 3309, 3316, 3324, 3331, 3339, 3347, 3354, 3362,
    3370, 3377, 3385, 3393, 3400, 3408, 3416, 3423, 3431, 3439, 3447, 3454, 3462, 3470, 3478, 3486,
    3493, 3501, 3509, 3517, 3525, 3533, 3540, 3548, 3556, 3564, 3572, 3580, 3588, 3596, 3604, 3612,
    3620, 3628, 3636, 3644, 3652, 3660, 3668, 3676, 3684, 3692, 3700, 3708, 3716, 3724, 3732, 3740,
    3749, 3757, 3765, 3773, 3781, 3789, 3798, 3806, 3814, 3822, 3830, 3839, 3847, 3855, 3863, 3872,
    3880, 3888, 3897, 3905, 3913, 3922, 3930, 3938, 3947, 3955, 3963, 3972, 3980, 3989, 3997, 4006,
    4014, 4022, 4031, 4039, 4048, 4056, 4064, 4095, 4095, 4095, 4095, 4095, 4095, 4095, 4095, 4095,
], dtype=np.uint16)


class CineTimestampWarning(UserWarning):
    """The per-frame timestamps in a cine header break off; later frame times follow the frame rate."""


@dataclass
class CineHeader:
    """What :class:`CineFile` needs from a cine header, plus metadata for ``vibrotrack inspect``.

    ``frame_numbers`` are relative to the trigger (frame 0 is the trigger frame); ``timestamps``
    are ``TIME64`` ticks (seconds since 1970, UTC, times 2**32; uint64) per saved frame, or ``None``
    where the file has no time block; ``trigger_time`` is in the same ticks.
    """

    path: str
    width: int
    height: int
    n_frames: int
    first_image_no: int
    fps: float
    bit_count: int  # bits per pixel in the file
    bi_compression: int  # 0 uncompressed, 256 packed 10 bit, 1024 packed 12 bit
    compression: int  # 0 gray / interpolated colour, 2 raw CFA
    real_bpp: int
    bit_depth: int  # significant bits of the values this reader returns
    image_bytes: int
    bottom_up: bool
    pattern: str | None  # Bayer pattern of a raw colour recording
    rgb: bool  # interpolated colour (24 / 48 bit)
    trigger_time: int
    image_offsets: np.ndarray = field(repr=False)
    timestamps: np.ndarray | None = field(repr=False)
    exposures: np.ndarray | None = field(repr=False)
    setup: dict = field(repr=False)

    @property
    def frame_numbers(self):
        """``(n_frames,)`` int64 frame numbers relative to the trigger."""
        return self.first_image_no + np.arange(self.n_frames, dtype=np.int64)

    def metadata(self):
        """Camera and trigger metadata as a flat dict of printable values."""
        s = self.setup
        trig = _dt.datetime.fromtimestamp(self.trigger_time / 2.0 ** 32, tz=_dt.timezone.utc)
        meta = {
            "camera model": (s.get("CameraModel") or b"").split(b"\0")[0].decode("ascii", "replace") or None,
            "camera serial": s.get("Serial"), "camera version": s.get("CameraVersion"),
            "firmware version": s.get("FirmwareVersion"), "software version": s.get("SoftwareVersion"),
            "trigger time (UTC)": trig.isoformat(timespec="microseconds"),
            "first frame after trigger": self.first_image_no,
            "last frame after trigger": self.first_image_no + self.n_frames - 1,
            "post-trigger frames": s.get("PostTrigger"),
            "exposure (us)": None if s.get("ShutterNs") is None else s["ShutterNs"] / 1000.0,
            "black level": s.get("BlackLevel"), "white level": s.get("WhiteLevel"),
            "real bit depth": self.real_bpp, "storage": _storage_name(self),
        }
        return {k: v for k, v in meta.items() if v is not None}


def _storage_name(h):
    if h.bi_compression == 256:
        return "packed 10 bit (linearised to 12 bit)"
    if h.bi_compression == 1024:
        return "packed 12 bit"
    return f"{h.bit_count} bit uncompressed"


def unpack10(packed, n_pixels):
    """Unpack Phantom 10-bit data (four pixels in five bytes, most significant bits first) to uint16."""
    b = np.asarray(packed, dtype=np.uint8).reshape(-1, 5).astype(np.uint16)
    out = np.empty((b.shape[0], 4), dtype=np.uint16)
    out[:, 0] = (b[:, 0] << 2) | (b[:, 1] >> 6)
    out[:, 1] = ((b[:, 1] & 0x3F) << 4) | (b[:, 2] >> 4)
    out[:, 2] = ((b[:, 2] & 0x0F) << 6) | (b[:, 3] >> 2)
    out[:, 3] = ((b[:, 3] & 0x03) << 8) | b[:, 4]
    return out.reshape(-1)[:n_pixels]


def _image_bytes(path, width, height, bit_count, bi_compression):
    n = width * height
    if bi_compression == 256:
        if n % 4:
            raise InputError(f"{path}: biWidth x biHeight = {n} pixels; packed 10-bit images need a multiple of 4")
        return n * 10 // 8
    if bi_compression == 1024:
        if n % 2:
            raise InputError(f"{path}: biWidth x biHeight = {n} pixels; packed 12-bit images need an even count")
        return n * 12 // 8
    if bit_count not in (8, 16, 24, 48):
        raise InputError(f"{path}: biBitCount {bit_count}; expected 8, 16, 24 or 48 for uncompressed images")
    return n * bit_count // 8


def _read_setup(path, buf, off_setup, size):
    if off_setup + 144 > size:
        raise InputError(f"{path}: OffSetup {off_setup} leaves no room for the setup block in a {size}-byte file")
    mark, length = struct.unpack_from("<2sH", buf, off_setup + 140)
    if mark != b"ST":
        raise InputError(f"{path}: setup block at byte {off_setup} has Mark {mark!r}; expected b'ST'")
    if length < 772 or off_setup + length > size:
        raise InputError(f"{path}: setup Length {length} bytes at byte {off_setup}; expected 772 or more, "
                         f"within the {size}-byte file")
    setup = {}
    for name, off, fmt in _SETUP_FIELDS:
        if off + struct.calcsize(fmt) <= length:
            setup[name] = struct.unpack_from("<" + fmt, buf, off_setup + off)[0]
    return setup


def _tagged_blocks(path, buf, start, stop, n_frames):
    """Timestamps (TIME64 ticks: seconds since 1970 * 2**32) and exposures (s) from the tagged blocks
    in ``[start, stop)``."""
    timestamps = exposures = None
    pos = start
    while pos + 8 <= stop:
        bsize, tag, _ = struct.unpack_from("<IHH", buf, pos)
        if bsize < 8 or pos + bsize > stop:
            raise InputError(f"{path}: tagged block at byte {pos} has size {bsize}; expected 8 to {stop - pos} bytes")
        body = bsize - 8
        if tag in (1002, 1003):
            per = 8 if tag == 1002 else 4
            if body != per * n_frames:
                raise InputError(f"{path}: tagged block {tag} holds {body} bytes; expected {per} per image "
                                 f"x ImageCount {n_frames} = {per * n_frames}")
            if tag == 1002:
                t = np.frombuffer(buf, dtype="<u4", count=2 * n_frames, offset=pos + 8).reshape(-1, 2)
                timestamps = (t[:, 1].astype(np.uint64) << np.uint64(32)) | t[:, 0]
            else:
                exposures = np.frombuffer(buf, dtype="<u4", count=n_frames, offset=pos + 8) / 2.0 ** 32
        pos += bsize
    return timestamps, exposures


def read_cine_header(path, buf=None):
    """Parse and validate a cine file's headers.

    Parameters
    ----------
    path : path
    buf : buffer, optional
        The file's bytes (a memory map); opened read-only here when not given.

    Returns
    -------
    CineHeader

    Raises
    ------
    InputError
        Not a cine file, a field out of range or pointing outside the file, an unsupported
        compression or colour filter array.
    """
    path = os.fspath(path)
    if buf is None:
        buf = map_file(path)
    size = len(buf)
    if size < _FILE_HEADER.size + _BITMAP.size:
        raise InputError(f"{path}: {size} bytes; too short for a cine file header")
    (typ, header_size, compression, _version, _first_movie, _total, first_no, n_frames,
     off_bitmap, off_setup, off_offsets, trig_frac, trig_sec) = _FILE_HEADER.unpack_from(buf, 0)
    if typ != b"CI":
        raise InputError(f"{path}: file starts with {typ!r}; a Phantom cine file starts with b'CI'")
    if header_size != _FILE_HEADER.size:
        raise InputError(f"{path}: Headersize {header_size}; expected {_FILE_HEADER.size}")
    if compression not in (0, 2):
        what = _COMPRESSION.get(compression, "unknown")
        raise InputError(f"{path}: Compression {compression} ({what}) is not read exactly here; "
                         f"use {_READERS_HINT}")
    if off_bitmap + _BITMAP.size > size:
        raise InputError(f"{path}: OffImageHeader {off_bitmap} lies beyond the {size}-byte file")
    (_bi_size, width, height, _planes, bit_count, bi_compression, bi_size_image,
     *_rest) = _BITMAP.unpack_from(buf, off_bitmap)
    bottom_up = height > 0
    height = abs(height)
    if not (0 < width <= MAX_SIDE and 0 < height <= MAX_SIDE):
        raise InputError(f"{path}: biWidth x biHeight = {width} x {height}; expected 1 to {MAX_SIDE} pixels each")
    if bi_compression not in (0, 256, 1024):
        raise InputError(f"{path}: biCompression {bi_compression} is unknown (expected 0, 256 or 1024); "
                         f"use {_READERS_HINT}")
    image_bytes = _image_bytes(path, width, height, bit_count, bi_compression)
    if bi_size_image not in (0, image_bytes):
        raise InputError(f"{path}: biSizeImage {bi_size_image}; expected {image_bytes} for {width} x {height} "
                         f"pixels at {bit_count if bi_compression == 0 else (10 if bi_compression == 256 else 12)} bit")
    if n_frames < 1:
        raise InputError(f"{path}: ImageCount {n_frames}; expected at least 1")
    if off_offsets + 8 * n_frames > size:
        raise InputError(f"{path}: ImageCount {n_frames} needs an offset table of {8 * n_frames} bytes at "
                         f"OffImageOffsets {off_offsets}, beyond the {size}-byte file")
    setup = _read_setup(path, buf, off_setup, size)
    fps = setup.get("dFrameRate")
    if fps is None or not np.isfinite(fps) or not 0 < fps <= 1e9:
        fps = float(setup["FrameRate"])
    if not 0 < fps <= 1e9:
        raise InputError(f"{path}: setup FrameRate {setup['FrameRate']}; expected a positive frame rate")
    if bi_compression == 0:
        real_bpp_max = 8 if bit_count in (8, 24) else 16
    else:
        real_bpp_max = 10 if bi_compression == 256 else 12
    real_bpp = setup.get("RealBPP") or real_bpp_max
    if not 1 <= real_bpp <= real_bpp_max:
        raise InputError(f"{path}: setup RealBPP {real_bpp}; expected 1 to {real_bpp_max} for this storage")
    bit_depth = 12 if bi_compression in (256, 1024) else real_bpp
    rgb = bi_compression == 0 and bit_count in (24, 48)
    pattern = None
    if compression == 2:
        if rgb:
            raise InputError(f"{path}: Compression 2 (raw colour filter array) with biBitCount {bit_count}; "
                             "expected one value per pixel")
        code = setup.get("CFA", 0)
        if code & 0xFF not in _CFA_PATTERNS or code >> 8:
            raise InputError(f"{path}: setup CFA {code:#x} is not a Bayer mosaic read here (expected 3, 4, 5 or 6); "
                             f"use {_READERS_HINT}")
        pattern = _CFA_PATTERNS[code & 0xFF]
    offsets = np.frombuffer(buf, dtype="<i8", count=n_frames, offset=off_offsets).astype(np.int64)
    timestamps, exposures = _tagged_blocks(path, buf, off_setup + setup["Length"], off_offsets, n_frames)
    return CineHeader(path, int(width), int(height), int(n_frames), int(first_no), float(fps), int(bit_count),
                      int(bi_compression), int(compression), int(real_bpp), int(bit_depth), image_bytes, bottom_up,
                      pattern, rgb, (trig_sec << 32) | trig_frac, offsets, timestamps, exposures, setup)


class CineFile:
    """Memory-mapped frames of a Phantom cine file.

    Parameters
    ----------
    path : path
    raw : bool
        For a raw colour (Bayer) recording: ``True`` keeps the mosaic plane (one value per pixel),
        ``False`` (default) demosaics it and returns luminance.

    Attributes
    ----------
    header : CineHeader
    frames_in_file : int
        Leading frames whose bytes lie wholly inside the file (frames after a truncation are
        reported when read).
    dtype : numpy dtype of :meth:`read`'s frames
    """

    def __init__(self, path, raw=False):
        self.path = path = os.fspath(path)
        size = os.path.getsize(path)
        self._map = map_file(path)
        self.header = h = read_cine_header(path, self._map)
        self.raw = bool(raw)
        self.frames_in_file = self._check_images(size)
        if self.frames_in_file == 0:
            raise InputError(f"{path}: image 0 (offset {int(h.image_offsets[0])}, {h.image_bytes} bytes) lies beyond "
                             f"the end of the {size}-byte file")
        self.dtype = np.dtype(np.uint8 if h.bit_count in (8, 24) and h.bi_compression == 0 else np.uint16)
        if (h.pattern and not self.raw) or h.rgb:
            self.dtype = np.dtype(np.float32)
        self.times = self._frame_times()

    def _check_images(self, size):
        """Number of leading images inside the file; InputError for an image of the wrong size."""
        h = self.header
        off = h.image_offsets
        inside = (off >= 0) & (off + 8 <= size)
        n_in = int(np.argmin(inside)) if not inside.all() else h.n_frames
        if n_in == 0:
            return 0
        o = off[:n_in]
        ann = np.frombuffer(self._map, dtype=np.uint8, count=size)[o[:, None] + np.arange(4)].copy().view("<u4")[:, 0]
        bad = np.flatnonzero((ann < 8) | (ann > MAX_ANNOTATION))
        if bad.size:
            k = int(bad[0])
            raise InputError(f"{self.path}: image {k} has an annotation of {int(ann[k])} bytes; expected 8 to {MAX_ANNOTATION}")
        end = o + ann + h.image_bytes
        whole = end <= size
        n_in = int(np.argmin(whole)) if not whole.all() else n_in
        o, ann = o[:n_in], ann[:n_in].astype(np.int64)
        isz = np.frombuffer(self._map, dtype=np.uint8, count=size)[(o + ann - 4)[:, None] + np.arange(4)].copy().view("<u4")[:, 0]
        bad = np.flatnonzero(isz != h.image_bytes)
        if bad.size:
            k = int(bad[0])
            raise InputError(f"{self.path}: image {k} says it holds {int(isz[k])} bytes; expected {h.image_bytes} "
                             f"(biWidth {h.width} x biHeight {h.height})")
        self._starts = o + ann
        return n_in

    def _frame_times(self):
        """Seconds from the first frame, from the header's timestamps where they are consistent."""
        h = self.header
        regular = np.arange(h.n_frames, dtype=np.float64) / h.fps
        ts = h.timestamps
        if ts is None:
            return regular
        # differences of the integer ticks, exact; the modular uint64 difference read as int64 keeps its sign
        t = (ts - ts[0]).view(np.int64).astype(np.float64) / 2.0 ** 32
        steps = np.diff(t)
        typical = np.median(steps) if steps.size else 0.0
        broken = np.flatnonzero(~((steps > 0) & (steps <= 10 * typical)))
        if broken.size:
            k = int(broken[0]) + 1
            warnings.warn(f"{os.path.basename(self.path)}: the header's timestamp of frame {k} breaks off "
                          f"(step {steps[k - 1]:.6g} s, typical {typical:.6g} s); frames from {k} on are timed "
                          f"by the frame rate {h.fps:g} fps", CineTimestampWarning, stacklevel=3)
            t[k:] = t[k - 1] + regular[1:h.n_frames - k + 1]
        return t

    @property
    def n_frames(self):
        return self.header.n_frames

    def read(self, start, stop):
        """Frames ``start:stop``: ``(T, H, W)`` uint8/uint16 (mono or raw mosaic) or float32 (colour)."""
        h = self.header
        if stop > self.frames_in_file:
            raise InputError(f"{self.path}: frame {max(start, self.frames_in_file)} is missing: the file holds "
                             f"{self.frames_in_file} whole images but ImageCount is {h.n_frames}")
        T = stop - start
        data = np.empty((T, h.image_bytes), dtype=np.uint8)
        for i, s in enumerate(self._starts[start:stop]):
            data[i] = self._map[s:s + h.image_bytes]
        n = h.width * h.height
        if h.bi_compression == 256:
            out = LINLUT[unpack10(data, T * n)].reshape(T, h.height, h.width)
        elif h.bi_compression == 1024:
            out = unpack12(data, T * n).reshape(T, h.height, h.width)
        elif h.rgb:
            dt = np.uint8 if h.bit_count == 24 else np.dtype("<u2")
            bgr = data.view(dt).reshape(T, h.height, h.width, 3)
            out = bgr[..., ::-1]
        else:
            dt = np.uint8 if h.bit_count == 8 else np.dtype("<u2")
            out = data.view(dt).reshape(T, h.height, h.width)
        if h.bottom_up and h.bi_compression == 0:
            out = out[:, ::-1]
        if h.rgb:
            return luminance(out)
        out = np.ascontiguousarray(out, dtype=np.uint8 if out.dtype == np.uint8 else np.uint16)
        if h.pattern and not self.raw:
            return demosaic_luminance(out, h.pattern)
        return out

    def close(self):
        self._map = None
