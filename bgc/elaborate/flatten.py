"""Instantiation: a checked definition and its submodels become flat lists of qualified records."""

from __future__ import annotations

from dataclasses import dataclass, replace

from .. import ir
from ..diagnostics import Span
from ..expr import symbol
from ..ir import ElementKind as K
from .vocabulary import RELATIONS, _field_relations, _kind, own_variables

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
        self.instances = {e.name for e in d.elements if e.kind in definitions}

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
        if end.node in self.instances:
            return ports.get(f"{node}.{end.port}", (node, end.port))
        return node, end.port


