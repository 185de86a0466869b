"""Boxes on disk and in memory: OTB ``groundtruth.txt`` files and ``(N, 4)`` arrays.

Boxes are ``(x, y, w, h)`` with ``(x, y)`` the top-left corner, in pixels, continuous
coordinates: a box covers ``[x, x + w) x [y, y + h)``. A missing target is a row of ``NaN``.
"""

from __future__ import annotations

import re
from pathlib import Path

import numpy as np

from vibrotrack.pipeline.errors import InputError

__all__ = ["as_boxes", "read_boxes", "write_boxes"]


def as_boxes(boxes, name="boxes"):
    """Boxes as a float64 array ``(N, 4)`` of ``x, y, w, h``.

    Accepts one box ``(4,)`` (returned as ``(1, 4)``) or ``(N, 4)``.
    """
    try:
        arr = np.asarray(boxes, dtype=np.float64)
    except (TypeError, ValueError):
        raise TypeError(f"{name} must be numbers of shape (N, 4) (x, y, w, h); got {type(boxes).__name__}")
    if arr.ndim == 1 and arr.shape[0] == 4:
        arr = arr[None, :]
    if arr.ndim != 2 or arr.shape[1] != 4:
        raise ValueError(f"{name} must have shape (N, 4) (x, y, w, h per row); got shape {arr.shape}")
    return arr


_SPLIT = re.compile(r"[,\s;]+")


def read_boxes(path):
    """Read an OTB ``groundtruth.txt``: one ``x,y,w,h`` per line, separated by commas or whitespace.

    Blank lines and lines starting with ``#`` are skipped. ``NaN`` entries are kept (missing target).

    Returns
    -------
    ndarray
        ``(N, 4)`` float64.

    Raises
    ------
    InputError
        The file cannot be read, a line does not hold exactly four numbers, or it holds no box.
    """
    path = Path(path)
    try:
        text = path.read_text()
    except (OSError, UnicodeDecodeError) as exc:
        raise InputError(f"cannot read ground-truth file {str(path)!r}: {exc}") from None
    rows = []
    for lineno, line in enumerate(text.splitlines(), 1):
        line = line.strip()
        if not line or line.startswith("#"):
            continue
        parts = [p for p in _SPLIT.split(line) if p]
        if len(parts) != 4:
            raise InputError(f"{path}: line {lineno} must hold 4 numbers x,y,w,h; got {len(parts)}: {line[:60]!r}")
        try:
            rows.append([float(p) for p in parts])
        except ValueError:
            raise InputError(f"{path}: line {lineno} is not four numbers x,y,w,h: {line[:60]!r}") from None
    if not rows:
        raise InputError(f"{path}: no boxes found (expected one x,y,w,h line per frame)")
    return np.asarray(rows, dtype=np.float64)


def write_boxes(path, boxes, decimals=2):
    """Write boxes in OTB form, one ``x,y,w,h`` line per frame."""
    boxes = as_boxes(boxes)
    fmt = f"%.{int(decimals)}f"
    lines = [",".join(("nan" if not np.isfinite(v) else (fmt % v).rstrip("0").rstrip(".")) for v in b)
             for b in boxes]
    Path(path).write_text("\n".join(lines) + "\n")
    return Path(path)
