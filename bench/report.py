"""Markdown of benchmark runs: a table per suite, the vibration paper's Table 1 layout, the
generated performance page (``docs/performance.md``), figures grouped by host.

Ratios are taken only between records measured in one process (same suite document): never
across backends' processes, never across hosts.
"""

from __future__ import annotations

import json
import os
from pathlib import Path

from vibrotrack.bench import HarnessError
from vibrotrack.bench.host import host_key, host_label, machine_identity
from vibrotrack.bench.records import is_reference
from vibrotrack.bench.roofline import limits, roofline_table

#: the vibration paper, Table 1 (docs/method.md §1): whole feature on an i7-4820K (2013), p = 4, CPU
PAPER_TABLE1 = {
    "label": "the vibration paper (i7-4820K, 2013, CPU)",
    "side": [64, 128, 256, 512, 1024, 2048],
    "ms_per_frame": [0.16, 0.66, 2.69, 10.47, 39.78, 157.38],
    "frames_per_s": [6143, 1517, 372, 96, 25, 6],
}


def markdown_table(rows, headers):
    """A GitHub Markdown table from a list of row lists."""
    out = ["| " + " | ".join(headers) + " |", "|" + "---|" * len(headers)]
    out += ["| " + " | ".join(str(c) for c in r) + " |" for r in rows]
    return "\n".join(out)


def _arch_labels(run_doc):
    """``{id(doc): label}``: the arch, or ``arch @ device`` where merged runs hold that arch from several machines."""
    seen = {}
    for doc in run_doc["documents"]:
        seen.setdefault(doc["machine"].get("arch") or "?", set()).add(machine_identity(doc["machine"]))
    labels = {}
    for doc in run_doc["documents"]:
        arch = doc["machine"].get("arch") or "?"
        ambiguous = len(seen[arch]) > 1
        labels[id(doc)] = f"{arch} @ {doc['machine'].get('device') or doc['machine'].get('cpu')}" if ambiguous else arch
    return labels


def flat_records(run_doc):
    """Flat records with ``arch`` (label of the process that measured them) and ``device``."""
    rows = []
    labels = _arch_labels(run_doc)
    for doc in run_doc["documents"]:
        for r in doc["results"]:
            rows.append({**r, "arch": labels[id(doc)], "device": doc["machine"].get("device")})
    return rows


def arch_ranks(run_doc):
    labels = _arch_labels(run_doc)
    order = {}
    for doc in run_doc["documents"]:
        arch = doc["machine"].get("arch")
        rank = run_doc["archs"].index(arch) if arch in run_doc["archs"] else len(run_doc["archs"])
        order.setdefault(labels[id(doc)], (rank, len(order)))
    return {label: i for i, label in enumerate(sorted(order, key=order.get))}


def _pkey(params):
    return json.dumps(params, sort_keys=True, default=str)


def telling_keys(rows):
    """Param keys that vary among records of one (arch, suite, kernel, impl, size): they tell lines apart."""
    groups = {}
    for r in rows:
        groups.setdefault((r["arch"], r["suite"], r["kernel"], r["impl"], r["size"]), []).append(r["params"])
    keys = {}
    for (arch, suite, kernel, impl, size), plist in groups.items():
        ks = keys.setdefault((suite, kernel), set())
        for k in {k for p in plist for k in p}:
            if len({json.dumps(p.get(k), sort_keys=True, default=str) for p in plist}) > 1:
                ks.add(k)
    return keys


def telling_params(r, dkeys):
    keys = sorted(dkeys.get((r["suite"], r["kernel"]), ()))
    return tuple((k, json.dumps(r["params"].get(k), default=str)) for k in keys)


def _references_for(r, rows, dkeys):
    """Reference records measured beside ``r`` (same process, suite, kernel, size, same telling params)."""
    same = [q for q in rows if is_reference(q["impl"]) and q["arch"] == r["arch"] and q["suite"] == r["suite"]
            and q["kernel"] == r["kernel"] and q["size"] == r["size"]]
    exact = [q for q in same if _pkey(q["params"]) == _pkey(r["params"])]
    if exact:
        return exact
    dp = telling_params(r, dkeys)
    return [q for q in same if telling_params(q, dkeys) == dp]


