"""Dimensional inference and checking of a flat bond graph: the units of everything, or a located error.

``infer_units(model)`` takes the flat model (``bgc.ir.Model``, after elaboration) and returns a
``UnitReport``: the unit of every parameter, input, signal, state, mode and output, and the effort
and flow units and the domain of every bond.  Units come from the declarations (``param R = 2
[Ohm]``) and spread through the model's relations (``model``, ``expressions``, ``solver``): an R's
``f = e / R_f`` makes ``R_f`` a resistance of its bond's domain, a junction joins bonds of one
domain, a transformer's modulus must balance power.  A bond whose effort alone is known gets the
flow that makes effort times flow a power, unless its effort could belong to a pseudo bond graph
(a temperature, a pressure, a level).  Where two things disagree it raises ``BgcError`` with
``expected V, got V*s``; where the model leaves a unit open it says nothing, or warns with
``strict=True`` (``bgc check --strict-units``).
"""

from __future__ import annotations

import re
from collections.abc import Mapping
from dataclasses import dataclass, field, replace
from fractions import Fraction
from functools import lru_cache
from itertools import combinations
from types import MappingProxyType

from .. import ir, ode
from ..collection import fewer_collections
from ..diagnostics import BgcError, Diagnostic, Note, Severity, Span
from ..elaborate import describe
from ..units import DIMENSIONLESS, WATT, Unit, lookup_unit, parse_unit
from .model import BondVariables, ModelUnits
from .solver import TIERS, Conflict, Site, Solver

__all__ = ["infer_units", "UnitReport", "BondUnits", "DOMAINS", "format_units"]

#: Domains of bond graphs: (name, effort, flow); the first of power pairs, the rest pseudo pairs.
DOMAINS: tuple[tuple[str, str, str], ...] = (
    ("electrical", "V", "A"),
    ("translational", "N", "m/s"),
    ("rotational", "N*m", "rad/s"),
    ("hydraulic", "Pa", "m^3/s"),
    ("thermal", "K", "W/K"),
    ("magnetic", "A", "V"),
    ("chemical", "J/mol", "mol/s"),
    ("thermal, pseudo", "K", "W"),
    ("hydraulic, pseudo (mass flow)", "Pa", "kg/s"),
    ("hydraulic, pseudo (level)", "m", "m^3/s"),
)
_PSEUDO_NOTE = ("a bond's effort times its flow is a power (W), or one of the pseudo pairs: temperature and heat "
                "flow (K, W), pressure and mass flow (Pa, kg/s), level and volume flow (m, m^3/s)")
_MAX_ORIGIN_NOTES = 5


@dataclass(frozen=True)
class BondUnits:
    """The units of one bond, per component; None where the model leaves them open."""

    bond: str
    efforts: tuple[Unit | None, ...]
    flows: tuple[Unit | None, ...]
    domains: tuple[str, ...]  # "electrical", ..., "power" (another power pair) or "" (not known)


@dataclass(frozen=True)
class UnitReport:
    """What ``infer_units`` found: every known unit, by quantity and by bond."""

    model: str
    quantities: Mapping[str, Unit]  # parameters, inputs, signals, states (q, p, der), modes, outputs
    declared: frozenset[str]  # the quantities whose unit the model declares
    bonds: tuple[BondUnits, ...]
    warnings: tuple[Diagnostic, ...] = ()
    #: bond variables by their port names (``af_phi.f``), for the states equations make of them
    ports: Mapping[str, Unit] = field(default_factory=dict)

    def unit(self, name: str) -> Unit | None:
        return self.quantities.get(name)

    def annotate(self, system: ode.OdeSystem) -> ode.OdeSystem:
        """``system`` with the inferred units on its states, parameters, inputs, constants and outputs.

        A unit the model declares stays as written; an inferred one is filled in where bgc left None.
        A state that is a bond variable (the velocity a source-sensor imposes on storage elements in
        derivative causality, ``af_phi.f``) has the unit of that variable.
        """
        def text(name: str, current: str | None) -> str | None:
            unit = self.quantities.get(name, self.ports.get(name))
            return current if current is not None or unit is None else unit.text

        return replace(
            system,
            states=tuple(replace(s, unit=text(s.name, s.unit)) for s in system.states),
            parameters=tuple(replace(p, unit=text(p.name, p.unit)) for p in system.parameters),
            inputs=tuple(replace(i, unit=text(i.name, i.unit)) for i in system.inputs),
            constants=tuple(replace(c, unit=text(c.target.name, c.unit)) for c in system.constants),
            outputs=tuple(replace(o, unit=text(o.target.name, o.unit)) for o in system.outputs))


