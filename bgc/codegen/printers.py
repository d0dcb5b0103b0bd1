"""SymPy printers for generated code: scalar Python, vectorised NumPy, and C99.

Each printer maps a symbol to its identifier by *name* (so assumptions on a symbol never change
the code) and prints every function and the two partial operators (division, power) as the table
of meanings says (``bgc.functions``): the target's library function where it has the meaning,
else a small helper emitted in the generated file, so that the three targets compute the same
doubles, with NaN for every error and never a Python exception.  A function the table does not
know is refused (``strict``), and so is a number that is not a finite double (an imaginary unit,
an infinity, an integer beyond 1e308).  Floats are exact: Python ``repr(float)`` (the shortest
text that reads back as the same double), C ``%.17g``; a whole number or a fraction beyond 2^53
is printed as the double nearest to it, the same on every target.  Every printer records the
helpers it used so the context emits only those.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence

import sympy
from sympy import S
from sympy.core.mul import _keep_coeff
from sympy.printing.c import C99CodePrinter
from sympy.printing.codeprinter import PrintMethodNotImplementedError
from sympy.printing.numpy import NumPyPrinter
from sympy.printing.precedence import PRECEDENCE, precedence
from sympy.printing.pycode import PythonCodePrinter

from ..diagnostics import BgcError, Diagnostic
from ..expr import noevent, pulse, pwm, step
from ..functions import HELPER_PREFIX, MEANINGS, SYMPY_FUNCTIONS, Helper, Library, implementation
from ..printing import OrderedTermsMixin, linear_text

__all__ = ["BgcPythonPrinter", "BgcNumPyPrinter", "BgcCPrinter", "HELPERS", "print_expression",
           "without_singular_derivatives", "plain_arithmetic"]

#: The functions a printer may emit a helper for, in the order the generated files define them.
HELPERS = tuple(m.name for m in MEANINGS)

# Functions that are constant almost everywhere: their derivative is a sum of DiracDeltas, zero
# wherever the generated code is evaluated (sympy leaves d sign(u)/dx unevaluated when it cannot
# prove u real, e.g. with a parameter in a denominator).
_PIECEWISE_CONSTANT = (sympy.sign, sympy.Heaviside, sympy.DiracDelta, sympy.floor, sympy.ceiling, step, pulse, pwm)
#: Whole numbers up to this size are exact doubles and print as themselves.
_EXACT_INTEGER = 2**53


def without_singular_derivatives(expr: sympy.Basic) -> sympy.Basic:
    """``expr`` with every derivative of a piecewise-constant function replaced by 0."""
    if not expr.has(sympy.Derivative):  # the common case; has() walks without rebuilding
        return expr
    return expr.replace(_is_singular_derivative, lambda d: sympy.S.Zero)


def _is_singular_derivative(expr) -> bool:
    return isinstance(expr, sympy.Derivative) and isinstance(expr.expr, _PIECEWISE_CONSTANT)


class _BgcPrinting(OrderedTermsMixin):
    """What the three printers share: symbols by name, the table of meanings, exact numbers."""

    target = ""  # "python", "numpy" or "c": the column of the table of meanings

    def _handle_UnevaluatedExpr(self, expr):
        # sympy rewrites re(UnevaluatedExpr(...)) here by rebuilding the whole tree; most
        # expressions have no re() at all, and then the walk is a quarter of the printing time
        if not expr.has(sympy.re):
            return expr
        return super()._handle_UnevaluatedExpr(expr)

    def _setup(self, identifiers: Mapping[str, str]) -> None:
        self._identifiers = identifiers
        self.used_helpers: set[str] = set()

    def _print(self, expr, **kwargs):
        if isinstance(expr, noevent):  # it only steers the equations stage: x itself
            return self._print(expr.args[0], **kwargs)
        if isinstance(expr, sympy.Function) and type(expr).__name__ not in SYMPY_FUNCTIONS:
            return self._print_not_supported(expr)  # a function without a meaning in the table
        return super()._print(expr, **kwargs)

    def _print_Symbol(self, expr):
        try:
            return self._identifiers[expr.name]
        except KeyError:
            raise _unknown_symbol(expr.name) from None

    _print_Dummy = _print_Symbol

    # -- functions and operators, as the table says --
    def _function(self, name: str) -> str:
        """The name this target calls for the function ``name``; records a helper it needs."""
        how = implementation(name, self.target)
        if isinstance(how, Helper):
            self.used_helpers.add(name)
            return HELPER_PREFIX[self.target] + name
        return how.call

    def _call(self, name: str, args: Sequence[sympy.Basic]) -> str:
        return f"{self._function(name)}({', '.join(self._print(a) for a in args)})"

    def _print_table_function(self, expr):
        return self._call(SYMPY_FUNCTIONS[type(expr).__name__], expr.args)

    def _fold(self, name: str, args) -> str:
        """``f(a, f(b, c))``: a function of two arguments over more."""
        function = self._function(name)
        text = self._print(args[-1])
        for arg in reversed(args[:-1]):
            text = f"{function}({self._print(arg)}, {text})"
        return text

    def _print_Min(self, expr):
        return self._fold("min", expr.args)

    def _print_Max(self, expr):
        return self._fold("max", expr.args)

    def _print_DiracDelta(self, expr):
        return "0.0"

    def _print_Derivative(self, expr):
        if _is_singular_derivative(expr):
            return "0.0"
        return self._print_not_supported(expr)

    def _divide(self, numerator: str, denominator: sympy.Basic) -> str:
        """``numerator / denominator`` as the table's division: the operator, or its helper."""
        how = implementation("div", self.target)
        if isinstance(how, Helper):
            return f"{self._function('div')}({numerator}, {self._print(denominator)})"
        return f"{numerator}/{self.parenthesize(denominator, PRECEDENCE['Mul'])}"

    def _print_Pow(self, expr, rational=False):
        base, exponent = expr.base, expr.exp
        level = precedence(expr)
        if exponent == S.Half:
            return self._call("sqrt", [base])
        if exponent == -S.Half:
            return self._divide(self._one(), sympy.sqrt(base, evaluate=False))
        if exponent is S.NegativeOne:
            return self._divide(self._one(), base)
        how = implementation("pow", self.target)
        if isinstance(how, Library) and how.call == "**":
            return (f"{self.parenthesize(base, level, strict=False)}**"
                    f"{self.parenthesize(exponent, level, strict=False)}")
        return self._call("pow", [base, exponent])

    def _print_Mul(self, expr):
        if not isinstance(implementation("div", self.target), Helper):
            return super()._print_Mul(expr)
        numerator, denominator, sign = _split_fraction(expr, self.order)
        level = precedence(expr)
        if len(numerator) == 1 and sign:
            texts = [self.parenthesize(numerator[0], 0.5 * (PRECEDENCE["Pow"] + PRECEDENCE["Mul"]))]
        else:
            texts = [self.parenthesize(factor, level) for factor in numerator]
        if not denominator:
            return sign + "*".join(texts)
        return sign + self._divide("*".join(texts), sympy.Mul(*denominator, evaluate=False))

    # -- numbers: finite doubles only, the same double on every target --
    def _one(self) -> str:
        return "1"

    def _double(self, value: float) -> str:
        return repr(value)

    def _finite(self, value, text: str) -> str:
        """The double nearest ``value``; a number beyond the range of doubles cannot be generated."""
        try:
            number = float(value)
        except OverflowError:
            number = math.inf
        if not math.isfinite(number) or (number == 0 and value != 0):
            raise PrintMethodNotImplementedError(f"the number {text} is out of the range of double precision")
        return self._double(number)

    def _print_Integer(self, expr):
        if abs(expr.p) <= _EXACT_INTEGER:
            return super()._print_Integer(expr)
        return self._finite(expr.p, _short(expr))

    def _print_Rational(self, expr):
        if abs(expr.p) <= _EXACT_INTEGER and expr.q <= _EXACT_INTEGER:
            return super()._print_Rational(expr)
        return self._finite(sympy.Rational(expr), _short(expr))  # float() of a Rational is correctly rounded

    _print_Half = _print_Rational

    def _print_Float(self, expr):
        return self._finite(float(expr), str(sympy.Float(expr, 3)))

    def _print_ImaginaryUnit(self, expr):
        raise PrintMethodNotImplementedError("a complex number (the imaginary unit), e.g. the square root of "
                                             "a negative constant")

    def _print_Infinity(self, expr):
        raise PrintMethodNotImplementedError("an infinite value")

    _print_NegativeInfinity = _print_ComplexInfinity = _print_Infinity

    def _print_NaN(self, expr):
        raise PrintMethodNotImplementedError("an undefined value (NaN)")


