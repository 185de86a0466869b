"""Kernel benchmarks: every suite, on every requested backend, beside its references.

``vibrotrack bench`` (see ``bench/README.md`` in the source tree) runs the suites, one worker
process per suite and backend, and writes JSON, Markdown tables and plots. The modules:

* :mod:`~vibrotrack.bench.records`: timing (:func:`~vibrotrack.bench.records.time_call`) and the
  records and documents the suites return;
* :mod:`~vibrotrack.bench.host`: the host fingerprint recorded with every document;
* :mod:`~vibrotrack.bench.runner`: suite discovery, worker processes, run documents, merging;
* :mod:`~vibrotrack.bench.worker`: the worker process (one backend, one suite);
* :mod:`~vibrotrack.bench.schema`: validation against ``schema.json``;
* :mod:`~vibrotrack.bench.report`: Markdown tables and the generated ``docs/performance.md``;
* :mod:`~vibrotrack.bench.plots`: throughput plots;
* :mod:`~vibrotrack.bench.variants`: alternative implementations measured beside the kernels;
* the suites: :mod:`~vibrotrack.bench.vibration`, ``iir``, ``window``, ``correlation``,
  ``acoustic``, ``fusion`` (any module here that defines ``run_suite(quick, sizes)``).

Nothing here initialises Taichi at import; the workers do.
"""

import re
from pathlib import Path

from vibrotrack.pipeline.errors import InputError


class HarnessError(InputError):
    """Bad request to the benchmark harness (unknown suite, bad sizes, unreadable results)."""


def source_checkout():
    """The root of the vibrotrack source tree the package runs from, or None (an installed wheel).

    It is the folder above ``bench/`` when that holds the project's ``pyproject.toml`` (an editable
    install, or a run from the checkout).
    """
    root = Path(__file__).resolve().parent.parent
    try:
        text = (root / "pyproject.toml").read_text(encoding="utf-8")
    except OSError:
        return None
    return root if re.search(r'^name\s*=\s*"vibrotrack"', text, re.M) else None
