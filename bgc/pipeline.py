"""The compiler's stages run in order; one function per stage boundary a user may want."""

from __future__ import annotations

from collections.abc import Iterable
from dataclasses import replace

from . import ode
from .causality import CausalModel, assign_causality
from .diagnostics import BgcError, Diagnostic
from .elaborate import BgcSourceError, load
from .suggest import unknown

__all__ = ["causal_model", "compile_file", "make_tunable", "derived_parameters"]



def _with_sources(error: BgcError, sources) -> BgcSourceError:
    return BgcSourceError(error.diagnostics, dict(sources))


def causal_model(path: str, model: str | None = None) -> CausalModel:
    """Parse, elaborate and assign causality."""
    flat = load(path, model)
    try:
        return assign_causality(flat)
    except BgcError as error:
        raise _with_sources(error, flat.sources) from None


def compile_file(path: str, model: str | None = None) -> ode.OdeSystem:
    """Parse, elaborate, assign causality and derive the sorted equation system."""
    from .equations import derive

    causal = causal_model(path, model)
    try:
        return derive(causal)
    except BgcError as error:
        raise _with_sources(error, causal.model.sources) from None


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
