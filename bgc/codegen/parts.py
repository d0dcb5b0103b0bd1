"""C, large models: a function body split into static parts of bounded size.

``cc -O2`` spends time superlinear in the size of one function (alias walking and SLP
vectorisation over its statements): the ``rhs`` of a 1000-cell chain, one function of 10000
statements, took 16 s to compile and that of a 3000-cell chain 70 s.  A body of more than
``SPLIT_STATEMENTS`` statements is therefore cut, in its evaluation order, into parts of at most
``PART_STATEMENTS`` statements, each a ``static`` function of its own; the function itself calls
them in order.  Every statement is printed as in an unsplit body; a part reads the states,
parameters, constants and modes it uses, loads what earlier parts computed from the work array
``bgc_w`` (``const double b3__e = bgc_w[7];``) and stores there what later parts need.  An output
``out[k] = ...`` moves to the part that computes the last quantity it uses, so that few values
cross parts.  Models below the threshold -- all the chapter's -- are generated exactly as before.
"""

from __future__ import annotations

import heapq
from collections.abc import Callable, Sequence
from dataclasses import dataclass

from .names import TIME_NAME
from .records import Body, Line, Read, Result, Step

__all__ = ["SPLIT_STATEMENTS", "PART_STATEMENTS", "Statement", "split_body", "splittable", "tabulated"]

#: a C function body with more statements than this is split into parts ...
SPLIT_STATEMENTS = 1000
#: ... of at most this many statements each (a linear or Newton block counts as one)
PART_STATEMENTS = 100
#: the C declaration of each argument a part may take, in the order parts take them
_DECLARATIONS = {"t": "double t", "x": "const double *x", "u": "const double *u", "p": "const double *p",
                 "bgc_c": "const double *bgc_c", "modes": "const double *modes", "bgc_w": "double *bgc_w",
                 "out": "double *out"}


@dataclass(frozen=True)
class Statement:
    """One printed statement of a body with the names it defines and uses."""

    item: Step | Line | Result  # a step, a CSE temporary or a result
    targets: frozenset[str]  # model names (a result defines none)
    uses: frozenset[str]


#: (names used) -> the reads of states, inputs, parameters, constants and modes, as the body's own
Reads = Callable[[set[str]], tuple[tuple[Read, ...], ...]]


def tabulated(count: int) -> bool:
    """Whether the C name function of this many quantities indexes an array instead of a switch
    (cc -O2 took 30 s over the switch of the 20000 states of the 10000-cell chain)."""
    return count > SPLIT_STATEMENTS


def splittable(args: Sequence[str], statements: int) -> bool:
    """Whether a C function of ``args`` with this many statements is split into parts."""
    return statements > SPLIT_STATEMENTS and set(args) <= _DECLARATIONS.keys()


def split_body(statements: Sequence[Statement], args: Sequence[str], reads: Reads, identifier: Callable[[str], str],
               unused: Sequence[str], needs_constants: bool) -> tuple[tuple[Body, ...], int, str, str]:
    """The parts of the body of a function of ``args``: the parts, the size of the work array,
    the parameters of each part and the arguments of the calls.

    ``statements`` are in evaluation order: steps, then temporaries, then results;
    ``identifier`` maps a model name to its identifier; ``unused`` are the block targets the
    body casts to void."""
    ordered = _results_early(statements)
    chunks = [ordered[k:k + PART_STATEMENTS] for k in range(0, len(ordered), PART_STATEMENTS)]
    defined_in = {name: c for c, chunk in enumerate(chunks) for s in chunk for name in s.targets}
    last_use: dict[str, int] = {}
    for c, chunk in enumerate(chunks):
        for s in chunk:
            for name in s.uses:
                if name in defined_in and defined_in[name] < c:
                    last_use[name] = c
    slots, size = _slots(chunks, last_use)
    part_args = [a for a in _DECLARATIONS if a in args or a == "bgc_c" or (a == "bgc_w" and slots)]
    parts = tuple(_part(chunk, c, part_args, defined_in, last_use, slots, reads, identifier, set(unused))
                  for c, chunk in enumerate(chunks))
    parameters = ", ".join(_DECLARATIONS[a] for a in part_args)
    arguments = ", ".join("0" if a == "bgc_c" and not needs_constants else a for a in part_args)
    return parts, size, parameters, arguments


