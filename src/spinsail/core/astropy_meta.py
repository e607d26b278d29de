"""The header astropy reads from a Parquet file, so that ``astropy.table.QTable.read`` gives every
product's columns with their units and timestamps as :class:`astropy.time.Time`.

astropy's Parquet reader (``astropy.io.misc.parquet``) looks for the file metadata key
``table_meta_yaml``: a YAML table header that lists each column and, under
``__serialized_columns__``, how to rebuild the columns that are astropy objects: a
:class:`~astropy.units.Quantity` (value column and unit) or a :class:`~astropy.time.Time`
(value column, its format and scale). spinsail builds that header with astropy itself from a
zero-length table of the product's columns, so the YAML is astropy's own.

A product's unit string is its documented unit, sometimes followed by a note in parentheses
("Hz (1 sigma)"); :func:`astropy_unit` gives astropy the unit alone, or None where the column is a
ratio, a count or a label.
"""

from __future__ import annotations

import functools
import re

import numpy as np
import pyarrow as pa

KEY = b"table_meta_yaml"
# Unit strings that mean "no physical unit": a ratio, a count (of standard deviations: sigma),
# a flag or a label.
DIMENSIONLESS = frozenset({"", "1", "f/f_spin", "sigma", "UTC"})


def astropy_unit(unit: str) -> str | None:
    """``unit`` (a product column's documented unit) in astropy's notation, None if dimensionless.

    The note after the unit ("Hz (1 sigma)") is dropped. The documented notation
    (``(rad/s)^2/Hz``, ``kg m^2``: products by a space, powers by ``^``, parentheses) is read here,
    since astropy's own parser takes no power of a parenthesis. A unit that does not read raises
    ValueError: a product must not lose a unit on the way to astropy.
    """
    from astropy import units as u

    core = re.sub(r"\s+\(.*\)$", "", unit.strip())
    if core in DIMENSIONLESS:
        return None
    try:
        parsed = _evaluate(core, u)
    except (ValueError, SyntaxError, TypeError, ZeroDivisionError) as exc:
        raise ValueError(f"unit {unit!r}: not a unit astropy knows ({str(exc).split('. ')[0]})") from None
    return None if parsed == u.dimensionless_unscaled else parsed.to_string()


_TOKEN = re.compile(r"\s*(?:(?P<name>[A-Za-z_%]+)|(?P<number>\d+(?:\.\d+)?)|(?P<op>\^|\*\*|[*/()]))")


def _evaluate(text: str, u):
    """A unit expression: names (astropy units), numbers only as powers, ``*``, ``/``, ``^`` or
    ``**``, parentheses, and a space between two factors for a product."""
    pieces: list[str] = []
    units = []
    pos = 0
    while pos < len(text):
        m = _TOKEN.match(text, pos)
        if m is None:
            raise ValueError(f"cannot read {text[pos:]!r}")
        pos = m.end()
        factor_ends = bool(pieces) and (pieces[-1] == ")" or pieces[-1].startswith("U[") or pieces[-1].isdigit())
        if m["name"] or m["op"] == "(":
            if factor_ends:
                pieces.append("*")  # "kg m": a product
            if m["name"]:
                units.append(u.Unit(m["name"], parse_strict="raise"))
                pieces.append(f"U[{len(units) - 1}]")
            else:
                pieces.append("(")
        elif m["number"]:
            if pieces[-1:] != ["**"]:
                raise ValueError(f"a number is only a power here: {text!r}")
            pieces.append(m["number"])
        else:
            pieces.append("**" if m["op"] in ("^", "**") else m["op"])
    # Only unit objects, operators, parentheses and integer powers reach eval (tokens checked above).
    return eval("".join(pieces), {"__builtins__": {}}, {"U": units})  # noqa: S307


def header(schema: pa.Schema, units: dict[str, str]) -> bytes:
    """The ``table_meta_yaml`` of a Parquet file of ``schema`` whose columns have ``units``
    (column -> documented unit; missing: dimensionless).

    A unit astropy does not know (an extra channel's raw unit from a user's mapping, say)
    leaves that column a plain one for astropy; spinsail's own metadata keeps the unit. The
    product schemas' own units all read (tests/test_products_interop.py)."""
    spec = tuple((f.name, str(f.type), units.get(f.name, "1")) for f in schema)
    return _header(spec)


@functools.lru_cache(maxsize=128)
def _header(spec: tuple[tuple[str, str, str], ...]) -> bytes:
    from astropy import units as u
    from astropy.table import QTable, meta, serialize
    from astropy.time import Time

    table = QTable()
    for name, typ, unit in spec:
        if typ.startswith("timestamp"):
            col = Time(np.array([], dtype="datetime64[ns]"), format="datetime64", scale="utc")
            col.info.serialize_method[None] = "formatted_value"  # the timestamp column itself, not jd1/jd2
        elif typ in ("double", "float"):
            try:
                as_unit = astropy_unit(unit)
            except ValueError:
                as_unit = None
            col = np.array([], dtype=np.float64) * u.Unit(as_unit) if as_unit else np.array([], dtype=np.float64)
        elif typ == "bool":
            col = np.array([], dtype=bool)
        elif typ.startswith("int") or typ.startswith("uint"):
            col = np.array([], dtype=np.int64)
        else:
            col = np.array([], dtype=str)
        table[name] = col
    return "\n".join(meta.get_yaml_from_table(serialize.represent_mixins_as_columns(table))).encode()
