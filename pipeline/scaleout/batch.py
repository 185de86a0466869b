"""Batches on Dask: many recordings in parallel, each written exactly as the single command writes it.

Everything here runs on :mod:`dask.distributed` (a ``LocalCluster`` on this machine, or any
scheduler given by address); nothing is home-made.

Batches
-------
:func:`run_batch` takes a manifest (CSV, one recording per row with its own parameters, or a
glob), submits one task per recording and writes, per recording, exactly the files of
:func:`~vibrotrack.pipeline.vibration.folder.locate_to_folder` /
:func:`~vibrotrack.pipeline.fusion.folder.track_to_folder` (``vibrotrack locate`` / ``track``) into
``OUT/<name>/``, plus
``OUT/index.csv`` (recording, status, frames, seconds, error). Each recording is written into a
private folder under ``OUT/.partial/`` and renamed to ``OUT/<name>`` when complete (an atomic
rename on one file system), so a folder ``OUT/<name>`` is always complete, a re-run skips it, and a
task that runs twice (a worker lost after finishing) cannot write it twice: the second rename
fails and its copy is discarded. Paths of the private folder in the JSON files the command wrote
(``summary.json`` lists its outputs) are rewritten to the final folder before the rename. A
manifest's columns are those functions' keyword arguments, typed by their parameter tables
(:func:`check_parameters`); every row is checked before anything runs. A failing
recording is reported in ``index.csv``, leaves no folder (partial files discarded), does not stop
the others and is retried by a re-run; a worker that dies is replaced and its task retried on
another worker by the Dask scheduler (``distributed.scheduler.allowed-failures`` times).
"""

from __future__ import annotations

import contextlib
import csv
import glob as _glob
import os
import shutil
import time
import traceback
import uuid
from pathlib import Path

from vibrotrack.pipeline.errors import InputError
from vibrotrack.pipeline.io.outputs import FolderLock, make_folder, repoint_paths
from vibrotrack.pipeline.parameters import parse_parameters
from vibrotrack.pipeline.scaleout.workers import check_client, dask_client, worker_init

__all__ = [
    "read_manifest",
    "process_recording",
    "run_batch",
    "locate_recording",
    "track_recording",
    "check_parameters",
    "INDEX_FIELDS",
]

#: Columns of ``OUT/index.csv``.
INDEX_FIELDS = ("recording", "status", "frames", "seconds", "error")
#: Folder under OUT holding recordings being written.
PARTIAL_DIR = ".partial"
#: Seconds between rewrites of index.csv while a batch runs (and once at the end).
INDEX_INTERVAL_S = 5.0


# --------------------------------------------------------------------------- manifests
def _safe_name(text):
    keep = "".join(c if (c.isalnum() or c in "-_.") else "_" for c in str(text)).strip("._")
    return keep or "recording"


