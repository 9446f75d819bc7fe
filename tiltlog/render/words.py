"""Small words the figures and the report share: a sample rate as a person writes it, the style of a line.

No numpy, no matplotlib: :mod:`tiltlog.render.markdown` and the figure workers import it.
"""

from __future__ import annotations

import math

__all__ = ["rate_text", "METHOD_DASHES", "method_style", "ENCODER_STYLE", "TILT_STYLE", "Style", "BEST_WIDTH",
           "OTHER_WIDTH"]


def rate_text(hz: float) -> str:
    """A sample rate in words: ``"100 Hz"`` for 99.9989 (a clock a few ppm off), ``"285.7 Hz"`` for 2000/7.

    Within 0.05 % of a whole number of Hz it is that number (a log's measured rate is its nominal one
    plus the clocks' drift); else four significant digits.
    """
    if not math.isfinite(hz) or hz <= 0:
        return f"{hz:g} Hz"
    whole = round(hz)
    if whole >= 1 and abs(hz - whole) <= 5e-4 * hz:
        return f"{whole:d} Hz"
    return f"{float(f'{hz:.4g}'):g} Hz"


class Style(tuple):
    """``(colour, line style, width)`` of a drawn line."""

    __slots__ = ()

    def __new__(cls, color: str, ls: str, lw: float):
        return super().__new__(cls, (color, ls, lw))

    @property
    def color(self) -> str:
        return self[0]

    @property
    def ls(self) -> str:
        return self[1]

    @property
    def lw(self) -> float:
        return self[2]


#: The reference: black, solid, thickest.
ENCODER_STYLE = Style("black", "-", 2.0)
#: The raw tilt sensor: mid grey, thin solid (it is noisy and stepped: a dash pattern on it reads as noise).
TILT_STYLE = Style("#8c8c8c", "-", 1.0)

#: Each shipped method's dash pattern (its hue is the registry's, ``Method.colour``: Okabe-Ito): any two
#: methods differ in hue *and* in dash, so they stay apart in grey-scale and for colour-blind readers. A
#: method not listed is drawn solid.
METHOD_DASHES = {
    "model": "--",
    "paper": "-.",
    "horizon": ":",
    "mkf": (0, (5, 1.5, 1, 1.5, 1, 1.5)),       # dash-dot-dot
    "kf": (0, (9, 2.5)),                         # long dashes
    "cf": "-",
    "gyro": (0, (2, 1.5)),                       # dense dots
}
#: The width of a highlighted (best) method's line, and of the others'.
BEST_WIDTH, OTHER_WIDTH = 1.9, 1.2


def method_style(name: str, colour: str, best: bool = False) -> Style:
    """A method's look: its registry colour, its dash pattern (:data:`METHOD_DASHES`), wider when it is a best one."""
    lw = BEST_WIDTH if best else OTHER_WIDTH
    if METHOD_DASHES.get(name) == ":":
        lw += 0.4                                # dots need the width to show their hue
    return Style(colour, METHOD_DASHES.get(name, "-"), lw)
