"""Evaluation order (Tarjan's SCCs) and algebraic loops: torn, then solved symbolically or numerically.

Every strongly connected block of more than one equation (or of one that uses its own target) is
an algebraic loop.  It is torn (``tearing``): a few tearing variables z, the rest by forward
substitution.  A linear loop is then ``A z = b``: solved symbolically when it stays small (at most
``LOOP_SYMBOLIC_UNKNOWNS`` tearing variables and solutions of at most ``LOOP_SYMBOLIC_SIZE``
expression nodes), else kept as a ``LinearBlock`` that the generated code solves by LU with
partial pivoting.  A nonlinear loop becomes a ``NewtonBlock`` in z.  In both cases the loop's
other equations follow the block as ordinary assignments.  A linear loop that no value makes
solvable is reported as an error naming its elements and bonds (``singular``).
"""

from __future__ import annotations

from collections.abc import Iterable, Mapping
from dataclasses import dataclass, field

import sympy

from .. import ir, ode
from ..diagnostics import BgcError, Diagnostic, Note, Span
from ..elaborate import describe
from ..sorting import strongly_connected_components
from . import singular
from .model import LOOP_SYMBOLIC_SIZE, LOOP_SYMBOLIC_UNKNOWNS, Equation
from .tearing import AffineSystem, Tearing, affine_system, expression_size, residual_jacobian, tear

__all__ = ["LoopContext", "sort_equations"]

#: element and signal names listed in a block's comments and messages; the rest are counted
NAMES_SHOWN = 8
#: blocks of more tearing variables than this are reordered to a narrow band (reverse Cuthill-McKee)
BANDED_FROM = 8


@dataclass
class LoopContext:
    """What the treatment of algebraic loops needs from the model (and counts the loops)."""

    model: ir.Model | None = None
    preferred: frozenset[sympy.Symbol] = frozenset()  # inputs of R elements SCAP left open
    explicit: bool = False  # every loop solved symbolically (index reduction substitutes everything)
    count: int = 0
    _parameters: dict[sympy.Symbol, float] | None = field(default=None, repr=False)

    def parameter_values(self) -> dict[sympy.Symbol, float]:
        if self._parameters is None:
            params = self.model.parameters if self.model is not None else ()
            self._parameters = {sympy.Symbol(p.name, real=True): float(p.value) for p in params
                                if p.value is not None}
        return self._parameters


# ---- sorting and algebraic loops ------------------------------------------------------------


def sort_equations(equations: list[Equation], decisions: list[str], loops: LoopContext | None = None) -> list[ode.Step]:
    """Evaluation order by Tarjan's SCCs; each loop torn and solved symbolically or kept as a block."""
    loops = loops or LoopContext()
    index = {eq.target: i for i, eq in enumerate(equations)}
    graph = [[index[s] for s in _sorted_symbols(eq.rhs) if s in index] for eq in equations]
    steps: list[ode.Step] = []
    for component in strongly_connected_components(graph):
        if len(component) == 1 and component[0] not in graph[component[0]]:
            eq = equations[component[0]]
            steps.append(ode.Assignment(eq.target, eq.rhs, eq.origin, eq.kind))
            continue
        steps += _loop([equations[i] for i in sorted(component)], decisions, loops)
    return steps


def _sorted_symbols(expr: sympy.Basic) -> list[sympy.Symbol]:
    return sorted(expr.free_symbols, key=_text)


def _text(symbol: sympy.Basic) -> str:
    """``str(symbol)``; for a plain symbol its name, without a printer (large models sort many)."""
    return symbol.name if type(symbol) is sympy.Symbol else str(symbol)


def _loop(equations: list[Equation], decisions: list[str], loops: LoopContext) -> list[ode.Step]:
    """One algebraic loop torn, then solved symbolically, by a numeric block, or by Newton."""
    loops.count += 1
    block = _Block(loops.count, equations, tear(equations, loops.preferred))
    system = affine_system(block.tearing)
    if system is None:
        return _newton(block, decisions, loops)
    _check_solvable(block, system, loops)
    why = _why_numeric(system)
    if loops.explicit or _small(system):
        solution = _symbolic(system)
        if loops.explicit or expression_size(solution) <= LOOP_SYMBOLIC_SIZE:
            decisions.append(block.decision("linear", "solved symbolically", _why_symbolic(system, solution, loops)))
            origin = ode.Origin(f"{block.name} through {block.where()}: tearing variable, solved symbolically")
            return [ode.Assignment(z, v, origin, ode.AssignKind.ALGEBRAIC)
                    for z, v in zip(block.tearing.variables, solution, strict=True)] + block.inner()
        why = f"its symbolic solution would have {expression_size(solution)} > {LOOP_SYMBOLIC_SIZE} expression nodes"
    decisions.append(block.decision("linear", "solved numerically (LU with partial pivoting)", why))
    return [_numeric(block, system)] + block.inner()