def _num(x, digits=3):
    if x is None:
        return "–"
    if x == 0:
        return "0"
    if abs(x) >= 10 ** digits:
        return f"{x:,.0f}"
    return f"{x:.{digits}g}"


def _ratio(x):
    """A speed ratio with 3 significant digits: 0.0535×, 1.86×, 413×."""
    text = f"{x:.3g}"
    return f"{x:,.0f}×" if x >= 1 and "e" in text else f"{text}×"  # 999.7 is "1e+03" in 3 digits


def _ms(seconds):
    return _num(None if seconds is None else 1e3 * seconds)


def _params_text(params, skip=(), limit=70):
    text = ", ".join(f"{k}={v}" for k, v in params.items() if k not in skip)
    return (text if len(text) <= limit else text[: limit - 1] + "…") or "–"


def _constant_params(rows):
    """``{kernel: {key: value}}`` of the params every record of that kernel shares."""
    out = {}
    for kernel in dict.fromkeys(r["kernel"] for r in rows):
        plist = [r["params"] for r in rows if r["kernel"] == kernel]
        common = {}
        for k, v in plist[0].items():
            if all(k in p and _pkey(p[k]) == _pkey(v) for p in plist[1:]):
                common[k] = v
        out[kernel] = common
    return out


def is_stand_in(r):
    """The 'taichi' record measured a NumPy/SciPy twin standing in under the public name."""
    src = r.get("source") or ""
    return r["impl"] == "taichi" and ("._ref_" in src or ".reference." in src)


def impl_label(r):
    return r["impl"] + ("†" if is_stand_in(r) else "")


def _size_sort(rows):
    return lambda s: min((q["pixels"] or 0) for q in rows if q["size"] == s)


def _order_impls(impls):
    return sorted(impls, key=lambda i: (is_reference(i), i != "taichi", i))


def suite_table(run_doc, suite):
    """Markdown table of one suite: every record, its throughput and its ratio to each reference."""
    rows = [r for r in flat_records(run_doc) if r["suite"] == suite]
    if not rows:
        return ""
    dkeys = telling_keys(rows)
    arch_order = arch_ranks(run_doc)
    kernels_order = list(dict.fromkeys(r["kernel"] for r in rows))
    sizes_sorted = sorted({r["size"] for r in rows}, key=_size_sort(rows))
    impl_order = _order_impls({r["impl"] for r in rows})
    rows.sort(key=lambda r: (kernels_order.index(r["kernel"]), sizes_sorted.index(r["size"]), telling_params(r, dkeys),
                             arch_order.get(r["arch"], 99), impl_order.index(r["impl"])))
    const = _constant_params(rows)
    out = []
    for r in rows:
        if is_reference(r["impl"]):
            ratio = "(reference)"
        else:
            refs = sorted(_references_for(r, rows, dkeys), key=lambda q: -(q["throughput"] or 0))
            parts = [f"{_ratio(r['throughput'] / q['throughput'])} {q['impl']}" for q in refs
                     if r["throughput"] and q["throughput"]]  # the fastest reference first
            ratio = "; ".join(parts) or "–"
        out.append([r["kernel"], r["size"], _params_text(r["params"], skip=const[r["kernel"]]), r["arch"],
                    impl_label(r),
                    _ms(r["median_s"]), _ms(r["iqr_s"]), f"{_num(r['throughput'])} {r['unit']}",
                    _num(r["ms_per_item"]), ratio, _num(r["compile_s"], 2), r["runs"]])
    shared = [f"- {k}: {_params_text(v, limit=400)}" for k, v in const.items() if v]
    head = (["Parameters shared by every row of a kernel:", ""] + shared + [""]) if shared else []
    return "\n".join(head + [markdown_table(
        out, ["kernel", "size", "other params", "process arch", "impl", "median ms/call", "IQR ms", "throughput",
              "ms/item", "ours / reference", "compile s", "runs"])])


def _vibration_rows(run_doc):
    rows = [r for r in flat_records(run_doc) if r["suite"] == "vibration"]
    feat = [r for r in rows if r["kernel"] == "VibrationFeature"]
    return feat or rows


