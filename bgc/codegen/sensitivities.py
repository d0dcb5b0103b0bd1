"""The input and output Jacobians of an equation system: B = d rhs/d u, C = d y/d x, D = d y/d u.

The state Jacobian A comes with the system (``OdeSystem.jacobian``, from the equation stage).
The other three matrices of the linearisation ``x' = A x + B u, y = C x + D u`` are derived here
the same way -- every sorted step substituted, then differentiated with the equation stage's fast
``derivative`` (once per shape of expression) -- so that the generated code evaluates all four
analytically and an analysis reads them from the compiled model, not from sympy.  They exist
when A does, i.e. when every step is an assignment; with a linear or Newton block among the
steps the generated code takes central finite differences instead.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import sympy

from ..ode import Assignment, OdeSystem

__all__ = ["Sensitivities", "Entries", "sensitivities"]

#: a sparse matrix: (row, column, entry), row-major, zeros left out
Entries = tuple[tuple[int, int, sympy.Expr], ...]


@dataclass(frozen=True)
class Sensitivities:
    input_jacobian: Entries  # d der(x_i) / d u_j
    output_jacobian: Entries  # d y_i / d x_j
    output_input_jacobian: Entries  # d y_i / d u_j


def sensitivities(system: OdeSystem, steps: Sequence, derivatives: Sequence[sympy.Expr],
                  outputs: Sequence[sympy.Expr]) -> Sensitivities | None:
    """B, C and D of ``system`` in states, inputs, parameters, constants, modes and t.

    ``steps`` are the steps the generated code evaluates (inputs are read, not computed);
    ``derivatives`` and ``outputs`` the expressions of rhs and outputs over them.  None when the
    system has no analytic Jacobian."""
    if system.jacobian is None or not all(isinstance(s, Assignment) for s in steps):
        return None
    if not system.inputs and not outputs:  # nothing to differentiate: spare the substitution
        return Sensitivities((), (), ())
    from ..equations.shapes import substitute

    memo: dict = {}
    full: dict[sympy.Symbol, sympy.Expr] = {}
    for step in steps:
        full[step.target] = substitute(step.rhs, full, memo)
    states = [s.symbol for s in system.states]
    inputs = [i.symbol for i in system.inputs]
    f = [substitute(d, full, memo) for d in derivatives] if inputs else []
    g = [substitute(y, full, memo) for y in outputs]
    return Sensitivities(_sparse(f, inputs, memo), _sparse(g, states, memo), _sparse(g, inputs, memo))


def _sparse(rows: Sequence[sympy.Expr], variables: Sequence[sympy.Symbol], memo: dict) -> Entries:
    """The nonzero d rows_i / d variables_j, row-major."""
    from ..equations.derivative import derivative
    from ..equations.index import drop_deltas
    from ..equations.shapes import by_shape

    def entry_of(expr: sympy.Expr, x: sympy.Symbol) -> sympy.Expr:
        return drop_deltas(derivative(expr, x, memo))

    position = {v: j for j, v in enumerate(variables)}
    entries = []
    for i, expr in enumerate(rows):
        for v in sorted(expr.free_symbols & position.keys(), key=lambda x: position[x]):
            entry = by_shape(entry_of, expr, v, memo, "jacobian")
            if entry != 0:
                entries.append((i, position[v], entry))
    return tuple(entries)
