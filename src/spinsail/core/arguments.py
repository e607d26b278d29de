"""Argument checks of the Python API: one rule per kind of argument, one shape of message.

Every public function of ``import spinsail`` and every parameter dataclass it takes (in its
``__post_init__``) checks its arguments with these. A wrong kind of value (a string for a
number, a dict for a DataFrame) raises :class:`TypeError`; a value of the right kind outside
its range (NaN, a negative span, an unknown method, a 2-D array, unequal lengths) raises
:class:`ValueError` (:class:`BadType` and :class:`BadValue`). Either names the argument, its
unit and what is allowed, so that the caller need not read a numpy traceback. The command
line treats a :class:`BadValue` as bad input (exit 2): it comes from a value in a user's file
that reached a parameter dataclass. The ranges are the ones the command-line options
use (:mod:`spinsail.pipeline.cli.params` takes its bounds from here).

numpy and pandas are imported inside the checks that need them, so that this module stays
cheap to import for the dataclasses and the command line.
"""

from __future__ import annotations

import math
import numbers
import os
import re
from collections.abc import Callable, Collection, Mapping
from pathlib import Path
from typing import Any

# Bounds of a "finite" number in its own unit: beyond them a float's arithmetic (squares,
# products with spans, reciprocals such as 1/sigma^2) overflows or loses all precision.
LARGEST = 1e12
SMALLEST_POSITIVE = 1e-9
# Counts (peaks, samples asked for): a million is beyond any use and still fits in memory.
MAX_COUNT = 1_000_000
# Worker processes of an ensemble or sweep: more than any machine it runs on has cores.
MAX_WORKERS = 256
# A polynomial trend beyond degree 10 over a long window is ill-conditioned and fits the modes themselves.
MAX_DETREND_DEGREE = 10
# Zero padding beyond 64x adds no information and multiplies the FFT's memory by the factor.
MAX_PAD = 64.0
# A name (an event's, an expected line's, a telemetry source's, a table's, a preset's) becomes part
# of file names and a cell of the CSV and Markdown tables. Its alphabet holds nothing that cuts a
# row ('#' starts a CSV comment, a line end ends a row), adds a cell (',' in CSV, '|' in Markdown),
# leaves its folder ('/', '..') or runs into a member's file suffix ('.member01'). It starts with a
# letter and is none of the words that CSV readers (pandas' defaults) take for a missing value, a
# boolean or a number, so that it reads back as the same text: "1", "nan", "NA", "true", "inf".
NAME_MAX_LENGTH = 64
NAME_RULE = (f"letters, digits, '_' and '-', starting with a letter, at most {NAME_MAX_LENGTH} characters, "
             "not na, nan, null, none, inf, infinity, true or false")
_NAME = re.compile(rf"[A-Za-z][A-Za-z0-9_-]{{0,{NAME_MAX_LENGTH - 1}}}")
_NOT_NAMES = frozenset({"na", "nan", "null", "none", "inf", "infinity", "true", "false"})


class BadValue(ValueError):
    """An argument of the right kind outside what is allowed (the message names it and the range)."""


class BadType(TypeError):
    """An argument of the wrong kind (the message names it and what to give)."""


def _unit(unit: str) -> str:
    return f" {unit}" if unit and unit != "1" else ""


def _fmt(x: float) -> str:
    return f"{x:g}"


def describe_range(min: float | None, max: float | None, *, min_open: bool = False, max_open: bool = False,
                   unit: str = "") -> str:
    """``0 <= x <= 1e12 s``: the allowed range, as messages (and option help) print it."""
    lo = "" if min is None else f"{_fmt(min)} {'<' if min_open else '<='} "
    hi = "" if max is None else f" {'<' if max_open else '<='} {_fmt(max)}"
    return f"{lo}x{hi}{_unit(unit)}" if lo or hi else f"a finite number{_unit(unit)}"


def _refuse(exc: type[BadValue | BadType], name: str, value: Any, problem: str, wanted: str) -> Exception:
    # A number or a short string is shown; an array or a table would be many lines of it.
    shown = repr(value) if isinstance(value, (numbers.Number, str, bytes, type(None))) else ""
    if len(shown) > 60:
        shown = shown[:57] + "..."
    return exc(f"{name}{f' = {shown}' if shown else ''}: {problem}; give {wanted}")


