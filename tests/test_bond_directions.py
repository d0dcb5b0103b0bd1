"""The physics of a bond graph does not depend on the directions of its one-port bonds.

For random linear graphs of the three families (``acausal.generate``), every bond at a C, I or R is
turned round.  The turned graph must still agree with the acausal reference (which reads each
one-port's law in its own variables, flow counted into the element), and bgc's poles must be
those of the original graph: turning a bond round only changes the reference direction of that
element's variables.  Renaming an element after a bond is a located error, never a silent change.

Tolerance: poles to 1e-9 relative to the largest (both sides are double-precision eigenvalues of
well-conditioned matrices, see ``acausal.compare.TOLERANCE``).
"""

from __future__ import annotations

from dataclasses import replace
from pathlib import Path

import numpy
import pytest
import scipy.optimize
from acausal.blas import single_threaded
from acausal.compare import check_graph, write_graph
from acausal.generate import FAMILIES, generate
from acausal.graph import Bond, Graph

import bgc
from bgc.diagnostics import BgcError

GRAPHS_PER_FAMILY = 8
SIZE = {"integral": 16, "dependent": 16, "loops": 9}
ONE_PORTS = {"C", "I", "R"}
CASES = [(family, seed) for family in FAMILIES for seed in range(GRAPHS_PER_FAMILY)]


def turned(graph: Graph) -> Graph:
    """The graph with every bond at a C, I or R pointing the other way."""
    kinds = {e.name: e.kind for e in graph.elements}

    def turn(b: Bond) -> Bond:
        if kinds[b.tail] in ONE_PORTS or kinds[b.head] in ONE_PORTS:
            return Bond(b.head, b.tail, b.head_port, b.tail_port)
        return b

    return replace(graph, name=f"{graph.name}_turned", bonds=tuple(turn(b) for b in graph.bonds))


def poles(graph: Graph, directory: Path) -> numpy.ndarray:
    """Eigenvalues of bgc's A, from the generated Python rhs (linear, so unit steps are exact)."""
    system = bgc.compile_model(str(write_graph(graph, directory)))
    model = bgc.load_compiled(system, backend="python")
    p, modes, n = model.default_parameters(), model.initial_modes(), len(model.STATE_NAMES)
    for e in graph.elements:  # constant sources: the poles do not depend on them
        if e.parameter is not None and e.waveform != "const":
            p[model.PARAMETER_NAMES.index(e.parameter)] = 0.0
    u = model.default_inputs(0.0, p)
    free = numpy.asarray(model.rhs(0.0, numpy.zeros(n), u, p, modes))
    a = numpy.array([numpy.asarray(model.rhs(0.0, x, u, p, modes)) - free for x in numpy.eye(n)]).T
    return numpy.linalg.eigvals(a) if n else numpy.zeros(0)


@pytest.mark.parametrize(("family", "seed"), CASES, ids=[f"{f}-{s}" for f, s in CASES])
def test_turning_every_one_port_bond_changes_no_pole_and_agrees_with_the_reference(family, seed, tmp_path):
    graph = generate(family, seed, SIZE[family])
    other = turned(graph)
    assert other.bonds != graph.bonds
    with single_threaded():
        findings = check_graph(other, tmp_path, backends=("python",))
        assert not findings, "\n".join(str(f) for f in findings) + "\n" + other.to_bg()
        ours, theirs = poles(graph, tmp_path), poles(other, tmp_path)
    assert len(ours) == len(theirs)
    if len(ours):
        cost = numpy.abs(ours[:, None] - theirs[None, :])
        rows, columns = scipy.optimize.linear_sum_assignment(cost)
        assert cost[rows, columns].max() <= 1e-9 * numpy.abs(ours).max()


@pytest.mark.parametrize("family", FAMILIES)
def test_an_element_renamed_after_a_bond_is_a_located_error(family, tmp_path):
    graph = generate(family, 1, SIZE[family])
    victim = next(e for e in graph.elements if e.kind in ONE_PORTS)
    clash = f"b{len(graph.bonds)}"  # the default name of the last bond

    def rename(name: str) -> str:
        return clash if name == victim.name else name

    renamed = replace(graph, name=f"{graph.name}_clash",
                      elements=tuple(replace(e, name=rename(e.name)) for e in graph.elements),
                      bonds=tuple(replace(b, tail=rename(b.tail), head=rename(b.head)) for b in graph.bonds))
    path = write_graph(renamed, tmp_path)
    with pytest.raises(BgcError) as error:
        bgc.compile_model(str(path))
    diagnostic = error.value.diagnostics[0]
    assert diagnostic.message == f"an element and a bond are both called '{clash}'"
    assert diagnostic.span is not None and diagnostic.span.line > 0