@fewer_collections
def infer_units(model: ir.Model, strict: bool = False) -> UnitReport:
    """Infer and check the units of ``model``; raises ``BgcError`` on a mismatch."""
    units = ModelUnits(model).build()
    solver = units.solver
    solver.solve(hooks=[(2, _PowerDefaults(units)), (TIERS - 1, units.mode_default)])
    vocabulary = _Vocabulary(units.declared)
    errors = [_conflict_diagnostic(c, units, vocabulary) for c in _first_per_owner(solver.conflicts)]
    errors += _power_checks(units, vocabulary)
    warnings = _warnings(units, vocabulary) + _implied_warnings(units, vocabulary) if strict else []
    if errors:
        raise BgcError(errors + warnings)
    return _report(model, units, vocabulary, warnings)


# ---- bonds: power and domains ----------------------------------------------------------------


@lru_cache(maxsize=1)
def _domain_table() -> tuple[tuple[str, Unit, Unit], ...]:
    return tuple((name, parse_unit(e), parse_unit(f)) for name, e, f in DOMAINS)


def domain_of(effort: Unit | None, flow: Unit | None) -> str:
    """The domain of an effort and a flow: 'electrical', ..., 'power' for another power pair, '' if unknown."""
    if effort is None or flow is None:
        return ""
    key = (effort, flow)
    known = _DOMAINS_OF.get(key)
    if known is None:
        known = _DOMAINS_OF[key] = _domain_of(effort, flow)
    return known


_DOMAINS_OF: dict[tuple[Unit, Unit], str] = {}


def _domain_of(effort: Unit, flow: Unit) -> str:
    if effort.same_dimension(DIMENSIONLESS) and flow.same_dimension(DIMENSIONLESS):
        return "normalised"  # a per-unit (scaled) model, as written without units: sin(e) of an effort
    for name, e, f in _domain_table():
        if effort.same_dimension(e) and flow.same_dimension(f):
            return name
    return "power" if (effort * flow).same_dimension(WATT) else ""


def _pseudo_efforts_and_flows() -> tuple[list[Unit], list[Unit]]:
    """Efforts and flows that may be half of a pseudo pair, where power decides nothing."""
    pseudo = [(e, f) for name, e, f in _domain_table() if "pseudo" in name]
    return [e for e, _ in pseudo] + [DIMENSIONLESS], [f for _, f in pseudo] + [DIMENSIONLESS]


