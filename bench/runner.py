"""The harness: every suite, on every requested backend, one worker process each; run documents.

:func:`run` starts ``python -m vibrotrack.bench.worker JOB.json`` for each suite on each arch (Taichi
cannot be re-initialised in one process, and a crash or a timeout then costs one suite only),
validates every suite document against ``schema.json``, merges them into one run document and
writes, in the output folder,

* ``bench.json``: the run document (schema: ``run_document``), holding every suite document;
* ``<arch>/<suite>.json``: each suite document on its own (schema: ``suite_document``);
* ``bench.md``: Markdown tables (:mod:`vibrotrack.bench.report`);
* ``plots/<suite>.png``: throughput against pixels (:mod:`vibrotrack.bench.plots`).

The host fingerprint (:func:`vibrotrack.bench.host.host_fingerprint`, memory bandwidth included,
and the vector peak but in a quick run) is taken once per run, here, and recorded in the run
document and in every suite document.
"""

from __future__ import annotations

import json
import os
import pkgutil
import re
import shlex
import subprocess
import sys
import tempfile
import threading
import time
from contextlib import contextmanager
from pathlib import Path

import vibrotrack.bench as bench_package
from vibrotrack.bench import HarnessError, source_checkout
from vibrotrack.bench.host import host_fingerprint, machine_identity
from vibrotrack.bench.records import SCHEMA_VERSION, save
from vibrotrack.bench.schema import schema_errors, validate
from vibrotrack.bench.worker import NO_BACKEND

#: suites listed first, in this order; any other module of the package with run_suite follows alphabetically
SUITE_ORDER = ["vibration", "iir", "window", "correlation", "acoustic", "fusion", "batch"]
#: where the package's modules lie (the source tree's bench/ in an editable install)
BENCH_DIR = Path(bench_package.__file__).resolve().parent
__all__ = ["BENCH_DIR", "SUITE_ORDER", "default_out", "discover_suites", "load_run", "merge_runs", "parse_archs",
           "parse_sizes", "render", "run", "run_host", "source_checkout"]


def default_out(quick=False):
    """The default output folder: ``bench/results/`` (``.../quick/``) of a source checkout, else
    ``vibrotrack-bench/`` (``.../quick/``) in the current directory."""
    root = source_checkout()
    base = root / "bench" / "results" if root is not None else Path.cwd() / "vibrotrack-bench"
    return base / "quick" if quick else base


def _suite_order(name):
    return (SUITE_ORDER.index(name) if name in SUITE_ORDER else len(SUITE_ORDER), name)


def suite_source(name):
    """The source text of ``vibrotrack.bench.<name>``, read without importing it; None if unreadable."""
    try:
        return (BENCH_DIR / f"{name}.py").read_text(encoding="utf-8", errors="replace")
    except OSError:
        return None


def defines(text, function):
    """Whether module source ``text`` (None: no source) defines ``function`` at its top level."""
    return text is not None and re.search(rf"^def {function}\s*\(", text, re.M) is not None


def discover_suites(opt_in=True):
    """Names of the suite modules of the package (``vibrotrack.bench.NAME`` defining ``run_suite``),
    in report order. Found by their source, without importing them.

    ``opt_in=False`` leaves out the suites that run only when named (``RUNS_BY_DEFAULT = False``).
    """
    found = []
    for info in pkgutil.iter_modules([str(BENCH_DIR)]):
        name = info.name
        if name.startswith("_") or info.ispkg:
            continue
        text = suite_source(name)
        if not defines(text, "run_suite"):
            continue
        if opt_in or not re.search(r"^RUNS_BY_DEFAULT\s*=\s*False\b", text, re.M):
            found.append(name)
    return sorted(found, key=_suite_order)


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


def _run_worker(arch, suites, sizes, quick, variant_specs, timeout, log, python, host):
    """Start one worker process for ``arch``; returns its results dict (with errors on failure)."""
    with tempfile.TemporaryDirectory(prefix="vibrotrack-bench-") as tmp:
        job_path, out_path = Path(tmp) / "job.json", Path(tmp) / "result.json"
        job = {"arch": arch, "suites": suites, "sizes": sizes, "quick": quick, "variants": variant_specs,
               "host": host, "out": str(out_path)}
        job_path.write_text(json.dumps(job))
        env = {**os.environ, "VIBROTRACK_ARCH": arch, "PYTHONUNBUFFERED": "1"}
        cmd = [python, "-m", "vibrotrack.bench.worker", str(job_path)]
        proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True, env=env,
                                start_new_session=True)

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
        if rc != 0 and rc not in (1, NO_BACKEND):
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