def read_manifest(manifest):
    """The recordings of a manifest, as a list of dicts.

    Parameters
    ----------
    manifest : str, path, or list
        * a CSV file with a header: a column ``recording`` (or ``path``) holding each recording's
          path (relative paths are relative to the CSV's folder), an optional ``name`` column (the
          output folder's name; default the file name without suffix) and any other columns as that
          recording's parameters (keyword arguments of the entry point, ``-`` or ``_``; an empty
          cell means the batch-wide value);
        * a glob pattern (``"archive/*.npy"``): every match, default parameters;
        * a list of paths or of dicts like the CSV's rows.

    Returns
    -------
    list of dict
        ``{"recording": path, "name": str, "params": {column: value}, "where": str}``, names unique;
        ``where`` names the row for messages (``"manifest m.csv, line 3"``).

    Raises
    ------
    InputError
        Missing file, no ``recording`` column, no match for a glob, duplicate names.
    """
    rows = []  # (where, row)
    if isinstance(manifest, (list, tuple)):
        for k, item in enumerate(manifest):
            rows.append((f"manifest item {k}", dict(item) if isinstance(item, dict) else {"recording": os.fspath(item)}))
        base = Path.cwd()
    else:
        text = os.fspath(manifest)
        if text.lower().endswith(".csv") and os.path.isfile(text):
            base = Path(text).resolve().parent
            with open(text, newline="") as f:
                reader = csv.DictReader(f)
                fields = [c.strip() for c in (reader.fieldnames or [])]
                col = "recording" if "recording" in fields else "path" if "path" in fields else None
                if col is None:
                    raise InputError(f"manifest {text}: needs a header with a 'recording' (or 'path') column; "
                                     f"got columns {fields}")
                for i, row in enumerate(reader, start=2):
                    row = {(k or "").strip(): (v or "").strip() for k, v in row.items() if k is not None}
                    if not any(row.values()):
                        continue
                    if not row.get(col):
                        raise InputError(f"manifest {text}, line {i}: empty '{col}' cell")
                    row["recording"] = row.pop(col)
                    rows.append((f"manifest {text}, line {i}", row))
        elif any(c in text for c in "*?["):
            base = Path.cwd()
            rows = [(p, {"recording": p}) for p in sorted(_glob.glob(text))]
            if not rows:
                raise InputError(f"no recording matches the pattern {text!r}")
        elif os.path.exists(text):
            raise InputError(f"manifest {text}: expected a .csv file or a glob pattern")
        else:
            raise InputError(f"manifest {text} does not exist (give a .csv file or a glob pattern)")
    out, seen = [], {}
    for where, row in rows:
        rec = os.fspath(row.pop("recording"))
        path = rec if os.path.isabs(rec) else os.fspath(base / rec)
        name = _safe_name(row.pop("name", "") or Path(rec.rstrip("/\\")).stem or Path(rec).name)
        if name in seen:
            raise InputError(f"two recordings would write the same output folder {name!r}: {seen[name]} and {rec} "
                             "(add a 'name' column to the manifest)")
        seen[name] = rec
        params = {k: v for k, v in row.items() if k and not (isinstance(v, str) and v == "")}
        out.append({"recording": path, "name": name, "params": params, "where": where})
    if not out:
        raise InputError(f"manifest {manifest} lists no recording")
    return out


# --------------------------------------------------------------------------- one recording
def _runner_for(command):
    if callable(command):
        return command
    try:
        return {"locate": locate_recording, "track": track_recording}[command]
    except KeyError:
        raise InputError(f"batch command must be 'locate' or 'track'; got {command!r}") from None


def process_recording(command, recording, name, out_root, params=None, arch=None, run_id=None):
    """One batch task: run one recording into ``out_root/name`` atomically.

    Parameters
    ----------
    command : {"locate", "track"} or callable
        :func:`locate_recording` / :func:`track_recording`, or ``runner(recording, out_dir,
        **params)`` returning a dict with ``frames``, or an object with a ``frames`` attribute
        (``None``: unknown).
    recording : str
        Path of the recording.
    name : str
        Output folder name under ``out_root``.
    out_root : str
        The batch's output folder (shared by all workers).
    params : dict, optional
        Keyword arguments for this recording.
    arch : str, optional
        Backend for the worker (see :func:`worker_init`).
    run_id : str, optional
        The batch run's id: attempts write under ``out_root/.partial/<run_id>/`` (removed by
        :func:`run_batch` at the end, with whatever a killed attempt left there).

    Returns
    -------
    dict
        An ``index.csv`` row: ``status`` is ``done`` or ``failed`` (``error`` says why); never
        raises for a bad recording. A recording found complete (an earlier attempt of this task
        finished before its worker was lost) is ``done`` without writing anything.
    """
    t0 = time.perf_counter()
    final = Path(out_root) / name
    row = {"recording": name, "status": "done", "frames": "", "seconds": "", "error": ""}
    if final.is_dir():
        return row
    tmp = Path(out_root) / PARTIAL_DIR / (run_id or "run") / f"{name}.{uuid.uuid4().hex[:12]}"
    try:
        worker_init(arch)
        tmp.mkdir(parents=True)
        info = _runner_for(command)(recording, os.fspath(tmp), **(params or {})) or {}
        frames = info.get("frames") if isinstance(info, dict) else getattr(info, "frames", None)
        repoint_paths(tmp, tmp, final)
        try:
            os.rename(tmp, final)  # atomic; fails if another attempt finished first
        except OSError:
            if not final.is_dir():
                raise
            shutil.rmtree(tmp, ignore_errors=True)
        row["frames"] = "" if frames is None else int(frames)
    except Exception as exc:  # a bad recording fails alone
        shutil.rmtree(tmp, ignore_errors=True)
        row["status"] = "failed"
        msg = " ".join(str(exc).split()) or type(exc).__name__
        row["error"] = msg if isinstance(exc, (InputError, ValueError, TypeError, OSError)) else \
            f"{type(exc).__name__}: {msg}"
        if os.environ.get("VIBROTRACK_DEBUG"):
            row["error"] += " | " + " ".join(traceback.format_exc().split())
    row["seconds"] = round(time.perf_counter() - t0, 3)
    return row


