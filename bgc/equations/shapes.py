"""Computations repeated over the cells of a large model done once per shape of expression.

A model of thousands of elements repeats a few element laws: every valve of a tank cascade has
``sqrt(Abs(e))*sign(e)`` with its own ``e``.  What sympy does with such an expression
(substituting the bond variables, differentiating) costs milliseconds, mostly in assumption
queries (``sign(e)`` asks whether ``e`` is zero, positive, imaginary ...), and it costs that
once per valve.  Here it is computed once per *shape* and renamed for the others.

The shape of an expression is its tree with the symbols numbered in order of first appearance,
together with the assumptions of each symbol and the order of the symbols by name.  Two
expressions of one shape differ by a renaming of symbols that keeps their assumptions and their
order; sympy computes on them alike, step for step -- its decisions depend on the structure, the
numbers, the assumptions and comparisons of names (sort keys), all of which the renaming
keeps -- so their results differ by the same renaming.  That makes the renamed result exact,
and also lets it be rebuilt without evaluating again: each node of the model's result is what
sympy's evaluation gave, and the renamed node is what it would give.  Subtrees the result shares
with the expression (``sign(e)``, ``Abs(e)`` in a derivative) are taken from the new expression
itself; a rebuilt node keeps its assumptions in its model's store, since every fact holds for both
or for neither.  Distinct shapes, e.g. where ``tank10`` sorts before ``tank9``, are computed.

The tests compare every Jacobian with the one of plain sympy, entry by entry.
"""

from __future__ import annotations

from collections.abc import Callable

import sympy

__all__ = ["by_shape", "substitute", "ENABLED"]

#: False: compute every expression directly (the tests compare the generated code both ways)
ENABLED = True

_UNEVALUATED = (sympy.Pow, sympy.Function)  # rebuilt with evaluate=False (Add and Mul: from their args)


def by_shape(compute: Callable[[sympy.Expr, sympy.Symbol], sympy.Expr], expr: sympy.Expr, x: sympy.Symbol,
             memo: dict, tag: str) -> sympy.Expr:
    """``compute(expr, x)``, or its value for an earlier expression of the same shape, renamed.

    ``compute`` must commute with renaming symbols (a derivative does) and give a result in the
    symbols of ``expr``; ``tag`` keeps the shapes of different computations apart in ``memo``."""
    if not ENABLED:
        return compute(expr, x)
    numbering: dict[sympy.Symbol, int] = {}
    key = (tag, _shape(expr, numbering, memo), numbering.get(x), _ranks(numbering, memo))
    known = memo.get(key)
    if known is None:
        result = compute(expr, x)
        if result.free_symbols <= numbering.keys():
            memo[key] = (expr, result)
        return result
    return _reused(known, expr, _correspond)


def substitute(expr: sympy.Expr, values: dict[sympy.Symbol, sympy.Expr], memo: dict) -> sympy.Expr:
    """``expr.xreplace(values)``, for ``values`` that are themselves free of their keys.

    The shape is the one of the substituted expression (each symbol of ``values`` counted as
    the tree of its value), found without building it."""
    if isinstance(expr, sympy.Symbol):  # a junction's copy of a bond variable
        return values.get(expr, expr)
    if not ENABLED:
        return expr.xreplace(values)
    numbering: dict[sympy.Symbol, int] = {}
    key = ("substitute", _shape(expr, numbering, memo, values), _ranks(numbering, memo))
    known = memo.get(key)
    if known is None:
        result = expr.xreplace(values)
        memo[key] = (expr, result)
        return result
    return _reused(known, expr, lambda model, e, found: _correspond_through(model, e, found, values))


# ---- helpers --------------------------------------------------------------------------------


def _reused(known: tuple, expr: sympy.Basic, correspond) -> sympy.Basic:
    """The remembered result of ``known`` (model expression, result) renamed for ``expr``."""
    model, result = known
    if model == expr:
        return result
    correspondence: dict[sympy.Basic, sympy.Basic] = {}
    correspond(model, expr, correspondence)
    return _renamed(result, correspondence)


