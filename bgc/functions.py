"""What every function of the language means in double arithmetic: one table for all targets.

bgc generates the same model three times (scalar Python, vectorised NumPy, C99), and each target's
library has its own idea of the edges of a function: Python's ``math`` raises ``ValueError`` where
C's ``<math.h>`` returns NaN, ``x ** (1/3)`` of a negative Python float is a complex number,
``fmin`` ignores a NaN that ``numpy.minimum`` propagates.  ``MEANINGS`` fixes one meaning per
function -- its domain, its value at the edges, and what is an error -- and, for each target, how
that meaning is computed: the target's own function where it already has the meaning
(``Library``), else a small helper generated into the file (``Helper``).  The printers
(``bgc.codegen.printers``) read the table, so what a model computes does not depend on the target.

The rules behind the table:

- **IEEE 754 double arithmetic, as C99 Annex F defines it for ``<math.h>``**, is the reference:
  an overflow is a signed infinity, ``a / 0`` is a signed infinity for a nonzero ``a`` (a pole),
  ``log(0)`` is ``-inf``.
- **An error is a NaN.**  Outside a function's domain (``sqrt(-1)``, ``log(-1)``, ``0 / 0``,
  ``asin(2)``, a negative number to a power that is not whole, ``pwm`` with a period that is not
  positive, ``limit`` with ``lo > hi``, ``pulse`` that ends before it starts) the value is NaN,
  and **a NaN argument gives a NaN result** (``min``, ``max``, ``limit``, ``step``, ``sign``, ...
  included: no function hides a NaN from the functions after it).  The NaN reaches the
  derivatives, where the integrator fails at the time of the error (``the integrator failed at
  t = ...`` from the simulator, ``step size too small ... the solution is not finite`` from the C
  integrator) instead of going on with a wrong number.  Generated Python never raises a Python
  float exception (``ZeroDivisionError``, ``OverflowError``, a ``math`` ``ValueError``) and never
  makes a complex number.
- **Constant arguments are decided at compile time.**  Where every argument of a function is a
  number, the front end folds it with the same meaning, and a NaN or infinite result is a
  located compile error (``limit(x, 2, 1)``, ``pwm(0, 0.5)``, ``sqrt(-1)``).

``x ^ y`` is ``pow(x, y)``, the same for every exponent: ``x ^ (1/3)`` of a negative ``x`` is NaN
like ``x ^ 0.3`` (C's ``cbrt`` is not used: ``x ^ (2/3)``, its derivative, would disagree), so a
signed cube root is written ``sign(x) * abs(x) ^ (1/3)``.  ``x ^ (1/2)`` is ``sqrt(x)``,
``x ^ (-1/2)`` is ``1 / sqrt(x)`` and ``x ^ -1`` is ``1 / x`` on every target.  Functions of
the time (``step``, ``pulse``, ``pwm``) are exact at their edges: ``step(0) = 1``, ``pulse`` is on
at ``t0`` and off at ``t1``, ``pwm`` switches on at every ``k * period``.

Floating-point results agree to the bit between the scalar Python and the C target (both call the
platform's C library); NumPy's own implementations of the transcendental functions may differ from
it in the last bit or two.
"""

from __future__ import annotations

import textwrap
from dataclasses import dataclass

__all__ = ["Library", "Helper", "Meaning", "MEANINGS", "TARGETS", "HELPER_PREFIX", "meaning_of", "implementation",
           "helper_definitions", "SYMPY_FUNCTIONS"]

#: The targets of the table: scalar Python (``math``), vectorised Python (NumPy), C99 (``<math.h>``).
TARGETS = ("python", "numpy", "c")
#: Generated helpers are named ``<prefix><name>`` (``_bgc_sqrt``, ``_bgc_vpwm``, ``bgc_limit``).
HELPER_PREFIX = {"python": "_bgc_", "numpy": "_bgc_v", "c": "bgc_"}