def _numeric(block: _Block, system: AffineSystem) -> ode.LinearBlock:
    """The loop's ``A z = b`` as a linear block, its unknowns in an order of narrow band."""
    order = _banded_order(system)
    z = block.tearing.variables
    system = _permuted(system, order)
    return ode.LinearBlock(tuple(z[k] for k in order), system.dense(), system.rhs, ode.Origin(block.origin_text()),
                           system.pattern())


def _newton(block: _Block, decisions: list[str], loops: LoopContext) -> list[ode.Step]:
    if loops.explicit:
        raise BgcError([Diagnostic("a nonlinear algebraic loop together with derivative causality or a constraint "
                                   "is not supported", None)])
    residuals, jacobian = residual_jacobian(block.tearing)
    z = block.tearing.variables
    decisions.append(block.decision("nonlinear", f"Newton iteration on the {_count(len(z), 'tearing variable')}",
                                    "Newton's method with the analytic Jacobian through the inner equations"))
    inner = block.inner()
    return [ode.NewtonBlock(z, residuals, jacobian, tuple(sympy.Integer(0) for _ in z),
                            ode.Origin(block.origin_text()), tuple(inner))] + inner


def _small(system: AffineSystem) -> bool:
    return system.size <= LOOP_SYMBOLIC_UNKNOWNS and expression_size(
        system.entries() + list(system.rhs)) <= LOOP_SYMBOLIC_SIZE


def _symbolic(system: AffineSystem) -> list[sympy.Expr]:
    """The solution by Gaussian elimination, each entry cancelled where that is cheap: only a raw
    solution within ``LOOP_SYMBOLIC_SIZE`` nodes is cancelled (cancelling large nested fractions
    expands them combinatorially), and the cancelled form is kept only if it is not larger."""
    matrix, rhs = sympy.Matrix(system.dense()), sympy.Matrix(system.rhs)
    raw = [rhs[0] / matrix[0, 0]] if matrix.shape == (1, 1) else list(matrix.LUsolve(rhs))
    if expression_size(raw) > LOOP_SYMBOLIC_SIZE:
        return raw
    solution = []
    for value in raw:
        cancelled = sympy.cancel(value)
        solution.append(cancelled if expression_size([cancelled]) <= expression_size([value]) else value)
    return solution


def _why_symbolic(system: AffineSystem, solution: list[sympy.Expr], loops: LoopContext) -> str:
    if loops.explicit:
        return "index reduction substitutes every quantity"
    return (f"{_count(len(system.rhs), 'tearing variable')} <= {LOOP_SYMBOLIC_UNKNOWNS} and a solution of "
            f"{expression_size(solution)} <= {LOOP_SYMBOLIC_SIZE} expression nodes")


def _why_numeric(system: AffineSystem) -> str:
    """Why a loop is not solved symbolically before its solution is tried (too many unknowns or nodes)."""
    n = len(system.rhs)
    if n > LOOP_SYMBOLIC_UNKNOWNS:
        return f"{_count(n, 'tearing variable')} > {LOOP_SYMBOLIC_UNKNOWNS}"
    size = expression_size(system.entries() + list(system.rhs))
    return f"A and b have {size} > {LOOP_SYMBOLIC_SIZE} expression nodes"


def _banded_order(system: AffineSystem) -> list[int]:
    """An order of the tearing variables (and their residuals) that keeps A's nonzeros near the
    diagonal, for the generated banded LU: reverse Cuthill-McKee on the pattern of A + A^T.
    Small blocks keep the order of their equations."""
    n = system.size
    if n <= BANDED_FROM:
        return list(range(n))
    from scipy.sparse import coo_matrix
    from scipy.sparse.csgraph import reverse_cuthill_mckee

    pairs = [(i, j) for i, row in enumerate(system.rows) for j in row]
    rows, columns = [i for i, _ in pairs] + [j for _, j in pairs], [j for _, j in pairs] + [i for i, _ in pairs]
    pattern = coo_matrix(([1.0] * len(rows), (rows, columns)), shape=(n, n)).tocsr()
    return [int(k) for k in reverse_cuthill_mckee(pattern, symmetric_mode=True)]


def _permuted(system: AffineSystem, order: list[int]) -> AffineSystem:
    """The same system with unknowns and residuals both in ``order``."""
    place = {old: new for new, old in enumerate(order)}
    rows = tuple({place[j]: e for j, e in sorted(system.rows[old].items(), key=lambda item: place[item[0]])}
                 for old in order)
    return AffineSystem(rows, tuple(system.rhs[old] for old in order))


def _count(n: int, word: str) -> str:
    return f"{n} {word}{'' if n == 1 else 's'}"


# ---- the block's names, for decisions, comments and messages --------------------------------


