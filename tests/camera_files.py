"""Writers of synthetic camera files for the reader tests: Phantom cine in every storage the reader
supports (cases no public recording covers), laid out as ``pipeline/io/cine.py`` describes."""

import struct

import numpy as np

SETUP_LENGTH = 13488  # covers every SETUP field the reader uses, dFrameRate included


def smooth_rgb(T, H, W, top):
    """``(T, H, W, 3)`` float RGB frames whose colours vary slowly in space (and red in time), in ``0..top``:
    a scene that demosaicing recovers closely."""
    y, x = np.mgrid[0:H, 0:W]
    t = np.arange(T)[:, None, None]
    r = (0.3 + 0.2 * np.sin(0.2 * x + 0.3 * t)) * top
    g = (0.5 + 0.2 * np.cos(0.15 * y)) * top + 0 * t
    b = (0.4 + 0.1 * np.sin(0.1 * (x + y))) * top + 0 * t
    return np.stack([r, g, b], axis=-1)


def pack10(codes):
    """Inverse of :func:`vibrotrack.pipeline.io.cine.unpack10`: 10-bit codes, four in five bytes."""
    v = np.asarray(codes, dtype=np.uint16).reshape(-1, 4)
    out = np.empty((v.shape[0], 5), dtype=np.uint8)
    out[:, 0] = v[:, 0] >> 2
    out[:, 1] = ((v[:, 0] & 0x03) << 6) | (v[:, 1] >> 4)
    out[:, 2] = ((v[:, 1] & 0x0F) << 4) | (v[:, 2] >> 6)
    out[:, 3] = ((v[:, 2] & 0x3F) << 2) | (v[:, 3] >> 8)
    out[:, 4] = v[:, 3] & 0xFF
    return out.reshape(-1)


def write_cine(path, frames, fps, storage="8", pattern=None, first_image_no=0, timestamps=None,
               real_bpp=None, trigger=(1_700_000_000, 0), setup_length=SETUP_LENGTH):
    """Write ``frames`` as a cine file.

    Parameters
    ----------
    frames : ndarray
        ``(T, H, W)`` top-down values (uint8 for ``"8"``, uint16 otherwise; for ``"p10"`` the 10-bit
        codes), or ``(T, H, W, 3)`` RGB for ``"24"``.
    storage : {"8", "16", "p10", "p12", "24"}
    pattern : str, optional
        Raw colour: frames are the mosaic plane, this its Bayer pattern (compression 2).
    timestamps : ndarray (T,), optional
        Seconds after the trigger per frame; a 1002 time block is written when given.
    """
    frames = np.asarray(frames)
    T, H, W = frames.shape[:3]
    bit_count, bi_comp = {"8": (8, 0), "16": (16, 0), "p10": (16, 256), "p12": (16, 1024), "24": (24, 0)}[storage]
    if storage == "p10":
        images = [pack10(f).tobytes() for f in frames]
    elif storage == "p12":
        from vibrotrack.pipeline.io.mraw import pack12

        images = [pack12(f).tobytes() for f in frames]
    elif storage == "24":
        images = [f[::-1, :, ::-1].astype(np.uint8).tobytes() for f in frames]  # bottom-up BGR
    else:
        dt = np.uint8 if storage == "8" else "<u2"
        images = [f[::-1].astype(dt).tobytes() for f in frames]  # bottom-up rows
    image_bytes = len(images[0])
    off_setup = 84
    blocks = b""
    if timestamps is not None:
        ticks = (trigger[0] << 32) + trigger[1] + np.round(np.asarray(timestamps) * 2 ** 32).astype(np.int64)
        blocks += struct.pack("<IHH", 8 + 8 * T, 1002, 1) + ticks.astype("<u8").tobytes()
    off_offsets = off_setup + setup_length + len(blocks)
    first_image = off_offsets + 8 * T
    offsets = first_image + np.arange(T, dtype=np.int64) * (8 + image_bytes)
    head = struct.pack("<2sHHHiIiIIIIII", b"CI", 44, 2 if pattern else 0, 1, first_image_no, T, first_image_no, T,
                       44, off_setup, off_offsets, trigger[1], trigger[0])
    bitmap = struct.pack("<IiiHHIIiiII", 40, W, H, 1, bit_count, bi_comp, image_bytes, 0, 0, 0, 0)
    setup = bytearray(setup_length)
    setup[140:144] = struct.pack("<2sH", b"ST", setup_length)

    def put(off, fmt, value):
        if off + struct.calcsize(fmt) <= setup_length:
            setup[off:off + struct.calcsize(fmt)] = struct.pack("<" + fmt, value)

    put(768, "I", int(round(fps)))
    put(13472, "d", float(fps))
    put(788, "i", 1 if pattern or storage == "24" else 0)
    put(808, "I", {"GBRG": 3, "RGGB": 4, "GRBG": 5, "BGGR": 6}.get(pattern, 0))
    put(896, "I", real_bpp or {"8": 8, "16": 12, "p10": 10, "p12": 12, "24": 8}[storage])
    put(743, "I", 12345)
    with open(path, "wb") as fh:
        fh.write(head + bitmap + bytes(setup) + blocks + offsets.astype("<i8").tobytes())
        for im in images:
            fh.write(struct.pack("<II", 8, image_bytes) + im)
    return path
