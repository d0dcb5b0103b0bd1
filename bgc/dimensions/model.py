"""What a flat bond graph says about units: its variables and requirements.

Each bond has an effort and a flow variable per component; the port variables of an element are
its bonds' (``R1.f`` is the flow of R1's bond: the sign of the flow does not change its unit).  A
0- or 1-junction gives all its bonds one effort unit and one flow unit.  A C stores ``q``, the
integral of its flow; an I stores ``p``, the integral of its effort.  A principal value is the
ratio of the element's port variables it stands for: a capacitance is ``q/e``, an inertance
``p/f``, a resistance ``e/f``; a transformer's modulus is both ``e1/e2`` and ``f2/f1``, a gyrator's
both ``e1/f2`` and ``e2/f1`` -- so that the power in equals the power out.  Declarations (param,
input, signal, der, output) give units and values; events, inits and conditions need consistent
units too.
"""

from __future__ import annotations

from collections.abc import Iterator

import sympy

from .. import ir
from ..diagnostics import Note, Span
from ..elaborate import describe
from ..ir import ElementKind as K
from ..units import DIMENSIONLESS, SECOND, Unit, UnitError, parse_unit
from .expressions import FormBuilder, span_of
from .solver import Form, Site, Solver, constant, variable

__all__ = ["ModelUnits", "BondVariables"]

#: What a principal value is, as a ratio of the element's own port variables.
_PRINCIPAL = {K.C: ("capacitance", "q", "e"), K.I: ("inertance", "p", "f"), K.R: ("resistance", "e", "f")}


class BondVariables:
    """The unit variables of one bond: one effort and one flow per component."""

    __slots__ = ("bond", "efforts", "flows")

    def __init__(self, solver: Solver, bond: ir.Bond):
        self.bond = bond
        n = bond.dimension
        suffix = [f" (component {k})" for k in range(1, n + 1)] if n > 1 else [""]
        self.efforts = [solver.new(f"the effort of bond '{bond.name}'{s}") for s in suffix]
        self.flows = [solver.new(f"the flow of bond '{bond.name}'{s}") for s in suffix]


