"""The benchmark harness: every suite, on every requested backend, in one run.

``python bench/harness.py [SUITE ...] [--arch cpu,vulkan] [--sizes ...] [--quick] [--out DIR]``
(or ``vibrotrack bench ...``, the same options) runs the suites ``bench/<SUITE>.py`` (any module
here that defines ``run_suite(quick=False, sizes=None)``) on every backend, each suite on each
backend in its own worker process (``python bench/harness.py --worker JOB.json``: Taichi cannot be
re-initialised in one process, and a crash or a timeout then costs one suite only), merges the per-suite JSON documents into one run document, validates everything
against ``bench/schema.json``, and writes

* ``OUT/bench.json``: the run document (schema: ``run_document``), holding every suite document;
* ``OUT/<arch>/<suite>.json``: each suite document on its own (schema: ``suite_document``);
* ``OUT/bench.md``: Markdown tables (throughput and ratio to the reference per kernel, size and
  backend; the vibration feature laid out like the vibration paper's Table 1 with the paper's figures);
* ``OUT/plots/<suite>.png``: throughput against pixels, log-log, one line per backend and reference.

Registered variants (see ``bench/variants.py``) are measured in the same workers.
"""

from __future__ import annotations

import argparse
import importlib
import json
import os
import re
import shlex
import subprocess
import sys
import tempfile
import threading
import time
from contextlib import contextmanager
from pathlib import Path

BENCH_DIR = Path(__file__).resolve().parent
if str(BENCH_DIR) not in sys.path:
    sys.path.insert(0, str(BENCH_DIR))

import _common  # noqa: E402
from _common import is_reference, markdown_table  # noqa: E402

SCHEMA_PATH = BENCH_DIR / "schema.json"
#: suites listed first, in this order; any other bench module with run_suite follows alphabetically
SUITE_ORDER = ["vibration", "iir", "window", "correlation", "acoustic", "fusion"]
NOT_SUITES = {"harness", "variants"}
README_START, README_END = "<!-- bench:start -->", "<!-- bench:end -->"

#: the vibration paper, Table 1 (docs/method.md §1): whole feature on an i7-4820K (2013), p = 4, CPU
PAPER_TABLE1 = {
    "label": "the vibration paper (i7-4820K, 2013, CPU)",
    "side": [64, 128, 256, 512, 1024, 2048],
    "ms_per_frame": [0.16, 0.66, 2.69, 10.47, 39.78, 157.38],
    "frames_per_s": [6143, 1517, 372, 96, 25, 6],
}


class HarnessError(ValueError):
    """Bad request to the harness (unknown suite, bad sizes, unreadable results)."""


# --------------------------------------------------------------------------- discovery, options
def discover_suites(bench_dir=BENCH_DIR):
    """Names of the suite modules in ``bench_dir``: ``NAME.py`` defining ``run_suite``, in report order."""
    found = []
    for p in Path(bench_dir).glob("*.py"):
        name = p.stem
        if name.startswith("_") or name in NOT_SUITES or not name.isidentifier():
            continue
        try:
            text = p.read_text(encoding="utf-8", errors="replace")
        except OSError:
            continue
        if re.search(r"^def run_suite\s*\(", text, re.M):
            found.append(name)
    return sorted(found, key=lambda n: (SUITE_ORDER.index(n) if n in SUITE_ORDER else len(SUITE_ORDER), n))


def parse_archs(text):
    """``"cpu,vulkan"`` -> ``["cpu", "vulkan"]`` (checked against ``kernels.ARCHS``)."""
    from vibrotrack.kernels import ARCHS

    archs = [a.strip().lower() for a in str(text).split(",") if a.strip()]
    if not archs:
        raise HarnessError(f"--arch needs a comma list of backends ({', '.join(ARCHS)}); got {text!r}")
    bad = [a for a in archs if a not in ARCHS]
    if bad:
        raise HarnessError(f"unknown arch {', '.join(map(repr, bad))}: expected a comma list of {', '.join(ARCHS)}")
    return list(dict.fromkeys(archs))


def _size_item(tok):
    tok = tok.strip()
    if re.fullmatch(r"\d+", tok):
        return int(tok)
    if re.fullmatch(r"\d+[xX]\d+", tok):
        return tok.lower()
    if re.fullmatch(r"[A-Za-z0-9_.:-]+", tok):
        return tok  # a suite-specific size name (e.g. a configuration label)
    raise HarnessError(f"--sizes item must be N (N x N frames), WxH or a suite's size name; got {tok!r}")


def parse_sizes(items, suites):
    """``--sizes`` options -> ``{suite: [size, ...]}``.

    Each option is ``a,b,c`` (for every suite) or ``SUITE=a,b,c`` (for that suite; wins over the
    general list). Items are ints (``512`` = 512 x 512 frames) or strings (``640x480``, names).
    """
    general, per_suite = None, {}
    for item in items or []:
        m = re.fullmatch(r"\s*([A-Za-z_][A-Za-z0-9_]*)\s*=(.*)", item)
        target, body = (m.group(1), m.group(2)) if m else (None, item)
        vals = [_size_item(t) for t in body.split(",") if t.strip()]
        if not vals:
            raise HarnessError(f"--sizes {item!r} lists no size")
        if target is None:
            general = (general or []) + vals
        else:
            if target not in suites:
                raise HarnessError(f"--sizes {item!r}: {target!r} is not one of the suites run ({', '.join(suites)})")
            per_suite.setdefault(target, []).extend(vals)
    return {s: per_suite.get(s, general) for s in suites}


