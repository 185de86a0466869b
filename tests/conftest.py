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

A test marked ``arch_independent`` (a module's ``pytestmark`` or a test's decorator) launches no
Taichi kernel, allocates no Taichi array and starts no process that could: its outcome cannot depend
on the arch, so it runs once, in the cpu half, and the other halves skip it. The cpu half checks the
claim: a marked test that launches a kernel, allocates a Taichi array or starts a process (a
``subprocess``, a ``multiprocessing`` process: Dask's workers, say), in its body or in the setup of a
fixture it uses, fails.
"""

import multiprocessing.process
import os
import subprocess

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


#: Why the halves other than the cpu one skip ``arch_independent`` tests.
ONCE_REASON = "arch-independent (launches no Taichi kernel, starts no process): runs once, in the cpu half"
#: Whether this run skips them: on an arch other than the CPU that starts here.
_SKIP_ARCH_INDEPENDENT = pytest.StashKey[bool]()


def pytest_configure(config):
    config.addinivalue_line("markers", "arch_independent: launches no Taichi kernel and starts no process "
                                       "(checked in the cpu half); runs in the cpu half only")


@pytest.hookimpl(tryfirst=True)  # before pytest-xdist's hook reads the groups
def pytest_collection_modifyitems(config, items):
    for item in items:
        if item.get_closest_marker("xdist_group") is None:
            item.add_marker(pytest.mark.xdist_group(item.nodeid.split("::")[0]))
    reason = _arch_unavailable_reason()
    if reason is None:
        config.stash[_SKIP_ARCH_INDEPENDENT] = ARCH != "cpu"
        return
    if os.environ.get(REQUIRE_ENV, "").strip() not in ("", "0"):
        raise pytest.UsageError(f"{reason} ({REQUIRE_ENV} is set, so this half must run)")
    skip = pytest.mark.skip(reason=reason)
    for item in items:
        item.add_marker(skip)


@pytest.hookimpl(tryfirst=True)
def pytest_runtest_setup(item):
    # skipped from here, not by a mark on each item, so that the summary gives them one line
    if item.config.stash.get(_SKIP_ARCH_INDEPENDENT, False) and item.get_closest_marker("arch_independent"):
        pytest.skip(ONCE_REASON)


@pytest.fixture(scope="session", autouse=True)
def taichi_arch():
    """Initialise the backend once for the whole session, in the main thread."""
    from vibrotrack import kernels

    arch = kernels.init(ARCH)
    _ArchUse.install()
    return arch


@pytest.fixture
def arch(taichi_arch):
    return taichi_arch


@pytest.fixture
def rng():
    return np.random.default_rng(12345)


# ------------------------------------------------------------------ the arch_independent check
class _ArchUse:
    """What could make a test's outcome depend on the arch: Taichi kernel launches, Taichi array
    allocations, processes started. ``count`` counts them; ``first`` describes the first since the
    last :meth:`watch`."""

    count = 0
    first = None
    installed = False

    @classmethod
    def install(cls):
        """Wrap the counted calls (once per process, after Taichi is initialised)."""
        if cls.installed:
            return
        import taichi.lang.kernel_impl as kernel_impl
        from taichi.lang import _ndarray

        def counting(owner, name, what):
            original = getattr(owner, name)

            def wrapper(self, *args, **kwargs):
                cls.count += 1
                if cls.first is None:
                    cls.first = what(self)
                return original(self, *args, **kwargs)

            setattr(owner, name, wrapper)

        counting(kernel_impl.Kernel, "__call__", lambda k: f"launched the Taichi kernel {k.func.__name__}")
        counting(_ndarray.Ndarray, "__init__", lambda a: "allocated a Taichi array")
        counting(subprocess.Popen, "__init__", lambda p: "started a subprocess")
        counting(multiprocessing.process.BaseProcess, "start", lambda p: "started a process")
        cls.installed = True

    @classmethod
    def watch(cls):
        """Start watching: returns the count to compare with later."""
        cls.first = None
        return cls.count


#: id of a fixture definition -> the first arch-using event of its setup, in this process (by
#: definition, not by name: two modules may define fixtures of one name)
_ARCH_USING_FIXTURES = {}


@pytest.hookimpl(hookwrapper=True)
def pytest_fixture_setup(fixturedef, request):
    start = _ArchUse.watch()
    yield
    if _ArchUse.count > start:
        _ARCH_USING_FIXTURES.setdefault(id(fixturedef), _ArchUse.first or "used the arch")


def _arch_using_fixtures(item):
    """``[(name, event)]`` of the fixtures ``item`` uses whose setup used the arch."""
    used = []
    for name, defs in item._fixtureinfo.name2fixturedefs.items():
        event = _ARCH_USING_FIXTURES.get(id(defs[-1])) if defs else None  # the definition the item sees
        if event is not None:
            used.append((name, event))
    return used


@pytest.hookimpl(wrapper=True)
def pytest_runtest_call(item):
    """In the cpu half, fail an ``arch_independent`` test that used the arch after all."""
    check = ARCH == "cpu" and _ArchUse.installed and item.get_closest_marker("arch_independent") is not None
    start = _ArchUse.watch()
    result = yield  # a failure of the test itself propagates from here
    if not check:
        return result
    events = [f"its fixture {name} {event}" for name, event in _arch_using_fixtures(item)]
    if _ArchUse.count > start:
        n = _ArchUse.count - start
        events.append(f"it {_ArchUse.first or 'used the arch'} ({n} such call{'s' * (n != 1)})")
    if events:
        pytest.fail(f"marked arch_independent, but {'; '.join(events)}: remove the mark", pytrace=False)
    return result
