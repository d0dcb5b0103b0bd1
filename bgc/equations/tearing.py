"""Tearing of algebraic loops: a few tearing variables, the rest of the loop by forward substitution.

An algebraic loop is a strongly connected block of the sorted assignments: every equation of it
computes its target from others of the block.  Tearing picks some targets, the *tearing
variables* z, as if they were known; the other equations of the block then follow one after the
other (forward substitution), and each tearing variable's own equation becomes a residual
``z - rhs(z, ...) = 0``.  The block is reduced from all its equations to as many unknowns as
tearing variables.

The choice is greedy, in the manner of Cellier's heuristic (Cellier & Kofman, *Continuous System
Simulation*, 2006, ch. 7; OpenModelica's ``cellier`` tearing): propagate what is computable, and
when nothing is, take as tearing variable the unknown that the most still-unsolved equations use,
so that assuming it known makes the most of them computable.  Before that rule comes the bond-graph
one: a tearing variable is preferably the input of an R element whose causality SCAP left open (the
R whose stroke was chosen, not forced, where a zero-order causal path runs through it); with its
input known, an R behaves like a source and the causal strokes SCAP propagated from it compute the
rest of the loop.  Ties go to the earlier equation, so the choice is deterministic.

For a linear block the residuals are affine in z: ``A z = b``, with every inner quantity written
as ``c + sum_j a_j z_j`` along the forward substitution (``affine_system``).  For a nonlinear
block, Newton's method iterates on z only; its Jacobian ``dr/dz`` is the total derivative through
the inner equations, by the chain rule along the same order (``residual_jacobian``).
"""

from __future__ import annotations

import heapq
from collections import deque
from collections.abc import Iterable, Sequence
from dataclasses import dataclass

import sympy
from sympy import S

from .derivative import derivative
from .model import Equation

__all__ = ["Tearing", "AffineSystem", "tear", "affine_system", "affine_residuals", "residual_jacobian",
           "expression_size"]


@dataclass(frozen=True)
class Tearing:
    """An algebraic loop torn: ``torn`` compute the tearing variables, ``inner`` follow in order."""

    torn: tuple[Equation, ...]  # each one's residual is target - rhs; their targets are z
    inner: tuple[Equation, ...]  # forward substitution order, once z is known
    preferred: frozenset[sympy.Symbol]  # the tearing variables that are inputs of R elements left open

    @property
    def variables(self) -> tuple[sympy.Symbol, ...]:
        return tuple(eq.target for eq in self.torn)


@dataclass(frozen=True)
class AffineSystem:
    """``A z = rhs`` for the tearing variables z, in quantities computed before the block; ``rows``
    holds the nonzero entries of A by column (a torn loop's A is sparse: each residual is local)."""

    rows: tuple[dict[int, sympy.Expr], ...]
    rhs: tuple[sympy.Expr, ...]

    @property
    def size(self) -> int:
        return len(self.rhs)

    def entries(self) -> list[sympy.Expr]:
        return [e for row in self.rows for e in row.values()]

    def pattern(self) -> tuple[tuple[int, ...], ...]:
        """The columns of each row's nonzero entries, in order."""
        return tuple(tuple(sorted(row)) for row in self.rows)

    def dense(self) -> tuple[tuple[sympy.Expr, ...], ...]:
        """A as a tuple of rows (zeros included), as ``ode.LinearBlock`` holds it."""
        n = self.size
        out = []
        for row in self.rows:
            dense = [S.Zero] * n
            for j, e in row.items():
                dense[j] = e
            out.append(tuple(dense))
        return tuple(out)


#: an equation that would depend, through the forward substitution, on more tearing variables than
#: this is torn itself: every residual then stays local and A sparse (a chain of substitutions
#: accumulating every earlier tearing variable would make A dense, as the series currents of a
#: resistor ladder do when its node voltages are computed from them)
SUPPORT_LIMIT = 4


