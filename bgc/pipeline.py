"""The compiler's stages run in order; one function per stage boundary a user may want."""

from __future__ import annotations

from . import ode
from .causality import CausalModel, assign_causality
from .diagnostics import BgcError, Diagnostic, Note
from .elaborate import BgcSourceError, load

__all__ = ["causal_model", "compile_file"]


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
    except RecursionError:  # one expression is within bgc.limits.MAX_NESTING; substituted into each other, not
        raise _with_sources(BgcError([Diagnostic(
            f"the equations of model '{causal.model.name}' nest too deeply to derive: signals and relations "
            f"substituted into each other go deeper than Python's recursion limit", None,
            (Note("write a long chain of signals as fewer, flatter expressions, or give it a state"),))]),
            causal.model.sources) from None
