"""Writers for what ``vibrotrack locate`` produces: ``track.csv`` (streamed) and ``summary.json``.

``track.csv`` has the header ``frame,time_s,valid,count,cx,cy,x0,y0,x1,y1`` and one row per input
frame: ``valid`` is 0/1, ``cx``/``cy`` (3 decimals) and the inclusive box ``x0..y1`` are empty where
``count`` is 0 or the frame is not valid (warm-up). Rows are flushed chunk by chunk, so a run that
stops part-way leaves a complete file of the frames before the break; a write that fails (a full
disk) truncates the file back to its last complete row and names the file.

:class:`OutputFolder` makes a whole output folder consistent: a lock per folder, the files
written into a staging folder ``OUT/.partial/`` and moved into place only when the run completes.
A run that fails or is killed leaves the earlier complete result untouched (what it got to stays in
``OUT/.partial/``, whole rows, until the next run on ``OUT``).
"""

from __future__ import annotations

import contextlib
import csv
import errno
import fnmatch
import json
import os
import platform
import shutil

import numpy as np

__all__ = ["TRACK_HEADER", "TrackWriter", "write_track", "read_track", "write_summary", "versions", "OutputFolder",
           "FolderLock", "make_folder", "repoint_paths", "write_errors_named", "LOCK_NAME", "STAGING_NAME"]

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
        self._good = 0  # bytes of the file up to its last complete row
        self.rows = 0
        self._append(TRACK_HEADER + "\n")

    def _append(self, text):
        """Write and flush ``text`` (whole rows); on failure cut the file back to its last whole row."""
        try:
            self._fh.write(text)
            self._fh.flush()
        except OSError as exc:
            self._fh = _abandon(self._fh)
            with open(self.path, "r+b") as fh:
                fh.truncate(self._good)
            why = "the disk is full" if exc.errno == errno.ENOSPC else (exc.strerror or str(exc))
            raise OSError(exc.errno, f"cannot write {self.path}: {why}; it holds {self.rows} complete rows") from exc
        self._good += len(text.encode("utf-8"))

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
            self._append("\n".join(lines) + "\n")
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


def _abandon(fh):
    """Close ``fh`` dropping what its buffer still holds (the disk refused it); returns ``None``."""
    try:
        os.close(fh.fileno())
    except OSError:
        pass
    try:
        fh.close()
    except (OSError, ValueError):
        pass
    return None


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


@contextlib.contextmanager
def write_errors_named(path):
    """Re-raise an ``OSError`` of writing ``path`` (a full disk says only "No space left on device")
    as one that names the file."""
    try:
        yield
    except OSError as exc:
        if exc.filename is not None or str(path) in str(exc):
            raise
        why = "the disk is full" if exc.errno == errno.ENOSPC else (exc.strerror or str(exc))
        raise OSError(exc.errno, f"cannot write {path}: {why}") from exc


def write_summary(path, summary):
    """Write ``summary`` (a dict) as indented JSON (NaN/inf become null)."""
    with write_errors_named(path), open(path, "w", encoding="utf-8") as fh:
        json.dump(_clean(summary), fh, indent=2, default=_default)
        fh.write("\n")


#: Lock file of an output folder: the holder's PID.
LOCK_NAME = ".vibrotrack.lock"
#: Staging folder inside an output folder: the files of the run in progress.
STAGING_NAME = ".partial"


def repoint_paths(folder, old, new):
    """Replace the path ``old`` by ``new`` in the JSON files under ``folder`` (as written and as
    escaped in JSON): summaries name their outputs by path, written before they are moved."""
    pairs = [(os.fspath(old), os.fspath(new))]
    pairs.append((json.dumps(pairs[0][0])[1:-1], json.dumps(pairs[0][1])[1:-1]))
    for root, _, files in os.walk(folder):
        for name in files:
            path = os.path.join(root, name)
            if not name.endswith(".json") or os.path.getsize(path) > 16 << 20:
                continue
            with open(path, encoding="utf-8") as fh:
                text = fh.read()
            new_text = text
            for a, b in pairs:
                new_text = new_text.replace(a, b)
            if new_text != text:
                with open(path, "w", encoding="utf-8") as fh:
                    fh.write(new_text)


def _pid_alive(pid):
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    return True