def finite_number(name: str, value: Any, *, min: float | None = -LARGEST, max: float | None = LARGEST,
                  min_open: bool = False, max_open: bool = False, unit: str = "") -> float:
    """``value`` as a float, refused unless a finite real number in [min, max] (``unit`` for the message)."""

    def wanted() -> str:  # built for a message only
        text = describe_range(min, max, min_open=min_open, max_open=max_open, unit=unit)
        return text if text.startswith("a finite") else f"a number {text}"

    # float and int first: the check runs once per value of every record read, and the ABC check is slow
    if type(value) is not float and type(value) is not int and (isinstance(value, bool)
                                                                  or not isinstance(value, numbers.Real)):
        raise _refuse(BadType, name, value, f"not a number ({type(value).__name__})", wanted())
    x = float(value)
    if not math.isfinite(x):
        raise _refuse(BadValue, name, value, "not a finite number", wanted())
    if (min is not None and (x < min or (min_open and x == min))) or \
            (max is not None and (x > max or (max_open and x == max))):
        raise _refuse(BadValue, name, value, "out of range", wanted())
    return x


def positive(name: str, value: Any, *, unit: str, max: float = LARGEST) -> float:
    """A finite number in [SMALLEST_POSITIVE, max]: a span, a rate, a resolution."""
    return finite_number(name, value, min=SMALLEST_POSITIVE, max=max, unit=unit)


def non_negative(name: str, value: Any, *, unit: str, max: float = LARGEST) -> float:
    """A finite number in [0, max]: a gap, a floor, a lowest frequency."""
    return finite_number(name, value, min=0.0, max=max, unit=unit)


def fraction(name: str, value: Any, *, open: bool = False) -> float:
    """A share in [0, 1], or in (0, 1) when ``open``."""
    return finite_number(name, value, min=0.0, max=1.0, min_open=open, max_open=open, unit="1")


def optional(check: Callable[..., Any], name: str, value: Any, **kwargs: Any) -> Any:
    """``check(name, value, **kwargs)``, except that None (the documented default) passes."""
    return None if value is None else check(name, value, **kwargs)


def integer(name: str, value: Any, *, min: int | None = None, max: int | None = None, unit: str = "") -> int:
    """``value`` as an int, refused unless an integer (not a bool, not a float) in [min, max]."""

    def wanted() -> str:
        return f"an integer {describe_range(min, max, unit=unit)}" if min is not None or max is not None \
            else "an integer"

    if isinstance(value, bool) or not isinstance(value, numbers.Integral):
        raise _refuse(BadType, name, value, f"not an integer ({type(value).__name__})", wanted())
    n = int(value)
    if (min is not None and n < min) or (max is not None and n > max):
        raise _refuse(BadValue, name, value, "out of range", wanted())
    return n


def choice(name: str, value: Any, choices: Collection[str]) -> str:
    """``value``, refused unless one of ``choices`` (strings)."""
    if not isinstance(value, str):
        raise _refuse(BadType, name, value, f"not a string ({type(value).__name__})",
                      "one of " + ", ".join(repr(c) for c in choices))
    if value not in choices:
        raise _refuse(BadValue, name, value, "not a known choice", "one of " + ", ".join(repr(c) for c in choices))
    return value


def text(name: str, value: Any, *, nonempty: bool = True) -> str:
    """``value``, refused unless a string (and not blank when ``nonempty``)."""
    if not isinstance(value, str):
        raise _refuse(BadType, name, value, f"not a string ({type(value).__name__})", "a string")
    if nonempty and not value.strip():
        raise _refuse(BadValue, name, value, "empty", "a non-empty string")
    return value


def name_problem(value: str) -> str | None:
    """What keeps the string ``value`` from being a name (:data:`NAME_RULE`), or None if it is one."""
    if _NAME.fullmatch(value):
        return "a table reads it back as a missing value, a boolean or a number" if value.lower() in _NOT_NAMES \
            else None
    if len(value) > NAME_MAX_LENGTH:
        return f"{len(value)} characters, beyond {NAME_MAX_LENGTH}"
    bad = next((ch for ch in value if not (ch.isascii() and (ch.isalnum() or ch in "_-"))), None)
    if bad is not None:
        return f"{bad!r} is not allowed in a name"
    return "empty" if not value else f"{value[0]!r} cannot start a name"


