"""Discontinuous functions of the state held on their branch within a step.

``sign(v)``, ``abs(v)``, ``min``, ``max``, ``limit``, ``step``, ``ramp`` and ``piecewise`` of a
quantity that varies continuously (a state, an input, an algebraic variable, the time) switch
where an argument crosses a *switching surface*: ``v``, ``a - b``, ``x - lo``, ``x - hi``.
Evaluated directly inside the integrator's stages, a friction force ``F sign(v)`` reverses in
the stages past the zero of ``v`` and the step is rejected again and again.  As Modelica tools
do, each such occurrence is lowered here onto the machinery of modes and events:

- every distinct switching surface ``g`` gets a mode, its **held side** ``s`` (``+1`` or ``-1``;
  ``0``: not held), and the occurrence reads the side instead of comparing: ``sign(v)`` becomes
  ``1 if s > 0 else -1 if s < 0 else sign(v)``, so the right-hand side is smooth within a step;
- the surface becomes an event function (``crossing(g)``) whose crossing ends the step and
  flips the side (``s = -s``);
- after every event instant the simulator re-reads every side from the state (the contract's
  ``update_branches``: ``s = sign(g)`` where ``|g| > BRANCH_BAND``, until no side changes).

``abs`` and ``ramp`` keep their direct value (their surface still ends the step at the kink):
they are continuous, and a branch carried past its surface would make them negative within the
step that crosses it -- a NaN under the square root of an orifice's ``sign(dp) sqrt(abs(dp))``.

Where a surface sits at zero (a strut that sticks, ``abs(x)`` at ``x = 0``) the side it was held
on stays: the continuous functions (``min``, ``max``, ``limit``) have one value there whatever
the side, and ``sign``/``step`` keep the value they had just before.  A
side of 0 (a surface at zero when the run starts, not yet crossed) evaluates the function
directly, as without holding.  ``noevent(expr)`` opts ``expr`` out: what it contains is
evaluated directly.  Only the algebraic steps and the derivatives are lowered (what the
integrator sees); outputs, event functions, guards and actions are evaluated at the instants
they are reported or tested, and stay direct, as do the insides of algebraic-loop blocks.
"""

from __future__ import annotations

from collections.abc import Iterable, Sequence

import sympy
from sympy import S

from .. import ode
from ..expr import TIME_SYMBOL, limit, noevent, ramp, step, symbol
from ..ir import Trigger
from .model import short

__all__ = ["hold_branches", "Branches"]

_RELATIONS = (sympy.StrictGreaterThan, sympy.GreaterThan, sympy.StrictLessThan, sympy.LessThan)


