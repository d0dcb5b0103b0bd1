"""Causality assignment: the Sequential Causality Assignment Procedure (Karnopp & Rosenberg).

Every bond gets a causal stroke at one end; the element at the stroke end receives the effort,
the element at the other end receives the flow.  The procedure:

1. fixed causality: sources, detectors, source-sensors and strokes the user fixed, each propagated
   through the junction structure (0- and 1-junctions, TF, GY) as far as it forces;
2. preferred integral causality for each C and I element in turn, propagated; a storage element
   whose bond was already forced the other way takes derivative causality;
3. R elements with a preferred form (a law given as ``f = ...`` or ``e = ...``), propagated;
4. any bond still free is chosen (R elements first), revealing a zero-order causal path
   (an algebraic loop), and propagated; repeated until every bond has a stroke.

Junction rules are enforced, not assumed: at a 0-junction exactly one bond brings the effort in,
at a 1-junction exactly one bond brings the flow in.  Conflicts are reported with the junction,
the elements whose causality met there, and their source lines.
"""

from __future__ import annotations

from collections import deque
from collections.abc import Mapping
from dataclasses import dataclass
from enum import Enum
from types import MappingProxyType

from . import ir
from .collection import fewer_collections
from .diagnostics import BgcError, Diagnostic, Note
from .elaborate import describe
from .ir import ElementKind as K
from .ir import Stroke

__all__ = ["Causality", "CausalModel", "assign_causality", "receives_effort", "format_causality"]


class Causality(Enum):
    INTEGRAL = "integral"
    DERIVATIVE = "derivative"


@dataclass(frozen=True)
class CausalModel:
    """The model with a causal stroke on every bond and the causality of every storage element."""

    model: ir.Model
    strokes: Mapping[str, Stroke]
    storage: Mapping[str, Causality]
    decisions: tuple[str, ...]
    causes: Mapping[str, str]  # bond -> the element (or bond) whose causality forced its stroke

    def receives_effort(self, bond: ir.Bond, node: str) -> bool:
        return receives_effort(bond, node, self.strokes[bond.name])


def receives_effort(bond: ir.Bond, node: str, stroke: Stroke) -> bool:
    """True when the causal stroke of ``bond`` is at ``node``'s end: ``node`` gets the effort."""
    return (stroke is Stroke.HEAD and bond.head == node) or (stroke is Stroke.TAIL and bond.tail == node)


def _stroke_at(bond: ir.Bond, node: str, at_node: bool) -> Stroke:
    """The stroke that puts the causal stroke at ``node`` (``at_node``) or at the other end."""
    node_end = Stroke.HEAD if bond.head == node else Stroke.TAIL
    other_end = Stroke.TAIL if node_end is Stroke.HEAD else Stroke.HEAD
    return node_end if at_node else other_end


class _Conflict(Exception):
    def __init__(self, diagnostic: Diagnostic):
        super().__init__(diagnostic.message)
        self.diagnostic = diagnostic