class _Block:
    """One algebraic loop: its number, equations, tearing and the words that describe it."""

    def __init__(self, number: int, equations: list[Equation], tearing: Tearing):
        self.number, self.equations, self.tearing = number, equations, tearing
        self.name = f"algebraic loop {number}"
        self.participants = _participants(equations)
        self.bonds = sorted({eq.origin.bond for eq in equations if eq.origin.bond}, key=_natural)

    def where(self) -> str:
        return _listed(self.participants)

    def origin_text(self) -> str:
        names = _listed([str(z) for z in self.tearing.variables])
        return f"{self.name} through {self.where()} ({_count(len(self.equations), 'equation')}, torn at {names})"

    def decision(self, linearity: str, outcome: str, why: str) -> str:
        z = self.tearing.variables
        chosen = _listed([str(v) for v in z])
        how = "Cellier's heuristic: the quantities most used by the unsolved equations"
        if self.tearing.preferred:
            open_inputs = _listed(sorted(map(str, self.tearing.preferred), key=_natural))
            how += f"; inputs of R elements whose causality SCAP left open among them: {open_inputs}"
        return (f"{self.name} through {self.where()} ({_count(len(self.equations), 'equation')}, {linearity}): "
                f"{_count(len(z), 'tearing variable')} {chosen} ({how}); {outcome}: {why}")

    def inner(self) -> list[ode.Assignment]:
        return [ode.Assignment(eq.target, eq.rhs, eq.origin, eq.kind) for eq in self.tearing.inner]


def _participants(equations: Iterable[Equation]) -> list[str]:
    """The elements of the loop's equations, or the signal each other equation defines."""
    names = {eq.origin.element or eq.target.name for eq in equations}
    return sorted(names, key=_natural)


def _listed(names: list[str]) -> str:
    if len(names) <= NAMES_SHOWN:
        return ", ".join(names)
    return ", ".join(names[:NAMES_SHOWN]) + f" and {len(names) - NAMES_SHOWN} more"


def _natural(name: str) -> tuple:
    """Sort key: the digits of a name compared as numbers (rs2 before rs10)."""
    key, digits = [], ""
    for ch in name + "\0":
        if ch.isdigit():
            digits += ch
            continue
        if digits:
            key.append((1, int(digits), ""))
            digits = ""
        key.append((0, 0, ch))
    return tuple(key)


# ---- loops that nothing solves ----------------------------------------------------------------


def _check_solvable(block: _Block, system: AffineSystem, loops: LoopContext) -> None:
    """A located error for a linear loop that no value, or not the model's values, makes solvable."""
    missing = singular.structurally_singular(system.rows)
    if missing:
        z = block.tearing.variables
        names = ", ".join(str(z[j]) for j in missing)
        raise BgcError([_diagnostic(block, loops, f"structurally singular: its equations do not determine {names}")])
    if singular.singular_everywhere(system.rows):
        raise BgcError([_diagnostic(block, loops, "singular for every value of its parameters and states: its "
                                                  "equations are dependent")])
    values = loops.parameter_values()
    symbols = set().union(*(e.free_symbols for e in system.entries()))
    if symbols and not symbols <= values.keys():
        return
    numbers = singular.evaluate(system.rows, {s: values[s] for s in symbols})
    if numbers is not None and singular.singular_at(*numbers):
        shown = ", ".join(f"{s} = {values[s]:g}" for s in sorted(symbols, key=str))
        raise BgcError([_diagnostic(block, loops, "singular for the parameter values of the model"
                                                  + (f" ({shown})" if shown else ""))])


def _diagnostic(block: _Block, loops: LoopContext, message: str) -> Diagnostic:
    """At the loop's first element in the sources, with a note at each other one and its bonds."""
    spans = _spans(loops.model)
    main = loops.model.path if loops.model is not None else ""
    located = sorted(((spans[n], n) for n in block.participants if n in spans),
                     key=lambda pair: (pair[0].path != main, pair[0]))  # the model's own file first
    notes = [Note(f"{_what(n, loops.model)} is also in the loop", span) for span, n in located[1:NAMES_SHOWN]]
    if len(located) > NAMES_SHOWN:
        notes.append(Note(f"and {len(located) - NAMES_SHOWN} more"))
    if block.bonds:
        notes.append(Note(f"the loop runs through bonds {_listed(block.bonds)}"))
    text = f"{block.name} through {block.where()} is {message}"
    return Diagnostic(text, located[0][0] if located else None, tuple(notes))


def _spans(model: ir.Model | None) -> Mapping[str, Span]:
    if model is None:
        return {}
    spans = {e.name: e.span for e in model.elements}
    spans.update({s.name: s.expr.span for s in model.signals})
    return spans


def _what(name: str, model: ir.Model | None) -> str:
    if model is not None:
        for e in model.elements:
            if e.name == name:
                return describe(e.kind, e.name)
    return f"signal '{name}'"
