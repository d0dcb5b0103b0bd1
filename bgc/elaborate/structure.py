"""The flat bond graph: ports of every bond, bond counts and dimensions, parameter values."""

from __future__ import annotations

import math
from dataclasses import replace

import sympy

from .. import ir
from ..diagnostics import Note, Reporter, Span
from ..expr import symbol
from ..ir import ElementKind as K
from .flatten import _Flattener, _RawBond
from .vocabulary import _ONE_PORTS, _dependency_order, describe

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
    where = {id(bond): r for bond, r in zip(bonds, flat.bonds, strict=True)}
    attached: dict[str, list[tuple[ir.Bond, int, str]]] = {}
    for bond in bonds:
        for side, (node, port) in enumerate(((bond.tail, bond.tail_port), (bond.head, bond.head_port))):
            attached.setdefault(node, []).append((bond, side, port))
    for element in elements.values():
        if counts[element.name] == 1:
            span = flat.name_spans.get(element.name, element.span)
            _check_bonds_of(element, span, attached.get(element.name, []), where, reporter, complete)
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


def _check_bonds_of(element: ir.Element, span: Span, attached: list[tuple[ir.Bond, int, str]],
                    where: dict[int, _RawBond], reporter: Reporter, complete: bool) -> None:
    """One bond per one-port, two per two-port, n per n-port field; each port once; same dimension.

    ``attached`` holds the (bond, side, port) ends at this element, in declaration order."""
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