def vibration_table(run_doc):
    """The vibration paper's Table 1 layout: sizes as columns, ms/frame and frames/s rows, the paper's figures last."""
    rows = _vibration_rows(run_doc)
    if not rows:
        return ""
    dkeys = telling_keys(rows)
    paper = {s * s: (ms, fps) for s, ms, fps in zip(PAPER_TABLE1["side"], PAPER_TABLE1["ms_per_frame"],
                                                    PAPER_TABLE1["frames_per_s"])}
    cols = {}  # pixels -> label
    for s in PAPER_TABLE1["side"]:
        cols[s * s] = f"{s}×{s}"
    for r in rows:
        if r["pixels"] and r["pixels"] not in cols:
            cols[r["pixels"]] = r["size"].replace("x", "×")
    pix = sorted(cols)
    arch_order = arch_ranks(run_doc)
    impl_order = _order_impls({r["impl"] for r in rows})
    lines = {}
    for r in rows:
        key = (arch_order.get(r["arch"], 99), impl_order.index(r["impl"]), r["kernel"], telling_params(r, dkeys),
               r["arch"], impl_label(r), r["device"])
        lines.setdefault(key, {})[r["pixels"]] = r
    table = []
    for key in sorted(lines):
        _, _, kernel, dp, arch, label, device = key
        by_pix = lines[key]
        extra = "".join(f", {k}={json.loads(v)}" for k, v in dp)
        who = (f"{label} (reference, CPU, beside {arch}{extra})" if is_reference(label)
               else f"{label} ({arch}, {device or arch}{extra})")
        if kernel != "VibrationFeature":
            who = f"{kernel}: {who}"
        table.append([f"ms/frame, {who}"] + [_num(by_pix[p]["ms_per_item"]) if p in by_pix else "–" for p in pix])
        table.append([f"frames/s, {who}"] + [_num(by_pix[p]["throughput"]) if p in by_pix else "–" for p in pix])
    # the paper's figures as printed
    table.append([f"ms/frame, {PAPER_TABLE1['label']}"] + [f"{paper[p][0]:g}" if p in paper else "–" for p in pix])
    table.append([f"frames/s, {PAPER_TABLE1['label']}"] + [f"{paper[p][1]:,}" if p in paper else "–" for p in pix])
    return markdown_table(table, ["image size"] + [cols[p] for p in pix])


def document_host(doc):
    """The host fingerprint of a suite document (None for documents written without one)."""
    return doc["machine"].get("host")


def split_by_host(run_doc):
    """``[(host, run document holding only that host's suite documents), ...]`` in order of appearance.

    ``host`` is the fingerprint, or for documents without one ``{"cpu_model": ..., "cores": ...}``
    from their machine record with ``"recorded": False``.
    """
    groups = {}
    for doc in run_doc["documents"]:
        fp = document_host(doc)
        if fp is None:
            m = doc["machine"]
            fp = {"cpu_model": m.get("cpu"), "cores": m.get("cores"), "platform": m.get("platform"),
                  "taichi": m.get("taichi"), "recorded": False}
            key = ("unrecorded", m.get("platform"), m.get("cpu"), m.get("cores"))
        else:
            key = host_key(fp)
        groups.setdefault(key, (fp, []))[1].append(doc)
    out = []
    for fp, docs in groups.values():
        out.append((fp, {**run_doc, "documents": docs,
                         "suites": [s for s in run_doc["suites"] if any(d["suite"] == s for d in docs)]}))
    return out


def describe_host(host):
    """One line naming a host, with its measured bandwidth and load when they were recorded."""
    if host.get("recorded") is False:
        return (f"{host.get('cpu_model')}, {host.get('cores')} cores, {host.get('platform')}, Taichi "
                f"{host.get('taichi')} (recorded before the harness took host fingerprints: ISA flags, "
                "caches and LLVM version unknown)")
    text = host_label(host)
    if host.get("memory_bandwidth_gbs"):
        text += f"; copy bandwidth {host['memory_bandwidth_gbs']:g} GB/s (one thread, measured by the harness)"
    if host.get("load_average") is not None:
        text += f"; load average {host['load_average']:g} when the run started"
    return text


def _software_line(run_doc):
    host = run_doc.get("host", {})
    commit = host.get("git_commit")
    return (f"- software: {host.get('platform')}; Python {host.get('python')}, Taichi {host.get('taichi')}, "
            f"NumPy {host.get('numpy')}, SciPy {host.get('scipy')}, OpenCV {host.get('opencv')}, Acoular "
            f"{host.get('acoular')}; git {commit or 'unknown (not a git checkout)'}"
            f"{' (with uncommitted changes)' if host.get('git_dirty') else ''}")


