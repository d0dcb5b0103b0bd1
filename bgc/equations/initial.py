"""Initial values of a model with dependent storage elements, made consistent by conservation.

A storage element in derivative causality has no state of its own: its energy variable follows
from the states (``m2.p = m2 * m1.p / m1`` for two masses on one 1-junction).  Every storage
element starts from its ``init`` or from zero, so the declared values need not agree with that
relation; as in an impulsive collision, the states then jump at t = 0 so that what the junction
structure conserves is conserved.  During the jump only the impulsive efforts and flows through the
dependent elements count, so with ``J = d(der x) / d(rate q_d)`` (the junction structure between
the states and the dependent energy variables ``q_d = g(x)``)

    x(0+) = x0 + J (g(x(0+)) - q_d0)

which, for ``g`` and ``J`` linear in the momenta or charges that jump, is one linear solve.  Two
masses m1 = 1 and m2 = 3 rigidly coupled, with m2.p = 3 initially, start at the common speed 3/4;
the answer does not depend on which of them SCAP makes dependent.
"""

from __future__ import annotations

import sympy

from .. import ir
from ..diagnostics import BgcError, Diagnostic, Note
from ..elaborate import describe
from ..expr import TIME_SYMBOL, symbol
from .model import short


def consistent_initial_values(model: ir.Model, full: dict, state_derivatives: dict, dependent: dict,
                              decisions: list[str], constrained: bool) -> dict[str, sympy.Expr]:
    """The initial value of every state (by name) after the conserving jump; only the states whose
    value changes are returned.  ``dependent`` maps each placeholder ``rate(q_d)`` to ``q_d``."""
    declared = {i.target.name: i for i in model.inits}
    energies = {q.name: q for q in dependent.values()}
    given = [declared[name] for name in sorted(energies) if name in declared]
    if constrained:
        if given:
            _unsupported(given[0], "in a model with constraint sinks")
        return {}
    states = sorted(state_derivatives, key=str)
    x0 = {x: declared[x.name].expr.value if x.name in declared else sympy.Integer(0) for x in states}
    at_start = _at_start(model)
    relation = {placeholder: full[q].xreplace(at_start) for placeholder, q in dependent.items()}
    q0 = {placeholder: declared[q.name].expr.value if q.name in declared else sympy.Integer(0)
          for placeholder, q in dependent.items()}
    placeholders = sorted(dependent, key=str)
    coupling = {(x, r): sympy.diff(state_derivatives[x].xreplace(at_start), r) for x in states for r in placeholders}
    for r in placeholders:
        if dependent[r].name in declared and all(coupling[x, r] == 0 for x in states):
            _without_effect(model, declared[dependent[r].name], dependent[r])
    jumps = []
    for x in states:
        jump = sum((coupling[x, r] * (relation[r] - q0[r]) for r in placeholders), sympy.Integer(0))
        jumps.append(sympy.Eq(x, x0[x] + jump))
    if all(eq.rhs.xreplace(x0) == eq.lhs.xreplace(x0) for eq in jumps):
        _report_consistent(given, decisions)
        return {}
    solved = _solve(jumps, states, given, energies, declared)
    changed = {x.name: value for x, value in solved.items() if sympy.simplify(value - x0[x]) != 0}
    if any(value.has(*placeholders) for value in changed.values()):
        _refuse_chained(model, relation, dependent)
    for name in sorted(energies):
        q = energies[name]
        what = _storage(model, q)
        start = declared[name].expr.value if name in declared else 0
        decisions.append(f"{what} is dependent (derivative causality): it starts from {q} = {short(start)}"
                         f"{' (its init)' if name in declared else ''}, and the states jump at t = 0 to agree "
                         f"with it, conserving what the junction structure conserves")
    for name, value in sorted(changed.items()):
        decisions.append(f"initial value of state {name}: {short(value)} (after the conserving jump)")
    return changed


def _at_start(model: ir.Model) -> dict:
    """t = 0 and every input at its default there: the instant the initial values hold."""
    values = {TIME_SYMBOL: sympy.Integer(0)}
    for i in model.inputs:
        default = i.default.value if i.default is not None else sympy.Integer(0)
        values[symbol(i.name)] = default.xreplace({TIME_SYMBOL: sympy.Integer(0)})
    return values


def _solve(jumps, states, given, energies, declared) -> dict:
    try:
        matrix, rhs = sympy.linear_eq_to_matrix([eq.lhs - eq.rhs for eq in jumps], states)
        linear = not any(m.has(*states) for m in matrix)
    except (sympy.polys.polyerrors.PolynomialError, ValueError):
        linear = False
    if not linear:
        _unsupported(given[0] if given else None, "where the dependent energy variables are nonlinear in the states")
    try:
        solution = matrix.LUsolve(rhs)
    except ValueError:
        _unsupported(given[0] if given else None, "whose conserving jump is singular")
    return {x: sympy.cancel(v) for x, v in zip(states, solution, strict=True)}


def _report_consistent(given: list[ir.Init], decisions: list[str]) -> None:
    for init in given:
        decisions.append(f"init {init.target.name} of a dependent storage element agrees with the states' "
                         f"initial values")


def _without_effect(model: ir.Model, init: ir.Init, energy: sympy.Symbol) -> None:
    what = _storage(model, energy)
    raise BgcError([Diagnostic(f"init {init.target.name} has no effect: {what} is in derivative causality and "
                               f"its {'charge' if energy.name.endswith('.q') else 'momentum'} follows from the "
                               f"sources alone, with no state to start from it", init.span)])


def _unsupported(init: ir.Init | None, why: str) -> None:
    where = f"init {init.target.name}" if init is not None else "the initial values"
    raise BgcError([Diagnostic(f"{where}: the initial value of a storage element in derivative causality "
                               f"cannot be mapped onto the states {why}; give the init to a storage element "
                               f"in integral causality", init.span if init is not None else None)])


def _refuse_chained(model: ir.Model, relation: dict, dependent: dict) -> None:
    """A dependent energy variable that follows from the rate of another one (a C in derivative causality
    whose effort comes from an I in derivative causality, and that I's flow from the C's rate): the jump
    of the states would need the rates at t = 0 before they are known, so no initial value is consistent."""
    for placeholder in sorted(dependent, key=str):
        others = sorted((r for r in relation[placeholder].free_symbols if r in dependent and r != placeholder), key=str)
        if others:
            energy, other = dependent[placeholder], dependent[others[0]]
            raise BgcError([Diagnostic(
                f"{_storage(model, energy)} is in derivative causality and its {_variable(energy)} {energy} follows "
                f"from the rate of {other}, of {_storage(model, other)}, itself in derivative causality: bgc cannot "
                f"give such a chain of dependent storage elements consistent initial values",
                _element(model, energy).span,
                (Note(f"{_storage(model, other)} is here", _element(model, other).span),
                 Note("give one of them integral causality (a state), e.g. with a small resistance or "
                      "compliance between them"),))])


def _variable(energy: sympy.Symbol) -> str:
    return "charge" if energy.name.endswith(".q") else "momentum"


def _element(model: ir.Model, energy: sympy.Symbol) -> ir.Element:
    owner = energy.name.rsplit(".", 1)[0]
    return next(e for e in model.elements if e.name == owner)


def _storage(model: ir.Model, energy: sympy.Symbol) -> str:
    owner = energy.name.rsplit(".", 1)[0]
    for element in model.elements:
        if element.name == owner:
            return describe(element.kind, element.name)
    return owner
