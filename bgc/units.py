"""Units: the text in ``[ ]`` after a value, parsed with bgc's grammar and mapped onto pint's registry.

A unit is written with bgc's own syntax (the ``unit`` rule of ``grammar/bondgraph.lark``): names
combined with ``* / ^``, parentheses, ``sqrt(...)``, ``[-]`` for a dimensionless value and ``[%]``.
Every name is looked up in pint's registry, which knows the SI prefixes, the derived units and the
customary ones (``mH``, ``kOhm``, ``rpm``, ``degC``, ``bar``, ``percent``, ``h``); bgc keeps no list
of its own.  The result is a ``Unit``: the exponents of the base dimensions, the factor to the SI
base units, and the names as written, so that messages and generated tables show ``N*m*s`` rather
than ``kg*m^2/s``.

bgc does not convert values: a parameter written ``5 [mH]`` is the number 5, and the scale of
every quantity is the user's.  Dimensional checking (``bgc.dimensions``) compares dimensions; a
unit's factor (and a ``degC``'s offset) are kept for what needs them, such as the base units of an
FMU's unit definitions.
"""

from __future__ import annotations

import difflib
import math
from dataclasses import dataclass
from fractions import Fraction
from functools import cache, lru_cache

__all__ = ["Unit", "DIMENSIONLESS", "SECOND", "WATT", "UnitError", "parse_unit", "lookup_unit",
           "is_known_unit", "unit_problem", "suggest_unit", "UNIT_FUNCTIONS", "BaseUnit", "BASE_UNITS",
           "base_unit", "derivative_unit", "column_label"]

#: Functions allowed in unit text, e.g. the square root in ``[sqrt(kg*m)]``.
UNIT_FUNCTIONS = {"sqrt"}

#: A dimension: (pint's base dimension, exponent) pairs, sorted by name, no zero exponents.
Dims = tuple[tuple[str, Fraction], ...]


@dataclass(frozen=True)
class Unit:
    """A unit bgc computes with: its dimension, its factor to SI, and its names as written.

    ``names`` are (symbol, exponent) pairs in the order they were first written (``N*m/s`` is
    ``(("N", 1), ("m", 1), ("s", -1))``); they are for showing the unit, while ``dims`` and
    ``factor`` are what it means.  ``offset`` is nonzero only for a unit with a shifted zero
    written alone, ``[degC]``: a difference or a product of temperatures uses its factor only.
    """

    dims: Dims
    factor: float = 1.0
    names: tuple[tuple[str, Fraction], ...] = ()
    offset: float = 0.0

    def __post_init__(self) -> None:  # hashed once: units are dictionary keys of the caches below
        object.__setattr__(self, "_hash", hash((self.dims, self.factor, self.names, self.offset)))

    def __hash__(self) -> int:
        return self._hash

    def __mul__(self, other: Unit) -> Unit:
        key = (self, other)
        known = _PRODUCTS.get(key)
        if known is None:
            known = _intern(Unit(_add_dims(self.dims, other.dims), self.factor * other.factor,
                                 _add_names(self.names, other.names)))
            _remember(_PRODUCTS, key, known)
        return known

    def __truediv__(self, other: Unit) -> Unit:
        return self * other ** -1

    def __pow__(self, exponent: Fraction | int) -> Unit:
        if exponent == 1:
            return self
        key = (self, exponent)
        known = _POWERS.get(key)
        if known is None:
            k = exponent if isinstance(exponent, int) else Fraction(exponent)
            dims = tuple((d, e * k) for d, e in self.dims if e * k)
            names = tuple((n, e * k) for n, e in self.names if e * k)
            known = _intern(Unit(dims, self.factor ** float(k), names))
            _remember(_POWERS, key, known)
        return known

    @property
    def dimensionless(self) -> bool:
        return not self.dims

    def same_dimension(self, other: Unit) -> bool:
        return self.dims == other.dims

    def same_scale(self, other: Unit) -> bool:
        return math.isclose(self.factor, other.factor, rel_tol=1e-9)

    @property
    def text(self) -> str:
        """The unit in bgc's syntax, ``N*m/s``, ``J/(kg*K)``, ``1/s``; ``1`` when dimensionless."""
        return _format(self.names) if self.names else ("1" if self.factor == 1 else _number(self.factor))

    def __str__(self) -> str:
        return self.text


DIMENSIONLESS = Unit(())
#: Products and powers already computed: a model has few distinct units and many operations on them.
_PRODUCTS: dict[tuple[Unit, Unit], Unit] = {}
_POWERS: dict[tuple[Unit, object], Unit] = {}


_INTERNED: dict[Unit, Unit] = {}


def _remember(cache: dict, key, value) -> None:
    if len(cache) > 100_000:
        cache.clear()
    cache[key] = value


def _intern(unit: Unit) -> Unit:
    """One object per distinct unit, so that the caches find their keys by identity."""
    if len(_INTERNED) > 100_000:
        _INTERNED.clear()
    return _INTERNED.setdefault(unit, unit)


class UnitError(ValueError):
    """A unit text names something pint does not know, or cannot be used as a unit."""


