"""Parsed files to one flat model: imports resolved, names checked, submodels instantiated.

``load(path)`` reads a ``.bg`` file and the files it imports, checks every model definition
(names, element kinds, relations, references), instantiates the chosen model with hierarchical
names (``faulty.C1``), assigns the ports of every bond and checks the bond structure of the flat
bond graph (one bond per one-port, two per two-port, each port once, matching dimensions), and
evaluates the parameters in dependency order.  All problems are collected and raised together.
"""

from __future__ import annotations

import difflib
import math
import os
import re
from collections.abc import Iterable
from dataclasses import dataclass, field, replace

import sympy

from . import dsl, ir
from .diagnostics import BgcError, Diagnostic, Note, Reporter, Span
from .expr import TIME_SYMBOL, symbol
from .ir import ElementKind as K

__all__ = ["load", "load_text", "elaborate", "RELATIONS", "principal_variable"]

#: The relation variables each kind of one-port or two-port accepts; the first is the principal
#: one that ``KIND name = value`` sets (``C spring = 1/k`` sets the capacitance C).
RELATIONS: dict[K, tuple[str, ...]] = {
    K.SE: ("e",), K.MSE: ("e",), K.SF: ("f",), K.MSF: ("f",),
    K.C: ("C", "e", "q"), K.I: ("I", "f", "p"), K.R: ("R", "e", "f"),
    K.TF: ("m",), K.MTF: ("m",), K.GY: ("r",), K.MGY: ("r",),
    K.SS: ("f", "e"), K.ZERO: (), K.ONE: (), K.DE: (), K.DF: (),
}
#: The words that begin a statement: a misspelt one reads as an element kind ('paramm a = 1').
_STATEMENT_WORDS = ("param", "input", "signal", "der", "init", "mode", "port", "output", "bond", "when")
#: What the principal value of each kind is, for messages.
_PRINCIPAL_WORDS = {"C": "capacitance", "I": "inertance", "R": "resistance", "m": "modulus", "r": "modulus",
                    "e": "effort", "f": "flow"}
#: Kinds whose value must not depend on signals or states: their modulated twin says so.
_UNMODULATED = {K.SE: "MSe", K.SF: "MSf", K.TF: "MTF", K.GY: "MGY"}
_ONE_PORTS = {K.SE, K.SF, K.MSE, K.MSF, K.C, K.I, K.R, K.DE, K.DF, K.SS}
_KIND_WORDS = {
    K.SE: "effort source", K.SF: "flow source", K.MSE: "modulated effort source",
    K.MSF: "modulated flow source", K.C: "C element", K.I: "I element", K.R: "R element",
    K.TF: "transformer", K.GY: "gyrator", K.MTF: "modulated transformer", K.MGY: "modulated gyrator",
    K.ZERO: "0-junction", K.ONE: "1-junction", K.DE: "effort detector", K.DF: "flow detector",
    K.SS: "source-sensor",
}


def principal_variable(kind: K) -> str | None:
    names = RELATIONS[kind]
    return names[0] if names else None


def describe(kind: K, name: str) -> str:
    return f"{_KIND_WORDS[kind]} '{name}'"


# ---- public entry points --------------------------------------------------------------------


def load(path: str, model: str | None = None) -> ir.Model:
    """Read ``path`` (and its imports) and return the flat model ``model`` (default: the last)."""
    reporter = Reporter()
    text = _read(path, None, reporter)
    reporter.check()
    return load_text(text, path, model)


def load_text(text: str, path: str, model: str | None = None) -> ir.Model:
    """Like ``load`` for a text already in memory; imports are read relative to ``path``."""
    files = _Files()
    files.add(path, text)
    reporter = Reporter()
    root = dsl.parse_into(text, path, reporter)
    if root is None or not _read_imports(root, files, reporter):
        raise _with_sources(BgcError(reporter.diagnostics), files)  # syntax errors or missing files
    files.parsed[path] = root
    try:
        flat = elaborate(root, files.models(reporter), files.sources(), model)
    except BgcError as error:
        raise _with_sources(BgcError([*reporter.diagnostics, *error.diagnostics]), files) from None
    if reporter.failed:
        raise _with_sources(BgcError(reporter.diagnostics), files)
    return flat


class BgcSourceError(BgcError):
    """A ``BgcError`` that also carries the texts of the files it refers to, for rendering."""

    def __init__(self, diagnostics: Iterable[Diagnostic], sources: dict[str, str]):
        super().__init__(diagnostics)
        self.sources = sources


def _with_sources(error: BgcError, files: _Files) -> BgcSourceError:
    return BgcSourceError(error.diagnostics, dict(files.texts))


# ---- files and imports ----------------------------------------------------------------------


@dataclass
class _Files:
    texts: dict[str, str] = field(default_factory=dict)
    parsed: dict[str, ir.SourceFile] = field(default_factory=dict)

    def add(self, path: str, text: str) -> None:
        self.texts[path] = text

    def known(self, path: str) -> bool:
        """Whether ``path`` names a file already read (``./a.bg`` and ``a.bg`` are the same file)."""
        return any(os.path.normpath(p) == os.path.normpath(path) for p in self.texts)

    def sources(self) -> tuple[tuple[str, str], ...]:
        return tuple(sorted(self.texts.items()))

    def models(self, reporter: Reporter) -> dict[str, ir.ModelDef]:
        table: dict[str, ir.ModelDef] = {}
        for source in self.parsed.values():
            for definition in source.models:
                first = table.get(definition.name)
                if first is not None:
                    reporter.error(f"duplicate model name '{definition.name}'", definition.name_span,
                                   Note("first defined here", first.name_span))
                    continue
                table[definition.name] = definition
        return table