class _PowerDefaults:
    """A bond with only its effort (or flow) known gets the flow (effort) that makes a power.

    Not where the known half may be a pseudo bond graph's (a temperature with a heat flow, ...):
    there the graph does not determine the other half, and bgc does not guess it.  Called by the
    solver with the classes that became known, so the work is linear in the model.
    """

    def __init__(self, units: ModelUnits):
        self.units = units
        self.open_efforts, self.open_flows = _pseudo_efforts_and_flows()
        solver = units.solver
        self.halves: dict[int, list[tuple[BondVariables, int]]] = {}
        for bond in units.bond_variables():
            for k, (e, f) in enumerate(zip(bond.efforts, bond.flows, strict=True)):
                for v in (e, f):
                    self.halves.setdefault(solver.find(v), []).append((bond, k))

    def __call__(self, fresh: list[int]) -> bool:
        changed = False
        for root in fresh:
            for bond, k in self.halves.get(root, ()):
                changed = self._complete(bond, k) or changed
        return changed

    def _complete(self, bond: BondVariables, k: int) -> bool:
        solver = self.units.solver
        e, f = bond.efforts[k], bond.flows[k]
        eu, fu = solver.unit_of(e), solver.unit_of(f)
        if (eu is None) == (fu is None) or solver.find(e) == solver.find(f):
            return False
        known, unknown, ambiguous = (eu, f, self.open_efforts) if fu is None else (fu, e, self.open_flows)
        if any(known.same_dimension(a) for a in ambiguous):
            return False
        site = Site(f"the power of bond '{bond.bond.name}' (effort times flow is W)", lambda: bond.bond.span,
                    f"bond {bond.bond.name}", kind="default")
        solver.set_default(unknown, self._partner(known, is_effort=fu is None), site,
                           from_=(f if fu is not None else e,))
        return True

    @staticmethod
    def _partner(known: Unit, is_effort: bool) -> Unit:
        """W/known, written as its domain writes it (the flow of a force is m/s, not W/N)."""
        for name, e, f in _domain_table():
            if "pseudo" not in name and (e if is_effort else f).same_dimension(known):
                return f if is_effort else e
        return WATT / known


def _power_checks(units: ModelUnits, vocabulary: _Vocabulary) -> list[Diagnostic]:
    """Every bond whose effort and flow are known: a power or a pseudo pair."""
    solver, errors = units.solver, []
    for bond in units.bond_variables():
        for k, (e, f) in enumerate(zip(bond.efforts, bond.flows, strict=True), start=1):
            eu, fu = solver.unit_of(e), solver.unit_of(f)
            if eu is None or fu is None or domain_of(eu, fu) or solver.poisoned((e, f)):
                continue
            solver.poison((e, f))
            which = f" (component {k})" if len(bond.efforts) > 1 else ""
            show = vocabulary.show
            notes = [*_origin_notes(units, (e, f), None, vocabulary), Note(_PSEUDO_NOTE)]
            errors.append(Diagnostic(
                f"bond '{bond.bond.name}'{which} has effort in {show(eu)} and flow in {show(fu)}, whose product "
                f"{show(eu * fu)} is not a power", bond.bond.span, tuple(notes)))
            break
    return errors


# ---- conflicts to diagnostics ------------------------------------------------------------------


def _first_per_owner(conflicts: list[Conflict]) -> list[Conflict]:
    seen: set[str] = set()
    kept = []
    for c in conflicts:
        key = c.site.owner or id(c)
        if key in seen:
            continue
        seen.add(key)
        kept.append(c)
    return kept


def _conflict_diagnostic(conflict: Conflict, units: ModelUnits, vocabulary: _Vocabulary) -> Diagnostic:
    site = conflict.site
    if site.kind == "modulus":
        unbalanced = _unbalanced_two_port(site, units, vocabulary)
        if unbalanced is not None:
            return unbalanced
    message = f"unit mismatch in {site.what}: {_mismatch(conflict, units, vocabulary)}"
    notes = [*site.notes, *_origin_notes(units, conflict.variables, site, vocabulary)]
    return Diagnostic(message, site.span, tuple(notes))


def _mismatch(conflict: Conflict, units: ModelUnits, vocabulary: _Vocabulary) -> str:
    """``expected V, got V*s``; or, where the unknowns cancel, by how much the sides differ."""
    if conflict.expected is not None and conflict.got is not None:
        return f"expected {vocabulary.show(conflict.expected)}, got {vocabulary.show(conflict.got)}"
    labels = " and ".join(units.solver.labels[v] for v in conflict.unknown)
    return f"its sides differ by a factor of {vocabulary.show(conflict.residual)}, whatever the unit of {labels}"


def _implied_warnings(units: ModelUnits, vocabulary: _Vocabulary) -> list[Diagnostic]:
    """With --strict-units: the mismatches between units that nothing declared (only the time's s)."""
    return [_warning(f"unit mismatch in {c.site.what}: {_mismatch(c, units, vocabulary)} (no unit of it is "
                     "declared, so this is not an error)", c.site.span)
            for c in _first_per_owner(units.solver.implied)]