class FolderLock:
    """A lock file in a folder holding the holder's PID; a lock whose process is dead is taken over.

    ``with FolderLock(folder):`` ... ; raises :class:`~vibrotrack.pipeline.errors.InputError`
    naming the holder's PID while another live process holds it.
    """

    def __init__(self, folder):
        self.folder = os.fspath(folder)
        self.path = os.path.join(self.folder, LOCK_NAME)
        self.held = False

    def acquire(self):
        from vibrotrack.pipeline.errors import InputError

        for _ in range(2):
            try:
                fd = os.open(self.path, os.O_CREAT | os.O_EXCL | os.O_WRONLY, 0o644)
            except FileExistsError:
                try:
                    with open(self.path, encoding="utf-8") as fh:
                        pid = int(fh.read().split()[0])
                except (OSError, ValueError, IndexError):
                    pid = None
                if pid is not None and _pid_alive(pid):
                    raise InputError(f"{self.folder} is in use by another run (PID {pid}; lock {self.path}): wait "
                                     "for it to finish or choose another output folder") from None
                try:  # the holder is dead: a killed run's lock
                    os.remove(self.path)
                except FileNotFoundError:
                    pass
                continue
            except OSError as exc:
                raise InputError(f"{self.folder}: cannot write the output folder ({exc.strerror or exc})") from None
            with os.fdopen(fd, "w", encoding="utf-8") as fh:
                fh.write(f"{os.getpid()}\n")
            self.held = True
            return self
        raise InputError(f"{self.folder}: another run took the lock {self.path} at the same time")

    def release(self):
        if self.held:
            try:
                os.remove(self.path)
            except FileNotFoundError:
                pass
            self.held = False

    def __enter__(self):
        return self.acquire()

    def __exit__(self, *exc):
        self.release()
        return False


def make_folder(path):
    """``os.makedirs(path)``, an :class:`~vibrotrack.pipeline.errors.InputError` when it cannot be."""
    from vibrotrack.pipeline.errors import InputError

    try:
        os.makedirs(path, exist_ok=True)
    except OSError as exc:
        raise InputError(f"{path}: cannot create the output folder ({exc.strerror or exc})") from None
    if not os.path.isdir(path):
        raise InputError(f"{path}: cannot create the output folder (a file of that name exists)")


class OutputFolder:
    """One run's writes into an output folder: locked, staged, and moved into place at the end.

    ``with OutputFolder(out, names) as folder:`` creates ``out``, takes its lock
    (:class:`FolderLock`, ``out/.vibrotrack.lock``) and an empty staging folder ``out/.partial/``;
    writers open :meth:`path` names there. :meth:`commit` moves every staged file into ``out``
    (the old summaries first removed, the JSON files last, so that a folder is never a mix of two
    runs with a summary that claims it whole) and removes the files matching ``names`` that this
    run did not write (figures of an earlier run). Leaving the block without :meth:`commit` keeps
    the earlier result untouched and what this run wrote in ``out/.partial/`` (removed by the next
    run); a run that wrote nothing leaves no staging folder, nor an ``out`` it created.

    Parameters
    ----------
    out : str or path
        The output folder.
    names : iterable of str
        Every file name the command can write into ``out`` (glob patterns such as ``boxes_*.txt``
        allowed).

    Raises
    ------
    InputError
        ``out`` cannot be created, or another live process holds its lock (the message names its PID).
    """

    def __init__(self, out, names):
        self.out = os.fspath(out)
        self.names = tuple(names)
        self.staging = os.path.join(self.out, STAGING_NAME)
        self.lock = FolderLock(self.out)
        self.removed = []
        self.committed = False

    def __enter__(self):
        self._created = not os.path.lexists(self.out)
        make_folder(self.out)
        self.lock.acquire()
        try:
            shutil.rmtree(self.staging, ignore_errors=True)  # what a failed or killed run left
            os.mkdir(self.staging)
        except BaseException:
            self.lock.release()
            raise
        return self

    def path(self, name):
        """Where this run writes ``name`` (in the staging folder)."""
        return os.path.join(self.staging, name)

    def final(self, name):
        """Where ``name`` lies once committed."""
        return os.path.join(self.out, name)

    def commit(self):
        """Move the staged files into ``out``; remove the files of ``names`` this run did not write.

        Returns
        -------
        list of str
            The files removed (an earlier run's outputs this run does not write).
        """
        repoint_paths(self.staging, self.staging, self.out)
        written = sorted(os.listdir(self.staging))
        last = [n for n in written if n.endswith(".json")]
        for n in os.listdir(self.out):  # the old summaries go first: a folder without one is incomplete
            if n.endswith(".json") and any(fnmatch.fnmatchcase(n, p) for p in self.names):
                os.remove(self.final(n))
        for n in [n for n in written if n not in last] + last:
            os.replace(self.path(n), self.final(n))
        self.removed = []
        for n in sorted(os.listdir(self.out)):
            if n not in written and any(fnmatch.fnmatchcase(n, p) for p in self.names) \
                    and not os.path.isdir(self.final(n)):
                os.remove(self.final(n))
                self.removed.append(self.final(n))
        os.rmdir(self.staging)
        self.committed = True
        return self.removed

    def __exit__(self, *exc):
        self.lock.release()
        if not self.committed:  # a run that wrote nothing leaves nothing: no empty staging, no new empty OUT
            for folder in (self.staging, self.out if self._created else None):
                if folder is not None:
                    with contextlib.suppress(OSError):
                        os.rmdir(folder)
        return False