def _read(path: str, span: Span | None, reporter: Reporter, *notes: Note) -> str:
    """The text of ``path``; a missing or unreadable file is reported at ``span`` (the import)."""
    try:
        with open(path, "rb") as handle:
            data = handle.read()
    except FileNotFoundError:
        reporter.error(f"cannot find file '{path}'", span, *notes)
        return ""
    except OSError as error:
        reason = (error.strerror or "unreadable").lower()
        reporter.error(f"cannot read file '{path}': {reason}", span)
        return ""
    try:
        return data.decode("utf-8").replace("\r\n", "\n").replace("\r", "\n")  # as text mode reads it
    except UnicodeDecodeError as error:
        line = data.count(b"\n", 0, error.start) + 1
        column = error.start - (data.rfind(b"\n", 0, error.start) + 1) + 1
        imported = (Note("imported here", span),) if span is not None else ()
        reporter.error(f"the file is not UTF-8 text: byte 0x{data[error.start]:02x} cannot be read",
                       Span.point(path, line, column), *imported)
        return ""


def _read_imports(source: ir.SourceFile, files: _Files, reporter: Reporter) -> bool:
    """Read and parse every file ``source`` imports, recursively; False if one is missing or broken."""
    complete = True
    for imported in source.imports:
        path = os.path.normpath(os.path.join(os.path.dirname(source.path), imported.path))
        if files.known(path):
            continue
        before = len(reporter.diagnostics)
        text = _read(path, imported.span, reporter,
                     Note("an import is read relative to the folder of the file that imports it"))
        if len(reporter.diagnostics) > before:
            complete = False
            continue
        files.add(path, text)
        parsed = dsl.parse_into(text, path, reporter)
        if parsed is None:
            complete = False
            continue
        files.parsed[path] = parsed
        complete = _read_imports(parsed, files, reporter) and complete
    return complete


# ---- elaboration ----------------------------------------------------------------------------


def elaborate(root: ir.SourceFile, definitions: dict[str, ir.ModelDef],
              sources: tuple[tuple[str, str], ...], model: str | None = None) -> ir.Model:
    """Check the definitions reachable from the chosen model, then flatten it."""
    reporter = Reporter()
    chosen = _choose_model(root, definitions, model, reporter)
    reporter.check()
    reachable = _reachable(chosen, definitions, reporter)
    reporter.check()
    for definition in reachable:
        _DefinitionChecker(definition, definitions, reporter).run()
    flat = _Flattener(definitions)
    flat.instantiate(chosen, "", {}, chosen.span)
    if reporter.failed:
        # Name errors found: still report the bond-structure errors that cannot follow from them.
        _check_structure(flat, reporter, complete=False)
        reporter.check()
    return _finish(chosen, root.path, flat, sources)


def _choose_model(root: ir.SourceFile, definitions: dict[str, ir.ModelDef], name: str | None,
                  reporter: Reporter) -> ir.ModelDef:
    if name is not None:
        if name not in definitions:
            reporter.error(f"no model named '{name}'", None,
                           Note("models: " + ", ".join(sorted(definitions)) if definitions else "no models"))
            return None  # type: ignore[return-value]
        return definitions[name]
    if not root.models:
        reporter.error("file defines no model", Span.point(root.path, 1, 1),
                       Note("a model is written 'model name ... end'"))
        return None  # type: ignore[return-value]
    return root.models[-1]


def _instances(definition: ir.ModelDef, definitions: dict[str, ir.ModelDef]) -> list[ir.ElementDecl]:
    return [e for e in definition.elements if e.kind in definitions]


def _reachable(chosen: ir.ModelDef, definitions: dict[str, ir.ModelDef], reporter: Reporter) -> list[ir.ModelDef]:
    """Definitions used by ``chosen`` (itself first); a submodel that contains itself is an error."""
    order: list[ir.ModelDef] = []
    done: set[str] = set()

    def visit(definition: ir.ModelDef, stack: list[str], via: list[ir.ElementDecl]) -> None:
        if definition.name in done:
            return
        stack.append(definition.name)
        for instance in _instances(definition, definitions):
            if instance.kind in stack:
                _report_recursion(stack[stack.index(instance.kind):], via[stack.index(instance.kind):],
                                  instance, reporter)
                continue
            visit(definitions[instance.kind], stack, via + [instance])
        stack.pop()
        done.add(definition.name)
        order.append(definition)

    visit(chosen, [], [])
    return order[::-1]


def _report_recursion(models: list[str], via: list[ir.ElementDecl], instance: ir.ElementDecl,
                      reporter: Reporter) -> None:
    """``models[0]`` contains ``models[1]`` (through ``via[0]``) ... and the last contains the first."""
    current = models[-1]
    cycle = [current, *models[:-1], current] if len(models) > 1 else [current, current]
    notes = [Note(f"model '{outer}' contains an instance of '{inner}' here", step.kind_span)
             for outer, inner, step in zip(models, models[1:], via, strict=False)]
    reporter.error(f"recursive submodel: model '{current}' contains itself ({' -> '.join(cycle)})",
                   instance.kind_span, *notes)


# ---- checks of one definition ---------------------------------------------------------------


@dataclass(frozen=True)
class _Declared:
    """What a local name of a definition stands for."""

    category: str  # parameter, input, signal, state, mode, output, element, instance
    span: Span
    kind: K | None = None
    element: ir.ElementDecl | None = None