# --------------------------------------------------------------------------- worker (one arch)
@contextmanager
def _patched_kernel(name, impl):
    """Point the public name ``vibrotrack.kernels.<name>`` at ``impl`` for a variant pass."""
    from vibrotrack import kernels

    if name not in getattr(kernels, "_LAZY", {}) and not hasattr(kernels, name):
        raise HarnessError(f"variant for {name!r}: vibrotrack.kernels has no public name {name!r}")
    missing = object()
    old = kernels.__dict__.get(name, missing)
    setattr(kernels, name, impl)
    try:
        yield
    finally:
        if old is missing:
            delattr(kernels, name)  # the lazy loader brings the real one back on next access
        else:
            setattr(kernels, name, old)


def _write_json(path, obj):
    path = Path(path)
    tmp = path.with_suffix(path.suffix + ".part")
    tmp.write_text(json.dumps(obj, indent=1))
    os.replace(tmp, path)


def worker_main(job_path):
    """Run the suites of one job in this process, on the job's arch; write the results file.

    Returns the exit status: 0 all suites ran, 1 some failed, 3 the arch does not initialise.
    """
    import traceback

    import variants
    from vibrotrack import kernels

    job = json.loads(Path(job_path).read_text())
    arch, out = job["arch"], job["out"]
    result = {"arch": arch, "documents": [], "errors": []}
    try:
        kernels.init(arch)
    except Exception as exc:  # BackendError, or a crash report from Taichi
        result["errors"].append({"arch": arch, "suite": None, "error": " ".join(str(exc).split())})
        _write_json(out, result)
        return 3
    for spec in job.get("variants", []):
        try:
            variants.load_spec(spec)
        except Exception as exc:
            result["errors"].append({"arch": arch, "suite": None,
                                     "error": f"--variant {spec}: {type(exc).__name__}: {exc}"})
    _write_json(out, result)
    status = 0
    for suite in job["suites"]:
        t0 = time.perf_counter()
        print(f"[bench {arch}] {suite} ...", file=sys.stderr, flush=True)
        try:
            mod = importlib.import_module(suite)
            if not callable(getattr(mod, "run_suite", None)):
                raise HarnessError(f"bench/{suite}.py defines no run_suite(quick, sizes)")
            sizes = job["sizes"].get(suite)
            records = list(mod.run_suite(quick=job["quick"], sizes=sizes))
            notes = []
            measured = {r.get("kernel") for r in records}
            for kernel, named in sorted(variants.all_variants().items()):
                if kernel not in measured:
                    continue
                for vname, impl in named.items():
                    print(f"[bench {arch}] {suite}: variant {vname!r} of {kernel}", file=sys.stderr, flush=True)
                    _common._RUN_OPTIONS.update(references=False, kernel=kernel)
                    try:
                        with _patched_kernel(kernel, impl):
                            vmod = importlib.reload(mod)
                            vrecs = vmod.run_suite(quick=job["quick"], sizes=sizes)
                    finally:
                        _common._RUN_OPTIONS.update(references=True, kernel=None)
                        mod = importlib.reload(mod)
                    kept = [r for r in vrecs if r.get("kernel") == kernel and not is_reference(r.get("impl", ""))]
                    for r in kept:
                        r["impl"], r["variant_of"] = vname, kernel
                        r["source"] = _common._source_name(impl)
                    records += kept
                    notes.append(f"variant {vname!r} of {kernel} measured in a second pass of the suite")
            doc = _common.document(suite, records, notes)
            result["documents"].append(doc)
            print(f"[bench {arch}] {suite}: {len(records)} records in {time.perf_counter() - t0:.1f} s",
                  file=sys.stderr, flush=True)
        except Exception as exc:
            traceback.print_exc()
            result["errors"].append({"arch": arch, "suite": suite, "error": f"{type(exc).__name__}: {exc}"})
            status = 1
        _write_json(out, result)  # after every suite: a crash later keeps what was measured
    return status


