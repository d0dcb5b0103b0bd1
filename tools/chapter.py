"""The seed chapter's numbers, reproduced by bgc's compiled models: ``python -m tools.chapter [--out FILE]``.

``CHECKS`` holds one record per row of the tables in ``../shared/CASES.md`` (Borutzky, *Bond Graph
Methodology*, ch. 12): the chapter's value, the value the chapter's own equations give, the
tolerance, and a function that computes bgc's value from a compiled model, the generated Python
module or its C twin (``bgc.build.load_backend``).  bgc's value comes from a hybrid simulation
(``bgc.simulate``), a steady state of the compiled right-hand side (Newton with its analytic
Jacobian), its Jacobian, a transfer function or a spectrum.  Each value is compared with the
chapter's number, except where CASES.md finds that number inconsistent with the chapter's own
equations: then with the equations' value (``reference="equations"``), and the table says so.  A
row bgc cannot reproduce is marked with the reason, and its check verifies that reason instead.

Each ``Scenario`` is simulated once per backend (the runs are cached); ``make chapter`` writes the
results table ``docs/chapter-results.md`` (``render``), which tests/test_chapter.py keeps current.
"""

from __future__ import annotations

import argparse
import functools
import math
import re
import sys
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from bgc.simulate import SimResult, SimulationError, simulate

__all__ = ["Case", "Check", "CASES", "CHECKS", "BACKENDS", "Outcome", "evaluate", "render", "main"]

ROOT = Path(__file__).resolve().parents[1]
#: where each number is computed: the generated Python module and the C library, both stepped by
#: scipy from Python, and the C library running whole simulations in its runtime (method "native")
BACKENDS = ("python", "c", "native")


@dataclass(frozen=True)
class Case:
    section: str
    title: str
    model: str  # models/<model>.bg

    @property
    def label(self) -> str:
        return f"{self.section} {self.title} (models/{self.model}.bg)"


@dataclass(frozen=True)
class Check:
    """One row of CASES.md and how bgc computes it."""

    section: str
    quantity: str
    chapter: float
    equations: float  # CASES.md's "equations give"
    tolerance: float
    kind: str  # "rel" or "abs"
    value: Callable[[str], float]  # backend -> bgc's value
    how: str  # how bgc's value is obtained
    note: str = ""  # CASES.md's note
    reference: str = "chapter"  # the value compared: "chapter", or "equations" where CASES.md finds them inconsistent
    not_reproduced: str = ""  # why bgc cannot reproduce the row (empty: it does)
    reason_holds: Callable[[str], bool] | None = None  # backend -> the documented reason is verified

    @property
    def case(self) -> Case:
        return CASES[self.section]

    @property
    def target(self) -> float:
        return self.equations if self.reference == "equations" else self.chapter

    def error(self, value: float) -> float:
        deviation = abs(value - self.target)
        return deviation / abs(self.target) if self.kind == "rel" else deviation

    def passes(self, value: float) -> bool:
        return bool(np.isfinite(value)) and self.error(value) <= self.tolerance


CASES = {c.section: c for c in (
    Case("12.1", "Inverted pendulum on a cart", "inverted_pendulum"),
    Case("12.2", "Shunt motor: idle run-up and load torque step", "shunt_motor"),
    Case("12.3", "Machine with an unbalanced rotor on springs", "unbalanced_rotor"),
    Case("12.4", "Electronic balance with displacement compensation (PID)", "electronic_balance"),
    Case("12.5", "Piezoelectric seismometer + charge amplifier (frequency response)", "piezo_seismometer"),
    Case("12.6", "Clutch engagement (two modes, event location)", "clutch"),
    Case("12.7", "Quarter vehicle with stick-slip friction in the strut", "quarter_vehicle"),
    Case("12.8", "Buck converter: PWM switching, mean values and ripple", "buck_converter"),
    Case("12.9", "Two degrees of freedom rotary joint manipulator", "manipulator"),
    Case("12.10", "Three tank system, uncontrolled and PID level control", "three_tank"),
    Case("12.11", "Two-tank FDI with residual sinks (leakage / blockage)", "two_tank_fdi"),
    Case("12.12", "Heated stirred tank", "heated_tank"),
    Case("12.13", "Counterflow heat exchanger, uncontrolled and PID-controlled", "heat_exchanger"),
)}


# ---- shared machinery: backends, cached runs, steady states, linear models ---------------------


@functools.cache
def backend(model: str, kind: str):
    from bgc.build import load_backend

    return load_backend(ROOT / "generated" / model, "c" if kind == "native" else kind)


#: Simulators of a scenario besides bgc.simulate on a backend, by kind: (model, t_end, parameters,
#: points) -> SimResult.  tests/test_fmi.py adds FMPy running the model's FMU ("fmu-me", "fmu-cs"),
#: so that the rows computed from a run are checked through the FMU with the same tolerances.
SIMULATORS: dict[str, Callable[[str, float, dict, int], SimResult]] = {}


@functools.cache
def _run(model: str, kind: str, t_end: float, params: tuple, method: str, rtol: float, atol: float,
         points: int) -> SimResult | SimulationError:
    try:
        if kind in SIMULATORS:
            return SIMULATORS[kind](model, t_end, dict(params), points)
        return simulate(backend(model, kind), t_end, parameters=dict(params), method="native" if kind == "native"
                        else method,
                        rtol=rtol, atol=atol, points=points)
    except SimulationError as error:  # kept, so that a failing scenario is tried once per backend
        return error


@dataclass(frozen=True)
class Scenario:
    """A model, parameter overrides and integration settings: simulated once per backend."""

    model: str
    t_end: float
    params: tuple = ()
    method: str = "LSODA"
    rtol: float = 1e-10
    atol: float = 1e-10
    points: int = 2001

    def __call__(self, kind: str) -> SimResult:
        result = _run(self.model, kind, self.t_end, self.params, self.method, self.rtol, self.atol, self.points)
        if isinstance(result, SimulationError):
            raise result
        return result

    def error(self, kind: str) -> SimulationError | None:
        result = _run(self.model, kind, self.t_end, self.params, self.method, self.rtol, self.atol, self.points)
        return result if isinstance(result, SimulationError) else None

    def parameters(self, kind: str, **more: float) -> np.ndarray:
        compiled = backend(self.model, kind)
        p = np.array(compiled.default_parameters(), dtype=float)
        for name, value in {**dict(self.params), **more}.items():
            p[list(compiled.PARAMETER_NAMES).index(name)] = value
        return p


def at(result: SimResult, name: str, t: float) -> float:
    """``name`` at time ``t``, linearly interpolated between the reported instants."""
    return float(np.interp(t, result.t, result[name]))


def window(result: SimResult, name: str, t0: float, t1: float) -> np.ndarray:
    return result[name][(result.t >= t0) & (result.t <= t1)]