def _unbalanced_two_port(site: Site, units: ModelUnits, vocabulary: _Vocabulary) -> Diagnostic | None:
    """A two-port whose ports' units need two moduli, one for the efforts and one for the flows."""
    element = next((e for e in units.model.elements if e.name == site.owner), None)
    ports = [units.ports.get((site.owner, p)) for p in ("1", "2")] if element is not None else []
    if len(ports) != 2 or None in ports or len(ports[0].efforts) != 1 or len(ports[1].efforts) != 1:
        return None
    solver = units.solver
    (e1, f1), (e2, f2) = ((solver.unit_of(b.efforts[0]), solver.unit_of(b.flows[0])) for b in ports)
    if None in (e1, f1, e2, f2):
        return None
    if element.kind in (ir.ElementKind.TF, ir.ElementKind.MTF):
        laws = (("e1 = m e2", e1 / e2), ("f2 = m f1", f2 / f1))
    else:
        laws = (("e1 = r f2", e1 / f2), ("e2 = r f1", e2 / f1))
    if laws[0][1].same_dimension(laws[1][1]):
        return None
    show = vocabulary.show
    what = describe(element.kind, element.name)
    notes = [Note(f"port {k} is bond '{b.bond.name}': effort {show(e)}, flow {show(f)}"
                  + (f" ({domain_of(e, f)})" if domain_of(e, f) else ""), b.bond.span)
             for k, b, e, f in ((1, ports[0], e1, f1), (2, ports[1], e2, f2))]
    if ("pseudo" in domain_of(e1, f1)) != ("pseudo" in domain_of(e2, f2)):
        notes.append(Note("a two-port passes power on: it cannot join a pseudo bond to a power bond"))
    return Diagnostic(f"{what} cannot balance power: its modulus would be {show(laws[0][1])} for "
                      f"{laws[0][0]} but {show(laws[1][1])} for {laws[1][0]}", site.span, tuple(notes))


def _origin_notes(units: ModelUnits, variables, site: Site | None, vocabulary: _Vocabulary) -> list[Note]:
    """Where the units of the variables in a mismatch come from: the site that set each, the junctions
    that carried it, and (a few steps back) where the units it was inferred from come from."""
    solver: Solver = units.solver
    notes: list[Note] = []
    seen_sites: set[int] = {id(site)} if site is not None else set()
    seen_links: set[str] = set()
    queue = list(dict.fromkeys(variables))
    while queue and len(seen_sites) <= _MAX_ORIGIN_NOTES:
        v = queue.pop(0)
        origin = solver.origin.get(solver.find(v))
        if origin is None or id(origin[0]) in seen_sites:
            continue
        origin_site, origin_variable = origin
        seen_sites.add(id(origin_site))
        if origin_site.kind == "declared":
            notes.append(Note(f"{solver.labels[v]} is declared [{_declared_text(units, v)}]", origin_site.span))
            continue
        notes.append(Note(f"{solver.labels[v]} is {vocabulary.show(solver.unit_of(v))}, from {origin_site.what}",
                          origin_site.span))
        for link in solver.path(v, origin_variable):
            if link.why not in seen_links:
                seen_links.add(link.why)
                notes.append(Note(link.why, link.span))
        queue += solver.parents(solver.find(v))
    return notes


def _declared_text(units: ModelUnits, v: int) -> str:
    declared = dict(units.declared)
    name = next((n for n, i in units.names.items() if i == v and n in declared), None)
    return declared[name].text if name is not None else units.solver.unit_of(v).text


# ---- the report ------------------------------------------------------------------------------


#: Names for a unit the model itself does not write: SI units (the first ``_SHORT_WORDS`` also replace
#: a product of two names), then the units of bond-graph domains.
_SI_WORDS = ("V", "A", "Ohm", "C", "W", "N", "Pa", "J", "kg", "m", "s", "K", "mol", "F", "H", "Wb", "S", "T",
             "m/s", "rad/s", "m^3/s", "m/s^2", "N*s", "N*m*s")
_SHORT_WORDS = 8


