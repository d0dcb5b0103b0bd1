"""The project's own tools, beside the package: they read and write the repository (models/,
generated/, docs/, README.md), so they are not installed with bgc.

``python -m tools.demo`` (``make demo``), ``python -m tools.regen [--check]`` (``make generate``),
``python -m tools.figures`` (``make figures``), ``python -m tools.chapter`` (``make chapter``).
"""
