"""The equation system: what the equation stage produces and the code generators print.

An ``OdeSystem`` is explicit and sorted: evaluating ``constants`` once per parameter set, then
``steps`` in order, gives every quantity that ``derivatives`` and ``outputs`` need.  A step is an
``Assignment`` (one target, one right-hand side), a ``LinearBlock`` (a small linear system solved
numerically, e.g. the mass matrix of a derivative-causality mechanism) or a ``NewtonBlock`` (a
nonlinear algebraic loop solved by Newton's method).  Every symbol is named by its flat model name
(``R_f``, ``tank1.C1.q``, ``b3.e`` for the effort of bond b3, ``der(tank1.C1.q)`` for a time
derivative), so generated code can be made readable; ``origin`` says which bond-graph relation each
equation implements.
"""

from __future__ import annotations

from dataclasses import dataclass
from enum import Enum
from functools import cached_property

import sympy

from .ir import Trigger

__all__ = [
    "AssignKind", "Origin", "Assignment", "LinearBlock", "NewtonBlock", "Step", "State", "Parameter",
    "Input", "Mode", "Action", "Event", "OdeSystem", "derivative_symbol", "SINGULAR_PIVOT", "BRANCH_BAND",
    "BRANCH_ITERATIONS",
]

#: The generated LU's singularity test: a block is singular where partial pivoting meets a pivot of
#: at most this times the largest entry of its row (before elimination).  Rounding leaves about the
#: machine epsilon times the size of the block there when a matrix is singular; a regular matrix of
#: a physical model is far from it.
SINGULAR_PIVOT = 1e-13


#: A held branch (the side of a switching surface, a mode of the system) is re-read from the state
#: after every event instant where its surface is farther than this from zero; nearer, the side it
#: was held on (or switched to by its crossing) stays: a surface at zero gives no side of its own.
BRANCH_BAND = 1e-12
#: ... and re-read until no side changes (the surfaces may depend on the sides), at most this often.
BRANCH_ITERATIONS = 10


def derivative_symbol(state_name: str) -> sympy.Symbol:
    """The symbol of the time derivative of a state, ``der(name)``."""
    return sympy.Symbol(f"der({state_name})", real=True)


class AssignKind(Enum):
    CONSTANT = "constant"  # parameter-derived, evaluated once per parameter set
    INPUT = "input"  # an input of the top model, by default an expression of t
    ALGEBRAIC = "algebraic"  # a bond variable, signal or other intermediate quantity
    DERIVATIVE = "derivative"  # the time derivative of a state
    OUTPUT = "output"  # a quantity the user asked to see


@dataclass(frozen=True)
class Origin:
    """Where an equation comes from, worded for a comment in generated code."""

    text: str  # e.g. "1-junction j1: e4 = e1 - e2 - e3", "R field: f2 = e2 / R_f"
    element: str | None = None
    bond: str | None = None


@dataclass(frozen=True)
class Assignment:
    target: sympy.Symbol
    rhs: sympy.Expr
    origin: Origin
    kind: AssignKind
    unit: str | None = None  # outputs (and constants): the unit the user declared, for generated tables
    description: str = ""  # outputs: the user's description string


@dataclass(frozen=True)
class LinearBlock:
    """Solve ``matrix @ targets = rhs`` numerically (matrix and rhs use earlier quantities).

    A torn algebraic loop is one: its targets are the tearing variables, and the loop's other
    equations follow the block as ordinary assignments.  The generated code solves it by LU
    with partial pivoting and fails, naming ``origin``, where it is singular."""

    targets: tuple[sympy.Symbol, ...]
    matrix: tuple[tuple[sympy.Expr, ...], ...]
    rhs: tuple[sympy.Expr, ...]
    origin: Origin
    #: the columns of each row's nonzero entries, if known (a large torn loop's matrix is sparse);
    #: else found by looking at every entry
    pattern: tuple[tuple[int, ...], ...] | None = None
    #: right-hand sides solved with one factorisation of ``matrix`` (the sensitivities to several
    #: states): ``rhs`` and ``targets`` hold them one after the other, n entries each
    columns: int = 1

    @cached_property
    def places(self) -> tuple[tuple[int, int], ...]:
        """(row, column) of every nonzero entry of ``matrix``, row-major."""
        if self.pattern is not None:
            return tuple((i, j) for i, row in enumerate(self.pattern) for j in row)
        return tuple((i, j) for i, row in enumerate(self.matrix) for j, e in enumerate(row) if e != 0)


