"""(OdeSystem, NameTable, target) -> RenderContext: everything a template lays out, already printed.

The context holds only strings, ints, bools, tuples and the small frozen records of ``records.py``.
Every expression is
printed here, every comment worded from ``Origin.text``, every list in its final order, so the
templates only loop and indent.  Each generated function gets a ``Body``: the states, parameters,
constants and modes it reads (only those it needs, so C compiles without unused-variable
warnings), the steps it needs (a backward dependency walk over the sorted steps), and its results.

Parameter-derived constants are computed by ``constants(p)`` at the top of each function that
needs them (both targets): a handful of flops per call, never recomputed inside an expression.
``sympy.cse`` runs only on Jacobian entries and on the matrices/residuals of linear and Newton
blocks, where substitution repeats subexpressions; its temporaries are ``cse_0``, ``cse_1``, ...
"""

from __future__ import annotations

import itertools
import posixpath
from collections.abc import Iterable, Sequence

import sympy

from .. import __version__
from ..diagnostics import BgcError, Diagnostic
from ..ir import Trigger
from ..ode import AssignKind, Assignment, Event, LinearBlock, NewtonBlock, OdeSystem, Origin
from .names import TIME_NAME, NameTable
from .printers import (
    HELPERS,
    BgcCPrinter,
    BgcNumPyPrinter,
    BgcPythonPrinter,
    print_expression,
    without_singular_derivatives,
)
from .records import (
    ActionCode,
    AssignStep,
    Body,
    Entry,
    EventCode,
    EventInfo,
    Helpers,
    Line,
    LinearSolve,
    NewtonSolve,
    Quantity,
    Read,
    RenderContext,
    Result,
    Step,
)

__all__ = [
    "RenderContext", "Quantity", "Read", "Line", "Result", "Entry", "LinearSolve", "NewtonSolve",
    "Body", "EventInfo", "EventCode", "ActionCode", "Helpers", "build_context", "TARGETS",
    "NEWTON_TOLERANCE", "NEWTON_ITERATIONS",
]

TARGETS = ("python", "c")
NEWTON_TOLERANCE = 1e-12  # stop when every Newton step |dz_i| <= tol * (1 + |z_i|); printed with repr
NEWTON_ITERATIONS = 50
_STATE_ARGS = ("t", "x", "p", "modes", "out")  # arguments of rhs, outputs, jacobian, events, guards
_PARAMETER_ARGS = ("p", "out")  # arguments of constants, x0, time_events
_DIRECTIONS = {Trigger.RISING: 1, Trigger.FALLING: -1, Trigger.CROSSING: 0, Trigger.AT: 1}


def build_context(system: OdeSystem, names: NameTable, target: str) -> RenderContext:
    """Print every expression of ``system`` for ``target`` ("python" or "c")."""
    if target not in TARGETS:
        raise ValueError(f"unknown target {target!r}; expected one of {TARGETS}")
    return _Builder(system, names, target).context()


# ---- the builder ----------------------------------------------------------------------------


