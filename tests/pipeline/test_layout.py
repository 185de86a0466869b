"""The package layout read from the imports alone (``ast``, nothing executed but ``__all__`` look-ups).

* nothing under ``kernels/`` or ``pipeline/`` outside ``pipeline/cli`` imports the command line;
* the modules of ``pipeline/`` import each other without a cycle (imports at module level and
  inside functions alike);
* ``pipeline/experiments`` and ``pipeline/scaleout`` take from other vibrotrack modules only names
  in those modules' ``__all__``.
"""

from __future__ import annotations

import ast
import importlib
from pathlib import Path

import pytest

#: No Taichi kernel, array or process here: these tests run once, in the cpu half (tests/conftest.py).
pytestmark = pytest.mark.arch_independent

ROOT = Path(__file__).resolve().parents[2]
#: source folder -> package name
PACKAGES = {"kernels": "vibrotrack.kernels", "pipeline": "vibrotrack.pipeline"}
CLI = "vibrotrack.pipeline.cli"
#: The entry point ``python -m vibrotrack.pipeline`` is the command line itself.
CLI_ENTRY_POINTS = {"vibrotrack.pipeline.__main__"}


def _modules():
    """module name -> (path, is_package) for every .py file of the packages."""
    out = {}
    for folder, package in PACKAGES.items():
        for path in sorted((ROOT / folder).rglob("*.py")):
            rel = path.relative_to(ROOT / folder).with_suffix("")
            parts = list(rel.parts)
            is_package = parts[-1] == "__init__"
            if is_package:
                parts = parts[:-1]
            out[".".join([package, *parts])] = (path, is_package)
    return out


MODULES = _modules()


def _imports(name):
    """``(target module, imported name or None, line)`` for every import in module ``name``."""
    path, is_package = MODULES[name]
    tree = ast.parse(path.read_text(encoding="utf-8"), filename=str(path))
    base = name.split(".") if is_package else name.split(".")[:-1]
    found = []
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            found += [(a.name, None, node.lineno) for a in node.names]
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                anchor = base[:len(base) - node.level + 1]
                mod = ".".join(anchor + ([node.module] if node.module else []))
            else:
                mod = node.module
            for a in node.names:
                sub = f"{mod}.{a.name}"
                if sub in MODULES:  # `from package import module`
                    found.append((sub, None, node.lineno))
                else:
                    found.append((mod, a.name, node.lineno))
    return found


def _graph(prefix):
    return {m: sorted({t for t, _, _ in _imports(m) if t in MODULES and t.startswith(prefix) and t != m})
            for m in MODULES if m.startswith(prefix)}


def _cycles(graph):
    """Strongly connected components with more than one module (Tarjan)."""
    index, low, stack, on, comps = {}, {}, [], set(), []
    counter = [0]

    def visit(v):
        index[v] = low[v] = counter[0]
        counter[0] += 1
        stack.append(v)
        on.add(v)
        for w in graph.get(v, ()):
            if w not in index:
                visit(w)
                low[v] = min(low[v], low[w])
            elif w in on:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            comp = []
            while True:
                w = stack.pop()
                on.discard(w)
                comp.append(w)
                if w == v:
                    break
            if len(comp) > 1:
                comps.append(sorted(comp))

    for v in sorted(graph):
        if v not in index:
            visit(v)
    return comps


def test_the_library_does_not_import_the_command_line():
    bad = [f"{MODULES[m][0].relative_to(ROOT)}:{line} imports {target}"
           for m in MODULES if not (m == CLI or m.startswith(CLI + ".")) and m not in CLI_ENTRY_POINTS
           for target, _, line in _imports(m) if target == CLI or target.startswith(CLI + ".")]
    assert not bad, "\n".join(bad)


def test_no_import_cycle_among_pipeline_modules():
    cycles = _cycles(_graph("vibrotrack.pipeline"))
    assert not cycles, "import cycles: " + "; ".join(" <-> ".join(c) for c in cycles)


def test_the_cycle_finder_finds_cycles():
    assert _cycles({"a": ["b"], "b": ["c"], "c": ["a"], "d": ["a"]}) == [["a", "b", "c"]]
    assert _cycles({"a": ["b"], "b": []}) == []


def _public(module):
    mod = importlib.import_module(module)
    return getattr(mod, "__all__", None)


def test_experiments_and_scaleout_use_only_public_names():
    bad = []
    for m in MODULES:
        if not m.startswith(("vibrotrack.pipeline.experiments", "vibrotrack.pipeline.scaleout")):
            continue
        own = m.rsplit(".", 1)[0] if not MODULES[m][1] else m  # the module's own subpackage
        for target, name, line in _imports(m):
            if not target.startswith("vibrotrack.") or target.startswith(own + ".") or target == own:
                continue
            where = f"{MODULES[m][0].relative_to(ROOT)}:{line}"
            if any(part.startswith("_") for part in target.split(".")):
                bad.append(f"{where}: private module {target}")
            elif name is not None:
                names = _public(target)
                if names is None:
                    bad.append(f"{where}: {target} has no __all__ (imports {name})")
                elif name not in names:
                    bad.append(f"{where}: {target}.{name} is not in its __all__")
    assert not bad, "\n".join(bad)
