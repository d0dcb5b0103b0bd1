"""The public API: each function runs the pipeline up to one stage (see ``bgc/__init__.py``)."""

from __future__ import annotations

from collections.abc import Callable, Mapping

from . import ode
from .pipeline import compile_file
from .simulate import SimResult, from_backend, simulate

__all__ = ["compile_model", "load_compiled", "simulate_file"]


def compile_model(path: str, model: str | None = None, *, check_units: bool = True) -> ode.OdeSystem:
    """Parse, check (units too, unless ``check_units`` is false), assign causality and derive the
    equations of a ``.bg`` file."""
    return compile_file(path, model, check_units)


def load_compiled(system: ode.OdeSystem, backend: str = "python"):
    """The generated code of ``system`` loaded behind one interface: ``backend`` 'python' or 'c'."""
    from .build import load_backend

    return load_backend(system, backend)


def simulate_file(path: str, t_end: float, *, model: str | None = None, backend: str = "python",
                  parameters: Mapping[str, float] | None = None, t_start: float = 0.0, method: str = "LSODA",
                  rtol: float = 1e-8, atol: float = 1e-10, points: int = 1001,
                  progress: Callable[[float], None] | None = None) -> SimResult:
    """Compile ``path`` and simulate it from ``t_start`` to ``t_end``."""
    compiled = load_compiled(compile_file(path, model), backend)
    return simulate(from_backend(compiled), t_end, t_start=t_start, parameters=parameters, method=method,
                    rtol=rtol, atol=atol, points=points, progress=progress)