def _backends_line(run_doc):
    devices = dict.fromkeys((d["machine"].get("arch"), d["machine"].get("device")) for d in run_doc["documents"])
    return ["- backends: " + "; ".join(f"{a}: {dev}" for a, dev in devices)] if devices else []


def _header_lines(run_doc):
    lines = [f"- created {run_doc['created']} by `{run_doc.get('command', '')}`"
             + (" — **quick configuration: tiny sizes, figures not meaningful**" if run_doc.get("quick") else "")]
    lines.append(_software_line(run_doc))
    lines += [f"- {n}" for n in run_doc.get("notes", [])]
    return lines


def _suite_sections(run_doc, h, plot_by_suite, rel_to):
    out = []
    for suite in run_doc["suites"]:
        table = suite_table(run_doc, suite)
        if not table:
            continue
        out += [f"{h} {suite}", ""]
        if suite == "vibration":
            out += ["Laid out like the vibration paper's Table 1 (whole feature per frame):", "",
                    vibration_table(run_doc), ""]
        out += [table, ""]
        if suite in plot_by_suite:
            p = plot_by_suite[suite]
            rel = os.path.relpath(p, rel_to) if rel_to else str(p)
            out += [f"![{suite}: throughput against pixels]({rel})", ""]
    return out


def render_markdown(run_doc, plots=(), rel_to=None, heading="#"):
    """The whole report: header, per host every suite's table, the vibration Table 1 layout, plots, errors.

    With documents from several hosts (merged runs), each host gets a section of its own; plots are
    drawn for runs of one host only.
    """
    h = heading
    out = [f"{h} Benchmark results", ""] + _header_lines(run_doc) + [""]
    for note in _footnotes(run_doc):
        out += [note, ""]
    if run_doc["errors"]:
        out += [f"{h}# Failures", ""]
        out += [f"- {e['arch']}, {e['suite'] or '(all suites)'}: {e['error']}" for e in run_doc["errors"]] + [""]
    groups = split_by_host(run_doc)
    if len(groups) == 1:
        host, sub = groups[0]
        out += [f"- host: {describe_host(host)}"] + _backends_line(sub) + [""]
        out += _suite_sections(sub, h + "#", {Path(p).stem: Path(p) for p in plots}, rel_to)
    else:
        for host, sub in groups:
            out += [f"{h}# Host: {host_title(host)}", "", f"- host: {describe_host(host)}"]
            out += _backends_line(sub) + [""]
            out += _suite_sections(sub, h + "##", {}, rel_to)
    return "\n".join(out).rstrip() + "\n"


def _footnotes(run_doc):
    rows = flat_records(run_doc)
    notes = ["Times are per call (median of >= 5 timed runs after warm-up, synchronised inside the timed "
             "region); throughput = items per call / median; compile s = first call minus median, excluded "
             "from the timed runs. References run on the host CPU inside each backend's process; each "
             "backend's ratio is against the references timed beside it, the fastest first (the ratio to "
             "quote: a streaming twin and the fastest plain NumPy/SciPy/OpenCV formulation are both timed)."]
    def short_chunks(rows):  # of one host: references are matched within a host's records
        dkeys = telling_keys(rows)
        return any(shorter_reference_chunk(r, best) for r in rows if not is_reference(r["impl"])
                   for best in [fastest_reference(r, rows, dkeys)] if best is not None)

    if any(short_chunks(flat_records(sub)) for _, sub in split_by_host(run_doc)):
        notes.append("‡ some references ran shorter chunks than ours (a smaller chunk_frames; marked ‡ with "
                     "their frames per call in the tables of ratios) and paid their windows' history on each "
                     "call: those ratios overstate ours. The vibration suite's references run ours' chunk "
                     "length, on a strip of the frame where needed, since commit 8fa8c14.")
    stand_ins = sorted({r["kernel"] for r in rows if is_stand_in(r)})
    if stand_ins:
        notes.append("† the public name pointed at its NumPy/SciPy twin in this run (no Taichi kernel behind it): "
                     f"{', '.join(stand_ins)}; its ratio is twin against twin.")
    return notes


