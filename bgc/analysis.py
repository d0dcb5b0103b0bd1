"""Analyses of an equation system: linearisation, transfer functions, frequency response, steady state.

Linearisation is symbolic: the derivatives and outputs, with every intermediate quantity
substituted, are differentiated by sympy with respect to the states and the chosen inputs, then
evaluated at the operating point.  A system with implicit blocks (a torn algebraic loop solved
numerically, a Newton block, a mass matrix) is linearised at the operating point instead: the
steps are evaluated in order with their exact partial derivatives (forward mode), and a block's
targets get theirs by the implicit function theorem, ``dz = A^-1 (db - dA z)`` or
``dz = -(dF/dz)^-1 dF``, on numbers.  That is exact, like the symbolic way, without the closed
form of the block's solution, whose size is what made it a block.

Transfer functions are formed from the numeric A, B, C, D; their poles and zeros are compared
with the eigenvalues of A so that cancelled modes (the inverted pendulum's pole at the origin,
eq. 12.13) are reported rather than silently lost.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass

import numpy as np
import sympy

from . import ode
from .expr import TIME_SYMBOL
from .simulate import SimulationError

__all__ = ["LinearModel", "TransferFunction", "linearize", "transfer_function", "frequency_response",
           "substituted"]


@dataclass(frozen=True)
class LinearModel:
    """x' = A x + B u, y = C x + D u about an operating point, with the names of x, u and y."""

    A: np.ndarray
    B: np.ndarray
    C: np.ndarray
    D: np.ndarray
    states: tuple[str, ...]
    inputs: tuple[str, ...]
    outputs: tuple[str, ...]
    A_symbolic: sympy.Matrix

    @property
    def eigenvalues(self) -> np.ndarray:
        return np.sort_complex(np.linalg.eigvals(self.A))


@dataclass(frozen=True)
class TransferFunction:
    """G(s) = num(s)/den(s) from one input to one output, after cancelling common roots."""

    numerator: np.ndarray  # polynomial coefficients, highest power first
    denominator: np.ndarray
    poles: np.ndarray
    zeros: np.ndarray
    cancelled: np.ndarray  # roots of the full denominator cancelled by zeros
    gain: float

    def __call__(self, s: complex) -> complex:
        return complex(np.polyval(self.numerator, s) / np.polyval(self.denominator, s))

    def as_sympy(self, s: sympy.Symbol | None = None) -> sympy.Expr:
        s = s or sympy.Symbol("s")
        num = sum(sympy.Float(c) * s**k for k, c in enumerate(self.numerator[::-1]))
        den = sum(sympy.Float(c) * s**k for k, c in enumerate(self.denominator[::-1]))
        return num / den


def substituted(system: ode.OdeSystem) -> dict[sympy.Symbol, sympy.Expr]:
    """Every step target in terms of states, parameters, constants, inputs, modes and t."""
    full: dict[sympy.Symbol, sympy.Expr] = {}
    for step in system.steps:
        if not isinstance(step, ode.Assignment):
            raise SimulationError("linearisation of a model with an implicit (Newton or mass-matrix) block "
                                  "is not supported")
        if step.kind is not ode.AssignKind.INPUT:
            full[step.target] = step.rhs.xreplace(full)
    return full


def _numbers(system: ode.OdeSystem, parameters: Mapping[str, float] | None,
             modes: Mapping[str, float] | None, t: float) -> dict[sympy.Symbol, sympy.Expr]:
    values = {p.name: p.value for p in system.parameters} | dict(parameters or {})
    env: dict[sympy.Symbol, sympy.Expr] = {p.symbol: sympy.Float(values[p.name], 30) for p in system.parameters}
    mode_values = {m.name: m.initial for m in system.modes} | dict(modes or {})
    env.update({m.symbol: sympy.Float(mode_values[m.name], 30) for m in system.modes})
    env[TIME_SYMBOL] = sympy.Float(t, 30)
    for c in system.constants:
        env[c.target] = c.rhs.xreplace(env).evalf(30)
    return env