def _run_worker(arch, suites, sizes, quick, variant_specs, timeout, log, python):
    """Start one worker process for ``arch``; returns its results dict (with errors on failure)."""
    with tempfile.TemporaryDirectory(prefix="vibrotrack-bench-") as tmp:
        job_path, out_path = Path(tmp) / "job.json", Path(tmp) / "result.json"
        job = {"arch": arch, "suites": suites, "sizes": sizes, "quick": quick, "variants": variant_specs,
               "out": str(out_path)}
        job_path.write_text(json.dumps(job))
        env = {**os.environ, "VIBROTRACK_ARCH": arch, "PYTHONUNBUFFERED": "1"}
        cmd = [python, str(BENCH_DIR / "harness.py"), "--worker", str(job_path)]
        proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True, env=env,
                                cwd=str(BENCH_DIR), start_new_session=True)

        def kill_group():  # the worker and anything it started (suites may start processes)
            try:
                os.killpg(proc.pid, 9)
            except (ProcessLookupError, PermissionError, AttributeError):
                proc.kill()

        timer = None
        timed_out = threading.Event()
        if timeout:
            def kill():
                timed_out.set()
                kill_group()

            timer = threading.Timer(timeout, kill)
            timer.start()
        tail = []
        try:
            for line in proc.stdout:
                tail = (tail + [line.rstrip()])[-20:]
                if log is not None:
                    log.write(line)
                    log.flush()
            rc = proc.wait()
        finally:
            if timer is not None:
                timer.cancel()
            if proc.poll() is None:  # interrupted (Ctrl-C) or the relay broke: leave nothing running
                kill_group()
                proc.wait()
        try:
            result = json.loads(out_path.read_text())
        except (OSError, ValueError):
            result = {"arch": arch, "documents": [], "errors": []}
        if rc != 0 and rc not in (1, 3):
            done = {d["suite"] for d in result["documents"]} | {e["suite"] for e in result["errors"]}
            left = [s for s in suites if s not in done]
            why = (f"worker killed after the {timeout} s timeout" if timed_out.is_set()
                   else f"worker exited with status {rc}")
            last = next((ln for ln in reversed(tail) if ln.strip()), "")
            result["errors"].append({"arch": arch, "suite": left[0] if left else None,
                                     "error": f"{why}; suites not finished: {', '.join(left) or 'none'}"
                                              + (f"; last output: {last}" if last else "")})
        result["rc"] = rc
        return result


# --------------------------------------------------------------------------- schema
def load_schema():
    return json.loads(SCHEMA_PATH.read_text())


def _jsonschema():
    try:
        import jsonschema
    except ImportError:
        raise HarnessError("the benchmark harness validates its JSON with the jsonschema package: "
                           "pip install jsonschema (or the bench/test extra: pip install -e \".[bench]\")") from None
    return jsonschema


def validate(doc):
    """Validate a suite document or a run document against ``bench/schema.json``.

    Raises
    ------
    jsonschema.ValidationError
    """
    jsonschema = _jsonschema()
    schema = load_schema()
    jsonschema.validate(doc, schema, cls=jsonschema.Draft202012Validator)


def schema_errors(doc):
    """Readable list of what in ``doc`` breaks the schema (empty when it validates)."""
    jsonschema = _jsonschema()
    schema = load_schema()
    v = jsonschema.Draft202012Validator(schema)
    errs = []
    for e in v.iter_errors(doc):
        leaves = [e]
        while leaves and leaves[0].context:  # oneOf: report the deepest reasons
            leaves = sorted(leaves[0].context, key=lambda c: -len(c.absolute_path))
        for leaf in leaves[:3]:
            where = "/".join(str(p) for p in leaf.absolute_path) or "(document)"
            errs.append(f"{where}: {leaf.message}")
    return list(dict.fromkeys(errs))


# --------------------------------------------------------------------------- run
def run(suites=None, archs=("cpu",), sizes=None, quick=False, out=None, variant_specs=(), timeout=None,
        log=sys.stderr, python=None, plot=True, command=None, notes=()):
    """Run ``suites`` on every arch in ``archs`` (one worker process each) and write the outputs.

    Parameters
    ----------
    suites : list of str, optional
        Suite names (default: every suite found in ``bench/``).
    archs : list of str
    sizes : list of str, optional
        ``--sizes`` options (see :func:`parse_sizes`).
    quick : bool
    out : path, optional
        Output folder (default ``bench/results/`` or ``bench/results/quick/``).
    variant_specs : list of str
        ``--variant`` options (see :func:`variants.load_spec`).
    timeout : float, optional
        Seconds per suite and backend (each runs in its own worker process) before it is killed.
    log : file or None
        Where the workers' output goes.
    notes : list of str
        Said in the run document and the tables (e.g. that the machine was shared).

    Returns
    -------
    (dict, dict)
        The run document and ``{"json", "markdown", "plots", "suite_json"}`` paths.
    """
    import variants

    available = discover_suites()
    if not suites:
        suites = available
    unknown = [s for s in suites if s not in available]
    if unknown:
        raise HarnessError(f"no suite {', '.join(map(repr, unknown))} in {BENCH_DIR}; "
                           f"available: {', '.join(available) or 'none'}")
    suites = list(dict.fromkeys(suites))
    archs = parse_archs(",".join(archs) if not isinstance(archs, str) else archs)
    size_map = parse_sizes(sizes, suites)
    specs = [variants.normalise_spec(s) for s in variant_specs or ()]
    for s in specs:
        if s.endswith(".py") and "=" not in s and not Path(s).is_file():
            raise HarnessError(f"--variant {s}: no such file")
    out = Path(out) if out else BENCH_DIR / "results" / ("quick" if quick else "")
    out.mkdir(parents=True, exist_ok=True)
    docs, errors = [], []
    host = _host_info()

    def snapshot():  # the run so far, saved after every worker: an interrupted run keeps what it measured
        run_doc = {
            "schema": _common.SCHEMA_VERSION,
            "kind": "bench-run",
            "created": time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime()),
            "command": command or "python bench/harness.py " + " ".join(shlex.quote(a) for a in sys.argv[1:]),
            "archs": archs,
            "suites": suites,
            "quick": bool(quick),
            "sizes": {k: v for k, v in size_map.items() if v is not None},
            "variants": specs,
            "host": host,
            "documents": docs,
            "errors": errors,
            "notes": list(notes or []),
        }
        validate(run_doc)
        _common.save(run_doc, out / "bench.json")
        return run_doc

    with _terminate_as_exit():
        for arch in archs:
            if log is not None:
                print(f"[bench] {arch}: {', '.join(suites)}{' (quick)' if quick else ''}", file=log, flush=True)
            for suite in suites:  # one worker per suite: a crash or a timeout costs that suite alone
                res = _run_worker(arch, [suite], size_map, quick, specs, timeout, log, python or sys.executable)
                errors += [e for e in res["errors"] if e not in errors]  # a bad --variant is said once per arch
                for doc in res["documents"]:
                    problems = schema_errors(doc)
                    if problems:
                        errors.append({"arch": arch, "suite": doc.get("suite"),
                                       "error": "results break bench/schema.json: " + "; ".join(problems[:5])})
                    else:
                        docs.append(doc)
                snapshot()
                if res["rc"] == 3:  # the arch does not start here: the other suites would not either
                    break
    run_doc = snapshot()
    paths = {"json": out / "bench.json", "suite_json": []}
    for doc in docs:
        paths["suite_json"].append(_common.save(doc, out / doc["machine"]["arch"] / f"{doc['suite']}.json"))
    paths["plots"] = plot_run(run_doc, out / "plots") if plot else []
    md = render_markdown(run_doc, plots=paths["plots"], rel_to=out)
    paths["markdown"] = out / "bench.md"
    paths["markdown"].write_text(md)
    return run_doc, paths


