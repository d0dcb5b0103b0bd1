"""SymPy printers for generated code: scalar Python, vectorised NumPy, and C99.

Each printer maps a symbol to its identifier by *name* (so assumptions on a symbol never change
the code), prints bgc's own functions (``step``, ``ramp``, ``pulse``, ``pwm``, ``limit``) and
``sign``/``Heaviside`` as small helpers emitted in the generated file, prints ``DiracDelta`` as 0
(it only appears in derivatives of piecewise-constant functions, which are zero almost
everywhere), and refuses anything it cannot translate (``strict``).  Floats are exact: Python
``repr(float)`` (the shortest text that reads back as the same double), C ``%.17g``.  Every printer
records the helpers it used so the context emits only those.
"""

from __future__ import annotations

from collections.abc import Mapping

import sympy
from sympy.printing.c import C99CodePrinter
from sympy.printing.codeprinter import PrintMethodNotImplementedError
from sympy.printing.numpy import NumPyPrinter
from sympy.printing.precedence import precedence
from sympy.printing.pycode import PythonCodePrinter

from ..diagnostics import BgcError, Diagnostic
from ..expr import pulse, pwm, step
from ..printing import OrderedTermsMixin, linear_text

__all__ = ["BgcPythonPrinter", "BgcNumPyPrinter", "BgcCPrinter", "HELPERS", "print_expression",
           "without_singular_derivatives", "plain_arithmetic"]

#: bgc's helper functions, in the order the generated files define them.
HELPERS = ("step", "ramp", "pulse", "pwm", "limit", "sign", "heaviside", "mod")

# sympy function name -> helper name (the generated function is <prefix><helper>)
_HELPER_OF_FUNCTION = {"step": "step", "ramp": "ramp", "pulse": "pulse", "pwm": "pwm", "limit": "limit",
                       "sign": "sign", "Heaviside": "heaviside", "Mod": "mod"}


# Functions that are constant almost everywhere: their derivative is a sum of DiracDeltas, zero
# wherever the generated code is evaluated (sympy leaves d sign(u)/dx unevaluated when it cannot
# prove u real, e.g. with a parameter in a denominator).
_PIECEWISE_CONSTANT = (sympy.sign, sympy.Heaviside, sympy.DiracDelta, sympy.floor, sympy.ceiling, step, pulse, pwm)


def without_singular_derivatives(expr: sympy.Basic) -> sympy.Basic:
    """``expr`` with every derivative of a piecewise-constant function replaced by 0."""
    if not expr.has(sympy.Derivative):  # the common case; has() walks without rebuilding
        return expr
    return expr.replace(_is_singular_derivative, lambda d: sympy.S.Zero)


def _is_singular_derivative(expr) -> bool:
    return isinstance(expr, sympy.Derivative) and isinstance(expr.expr, _PIECEWISE_CONSTANT)


class _BgcPrinting(OrderedTermsMixin):
    """What the three printers share: symbols by name, bgc helpers, exact floats, fast term order."""

    helper_prefix = ""

    def _handle_UnevaluatedExpr(self, expr):
        # sympy rewrites re(UnevaluatedExpr(...)) here by rebuilding the whole tree; most
        # expressions have no re() at all, and then the walk is a quarter of the printing time
        if not expr.has(sympy.re):
            return expr
        return super()._handle_UnevaluatedExpr(expr)

    def _setup(self, identifiers: Mapping[str, str]) -> None:
        self._identifiers = identifiers
        self.used_helpers: set[str] = set()

    def _print_Symbol(self, expr):
        try:
            return self._identifiers[expr.name]
        except KeyError:
            raise _unknown_symbol(expr.name) from None

    _print_Dummy = _print_Symbol

    def _helper(self, expr, name: str) -> str:
        self.used_helpers.add(name)
        args = ", ".join(self._print(a) for a in expr.args)
        return f"{self.helper_prefix}{name}({args})"

    def _print_step(self, expr):
        return self._helper(expr, "step")

    def _print_ramp(self, expr):
        return self._helper(expr, "ramp")

    def _print_pulse(self, expr):
        return self._helper(expr, "pulse")

    def _print_pwm(self, expr):
        return self._helper(expr, "pwm")

    def _print_limit(self, expr):
        return self._helper(expr, "limit")

    def _print_sign(self, expr):
        return self._helper(expr, "sign")

    def _print_Heaviside(self, expr):
        return self._helper(expr, "heaviside")

    def _print_Mod(self, expr):
        return self._helper(expr, "mod")

    def _print_DiracDelta(self, expr):
        return "0.0"

    def _print_Derivative(self, expr):
        if _is_singular_derivative(expr):
            return "0.0"
        return self._print_not_supported(expr)