class _Assigner:
    """Holds the strokes assigned so far, propagates them, and records why each was set."""

    def __init__(self, model: ir.Model):
        self.model = model
        self.elements = {e.name: e for e in model.elements}
        self.bonds = {b.name: b for b in model.bonds}
        self.bonds_at: dict[str, list[ir.Bond]] = {e.name: [] for e in model.elements}
        for b in model.bonds:
            self.bonds_at[b.tail].append(b)
            self.bonds_at[b.head].append(b)
        self.strokes: dict[str, Stroke] = {}
        self.causes: dict[str, str] = {}
        self.decisions: list[str] = []
        self.trail: list[str] = []  # bonds in the order their strokes were set, for undoing a choice

    def attempt(self, bonds: list[ir.Bond], node: str, node_gets_effort: bool, cause: str) -> _Conflict | None:
        """Set and propagate strokes that were a choice; if they lead to a conflict, undo all they
        set and return the conflict, so that the caller can take the other choice."""
        mark, decided = len(self.trail), len(self.decisions)
        try:
            for bond in bonds:
                self.set(bond, node, node_gets_effort, cause)
        except _Conflict as conflict:
            self.undo(mark, decided)
            return conflict
        return None

    def undo(self, mark: int, decided: int) -> None:
        """Forget every stroke set after the first ``mark`` and every decision after ``decided``."""
        for name in self.trail[mark:]:
            del self.strokes[name]
            del self.causes[name]
        del self.trail[mark:]
        del self.decisions[decided:]

    # -- primitive operations --
    def gets_effort(self, bond: ir.Bond, node: str) -> bool | None:
        stroke = self.strokes.get(bond.name)
        return None if stroke is None else receives_effort(bond, node, stroke)

    def set(self, bond: ir.Bond, node: str, node_gets_effort: bool, cause: str) -> None:
        """Set ``bond``'s stroke so that ``node`` receives effort (or flow), then propagate."""
        stroke = _stroke_at(bond, node, node_gets_effort)
        existing = self.strokes.get(bond.name)
        if existing is not None:
            if existing is not stroke:
                raise _Conflict(self._bond_conflict(bond, node, cause, node_gets_effort))
            return
        self.strokes[bond.name] = stroke
        self.causes[bond.name] = cause
        self.trail.append(bond.name)
        self._propagate(bond, cause)

    def _propagate(self, start: ir.Bond, cause: str) -> None:
        queue = deque([start.tail, start.head])
        while queue:
            node = queue.popleft()
            element = self.elements[node]
            for bond, gets_effort in self._forced(element):
                if bond.name not in self.strokes:
                    self.strokes[bond.name] = _stroke_at(bond, node, gets_effort)
                    self.causes[bond.name] = cause
                    self.trail.append(bond.name)
                    queue.extend((bond.tail, bond.head))

    # -- junction structure rules --
    def _forced(self, element: ir.Element) -> list[tuple[ir.Bond, bool]]:
        """Bonds whose stroke the rule of ``element`` now forces, with 'element gets effort'."""
        bonds = self.bonds_at[element.name]
        known = [(b, self.gets_effort(b, element.name)) for b in bonds]
        free = [b for b, g in known if g is None]
        if not free:
            self._check_rule(element, known)
            return []
        if element.kind is K.ZERO:
            return self._junction_forced(element, known, free, strong_gets_effort=True)
        if element.kind is K.ONE:
            return self._junction_forced(element, known, free, strong_gets_effort=False)
        if element.kind in (K.TF, K.MTF) and len(bonds) == 2 and len(free) == 1:
            other = next(g for b, g in known if g is not None)
            return [(free[0], not other)]
        if element.kind in (K.GY, K.MGY) and len(bonds) == 2 and len(free) == 1:
            other = next(g for b, g in known if g is not None)
            return [(free[0], other)]
        return []

    def _junction_forced(self, element, known, free, strong_gets_effort: bool):
        """0-junction: one bond brings effort in; 1-junction: one bond brings flow in.

        ``strong_gets_effort`` is what the junction receives on its single strong bond
        (effort at a 0-junction, flow -- i.e. not effort -- at a 1-junction)."""
        strong = [b for b, g in known if g is strong_gets_effort]
        if len(strong) > 1:
            raise _Conflict(self._junction_conflict(element, strong))
        if len(strong) == 1:
            return [(b, not strong_gets_effort) for b in free]
        if len(free) == 1:
            return [(free[0], strong_gets_effort)]
        return []

    def _check_rule(self, element: ir.Element, known) -> None:
        if element.kind in (K.ZERO, K.ONE):
            strong_gets_effort = element.kind is K.ZERO
            strong = [b for b, g in known if g is strong_gets_effort]
            if len(strong) != 1:
                raise _Conflict(self._junction_conflict(element, strong or [b for b, _ in known]))
        elif element.kind.is_two_port and len(known) == 2:
            a, b = known[0][1], known[1][1]
            ok = (a != b) if element.kind in (K.TF, K.MTF) else (a == b)
            if not ok:
                raise _Conflict(self._two_port_conflict(element, [b for b, _ in known]))

    # -- messages --
    def _origin_notes(self, bonds: list[ir.Bond]) -> list[Note]:
        notes = []
        for bond in bonds:
            cause = self.causes.get(bond.name, "")
            element = self.elements.get(cause)
            where = element.span if element is not None else bond.span
            who = describe(element.kind, element.name) if element is not None else f"the stroke fixed on '{cause}'"
            notes.append(Note(f"{who} determines bond '{bond.name}'", where))
        return notes

    def _junction_conflict(self, element: ir.Element, bonds: list[ir.Bond]) -> Diagnostic:
        imposed = "effort" if element.kind is K.ZERO else "flow"
        causes = sorted({self.causes.get(b.name, b.name) for b in bonds})
        who = " and ".join(f"'{c}'" for c in causes)
        message = (f"causal conflict at {describe(element.kind, element.name)}: {who} "
                   f"{'both ' if len(causes) == 2 else ''}impose {imposed}")
        if len(bonds) == 0 or len(causes) == 1 and len(bonds) > 1:
            message = f"causal conflict at {describe(element.kind, element.name)}: {len(bonds)} bonds impose {imposed}"
        return Diagnostic(message, element.span, tuple(self._origin_notes(bonds)))

    def _two_port_conflict(self, element: ir.Element, bonds: list[ir.Bond]) -> Diagnostic:
        rule = ("one port must receive effort and the other flow" if element.kind in (K.TF, K.MTF)
                else "both ports must receive effort, or both flow")
        return Diagnostic(f"causal conflict at {describe(element.kind, element.name)}: {rule}",
                          element.span, tuple(self._origin_notes(bonds)))

    def _bond_conflict(self, bond: ir.Bond, node: str, cause: str, node_gets_effort: bool) -> Diagnostic:
        """A fixed causality meets a bond already forced the other way by ``earlier``."""
        element = self.elements.get(cause) or self.elements[node]
        earlier = self.elements.get(self.causes.get(bond.name, ""))
        other = self.elements[bond.head if bond.tail == node else bond.tail]
        imposed = "flow" if node_gets_effort else "effort"
        place = (f"at {describe(other.kind, other.name)}" if other.kind.is_junction or other.kind.is_two_port
                 else f"on bond '{bond.name}'")
        first = describe(earlier.kind, earlier.name) if earlier else f"the stroke fixed on '{self.causes[bond.name]}'"
        message = (f"causal conflict {place}: {first} and {describe(element.kind, element.name)} "
                   f"both impose {imposed}")
        notes = [Note(f"{first} is declared here", earlier.span)] if earlier else []
        notes.append(Note(f"they meet on bond '{bond.name}'", bond.span))
        return Diagnostic(message, element.span, tuple(notes))


