"""A slow, obviously-correct evaluator of an ``OdeSystem`` by sympy substitution.

It is the reference the tests hold derived equations and generated code against: no printing,
no code generation, just the sorted steps evaluated in order with exact sympy arithmetic
(floating point at the end).
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence

import sympy

from . import ode
from .expr import TIME_SYMBOL

__all__ = ["environment", "evaluate", "evaluate_step"]


def environment(system: ode.OdeSystem, t: float, x: Sequence[float],
                parameters: Mapping[str, float] | None = None,
                modes: Mapping[str, float] | None = None) -> dict[sympy.Symbol, sympy.Expr]:
    """Every quantity of ``system`` at (t, x), for the given parameter and mode values."""
    env: dict[sympy.Symbol, sympy.Expr] = {TIME_SYMBOL: sympy.Float(t, 30)}
    values = {p.name: p.value for p in system.parameters} | dict(parameters or {})
    env.update({p.symbol: sympy.Float(values[p.name], 30) for p in system.parameters})
    mode_values = {m.name: m.initial for m in system.modes} | dict(modes or {})
    env.update({m.symbol: sympy.Float(mode_values[m.name], 30) for m in system.modes})
    for c in system.constants:
        env[c.target] = c.rhs.xreplace(env).evalf(30)
    env.update({s.symbol: sympy.Float(v, 30) for s, v in zip(system.states, x, strict=True)})
    for step in system.steps:
        evaluate_step(step, env)
    return env


def evaluate_step(step: ode.Step, env: dict) -> None:
    """Add the targets of one step to ``env`` (every quantity it reads must be there)."""
    if isinstance(step, ode.Assignment):
        env[step.target] = step.rhs.xreplace(env).evalf(30)
    elif isinstance(step, ode.LinearBlock):
        matrix = sympy.Matrix(step.matrix).xreplace(env).evalf(30)
        n = len(step.matrix)
        rhs = sympy.Matrix(step.columns, n, list(step.rhs)).T.xreplace(env).evalf(30)  # a column per right-hand side
        solution = matrix.LUsolve(rhs)
        env.update(dict(zip(step.targets, [solution[i, c] for c in range(step.columns) for i in range(n)],
                            strict=True)))
    else:
        inner: dict = {}
        for a in step.inner:  # a torn loop's forward substitution, in the tearing variables
            inner[a.target] = a.rhs.xreplace(inner).xreplace(env)
        residuals = sympy.Matrix(step.residuals).xreplace(inner).xreplace(env)
        guess = [float(g.xreplace(env)) for g in step.guess]
        solution = sympy.nsolve(residuals, list(step.targets), guess)
        env.update(dict(zip(step.targets, solution, strict=True)))


def evaluate(system: ode.OdeSystem, t: float, x: Sequence[float],
             parameters: Mapping[str, float] | None = None,
             modes: Mapping[str, float] | None = None) -> tuple[list[float], dict[str, float]]:
    """The state derivatives and the outputs of ``system`` at (t, x)."""
    env = environment(system, t, x, parameters, modes)
    derivatives = [float(d.rhs.xreplace(env)) for d in system.derivatives]
    outputs = {str(o.target): float(o.rhs.xreplace(env)) for o in system.outputs}
    return derivatives, outputs