def mean(result: SimResult, name: str, t0: float, t1: float) -> float:
    inside = (result.t >= t0) & (result.t <= t1)
    return float(np.trapezoid(result[name][inside], result.t[inside]) / (t1 - t0))


def output(compiled, t: float, x: np.ndarray, p: np.ndarray, name: str, modes=None) -> float:
    modes = compiled.initial_modes() if modes is None else modes
    u = compiled.default_inputs(t, p)
    return float(compiled.outputs(t, x, u, p, modes)[list(compiled.OUTPUT_NAMES).index(name)])


def steady(scenario: Scenario, kind: str, t: float = 0.0, seed: str = "end", skip: Sequence[str] = (),
           **more: float) -> Callable[[str], float]:
    """A function of an output name: its value at a root of the compiled right-hand side.

    Newton's method with the analytic Jacobian (least-squares steps, so that a conserved quantity
    such as the balance's two integrals of one velocity leaves J singular without harm), from the
    initial state (``seed="x0"``) or the scenario's simulated end state; the states in ``skip``
    (a rotating angle, an unused controller) are held fixed and their rates ignored."""
    compiled = backend(scenario.model, kind)
    p, modes = scenario.parameters(kind, **more), compiled.initial_modes()
    x = np.array(compiled.x0(p) if seed == "x0" else scenario(kind).x[-1], dtype=float)
    free = [i for i, name in enumerate(compiled.STATE_NAMES) if name not in skip]
    u = compiled.default_inputs(t, p)
    for _ in range(50):
        dx = np.linalg.lstsq(compiled.jacobian(t, x, u, p, modes)[np.ix_(free, free)],
                             compiled.rhs(t, x, u, p, modes)[free], rcond=None)[0]
        x[free] -= dx
        if np.all(np.abs(dx) <= 1e-14 * (1.0 + np.abs(x[free]))):
            break
    residual = np.abs(compiled.rhs(t, x, u, p, modes)[free]).max()
    scale = 1.0 + np.abs(compiled.rhs(t, compiled.x0(p), u, p, modes)[free]).max()
    if not residual <= 1e-9 * scale:
        raise SimulationError(f"{scenario.model}: no steady state found (max |x'| = {residual:.3g})")
    return lambda name: output(compiled, t, x, p, name, modes)


def output_gradient(compiled, x: np.ndarray, p: np.ndarray, name: str, h: float = 1e-3) -> np.ndarray:
    """d output / d x by central differences (exact for the linear outputs used here)."""
    n = len(x)
    return np.array([(output(compiled, 0.0, x + h * e, p, name) - output(compiled, 0.0, x - h * e, p, name)) / (2 * h)
                     for e in np.eye(n)])


def linear_model(model: str, kind: str, u: str, y: str):
    """x' = A x + B u, y = C x about x0: A and B from the backend's Jacobians, C from its outputs."""
    from bgc.analysis import LinearModel

    compiled = backend(model, kind)
    p, modes = compiled.default_parameters(), compiled.initial_modes()
    x, inputs = compiled.x0(p), compiled.default_inputs(0.0, p)
    B = compiled.input_jacobian(0.0, x, inputs, p, modes)[:, [list(compiled.INPUT_NAMES).index(u)]]
    C = output_gradient(compiled, x, p, y)[None, :]
    return LinearModel(compiled.jacobian(0.0, x, inputs, p, modes), B, C, np.zeros((1, 1)),
                       tuple(compiled.STATE_NAMES), (u,), (y,))


def events_fired(result: SimResult) -> list:
    return [e for e in result.events if e.fired]


# ---- the checks, case by case ---------------------------------------------------------------------

CHECKS: list[Check] = []


def row(section, quantity, chapter, equations, tolerance, kind, value, how, note="", **extra) -> None:
    CHECKS.append(Check(section, quantity, chapter, equations, tolerance, kind, value, how, note, **extra))


# 12.1 inverted pendulum: linearised about the upright position phi = pi/2 (x0)
def _pendulum_poles(kind: str) -> np.ndarray:
    from bgc.analysis import transfer_function

    tf = transfer_function(linear_model("inverted_pendulum", kind, "F", "phi_dev"), "F", "phi_dev")
    return tf.poles.real


def _pendulum_finite_difference(kind: str) -> float:
    compiled = backend("inverted_pendulum", kind)
    p, modes = compiled.default_parameters(), compiled.initial_modes()
    x, h = compiled.x0(p), 1e-6
    u = compiled.default_inputs(0.0, p)
    A = np.column_stack([(compiled.rhs(0, x + h * e, u, p, modes) - compiled.rhs(0, x - h * e, u, p, modes))
                         / (2 * h) for e in np.eye(len(x))])
    return float(np.linalg.eigvals(A).real.max())


def _pendulum_jacobian(kind: str) -> float:
    compiled = backend("inverted_pendulum", kind)
    p, modes = compiled.default_parameters(), compiled.initial_modes()
    x, u = compiled.x0(p), compiled.default_inputs(0.0, p)
    return float(np.linalg.eigvals(compiled.jacobian(0.0, x, u, p, modes)).real.max())


row("12.1", "p1 (positive real pole of 12.13)", 5.087, 5.08353, 0.001, "rel",
    lambda kind: float(_pendulum_poles(kind).max()),
    "largest pole of G(s) = phi_dev/F after pole-zero cancellation (bgc.analysis.transfer_function); A from the "
    "backend's Jacobian at phi = pi/2, C from its outputs, B from bgc.analysis.linearize",
    "J = m(2l)^2/12; off by 0.07%")
row("12.1", "p1 from eigenvalues of linearised 12.12", 5.087, 5.08353, 0.001, "rel", _pendulum_finite_difference,
    "largest real eigenvalue of A = d rhs/dx by central differences of the backend's rhs at phi = pi/2")
row("12.1", "p1 from Jacobian of nonlinear 12.3/12.4 at phi=pi/2", 5.087, 5.08353, 0.001, "rel", _pendulum_jacobian,
    "largest real eigenvalue of the backend's analytic Jacobian at phi = pi/2")

# 12.2 shunt motor
SHUNT_IDLE = Scenario("shunt_motor", 20.0, (("M_load", 0.0),))
row("12.2", "i_a0 (eq 12.16a)", 9.257, 9.25737, 0.0005, "rel", lambda kind: steady(SHUNT_IDLE, kind, seed="x0")("i_a"),
    "steady state of the compiled rhs (Newton), M_load = 0", "analytic, eq 12.15a")
row("12.2", "omega0 (eq 12.16b)", 172.4, 172.4, 0.0005, "rel",
    lambda kind: steady(SHUNT_IDLE, kind, seed="x0")("omega"),
    "steady state of the compiled rhs (Newton), M_load = 0", "analytic, eq 12.15b")
