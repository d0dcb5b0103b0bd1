"""bgc: a bond-graph compiler.

The public API is small; each function runs the pipeline up to one stage::

    import bgc
    model = bgc.load("models/shunt_motor.bg")          # text -> flat IR (bgc.ir.Model)
    system = bgc.compile_model("models/shunt_motor.bg")  # ... -> causality -> sorted equations
    compiled = bgc.load_compiled(system, "c")            # generated C, built and loaded
    run = bgc.simulate(compiled, 30.0)                   # hybrid simulation -> bgc.SimResult
"""

from __future__ import annotations

__version__ = "0.1.0"

from .api import compile_model, load_compiled, simulate_file  # noqa: E402
from .diagnostics import BgcError, Diagnostic, Span  # noqa: E402
from .elaborate import load, load_text  # noqa: E402
from .simulate import SimResult, simulate  # noqa: E402

__all__ = ["__version__", "load", "load_text", "compile_model", "load_compiled", "simulate_file", "simulate",
           "SimResult", "BgcError", "Diagnostic", "Span"]
