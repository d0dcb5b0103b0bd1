"""A scene as Graphviz DOT text, laid out left to right as bond graphs are drawn in the literature.

Layout: the junction structure, the two-ports and the sources form the left-to-right chain (an
edge's direction is the bond's power direction, so power flows mostly rightwards; a source sits
on the far side of the junction it feeds); a one-port C, I, R, detector or source-sensor hangs
below or above its junction (same rank, held next to it by an unframed cluster: the first below,
the second above, any further ones to the right), as in textbook figures.  A bond is an edge
with a half arrow (``lvee``) at its head; after causality its causal stroke (``tee``) sits at
the end that receives the effort: ``teelvee`` at the head, ``tee`` at the tail.  A multibond is
a double line (Graphviz's two-colour edge).  Signal connections are dashed arrows.  Those into
blocks and integrators rank them; those into elements move no rank: they are edges of weight 0
along the ranks the bonds set (a feedback is laid out from its target back to its source and
enters its target from below, so it runs under the graph), or, into a hanging one-port
or within one rank, no constraint at all.  Bond numbers on bonds within a rank are external
labels (``xlabel``), which dot places beside the line rather than on it.  The text is
deterministic: everything is emitted in the model's order.
"""

from __future__ import annotations

from ..ir import ElementKind as K
from ..ir import Stroke
from .scene import CONFLICT, DERIVATIVE, LOOP, BondLine, Cluster, Node, Scene, SignalLine

__all__ = ["to_dot", "COLOURS"]

#: Highlight -> (line colour, fill colour), from ColorBrewer's colour-blind safe palettes.
COLOURS = {DERIVATIVE: ("#762a83", "#e7d4e8"), LOOP: ("#2166ac", "#d1e5f0"), CONFLICT: ("#d7191c", "#fddbc7")}
FONT = "Helvetica"
_LEAF_KINDS = (K.C, K.I, K.R, K.SS, K.DE, K.DF)
_SOURCE_KINDS = (K.SE, K.SF, K.MSE, K.MSF)
_SIGNAL_COLOUR = "#4d4d4d"


class _Html(str):
    """An HTML-like label, written between angle brackets instead of quotes."""


def to_dot(scene: Scene, dpi: int | None = None) -> str:
    """The DOT text of ``scene``; ``dpi`` sets the resolution of raster output (PNG)."""
    writer = _Writer(scene)
    lines = [f"digraph {_quote(scene.name)} {{", *_graph_attributes(scene, dpi)]
    lines += writer.body("", 1)
    lines += [f"  {line}" for line in writer.signal_lines()]
    lines.append("}")
    return "\n".join(lines) + "\n"


def _graph_attributes(scene: Scene, dpi: int | None) -> list[str]:
    graph = {"rankdir": "LR", "newrank": "true", "nodesep": "0.3", "ranksep": "0.45", "fontname": FONT,
             "fontsize": "11", "labelloc": "b", "labeljust": "l", "label": _caption(scene)}
    if dpi is not None:
        graph["dpi"] = str(dpi)
    node = {"shape": "plaintext", "fontname": FONT, "fontsize": "12", "margin": "0.03,0.02",
            "height": "0.25", "width": "0.25"}
    edge = {"fontname": FONT, "fontsize": "9", "fontcolor": "#333333", "arrowsize": "0.9", "dir": "both",
            "arrowtail": "none"}
    return [f"  graph [{_attributes(graph)}];", f"  node [{_attributes(node)}];", f"  edge [{_attributes(edge)}];"]


def _caption(scene: Scene) -> str:
    """The figure caption under the graph: the model and, for each highlight, a coloured key."""
    rows = [f'<tr><td align="left">{_html(scene.title)}</td></tr>']
    for row in scene.legend:
        line, _ = COLOURS[row.highlight]
        key = "\u2501\u2501" if row.highlight == LOOP else "\u25a0"  # a thick line for bonds, a square for elements
        rows.append(f'<tr><td align="left"><font color="{line}">{key} {_html(row.text)}</font></td></tr>')
    return _Html(f'<<table border="0" cellborder="0" cellspacing="3" cellpadding="1">{"".join(rows)}</table>>')