row("12.2", "simulated idle steady state i_a (t=20 s, no load)", 9.257, 9.25737, 0.0005, "rel",
    lambda kind: SHUNT_IDLE(kind)["i_a"][-1], "i_a at t = 20 s, run with M_load = 0")
row("12.2", "simulated idle steady state omega (t=20 s, no load)", 172.4, 172.4, 0.0005, "rel",
    lambda kind: SHUNT_IDLE(kind)["omega"][-1], "omega at t = 20 s, run with M_load = 0")

# 12.3 unbalanced rotor
ROTOR = Scenario("unbalanced_rotor", 300.0, method="DOP853", rtol=1e-9, atol=1e-9, points=30001)
ROTOR_BALANCED = Scenario("unbalanced_rotor", 0.0, (("e", 0.0),))


def _bed_frequency(kind: str, k: float) -> float:
    """|eigenvalue| of the bed's (spring.q, bed.p) block of the Jacobian: it decouples for e = 0."""
    compiled = backend("unbalanced_rotor", kind)
    p = ROTOR_BALANCED.parameters(kind, k=k)
    block = [list(compiled.STATE_NAMES).index(n) for n in ("spring.q", "bed.p")]
    x, u = compiled.x0(p), compiled.default_inputs(0.0, p)
    jac = compiled.jacobian(0.0, x, u, p, compiled.initial_modes())[np.ix_(block, block)]
    return float(np.abs(np.linalg.eigvals(jac)).max())


def _rotor_peaks(kind: str) -> list[float]:
    """The two strongest peaks of the power spectrum of y1 over 0..100 s, by frequency."""
    from scipy.signal import find_peaks

    from bgc.analysis import power_spectrum

    result = ROTOR(kind)
    early = result.t <= 100.0
    omega, psd = power_spectrum(result.t[early], result["y1"][early])
    peaks, _ = find_peaks(psd)
    return sorted(float(omega[i]) for i in peaks[np.argsort(psd[peaks])[-2:]])


row("12.3", "omega_m (eq 12.14, no eccentricity)", 1.992, 1.99203, 0.0005, "rel",
    lambda kind: steady(ROTOR_BALANCED, kind, seed="x0", skip=("phi",))("omega"),
    "steady state of the compiled rhs (Newton, phi held), e = 0")
row("12.3", "M_m = r*omega_m (eq 12.15)", 199.2, 199.203, 0.0005, "rel",
    lambda kind: steady(ROTOR_BALANCED, kind, seed="x0", skip=("phi",))("M_m"),
    "motor torque M_m at the steady state of the compiled rhs (Newton, phi held), e = 0")
row("12.3", "omega_0 = sqrt(k/(m1+m2)) (eq 12.9)", 4, 4, 1e-06, "rel", lambda kind: _bed_frequency(kind, 1600.0),
    "|eigenvalue| of the bed block (spring.q, bed.p) of the backend's Jacobian, e = 0")
row("12.3", "omega_0 for k = 160 N/m", 1.25, 1.26491, 0.015, "rel", lambda kind: _bed_frequency(kind, 160.0),
    "|eigenvalue| of the bed block of the backend's Jacobian, e = 0, k = 160 N/m",
    "sqrt(1.6) = 1.265; the chapter rounds to 1.25 (1.2% off)")
row("12.3", "mean rotor speed with unbalance (t=200..300 s)", 1.992, 1.99201, 0.005, "rel",
    lambda kind: mean(ROTOR(kind), "omega", 200.0, 300.0), "time average of omega over 200..300 s of the 300 s run",
    "speed oscillates around omega_m")
row("12.3", "mean motor torque k_T*i_a (t=200..300 s)", 199.2, 199.373, 0.005, "rel",
    lambda kind: mean(ROTOR(kind), "M_m", 200.0, 300.0), "time average of M_m over 200..300 s of the 300 s run")
row("12.3", "FFT of y1 (0..100 s) shows resonance near omega_0", 4, 4.02118, 0.03, "rel",
    lambda kind: _rotor_peaks(kind)[1],
    "higher of the two strongest peaks of bgc.analysis.power_spectrum of y1 over 0..100 s")
row("12.3", "FFT of y1 (0..100 s) shows excitation near omega_m", 1.992, 2.01059, 0.03, "rel",
    lambda kind: _rotor_peaks(kind)[0],
    "lower of the two strongest peaks of bgc.analysis.power_spectrum of y1 over 0..100 s")

# 12.4 electronic balance
BALANCE = Scenario("electronic_balance", 2.0, atol=1e-12, points=20001)
BALANCE_HEAVY = Scenario("electronic_balance", 2.0, (("m", 0.2),), atol=1e-12, points=20001)
BALANCE_OPEN = Scenario("electronic_balance", 2.0, (("A_amp", 0.0),), atol=1e-12, points=20001)
row("12.4", "E_s = R m g / T (eq 12.23)", 0.0981, 0.0981, 1e-06, "rel",
    lambda kind: steady(BALANCE, kind, t=2.0)("E_coil"),
    "coil voltage at the steady state of the compiled rhs (Newton from the run's state at 2 s)", "[V]")
row("12.4", "|y_s| = m g / k (eq 12.24)", 0.00033, 0.000327, 0.01, "rel",
    lambda kind: abs(BALANCE_OPEN(kind)["y"][-1]),
    "|y| at t = 2 s of a run without compensation (amplifier gain A_amp = 0)", "[m]; 0.000327 m")
row("12.4", "steady current m g / T", 0.0981, 0.0981, 1e-06, "rel", lambda kind: steady(BALANCE, kind, t=2.0)("i"),
    "coil current at the steady state of the compiled rhs (Newton from the run's state at 2 s)", "[A]")
row("12.4", "max sag of the pan after the load step", 0.0002, 0.000193038, 0.1, "rel",
    lambda kind: -float(BALANCE(kind)["y"].min()), "-min y over the run (load put on at 0.2 s)",
    "[m] chapter: 'lowered by about 0.2 mm'; computed 0.1930 mm at t=0.2150 s")
row("12.4", "current at t = 0.6 s", 0.0981, 0.0980726, 0.01, "rel", lambda kind: at(BALANCE(kind), "i", 0.6),
    "i at t = 0.6 s", "chapter: at about 0.6 s the current reaches 98.1 mA")
row("12.4", "current at t = 1.0 s (steady state)", 0.0981, 0.0981, 0.0001, "rel",
    lambda kind: at(BALANCE(kind), "i", 1.0), "i at t = 1.0 s")
row("12.4", "4x load: steady current 4 m g / T", 0.3924, 0.3924, 0.001, "rel",
    lambda kind: steady(BALANCE_HEAVY, kind, t=2.0)("i"),
    "coil current at the steady state of the compiled rhs, m = 0.2 kg (Newton from the run's state at 2 s)")