class _Builder:
    """Holds the system, its names and the printers while one context is built."""

    def __init__(self, system: OdeSystem, names: NameTable, target: str):
        self.system, self.names, self.target = system, names, target
        self.c = target == "c"
        self.steps = _input_steps(system) + tuple(system.steps)
        self.cse = _CseNames(names)
        self.blocks = {i: self._cse_block(s) for i, s in enumerate(self.steps) if not isinstance(s, Assignment)}
        self.jacobian_cse = self._cse_jacobian()
        self.derivatives = _resolved_derivatives(system)
        self.identifiers = dict(names.identifiers) | self.cse.identifiers()  # after every cse call
        self.printer = BgcCPrinter(self.identifiers) if self.c else BgcPythonPrinter(self.identifiers)
        self.vector_printer = None if self.c else BgcNumPyPrinter(self.identifiers)

    # -- the whole context --
    def context(self) -> RenderContext:
        s, n = self.system, self.names
        bodies = self._bodies()
        vector = None if self.c else self._vector_bodies()
        return RenderContext(
            target=self.target, prefix=n.prefix, macro_prefix=n.macro_prefix,
            header_lines=self._header_lines(),
            n_states=len(s.states), n_parameters=len(s.parameters), n_modes=len(s.modes),
            n_constants=len(s.constants), n_outputs=len(s.outputs), n_events=len(s.events),
            model_literal=self._literal(s.name), description_literal=self._literal(s.description),
            source_path_literal=self._literal(_relative(s.source_path)),
            sha256_literal=self._literal(s.source_sha256), version_literal=self._literal(__version__),
            states=self._states(), parameters=self._parameters(), modes=self._modes(),
            constants=self._constants(), outputs=self._outputs(), events=self._event_infos(),
            n_time_events=len(s.time_events), jacobian_analytic=s.jacobian is not None,
            jacobian_sparsity=tuple(self._pair(i, j) for i, j, _ in self._jacobian_entries()),
            fd_size=max(1, len(s.states)), newton_tolerance=repr(NEWTON_TOLERANCE),
            newton_iterations=NEWTON_ITERATIONS,
            helpers=_helpers(self.printer.used_helpers, self._uses_solve()),
            vector_helpers=_helpers(self.vector_printer.used_helpers if vector else (), self._uses_solve()),
            **bodies, **(vector or {"rhs_vectorized": None, "outputs_vectorized": None}))

    def _bodies(self) -> dict:
        s = self.system
        apply_event, event_codes = self._apply_event()
        return dict(
            constants_body=self._constants_body(),
            x0=self._parameter_body([st.initial for st in s.states], self._state_results, "initial value"),
            rhs=self._body([d.rhs for d in self.derivatives], self._derivative_results(self.printer)),
            outputs_body=self._outputs_body(self.printer),
            jacobian=self._jacobian_body(),
            events_body=self._events_body(),
            guards=self._guards_body(),
            apply_event=apply_event, event_codes=event_codes,
            time_events=self._parameter_body(list(s.time_events), self._plain_results, "time event"),
            n_periodic_events=len(s.periodic_events),
            periodic_events=self._parameter_body([e for pair in s.periodic_events for e in pair],
                                                 self._periodic_results, "periodic event"),
        )

    def _vector_bodies(self) -> dict:
        p = self.vector_printer
        roots = [d.rhs for d in self.derivatives]
        return dict(rhs_vectorized=self._body(roots, self._derivative_results(p), printer=p),
                    outputs_vectorized=self._outputs_body(p))

    # -- tables --
    def _quantity(self, name: str, index: int, letter: str, unit, description: str, value: str = "") -> Quantity:
        ident = self.names[name]
        return Quantity(name, ident, index, f"{self.names.macro_prefix}_{letter}_{ident}", self._literal(name),
                        self._literal(unit) if unit is not None else self._none(), self._literal(description),
                        value, _comment(_with_unit(description or name, unit), self.c))

    def _states(self) -> tuple[Quantity, ...]:
        return tuple(self._quantity(s.name, i, "X", s.unit, s.description) for i, s in enumerate(self.system.states))

    def _parameters(self) -> tuple[Quantity, ...]:
        return tuple(self._quantity(p.name, i, "P", p.unit, p.description, self._float(p.value))
                     for i, p in enumerate(self.system.parameters))

    def _modes(self) -> tuple[Quantity, ...]:
        return tuple(self._quantity(m.name, i, "M", None, m.description, self._float(m.initial))
                     for i, m in enumerate(self.system.modes))

    def _constants(self) -> tuple[Quantity, ...]:
        return tuple(self._quantity(a.target.name, i, "C", a.unit, _origin_text(a))
                     for i, a in enumerate(self.system.constants))

    def _outputs(self) -> tuple[Quantity, ...]:
        return tuple(self._quantity(a.target.name, i, "Y", a.unit, a.description or _origin_text(a))
                     for i, a in enumerate(self.system.outputs))

    def _event_infos(self) -> tuple[EventInfo, ...]:
        return tuple(EventInfo(k, _DIRECTIONS[e.trigger], self._literal(e.trigger.value),
                               self._literal(e.origin.text), _comment(e.origin.text, self.c))
                     for k, e in enumerate(self.system.events))

    # -- bodies --
    def _body(self, roots: Sequence[sympy.Basic], results: Sequence[Result], temporaries: Sequence[Line] = (),
              printer=None, args: Sequence[str] = _STATE_ARGS, also_used: Sequence[str] = ()) -> Body:
        """A function body computing ``results`` (printed from ``roots``) with what they need."""
        printer = printer or self.printer
        needed = _names_in(roots)
        kept = []
        for index in reversed(range(len(self.steps))):
            targets = {t.name for t in _targets(self.steps[index])}
            if targets & needed:
                kept.append(index)
                needed |= _step_names(self.steps[index]) - targets
        kept.reverse()
        available = self._available(kept)
        self._check_known(needed, available)
        steps = tuple(self._print_step(i, printer) for i in kept)
        referenced = _names_in(roots) | set().union(*(_step_names(self.steps[i]) for i in kept))
        unused = self._unused_block_targets(kept, referenced)
        return self._assemble(needed, steps, unused, temporaries, results, args, also_used)

    def _assemble(self, needed: set[str], steps, unused, temporaries, results,
                  args: Sequence[str] = _PARAMETER_ARGS, also_used: Sequence[str] = ()) -> Body:
        """The reads a body needs, and (for C) which of its ``args`` it never uses."""
        s = self.system
        states = tuple(self._read(st.name, f"x[{self._x(i, st.name)}]",
                                  _with_unit(st.description or "state", st.unit))
                       for i, st in enumerate(s.states) if st.name in needed)
        params = tuple(self._read(p.name, f"p[{self._index('P', i, p.name)}]",
                                  _with_unit(p.description or "parameter", p.unit))
                       for i, p in enumerate(s.parameters) if p.name in needed)
        consts = tuple(self._read(a.target.name, f"bgc_c[{self._index('C', i, a.target.name)}]", _origin_text(a))
                       for i, a in enumerate(s.constants) if a.target.name in needed)
        modes = tuple(self._read(m.name, f"modes[{self._index('M', i, m.name)}]", m.description or "mode")
                      for i, m in enumerate(s.modes) if m.name in needed)
        used = {"t": TIME_NAME in needed, "x": bool(states) or "x" in also_used, "p": bool(params or consts),
                "modes": bool(modes) or "modes" in also_used, "out": bool(results), "event": "event" in also_used}
        void = tuple(a for a in args if not used[a])
        return Body(void, bool(consts), states, params, consts, modes, tuple(steps), tuple(unused),
                    tuple(temporaries), tuple(results))

    def _read(self, name: str, source: str, comment: str) -> Read:
        return Read(self.names[name], source, _comment(comment or name, self.c))

    def _available(self, kept: Sequence[int]) -> set[str]:
        s = self.system
        names = {TIME_NAME} | {x.name for x in s.states} | {p.name for p in s.parameters}
        names |= {m.name for m in s.modes} | {a.target.name for a in s.constants} | set(self.cse.names)
        return names | {t.name for i in kept for t in _targets(self.steps[i])}

    def _check_known(self, needed: set[str], available: set[str]) -> None:
        unknown = sorted(needed - available)
        if unknown:
            raise BgcError([Diagnostic(
                f"model '{self.system.name}': no equation computes {', '.join(repr(u) for u in unknown)}, "
                "which the generated code needs", None)])

    def _unused_block_targets(self, kept: Sequence[int], referenced: set[str]) -> list[str]:
        blocks = [self.steps[i] for i in kept if not isinstance(self.steps[i], Assignment)]
        return [self.names[t.name] for b in blocks for t in b.targets if t.name not in referenced]

    def _parameter_body(self, roots: Sequence[sympy.Basic], make_results, what: str) -> Body:
        """A function of the parameters only (``x0``, ``time_events``)."""
        needed = _names_in(roots)
        allowed = {p.name for p in self.system.parameters} | {a.target.name for a in self.system.constants}
        if needed - allowed:
            raise BgcError([Diagnostic(
                f"model '{self.system.name}': a {what} depends on {', '.join(sorted(needed - allowed))}, "
                "which are not parameters", None)])
        return self._assemble(needed, (), (), (), make_results(roots))

    def _constants_body(self) -> Body:
        """``constants(p)``: the parameter-derived constants in order, each from earlier ones."""
        known = {p.name for p in self.system.parameters}
        needed, steps = set(), []
        for a in self.system.constants:
            used = _names_in([a.rhs])
            if used - known:
                raise BgcError([Diagnostic(
                    f"model '{self.system.name}': the constant '{a.target.name}' depends on "
                    f"{', '.join(sorted(used - known))}, which are not parameters or earlier constants", None)])
            needed |= used
            known.add(a.target.name)
            steps.append(self._assign_step(a))
        results = [Result(self._index("C", i, a.target.name), self.names[a.target.name], "")
                   for i, a in enumerate(self.system.constants)]
        needed -= {a.target.name for a in self.system.constants}
        return self._assemble(needed, steps, (), (), results)

    def _outputs_body(self, printer) -> Body:
        roots = _resolved_outputs(self.system, self.derivatives)
        pairs = enumerate(zip(self.system.outputs, roots, strict=True))
        results = [Result(self._index("Y", i, a.target.name), self._print(r, printer, f"output {a.target.name}"),
                          _comment(_origin_text(a), self.c)) for i, (a, r) in pairs]
        return self._body(roots, results, printer=printer)

    def _jacobian_body(self) -> Body:
        if self.system.jacobian is None:
            return self._body([], [])
        replacements, reduced = self.jacobian_cse
        temporaries = [Line(self.identifiers[sym.name], self._print(expr, self.printer, "the Jacobian"), "")
                       for sym, expr in replacements]
        states = self.system.states
        results = [Result(self._pair(i, j), self._print(e, self.printer, "the Jacobian"),
                          _comment(f"d der({states[i].name}) / d {states[j].name}", self.c))
                   for (i, j, _), e in zip(self._jacobian_entries(), reduced, strict=True)]
        roots = [expr for _, expr in replacements] + list(reduced)
        return self._body(roots, results, temporaries)

    def _events_body(self) -> Body:
        roots = [_indicator(e) for e in self.system.events]
        results = [Result(self._index("E", k, None), self._print(_indicator(e), self.printer, "an event function"),
                          _comment(e.origin.text, self.c)) for k, e in enumerate(self.system.events)]
        return self._body(roots, results)

    def _guards_body(self) -> Body:
        roots = [e.guard for e in self.system.events if e.guard is not None]
        results = [Result(self._index("E", k, None), self._guard_value(e.guard),
                          _comment(f"guard of: {e.origin.text}", self.c))
                   for k, e in enumerate(self.system.events)]
        return self._body(roots, results)

    def _apply_event(self) -> tuple[Body, tuple[EventCode, ...]]:
        roots, codes = [], []
        for k, e in enumerate(self.system.events):
            guard = self._print(e.guard, self.printer, "an event guard") if e.guard is not None else ""
            actions = tuple(self._action(a) for a in e.actions)
            roots += ([e.guard] if e.guard is not None else []) + [a.value for a in e.actions]
            codes.append(EventCode(k, _comment(e.origin.text, self.c), guard, actions))
        also_used = sorted({a.array for c in codes for a in c.actions} | ({"event"} if codes else set()))
        return self._body(roots, [], args=("event", "t", "x", "p", "modes"), also_used=also_used), tuple(codes)

    def _action(self, action) -> ActionCode:
        name = action.target.name
        if action.reinit:
            index = self._state_index(name)
            array, where = "x", self._x(index, name)
        else:
            index = self._mode_index(name)
            array, where = "modes", self._index("M", index, name)
        verb = "reinit " if action.reinit else ""
        return ActionCode(array, where, self._print(action.value, self.printer, f"the event action on {name}"),
                          _comment(f"{verb}{name} = {action.value}", self.c))

    # -- results --
    def _derivative_results(self, printer) -> list[Result]:
        return [Result(self._x(i, self.system.states[i].name), self._print(d.rhs, printer, f"{d.target.name}"),
                       _comment(_origin_text(d), self.c)) for i, d in enumerate(self.derivatives)]

    def _state_results(self, roots) -> list[Result]:
        pairs = enumerate(zip(self.system.states, roots, strict=True))
        return [Result(self._x(i, s.name), self._print(r, self.printer, f"the initial value of {s.name}"),
                       _comment(f"initial {s.name} = {r}", self.c)) for i, (s, r) in pairs]

    def _plain_results(self, roots) -> list[Result]:
        return [Result(str(i), self._print(r, self.printer, "a time event"), _comment(f"t = {r}", self.c))
                for i, r in enumerate(roots)]

    def _periodic_results(self, roots) -> list[Result]:
        words = ("period", "offset")
        return [Result(str(i), self._print(r, self.printer, "a periodic event"),
                       _comment(f"{words[i % 2]} of periodic event {i // 2}: {r}", self.c))
                for i, r in enumerate(roots)]

    def _guard_value(self, condition) -> str:
        if condition is None:
            return "1.0"
        code = self._print(condition, self.printer, "an event guard")
        return f"(({code}) ? 1.0 : 0.0)" if self.c else f"(1.0 if ({code}) else 0.0)"

    # -- steps --
    def _print_step(self, index: int, printer) -> Step:
        step = self.steps[index]
        if isinstance(step, Assignment):
            return self._assign_step(step, printer)
        replacements, reduced = self.blocks[index]
        temporaries = tuple(Line(self.identifiers[s.name], self._print(e, printer, _origin_text(step)), "")
                            for s, e in replacements)
        if isinstance(step, LinearBlock):
            return self._linear(step, temporaries, reduced, printer)
        return self._newton(step, temporaries, reduced, printer)

    def _assign_step(self, a: Assignment, printer=None) -> AssignStep:
        printer = printer or self.printer
        return AssignStep(self.names[a.target.name], self._print(a.rhs, printer, a.target.name),
                          _comment(_origin_text(a), self.c))

    def _linear(self, block: LinearBlock, temporaries, reduced, printer) -> LinearSolve:
        n = len(block.targets)
        codes = [self._print(e, printer, block.origin.text) for e in reduced]
        matrix, vector = codes[: n * n], codes[n * n:]
        comment = f"{block.origin.text}: solve the linear system for {', '.join(t.name for t in block.targets)}"
        targets = tuple(self.names[t.name] for t in block.targets)
        return LinearSolve(_comment(comment, self.c), n, targets, _unpack(targets), temporaries,
                           _rows(matrix, n), tuple(vector), _entries(matrix), _entries(vector))

    def _newton(self, block: NewtonBlock, temporaries, reduced, printer) -> NewtonSolve:
        n = len(block.targets)
        codes = [self._print(e, printer, block.origin.text) for e in reduced]
        residuals, matrix = codes[:n], codes[n:]
        guesses = tuple(Line(self.names[t.name], self._print(g, printer, block.origin.text),
                             _comment(f"initial guess for {t.name}", self.c))
                        for t, g in zip(block.targets, block.guess, strict=True))
        comment = (f"{block.origin.text}: Newton's method with the analytic Jacobian for "
                   f"{', '.join(t.name for t in block.targets)}; stops when every step |dz| <= "
                   f"{NEWTON_TOLERANCE:g} * (1 + |z|), fails after {NEWTON_ITERATIONS} iterations")
        return NewtonSolve(_comment(comment, self.c), n, guesses, _unpack([g.target for g in guesses]), temporaries,
                           _rows(matrix, n), tuple(residuals),
                           _entries(matrix), _entries(residuals), self._literal(block.origin.text))

    def _cse_block(self, block) -> tuple[list, list]:
        if isinstance(block, LinearBlock):
            exprs = [e for row in block.matrix for e in row] + list(block.rhs)
        else:
            exprs = list(block.residuals) + [e for row in block.jacobian for e in row]
        return _cse(exprs, self.cse)

    def _cse_jacobian(self) -> tuple[list, list]:
        return _cse([e for _, _, e in self._jacobian_entries()], self.cse)

    def _jacobian_entries(self) -> list[tuple[int, int, sympy.Expr]]:
        entries = list(self.system.jacobian or ())
        n = len(self.system.states)
        seen = set()
        for i, j, _ in entries:
            if not (0 <= i < n and 0 <= j < n) or (i, j) in seen:
                raise BgcError([Diagnostic(f"model '{self.system.name}': Jacobian entry ({i}, {j}) is "
                                           "out of range or repeated", None)])
            seen.add((i, j))
        return sorted(entries, key=lambda e: (e[0], e[1]))

    def _uses_solve(self) -> bool:
        return any(not isinstance(s, Assignment) for s in self.steps)

    # -- target-specific text --
    def _print(self, expr, printer, where: str) -> str:
        return print_expression(printer, expr, where)

    def _index(self, letter: str, i: int, name: str | None) -> str:
        if not self.c or name is None:
            return str(i)
        return f"{self.names.macro_prefix}_{letter}_{self.names[name]}"

    def _x(self, i: int, name: str) -> str:
        return self._index("X", i, name)

    def _pair(self, i: int, j: int) -> str:
        if not self.c:
            return f"{i}, {j}"
        states = self.system.states
        return (f"{self.names.macro_prefix}_N_STATES * {self._x(i, states[i].name)} + "
                f"{self._x(j, states[j].name)}")

    def _state_index(self, name: str) -> int:
        for i, s in enumerate(self.system.states):
            if s.name == name:
                return i
        raise BgcError([Diagnostic(f"model '{self.system.name}': reinit of '{name}', which is not a state", None)])

    def _mode_index(self, name: str) -> int:
        for i, m in enumerate(self.system.modes):
            if m.name == name:
                return i
        raise BgcError([Diagnostic(f"model '{self.system.name}': event sets '{name}', which is not a mode", None)])

    def _float(self, value: float) -> str:
        return self.printer._print_Float(sympy.Float(float(value)))

    def _literal(self, text: str) -> str:
        return _c_string(text) if self.c else repr(text)

    def _none(self) -> str:
        return "0" if self.c else "None"

    def _header_lines(self) -> tuple[str, ...]:
        s = self.system
        lines = (f"{s.name} -- {s.description}" if s.description else s.name,
                 f"source: {_relative(s.source_path)} (sha256 {s.source_sha256})",
                 f"bgc version: {__version__}",
                 "generated by bgc; do not edit; regenerate with `make generate`")
        return tuple(_comment(line, self.c) for line in lines)


