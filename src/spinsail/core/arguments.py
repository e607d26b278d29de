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
# Samples of one array or table handed to the API: 2^27 float64 samples are 1 GiB a column, and
# the analysis holds several copies of a window.
MAX_SAMPLES = 1 << 27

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


def _kind(value: Any) -> str:
    """``a list``, ``an int``, ``None``: the kind of ``value`` as a message names it."""
    if value is None:
        return "missing (None)"
    kind = type(value).__name__
    return f"{'an' if kind[:1].lower() in 'aeiou' else 'a'} {kind}"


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


def real_number(name: str, value: Any) -> float:
    """``value`` as a float, refused unless a real number (NaN and infinity pass: "not known")."""
    if isinstance(value, bool) or not isinstance(value, numbers.Real):
        raise _refuse(BadType, name, value, f"not a number ({_kind(value)})", "a number")
    return float(value)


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
        raise _refuse(BadType, name, value, _kind(value), what)
    return value


def function(name: str, value: Any) -> Callable[..., Any]:
    """``value``, refused unless callable."""
    if not callable(value):
        raise _refuse(BadType, name, value, f"not callable ({type(value).__name__})", "a function")
    return value


def _size(value: Any) -> int | None:
    """How many values ``value`` holds, from its shape or length alone (None: it does not say)."""
    shape = getattr(value, "shape", None)
    if isinstance(shape, tuple) and all(isinstance(n, numbers.Integral) for n in shape):
        return math.prod(int(n) for n in shape)
    try:
        return len(value)
    except TypeError:
        return None


def _not_real(dtype) -> str | None:
    """What is wrong with values of ``dtype`` for a real number (None: nothing)."""
    return {"b": "booleans", "c": "complex numbers", "U": "strings", "S": "bytes", "M": "datetimes",
            "m": "timedeltas", "V": "raw records"}.get(dtype.kind)


def sample_count(name: str, value: Any, *, limit: int = MAX_SAMPLES) -> None:
    """Refuse, before any copy, an array or table of more than ``limit`` values (rows)."""
    n = _size(value)
    if n is not None and n > limit:
        raise BadValue(f"{name}: {n} values, beyond the limit of {limit} (MAX_SAMPLES, docs/errors.md); "
                       "give a shorter span")


def one_d_array(name: str, value: Any, *, unit: str = "", finite: bool = True, increasing: bool = False,
                limit: int = MAX_SAMPLES):
    """``value`` as a 1-D float64 numpy array, refused unless 1-D real numbers (all finite when ``finite``).

    Booleans, complex numbers, strings and datetimes are refused, not converted; so is an array
    of more than ``limit`` values, from its size before any copy. With ``increasing`` the values
    must rise strictly (times: sorted, none repeated).
    """
    import numpy as np

    shown_unit = unit if not unit or unit.startswith("[") else f"[{unit}]"
    wanted = f"a 1-D array of {'finite ' if finite else ''}real numbers{_unit(shown_unit)}"
    if increasing:
        wanted += ", strictly increasing"
    if isinstance(value, (str, bytes, Mapping, set, frozenset)) or value is None:
        raise _refuse(BadType, name, value, f"not an array ({_kind(value)})", wanted)
    sample_count(name, value, limit=limit)
    try:
        raw = np.asarray(value)
    except (TypeError, ValueError):  # ragged nesting
        raise _refuse(BadType, name, value, "not an array of numbers", wanted) from None
    if raw.dtype.kind == "O":
        if not all(isinstance(v, numbers.Real) and not isinstance(v, bool) for v in raw.flat):
            raise _refuse(BadType, name, value, "not an array of real numbers", wanted)
    elif _not_real(raw.dtype):
        raise BadType(f"{name}: an array of {_not_real(raw.dtype)} ({raw.dtype}); give {wanted}")
    a = raw.astype(np.float64, copy=False)
    if a.ndim != 1:
        raise BadValue(f"{name}: an array of shape {a.shape} ({a.ndim}-D); give {wanted}")
    if finite:
        bad = np.flatnonzero(~np.isfinite(a))
        if bad.size:
            raise BadValue(f"{name}[{bad[0]}] = {float(a[bad[0]])!r}: not finite ({bad.size} of {a.size} values); "
                           f"give {wanted}")
    if increasing and a.size > 1:
        steps = np.diff(a)
        bad = np.flatnonzero(~(steps > 0))
        if bad.size:
            i = int(bad[0]) + 1
            problem = ("repeats the one before it" if a[i] == a[i - 1]
                       else f"is below {name}[{i - 1}] = {float(a[i - 1])!r}")
            raise BadValue(f"{name}[{i}] = {float(a[i])!r}: {problem} ({bad.size} of {steps.size} steps do not rise); "
                           f"give {wanted}, e.g. sorted with duplicates dropped")
    return a


def same_length(arrays: Mapping[str, Any]) -> int:
    """The common length of the named sequences; ValueError naming them when they differ."""
    lengths = {name: len(a) for name, a in arrays.items()}
    if len(set(lengths.values())) > 1:
        shown = ", ".join(f"{name} {n}" for name, n in lengths.items())
        raise BadValue(f"unequal lengths ({shown}); give {' and '.join(lengths)} of one length")
    return next(iter(lengths.values()), 0)


def data_frame(name: str, value: Any, columns: Collection[str] = (), *, real: bool = False,
               limit: int = MAX_SAMPLES):
    """``value``, refused unless a pandas DataFrame holding ``columns`` and at most ``limit`` rows.

    With ``real`` each of ``columns`` must hold real numbers (no booleans, complex numbers,
    strings or datetimes), judged from its dtype.
    """
    import pandas as pd

    wanted = "a pandas DataFrame" + (f" with columns {', '.join(columns)}" if columns else "")
    if real:
        wanted += " of real numbers"
    if not isinstance(value, pd.DataFrame):
        raise _refuse(BadType, name, value, _kind(value), wanted)
    missing = [c for c in columns if c not in value.columns]
    if missing:
        raise BadValue(f"{name}: no column(s) {', '.join(missing)}; give {wanted}")
    if value.columns.duplicated().any():
        raise BadValue(f"{name}: columns repeat ({', '.join(map(str, value.columns[value.columns.duplicated()]))}); "
                       "give each column once")
    sample_count(name, value.index, limit=limit)
    for c in columns if real else ():
        dtype = value[c].dtype
        if getattr(dtype, "kind", "O") not in "iuf":
            raise BadType(f"{name}[{c!r}]: a column of {_not_real(dtype) or 'objects'} ({dtype}); give {wanted}")
    return value


def record(name: str, value: Any, fields: Mapping[str, Callable[[str, Any], Any]], what: str) -> Mapping[str, Any]:
    """``value``, refused unless a mapping holding every key of ``fields``, each passing its check.

    ``fields`` maps a key to ``check(name, value)`` (one of the checks here, with its options
    bound); the message of a failed one names ``name[key]``.
    """
    m = mapping(name, value, what)
    missing = [k for k in fields if k not in m]
    if missing:
        raise BadValue(f"{name}: no key(s) {', '.join(map(repr, missing))}; give {what}")
    for key, check in fields.items():
        check(f"{name}[{key!r}]", m[key])
    return m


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