# 12.5 piezoelectric seismometer
def _seismometer_corner(kind: str) -> float:
    """The lower -3 dB frequency of |G(j omega)| normalised by the mid-band gain T R/(omega0^2 tau)."""
    from scipy.optimize import brentq

    from bgc.analysis import frequency_response

    compiled = backend("piezo_seismometer", kind)
    p = dict(zip(compiled.PARAMETER_NAMES, compiled.default_parameters(), strict=True))
    midband_db = 20 * math.log10(p["T"] * p["R"] / ((2 * math.pi * p["f0"]) ** 2 * p["tau"]))
    lin = linear_model("piezo_seismometer", kind, "a_g", "u_a")

    def below(omega: float) -> float:
        return float(frequency_response(lin, "a_g", "u_a", np.array([omega]))[0][0]) - midband_db + 10 * math.log10(2)

    return brentq(below, 0.01, 2.0, xtol=1e-12)


row("12.5", "omega_c: lower -3 dB corner of the normalised magnitude", 0.2, 0.2, 0.001, "rel", _seismometer_corner,
    "root of |G(j omega)|/(T R/(omega0^2 tau)) = 1/sqrt(2), G = u_a/a_g from the backend's Jacobian "
    "(bgc.analysis.frequency_response)",
    "[1/s] follows from the inferred tau = 5 s (consistency check, not independent)")

# 12.6 clutch
CLUTCH = Scenario("clutch", 10.0, rtol=1e-11, atol=1e-11, points=1001)


def _clutch_slip_rates(kind: str) -> tuple[float, float, float, float]:
    """omega1, omega2 and their rates at t = 0 (slip mode), from the compiled rhs and outputs."""
    compiled = backend("clutch", kind)
    p, modes = compiled.default_parameters(), compiled.initial_modes()
    x = compiled.x0(p)
    f = compiled.rhs(0.0, x, compiled.default_inputs(0.0, p), p, modes)
    w1, w2 = (output(compiled, 0.0, x, p, n, modes) for n in ("omega1", "omega2"))
    r1, r2 = (output(compiled, 0.0, x + f, p, n, modes) - w for n, w in (("omega1", w1), ("omega2", w2)))
    return w1, w2, r1, r2


def _clutch_t1(kind: str) -> float:
    w1, w2, r1, r2 = _clutch_slip_rates(kind)
    return (w1 - w2) / (r2 - r1)


def _clutch_event(kind: str):
    return events_fired(CLUTCH(kind))[0]


row("12.6", "t1 (engagement time)", 7.143, 7.14286, 0.0001, "rel", _clutch_t1,
    "(omega1(0) - omega2(0))/(omega2' - omega1') with the slip-mode rates of the compiled rhs",
    "(w10-w20)/((MR-M2)/J2-(M1-MR)/J1)")
row("12.6", "common angular velocity at t1", 271.43, 271.429, 0.0001, "rel",
    lambda kind: CLUTCH(kind).at("omega1", _clutch_event(kind).t), "omega1 just after the engagement event")
row("12.6", "domega/dt after t1 (eq 12.38)", 33.3, 33.3333, 0.002, "rel",
    lambda kind: at(CLUTCH(kind), "omega1", 10.0) - at(CLUTCH(kind), "omega1", 9.0), "slope of omega1 over 9..10 s")
row("12.6", "sticking moment M (eq 12.40)", 166.7, 166.667, 0.0005, "rel", lambda kind: CLUTCH(kind)["M"][-1],
    "constraint moment M of the effort sink at t = 10 s (mode b = 0)")
row("12.6", "event time located by solver", 7.143, 7.14286, 0.0001, "rel", lambda kind: _clutch_event(kind).t,
    "time of the fired event in the run's event log")
row("12.6", "omega at t=10 s", 366.667, 366.667, 0.0001, "rel", lambda kind: CLUTCH(kind)["omega1"][-1],
    "omega1 at t = 10 s", "analytic continuation with 100/3 rad/s^2")

# 12.7 quarter vehicle
VEHICLE = Scenario("quarter_vehicle", 5.0, method="DOP853", atol=1e-12, points=5001)


def _vehicle_stuck(result: SimResult) -> list:
    """The fired events that make the strut stick (mode b -> 1)."""
    return [e for e in events_fired(result) if e.modes[0] == 1.0]


def _vehicle_frequency(kind: str) -> float:
    result = VEHICLE(kind)
    inside = (result.t >= 2.0) & (result.t <= 5.0)
    t, x = result.t[inside], result["x1_wheel"][inside]
    d = x - x.mean()
    up = np.nonzero((d[:-1] < 0) & (d[1:] >= 0))[0]
    crossings = t[up] - d[up] * (t[up + 1] - t[up]) / (d[up + 1] - d[up])
    return (len(crossings) - 1) / (crossings[-1] - crossings[0])


def _vehicle_stuck_frequency(kind: str) -> float:
    compiled = backend("quarter_vehicle", kind)
    p = compiled.default_parameters()
    x, u = compiled.x0(p), compiled.default_inputs(1.0, p)
    modes = np.array(compiled.initial_modes(), dtype=float)  # b = 1 (then the held branch of the friction)
    modes[compiled.MODE_NAMES.index("b")] = 1.0
    eigenvalues = np.linalg.eigvals(compiled.jacobian(1.0, x, u, p, modes))
    return float(np.abs(eigenvalues).max() / (2 * math.pi))


row("12.7", "time after which the strut stays stuck", 1.43, 1.43191, 0.02, "abs",
    lambda kind: _vehicle_stuck(VEHICLE(kind))[-1].t, "time of the last stick event (b -> 1) of the 5 s run",
    "[s] chapter: slipping 'until about 1.43 s'")
row("12.7", "number of short stick intervals before final sticking", 2, 2, 0, "abs",
    lambda kind: len(_vehicle_stuck(VEHICLE(kind))) - 1, "stick events of the 5 s run, less the final one")
row("12.7", "first breakaway 'immediately after the start'", 0, 0.00107366, 0.01, "abs",
    lambda kind: next(e.t for e in events_fired(VEHICLE(kind)) if e.modes[0] == 0.0),
    "time of the first slip event (b -> 0) of the 5 s run", "[s]")
row("12.7", "stuck-mode natural frequency sqrt(k_w/(m_w+m_c))/(2 pi)", 3, 3.01594, 0.02, "rel",
    _vehicle_stuck_frequency, "largest |eigenvalue|/(2 pi) of the backend's Jacobian in the stick mode b = 1",
    "[Hz] chapter: 'about 3 Hz'")
row("12.7", "simulated oscillation frequency of x1 for t in 2..5 s", 3, 3.01591, 0.02, "rel", _vehicle_frequency,
    "upward zero crossings of x1 - mean over 2..5 s of the 5 s run", "[Hz]")