def own_variables(kind: K, ports: int, dimension: int = 1) -> tuple[str, ...]:
    """Names of the port variables an element exposes (``C1.q``; ``crystal.e2`` of a 2-port field;
    ``body.f_2``, the second component of a multibond element's flow)."""
    base = ir.PORT_VARIABLES.get(kind)
    if kind.is_two_port:
        return ("e1", "f1", "e2", "f2")
    if ports > 1 and base is not None:
        return tuple(f"{v}{i}" for i in range(1, ports + 1) for v in base)
    if dimension > 1 and base is not None:
        return tuple(f"{v}_{k}" for v in base for k in range(1, dimension + 1))
    return base or ()


def _field_relations(kind: K, ports: int) -> tuple[str, ...]:
    """Relation variables a multiport field accepts: the matrix parameter or per-port laws."""
    names = RELATIONS[kind]
    return (names[0],) + tuple(f"{v}{i}" for v in names[1:] for i in range(1, ports + 1))


def _suggest(name: str, candidates: Iterable[str]) -> tuple[Note, ...]:
    """'did you mean ...?' for the closest candidate: the same name in other case, else a near miss."""
    names = sorted(set(candidates))
    same = [c for c in names if c.lower() == name.lower()]
    close = same or difflib.get_close_matches(name, names, n=1, cutoff=0.6)
    return (Note(f"did you mean '{close[0]}'?"),) if close else ()


