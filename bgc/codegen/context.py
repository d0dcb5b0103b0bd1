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
It runs once for all targets (``common_subexpressions``).  Each step is printed once per
printer, however many bodies need it, and once for both Python printers when it is plain
arithmetic.  For a large model the C bodies are split into static parts (``parts.py``).
"""

from __future__ import annotations

import itertools
import posixpath
from collections.abc import Iterable, Sequence
from dataclasses import dataclass, replace
from types import MappingProxyType

import sympy

from .. import __version__, contract
from ..diagnostics import BgcError, Diagnostic
from ..functions import helper_definitions
from ..ir import Trigger
from ..ode import BRANCH_BAND, BRANCH_ITERATIONS, SINGULAR_PIVOT, Assignment, Event, LinearBlock, NewtonBlock, OdeSystem
from ..units import derivative_unit
from .lu import UNROLL_LIMIT, unrolled_solve
from .names import TIME_NAME, NameTable
from .parts import Statement, split_body, splittable, tabulated
from .printers import (
    BgcCPrinter,
    BgcNumPyPrinter,
    BgcPythonPrinter,
    plain_arithmetic,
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
    FunctionCode,
    Helpers,
    Line,
    LinearSolve,
    NewtonSolve,
    Quantity,
    Read,
    RenderContext,
    Result,
    Sparsity,
    StatusCode,
    Step,
)
from .sensitivities import Entries, sensitivities

__all__ = [
    "RenderContext", "Quantity", "Read", "Line", "Result", "Entry", "LinearSolve", "NewtonSolve",
    "Body", "EventInfo", "EventCode", "ActionCode", "Helpers", "build_context", "TARGETS",
    "NEWTON_TOLERANCE", "NEWTON_ITERATIONS", "CommonSubexpressions", "common_subexpressions",
]

TARGETS = ("python", "c")
NEWTON_TOLERANCE = 1e-12  # stop when every Newton step |dz_i| <= tol * (1 + |z_i|); printed with repr
NEWTON_ITERATIONS = 50
_STATE_ARGS = contract.FUNCTION["rhs"].argument_names  # of rhs, outputs, jacobian, events, guards
_PARAMETER_ARGS = contract.FUNCTION["x0"].argument_names  # of constants, x0, time_events
_DIRECTIONS = {Trigger.RISING: 1, Trigger.FALLING: -1, Trigger.CROSSING: 0, Trigger.AT: 1}


def build_context(system: OdeSystem, names: NameTable, target: str,
                  common: CommonSubexpressions | None = None) -> RenderContext:
    """Print every expression of ``system`` for ``target`` ("python" or "c").

    ``common`` is ``common_subexpressions(system, names)``, computed once when several targets
    are built (it is the same for all, and the slowest part for large models)."""
    if target not in TARGETS:
        raise ValueError(f"unknown target {target!r}; expected one of {TARGETS}")
    return _Builder(system, names, target, common or common_subexpressions(system, names)).context()


@dataclass(frozen=True)
class CommonSubexpressions:
    """``sympy.cse`` of the Jacobian and of every linear or Newton block: what all targets print."""

    names: _CseNames  # the temporaries drawn, cse_0, cse_1, ...
    blocks: dict[int, tuple[list, list]]  # index in context steps -> (replacements, reduced)
    jacobian: tuple[list, list]  # (replacements, reduced entries in row-major order)
    #: B, C, D: name -> (entries, (replacements, reduced entries)); None without an analytic Jacobian
    sensitivities: dict[str, tuple[Entries, tuple[list, list]]] | None


def common_subexpressions(system: OdeSystem, names: NameTable) -> CommonSubexpressions:
    """Run ``sympy.cse`` where the context needs it, in the order that numbers the temporaries."""
    cse_names = _CseNames(names)
    steps = _runtime_steps(system)
    blocks = {i: _cse(_block_expressions(s), cse_names) for i, s in enumerate(steps) if not isinstance(s, Assignment)}
    jacobian = _cse([e for _, _, e in _jacobian_entries(system)], cse_names)
    derivatives = _resolved_derivatives(system)
    found = sensitivities(system, steps, [d.rhs for d in derivatives], _resolved_outputs(system, derivatives))
    matrices = None if found is None else {
        name: (entries, _cse([e for _, _, e in entries], cse_names))
        for name, entries in (("input_jacobian", found.input_jacobian), ("output_jacobian", found.output_jacobian),
                              ("output_input_jacobian", found.output_input_jacobian))}
    return CommonSubexpressions(cse_names, blocks, jacobian, matrices)


# ---- the builder ----------------------------------------------------------------------------


class _Builder:
    """Holds the system, its names and the printers while one context is built."""

    def __init__(self, system: OdeSystem, names: NameTable, target: str, common: CommonSubexpressions):
        self.system, self.names, self.target = system, names, target
        self.c = target == "c"
        self.steps = _runtime_steps(system)
        self.cse = common.names
        self.blocks = common.blocks
        self.jacobian_cse = common.jacobian
        self.sensitivities = common.sensitivities
        self.derivatives = _resolved_derivatives(system)
        self.identifiers = dict(names.identifiers) | self.cse.identifiers()  # after every cse call
        self.printer = BgcCPrinter(self.identifiers) if self.c else BgcPythonPrinter(self.identifiers)
        self.vector_printer = None if self.c else BgcNumPyPrinter(self.identifiers)
        self._printed_steps: dict[tuple[int, int], Step] = {}
        self._sorted_jacobian: list | None = None
        self.positions = {"states": {st.name: i for i, st in enumerate(system.states)},
                          "inputs": {u.name: i for i, u in enumerate(system.inputs)},
                          "parameters": {p.name: i for i, p in enumerate(system.parameters)},
                          "constants": {a.target.name: i for i, a in enumerate(system.constants)},
                          "modes": {m.name: i for i, m in enumerate(system.modes)}}
        self._kind_names = {"X": [x.name for x in system.states], "U": [u.name for u in system.inputs],
                            "Y": [y.target.name for y in system.outputs]}  # the row and column names of _cell
        self.step_names = [_step_names(step) for step in self.steps]
        self.step_targets = [{t.name for t in _targets(step)} for step in self.steps]
        self.block_numbers = {i: k for k, i in enumerate(i for i, step in enumerate(self.steps)
                                                          if not isinstance(step, Assignment))}

    # -- the whole context --
    def context(self) -> RenderContext:
        s, n = self.system, self.names
        bodies = self._bodies()
        vector = None if self.c else self._vector_bodies()
        functions = self._functions()
        signature = {f.name: f.signature for f in functions}
        if not self.c:
            signature |= {twin: contract.python_signature(contract.FUNCTION[scalar], twin)
                          for twin, scalar in contract.VECTORIZED.items()}
        return RenderContext(
            target=self.target, prefix=n.prefix, macro_prefix=n.macro_prefix,
            header_lines=self._header_lines(), contract_version=contract.CONTRACT_VERSION,
            functions=functions, signature=MappingProxyType(signature),
            exports=_exports(), block_status=contract.BLOCK_STATUS,
            statuses=tuple(StatusCode(st.name, int(st.value), st.text) for st in contract.Status),
            n_states=len(s.states), n_inputs=len(s.inputs), n_parameters=len(s.parameters), n_modes=len(s.modes),
            n_constants=len(s.constants), n_outputs=len(s.outputs), n_events=len(s.events),
            model_literal=self._literal(s.name), description_literal=self._literal(s.description),
            source_path_literal=self._literal(_relative(s.source_path)),
            sha256_literal=self._literal(s.source_sha256), version_literal=self._literal(__version__),
            states=self._states(), inputs=self._inputs(), parameters=self._parameters(), modes=self._modes(),
            constants=self._constants(), outputs=self._outputs(), events=self._event_infos(),
            n_time_events=len(s.time_events), jacobian_analytic=s.jacobian is not None,
            sensitivities_analytic=self.sensitivities is not None,
            jacobian_sparsity=tuple(self._cell(i, j, "X", "X") for i, j, _ in self._jacobian_entries()),
            sparsity=self._sparsity(),
            fd_size=max(1, len(s.states), len(s.inputs), len(s.outputs)), newton_tolerance=repr(NEWTON_TOLERANCE),
            newton_iterations=NEWTON_ITERATIONS, singular_pivot=repr(SINGULAR_PIVOT),
            branch_band=repr(BRANCH_BAND), branch_iterations=BRANCH_ITERATIONS,
            blocks=tuple(self._literal(_comment(self.steps[i].origin.text, False)) for i in self.block_numbers),
            helpers=_helpers(self.printer.used_helpers, self.target, self._uses_solve()),
            vector_helpers=_helpers(self.vector_printer.used_helpers if vector else (), "numpy", self._uses_solve()),
            split=any(isinstance(b, Body) and b.parts for b in bodies.values()),
            name_tables=self.c and tabulated(max(len(s.states), len(s.inputs), len(s.parameters), len(s.modes),
                                                 len(s.outputs))),
            **bodies, **(vector or {"rhs_vectorized": None, "outputs_vectorized": None}))

    def _bodies(self) -> dict:
        s = self.system
        apply_event, event_codes = self._apply_event()
        return dict(
            constants_body=self._constants_body(),
            default_inputs=self._default_inputs_body(),
            x0=self._parameter_body([st.initial for st in s.states], self._state_results, "initial value"),
            rhs=self._body([d.rhs for d in self.derivatives], self._derivative_results(self.printer)),
            outputs_body=self._outputs_body(self.printer),
            jacobian=self._jacobian_body(),
            input_jacobian=self._matrix_body("input_jacobian", "X", "U"),
            output_jacobian=self._matrix_body("output_jacobian", "Y", "X"),
            output_input_jacobian=self._matrix_body("output_input_jacobian", "Y", "U"),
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

    # -- the contract --
    def _functions(self) -> tuple[FunctionCode, ...]:
        """The target's functions of the contract, with their signatures and summaries."""
        functions = contract.C_FUNCTIONS if self.c else contract.PYTHON_FUNCTIONS
        return tuple(FunctionCode(f.name, contract.c_declaration(f, self.names.prefix) if self.c
                                  else contract.python_signature(f), self._summary(f)) for f in functions)

    def _summary(self, function: contract.Function) -> str:
        """The function's summary as a sentence for a comment."""
        text = function.summary
        if function.name == "jacobian" and self.system.jacobian is None:
            text += " (central finite differences)"
        return _comment(text[:1].upper() + text[1:] + ".", self.c)

    # -- tables --
    def _quantity(self, name: str, index: int, letter: str, unit, description: str, value: str = "") -> Quantity:
        ident = self.names[name]
        return Quantity(name, ident, index, f"{self.names.macro_prefix}_{letter}_{ident}", self._literal(name),
                        self._unit_literal(unit), self._literal(description),
                        value, _comment(_with_unit(description or name, unit), self.c))

    def _states(self) -> tuple[Quantity, ...]:
        return tuple(replace(self._quantity(s.name, i, "X", s.unit, s.description),
                             derivative_unit_literal=self._unit_literal(derivative_unit(s.unit)))
                     for i, s in enumerate(self.system.states))

    def _unit_literal(self, unit: str | None) -> str:
        return self._literal(unit) if unit is not None else self._none()

    def _inputs(self) -> tuple[Quantity, ...]:
        return tuple(replace(self._quantity(u.name, i, "U", u.unit, u.description),
                             definition_literal=self._literal(sympy.sstr(u.default)))
                     for i, u in enumerate(self.system.inputs))

    def _parameters(self) -> tuple[Quantity, ...]:
        return tuple(self._quantity(p.name, i, "P", p.unit, p.description, self._float(p.value))
                     for i, p in enumerate(self.system.parameters))

    def _modes(self) -> tuple[Quantity, ...]:
        return tuple(self._quantity(m.name, i, "M", None, m.description, self._float(m.initial))
                     for i, m in enumerate(self.system.modes))

    def _constants(self) -> tuple[Quantity, ...]:
        return tuple(replace(self._quantity(a.target.name, i, "C", a.unit, _origin_text(a)),
                             definition_literal=self._literal(sympy.sstr(a.rhs)))
                     for i, a in enumerate(self.system.constants))

    def _outputs(self) -> tuple[Quantity, ...]:
        return tuple(self._quantity(a.target.name, i, "Y", a.unit, a.description or _origin_text(a))
                     for i, a in enumerate(self.system.outputs))

    def _event_infos(self) -> tuple[EventInfo, ...]:
        modes = {m.symbol: i for i, m in enumerate(self.system.modes)}
        return tuple(EventInfo(k, _DIRECTIONS[e.trigger], self._literal(e.trigger.value),
                               self._literal(e.origin.text), _comment(e.origin.text, self.c),
                               modes[e.branch] if e.branch is not None else -1)
                     for k, e in enumerate(self.system.events))

    # -- bodies --
    def _body(self, roots: Sequence[sympy.Basic], results: Sequence[Result], temporaries: Sequence[Line] = (),
              printer=None, args: Sequence[str] = _STATE_ARGS, also_used: Sequence[str] = (),
              result_roots: Sequence[sympy.Basic | None] | None = None,
              temporary_roots: Sequence[tuple[sympy.Symbol, sympy.Basic]] = ()) -> Body:
        """A function body computing ``results`` (printed from ``roots``) with what they need.

        ``result_roots`` (default ``roots``) and ``temporary_roots`` (the CSE replacements behind
        ``temporaries``) say what each result and temporary uses, for splitting a large C body."""
        printer = printer or self.printer
        needed = _names_in(roots)
        kept = []
        for index in reversed(range(len(self.steps))):
            targets = self.step_targets[index]
            if not targets.isdisjoint(needed):
                kept.append(index)
                needed |= self.step_names[index] - targets
        kept.reverse()
        available = self._available(kept)
        self._check_known(needed, available)
        steps = tuple(self._print_step(i, printer) for i in kept)
        referenced = _names_in(roots) | set().union(*(self.step_names[i] for i in kept))
        unused = self._unused_block_targets(kept, referenced)
        body = self._assemble(needed, steps, unused, temporaries, results, args, also_used)
        if not self.c or not splittable(args, len(kept) + len(temporaries) + len(results)):
            return body
        statements = [Statement(step, frozenset(self.step_targets[i]), frozenset(self.step_names[i]))
                      for i, step in zip(kept, steps, strict=True)]
        statements += [Statement(line, frozenset({symbol.name}), frozenset(_names_in([expr])))
                       for line, (symbol, expr) in zip(temporaries, temporary_roots, strict=True)]
        statements += [Statement(result, frozenset(), frozenset(_names_in([root]) if root is not None else ()))
                       for result, root in zip(results, roots if result_roots is None else result_roots,
                                               strict=True)]
        return self._split(body, statements, args, unused)

    def _split(self, body: Body, statements: Sequence[Statement], args: Sequence[str], unused) -> Body:
        """C, large models: ``body`` with its statements split into parts."""
        parts, n_work, parameters, arguments = split_body(statements, args, self._reads, self.identifiers.__getitem__,
                                                          unused, body.needs_constants)
        return replace(body, parts=parts, n_work=n_work, part_parameters=parameters, call_arguments=arguments)

    def _assemble(self, needed: set[str], steps, unused, temporaries, results,
                  args: Sequence[str] = _PARAMETER_ARGS, also_used: Sequence[str] = ()) -> Body:
        """The reads a body needs, and (for C) which of its ``args`` it never uses."""
        states, inputs, params, consts, modes = self._reads(needed)
        used = {"t": TIME_NAME in needed, "x": bool(states) or "x" in also_used, "u": bool(inputs),
                "p": bool(params or consts), "modes": bool(modes) or "modes" in also_used, "out": bool(results),
                "event": "event" in also_used}
        void = tuple(a for a in args if not used[a])
        return Body(void, bool(consts), states, params, consts, modes, tuple(steps), tuple(unused),
                    tuple(temporaries), tuple(results), inputs=inputs)

    def _reads(self, needed: set[str]) -> tuple[tuple[Read, ...], ...]:
        """The states, inputs, parameters, constants and modes among ``needed``, read at a function's top
        in table order (each found through ``self.positions``: a part of a large model needs few)."""
        s, positions = self.system, self.positions

        def among(table: str) -> list[int]:
            return sorted(positions[table][name] for name in needed if name in positions[table])

        states = tuple(self._read(s.states[i].name, f"x[{self._x(i, s.states[i].name)}]",
                                  _with_unit(s.states[i].description or "state", s.states[i].unit))
                       for i in among("states"))
        inputs = tuple(self._read(s.inputs[i].name, f"u[{self._index('U', i, s.inputs[i].name)}]",
                                  _with_unit(s.inputs[i].description or "input", s.inputs[i].unit))
                       for i in among("inputs"))
        params = tuple(self._read(s.parameters[i].name, f"p[{self._index('P', i, s.parameters[i].name)}]",
                                  _with_unit(s.parameters[i].description or "parameter", s.parameters[i].unit))
                       for i in among("parameters"))
        consts = tuple(self._read(s.constants[i].target.name,
                                  f"bgc_c[{self._index('C', i, s.constants[i].target.name)}]",
                                  _origin_text(s.constants[i]))
                       for i in among("constants"))
        modes = tuple(self._read(s.modes[i].name, f"modes[{self._index('M', i, s.modes[i].name)}]",
                                 s.modes[i].description or "mode")
                      for i in among("modes"))
        return states, inputs, params, consts, modes

    def _read(self, name: str, source: str, comment: str) -> Read:
        return Read(self.names[name], source, _comment(comment or name, self.c))

    def _available(self, kept: Sequence[int]) -> set[str]:
        s = self.system
        names = {TIME_NAME} | {x.name for x in s.states} | {u.name for u in s.inputs} | {p.name for p in s.parameters}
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
        results = make_results(roots)
        body = self._assemble(needed, (), (), (), results)
        if not self.c or not splittable(_PARAMETER_ARGS, len(results)):
            return body
        statements = [Statement(r, frozenset(), frozenset(_names_in([root])))
                      for r, root in zip(results, roots, strict=True)]
        return self._split(body, statements, _PARAMETER_ARGS, ())

    def _default_inputs_body(self) -> Body:
        """``default_inputs(t, p)``: every input's declared default, an expression of t and the parameters."""
        s = self.system
        roots = [u.default for u in s.inputs]
        needed = _names_in(roots)
        allowed = {TIME_NAME} | {p.name for p in s.parameters} | {a.target.name for a in s.constants}
        if needed - allowed:
            raise BgcError([Diagnostic(
                f"model '{s.name}': an input's default depends on {', '.join(sorted(needed - allowed))}, "
                "which are not parameters or the time", None)])
        results = [Result(self._index("U", i, u.name), self._print(u.default, self.printer, f"the default of {u.name}"),
                          _comment(f"input {u.name} = {u.default}", self.c)) for i, u in enumerate(s.inputs)]
        return self._assemble(needed, (), (), (), results, contract.FUNCTION["default_inputs"].argument_names)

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
        results = [Result(self._cell(i, j, "X", "X"), self._print(e, self.printer, "the Jacobian"),
                          _comment(f"d der({states[i].name}) / d {states[j].name}", self.c))
                   for (i, j, _), e in zip(self._jacobian_entries(), reduced, strict=True)]
        roots = [expr for _, expr in replacements] + list(reduced)
        return self._body(roots, results, temporaries, result_roots=list(reduced), temporary_roots=replacements)

    def _matrix_body(self, name: str, rows: str, columns: str) -> Body:
        """B, C or D (``name``), rows and columns of the kinds ``rows``/``columns`` ("X" states or
        derivatives, "U" inputs, "Y" outputs); empty without an analytic Jacobian (then the
        template takes finite differences)."""
        if self.sensitivities is None:
            return self._body([], [])
        entries, (replacements, reduced) = self.sensitivities[name]
        what = f"the {name.replace('_', ' ')}"
        temporaries = [Line(self.identifiers[sym.name], self._print(expr, self.printer, what), "")
                       for sym, expr in replacements]
        results = [Result(self._cell(i, j, rows, columns), self._print(e, self.printer, what),
                          _comment(f"d {self._row_name(rows, i)} / d {self._column_name(columns, j)}", self.c))
                   for (i, j, _), e in zip(entries, reduced, strict=True)]
        roots = [expr for _, expr in replacements] + list(reduced)
        return self._body(roots, results, temporaries, result_roots=list(reduced), temporary_roots=replacements)

    def _sparsity(self) -> Sparsity:
        pairs = {name: tuple((i, j) for i, j, _ in entries)
                 for name, (entries, _) in (self.sensitivities or {}).items()}
        return Sparsity(tuple((i, j) for i, j, _ in self._jacobian_entries()), pairs.get("input_jacobian", ()),
                        pairs.get("output_jacobian", ()), pairs.get("output_input_jacobian", ()))

    def _row_name(self, kind: str, i: int) -> str:
        return f"der({self.system.states[i].name})" if kind == "X" else self.system.outputs[i].target.name

    def _column_name(self, kind: str, j: int) -> str:
        return self.system.states[j].name if kind == "X" else self.system.inputs[j].name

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
        return self._body(roots, results, result_roots=[e.guard for e in self.system.events])

    def _apply_event(self) -> tuple[Body, tuple[EventCode, ...]]:
        roots, codes = [], []
        for k, e in enumerate(self.system.events):
            guard = self._print(e.guard, self.printer, "an event guard") if e.guard is not None else ""
            actions = tuple(self._action(a) for a in e.actions)
            roots += ([e.guard] if e.guard is not None else []) + [a.value for a in e.actions]
            codes.append(EventCode(k, _comment(e.origin.text, self.c), guard, actions))
        also_used = sorted({a.array for c in codes for a in c.actions} | ({"event"} if codes else set()))
        return (self._body(roots, [], args=contract.FUNCTION["apply_event"].argument_names, also_used=also_used),
                tuple(codes))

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
        """The printed step ``index``; printed once per printer, as several bodies share steps."""
        step = self.steps[index]
        if printer is self.vector_printer and isinstance(step, Assignment) and plain_arithmetic(step.rhs):
            printer = self.printer  # the same text: print it once for both
        key = (index, id(printer))
        printed = self._printed_steps.get(key)
        if printed is None:
            printed = self._printed_steps[key] = self._print_step_once(index, printer)
        return printed

    def _print_step_once(self, index: int, printer) -> Step:
        step = self.steps[index]
        if isinstance(step, Assignment):
            return self._assign_step(step, printer)
        replacements, reduced = self.blocks[index]
        temporaries = tuple(Line(self.identifiers[s.name], self._print(e, printer, _origin_text(step)), "")
                            for s, e in replacements)
        if isinstance(step, LinearBlock):
            return self._linear(step, index, temporaries, reduced, printer)
        return self._newton(step, index, temporaries, reduced, printer)

    def _assign_step(self, a: Assignment, printer=None) -> AssignStep:
        printer = printer or self.printer
        return AssignStep(self.names[a.target.name], self._print(a.rhs, printer, a.target.name),
                          _comment(_origin_text(a), self.c))

    def _linear(self, block: LinearBlock, index: int, temporaries, reduced, printer) -> LinearSolve:
        n = len(block.matrix)
        places = block.places
        codes = [self._print(e, printer, block.origin.text) for e in reduced]
        lower, upper = _band(places, n)
        width = lower + upper + 1
        matrix = tuple(Entry(i * width + j - i + lower, code) for (i, j), code in zip(places, codes[:len(places)],
                                                                                        strict=True))
        vector = tuple(Entry(i, code) for i, code in zip(_nonzero_places(block.rhs), codes[len(places):],
                                                         strict=True))
        comment = block.origin.text
        targets = tuple(self.names[t.name] for t in block.targets)
        status = self._status("SINGULAR", index)
        unrolled = ()
        if n <= UNROLL_LIMIT and block.columns == 1 and printer is not self.vector_printer:
            unrolled = self._unrolled(block, places, codes, targets, status)
        return LinearSolve(_comment(comment, self.c), n, targets, _unpack(targets), temporaries, lower, upper,
                           n * width, matrix, vector, block.columns, n * block.columns,
                           self._literal(block.origin.text), status, unrolled)

    def _unrolled(self, block: LinearBlock, places, codes, targets, status: str) -> tuple[str, ...]:
        """The LU of a small block written out (``lu.unrolled_solve``), on the printed entries."""
        n = len(block.matrix)
        zero = "0.0"
        dense = [[zero] * n for _ in range(n)]
        for (i, j), code in zip(places, codes, strict=False):
            dense[i][j] = code
        vector = [zero] * n
        for i, code in zip(_nonzero_places(block.rhs), codes[len(places):], strict=True):
            vector[i] = code
        if self.c:
            tolerance, fail = f"{self.names.macro_prefix}_SINGULAR_PIVOT", f"return {status}"
        else:
            tolerance = "SINGULAR_PIVOT"
            fail = (f"raise numpy.linalg.LinAlgError({self._literal(block.origin.text)} + "
                    "\": singular linear system at t = \" + repr(t))")
        return unrolled_solve(dense, vector, targets, self.c, tolerance, fail)

    def _newton(self, block: NewtonBlock, index: int, temporaries, reduced, printer) -> NewtonSolve:
        n = len(block.targets)
        codes = [self._print(e, printer, block.origin.text) for e in reduced]
        residuals, jacobian = codes[:n], codes[n:]
        guesses = tuple(Line(self.names[t.name], self._print(g, printer, block.origin.text),
                             _comment(f"initial guess for {t.name}", self.c))
                        for t, g in zip(block.targets, block.guess, strict=True))
        inner = tuple(Line(self.names[a.target.name], self._print(a.rhs, printer, a.target.name),
                           _comment(_origin_text(a), self.c)) for a in block.inner)
        width = 2 * n - 1  # dense: lower = upper = n - 1
        matrix = tuple(Entry(i * width + j - i + n - 1, jacobian[i * n + j]) for i in range(n) for j in range(n))
        comment = (f"{block.origin.text}: Newton's method with the analytic Jacobian for "
                   f"{', '.join(t.name for t in block.targets)}; stops when every step |dz| <= "
                   f"{NEWTON_TOLERANCE:g} * (1 + |z|), fails after {NEWTON_ITERATIONS} iterations")
        return NewtonSolve(_comment(comment, self.c), n, guesses, _unpack([g.target for g in guesses]), inner,
                           temporaries, n - 1, n - 1, n * width, matrix, tuple(_entries(residuals)),
                           self._literal(block.origin.text), self._status("SINGULAR", index),
                           self._status("NEWTON", index))

    def _status(self, kind: str, index: int) -> str:
        """C: the status a function returns where block ``index`` fails (``kind``: SINGULAR, NEWTON)."""
        return f"{self.names.macro_prefix}_BLOCK_STATUS({self.names.macro_prefix}_ERROR_{kind}, " \
               f"{self.block_numbers[index]})"

    def _jacobian_entries(self) -> list[tuple[int, int, sympy.Expr]]:
        if self._sorted_jacobian is None:
            self._sorted_jacobian = _jacobian_entries(self.system)
        return self._sorted_jacobian

    def _uses_solve(self) -> bool:
        """Whether the LU helpers are needed: C only for blocks that are not written out (an unused
        static function is a warning), Python for any block (the vectorised functions loop)."""
        if self.c:
            return any(isinstance(s, NewtonBlock) or (isinstance(s, LinearBlock) and (
                len(s.matrix) > UNROLL_LIMIT or s.columns > 1)) for s in self.steps)
        return any(not isinstance(s, Assignment) for s in self.steps)

    # -- target-specific text --
    def _print(self, expr, printer, where: str) -> str:
        if printer is self.vector_printer and plain_arithmetic(expr):
            printer = self.printer  # the scalar and the NumPy printer print arithmetic alike
        return print_expression(printer, expr, where)

    def _index(self, letter: str, i: int, name: str | None) -> str:
        if not self.c or name is None:
            return str(i)
        return f"{self.names.macro_prefix}_{letter}_{self.names[name]}"

    def _x(self, i: int, name: str) -> str:
        return self._index("X", i, name)

    def _cell(self, i: int, j: int, rows: str, columns: str) -> str:
        """The index of entry (i, j) of a row-major matrix: "i, j" in Python; in C, of the rows and
        columns of the kinds "X" (states), "U" (inputs) or "Y" (outputs), by their index names."""
        if not self.c:
            return f"{i}, {j}"
        names = self._kind_names
        width = "N_INPUTS" if columns == "U" else "N_STATES"
        return (f"{self.names.macro_prefix}_{width} * {self._index(rows, i, names[rows][i])} + "
                f"{self._index(columns, j, names[columns][j])}")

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


