"""The ``arch_independent`` mark (tests/conftest.py): checked in the cpu half, skipped in the others.

Runs pytest in subprocesses on a small test file that uses tests/conftest.py as a plugin: marked tests
that launch a Taichi kernel, start a subprocess or use a fixture that launched a kernel fail in the
cpu half, a marked test that does none of these passes; on another arch that starts here (Vulkan,
where a driver is installed), every marked test is skipped with the one reason.
"""

import os
import re
import subprocess
import sys
from pathlib import Path

import pytest

from conftest import ARCH, ONCE_REASON

TESTS = Path(__file__).resolve().parent

MARKED = '''
import subprocess
import sys

import numpy as np
import pytest

from vibrotrack import kernels

FRAMES = np.arange(24, dtype=np.float32).reshape(6, 2, 2)


@pytest.fixture(scope="module")
def moving_max():
    return kernels.move_max(FRAMES, 3)[0]


@pytest.mark.arch_independent
def test_numpy_only():
    assert FRAMES.sum() == 276


@pytest.mark.arch_independent
def test_launches_a_kernel():
    kernels.move_max(FRAMES, 3)


@pytest.mark.arch_independent
def test_starts_a_subprocess():
    subprocess.run([sys.executable, "-c", "pass"], check=True)


def test_unmarked_uses_the_fixture(moving_max):
    assert moving_max.shape == FRAMES.shape


@pytest.mark.arch_independent
def test_uses_a_fixture_that_launched_a_kernel(moving_max):
    assert moving_max.shape == FRAMES.shape
'''


def _pytest_on(arch, folder):
    (folder / "test_marked.py").write_text(MARKED)
    env = {**os.environ, "VIBROTRACK_ARCH": arch, "PYTHONPATH": os.pathsep.join([str(TESTS), os.environ.get(
        "PYTHONPATH", "")])}
    env.pop("VIBROTRACK_REQUIRE_ARCH", None)
    return subprocess.run([sys.executable, "-m", "pytest", "-q", "-p", "conftest", "-p", "no:cacheprovider", "-rs",
                           "test_marked.py"], cwd=folder, env=env, capture_output=True,
                          text=True, timeout=300)


@pytest.mark.skipif(ARCH != "cpu", reason="runs pytest in subprocesses: once, in the cpu half")
def test_marked_tests_that_use_the_arch_fail_in_the_cpu_half(tmp_path):
    res = _pytest_on("cpu", tmp_path)
    out = res.stdout + res.stderr
    assert res.returncode == 1, out
    assert "3 failed, 2 passed" in out, out
    for test, why in [("test_launches_a_kernel", "it launched the Taichi kernel"),
                      ("test_starts_a_subprocess", "it started a subprocess (1 such call)"),
                      ("test_uses_a_fixture_that_launched_a_kernel", "its fixture moving_max launched the Taichi kernel")]:
        # the failure's section: its one line, without a traceback
        assert re.search(rf"_ {test} _+\n{re.escape('marked arch_independent, but ' + why)}", out), out


@pytest.mark.skipif(ARCH != "cpu", reason="runs pytest in subprocesses: once, in the cpu half")
def test_marked_tests_are_skipped_on_another_arch(tmp_path):
    from vibrotrack.kernels._backend import probe_arch

    started, why = probe_arch("vulkan")
    if not started:
        pytest.skip(f"vulkan does not start here ({why})")
    res = _pytest_on("vulkan", tmp_path)
    out = res.stdout + res.stderr
    assert res.returncode == 0, out
    assert "1 passed, 4 skipped" in out, out
    assert ONCE_REASON in out, out
