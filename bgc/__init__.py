"""bgc: a bond-graph compiler.

The public API is small; each function runs the pipeline up to one stage::

    import bgc
    model = bgc.load("models/shunt_motor.bg")          # text -> flat IR (bgc.ir.Model)
    system = bgc.compile_model("models/shunt_motor.bg")  # ... -> causality -> sorted equations
    compiled = bgc.load_compiled(system, "c")            # generated C, built and loaded
    run = bgc.simulate(compiled, 30.0)                   # hybrid simulation -> bgc.SimResult
    study = bgc.sweep("models/clutch.bg", {"F_c": [5e3, 8e3]}, ["t1=event(1)"], t_end=10)  # on Dask

The other names are imported when first used (PEP 562), so that ``import bgc`` and ``bgc --version``
do not load sympy, scipy, lark or jinja2.
"""

from __future__ import annotations

import importlib

__version__ = "0.1.0"

# bgc.simulate is both a module and the package's function of that name: the function is bound
# here, after the module is imported, so that importing the module later cannot shadow it.  The
# module needs numpy only (scipy is imported when a simulation starts).
from .simulate import SimResult, simulate  # noqa: E402

__all__ = ["__version__", "load", "load_text", "compile_model", "load_compiled", "simulate_file", "simulate",
           "sweep", "SimResult", "BgcError", "Diagnostic", "Span"]

#: public name -> the module that defines it
_HOMES = {"compile_model": "api", "load_compiled": "api", "simulate_file": "api", "BgcError": "diagnostics",
          "Diagnostic": "diagnostics", "Span": "diagnostics", "load": "elaborate", "load_text": "elaborate",
          "sweep": "sweeps"}


def __getattr__(name: str):
    home = _HOMES.get(name)
    if home is None:
        raise AttributeError(f"module 'bgc' has no attribute '{name}'")
    value = getattr(importlib.import_module(f".{home}", __name__), name)
    globals()[name] = value
    return value


def __dir__() -> list[str]:
    return sorted(set(globals()) | set(__all__))