@dataclass(frozen=True)
class NewtonBlock:
    """Find ``targets`` with ``residuals == 0`` by Newton's method from ``guess``.

    ``inner`` (a torn loop's forward substitution) is evaluated in every iteration before the
    residuals and the Jacobian, which may use its targets; it is repeated after the block."""

    targets: tuple[sympy.Symbol, ...]
    residuals: tuple[sympy.Expr, ...]
    jacobian: tuple[tuple[sympy.Expr, ...], ...]  # d residual_i / d target_j (total, through inner)
    guess: tuple[sympy.Expr, ...]
    origin: Origin
    inner: tuple[Assignment, ...] = ()


Step = Assignment | LinearBlock | NewtonBlock


@dataclass(frozen=True)
class State:
    name: str
    symbol: sympy.Symbol
    unit: str | None
    description: str  # e.g. "q of C element 'tank1'", "declared: der(phi)"
    initial: sympy.Expr  # in parameter symbols


@dataclass(frozen=True)
class Parameter:
    """A tunable parameter with its default; derived parameters are ``constants`` instead."""

    name: str
    symbol: sympy.Symbol
    value: float
    unit: str | None
    description: str


@dataclass(frozen=True)
class Input:
    name: str
    symbol: sympy.Symbol
    default: sympy.Expr  # of t and parameters
    unit: str | None
    description: str


@dataclass(frozen=True)
class Mode:
    name: str
    symbol: sympy.Symbol
    initial: float
    description: str
    #: a held branch: the side (-1, +1; 0 while not held) of a switching surface of a discontinuous
    #: function of the state, set by the simulator, not by the model's own events
    branch: bool = False


@dataclass(frozen=True)
class Action:
    """At an event: set a mode, or re-initialise a state (``reinit``) to ``value``."""

    target: sympy.Symbol
    value: sympy.Expr
    reinit: bool


@dataclass(frozen=True)
class Event:
    """A zero crossing of ``function`` (or, for ``Trigger.AT``, the time ``function`` = t_event)."""

    trigger: Trigger
    function: sympy.Expr
    guard: sympy.Expr | None
    actions: tuple[Action, ...]
    origin: Origin
    #: a switching surface: the mode that holds the side of ``function`` (its crossing flips it);
    #: None for an event of the model's own (``when``)
    branch: sympy.Symbol | None = None


@dataclass(frozen=True)
class OdeSystem:
    name: str
    description: str
    source_path: str
    source_sha256: str
    states: tuple[State, ...]
    parameters: tuple[Parameter, ...]
    inputs: tuple[Input, ...]
    modes: tuple[Mode, ...]
    constants: tuple[Assignment, ...]
    steps: tuple[Step, ...]
    derivatives: tuple[Assignment, ...]  # one per state, in the order of ``states``
    outputs: tuple[Assignment, ...]
    jacobian: tuple[tuple[int, int, sympy.Expr], ...] | None  # d der_i / d x_j, sparse, row-major
    events: tuple[Event, ...]
    time_events: tuple[sympy.Expr, ...]  # instants of known discontinuities (step(t - c) -> c)
    decisions: tuple[str, ...]
    #: periodic discontinuities (period, offset within the period), e.g. the edges of pwm(T, a):
    #: (T, 0) and (T, a*T); a simulator stops at offset + k*period for every k
    periodic_events: tuple[tuple[sympy.Expr, sympy.Expr], ...] = ()
