"""Causal bond graph to a sorted, explicit equation system (``bgc.ode.OdeSystem``).

One effort and one flow variable per bond (``b3.e``, ``b3.f``; ``b3.e_1`` ... for multibonds).
Each junction, two-port and constitutive relation is written in its causal (assignment) form as
the strokes dictate (``writer``); the assignments are sorted with Tarjan's strongly connected
components, and components of more than one equation -- algebraic loops -- are solved
symbolically when linear, else become a Newton block (``loops``).

Storage elements in derivative causality and source-sensor constraints (residual sinks, the
sinks of fixed causality of variable-structure models) make the time derivatives appear on both
sides.  They are handled by structural index reduction (``index``): the dependent energy variable
of a derivative storage element is expressed through the states and differentiated (chain rule);
a constraint that does not contain its own unknown is differentiated until it does; the result is
linear in the unknown derivatives and constraint forces, and is solved symbolically when small,
or kept as a mass-matrix ``LinearBlock`` solved numerically.
"""

from __future__ import annotations

import hashlib
from collections.abc import Iterable

import sympy

from .. import ir, ode
from ..causality import CausalModel
from ..collection import fewer_collections
from ..diagnostics import BgcError, Diagnostic, Note
from ..expr import TIME_SYMBOL, constant_problem_in, pulse, pwm, ramp, step, symbol
from .branches import hold_branches
from .derivative import derivative
from .index import Reducer, drop_deltas
from .initial import consistent_initial_values
from .loops import LoopContext, sort_equations
from .model import SYMBOLIC_SOLVE_LIMIT, Build, Equation, effort, flow, short
from .report import format_equations
from .sensitivity import implicit_jacobian
from .shapes import by_shape, substitute
from .writer import Writer, signal_equations

__all__ = ["derive", "format_equations", "SYMBOLIC_SOLVE_LIMIT"]


# ---- assembly -------------------------------------------------------------------------------


@fewer_collections
def derive(causal: CausalModel) -> ode.OdeSystem:
    """The sorted equation system of a causal bond graph."""
    model = causal.model
    build = Writer(causal).run()
    build.decisions[:0] = list(causal.decisions)
    equations = build.equations + signal_equations(model, build)
    equations += _inputs(model, build)
    linear_block = None
    initial: dict[str, sympy.Expr] = {}
    if build.dependent or build.constraints:
        explicit = LoopContext(model, _open_resistor_inputs(causal), explicit=True)
        reducer = Reducer(build, sort_equations(_algebraic(equations), [], explicit), model)
        if build.dependent:
            initial = consistent_initial_values(model, reducer.full, reducer.state_derivatives, build.dependent,
                                                build.decisions, bool(build.constraints))
        extra, new_states = reducer.run()
        build.states += new_states
        linear_block = getattr(reducer, "linear_block", None)
        build.input_rates = list(reducer.input_rates.values())
        equations += extra + build.input_rates
    for eq in build.derivatives.values():
        eq.rhs = eq.rhs.xreplace(build.aliases)
    steps = sort_equations(_algebraic(equations), build.decisions, LoopContext(model, _open_resistor_inputs(causal)))
    if linear_block is not None:
        steps = _place_block(steps, linear_block)
    system = _assemble(model, causal, build, steps, initial)
    _refuse_unrepresentable_constants(model, system)
    return system


def _refuse_unrepresentable_constants(model: ir.Model, system: ode.OdeSystem) -> None:
    """A constant the derivation folded that no double holds (the flow 1 / 5e-324 of an inertance at the
    bottom of double precision, a product of two large moduli): an error at the element whose equation
    holds it, not code that does not build.  The constants of the source are checked where they are read."""
    assignments = [s for s in system.steps if isinstance(s, ode.Assignment)]
    for item in (*system.constants, *assignments, *system.derivatives, *system.outputs):
        problem = constant_problem_in(item.rhs)
        if problem:
            message = problem.replace("this constant", "a constant of the derived equations", 1).replace(
                "this expression", "an expression of the derived equations", 1)
            where = item.origin.text.split(":")[0]
            raise BgcError([Diagnostic(message, _span_of(model, item),
                                       (Note(f"in the equation for {item.target} ({where})"),))])


def _span_of(model: ir.Model, item: ode.Assignment):
    """Where the equation ``item`` comes from in the source: its element, output, parameter or bond."""
    name = item.origin.element or item.target.name.rsplit(".", 1)[0]
    for declared in (*model.elements, *model.outputs, *model.parameters, *model.signals, *model.bonds):
        if declared.name in (name, item.target.name):
            return declared.span
    return None


def _algebraic(equations: list[Equation]) -> list[Equation]:
    return [eq for eq in equations if eq.kind is not ode.AssignKind.DERIVATIVE]