class _Writer:
    """Emits clusters recursively, each with its nodes, its hanging one-ports and its bonds."""

    def __init__(self, scene: Scene):
        self.scene = scene
        self.nodes = {n.id: n for n in scene.nodes}
        self.leaves = self._leaves()
        self.entered = self._entered()

    def _leaves(self) -> dict[str, list[BondLine]]:
        """Junction -> the bonds of the (at most two) one-ports hanging from it, in bond order; a
        junction's further one-ports join the chain on its right."""
        leaves: dict[str, list[BondLine]] = {}
        for line in self.scene.bonds:
            for leaf, anchor in ((line.bond.head, line.bond.tail), (line.bond.tail, line.bond.head)):
                if self._hangs(self.nodes[leaf], self.nodes[anchor]) and len(leaves.get(anchor, [])) < 2:
                    leaves.setdefault(anchor, []).append(line)
                    break
        return leaves

    @staticmethod
    def _hangs(leaf: Node, anchor: Node) -> bool:
        return (leaf.kind in _LEAF_KINDS and leaf.ports == 1 and anchor.kind is not None
                and anchor.kind.is_junction and leaf.cluster == anchor.cluster)

    def body(self, prefix: str, depth: int) -> list[str]:
        pad = "  " * depth
        lines = []
        for cluster in (c for c in self.scene.clusters if c.parent == prefix):
            lines += self._cluster(cluster, depth)
        lines += [pad + _node(n) for n in self.scene.nodes if n.cluster == prefix]
        for anchor, bonds in self.leaves.items():
            if self.nodes[anchor].cluster == prefix:
                lines.append(pad + _star(anchor, bonds))
        lines += [pad + self._bond(b) for b in self.scene.bonds if b.cluster == prefix]
        return lines

    def _cluster(self, cluster: Cluster, depth: int) -> list[str]:
        pad = "  " * depth
        attributes = {"id": f"cluster:{cluster.prefix[:-1]}", "label": _Html(f"<{_html(cluster.label)}>"),
                      "labeljust": "l", "style": "rounded,dashed",
                      "color": "#8c8c8c", "fontcolor": "#4d4d4d", "fontsize": "10"}
        head = f"{pad}subgraph {_quote('cluster_' + cluster.prefix[:-1])} {{"
        return [head, f"{pad}  graph [{_attributes(attributes)}];", *self.body(cluster.prefix, depth + 1), pad + "}"]

    def _bond(self, line: BondLine) -> str:
        """One bond, drawn from its tail to its head or, where the layout wants it, reversed.

        Graphviz clips a half arrow on the left or right of the edge as drawn, so a reversed edge
        takes the right half (``rvee``) to keep the barb on the left of the power direction."""
        bond = line.bond
        reverse = self._reversed(line)
        head_end = ("tee" if line.stroke is Stroke.HEAD else "") + ("rvee" if reverse else "lvee")
        tail_end = "tee" if line.stroke is Stroke.TAIL else "none"
        start, end, at_start, at_end = bond.tail, bond.head, tail_end, head_end
        if reverse:
            start, end, at_start, at_end = end, start, at_end, at_start
        colour, width = "black", 1.1
        if line.highlight:
            colour, width = COLOURS[line.highlight][0], 2.2
        if bond.dimension > 1:  # two parallel lines; Graphviz draws the tail's arrow in the second colour
            colour, width = f"{colour}:{colour}", width * 0.8
        attributes = {"id": f"bond:{bond.name}", "class": _classes("bond", line.highlight, _stroke_class(line)),
                      "label": line.label, "arrowhead": at_end, "arrowtail": at_start, "penwidth": f"{width:g}",
                      "color": colour,
                      "tooltip": f"{bond.name}: {_end(bond.tail, bond.tail_port)} -> {_end(bond.head, bond.head_port)}"}
        if line.highlight:
            attributes["fontcolor"] = COLOURS[line.highlight][0]
        if any(line in bonds for bonds in self.leaves.values()):  # within a rank: dot would centre it on the line
            attributes["xlabel"] = attributes.pop("label")
        return f"{_quote(start)} -> {_quote(end)} [{_attributes(attributes)}];"

    def _reversed(self, line: BondLine) -> bool:
        """Whether the edge runs against the power direction: to hang a one-port on its side of its
        anchor (within a star, dot puts an edge's head above its tail), or to put a source on the
        right of a junction that the chain already enters from the left."""
        bond = line.bond
        for anchor in (bond.tail, bond.head):
            bonds = self.leaves.get(anchor, [])
            if line in bonds:
                leaf = bond.head if bond.tail == anchor else bond.tail
                return (bonds.index(line) % 2 == 0) != (leaf == bond.tail)
        for source, anchor in ((bond.tail, bond.head), (bond.head, bond.tail)):
            if self.nodes[source].kind in _SOURCE_KINDS:
                return (source == bond.tail) == (anchor in self.entered)
        return False

    def _entered(self) -> set[str]:
        """Nodes that a chain bond other than a source's points into."""
        return {b.bond.head for b in self.scene.bonds if self.nodes[b.bond.tail].kind not in _SOURCE_KINDS
                and b not in self.leaves.get(b.bond.head, [])}

    def signal_lines(self) -> list[str]:
        groups = {leaf: anchor for anchor, bonds in self.leaves.items() for b in bonds
                  for leaf in (b.bond.tail, b.bond.head) if leaf != anchor}
        ranks = _Ranks(self._ranking_edges(), groups)
        return [self._signal(s, ranks) for s in self.scene.signals]

    def _ranking_edges(self) -> list[tuple[str, str]]:
        """The edges that set the ranks, as drawn (start -> end): bonds between ranks and signals
        into blocks and integrators.  A bond to a hanging one-port lies within a rank."""
        hanging = {id(b) for bonds in self.leaves.values() for b in bonds}
        edges = []
        for line in self.scene.bonds:
            if id(line) not in hanging:
                bond = line.bond
                edges.append((bond.head, bond.tail) if self._reversed(line) else (bond.tail, bond.head))
        edges += [(s.source, s.target) for s in self.scene.signals if self.nodes[s.target].role != "element"]
        return edges

    def _signal(self, line: SignalLine, ranks: _Ranks) -> str:
        """A dashed arrow.  Signals into blocks and integrators set their rank.  A signal into an
        element must not move it: where the ranks already put its target after its source (or,
        for a feedback, before it) the arrow is an edge of weight 0 in that direction, which
        changes no rank but lets dot route it rank by rank, round the graph rather than through
        it.  Into a hanging one-port (whose place its junction sets: a chain of virtual nodes would
        pull it out of line) or within one rank it does not constrain the layout at all."""
        colour = COLOURS[line.highlight][0] if line.highlight else _SIGNAL_COLOUR
        start, end, direction, constraint = line.source, line.target, "forward", "true"
        extra: dict[str, str] = {}
        if self.nodes[line.target].role == "element":
            if line.target in ranks.group:  # a hanging one-port keeps its place by its junction
                constraint = "false"
            elif ranks[line.source] < ranks[line.target]:
                extra["weight"] = "0"
            elif ranks[line.target] < ranks[line.source]:
                start, end, direction = line.target, line.source, "back"
                extra.update(weight="0", tailport="s")  # a feedback runs under the graph, into its target from below
            else:
                constraint = "false"
        arrows = {"arrowhead": "normal"} if direction == "forward" else {"arrowhead": "none", "arrowtail": "normal"}
        attributes = {"id": f"signal:{line.source}:{line.target}", "class": _classes("signal", line.highlight),
                      "style": "dashed", "dir": direction, **arrows, "arrowsize": "0.6", "color": colour,
                      "penwidth": "2" if line.highlight else "0.9", "constraint": constraint, **extra,
                      "tooltip": f"signal: {line.source} -> {line.target}"}
        return f"{_quote(start)} -> {_quote(end)} [{_attributes(attributes)}];"


