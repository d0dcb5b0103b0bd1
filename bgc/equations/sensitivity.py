"""The analytic Jacobian of a system with implicit blocks, by the implicit function theorem.

Where the sorted steps are all assignments, the Jacobian is the derivative of the fully
substituted right-hand side (``bgc.equations._jacobian``).  A linear block ``A z = b`` or a
Newton block ``F(z) = 0`` is not substituted (its solution in closed form is what tearing avoids);
its targets z stay symbols, functions of the states through

    dz/dx_j = A^-1 (db/dx_j - (dA/dx_j) z)        (linear block)
    dz/dx_j = -(dF/dz)^-1 dF/dx_j                  (Newton block, dF/dz its Newton Jacobian)

where d/dx_j is the total derivative: the partial one plus, for every earlier block target w in the
expression, d/dw times dw/dx_j.  All the columns are one more linear block of the generated code,
with the block's own matrix and one right-hand side per state (one factorisation); its targets are
the sensitivities ``d(z)/d(x)``, and it follows every other step (only the Jacobian reads them).
The Jacobian entries are then ``d der_i / d x_j`` in the states, the block targets and their
sensitivities.
"""

from __future__ import annotations

from collections.abc import Sequence

import sympy

from .. import ode
from .derivative import derivative
from .index import drop_deltas
from .shapes import substitute

__all__ = ["implicit_jacobian", "sensitivity_symbol"]


def sensitivity_symbol(target: sympy.Symbol, state: sympy.Symbol) -> sympy.Symbol:
    """The symbol of ``d target / d state``, a quantity of the generated Jacobian."""
    return sympy.Symbol(f"d({target.name})/d({state.name})", real=True)


def implicit_jacobian(derivatives: Sequence[ode.Assignment], states: Sequence[sympy.Symbol],
                      steps: Sequence[ode.Step]) -> tuple[tuple[tuple[int, int, sympy.Expr], ...], list[ode.Step]]:
    """Sparse d(der_i)/d(x_j) and the sensitivity blocks it needs (to follow every other step)."""
    walk = _Walk(states)
    for step in steps:
        walk.step(step)
    entries = []
    for i, der in enumerate(derivatives):
        expr = substitute(der.rhs, walk.full, walk.memo)
        for j in range(len(states)):
            entry = walk.total(expr, j)
            if entry != 0:
                entries.append((i, j, entry))
    return tuple(entries), walk.extra


class _Walk:
    """The sorted steps in order: what each quantity is in the states and the block targets."""

    def __init__(self, states: Sequence[sympy.Symbol]):
        self.states = list(states)
        self.position = {s: j for j, s in enumerate(self.states)}
        self.full: dict[sympy.Symbol, sympy.Expr] = {}  # assignments, in states, block targets, ...
        self.memo: dict = {}
        self.sensitivities: dict[sympy.Symbol, dict[int, sympy.Expr]] = {}  # block target -> {j: dz/dx_j}
        self.extra: list[ode.Step] = []

    def step(self, step: ode.Step) -> None:
        if isinstance(step, ode.Assignment):
            if step.kind is not ode.AssignKind.INPUT:  # inputs stay symbols, as in the explicit Jacobian
                self.full[step.target] = substitute(step.rhs, self.full, self.memo)
        elif isinstance(step, ode.LinearBlock):
            self._linear(step)
        else:
            self._newton(step)

    def total(self, expr: sympy.Expr, j: int) -> sympy.Expr:
        """d expr / d x_j through the block targets in ``expr`` (their sensitivities)."""
        state = self.states[j]
        terms = []
        symbols = expr.free_symbols
        if state in symbols:
            terms.append(drop_deltas(derivative(expr, state, self.memo)))
        for w in sorted(symbols & self.sensitivities.keys(), key=lambda s: s.name):
            column = self.sensitivities[w].get(j)
            if column is not None:
                terms.append(drop_deltas(derivative(expr, w, self.memo)) * column)
        return sympy.Add(*terms)

    def _linear(self, block: ode.LinearBlock) -> None:
        matrix: list[dict[int, sympy.Expr]] = [{} for _ in block.targets]
        for i, k in block.places:
            matrix[i][k] = substitute(block.matrix[i][k], self.full, self.memo)
        rhs = [substitute(e, self.full, self.memo) for e in block.rhs]
        z = block.targets

        def column(j: int) -> list[sympy.Expr]:
            return [self.total(b, j) - sympy.Add(*[self.total(a, j) * z[k] for k, a in row.items()])
                    for row, b in zip(matrix, rhs, strict=True)]

        self._columns(block, block.matrix, column, block.pattern)

    def _newton(self, block: ode.NewtonBlock) -> None:
        inner: dict[sympy.Symbol, sympy.Expr] = {}
        for a in block.inner:  # the forward substitution, in the tearing variables (kept symbols)
            inner[a.target] = a.rhs.xreplace(inner)
        residuals = [substitute(r.xreplace(inner), self.full, self.memo) for r in block.residuals]

        def column(j: int) -> list[sympy.Expr]:
            return [-self.total(r, j) for r in residuals]

        self._columns(block, block.jacobian, column, None)

    def _columns(self, block, matrix, column, pattern) -> None:
        """One sensitivity block, its right-hand sides the states the block's solution depends on."""
        for z in block.targets:
            self.sensitivities[z] = {}
        targets, rhs, names = [], [], []
        for j, state in enumerate(self.states):
            values = column(j)
            if all(r == 0 for r in values):
                continue
            column_targets = [sensitivity_symbol(z, state) for z in block.targets]
            targets += column_targets
            rhs += values
            names.append(state.name)
            for z, s in zip(block.targets, column_targets, strict=True):
                self.sensitivities[z][j] = s
        if names:
            origin = ode.Origin(f"{block.origin.text}: its sensitivities to {_listed(names)} (implicit function "
                                "theorem)")
            self.extra.append(ode.LinearBlock(tuple(targets), matrix, tuple(rhs), origin, pattern, len(names)))


def _listed(names: list[str], shown: int = 4) -> str:
    return ", ".join(names) if len(names) <= shown else ", ".join(names[:shown]) + f" and {len(names) - shown} more"
