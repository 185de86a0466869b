"""Names of a package loaded from its submodules on first access (PEP 562)."""

from __future__ import annotations

import sys
from importlib import import_module

__all__ = ["lazy_exports"]


def lazy_exports(package, names):
    """``__getattr__`` and ``__dir__`` for ``package`` whose ``names`` (name -> relative module) live in submodules.

    The first access imports the submodule and keeps the value in the package's namespace, so a
    package import stays cheap and starts no Taichi.
    """

    def __getattr__(name):
        mod = names.get(name)
        if mod is None:
            raise AttributeError(f"module {package!r} has no attribute {name!r}")
        value = getattr(import_module(mod, package), name)
        setattr(sys.modules[package], name, value)
        return value

    def __dir__():
        return sorted(set(names) | set(vars(sys.modules[package])))

    return __getattr__, __dir__