# ---- helpers --------------------------------------------------------------------------------


class _CseNames:
    """``cse_0``, ``cse_1``, ... for the whole system, skipping any name the model uses."""

    def __init__(self, names: NameTable):
        self._taken = set(names.identifiers) | set(names.identifiers.values())
        self._counter = itertools.count()
        self.names: list[str] = []

    def __iter__(self):
        return self

    def __next__(self) -> sympy.Symbol:
        name = next(f"cse_{i}" for i in self._counter if f"cse_{i}" not in self._taken)
        self.names.append(name)
        return sympy.Symbol(name, real=True)

    def identifiers(self) -> dict[str, str]:
        """The temporaries drawn so far, each its own identifier."""
        return {name: name for name in self.names}


def _cse(exprs: list, names: _CseNames) -> tuple[list, list]:
    if not exprs:
        return [], []
    exprs = [without_singular_derivatives(e) for e in exprs]
    replacements, reduced = sympy.cse(exprs, symbols=names, order="canonical")
    return replacements, reduced


def _input_steps(system: OdeSystem) -> tuple[Assignment, ...]:
    """Inputs not computed by a step take their default value, before every step."""
    computed = {t.name for step in system.steps for t in _targets(step)}
    return tuple(Assignment(i.symbol, i.default, Origin(f"input {i.name}: {i.description or 'default'} "
                                                         f"= {i.default}"), AssignKind.INPUT)
                 for i in system.inputs if i.name not in computed)