def parse_unit(text: str) -> Unit:
    """The ``Unit`` of the text inside ``[ ]``; raises ``UnitError`` for an unknown name.

    The text has been checked by the parser already (``bgc.dsl``); this is the meaning of it.
    """
    return _parse_unit(text.strip())


def lookup_unit(name: str) -> Unit:
    """The ``Unit`` of one name, ``mH`` or ``degC``, from pint's registry."""
    return _lookup(name)


def is_known_unit(name: str) -> bool:
    return unit_problem(name) is None


def unit_problem(name: str) -> str | None:
    """Why ``name`` cannot be a unit ('unknown unit ...'), or None if pint knows it."""
    try:
        _lookup(name)
    except UnitError as error:
        return str(error)
    return None


#: Symbols people use, for 'did you mean' only: what a name means always comes from pint.
_COMMON = ("m", "s", "g", "kg", "A", "K", "mol", "cd", "rad", "sr", "N", "J", "W", "V", "Ohm", "F", "H", "C",
           "Pa", "Hz", "S", "Wb", "T", "L", "bar", "degC", "deg", "min", "h", "rpm", "percent",
           "mm", "cm", "km", "ms", "mH", "uF", "nF", "pF", "kOhm", "kW", "kN", "kPa", "MPa", "mA", "mV", "kV")
#: Units written out in words, as people type them, and their symbols.
_SPELLED_OUT = {
    "meter": "m", "metre": "m", "second": "s", "sec": "s", "gram": "g", "kilogram": "kg", "ampere": "A",
    "amp": "A", "kelvin": "K", "radian": "rad", "newton": "N", "joule": "J", "watt": "W", "volt": "V",
    "ohm": "Ohm", "farad": "F", "henry": "H", "coulomb": "C", "pascal": "Pa", "hertz": "Hz",
    "siemens": "S", "weber": "Wb", "tesla": "T", "liter": "L", "litre": "L", "degree": "deg",
}


def suggest_unit(name: str) -> str | None:
    """The unit ``name`` was probably meant to be, if any: 'Farad' -> 'F', 'kgg' -> 'kg'."""
    lower = name.lower()
    for word in (lower, lower.removesuffix("s")):
        if word in _SPELLED_OUT:
            return _SPELLED_OUT[word]
    close = difflib.get_close_matches(name, _COMMON, n=1, cutoff=0.6)
    return close[0] if close else None


#: The unit of the time ``t``, and of a power: every bond's effort times flow, unless pseudo.
SECOND = Unit((("[time]", Fraction(1)),), 1.0, (("s", Fraction(1)),))
WATT = Unit((("[length]", Fraction(2)), ("[mass]", Fraction(1)), ("[time]", Fraction(-3))), 1.0,
            (("W", Fraction(1)),))


# ---- base units ------------------------------------------------------------------------------

#: The exponents FMI 2.0 gives a unit (its ``<BaseUnit>``, section 2.2.2), in its order, by pint's name
#: of each base unit; pint's other base units (``bit``, ``count``) have no place there and count as 1.
BASE_UNITS = (("kg", "kilogram"), ("m", "meter"), ("s", "second"), ("A", "ampere"), ("K", "kelvin"),
              ("mol", "mole"), ("cd", "candela"), ("rad", "radian"))


@dataclass(frozen=True)
class BaseUnit:
    """A unit in SI base units: value in base units = ``factor`` * value in the unit + ``offset``.

    ``exponents`` are the nonzero integer exponents of ``BASE_UNITS`` (FMI's names), in that order;
    the radian is one of them, as in FMI, although pint counts it as dimensionless.
    """

    exponents: tuple[tuple[str, int], ...]
    factor: float
    offset: float


def base_unit(text: str) -> BaseUnit | None:
    """``text`` (bgc's unit syntax) in SI base units, from pint's conversion of each name it combines.

    None if it cannot be written so: an exponent that is not an integer (``sqrt(kg*m)``; FMI 2.0
    has integer exponents only) or a text bgc cannot parse.
    """
    try:
        unit = parse_unit(text)
    except UnitError:
        return None
    totals: dict[str, Fraction] = {}
    for name, exponent in unit.names:
        for base, power in _base_exponents(name):
            totals[base] = totals.get(base, Fraction(0)) + power * exponent
    if any(e.denominator != 1 for e in totals.values()):
        return None
    exponents = tuple((fmi, int(totals[pint_name])) for fmi, pint_name in BASE_UNITS if totals.get(pint_name))
    return BaseUnit(exponents, unit.factor, unit.offset)


def derivative_unit(text: str | None) -> str | None:
    """The unit of the time derivative of a quantity in ``text``: ``V*s`` -> ``V``, ``m`` -> ``m/s``."""
    if not text:
        return None
    try:
        return (parse_unit(text) / SECOND).text
    except UnitError:
        return None


def column_label(name: str, unit: str | None) -> str:
    """A column of a CSV table or an axis of a plot: ``omega [rad/s]``, or the name alone without a unit."""
    return f"{name} [{unit}]" if unit else name