class _Ranks:
    """An estimate of the ranks dot gives: the longest path to each node from the graph's
    sources, one rank per ``rank=same`` group, edges that close a cycle left out."""

    def __init__(self, edges: list[tuple[str, str]], groups: dict[str, str]):
        self.group = groups
        self.before: dict[str, list[str]] = {}
        for start, end in edges:
            a, b = groups.get(start, start), groups.get(end, end)
            if a != b:
                self.before.setdefault(b, []).append(a)
        self.rank: dict[str, int] = {}

    def __getitem__(self, node: str) -> int:
        start = self.group.get(node, node)
        on_path, stack = {start}, [(start, iter(self.before.get(start, ())))]
        while stack:  # depth first, without recursion: a chain may be long
            current, earlier = stack[-1]
            step = next((n for n in earlier if n not in self.rank and n not in on_path), None)
            if step is not None:
                on_path.add(step)
                stack.append((step, iter(self.before.get(step, ()))))
                continue
            stack.pop()
            on_path.discard(current)
            before = [self.rank[n] for n in self.before.get(current, ()) if n in self.rank]
            self.rank[current] = 1 + max(before, default=-1)
        return self.rank[start]


def _star(anchor: str, bonds: list[BondLine]) -> str:
    """A junction and its hanging one-ports: one rank, and an unframed cluster, which keeps them
    next to each other where a ``rank=same`` group alone lets other nodes in between."""
    ids = [anchor] + [b.bond.head if b.bond.tail == anchor else b.bond.tail for b in bonds]
    rank = "{rank=same; " + " ".join(f"{_quote(i)};" for i in ids) + "}"
    return (f"subgraph {_quote('cluster_star:' + anchor)} {{graph [id={_quote('star:' + anchor)}, "
            f'peripheries=0, label=""]; {rank}}}')