def _open_resistor_inputs(causal: CausalModel) -> frozenset[sympy.Symbol]:
    """The inputs of the R elements whose causality SCAP chose rather than propagated: where it
    met an algebraic loop (or a preferred law).  They are the bond graph's tearing variables."""
    resistors = {e.name for e in causal.model.elements if e.kind is ir.ElementKind.R}
    found: set[sympy.Symbol] = set()
    for bond in causal.model.bonds:
        for end in (bond.tail, bond.head):
            if end in resistors and causal.causes.get(bond.name) == end:
                found.update(effort(bond) if causal.receives_effort(bond, end) else flow(bond))
    return frozenset(found)


def _inputs(model: ir.Model, build: Build) -> list[Equation]:
    def default(i: ir.Input) -> sympy.Expr:
        return (i.default.value if i.default is not None else sympy.Integer(0)).xreplace(build.aliases)

    return [Equation(symbol(i.name), default(i), ode.Origin(f"input {i.name}"), ode.AssignKind.INPUT)
            for i in model.inputs]


def _place_block(steps: list[ode.Step], block: ode.LinearBlock) -> list[ode.Step]:
    """Replace the placeholder assignments of a mass-matrix block's unknowns by the block."""
    targets = set(block.targets)
    first = next(i for i, s in enumerate(steps) if isinstance(s, ode.Assignment) and s.target in targets)
    rest = [s for s in steps if not (isinstance(s, ode.Assignment) and s.target in targets)]
    rest.insert(first, block)
    return rest


def _assemble(model: ir.Model, causal: CausalModel, build: Build, steps: list[ode.Step],
              initial: dict[str, sympy.Expr]) -> ode.OdeSystem:
    values = {symbol(p.name): p.value for p in model.parameters}
    parameters, constants = _parameters(model)
    inits = {i.target.name: i.expr.value for i in model.inits} | initial
    states = tuple(ode.State(s.name, s.symbol, s.unit, s.description, inits.get(s.name, s.initial))
                   for s in build.states)
    derivatives = tuple(ode.Assignment(build.derivatives[s.symbol].target, build.derivatives[s.symbol].rhs,
                                       build.derivatives[s.symbol].origin, ode.AssignKind.DERIVATIVE) for s in states)
    outputs = tuple(ode.Assignment(symbol(o.name), o.expr.value.xreplace(build.aliases),
                                   ode.Origin(f"output {o.name} = {short(o.expr.value)}"), ode.AssignKind.OUTPUT,
                                   o.unit, o.description)
                    for o in model.outputs)
    signals = _signal_functions(steps)
    state_symbols = [s.symbol for s in states]
    steps, derivatives, branches = hold_branches(steps, derivatives, _varying(steps, state_symbols, model))
    full = _full_substitution(steps)
    if full is None:  # implicit blocks: their targets' sensitivities are further (linear) steps
        jacobian, sensitivities = implicit_jacobian(derivatives, state_symbols, steps)
        steps = steps + sensitivities
    else:
        jacobian = _jacobian(derivatives, state_symbols, full)
    main_text = dict(model.sources).get(model.path, "")
    return ode.OdeSystem(
        name=model.name, description=model.description, source_path=model.path,
        source_sha256=hashlib.sha256(main_text.encode("utf-8")).hexdigest(),
        states=states, parameters=parameters,
        inputs=_declared_inputs(model, build),
        modes=tuple(ode.Mode(m.name, symbol(m.name), float(m.initial.value.xreplace(values)), m.description)
                    for m in model.modes) + branches.modes(),
        constants=constants, steps=tuple(steps), derivatives=derivatives, outputs=outputs,
        jacobian=jacobian,
        events=_events(model, build, full) + _branch_events(branches.events(), full),
        time_events=_time_events(signals),
        decisions=tuple(build.decisions), periodic_events=_periodic_events(signals))


def _declared_inputs(model: ir.Model, build: Build) -> tuple[ode.Input, ...]:
    """The top-level inputs, then the rates ``der(u)`` of those that index reduction differentiates."""
    units = {i.name: i.unit for i in model.inputs}
    declared = [ode.Input(i.name, symbol(i.name), i.default.value if i.default is not None else sympy.Integer(0),
                          i.unit, i.description) for i in model.inputs]
    rates = [ode.Input(eq.target.name, eq.target, eq.rhs, _rate_unit(units[eq.target.name[4:-1]]),
                       f"rate of input {eq.target.name[4:-1]}") for eq in build.input_rates]
    return tuple(declared + rates)


def _rate_unit(unit: str | None) -> str | None:
    return None if unit is None else f"({unit})/s"


def _parameters(model: ir.Model) -> tuple[tuple[ode.Parameter, ...], tuple[ode.Assignment, ...]]:
    """Literal parameters are tunable; parameters defined by expressions are derived constants."""
    tunable, derived = [], []
    for p in model.parameters:
        if p.expr.value.is_number:
            tunable.append(ode.Parameter(p.name, symbol(p.name), float(p.value), p.unit, p.description))
        else:
            origin = ode.Origin(f"parameter {p.name} = {short(p.expr.value)}")
            derived.append(Equation(symbol(p.name), p.expr.value, origin,
                               ode.AssignKind.CONSTANT))
    constants = [s for s in sort_equations(derived, []) if isinstance(s, ode.Assignment)]
    constants = [ode.Assignment(s.target, s.rhs, s.origin, ode.AssignKind.CONSTANT) for s in constants]
    return tuple(tunable), tuple(constants)