for _sympy_name in SYMPY_FUNCTIONS:
    if _sympy_name not in ("Min", "Max", "Piecewise", "DiracDelta"):
        setattr(_BgcPrinting, f"_print_{_sympy_name}", _BgcPrinting._print_table_function)


class BgcPythonPrinter(_BgcPrinting, PythonCodePrinter):
    """Scalar Python with the ``math`` module: what ``rhs``, ``jacobian`` and ``events`` run."""

    target = "python"

    def __init__(self, identifiers: Mapping[str, str]):
        PythonCodePrinter.__init__(self, {"strict": True, "fully_qualified_modules": True})
        self._setup(identifiers)

    def _print_Piecewise(self, expr):
        parts = [f"({self._print(arg.expr)}) if ({self._print(arg.cond)}) else " for arg in expr.args[:-1]]
        last = expr.args[-1]
        tail = f"({self._print(last.expr)})"
        if last.cond != sympy.true:  # no branch holds: not a number
            tail = f"({tail} if ({self._print(last.cond)}) else math.nan)"
        return "(" + "".join(parts) + tail + ")"


class BgcNumPyPrinter(_BgcPrinting, NumPyPrinter):
    """Element-wise NumPy: what ``rhs_vectorized`` and ``outputs_vectorized`` run on arrays."""

    target = "numpy"

    def __init__(self, identifiers: Mapping[str, str]):
        NumPyPrinter.__init__(self, {"strict": True, "fully_qualified_modules": True})
        self._setup(identifiers)

    def _print_Piecewise(self, expr):
        last = expr.args[-1]
        text = self._print(last.expr)
        if last.cond != sympy.true:
            text = f"numpy.where({self._print(last.cond)}, {text}, numpy.nan)"
        for arg in reversed(expr.args[:-1]):
            text = f"numpy.where({self._print(arg.cond)}, {self._print(arg.expr)}, {text})"
        return text

    def _logic(self, function: str, args) -> str:
        args = sorted(args, key=sympy.default_sort_key)
        text = self._print(args[-1])
        for arg in reversed(args[:-1]):
            text = f"{function}({self._print(arg)}, {text})"
        return text

    def _print_And(self, expr):
        return self._logic("numpy.logical_and", expr.args)

    def _print_Or(self, expr):
        return self._logic("numpy.logical_or", expr.args)