def shorter_reference_chunk(r, ref):
    """Frames per call of reference record ``ref`` where it ran shorter chunks than ours' ``r``
    (``chunk_frames`` in both records' params), else None. A streaming reference pays its windows'
    history on every call, so a ratio against shorter chunks overstates ours (the vibration suite
    before its references ran ours' chunk length)."""
    mine, theirs = r.get("params", {}).get("chunk_frames"), ref.get("params", {}).get("chunk_frames")
    if isinstance(mine, (int, float)) and isinstance(theirs, (int, float)) and theirs < mine:
        return theirs
    return None


def fastest_reference(r, rows, dkeys):
    """The fastest reference record measured beside ``r`` (same process and configuration), or None."""
    refs = [q for q in _references_for(r, rows, dkeys) if q["throughput"]]
    return max(refs, key=lambda q: q["throughput"], default=None)


def _peer_table(rows, run_doc):
    """Rows of the compact per-suite table: ours, every reference beside it, the ratio to the fastest."""
    dkeys = telling_keys(rows)
    sizes_sorted = sorted({r["size"] for r in rows}, key=_size_sort(rows))
    ranks = arch_ranks(run_doc)
    kernels_order = list(dict.fromkeys(r["kernel"] for r in rows))
    ours = [r for r in rows if not is_reference(r["impl"])]
    ours.sort(key=lambda r: (kernels_order.index(r["kernel"]), telling_params(r, dkeys), sizes_sorted.index(r["size"]),
                             ranks.get(r["arch"], 99), r["impl"] != "taichi", r["impl"]))
    table = []
    for r in ours:
        refs = _references_for(r, rows, dkeys)
        best = fastest_reference(r, rows, dkeys)
        extra = ", ".join(f"{k}={json.loads(v)}" for k, v in telling_params(r, dkeys))
        short = shorter_reference_chunk(r, best) if best is not None else None
        table.append([r["kernel"] + (f" ({extra})" if extra else ""), r["size"], r["arch"], impl_label(r),
                      f"{_num(r['throughput'])} {r['unit']}",
                      "; ".join(f"{q['impl']}: {_num(q['throughput'])}" for q in refs) or "–",
                      f"{_ratio(r['throughput'] / best['throughput'])} {best['impl']}"
                      + (f" ‡ ({_num(short)}-frame chunks)" if short else "")
                      if best is not None and r["throughput"] else "–"])
    return markdown_table(table, ["kernel", "size", "backend", "impl", "throughput", "references (same process)",
                                  "ours / fastest reference"])


def _measured(value, unit):
    return f"{value:g} {unit}" if value else "not measured"


def _roofline_section(rows, host, heading=True, caption=None):
    """The host's roofline over every suite's records (empty when no suite declares its work); with
    ``heading`` False, the table alone; ``caption``, a line before the table."""
    table = roofline_table(rows, host, skip_params=("fs", "f0", "half_width"))
    if not table:
        return []
    if caption:
        table = f"{caption}\n\n{table}"
    if not heading:
        return [table, ""]
    return ["### Roofline", "",
            "Bytes and operations per unit of work are declared beside each suite (`roofline_work` in "
            "`bench/<suite>.py`, derivations in its docstring); the memory roof is the bandwidth over the "
            "bytes, the compute roof the vector peak over the operations, and the fraction is the measured "
            "rate over the lower of the two (`vibrotrack.bench.roofline`).", "", table, ""]


def _fingerprint_table(host):
    if host.get("recorded") is False:
        return describe_host(host)
    caches = ", ".join(f"{k} {v}" for k, v in (host.get("caches") or {}).items()) or "unknown"
    bw = host.get("memory_bandwidth_gbs")
    rows = [["CPU", f"{host.get('cpu_model')} ({host.get('vendor')}, family {host.get('cpu_family')}, model "
                    f"{host.get('model')}, stepping {host.get('stepping')})"],
            ["logical cores", host.get("cores")],
            ["vector ISA (from /proc/cpuinfo)", " ".join(host.get("isa") or ()) or "none of those looked for"],
            ["caches (cpu0)", caches],
            ["memory copy bandwidth, one thread", f"{bw:g} GB/s" if bw else "not measured"],
            ["memory copy bandwidth, one thread per core", _measured(host.get("memory_bandwidth_all_cores_gbs"), "GB/s")],
            ["vector peak, float32 multiply-adds on every thread (Taichi)",
             _measured(host.get("vector_peak_gflops"), "GFLOP/s")],
            ["nominal vector peak (cores x clock x lanes x 2 FMA ports x 2)",
             _measured(host.get("nominal_peak_gflops"), "GFLOP/s")],
            ["Taichi / LLVM", f"{host.get('taichi')} / {host.get('llvm')}"],
            ["load average at the start", host.get("load_average")]]
    return markdown_table(rows, ["", "this host"])


