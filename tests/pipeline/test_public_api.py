"""Every public name imports from its documented place, and the entry points' parameter tables match them."""

import importlib
import inspect

import pytest

#: No Taichi kernel, array or process here: these tests run once, in the cpu half (tests/conftest.py).
pytestmark = pytest.mark.arch_independent

#: Packages whose ``__all__`` is the documented API (each name loaded lazily from a submodule).
PACKAGES = ["vibrotrack.kernels", "vibrotrack.pipeline", "vibrotrack.pipeline.io", "vibrotrack.pipeline.vibration",
            "vibrotrack.pipeline.fusion", "vibrotrack.pipeline.acoustic", "vibrotrack.pipeline.scaleout",
            "vibrotrack.pipeline.synth"]


@pytest.mark.parametrize("package", PACKAGES)
def test_every_public_name_imports(package):
    mod = importlib.import_module(package)
    assert mod.__all__, package
    for name in mod.__all__:
        value = getattr(mod, name)
        assert value is not None, f"{package}.{name}"
        exec(f"from {package} import {name}", {})  # the documented spelling works


@pytest.mark.parametrize("package", [p for p in PACKAGES if p.startswith("vibrotrack.pipeline")])
def test_lazy_names_come_from_a_module_that_exports_them(package):
    mod = importlib.import_module(package)
    for name, where in mod._LAZY.items():
        source = importlib.import_module(where, package)
        assert name in source.__all__, f"{package}.{name} is not in {source.__name__}.__all__"
        assert getattr(mod, name) is getattr(source, name)


def test_entry_points_are_exported():
    from vibrotrack import pipeline
    from vibrotrack.pipeline.fusion.folder import track_to_folder
    from vibrotrack.pipeline.vibration.folder import locate_to_folder

    assert pipeline.locate_to_folder is locate_to_folder and pipeline.track_to_folder is track_to_folder
    assert {"LocateResult", "TrackResult"} <= set(pipeline.__all__)


@pytest.mark.parametrize("module, function, table", [
    ("vibrotrack.pipeline.vibration.folder", "locate_to_folder", "LOCATE_PARAMETERS"),
    ("vibrotrack.pipeline.fusion.folder", "track_to_folder", "TRACK_PARAMETERS"),
])
def test_parameter_tables_match_the_signatures(module, function, table):
    mod = importlib.import_module(module)
    sig = inspect.signature(getattr(mod, function)).parameters
    params = getattr(mod, table)
    library_only = {"arch", "truth", "title", "folder"}  # set by the caller, not per recording
    keywords = {n: p for n, p in sig.items() if p.kind is p.KEYWORD_ONLY}
    assert set(params) == set(keywords) - library_only
    for name, p in params.items():
        default = keywords[name].default
        if default is inspect.Parameter.empty:
            assert p.required, name
        else:
            assert not p.required and p.default == default, name
        if p.default is not None and not p.required:
            assert p.convert(p.default) == (list(p.default) if isinstance(p.default, tuple) else p.default), name
