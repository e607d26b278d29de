"""One strict validator for every TOML input: configs, scenarios, firings, mappings, sweeps, catalogues.

A :class:`Table` wraps one parsed TOML table together with where it came from (the
file and the dotted key path) and hands out its values one key at a time, each
checked for its type (never coerced: ``"false"`` is not a boolean, ``"ten"`` not a
number), for finiteness and for its range. :meth:`Table.done` then refuses every key
that was never asked for, suggesting the nearest known one. Every failure is an
:class:`~spinsail.core.errors.InputError` whose text is ``FILE: KEY: what is wrong``
followed by what to do.
"""

from __future__ import annotations

import difflib
import math
from collections.abc import Iterable, Mapping
from typing import Any

from spinsail.core.arguments import NAME_RULE, name_problem
from spinsail.core.errors import InputError

REQUIRED = object()  # default of a key that must be present
# No SI quantity of a sail craft's description comes near this magnitude; beyond it products and
# squares of a few such numbers overflow a float (about 1.8e308) in the models.
MAX_MAGNITUDE = 1e15


def suggest(name: str, known: Iterable[str]) -> str:
    """``"; did you mean 'x'?"`` for the known name nearest to ``name``, or ``""`` if none is near."""
    close = difflib.get_close_matches(str(name), sorted(set(map(str, known))), n=1, cutoff=0.6)
    return f"; did you mean {close[0]!r}?" if close else ""


def unknown_key(source: str, key: str, name: str, known: Iterable[str]) -> InputError:
    """The error for an unknown key ``name`` at dotted ``key`` of ``source``."""
    known = sorted(set(map(str, known)))
    listing = f" (known: {', '.join(known)})" if known else ""
    return InputError(f"{source}: {key}: unknown key{suggest(name, known)}{listing}")


def check_keys(data: Mapping, known: Iterable[str], where: str, source: str) -> None:
    """Refuse the first key of ``data`` that is not in ``known``, naming the nearest known one."""
    known = set(known)
    for name in data:
        if name not in known:
            raise unknown_key(source, f"{where}.{name}" if where else str(name), str(name), known)


def check_magnitude(value: float, fail) -> None:
    """Raise ``fail(what)`` if ``|value|`` exceeds :data:`MAX_MAGNITUDE`."""
    if abs(value) > MAX_MAGNITUDE:
        raise fail(f"{value!r} is beyond any physical value (|x| <= {MAX_MAGNITUDE:g})")


def _kind(value: Any) -> str:
    if isinstance(value, bool):
        return "a boolean"
    if isinstance(value, int):
        return "an integer"
    if isinstance(value, float):
        return "a number"
    if isinstance(value, str):
        return "a string"
    if isinstance(value, list):
        return "an array"
    if isinstance(value, Mapping):
        return "a table"
    return type(value).__name__