class Branches:
    """The switching surfaces met while lowering, each with its held side (a mode symbol)."""

    def __init__(self, varying: frozenset[sympy.Symbol], first: int):
        self.varying = varying  # the quantities that change within a step
        self.surfaces: dict[sympy.Expr, sympy.Symbol] = {}
        self.described: dict[sympy.Expr, str] = {}
        self.first = first
        self.where = ""

    def varies(self, expr: sympy.Basic) -> bool:
        return bool(expr.free_symbols & self.varying)

    def side(self, surface: sympy.Expr, what: sympy.Basic, edge: str = "") -> sympy.Symbol:
        """The mode holding the side of ``surface``, made at its first occurrence (``what`` and
        ``edge`` say which function it switches, for the event log)."""
        if surface not in self.surfaces:
            self.surfaces[surface] = symbol(f"branch[{self.first + len(self.surfaces)}]")
            self.described[surface] = f"{short(what, 50)}{edge}{self.where}"
        return self.surfaces[surface]

    # -- the lowering --

    def lower(self, expr: sympy.Basic, memo: dict) -> sympy.Basic:
        """``expr`` with every discontinuous function of a varying argument held (inner ones first)."""
        if expr.is_Atom or isinstance(expr, noevent):
            return expr
        if expr in memo:
            return memo[expr]
        args = [self.lower(a, memo) for a in expr.args]
        rebuilt = expr.func(*args) if any(a is not b for a, b in zip(args, expr.args, strict=True)) else expr
        held = self._held(rebuilt)
        memo[expr] = held
        return held

    def _held(self, e: sympy.Basic) -> sympy.Basic:
        if isinstance(e, (sympy.Abs, ramp)) and self._switches(e):
            self.side(e.args[0], e)  # continuous and never negative: the kink ends the step, the value stays
            return e
        if isinstance(e, (sympy.sign, step)) and self._switches(e):
            above, below = {sympy.sign: (S.One, S.NegativeOne), step: (S.One, S.Zero)}[e.func]
            return _choose(self.side(e.args[0], e), above, below, e)
        if isinstance(e, (sympy.Min, sympy.Max)) and self.varies(e):
            return self._extremum(e)
        if isinstance(e, limit) and self.varies(e):
            x, lo, hi = e.args
            low, high = self.side(x - lo, e, " at lo"), self.side(x - hi, e, " at hi")
            return sympy.Piecewise((lo, low < 0), (hi, high > 0), (x, sympy.And(low > 0, high < 0)), (e, True))
        if isinstance(e, sympy.Piecewise):
            return self._piecewise(e)
        return e

    def _switches(self, e: sympy.Basic) -> bool:
        """A function of a varying argument, unless a time event already stops there (step(t - c))."""
        argument = e.args[0]
        if not self.varies(argument):
            return False
        timed = isinstance(e, (step, ramp)) and argument.free_symbols & self.varying == {TIME_SYMBOL}
        return not (timed and sympy.diff(argument, TIME_SYMBOL) == 1)

    def _extremum(self, e: sympy.Basic) -> sympy.Basic:
        """min/max of two (more: pairwise, from the right): the surface is the difference."""
        first, rest = e.args[0], e.func(*e.args[1:]) if len(e.args) > 2 else e.args[1]
        if len(e.args) > 2:
            rest = self._held(rest) if self.varies(rest) else rest
        pair = e.func(first, rest, evaluate=False)
        s = self.side(first - rest, pair)
        above, below = (first, rest) if e.func is sympy.Max else (rest, first)  # s > 0: first is the larger
        return _choose(s, above, below, pair)

    def _piecewise(self, e: sympy.Piecewise) -> sympy.Basic:
        """Each comparison of varying quantities in the conditions reads its held side."""
        relations = sorted({r for pair in e.args for r in pair.cond.atoms(*_RELATIONS) if self.varies(r)},
                           key=sympy.default_sort_key)
        if not relations:
            return e
        sides = {r: self.side(r.lhs - r.rhs, r) for r in relations}
        held = {r: (s > 0 if isinstance(r, (sympy.StrictGreaterThan, sympy.GreaterThan)) else s < 0)
                for r, s in sides.items()}
        unheld = sympy.Or(*(sympy.Eq(s, 0) for s in dict.fromkeys(sides.values())))
        pairs = [(pair.expr, pair.cond.xreplace(held)) for pair in e.args]
        return sympy.Piecewise((e, unheld), *pairs)

    def events(self) -> tuple[ode.Event, ...]:
        """One crossing event per surface: it flips its held side."""
        return tuple(ode.Event(Trigger.CROSSING, g, None, (ode.Action(s, -s, False),),
                               ode.Origin(self.described[g]), branch=s) for g, s in self.surfaces.items())

    def modes(self) -> tuple[ode.Mode, ...]:
        return tuple(ode.Mode(s.name, s, 0.0, f"held side of {self.described[g]}", branch=True)
                     for g, s in self.surfaces.items())


def _choose(s: sympy.Symbol, above: sympy.Expr, below: sympy.Expr, direct: sympy.Expr) -> sympy.Piecewise:
    """``above`` on the positive side of the surface, ``below`` on the negative, ``direct`` unheld."""
    return sympy.Piecewise((above, s > 0), (below, s < 0), (direct, True))


def _where(origin: ode.Origin) -> str:
    """`` in R element 'slip'``, `` in signal h_ref``: the relation an occurrence is in."""
    text = origin.text.split(":", 1)[0] if ":" in origin.text else origin.text.split(" = ", 1)[0]
    return f" in {text}" if text else ""


def hold_branches(steps: Sequence[ode.Step], derivatives: Sequence[ode.Assignment], varying: Iterable[sympy.Symbol],
                  first: int = 1) -> tuple[list[ode.Step], tuple[ode.Assignment, ...], Branches]:
    """The steps and derivatives with their discontinuous functions held; the surfaces met."""
    branches = Branches(frozenset(varying) | {TIME_SYMBOL}, first)
    memo: dict = {}

    def lowered(a: ode.Assignment) -> ode.Assignment:
        if a.kind not in (ode.AssignKind.ALGEBRAIC, ode.AssignKind.DERIVATIVE):
            return a
        branches.where = _where(a.origin)
        rhs = branches.lower(a.rhs, memo)
        return a if rhs is a.rhs else ode.Assignment(a.target, rhs, a.origin, a.kind, a.unit, a.description)

    new_steps = [lowered(s) if isinstance(s, ode.Assignment) else s for s in steps]
    return new_steps, tuple(lowered(d) for d in derivatives), branches


def strip_noevent(expr: sympy.Basic) -> sympy.Basic:
    """``expr`` without its ``noevent`` marks (they only steer the lowering)."""
    return expr.replace(lambda e: isinstance(e, noevent), lambda e: e.args[0]) if expr.has(noevent) else expr