def _resolved_derivatives(system: OdeSystem) -> tuple[Assignment, ...]:
    """Derivatives with any ``der(x)`` that no step computes replaced by its expression."""
    if len(system.derivatives) != len(system.states):
        raise BgcError([Diagnostic(f"model '{system.name}': {len(system.states)} states but "
                                   f"{len(system.derivatives)} derivatives", None)])
    computed = {t.name for step in system.steps for t in _targets(step)}
    table = {d.target: d.rhs for d in system.derivatives if d.target.name not in computed}
    resolved = []
    for d in system.derivatives:
        rhs = d.rhs
        for _ in range(len(table) + 1):
            if not any(s in table for s in rhs.free_symbols):
                break
            rhs = rhs.xreplace(table)
        resolved.append(Assignment(d.target, rhs, d.origin, d.kind))
    return tuple(resolved)


def _resolved_outputs(system: OdeSystem, derivatives: Sequence[Assignment]) -> list[sympy.Expr]:
    """Output expressions with earlier outputs and uncomputed derivatives substituted."""
    computed = {t.name for step in system.steps for t in _targets(step)}
    table = {d.target: d.rhs for d in derivatives if d.target.name not in computed}
    roots = []
    for a in system.outputs:
        roots.append(a.rhs.xreplace(table))
        table[a.target] = roots[-1]
    return roots