def linearize(system: ode.OdeSystem, inputs: Sequence[str], outputs: Sequence[str],
              at: Mapping[str, float], parameters: Mapping[str, float] | None = None,
              modes: Mapping[str, float] | None = None, u0: Mapping[str, float] | None = None,
              t: float = 0.0) -> LinearModel:
    """A, B, C, D of ``system`` at the state ``at`` (by name; missing states are 0)."""
    known = {i.name: i for i in system.inputs}
    for name in inputs:
        if name not in known:
            raise SimulationError(f"'{name}' is not an input; inputs: {', '.join(known) or 'none'}")
    out_names = [str(o.target) for o in system.outputs]
    for name in outputs:
        if name not in out_names:
            raise SimulationError(f"'{name}' is not an output; outputs: {', '.join(out_names)}")
    if any(not isinstance(step, ode.Assignment) for step in system.steps):
        return _linearize_numerically(system, inputs, outputs, at, parameters, modes, u0, t)
    full = substituted(system)
    x = [s.symbol for s in system.states]
    u = [known[name].symbol for name in inputs]
    out_exprs = {str(o.target): o.rhs.xreplace(full) for o in system.outputs}
    f = sympy.Matrix(len(x), 1, [d.rhs.xreplace(full) for d in system.derivatives])
    g = sympy.Matrix(len(outputs), 1, [out_exprs[name] for name in outputs])
    env = _numbers(system, parameters, modes, t)
    env.update({s.symbol: sympy.Float(at.get(s.name, 0.0), 30) for s in system.states})
    other_inputs = {i.symbol: i.default for i in system.inputs if i.name not in inputs}
    env.update({sym: sympy.Float((u0 or {}).get(name, 0.0), 30) for name, sym in zip(inputs, u, strict=True)})
    f, g = f.xreplace(other_inputs), g.xreplace(other_inputs)
    a_sym = _jacobian(f, x)

    def numeric(matrix: sympy.Matrix, rows: int, cols: int) -> np.ndarray:
        if rows == 0 or cols == 0:
            return np.zeros((rows, cols))
        return np.array(matrix.xreplace(env).evalf(20).tolist(), dtype=float).reshape(rows, cols)

    n, m, p = len(x), len(u), len(outputs)
    return LinearModel(numeric(a_sym, n, n), numeric(_jacobian(f, u), n, m), numeric(_jacobian(g, x), p, n),
                       numeric(_jacobian(g, u), p, m),
                       tuple(s.name for s in system.states), tuple(inputs), tuple(outputs), a_sym)


def _jacobian(vector: sympy.Matrix, variables: Sequence[sympy.Symbol]) -> sympy.Matrix:
    """d vector / d variables, also when either is empty (a model without states or outputs)."""
    if vector.rows == 0 or not variables:
        return sympy.zeros(vector.rows, len(variables))
    return vector.jacobian(list(variables))


def _linearize_numerically(system: ode.OdeSystem, inputs: Sequence[str], outputs: Sequence[str],
                           at: Mapping[str, float], parameters, modes, u0, t: float) -> LinearModel:
    """``linearize`` of a system with implicit blocks: exact derivatives at the operating point."""
    env = _numbers(system, parameters, modes, t)
    env.update({s.symbol: sympy.Float(at.get(s.name, 0.0), 30) for s in system.states})
    chosen = {i.name: i.symbol for i in system.inputs if i.name in inputs}
    for i in system.inputs:
        if i.name not in chosen:
            env[i.symbol] = i.default.xreplace(env).evalf(30)
    env.update({symbol: sympy.Float((u0 or {}).get(name, 0.0), 30) for name, symbol in chosen.items()})
    variables = [s.symbol for s in system.states] + [chosen[name] for name in inputs]
    forward = _Forward(env, {v: np.eye(len(variables))[k] for k, v in enumerate(variables)})
    for step in system.steps:
        forward.step(step)
    f = np.array([forward.gradient(d.rhs) for d in system.derivatives]).reshape(len(system.states), len(variables))
    outs = {str(o.target): o for o in system.outputs}
    g = np.array([forward.gradient(_expand(outs[name].rhs, system)) for name in outputs]).reshape(
        len(outputs), len(variables))
    n = len(system.states)
    a = f[:, :n]
    return LinearModel(a, f[:, n:], g[:, :n], g[:, n:], tuple(s.name for s in system.states), tuple(inputs),
                       tuple(outputs), sympy.Matrix(a.tolist()) if a.size else sympy.zeros(n, n))