# ---- the procedure --------------------------------------------------------------------------

#: one-ports of fixed causality: does the element receive effort on its bond?
_FIXED = {K.SE: False, K.MSE: False, K.SF: True, K.MSF: True, K.DE: True, K.DF: False}


def _ss_receives_effort(element: ir.Element) -> bool | None:
    """A source-sensor with ``f = ...`` is an effort sink (imposes effort): it receives flow."""
    if element.relation("f") is not None:
        return False
    if element.relation("e") is not None:
        return True
    return None


def _integral_receives_effort(kind: K) -> bool:
    """Integral causality: a C receives flow (computes effort), an I receives effort."""
    return kind is K.I


def _r_preference(element: ir.Element) -> bool | None:
    """An R given as ``f = phi(e)`` prefers to receive effort; ``e = phi(f)`` to receive flow."""
    if element.ports > 1:
        families = {r.variable.rstrip("0123456789") for r in element.relations}
        return True if families == {"f"} else False if families == {"e"} else None
    if element.relation("f") is not None:
        return True
    if element.relation("e") is not None:
        return False
    return None


@fewer_collections
def assign_causality(model: ir.Model) -> CausalModel:
    """Run SCAP on ``model``; raise ``BgcError`` on a causal conflict of fixed causalities."""
    assigner = _Assigner(model)
    try:
        _fixed(assigner)
        storage = _storage(assigner)
        _resistors(assigner)
        _remaining(assigner)
    except _Conflict as conflict:
        raise BgcError([conflict.diagnostic]) from None
    _final_check(assigner)
    ordered = {b.name: assigner.strokes[b.name] for b in model.bonds}
    return CausalModel(model, MappingProxyType(ordered), MappingProxyType(dict(sorted(storage.items()))),
                       tuple(assigner.decisions), MappingProxyType(dict(sorted(assigner.causes.items()))))