@dataclass(frozen=True)
class Library:
    """The target already has the meaning: its function (or operator, for ``div`` and ``pow``) ``call``."""

    call: str


@dataclass(frozen=True)
class Helper:
    """A helper generated into the file; ``body`` is its code over the meaning's arguments."""

    body: str


@dataclass(frozen=True)
class Meaning:
    """One function (or operator) of generated code and what it computes on each target."""

    name: str  # bgc's name for it: the language's function, or the operator ("div", "pow")
    arguments: tuple[str, ...]
    summary: str  # one line: what it computes
    edges: str  # its domain, its value at the edges, and what is an error (NaN)
    python: Library | Helper
    numpy: Library | Helper
    c: Library | Helper
    sympy_name: str = ""  # the sympy class it prints (default: ``name``); "" for an operator


def meaning_of(name: str) -> Meaning:
    """The entry of ``MEANINGS`` called ``name``."""
    return _BY_NAME[name]


def implementation(name: str, target: str) -> Library | Helper:
    """How ``target`` computes the function ``name``."""
    return getattr(_BY_NAME[name], target)


def helper_definitions(used, target: str) -> tuple[str, ...]:
    """The text of every helper of ``target`` among the function names ``used``, in table order."""
    return tuple(_definition(m, target) for m in MEANINGS
                 if m.name in used and isinstance(getattr(m, target), Helper))


# ---- the table ------------------------------------------------------------------------------