class Table:
    """A TOML table with the path of keys that led to it, for strict reading and error messages.

    Parameters
    ----------
    data : Mapping
        The parsed table.
    where : str
        Dotted key path of the table in its file ("" for the top level).
    source : str
        The file (or other origin) named first in every error.
    """

    def __init__(self, data: Any, where: str, source: str):
        if not isinstance(data, Mapping):
            raise InputError(f"{source}: {where or 'top level'}: expected a table; got {_kind(data)} {data!r}")
        self.data = data
        self.where = where
        self.source = source
        self.used: set[str] = set()
        self.asked: set[str] = set()

    # ---- plumbing -----------------------------------------------------------------------

    def key(self, name: str) -> str:
        return f"{self.where}.{name}" if self.where else name

    def fail(self, name: str, what: str) -> InputError:
        return InputError(f"{self.source}: {self.key(name)}: {what}")

    def has(self, name: str) -> bool:
        self.asked.add(name)
        return name in self.data

    def raw(self, name: str, default: Any = REQUIRED) -> Any:
        """The value as parsed, marked as used; ``default`` if absent (missing is an error without one)."""
        self.asked.add(name)
        if name not in self.data:
            if default is REQUIRED:
                raise self.fail(name, "missing; add it")
            return default
        self.used.add(name)
        return self.data[name]

    def done(self, known: Iterable[str] = ()) -> None:
        """Refuse any key never asked for; ``known`` adds names to suggest from."""
        for name in self.data:
            if name not in self.used:
                raise unknown_key(self.source, self.key(name), name, self.asked | set(known))

    # ---- typed values -------------------------------------------------------------------

    def number(self, name: str, default: Any = REQUIRED, *, positive: bool = False, nonneg: bool = False,
               below: float | None = None, min: float | None = None, max: float | None = None,
               nonzero: bool = False) -> float:
        """A finite number (an integer is accepted as one), range-checked."""
        value = self.raw(name, default)
        if value is default and name not in self.data:
            return value
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise self.fail(name, f"expected a number; got {_kind(value)} {value!r}")
        value = float(value)
        if not math.isfinite(value):
            raise self.fail(name, f"must be finite; got {value!r}")
        check_magnitude(value, lambda what: self.fail(name, what))
        if positive and not value > 0:
            raise self.fail(name, f"must be > 0; got {value!r}")
        if nonneg and value < 0:
            raise self.fail(name, f"must be >= 0; got {value!r}")
        if nonzero and value == 0:
            raise self.fail(name, "must not be 0 (a zero factor erases the data)")
        if below is not None and not value < below:
            raise self.fail(name, f"must be < {below}; got {value!r}")
        if min is not None and value < min:
            raise self.fail(name, f"must be >= {min}; got {value!r}")
        if max is not None and value > max:
            raise self.fail(name, f"must be <= {max}; got {value!r}")
        return value

    def integer(self, name: str, default: Any = REQUIRED, *, minimum: int | None = None,
                maximum: int | None = None) -> int:
        """An integer (not a float, not a boolean) in [minimum, maximum]."""
        value = self.raw(name, default)
        if value is default and name not in self.data:
            return value
        if isinstance(value, bool) or not isinstance(value, int):
            raise self.fail(name, f"expected an integer; got {_kind(value)} {value!r}")
        if minimum is not None and value < minimum:
            raise self.fail(name, f"must be >= {minimum}; got {value!r}")
        if maximum is not None and value > maximum:
            raise self.fail(name, f"must be <= {maximum}; got {value!r}")
        return value

    def string(self, name: str, default: Any = REQUIRED, *, choices: Iterable[str] | None = None,
               nonempty: bool = False) -> str:
        """A string, optionally one of ``choices``."""
        value = self.raw(name, default)
        if value is default and name not in self.data:
            return value
        if not isinstance(value, str):
            raise self.fail(name, f"expected a string; got {_kind(value)} {value!r}")
        if nonempty and not value.strip():
            raise self.fail(name, "must not be empty")
        if choices is not None:
            choices = list(choices)
            if value not in choices:
                raise self.fail(name, f"{value!r} is not one of {', '.join(map(repr, choices))}"
                                      f"{suggest(value, choices)}")
        return value

    def name(self, name: str, default: Any = REQUIRED) -> str:
        """A name of :data:`spinsail.core.arguments.NAME_RULE`: it names files and table cells."""
        value = self.string(name, default)
        if name in self.data:
            problem = name_problem(value)
            if problem is not None:
                raise self.fail(name, f"{value!r}: {problem}; give a name of {NAME_RULE}")
        return value

    def text(self, name: str, default: Any = REQUIRED, *, nonempty: bool = False) -> str:
        """A string of one line (a title, a citation): no line break or other control character, which
        would cut the Markdown caption it becomes."""
        value = self.string(name, default, nonempty=nonempty)
        if isinstance(value, str):
            bad = next((ch for ch in value if not ch.isprintable()), None)
            if bad is not None:
                raise self.fail(name, f"{bad!r} in {value!r}: give one line of text, without line breaks or tabs")
        return value

    def boolean(self, name: str, default: Any = REQUIRED) -> bool:
        """true or false (a string "false" is refused, not taken as true)."""
        value = self.raw(name, default)
        if value is default and name not in self.data:
            return value
        if not isinstance(value, bool):
            raise self.fail(name, f"expected true or false; got {_kind(value)} {value!r}")
        return value

    def vector(self, name: str, n: int) -> tuple[float, ...]:
        """A list of exactly ``n`` finite numbers."""
        value = self.raw(name)
        if (not isinstance(value, list) or len(value) != n
                or any(isinstance(v, bool) or not isinstance(v, (int, float)) for v in value)):
            raise self.fail(name, f"expected a list of {n} numbers; got {value!r}")
        out = tuple(float(v) for v in value)
        if not all(math.isfinite(v) for v in out):
            raise self.fail(name, f"must be finite; got {value!r}")
        for v in out:
            check_magnitude(v, lambda what: self.fail(name, what))
        return out

    def table(self, name: str, default: Any = REQUIRED) -> Table:
        """A sub-table (``default`` must be a mapping, e.g. ``{}``, to make it optional)."""
        return Table(self.raw(name, default), self.key(name), self.source)

    def tables(self, name: str, maximum: int | None = None) -> list[Table]:
        """An array of tables (``[[name]]``), empty if absent; with ``maximum``, at most that many.

        The count is checked before any entry is read, so a file of a million entries is refused at once.
        """
        value = self.raw(name, [])
        if not isinstance(value, list):
            raise self.fail(name, f"expected an array of tables ([[{self.key(name)}]]); got {_kind(value)}")
        if maximum is not None and len(value) > maximum:
            raise self.fail(name, f"{len(value)} entries, beyond the limit of {maximum} (docs/errors.md, input "
                                  "limits); split the file or give the right one")
        return [Table(v, f"{self.key(name)}[{i}]", self.source) for i, v in enumerate(value)]

    def names(self, *, checked: bool = False) -> list[str]:
        """The keys of a table whose keys are free names (e.g. [extra.NAME]); all marked used.

        ``checked``: each must be a name of ``NAME_RULE`` (a key that names files and table cells).
        """
        if checked:
            for key in self.data:
                problem = name_problem(key)
                if problem is not None:
                    raise InputError(f"{self.source}: {self.where or 'top level'}: key {key!r}: {problem}; "
                                     f"give a name of {NAME_RULE}")
        self.used |= set(self.data)
        return list(self.data)