@contextmanager
def _terminate_as_exit():
    """SIGTERM (e.g. from `timeout`) unwinds like Ctrl-C, so the running worker is killed too."""
    import signal

    def handler(signum, frame):
        raise SystemExit(128 + signum)

    try:
        old = signal.signal(signal.SIGTERM, handler)
    except ValueError:  # not the main thread
        yield
        return
    try:
        yield
    finally:
        signal.signal(signal.SIGTERM, old)


def _host_info():
    m = _common.machine_info()
    return {k: m.get(k) for k in ("platform", "cpu", "cores", "python", "taichi", "numpy", "scipy", "opencv",
                                  "acoular", "git_commit", "git_dirty")}


def load_run(path):
    """A run document from ``bench.json`` (or a folder holding it, or a single suite document)."""
    path = Path(path)
    if path.is_dir():
        path = path / "bench.json"
    try:
        doc = json.loads(path.read_text())
    except (OSError, ValueError) as exc:
        raise HarnessError(f"cannot read benchmark results {path}: {exc}") from None
    problems = schema_errors(doc)
    if problems:
        raise HarnessError(f"{path} is not a benchmark document: {problems[0]}")
    if doc.get("kind") != "bench-run":  # a single suite document: wrap it
        arch = doc["machine"].get("arch") or "cpu"
        doc = {"schema": doc["schema"], "kind": "bench-run", "created": doc["created"], "command": str(path),
               "archs": [arch], "suites": [doc["suite"]], "quick": False, "documents": [doc], "errors": [],
               "host": {k: doc["machine"].get(k) for k in ("cpu", "cores", "platform", "taichi", "numpy",
                                                            "git_commit")}, "notes": doc.get("notes", [])}
    return doc


# --------------------------------------------------------------------------- tables
def _identity(machine):
    return (machine.get("platform"), machine.get("cpu"), machine.get("device"))


def _arch_labels(run_doc):
    """``{id(doc): label}``: the arch, or ``arch @ device`` where merged runs hold that arch from several machines."""
    seen = {}
    for doc in run_doc["documents"]:
        seen.setdefault(doc["machine"].get("arch") or "?", set()).add(_identity(doc["machine"]))
    labels = {}
    for doc in run_doc["documents"]:
        arch = doc["machine"].get("arch") or "?"
        ambiguous = len(seen[arch]) > 1
        labels[id(doc)] = f"{arch} @ {doc['machine'].get('device') or doc['machine'].get('cpu')}" if ambiguous else arch
    return labels


def _rows(run_doc):
    """Flat records with ``arch`` (label of the process that measured them) and ``device``."""
    rows = []
    labels = _arch_labels(run_doc)
    for doc in run_doc["documents"]:
        for r in doc["results"]:
            rows.append({**r, "arch": labels[id(doc)], "device": doc["machine"].get("device")})
    return rows


def _arch_order(run_doc):
    labels = _arch_labels(run_doc)
    order = {}
    for doc in run_doc["documents"]:
        arch = doc["machine"].get("arch")
        rank = run_doc["archs"].index(arch) if arch in run_doc["archs"] else len(run_doc["archs"])
        order.setdefault(labels[id(doc)], (rank, len(order)))
    return {label: i for i, label in enumerate(sorted(order, key=order.get))}