def run(suites=None, archs=("cpu",), sizes=None, quick=False, out=None, variant_specs=(), timeout=None,
        log=sys.stderr, python=None, plot=True, command=None, notes=()):
    """Run ``suites`` on every arch in ``archs`` (one worker process each) and write the outputs.

    Parameters
    ----------
    suites : list of str, optional
        Suite names (default: every suite of :func:`discover_suites` but the opt-in ones).
    archs : list of str
    sizes : list of str, optional
        ``--sizes`` options (see :func:`parse_sizes`).
    quick : bool
    out : path, optional
        Output folder (default :func:`default_out`).
    variant_specs : list of str
        ``--variant`` options (see :func:`vibrotrack.bench.variants.load_spec`).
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
    from vibrotrack.bench import variants

    available = discover_suites()
    if not suites:
        suites = discover_suites(opt_in=False)
    unknown = [s for s in suites if s not in available]
    if unknown:
        raise HarnessError(f"no suite {', '.join(map(repr, unknown))} in vibrotrack.bench; "
                           f"available: {', '.join(available) or 'none'}")
    suites = list(dict.fromkeys(suites))
    archs = parse_archs(",".join(archs) if not isinstance(archs, str) else archs)
    size_map = parse_sizes(sizes, suites)
    specs = [variants.normalise_spec(s) for s in variant_specs or ()]
    for s in specs:
        if s.endswith(".py") and "=" not in s and not Path(s).is_file():
            raise HarnessError(f"--variant {s}: no such file")
    out = Path(out) if out else default_out(quick)
    out.mkdir(parents=True, exist_ok=True)
    docs, errors = [], []
    # a quick run's figures are not meaningful: it leaves out the vector peak's ~5 s probe
    fingerprint = host_fingerprint(bandwidth=True, peak=not quick)
    host = run_host(fingerprint)

    def snapshot():  # the run so far, saved after every worker: an interrupted run keeps what it measured
        run_doc = {
            "schema": SCHEMA_VERSION,
            "kind": "bench-run",
            "created": time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime()),
            "command": command or " ".join(shlex.quote(a) for a in sys.argv),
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
        save(run_doc, out / "bench.json")
        return run_doc

    with _terminate_as_exit():
        for arch in archs:
            if log is not None:
                print(f"[bench] {arch}: {', '.join(suites)}{' (quick)' if quick else ''}", file=log, flush=True)
            for suite in suites:  # one worker per suite: a crash or a timeout costs that suite alone
                res = _run_worker(arch, [suite], size_map, quick, specs, timeout, log, python or sys.executable,
                                  fingerprint)
                errors += [e for e in res["errors"] if e not in errors]  # a bad --variant is said once per arch
                for doc in res["documents"]:
                    problems = schema_errors(doc)
                    if problems:
                        errors.append({"arch": arch, "suite": doc.get("suite"),
                                       "error": "results break the bench schema: " + "; ".join(problems[:5])})
                    else:
                        docs.append(doc)
                snapshot()
                if res["rc"] == NO_BACKEND:  # the arch does not start here: the other suites would not either
                    break
    run_doc = snapshot()
    paths = {"json": out / "bench.json",
             "suite_json": [save(doc, out / doc["machine"]["arch"] / f"{doc['suite']}.json") for doc in docs]}
    paths.update(render(run_doc, out, plot=plot))
    return run_doc, paths


def render(run_doc, out, plot=True):
    """Write ``OUT/bench.md`` and (``plot``) ``OUT/plots/<suite>.png`` of a run document.

    Returns
    -------
    dict
        ``{"markdown": path, "plots": [path, ...]}``.
    """
    from vibrotrack.bench.report import render_markdown

    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    if plot:
        from vibrotrack.bench.plots import plot_run

        plots = plot_run(run_doc, out / "plots")
    else:
        plots = []
    md = out / "bench.md"
    md.write_text(render_markdown(run_doc, plots=plots, rel_to=out))
    return {"markdown": md, "plots": plots}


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


def run_host(fingerprint):
    """The run document's ``host``: the fingerprint with the software versions and the git commit."""
    from vibrotrack.bench.host import machine_info

    m = machine_info(fingerprint)
    return {**fingerprint, **{k: m[k] for k in ("platform", "python", "numpy", "scipy", "opencv", "acoular",
                                                "git_commit", "git_dirty")}}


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
               "host": doc["machine"].get("host") or {k: doc["machine"].get(k) for k in (
                   "cpu", "cores", "platform", "taichi", "numpy", "git_commit")},
               "notes": doc.get("notes", [])}
    return doc


def merge_runs(run_docs):
    """One run document from several (e.g. suites run separately): a later run's document of the same
    suite, backend and machine replaces an earlier one's."""
    if len(run_docs) == 1:
        return run_docs[0]
    docs = {}
    for rd in run_docs:
        for d in rd["documents"]:
            docs[(d["suite"], d["machine"].get("arch"), machine_identity(d["machine"]))] = d
    merged = {
        "schema": SCHEMA_VERSION, "kind": "bench-run",
        "created": max(rd["created"] for rd in run_docs),
        "command": " + ".join(f"`{rd.get('command', '?')}`" for rd in run_docs).strip("`"),
        "archs": list(dict.fromkeys(a for rd in run_docs for a in rd["archs"])),
        "suites": sorted(dict.fromkeys(s for rd in run_docs for s in rd["suites"]),
                         key=_suite_order),
        "quick": any(rd.get("quick") for rd in run_docs),
        "variants": list(dict.fromkeys(v for rd in run_docs for v in rd.get("variants", []))),
        "host": run_docs[-1].get("host", {}),
        "documents": list(docs.values()),
        "errors": [e for rd in run_docs for e in rd["errors"]],
        "notes": list(dict.fromkeys(n for rd in run_docs for n in rd.get("notes", []))),
    }
    validate(merged)
    return merged
