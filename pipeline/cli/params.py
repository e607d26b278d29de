"""Click parameter types shared by every command: finite, range-checked numbers, and names; JSON output.

Every numeric option of the CLI is declared with one of these, so that NaN, infinity
and out-of-range values are refused while the command line is parsed, with the
option's name in the one-line error (exit 2), before any file is read. An option that
names an event (which names files and table rows) takes a :data:`NAME`. What a ``--json``
option prints goes through :func:`echo_json`: standard JSON, null where a value is missing.
"""

from __future__ import annotations

import json
import logging
import math
from pathlib import Path
from typing import Any

import click

from spinsail.core import arguments

# Range of a "positive, finite" option unless it says otherwise (in the option's own unit); the
# Python API checks the same bounds (spinsail.core.arguments, which says why).
DEFAULT_MAX = arguments.LARGEST
DEFAULT_MIN_POSITIVE = arguments.SMALLEST_POSITIVE


# Informational messages of the commands (what ran, what was written) and whether progress bars
# show: the top-level --quiet and --verbose set this logger's level. Errors never go through it.
LOG = logging.getLogger("spinsail")


def quiet() -> bool:
    """Whether informational messages and progress bars are off (``spinsail --quiet``)."""
    return not LOG.isEnabledFor(logging.INFO)


# A default path relative to the current folder says so in --help: the commands run from anywhere,
# and an unexplained outputs/ would appear wherever the user happens to stand.
CWD = "in the current folder"


def cwd_default(path: str) -> dict:
    """click option keywords for a default ``path`` relative to the current folder, shown as such."""
    return {"default": Path(path), "show_default": f"{path} {CWD}"}


def _fmt(value: float) -> str:
    return f"{value:g}"


class FiniteFloat(click.ParamType):
    """A finite float within optional bounds; ``min_open``/``max_open`` exclude the bound itself.

    Parameters
    ----------
    min, max : float, optional
        Bounds in the option's own unit (named in its help).
    min_open, max_open : bool
        Whether the bound itself is excluded.
    """

    name = "float"

    def __init__(self, min: float | None = None, max: float | None = None, *, min_open: bool = False,
                 max_open: bool = False):
        self.min, self.max, self.min_open, self.max_open = min, max, min_open, max_open

    def describe(self) -> str:
        lo = "" if self.min is None else f"{_fmt(self.min)}{'<' if self.min_open else '<='}"
        hi = "" if self.max is None else f"{'<' if self.max_open else '<='}{_fmt(self.max)}"
        return f"{lo}x{hi}" if lo or hi else "finite"

    def get_metavar(self, param, ctx=None) -> str:
        return f"FLOAT {self.describe()}" if (self.min is not None or self.max is not None) else "FLOAT"

    def convert(self, value, param, ctx) -> float:
        if isinstance(value, bool):
            self.fail(f"{value!r} is not a number", param, ctx)
        if isinstance(value, (int, float)):
            number = float(value)
        else:
            try:
                number = float(str(value).strip())
            except ValueError:
                self.fail(f"{value!r} is not a number", param, ctx)
        if not math.isfinite(number):
            self.fail(f"{value!r} is not a finite number; give one in {self.describe()}", param, ctx)
        if self.min is not None and (number < self.min or (self.min_open and number == self.min)):
            self.fail(f"{_fmt(number)} is out of range; give one in {self.describe()}", param, ctx)
        if self.max is not None and (number > self.max or (self.max_open and number == self.max)):
            self.fail(f"{_fmt(number)} is out of range; give one in {self.describe()}", param, ctx)
        return number


ANY = FiniteFloat()
POSITIVE = FiniteFloat(DEFAULT_MIN_POSITIVE, DEFAULT_MAX)
NONNEGATIVE = FiniteFloat(0.0, DEFAULT_MAX)
FRACTION = FiniteFloat(0.0, 1.0)  # [0, 1]
OPEN_FRACTION = FiniteFloat(0.0, 1.0, min_open=True, max_open=True)  # (0, 1)