MEANINGS: tuple[Meaning, ...] = (
    Meaning(
        "div", ("a", "b"), "a / b in IEEE 754 arithmetic",
        "a / +-0 is +-inf for a nonzero a (a pole), 0 / 0 and inf / inf are NaN",
        python=Helper("""
            if b:
                return a / b
            if a != a or a == 0:  # NaN / 0 and 0 / 0
                return math.nan
            return math.copysign(math.inf, a) * math.copysign(1.0, b)"""),
        numpy=Library("/"), c=Library("/")),
    Meaning(
        "pow", ("x", "y"), "x to the power y, as C's pow",
        "NaN for a negative x and a y that is not whole (also y = 1/3); 0 ^ y for y < 0 is inf (a pole), "
        "-inf for -0 and an odd y; an overflow is +-inf; x ^ 0 = 1 and 1 ^ y = 1 even for NaN",
        python=Helper("""
            try:
                return math.pow(x, y)
            except ValueError:  # a negative x and a y that is not whole, or a pole at x = 0
                if x != 0:
                    return math.nan
                return -math.inf if y % 2 == 1 and math.copysign(1.0, x) < 0 else math.inf
            except OverflowError:
                return -math.inf if x < 0 and y % 2 == 1 else math.inf"""),
        numpy=Library("**"), c=Library("pow")),
    Meaning(
        "sqrt", ("x",), "square root", "NaN for x < 0; sqrt(-0) = -0",
        python=Helper("""
            try:
                return math.sqrt(x)
            except ValueError:  # x < 0
                return math.nan"""),
        numpy=Library("numpy.sqrt"), c=Library("sqrt"), sympy_name="-"),
    Meaning(
        "exp", ("x",), "exponential", "inf above about 709.78 (overflow); 0 below about -745",
        python=Helper("""
            try:
                return math.exp(x)
            except OverflowError:
                return math.inf"""),
        numpy=Library("numpy.exp"), c=Library("exp")),
    Meaning(
        "log", ("x",), "natural logarithm", "NaN for x < 0; log(0) = -inf (a pole)",
        python=Helper("""
            try:
                return math.log(x)
            except ValueError:  # x <= 0
                return -math.inf if x == 0 else math.nan"""),
        numpy=Library("numpy.log"), c=Library("log")),
    *(Meaning(
        name, ("x",), summary, "NaN at +-inf",
        python=Helper(f"""
            try:
                return math.{name}(x)
            except ValueError:  # x is +-inf
                return math.nan"""),
        numpy=Library(f"numpy.{name}"), c=Library(name))
      for name, summary in (("sin", "sine"), ("cos", "cosine"), ("tan", "tangent"))),
    *(Meaning(
        name, ("x",), summary, "NaN outside [-1, 1]",
        python=Helper(f"""
            try:
                return math.{name}(x)
            except ValueError:  # |x| > 1
                return math.nan"""),
        numpy=Library(f"numpy.arc{name[1:]}"), c=Library(name))
      for name, summary in (("asin", "arc sine, in [-pi/2, pi/2]"), ("acos", "arc cosine, in [0, pi]"))),
    Meaning("atan", ("x",), "arc tangent, in [-pi/2, pi/2]", "atan(+-inf) = +-pi/2",
            python=Library("math.atan"), numpy=Library("numpy.arctan"), c=Library("atan")),
    Meaning(
        "atan2", ("y", "x"), "the angle of the point (x, y), in [-pi, pi]",
        "as C99: atan2(+-0, +0) = +-0 and atan2(+-0, -0) = +-pi, so atan2(0, 0) = 0, also at compile time",
        python=Library("math.atan2"), numpy=Library("numpy.arctan2"), c=Library("atan2")),
    Meaning(
        "sinh", ("x",), "hyperbolic sine", "+-inf beyond about +-710 (overflow)",
        python=Helper("""
            try:
                return math.sinh(x)
            except OverflowError:
                return math.copysign(math.inf, x)"""),
        numpy=Library("numpy.sinh"), c=Library("sinh")),
    Meaning(
        "cosh", ("x",), "hyperbolic cosine", "inf beyond about +-710 (overflow)",
        python=Helper("""
            try:
                return math.cosh(x)
            except OverflowError:
                return math.inf"""),
        numpy=Library("numpy.cosh"), c=Library("cosh")),
    Meaning("tanh", ("x",), "hyperbolic tangent", "tanh(+-inf) = +-1",
            python=Library("math.tanh"), numpy=Library("numpy.tanh"), c=Library("tanh")),
    Meaning("abs", ("x",), "absolute value", "abs(-0) = 0", python=Library("abs"), numpy=Library("abs"),
            c=Library("fabs"), sympy_name="Abs"),
    Meaning(
        "sign", ("x",), "-1, 0 or 1", "sign(+-0) = 0",
        python=Helper("return 1.0 if x > 0 else (-1.0 if x < 0 else (0.0 if x == 0 else x))"),
        numpy=Library("numpy.sign"),
        c=Helper("return x > 0.0 ? 1.0 : (x < 0.0 ? -1.0 : (x == 0.0 ? 0.0 : x));")),
    Meaning(
        "min", ("a", "b"), "the smaller argument (more than two: pairwise)",
        "NaN if an argument is NaN; the second on a tie (min(0, -0) = -0, min(-0, 0) = 0)",
        python=Helper("return a if a < b else (b if a == a else a)"),
        numpy=Library("numpy.minimum"),
        c=Helper("return a < b ? a : (a == a ? b : a);"), sympy_name="Min"),
    Meaning(
        "max", ("a", "b"), "the larger argument (more than two: pairwise)",
        "NaN if an argument is NaN; the second on a tie",
        python=Helper("return a if a > b else (b if a == a else a)"),
        numpy=Library("numpy.maximum"),
        c=Helper("return a > b ? a : (a == a ? b : a);"), sympy_name="Max"),
    Meaning(
        "limit", ("x", "lo", "hi"), "x clipped to [lo, hi]: min(max(x, lo), hi)",
        "NaN if lo > hi (an error) or an argument is NaN",
        python=Helper("""
            if not lo <= hi or x != x:
                return math.nan
            low = x if x > lo else lo
            return low if low < hi else hi"""),
        numpy=Helper("return numpy.where(lo <= hi, numpy.minimum(numpy.maximum(x, lo), hi), numpy.nan)"),
        c=Helper("""
            double low;
            if (!(lo <= hi) || isnan(x)) {
                return NAN;
            }
            low = x > lo ? x : lo;
            return low < hi ? low : hi;""")),
    Meaning(
        "step", ("x",), "unit step: 1 for x >= 0, else 0", "step(0) = step(-0) = 1",
        python=Helper("return 0.0 if x < 0 else (1.0 if x >= 0 else x)"),
        numpy=Helper("return numpy.where(x < 0, 0.0, numpy.where(x >= 0, 1.0, x))"),
        c=Helper("return x < 0.0 ? 0.0 : (x >= 0.0 ? 1.0 : x);")),
    Meaning(
        "ramp", ("x",), "unit ramp: x for x >= 0, else 0", "ramp(-0) = -0",
        python=Helper("return 0.0 if x < 0 else x"),
        numpy=Helper("return numpy.where(x < 0, 0.0, x)"),
        c=Helper("return x < 0.0 ? 0.0 : x;")),
    Meaning(
        "pulse", ("t", "t0", "t1"), "rectangular pulse: 1 for t0 <= t < t1, else 0",
        "0 everywhere for t0 = t1; NaN if t1 < t0 (an error) or an argument is NaN",
        python=Helper("""
            if not t0 <= t1 or t != t:
                return math.nan
            return 1.0 if t0 <= t < t1 else 0.0"""),
        numpy=Helper("""
            on = numpy.where(numpy.logical_and(t0 <= t, t < t1), 1.0, 0.0)
            return numpy.where(numpy.logical_and(t0 <= t1, t == t), on, numpy.nan)"""),
        c=Helper("""
            if (!(t0 <= t1) || isnan(t)) {
                return NAN;
            }
            return (t0 <= t && t < t1) ? 1.0 : 0.0;""")),
    Meaning(
        "pwm", ("t", "period", "duty"),
        "pulse-width modulation: 1 for the first duty * period of every period (t >= 0 or not)",
        "duty <= 0 is always off, duty >= 1 always on; NaN if the period is not positive and finite (an error), "
        "t is infinite or an argument is NaN",
        python=Helper("""
            if not (0 < period < math.inf and -math.inf < t < math.inf) or duty != duty:
                return math.nan
            ratio = t / period  # floor(ratio) as C computes it, -0 included:
            whole = math.copysign(math.floor(ratio), ratio) if abs(ratio) < 2.0**52 else ratio
            return 1.0 if t - period * whole < duty * period else 0.0"""),
        numpy=Helper("""
            with numpy.errstate(all="ignore"):  # where the period is 0 or infinite, the result is NaN anyway
                phase = t - period * numpy.floor(t / period)
                on = numpy.where(phase < duty * period, 1.0, 0.0)
            valid = (period > 0) & numpy.isfinite(period) & numpy.isfinite(t) & (duty == duty)
            return numpy.where(valid, on, numpy.nan)"""),
        c=Helper("""
            if (!(period > 0.0) || !isfinite(period) || !isfinite(t) || isnan(duty)) {
                return NAN;
            }
            return t - period * floor(t / period) < duty * period ? 1.0 : 0.0;""")),
    Meaning(
        "piecewise", ("...",), "piecewise(c1, v1, ..., default): the value of the first condition that holds",
        "comparisons follow IEEE 754: a comparison with NaN is false, so a NaN selects a later branch; "
        "NaN if no branch holds (only in derived expressions: the language always has a default)",
        python=Library("if-else"), numpy=Library("numpy.where"), c=Library("?:"), sympy_name="Piecewise"),
    # -- functions that only derivation and simplification produce ------------------------------------
    Meaning(
        "heaviside", ("x", "h0"), "Heaviside step (from derivatives of max and min): 1 for x > 0, 0 for x < 0",
        "h0 at x = +-0; NaN for a NaN x",
        python=Helper("return 1.0 if x > 0 else (0.0 if x < 0 else (h0 if x == 0 else x))"),
        numpy=Helper("return numpy.where(x > 0, 1.0, numpy.where(x < 0, 0.0, numpy.where(x == 0, h0, x)))"),
        c=Helper("return x > 0.0 ? 1.0 : (x < 0.0 ? 0.0 : (x == 0.0 ? h0 : x));"), sympy_name="Heaviside"),
    Meaning(
        "mod", ("a", "b"), "a modulo b with the sign of b: a - b * floor(a / b)",
        "NaN if b = 0 or an argument is not finite",
        python=Helper("""
            if b == 0 or not (-math.inf < a < math.inf and -math.inf < b < math.inf):
                return math.nan
            ratio = a / b  # floor(ratio) as C computes it, -0 included:
            whole = math.copysign(math.floor(ratio), ratio) if abs(ratio) < 2.0**52 else ratio
            return a - b * whole"""),
        numpy=Helper("""
            with numpy.errstate(all="ignore"):  # where b is 0, the result is NaN anyway
                value = a - b * numpy.floor(a / b)
            return numpy.where((b != 0) & numpy.isfinite(a) & numpy.isfinite(b), value, numpy.nan)"""),
        c=Helper("""
            if (b == 0.0 || !isfinite(a) || !isfinite(b)) {
                return NAN;
            }
            return a - b * floor(a / b);"""), sympy_name="Mod"),
    Meaning(
        "floor", ("x",), "the largest whole number <= x", "floor(+-inf) = +-inf, floor(-0) = -0",
        python=Helper("""
            if abs(x) < 2.0**52:  # from 2^52 on, every double is whole
                return math.copysign(math.floor(x), x)
            return x"""),
        numpy=Library("numpy.floor"), c=Library("floor")),
    Meaning(
        "ceiling", ("x",), "the smallest whole number >= x", "ceiling(+-inf) = +-inf, ceiling(-0.5) = -0",
        python=Helper("""
            if abs(x) < 2.0**52:  # from 2^52 on, every double is whole
                return math.copysign(math.ceil(x), x)
            return x"""),
        numpy=Library("numpy.ceil"), c=Library("ceil")),
    Meaning(
        "DiracDelta", ("x",), "0: only derivatives of piecewise-constant functions make it",
        "0 everywhere it is evaluated (its mass sits on a set of measure zero)",
        python=Library("0.0"), numpy=Library("0.0"), c=Library("0.0")),
)

