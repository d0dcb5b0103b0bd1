"""Expressions of the bond-graph language as sympy objects, built without eval.

The DSL transformer calls ``call(name, args)`` for every function application it meets; only
the functions in ``FUNCTIONS`` exist.  bgc's own signal functions (``step``, ``ramp``,
``pulse``, ``pwm``, ``limit``) are sympy ``Function`` subclasses so they survive
simplification and reach the code printers by name.  Their derivatives are the ones a simulator
wants: zero almost everywhere for the piecewise-constant ones.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass

import sympy
from sympy import S

__all__ = ["symbol", "step", "ramp", "pulse", "pwm", "limit", "noevent", "FUNCTIONS", "Function", "TIME_SYMBOL",
           "COMPARISONS", "SYMPY_ERRORS", "is_condition", "is_matrix", "what_is", "matrix_problem",
           "too_large_power", "is_undefined", "arity_problem", "constant_problem", "constant_problem_in"]


def symbol(name: str) -> sympy.Symbol:
    """The one way bgc makes a symbol: every name denotes a real quantity."""
    return sympy.Symbol(name, real=True)


TIME_SYMBOL = symbol("t")


class step(sympy.Function):
    """Unit step: 1 for x >= 0, else 0 (``step(t - 2.5)`` switches on at 2.5 s)."""

    nargs = 1

    @classmethod
    def eval(cls, x):
        if x.is_extended_real and x.is_number:
            return S.One if x >= 0 else S.Zero
        return None

    def fdiff(self, argindex=1):
        return S.Zero


class ramp(sympy.Function):
    """Unit ramp: x for x >= 0, else 0."""

    nargs = 1

    @classmethod
    def eval(cls, x):
        if x.is_extended_real and x.is_number:
            return x if x >= 0 else S.Zero
        return None

    def fdiff(self, argindex=1):
        return step(self.args[0])


class pulse(sympy.Function):
    """Rectangular pulse ``pulse(t, t0, t1)``: 1 for t0 <= t < t1, else 0."""

    nargs = 3

    def fdiff(self, argindex=1):
        return S.Zero


class pwm(sympy.Function):
    """Pulse-width modulation ``pwm(t, period, duty)``: 1 while (t mod period) < duty*period."""

    nargs = 3

    def fdiff(self, argindex=1):
        return S.Zero


class limit(sympy.Function):
    """Saturation ``limit(x, lo, hi)``: x clipped to [lo, hi] (NaN for lo > hi: bgc.functions)."""

    nargs = 3

    @classmethod
    def eval(cls, x, lo, hi):
        if all(a.is_number and a.is_extended_real for a in (x, lo, hi)) and _holds(lambda: lo <= hi):
            return sympy.Min(sympy.Max(x, lo), hi)
        return None

    def fdiff(self, argindex=1):
        x, lo, hi = self.args
        inside = sympy.And(x > lo, x < hi)
        if argindex == 1:
            return sympy.Piecewise((S.One, inside), (S.Zero, True))
        if argindex == 2:
            return sympy.Piecewise((S.One, x <= lo), (S.Zero, True))
        return sympy.Piecewise((S.One, x >= hi), (S.Zero, True))


class noevent(sympy.Function):
    """``noevent(x)`` is x, evaluated directly: the discontinuous functions inside it are not held
    on their branch within a step and their switching surfaces are no events
    (``bgc.equations.branches``); Modelica's ``noEvent``.  The printers print x."""

    nargs = 1

    @classmethod
    def eval(cls, x):
        if x.is_number or x.is_Symbol:
            return x
        return None

    def fdiff(self, argindex=1):
        return S.One


def _piecewise(args: Sequence[sympy.Basic]) -> sympy.Basic:
    """``piecewise(c1, v1, c2, v2, ..., default)``: the first value whose condition holds."""
    pairs = [(args[i + 1], args[i]) for i in range(0, len(args) - 1, 2)]
    return sympy.Piecewise(*pairs, (args[-1], True))


def _diag(args: Sequence[sympy.Basic]) -> sympy.Basic:
    return sympy.ImmutableMatrix(sympy.diag(*args))


@dataclass(frozen=True)
class Function:
    """A function callable from the language: its arity and how to build the sympy node."""

    min_args: int
    max_args: int | None
    build: Callable[[list[sympy.Basic]], sympy.Basic]
    odd_arity: bool = False  # piecewise takes pairs plus a default
    implicit_time: bool = False  # pwm(T, alpha) and pulse(t0, t1) read the time themselves
    doc: str = ""
    #: why constant arguments are outside the function's domain (bgc.functions: an error, NaN at
    #: run time), or ""; decided at compile time
    problem: Callable[[list[sympy.Basic]], str] = lambda args: ""


def _one(f):
    return lambda a: f(a[0])


def _timed(cls: type[sympy.Function]) -> Callable[[list[sympy.Basic]], sympy.Basic]:
    return lambda a: cls(TIME_SYMBOL, *a) if len(a) == 2 else cls(*a)