# 12.8 buck converter
def _buck(r_on: float) -> Scenario:
    return Scenario("buck_converter", 0.1, (("R_on", r_on),), method="RK45", atol=1e-12, points=40001)


def _cycle(scenario: Scenario, name: str):
    from bgc.analysis import cycle_summary

    return lambda kind: cycle_summary(scenario(kind), name, 1e-3)


T_ON, T_OFF = 0.7e-3, 0.3e-3
for r_on, u_mean, i_mean, i_min, i_max, tol_mean, tol_range in ((0.0, 70, 1.4, 1.18846, 1.61142, 0.001, 0.005),
                                                               (0.1, 69.8603, 1.39721, 1.18564, 1.60859, 0.005, 0.005)):
    buck, tag = _buck(r_on), f"[R_on={r_on:g}]"
    i_L, u_C = _cycle(buck, "i_L"), _cycle(buck, "u_C")
    last = "over the last period (99..100 ms) of a 100-period run, R_on = " + f"{r_on:g}"
    row("12.8", f"{tag} mean u_C (eq 12.48)", 70, u_mean, tol_mean, "rel", lambda kind, u_C=u_C: u_C(kind).mean,
        f"mean of u_C {last}", "[V]" + (" (R_on=0.1 lowers the mean slightly; formulas neglect R_on)" if r_on else ""))
    row("12.8", f"{tag} mean i_L (eq 12.49)", 1.4, i_mean, tol_mean, "rel", lambda kind, i_L=i_L: i_L(kind).mean,
        f"mean of i_L {last}", "[A]")
    row("12.8", f"{tag} mean slope of i_L, switch on (eq 12.51)", 600, 604.224, 0.01, "rel",
        lambda kind, i_L=i_L: i_L(kind).ripple / T_ON, f"(max - min)/(alpha T) of i_L {last}", "[A/s]")
    row("12.8", f"{tag} mean slope of i_L, switch off (eq 12.52)", -1400, -1409.86, 0.01, "rel",
        lambda kind, i_L=i_L: -i_L(kind).ripple / T_OFF, f"-(max - min)/((1 - alpha) T) of i_L {last}", "[A/s]")
    row("12.8", f"{tag} ripple amplitude Delta I/2 of i_L (eq 12.53 -> 0.21 A)", 0.21, 0.211478, 0.01, "rel",
        lambda kind, i_L=i_L: i_L(kind).ripple / 2, f"(max - min)/2 of i_L {last}",
        "[A] peak-to-peak Delta I = 0.42296 A")
    row("12.8", f"{tag} i_L range min (1.19 A)", 1.19, i_min, tol_range, "rel",
        lambda kind, i_L=i_L: i_L(kind).minimum, f"min of i_L {last}", "[A]")
    row("12.8", f"{tag} i_L range max (1.61 A)", 1.61, i_max, tol_range, "rel",
        lambda kind, i_L=i_L: i_L(kind).maximum, f"max of i_L {last}", "[A]")
    row("12.8", f"{tag} peak-to-peak ripple Delta V of u_C (eq 12.54 -> 1.05 V)", 1.05, 1.0588, 0.05, "rel",
        lambda kind, u_C=u_C: u_C(kind).ripple, f"max - min of u_C {last}",
        "[V] amplitude Delta V/2 = 0.5294 V ('about 0.5 V')")
row("12.8", "switched simulation (R_on=0.1) after 100 periods vs exact periodic i_L", 1.18564, 1.18564, 1e-05, "rel",
    lambda kind: _buck(0.1)(kind)["i_L"][-1], "i_L at t = 100 ms (start of a period), R_on = 0.1")
row("12.8", "switched simulation (R_on=0.1) after 100 periods vs exact periodic u_C", 70.1121, 70.1121, 1e-06, "rel",
    lambda kind: _buck(0.1)(kind)["u_C"][-1], "u_C at t = 100 ms (start of a period), R_on = 0.1")

# 12.9 manipulator (only its parameters and the outputs omega1, omega2, Theta2 are used)
ARM = Scenario("manipulator", 300.0, atol=1e-12, points=3001)
row("12.9", "omega1 steady state tau1/R1 (eq 12.69)", 0.66, 0.666667, 0.011, "rel",
    lambda kind: steady(ARM, kind, skip=("theta1",))("omega1"),
    "steady state of the compiled rhs (Newton from the state at 300 s, Theta1 held)",
    "chapter writes 1.0/1.5 = 0.66; exact value 0.6667")
row("12.9", "Theta2 steady state, root of eq 12.70", -0.0999574, -0.0999574, 1e-06, "rel",
    lambda kind: steady(ARM, kind, skip=("theta1",))("Theta2"),
    "steady state of the compiled rhs (Newton from the state at 300 s, Theta1 held)", "[rad]")
row("12.9", "simulated omega1 at t = 300 s", 0.66, 0.666667, 0.011, "rel", lambda kind: ARM(kind)["omega1"][-1],
    "omega1 at t = 300 s, from rest", "-> 2/3")
row("12.9", "simulated Theta2 at t = 300 s", -0.0999574, -0.0999574, 1e-05, "rel",
    lambda kind: ARM(kind)["Theta2"][-1], "Theta2 at t = 300 s, from rest")
row("12.9", "simulated omega2 at t = 300 s (-> 0)", 0, 2.42063e-15, 1e-06, "abs", lambda kind: ARM(kind)["omega2"][-1],
    "omega2 at t = 300 s, from rest")

# 12.10 three tank system
TANKS = Scenario("three_tank", 2000.0, (("scenario", 0),))
TANKS_STEP = Scenario("three_tank", 1000.0, (("scenario", 1),))
TANKS_RAMP = Scenario("three_tank", 1000.0, (("scenario", 2),))
UNUSED_CONTROL = ("controller.xi", "controller.z", "pump_lag.y")
for level, chapter, equations in (("h1", 15.29, 15.2905), ("h2", 10.19, 10.1937), ("h3", 5.097, 5.09684)):
    row("12.10", f"{level} steady (eq 12.75)", chapter, equations, 0.0005, "rel",
        lambda kind, level=level: steady(TANKS, kind, t=2000.0, skip=UNUSED_CONTROL)(level),
        "steady state of the compiled rhs (Newton from the state at 2000 s, unused controller held), scenario 0",
        "[m]")
for level, chapter, equations in (("h1", 15.29, 15.2905), ("h2", 10.19, 10.1937), ("h3", 5.097, 5.09684)):
    row("12.10", f"simulated {level} at t=2000 s (uncontrolled, Q_s=1 from empty)", chapter, equations, 0.001, "rel",
        lambda kind, level=level: TANKS(kind)[level][-1], f"{level} at t = 2000 s, scenario 0")
