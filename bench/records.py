"""Timing and the records every suite returns.

Method (see ``bench/README.md`` in the source tree): every measured function runs once or more untimed (compilation,
caches), then at least ``repeats`` timed runs, each ending with ``kernels.sync()`` so that
asynchronous GPU work is inside the timed region. We report the median and the interquartile range
of the per-run wall times, and throughput from the median. References (SciPy, OpenCV, Acoular,
NumPy twins) are measured in the same process, on the same inputs, right beside the kernel.

Every suite writes records of one schema (:func:`record`) into one JSON document (:func:`document`).
"""

from __future__ import annotations

import json
import time
from contextlib import contextmanager
from pathlib import Path

import numpy as np

SCHEMA_VERSION = 2


def _sync():
    try:
        from vibrotrack import kernels

        kernels.sync()
    except Exception:  # pragma: no cover
        pass


def time_call(fn, repeats=5, warmup=1, min_time=0.0, sync=True):
    """Time ``fn()``.

    Parameters
    ----------
    fn : callable
        Called with no arguments.
    repeats : int
        Timed runs (at least 5 for reported figures).
    warmup : int
        Untimed runs first; the first one's time is returned as ``first_s`` (it includes
        compilation for a Taichi kernel seen for the first time).
    min_time : float
        Keep repeating past ``repeats`` until this many seconds were timed in all.
    sync : bool
        Call ``kernels.sync()`` inside the timed region.

    Returns
    -------
    dict
        ``first_s``, ``median_s``, ``q1_s``, ``q3_s``, ``iqr_s``, ``runs_s`` (list).
    """
    timing = time_interleaved({"call": fn}, repeats=repeats, warmup=warmup, min_time=min_time, sync=sync)["call"]
    del timing["interleaved"]  # nothing alternated with it
    return timing


def time_interleaved(fns, repeats=5, warmup=1, min_time=0.0, sync=True):
    """Time several callables in alternating rounds: each round calls every one of them once.

    A shared machine has slow spells of ~0.1 s. Timed one after the other, a fast kernel's whole
    median can fall in one and its reference's in none (or the other way round), which moves a
    ratio by 2x from run to run; alternating spreads every spell over all of them alike. The order
    within a round rotates, so no callable always runs right after the same other one.

    Parameters
    ----------
    fns : dict
        ``{name: callable}``, each called with no arguments.
    repeats : int
        Timed rounds (at least 5 for reported figures).
    warmup : int
        Untimed rounds first (each callable's first call is returned as its ``first_s``).
    min_time : float
        Keep adding rounds past ``repeats`` until the timed rounds took this many seconds in all.
    sync : bool or collection of str
        Call ``kernels.sync()`` inside the timed region: for every callable (``True``), none
        (``False``) or those named.

    Returns
    -------
    dict
        ``{name: timing}``, each as :func:`time_call` returns it, with ``interleaved`` naming the
        callables it alternated with.
    """
    names = list(fns)
    synced = set(names) if sync is True else set() if sync is False else set(sync)

    def call(name):
        t0 = time.perf_counter()
        fns[name]()
        if name in synced:
            _sync()
        return time.perf_counter() - t0

    first = {name: None for name in names}
    for i in range(max(warmup, 0)):
        for name in names:
            dt = call(name)
            if i == 0:
                first[name] = dt
    runs = {name: [] for name in names}
    total = 0.0
    r = 0
    while r < repeats or total < min_time:
        for k in range(len(names)):
            name = names[(r + k) % len(names)]
            dt = call(name)
            runs[name].append(dt)
            total += dt
        r += 1
    out = {}
    for name in names:
        q1, med, q3 = np.percentile(runs[name], [25, 50, 75])
        out[name] = {"first_s": first[name], "median_s": float(med), "q1_s": float(q1), "q3_s": float(q3),
                     "iqr_s": float(q3 - q1), "runs_s": [float(v) for v in runs[name]],
                     "interleaved": [n for n in names if n != name]}
    return out