def _atan2(args: list[sympy.Basic]) -> sympy.Basic:
    """``atan2(y, x)``; ``atan2(0, 0)`` is 0, as C99 and every target compute it (sympy: NaN)."""
    if args[0].is_zero and args[1].is_zero:
        return S.Zero
    return sympy.atan2(args[0], args[1])


def _holds(relation: Callable[[], sympy.Basic]) -> bool:
    """Whether a comparison of numbers holds; False if it cannot be decided (complex, symbolic)."""
    try:
        return bool(relation())
    except (TypeError, ValueError):
        return False


def _both_numbers(*values: sympy.Basic) -> bool:
    return all(v.is_number and v.is_extended_real for v in values)


def _limit_problem(args: list[sympy.Basic]) -> str:
    lo, hi = args[1], args[2]
    if _both_numbers(lo, hi) and _holds(lambda: lo > hi):
        return f"has its lower limit above its upper limit ({lo} > {hi})"
    return ""


def _pulse_problem(args: list[sympy.Basic]) -> str:
    t0, t1 = args[-2], args[-1]
    if _both_numbers(t0, t1) and _holds(lambda: t1 < t0):
        return f"ends before it starts ({t1} < {t0})"
    return ""


def _pwm_problem(args: list[sympy.Basic]) -> str:
    period = args[-2]
    if _both_numbers(period) and _holds(lambda: period <= 0):
        return f"needs a positive period, got {period}"
    return ""


FUNCTIONS: dict[str, Function] = {
    "abs": Function(1, 1, _one(sympy.Abs), doc="absolute value"),
    "sign": Function(1, 1, _one(sympy.sign), doc="-1, 0 or 1"),
    "sqrt": Function(1, 1, _one(sympy.sqrt), doc="square root"),
    "exp": Function(1, 1, _one(sympy.exp), doc="exponential"),
    "log": Function(1, 1, _one(sympy.log), doc="natural logarithm"),
    "sin": Function(1, 1, _one(sympy.sin), doc="sine"),
    "cos": Function(1, 1, _one(sympy.cos), doc="cosine"),
    "tan": Function(1, 1, _one(sympy.tan), doc="tangent"),
    "asin": Function(1, 1, _one(sympy.asin), doc="arc sine"),
    "acos": Function(1, 1, _one(sympy.acos), doc="arc cosine"),
    "atan": Function(1, 1, _one(sympy.atan), doc="arc tangent"),
    "atan2": Function(2, 2, _atan2, doc="atan2(y, x)"),
    "sinh": Function(1, 1, _one(sympy.sinh), doc="hyperbolic sine"),
    "cosh": Function(1, 1, _one(sympy.cosh), doc="hyperbolic cosine"),
    "tanh": Function(1, 1, _one(sympy.tanh), doc="hyperbolic tangent"),
    "min": Function(2, None, lambda a: sympy.Min(*a), doc="smallest argument"),
    "max": Function(2, None, lambda a: sympy.Max(*a), doc="largest argument"),
    "limit": Function(3, 3, lambda a: limit(*a), doc="limit(x, lo, hi): saturation", problem=_limit_problem),
    "step": Function(1, 1, _one(step), doc="step(x): 1 for x >= 0"),
    "ramp": Function(1, 1, _one(ramp), doc="ramp(x): max(x, 0)"),
    "pulse": Function(2, 3, _timed(pulse), implicit_time=True,
                      doc="pulse(t0, t1) or pulse(t, t0, t1): 1 for t0 <= t < t1", problem=_pulse_problem),
    "pwm": Function(2, 3, _timed(pwm), implicit_time=True,
                    doc="pwm(period, duty): 1 for the first duty*period of each period", problem=_pwm_problem),
    "noevent": Function(1, 1, _one(noevent), doc="noevent(x): x, its discontinuities evaluated directly, no events"),
    "piecewise": Function(3, None, _piecewise, odd_arity=True,
                          doc="piecewise(c1, v1, ..., default)"),
    "diag": Function(1, None, _diag, doc="diagonal matrix"),
}

#: Names with a fixed meaning in every expression.
CONSTANTS: dict[str, sympy.Basic] = {"pi": sympy.pi}


# ---- what the transformer checks of the values it combines ------------------------------

COMPARISONS = {"<": sympy.Lt, "<=": sympy.Le, ">": sympy.Gt, ">=": sympy.Ge,
                "==": sympy.Eq, "!=": sympy.Ne}
_UNDEFINED = (sympy.zoo, sympy.nan, sympy.oo, -sympy.oo)
#: Largest exponent of a power of two numbers that is computed exactly (10^10^10 would not finish).
MAX_EXACT_EXPONENT = 1024
#: Decimal exponents of the numbers a double can hold.
DOUBLE_EXPONENTS = range(-324, 309)
#: Errors sympy raises for operands it cannot combine; reported as a user error, never passed on.
SYMPY_ERRORS = (TypeError, ValueError, ArithmeticError, NotImplementedError,
                 sympy.ShapeError, sympy.NonSquareMatrixError)