def host_title(host):
    """``"CPU model (family F model M), N cores"``: hosts of one model name (several AMD EPYC
    generations) told apart by their CPUID family and model."""
    ident = ""
    if host.get("cpu_family") and host.get("model"):
        ident = f" (family {host['cpu_family']} model {host['model']})"
    return f"{host.get('cpu_model')}{ident}, {host.get('cores')} cores"


def render_performance_page(run_doc, source=None, rel_to=None):
    """``docs/performance.md``: per host, its fingerprint and per suite ours against the references
    timed in the same process, with the ratio to the fastest of them.

    Parameters
    ----------
    run_doc : dict
        A run document (possibly merged from several runs and hosts).
    source : str, optional
        Where the run document lies, said in the page.
    rel_to : path, optional
        Folder the page is written to (for the relative links to plots).
    """
    out = ["# Performance", "",
           f"_Generated by `vibrotrack bench --write-docs`{f' from `{source}`' if source else ''}; "
           "regenerate it rather than editing it by hand._", "",
           "Every figure below was measured by the harness (`vibrotrack bench`; method in `bench/README.md`): "
           "medians of at least 5 timed calls after warm-up, each reference timed in the same process on the "
           "same inputs. Figures are grouped by host and a ratio is only ever taken within one process, so "
           "never across hosts or backends. The fastest reference of a kernel is its strongest plain "
           "NumPy/SciPy/OpenCV/Acoular formulation; the ratio to it is the one to quote.", ""]
    out += _header_lines(run_doc) + [""]
    for note in _footnotes(run_doc)[1:]:
        out += [note, ""]
    if run_doc["errors"]:
        out += ["Failures in that run: " + "; ".join(f"{e['arch']}/{e['suite'] or 'all'}: {e['error'][:160]}"
                                                     for e in run_doc["errors"]), ""]
    for host, sub in split_by_host(run_doc):
        out += [f"## Host: {host_title(host)}", "", _fingerprint_table(host), ""]
        out += _backends_line(sub) + [""]
        rows_all = flat_records(sub)
        # each suite's records against the limits measured in its own run: merged runs of one host
        # measured its bandwidth more than once, and a kernel's fraction is of the limit beside it
        by_limits = {}
        for doc in sub["documents"]:
            fp = document_host(doc) or host
            by_limits.setdefault(limits(fp), (fp, []))[1].append(doc)
        shown = False
        for fp, docs in by_limits.values():
            suites = ", ".join(dict.fromkeys(d["suite"] for d in docs))
            caption = f"Suites {suites}, against the limits measured in their run:" if len(by_limits) > 1 else None
            section = _roofline_section(flat_records({**sub, "documents": docs}), fp, heading=not shown,
                                        caption=caption)
            out += section
            shown = shown or bool(section)
        for suite in sub["suites"]:
            rows = [r for r in rows_all if r["suite"] == suite]
            if not rows:
                continue
            out += [f"### {suite}", ""]
            if suite == "vibration":
                out += [vibration_table(sub), ""]
            out += [_peer_table(rows, sub), ""]
    return "\n".join(out).rstrip() + "\n"


def write_performance_page(run_doc, path, source=None):
    """Write :func:`render_performance_page` to ``path`` (replacing it whole). Returns the path."""
    path = Path(path)
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        tmp = path.with_name(path.name + ".part")
        tmp.write_text(render_performance_page(run_doc, source=source, rel_to=path.parent))
        os.replace(tmp, path)
    except OSError as exc:
        raise HarnessError(f"cannot write the performance page {path}: {exc}") from None
    return path
