"""The parameter file of tiltlog (``params.toml``): tables of scalars, one level of nesting.

Example::

    [identified]
    delay_s = 0.6
    sample_rate_hz = 500.0

    [identified.model]
    kind = "first-order"
    cutoff_hz = 0.16

Read with the standard library's :mod:`tomllib`; written by hand (the schema is
simple): floats with ``repr`` (exact round trip), ``inf`` / ``-inf`` / ``nan`` as
TOML spells them, strings as TOML basic strings, a list of numbers as an array (``None`` as
``nan``). Written atomically.
"""

from __future__ import annotations

import json
import math
import numbers
import os
import re
import tomllib
from typing import Mapping

from tiltlog.errors import ParamsError
from tiltlog.io.atomic import atomic_write
from tiltlog.io.params_schema import check_tables

__all__ = ["read_params", "write_params"]

_BARE_KEY = re.compile(r"^[A-Za-z0-9_-]+$")


def read_params(path: str | os.PathLike) -> dict[str, dict]:
    """Read a parameter file.

    Returns
    -------
    dict
        Table name -> its keys (nested tables are nested dicts); top-level text settings
        (``recommended = "model"``) as strings.

    Raises
    ------
    ParamsError
        Missing file, bad TOML (with TOML's line / column), a value outside a table, or a value of the
        wrong type, not finite or outside its physical range (:mod:`tiltlog.io.params_schema`: the file,
        the table and the key named).
    """
    try:
        with open(path, "rb") as f:
            data = tomllib.load(f)
    except FileNotFoundError:
        raise ParamsError(f"{path}: no such parameter file") from None
    except tomllib.TOMLDecodeError as exc:
        raise ParamsError(f"{path}: not valid TOML: {exc}") from None
    except (OSError, UnicodeDecodeError) as exc:
        raise ParamsError(f"{path}: cannot read parameter file: {exc}") from None
    loose = [k for k, v in data.items() if not isinstance(v, (dict, str))]
    if loose:
        raise ParamsError(
            f"{path}: key(s) {', '.join(loose)} outside any [table]; only text settings such as "
            "recommended = \"model\" stand at the top, every parameter belongs to a table"
        )
    check_tables(data, str(path))
    return data


def _key(k: str) -> str:
    if not isinstance(k, str) or not k:
        raise ParamsError(f"parameter name {k!r} must be a non-empty string")
    return k if _BARE_KEY.match(k) else json.dumps(k)


def _value(v, where: str) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, numbers.Integral):
        return str(int(v))
    if isinstance(v, numbers.Real):
        x = float(v)
        if math.isnan(x):
            return "nan"
        if math.isinf(x):
            return "inf" if x > 0 else "-inf"
        return repr(x)
    if isinstance(v, str):
        return json.dumps(v)
    if isinstance(v, (list, tuple)) and all(x is None or (isinstance(x, numbers.Real) and not isinstance(x, bool))
                                            for x in v):
        return "[" + ", ".join("nan" if x is None else _value(x, where) for x in v) + "]"
    raise ParamsError(f"{where}: value {v!r} of type {type(v).__name__} cannot be written (use float, int, str, bool or a list of numbers)")


def write_params(path: str | os.PathLike, tables: Mapping[str, Mapping]) -> None:
    """Write a parameter file atomically.

    Parameters
    ----------
    path : str or os.PathLike
    tables : Mapping
        Table name -> {key: float | int | str | bool | list of numbers | Mapping of such values}
        (a Mapping value becomes a ``[table.key]`` sub-table); a str value at the top
        level is a top-level setting (``recommended = "model"``), written first.

    Raises
    ------
    ParamsError
        A value that is not a scalar, or nesting deeper than one level.
    """
    lines: list[str] = []
    top = [(k, v) for k, v in tables.items() if isinstance(v, str)]
    for k, v in top:
        lines.append(f"{_key(k)} = {_value(v, k)}")
    if top:
        lines.append("")
    for name, table in tables.items():
        if isinstance(table, str):
            continue
        if not isinstance(table, Mapping):
            raise ParamsError(f"[{name}] must be a table (a mapping), not {type(table).__name__}")
        subs = [(k, v) for k, v in table.items() if isinstance(v, Mapping)]
        lines.append(f"[{_key(name)}]")
        for k, v in table.items():
            if not isinstance(v, Mapping):
                lines.append(f"{_key(k)} = {_value(v, f'{name}.{k}')}")
        for k, sub in subs:
            lines.append("")
            lines.append(f"[{_key(name)}.{_key(k)}]")
            for kk, vv in sub.items():
                if isinstance(vv, Mapping):
                    raise ParamsError(f"{name}.{k}.{kk}: tables nest one level at most")
                lines.append(f"{_key(kk)} = {_value(vv, f'{name}.{k}.{kk}')}")
        lines.append("")
    with atomic_write(path, "w") as f:
        f.write("\n".join(lines))