_BY_NAME = {m.name: m for m in MEANINGS}

#: sympy class name -> the meaning that prints it (``sqrt`` is a power, printed by ``pow``'s rules).
SYMPY_FUNCTIONS: dict[str, str] = {(m.sympy_name or m.name): m.name for m in MEANINGS
                                   if m.sympy_name != "-" and m.name not in ("div", "pow")}


# ---- helpers --------------------------------------------------------------------------------


def _definition(meaning: Meaning, target: str) -> str:
    """The source text of one helper: a Python function, or a ``static inline`` C function."""
    body = textwrap.dedent(getattr(meaning, target).body).strip("\n")
    name = HELPER_PREFIX[target] + meaning.name
    summary = meaning.summary
    if target == "c":
        parameters = ", ".join(f"double {a}" for a in meaning.arguments)
        comment = textwrap.fill(f"{summary}: {meaning.edges}.", 96, initial_indent="/* ", subsequent_indent="   ")
        return f"{comment} */\nstatic inline double {name}({parameters})\n{{\n" + textwrap.indent(body, "    ") + "\n}"
    edges = textwrap.fill(meaning.edges + ".", 92, initial_indent="    ",
                          subsequent_indent="    ")
    return (f'def {name}({", ".join(meaning.arguments)}):\n    """{summary}.\n\n{edges}\n    """\n'
            + textwrap.indent(body, "    "))