def _indicator(event: Event) -> sympy.Expr:
    """The function whose zero crossing is the event; ``at(T)`` crosses zero upwards at T."""
    return sympy.Symbol(TIME_NAME, real=True) - event.function if event.trigger is Trigger.AT else event.function


def _targets(step) -> tuple[sympy.Symbol, ...]:
    return (step.target,) if isinstance(step, Assignment) else tuple(step.targets)


def _step_names(step) -> set[str]:
    if isinstance(step, Assignment):
        return _names_in([step.rhs])
    if isinstance(step, LinearBlock):
        return _names_in([e for row in step.matrix for e in row] + list(step.rhs))
    return _names_in(list(step.residuals) + [e for row in step.jacobian for e in row] + list(step.guess))


def _names_in(exprs: Iterable) -> set[str]:
    return {s.name for e in exprs for s in e.free_symbols}


def _origin_text(a: Assignment) -> str:
    return a.origin.text or f"{a.target.name} = {a.rhs}"


def _with_unit(text: str, unit: str | None) -> str:
    return f"{text} [{unit}]" if unit else text


def _comment(text: str, c: bool) -> str:
    """One line of comment text, safe inside ``/* */`` (C) or after ``#`` (Python)."""
    line = " ".join(str(text).split())
    if c:
        line = line.replace("*/", "* /").replace("/*", "/ *").replace("??", "? ?")
    return line