row("12.10", "Q30 for h3 = 1 m (eq 12.77)", 0.4429, 0.442945, 0.0002, "rel",
    lambda kind: steady(TANKS_STEP, kind, t=1000.0)("Q30"),
    "Q30 at the steady state of the compiled rhs with PID control to h3 = 1 m (Newton from the state at 1000 s, "
    "scenario 1)", "[m^3/s] analytic")
for scenario, tag in ((TANKS_STEP, "step set point 1 m"), (TANKS_RAMP, "set point ramp 0->1 m in 10 s")):
    which = f"at t = 1000 s, scenario {dict(scenario.params)['scenario']}"
    row("12.10", f"[{tag}] simulated Q_s at t=1000 s", 0.4429, 0.442945, 0.0002, "rel",
        lambda kind, s=scenario: s(kind)["Q_s"][-1], f"Q_s {which}", "[m^3/s]")
    row("12.10", f"[{tag}] simulated Q30 at t=1000 s", 0.4429, 0.442945, 0.0002, "rel",
        lambda kind, s=scenario: s(kind)["Q30"][-1], f"Q30 {which}")
    row("12.10", f"[{tag}] h2 = 2 h3 in steady state (eq 12.73a)", 2, 2, 0.001, "rel",
        lambda kind, s=scenario: s(kind)["h2"][-1] / s(kind)["h3"][-1], f"h2/h3 {which}")
    row("12.10", f"[{tag}] h1 = 3 h3 in steady state (eq 12.73b)", 3, 3, 0.001, "rel",
        lambda kind, s=scenario: s(kind)["h1"][-1] / s(kind)["h3"][-1], f"h1/h3 {which}")

# 12.11 two-tank FDI
FAULTLESS, LEAKAGE, BLOCKAGE = (Scenario("two_tank_fdi", 100.0, (("scenario", s),), atol=1e-12, points=10001)
                                for s in (0, 1, 2))


def _extreme(scenario: Scenario, expression: Callable[[SimResult], np.ndarray], t0: float = 0.0,
             t1: float = math.inf) -> Callable[[str], float]:
    """max |expression| over t0 <= t < t1 of the scenario's run."""
    def value(kind: str) -> float:
        result = scenario(kind)
        inside = (result.t >= t0) & (result.t < t1)
        return float(np.abs(expression(result)[inside]).max())
    return value


def _in_fault(scenario: Scenario, name: str) -> Callable[[str], float]:
    """The sample of ``name`` inside the fault window 50 <= t < 60 s farthest from the chapter's value Q_l."""
    def value(kind: str) -> float:
        samples = window(scenario(kind), name, 50.0, 60.0 - 1e-9)
        return float(samples[np.argmax(np.abs(samples - 1e-3))])
    return value


def _nonzero_in_fault(scenario: Scenario, name: str) -> Callable[[str], float]:
    """1 if |name| > 1e-6 m^3/s throughout 50 < t < 60 s (the faultless residuals stay below 1e-15)."""
    return lambda kind: float(np.abs(window(scenario(kind), name, 50.0 + 1e-9, 60.0 - 1e-9)).min() > 1e-6)


row("12.11", "faultless: max |f1|", 0, 4.33681e-19, 1e-12, "abs", _extreme(FAULTLESS, lambda r: r["f1"]),
    "max |f1| over the 100 s run, scenario 0")
row("12.11", "faultless: max |f2|", 0, 2.1684e-19, 1e-12, "abs", _extreme(FAULTLESS, lambda r: r["f2"]),
    "max |f2| over the 100 s run, scenario 0")
row("12.11", "leakage: f1 = Q_l inside 50..60 s (fault signature: f1 affected)", 0.001, 0.001, 1e-09, "rel",
    _in_fault(LEAKAGE, "f1"), "the sample of f1 in 50 <= t < 60 s farthest from Q_l, scenario 1")
row("12.11", "leakage: f1 returns to 0 abruptly at t = 60 s", 0, 1.0842e-19, 1e-12, "abs",
    _extreme(LEAKAGE, lambda r: r["f1"], 60.0), "max |f1| for t >= 60 s, scenario 1")
row("12.11", "leakage: f2 unaffected (max |f2|)", 0, 2.1684e-19, 1e-12, "abs", _extreme(LEAKAGE, lambda r: r["f2"]),
    "max |f2| over the 100 s run, scenario 1")
row("12.11", "blockage: f1 non-zero inside 50..60 s (fault signature: f1 affected)", 1, 1, 0, "abs",
    _nonzero_in_fault(BLOCKAGE, "f1"), "1 if |f1| > 1e-6 throughout 50 < t < 60 s, scenario 2")
row("12.11", "blockage: f2 non-zero inside 50..60 s (fault signature: f2 affected)", 1, 1, 0, "abs",
    _nonzero_in_fault(BLOCKAGE, "f2"), "1 if |f2| > 1e-6 throughout 50 < t < 60 s, scenario 2")
row("12.11", "blockage: f1 = -f2 (only valve 1 changes)", 0, 6.50521e-19, 1e-12, "abs",
    _extreme(BLOCKAGE, lambda r: r["f1"] + r["f2"]), "max |f1 + f2| over the 100 s run, scenario 2")
row("12.11", "blockage: tank 1 pressure at 60 s higher than faultless", 1, 1, 0, "abs",
    lambda kind: float(at(BLOCKAGE(kind), "tp1", 60.0) > at(FAULTLESS(kind), "tp1", 60.0)),
    "1 if tp1 at 60 s of scenario 2 exceeds tp1 at 60 s of the faultless scenario 0 (within one run the residual "
    "sinks make the faultless model's p1 follow tp1)")
row("12.11", "blockage: tank 2 pressure at 60 s lower than faultless", 1, 1, 0, "abs",
    lambda kind: float(at(BLOCKAGE(kind), "tp2", 60.0) < at(FAULTLESS(kind), "tp2", 60.0)),
    "1 if tp2 at 60 s of scenario 2 is below tp2 at 60 s of the faultless scenario 0")

# 12.12 heated stirred tank
TANK = Scenario("heated_tank", 3000.0, points=3001)
row("12.12", "H(0) = c_p rho A h(0) T(0) (Table 12.16)", 2.88e+06, 2.88e+06, 1e-09, "rel",
    lambda kind: TANK(kind)["H"][0], "output H at t = 0")
row("12.12", "steady h for m_i = 4.8 kg/s (eq 12.87)", 0.865, 0.865527, 0.001, "rel",
    lambda kind: steady(TANK, kind, t=3000.0)("h"),
    "steady state of the compiled rhs after the step (Newton from the state at 3000 s)", "[m] = 0.86553")