def _exports() -> tuple[str, ...]:
    """The generated Python module's ``__all__``: its metadata, functions and their twins."""
    return (tuple(name for name, _ in contract.METADATA) + tuple(f.name for f in contract.PYTHON_FUNCTIONS)
            + contract.PYTHON_EXTRAS)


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


def _block_expressions(block) -> list:
    """What a block prints: a linear block's nonzero matrix entries (row-major) and right-hand side
    entries; a Newton block's residuals and Jacobian (row-major, zeros included: it is dense)."""
    if isinstance(block, LinearBlock):
        return [block.matrix[i][j] for i, j in block.places] + [block.rhs[i] for i in _nonzero_places(block.rhs)]
    return list(block.residuals) + [e for row in block.jacobian for e in row]


def _nonzero_places(vector) -> list[int]:
    return [i for i, e in enumerate(vector) if e is not sympy.S.Zero]


def _band(places: Sequence[tuple[int, int]], n: int) -> tuple[int, int]:
    """(lower, upper): the subdiagonals of the pattern and the superdiagonals LU with partial pivoting
    may fill (its own plus the lower ones, at most n - 1)."""
    lower = max((i - j for i, j in places), default=0)
    upper = max((j - i for i, j in places), default=0)
    lower = max(lower, 0)
    return lower, min(lower + max(upper, 0), n - 1)