class _DefinitionChecker:
    """Validates one model definition in its own scope; reports, never raises."""

    def __init__(self, definition: ir.ModelDef, definitions: dict[str, ir.ModelDef], reporter: Reporter):
        self.d = definition
        self.definitions = definitions
        self.reporter = reporter
        self.names: dict[str, _Declared] = {}
        self.shadowed: dict[str, list[_Declared]] = {}  # later declarations of a duplicate name

    def run(self) -> None:
        self._declare_all()
        for element in self.d.elements:
            self._check_element(element)
        self._check_parameters()
        for s in self.d.signals:
            self._check_expr(s.expr)
        for s in self.d.states:
            self._check_expr(s.derivative)
        for i in self.d.inputs:
            if i.default is not None:
                self._check_expr(i.default)
        for m in self.d.modes:
            self._check_constant(m.initial, f"the initial value of mode '{m.name}'")
        for o in self.d.outputs:
            self._check_expr(o.expr)
        for init in self.d.inits:
            self._check_state_target(init.target, "init")
            self._check_expr(init.expr)
        for event in self.d.events:
            self._check_event(event)
        for bond in self.d.bonds:
            for end in (bond.tail, bond.head):
                self._check_endpoint(end)
        for port in self.d.ports:
            self._check_endpoint(port.target, allow_instance_port=True)

    # -- names --
    def _declare(self, name: str, declared: _Declared) -> None:
        first = self.names.get(name)
        if first is not None:
            self.reporter.error(f"duplicate name '{name}'", declared.span,
                                Note(f"'{name}' was first declared here as {_article(first.category)}", first.span))
            self.shadowed.setdefault(name, []).append(declared)
            return
        self.names[name] = declared

    def _declare_all(self) -> None:
        for p in self.d.parameters:
            self._declare(p.name, _Declared("parameter", p.span))
        for i in self.d.inputs:
            self._declare(i.name, _Declared("input", i.span))
        for s in self.d.signals:
            self._declare(s.name, _Declared("signal", s.span))
        for s in self.d.states:
            self._declare(s.name, _Declared("state", s.span))
        for m in self.d.modes:
            self._declare(m.name, _Declared("mode", m.span))
        for o in self.d.outputs:
            self._declare(o.name, _Declared("output", o.span))
        for e in self.d.elements:
            self._declare_element(e)
        ports: dict[str, ir.PortDecl] = {}
        for port in self.d.ports:
            if port.name in ports:
                self.reporter.error(f"duplicate port '{port.name}'", port.span,
                                    Note("first declared here", ports[port.name].span))
            ports[port.name] = port

    def _declare_element(self, e: ir.ElementDecl) -> None:
        if e.kind in self.definitions:
            self._declare(e.name, _Declared("instance", e.name_span, element=e))
            return
        kind = _kind(e.kind)
        if kind is None:
            others = sorted(n for n in self.definitions if n != self.d.name)
            self.reporter.error(
                f"unknown element kind '{e.kind}'", e.kind_span,
                *_suggest(e.kind, [k.value for k in K] + others + list(_STATEMENT_WORDS)),
                Note("kinds: " + ", ".join(k.value for k in K) + (
                    "; or a model name: " + ", ".join(others) if others else "")))
        self._declare(e.name, _Declared("element", e.name_span, kind=kind, element=e))

    # -- elements --
    def _check_element(self, e: ir.ElementDecl) -> None:
        if e.kind in self.definitions:
            self._check_instance(e)
            return
        kind = _kind(e.kind)
        if kind is None:  # reported; still check the names its value uses, but not its own port variables
            for expr in [e.principal] * (e.principal is not None) + [r.expr for r in e.relations]:
                self._check_expr(expr, own=_ANY_PORT_VARIABLE)
            return
        if e.ports > 1 and not kind.is_field_capable:
            self.reporter.error(f"{_article(_KIND_WORDS[kind])} cannot have {e.ports} ports; only C, I and R "
                                f"elements can be multiport fields", e.kind_span)
            return
        allowed = _field_relations(kind, e.ports) if e.ports > 1 else RELATIONS[kind]
        relations = self._element_relations(e, kind, allowed)
        if relations is None:
            return
        own = set(own_variables(kind, e.ports, e.dimension))
        for relation in relations:
            self._check_expr(relation.expr, own=own, element_name=e.name)
            if kind in _UNMODULATED:
                self._check_unmodulated(kind, e, relation)
            self._check_matrix(kind, e, relation)
        self._check_relation_set(kind, e, relations)

    def _element_relations(self, e: ir.ElementDecl, kind: K, allowed: tuple[str, ...]) -> list[ir.Relation] | None:
        if not allowed:
            if e.principal is not None or e.relations:
                given = e.principal.span if e.principal is not None else e.relations[0].span
                self.reporter.error(f"{_article(_KIND_WORDS[kind])} takes no value or relation", given,
                                    Note(f"write just '{e.kind} {e.name}'"))
            return None
        relations = list(e.relations)
        if e.principal is not None:
            relations.insert(0, ir.Relation(allowed[0], e.principal, e.principal.span))
        seen: set[str] = set()
        for relation in relations:
            if relation.variable not in allowed:
                self.reporter.error(
                    f"{describe(kind, e.name)} has no relation for '{relation.variable}'", relation.span,
                    Note("it accepts: " + ", ".join(allowed)))
            elif relation.variable in seen:
                self.reporter.error(f"'{relation.variable}' of {describe(kind, e.name)} is given twice", relation.span)
            seen.add(relation.variable)
        return relations

    def _check_relation_set(self, kind: K, e: ir.ElementDecl, relations: list[ir.Relation]) -> None:
        given = [r.variable for r in relations]
        if not given and kind is not K.SS:
            principal, *laws = RELATIONS[kind]
            example = f" or a relation such as '{e.kind} {e.name}: {laws[0]} = ...'" if laws else ""
            self.reporter.error(f"{describe(kind, e.name)} needs a value: write '{e.kind} {e.name} = ...' "
                                f"(its {_PRINCIPAL_WORDS[principal]}){example}", e.name_span)
        elif e.ports == 1 and len(set(given)) > 1:
            self.reporter.error(f"{describe(kind, e.name)} has more than one constitutive relation "
                                f"({', '.join(given)}); give exactly one", e.name_span)
        elif e.ports > 1 and kind.is_field_capable and RELATIONS[kind][0] not in given:
            families = {v.rstrip("0123456789") for v in given}
            missing = [f"{v}{i}" for v in sorted(families) for i in range(1, e.ports + 1)
                       if f"{v}{i}" not in given]
            if len(families) > 1:
                self.reporter.error(f"{describe(kind, e.name)} mixes relations for "
                                    f"{' and '.join(sorted(families))}; use one kind for all ports", e.name_span)
            elif missing:
                self.reporter.error(f"{describe(kind, e.name)} lacks the relation for {', '.join(missing)}",
                                    e.name_span)

    def _check_unmodulated(self, kind: K, e: ir.ElementDecl, relation: ir.Relation) -> None:
        for ref in relation.expr.refs:
            declared = self.names.get(ref.name.split(".")[0])
            if declared is not None and declared.category not in ("parameter", "input"):
                what = {"element": "port variable", "instance": "a value of instance"}.get(declared.category,
                                                                                          declared.category)
                self.reporter.error(
                    f"{describe(kind, e.name)} depends on {what} '{ref.name}'", ref.span,
                    Note(f"use {_UNMODULATED[kind]} for a modulated {_KIND_WORDS[kind]}"))
                return

    def _check_matrix(self, kind: K, e: ir.ElementDecl, relation: ir.Relation) -> None:
        value = relation.expr.value
        if not isinstance(value, sympy.MatrixBase):
            return
        size = e.dimension if e.ports == 1 else e.ports
        if kind in (K.SE, K.SF, K.MSE, K.MSF) and value.shape in ((size, 1), (1, size)):
            return  # a multibond source: one value per component
        if kind in (K.TF, K.MTF) and relation.variable == "m":
            return  # an r x c modulus joins a c-dimensional port 1 to an r-dimensional port 2
        if kind not in (K.C, K.I, K.R, K.TF, K.MTF, K.GY, K.MGY) or relation.variable not in RELATIONS[kind][:1]:
            self.reporter.error(f"'{relation.variable}' of {describe(kind, e.name)} cannot be a matrix",
                                relation.expr.span)
        elif value.shape != (size, size):
            rows, cols = value.shape
            has = f"{size} ports" if e.ports > 1 else f"dimension {size}"
            self.reporter.error(f"'{relation.variable}' of {describe(kind, e.name)} is a {rows}x{cols} matrix, "
                                f"but the element has {has}, so it needs a {size}x{size} matrix",
                                relation.expr.span)

    def _check_instance(self, e: ir.ElementDecl) -> None:
        child = self.definitions[e.kind]
        if e.principal is not None:
            self.reporter.error(f"an instance of model '{child.name}' takes no value; set its parameters "
                                f"with '{e.kind} {e.name}: name = value'", e.principal.span)
        settable = {p.name for p in child.parameters} | {i.name for i in child.inputs}
        seen: set[str] = set()
        for relation in e.relations:
            if relation.variable not in settable:
                self.reporter.error(f"model '{child.name}' has no parameter or input '{relation.variable}'",
                                    relation.span, *_suggest(relation.variable, settable))
            elif relation.variable in seen:
                self.reporter.error(f"'{relation.variable}' of '{e.name}' is set twice", relation.span)
            seen.add(relation.variable)
            is_parameter = any(p.name == relation.variable for p in child.parameters)
            if is_parameter:
                self._check_constant(relation.expr, f"parameter '{relation.variable}' of '{e.name}'")
            else:
                self._check_expr(relation.expr)
        for i in child.inputs:
            if i.default is None and i.name not in seen:
                self.reporter.error(f"input '{i.name}' of model '{child.name}' is not set by instance '{e.name}'",
                                    e.name_span, Note(f"write '{e.kind} {e.name}: {i.name} = ...'", i.span))

    # -- parameters --
    def _check_parameters(self) -> None:
        graph: dict[str, list[ir.Ref]] = {}
        for p in self.d.parameters:
            self._check_constant(p.expr, f"parameter '{p.name}'")
            graph[p.name] = [r for r in p.expr.refs if r.name in {q.name for q in self.d.parameters}]
        for cycle in _cycles(graph):
            first = next(p for p in self.d.parameters if p.name == cycle[0])
            links = list(zip(cycle, cycle[1:] + cycle[:1], strict=True))[1:]
            notes = [Note(f"'{a}' uses '{b}'", next(r.span for r in graph[a] if r.name == b)) for a, b in links]
            self.reporter.error("circular parameter definition: " + " -> ".join(cycle + [cycle[0]]), first.span,
                                *notes)

    def _check_constant(self, expr: ir.Expr, what: str) -> None:
        self._check_expr(expr)
        for ref in expr.refs:
            declared = self.names.get(ref.name)
            if declared is not None and declared.category != "parameter":
                self.reporter.error(f"{what} must be constant, but depends on {declared.category} '{ref.name}'",
                                    ref.span, Note("a constant may only use parameters"))
            elif "." in ref.name:
                head = self.names.get(ref.name.split(".")[0])
                kind = "port variable " if head is not None and head.category == "element" else ""
                self.reporter.error(f"{what} must be constant, but depends on {kind}'{ref.name}'", ref.span,
                                    Note("a constant may only use parameters"))
        if expr.value.has(TIME_SYMBOL):
            self.reporter.error(f"{what} must be constant, but depends on the time 't'", expr.span)

    # -- references --
    def _check_expr(self, expr: ir.Expr, own=None, element_name: str = "") -> None:
        for ref in expr.refs:
            if own and ref.name in own:
                continue
            self._resolve(ref)

    def _resolve(self, ref: ir.Ref) -> _Declared | None:
        """Check that ``ref`` names something; report it otherwise."""
        head, _, rest = ref.name.partition(".")
        declared = self.names.get(head)
        if declared is None:
            self.reporter.error(f"undefined name '{head}'", _head_span(ref, head),
                                *_suggest(head, list(self.names)))
            return None
        if not rest:
            if declared.category in ("element", "instance"):
                element = declared.element
                variables = own_variables(declared.kind, element.ports, element.dimension) if declared.kind else ()
                hint = f"; use a port variable such as '{head}.{variables[0]}'" if variables else ""
                self.reporter.error(f"'{head}' is {_article(declared.category)}, not a value{hint}", ref.span)
            return declared
        if declared.category == "instance":
            return self._resolve_in_instance(ref, declared, rest)
        if declared.category != "element" or declared.kind is None:
            if declared.category != "element":
                self.reporter.error(f"{declared.category} '{head}' has no part '{rest}'", ref.span)
            return declared
        variables = own_variables(declared.kind, declared.element.ports, declared.element.dimension)
        if rest not in variables:
            message = f"{describe(declared.kind, head)} has no port variable '{rest}'"
            note = Note("it has: " + ", ".join(variables)) if variables else Note("it has no port variables")
            self.reporter.error(message, ref.span, note)
        return declared

    def _resolve_in_instance(self, ref: ir.Ref, declared: _Declared, rest: str) -> _Declared | None:
        child = self.definitions[declared.element.kind]
        checker = _DefinitionChecker(child, self.definitions, Reporter())
        checker._declare_all()  # its own errors are reported where the child is checked
        checker.reporter = Reporter()
        part = rest.split(".")[0]
        if part not in checker.names:
            self.reporter.error(f"instance '{declared.element.name}' of model '{child.name}' has nothing named "
                                f"'{part}'", ref.span, *_suggest(part, checker.names))
            return None
        sub = ir.Ref(rest, ref.span)
        found = checker._resolve(sub)
        for diagnostic in checker.reporter.diagnostics:
            self.reporter.error(f"in instance '{declared.element.name}' of model '{child.name}': "
                                f"{diagnostic.message}", ref.span, *diagnostic.notes)
        return found

    def _check_state_target(self, target: ir.Ref, what: str) -> None:
        declared = self._resolve(target)
        if declared is None:
            return
        head, _, rest = target.name.partition(".")
        if declared.category == "state" and not rest:
            return
        if declared.category == "element" and declared.kind in (K.C, K.I) and rest[:1] in ("q", "p"):
            return
        if declared.category == "instance":
            return
        found = f"{declared.category} '{target.name}'" if not rest else f"'{target.name}'"
        self.reporter.error(f"'{what}' can only set a state (a 'der' state, the q of a C element or the p of an "
                            f"I element), not {found}", target.span)

    def _check_event(self, event: ir.Event) -> None:
        self._check_expr(event.expr)
        if event.guard is not None:
            self._check_expr(event.guard)
        for action in event.actions:
            self._check_expr(action.expr)
            if action.reinit:
                self._check_state_target(action.target, "reinit")
                continue
            declared = self._resolve(action.target)
            if declared is not None and declared.category != "mode":
                self.reporter.error(f"an event can only set a mode, not {declared.category} '{action.target.name}'",
                                    action.target.span,
                                    Note("declare it with 'mode name = value', or use 'reinit' for a state"))

    def _check_endpoint(self, end: ir.Endpoint, allow_instance_port: bool = False) -> None:
        declared = self.names.get(end.node)
        if declared is not None and declared.category not in ("element", "instance"):
            nodes_of_name = [d for d in self.shadowed.get(end.node, []) if d.category in ("element", "instance")]
            declared = nodes_of_name[0] if nodes_of_name else declared  # the duplicate is reported already
        nodes = sorted(n for n, d in self.names.items() if d.category in ("element", "instance"))
        if declared is None or declared.category not in ("element", "instance"):
            what = "bond to undefined node" if not allow_instance_port else "port bound to undefined node"
            self.reporter.error(f"{what} '{end.node}'", _node_span(end),
                                *_suggest(end.node, nodes),
                                Note(f"nodes defined in model '{self.d.name}': " + ", ".join(nodes)))
            return
        if declared.category == "instance":
            child = self.definitions[declared.element.kind]
            names = list(dict.fromkeys(p.name for p in child.ports))
            if end.port is None or end.port not in names:
                listed = ", ".join(f"{end.node}.{n}" for n in names) or "it has none"
                problem = "must name one of its ports" if end.port is None else f"has no port '{end.port}'"
                self.reporter.error(f"instance '{end.node}' of model '{child.name}' {problem}", end.span,
                                    Note(f"ports: {listed}"))
            return
        kind = declared.kind
        if kind is None or end.port is None:
            return
        ports = 2 if kind.is_two_port else declared.element.ports
        if not (end.port.isdigit() and 1 <= int(end.port) <= ports) or ports == 1:
            self.reporter.error(f"{describe(kind, end.node)} has no port '{end.port}'", end.span,
                                Note(f"its ports are {', '.join(str(i) for i in range(1, ports + 1))}"
                                     if ports > 1 else "it is a one-port: bond it by name alone"))