row("12.12", "steady T for m_i = 4.8 kg/s (eq 12.89)", 61.66, 61.6667, 0.0002, "rel",
    lambda kind: steady(TANK, kind, t=3000.0)("T"),
    "steady state of the compiled rhs after the step (Newton from the state at 3000 s)",
    "[C] = 61.6667 (61.67 rounded)")
row("12.12", "simulated h(t=3000 s)", 0.865, 0.864177, 0.002, "rel", lambda kind: TANK(kind)["h"][-1],
    "h at t = 3000 s (inlet step 4 -> 4.8 kg/s at 1500 s)", "[m] not fully settled at 3000 s")
row("12.12", "simulated T(t=3000 s)", 61.66, 61.6668, 0.001, "rel", lambda kind: TANK(kind)["T"][-1],
    "T at t = 3000 s", "[C]")

# 12.13 heat exchanger
EXCHANGER = Scenario("heat_exchanger", 10000.0, (("controlled", 0),), points=10001)
EXCHANGER_PID = Scenario("heat_exchanger", 12000.0, (("controlled", 1),), points=12001)
CONTROL_STATES = ("controller.xi", "controller.z", "valve_lag.y")


def _exchanger_steady(kind: str, mdot_w: float = 0.1382) -> Callable[[str], float]:
    return steady(EXCHANGER, kind, seed="x0", skip=CONTROL_STATES, mdot_w0=mdot_w)


def _energy_balance_flow(kind: str) -> float:
    """mdot_w making the oil's and the water's enthalpy rates cancel at (T_oil, T_w) = (33.8, 43.0) C, x0."""
    compiled = backend("heat_exchanger", kind)
    streams = [list(compiled.STATE_NAMES).index(n) for n in ("water.store.q", "oil.store.q")]

    def total(mdot_w: float) -> float:
        p = EXCHANGER.parameters(kind, mdot_w0=mdot_w)
        x, u = compiled.x0(p), compiled.default_inputs(0.0, p)
        return float(compiled.rhs(0.0, x, u, p, compiled.initial_modes())[streams].sum())

    return -total(0.0) / (total(1.0) - total(0.0))  # affine in mdot_w


def _flow_for_33_6(kind: str) -> float:
    from scipy.optimize import brentq

    return brentq(lambda mdot_w: _exchanger_steady(kind, mdot_w)("T_oil") - 33.6, 0.12, 0.16, xtol=1e-12)


row("12.13", "steady T_oil outlet for mdot_w = 0.1382 kg/s", 33.8, 33.6333, 0.1, "abs",
    lambda kind: _exchanger_steady(kind)("T_oil"),
    "steady state of the compiled rhs (Newton from x0, controller held), uncontrolled, before the steps",
    "chapter value inconsistent with its equations; test the equations' value. [C] NOT reproduced: LMTD steady "
    "state gives 33.63 C; the chapter's pair (33.8, 43.0) satisfies the stream energy balance but not kA*LMTD "
    "(0.5% apart)", reference="equations")
row("12.13", "steady T_w outlet for mdot_w = 0.1382 kg/s", 43, 43.0656, 0.1, "abs",
    lambda kind: _exchanger_steady(kind)("T_w"),
    "steady state of the compiled rhs (Newton from x0, controller held), uncontrolled, before the steps", "[C]")
row("12.13", "mdot_w from the energy balance with T_oil=33.8, T_w=43.0", 0.1382, 0.138207, 0.002, "rel",
    _energy_balance_flow, "mdot_w0 for which the compiled enthalpy rates of oil and water cancel at x0 = (33.8, 43.0)")
row("12.13", "mdot_w needed for T_oil = 33.6 C", 0.1385, 0.13877, 0.01, "rel", _flow_for_33_6,
    "root in mdot_w0 of steady T_oil - 33.6 (Newton steady states of the compiled rhs)",
    "chapter: 0.1385 kg/s (uI0 = 27.7 x 0.005) maintains 33.6 C")
row("12.13", "uncontrolled: T_oil rises after the oil-flow step", 1, 1, 0, "abs",
    lambda kind: float(at(EXCHANGER(kind), "T_oil", 4999.0) > at(EXCHANGER(kind), "T_oil", 999.0)),
    "1 if T_oil(4999 s) > T_oil(999 s), uncontrolled run (oil flow +10 % at 1000 s)")
row("12.13", "uncontrolled: T_w rises after the oil-flow step", 1, 1, 0, "abs",
    lambda kind: float(at(EXCHANGER(kind), "T_w", 4999.0) > at(EXCHANGER(kind), "T_w", 999.0)),
    "1 if T_w(4999 s) > T_w(999 s), uncontrolled run")
for t, event in ((3999.0, "set point 33.6->33.0"), (7999.0, "oil flow +10%"), (12000.0, "oil inlet +5 C")):
    row("12.13", f"controlled: T_oil returns to set point 33.0 (after {event}, t={t:g})", 33, {
        3999.0: 32.9996, 7999.0: 32.9997, 12000.0: 33.0001}[t], 0.02, "abs",
        lambda kind, t=t: at(EXCHANGER_PID(kind), "T_oil", t), f"T_oil at t = {t:g} s of the controlled run", "[C]")


# ---- evaluation and the results table ---------------------------------------------------------------


@dataclass(frozen=True)
class Outcome:
    check: Check
    values: dict[str, float]  # backend -> bgc's value (nan if it could not be computed)
    problems: dict[str, str]  # backend -> why there is no value
    reason_verified: dict[str, bool]  # backend -> the documented reason holds (not-reproduced rows)

    def status(self, kind: str) -> str:
        if self.check.not_reproduced:
            return "not reproduced" if self.reason_verified[kind] else "FAIL: reason no longer holds"
        return "pass" if self.check.passes(self.values[kind]) else "FAIL"

    @property
    def result(self) -> str:
        statuses = {self.status(kind) for kind in self.values}
        return statuses.pop() if len(statuses) == 1 else " / ".join(self.status(kind) for kind in self.values)


def evaluate(check_: Check, kind: str) -> tuple[float, str]:
    """bgc's value for one row and backend, and the problem if there is none."""
    try:
        return float(check_.value(kind)), ""
    except (SimulationError, IndexError, ValueError, ArithmeticError) as error:
        return math.nan, f"{type(error).__name__}: {error}"


def outcome(check_: Check, kinds: Sequence[str] = BACKENDS) -> Outcome:
    values, problems, verified = {}, {}, {}
    for kind in kinds:
        values[kind], problems[kind] = evaluate(check_, kind)
        verified[kind] = bool(check_.reason_holds(kind)) if check_.reason_holds else False
    return Outcome(check_, values, problems, verified)


def _number(value: float, digits: int = 6) -> str:
    if not np.isfinite(value):
        return "-"
    if value == 0 or (1e-4 <= abs(value) < 1e6):
        return f"{value:.{digits}g}"
    return f"{value:.{digits - 1}e}"


