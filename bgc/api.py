"""The public API: each function runs the pipeline up to one stage (see ``bgc/__init__.py``)."""

from __future__ import annotations

from collections.abc import Callable, Iterable, Mapping

from . import ode
from .inputs import InputSource
from .pipeline import compile_file, derived_parameters, make_tunable
from .simulate import SimResult, simulate

__all__ = ["compile_model", "load_compiled", "simulate_file"]


def compile_model(path: str, model: str | None = None, tunable: Iterable[str] = (), *,
                  check_units: bool = True) -> ode.OdeSystem:
    """Parse, check (units too, unless ``check_units`` is false), assign causality and derive the
    equations of a ``.bg`` file.

    ``tunable`` names derived parameters to make tunable parameters (``bgc.pipeline.make_tunable``),
    so that they can be set at run time like the others."""
    return make_tunable(compile_file(path, model, check_units), tunable)


def load_compiled(system: ode.OdeSystem, backend: str = "python"):
    """The generated code of ``system`` loaded behind one interface: ``backend`` 'python' or 'c'."""
    from .build import load_backend

    return load_backend(system, backend)


def simulate_file(path: str, t_end: float, *, model: str | None = None, backend: str = "python",
                  parameters: Mapping[str, float] | None = None, inputs: Mapping[str, InputSource] | None = None,
                  initial: Mapping[str, float] | None = None, t_start: float = 0.0, method: str | None = None,
                  rtol: float = 1e-8, atol: float = 1e-10, points: int = 1001,
                  progress: Callable[[float], None] | None = None) -> SimResult:
    """Compile ``path`` and simulate it from ``t_start`` to ``t_end`` (see ``bgc.simulate``).

    A derived parameter among ``parameters`` is made tunable first, so it can be set too."""
    compiled = load_compiled(compile_overridable(path, model, parameters or {}), backend)
    return simulate(compiled, t_end, t_start=t_start, parameters=parameters, inputs=inputs, initial=initial,
                    method=method, rtol=rtol, atol=atol, points=points, progress=progress)


def compile_overridable(path: str, model: str | None, parameters: Iterable[str]) -> ode.OdeSystem:
    """The system of ``path`` with the derived parameters among ``parameters`` made tunable."""
    system = compile_file(path, model)
    return make_tunable(system, [name for name in parameters if name in derived_parameters(system)])
