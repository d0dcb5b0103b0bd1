"""The compiler's stages run in order; one function per stage boundary a user may want."""

from __future__ import annotations

from collections.abc import Iterable
from dataclasses import replace

from . import ir, ode
from .causality import CausalModel, assign_causality
from .diagnostics import BgcError, Diagnostic, Note
from .elaborate import BgcSourceError, load
from .suggest import unknown

__all__ = ["checked_model", "assign", "causal_model", "compile_file", "make_tunable", "derived_parameters"]


def _with_sources(error: BgcError, sources) -> BgcSourceError:
    return BgcSourceError(error.diagnostics, dict(sources))


def checked_model(path: str, model: str | None = None, strict_units: bool = False):
    """Parse, elaborate and check the units: the flat model and its ``UnitReport``."""
    from .dimensions import infer_units

    flat = load(path, model)
    try:
        return flat, infer_units(flat, strict=strict_units)
    except BgcError as error:
        raise _with_sources(error, flat.sources) from None


def assign(flat: ir.Model) -> CausalModel:
    try:
        return assign_causality(flat)
    except BgcError as error:
        raise _with_sources(error, flat.sources) from None


def causal_model(path: str, model: str | None = None) -> CausalModel:
    """Parse, elaborate, check the units and assign causality."""
    return assign(checked_model(path, model)[0])


def compile_file(path: str, model: str | None = None, check_units: bool = True) -> ode.OdeSystem:
    """Parse, elaborate, check the units, assign causality and derive the sorted equation system.

    ``check_units=False`` compiles a model whose units do not agree, as written (its states then
    carry only the units it declares).
    """
    from .equations import derive

    if check_units:
        flat, units = checked_model(path, model)
    else:
        flat, units = load(path, model), None
    causal = assign(flat)
    try:
        system = derive(causal)
    except BgcError as error:
        raise _with_sources(error, causal.model.sources) from None
    except RecursionError:  # one expression is within bgc.limits.MAX_NESTING; substituted into each other, not
        raise _with_sources(BgcError([Diagnostic(
            f"the equations of model '{causal.model.name}' nest too deeply to derive: signals and relations "
            f"substituted into each other go deeper than Python's recursion limit", None,
            (Note("write a long chain of signals as fewer, flatter expressions, or give it a state"),))]),
            causal.model.sources) from None
    return units.annotate(system) if units is not None else system


def make_tunable(system: ode.OdeSystem, names: Iterable[str]) -> ode.OdeSystem:
    """``system`` with the derived parameters ``names`` made tunable parameters.

    A derived parameter (``param T_oil0 = piecewise(controlled == 1, 33.6, 33.8)``) is a constant
    of the generated code, computed from the parameters by ``constants(p)``.  Made tunable, it is
    a parameter with its derived value (at the defaults) as default; what is derived from it is
    still derived, from its new value.  Names that are parameters already are left as they are."""
    wanted = set(names)
    known = {p.name for p in system.parameters} | {c.target.name for c in system.constants}
    for name in sorted(wanted - known):
        candidates = [p.name for p in system.parameters] + [c.target.name for c in system.constants]
        raise BgcError([Diagnostic(unknown("parameter", name, candidates), None)])
    chosen = [c for c in system.constants if c.target.name in wanted]
    if not chosen:
        return system
    values = _derived_values(system)
    promoted = tuple(ode.Parameter(c.target.name, c.target, values[c.target.name], c.unit,
                                   c.description or f"derived parameter made tunable: {c.origin.text}")
                     for c in chosen)
    return replace(system, parameters=system.parameters + promoted,
                   constants=tuple(c for c in system.constants if c.target.name not in wanted))


def derived_parameters(system: ode.OdeSystem) -> frozenset[str]:
    """The names of the derived parameters (the constants) of ``system``."""
    return frozenset(c.target.name for c in system.constants)


def _derived_values(system: ode.OdeSystem) -> dict[str, float]:
    """Each derived parameter's value at the default parameters."""
    import sympy

    env: dict = {p.symbol: sympy.Float(p.value, 30) for p in system.parameters}
    values = {}
    for c in system.constants:
        value = c.rhs.xreplace(env).evalf(30)
        if not (value.is_real and value.is_finite):
            raise BgcError([Diagnostic(f"the derived parameter '{c.target.name}' ({c.origin.text}) has no "
                                       "numeric value at the defaults, so it cannot be made tunable", None)])
        env[c.target] = value
        values[c.target.name] = float(value)
    return values
