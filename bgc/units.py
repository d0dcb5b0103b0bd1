"""Unit names accepted in ``[ ... ]`` after a value: SI units, a few customary ones, prefixes.

bgc checks that a unit is well formed and made of known names, and keeps the text as written
for documentation and generated code; it does not convert or check dimensions.
"""

from __future__ import annotations

import difflib

__all__ = ["is_known_unit", "suggest_unit", "KNOWN_UNITS", "UNIT_FUNCTIONS"]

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


#: Units written out in words, as people type them, and their symbols.
_SPELLED_OUT = {
    "meter": "m", "metre": "m", "second": "s", "sec": "s", "gram": "g", "kilogram": "kg", "ampere": "A",
    "amp": "A", "kelvin": "K", "radian": "rad", "newton": "N", "joule": "J", "watt": "W", "volt": "V",
    "ohm": "Ohm", "farad": "F", "henry": "H", "coulomb": "C", "pascal": "Pa", "hertz": "Hz",
    "siemens": "S", "weber": "Wb", "tesla": "T", "liter": "L", "litre": "L", "degree": "deg",
}


def suggest_unit(name: str) -> str | None:
    """The known unit ``name`` was probably meant to be, if any: 'farad' -> 'F', 'kgg' -> 'kg'."""
    lower = name.lower()
    for word in (lower, lower.removesuffix("s")):
        if word in _SPELLED_OUT:
            return _SPELLED_OUT[word]
    close = difflib.get_close_matches(name, sorted(KNOWN_UNITS), n=1, cutoff=0.6)
    return close[0] if close else None
