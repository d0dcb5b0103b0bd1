"""``sympy.diff(expr, x)`` for a symbol ``x``, fast on the large, repetitive expressions of big models.

Two things make the Jacobian of a model of thousands of elements slow in sympy; both are
avoided here without changing the result:

- ``sympy.diff`` runs the whole ``Derivative`` machinery (sympify, checks of the variables, an
  assumption query on the result, a walk that canonicalises nested derivatives) at every node
  of the tree, including the many subtrees without ``x``.  ``derivative`` differentiates sums,
  products and symbols by the rules sympy itself applies (``Add._eval_derivative``: the sum of
  the derivatives; ``Mul._eval_derivative_n_times``: for each factor, the product with that
  factor replaced by its derivative), building the same sympy objects in the same order, and
  skips the subtrees without ``x`` (their derivative is zero).  Other nodes go to ``sympy.diff``.
- A model repeats its element laws, and differentiating a function or a power through sympy
  costs milliseconds (the derivative of each valve's ``sqrt(Abs(e))*sign(e)``: assumption
  queries, the complex route of ``Abs`` when sympy cannot prove ``e`` real).  Those are
  differentiated once per shape of expression and renamed (``shapes.by_shape``).

The tests compare ``derivative`` with ``sympy.diff`` on every model.  One difference is possible
in principle: in a product with a provably infinite factor sympy turns a zero term into NaN, so
expressions with an infinity or NaN in them go to ``sympy.diff`` whole.
"""

from __future__ import annotations

import sympy
from sympy import S

from .shapes import by_shape

__all__ = ["derivative"]

_INFINITIES = (S.Infinity, S.NegativeInfinity, S.ComplexInfinity, S.NaN)


def derivative(expr: sympy.Expr, x: sympy.Symbol, memo: dict | None = None) -> sympy.Expr:
    """``sympy.diff(expr, x)``, the same expression, computed faster.

    ``memo`` (a dict the caller keeps across calls, e.g. for all the entries of a Jacobian)
    remembers the derivatives of subexpressions and of shapes."""
    if x not in expr.free_symbols:
        return S.Zero
    if expr.has(*_INFINITIES):
        return sympy.diff(expr, x)
    result = _derivative(expr, x, {} if memo is None else memo)
    if result.has(sympy.Derivative):  # what Derivative.__new__ does to its result
        result = result.replace(lambda d: isinstance(d, sympy.Derivative), lambda d: d.canonical)
    return result


# ---- helpers --------------------------------------------------------------------------------


def _derivative(expr: sympy.Expr, x: sympy.Symbol, memo: dict) -> sympy.Expr:
    """The derivative of ``expr``, which contains ``x``."""
    if expr is x or expr == x:
        return S.One
    key = (expr, x)
    known = memo.get(key)
    if known is not None:
        return known
    if isinstance(expr, sympy.Add):
        result = sympy.Add(*[_derivative(a, x, memo) if x in a.free_symbols else S.Zero for a in expr.args])
    elif isinstance(expr, sympy.Mul) and expr.is_commutative:
        args = expr.args
        result = sympy.Add(*[sympy.Mul(*args[:i], _derivative(a, x, memo), *args[i + 1:])
                             for i, a in enumerate(args) if x in a.free_symbols])
    else:
        result = by_shape(sympy.diff, expr, x, memo, "diff")
    memo[key] = result
    return result