class BgcPythonPrinter(_BgcPrinting, PythonCodePrinter):
    """Scalar Python with the ``math`` module: what ``rhs``, ``jacobian`` and ``events`` run."""

    helper_prefix = "_bgc_"

    def __init__(self, identifiers: Mapping[str, str]):
        PythonCodePrinter.__init__(self, {"strict": True, "fully_qualified_modules": True})
        self._setup(identifiers)

    def _print_Float(self, expr):
        return repr(float(expr))

    def _print_Piecewise(self, expr):
        parts = [f"({self._print(arg.expr)}) if ({self._print(arg.cond)}) else " for arg in expr.args[:-1]]
        last = expr.args[-1]
        tail = f"({self._print(last.expr)})"
        if last.cond != sympy.true:  # no branch holds: not a number
            tail = f"({tail} if ({self._print(last.cond)}) else math.nan)"
        return "(" + "".join(parts) + tail + ")"

    def _print_Min(self, expr):
        return "min(" + ", ".join(self._print(a) for a in expr.args) + ")"

    def _print_Max(self, expr):
        return "max(" + ", ".join(self._print(a) for a in expr.args) + ")"


class BgcNumPyPrinter(_BgcPrinting, NumPyPrinter):
    """Element-wise NumPy: what ``rhs_vectorized`` and ``outputs_vectorized`` run on arrays."""

    helper_prefix = "_bgc_v"

    def __init__(self, identifiers: Mapping[str, str]):
        NumPyPrinter.__init__(self, {"strict": True, "fully_qualified_modules": True})
        self._setup(identifiers)

    def _print_Float(self, expr):
        return repr(float(expr))

    def _print_Pow(self, expr, rational=False):
        # like the scalar printer (1/x, not NumPy's x**(-1.0)), so both give the same doubles
        return self._hprint_Pow(expr, rational=rational, sqrt="numpy.sqrt")

    def _print_Piecewise(self, expr):
        last = expr.args[-1]
        text = self._print(last.expr)
        if last.cond != sympy.true:
            text = f"numpy.where({self._print(last.cond)}, {text}, numpy.nan)"
        for arg in reversed(expr.args[:-1]):
            text = f"numpy.where({self._print(arg.cond)}, {self._print(arg.expr)}, {text})"
        return text

    def _fold(self, function: str, args) -> str:
        text = self._print(args[-1])
        for arg in reversed(args[:-1]):
            text = f"{function}({self._print(arg)}, {text})"
        return text

    def _print_Min(self, expr):
        return self._fold("numpy.minimum", expr.args)

    def _print_Max(self, expr):
        return self._fold("numpy.maximum", expr.args)

    def _print_And(self, expr):
        return self._fold("numpy.logical_and", sorted(expr.args, key=sympy.default_sort_key))

    def _print_Or(self, expr):
        return self._fold("numpy.logical_or", sorted(expr.args, key=sympy.default_sort_key))


class BgcCPrinter(_BgcPrinting, C99CodePrinter):
    """C99 over ``double``, only ``<math.h>``: what the C target runs."""

    helper_prefix = "bgc_"

    def __init__(self, identifiers: Mapping[str, str]):
        # no math_macros: M_PI, M_SQRT2, ... are POSIX, not C99; numbers print as 17-digit literals
        C99CodePrinter.__init__(self, {"strict": True, "precision": 17, "math_macros": {}})
        self._setup(identifiers)

    def _print_Float(self, expr):
        text = f"{float(expr):.17g}"
        return text if ("." in text or "e" in text) else text + ".0"

    def _print_NumberSymbol(self, expr):
        # M_PI and friends are not C99; a 17-digit literal is the same double
        return self._print_Float(sympy.Float(float(expr)))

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
    """Whether ``expr`` is numbers and symbols under + * and integer powers only.

    The scalar Python and the NumPy printer print such an expression to the same text, so the
    Python target prints it once for ``rhs`` and ``rhs_vectorized``."""
    stack = [expr]
    while stack:
        node = stack.pop()
        kind = type(node)
        if kind is sympy.Symbol or node.is_Integer or node.is_Rational or kind is sympy.Float:
            continue
        if kind is sympy.Pow:
            if not node.exp.is_Integer:
                return False
            stack.append(node.base)
        elif kind is sympy.Add or kind is sympy.Mul:
            stack.extend(node.args)
        else:
            return False
    return True


def _unknown_symbol(name: str) -> BgcError:
    return BgcError([Diagnostic(
        f"generated code refers to '{name}', which is not a state, parameter, mode, input, "
        "constant or computed quantity of the model", None)])