class _AnyPortVariable:
    """The own port variables of an element of unknown kind: any e, f, q, p, e1, f_2, ..."""

    def __contains__(self, name: str) -> bool:
        return re.fullmatch(r"[efqp]\d*(_\d+)?", name) is not None

    def __bool__(self) -> bool:
        return True


_ANY_PORT_VARIABLE = _AnyPortVariable()


def _article(word: str) -> str:
    return ("an " if word[0] in "aeiou" else "a ") + word


def _head_span(ref: ir.Ref, head: str) -> Span:
    s = ref.span
    return Span(s.path, s.line, s.column, s.line, s.column + len(head)) if s.line == s.end_line else s


def _node_span(end: ir.Endpoint) -> Span:
    s = end.span
    return Span(s.path, s.line, s.column, s.line, s.column + len(end.node))


def _kind(text: str) -> K | None:
    try:
        return K(text)
    except ValueError:
        return None


def _cycles(graph: dict[str, list[ir.Ref]]) -> list[list[str]]:
    """Each cycle met by a depth-first search, once, starting at the name where it was entered."""
    return _dependency_order({name: [r.name for r in refs] for name, refs in graph.items()})[1]


def _dependency_order(graph: dict[str, list[str]]) -> tuple[list[str], list[list[str]]]:
    """The names of ``graph``, each after the names it uses; and the cycles that prevent that.

    An iterative depth-first search, so that a chain of thousands of parameters is no problem.
    """
    order: list[str] = []
    cycles: list[list[str]] = []
    state: dict[str, int] = {}  # 1: on the current path, 2: done
    uses = {name: list(dict.fromkeys(used)) for name, used in graph.items()}
    for root in graph:
        if root in state:
            continue
        path, pending = [root], [iter(uses[root])]
        state[root] = 1
        while pending:
            used = next(pending[-1], None)
            if used is None:
                done = path.pop()
                pending.pop()
                state[done] = 2
                order.append(done)
            elif state.get(used) == 1:
                cycles.append(path[path.index(used):])
            elif used not in state and used in uses:
                state[used] = 1
                path.append(used)
                pending.append(iter(uses[used]))
    return order, cycles


