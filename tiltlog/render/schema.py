"""The JSON Schema of ``metrics.json`` (shipped as package data) and a small validator for the subset it uses.

``tiltlog report --schema`` prints the schema; CI scripts can rely on the keys it requires. The
validator knows ``type``, ``const``, ``enum``, ``required``, ``properties``,
``additionalProperties`` (a schema), ``items``, ``minItems`` and ``maxItems`` -- enough for this
schema, without a dependency.
"""

from __future__ import annotations

import json
from importlib import resources

__all__ = ["SCHEMA_VERSION", "schema_text", "load_schema", "validate"]

#: The ``schema_version`` this code writes into ``metrics.json``.
SCHEMA_VERSION = 2

_TYPES = {
    "object": lambda v: isinstance(v, dict),
    "array": lambda v: isinstance(v, list),
    "string": lambda v: isinstance(v, str),
    "boolean": lambda v: isinstance(v, bool),
    "integer": lambda v: isinstance(v, int) and not isinstance(v, bool),
    "number": lambda v: isinstance(v, (int, float)) and not isinstance(v, bool),
    "null": lambda v: v is None,
}


def schema_text() -> str:
    """The schema file's text."""
    return resources.files("tiltlog.render").joinpath("schemas/metrics.schema.json").read_text(encoding="utf-8")


def load_schema() -> dict:
    """The schema as a dict."""
    return json.loads(schema_text())


def validate(obj, schema: dict | None = None, path: str = "$") -> list[str]:
    """Every place where ``obj`` breaks ``schema`` (default: the metrics schema), one line each; [] if none."""
    schema = load_schema() if schema is None else schema
    errors: list[str] = []
    if "const" in schema and obj != schema["const"]:
        errors.append(f"{path}: {obj!r} is not {schema['const']!r}")
    if "enum" in schema and obj not in schema["enum"]:
        errors.append(f"{path}: {obj!r} is not one of {schema['enum']}")
    if "type" in schema:
        types = schema["type"] if isinstance(schema["type"], list) else [schema["type"]]
        if not any(_TYPES[t](obj) for t in types):
            errors.append(f"{path}: {type(obj).__name__} is not {' or '.join(types)}")
            return errors
    if isinstance(obj, dict):
        errors += [f"{path}: missing key {k!r}" for k in schema.get("required", ()) if k not in obj]
        props = schema.get("properties", {})
        extra = schema.get("additionalProperties")
        for k, v in obj.items():
            if k in props:
                errors += validate(v, props[k], f"{path}.{k}")
            elif isinstance(extra, dict):
                errors += validate(v, extra, f"{path}.{k}")
            elif extra is False:
                errors.append(f"{path}: unexpected key {k!r}")
    if isinstance(obj, list):
        if len(obj) < schema.get("minItems", 0) or len(obj) > schema.get("maxItems", len(obj)):
            errors.append(f"{path}: {len(obj)} items, outside [{schema.get('minItems', 0)}, {schema.get('maxItems')}]")
        if "items" in schema:
            for i, v in enumerate(obj):
                errors += validate(v, schema["items"], f"{path}[{i}]")
    return errors