def is_condition(value: sympy.Basic) -> bool:
    """Whether ``value`` is true or false (a comparison, and/or/not) rather than a number."""
    # sympy's Symbol is also a Boolean, so test for the condition-making classes themselves
    boolalg = sympy.logic.boolalg
    return isinstance(value, (boolalg.BooleanFunction, boolalg.BooleanAtom, sympy.core.relational.Relational))


def is_matrix(value: sympy.Basic) -> bool:
    """Whether ``value`` is a matrix (a multibond modulus, a field's parameters)."""
    return isinstance(value, sympy.MatrixBase)


def what_is(value: sympy.Basic) -> str | None:
    """'a condition' or 'a matrix' for a value that is not a plain number, else None."""
    if is_condition(value):
        return "a condition"
    if is_matrix(value):
        return "a matrix"
    return None


def _shape(value: sympy.MatrixBase) -> str:
    return f"{value.shape[0]}x{value.shape[1]}"


def matrix_problem(op: str, left: sympy.Basic, right: sympy.Basic) -> str | None:
    """Why ``left op right`` is not defined for matrix operands, or None if it is."""
    lm, rm = is_matrix(left), is_matrix(right)
    if not (lm or rm):
        return None
    if op in "+-":
        verb = "add" if op == "+" else "subtract"
        if lm != rm:
            return f"cannot {verb} a matrix and a number"
        if left.shape != right.shape:
            return f"cannot {verb} a {_shape(left)} matrix and a {_shape(right)} matrix"
    if op == "*" and lm and rm and left.shape[1] != right.shape[0]:
        return f"cannot multiply a {_shape(left)} matrix by a {_shape(right)} matrix"
    if op == "/" and rm:
        return "cannot divide by a matrix"
    if op == "^":
        return "a matrix cannot be raised to a power" if lm else "the exponent of a power cannot be a matrix"
    return None


def too_large_power(base: sympy.Basic, exponent: sympy.Basic) -> bool:
    """Whether ``base ^ exponent`` of two numbers is too large to compute exactly."""
    return (base.is_number and exponent.is_Rational and abs(exponent) > MAX_EXACT_EXPONENT
            and base not in (sympy.S.Zero, sympy.S.One, sympy.S.NegativeOne))


def is_undefined(value: sympy.Basic) -> bool:
    """Whether a division by zero or a log of zero left an infinity or NaN in ``value``."""
    return any(value.has(u) for u in _UNDEFINED)


def constant_problem(value: sympy.Basic) -> str:
    """Why the constant ``value`` cannot be a double in generated code, or '' if it can: a complex
    number (``sqrt(-1)``, ``log(-1)``), or beyond the range of doubles (``1e300 * 1e300``, ``exp(1000)``)."""
    if value.is_Rational and abs(value.p) < _EXACT and value.q < _EXACT:
        return ""  # the common case: a small whole number or fraction
    try:
        number = sympy.N(value, 17)
        real, imaginary = (float(part) for part in number.as_real_imag())
    except (TypeError, ValueError, ArithmeticError):
        return f"this constant is not a real number: its value is {_short(value)}"
    if imaginary != 0:
        return f"this constant is not a real number: its value is {_short(value)}"
    if not math.isfinite(real) or (real == 0 and not value.is_zero):
        return (f"this constant is out of the range of double precision (about 1e-308 to 1e308): "
                f"its value is {_short(value)}")
    return ""


def constant_problem_in(value: sympy.Basic) -> str:
    """The first ``constant_problem`` of a constant in ``value`` (a whole expression), or ''.

    Only the largest constant parts are evaluated, each once; an imaginary unit anywhere (``sqrt(-x^2)``
    is ``I*|x|``) makes the expression complex."""
    if is_matrix(value):
        return next((p for p in map(constant_problem_in, value) if p), "")
    stack = [value]
    while stack:
        node = stack.pop()
        if node is S.ImaginaryUnit:
            return f"this expression is not a real number: it has an imaginary part ({_short(value)})"
        if getattr(node, "is_number", False) and isinstance(node, sympy.Expr):
            problem = constant_problem(node)
            if problem:
                return problem
            continue
        stack.extend(node.args)
    return ""


def _short(value: sympy.Basic) -> str:
    """A value in few characters, for a message."""
    if value.is_Rational and (abs(value.p) >= _EXACT or value.q >= _EXACT):
        return str(sympy.Float(value, 3))
    text = str(value)
    if len(text) <= 40:
        return text
    return str(sympy.N(value, 3)) if value.is_number else text[:37] + "..."


_EXACT = 2**53


def arity_problem(function: Function, n: int) -> str:
    """Why ``n`` arguments do not fit ``function``, or '' if they do."""
    if function.max_args == function.min_args and n != function.min_args:
        plural = "s" if function.min_args != 1 else ""
        return f"takes {function.min_args} argument{plural}"
    if n < function.min_args:
        return f"takes at least {function.min_args} arguments"
    if function.max_args is not None and n > function.max_args:
        return f"takes at most {function.max_args} arguments"
    if function.odd_arity and n % 2 == 0:
        return "takes condition/value pairs and a final default (an odd number of arguments)"
    return ""