class BgcCPrinter(_BgcPrinting, C99CodePrinter):
    """C99 over ``double``, only ``<math.h>``: what the C target runs."""

    target = "c"

    def __init__(self, identifiers: Mapping[str, str]):
        # no math_macros: M_PI, M_SQRT2, ... are POSIX, not C99; numbers print as 17-digit literals
        C99CodePrinter.__init__(self, {"strict": True, "precision": 17, "math_macros": {}})
        self._setup(identifiers)

    def _one(self) -> str:
        return "1.0"

    def _double(self, value: float) -> str:
        text = f"{value:.17g}"
        return text if ("." in text or "e" in text) else text + ".0"

    def _print_NumberSymbol(self, expr):
        # M_PI and friends are not C99; a 17-digit literal is the same double
        return self._double(float(expr))

    _print_Pi = _print_Exp1 = _print_EulerGamma = _print_GoldenRatio = _print_Catalan = _print_NumberSymbol

    def _print_BooleanTrue(self, expr):
        return "1"

    def _print_BooleanFalse(self, expr):
        return "0"

    def _print_Piecewise(self, expr):
        last = expr.args[-1]
        text = f"({self._print(last.expr)})"
        if last.cond != sympy.true:
            text = f"(({self._print(last.cond)}) ? {text} : NAN)"
        for arg in reversed(expr.args[:-1]):
            text = f"(({self._print(arg.cond)}) ? ({self._print(arg.expr)}) : {text})"
        return text

    def _print_Not(self, expr):
        return "!" + self.parenthesize(expr.args[0], precedence(expr))


def print_expression(printer, expr: sympy.Basic, where: str) -> str:
    """Print ``expr``; an untranslatable construct becomes a BgcError naming ``where``."""
    text = linear_text(expr, printer._print_Symbol)  # most steps of a bond graph: no doprint needed
    if text is not None:
        return text
    try:
        return printer.doprint(expr)
    except PrintMethodNotImplementedError as error:
        first = str(error).splitlines()[0]
        raise BgcError([Diagnostic(f"cannot generate code for {where}: {first}", None)]) from None


def plain_arithmetic(expr: sympy.Basic) -> bool:
    """Whether ``expr`` is numbers and symbols under + and * only (no division, no power).

    The scalar Python and the NumPy printer print such an expression to the same text, so the
    Python target prints it once for ``rhs`` and ``rhs_vectorized``.  (Division and powers are
    helpers in scalar Python, operators in NumPy.)"""
    stack = [expr]
    while stack:
        node = stack.pop()
        kind = type(node)
        if kind is sympy.Symbol or node.is_Rational or kind is sympy.Float:
            continue
        if kind is sympy.Add or kind is sympy.Mul:
            stack.extend(node.args)
        else:
            return False
    return True


def _unknown_symbol(name: str) -> BgcError:
    return BgcError([Diagnostic(
        f"generated code refers to '{name}', which is not a state, parameter, mode, input, "
        "constant or computed quantity of the model", None)])


def _split_fraction(expr: sympy.Mul, order) -> tuple[list, list, str]:
    """The numerator and denominator factors of a product and its sign, as sympy's code printers
    split them (``CodePrinter._print_Mul``): a factor with a negative rational exponent goes below."""
    coefficient, rest = expr.as_coeff_Mul()
    sign = ""
    if coefficient < 0:
        expr, sign = _keep_coeff(-coefficient, rest), "-"
    factors = expr.as_ordered_factors() if order not in ("old", "none") else sympy.Mul.make_args(expr)
    numerator, denominator = [], []
    for factor in factors:
        if factor.is_commutative and factor.is_Pow and factor.exp.is_Rational and factor.exp.is_negative:
            denominator.append(sympy.Pow(factor.base, -factor.exp, evaluate=factor.exp == -1))
        else:
            numerator.append(factor)
    return numerator or [S.One], denominator, sign


def _short(number: sympy.Rational) -> str:
    """A number of any size in a few digits, for a message."""
    return str(sympy.Float(number, 3))
