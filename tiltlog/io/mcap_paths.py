"""Field paths of MCAP messages: ``TOPIC.FIELD.PATH[i]``, joints by name, PlotJuggler's slash paths.

* ``angular_velocity.y``, ``position[0]`` -- our syntax (dots and ``[index]``);
* ``position[pivot]`` -- a JointState array indexed by joint name (resolved against the
  message's ``name`` list, checked on the first, middle and last message);
* ``angular_velocity/y``, ``position/1``, ``position/pivot``, ``pivot/position`` -- as
  PlotJuggler writes them (:func:`slash_path` turns them into our syntax).
"""

from __future__ import annotations

import re

from tiltlog.errors import ChannelNotFound, LogFormatError, UnitError

__all__ = ["JOINT_STATE", "JointName", "parse_source", "path_text", "slash_path", "joint_names", "not_a_number"]

JOINT_STATE = ("sensor_msgs/msg/JointState", "sensor_msgs/JointState")
_JOINT = JOINT_STATE
_TOKEN = re.compile(r"([^.\[\]]+)|\[(\d+)\]|\[([^\[\]]+)\]")
_ARRAYS = ("position", "velocity", "effort")


class JointName(str):
    """A field-path token that indexes a JointState array by joint name: ``position[pivot]``."""


def parse_source(text: str) -> list[str | int]:
    """Split a field path like ``position[0]``, ``position[pivot]`` or ``angular_velocity.y`` into tokens.

    ``[i]`` gives an int, ``[name]`` a :class:`JointName` (resolved against the message's ``name`` list).
    """
    tokens: list[str | int] = []
    pos = 0
    for m in _TOKEN.finditer(text):
        if m.start() != pos and text[pos:m.start()] != ".":
            raise UnitError(f"cannot parse field path {text!r} near {text[pos:]!r}")
        if m.group(1) is not None:
            tokens.append(m.group(1))
        elif m.group(2) is not None:
            tokens.append(int(m.group(2)))
        else:
            tokens.append(JointName(m.group(3).strip().strip("'\"")))
        pos = m.end()
    if pos != len(text) or not tokens:
        raise UnitError(f"cannot parse field path {text!r}")
    return tokens


def _fields(obj) -> list[str]:
    if isinstance(obj, dict):
        return list(obj)
    return list(getattr(obj, "__slots__", ()))


def _get(obj, tokens: list[str | int], where: str):
    for i, tok in enumerate(tokens):
        try:
            obj = obj[tok] if isinstance(tok, int) or isinstance(obj, dict) else getattr(obj, tok)
        except (KeyError, AttributeError, IndexError, TypeError):
            done = "".join(f"[{t}]" if isinstance(t, int) else f".{t}" for t in tokens[:i])
            if isinstance(tok, int):
                size = len(obj) if hasattr(obj, "__len__") else 0
                raise ChannelNotFound(f"{where}{done}[{tok}]: index out of range (length {size})") from None
            raise ChannelNotFound(f"{where}{done}: no field {tok!r}; fields are {', '.join(_fields(obj)) or 'none'}") from None
    return obj


def _is_number(x) -> bool:
    return isinstance(x, (int, float)) and not isinstance(x, bool)


def _field(obj, name: str):
    return obj.get(name) if isinstance(obj, dict) else getattr(obj, name, None)


def _numeric(x) -> bool:
    """A number, or a non-empty list of numbers (a channel can index it)."""
    if _is_number(x):
        return True
    return isinstance(x, (list, tuple)) and len(x) > 0 and all(_is_number(v) for v in x)


def not_a_number(where: str, value, parent) -> str:
    """Why the field ``where`` (its ``value``, inside ``parent``) cannot be a channel, and what can.

    A list says what it holds (a JointState's ``name`` list shows the joints); the numeric
    fields beside it are listed, never an empty "fields are".
    """
    if isinstance(value, (list, tuple)):
        kinds = "/".join(sorted({type(x).__name__ for x in value})) or "items"
        shown = ", ".join(repr(x) if isinstance(x, str) else f"{x:g}" if _is_number(x) else type(x).__name__
                          for x in value[:8]) + (", ..." if len(value) > 8 else "")
        what = f"a list of {len(value)} {kinds}" + (f" ({shown})" if value else "")
        if _numeric(value):
            return f"{where} is {what}, not one number; pick one, e.g. {where}[0]"
    elif _fields(value):
        what = f"a message with fields {', '.join(_fields(value))}"
    else:
        what = type(value).__name__
    fields = _fields(parent)
    numeric = [f for f in fields if _numeric(_field(parent, f))]
    hint = (f"numeric fields beside it: {', '.join(numeric)}" if numeric
            else f"fields beside it: {', '.join(fields) or 'none'}")
    names = _field(parent, "name") if "name" in fields else None
    if isinstance(names, (list, tuple)) and names and any(f in numeric for f in _ARRAYS):
        hint += f"; a joint by name: {where.rsplit('.', 1)[0]}.position[{names[-1]}]"
    return f"{where} is not a number (it is {what}); {hint}"