class Name(click.ParamType):
    """A name of :data:`spinsail.core.arguments.NAME_RULE`: an event's, which names files and table rows."""

    name = "name"

    def convert(self, value, param, ctx) -> str:
        problem = arguments.name_problem(str(value))
        if problem is not None:
            self.fail(f"{value!r}: {problem}; give a name of {arguments.NAME_RULE}", param, ctx)
        return str(value)


NAME = Name()


def json_text(doc: Any, *, indent: int | None = None, sort_keys: bool = False) -> str:
    """``doc`` as standard JSON, as ``--json`` prints it: a missing value (NaN, infinity) is null, a path its text."""
    from spinsail.core.products import json_safe  # pandas and pyarrow only once a command prints JSON

    return json.dumps(json_safe(doc), indent=indent, sort_keys=sort_keys, allow_nan=False, default=str)


def echo_json(doc: Any, *, indent: int | None = None, sort_keys: bool = False) -> None:
    """Print ``doc`` as :func:`json_text` writes it (what every ``--json`` option prints)."""
    click.echo(json_text(doc, indent=indent, sort_keys=sort_keys))


def count(minimum: int = 1, maximum: int = arguments.MAX_COUNT) -> click.IntRange:
    """An integer option in [minimum, maximum]."""
    return click.IntRange(minimum, maximum)


def float_list(text: str, option: str, kind: FiniteFloat = POSITIVE) -> tuple[float, ...]:
    """Comma-separated numbers of an option, each checked by ``kind``; BadParameter naming ``option``."""
    values = []
    for item in (v.strip() for v in text.split(",")):
        if not item:
            continue
        try:
            values.append(kind.convert(item, None, None))
        except click.BadParameter as exc:
            raise click.BadParameter(exc.message, param_hint=option) from None
    if not values:
        raise click.BadParameter(f"{text!r}: give comma-separated numbers", param_hint=option)
    return tuple(values)


# Option-specific limits, each with its reason.
MAX_DETREND_DEGREE = arguments.MAX_DETREND_DEGREE
MAX_PAD = arguments.MAX_PAD
MAX_WORKERS = arguments.MAX_WORKERS
# Nsc = Iz/Ix <= 2 for a real body (Iz <= Ix + Iy); sim.fmm.NSC_MAX.
NSC = FiniteFloat(0.0, 2.0, min_open=True)
# I1/Ix: sail over main-body inertia; beyond 1e6 the FMM's cubic loses its roots to rounding.
INERTIA_RATIO = FiniteFloat(0.0, 1e6, min_open=True)
# MPM mesh resolution (radial lines per quarter panel); the run's memory and time estimate
# refuses what this machine cannot do (docs/errors.md), so the bound here is only a sanity one.
RESOLUTION = click.IntRange(2, 100_000)


class RenamedOption(click.Option):
    """An option whose earlier spellings (``old``) still parse, hidden from ``--help`` and completion.

    Seconds end in ``-s`` and frequencies in ``-hz`` on every command; the names an option had
    before it followed that rule stay accepted, so that scripts written against them keep working.
    """

    def __init__(self, *args, old: tuple[str, ...] = (), **kwargs):
        super().__init__(*args, **kwargs)
        self.old = tuple(old)

    def add_to_parser(self, parser, ctx) -> None:
        shown = self.opts
        self.opts = [*shown, *self.old]
        try:
            super().add_to_parser(parser, ctx)
        finally:
            self.opts = shown


def option(*decls: str, old: str | tuple[str, ...] = (), **kwargs):
    """``click.option`` with earlier spellings ``old`` that still parse but are not shown (:class:`RenamedOption`)."""
    return click.option(*decls, cls=RenamedOption, old=(old,) if isinstance(old, str) else tuple(old), **kwargs)
