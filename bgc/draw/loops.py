"""Zero-order causal paths: the algebraic loops of a causal bond graph, found on its bond variables.

Each bond carries an effort and a flow; causality says which end computes which.  Every element
then computes its outputs from its inputs by its causal form: a junction passes efforts to
efforts and flows to flows, a transformer or gyrator passes its input on one port to its output
on the other, an R element relates the two variables of its own bonds, and a modulus (``MGY
motor: r = K * field.f``) makes every output of the modulated element depend on the variables it
mentions, through any chain of signals.  Storage elements in integral causality and declared
states break the chain (their outputs follow from integrated states), and so does a storage
element in derivative causality (its output is a derivative, not an algebraic function).  A
strongly connected set of bond variables in this graph is an algebraic loop: a causal path that
closes on itself without passing through an integration.
"""

from __future__ import annotations

from dataclasses import dataclass

from .. import ir
from ..causality import CausalModel
from ..elaborate import own_variables
from ..ir import ElementKind as K
from ..sorting import strongly_connected_components

__all__ = ["Loop", "algebraic_loops"]


@dataclass(frozen=True)
class Loop:
    """One algebraic loop: its bonds, their variables in it, and the modulations that close it."""

    bonds: tuple[str, ...]  # in the model's bond order
    variables: tuple[str, ...]  # 'b10.e', 'b11.e', ...
    modulations: tuple[tuple[str, str], ...]  # (element read, element modulated) signal connections in it


def algebraic_loops(causal: CausalModel) -> tuple[Loop, ...]:
    """The algebraic loops of ``causal``, in the order of their first bond."""
    graph = _VariableGraph(causal)
    loops = []
    for component in strongly_connected_components(graph.depends):
        members = set(component)
        if len(component) == 1 and component[0] not in graph.depends[component[0]]:
            continue
        loops.append(graph.loop(members))
    return tuple(sorted(loops, key=lambda loop: graph.order[loop.bonds[0]]))


class _VariableGraph:
    """Bond variables (2k: effort of bond k, 2k + 1: its flow) and what each is computed from."""

    def __init__(self, causal: CausalModel):
        self.causal = causal
        self.model = causal.model
        self.bonds = list(self.model.bonds)
        self.order = {b.name: k for k, b in enumerate(self.bonds)}
        self.elements = {e.name: e for e in self.model.elements}
        self.signals = {s.name: s for s in self.model.signals}
        self.bonds_at: dict[str, list[int]] = {e.name: [] for e in self.model.elements}
        for k, bond in enumerate(self.bonds):
            self.bonds_at[bond.tail].append(k)
            self.bonds_at[bond.head].append(k)
        self.depends: list[list[int]] = [[] for _ in range(2 * len(self.bonds))]
        self.modulated_by: dict[tuple[int, int], tuple[str, str]] = {}
        for element in self.model.elements:
            self._element(element)
        for targets in self.depends:
            targets.sort()

    # -- causal forms --
    def _gets_effort(self, k: int, node: str) -> bool:
        return self.causal.receives_effort(self.bonds[k], node)

    def _input(self, k: int, node: str) -> int:
        return 2 * k if self._gets_effort(k, node) else 2 * k + 1

    def _output(self, k: int, node: str) -> int:
        return 2 * k + 1 if self._gets_effort(k, node) else 2 * k

    def _element(self, element: ir.Element) -> None:
        name, bonds = element.name, self.bonds_at[element.name]
        for k in bonds:
            out = self._output(k, name)
            for j in self._structural_inputs(element, k, bonds):
                self._add(out, j)
            for j, source in self._modulation(element):
                self._add(out, j)
                self.modulated_by[(out, j)] = (source, name)

    def _structural_inputs(self, element: ir.Element, k: int, bonds: list[int]) -> list[int]:
        """The inputs of ``element`` that its output on bond ``k`` is an algebraic function of."""
        name, out = element.name, self._output(k, element.name)
        if element.kind.is_junction:  # efforts to efforts, flows to flows
            return [self._input(j, name) for j in bonds if j != k and self._input(j, name) % 2 == out % 2]
        if element.kind.is_two_port:
            return [self._input(j, name) for j in bonds if j != k]
        if element.kind is K.R:
            return [self._input(j, name) for j in bonds]
        return []  # sources, sensors, storage elements (integrated or differentiated)

    def _add(self, out: int, source: int) -> None:
        if source not in self.depends[out]:
            self.depends[out].append(source)

    # -- modulation through signals --
    def _modulation(self, element: ir.Element) -> list[tuple[int, str]]:
        """Bond variables (and the element they belong to) that a modulus or law of ``element`` reads."""
        found: dict[int, str] = {}
        seen: set[str] = set()
        for relation in element.relations:
            for ref in relation.expr.refs:
                self._resolve(ref.name, element.name, found, seen)
        return sorted(found.items())

    def _resolve(self, name: str, reader: str, found: dict[int, str], seen: set[str]) -> None:
        if name in seen:
            return
        seen.add(name)
        signal = self.signals.get(name)
        if signal is not None:
            if signal.expr is not None:
                for ref in signal.expr.refs:
                    self._resolve(ref.name, reader, found, seen)
            return
        owner, _, variable = name.rpartition(".")
        if owner == reader or owner not in self.elements:
            return
        variable_node = self._port_variable(self.elements[owner], variable)
        if variable_node is not None:
            found[variable_node] = owner

    def _port_variable(self, element: ir.Element, variable: str) -> int | None:
        """The bond variable that ``element.variable`` names (None for a state ``q``/``p``)."""
        bonds = self.bonds_at[element.name]
        if variable not in own_variables(element.kind, element.ports, element.dimension) or not bonds:
            return None
        family = variable[0]
        if family not in "ef":
            return None
        if element.kind.is_junction:  # the common variable comes in on the junction's strong bond
            strong = [k for k in bonds if self._gets_effort(k, element.name) is (element.kind is K.ZERO)]
            k = strong[0] if strong else bonds[0]
        else:  # 'e2' of a two-port or field is its port 2; a multibond's component 'f_2' is its one bond
            numbered = element.kind.is_two_port or element.ports > 1
            port = variable[1:] if numbered else ""
            k = next((j for j in bonds if self._port(j, element.name) == port), bonds[0])
        return 2 * k + (family == "f")

    def _port(self, k: int, node: str) -> str:
        bond = self.bonds[k]
        return bond.tail_port if bond.tail == node else bond.head_port

    def loop(self, members: set[int]) -> Loop:
        bonds = sorted({v // 2 for v in members})
        variables = tuple(f"{self.bonds[v // 2].name}.{'ef'[v % 2]}" for v in sorted(members))
        modulations = sorted({pair for (out, j), pair in self.modulated_by.items() if out in members and j in members})
        return Loop(tuple(self.bonds[k].name for k in bonds), variables, tuple(modulations))