def _shape(expr: sympy.Basic, numbering: dict, memo: dict, values: dict | None = None):
    """The tree of ``expr`` (with ``values`` substituted) with each symbol replaced by its place."""
    if isinstance(expr, sympy.Symbol):
        if values is not None and expr in values:
            return _shape(values[expr], numbering, memo)
        place = numbering.setdefault(expr, len(numbering))
        return ("symbol", place, type(expr), _assumptions(expr, memo))
    if not expr.args:
        return (type(expr), expr)
    return (expr.func, tuple(_shape(a, numbering, memo, values) for a in expr.args))


def _ranks(numbering: dict[sympy.Symbol, int], memo: dict) -> tuple[int, ...]:
    """The places of the symbols, in sympy's order of symbols (by name)."""
    keys = {symbol: (_sort_key(symbol, memo), _assumptions(symbol, memo)) for symbol in numbering}
    return tuple(numbering[symbol] for symbol in sorted(numbering, key=keys.__getitem__))


def _sort_key(symbol: sympy.Symbol, memo: dict):
    key = ("sort key", symbol)
    known = memo.get(key)
    if known is None:
        known = memo[key] = sympy.default_sort_key(symbol)
    return known


def _assumptions(symbol: sympy.Symbol, memo: dict) -> tuple:
    key = ("assumptions", symbol)
    known = memo.get(key)
    if known is None:
        known = memo[key] = tuple(sorted(symbol.assumptions0.items()))
    return known


def _correspond(model: sympy.Basic, expr: sympy.Basic, correspondence: dict) -> None:
    """Map every subtree of ``model`` to the subtree at the same place in ``expr`` (same shape)."""
    if model in correspondence:
        return
    correspondence[model] = expr
    for a, b in zip(model.args, expr.args, strict=True):
        _correspond(a, b, correspondence)


def _correspond_through(model: sympy.Basic, expr: sympy.Basic, correspondence: dict, values: dict,
                        model_inside: bool = False, expr_inside: bool = False) -> None:
    """``_correspond`` of ``model`` and ``expr`` with ``values`` substituted (same shape then).

    Only subtrees free of the symbols of ``values`` on both sides are mapped: inside values,
    and the leaves; the nodes above them are rebuilt by ``_renamed``."""
    if not model_inside and isinstance(model, sympy.Symbol) and model in values:
        model, model_inside = values[model], True
    if not expr_inside and isinstance(expr, sympy.Symbol) and expr in values:
        expr, expr_inside = values[expr], True
    if (model_inside and expr_inside) or not model.args:
        _correspond(model, expr, correspondence)
        return
    for a, b in zip(model.args, expr.args, strict=True):
        _correspond_through(a, b, correspondence, values, model_inside, expr_inside)


def _renamed(expr: sympy.Basic, correspondence: dict) -> sympy.Basic:
    """``expr`` with the subtrees of ``correspondence`` replaced and every other node rebuilt from
    its renamed arguments as sympy's evaluation would build it (see the module's docstring)."""
    if expr in correspondence:
        return correspondence[expr]
    if not expr.args:
        return expr
    args = tuple(_renamed(a, correspondence) for a in expr.args)
    if args == expr.args:
        return expr
    if isinstance(expr, (sympy.Add, sympy.Mul)):
        renamed = expr.func._from_args(args, expr.is_commutative)  # the renaming kept their order
    elif isinstance(expr, _UNEVALUATED):
        renamed = expr.func(*args, evaluate=False)
    else:
        return expr.func(*args)
    _share_assumptions(expr, renamed)
    return renamed


def _share_assumptions(model: sympy.Basic, renamed: sympy.Basic) -> None:
    """Let ``renamed`` keep its assumptions (is_zero, is_extended_real, ...) in ``model``'s store.

    Both are the same expression up to a renaming that keeps every symbol's assumptions, so
    every fact holds for both or for neither; what sympy deduces for one (a query on the sum
    inside ``sign(e)`` costs milliseconds) it then knows for all the cells of the same shape."""
    if type(renamed) is not type(model):
        return
    facts = model._assumptions
    if facts is type(model).default_assumptions:  # what sympy's property getter does before a first query
        facts = model._assumptions = facts.copy()
    renamed._assumptions = facts