class _Vocabulary:
    """Shows an inferred unit in the model's own words: ``V/A`` as ``Ohm`` if the model writes ``Ohm``.

    A unit derived along the way (``W*s*K/J``) first loses the factors that cancel (``W*s`` against
    ``J``).  A product of one or two names stays (``V*s``, ``N*m``, not ``Wb``, ``J``), unless it is a
    plain SI unit (``Ohm*A`` is ``V``); a longer one is shown as a unit of the same dimension and
    scale that the model declares, or else as an SI unit (``N*s^2/m`` is ``kg``), or as derived.
    """

    def __init__(self, declared: list[tuple[str, Unit]]):
        self.declared: list[Unit] = []
        for unit in (u for _, u in declared):
            if unit.names and unit.offset == 0 and not any(_same(u, unit) for u in self.declared):
                self.declared.append(unit)
        self.si = [parse_unit(w) for w in _SI_WORDS]
        self._words: dict[Unit, Unit] = {}

    def show(self, unit: Unit | None) -> str:
        """The unit as a message shows it: in the model's words, 'dimensionless' for a pure number."""
        if unit is None:
            return "an unknown unit"
        word = self.word(unit)
        return "dimensionless" if word is DIMENSIONLESS else word.text

    def word(self, unit: Unit) -> Unit:
        known = self._words.get(unit)
        if known is None:
            known = self._words[unit] = self._word(unit)
        return known

    def _word(self, unit: Unit) -> Unit:
        unit = _cancel(unit)
        if len(unit.names) <= 1 and all(e == 1 for _, e in unit.names):
            return unit if unit.names or not unit.same_scale(DIMENSIONLESS) else DIMENSIONLESS  # V, N, rad
        if unit.dimensionless and unit.same_scale(DIMENSIONLESS):
            return DIMENSIONLESS  # V/(A*Ohm)
        if len(unit.names) <= 2:  # V*s, N*m, 1/s read well as they are; Ohm*A is V, A*s is C, W*s is J
            torque = {n for n, _ in unit.names} == {"N", "m"}
            return next((c for c in self.si[:_SHORT_WORDS] if _same(c, unit) and not (torque and c.text == "J")),
                        unit)
        for candidate in self.declared:
            if _same(candidate, unit) and _angles(candidate) in (0, _angles(unit)):  # N*m*s/rad is no kg*m^2*rad/s
                return candidate
        return next((c for c in self.si if _same(c, unit)), unit)


#: Names of angles: dimensionless, yet telling an angular velocity (rad/s) from a frequency.
_ANGLES = {"rad", "deg", "degree", "sr", "turn", "revolution", "rpm", "grad"}


def _angles(unit: Unit) -> Fraction:
    return sum((e for n, e in unit.names if n in _ANGLES), Fraction(0))


def _same(a: Unit, b: Unit) -> bool:
    return a.same_dimension(b) and a.same_scale(b)


def _cancel(unit: Unit) -> Unit:
    """``unit`` without the factors of its numerator and denominator that are one unit (W*s and J)."""
    names = list(unit.names)
    changed = True
    while changed and len(names) > 2:
        changed = False
        up = [f for f in names if f[1] > 0]
        down = [f for f in names if f[1] < 0]
        for size_up in range(1, min(3, len(up)) + 1):
            for top in combinations(up, size_up):
                for size_down in range(1, min(3, len(down)) + 1):
                    for bottom in combinations(down, size_down):
                        if _same(_product(top), _product(bottom) ** -1):
                            names = [f for f in names if f not in top and f not in bottom]
                            changed = True
                            break
                    if changed:
                        break
                if changed:
                    break
            if changed:
                break
    return Unit(unit.dims, unit.factor, tuple(names)) if len(names) != len(unit.names) else unit


def _product(factors) -> Unit:
    result = DIMENSIONLESS
    for name, exponent in factors:
        result = result * lookup_unit(name) ** exponent
    return result