#: Keyword arguments a manifest row may not set (one backend per worker process; the output is the batch's).
_BATCH_WIDE = ("arch", "out")


def _table(command):
    from vibrotrack.pipeline.fusion.folder import TRACK_PARAMETERS
    from vibrotrack.pipeline.vibration.folder import LOCATE_PARAMETERS

    try:
        return {"locate": LOCATE_PARAMETERS, "track": TRACK_PARAMETERS}[command]
    except KeyError:
        raise InputError(f"batch command must be 'locate' or 'track'; got {command!r}") from None


def check_parameters(command, params, where=""):
    """One recording's parameters (name -> value or text) as the keyword arguments of ``command``.

    Parameters
    ----------
    command : {"locate", "track"}
        :data:`~vibrotrack.pipeline.vibration.folder.LOCATE_PARAMETERS` or
        :data:`~vibrotrack.pipeline.fusion.folder.TRACK_PARAMETERS` types them.
    params : dict
        Names with ``_`` or ``-``; text values (a manifest's cells) are converted.
    where : str
        Where the values come from, for messages (``"manifest m.csv, line 3"``).

    Returns
    -------
    dict
        Typed keyword arguments.

    Raises
    ------
    InputError
        A name the command does not take, one set for the whole batch, or a value of the wrong
        type; the message names ``where`` and the column.
    """
    lead = f"{where}: " if where else ""
    for key in params:
        if str(key).strip().lstrip("-").replace("-", "_") in _BATCH_WIDE:
            raise InputError(f"{lead}column {key!r} is set for the whole batch, not per recording")
    return parse_parameters(_table(command), params, where=where)


def _sequence_defaults(folder, params):
    """``track_to_folder`` parameters for a sequence folder as ``vibrotrack synth av-*`` writes it
    (``visible.npy``, ``acoustic.npy``, ``groundtruth.txt``, ``meta.json``), for those ``params``
    does not give; ``visible`` is the visible video's path."""
    import json

    folder = Path(folder)
    out = {}
    meta = {}
    with contextlib.suppress(OSError, ValueError):
        meta = json.loads((folder / "meta.json").read_text())
    visible = sorted(folder.glob("visible.*"))
    if not visible:
        raise InputError(f"{folder}: a sequence folder needs a visible.* file")
    out["visible"] = os.fspath(visible[0])
    acoustic = sorted(folder.glob("acoustic.*"))
    if "audio" not in params and acoustic:
        out["audio"] = os.fspath(acoustic[0])
    gt = folder / "groundtruth.txt"
    if "groundtruth" not in params and gt.is_file():
        out["groundtruth"] = os.fspath(gt)
    if "init" not in params:
        src = Path(out.get("groundtruth") or params.get("groundtruth") or gt)
        first = ""
        with contextlib.suppress(OSError):
            first = next((ln.strip() for ln in src.read_text().splitlines() if ln.strip()), "")
        if not first:
            raise InputError(f"{folder}: no initial box: give an 'init' column (x,y,w,h) or a groundtruth.txt")
        out["init"] = first
    if "fps" not in params and meta.get("fps_visible"):
        out["fps"] = float(meta["fps_visible"])
    if "audio_fps" not in params and meta.get("fps_acoustic") and ("audio" in out or "audio" in params):
        out["audio_fps"] = float(meta["fps_acoustic"])
    return out


