"""The layout of vibrotrack.kernels, read from the imports: fast kernels and their reference twins
share a contract module per family and never import each other; every public name imports."""

import ast
import importlib
from pathlib import Path

import pytest

from vibrotrack import kernels
from vibrotrack.kernels import reference

#: No Taichi kernel, array or process here: these tests run once, in the cpu half (tests/conftest.py).
pytestmark = pytest.mark.arch_independent

ROOT = Path(kernels.__file__).parent
PACKAGE = "vibrotrack.kernels"
FAMILIES = ("_vibration", "_correlation", "_acoustic")
#: Modules both sides may import: backend selection, input checks, the families' contracts.
SHARED = {"_backend", "_validate", *(f"{f}.contract" for f in FAMILIES)}
#: Backend names of vibrotrack.kernels that have no reference twin.
BACKEND_NAMES = {"ARCHS", "BackendError", "auto_reason", "current_arch", "ensure_init", "init", "is_initialized",
                 "probe_archs", "sync", "vulkan_is_software", "reference"}


def _module_name(path):
    """``kernels/_vibration/iir.py`` -> ``"_vibration.iir"``; a package's ``__init__`` -> its name."""
    parts = list(path.relative_to(ROOT).with_suffix("").parts)
    if parts[-1] == "__init__":
        parts = parts[:-1]
    return ".".join(parts)


MODULES = {_module_name(p): p for p in sorted(ROOT.rglob("*.py"))}


def _is_module(name):
    return name in MODULES


def _imports(name):
    """Modules of vibrotrack.kernels that module ``name`` imports (at any depth of its code)."""
    path = MODULES[name]
    package = name.split(".") if path.name == "__init__.py" else name.split(".")[:-1]
    package = [p for p in package if p]
    found = set()
    for node in ast.walk(ast.parse(path.read_text(), str(path))):
        if isinstance(node, ast.ImportFrom):
            if node.level:
                base = package[: len(package) - (node.level - 1)] if node.level > 1 else list(package)
                target = ".".join(base + (node.module.split(".") if node.module else []))
            elif node.module and node.module.startswith(PACKAGE + "."):
                target = node.module[len(PACKAGE) + 1:]
            else:
                continue
            if target:
                found.add(target)
            for alias in node.names:
                sub = f"{target}.{alias.name}" if target else alias.name
                if _is_module(sub):
                    found.add(sub)
        elif isinstance(node, ast.Import):
            for alias in node.names:
                if alias.name.startswith(PACKAGE + "."):
                    found.add(alias.name[len(PACKAGE) + 1:])
    return found


def _is_reference(name):
    return name == "reference" or name.endswith(".reference")


def _is_fast(name):
    """A module of Taichi kernels or their building blocks (neither shared nor a reference twin)."""
    last = name.rsplit(".", 1)[-1]
    return bool(name) and name not in SHARED and not _is_reference(name) and last != "__init__" \
        and name not in FAMILIES


FAST = sorted(n for n in MODULES if _is_fast(n))
REFERENCE = sorted(n for n in MODULES if _is_reference(n))


def test_the_layout_has_its_families():
    for family in FAMILIES:
        assert f"{family}.contract" in MODULES and f"{family}.reference" in MODULES
    assert {"_vibration.iir", "_vibration.window", "_vibration.feature", "_correlation.matcher",
            "_correlation.fft", "_acoustic.beamform"} <= set(FAST)


@pytest.mark.parametrize("name", sorted(MODULES))
def test_every_import_inside_the_package_resolves(name):
    for target in _imports(name):
        assert target in MODULES, f"{name} imports {target!r}, which is not a kernels module"


@pytest.mark.parametrize("name", FAST)
def test_fast_kernels_import_no_reference_twin(name):
    bad = sorted(t for t in _imports(name) if _is_reference(t))
    assert not bad, f"{name} imports the reference module(s) {bad}; share code through the family's contract"


@pytest.mark.parametrize("name", REFERENCE)
def test_reference_twins_import_no_fast_kernel(name):
    bad = sorted(t for t in _imports(name) if _is_fast(t))
    assert not bad, f"{name} imports the fast module(s) {bad}; share code through the family's contract"


@pytest.mark.parametrize("name", sorted(SHARED))
def test_contracts_import_neither_side(name):
    bad = sorted(t for t in _imports(name) if _is_fast(t) or _is_reference(t))
    assert not bad, f"{name} imports {bad}"


@pytest.mark.parametrize("name", kernels.__all__)
def test_every_public_name_imports(name):
    module = importlib.import_module(PACKAGE)
    assert getattr(module, name) is not None
    exec(f"from {PACKAGE} import {name}", {})


@pytest.mark.parametrize("name", sorted(set(kernels.__all__) - BACKEND_NAMES))
def test_every_public_kernel_has_its_twin(name):
    fast, twin = getattr(kernels, name), getattr(reference, name)
    assert fast.__module__.startswith(PACKAGE + "._") and twin.__module__.startswith(PACKAGE + "._")
    shared = fast is twin  # result types and warm-up rules: one object, from the contract
    assert shared == fast.__module__.endswith(".contract"), name
    if not shared:
        assert _is_fast(fast.__module__[len(PACKAGE) + 1:]) and _is_reference(twin.__module__[len(PACKAGE) + 1:])


def test_reference_public_names_import():
    names = [n for n in dir(reference) if not n.startswith("_")]
    assert {"StreamWindowState", "reduce_mask", "STEER_TYPES", "WINDOWS", "ZERO_VARIANCE_RTOL"} <= set(names)
    for name in names:
        exec(f"from {PACKAGE}.reference import {name}", {})
