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

from collections.abc import Mapping
from dataclasses import dataclass, replace
from types import MappingProxyType

from .. import ir, ode
from ..collection import fewer_collections
from ..diagnostics import BgcError, Diagnostic, Note, Severity, Span
from ..units import DIMENSIONLESS, WATT, Unit, parse_unit
from .model import BondVariables, ModelUnits
from .solver import Conflict, Site, Solver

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
_MAX_ORIGIN_NOTES = 3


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

    def unit(self, name: str) -> Unit | None:
        return self.quantities.get(name)

    def annotate(self, system: ode.OdeSystem) -> ode.OdeSystem:
        """``system`` with the inferred units on its states, parameters, inputs, constants and outputs.

        A unit the model declares stays as written; an inferred one is filled in where bgc left None.
        """
        def text(name: str, current: str | None) -> str | None:
            unit = self.quantities.get(name)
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
    solver.solve()
    _power_defaults(units)
    vocabulary = _Vocabulary(units.declared)
    errors = [_conflict_diagnostic(c, units, vocabulary) for c in _first_per_owner(solver.conflicts)]
    errors += _power_checks(units, vocabulary)
    warnings = _warnings(units, vocabulary) if strict else []
    if errors:
        raise BgcError(errors + warnings)
    return _report(model, units, vocabulary, warnings)


# ---- bonds: power and domains ----------------------------------------------------------------


def _domain_table() -> tuple[tuple[str, Unit, Unit], ...]:
    return tuple((name, parse_unit(e), parse_unit(f)) for name, e, f in DOMAINS)


def domain_of(effort: Unit | None, flow: Unit | None) -> str:
    """The domain of an effort and a flow: 'electrical', ..., 'power' for another power pair, '' if unknown."""
    if effort is None or flow is None:
        return ""
    for name, e, f in _domain_table():
        if effort.same_dimension(e) and flow.same_dimension(f):
            return name
    return "power" if (effort * flow).same_dimension(WATT) else ""


def _pseudo_efforts_and_flows() -> tuple[list[Unit], list[Unit]]:
    """Efforts and flows that may be half of a pseudo pair, where power decides nothing."""
    pseudo = [(e, f) for name, e, f in _domain_table() if "pseudo" in name]
    return [e for e, _ in pseudo] + [DIMENSIONLESS], [f for _, f in pseudo] + [DIMENSIONLESS]


def _power_defaults(units: ModelUnits) -> None:
    """A bond with only its effort (or flow) known gets the flow (effort) that makes a power.

    Not where the known half may be a pseudo bond graph's (a temperature with a heat flow, ...):
    there the graph does not determine the other half, and bgc does not guess it.
    """
    solver = units.solver
    open_efforts, open_flows = _pseudo_efforts_and_flows()
    changed = True
    while changed:
        changed = False
        for bond in units.bond_variables():
            for e, f in zip(bond.efforts, bond.flows, strict=True):
                eu, fu = solver.unit_of(e), solver.unit_of(f)
                if (eu is None) == (fu is None) or solver.find(e) == solver.find(f):
                    continue
                known, unknown, ambiguous = (eu, f, open_efforts) if fu is None else (fu, e, open_flows)
                if any(known.same_dimension(a) for a in ambiguous):
                    continue
                site = Site(f"the power of bond '{bond.bond.name}' (effort times flow is W)",
                            lambda b=bond: b.bond.span, f"bond {bond.bond.name}", kind="power")
                solver.set_default(unknown, WATT / known, site, from_=(f if fu is not None else e,))
                changed = True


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
    message = f"unit mismatch in {site.what}: expected {vocabulary.show(conflict.expected)}, " \
              f"got {vocabulary.show(conflict.got)}"
    notes = [*site.notes, *_origin_notes(units, conflict.variables, site, vocabulary)]
    return Diagnostic(message, site.span, tuple(notes))


def _origin_notes(units: ModelUnits, variables, site: Site | None, vocabulary: _Vocabulary) -> list[Note]:
    """Where the units of the variables in a mismatch come from: the site that set each, and the junctions."""
    solver: Solver = units.solver
    notes: list[Note] = []
    seen_sites: set[int] = set()
    seen_links: set[str] = set()
    for v in dict.fromkeys(variables):
        root = solver.find(v)
        origin = solver.origin.get(root)
        if origin is None:
            continue
        origin_site, origin_variable = origin
        if origin_site is site or id(origin_site) in seen_sites:
            continue
        seen_sites.add(id(origin_site))
        unit = vocabulary.show(solver.unit_of(v))
        text = (f"{solver.labels[v]} is declared [{unit}]" if origin_site.kind == "declared" else
                f"{solver.labels[v]} is {unit}, from {origin_site.what}")
        notes.append(Note(text, origin_site.span))
        for link in solver.path(v, origin_variable):
            if link.why not in seen_links:
                seen_links.add(link.why)
                notes.append(Note(link.why, link.span))
        if len(seen_sites) >= _MAX_ORIGIN_NOTES:
            break
    return notes




