"""Small words the figures and the report share: a sample rate as a person writes it, the style of a line.

No numpy, no matplotlib: :mod:`tiltlog.render.markdown` and the figure workers import it.
"""

from __future__ import annotations

import math

__all__ = ["rate_text", "RANK_STYLES", "ENCODER_STYLE", "TILT_STYLE", "Style"]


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
#: The best methods, in rank order: Okabe-Ito hues (told apart by colour-blind readers) of different
#: lightness (apart in grey-scale), each with its own dash pattern (apart with no colour at all).
RANK_STYLES = (
    Style("#0072B2", "--", 1.7),    # blue, dashed
    Style("#D55E00", "-.", 1.6),    # vermillion, dash-dot
    Style("#CC79A7", ":", 2.0),     # reddish purple, dotted
)
