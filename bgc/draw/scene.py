"""What a bond-graph drawing shows: its nodes, bonds, signal connections, clusters and highlights.

Built from the flat IR and, when causality was assigned, the causal model.  Element nodes are
the bond-graph elements; a submodel instance with no bond-graph elements of its own (a PID
controller, a lag, a saturation) is one signal block; a state declared by ``der(...)`` outside
such blocks is an integrator.  Named signals are not drawn as nodes: a signal connection runs
from the element (block, integrator) whose variable a signal reads to the element whose modulus or
law uses it, through any chain of named signals.  Blocks and integrators that feed no element
are left out.  How it is laid out is the business of ``bgc.draw.dot``.
"""

from __future__ import annotations

import re
from collections.abc import Iterable
from dataclasses import dataclass, replace

import sympy

from .. import dsl, ir
from ..causality import Causality, CausalModel
from ..diagnostics import BgcError, Reporter
from ..elaborate import own_variables, principal_variable
from ..ir import Stroke
from .loops import Loop, algebraic_loops

__all__ = ["Node", "BondLine", "SignalLine", "Cluster", "LegendRow", "Scene", "build_scene",
           "DERIVATIVE", "LOOP", "CONFLICT"]

#: Highlight names, as the DOT classes and the legend use them.
DERIVATIVE, LOOP, CONFLICT = "derivative", "loop", "conflict"

#: Longest principal value or law printed under an element's name; longer ones are left out.
VALUE_WIDTH = 30


@dataclass(frozen=True)
class Node:
    id: str  # the flat name of the element, block or state
    role: str  # "element", "block" or "state"
    symbol: str  # 'I', '0', 'MTF', 'C(2)', 'I[3]'; a block's model name; '∫' for a state
    name: str  # the name shown, local to its cluster
    value: str  # second line: the principal value or law ('' when none or too long)
    cluster: str  # prefix of the instance it is drawn in ('water.'), '' at the top
    highlight: str  # '', DERIVATIVE or CONFLICT
    kind: ir.ElementKind | None = None  # None for blocks and states
    ports: int = 1


@dataclass(frozen=True)
class BondLine:
    bond: ir.Bond
    label: str  # bond number (name local to its cluster), with '[n]' for a multibond
    stroke: Stroke | None  # None when drawn acausal
    cluster: str  # innermost cluster holding both ends
    highlight: str  # '', LOOP or CONFLICT


@dataclass(frozen=True)
class SignalLine:
    source: str
    target: str
    highlight: str  # '' or LOOP


@dataclass(frozen=True)
class Cluster:
    prefix: str  # 'water.'
    label: str  # 'water (tube)'
    parent: str  # prefix of the enclosing cluster, '' at the top


@dataclass(frozen=True)
class LegendRow:
    highlight: str
    text: str


@dataclass(frozen=True)
class Scene:
    name: str
    title: str
    nodes: tuple[Node, ...]
    bonds: tuple[BondLine, ...]
    signals: tuple[SignalLine, ...]
    clusters: tuple[Cluster, ...]
    legend: tuple[LegendRow, ...]


def build_scene(model: ir.Model, causal: CausalModel | None = None, conflict: BgcError | None = None,
                flat: bool = False) -> Scene:
    """The drawing of ``model``: causal when ``causal`` is given, with ``conflict`` marked if SCAP failed."""
    loops = algebraic_loops(causal) if causal is not None else ()
    marked = _conflict_names(model, conflict) if conflict is not None else frozenset()
    names = [*(e.name for e in model.elements), *(s.name for s in model.signals), *(s.name for s in model.states)]
    kinds = _instance_models(model) if any("." in n for n in names) else {}  # only models with submodels
    clusters = () if flat else _clusters(model, kinds)
    prefixes = {c.prefix for c in clusters}
    signals = _SignalGraph(model, prefixes, kinds)
    nodes = tuple(_element_node(e, causal, marked, prefixes) for e in model.elements) + signals.nodes()
    bonds = _unambiguous(tuple(_bond_line(b, causal, loops, marked, prefixes) for b in model.bonds))
    modulations = {pair for loop in loops for pair in loop.modulations}
    lines = tuple(SignalLine(s, t, LOOP if (s, t) in modulations else "") for s, t in signals.lines())
    state = ("bond graph with a causal conflict" if conflict is not None
             else "causal bond graph" if causal is not None else "acausal bond graph")
    title = f"{model.name}: {model.description}" if model.description else model.name
    return Scene(model.name, f"{title} ({state})", nodes, bonds, lines, clusters,
                 _legend(model, causal, loops, conflict))


# ---- elements and bonds ---------------------------------------------------------------------


def _cluster_of(name: str, prefixes: Iterable[str]) -> str:
    """The innermost drawn cluster whose prefix ``name`` starts with."""
    return max((p for p in prefixes if name.startswith(p)), key=len, default="")


def _element_node(element: ir.Element, causal: CausalModel | None, marked: frozenset[str],
                  prefixes: set[str]) -> Node:
    cluster = _cluster_of(element.name, prefixes)
    highlight = CONFLICT if element.name in marked else ""
    if causal is not None and causal.storage.get(element.name) is Causality.DERIVATIVE:
        highlight = DERIVATIVE
    return Node(element.name, "element", _symbol(element), element.name[len(cluster):],
                _value(element, cluster), cluster, highlight, element.kind, element.ports)


