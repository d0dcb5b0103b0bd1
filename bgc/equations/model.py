"""The records the equation stage builds while it writes the causal equations, and bond variables."""

from __future__ import annotations

from dataclasses import dataclass, field

import sympy

from .. import ir, ode
from ..expr import symbol
from ..printing import sstr

__all__ = ["SYMBOLIC_SOLVE_LIMIT", "LOOP_SYMBOLIC_UNKNOWNS", "LOOP_SYMBOLIC_SIZE", "effort", "flow"]

#: Linear systems in the unknown derivatives up to this size are solved symbolically (giving the
#: explicit Lagrange form); larger ones stay a mass-matrix block solved by the generated code.
SYMBOLIC_SOLVE_LIMIT = 8
#: A torn algebraic loop is solved symbolically only with at most this many tearing variables ...
LOOP_SYMBOLIC_UNKNOWNS = 3
#: ... and at most this many expression nodes in its matrix, right-hand side and solution; else it
#: is a numeric block (the symbolic solution of a linear system swells combinatorially with its size).
LOOP_SYMBOLIC_SIZE = 400
MAX_INDEX = 3


@dataclass
class Equation:
    target: sympy.Symbol
    rhs: sympy.Expr
    origin: ode.Origin
    kind: ode.AssignKind = ode.AssignKind.ALGEBRAIC


@dataclass
class Constraint:
    """``residual == 0`` must hold; ``unknown`` is the sink variable that enforces it."""

    element: ir.Element
    residual: sympy.Expr
    unknown: sympy.Symbol


@dataclass
class Build:
    """Everything collected while writing the causal equations of one model."""

    equations: list[Equation] = field(default_factory=list)
    states: list[ode.State] = field(default_factory=list)
    derivatives: dict[sympy.Symbol, Equation] = field(default_factory=dict)  # state symbol -> der
    dependent: dict[sympy.Symbol, sympy.Symbol] = field(default_factory=dict)  # D placeholder -> q/p
    constraints: list[Constraint] = field(default_factory=list)
    aliases: dict[sympy.Symbol, sympy.Expr] = field(default_factory=dict)
    decisions: list[str] = field(default_factory=list)
    input_rates: list[Equation] = field(default_factory=list)  # der(u) of differentiated inputs

    def add(self, target, rhs, text: str, element: str | None = None, bond: str | None = None):
        self.equations.append(Equation(target, rhs, ode.Origin(text, element, bond)))


# ---- bond variables -------------------------------------------------------------------------


def _vector(bond: ir.Bond, variable: str) -> list[sympy.Symbol]:
    if bond.dimension == 1:
        return [symbol(f"{bond.name}.{variable}")]
    return [symbol(f"{bond.name}.{variable}_{k}") for k in range(1, bond.dimension + 1)]


def effort(bond: ir.Bond) -> list[sympy.Symbol]:
    return _vector(bond, "e")


def flow(bond: ir.Bond) -> list[sympy.Symbol]:
    return _vector(bond, "f")


def short(expr: sympy.Basic, limit: int = 90) -> str:
    text = sstr(expr)
    return text if len(text) <= limit else text[: limit - 3] + "..."


def into(bond: ir.Bond, node: str) -> int:
    """+1 when the bond's half arrow points into ``node``, -1 when it points away."""
    return 1 if bond.head == node else -1


