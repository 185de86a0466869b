"""Reliability: what a user can rely on when things go wrong, one test per case.

Cases
-----
* The test command on a machine without the arch's driver: every test skipped with one reason;
  with ``VIBROTRACK_REQUIRE_ARCH=1`` (CI) the run fails instead.
"""

import os
import subprocess
import sys
from pathlib import Path

import pytest

from conftest import ARCH

ROOT = Path(__file__).resolve().parents[1]


def _pytest_on(arch, require):
    env = {**os.environ, "VIBROTRACK_ARCH": arch}
    env.pop("VIBROTRACK_REQUIRE_ARCH", None)
    if require:
        env["VIBROTRACK_REQUIRE_ARCH"] = "1"
    return subprocess.run([sys.executable, "-m", "pytest", "-q", "-p", "no:cacheprovider", "-rs",
                           "tests/test_metrics.py"], cwd=ROOT, env=env, capture_output=True, text=True,
                          timeout=300)


@pytest.mark.skipif(ARCH != "cpu", reason="runs pytest in subprocesses: once, in the cpu half")
def test_missing_arch_skips_every_test_with_one_reason_or_fails_when_required():
    # metal never starts on Linux: it stands in for a machine without a Vulkan driver
    if sys.platform == "darwin":
        pytest.skip("metal may start on macOS")
    res = _pytest_on("metal", require=False)
    assert res.returncode == 0, res.stdout + res.stderr
    assert "metal is not available here" in res.stdout
    assert " passed" not in res.stdout and "skipped" in res.stdout
    res = _pytest_on("metal", require=True)
    assert res.returncode != 0
    assert "metal is not available here" in res.stdout + res.stderr