def _value(check_: Check, value: float) -> str:
    """Six significant digits; below the tolerance's resolution (abs rows: tol/1000) the bound only."""
    if not np.isfinite(value):
        return "-"
    if check_.kind == "abs" and check_.tolerance == 0:
        return f"{value:g}"
    floor = check_.tolerance * 1e-3 if check_.kind == "abs" else 0.0
    return f"< {floor:.0e}" if 0 < abs(value) < floor else _number(value)


def _error(check_: Check, value: float) -> str:
    if not np.isfinite(value):
        return "-"
    error = check_.error(value)
    if check_.kind == "abs" and check_.tolerance == 0:
        return f"{error:g}"
    floor = 1e-9 if check_.kind == "rel" else max(check_.tolerance * 1e-3, 1e-15)
    return f"< {floor:.0e}" if error < floor else f"{error:.1e}"


def _tolerance(check_: Check) -> str:
    return f"{check_.tolerance:g} {check_.kind}"


def _cell(text: str) -> str:
    return text.replace("|", "\\|").replace("\n", " ")


HEADER = """# The seed chapter's numbers, reproduced by bgc

Generated by `make chapter` (`python -m tools.chapter --out docs/chapter-results.md`, from `tools/chapter.py`); do
not edit: `tests/test_chapter.py` checks that this file equals a fresh generation.

Every number of `../shared/CASES.md` (Borutzky, *Bond Graph Methodology*, ch. 12), computed by bgc's compiled
models from `generated/`: the generated Python module (**bgc (Python)**) and its C twin through ctypes
(**bgc (C)**), each stepped by scipy from `bgc.simulate` (each scenario once per backend), and the C twin
running whole simulations in its runtime (**bgc (C runtime)**, `method="native"`), or a steady state of the
compiled right-hand side (Newton with its analytic Jacobian), its Jacobian, a transfer function or a spectrum;
the note says how.  The **error** (relative or absolute, as the tolerance) is taken against the chapter's
value, except where CASES.md finds that value inconsistent with the chapter's own equations: then against the
equations' value (the note says so).  *not reproduced* marks a row bgc cannot compute, with the reason, which
the check verifies instead.
"""


def render(kinds: Sequence[str] = BACKENDS) -> str:
    lines = [HEADER]
    total, passed, missing = 0, 0, 0
    for section, case in CASES.items():
        rows, reasons = [outcome(c, kinds) for c in CHECKS if c.section == section], []
        lines += ["", f"## {case.label}", "",
                  "| quantity | chapter | equations give | " + " | ".join(f"bgc ({_name(k)})" for k in kinds)
                  + " | error | tolerance | result | note |",
                  "|---|---|---|" + "---|" * len(kinds) + "---|---|---|---|"]
        for o in rows:
            c = o.check
            values = ["not reproduced" if c.not_reproduced and not np.isfinite(o.values[k]) else _value(c, o.values[k])
                      for k in kinds]
            errors = " / ".join(_error(c, o.values[k]) for k in kinds)
            if c.not_reproduced and c.not_reproduced not in reasons:
                reasons.append(c.not_reproduced)
            mark = reasons.index(c.not_reproduced) + 1 if c.not_reproduced else 0
            note = (f"**not reproduced** ({c.not_reproduced.split(':')[0]}, see [{mark}] below). " if mark else "")
            if c.reference == "equations":
                note += f"**Compared with the equations' value {_number(c.equations)}, not the chapter's.** "
            note += f"bgc: {c.how}." + (f" CASES: {c.note}" if c.note else "")
            lines.append("| " + " | ".join(_cell(s) for s in (
                c.quantity, _number(c.chapter), _number(c.equations), *values, errors, _tolerance(c), o.result,
                note)) + " |")
            total += 1
            passed += o.result == "pass"
            missing += o.result == "not reproduced"
        lines += [f"\n[{k}] Not reproduced: {reason}." for k, reason in enumerate(reasons, 1)]
    lines += ["", f"Summary: {total} checks, {passed} pass, {missing} not reproduced (reason verified), "
              f"{total - passed - missing} fail.", ""]
    return "\n".join(lines)


def _name(kind: str) -> str:
    return {"python": "Python", "c": "C", "native": "C runtime"}[kind]


README_BEGIN = "<!-- chapter-summary: generated by make chapter from docs/chapter-results.md -->"
README_END = "<!-- end of chapter-summary -->"


def summary(results: str) -> str:
    """The README's per-case summary of a rendered results table: checks, how many pass, and the
    link to the model's causal bond graph drawn by ``make figures``."""
    lines = ["| case | checks | pass (Python, C, C runtime) | bond graph |", "|---|---|---|---|"]
    title, counts = None, [0, 0]

    def flush():
        if title is not None:
            lines.append(f"| {title} | {counts[0]} | {counts[1]} | {_bond_graph_link(title)} |")

    for line in results.splitlines():
        if line.startswith("## "):
            flush()
            title, counts = line[3:], [0, 0]
        elif title is not None and line.startswith("| ") and not line.startswith(("| quantity", "|---")):
            counts[0] += 1
            counts[1] += line.rstrip().split(" | ")[-2] == "pass"
    flush()
    return "\n".join(lines)


def _bond_graph_link(title: str) -> str:
    """A link to the drawing of the model a case title names ('... (models/clutch.bg)')."""
    from tools.figures import BOND_GRAPHS, bond_graph_path

    found = re.search(r"\(models/(\w+)\.bg\)", title)
    if found is None or found.group(1) not in BOND_GRAPHS:
        return ""
    model = found.group(1)
    return f"[{model}]({bond_graph_path(model).as_posix()})"


def update_readme(readme: str, results: str) -> str:
    """``readme`` with the text between the summary markers replaced by ``summary(results)``."""
    head, _, rest = readme.partition(README_BEGIN)
    _, _, tail = rest.partition(README_END)
    return f"{head}{README_BEGIN}\n{summary(results)}\n{README_END}{tail}"


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m tools.chapter", description=__doc__.splitlines()[0])
    parser.add_argument("--out", help="write the markdown table to this file (default: standard output)")
    parser.add_argument("--readme", help="also rewrite the per-case summary between the markers of this file")
    args = parser.parse_args(argv)
    text = render()
    if args.out:
        Path(args.out).parent.mkdir(parents=True, exist_ok=True)
        Path(args.out).write_text(text, encoding="utf-8")
    else:
        sys.stdout.write(text)
    if args.readme:
        readme = Path(args.readme)
        readme.write_text(update_readme(readme.read_text(encoding="utf-8"), text), encoding="utf-8")
    return 0 if "| FAIL" not in text else 1


if __name__ == "__main__":
    sys.exit(main())
