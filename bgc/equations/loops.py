"""Evaluation order (Tarjan's SCCs) and algebraic loops: solved symbolically, else Newton."""

from __future__ import annotations

import sympy

from .. import ode
from ..sorting import strongly_connected_components
from .model import Equation

# ---- sorting and algebraic loops ------------------------------------------------------------


def sort_equations(equations: list[Equation], decisions: list[str]) -> list[ode.Step]:
    """Evaluation order by Tarjan's SCCs; each loop solved symbolically or kept implicit."""
    index = {eq.target: i for i, eq in enumerate(equations)}
    graph = [[index[s] for s in _sorted_symbols(eq.rhs) if s in index] for eq in equations]
    steps: list[ode.Step] = []
    for component in strongly_connected_components(graph):
        if len(component) == 1 and component[0] not in graph[component[0]]:
            eq = equations[component[0]]
            steps.append(ode.Assignment(eq.target, eq.rhs, eq.origin, eq.kind))
            continue
        steps += _loop([equations[i] for i in sorted(component)], decisions)
    return steps


def _sorted_symbols(expr: sympy.Basic) -> list[sympy.Symbol]:
    return sorted(expr.free_symbols, key=_text)


def _text(symbol: sympy.Basic) -> str:
    """``str(symbol)``; for a plain symbol its name, without a printer (large models sort many)."""
    return symbol.name if type(symbol) is sympy.Symbol else str(symbol)


def _loop(equations: list[Equation], decisions: list[str]) -> list[ode.Step]:
    unknowns = [eq.target for eq in equations]
    residuals = [eq.target - eq.rhs for eq in equations]
    names = ", ".join(str(u) for u in unknowns)
    elements = sorted({eq.origin.element for eq in equations if eq.origin.element})
    where = ", ".join(elements)
    try:
        matrix, rhs = sympy.linear_eq_to_matrix(residuals, unknowns)
        linear = not any(m.has(*unknowns) for m in matrix) and not any(r.has(*unknowns) for r in rhs)
    except (sympy.polys.polyerrors.PolynomialError, ValueError):
        linear = False
    if linear:
        solution = matrix.LUsolve(rhs)
        decisions.append(f"algebraic loop through {where} ({names}) is linear: solved symbolically")
        origin = ode.Origin(f"algebraic loop through {where}, solved symbolically")
        return [ode.Assignment(u, sympy.cancel(v), origin, ode.AssignKind.ALGEBRAIC)
                for u, v in zip(unknowns, solution, strict=True)]
    decisions.append(f"algebraic loop through {where} ({names}) is nonlinear: Newton iteration")
    jacobian = tuple(tuple(sympy.diff(r, u) for u in unknowns) for r in residuals)
    return [ode.NewtonBlock(tuple(unknowns), tuple(residuals), jacobian, tuple(sympy.Integer(0) for _ in unknowns),
                            ode.Origin(f"nonlinear algebraic loop through {where}: Newton iteration"))]


