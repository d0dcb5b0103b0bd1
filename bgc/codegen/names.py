"""Identifiers for generated code: every flat model name mapped to one valid C and Python name.

Flat names (``R_f``, ``tank1.C1.q``, ``b3.e``, ``der(tank1.C1.q)``) are not identifiers.  The
mapping keeps them readable (``tank1__C1__q``, ``b3__e``, ``der_tank1__C1__q``), avoids the
keywords of both languages, the ``<math.h>`` names, the builtins and the internal names of the
generated code, and resolves collisions by suffixing ``_2``, ``_3`` in a fixed order (states,
parameters, modes, inputs, constants, steps, derivatives, outputs), so the same system always
gets the same names.  One table serves both targets, so the Python and C code read alike.

No name is refused for what generated code calls itself.  The names of the languages and their
libraries (``lambda``, ``int``, ``sqrt``, ``x``: what the generated code *uses*) and the names the
generated code and the FMU glue *define* -- ``RESERVED_NAMES`` (the Python module's constants and
functions, the FMI headers) and, per model, ``model_symbols`` (the C functions ``<model>_rhs``,
...) -- are renamed silently: a parameter called ``x0`` (a BondGraphTools habit) is ``x0_`` inside
the generated functions and ``x0`` everywhere a user looks (``PARAMETER_NAMES``, the FMU's model
description, the command line).  ``reserved_reason`` says what a renamed name is, for the notes.
"""

from __future__ import annotations

import keyword
import re
from collections.abc import Iterable, Mapping
from dataclasses import dataclass
from types import MappingProxyType

from .. import contract
from ..ode import Assignment, LinearBlock, NewtonBlock, OdeSystem

__all__ = ["NameTable", "build_names", "identifier_candidate", "RESERVED", "RESERVED_NAMES", "INTERNAL_NAMES",
           "TIME_NAME", "PYTHON_MODULE_NAMES", "FMI_HEADER_NAMES", "C_FUNCTIONS", "model_prefix", "model_symbols",
           "reserved_reason"]

#: The flat name of the time; it is printed as the ``t`` argument of every generated function.
TIME_NAME = "t"

#: Names the generated functions use for their own arguments and arrays (``bgc.contract``), and the
#: C name tables.
INTERNAL_NAMES = contract.ARGUMENT_NAMES | frozenset({"names"})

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
    self cls print repr
""".split())

#: What the generated Python module defines for its users: its functions and metadata (``bgc.contract``).
PYTHON_MODULE_NAMES = (frozenset(f.name for f in contract.PYTHON_FUNCTIONS) | frozenset(contract.PYTHON_EXTRAS)
                       | frozenset(name for name, _ in contract.METADATA))

#: The FMI 2.0 headers an FMU's C is built with (from FMPy): a model (the file stem of its C) of one
#: of these names would replace the header.
FMI_HEADER_NAMES = frozenset({"fmi2Functions", "fmi2FunctionTypes", "fmi2TypesPlatform"})

#: The functions of the C target, each ``<model>_<name>`` (large models add ``<model>_<name>_part<k>``).
C_FUNCTIONS = frozenset(f.name for f in contract.C_FUNCTIONS)

#: Names the generated code and the FMU glue define for themselves (a user quantity of one is renamed).
RESERVED_NAMES = PYTHON_MODULE_NAMES | FMI_HEADER_NAMES

#: Every name a user quantity's identifier must avoid: the languages' (renamed silently) and bgc's own.
RESERVED = (frozenset(keyword.kwlist) | frozenset(keyword.softkwlist) | _C_KEYWORDS | _C_MATH
            | _PYTHON_NAMES | INTERNAL_NAMES | RESERVED_NAMES | contract.RESERVED_NAMES)

# Prefixes of generated helpers (bgc_step, _bgc_solve), CSE temporaries (cse_0) and the C
# implementation's reserved names (_X, __x).
_RESERVED_PREFIX = re.compile(r"^(bgc_|_|cse_|BGC_)", re.IGNORECASE)
_PART_FUNCTION = re.compile(r"_part[0-9]+$")  # <prefix>_<function>_part<k>: a part of a large model's function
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
    prefix = model_prefix(system.name)
    reserved = RESERVED | model_symbols(system.name)
    table: dict[str, str] = {TIME_NAME: TIME_NAME}
    taken = set(table.values())
    for name in _flat_names(system):
        if name in table:
            continue
        candidate = identifier_candidate(name, reserved)
        if candidate.startswith(prefix.upper() + "_") or (candidate.startswith(prefix + "_")
                                                          and _PART_FUNCTION.search(candidate)):
            candidate = "u_" + candidate  # would collide with the header's macros or a part of a function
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


def model_prefix(model_name: str) -> str:
    """The C prefix and file stem of a model: its name as an identifier, never reserved."""
    text = _sanitise(model_name or "model")
    if text.startswith("_"):
        text = "m" + text
    if text in RESERVED or keyword.iskeyword(text) or text.startswith("bgc"):
        text += "_model"
    return text


def model_symbols(model_name: str) -> frozenset[str]:
    """The C functions the model of this name defines (``<prefix>_rhs``, ...): reserved in that model."""
    prefix = model_prefix(model_name)
    return frozenset(f"{prefix}_{function}" for function in C_FUNCTIONS)


def reserved_reason(name: str, model_name: str | None = None) -> str:
    """Why ``name`` cannot be declared (in the model ``model_name``), or '' if it can."""
    if name in FMI_HEADER_NAMES:
        return f"the C of an FMU is built with the FMI 2.0 header {name}.h"
    if name in PYTHON_MODULE_NAMES:
        kind = "constant" if name.isupper() else "function"
        return f"the generated Python module defines the {kind} {name}"
    if name in RESERVED_NAMES:
        return "the generated code defines it"
    if model_name is not None and name in model_symbols(model_name):
        return f"the generated C of model '{model_name}' defines the function {name}()"
    return ""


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