# ---- flattening -----------------------------------------------------------------------------


@dataclass
class _RawBond:
    name: str
    tail: tuple[str, str | None]
    head: tuple[str, str | None]
    stroke: ir.Stroke | None
    dimension: int
    span: Span
    end_spans: tuple[Span, Span]  # where the tail and the head are written


class _Flattener:
    """Instantiates a checked definition and its submodels into flat lists of qualified records."""

    def __init__(self, definitions: dict[str, ir.ModelDef]):
        self.definitions = definitions
        self.parameters: list[ir.Parameter] = []
        self.inputs: list[ir.Input] = []
        self.elements: list[ir.Element] = []
        self.bonds: list[_RawBond] = []
        self.signals: list[ir.Signal] = []
        self.states: list[ir.StateDecl] = []
        self.inits: list[ir.Init] = []
        self.modes: list[ir.Mode] = []
        self.events: list[ir.Event] = []
        self.outputs: list[ir.Output] = []
        self.ports: dict[str, tuple[str, str | None]] = {}  # "inst.port" -> flat endpoint
        self.name_spans: dict[str, Span] = {}  # flat element name -> where its name is declared

    def instantiate(self, d: ir.ModelDef, prefix: str, overrides: dict[str, ir.Expr], span: Span) -> None:
        scope = _Scope(d, prefix, self.definitions)
        is_root = prefix == ""
        for p in d.parameters:
            expr = overrides.get(p.name) or scope.expr(p.expr)
            self.parameters.append(replace(p, name=prefix + p.name, expr=expr))
        for i in d.inputs:
            value = overrides.get(i.name) or (scope.expr(i.default) if i.default is not None else None)
            if is_root:
                self.inputs.append(replace(i, name=i.name, default=value))
            else:
                self.signals.append(ir.Signal(prefix + i.name, value, i.unit, i.description, i.span))
        for e in d.elements:
            if e.kind in self.definitions:
                child_overrides = {r.variable: scope.expr(r.expr) for r in e.relations}
                self.instantiate(self.definitions[e.kind], f"{prefix}{e.name}.", child_overrides, e.span)
            elif _kind(e.kind) is not None:  # unknown kinds are reported by the checker
                self.elements.append(self._element(e, scope))
                self.name_spans.setdefault(scope.prefix + e.name, e.name_span)
        for k, b in enumerate(d.bonds, start=1):
            name = prefix + (b.name or f"b{k}")
            self.bonds.append(_RawBond(name, scope.endpoint(b.tail, self.ports), scope.endpoint(b.head, self.ports),
                                       b.fixed_stroke, b.dimension, b.span, (b.tail.span, b.head.span)))
        for port in d.ports:  # the first of duplicate ports counts (the duplicate is reported)
            self.ports.setdefault(prefix + port.name, scope.endpoint(port.target, self.ports))
        self.signals += [replace(s, name=prefix + s.name, expr=scope.expr(s.expr)) for s in d.signals]
        self.states += [replace(s, name=prefix + s.name, derivative=scope.expr(s.derivative)) for s in d.states]
        self.inits += [replace(i, target=scope.ref(i.target), expr=scope.expr(i.expr)) for i in d.inits]
        self.modes += [replace(m, name=prefix + m.name, initial=scope.expr(m.initial)) for m in d.modes]
        self.outputs += [replace(o, name=prefix + o.name, expr=scope.expr(o.expr)) for o in d.outputs]
        for ev in d.events:
            actions = tuple(replace(a, target=scope.ref(a.target), expr=scope.expr(a.expr)) for a in ev.actions)
            guard = scope.expr(ev.guard) if ev.guard is not None else None
            self.events.append(replace(ev, expr=scope.expr(ev.expr), guard=guard, actions=actions))

    def _element(self, e: ir.ElementDecl, scope: _Scope) -> ir.Element:
        kind = K(e.kind)
        relations = list(e.relations)
        if e.principal is not None and RELATIONS[kind]:
            variable = _field_relations(kind, e.ports)[0] if e.ports > 1 else RELATIONS[kind][0]
            relations.insert(0, ir.Relation(variable, e.principal, e.principal.span))
        own = set(own_variables(kind, e.ports, e.dimension))
        flat = tuple(replace(r, expr=scope.expr(r.expr, own=own, element=e.name)) for r in relations)
        return ir.Element(scope.prefix + e.name, kind, e.dimension, e.ports, flat, e.span)


