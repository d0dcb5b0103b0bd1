"""Random, well-posed linear bond graphs of three families, drawn deterministically from a seed.

* ``integral``: a tree of junctions, 0 and 1 alternating across a bond or a TF and alike across
  a GY, where every junction carries exactly one element that must bring its common variable
  in (a C or an Se at a 0-junction, an I or an Sf at a 1-junction) and any number that must not
  (R, a C or Se at a 1-junction, an I or Sf at a 0-junction).  Each junction then has a unique
  causal completion, so every storage is in integral causality and nothing is left to choose.
* ``dependent``: such a tree with dependent storages added: a second C at a 0-junction with a C,
  a second I at a 1-junction with an I, an Se at a 0-junction with a C, an Sf at a 1-junction
  with an I, an I behind a TF on a 1-junction with an I, a C behind a GY on a 1-junction with an I.
* ``loops``: an electrical-style network: nodes are 0-junctions (the ground node is left out),
  branches 1-junctions with series R (and a few C, I, Se), shunt elements on the nodes, extra
  branches closing meshes (bridges, ladders), and a TF or GY between nodes; resistor causality is
  then arbitrary, and the graph must have an algebraic loop.

A fraction of the C, I and R bonds point out of the element, sources point out of the source but
sometimes into it, and two-ports sit either way round with either bond direction, ports always
named.  Half the graphs have sources that vary in time (``A*sin(omega*t)``, ``A*cos(omega*t)``,
one ``omega`` per graph), some of them written as MSe or MSf driven by a top-level ``input``.
Every parameter is drawn log-uniformly in [0.1, 10].  A draw is checked by the reference
(regular pencil, invertible A, j omega not a pole, poles well separated from infinity) and by
the family's own property, and redrawn from the same random stream until it passes, so
``generate(family, seed)`` always returns the same valid graph.
"""

from __future__ import annotations

import random
from dataclasses import replace

import numpy
import scipy.sparse
import scipy.sparse.csgraph

from .blas import single_threaded
from .graph import Bond, Element, Graph
from .reference import CONDITION_LIMIT, IllPosed, descriptor

__all__ = ["FAMILIES", "MIN_ELEMENTS", "generate", "loop_sizes", "well_posed"]

FAMILIES = ("integral", "dependent", "loops")
MIN_ELEMENTS = 5
#: fraction of C, I and R bonds that point out of the element
OUTWARD = 0.3
#: fraction of source bonds that point into the source
REVERSED_SOURCE = 0.15
#: fraction of two-port bonds that point against the power flow through the two-port (out of port 1, into port 2)
REVERSED_TWO_PORT = 0.25
#: fraction of graphs whose sources vary in time
TIME_VARYING = 0.5
#: fraction of time-varying sources written as MSe/MSf driven by a top-level input
MODULATED = 0.3
MAX_ATTEMPTS = 500
#: one element in DAMPING_ROOM of a graph's size is kept for the R elements that damp it
DAMPING_ROOM = 8


def generate(family: str, seed: int, max_elements: int) -> Graph:
    """The well-posed graph of ``family`` for ``seed``, with 5 to ``max_elements`` elements."""
    with single_threaded():
        return _generate(family, seed, max_elements)


