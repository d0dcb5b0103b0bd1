"""Unit names accepted in ``[ ... ]`` after a value: SI units, a few customary ones, prefixes.

bgc checks that a unit is well formed and made of known names, and keeps the text as written
for documentation and generated code; it does not convert or check dimensions.
"""

from __future__ import annotations

__all__ = ["is_known_unit", "KNOWN_UNITS"]

_BASE = {
    "m", "s", "g", "A", "K", "mol", "cd", "rad", "sr",
    "N", "J", "W", "V", "Ohm", "ohm", "F", "H", "C", "Pa", "Hz", "S", "Wb", "T",
    "L", "l", "bar", "degC", "deg", "min", "h", "rpm", "percent",
}
_PREFIXES = ("p", "n", "u", "m", "c", "d", "k", "M", "G")
#: Units that read as a prefixed unit but are a unit of their own, or where a prefix would be odd.
_UNPREFIXED = {"min", "h", "rpm", "percent", "deg", "degC", "cd", "mol"}
#: Functions allowed in unit text, e.g. the square root in ``[sqrt(kg*m)]``.
UNIT_FUNCTIONS = {"sqrt"}

KNOWN_UNITS: frozenset[str] = frozenset(
    _BASE | {p + u for p in _PREFIXES for u in _BASE - _UNPREFIXED}
)


def is_known_unit(name: str) -> bool:
    return name in KNOWN_UNITS
