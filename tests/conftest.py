"""Test configuration: one Taichi arch per pytest process.

The arch comes from ``VIBROTRACK_ARCH`` (default ``cpu``); README's test command runs the suite once
per arch, in separate processes, because Taichi cannot re-initialise safely in one.

Where the arch does not start on this machine (no Vulkan driver, say), every test is skipped with
one reason, so the command passes on any fresh machine; with ``VIBROTRACK_REQUIRE_ARCH=1`` (CI sets
it) the run fails instead, so CI cannot pass without running the suite on that arch.

README's command runs each half on pytest-xdist workers (``-n auto --dist loadgroup``), one Taichi
process each. A cold run is mostly compiling kernels, one compiled form at a time per process, so
workers on separate cores divide it. A worker compiles the forms its tests need, and Taichi writes
what a process compiled to its cache only when the process exits, so a form that tests on two
workers need is compiled twice: tests that share forms (or a module-scoped fixture) belong on one
worker. Every test is in the ``xdist_group`` of its module unless it names another (a module with
long-compiling tests splits into groups that share no forms, as tests/kernels/test_ncc.py does;
modules that compile the same forms name one group, as tests/test_docs.py and the experiments'
tests do). Two workers may contend for Taichi's cache lock as
they exit (``Lock ...ticache.lock failed``): the tests are not affected, but the binaries that
worker compiled may then not reach the cache, and a later run compiles them again.
"""

import os

import numpy as np
import pytest

ARCH = os.environ.get("VIBROTRACK_ARCH", "cpu").strip().lower() or "cpu"
#: Set to 1 to fail, not skip, when ARCH does not start here.
REQUIRE_ENV = "VIBROTRACK_REQUIRE_ARCH"
_INSTALL_HINT = {"vulkan": "; install mesa-vulkan-drivers libvulkan1 to run this half"}
#: Probes of ARCH before it counts as unavailable.
PROBE_TRIES = 3


def pytest_report_header(config):
    return f"vibrotrack arch: {ARCH}"


def _arch_unavailable_reason():
    """None where ARCH starts here, else the one reason every test is skipped for."""
    if ARCH == "cpu":
        return None
    from vibrotrack.kernels._backend import probe_arch

    if ARCH in ("auto", "gpu"):
        return None
    # each probe starts Taichi on ARCH in a fresh process; one failed start is not taken as absence
    for _ in range(PROBE_TRIES):
        started, why = probe_arch(ARCH)
        if started:
            return None
    return f"{ARCH} is not available here{_INSTALL_HINT.get(ARCH, '')}; probe said: {why}"


@pytest.hookimpl(tryfirst=True)  # before pytest-xdist's hook reads the groups
def pytest_collection_modifyitems(config, items):
    for item in items:
        if item.get_closest_marker("xdist_group") is None:
            item.add_marker(pytest.mark.xdist_group(item.nodeid.split("::")[0]))
    reason = _arch_unavailable_reason()
    if reason is None:
        return
    if os.environ.get(REQUIRE_ENV, "").strip() not in ("", "0"):
        raise pytest.UsageError(f"{reason} ({REQUIRE_ENV} is set, so this half must run)")
    skip = pytest.mark.skip(reason=reason)
    for item in items:
        item.add_marker(skip)


@pytest.fixture(scope="session", autouse=True)
def taichi_arch():
    """Initialise the backend once for the whole session, in the main thread."""
    from vibrotrack import kernels

    return kernels.init(ARCH)


@pytest.fixture
def arch(taichi_arch):
    return taichi_arch


@pytest.fixture
def rng():
    return np.random.default_rng(12345)
