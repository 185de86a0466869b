"""The worker process of the harness: one backend, one or more suites, one results file.

``python -m vibrotrack.bench.worker JOB.json`` initialises the job's arch (Taichi cannot be
re-initialised in one process, so every backend gets a process of its own), runs each suite and
the passes of its registered variants, and rewrites the results file after every suite, so that a
crash or a timeout later keeps what was measured. Started by :func:`vibrotrack.bench.runner.run`.
"""

from __future__ import annotations

import importlib
import json
import os
import sys
import time
from contextlib import contextmanager
from pathlib import Path

from vibrotrack.bench import HarnessError, records, variants
from vibrotrack.bench.records import is_reference

#: exit status of a worker whose arch does not initialise on this machine
NO_BACKEND = 3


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


def _variant_records(mod, quick, sizes, measured, arch):
    """Records of every registered variant of a kernel the suite ``mod`` measured, and notes.

    Each variant gets a pass of the suite with the public name pointing at it and the references
    left out; only its records of that kernel are kept, named after the variant.
    """
    out, notes = [], []
    for kernel, named in sorted(variants.all_variants().items()):
        if kernel not in measured:
            continue
        for vname, impl in named.items():
            print(f"[bench {arch}] {mod.__name__}: variant {vname!r} of {kernel}", file=sys.stderr, flush=True)
            try:
                with records.variant_pass(kernel), _patched_kernel(kernel, impl):
                    vrecs = importlib.reload(mod).run_suite(quick=quick, sizes=sizes)
            finally:
                importlib.reload(mod)  # names the suite bound at import point at the public kernels again
            kept = [r for r in vrecs if r.get("kernel") == kernel and not is_reference(r.get("impl", ""))]
            for r in kept:
                r["impl"], r["variant_of"], r["source"] = vname, kernel, records.source_name(impl)
            out += kept
            notes.append(f"variant {vname!r} of {kernel} measured in a second pass of the suite")
    return out, notes


def run_one_suite(suite, job):
    """The suite document of ``vibrotrack.bench.<suite>`` (and its variants' passes) in this process."""
    mod = importlib.import_module(f"vibrotrack.bench.{suite}")
    if not callable(getattr(mod, "run_suite", None)):
        raise HarnessError(f"vibrotrack.bench.{suite} defines no run_suite(quick, sizes)")
    sizes = job["sizes"].get(suite)
    recs = list(mod.run_suite(quick=job["quick"], sizes=sizes))
    extra, notes = _variant_records(mod, job["quick"], sizes, {r.get("kernel") for r in recs}, job["arch"])
    return records.document(suite, recs + extra, notes, host=job.get("host"))


def worker_main(job_path):
    """Run the suites of one job in this process, on the job's arch; write the results file.

    The job (JSON) holds ``arch``, ``suites``, ``sizes`` (``{suite: list or None}``), ``quick``,
    ``variants`` (``--variant`` specs), ``host`` (the run's fingerprint) and ``out`` (the results
    file: ``{"arch", "documents", "errors"}``).

    Returns the exit status: 0 all suites ran, 1 some failed, :data:`NO_BACKEND` the arch does not
    initialise.
    """
    import traceback

    from vibrotrack import kernels

    job = json.loads(Path(job_path).read_text())
    arch, out = job["arch"], job["out"]
    result = {"arch": arch, "documents": [], "errors": []}
    try:
        kernels.init(arch)
    except Exception as exc:  # BackendError, or a crash report from Taichi
        result["errors"].append({"arch": arch, "suite": None, "error": " ".join(str(exc).split())})
        _write_json(out, result)
        return NO_BACKEND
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
            doc = run_one_suite(suite, job)
            result["documents"].append(doc)
            print(f"[bench {arch}] {suite}: {len(doc['results'])} records in {time.perf_counter() - t0:.1f} s",
                  file=sys.stderr, flush=True)
        except Exception as exc:
            traceback.print_exc()
            result["errors"].append({"arch": arch, "suite": suite, "error": f"{type(exc).__name__}: {exc}"})
            status = 1
        _write_json(out, result)  # after every suite: a crash later keeps what was measured
    return status


if __name__ == "__main__":
    if len(sys.argv) != 2:
        print("usage: python -m vibrotrack.bench.worker JOB.json", file=sys.stderr)
        sys.exit(2)
    sys.exit(worker_main(sys.argv[1]))
