"""Typed tables of the parameters that library entry points take by keyword.

A :class:`Parameter` names one keyword argument of an entry point such as
:func:`~vibrotrack.pipeline.vibration.folder.locate_to_folder`, with the converter that turns a
text value (a command-line word, a batch manifest's cell) into the value the function takes. The
command line builds its options from these tables and a batch maps its manifest columns onto them,
so both hand the library the same typed values.

Every converter accepts the typed value as well as its text, and returns the typed value: converting
twice gives the same result.
"""

from __future__ import annotations

import math
import os
from dataclasses import dataclass
from typing import Any, Callable

from vibrotrack.pipeline.errors import InputError

__all__ = ["Parameter", "parse_parameters", "number", "integer", "text", "flag", "integers", "names", "box",
           "texts", "band_choice", "byte_size", "default_max_memory"]

_TRUE = ("1", "true", "yes", "on", "y")
_FALSE = ("0", "false", "no", "off", "n")


def number(value):
    """A finite float, from a number or its text."""
    if isinstance(value, bool):
        raise ValueError(f"must be a number; got {value!r}")
    try:
        v = float(value)
    except (TypeError, ValueError):
        raise ValueError(f"must be a number; got {value!r}") from None
    if not math.isfinite(v):
        raise ValueError(f"must be finite; got {value!r}")
    return v


def integer(value):
    """An int, from an integer, an integral float or its text (``"12"``, ``"12.0"``)."""
    if isinstance(value, bool):
        raise ValueError(f"must be an integer; got {value!r}")
    if isinstance(value, int):
        return value
    try:
        v = float(value)
    except (TypeError, ValueError):
        raise ValueError(f"must be an integer; got {value!r}") from None
    if not v.is_integer():
        raise ValueError(f"must be an integer; got {value!r}")
    return int(v)


def text(value):
    """A string."""
    return str(value)


def flag(value):
    """A bool, from a bool or ``1/0``, ``true/false``, ``yes/no``, ``on/off``."""
    if isinstance(value, bool):
        return value
    word = str(value).strip().lower()
    if word in _TRUE:
        return True
    if word in _FALSE:
        return False
    raise ValueError(f"must be 1/0, true/false or yes/no; got {value!r}")


def integers(value):
    """A list of ints >= 0, from a sequence or comma-separated text (``"210,259"``)."""
    parts = [p for p in str(value).split(",") if p.strip()] if isinstance(value, str) else list(value)
    try:
        vals = [integer(p) for p in parts]
    except ValueError:
        raise ValueError(f"must be integers separated by commas; got {value!r}") from None
    if not vals or any(v < 0 for v in vals):
        raise ValueError(f"must be integers >= 0 separated by commas; got {value!r}")
    return vals


def names(value):
    """A list of names, from a sequence or comma-separated text (``"vtm,vpf"``); empty items dropped."""
    parts = str(value).split(",") if isinstance(value, str) else [str(v) for v in value]
    return [p.strip() for p in parts if p.strip()]


def texts(value):
    """A list of strings: a sequence as it is, one text as a list of one."""
    if isinstance(value, str):
        return [value]
    return [str(v) for v in value]


def box(value):
    """Four floats ``x, y, w, h``, from a sequence or text separated by commas or spaces."""
    parts = [s for s in str(value).replace(",", " ").split() if s] if isinstance(value, str) else list(value)
    try:
        vals = [number(p) for p in parts]
    except ValueError:
        raise ValueError(f"must be four numbers x,y,w,h; got {value!r}") from None
    if len(vals) != 4:
        raise ValueError(f"must be four numbers x,y,w,h; got {len(vals)} in {value!r}")
    return vals


_UNITS = {"": 1, "b": 1, "k": 2**10, "kb": 2**10, "kib": 2**10, "m": 2**20, "mb": 2**20, "mib": 2**20,
          "g": 2**30, "gb": 2**30, "gib": 2**30, "t": 2**40, "tb": 2**40, "tib": 2**40}