def _report(model: ir.Model, units: ModelUnits, vocabulary: _Vocabulary, warnings) -> UnitReport:
    solver = units.solver
    quantities, ports = {}, {}
    declared = dict(units.declared)
    for name in sorted(units.names):
        unit = solver.settled_unit(units.names[name])
        if unit is not None and (name in declared or not _is_port_variable(name)):
            quantities[name] = declared[name] if name in declared else vocabulary.word(unit)
        elif unit is not None:
            ports[name] = vocabulary.word(unit)
    bonds = []
    for bond in units.bond_variables():
        efforts = tuple(_word(solver.settled_unit(v), vocabulary) for v in bond.efforts)
        flows = tuple(_word(solver.settled_unit(v), vocabulary) for v in bond.flows)
        bonds.append(BondUnits(bond.bond.name, efforts, flows,
                               tuple(domain_of(e, f) for e, f in zip(efforts, flows, strict=True))))
    return UnitReport(model.name, MappingProxyType(quantities), frozenset(declared), tuple(bonds), tuple(warnings),
                      MappingProxyType(ports))


_PORT_VARIABLE = re.compile(r"\.[ef](\d+|_\d+)?$")


def _is_port_variable(name: str) -> bool:
    """``R1.e``, ``j0.f``, ``body.f_2``: names of bond variables (reported per bond), not quantities of
    their own (a declared ``tank.f`` signal of a submodel is declared, and kept)."""
    return _PORT_VARIABLE.search(name) is not None


def _word(unit: Unit | None, vocabulary: _Vocabulary) -> Unit | None:
    return None if unit is None else vocabulary.word(unit)


def _warnings(units: ModelUnits, vocabulary: _Vocabulary) -> list[Diagnostic]:
    """With --strict-units: every quantity and bond whose unit the model leaves open."""
    m, solver, found = units.model, units.solver, []
    for word, items in (("parameter", m.parameters), ("input", m.inputs), ("signal", m.signals),
                        ("state", m.states), ("output", m.outputs)):
        for item in items:
            if solver.settled_unit(units.names[item.name]) is None:
                found.append(_warning(f"the unit of {word} '{item.name}' is not determined: declare it with "
                                      f"[unit]", item.span))
    for bond in units.bond_variables():
        n = len(bond.efforts)
        open_ = [f"{word}{f' {k}' if n > 1 else ''}"
                 for word, variables in (("effort", bond.efforts), ("flow", bond.flows))
                 for k, v in enumerate(variables, start=1) if solver.settled_unit(v) is None]
        if open_:
            found.append(_warning(f"the units of bond '{bond.bond.name}' are not determined: {', '.join(open_)}",
                                  bond.bond.span))
    return found


def _warning(message: str, span: Span | None) -> Diagnostic:
    return Diagnostic(message, span, (), Severity.WARNING)


def format_units(report: UnitReport) -> str:
    """The table of ``bgc check --units``: every bond's effort and flow units and domain, then quantities."""
    def show(units: tuple[Unit | None, ...]) -> str:
        texts = [u.text if u is not None else "?" for u in units]
        return texts[0] if len(texts) == 1 else "[" + ", ".join(texts) + "]"

    rows = [(b.bond, show(b.efforts), show(b.flows), ", ".join(dict.fromkeys(d or "?" for d in b.domains)))
            for b in report.bonds]
    lines = ["  units of bonds:"]
    widths = [max([len(h)] + [len(r[i]) for r in rows]) for i, h in enumerate(("bond", "effort", "flow"))]
    lines.append(f"    {'bond':<{widths[0]}}  {'effort':<{widths[1]}}  {'flow':<{widths[2]}}  domain")
    for row in rows:
        lines.append(f"    {row[0]:<{widths[0]}}  {row[1]:<{widths[1]}}  {row[2]:<{widths[2]}}  {row[3]}".rstrip())
    inferred = [(n, u) for n, u in report.quantities.items() if n not in report.declared]
    if inferred:
        lines.append("  inferred units:")
        width = max(len(n) for n, _ in inferred)
        lines += [f"    {n:<{width}}  {u.text}" for n, u in inferred]
    return "\n".join(lines)


__all__ += ["domain_of"]