def _full_substitution(steps: list[ode.Step]) -> dict[sympy.Symbol, sympy.Expr] | None:
    """Every assigned quantity in states, parameters, modes, inputs and t; None with blocks."""
    full: dict[sympy.Symbol, sympy.Expr] = {}
    memo: dict = {}
    for item in steps:
        if not isinstance(item, ode.Assignment):
            return None
        if item.kind is not ode.AssignKind.INPUT:
            full[item.target] = substitute(item.rhs, full, memo)  # repeated cells: once per shape
    return full


def _jacobian(derivatives, states, full) -> tuple[tuple[int, int, sympy.Expr], ...]:
    """Sparse d(der_i)/d(x_j) in states, parameters, modes and t (no implicit blocks)."""
    position = {s: j for j, s in enumerate(states)}
    entries, memo = [], {}

    def entry_of(expr: sympy.Expr, s: sympy.Symbol) -> sympy.Expr:
        return drop_deltas(derivative(expr, s, memo))

    for i, der in enumerate(derivatives):
        expr = der.rhs.xreplace(full)
        for s in sorted(expr.free_symbols & position.keys(), key=lambda x: position[x]):
            entry = by_shape(entry_of, expr, s, memo, "jacobian")  # rows of repeated cells: once
            if entry != 0:
                entries.append((i, position[s], entry))
    return tuple(entries)


def _events(model: ir.Model, build: Build, full) -> tuple[ode.Event, ...]:
    def resolve(value):
        value = value.xreplace(build.aliases)
        return value.xreplace(full) if full is not None else value

    events = []
    for ev in model.events:
        actions = tuple(ode.Action(symbol(a.target.name), resolve(a.expr.value), a.reinit) for a in ev.actions)
        function = resolve(ev.expr.value)
        if ev.trigger is ir.Trigger.AT:
            function = TIME_SYMBOL - function
        events.append(ode.Event(ev.trigger, function, resolve(ev.guard.value) if ev.guard is not None else None,
                                actions, ode.Origin(f"when {ev.trigger.value}({short(ev.expr.value, 50)}) "
                                                    f"(line {ev.span.line})")))
    return tuple(events)


def _varying(steps: Iterable[ode.Step], states: list[sympy.Symbol], model: ir.Model) -> set[sympy.Symbol]:
    """What changes within an integration step: the states, the inputs, every computed quantity."""
    found = set(states) | {symbol(i.name) for i in model.inputs}
    for item in steps:
        if isinstance(item, ode.Assignment):
            found.add(item.target)
        else:
            found.update(item.targets)
            found.update(a.target for a in getattr(item, "inner", ()))
    return found


def _branch_events(events: tuple[ode.Event, ...], full) -> tuple[ode.Event, ...]:
    """The switching surfaces' events, in states, parameters, modes, inputs and t where there are no blocks."""
    if full is None:
        return events
    return tuple(ode.Event(e.trigger, e.function.xreplace(full), e.guard, e.actions, e.origin, e.branch)
                 for e in events)


def _signal_functions(steps: Iterable[ode.Step]) -> set[sympy.Expr]:
    """Every step, ramp, pulse and pwm in the assignments (one walk over all the steps)."""
    return set().union(*(s.rhs.atoms(step, ramp, pulse, pwm) for s in steps if isinstance(s, ode.Assignment)))


def _time_events(signals: set[sympy.Expr]) -> tuple[sympy.Expr, ...]:
    """Instants where a step, ramp or pulse of the time switches, in parameters."""
    found: set[sympy.Expr] = set()
    for f in signals:
        if isinstance(f, (step, ramp)):
            argument = f.args[0]
            if argument.has(TIME_SYMBOL) and sympy.diff(argument, TIME_SYMBOL) == 1:
                found.add(sympy.solve(argument, TIME_SYMBOL)[0])
        elif isinstance(f, pulse) and f.args[0] == TIME_SYMBOL:
            found.update(f.args[1:])
    return tuple(sorted(found, key=sympy.default_sort_key))


def _periodic_events(signals: set[sympy.Expr]) -> tuple[tuple[sympy.Expr, sympy.Expr], ...]:
    """The two edges per period of every ``pwm(t, T, duty)``: (T, 0) and (T, duty*T)."""
    found: set[tuple[sympy.Expr, sympy.Expr]] = set()
    for f in signals:
        if isinstance(f, pwm) and f.args[0] == TIME_SYMBOL:
            period, duty = f.args[1], f.args[2]
            found.update({(period, sympy.Integer(0)), (period, duty * period)})
    return tuple(sorted(found, key=sympy.default_sort_key))