def _node(node: Node) -> str:
    attributes = {"id": f"{node.role}:{node.id}", "class": _classes(node.role, node.highlight), "label": _label(node),
                  "tooltip": node.id}
    if node.role != "element":
        attributes.update(shape="box", style="rounded", color=_SIGNAL_COLOUR, fontsize="10")
    if node.highlight:
        line, fill = COLOURS[node.highlight]
        attributes.update(shape="box", style="rounded,filled", color=line, fillcolor=fill, penwidth="1.5",
                          margin="0.08,0.03")
    return f"{_quote(node.id)} [{_attributes(attributes)}];"


def _label(node: Node) -> _Html:
    return _Html(_label_text(node))


def _label_text(node: Node) -> str:
    if node.kind is not None and node.kind.is_junction:
        return f'<<b>{node.symbol}</b><br/><font point-size="8" color="#666666">{_html(node.name)}</font>>'
    if node.role == "state":
        return f"<{node.symbol} {_html(node.name)}>"
    if node.role == "block":
        return f'<{_html(node.name)}<br/><font point-size="8" color="#666666">{_html(node.symbol)}</font>>'
    value = f'<br/><font point-size="9" color="#555555">{_html(node.value)}</font>' if node.value else ""
    return f"<{_html(node.symbol)} : {_html(node.name)}{value}>"


def _stroke_class(line: BondLine) -> str:
    return "" if line.stroke is None else f"stroke-{line.stroke.value}"


def _classes(*names: str) -> str:
    return " ".join(n for n in names if n)


def _end(node: str, port: str) -> str:
    return f"{node}.{port}" if port else node


def _attributes(attributes: dict[str, str]) -> str:
    return ", ".join(f"{k}={v if isinstance(v, _Html) else _quote(v)}" for k, v in attributes.items())


def _quote(text: str) -> str:
    return '"' + text.replace("\\", "\\\\").replace('"', '\\"') + '"'


def _html(text: str) -> str:
    return text.replace("&", "&amp;").replace("<", "&lt;").replace(">", "&gt;").replace('"', "&quot;")