def _expand(expr: sympy.Expr, system: ode.OdeSystem) -> sympy.Expr:
    """An output with the derivatives and earlier outputs it uses written out."""
    table = {d.target: d.rhs for d in system.derivatives} | {o.target: o.rhs for o in system.outputs}
    for _ in range(len(table) + 1):
        if not expr.free_symbols & table.keys():
            break
        expr = expr.xreplace(table)
    return expr


class _Forward:
    """The steps evaluated in order, each quantity with its gradient in the chosen variables."""

    def __init__(self, env: dict, gradients: dict):
        self.env = env
        self.gradients = gradients
        self.width = len(next(iter(gradients.values()))) if gradients else 0

    def value(self, expr: sympy.Expr) -> float:
        return float(expr.xreplace(self.env).evalf(30))

    def gradient(self, expr: sympy.Expr) -> np.ndarray:
        """d expr / d variables: its partial derivatives (exact, at the point) times the gradients."""
        total = np.zeros(self.width)
        for s in sorted(expr.free_symbols & self.gradients.keys(), key=str):
            total += self.value(sympy.diff(expr, s)) * self.gradients[s]
        return total

    def step(self, step: ode.Step) -> None:
        if isinstance(step, ode.Assignment):
            if step.target in self.gradients:  # a chosen input: its value is the operating point's
                return
            self.env[step.target] = sympy.Float(self.value(step.rhs), 30)
            self.gradients[step.target] = self.gradient(step.rhs)
        elif isinstance(step, ode.LinearBlock):
            self._linear(step)
        else:
            self._newton(step)

    def _linear(self, block: ode.LinearBlock) -> None:
        n = len(block.matrix)
        a = np.array([[self.value(e) for e in row] for row in block.matrix])
        for c in range(block.columns):  # each right-hand side with its own targets
            targets, rhs = block.targets[c * n:(c + 1) * n], block.rhs[c * n:(c + 1) * n]
            z = np.linalg.solve(a, np.array([self.value(e) for e in rhs]))
            self._set(targets, z)
            da_z = np.array([sum((self.gradient(e) * z[k] for k, e in enumerate(row) if e != 0),
                                 np.zeros(self.width)) for row in block.matrix])
            db = np.array([self.gradient(e) for e in rhs])
            self._set_gradients(targets, np.linalg.solve(a, db - da_z))

    def _newton(self, block: ode.NewtonBlock) -> None:
        from .reference import evaluate_step

        evaluate_step(block, self.env)  # F(z) = 0 at the point, by sympy's nsolve
        inner: dict = {}
        for assignment in block.inner:
            inner[assignment.target] = assignment.rhs.xreplace(inner)
        residuals = [r.xreplace(inner) for r in block.residuals]
        jacobian = np.array([[self.value(sympy.diff(r, z)) for z in block.targets] for r in residuals])
        for z in block.targets:  # dF/dx at fixed z: z has no gradient of its own yet
            self.gradients.pop(z, None)
        df = np.array([self.gradient(r) for r in residuals])
        self._set_gradients(block.targets, -np.linalg.solve(jacobian, df))

    def _set(self, targets, values) -> None:
        for target, v in zip(targets, values, strict=True):
            self.env[target] = sympy.Float(float(v), 30)

    def _set_gradients(self, targets, gradients) -> None:
        for target, row in zip(targets, gradients.reshape(len(targets), self.width), strict=True):
            self.gradients[target] = row


def transfer_function(model: LinearModel, input: str, output: str, tolerance: float = 1e-6) -> TransferFunction:
    """G(s) from ``input`` to ``output``; common pole-zero pairs (within ``tolerance``) cancelled."""
    from scipy.signal import ss2tf

    i, j = model.inputs.index(input), model.outputs.index(output)
    if model.A.shape[0] == 0:  # no states: G(s) = D, a static gain
        num, den = np.array([[model.D[j, i]]]), np.array([1.0])
    else:
        num, den = ss2tf(model.A, model.B[:, i:i + 1], model.C[j:j + 1, :], model.D[j:j + 1, i:i + 1])
    num = np.trim_zeros(np.real_if_close(num[0]), "f")
    num = np.where(np.abs(num) < 1e-12 * max(np.abs(num).max(initial=0.0), 1.0), 0.0, num)
    num = np.trim_zeros(num, "f")
    poles, zeros = list(np.roots(den)), list(np.roots(num)) if len(num) > 1 else []
    cancelled = []
    for z in list(zeros):
        match = next((q for q in poles if abs(q - z) <= tolerance * max(1.0, abs(z))), None)
        if match is not None:
            poles.remove(match)
            zeros.remove(z)
            cancelled.append(match)
    gain = float(num[0] / den[0]) if len(num) else 0.0
    numerator = gain * np.real_if_close(np.poly(zeros)) if zeros else np.array([gain])
    return TransferFunction(np.real(numerator), np.real(np.poly(poles)) if poles else np.array([1.0]),
                            np.sort_complex(np.array(poles, dtype=complex)),
                            np.sort_complex(np.array(zeros, dtype=complex)),
                            np.sort_complex(np.array(cancelled, dtype=complex)), gain)