def identifier(name: str, value: Any) -> str:
    """``value``, refused unless a name of :data:`NAME_RULE` (it names files and table cells)."""
    if not isinstance(value, str):
        raise _refuse(BadType, name, value, f"not a string ({type(value).__name__})", "a name of " + NAME_RULE)
    problem = name_problem(value)
    if problem is not None:
        raise _refuse(BadValue, name, value, problem, "a name of " + NAME_RULE)
    return value


def path(name: str, value: Any) -> Path:
    """``value`` as a Path, refused unless a str or os.PathLike that is not empty."""
    if isinstance(value, bytes) or not isinstance(value, (str, os.PathLike)):
        raise _refuse(BadType, name, value, f"not a path ({type(value).__name__})", "a str or pathlib.Path")
    if not os.fspath(value):
        raise _refuse(BadValue, name, value, "an empty path", "the path of a file")
    return Path(value)


def instance(name: str, value: Any, kind: type | tuple[type, ...], what: str) -> Any:
    """``value``, refused (TypeError) unless an instance of ``kind``; ``what`` says what to give."""
    if not isinstance(value, kind):
        raise _refuse(BadType, name, value, f"a {type(value).__name__}", what)
    return value


def function(name: str, value: Any) -> Callable[..., Any]:
    """``value``, refused unless callable."""
    if not callable(value):
        raise _refuse(BadType, name, value, f"not callable ({type(value).__name__})", "a function")
    return value


def one_d_array(name: str, value: Any, *, unit: str = "", finite: bool = True):
    """``value`` as a 1-D float64 numpy array, refused unless 1-D numbers (all finite when ``finite``)."""
    import numpy as np

    wanted = f"a 1-D array of finite numbers{_unit(unit)}" if finite else f"a 1-D array of numbers{_unit(unit)}"
    if isinstance(value, (str, bytes, Mapping)) or value is None:
        raise _refuse(BadType, name, value, f"not an array ({type(value).__name__})", wanted)
    try:
        a = np.asarray(value, dtype=np.float64)
    except (TypeError, ValueError):
        raise _refuse(BadType, name, value, "not an array of numbers", wanted) from None
    if a.ndim != 1:
        raise BadValue(f"{name}: an array of shape {a.shape} ({a.ndim}-D); give {wanted}")
    if finite:
        bad = np.flatnonzero(~np.isfinite(a))
        if bad.size:
            raise BadValue(f"{name}[{bad[0]}] = {float(a[bad[0]])!r}: not finite ({bad.size} of {a.size} values); "
                           f"give {wanted}")
    return a


def same_length(arrays: Mapping[str, Any]) -> int:
    """The common length of the named sequences; ValueError naming them when they differ."""
    lengths = {name: len(a) for name, a in arrays.items()}
    if len(set(lengths.values())) > 1:
        shown = ", ".join(f"{name} {n}" for name, n in lengths.items())
        raise BadValue(f"unequal lengths ({shown}); give {' and '.join(lengths)} of one length")
    return next(iter(lengths.values()), 0)


def data_frame(name: str, value: Any, columns: Collection[str] = ()):
    """``value``, refused unless a pandas DataFrame holding ``columns``."""
    import pandas as pd

    wanted = "a pandas DataFrame" + (f" with columns {', '.join(columns)}" if columns else "")
    if not isinstance(value, pd.DataFrame):
        raise _refuse(BadType, name, value, f"a {type(value).__name__}", wanted)
    missing = [c for c in columns if c not in value.columns]
    if missing:
        raise BadValue(f"{name}: no column(s) {', '.join(missing)}; give {wanted}")
    return value


def mapping(name: str, value: Any, what: str = "a dict") -> Mapping[str, Any]:
    """``value``, refused unless a mapping (a dict)."""
    return instance(name, value, Mapping, what)


def mode_values(name: str, value: Any) -> dict[str, float]:
    """A non-empty mode name -> normalised frequency [1] mapping, each value finite and positive."""
    modes = mapping(name, value, "a dict of mode name -> f / f_spin, e.g. {'B0': 0.884}")
    if not modes:
        raise BadValue(f"{name}: no modes; give at least one, e.g. {{'B0': 0.884}}")
    out = {}
    for key, f in modes.items():
        out[identifier(f"{name} key", key)] = positive(f"{name}[{key!r}]", f, unit="[f / f_spin]")
    return out