def tear(equations: Sequence[Equation], preferred: Iterable[sympy.Symbol] = (),
         support_limit: int = SUPPORT_LIMIT) -> Tearing:
    """Tearing variables and a forward-substitution order for one algebraic loop."""
    targets = [eq.target for eq in equations]
    index = {t: i for i, t in enumerate(targets)}
    uses = [sorted({index[s] for s in eq.rhs.free_symbols if s in index}) for eq in equations]
    users: list[list[int]] = [[] for _ in equations]
    for i, row in enumerate(uses):
        for j in row:
            users[j].append(i)
    wanted = frozenset(preferred)
    chosen, order = _greedy(uses, users, [t in wanted for t in targets], support_limit)
    torn = sorted(chosen)
    return Tearing(tuple(equations[i] for i in torn), tuple(equations[i] for i in order),
                   frozenset(targets[i] for i in torn if targets[i] in wanted))


def affine_system(tearing: Tearing) -> AffineSystem | None:
    """``A z = b`` of a linear loop (None if some equation is not affine in the loop's unknowns)."""
    z = tearing.variables
    unknowns = set(z) | {eq.target for eq in tearing.inner}
    forms: dict[sympy.Symbol, tuple[sympy.Expr, dict[sympy.Symbol, sympy.Expr]]] = {v: (S.Zero, {v: S.One}) for v in z}
    memo: dict = {}
    for eq in tearing.inner:
        form = _affine(eq.rhs, unknowns, forms, memo)
        if form is None:
            return None
        forms[eq.target] = form
    column = {u: j for j, u in enumerate(z)}
    rows, rhs = [], []
    for eq in tearing.torn:
        form = _affine(eq.rhs, unknowns, forms, memo)
        if form is None:
            return None
        constant, coefficients = form
        row = {column[u]: -c for u, c in coefficients.items()}
        row[column[eq.target]] = S.One + row.get(column[eq.target], S.Zero)
        rows.append({j: e for j, e in sorted(row.items()) if e != 0})
        rhs.append(constant)
    return AffineSystem(tuple(rows), tuple(rhs))


def affine_residuals(variables: Sequence[sympy.Symbol], inner: Sequence[Equation],
                     residuals: Sequence[sympy.Expr]) -> AffineSystem | None:
    """``A z = b`` for residual expressions ``r(z) = 0`` through the forward substitution ``inner``
    (None if something is not affine in z and the inner targets): the equations of index reduction,
    where constraints are residuals with no target of their own."""
    unknowns = set(variables) | {eq.target for eq in inner}
    forms: dict = {v: (S.Zero, {v: S.One}) for v in variables}
    memo: dict = {}
    for eq in inner:
        form = _affine(eq.rhs, unknowns, forms, memo)
        if form is None:
            return None
        forms[eq.target] = form
    column = {v: j for j, v in enumerate(variables)}
    rows, rhs = [], []
    for r in residuals:
        form = _affine(r, unknowns, forms, memo)
        if form is None:
            return None
        constant, coefficients = form
        rows.append({column[u]: c for u, c in sorted(coefficients.items(), key=lambda item: column[item[0]])
                     if c != 0})
        rhs.append(-constant)
    return AffineSystem(tuple(rows), tuple(rhs))


def residual_jacobian(tearing: Tearing) -> tuple[tuple[sympy.Expr, ...], tuple[tuple[sympy.Expr, ...], ...]]:
    """The residuals ``z - rhs`` and their total derivatives ``dr_i/dz_j`` through the inner equations.

    Both are in the tearing variables, the inner quantities and what the block reads: the inner
    equations are evaluated before them in each Newton iteration."""
    z = tearing.variables
    unknowns = set(z) | {eq.target for eq in tearing.inner}
    sensitivity: dict[sympy.Symbol, dict[sympy.Symbol, sympy.Expr]] = {v: {v: S.One} for v in z}
    memo: dict = {}
    for eq in tearing.inner:
        sensitivity[eq.target] = _chain(eq.rhs, unknowns, sensitivity, memo)
    residuals, rows = [], []
    for eq in tearing.torn:
        residuals.append(eq.target - eq.rhs)
        total = _chain(eq.rhs, unknowns, sensitivity, memo)
        rows.append(tuple((S.One if u == eq.target else S.Zero) - total.get(u, S.Zero) for u in z))
    return tuple(residuals), tuple(rows)