def _slots(chunks: Sequence[Sequence[Statement]], last_use: dict[str, int]) -> tuple[dict[str, int], int]:
    """A place in bgc_w for each value a later part reads, reused once its last reader is done
    (so the array, on the stack, holds only what crosses a part boundary at one time)."""
    slots: dict[str, int] = {}
    free: list[int] = []
    expiring: dict[int, list[str]] = {}
    size = 0
    for c, chunk in enumerate(chunks):
        for name in expiring.pop(c - 1, ()):
            heapq.heappush(free, slots[name])
        for s in chunk:
            for name in sorted(s.targets):
                if name in last_use:
                    if free:
                        slots[name] = heapq.heappop(free)
                    else:
                        slots[name], size = size, size + 1
                    expiring.setdefault(last_use[name], []).append(name)
    return slots, size


def _results_early(statements: Sequence[Statement]) -> list[Statement]:
    """Each result right after the statement that defines the last quantity it uses."""
    position: dict[str, int] = {}
    computing: list[Statement] = []
    results: list[tuple[int, int, Statement]] = []
    for k, s in enumerate(statements):
        if isinstance(s.item, Result):
            after = max((position[n] for n in s.uses if n in position), default=-1)
            results.append((after, k, s))
        else:
            for name in s.targets:
                position[name] = len(computing)
            computing.append(s)
    results.sort(key=lambda r: (r[0], r[1]))
    ordered, r = [], 0
    for i in range(-1, len(computing)):
        if i >= 0:
            ordered.append(computing[i])
        while r < len(results) and results[r][0] == i:
            ordered.append(results[r][2])
            r += 1
    return ordered


def _part(chunk: Sequence[Statement], c: int, args: Sequence[str], defined_in: dict[str, int],
          last_use: dict[str, int], slots: dict[str, int], reads: Reads, identifier: Callable[[str], str],
          unused: set[str]) -> Body:
    """Part ``c``: its reads, its loads from earlier parts, its statements, its stores for later ones."""
    uses = set().union(*(s.uses for s in chunk))
    earlier = sorted((n for n in uses if n in defined_in and defined_in[n] < c), key=lambda n: (defined_in[n], n))
    loads = tuple(Read(identifier(n), f"bgc_w[{slots[n]}]", "") for n in earlier)
    defined = [n for s in chunk for n in sorted(s.targets)]
    stores = tuple(Line(f"bgc_w[{slots[n]}]", identifier(n), "") for n in defined if last_use.get(n, -1) > c)
    steps = tuple(s.item for s in chunk if not isinstance(s.item, (Line, Result)))
    temporaries = tuple(s.item for s in chunk if isinstance(s.item, Line))
    results = tuple(s.item for s in chunk if isinstance(s.item, Result))
    states, inputs, parameters, constants, modes = reads(uses)
    void_casts = tuple(t for step in steps for t in _block_targets(step) if t in unused)
    used = {"t": TIME_NAME in uses, "x": bool(states), "u": bool(inputs), "p": bool(parameters),
            "bgc_c": bool(constants), "modes": bool(modes), "bgc_w": bool(loads or stores), "out": bool(results)}
    void = tuple(a for a in args if not used[a])
    return Body(void, False, states, parameters, constants, modes, steps, void_casts, temporaries, results,
                loads=loads, stores=stores, inputs=inputs)


def _block_targets(step: Step) -> tuple[str, ...]:
    if step.kind == "linear":
        return step.targets
    if step.kind == "newton":
        return tuple(line.target for line in step.targets)
    return ()
