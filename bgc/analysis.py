"""Analyses of an equation system: linearisation, transfer functions, frequency response, steady state.

Linearisation reads A, B, C, D from the compiled model: its generated ``jacobian``,
``input_jacobian``, ``output_jacobian`` and ``output_input_jacobian`` (analytic, derived by the
compiler from the equations; central differences for models with numeric algebraic blocks),
evaluated at the operating point.  Transfer functions are formed from the numeric A, B, C, D;
their poles and zeros are compared with the eigenvalues of A so that cancelled modes (the
inverted pendulum's pole at the origin, eq. 12.13) are reported rather than silently lost.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass

import numpy as np
import sympy

from . import ode
from .simulate import SimulationError
from .suggest import did_you_mean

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


def linearize(model, inputs: Sequence[str], outputs: Sequence[str], at: Mapping[str, float],
              parameters: Mapping[str, float] | None = None, modes: Mapping[str, float] | None = None,
              u0: Mapping[str, float] | None = None, t: float = 0.0) -> LinearModel:
    """A, B, C, D of a compiled model (or of an ``OdeSystem``, compiled to Python) at the state
    ``at`` (by name; missing states are 0) and the inputs ``u0`` (by name; the others at their
    declared defaults), from the generated Jacobians (analytic when the model has them).

    ``inputs`` and ``outputs`` choose the columns of B and D and the rows of C and D."""
    compiled = _compiled(model)
    x = np.zeros(len(compiled.STATE_NAMES))
    for name, value in at.items():
        x[_position(compiled.STATE_NAMES, name, "state")] = float(value)
    p = _values(compiled.default_parameters(), compiled.PARAMETER_NAMES, parameters, "parameter")
    mode_values = _values(compiled.initial_modes(), compiled.MODE_NAMES, modes, "mode")
    u = _values(compiled.default_inputs(t, p), compiled.INPUT_NAMES, u0, "input")
    columns = [_position(compiled.INPUT_NAMES, name, "input") for name in inputs]
    rows = [_position(compiled.OUTPUT_NAMES, name, "output") for name in outputs]
    arguments = (t, x, u, p, mode_values)
    A = np.asarray(compiled.jacobian(*arguments), dtype=float)
    B = np.asarray(compiled.input_jacobian(*arguments), dtype=float)[:, columns]
    C = np.asarray(compiled.output_jacobian(*arguments), dtype=float)[rows, :]
    D = np.asarray(compiled.output_input_jacobian(*arguments), dtype=float)[np.ix_(rows, columns)]
    return LinearModel(A, B.reshape(len(x), len(columns)), C.reshape(len(rows), len(x)),
                       D.reshape(len(rows), len(columns)), tuple(compiled.STATE_NAMES), tuple(inputs), tuple(outputs))


def _compiled(model):
    """A compiled model as given, or the generated Python module of an ``OdeSystem``."""
    if isinstance(model, ode.OdeSystem):
        from .build import load_backend

        return load_backend(model, "python")
    return model


def _position(names: Sequence[str], name: str, what: str) -> int:
    if name not in names:
        article = "an" if what[0] in "aeiou" else "a"
        raise SimulationError(f"'{name}' is not {article} {what}{did_you_mean(name, names)}; {what}s: "
                              f"{', '.join(names) or 'none'}")
    return list(names).index(name)


def _values(defaults, names: Sequence[str], overrides: Mapping[str, float] | None, what: str) -> np.ndarray:
    values = np.array(defaults, dtype=float)
    for name, value in (overrides or {}).items():
        values[_position(names, name, what)] = float(value)
    return values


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


def steady_state(compiled, parameters: np.ndarray, modes: np.ndarray, seed: np.ndarray, t: float = 0.0,
                 u: np.ndarray | None = None) -> SteadyState:
    """Root of the right-hand side near ``seed`` (a short simulation's end state), by scipy's hybr,
    with the inputs held at ``u`` (default: their declared defaults at t)."""
    from scipy.optimize import root

    u = compiled.default_inputs(t, parameters) if u is None else np.asarray(u, dtype=float)
    jac = compiled.jacobian if compiled.JACOBIAN_IS_ANALYTIC else None
    solution = root(lambda x: compiled.rhs(t, x, u, parameters, modes), seed,
                    jac=(lambda x: jac(t, x, u, parameters, modes)) if jac else None, method="hybr", tol=1e-13)
    x = solution.x
    residual = float(np.max(np.abs(compiled.rhs(t, x, u, parameters, modes)), initial=0.0))
    if not solution.success and residual > 1e-6:
        raise SimulationError(f"no steady state found near the simulated state: {solution.message}")
    outputs = compiled.outputs(t, x, u, parameters, modes)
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