def merge_runs(run_docs):
    """One run document from several (e.g. suites run separately): a later run's document of the same
    suite, backend and machine replaces an earlier one's."""
    if len(run_docs) == 1:
        return run_docs[0]
    docs = {}
    for rd in run_docs:
        for d in rd["documents"]:
            docs[(d["suite"], d["machine"].get("arch"), _identity(d["machine"]))] = d
    merged = {
        "schema": _common.SCHEMA_VERSION, "kind": "bench-run",
        "created": max(rd["created"] for rd in run_docs),
        "command": " + ".join(f"`{rd.get('command', '?')}`" for rd in run_docs).strip("`"),
        "archs": list(dict.fromkeys(a for rd in run_docs for a in rd["archs"])),
        "suites": sorted(dict.fromkeys(s for rd in run_docs for s in rd["suites"]),
                         key=lambda n: SUITE_ORDER.index(n) if n in SUITE_ORDER else len(SUITE_ORDER)),
        "quick": any(rd.get("quick") for rd in run_docs),
        "variants": list(dict.fromkeys(v for rd in run_docs for v in rd.get("variants", []))),
        "host": run_docs[-1].get("host", {}),
        "documents": list(docs.values()),
        "errors": [e for rd in run_docs for e in rd["errors"]],
        "notes": list(dict.fromkeys(n for rd in run_docs for n in rd.get("notes", []))),
    }
    validate(merged)
    return merged


def _pkey(params):
    return json.dumps(params, sort_keys=True, default=str)


def _distinguishing(rows):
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


def _dparams(r, dkeys):
    keys = sorted(dkeys.get((r["suite"], r["kernel"]), ()))
    return tuple((k, json.dumps(r["params"].get(k), default=str)) for k in keys)


def _references_for(r, rows, dkeys):
    """Reference records measured beside ``r`` (same process, suite, kernel, size, same telling params)."""
    same = [q for q in rows if is_reference(q["impl"]) and q["arch"] == r["arch"] and q["suite"] == r["suite"]
            and q["kernel"] == r["kernel"] and q["size"] == r["size"]]
    exact = [q for q in same if _pkey(q["params"]) == _pkey(r["params"])]
    if exact:
        return exact
    dp = _dparams(r, dkeys)
    return [q for q in same if _dparams(q, dkeys) == dp]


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
    return f"{x:.3g}×" if x < 1000 else f"{x:,.0f}×"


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


def _is_stand_in(r):
    """The 'taichi' record measured a NumPy/SciPy twin standing in under the public name."""
    src = r.get("source") or ""
    return r["impl"] == "taichi" and ("._ref_" in src or ".reference." in src)


def _impl_label(r):
    return r["impl"] + ("†" if _is_stand_in(r) else "")


def _size_sort(rows):
    return lambda s: min((q["pixels"] or 0) for q in rows if q["size"] == s)


def _order_impls(impls):
    return sorted(impls, key=lambda i: (is_reference(i), i != "taichi", i))


def suite_table(run_doc, suite):
    """Markdown table of one suite: every record, its throughput and its ratio to each reference."""
    rows = [r for r in _rows(run_doc) if r["suite"] == suite]
    if not rows:
        return ""
    dkeys = _distinguishing(rows)
    arch_order = _arch_order(run_doc)
    kernels_order = list(dict.fromkeys(r["kernel"] for r in rows))
    sizes_sorted = sorted({r["size"] for r in rows}, key=_size_sort(rows))
    impl_order = _order_impls({r["impl"] for r in rows})
    rows.sort(key=lambda r: (kernels_order.index(r["kernel"]), sizes_sorted.index(r["size"]), _dparams(r, dkeys),
                             arch_order.get(r["arch"], 99), impl_order.index(r["impl"])))
    const = _constant_params(rows)
    out = []
    for r in rows:
        if is_reference(r["impl"]):
            ratio = "(reference)"
        else:
            refs = _references_for(r, rows, dkeys)
            parts = [f"{_ratio(r['throughput'] / q['throughput'])} {q['impl']}" for q in refs
                     if r["throughput"] and q["throughput"]]
            ratio = "; ".join(parts) or "–"
        out.append([r["kernel"], r["size"], _params_text(r["params"], skip=const[r["kernel"]]), r["arch"],
                    _impl_label(r),
                    _ms(r["median_s"]), _ms(r["iqr_s"]), f"{_num(r['throughput'])} {r['unit']}",
                    _num(r["ms_per_item"]), ratio, _num(r["compile_s"], 2), r["runs"]])
    shared = [f"- {k}: {_params_text(v, limit=400)}" for k, v in const.items() if v]
    head = (["Parameters shared by every row of a kernel:", ""] + shared + [""]) if shared else []
    return "\n".join(head + [markdown_table(
        out, ["kernel", "size", "other params", "process arch", "impl", "median ms/call", "IQR ms", "throughput",
              "ms/item", "ours / reference", "compile s", "runs"])])


def _vibration_rows(run_doc):
    rows = [r for r in _rows(run_doc) if r["suite"] == "vibration"]
    feat = [r for r in rows if r["kernel"] == "VibrationFeature"]
    return feat or rows


def vibration_table(run_doc):
    """Seed 001's Table 1 layout: sizes as columns, ms/frame and frames/s rows, the paper's figures last."""
    rows = _vibration_rows(run_doc)
    if not rows:
        return ""
    dkeys = _distinguishing(rows)
    paper = {s * s: (ms, fps) for s, ms, fps in zip(PAPER_TABLE1["side"], PAPER_TABLE1["ms_per_frame"],
                                                    PAPER_TABLE1["frames_per_s"])}
    cols = {}  # pixels -> label
    for s in PAPER_TABLE1["side"]:
        cols[s * s] = f"{s}×{s}"
    for r in rows:
        if r["pixels"] and r["pixels"] not in cols:
            cols[r["pixels"]] = r["size"].replace("x", "×")
    pix = sorted(cols)
    arch_order = _arch_order(run_doc)
    impl_order = _order_impls({r["impl"] for r in rows})
    lines = {}
    for r in rows:
        key = (arch_order.get(r["arch"], 99), impl_order.index(r["impl"]), r["kernel"], _dparams(r, dkeys),
               r["arch"], _impl_label(r), r["device"])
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


