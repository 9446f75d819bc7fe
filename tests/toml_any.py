"""A TOML writer for tests that writes *any* value a mutated params file may hold (strings in arrays,
nested arrays, booleans, NaN), which :func:`tiltlog.io.params_file.write_params` rightly refuses."""

from __future__ import annotations

import json
import math
from typing import Mapping

__all__ = ["dumps"]


def _value(v) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, int):
        return str(v)
    if isinstance(v, float):
        if math.isnan(v):
            return "nan"
        if math.isinf(v):
            return "inf" if v > 0 else "-inf"
        return repr(v)
    if isinstance(v, str):
        return json.dumps(v)
    if isinstance(v, (list, tuple)):
        return "[" + ", ".join(_value(x) for x in v) + "]"
    if isinstance(v, Mapping):
        return "{" + ", ".join(f"{json.dumps(str(k))} = {_value(x)}" for k, x in v.items()) + "}"
    raise TypeError(f"cannot write {v!r}")


def dumps(tables: Mapping) -> str:
    """``tables`` as TOML: top-level non-table values first, then ``[name]`` and ``[name.sub]`` tables."""
    lines = [f"{json.dumps(str(k))} = {_value(v)}" for k, v in tables.items() if not isinstance(v, Mapping)]
    for name, table in tables.items():
        if not isinstance(table, Mapping):
            continue
        lines.append(f"[{json.dumps(str(name))}]")
        lines += [f"{json.dumps(str(k))} = {_value(v)}" for k, v in table.items() if not isinstance(v, Mapping)]
        for k, sub in table.items():
            if isinstance(sub, Mapping):
                lines.append(f"[{json.dumps(str(name))}.{json.dumps(str(k))}]")
                lines += [f"{json.dumps(str(kk))} = {_value(vv)}" for kk, vv in sub.items()]
    return "\n".join(lines) + "\n"
