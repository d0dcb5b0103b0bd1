"""The compiler's stages run in order; one function per stage boundary a user may want."""

from __future__ import annotations

from . import ir, ode
from .causality import CausalModel, assign_causality
from .diagnostics import BgcError, Diagnostic, Note
from .elaborate import BgcSourceError, load

__all__ = ["checked_model", "assign", "causal_model", "compile_file"]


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