def _c_string(text: str) -> str:
    """A C string literal; non-ASCII bytes as octal escapes, no trigraphs."""
    out = []
    for byte in str(text).encode("utf-8"):
        ch = chr(byte)
        if ch in '"\\':
            out.append("\\" + ch)
        elif ch == "?":
            out.append("\\?")
        elif 32 <= byte < 127:
            out.append(ch)
        else:
            out.append(f"\\{byte:03o}")
    return '"' + "".join(out) + '"'


def _relative(path: str) -> str:
    """The source path as given, POSIX-style; only the file name if it was absolute."""
    text = str(path).replace("\\", "/")
    return posixpath.basename(text) if posixpath.isabs(text) or (len(text) > 1 and text[1] == ":") else text


def _unpack(targets: Sequence[str]) -> str:
    return ", ".join(targets) + ("," if len(targets) == 1 else "")


def _rows(codes: Sequence[str], n: int) -> tuple[tuple[str, ...], ...]:
    return tuple(tuple(codes[i * n:(i + 1) * n]) for i in range(n))


def _entries(codes: Sequence[str]) -> tuple[Entry, ...]:
    return tuple(Entry(i, c) for i, c in enumerate(codes))


def _helpers(used: Iterable[str], solve: bool) -> Helpers:
    used = set(used)
    return Helpers(**{name: name in used for name in HELPERS}, solve=solve)