def _jacobian_entries(system: OdeSystem) -> list[tuple[int, int, sympy.Expr]]:
    """The sparse Jacobian, checked and sorted row-major."""
    entries = list(system.jacobian or ())
    n = len(system.states)
    seen = set()
    for i, j, _ in entries:
        if not (0 <= i < n and 0 <= j < n) or (i, j) in seen:
            raise BgcError([Diagnostic(f"model '{system.name}': Jacobian entry ({i}, {j}) is "
                                       "out of range or repeated", None)])
        seen.add((i, j))
    return sorted(entries, key=lambda e: (e[0], e[1]))


def _runtime_steps(system: OdeSystem) -> tuple:
    """The steps the generated functions evaluate: the inputs are read from ``u``, not computed
    (their defaults are ``default_inputs``)."""
    inputs = {i.name for i in system.inputs}
    return tuple(s for s in system.steps if not (isinstance(s, Assignment) and s.target.name in inputs))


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
    """The names a step reads from earlier steps (a Newton block's inner equations are its own)."""
    if isinstance(step, Assignment):
        return _names_in([step.rhs])
    if isinstance(step, LinearBlock):
        return _names_in(_block_expressions(step))
    inner = {a.target.name for a in step.inner}
    used = _names_in(list(step.residuals) + [e for row in step.jacobian for e in row] + list(step.guess)
                     + [a.rhs for a in step.inner])
    return used - inner


def _names_in(exprs: Iterable) -> set[str]:
    return {s.name for e in exprs for s in e.free_symbols}


def _origin_text(a: Assignment) -> str:
    return a.origin.text or f"{a.target.name} = {a.rhs}"


def _with_unit(text: str, unit: str | None) -> str:
    return f"{text} [{unit}]" if unit else text


def _comment(text: str, c: bool) -> str:
    """One line of comment text, safe inside ``/* */`` (C) or after ``#`` (Python): white space
    collapsed, other control characters (a NUL would make the Python unimportable) as '?'."""
    line = "".join(ch if ch.isprintable() else "?" for ch in " ".join(str(text).split()))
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


def _entries(codes: Sequence[str]) -> tuple[Entry, ...]:
    return tuple(Entry(i, c) for i, c in enumerate(codes))


def _helpers(used: Iterable[str], target: str, solve: bool) -> Helpers:
    return Helpers(helper_definitions(set(used), target), solve)

