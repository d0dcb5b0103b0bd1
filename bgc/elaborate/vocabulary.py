"""The words of elaboration: which relations each element kind accepts, its port variables, and
how elements are named in messages."""

from __future__ import annotations

import difflib
from collections.abc import Iterable

from .. import ir
from ..diagnostics import Note, Span
from ..ir import ElementKind as K

RELATIONS: dict[K, tuple[str, ...]] = {
    K.SE: ("e",), K.MSE: ("e",), K.SF: ("f",), K.MSF: ("f",),
    K.C: ("C", "e", "q"), K.I: ("I", "f", "p"), K.R: ("R", "e", "f"),
    K.TF: ("m",), K.MTF: ("m",), K.GY: ("r",), K.MGY: ("r",),
    K.SS: ("f", "e"), K.ZERO: (), K.ONE: (), K.DE: (), K.DF: (),
}
#: The words that begin a statement: a misspelt one reads as an element kind ('paramm a = 1').
_STATEMENT_WORDS = ("param", "input", "signal", "der", "init", "mode", "port", "output", "bond", "when")
#: What the principal value of each kind is, for messages.
_PRINCIPAL_WORDS = {"C": "capacitance", "I": "inertance", "R": "resistance", "m": "modulus", "r": "modulus",
                    "e": "effort", "f": "flow"}
#: Kinds whose value must not depend on signals or states: their modulated twin says so.
_UNMODULATED = {K.SE: "MSe", K.SF: "MSf", K.TF: "MTF", K.GY: "MGY"}
_ONE_PORTS = {K.SE, K.SF, K.MSE, K.MSF, K.C, K.I, K.R, K.DE, K.DF, K.SS}
_KIND_WORDS = {
    K.SE: "effort source", K.SF: "flow source", K.MSE: "modulated effort source",
    K.MSF: "modulated flow source", K.C: "C element", K.I: "I element", K.R: "R element",
    K.TF: "transformer", K.GY: "gyrator", K.MTF: "modulated transformer", K.MGY: "modulated gyrator",
    K.ZERO: "0-junction", K.ONE: "1-junction", K.DE: "effort detector", K.DF: "flow detector",
    K.SS: "source-sensor",
}


def principal_variable(kind: K) -> str | None:
    names = RELATIONS[kind]
    return names[0] if names else None


def describe(kind: K, name: str) -> str:
    return f"{_KIND_WORDS[kind]} '{name}'"



def own_variables(kind: K, ports: int, dimension: int = 1) -> tuple[str, ...]:
    """Names of the port variables an element exposes (``C1.q``; ``crystal.e2`` of a 2-port field;
    ``body.f_2``, the second component of a multibond element's flow)."""
    base = ir.PORT_VARIABLES.get(kind)
    if kind.is_two_port:
        return ("e1", "f1", "e2", "f2")
    if ports > 1 and base is not None:
        return tuple(f"{v}{i}" for i in range(1, ports + 1) for v in base)
    if dimension > 1 and base is not None:
        return tuple(f"{v}_{k}" for v in base for k in range(1, dimension + 1))
    return base or ()


def _field_relations(kind: K, ports: int) -> tuple[str, ...]:
    """Relation variables a multiport field accepts: the matrix parameter or per-port laws."""
    names = RELATIONS[kind]
    return (names[0],) + tuple(f"{v}{i}" for v in names[1:] for i in range(1, ports + 1))


def _suggest(name: str, candidates: Iterable[str]) -> tuple[Note, ...]:
    """'did you mean ...?' for the closest candidate: the same name in other case, else a near miss."""
    names = sorted(set(candidates))
    same = [c for c in names if c.lower() == name.lower()]
    close = same or difflib.get_close_matches(name, names, n=1, cutoff=0.6)
    return (Note(f"did you mean '{close[0]}'?"),) if close else ()



def _article(word: str) -> str:
    return ("an " if word[0] in "aeiou" else "a ") + word


def _head_span(ref: ir.Ref, head: str) -> Span:
    s = ref.span
    return Span(s.path, s.line, s.column, s.line, s.column + len(head)) if s.line == s.end_line else s


def _node_span(end: ir.Endpoint) -> Span:
    s = end.span
    return Span(s.path, s.line, s.column, s.line, s.column + len(end.node))


def _kind(text: str) -> K | None:
    try:
        return K(text)
    except ValueError:
        return None


def _cycles(graph: dict[str, list[ir.Ref]]) -> list[list[str]]:
    """Each cycle met by a depth-first search, once, starting at the name where it was entered."""
    return _dependency_order({name: [r.name for r in refs] for name, refs in graph.items()})[1]


def _dependency_order(graph: dict[str, list[str]]) -> tuple[list[str], list[list[str]]]:
    """The names of ``graph``, each after the names it uses; and the cycles that prevent that.

    An iterative depth-first search, so that a chain of thousands of parameters is no problem.
    """
    order: list[str] = []
    cycles: list[list[str]] = []
    state: dict[str, int] = {}  # 1: on the current path, 2: done
    uses = {name: list(dict.fromkeys(used)) for name, used in graph.items()}
    for root in graph:
        if root in state:
            continue
        path, pending = [root], [iter(uses[root])]
        state[root] = 1
        while pending:
            used = next(pending[-1], None)
            if used is None:
                done = path.pop()
                pending.pop()
                state[done] = 2
                order.append(done)
            elif state.get(used) == 1:
                cycles.append(path[path.index(used):])
            elif used not in state and used in uses:
                state[used] = 1
                path.append(used)
                pending.append(iter(uses[used]))
    return order, cycles


