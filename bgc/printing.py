"""What every sympy printer of bgc shares: the order of the terms of a sum, computed fast.

SymPy's printers order the terms of an ``Add`` by ``Expr.as_ordered_terms``, which builds the
monomial of every term over the generators sorted by ``default_sort_key`` and evaluates each
coefficient through ``complex()`` (``evalf``): a few hundred microseconds for a three-term sum,
paid again by each printer and by each ``str()``, and the largest part of printing a big model.
Most sums of a bond graph are linear combinations of bond variables (junction laws, ``d*f/m``),
for which ``ordered_terms`` computes the same order directly; any other sum is left to sympy.
``sstr`` is ``sympy.sstr`` with that order, for the texts of origins and decisions.  The
commonest expressions of all, a bond variable and a junction's sum ``b1.f - b2.f - b3.f``, are
printed by ``linear_text`` without a printer at all, to the text every sympy printer gives them.
"""

from __future__ import annotations

from collections.abc import Callable

import sympy
from sympy import S
from sympy.printing.str import StrPrinter

__all__ = ["ordered_terms", "OrderedTermsMixin", "sstr", "linear_text"]


def ordered_terms(expr: sympy.Expr) -> list[sympy.Expr]:
    """``expr.as_ordered_terms()``: the terms of a sum in the order sympy prints them."""
    args = sympy.Add.make_args(expr)
    special = _number_minus_term(args)
    if special is not None:
        return special
    keyed = []
    for term in args:
        monomial = _monomial(term)
        if monomial is None:
            return expr.as_ordered_terms()
        keyed.append((monomial, term))
    # sympy sorts by the exponents over the generators (the symbols, by name), negated, so the
    # term with the earliest symbol comes first and a number last; in a sum no two terms share
    # a monomial, so the coefficient, sympy's last key, never decides
    symbols = {symbol for monomial, _ in keyed for symbol in monomial}
    generators = sorted({symbol.name for symbol in symbols})
    if len(generators) != len(symbols):  # two symbols of one name: sympy's order is not by name
        return expr.as_ordered_terms()
    index = {name: i for i, name in enumerate(generators)}

    def key(item):
        exponents = [0] * len(generators)
        for symbol, exponent in item[0].items():
            exponents[index[symbol.name]] = -exponent
        return exponents

    return [term for _, term in sorted(keyed, key=key)]


class OrderedTermsMixin:
    """For a sympy printer: order the terms of sums with ``ordered_terms``."""

    def _as_ordered_terms(self, expr, order=None):
        if (order or self.order) is None:
            return ordered_terms(expr)
        return super()._as_ordered_terms(expr, order=order)


class _StrPrinter(OrderedTermsMixin, StrPrinter):
    pass


def sstr(expr: sympy.Basic) -> str:
    """``sympy.sstr(expr)``, the same text."""
    text = linear_text(expr, _name)
    return text if text is not None else _StrPrinter().doprint(expr)


def linear_text(expr: sympy.Basic, name: Callable[[sympy.Symbol], str]) -> str | None:
    """A symbol, or a sum of symbols with coefficients 1 and -1, printed as sympy's printers do
    (``StrPrinter._print_Add``: the terms in order, ``-`` for a negative one); ``name`` prints a
    symbol.  None for any other expression."""
    if type(expr) is sympy.Symbol:
        return name(expr)
    if type(expr) is not sympy.Add:
        return None
    words = []
    for term in ordered_terms(expr):
        if type(term) is sympy.Symbol:
            words += ["+", name(term)]
        elif (type(term) is sympy.Mul and len(term.args) == 2 and term.args[0] is S.NegativeOne
              and type(term.args[1]) is sympy.Symbol):
            words += ["-", name(term.args[1])]
        else:
            return None
    sign = words.pop(0)
    return ("" if sign == "+" else "-") + " ".join(words)


# ---- helpers --------------------------------------------------------------------------------


def _name(symbol: sympy.Symbol) -> str:
    return symbol.name


def _number_minus_term(args) -> list[sympy.Expr] | None:
    """sympy's special case: ``2 - 3*x`` keeps the number first."""
    if len(args) != 2:
        return None
    number_types = (sympy.Number, sympy.NumberSymbol)
    first, second = sorted(args, key=lambda a: not isinstance(a, number_types))
    if not (isinstance(first, number_types) and isinstance(second, sympy.Mul)):
        return None
    factors = sorted(sympy.Mul.make_args(second), key=lambda a: not isinstance(a, number_types))
    if len(factors) == 2 and isinstance(factors[0], sympy.Number) and first.is_positive and factors[0].is_negative:
        return [first, second]
    return None


def _monomial(term: sympy.Expr) -> dict[sympy.Symbol, int] | None:
    """A rational times a product of integer powers of symbols: its exponents; else None."""
    coefficient, rest = term.as_coeff_Mul()
    if not coefficient.is_Rational:
        return None
    exponents: dict[sympy.Symbol, int] = {}
    for factor in (() if rest is S.One else sympy.Mul.make_args(rest)):
        if type(factor) is sympy.Symbol:
            exponents[factor] = 1
        elif (type(factor) is sympy.Pow and type(factor.base) is sympy.Symbol and factor.exp.is_Integer):
            exponents[factor.base] = int(factor.exp)
        else:
            return None
    return exponents