def _worker_arch():
    """The worker's backend (:func:`worker_init`), not its environment's, once initialised."""
    from vibrotrack import kernels

    return kernels.current_arch() if kernels.is_initialized() else None


def locate_recording(recording, out_dir, **params):
    """:func:`~vibrotrack.pipeline.vibration.folder.locate_to_folder` with parameters as values or text.

    Parameters
    ----------
    recording : str or path
    out_dir : str or path
    **params
        Its keyword arguments (``f0=110``, ``half_width="10"``, ``video=True``...), as values or
        text (a manifest's cells). No progress bar unless ``progress`` is given.

    Returns
    -------
    LocateResult
    """
    from vibrotrack.pipeline.vibration.folder import locate_to_folder

    kwargs = {"progress": False, **check_parameters("locate", params, where=os.fspath(recording))}
    return locate_to_folder(recording, out_dir, arch=_worker_arch(), **kwargs)


def track_recording(recording, out_dir, **params):
    """:func:`~vibrotrack.pipeline.fusion.folder.track_to_folder` with parameters as values or text.

    ``recording`` is the visible video, or a sequence folder (``visible.*``, ``acoustic.*``,
    ``groundtruth.txt``, ``meta.json`` as ``vibrotrack synth av-*`` writes them) whose files give
    the parameters ``params`` leaves out. Returns the
    :class:`~vibrotrack.pipeline.fusion.folder.TrackResult`.
    """
    from vibrotrack.pipeline.fusion.folder import track_to_folder

    kwargs = check_parameters("track", params, where=os.fspath(recording))
    visible = recording
    if os.path.isdir(recording):
        found = _sequence_defaults(recording, kwargs)
        visible = found.pop("visible")
        kwargs = {**check_parameters("track", found, where=os.fspath(recording)), **kwargs}
    return track_to_folder(visible, out_dir, arch=_worker_arch(), **kwargs)


# --------------------------------------------------------------------------- batches
def _done_row(folder, name, previous):
    """The ``skipped`` row of a recording found complete: frames and seconds from the previous
    index, else from the files the command wrote (``summary.json``; ``frames.csv`` and
    ``metrics.json``)."""
    import json

    old = previous.get(name, {})
    frames, seconds = old.get("frames", ""), old.get("seconds", "")
    if frames == "" or seconds == "":
        folder = Path(folder)
        info = {}
        for nm in ("summary.json", "metrics.json"):
            with contextlib.suppress(OSError, ValueError):
                info = json.loads((folder / nm).read_text(encoding="utf-8"))
                break
        if frames == "":
            frames = info.get("frames", "")
            if frames == "" and (folder / "frames.csv").is_file():
                with open(folder / "frames.csv", newline="") as f:
                    frames = max(sum(1 for _ in f) - 1, 0)
        if seconds == "":
            seconds = info.get("wall_s", info.get("seconds", ""))
            seconds = round(seconds, 3) if isinstance(seconds, (int, float)) else ""
    return {"recording": name, "status": "skipped", "frames": frames, "seconds": seconds, "error": ""}


def _read_index(path):
    try:
        with open(path, newline="") as f:
            return {r["recording"]: r for r in csv.DictReader(f)}
    except (OSError, KeyError, csv.Error):
        return {}


