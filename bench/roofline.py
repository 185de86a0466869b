"""Rooflines: each measured kernel against the host's memory and vector-arithmetic limits.

Every suite that has one declares ``roofline_work(record)`` next to its benchmark: for one of its
records, the bytes moved to and from memory and the arithmetic operations per unit of work (a
pixel-frame, a correlation output), derived in that function's docstring from the kernel's layout.
The host fingerprint holds the two limits (:func:`vibrotrack.bench.host.host_fingerprint`): the
copy bandwidth with one thread per core and the vector peak measured with every thread. For a
kernel doing ``B`` bytes and ``F`` operations per unit, the roof is

    min(bandwidth / B, peak / F)   units per second,

and the fraction reported is the measured rate over that roof (1 = at the limit). Operations other
than fused multiply-adds count one each while the peak counts a multiply-add as two, so a kernel made
of maxima, divisions and comparisons stays well below 1 even when its arithmetic is the bottleneck.
"""

from __future__ import annotations

import importlib
import json

from vibrotrack.bench.records import is_reference


def suite_work(record):
    """``roofline_work(record)`` of the record's suite module, or None where the suite declares none."""
    try:
        module = importlib.import_module(f"vibrotrack.bench.{record['suite']}")
    except ImportError:
        return None
    declare = getattr(module, "roofline_work", None)
    return declare(record) if declare else None


def limits(host):
    """``(bandwidth GB/s, its label, peak GFLOP/s)`` of a fingerprint: the all-cores copy bandwidth
    where measured, else the one-thread figure; None for what was not measured."""
    host = host or {}
    bw, label = host.get("memory_bandwidth_all_cores_gbs"), "copy, one thread per core"
    if not bw:
        bw, label = host.get("memory_bandwidth_gbs"), "copy, one thread"
    return bw or None, label if bw else None, host.get("vector_peak_gflops") or None


def roofline_rows(records, host, work_of=suite_work):
    """One dict per record of ours (references left out) whose suite declares its work.

    Parameters
    ----------
    records : list of dict
        Benchmark records (:func:`vibrotrack.bench.records.record`) measured on ``host``.
    host : dict
        Their host fingerprint.
    work_of : callable
        ``record -> {"unit", "units_per_item", "bytes", "ops"}`` or None (default: the suite's
        declaration, :func:`suite_work`).

    Returns
    -------
    list of dict
        The record's ``suite``, ``kernel``, ``size``, ``params``, the work, ``rate`` (units/s),
        ``memory_roof`` and ``compute_roof`` (units/s, None where the limit was not measured),
        ``roof`` (the lower), ``bound`` ("memory" or "compute") and ``fraction`` (rate / roof).
    """
    bw, _, peak = limits(host)
    rows = []
    for r in records:
        if is_reference(r["impl"]) or not r.get("median_s"):
            continue
        work = work_of(r)
        if not work:
            continue
        rate = r["items_per_call"] * work["units_per_item"] / r["median_s"]
        mem = bw * 1e9 / work["bytes"] if bw and work["bytes"] else None
        comp = peak * 1e9 / work["ops"] if peak and work["ops"] else None
        roofs = [(v, k) for v, k in ((mem, "memory"), (comp, "compute")) if v]
        roof, bound = min(roofs) if roofs else (None, None)
        rows.append({"suite": r["suite"], "kernel": r["kernel"], "size": r["size"], "params": r["params"],
                     "arch": r.get("arch"), **work, "rate": rate, "memory_roof": mem, "compute_roof": comp,
                     "roof": roof, "bound": bound, "fraction": rate / roof if roof else None})
    return rows


def _g(x):
    """Units per second in G/s (3 significant digits)."""
    return "–" if x is None else f"{x / 1e9:.3g} G/s"


def _n(x):
    return "–" if x is None else f"{x:.3g}"


def roofline_table(records, host, work_of=suite_work, skip_params=()):
    """Markdown roofline of ``records`` on ``host`` (empty string when no record declares its work).

    ``skip_params``: parameter names left out of the table's parameter column (those every row shares).
    """
    rows = roofline_rows(records, host, work_of)
    if not rows:
        return ""
    bw, bw_label, peak = limits(host)
    head = [f"Limits of this host: memory {f'{bw:g} GB/s ({bw_label})' if bw else 'not measured'}; vector "
            f"peak {f'{peak:g} GFLOP/s (float32 multiply-adds, every thread, measured)' if peak else 'not measured'}"
            + (f"; nominal {host['nominal_peak_gflops']:g} GFLOP/s (cores x clock x lanes x 2 FMA ports x 2)"
               if host.get("nominal_peak_gflops") else "") + ".", ""]
    table = []
    for w in rows:
        params = ", ".join(f"{k}={json.dumps(v) if not isinstance(v, str) else v}" for k, v in w["params"].items()
                           if k not in skip_params) or "–"
        table.append([w["suite"], w["kernel"], w["size"], params, w["unit"], _n(w["bytes"]), _n(w["ops"]),
                      _g(w["rate"]), _g(w["memory_roof"]), _g(w["compute_roof"]),
                      "–" if w["fraction"] is None else f"{100 * w['fraction']:.3g} %", w["bound"] or "–"])
    from vibrotrack.bench.report import markdown_table  # the report imports this module

    return "\n".join(head + [markdown_table(table, [
        "suite", "kernel", "size", "params", "unit", "bytes/unit", "ops/unit", "measured", "memory roof",
        "compute roof", "fraction of the lower roof", "bound"])])
