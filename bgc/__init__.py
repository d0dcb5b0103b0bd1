"""bgc: a bond-graph compiler.

The public API is small; each function runs the pipeline up to one stage::

    model = bgc.load("models/shunt_motor.bg")      # text -> flat IR (bgc.ir.Model)
"""

from __future__ import annotations

from .diagnostics import BgcError, Diagnostic, Span
from .elaborate import load, load_text

__all__ = ["__version__", "load", "load_text", "BgcError", "Diagnostic", "Span"]

__version__ = "0.1.0"
