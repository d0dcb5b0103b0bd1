"""The unit of an expression, as a ``Form``, with the requirements its operations make.

A sum needs terms of one unit; ``sqrt``, ``abs``, ``min``, ``max``, ``limit``, ``ramp`` keep the
unit of their arguments; ``atan2``, ``pulse``, ``piecewise`` and a comparison need arguments (or
sides, or values) of one unit.  ``exp``, ``sin``, ... need a dimensionless argument, and ``log`` too
except in a difference of logarithms of one unit (``log(a) - log(b)`` is ``log(a/b)``).

Gradual by design: a number takes the unit its place needs, so ``Se s = 5`` says nothing about
the source's effort and ``T0 + 5*step(t - 1)`` adds 5 of T0's unit.  The values of ``step``,
``sign``, ``pulse`` and ``pwm`` are numbers in that sense.  A function of the time alone,
``sin(t)`` or ``exp(-t)``, reads the time as a number of seconds.

The expressions are sympy's, which has already folded ``a - b`` into ``a + (-1)*b``: a mismatch is
located by the names it involves (their spans in the source), or else by the whole expression.
"""

from __future__ import annotations

from collections.abc import Callable
from fractions import Fraction

import sympy

from .. import ir
from ..diagnostics import Note, Span
from ..expr import TIME_SYMBOL, limit, noevent, pulse, pwm, ramp, step
from ..units import DIMENSIONLESS, SECOND
from .solver import FREE, Form, Site, Solver, constant, variable

__all__ = ["FormBuilder", "span_of"]

#: Functions whose argument must be dimensionless, by the name a user writes.
_TRANSCENDENTAL = {
    sympy.exp: "exp", sympy.sin: "sin", sympy.cos: "cos", sympy.tan: "tan", sympy.cot: "cot", sympy.sec: "sec",
    sympy.csc: "csc", sympy.asin: "asin", sympy.acos: "acos", sympy.atan: "atan", sympy.sinh: "sinh",
    sympy.cosh: "cosh", sympy.tanh: "tanh", sympy.asinh: "asinh", sympy.acosh: "acosh", sympy.atanh: "atanh",
}
#: Functions whose value is a number that takes any unit (0, 1 or -1), whatever their arguments.
_SWITCHES = (step, sympy.sign)
#: Functions whose arguments share one unit, which is also their value's.
_SAME_UNIT = {sympy.Min: "min", sympy.Max: "max", limit: "limit"}
_RELATIONS = (sympy.core.relational.Relational,)
_LOG_NOTE = Note("a logarithm needs a dimensionless argument; log(a) - log(b) of one unit is the logarithm of a/b")
_LOGIC = (sympy.logic.boolalg.BooleanFunction,)


def _is_number(node: sympy.Basic) -> bool:
    """A number, or a number's power (``pi``, ``1/pi``, ``sqrt(2)``): it may convert a unit's scale."""
    return bool(node.is_number) and not node.free_symbols


class FormBuilder:
    """Builds the forms of the expressions of one model, adding their requirements to a solver."""

    def __init__(self, solver: Solver, lookup: Callable[[str], int | None]):
        self.solver = solver
        self.lookup = lookup
        self._time = constant(SECOND)
        self._forms: dict[sympy.Basic, Form] = {}

    def form(self, value: sympy.Basic, expr: ir.Expr, owner: str) -> Form:
        """The unit of ``value`` (an expression of ``expr``), its logarithms settled.

        The same expression of the same names (``m`` of a thousand masses) is walked once: its
        requirements are the same, and one place is enough to report them.
        """
        known = self._forms.get(value)
        if known is None:
            walk = _Walk(self, expr, owner)
            known = self._forms[value] = walk.settle(walk.form(value), value)
        return known

    def condition(self, value: sympy.Basic, expr: ir.Expr, owner: str) -> None:
        """Check a condition (``x > 0 and b == 1``): each comparison between two sides of one unit."""
        _Walk(self, expr, owner).form(value)