def frequency_response(model: LinearModel, input: str, output: str, omega: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Magnitude in dB and phase in degrees of G(j omega), computed from the state space."""
    i, j = model.inputs.index(input), model.outputs.index(output)
    n = model.A.shape[0]
    values = np.array([
        (model.C[j] @ np.linalg.solve(1j * w * np.eye(n) - model.A, model.B[:, i]) + model.D[j, i]) for w in omega])
    return 20 * np.log10(np.abs(values)), np.degrees(np.unwrap(np.angle(values)))


@dataclass(frozen=True)
class CycleSummary:
    """Mean, extremes and ripple of one variable over one period of a periodically switched run."""

    mean: float
    minimum: float
    maximum: float
    start: float  # value at the start of the period

    @property
    def ripple(self) -> float:
        """Peak-to-peak ripple."""
        return self.maximum - self.minimum


def cycle_summary(result, name: str, period: float, end: float | None = None) -> CycleSummary:
    """Statistics of ``name`` over the last full period before ``end`` (default: the end of the run).

    The mean is the trapezoidal average of the reported instants, so report densely (hundreds of
    points per period) for means accurate to better than 0.1 %."""
    end = float(result.t[-1]) if end is None else end
    t, values = result.t, result[name]
    inside = (t >= end - period - 1e-12 * period) & (t <= end + 1e-12 * period)
    t, values = t[inside], values[inside]
    mean = float(np.trapezoid(values, t) / (t[-1] - t[0]))
    return CycleSummary(mean, float(values.min()), float(values.max()), float(values[0]))


@dataclass(frozen=True)
class SteadyState:
    """A steady state: states and outputs by name, and how well the right-hand side vanishes."""

    states: dict[str, float]
    outputs: dict[str, float]
    residual: float  # max |x'| at the solution


def steady_state(compiled, parameters: np.ndarray, modes: np.ndarray, seed: np.ndarray, t: float = 0.0) -> SteadyState:
    """Root of the right-hand side near ``seed`` (a short simulation's end state), by scipy's hybr."""
    from scipy.optimize import root

    jac = compiled.jacobian if compiled.JACOBIAN_IS_ANALYTIC else None
    solution = root(lambda x: compiled.rhs(t, x, parameters, modes), seed,
                    jac=(lambda x: jac(t, x, parameters, modes)) if jac else None, method="hybr", tol=1e-13)
    x = solution.x
    residual = float(np.max(np.abs(compiled.rhs(t, x, parameters, modes)), initial=0.0))
    if not solution.success and residual > 1e-6:
        raise SimulationError(f"no steady state found near the simulated state: {solution.message}")
    outputs = compiled.outputs(t, x, parameters, modes)
    return SteadyState(dict(zip(compiled.STATE_NAMES, map(float, x), strict=True)),
                       dict(zip(compiled.OUTPUT_NAMES, map(float, outputs), strict=True)), residual)


def power_spectrum(t: np.ndarray, values: np.ndarray, start: float = 0.0) -> tuple[np.ndarray, np.ndarray]:
    """Power spectral density of a uniformly resampled signal from ``start`` on: (omega [rad/s], PSD)."""
    inside = t >= start
    t, values = t[inside], values[inside]
    grid = np.linspace(t[0], t[-1], len(t))
    samples = np.interp(grid, t, values)
    samples = samples - samples.mean()
    dt = grid[1] - grid[0]
    spectrum = np.fft.rfft(samples * np.hanning(len(samples)))
    omega = 2 * np.pi * np.fft.rfftfreq(len(samples), dt)
    return omega, (np.abs(spectrum) ** 2) * dt / len(samples)
