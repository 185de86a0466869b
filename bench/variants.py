"""Registry of alternative implementations ("variants") of the public kernels.

A variant is a second implementation of a public name of :mod:`vibrotrack.kernels`
(``sosfilt_frames``, ``move_max``, ``VibrationFeature``, ``match_template``...) with the same
signature and contract. Registered, it is measured by the same command as the current
implementation and the reference: the harness runs every suite that measured that kernel once more
with the public name pointing at the variant, and reports its records under the variant's name.

Register with the decorator in a file of your own::

    # my_variants.py
    from vibrotrack.bench.variants import register_variant

    @register_variant("move_max", "numpy-loop")
    def move_max_loop(frames, n, state=None):
        ...

and pass the file (or an importable module) to the harness::

    vibrotrack bench window --variant my_variants.py

or register one callable without writing a decorator: ``--variant move_max=my_pkg.mod:my_move_max``
(its name is then the callable's ``__name__``; ``--variant move_max=my_pkg.mod:my_move_max@fast``
names it ``fast``).
"""

from __future__ import annotations

import importlib
import importlib.util
import re
import sys
from pathlib import Path

_REGISTRY: dict[str, dict[str, object]] = {}
_NAME = re.compile(r"^[A-Za-z0-9][A-Za-z0-9_.+-]*$")
_RESERVED = ("taichi",)


def _check_name(kernel, name):
    from vibrotrack.bench.records import is_reference

    if not isinstance(name, str) or not _NAME.match(name):
        raise ValueError("variant name must be letters, digits and _.+- (starting with a letter or digit); "
                         f"got {name!r}")
    if name in _RESERVED or is_reference(name):
        raise ValueError(f"variant name {name!r} is taken (it names the current implementation or a reference); "
                         "choose another")
    if not isinstance(kernel, str) or not kernel.isidentifier():
        raise ValueError(f"kernel must be the public name of a vibrotrack.kernels function or class; got {kernel!r}")


def register_variant(kernel, name=None):
    """Decorator: register ``fn`` as variant ``name`` of the public kernel ``kernel``.

    Parameters
    ----------
    kernel : str
        Public name in :mod:`vibrotrack.kernels` that the variant replaces (same signature).
    name : str, optional
        Label in the results (default: the callable's ``__name__``). Must not be ``taichi`` or a
        reference's name (``scipy``, ``opencv``, ``numpy``, ``acoular``...).
    """

    def deco(fn):
        if not callable(fn):
            raise TypeError(f"register_variant needs a function or class; got {type(fn).__name__}")
        label = name or fn.__name__
        _check_name(kernel, label)
        have = _REGISTRY.setdefault(kernel, {})
        if label in have and have[label] is not fn:
            raise ValueError(f"a variant {label!r} of {kernel} is already registered")
        have[label] = fn
        return fn

    return deco


def all_variants():
    """``{kernel: {name: callable}}``."""
    return {k: dict(v) for k, v in _REGISTRY.items() if v}


def clear():
    """Forget every registered variant."""
    _REGISTRY.clear()


def _import_file(path):
    path = Path(path).resolve()
    modname = f"_bench_variant_{re.sub(r'[^0-9A-Za-z_]', '_', path.stem)}_{abs(hash(str(path))) % 10**8}"
    spec = importlib.util.spec_from_file_location(modname, path)
    if spec is None or spec.loader is None:
        raise ValueError(f"cannot load variant file {path}")
    mod = importlib.util.module_from_spec(spec)
    sys.modules[modname] = mod
    spec.loader.exec_module(mod)
    return mod


def load_spec(spec):
    """Register the variants named by one ``--variant`` option.

    ``spec`` is one of

    * ``path/to/file.py`` or ``package.module``: imported; its ``@register_variant`` calls register;
    * ``KERNEL=module:callable`` or ``KERNEL=path/file.py:callable``, optionally ``...@NAME``:
      registers that callable as a variant of ``KERNEL``.

    Returns
    -------
    list of (kernel, name)
        What the option registered.
    """
    before = {(k, n) for k, v in _REGISTRY.items() for n in v}
    spec = str(spec).strip()
    if "=" in spec:
        kernel, target = spec.split("=", 1)
        label = None
        if "@" in target:
            target, label = target.rsplit("@", 1)
        if ":" not in target:
            raise ValueError(f"--variant {spec!r}: expected KERNEL=module:callable (or KERNEL=file.py:callable)")
        where, attr = target.rsplit(":", 1)
        mod = _import_file(where) if where.endswith(".py") else importlib.import_module(where)
        try:
            fn = getattr(mod, attr)
        except AttributeError:
            raise ValueError(f"--variant {spec!r}: {where} has no attribute {attr!r}") from None
        register_variant(kernel.strip(), label)(fn)
    elif spec.endswith(".py"):
        if not Path(spec).is_file():
            raise ValueError(f"--variant {spec!r}: no such file")
        _import_file(spec)
    else:
        importlib.import_module(spec)
    after = {(k, n) for k, v in _REGISTRY.items() for n in v}
    new = sorted(after - before)
    if not new:
        raise ValueError(f"--variant {spec!r} registered no variant (use @register_variant in it)")
    return new


def normalise_spec(spec):
    """``spec`` with a relative file path made absolute (workers run in other directories)."""
    spec = str(spec).strip()
    if "=" in spec:
        kernel, target = spec.split("=", 1)
        label = ""
        if "@" in target:
            target, label = target.rsplit("@", 1)
            label = "@" + label
        where, _, attr = target.rpartition(":")
        if where.endswith(".py"):
            where = str(Path(where).resolve())
        return f"{kernel}={where}:{attr}{label}"
    if spec.endswith(".py"):
        return str(Path(spec).resolve())
    return spec
