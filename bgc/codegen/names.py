"""Identifiers for generated code: every flat model name mapped to one valid C and Python name.

Flat names (``R_f``, ``tank1.C1.q``, ``b3.e``, ``der(tank1.C1.q)``) are not identifiers.  The
mapping keeps them readable (``tank1__C1__q``, ``b3__e``, ``der_tank1__C1__q``), avoids the
keywords of both languages, the ``<math.h>`` names, the builtins and the internal names of the
generated code, and resolves collisions by suffixing ``_2``, ``_3`` in a fixed order (states,
parameters, modes, inputs, constants, steps, derivatives, outputs), so the same system always
gets the same names.  One table serves both targets, so the Python and C code read alike.
"""

from __future__ import annotations

import keyword
import re
from collections.abc import Iterable, Mapping
from dataclasses import dataclass
from types import MappingProxyType

from .. import contract
from ..ode import Assignment, LinearBlock, NewtonBlock, OdeSystem

__all__ = ["NameTable", "build_names", "identifier_candidate", "RESERVED", "INTERNAL_NAMES", "TIME_NAME"]

#: The flat name of the time; it is printed as the ``t`` argument of every generated function.
TIME_NAME = "t"

#: Names the generated functions use for their own arguments and arrays (``bgc.contract``).
INTERNAL_NAMES = contract.ARGUMENT_NAMES

_C_KEYWORDS = frozenset("""
    auto break case char const continue default do double else enum extern float for goto if inline
    int long register restrict return short signed sizeof static struct switch typedef union unsigned
    void volatile while _Bool _Complex _Imaginary _Alignas _Alignof _Atomic _Generic _Noreturn
    _Static_assert _Thread_local bool true false NULL main
""".split())

_C_MATH = frozenset("""
    acos asin atan atan2 ceil cos cosh exp fabs floor fmod frexp ldexp log log10 modf pow sin sinh
    sqrt tan tanh acosh asinh atanh cbrt copysign erf erfc exp2 expm1 fdim fma fmax fmin hypot ilogb
    lgamma llrint llround log1p log2 logb lrint lround nan nearbyint nextafter nexttoward remainder
    remquo rint round scalbln scalbn tgamma trunc HUGE_VAL HUGE_VALF HUGE_VALL INFINITY NAN
    FP_INFINITE FP_NAN FP_NORMAL FP_SUBNORMAL FP_ZERO FP_FAST_FMA FP_ILOGB0 FP_ILOGBNAN fpclassify
    isfinite isinf isnan isnormal signbit isgreater isgreaterequal isless islessequal islessgreater
    isunordered math_errhandling MATH_ERRNO MATH_ERREXCEPT errno EDOM ERANGE EILSEQ
    M_E M_LOG2E M_LOG10E M_LN2 M_LN10 M_PI M_PI_2 M_PI_4 M_1_PI M_2_PI M_2_SQRTPI M_SQRT2 M_SQRT1_2
""".split())  # the M_ constants are POSIX macros that <math.h> defines outside strict C99

# Only the builtins and modules the generated Python code refers to (a fixed list, not
# ``dir(builtins)``, which changes between Python versions and would change generated names).
_PYTHON_NAMES = frozenset("""
    abs min max range float int len tuple dict ArithmeticError IndexError ValueError math numpy
    self cls print
""".split())

# The functions of the generated Python module (locals must not hide them), and the C target's
# (as <prefix>_<name>): from the contract.
_MODULE_FUNCTIONS = frozenset(f.name for f in contract.PYTHON_FUNCTIONS) | frozenset(contract.PYTHON_EXTRAS)
_C_ONLY_FUNCTIONS = frozenset(f.name for f in contract.C_FUNCTIONS if not f.python)

RESERVED = (frozenset(keyword.kwlist) | frozenset(keyword.softkwlist) | _C_KEYWORDS | _C_MATH
            | _PYTHON_NAMES | _MODULE_FUNCTIONS | INTERNAL_NAMES | contract.RESERVED_NAMES)