class _Scope:
    """Maps the local names of one instance of a definition to flat, qualified names."""

    def __init__(self, d: ir.ModelDef, prefix: str, definitions: dict[str, ir.ModelDef]):
        self.d = d
        self.prefix = prefix
        self.definitions = definitions

    def name(self, local: str, own: set[str] | None = None, element: str = "") -> str:
        if own and local in own:
            return f"{self.prefix}{element}.{local}"
        return self.prefix + local

    def ref(self, ref: ir.Ref) -> ir.Ref:
        return ir.Ref(self.name(ref.name), ref.span)

    def expr(self, expr: ir.Expr, own: set[str] | None = None, element: str = "") -> ir.Expr:
        mapping = {}
        refs = []
        for ref in expr.refs:
            flat = self.name(ref.name, own, element)
            mapping[symbol(ref.name)] = symbol(flat)
            refs.append(ir.Ref(flat, ref.span))
        value = expr.value.xreplace(mapping) if mapping else expr.value
        return ir.Expr(value, tuple(refs), expr.span)

    def endpoint(self, end: ir.Endpoint, ports: dict[str, tuple[str, str | None]]) -> tuple[str, str | None]:
        node = self.prefix + end.node
        instance = next((e for e in self.d.elements if e.name == end.node and e.kind in self.definitions), None)
        if instance is not None:
            return ports.get(f"{node}.{end.port}", (node, end.port))
        return node, end.port


# ---- the flat bond graph --------------------------------------------------------------------


def _finish(chosen: ir.ModelDef, path: str, flat: _Flattener, sources) -> ir.Model:
    reporter = Reporter()
    bonds = _check_structure(flat, reporter, complete=True)
    parameters = _evaluate_parameters(flat.parameters, reporter)
    reporter.check()
    return ir.Model(
        name=chosen.name, description=chosen.description, path=path,
        parameters=tuple(parameters), inputs=tuple(flat.inputs), elements=tuple(flat.elements),
        bonds=tuple(bonds), signals=tuple(flat.signals), states=tuple(flat.states), inits=tuple(flat.inits),
        modes=tuple(flat.modes), events=tuple(flat.events), outputs=tuple(flat.outputs), sources=sources)


def _check_structure(flat: _Flattener, reporter: Reporter, complete: bool) -> list[ir.Bond]:
    """Ports of every bond end, then the bonds of every element.

    With ``complete`` false (the model has name errors) only the errors that a misspelt name cannot
    cause are reported: too many bonds, a port bonded twice, mismatched dimensions.
    """
    elements = {e.name: e for e in flat.elements}
    bonds = _assign_ports(flat.bonds, elements, reporter)
    counts: dict[str, int] = {}
    for e in flat.elements:
        counts[e.name] = counts.get(e.name, 0) + 1
    for element in elements.values():
        if counts[element.name] == 1:
            span = flat.name_spans.get(element.name, element.span)
            _check_bonds_of(element, span, bonds, flat.bonds, reporter, complete)
    return bonds