def _fixed(a: _Assigner) -> None:
    for bond in a.model.bonds:
        if bond.fixed_stroke is not None:
            node = bond.head if bond.fixed_stroke is Stroke.HEAD else bond.tail
            a.set(bond, node, True, bond.name)
    for element in a.model.elements:
        gets_effort = _FIXED.get(element.kind)
        if element.kind is K.SS:
            gets_effort = _ss_receives_effort(element)
        if gets_effort is None:
            continue
        for bond in a.bonds_at[element.name]:
            a.set(bond, element.name, gets_effort, element.name)


def _storage(a: _Assigner) -> dict[str, Causality]:
    result: dict[str, Causality] = {}
    for element in a.model.elements:
        if not element.kind.is_storage:
            continue
        wanted = _integral_receives_effort(element.kind)
        bonds = a.bonds_at[element.name]
        forced = [b for b in bonds if a.gets_effort(b, element.name) is not None]
        if any(a.gets_effort(b, element.name) is not wanted for b in forced):
            result[element.name] = Causality.DERIVATIVE
            causes = sorted({a.causes[b.name] for b in forced})
            reason = " and ".join(
                f"the causal stroke fixed on bond '{c}'" if c in a.bonds
                else f"the causality of {describe(a.elements[c].kind, c)}" for c in causes)
            a.decisions.append(f"{describe(element.kind, element.name)} has derivative causality: "
                               f"{reason} determines its {'flow' if wanted else 'effort'}")
            for bond in bonds:
                if a.gets_effort(bond, element.name) is None:
                    a.set(bond, element.name, not wanted, element.name)
            continue
        conflict = a.attempt(bonds, element.name, wanted, element.name)
        if conflict is None:
            result[element.name] = Causality.INTEGRAL
            continue
        result[element.name] = Causality.DERIVATIVE  # integral causality cannot be completed
        a.decisions.append(f"{describe(element.kind, element.name)} has derivative causality: integral "
                           f"causality would lead to a {conflict.diagnostic.message}")
        for bond in bonds:
            a.set(bond, element.name, not wanted, element.name)
    return result


def _resistors(a: _Assigner) -> None:
    for element in a.model.elements:
        if element.kind is not K.R:
            continue
        preference = _r_preference(element)
        for bond in a.bonds_at[element.name]:
            current = a.gets_effort(bond, element.name)
            if preference is not None and current is None:
                if a.attempt([bond], element.name, preference, element.name) is not None:
                    a.set(bond, element.name, not preference, element.name)
                    current = not preference
            if preference is not None and current is not None and current is not preference:
                form = "f = phi(e)" if preference else "e = phi(f)"
                a.decisions.append(f"{describe(element.kind, element.name)} is given as {form} but the "
                                   f"junction structure makes it receive {'flow' if preference else 'effort'}: "
                                   f"its law is inverted")


#: choices of the last phase tried before a graph is declared causally inconsistent; a depth-first
#: search over the free bonds' two strokes finds a consistent one if it exists, and rarely backtracks
MAX_CAUSAL_ATTEMPTS = 100_000


@dataclass
class _Choice:
    """A free bond whose stroke was chosen: where the trail stood, and the options left."""

    bond: ir.Bond
    node: str
    options: list[bool]  # node receives effort?
    mark: int
    decided: int
    next_r: int  # where the scan for free bonds stood
    next_any: int


