"""Message hygiene: every error and warning names its file once and shows no library reprs.

Used by the CLI and by the command-level modules (:mod:`tiltlog.commands.report`) that print per-log lines.
"""

from __future__ import annotations

import os
import re

__all__ = ["clean_message", "name_once", "without_name"]

NP_REPR = re.compile(r"np\.(?:float|int|uint|complex)\d*\(([^()]*)\)|np\.(True|False)_")


def clean_message(text: str) -> str:
    """A message without library reprs (``np.float64(29.99)`` -> ``29.99``) or line breaks."""
    text = NP_REPR.sub(lambda m: m.group(1) if m.group(1) is not None else m.group(2), text)
    return " ".join(text.split())


def name_once(path: str | None, message: str) -> str:
    """``path: message``, unless the message names the file already (then once, as it is)."""
    message = clean_message(message)
    if not path:
        return message
    base = os.path.basename(path)
    if path in message or (base and message.startswith(base + ":")):
        return message
    return f"{path}: {message}"


def without_name(path: str, message: str) -> str:
    """The message without a leading ``path:`` (where the context names the log already)."""
    for name in (path, os.path.basename(path)):
        if message.startswith(name + ": "):
            return message[len(name) + 2:]
    return message