@cache
def _base_exponents(name: str) -> tuple[tuple[str, Fraction], ...]:
    """pint's base units of one unit name and their exponents: ``rpm`` -> radian 1, second -1."""
    quantity = _registry().Quantity(1, name).to_base_units()
    return tuple(sorted((str(base), _fraction(power)) for base, power in quantity.unit_items() if power))


# ---- pint ------------------------------------------------------------------------------------


@lru_cache(maxsize=1)
def _registry():
    """pint's registry, built once and only when a model has units (it takes a moment)."""
    import pint

    registry = pint.UnitRegistry()
    registry.define("@alias ohm = Ohm")  # the usual ASCII spelling of the ohm
    return registry


@cache
def _lookup(name: str) -> Unit:
    registry = _registry()
    try:
        unit = registry.Unit(name)
    except Exception as error:  # pint raises several kinds for a name it cannot read
        raise UnitError(f"unknown unit '{name}'") from error
    definition = registry._units.get(str(unit))
    converter = getattr(definition, "converter", None)
    if converter is not None and getattr(converter, "is_logarithmic", False):
        raise UnitError("it is a logarithmic unit, and bgc computes only with units that multiply")
    zero = registry.Quantity(0, unit).to_base_units().magnitude
    one = registry.Quantity(1, unit).to_base_units().magnitude
    dims = tuple(sorted((str(d), _fraction(e)) for d, e in unit.dimensionality.items() if e))
    return _intern(Unit(dims, float(one - zero), ((name, 1),), float(zero)))


def _fraction(value: float) -> Fraction:
    return Fraction(value).limit_denominator(1000)


# ---- unit text -------------------------------------------------------------------------------


@cache
def _parse_unit(text: str) -> Unit:
    from lark import Token, Tree
    from lark.exceptions import UnexpectedInput

    from .syntax import parser

    if text == "-":
        return DIMENSIONLESS
    try:
        tree = parser().parse(text, start="unit")
    except UnexpectedInput as error:
        raise UnitError(f"cannot parse unit '[{text}]'") from error
    if tree.data == "dimensionless":
        return DIMENSIONLESS
    if tree.data == "percent":
        return _lookup("percent")

    def product(children) -> Unit:
        result, op = DIMENSIONLESS, "*"
        for child in children:
            if isinstance(child, Token) and child.type == "UNIT_OP":
                op = str(child)
                continue
            value = factor(child)
            result = result * value if op == "*" else result / value
        return result

    def factor(node: Tree) -> Unit:
        children = list(node.children)
        exponent = Fraction(1)
        if len(children) >= 2 and isinstance(children[-2], Token) and children[-2].type == "POW":
            exponent = Fraction(str(children[-1]))
            children = children[:-2]
        head = children[0]
        if isinstance(head, Token) and head.type == "NAME" and len(children) > 1:  # sqrt(...)
            value = product(children[1:]) ** Fraction(1, 2)
        elif isinstance(head, Token) and head.type == "NAME":
            value = _lookup(str(head))
        elif isinstance(head, Token) and head.type == "INT":
            value = Unit((), float(int(head))) if int(head) != 1 else DIMENSIONLESS
        else:
            value = product(children)
        return value ** exponent

    unit = product(tree.children)
    if len(unit.names) == 1 and unit.names[0][1] == 1:
        return _lookup(unit.names[0][0])  # a name alone keeps its offset (degC)
    return _intern(unit)


# ---- arithmetic and text ---------------------------------------------------------------------


def _add_dims(a: Dims, b: Dims) -> Dims:
    if not b:
        return a
    if not a:
        return b
    merged = dict(a)
    for d, e in b:
        merged[d] = merged.get(d, 0) + e
    return tuple(sorted((d, e) for d, e in merged.items() if e))


def _add_names(a, b):
    if not b:
        return a
    if not a:
        return b
    merged = dict(a)
    for n, e in b:
        merged[n] = merged.get(n, 0) + e
    return tuple((n, e) for n, e in merged.items() if e)


def _power(name: str, exponent: Fraction) -> str:
    if exponent == 1:
        return name
    if exponent.denominator == 1:
        return f"{name}^{exponent.numerator}"
    decimal = float(exponent)
    return f"{name}^{decimal:g}" if Fraction(f"{decimal:g}") == exponent else f"{name}^({exponent})"


#: SI base units, written after the other names and in this order: N*m*s, kg*m/s, A*s, J/(kg*K).
_BASE_ORDER = {name: k for k, name in enumerate(("kg", "g", "m", "A", "K", "mol", "cd", "s"), start=1)}


def _format(names) -> str:
    names = sorted(names, key=lambda f: _BASE_ORDER.get(f[0], 0))  # stable: other names as written
    up = [_power(n, e) for n, e in names if e > 0]
    down = [_power(n, -e) for n, e in names if e < 0]
    top = "*".join(up) if up else "1"
    if not down:
        return top
    return f"{top}/{down[0]}" if len(down) == 1 else f"{top}/({'*'.join(down)})"


def _number(value: float) -> str:
    return f"{value:g}"