def record(suite, kernel, impl, size, timing, items, unit, params=None, compile_s=None, pixels=None,
           source=None):
    """One benchmark result in the shared schema.

    Parameters
    ----------
    suite : str
        ``vibration``, ``correlation``, ``fusion``, ``acoustic``, ``iir``, ``window``, ``batch``...
    kernel : str
        What was measured (``VibrationFeature``, ``match_template``...).
    impl : str
        ``taichi`` for ours (or a registered variant's name), or the reference's name
        (``scipy``, ``opencv``, ``acoular``, ``numpy``).
    size : str
        Human size label, e.g. ``512x512``.
    timing : dict
        From :func:`time_call`; its times are per call.
    items : float
        Work items per call (frames, maps, recordings) used for throughput.
    unit : str
        Throughput unit, e.g. ``frames/s``.
    params : dict, optional
    compile_s : float, optional
        First-call time minus median (compilation and caches), reported apart.
    pixels : int, optional
        Pixels per item, for throughput-versus-pixels plots.
    source : str or callable, optional
        Where the measured implementation lives (a module name, or the callable itself, whose
        module is taken): tells a Taichi kernel from a NumPy twin standing in under its name.

    A ``timing`` from :func:`time_interleaved` adds ``interleaved_with``: the names of the calls
    timed in the same rounds.
    """
    med = timing["median_s"]
    if compile_s is None and timing.get("first_s") is not None:
        compile_s = max(timing["first_s"] - med, 0.0)
    return {
        "suite": suite,
        "kernel": kernel,
        "impl": impl,
        "size": size,
        "pixels": pixels,
        "params": params or {},
        "items_per_call": items,
        "unit": unit,
        "median_s": med,
        "iqr_s": timing["iqr_s"],
        "q1_s": timing["q1_s"],
        "q3_s": timing["q3_s"],
        "runs": len(timing["runs_s"]),
        "throughput": items / med if med > 0 else None,
        "ms_per_item": 1e3 * med / items if items else None,
        "compile_s": compile_s,
        "source": source_name(source),
        **({"interleaved_with": list(timing["interleaved"])} if timing.get("interleaved") else {}),
    }


def source_name(source):
    if source is None or isinstance(source, str):
        return source
    mod = getattr(source, "__module__", None)
    qual = getattr(source, "__qualname__", None) or getattr(source, "__name__", None)
    return f"{mod}.{qual}" if mod and qual else mod or qual


#: impl names (or their prefix before "-") that are references, not our implementations
REFERENCE_IMPLS = ("scipy", "opencv", "cv2", "acoular", "numpy")


def is_reference(impl):
    """Whether ``impl`` names a reference (``scipy``, ``opencv``, ``numpy-twin``...)."""
    return str(impl).split("-", 1)[0].lower() in REFERENCE_IMPLS


_RUN_OPTIONS = {"references": True, "kernel": None}


@contextmanager
def variant_pass(kernel):
    """While the harness re-runs a suite to measure a variant of ``kernel``: references are not
    wanted (:func:`references_wanted`), nor the suite's other kernels (:func:`kernel_wanted`)."""
    _RUN_OPTIONS.update(references=False, kernel=kernel)
    try:
        yield
    finally:
        _RUN_OPTIONS.update(references=True, kernel=None)


def references_wanted():
    """False while the harness re-runs a suite to measure a registered variant.

    Suites may skip timing their references then (they were measured in the main pass); the
    harness drops reference records of variant passes either way.
    """
    return _RUN_OPTIONS["references"]


def kernel_wanted(name):
    """False for kernels other than the one a variant pass measures (suites may skip those)."""
    return _RUN_OPTIONS["kernel"] in (None, name)


def square_sizes(sizes, default):
    """Frame shapes ``[(H, W), ...]`` from ``--sizes`` items: ``512`` -> 512x512, ``"640x480"`` -> (480, 640).

    ``sizes=None`` gives ``default`` (a list of ints or ``(H, W)`` tuples), converted the same way.
    """
    out = []
    for s in (default if sizes is None else sizes):
        if isinstance(s, (tuple, list)) and len(s) == 2:
            out.append((int(s[0]), int(s[1])))
        elif isinstance(s, (int, np.integer)) or (isinstance(s, str) and s.strip().isdigit()):
            out.append((int(s), int(s)))
        elif isinstance(s, str) and "x" in s.lower():
            w, h = s.lower().split("x", 1)
            out.append((int(h), int(w)))
        else:
            raise ValueError(f"size must be N (an N x N frame) or WxH; got {s!r}")
        if out[-1][0] < 1 or out[-1][1] < 1:
            raise ValueError(f"size must be positive; got {s!r}")
    return out


def size_label(shape):
    """``(H, W)`` -> ``"WxH"`` (width first, as image sizes are written)."""
    return f"{shape[1]}x{shape[0]}"


def document(suite, results, notes=None, host=None):
    """The JSON document of one suite on one backend: schema version, machine, results.

    ``host`` is the fingerprint of :func:`vibrotrack.bench.host.host_fingerprint` (measured once by
    the harness and handed to its workers); by default it is taken here, without a bandwidth figure.
    """
    from vibrotrack.bench.host import machine_info

    return {"schema": SCHEMA_VERSION, "suite": suite, "machine": machine_info(host),
            "created": time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime()), "results": results,
            "notes": notes or []}


def save(doc, path):
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps(doc, indent=2))
    return path