# Prefixes of generated helpers (bgc_step, _bgc_solve), CSE temporaries (cse_0) and the C
# implementation's reserved names (_X, __x).
_RESERVED_PREFIX = re.compile(r"^(bgc_|_|cse_|BGC_)", re.IGNORECASE)
_NOT_IDENTIFIER_CHAR = re.compile(r"[^A-Za-z0-9_]")
_DERIVATIVE = re.compile(r"^der\((.*)\)$")


@dataclass(frozen=True)
class NameTable:
    """The identifiers of one system: C prefix, macro prefix, and flat name -> identifier."""

    prefix: str  # C function prefix and file stem, e.g. "shunt_motor"
    macro_prefix: str  # e.g. "SHUNT_MOTOR"
    identifiers: Mapping[str, str]  # flat name -> identifier, read-only

    def __getitem__(self, name: str) -> str:
        return self.identifiers[name]

    def __contains__(self, name: str) -> bool:
        return name in self.identifiers


def build_names(system: OdeSystem) -> NameTable:
    """Name every quantity of ``system`` (and its model prefix) deterministically."""
    prefix = _model_prefix(system.name)
    reserved = RESERVED | {f"{prefix}_{f}" for f in _MODULE_FUNCTIONS | _C_ONLY_FUNCTIONS}
    table: dict[str, str] = {TIME_NAME: TIME_NAME}
    taken = set(table.values())
    for name in _flat_names(system):
        if name in table:
            continue
        candidate = identifier_candidate(name, reserved)
        if candidate.startswith(prefix.upper() + "_"):  # would collide with the header's macros
            candidate = "u_" + candidate
        table[name] = _unique(candidate, taken, reserved)
        taken.add(table[name])
    return NameTable(prefix, prefix.upper(), MappingProxyType(table))


def identifier_candidate(name: str, reserved: Iterable[str] = RESERVED) -> str:
    """A readable identifier for one flat name, before collisions are resolved."""
    match = _DERIVATIVE.match(name)
    if match:
        return "der_" + _sanitise(match.group(1))
    text = _sanitise(name)
    if _RESERVED_PREFIX.match(text):
        text = "u_" + text.lstrip("_") if text.startswith("_") else "u_" + text
    if text in reserved:
        text += "_"
    return text


def _sanitise(name: str) -> str:
    """``tank1.C1.q`` -> ``tank1__C1__q``; other non-identifier characters become ``_``."""
    text = _NOT_IDENTIFIER_CHAR.sub("_", name.replace(".", "__"))
    if not text or text[0].isdigit():
        text = "v_" + text
    return text


def _unique(candidate: str, taken: set[str], reserved: Iterable[str]) -> str:
    """``candidate`` itself if free, else ``candidate_2``, ``candidate_3``, ..."""
    if candidate not in taken:
        return candidate
    number = 2
    while f"{candidate}_{number}" in taken or f"{candidate}_{number}" in reserved:
        number += 1
    return f"{candidate}_{number}"


def _model_prefix(model_name: str) -> str:
    """The C prefix and file stem of a model: its name as an identifier, never reserved."""
    text = _sanitise(model_name or "model")
    if text.startswith("_"):
        text = "m" + text
    if text in RESERVED or keyword.iskeyword(text) or text.startswith("bgc"):
        text += "_model"
    return text


def _flat_names(system: OdeSystem) -> list[str]:
    """Every name the generated code may mention, in the order that decides collisions."""
    names = [s.name for s in system.states]
    names += [p.name for p in system.parameters]
    names += [m.name for m in system.modes]
    names += [i.name for i in system.inputs]
    names += [a.target.name for a in system.constants]
    names += [target.name for step in system.steps for target in _step_targets(step)]
    names += [a.target.name for a in system.derivatives]
    names += [a.target.name for a in system.outputs]
    return names


def _step_targets(step: Assignment | LinearBlock | NewtonBlock) -> tuple:
    return (step.target,) if isinstance(step, Assignment) else tuple(step.targets)
