"""Writers for what ``vibrotrack locate`` produces: ``track.csv`` (streamed) and ``summary.json``.

``track.csv`` has the header ``frame,time_s,valid,count,cx,cy,x0,y0,x1,y1`` and one row per input
frame: ``valid`` is 0/1, ``cx``/``cy`` (3 decimals) and the inclusive box ``x0..y1`` are empty where
``count`` is 0 or the frame is not valid (warm-up). Rows are flushed chunk by chunk, so a run that
stops part-way leaves a complete file of the frames before the break.
"""

from __future__ import annotations

import csv
import json
import os
import platform

import numpy as np

__all__ = ["TRACK_HEADER", "TrackWriter", "write_track", "read_track", "write_summary", "versions"]

#: The exact header of ``track.csv``.
TRACK_HEADER = "frame,time_s,valid,count,cx,cy,x0,y0,x1,y1"


class TrackWriter:
    """Stream per-frame tables (see :class:`~vibrotrack.pipeline.vibration.localizer.LocalizationResult`) to
    ``track.csv``.

    Use as a context manager, or call :meth:`close`; ``writer(table_chunk, frames)`` matches
    ``VibrationLocalizer.run(on_chunk=...)``.
    """

    def __init__(self, path):
        self.path = os.fspath(path)
        self._fh = open(self.path, "w", encoding="utf-8", newline="")
        self._fh.write(TRACK_HEADER + "\n")
        self.rows = 0

    def write(self, table):
        lines = []
        for i in range(len(table["frame"])):
            valid = bool(table["valid"][i])
            count = int(table["count"][i])
            row = [str(int(table["frame"][i])), f"{float(table['time_s'][i]):.6f}", "1" if valid else "0", str(count)]
            if valid and count > 0:
                row += [f"{float(table['cx'][i]):.3f}", f"{float(table['cy'][i]):.3f}",
                        *(str(int(table[k][i])) for k in ("x0", "y0", "x1", "y1"))]
            else:
                row += [""] * 6
            lines.append(",".join(row))
        if lines:
            self._fh.write("\n".join(lines) + "\n")
            self._fh.flush()
        self.rows += len(lines)

    def __call__(self, table, frames=None):
        self.write(table)

    def close(self):
        if self._fh is not None:
            self._fh.close()
            self._fh = None

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()
        return False


def write_track(path, table):
    """Write a whole per-frame table to ``path``."""
    with TrackWriter(path) as w:
        w.write(table)


def read_track(path):
    """Read ``track.csv`` back as a dict of arrays (NaN / -1 in empty cells)."""
    with open(path, "r", encoding="utf-8", newline="") as fh:
        header = fh.readline().strip()
        if header != TRACK_HEADER:
            raise ValueError(f"{path}: header is {header!r}; expected {TRACK_HEADER!r}")
        rows = list(csv.reader(fh))
    cols = TRACK_HEADER.split(",")
    out = {}
    for j, c in enumerate(cols):
        vals = [r[j] for r in rows]
        if c in ("time_s", "cx", "cy"):
            out[c] = np.array([float(v) if v else np.nan for v in vals], dtype=np.float64)
        elif c == "valid":
            out[c] = np.array([v == "1" for v in vals], dtype=bool)
        else:
            out[c] = np.array([int(v) if v else -1 for v in vals], dtype=np.int64)
    return out


def versions():
    """Versions of what computed the result."""
    from importlib.metadata import PackageNotFoundError, version

    out = {"python": platform.python_version(), "platform": platform.platform(), "numpy": np.__version__}
    for pkg in ("vibrotrack", "taichi", "scipy", "opencv-python-headless"):
        try:
            out[pkg] = version(pkg)
        except PackageNotFoundError:
            out[pkg] = None
    return out


def _default(o):
    if isinstance(o, np.integer):
        return int(o)
    if isinstance(o, np.floating):
        return None if not np.isfinite(o) else float(o)
    if isinstance(o, np.ndarray):
        return o.tolist()
    if isinstance(o, (np.bool_,)):
        return bool(o)
    return str(o)


def _clean(o):
    if isinstance(o, float) and not np.isfinite(o):
        return None
    if isinstance(o, dict):
        return {k: _clean(v) for k, v in o.items()}
    if isinstance(o, (list, tuple)):
        return [_clean(v) for v in o]
    return o


def write_summary(path, summary):
    """Write ``summary`` (a dict) as indented JSON (NaN/inf become null)."""
    with open(path, "w", encoding="utf-8") as fh:
        json.dump(_clean(summary), fh, indent=2, default=_default)
        fh.write("\n")