def _assign_ports(raw: list[_RawBond], elements: dict[str, ir.Element], reporter: Reporter) -> list[ir.Bond]:
    """Give every bond end a port: explicit, else by power direction for two-ports, else in order."""
    chosen: dict[tuple[int, int], str] = {}  # (bond index, 0 tail / 1 head) -> port
    by_node: dict[str, list[tuple[int, int]]] = {}
    for index, bond in enumerate(raw):
        for side, (node, port) in enumerate((bond.tail, bond.head)):
            by_node.setdefault(node, []).append((index, side))
            if port is not None:
                chosen[(index, side)] = port
    for node, ends in by_node.items():
        element = elements.get(node)
        if element is None:
            continue
        if element.kind.is_two_port:
            _two_port_ports(element, ends, raw, chosen, reporter)
        elif element.ports > 1:
            taken = {chosen[e] for e in ends if e in chosen}
            free = (str(i) for i in range(1, element.ports + 1) if str(i) not in taken)
            for end in ends:
                if end not in chosen:
                    chosen[end] = next(free, str(element.ports + 1))
        else:
            for end in ends:
                chosen.setdefault(end, "")
    return [ir.Bond(b.name, b.tail[0], chosen.get((i, 0), ""), b.head[0], chosen.get((i, 1), ""),
                    b.stroke, b.dimension, b.span) for i, b in enumerate(raw)]


def _two_port_ports(element: ir.Element, ends: list[tuple[int, int]], raw: list[_RawBond],
                    chosen: dict[tuple[int, int], str], reporter: Reporter) -> None:
    """Port 1 of a two-port is where power flows in (the bond's head), port 2 where it flows out."""
    free = [e for e in ends if e not in chosen]
    taken = {chosen[e] for e in ends if e in chosen}
    if len(free) == 1 and len(taken) == 1:
        chosen[free[0]] = "2" if taken == {"1"} else "1"
        return
    if len(free) == 2 and not taken and free[0][1] == free[1][1]:
        direction = "into" if free[0][1] == 1 else "out of"
        (first, first_side), (second, second_side) = free
        reporter.error(f"cannot tell port 1 from port 2 of {describe(element.kind, element.name)}: "
                       f"both bonds point {direction} it", raw[second].end_spans[second_side],
                       Note("the other bond", raw[first].end_spans[first_side]),
                       Note(f"name the ports in the bonds: {element.name}.1 and {element.name}.2"))
        chosen[free[0]], chosen[free[1]] = "1", "2"  # reported once; no second error about the ports
        return
    for end in free:
        chosen[end] = "1" if end[1] == 1 else "2"


def _check_bonds_of(element: ir.Element, span: Span, bonds: list[ir.Bond], raw: list[_RawBond],
                    reporter: Reporter, complete: bool) -> None:
    """One bond per one-port, two per two-port, n per n-port field; each port once; same dimension."""
    attached = [(bond, side, port) for bond in bonds
                for side, (node, port) in enumerate(((bond.tail, bond.tail_port), (bond.head, bond.head_port)))
                if node == element.name]
    where = {id(bond): r for bond, r in zip(bonds, raw, strict=True)}
    what = describe(element.kind, element.name)
    if not attached:
        if complete:
            reporter.error(f"{what} is not bonded to anything", span)
        return
    expected = 2 if element.kind.is_two_port else (element.ports if element.kind in _ONE_PORTS else None)
    if expected is not None and (len(attached) > expected or (complete and len(attached) < expected)):
        needed = "exactly one bond" if expected == 1 else f"exactly {expected} bonds"
        holder = ("a two-port" if element.kind.is_two_port else
                  f"a {element.ports}-port field" if element.ports > 1 else "a one-port")
        notes = [Note(f"bond '{bond.name}'", where[id(bond)].end_spans[side]) for bond, side, _ in attached]
        count = "1 bond" if len(attached) == 1 else f"{len(attached)} bonds"
        reporter.error(f"{what} has {count}; {holder} has {needed}", span, *notes)
        return
    seen: dict[str, tuple[ir.Bond, int]] = {}
    for bond, side, port in attached:
        if port and port in seen:
            first, first_side = seen[port]
            reporter.error(f"port {port} of {what} is bonded twice", where[id(bond)].end_spans[side],
                           Note("first bonded here", where[id(first)].end_spans[first_side]))
        seen.setdefault(port, (bond, side))
    for bond, side, port in attached:
        if bond.dimension != _port_dimension(element, port):
            reporter.error(f"bond '{bond.name}' has dimension {bond.dimension} but {what} has dimension "
                           f"{_port_dimension(element, port)}" + (f" at port {port}" if port else ""),
                           where[id(bond)].end_spans[side],
                           Note("write 'bond[n] ...' and 'KIND[n] name' with the same n"))


def _port_dimension(element: ir.Element, port: str) -> int:
    """The dimension a bond at ``port`` must have: a transformer's matrix modulus decides."""
    modulus = element.relation("m") if element.kind in (K.TF, K.MTF) else None
    if modulus is not None and isinstance(modulus.expr.value, sympy.MatrixBase):
        rows, cols = modulus.expr.value.shape
        return cols if port == "1" else rows
    return element.dimension


def _evaluate_parameters(parameters: list[ir.Parameter], reporter: Reporter) -> list[ir.Parameter]:
    """The numeric value of every parameter, computed in dependency order (cycles are reported earlier)."""
    by_name = {p.name: p for p in parameters}
    order, _ = _dependency_order({p.name: [r.name for r in p.expr.refs if r.name in by_name] for p in parameters})
    values: dict[str, float] = {}
    for name in order:
        expr = by_name[name].expr
        env = {symbol(r.name): values.get(r.name, math.nan) for r in expr.refs if r.name in by_name}
        values[name] = _number(expr.value.xreplace(env))
    result = []
    for p in parameters:
        number = values[p.name]
        if not math.isfinite(number):
            reporter.error(f"parameter '{p.name}' does not evaluate to a finite real number", p.expr.span)
        result.append(replace(p, value=number))
    return result


def _number(value: sympy.Basic) -> float:
    """A real float for a constant expression; NaN if it is complex, infinite or not a number."""
    try:
        number = complex(sympy.N(value, 17))
    except (TypeError, ValueError, ArithmeticError):
        return math.nan
    return number.real if number.imag == 0 else math.nan
