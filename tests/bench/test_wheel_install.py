"""A wheel built from the tree, installed into a fresh virtual environment, runs ``vibrotrack demo``
and ``vibrotrack bench --quick`` from a folder outside the source tree.

The environment sees this interpreter's site-packages for the dependencies (taichi, numpy...), but
vibrotrack itself must come from the wheel: the test checks where every subpackage is imported from.
Run once, in the cpu pass of the suite (it builds, installs and starts processes, on the CPU only).
"""

import json
import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

from conftest import ARCH

ROOT = Path(__file__).resolve().parents[2]
#: what the wheel is built from: the project file, the long description and the mapped packages
SOURCES = ["pyproject.toml", "README.md", "kernels", "pipeline", "bench"]

pytestmark = [
    pytest.mark.slow,
    pytest.mark.skipif(ARCH != "cpu", reason="built and installed once, in the cpu pass of the suite"),
]


def _run(cmd, cwd, env, timeout=600):
    res = subprocess.run([str(c) for c in cmd], cwd=cwd, env=env, capture_output=True, text=True, timeout=timeout)
    assert res.returncode == 0, f"{' '.join(map(str, cmd))} failed ({res.returncode}):\n{res.stdout[-3000:]}\n{res.stderr[-3000:]}"
    return res


@pytest.fixture(scope="module")
def venv(tmp_path_factory):
    """(python, vibrotrack script, work folder, env) of a fresh venv holding the wheel."""
    work = tmp_path_factory.mktemp("wheel")
    src = work / "src"
    ignore = shutil.ignore_patterns("__pycache__", "*.pyc", "results", "*.egg-info", "build")
    for name in SOURCES:
        path = ROOT / name
        if path.is_dir():
            shutil.copytree(path, src / name, ignore=ignore)
        else:
            src.mkdir(exist_ok=True)
            shutil.copy2(path, src / name)
    env = {k: v for k, v in os.environ.items() if k not in ("PYTHONPATH", "VIBROTRACK_DEBUG")}
    env["VIBROTRACK_ARCH"] = "cpu"
    _run([sys.executable, "-m", "pip", "wheel", "--no-deps", "-q", "-w", work / "dist", src], work, env)
    wheels = list((work / "dist").glob("vibrotrack-*.whl"))
    assert len(wheels) == 1, wheels
    _run([sys.executable, "-m", "venv", "--system-site-packages", work / "venv"], work, env)
    bindir = work / "venv" / ("Scripts" if os.name == "nt" else "bin")
    python = bindir / "python"
    _run([python, "-m", "pip", "install", "--no-deps", "--no-index", "-q", wheels[0]], work, env)
    outside = work / "elsewhere"
    outside.mkdir()
    return python, bindir / "vibrotrack", outside, env


def test_vibrotrack_comes_from_the_wheel(venv):
    python, _, cwd, env = venv
    code = ("import json, vibrotrack.bench, vibrotrack.kernels, vibrotrack.pipeline, sysconfig; "
            "from importlib import resources; "
            "print(json.dumps({'site': sysconfig.get_paths()['purelib'], "
            "'files': [m.__file__ for m in (vibrotrack.bench, vibrotrack.kernels, vibrotrack.pipeline)], "
            "'schema': str(resources.files('vibrotrack.bench') / 'schema.json')}))")
    got = json.loads(_run([python, "-c", code], cwd, env).stdout.strip().splitlines()[-1])
    site = Path(got["site"]).resolve()
    assert site.is_relative_to(python.parent.parent.resolve())  # the venv's own site-packages
    for f in got["files"]:
        assert Path(f).resolve().is_relative_to(site), f
        assert not Path(f).resolve().is_relative_to(ROOT), f
    assert Path(got["schema"]).is_file() and Path(got["schema"]).resolve().is_relative_to(site)


def test_demo_runs_from_the_wheel(venv, tmp_path):
    _, vibrotrack, cwd, env = venv
    _run([vibrotrack, "demo", "--out", tmp_path / "demo", "--size", "96", "--no-video"], cwd, env)
    assert any((tmp_path / "demo").iterdir())


def test_bench_quick_runs_from_the_wheel(venv):
    """``vibrotrack bench --quick`` of one suite (every suite quick takes minutes on 2 cores; the
    harness treats all suites alike), into the default folder of an installed package."""
    _, vibrotrack, cwd, env = venv
    _run([vibrotrack, "bench", "--quick", "iir", "--no-plot", "--quiet"], cwd, env)
    doc = json.loads((cwd / "vibrotrack-bench" / "quick" / "bench.json").read_text())
    assert doc["errors"] == [] and [d["suite"] for d in doc["documents"]] == ["iir"]
    assert doc["documents"][0]["machine"]["host"]["cores"] == os.cpu_count()
    res = subprocess.run([str(vibrotrack), "bench", "--quick", "iir", "--write-docs"], cwd=cwd, env=env,
                         capture_output=True, text=True, timeout=120)
    assert res.returncode == 2 and "no source checkout" in res.stderr