def _symbol(element: ir.Element) -> str:
    symbol = element.kind.value
    if element.ports > 1 and not element.kind.is_two_port:
        symbol += f"({element.ports})"
    if element.dimension > 1 and not element.kind.is_junction:
        symbol += f"[{element.dimension}]"
    return symbol


def _value(element: ir.Element, cluster: str) -> str:
    """The principal value (``J_m``) or the laws (``f = ...``) of ``element``, short enough to print."""
    if not element.relations:
        return ""
    principal = principal_variable(element.kind)
    if len(element.relations) == 1 and element.relations[0].variable == principal:
        text = _expression(element.relations[0].expr.value)
    else:
        text = "; ".join(f"{r.variable} = {_expression(r.expr.value)}" for r in element.relations)
    for prefix in (element.name + ".", cluster):  # its own variables as bare 'e', then its cluster's names
        if prefix:
            text = re.sub(rf"(?<![\w.]){re.escape(prefix)}", "", text)
    return text if len(text) <= VALUE_WIDTH else ""


def _expression(value: sympy.Basic) -> str:
    if isinstance(value, sympy.MatrixBase):
        return str(value.tolist()).replace("**", "^")
    return str(value).replace("**", "^")


def _bond_line(bond: ir.Bond, causal: CausalModel | None, loops: tuple[Loop, ...], marked: frozenset[str],
               prefixes: set[str]) -> BondLine:
    cluster = _common_prefix(_cluster_of(bond.tail, prefixes), _cluster_of(bond.head, prefixes))
    label = _label(bond, cluster)
    highlight = CONFLICT if bond.name in marked else ""
    if any(bond.name in loop.bonds for loop in loops):
        highlight = LOOP
    stroke = causal.strokes[bond.name] if causal is not None else None
    return BondLine(bond, label, stroke, cluster, highlight)


def _unambiguous(lines: tuple[BondLine, ...]) -> tuple[BondLine, ...]:
    """Bond numbers local to their cluster where that is unique in the drawing, else the full names."""
    counts: dict[str, int] = {}
    for line in lines:
        counts[line.label] = counts.get(line.label, 0) + 1
    return tuple(line if counts[line.label] == 1 else replace(line, label=_label(line.bond, "")) for line in lines)


def _label(bond: ir.Bond, cluster: str) -> str:
    local = bond.name[len(cluster):] if bond.name.startswith(cluster) else bond.name
    return local + (f" [{bond.dimension}]" if bond.dimension > 1 else "")


def _common_prefix(a: str, b: str) -> str:
    """The innermost cluster holding two clusters: their longest common dotted prefix."""
    common = []
    for x, y in zip(a.split(".")[:-1], b.split(".")[:-1], strict=False):
        if x != y:
            break
        common.append(x + ".")
    return "".join(common)


# ---- clusters -------------------------------------------------------------------------------


def _clusters(model: ir.Model, kinds: dict[str, str]) -> tuple[Cluster, ...]:
    """One cluster per submodel instance with bond-graph elements, labelled 'name (model)'."""
    prefixes = set()
    for element in model.elements:
        parts = element.name.split(".")[:-1]
        prefixes.update(".".join(parts[:k]) + "." for k in range(1, len(parts) + 1))
    clusters = []
    for prefix in sorted(prefixes, key=lambda p: (p.count("."), p)):
        instance = prefix[:-1]
        parent = _cluster_of(instance, prefixes - {prefix})
        local = instance[len(parent):]
        label = f"{local} ({kinds[instance]})" if instance in kinds else local
        clusters.append(Cluster(prefix, label, parent))
    return tuple(clusters)


def _instance_models(model: ir.Model) -> dict[str, str]:
    """Flat instance name -> the name of the model it instantiates, read again from the sources."""
    definitions: dict[str, ir.ModelDef] = {}
    for path, text in model.sources:
        parsed = dsl.parse_into(text, path, Reporter())
        for definition in parsed.models if parsed is not None else ():
            definitions.setdefault(definition.name, definition)
    found: dict[str, str] = {}

    def visit(definition: ir.ModelDef, prefix: str) -> None:
        for element in definition.elements:
            if element.kind in definitions and prefix + element.name not in found:
                found[prefix + element.name] = element.kind
                visit(definitions[element.kind], f"{prefix}{element.name}.")

    if model.name in definitions:
        visit(definitions[model.name], "")
    return found


# ---- signals --------------------------------------------------------------------------------


