"""Shrinks a graph on which bgc fails to a small one that still fails the same way.

Greedy, to a fixed point: remove an element (with its bonds), contract a junction with two
bonds into one bond, replace a two-port by a bond, then simplify what is left (constant sources,
bonds pointing into C, I and R, unit parameter values), keeping each step only if the graph is
still well posed by the reference and bgc still fails with the same kind of finding.  The result
is written to ``tests/regressions/`` with the finding as a comment, and runs as a test there.
"""

from __future__ import annotations

import tempfile
from collections.abc import Callable, Iterator
from dataclasses import replace
from pathlib import Path

from .compare import Finding, check_graph
from .generate import well_posed
from .graph import JUNCTIONS, SOURCES, TWO_PORTS, Bond, Graph

__all__ = ["REGRESSIONS", "minimise", "regressions", "same_failure", "write_regression"]

REGRESSIONS = Path(__file__).resolve().parent.parent / "regressions"


#: a finding kept while minimising must be this large: a simplification that makes eigenvalues
#: (nearly) repeated can push rounding above the test tolerance without any error in bgc
GROSS = 1e-6


def same_failure(first: Finding) -> Callable[[list[Finding]], bool]:
    """A test that findings include one like ``first``: the same check with a gross error, and for
    compile errors the same exception and message up to the first quoted name."""
    def test(findings: list[Finding]) -> bool:
        if first.check in ("compile", "build"):
            head = first.message.split("'")[0]
            return any(f.check == first.check and f.message.split("'")[0] == head for f in findings)
        return any(f.check == first.check and f.error > GROSS for f in findings)
    return test


def minimise(graph: Graph, fails: Callable[[list[Finding]], bool], backends=("python",),
             keep: Callable[[Graph], bool] = lambda graph: True) -> Graph:
    """The smallest graph reached by single steps that stay well posed and keep ``fails`` true.

    ``keep`` restricts the candidates further (e.g. to those whose only outward bond is a C's),
    so the result still shows the feature the failure is about."""
    with tempfile.TemporaryDirectory() as directory:
        def still_fails(candidate: Graph) -> bool:
            return (keep(candidate) and well_posed(candidate)
                    and fails(check_graph(candidate, Path(directory), backends)))

        if not still_fails(graph):
            raise ValueError(f"{graph.name} does not fail as described")
        for steps in (_removals, _simplifications):
            changed = True
            while changed:
                changed = False
                for candidate in steps(graph):
                    if still_fails(candidate):
                        graph, changed = candidate, True
                        break
    return graph


def write_regression(graph: Graph, finding: Finding, name: str) -> Path:
    """``tests/regressions/<name>.bg``, headed by what bgc got wrong on it."""
    message = " ".join(finding.message.split())[:300]
    notes = (f"regression: {finding.check}{' [' + finding.backend + ']' if finding.backend else ''}: {message}",
             f"minimised from {graph.family} seed {graph.seed} (as the generator drew it then)")
    path = REGRESSIONS / f"{name}.bg"
    path.write_text(replace(graph, name=name, notes=notes).to_bg())
    return path


# ---- candidate steps ------------------------------------------------------------------------


def _removals(graph: Graph) -> Iterator[Graph]:
    for element in sorted(graph.elements, key=lambda e: e.kind in JUNCTIONS):
        yield graph.without({element.name}).tidy()
    for element in graph.elements:
        if element.kind in JUNCTIONS and len(graph.bonds_at(element.name)) == 2:
            yield _contracted(graph, element.name)
        if element.kind in TWO_PORTS:
            yield _bypassed(graph, element.name)


def _contracted(graph: Graph, junction: str) -> Graph:
    """The junction's two bonds made one, from the first bond's other end to the second's."""
    a, b = graph.bonds_at(junction)
    tail, tail_port = _far_end(a, junction)
    head, head_port = _far_end(b, junction)
    kept = tuple(x for x in graph.bonds if x not in (a, b)) + (Bond(tail, head, tail_port, head_port),)
    return replace(graph, bonds=kept).without({junction})


def _bypassed(graph: Graph, two_port: str) -> Graph:
    """The two-port replaced by a bond between its neighbours."""
    a, b = graph.port(two_port, "1"), graph.port(two_port, "2")
    (tail, tail_port), (head, head_port) = _far_end(a, two_port), _far_end(b, two_port)
    kept = tuple(x for x in graph.bonds if x not in (a, b)) + (Bond(tail, head, tail_port, head_port),)
    return replace(graph, bonds=kept).without({two_port})


def _far_end(bond: Bond, node: str) -> tuple[str, str]:
    return (bond.head, bond.head_port) if bond.tail == node else (bond.tail, bond.tail_port)


def _simplifications(graph: Graph) -> Iterator[Graph]:
    elements = list(graph.elements)
    for i, e in enumerate(elements):
        if e.kind in SOURCES and e.waveform != "const":
            yield replace(graph, elements=tuple(elements[:i] + [replace(e, waveform="const")] + elements[i + 1:]))
    for k, bond in enumerate(graph.bonds):
        element = graph.element(bond.tail)
        if element.kind in ("C", "I", "R"):
            inward = Bond(bond.head, bond.tail, bond.head_port, bond.tail_port)
            yield replace(graph, bonds=graph.bonds[:k] + (inward,) + graph.bonds[k + 1:])
    for i, e in enumerate(elements):
        if e.value is not None and e.value != 1.0:
            yield replace(graph, elements=tuple(elements[:i] + [replace(e, value=1.0)] + elements[i + 1:]))


def regressions() -> list[Path]:
    """The minimised graphs kept in ``tests/regressions/``."""
    return sorted(REGRESSIONS.glob("*.bg"))


def main(argv: list[str] | None = None) -> int:
    """``python -m acausal.minimise FAMILY SEED CAP NAME`` (from tests/): minimise a failing graph."""
    import argparse

    from .generate import generate

    parser = argparse.ArgumentParser(description=main.__doc__)
    parser.add_argument("family")
    parser.add_argument("seed", type=int)
    parser.add_argument("cap", type=int, help="the size cap the graph was drawn with")
    parser.add_argument("name", help="the regression's name: tests/regressions/NAME.bg")
    parser.add_argument("--backend", default="python", choices=("python", "c"))
    args = parser.parse_args(argv)
    graph = generate(args.family, args.seed, args.cap)
    with tempfile.TemporaryDirectory() as directory:
        findings = check_graph(graph, Path(directory), (args.backend,))
    if not findings:
        print(f"{graph.name}: bgc agrees with the reference")
        return 1
    like_first = same_failure(findings[0])
    small = minimise(graph, like_first, (args.backend,))
    with tempfile.TemporaryDirectory() as directory:
        finding = next(f for f in check_graph(small, Path(directory), (args.backend,)) if like_first([f]))
    path = write_regression(small, finding, args.name)
    print(f"{graph.name}: {len(graph.elements)} -> {len(small.elements)} elements, {path}\n  {finding}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