class _Walk:
    """One expression's walk: the forms of its nodes and the sites of its requirements."""

    def __init__(self, builder: FormBuilder, expr: ir.Expr, owner: str):
        self.b = builder
        self.expr = expr
        self.owner = owner

    def site(self, what: str, node: sympy.Basic, kind: str, notes: tuple[Note, ...] = ()) -> Site:
        return Site(what, lambda: span_of(node, self.expr), self.owner, notes, kind)

    def require(self, lhs: Form, rhs: Form, what: str, node: sympy.Basic, kind: str,
                notes: tuple[Note, ...] = ()) -> None:
        self.b.solver.require(lhs, rhs, self.site(what, node, kind, notes))

    def settle(self, form: Form, node: sympy.Basic) -> Form:
        """Use a sum of logarithms as a number: what is under its logarithms must be dimensionless."""
        if form.log is None:
            return form
        self.require(constant(DIMENSIONLESS), form.log, "the argument of 'log'", node, "log", (_LOG_NOTE,))
        return form.plain()

    # -- nodes --
    def form(self, node: sympy.Basic) -> Form:
        if node.is_Number or isinstance(node, sympy.NumberSymbol) or node is sympy.S.ImaginaryUnit:
            return FREE
        if node.is_Symbol:
            return self._symbol(node)
        if node.is_Add:
            return self._add(node)
        if node.is_Mul:
            return self._mul(node)
        if node.is_Pow:
            return self._pow(node)
        if isinstance(node, _RELATIONS):
            return self._compare(node)
        if isinstance(node, _LOGIC):
            for arg in node.args:
                self.form(arg)
            return FREE
        if isinstance(node, sympy.Piecewise):
            return self._piecewise(node)
        return self._function(node)

    def _symbol(self, node: sympy.Symbol) -> Form:
        if node == TIME_SYMBOL:
            return self.b._time
        index = self.b.lookup(node.name)
        return variable(index) if index is not None else FREE

    def _add(self, node: sympy.Add) -> Form:
        forms = [(arg, self.form(arg)) for arg in node.args]
        fixed = [(arg, f) for arg, f in forms if not f.free]
        log = None
        for part in (f.log for _, f in forms if f.log is not None):
            log = part if log is None else log * part
        if not fixed:
            return FREE if log is None else Form(DIMENSIONLESS, free=True, log=log)
        (first_arg, first), *others = fixed
        for arg, other in others:
            self.require(first.plain(), other.plain(), "a sum", arg, "sum")
        return Form(first.const, first.terms, log=log, numeric=any(f.numeric for _, f in fixed))

    def _mul(self, node: sympy.Mul) -> Form:
        coefficient, factors = node.as_coeff_mul()
        forms = [(f, self.form(f)) for f in factors]
        if len(forms) == 1 and forms[0][1].log is not None and coefficient.is_Rational:
            f = forms[0][1]  # a multiple of a logarithm keeps its logarithmic part: 2 log(x) = log(x^2)
            return Form(f.const, f.terms, f.free, f.log ** Fraction(int(coefficient.p), int(coefficient.q)))
        fixed = [f for f in (self.settle(f, arg) for arg, f in forms) if not f.free]
        if not fixed:
            return FREE
        result = fixed[0]
        for f in fixed[1:]:
            result = result * f
        if not result.numeric and (abs(coefficient) != 1 or any(_is_number(f) for f in factors)):
            result = Form(result.const, result.terms, numeric=True)
        return result

    def _pow(self, node: sympy.Pow) -> Form:
        base, exponent = node.args
        base_form = self.settle(self.form(base), base)
        if exponent.is_Rational:
            return base_form ** Fraction(int(exponent.p), int(exponent.q))
        exponent_form = self.settle(self.form(exponent), exponent)
        self.require(constant(DIMENSIONLESS), exponent_form, "an exponent", exponent,
                     "exponent")
        self.require(constant(DIMENSIONLESS), base_form, "the base of a power with an exponent that is not a number",
                     base, "base")
        return constant(DIMENSIONLESS)

    def _compare(self, node) -> Form:
        left, right = (self.settle(self.form(a), a) for a in node.args)
        if not left.free:
            self.require(left, right, "a comparison", node.args[1], "compare")
        return FREE

    def _piecewise(self, node: sympy.Piecewise) -> Form:
        values = []
        for value, condition in node.args:
            values.append((value, self.settle(self.form(value), value)))
            self.form(condition)
        return self._same(values, "piecewise")

    def _same(self, values: list[tuple[sympy.Basic, Form]], name: str) -> Form:
        fixed = [(arg, f) for arg, f in values if not f.free]
        if not fixed:
            return FREE
        first = fixed[0][1]
        for arg, other in fixed[1:]:
            self.require(first, other, f"the arguments of '{name}'", arg, "same")
        return first

    def _function(self, node: sympy.Basic) -> Form:
        func = node.func
        args = [(a, self.settle(self.form(a), a)) for a in node.args]
        if func in _TRANSCENDENTAL:
            for arg, f in args:
                if not _seconds(f):
                    self.require(constant(DIMENSIONLESS), f, f"the argument of '{_TRANSCENDENTAL[func]}'", arg,
                                 "argument")
            return constant(DIMENSIONLESS)
        if func is sympy.log:
            f = args[0][1]
            return constant(DIMENSIONLESS) if f.free or _seconds(f) else Form(DIMENSIONLESS, log=f)
        if func in _SWITCHES:
            return FREE
        if func in _SAME_UNIT:
            return self._same(args, _SAME_UNIT[func])
        if func in (sympy.Abs, ramp, noevent):
            return args[0][1]
        if func is sympy.atan2:
            self._same(args, "atan2")
            return constant(DIMENSIONLESS)
        if func is pulse:
            self._same(args, "pulse")
            return FREE
        if func is pwm:
            self._same(args[:2], "pwm")
            self.require(constant(DIMENSIONLESS), args[2][1], "the duty cycle of 'pwm'", args[2][0], "argument")
            return FREE
        return FREE  # a node bgc does not write (sympy's own rewriting): no requirement


def _seconds(form: Form) -> bool:
    """An argument written with the time and numbers alone, ``sin(t)``, ``exp(-2*t)``: t in seconds."""
    return not form.terms and bool(form.const.dims) and all(d == "[time]" for d, _ in form.const.dims)


def span_of(node: sympy.Basic, expr: ir.Expr) -> Span:
    """The source span of the names in ``node``, if they sit on one line; else the whole expression."""
    names = {s.name for s in node.free_symbols} if isinstance(node, sympy.Basic) else set()
    spans = [r.span for r in expr.refs if r.name in names]
    if not spans or len({(s.path, s.line, s.end_line) for s in spans}) != 1:
        return expr.span
    first = min(spans, key=lambda s: s.column)
    last = max(spans, key=lambda s: s.end_column)
    return Span(first.path, first.line, first.column, last.end_line, last.end_column)