def _write_index(path, rows):
    path = Path(path)
    tmp = path.with_name(f".{path.name}.{uuid.uuid4().hex[:8]}")
    with open(tmp, "w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=INDEX_FIELDS, extrasaction="ignore")
        w.writeheader()
        for r in rows:
            w.writerow(r)
    os.replace(tmp, path)


def run_batch(manifest, out, command="locate", *, options=None, client=None, scheduler=None, workers=None,
              arch=None, progress=False, connect_s=10.0):
    """Process every recording of a manifest in parallel, one Dask task each.

    Parameters
    ----------
    manifest : str, path or list
        See :func:`read_manifest`.
    out : str or path
        Output folder: ``out/<name>/`` per recording (the entry point's files) and ``out/index.csv``.
    command : {"locate", "track"} or callable
        What to run per recording; a callable ``runner(recording, out_dir, **params)`` runs
        instead (it must be importable or picklable on the workers; its parameters are passed
        unchecked).
    options : dict, optional
        Keyword arguments for every recording; a manifest row's own parameters override them.
    client : distributed.Client, optional
        Where to run. Without it, ``scheduler`` (an address) or a new local cluster of ``workers``
        processes is used and closed afterwards.
    arch : str, optional
        Backend for the workers.
    progress : bool
        Print one line per finished recording.
    connect_s : float
        How long to try to reach ``scheduler`` (nothing is written when it cannot be reached).

    Returns
    -------
    list of dict
        The rows of ``out/index.csv`` in manifest order. Recordings already complete in ``out``
        are ``skipped`` (their frames and seconds carried over from the previous index).

    Raises
    ------
    InputError
        A bad manifest, or a column or option that the command does not take or whose value does
        not convert (naming the manifest, the line and the column), before anything is written.
    """
    records = read_manifest(manifest)
    base = dict(options or {})
    if not callable(command):  # every row's parameters are checked before anything runs
        base = check_parameters(command, base, where="batch options")
        for rec in records:
            rec["params"] = check_parameters(command, rec["params"], where=rec["where"])
    out = Path(out)
    index_path = out / "index.csv"
    previous = _read_index(index_path)
    rows = {}
    todo = []
    for rec in records:
        if (out / rec["name"]).is_dir():
            rows[rec["name"]] = _done_row(out / rec["name"], rec["name"], previous)
        else:
            todo.append(rec)
    with contextlib.ExitStack() as stack:
        if todo and client is None:  # reached before anything is written
            client = stack.enter_context(dask_client(scheduler=scheduler, workers=workers, arch=arch,
                                                     connect_s=connect_s))
        elif todo:
            check_client(client)
        make_folder(out)
        stack.enter_context(FolderLock(out))
        shutil.rmtree(out / PARTIAL_DIR, ignore_errors=True)  # what killed runs left: no other run holds out
        if todo:
            _submit_all(client, command, todo, base, out, arch, rows, records, index_path, progress)
        ordered = [rows[r["name"]] for r in records]
        _write_index(index_path, ordered)
        shutil.rmtree(out / PARTIAL_DIR, ignore_errors=True)
    return ordered


def _submit_all(client, command, todo, base, out, arch, rows, records, index_path, progress):
    """One task per recording of ``todo``; ``rows`` gets each one's index row as it finishes."""
    from distributed import as_completed

    futures = {}
    run_id = uuid.uuid4().hex[:12]
    label = _safe_name(getattr(command, "__name__", command))
    root = os.fspath(out.resolve())
    for rec in todo:
        params = {**base, **rec["params"]}
        fut = client.submit(process_recording, command, rec["recording"], rec["name"], root, params, arch,
                            run_id, pure=False, key=f"vibrotrack-{label}-{rec['name']}-{uuid.uuid4().hex[:8]}")
        futures[fut] = rec
    last_write = time.monotonic()
    for fut in as_completed(list(futures)):
        rec = futures[fut]
        try:
            row = fut.result()
        except Exception as exc:  # the task itself was lost (e.g. workers kept dying)
            row = {"recording": rec["name"], "status": "failed", "frames": "", "seconds": "",
                   "error": f"{type(exc).__name__}: {' '.join(str(exc).split())}"}
        rows[rec["name"]] = row
        fut.release()
        if time.monotonic() - last_write > INDEX_INTERVAL_S:  # progress on disk, O(N) per write
            _write_index(index_path, [rows[r["name"]] for r in records if r["name"] in rows])
            last_write = time.monotonic()
        if progress:
            print(f"{row['status']:>8} {rec['name']} {row['seconds']} s {row['error']}".rstrip(), flush=True)