def _remaining(a: _Assigner) -> None:
    """Bonds still free after storage and R preferences: choose, preferring R elements and their
    receiving flow, propagate, and backtrack (depth first) when a choice leads to a conflict."""
    choices: list[_Choice] = []
    first: _Conflict | None = None
    attempts = 0
    r_bonds = [b for b in a.model.bonds if a.elements[b.head].kind is K.R or a.elements[b.tail].kind is K.R]
    while (choice := _next_choice(a, r_bonds, choices[-1] if choices else None)) is not None:
        choices.append(choice)
        while True:
            top = choices[-1]
            if not top.options:
                choices.pop()
                if not choices or attempts >= MAX_CAUSAL_ATTEMPTS:
                    raise first
                a.undo(choices[-1].mark, choices[-1].decided)  # take the earlier choice's other option
                continue
            receives_effort = top.options.pop(0)
            attempts += 1
            conflict = a.attempt([top.bond], top.node, receives_effort, top.node)
            if conflict is None:
                _decided(a, top, receives_effort)
                break
            first = first or conflict


def _next_choice(a: _Assigner, r_bonds: list[ir.Bond], last: _Choice | None) -> _Choice | None:
    """The first free bond at an R element (in bond order), else the first free bond.

    Every bond before the previous choice's positions was stroked when it was made, and stays so
    while that choice stands, so the scan resumes there: each list is walked once in all (a large
    resistive network has hundreds of free bonds)."""
    bonds = a.model.bonds
    next_r, next_any = (last.next_r, last.next_any) if last else (0, 0)
    while next_r < len(r_bonds) and r_bonds[next_r].name in a.strokes:
        next_r += 1
    while next_any < len(bonds) and bonds[next_any].name in a.strokes:
        next_any += 1
    if next_any == len(bonds):
        return None
    r_bond = r_bonds[next_r] if next_r < len(r_bonds) else None
    bond = r_bond or bonds[next_any]
    node = bond.head if a.elements[bond.head].kind is K.R else bond.tail if r_bond else bond.head
    return _Choice(bond, node, [False, True], len(a.trail), len(a.decisions), next_r, next_any)


def _decided(a: _Assigner, choice: _Choice, receives_effort: bool) -> None:
    element = a.elements[choice.node]
    why = " (receiving flow leads to a causal conflict)" if receives_effort else ""
    a.decisions.append(
        f"bond '{choice.bond.name}' had no causality forced after the storage elements: a zero-order causal "
        f"path (algebraic loop) runs through it; {describe(element.kind, element.name)} chosen to receive "
        f"{'effort' if receives_effort else 'flow'}{why}")


def _final_check(a: _Assigner) -> None:
    errors = []
    for element in a.model.elements:
        known = [(b, a.gets_effort(b, element.name)) for b in a.bonds_at[element.name]]
        try:
            a._check_rule(element, known)
        except _Conflict as conflict:
            errors.append(conflict.diagnostic)
    if errors:
        raise BgcError(errors)


# ---- report ---------------------------------------------------------------------------------


def format_causality(causal: CausalModel) -> str:
    """Every bond with its causal stroke side, and the causality of every storage element."""
    model = causal.model
    width = max((len(b.name) for b in model.bonds), default=4)
    lines = [f"causality of model {model.name}", "bonds (stroke at the end that receives effort):"]
    for bond in model.bonds:
        stroke = causal.strokes[bond.name]
        arrow = "->|" if stroke is Stroke.HEAD else "|->"
        tail = bond.tail + (f".{bond.tail_port}" if bond.tail_port else "")
        head = bond.head + (f".{bond.head_port}" if bond.head_port else "")
        effort_to = bond.head if stroke is Stroke.HEAD else bond.tail
        lines.append(f"  {bond.name:<{width}}  {tail} {arrow} {head}    effort into {effort_to}")
    lines.append("storage elements:")
    for name, causality in causal.storage.items():
        element = model.element(name)
        lines.append(f"  {element.kind.value} {name}: {causality.value} causality")
    if causal.decisions:
        lines.append("decisions:")
        lines += [f"  - {d}" for d in causal.decisions]
    return "\n".join(lines)