class _SignalGraph:
    """Signal connections between drawn nodes: elements, signal blocks and integrators."""

    def __init__(self, model: ir.Model, prefixes: set[str], kinds: dict[str, str]):
        self.model = model
        self.prefixes = prefixes
        self.elements = {e.name: e for e in model.elements}
        self.signals = {s.name: s for s in model.signals}
        self.states = {s.name: s for s in model.states}
        self.blocks = self._blocks()
        self.kinds = kinds
        self.edges = self._edges()
        self.kept = self._feeding_elements()

    def _blocks(self) -> list[str]:
        """Outermost submodel instances that hold signals or states but no bond-graph element."""
        holders = {p for e in self.elements for p in _prefixes(e)}
        found = set()
        for name in [*self.signals, *self.states]:
            outer = next((p for p in _prefixes(name) if p not in holders), None)
            if outer is not None:
                found.add(outer)
        return sorted(found)

    def _block_of(self, name: str) -> str | None:
        return next((b for b in self.blocks if name.startswith(b + ".")), None)

    def _edges(self) -> dict[str, set[str]]:
        """Consumer node -> the nodes whose values it reads."""
        edges: dict[str, set[str]] = {}
        for element in self.model.elements:
            edges[element.name] = self._sources((r.expr for r in element.relations), element.name)
        for state in self.model.states:
            if self._block_of(state.name) is None:
                edges[state.name] = self._sources([state.derivative], state.name)
        for block in self.blocks:
            inside = [s.expr for s in self.model.signals if s.expr is not None and self._block_of(s.name) == block]
            inside += [s.derivative for s in self.model.states if self._block_of(s.name) == block]
            edges[block] = self._sources(inside, block)
        return edges

    def _sources(self, exprs: Iterable[ir.Expr], reader: str) -> set[str]:
        found: set[str] = set()
        seen: set[str] = set()
        for expr in exprs:
            for ref in expr.refs:
                self._resolve(ref.name, found, seen)
        found.discard(reader)
        return found

    def _resolve(self, name: str, found: set[str], seen: set[str]) -> None:
        if name in seen:
            return
        seen.add(name)
        block = self._block_of(name)
        if block is not None:
            found.add(block)
        elif name in self.states:
            found.add(name)
        elif name in self.signals:
            signal = self.signals[name]
            for ref in signal.expr.refs if signal.expr is not None else ():
                self._resolve(ref.name, found, seen)
        else:
            owner, _, variable = name.rpartition(".")
            element = self.elements.get(owner)
            if element is not None and variable in own_variables(element.kind, element.ports, element.dimension):
                found.add(owner)

    def _feeding_elements(self) -> set[str]:
        """Blocks and integrators from which a signal path leads to an element's modulus or law."""
        kept: set[str] = set()
        frontier = [s for e in self.elements for s in self.edges.get(e, ())]
        while frontier:
            node = frontier.pop()
            if node in self.elements or node in kept:
                continue
            kept.add(node)
            frontier.extend(self.edges.get(node, ()))
        return kept

    def nodes(self) -> tuple[Node, ...]:
        drawn = []
        for name in [*self.blocks, *self.states]:
            if name not in self.kept:
                continue
            cluster = _cluster_of(name, self.prefixes)
            if name in self.states:
                drawn.append(Node(name, "state", "∫", name[len(cluster):], "", cluster, ""))
            else:
                drawn.append(Node(name, "block", self.kinds.get(name, ""), name[len(cluster):], "", cluster, ""))
        return tuple(drawn)

    def lines(self) -> list[tuple[str, str]]:
        order = {name: k for k, name in enumerate([*self.elements, *self.blocks, *self.states])}
        drawn = set(self.elements) | self.kept
        pairs = [(source, target) for target, sources in self.edges.items() if target in drawn
                 for source in sources if source in drawn]
        return sorted(pairs, key=lambda p: (order[p[1]], order[p[0]]))


def _prefixes(name: str) -> list[str]:
    """Instance prefixes of a flat name, outermost first: 'a.b.c' -> ['a', 'a.b']."""
    parts = name.split(".")[:-1]
    return [".".join(parts[:k]) for k in range(1, len(parts) + 1)]


# ---- highlights -----------------------------------------------------------------------------


def _conflict_names(model: ir.Model, conflict: BgcError) -> frozenset[str]:
    """Elements and bonds of a causal conflict: those its message and notes name (quoted), and the
    bonds between two elements it names."""
    known = {e.name for e in model.elements} | {b.name for b in model.bonds}
    texts = [t for d in conflict.diagnostics for t in (d.message, *(n.message for n in d.notes))]
    named = {name for text in texts for name in re.findall(r"'([^']+)'", text) if name in known}
    between = {b.name for b in model.bonds if b.tail in named and b.head in named}
    return frozenset(named | between)


def _legend(model: ir.Model, causal: CausalModel | None, loops: tuple[Loop, ...],
            conflict: BgcError | None) -> tuple[LegendRow, ...]:
    rows = []
    if causal is not None:
        derivative = [n for n, c in causal.storage.items() if c is Causality.DERIVATIVE]
        order = {e.name: k for k, e in enumerate(model.elements)}
        if derivative:
            rows.append(LegendRow(DERIVATIVE, "derivative causality: " + ", ".join(sorted(derivative, key=order.get))))
    for loop in loops:
        rows.append(LegendRow(LOOP, "algebraic loop (zero-order causal path): " + ", ".join(loop.bonds)))
    if conflict is not None:
        rows += [LegendRow(CONFLICT, d.message) for d in conflict.diagnostics]
    return tuple(rows)