def byte_size(value):
    """A number of bytes (int), from a number or text with a binary unit (``"512M"``, ``"4GiB"``)."""
    if isinstance(value, bool):
        raise ValueError(f"must be a size in bytes (e.g. 512M, 4G); got {value!r}")
    if isinstance(value, (int, float)):
        num, unit = value, ""
    else:
        word = str(value).strip().lower()
        digits = word.rstrip("kmgtib")
        num, unit = digits.strip(), word[len(digits):]
    try:
        v = float(num) * _UNITS[unit]
    except (KeyError, TypeError, ValueError):
        raise ValueError(f"must be a size in bytes (e.g. 512M, 4G); got {value!r}") from None
    if not math.isfinite(v):
        raise ValueError(f"must be a size in bytes (e.g. 512M, 4G); got {value!r}")
    return int(v)


def default_max_memory():
    """A quarter of this machine's memory, or of the address-space limit (``ulimit -v``) when lower."""
    total = None
    try:
        total = os.sysconf("SC_PAGE_SIZE") * os.sysconf("SC_PHYS_PAGES")
    except (AttributeError, ValueError, OSError):
        pass
    try:
        import resource

        soft = resource.getrlimit(resource.RLIMIT_AS)[0]
        if soft != resource.RLIM_INFINITY and soft > 0:
            total = soft if total is None else min(total, soft)
    except (ImportError, ValueError, OSError):
        pass
    return int((total or 4 * 2**30) // 4)


def band_choice(value):
    """``"sum"`` or a band index (int)."""
    if isinstance(value, str) and value.strip().lower() == "sum":
        return "sum"
    try:
        return integer(value)
    except ValueError:
        raise ValueError(f"must be 'sum' or an integer; got {value!r}") from None


@dataclass(frozen=True)
class Parameter:
    """One keyword argument of a library entry point.

    Attributes
    ----------
    name : str
        The keyword (``half_width``); the command-line option is ``--half-width``.
    parse : callable
        ``parse(value) -> typed value``; raises ``ValueError("must be ...; got ...")``.
    default : object
        The function's default (``None``: not given). Ignored when ``required``.
    help : str
        One line for ``--help``.
    required : bool
        The command line requires it (a batch may take it from a manifest column instead).
    choices : tuple, optional
        The allowed values.
    repeated : bool
        The command line takes the option several times and passes a list.
    """

    name: str
    parse: Callable[[Any], Any]
    default: Any = None
    help: str = ""
    required: bool = False
    choices: tuple | None = None
    repeated: bool = False

    @property
    def option(self):
        """The command-line option, ``--half-width`` for ``half_width``."""
        return "--" + self.name.replace("_", "-")

    @property
    def is_flag(self):
        return self.parse is flag

    def convert(self, value):
        """``value`` as the function takes it; ``ValueError("must be ...; got ...")`` otherwise."""
        v = self.parse(value)
        if self.choices is not None and v not in self.choices:
            raise ValueError(f"must be one of {', '.join(map(str, self.choices))}; got {value!r}")
        return v


def _key(name):
    return str(name).strip().lstrip("-").replace("-", "_")


def parse_parameters(table, values, where="", label=None):
    """Convert ``values`` (name -> value or text) to the keyword arguments the table describes.

    Parameters
    ----------
    table : dict name -> Parameter
    values : dict
        Keys are keyword names with ``_`` or ``-`` (a leading ``--`` is ignored); a value ``None``
        means "not given" and is dropped.
    where : str
        Prefix of error messages (``"manifest m.csv, line 3"``).
    label : callable, optional
        ``label(key, parameter) -> str`` names a value in messages; default ``column 'KEY'``.

    Returns
    -------
    dict
        Keyword arguments, typed.

    Raises
    ------
    InputError
        A name the table does not hold, or a value its converter rejects; the message names
        ``where``, the key and what was expected.
    """
    label = label or (lambda key, p: f"column {key!r}")
    lead = f"{where}: " if where else ""
    out = {}
    for key, value in values.items():
        if value is None:
            continue
        p = table.get(_key(key))
        if p is None:
            known = ", ".join(sorted(table))
            raise InputError(f"{lead}{label(key, None)} is not a parameter here (parameters: {known})")
        try:
            out[p.name] = p.convert(value)
        except ValueError as exc:
            raise InputError(f"{lead}{label(key, p)} {exc}") from None
    return out