def _header_lines(run_doc):
    host = run_doc.get("host", {})
    lines = [f"- created {run_doc['created']} by `{run_doc.get('command', '')}`"
             + (" — **quick configuration: tiny sizes, figures not meaningful**" if run_doc.get("quick") else "")]
    commit = host.get("git_commit")
    lines.append(f"- machine: {host.get('cpu')}, {host.get('cores')} cores, {host.get('platform')}; "
                 f"Python {host.get('python')}, Taichi {host.get('taichi')}, NumPy {host.get('numpy')}, "
                 f"SciPy {host.get('scipy')}, OpenCV {host.get('opencv')}, Acoular {host.get('acoular')}; "
                 f"git {commit or 'unknown'}{' (with uncommitted changes)' if host.get('git_dirty') else ''}")
    devices = {}
    for d in run_doc["documents"]:
        devices.setdefault((d["machine"].get("arch"), d["machine"].get("device")), None)
    if devices:
        lines.append("- backends: " + "; ".join(f"{a}: {dev}" for a, dev in devices))
    for n in run_doc.get("notes", []):
        lines.append(f"- {n}")
    return lines


def _footnotes(run_doc):
    rows = _rows(run_doc)
    notes = ["Times are per call (median of >= 5 timed runs after warm-up, synchronised inside the timed "
             "region); throughput = items per call / median; compile s = first call minus median, excluded "
             "from the timed runs. References run on the host CPU inside each backend's process; each "
             "backend's ratio is against the reference timed beside it."]
    stand_ins = sorted({r["kernel"] for r in rows if _is_stand_in(r)})
    if stand_ins:
        notes.append("† the public name still pointed at its NumPy/SciPy twin when this ran (the Taichi kernel "
                     f"had not landed): {', '.join(stand_ins)}; its ratio is twin against twin.")
    return notes


def render_markdown(run_doc, plots=(), rel_to=None, heading="#"):
    """The whole report: header, every suite's table, the vibration Table 1 layout, plots, errors."""
    h = heading
    out = [f"{h} Benchmark results", ""] + _header_lines(run_doc) + [""]
    for note in _footnotes(run_doc):
        out += [note, ""]
    if run_doc["errors"]:
        out += [f"{h}# Failures", ""]
        out += [f"- {e['arch']}, {e['suite'] or '(all suites)'}: {e['error']}" for e in run_doc["errors"]] + [""]
    plot_by_suite = {Path(p).stem: Path(p) for p in plots}
    for suite in run_doc["suites"]:
        table = suite_table(run_doc, suite)
        if not table:
            continue
        out += [f"{h}# {suite}", ""]
        if suite == "vibration":
            out += ["Laid out like the vibration paper's Table 1 (whole feature per frame):", "", vibration_table(run_doc), ""]
        out += [table, ""]
        if suite in plot_by_suite:
            p = plot_by_suite[suite]
            rel = os.path.relpath(p, rel_to) if rel_to else str(p)
            out += [f"![{suite}: throughput against pixels]({rel})", ""]
    return "\n".join(out).rstrip() + "\n"


def readme_section(run_doc, source=None, plots=(), rel_to=None):
    """Compact Performance content for README: per suite, ours against the reference, per size and backend."""
    out = [f"_Generated by `vibrotrack bench --readme`{f' from `{source}`' if source else ''}; "
           "regenerate it rather than editing it by hand._", ""]
    out += _header_lines(run_doc) + [""]
    for note in _footnotes(run_doc):
        out += [note, ""]
    if run_doc["errors"]:
        out += ["Failures in that run: " + "; ".join(f"{e['arch']}/{e['suite'] or 'all'}: {e['error'][:160]}"
                                                     for e in run_doc["errors"]), ""]
    rows_all = _rows(run_doc)
    plot_by_suite = {Path(p).stem: Path(p) for p in plots}
    for suite in run_doc["suites"]:
        rows = [r for r in rows_all if r["suite"] == suite]
        if not rows:
            continue
        out += [f"#### Harness: {suite}", ""]
        if suite == "vibration":
            out += [vibration_table(run_doc), ""]
        dkeys = _distinguishing(rows)
        sizes_sorted = sorted({r["size"] for r in rows}, key=_size_sort(rows))
        arch_order = _arch_order(run_doc)
        ours = [r for r in rows if not is_reference(r["impl"])]
        kernels_order = list(dict.fromkeys(r["kernel"] for r in rows))
        ours.sort(key=lambda r: (kernels_order.index(r["kernel"]), _dparams(r, dkeys), sizes_sorted.index(r["size"]),
                                 arch_order.get(r["arch"], 99), r["impl"] != "taichi", r["impl"]))
        table = []
        for r in ours:
            refs = _references_for(r, rows, dkeys)
            extra = ", ".join(f"{k}={json.loads(v)}" for k, v in _dparams(r, dkeys))
            table.append([r["kernel"] + (f" ({extra})" if extra else ""), r["size"], r["arch"], _impl_label(r),
                          f"{_num(r['throughput'])} {r['unit']}",
                          "; ".join(f"{q['impl']}: {_num(q['throughput'])}" for q in refs) or "–",
                          "; ".join(_ratio(r["throughput"] / q["throughput"]) for q in refs
                                    if r["throughput"] and q["throughput"]) or "–"])
        out += [markdown_table(table, ["kernel", "size", "backend", "impl", "throughput", "reference (same run)",
                                       "ours / reference"]), ""]
        if suite in plot_by_suite and rel_to is not None:
            out += [f"![{suite}: throughput against pixels]({os.path.relpath(plot_by_suite[suite], rel_to)})", ""]
    return "\n".join(out).rstrip() + "\n"