def expression_size(exprs: Iterable[sympy.Basic]) -> int:
    """The number of nodes of the expression trees (shared subtrees counted each time they occur;
    zeros, the empty entries of a sparse matrix, not at all)."""
    total = 0
    for expr in exprs:
        if expr == 0:
            continue
        stack = [expr]
        while stack:
            node = stack.pop()
            total += 1
            stack.extend(node.args)
    return total


# ---- helpers --------------------------------------------------------------------------------


def _greedy(uses: list[list[int]], users: list[list[int]], preferred: list[bool],
            support_limit: int) -> tuple[list[int], list[int]]:
    """Forward propagation with greedy tearing: (torn equations, the others in evaluation order).

    An equation that would depend, through the forward substitution, on more than
    ``support_limit`` tearing variables is torn itself, so that every residual stays local."""
    n = len(uses)
    missing = [len(row) for row in uses]  # predecessors not yet known (a self-loop counts)
    known = [False] * n
    live_out = [len(row) for row in users]  # users not yet known
    support: list[frozenset[int]] = [frozenset()] * n  # the tearing variables each known one depends on
    torn: list[int] = []
    order: list[int] = []
    heap = [(-live_out[i], -preferred[i], i) for i in range(n)]
    heapq.heapify(heap)

    def learn(starts: list[int]) -> None:
        """``starts`` are known (torn, or computable from the start); propagate what follows."""
        queue = deque(starts)
        for j in starts:
            known[j] = True
        while queue:
            node = queue.popleft()
            for predecessor in uses[node]:
                if not known[predecessor]:
                    live_out[predecessor] -= 1
            for user in users[node]:
                missing[user] -= 1
                if missing[user] == 0 and not known[user]:
                    known[user] = True  # claimed now, so it is queued once
                    reach = frozenset().union(*(support[u] for u in uses[user]))
                    if len(reach) > support_limit:
                        torn.append(user)
                        support[user] = frozenset({user})
                    else:
                        order.append(user)
                        support[user] = reach
                    queue.append(user)

    ready = [i for i in range(n) if missing[i] == 0]  # an equation of no other's target (not in a loop)
    order.extend(ready)
    learn(ready)
    while len(torn) + len(order) < n:
        while True:
            negative_live, _, i = heapq.heappop(heap)
            if known[i]:
                continue
            if -negative_live != live_out[i]:
                heapq.heappush(heap, (-live_out[i], -preferred[i], i))
                continue
            break
        torn.append(i)
        support[i] = frozenset({i})
        learn([i])
    return torn, order


def _affine(expr: sympy.Expr, unknowns: set, forms: dict, memo: dict):
    """``expr`` as (constant, {z_j: coefficient}) through the known affine forms; None if not affine."""
    present = sorted((s for s in expr.free_symbols if s in unknowns), key=sympy.default_sort_key)
    if not present:
        return expr, {}
    constant = [expr.xreplace({u: S.Zero for u in present})]
    coefficients: dict[sympy.Symbol, list[sympy.Expr]] = {}
    for u in present:
        slope = derivative(expr, u, memo)
        if slope.free_symbols & unknowns:
            return None
        base, linear = forms[u]
        if base != 0:
            constant.append(slope * base)
        for z, c in linear.items():
            coefficients.setdefault(z, []).append(slope * c)
    return sympy.Add(*constant), {z: sympy.Add(*cs) for z, cs in coefficients.items()}


def _chain(expr: sympy.Expr, unknowns: set, sensitivity: dict, memo: dict) -> dict[sympy.Symbol, sympy.Expr]:
    """d expr / d z_j through the inner quantities: sum over the unknowns u in expr of d expr/du du/dz."""
    total: dict[sympy.Symbol, list[sympy.Expr]] = {}
    for u in sorted((s for s in expr.free_symbols if s in unknowns), key=sympy.default_sort_key):
        slope = derivative(expr, u, memo)
        if slope == 0:
            continue
        for z, c in sensitivity[u].items():
            total.setdefault(z, []).append(slope * c)
    return {z: sympy.Add(*cs) for z, cs in total.items()}