# ---- the report ------------------------------------------------------------------------------


#: Names for a derived unit the model itself does not write, after those it does.
_SI_WORDS = ("N", "Pa", "W", "V", "A", "Ohm", "F", "H", "C", "Wb", "S", "T", "m/s", "m^3/s", "kg/s", "m/s^2", "N*s",
             "N*m*s", "J")


class _Vocabulary:
    """Shows an inferred unit in the model's own words: ``V/A`` as ``Ohm`` if the model writes ``Ohm``."""

    def __init__(self, declared: list[tuple[str, Unit]]):
        self.units: list[Unit] = []
        for unit in [u for _, u in declared] + [parse_unit(w) for w in _SI_WORDS]:
            if unit.names and all(not u.same_dimension(unit) or not u.same_scale(unit) for u in self.units):
                self.units.append(unit)

    def show(self, unit: Unit | None) -> str:
        """The unit as a message shows it: in the model's words, 'dimensionless' for a pure number."""
        if unit is None:
            return "an unknown unit"
        if unit.dimensionless and unit.same_scale(DIMENSIONLESS) and not unit.names:
            return "dimensionless"
        return self.word(unit).text

    def word(self, unit: Unit) -> Unit:
        if len(unit.names) == 1 and unit.names[0][1] == 1:
            return unit  # already a single name: V, N, degC
        for candidate in self.units:
            if candidate.same_dimension(unit) and candidate.same_scale(unit) and candidate.offset == 0:
                return candidate
        return unit


def _report(model: ir.Model, units: ModelUnits, vocabulary: _Vocabulary, warnings) -> UnitReport:
    solver = units.solver
    quantities = {}
    declared = {name for name, _ in units.declared}
    for name in sorted(units.names):
        unit = solver.unit_of(units.names[name])
        if unit is not None and (name in declared or not _is_port_variable(name, units)):
            quantities[name] = _declared_unit(name, units) if name in declared else vocabulary.word(unit)
    bonds = []
    for bond in units.bond_variables():
        efforts = tuple(_word(solver.unit_of(v), vocabulary) for v in bond.efforts)
        flows = tuple(_word(solver.unit_of(v), vocabulary) for v in bond.flows)
        bonds.append(BondUnits(bond.bond.name, efforts, flows,
                               tuple(domain_of(e, f) for e, f in zip(efforts, flows, strict=True))))
    return UnitReport(model.name, MappingProxyType(quantities), frozenset(declared), tuple(bonds), tuple(warnings))


def _declared_unit(name: str, units: ModelUnits) -> Unit:
    return next(u for n, u in units.declared if n == name)


def _is_port_variable(name: str, units: ModelUnits) -> bool:
    """``R1.e``, ``j0.f``: names of bond variables (reported per bond), not quantities of their own."""
    head, _, rest = name.rpartition(".")
    return bool(head) and rest[:1] in ("e", "f") and name not in {n for n, _ in units.declared}


def _word(unit: Unit | None, vocabulary: _Vocabulary) -> Unit | None:
    return None if unit is None else vocabulary.word(unit)


def _warnings(units: ModelUnits, vocabulary: _Vocabulary) -> list[Diagnostic]:
    """With --strict-units: every quantity and bond whose unit the model leaves open."""
    m, solver, found = units.model, units.solver, []
    for word, items in (("parameter", m.parameters), ("input", m.inputs), ("signal", m.signals),
                        ("state", m.states), ("output", m.outputs)):
        for item in items:
            if solver.unit_of(units.names[item.name]) is None:
                found.append(_warning(f"the unit of {word} '{item.name}' is not determined: declare it with "
                                      f"[unit]", item.span))
    for bond in units.bond_variables():
        n = len(bond.efforts)
        open_ = [f"{word}{f' {k}' if n > 1 else ''}" for word, variables in (("effort", bond.efforts), ("flow", bond.flows))
                 for k, v in enumerate(variables, start=1) if solver.unit_of(v) is None]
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