def path_text(tokens: list) -> str:
    """Tokens back to a field path: ``["position", 1]`` -> ``"position[1]"``."""
    out = ""
    for t in tokens:
        out += f"[{t}]" if isinstance(t, (int, JointName)) else (f".{t}" if out else t)
    return out


def _sample(topic, factory) -> list:
    """The first, middle and last message, decoded (for joint names and field listings)."""
    n = len(topic.messages)
    return [topic.decoder(factory)(topic.messages.data(i)) for i in sorted({0, n // 2, n - 1})]


def joint_names(topic, factory) -> list[str] | None:
    """The ``name`` list of a JointState topic's first message (None for other types or no messages)."""
    if topic.schema_name not in _JOINT or not topic.messages:
        return None
    first = topic.decoder(factory)(topic.messages.data(0))
    names = first.get("name") if isinstance(first, dict) else getattr(first, "name", None)
    return None if names is None else [str(n) for n in names]


def _by_name(topic, tokens: list, channel: str, factory) -> tuple[list, list[str] | None]:
    """Tokens with joint names turned into indices, checked against the joint list; and that list."""
    where = f"--map {channel}={topic.topic}.{path_text(tokens)}"
    names = joint_names(topic, factory)
    if not any(isinstance(t, JointName) for t in tokens):
        for t in tokens:
            if names is not None and isinstance(t, int) and t >= len(names):
                raise ChannelNotFound(f"{where}: index out of range (length {len(names)}); the joints are "
                                      f"{', '.join(repr(n) for n in names) or 'none'}"
                                      + (f" (by name: [{names[-1]}])" if names else ""))
        return tokens, names
    msgs = _sample(topic, factory)
    out = []
    for i, t in enumerate(tokens):
        if not isinstance(t, JointName):
            out.append(t)
            continue
        lists = []
        for m in msgs:
            parent = _get(m, out[:-1], topic.topic)
            got = parent.get("name") if isinstance(parent, dict) else getattr(parent, "name", None)
            if got is None:
                raise ChannelNotFound(f"{where}: [{t}] indexes by name, which needs a message with a 'name' "
                                      f"list (a JointState); use an index, e.g. [0]")
            lists.append([str(n) for n in got])
        if t not in lists[0]:
            raise ChannelNotFound(f"{where}: no joint {str(t)!r}; the joints are "
                                  f"{', '.join(repr(n) for n in lists[0]) or 'none'}")
        if any(other != lists[0] for other in lists[1:]):
            raise LogFormatError(f"topic {topic.topic}: the joint list changes between messages "
                                 f"({lists[0]} then {next(o for o in lists[1:] if o != lists[0])}); "
                                 "tiltlog reads a joint at a fixed index")
        out.append(lists[0].index(t))
    return out, names


def slash_path(rest: str, schema_name: str) -> str:
    """A PlotJuggler-style field path (``angular_velocity/y``, ``position/1``, ``position/pivot``,
    ``pivot/position``) in our syntax (``angular_velocity.y``, ``position[1]``, ``position[pivot]``)."""
    parts = [p for p in rest.split("/") if p]
    if schema_name in _JOINT and len(parts) == 2:
        if parts[0] in _ARRAYS and parts[1] not in _ARRAYS:
            return f"{parts[0]}[{parts[1]}]"
        if parts[1] in _ARRAYS and parts[0] not in _ARRAYS:
            return f"{parts[1]}[{parts[0]}]"  # PlotJuggler's own JointState naming: /joint_states/pivot/position
    out = ""
    for part in parts:
        out += f"[{part}]" if part.isdigit() else (f".{part}" if out else part)
    return out