class ModelUnits:
    """The unit variables and requirements of a flat model, ready to be solved.

    A source whose value is a pure number (``Se s = 5``, ``e = sin(2*pi*f*t)``) imposes it in its
    bond's unit, whatever that is: the amplitude 1 of the sine is one volt on an electrical bond.
    """

    def __init__(self, model: ir.Model):
        self.model = model
        self.solver = Solver()
        self.names: dict[str, int] = {}
        self.forms = FormBuilder(self.solver, self.names.get)
        self.bonds = {b.name: BondVariables(self.solver, b) for b in model.bonds}
        self.ports: dict[tuple[str, str], BondVariables] = {}
        self.at: dict[str, list[BondVariables]] = {}  # node -> its bonds, in declaration order
        for b in model.bonds:
            self.ports[(b.tail, b.tail_port)] = self.bonds[b.name]
            self.ports[(b.head, b.head_port)] = self.bonds[b.name]
            for node in dict.fromkeys((b.tail, b.head)):
                self.at.setdefault(node, []).append(self.bonds[b.name])
        self.declared: list[tuple[str, Unit]] = []  # (quantity, declared unit), in declaration order
        self.unit_spans: dict[str, Span] = {}

    def build(self) -> ModelUnits:
        for element in self.model.elements:
            self._port_variables(element)
        self._declare()
        for element in self.model.elements:
            self._element(element)
        self._values()
        return self

    # -- variables --
    def _new(self, name: str, label: str) -> int:
        index = self.solver.new(label)
        self.names[name] = index
        return index

    def _port(self, element: ir.Element, port: str) -> BondVariables | None:
        return self.ports.get((element.name, port))

    def _port_variables(self, element: ir.Element) -> None:
        """``R1.e``, ``C1.q``, ``crystal.e2``, ``body.f_2``, ``j0.e``: names of bond (and energy) variables."""
        name, kind = element.name, element.kind
        if kind.is_junction:
            bonds = self.at.get(name, [])
            if bonds:
                own = (bonds[0].efforts if kind is K.ZERO else bonds[0].flows)
                self._alias(name, "e" if kind is K.ZERO else "f", own)
            return
        if kind.is_two_port or element.ports > 1:
            for i in range(1, (2 if kind.is_two_port else element.ports) + 1):
                bond = self._port(element, str(i))
                if bond is not None and bond.bond.dimension == 1:
                    self.names[f"{name}.e{i}"], self.names[f"{name}.f{i}"] = bond.efforts[0], bond.flows[0]
                if kind.is_storage and bond is not None:
                    energy = "q" if kind is K.C else "p"
                    self._new(f"{name}.{energy}{i}", f"{energy} of {describe(kind, name)} at port {i}")
            return
        bond = self._port(element, "")
        if bond is None:
            return
        self._alias(name, "e", bond.efforts)
        self._alias(name, "f", bond.flows)
        if kind.is_storage:
            energy = "q" if kind is K.C else "p"
            n = bond.bond.dimension
            names = [f"{name}.{energy}"] if n == 1 else [f"{name}.{energy}_{k}" for k in range(1, n + 1)]
            for flat in names:
                self._new(flat, f"{energy} of {describe(kind, name)}" + (f" ({flat.split('_')[-1]})" if n > 1 else ""))

    def _alias(self, element: str, letter: str, variables: list[int]) -> None:
        if len(variables) == 1:
            self.names[f"{element}.{letter}"] = variables[0]
        else:
            for k, v in enumerate(variables, start=1):
                self.names[f"{element}.{letter}_{k}"] = v

    def _declare(self) -> None:
        m = self.model
        groups = [("output", m.outputs), ("signal", m.signals), ("state", m.states), ("input", m.inputs),
                  ("parameter", m.parameters)]
        for word, items in groups:
            for item in items:
                self._new(item.name, f"{word} '{item.name}'")
        for mode in m.modes:
            self._new(mode.name, f"mode '{mode.name}'")
        for word, items in groups:  # outputs first: their units are the names people read
            for item in items:
                self._declared_unit(word, item.name, item.unit, item.span)

    def _declared_unit(self, word: str, name: str, text: str | None, span: Span) -> None:
        if text is None:
            return
        try:
            unit = parse_unit(text)
        except UnitError:
            return  # reported by the parser
        self.declared.append((name, unit))
        self.unit_spans[name] = span
        self.solver.require(variable(self.names[name]), constant(unit),
                            Site(f"the declared unit of {word} '{name}'", lambda: span, f"{word} {name}",
                                 kind="declared"))

    # -- requirements --
    def require(self, lhs: Form, rhs: Form, what: str, span: Span, owner: str, kind: str,
                notes: tuple[Note, ...] = ()) -> None:
        self.solver.require(lhs, rhs, Site(what, lambda: span, owner, notes, kind))

    def form(self, value: sympy.Basic, expr: ir.Expr, owner: str) -> Form:
        return self.forms.form(value, expr, owner)

    def _element(self, element: ir.Element) -> None:
        kind = element.kind
        if kind.is_junction:
            self._junction(element)
        elif kind in (K.SE, K.MSE, K.SF, K.MSF, K.SS):
            self._source(element)
        elif kind in (K.C, K.I, K.R):
            self._one_port(element)
        elif kind.is_two_port:
            self._two_port(element)

    def _junction(self, element: ir.Element) -> None:
        bonds = self.at.get(element.name, [])
        what = describe(element.kind, element.name)
        for other in bonds[1:]:
            first = bonds[0]
            why = f"{what} joins bonds '{first.bond.name}' and '{other.bond.name}': one effort unit, one flow unit"
            for a, b in zip(first.efforts + first.flows, other.efforts + other.flows, strict=False):
                self.solver.same(a, b, why, element.span)

    def _source(self, element: ir.Element) -> None:
        bond = self._port(element, "")
        if bond is None:
            return
        what = describe(element.kind, element.name)
        kind = "constraint" if element.kind is K.SS else "source"
        for relation in element.relations:
            targets = bond.efforts if relation.variable == "e" else bond.flows
            word = ("constraint" if kind == "constraint" else "effort" if relation.variable == "e" else "flow")
            for target, value in zip(targets, _components(relation.expr.value, len(targets)), strict=False):
                form = self.form(value, relation.expr, element.name)
                if not form.terms and form.const.dimensionless:
                    continue  # a pure number, sin(2*pi*f*t): an amplitude of 1 in the bond's unit
                self.require(variable(target), form, f"the {word} of {what}", relation.expr.span, element.name,
                             kind)

    def _one_port(self, element: ir.Element) -> None:
        """C, I and R: energy variables and integration, principal value, constitutive laws."""
        kind, what = element.kind, describe(element.kind, element.name)
        ports = [(str(i), f"{i}") for i in range(1, element.ports + 1)] if element.ports > 1 else [("", "")]
        own: dict[str, list[int]] = {"e": [], "f": [], "q": [], "p": []}
        for port, index in ports:
            bond = self._port(element, port)
            if bond is None:
                return
            own["e"] += bond.efforts
            own["f"] += bond.flows
            if kind.is_storage:
                energy = "q" if kind is K.C else "p"
                n = len(bond.efforts)
                names = ([f"{element.name}.{energy}{index}"] if index else
                         [f"{element.name}.{energy}"] if n == 1 else
                         [f"{element.name}.{energy}_{k}" for k in range(1, n + 1)])
                own[energy] += [self.names[n_] for n_ in names]
        if kind.is_storage:
            self._integration(element, own)
        principal, numerator, denominator = _PRINCIPAL[kind]
        for relation in element.relations:
            if relation.variable in ("C", "I", "R"):
                self._ratio(element, relation, f"the {principal} of {what}", own[numerator], own[denominator],
                            f"{numerator}/{denominator}")
            else:
                self._laws(element, relation, own)

    def _integration(self, element: ir.Element, own: dict[str, list[int]]) -> None:
        energy, rate = ("q", "f") if element.kind is K.C else ("p", "e")
        what = describe(element.kind, element.name)
        word = "flow" if rate == "f" else "effort"
        for stored, r in zip(own[energy], own[rate], strict=False):
            self.require(variable(stored), variable(r) * constant(SECOND),
                         f"the integral of the {word} of {what}", element.span, element.name, "energy")

    def _laws(self, element: ir.Element, relation: ir.Relation, own: dict[str, list[int]]) -> None:
        """``e = ...``, ``f = ...``, ``q = ...``, ``p = ...`` (``e2 = ...`` of a field)."""
        letter, index = relation.variable[0], relation.variable[1:]
        targets = own.get(letter, [])
        if index:
            targets = targets[int(index) - 1:int(index)]
        what = f"the relation of {describe(element.kind, element.name)}"
        for target, value in zip(targets, _components(relation.expr.value, len(targets)), strict=False):
            self.require(variable(target), self.form(value, relation.expr, element.name), what,
                         relation.expr.span, element.name, "law")

    def _ratio(self, element: ir.Element, relation: ir.Relation, what: str, numerators: list[int],
               denominators: list[int], ratio: str) -> None:
        """A principal value (or modulus) ``M`` with ``numerator_i = sum_j M_ij denominator_j``."""
        value = relation.expr.value
        for i, j, entry in _entries(value, len(numerators)):
            if i < len(numerators) and j < len(denominators):
                self.require(variable(numerators[i]) / variable(denominators[j]),
                             self.form(entry, relation.expr, element.name), f"{what} ({ratio})",
                             _entry_span(entry, relation.expr), element.name, "ratio")

    def _two_port(self, element: ir.Element) -> None:
        one, two = self._port(element, "1"), self._port(element, "2")
        relation = element.relations[0] if element.relations else None
        if one is None or two is None or relation is None:
            return
        what = f"the modulus of {describe(element.kind, element.name)}"
        if element.kind in (K.TF, K.MTF):  # e1 = m^T e2, f2 = m f1
            self._modulus(element, relation, what, two.flows, one.flows, "f2 = m f1", transpose=False)
            self._modulus(element, relation, what, one.efforts, two.efforts, "e1 = m e2", transpose=True)
        else:  # e1 = r^T f2, e2 = r f1
            self._modulus(element, relation, what, two.efforts, one.flows, "e2 = r f1", transpose=False)
            self._modulus(element, relation, what, one.efforts, two.flows, "e1 = r f2", transpose=True)

    def _modulus(self, element: ir.Element, relation: ir.Relation, what: str, outs: list[int], ins: list[int],
                 law: str, transpose: bool) -> None:
        """``out_i = sum_j M_ij in_j`` (or with M transposed), each nonzero entry ``out/in``."""
        value = relation.expr.value
        for i, j, entry in _entries(value, max(len(outs), len(ins))):
            o, n = (j, i) if transpose else (i, j)
            if o < len(outs) and n < len(ins):
                self.require(variable(outs[o]) / variable(ins[n]), self.form(entry, relation.expr, element.name),
                             f"{what} ({law})", _entry_span(entry, relation.expr), element.name, "modulus")

    def _values(self) -> None:
        """The values of declarations, the derivatives of declared states, inits and events."""
        m = self.model
        for word, items, value in (("parameter", m.parameters, "expr"), ("input", m.inputs, "default"),
                                   ("signal", m.signals, "expr"), ("output", m.outputs, "expr")):
            for item in items:
                expr = getattr(item, value)
                if expr is not None:
                    owner = f"{word} {item.name}"
                    self.require(variable(self.names[item.name]), self.form(expr.value, expr, owner),
                                 f"the value of {word} '{item.name}'", expr.span, owner,
                                 "parameter" if word == "parameter" else "value")
        for state in m.states:
            expr = state.derivative
            self.require(variable(self.names[state.name]) / constant(SECOND),
                         self.form(expr.value, expr, f"state {state.name}"),
                         f"der({state.name}), the rate of state '{state.name}'", expr.span, f"state {state.name}",
                         "value")
        for mode in m.modes:
            self.require(variable(self.names[mode.name]),
                         self.form(mode.initial.value, mode.initial, f"mode {mode.name}"),
                         f"the initial value of mode '{mode.name}'", mode.initial.span, f"mode {mode.name}", "value")
        for init in m.inits:
            self._target(init.target, init.expr, f"init {init.target.name}")
        for event in m.events:
            self._event(event)

    def _target(self, target: ir.Ref, expr: ir.Expr, what: str) -> None:
        index = self.names.get(target.name)
        if index is not None:
            self.require(variable(index), self.form(expr.value, expr, what), what, expr.span, what, "value")

    def _event(self, event: ir.Event) -> None:
        owner = f"event line {event.span.line}"
        form = self.form(event.expr.value, event.expr, owner)
        if event.trigger is ir.Trigger.AT:
            self.require(constant(SECOND), form, "the time of 'at'", event.expr.span, owner, "value")
        if event.guard is not None:
            self.forms.condition(event.guard.value, event.guard, owner)
        for action in event.actions:
            word = "reinit" if action.reinit else "the new value of"
            self._target(action.target, action.expr, f"{word} {action.target.name}")

    def bond_variables(self) -> Iterator[BondVariables]:
        return iter(self.bonds.values())

    def mode_default(self, fresh: list[int]) -> bool:
        """A mode that nothing gives a unit is a number (``mode b = 1``, ``b = 0``): dimensionless."""
        solver, changed = self.solver, False
        for mode in self.model.modes:
            v = self.names[mode.name]
            if solver.unit_of(v) is None:
                site = Site("the values it takes, which are numbers", lambda m=mode: m.span, f"mode {mode.name}",
                            kind="default")
                solver.set_default(v, DIMENSIONLESS, site)
                changed = True
        return changed


def _entry_span(entry: sympy.Basic, expr: ir.Expr) -> Span:
    """Where an entry of a matrix value is written (by its names), or the whole value."""
    return span_of(entry, expr) if isinstance(expr.value, sympy.MatrixBase) else expr.span


def _components(value: sympy.Basic, n: int) -> list[sympy.Basic]:
    """The per-component values of a multibond source or law: a column (or row), or one for all."""
    if isinstance(value, sympy.MatrixBase):
        return list(value)
    return [value] * n


def _entries(value: sympy.Basic, n: int) -> Iterator[tuple[int, int, sympy.Basic]]:
    """The nonzero entries (i, j, value) of a matrix; a scalar is n times itself on the diagonal."""
    if isinstance(value, sympy.MatrixBase):
        rows, cols = value.shape
        for i in range(rows):
            for j in range(cols):
                if value[i, j] != 0:
                    yield i, j, value[i, j]
        return
    for k in range(n):
        yield k, k, value
