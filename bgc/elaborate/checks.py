"""Checks of one model definition in its own scope: names, kinds, relations, references."""

from __future__ import annotations

import re
from dataclasses import dataclass

import sympy

from .. import ir
from ..diagnostics import Note, Reporter, Span
from ..expr import TIME_SYMBOL
from ..ir import ElementKind as K
from .vocabulary import (
    _KIND_WORDS,
    _PRINCIPAL_WORDS,
    _STATEMENT_WORDS,
    _UNMODULATED,
    RELATIONS,
    _article,
    _cycles,
    _field_relations,
    _head_span,
    _kind,
    _node_span,
    _suggest,
    describe,
    own_variables,
)

# ---- checks of one definition ---------------------------------------------------------------


@dataclass(frozen=True)
class _Declared:
    """What a local name of a definition stands for."""

    category: str  # parameter, input, signal, state, mode, output, element, instance
    span: Span
    kind: K | None = None
    element: ir.ElementDecl | None = None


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
        self._declare_bonds()
        ports: dict[str, ir.PortDecl] = {}
        for port in self.d.ports:
            if port.name in ports:
                self.reporter.error(f"duplicate port '{port.name}'", port.span,
                                    Note("first declared here", ports[port.name].span))
            ports[port.name] = port

    def _declare_bonds(self) -> None:
        """Bonds and elements share the names of their variables (``b3.e``, ``b3.f``): a bond may
        have neither an element's name nor another bond's, explicit or by default (``b<k>``)."""
        bonds: dict[str, tuple[int, ir.BondDecl]] = {}
        for k, bond in enumerate(self.d.bonds, start=1):
            name = bond.name or f"b{k}"
            which = f"bond '{name}'" if bond.name else f"bond {k} (unnamed bonds are called b1, b2, ...)"
            first = bonds.get(name)
            if first is not None:
                self.reporter.error(f"duplicate bond name '{name}'", bond.span,
                                    Note(f"bond {first[0]} is also called '{name}'", first[1].span))
                continue
            bonds[name] = (k, bond)
            element = self.names.get(name)
            if element is not None and element.category in ("element", "instance"):
                self.reporter.error(
                    f"{_article(element.category)} and a bond are both called '{name}'", element.span,
                    Note(f"{which} is here: {name}.e and {name}.f would name the variables of both",
                         bond.span),
                    Note("rename the element or the bond" if bond.name else
                         "rename the element, or give the bond a name: bond NAME: tail -> head"))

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
                self._check_shadowing(ref, element_name)
                continue
            self._resolve(ref)

    def _check_shadowing(self, ref: ir.Ref, element_name: str) -> None:
        """In an element's relation a bare ``e``, ``f``, ``q``, ``p`` is its own port variable; a
        parameter, signal or input of that name would silently be ignored there."""
        declared = self.names.get(ref.name)
        if declared is None or declared.category in ("element", "instance") or not element_name:
            return
        self.reporter.error(
            f"'{ref.name}' in the relation of '{element_name}' is the element's own port variable, "
            f"which hides the {declared.category} '{ref.name}'", ref.span,
            Note(f"the {declared.category} is declared here", declared.span),
            Note(f"rename the {declared.category}; in an element's relations the bare names e, f, q, p "
                 f"(e1, f2, ... of fields and two-ports) are its port variables"))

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
        if declared is None or declared.category not in ("element", "instance"):
            nodes = sorted(n for n, d in self.names.items() if d.category in ("element", "instance"))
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