def _generate(family: str, seed: int, max_elements: int) -> Graph:
    rng = random.Random(f"{family}-{seed}")
    for _ in range(MAX_ATTEMPTS):
        size = rng.randint(MIN_ELEMENTS, max(MIN_ELEMENTS, max_elements))
        builder = _Builder(rng)
        _DRAW[family](builder, size - size // DAMPING_ROOM)
        _damp(builder, size)
        graph = builder.graph(f"g_{family}_{seed}", family, seed, 10 ** rng.uniform(-1, 1))
        if len(graph.elements) >= MIN_ELEMENTS and well_posed(graph) and _HAS_PROPERTY[family](graph):
            return graph
    raise RuntimeError(f"no well-posed {family} graph in {MAX_ATTEMPTS} draws for seed {seed}")


def _damp(b: _Builder, size: int) -> None:
    """Adds R elements while A is singular (a part of the graph has no unique steady state: an
    undamped LC cluster, a floating node) and room is left: each at a junction of the bond whose
    variables weigh most in A's null vector, where the missing dissipation is.

    In the tree families every junction already has the element that brings its common variable
    in, so an added R is forced and changes neither the storages' causality nor the loops."""
    while len(b) < size:
        try:
            d = descriptor(b.draft())
        except (IllPosed, KeyError):
            return
        _, singular, vt = numpy.linalg.svd(d.A)
        if not len(singular) or singular[0] < CONDITION_LIMIT * singular[-1]:
            return
        weights = [abs(vt[-1][d.index(f"b{k}.{v}")]) for k in range(len(d.graph.bonds)) for v in "ef"]
        bond = d.graph.bonds[int(numpy.argmax(weights)) // 2]
        ends = [n for n in (bond.tail, bond.head) if n in b.junction_kind]
        if not ends:
            return
        b.one_port("R", b.rng.choice(ends))


def well_posed(graph: Graph) -> bool:
    """True when the reference can serve for ``graph`` (see ``Descriptor.check_well_posed``)."""
    if len(graph.elements) < 2 or not any(e.kind in ("Se", "Sf") for e in graph.elements):
        return False
    try:
        descriptor(graph).check_well_posed()
    except (IllPosed, numpy.linalg.LinAlgError, KeyError):
        return False
    return True


def loop_sizes(graph: Graph) -> list[int] | None:
    """Sizes of the blocks of the algebraic equations, states and sources taken as known.

    The irreducible diagonal blocks of the block-triangular form of the algebraic part in the
    bond variables (Dulmage-Mendelsohn; unique whatever matching finds them): a block of more
    than one equation is an algebraic loop.  None when that part is structurally singular (a
    storage element is dependent)."""
    d = descriptor(graph)
    algebraic = ~numpy.any(d.E != 0, axis=1)
    bond_columns = [i for i, n in enumerate(d.names) if n.startswith("b")]
    pattern = scipy.sparse.csr_matrix(d.A[numpy.ix_(algebraic, bond_columns)] != 0)
    if pattern.shape[0] != pattern.shape[1]:
        return None
    match = scipy.sparse.csgraph.maximum_bipartite_matching(pattern, perm_type="column")
    if numpy.any(match < 0):
        return None
    # equation i is matched to unknown match[i]; edge i -> j when equation i uses the unknown of j
    owner = numpy.empty(len(match), dtype=int)
    owner[match] = numpy.arange(len(match))
    rows, columns = pattern.nonzero()
    graph_edges = scipy.sparse.csr_matrix((numpy.ones(len(rows)), (rows, owner[columns])), shape=pattern.shape)
    count, labels = scipy.sparse.csgraph.connected_components(graph_edges, directed=True, connection="strong")
    return sorted(numpy.bincount(labels, minlength=count).tolist(), reverse=True)


def _all_integral(graph: Graph) -> bool:
    return len(descriptor(graph).finite_poles()) == len(graph.storages)


def _integral_without_loops(graph: Graph) -> bool:
    sizes = loop_sizes(graph)
    return _all_integral(graph) and sizes is not None and max(sizes) == 1


def _has_dependent_storage(graph: Graph) -> bool:
    return len(descriptor(graph).finite_poles()) < len(graph.storages)


def _has_loop(graph: Graph) -> bool:
    sizes = loop_sizes(graph)
    return _all_integral(graph) and sizes is not None and max(sizes) > 1


# ---- building blocks ------------------------------------------------------------------------


class _Builder:
    """Accumulates elements and bonds with fresh names and random values and directions."""

    def __init__(self, rng: random.Random):
        self.rng = rng
        self.elements: list[Element] = []
        self.bonds: list[Bond] = []
        self.counts: dict[str, int] = {}
        self.junction_kind: dict[str, str] = {}
        self.must_in: dict[str, str] = {}  # junction -> the kind of the element that brings its variable in

    def __len__(self) -> int:
        return len(self.elements)

    def value(self) -> float:
        return 10 ** self.rng.uniform(-1, 1)

    def new(self, kind: str, value: float | None = None) -> str:
        prefix = {"0": "j", "1": "j"}.get(kind, kind.lower())
        number = self.counts[prefix] = self.counts.get(prefix, 0) + 1
        name = f"{prefix}{number}"
        self.elements.append(Element(kind, name, value))
        if kind in ("0", "1"):
            self.junction_kind[name] = kind
        return name

    def junction(self, kind: str) -> str:
        return self.new(kind)

    def one_port(self, kind: str, junction: str) -> str:
        """A C, I, R, Se or Sf on ``junction``, its bond in a random direction."""
        name = self.new(kind, self.value())
        if kind in ("Se", "Sf"):
            reverse = self.rng.random() < REVERSED_SOURCE
            self.bonds.append(Bond(junction, name) if reverse else Bond(name, junction))
        else:
            out = self.rng.random() < OUTWARD
            self.bonds.append(Bond(name, junction) if out else Bond(junction, name))
        return name

    def link(self, a: str, b: str, via: str | None = None) -> None:
        """Join two junctions by a bond, or through a TF or GY placed either way round."""
        if via is None:
            self.bonds.append(Bond(a, b) if self.rng.random() < 0.5 else Bond(b, a))
            return
        two_port = self.new(via, self.value())
        first, second = (a, b) if self.rng.random() < 0.5 else (b, a)
        self.bonds.append(Bond(first, two_port, head_port="1") if self.rng.random() >= REVERSED_TWO_PORT
                          else Bond(two_port, first, tail_port="1"))
        self.bonds.append(Bond(two_port, second, tail_port="2") if self.rng.random() >= REVERSED_TWO_PORT
                          else Bond(second, two_port, head_port="2"))

    def draft(self) -> Graph:
        """The graph drawn so far, every source constant (junctions left without a bond dropped)."""
        used = {n for b in self.bonds for n in (b.tail, b.head)}
        return Graph("draft", tuple(e for e in self.elements if e.name in used), tuple(self.bonds))

    def graph(self, name: str, family: str, seed: int, omega: float) -> Graph:
        """The graph, its sources given waveforms."""
        draft = self.draft()
        graph = replace(draft, name=name, elements=tuple(self._waveforms(list(draft.elements))), family=family,
                        seed=seed)
        return replace(graph, omega=omega) if graph.time_varying else graph

    def _waveforms(self, elements: list[Element]) -> list[Element]:
        sources = [i for i, e in enumerate(elements) if e.kind in ("Se", "Sf")]
        if not sources or self.rng.random() >= TIME_VARYING:
            return elements
        waveforms = [self.rng.choice(("const", "sin", "cos")) for _ in sources]
        if all(w == "const" for w in waveforms):
            waveforms[self.rng.randrange(len(waveforms))] = self.rng.choice(("sin", "cos"))
        for i, waveform in zip(sources, waveforms, strict=True):
            e = elements[i]
            modulated = waveform != "const" and self.rng.random() < MODULATED
            elements[i] = Element(e.kind, e.name, e.value, waveform, modulated)
        return elements


#: what brings a junction's common variable in (effort at a 0, flow at a 1) and what cannot
_MUST_IN = {"0": ("C", "C", "C", "Se"), "1": ("I", "I", "I", "Sf")}
_MUST_NOT = {"0": ("R", "R", "R", "I", "Sf"), "1": ("R", "R", "R", "C", "Se")}
_OTHER = {"0": "1", "1": "0"}


def _allowed_beside(must_in: str, kind: str) -> tuple[str, ...]:
    """The elements that may join ``must_in`` at a junction of ``kind`` without leaving the graph
    with no steady state: not a C in series with a flow source, nor an I across an effort source."""
    banned = {("Sf", "1"): "C", ("Se", "0"): "I"}.get((must_in, kind))
    return tuple(k for k in _MUST_NOT[kind] if k != banned)


def _tree(b: _Builder, size: int, room: int = 0) -> list[str]:
    """The integral-causality tree, up to ``size - room`` elements; returns its junctions."""
    junctions: list[str] = []
    limit = size - room
    while True:
        if junctions and len(b) + 3 > limit:
            break
        via = b.rng.choice((None, None, None, "TF", "GY")) if junctions else None
        if via is not None and len(b) + 4 > limit:
            via = None
        if not junctions:
            kind = b.rng.choice("01")
        else:
            parent = b.rng.choice(junctions)
            kind = b.junction_kind[parent] if via == "GY" else _OTHER[b.junction_kind[parent]]
        j = b.junction(kind)
        b.must_in[j] = b.rng.choice(_MUST_IN[kind])
        b.one_port(b.must_in[j], j)
        if junctions:
            b.link(parent, j, via)
        junctions.append(j)
        if len(b) < limit and b.rng.random() < 0.6:
            b.one_port(b.rng.choice(_allowed_beside(b.must_in[j], kind)), j)
    _ensure_source(b, junctions)
    return junctions


def _ensure_source(b: _Builder, junctions: list[str]) -> None:
    if not any(e.kind in ("Se", "Sf") for e in b.elements):
        j = b.rng.choice(junctions)
        b.one_port("Se" if b.junction_kind[j] == "1" else "Sf", j)


def _draw_integral(b: _Builder, size: int) -> _Builder:
    _tree(b, size)
    return b


def _draw_dependent(b: _Builder, size: int) -> _Builder:
    motifs = 1 + size // 20
    junctions = _tree(b, size, room=3 * motifs)
    for _ in range(motifs):
        _dependency(b, junctions)
    return b


def _dependency(b: _Builder, junctions: list[str]) -> None:
    """Adds one motif that makes a storage element dependent."""
    motif = b.rng.choice(("parallel", "parallel", "source", "tf", "gy"))
    j = b.rng.choice(junctions)
    kind = b.junction_kind[j]
    storage = "C" if kind == "0" else "I"
    if motif == "parallel":  # a second C at a 0-junction, a second I at a 1-junction
        b.one_port(storage, j)
    elif motif == "source":  # an Se next to a C on a 0-junction, an Sf next to an I on a 1-junction
        if b.must_in[j] != storage:
            b.one_port(storage, j)
        else:
            b.one_port("Se" if kind == "0" else "Sf", j)
    else:  # a storage element behind a TF (a junction of the same kind) or a GY (the other kind)
        other = kind if motif == "tf" else _OTHER[kind]
        k = b.junction(other)
        b.one_port("C" if other == "0" else "I", k)
        b.link(j, k, motif.upper())


def _draw_loops(b: _Builder, size: int) -> _Builder:
    """A network of nodes (0-junctions) and branches (1-junctions with series elements)."""
    nodes = [b.junction("0")]
    while len(b) + 4 <= size:
        choice = b.rng.random()
        if choice < 0.3 or len(nodes) < 2:  # a new node, joined by a branch to a node or to ground
            node = b.junction("0")
            _branch(b, node, b.rng.choice(nodes + [None]))
            nodes.append(node)
        elif choice < 0.75:  # a branch between two nodes (or a node and ground): closes a mesh
            a, c = b.rng.sample(nodes + [None], 2)
            _branch(b, a if a is not None else c, c if a is not None else None)
        elif choice < 0.9:  # a shunt element on a node
            b.one_port(b.rng.choice(("R", "R", "C", "I", "Sf")), b.rng.choice(nodes))
        else:  # a transformer or gyrator between two nodes
            a, c = b.rng.sample(nodes, 2)
            via = b.rng.choice(("TF", "GY"))
            if via == "GY":
                middle = b.junction("1")
                b.one_port("R", middle)
                b.link(a, middle)
                a = middle
            b.link(a, c, via)
    _ensure_source(b, nodes)
    return b


def _branch(b: _Builder, a: str, c: str | None) -> None:
    """A 1-junction between nodes ``a`` and ``c`` (None: ground), with one or two series elements."""
    j = b.junction("1")
    b.link(a, j)
    if c is not None:
        b.link(j, c)
    b.one_port("R", j)
    if b.rng.random() < 0.4:
        b.one_port(b.rng.choice(("R", "C", "I", "Se", "Se")), j)


_DRAW = {"integral": _draw_integral, "dependent": _draw_dependent, "loops": _draw_loops}
_HAS_PROPERTY = {"integral": _integral_without_loops, "dependent": _has_dependent_storage, "loops": _has_loop}