def update_readme(readme_path, content):
    """Replace what lies between README's ``<!-- bench:start -->`` / ``<!-- bench:end -->`` markers."""
    readme_path = Path(readme_path)
    try:
        text = readme_path.read_text()
    except OSError as exc:
        raise HarnessError(f"cannot read {readme_path}: {exc}") from None
    i, j = text.find(README_START), text.find(README_END)
    if i < 0 or j < 0 or j < i:
        raise HarnessError(f"{readme_path} has no {README_START} ... {README_END} markers (in its Performance section)")
    new = text[: i + len(README_START)] + "\n" + content.rstrip() + "\n" + text[j:]
    tmp = readme_path.with_name(readme_path.name + ".bench-tmp")
    tmp.write_text(new)
    os.replace(tmp, readme_path)
    return readme_path


# --------------------------------------------------------------------------- plots
def _suite_module(suite):
    """bench/<suite>.py as a module, or None (for a suite-specific figure, ``plot_records``)."""
    try:
        return importlib.import_module(suite)
    except Exception:
        return None


def plot_run(run_doc, plot_dir):
    """One log-log PNG per suite: throughput against pixels, a line per backend/impl and per reference.

    References are drawn once per reference (as measured in the first backend's process), ours once
    per backend. Records without a pixel count are left out. Returns the paths written.
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import matplotlib.ticker  # noqa: F401

    rows_all = [r for r in _rows(run_doc) if r.get("pixels") and r.get("throughput")]
    written = []
    plot_dir = Path(plot_dir)
    for suite in run_doc["suites"]:
        rows = [r for r in rows_all if r["suite"] == suite]
        if not rows:
            continue
        title = ("quick configuration — " if run_doc.get("quick") else "") + run_doc["created"]
        custom = getattr(_suite_module(suite), "plot_records", None)
        if custom is not None:  # the suite draws its own figure, from its first backend's records
            first = min(_arch_order(run_doc).items(), key=lambda kv: kv[1])[0]
            plot_dir.mkdir(parents=True, exist_ok=True)
            written.append(custom([r for r in rows if r["arch"] == first], plot_dir / f"{suite}.png", title))
            continue
        dkeys = _distinguishing(rows)
        kernels_order = list(dict.fromkeys(r["kernel"] for r in rows))
        ncol = min(3, len(kernels_order))
        nrow = -(-len(kernels_order) // ncol)
        fig, axes = plt.subplots(nrow, ncol, figsize=(5.2 * ncol, 4.0 * nrow), squeeze=False)
        for ax, kernel in zip(axes.flat, kernels_order):
            krows = [r for r in rows if r["kernel"] == kernel]
            ref_arch = next((a for a in _arch_order(run_doc) if any(r["arch"] == a and is_reference(r["impl"])
                                                                for r in krows)), None)
            lines = {}
            for r in krows:
                if is_reference(r["impl"]) and r["arch"] != ref_arch:
                    continue
                dp = _dparams(r, dkeys)
                extra = "".join(f", {k}={json.loads(v)}" for k, v in dp)
                label = (f"{r['impl']} (reference, CPU){extra}" if is_reference(r["impl"])
                         else f"{_impl_label(r)} on {r['arch']}{extra}")
                lines.setdefault((is_reference(r["impl"]), label), []).append((r["pixels"], r["throughput"]))
            for (ref, label), pts in sorted(lines.items()):
                pts.sort()
                ax.plot([p for p, _ in pts], [t for _, t in pts], "--" if ref else "-", marker="o" if not ref else "s",
                        ms=4, label=label)
            if suite == "vibration" and kernel == "VibrationFeature":
                ax.plot([s * s for s in PAPER_TABLE1["side"]], PAPER_TABLE1["frames_per_s"], ":", marker="^", ms=4,
                        color="gray", label=PAPER_TABLE1["label"])
            ax.set_xscale("log")
            ax.set_yscale("log")
            ax.xaxis.set_minor_formatter(matplotlib.ticker.NullFormatter())
            ax.yaxis.set_minor_formatter(matplotlib.ticker.NullFormatter())
            ax.set_xlabel("pixels per frame")
            ax.set_ylabel(f"throughput ({krows[0]['unit']})")
            ax.set_title(f"{suite}: {kernel}", fontsize=10)
            ax.grid(True, which="both", alpha=0.3)
            ax.legend(fontsize=7)
        for ax in list(axes.flat)[len(kernels_order):]:
            ax.set_visible(False)
        if any(_is_stand_in(r) for r in rows):
            title += "\n† the NumPy/SciPy twin standing in under the kernel's public name"
        fig.suptitle(title, fontsize=8)
        fig.tight_layout()
        plot_dir.mkdir(parents=True, exist_ok=True)
        path = plot_dir / f"{suite}.png"
        fig.savefig(path, dpi=110)
        plt.close(fig)
        written.append(path)
    return written


# --------------------------------------------------------------------------- command line
def add_arguments(p):
    """The options of ``vibrotrack bench`` / ``python bench/harness.py``."""
    p.add_argument("suites", nargs="*", metavar="SUITE",
                   help="suites to run (default: every bench/<SUITE>.py that defines run_suite)")
    p.add_argument("--arch", default=None,
                   help="comma list of backends, each run in its own process (default: $VIBROTRACK_ARCH or cpu)")
    p.add_argument("--sizes", action="append", default=[], metavar="[SUITE=]LIST",
                   help="comma list of sizes: N (N x N frames) or WxH; prefix SUITE= for one suite only; repeatable")
    p.add_argument("--quick", action="store_true", help="tiny configuration of every suite (a smoke test)")
    p.add_argument("--out", default=None, help="output folder (default bench/results/, or bench/results/quick/)")
    p.add_argument("--variant", action="append", default=[], metavar="SPEC",
                   help="register variants to measure beside the current kernels: FILE.py or MODULE (using "
                        "@register_variant), or KERNEL=MODULE:CALLABLE[@NAME]; repeatable")
    p.add_argument("--timeout", type=float, default=None,
                   help="seconds per suite and backend (each in its own worker process) before it is killed")
    p.add_argument("--no-plot", action="store_true", help="skip the matplotlib plots")
    p.add_argument("--readme", action="store_true",
                   help="regenerate README's Performance content between its bench markers from this run "
                        "(or from --from)")
    p.add_argument("--readme-file", default=None, help="README to update (default: README.md beside bench/)")
    p.add_argument("--from", dest="from_json", action="append", default=[], metavar="JSON",
                   help="do not run: render tables/plots/README from an earlier run's bench.json (or its folder); "
                        "repeat to merge runs (a later run's suite on the same backend and machine wins)")
    p.add_argument("--note", action="append", default=[], metavar="TEXT",
                   help="a remark to record with the run and print with its tables (e.g. 'machine shared'); "
                        "repeatable")
    p.add_argument("--list", action="store_true", help="list the suites found and exit")
    p.add_argument("--quiet", action="store_true", help="do not relay the workers' output")


def run_from_args(args, command=None, stdout=None):
    """Carry out parsed :func:`add_arguments` options. Returns the exit status."""
    stdout = stdout or sys.stdout
    if args.list:
        for s in discover_suites():
            print(s, file=stdout)
        return 0
    if args.from_json:
        run_doc = merge_runs([load_run(f) for f in args.from_json])
        src = Path(args.from_json[-1])
        out = Path(args.out) if args.out else (src if src.is_dir() else src.parent)
        if len(args.from_json) > 1:  # keep the merged document beside its tables
            src = _common.save(run_doc, out / ("bench.json" if args.out else "bench-merged.json"))
        plots = [] if args.no_plot else plot_run(run_doc, out / "plots")
        md_path = out / "bench.md"
        md_path.parent.mkdir(parents=True, exist_ok=True)
        md_path.write_text(render_markdown(run_doc, plots=plots, rel_to=out))
        paths = {"json": src if src.is_file() else src / "bench.json", "markdown": md_path, "plots": plots}
    else:
        arch = args.arch or os.environ.get("VIBROTRACK_ARCH", "").strip() or "cpu"
        run_doc, paths = run(args.suites, parse_archs(arch), args.sizes, args.quick, args.out, args.variant,
                             args.timeout, log=None if args.quiet else sys.stderr, plot=not args.no_plot,
                             command=command, notes=args.note)
        plots = paths["plots"]
    print(Path(paths["markdown"]).read_text(), file=stdout)
    if args.readme:
        readme = Path(args.readme_file) if args.readme_file else BENCH_DIR.parent / "README.md"
        try:
            src = os.path.relpath(paths["json"], readme.parent)
        except ValueError:
            src = str(paths["json"])
        inside = not src.startswith("..")
        update_readme(readme, readme_section(run_doc, source=src if inside else paths["json"],
                                             plots=plots if inside else (), rel_to=readme.parent))
        print(f"updated {readme} (between {README_START} and {README_END})", file=sys.stderr)
    print(f"wrote {paths['json']}, {paths['markdown']}" + (f", {len(plots)} plot(s)" if plots else ""),
          file=sys.stderr)
    for e in run_doc["errors"]:
        print(f"bench: {e['arch']}, {e['suite'] or 'all suites'}: {e['error']}", file=sys.stderr)
    return 1 if run_doc["errors"] and not args.from_json else 0


def main(argv=None):
    argv = sys.argv[1:] if argv is None else list(argv)
    if argv[:1] == ["--worker"]:
        if len(argv) != 2:
            print("usage: harness.py --worker JOB.json", file=sys.stderr)
            return 2
        return worker_main(argv[1])
    p = argparse.ArgumentParser(prog="python bench/harness.py", description=__doc__.split("\n\n")[0])
    add_arguments(p)
    args = p.parse_args(argv)
    try:
        return run_from_args(args, command="python bench/harness.py " + " ".join(shlex.quote(a) for a in argv))
    except HarnessError as exc:
        print(f"harness: error: {exc}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
