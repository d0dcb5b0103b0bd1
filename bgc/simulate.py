"""Hybrid simulation of a compiled model: continuous integration between events.

The model is anything with the interface of a generated module (or its C twin from
``bgc.build``), seen through ``Simulatable``.  Between discontinuities the right-hand side is
integrated by ``scipy.integrate.solve_ivp``; time events (steps, pulse edges, PWM edges) end an
integration segment exactly at their instant instead of being smeared by step-size control; state
events are located by the solver's root finding on the model's event functions, their guard is
tested and their actions (mode changes, re-initialisations) applied, and integration restarts
from the event with the new modes -- the scheme of LSODAR in the seed chapter.  Many events in a
vanishing interval (chattering) stop the run with an error instead of hanging it.
"""

from __future__ import annotations

import csv
import math
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field

import numpy as np
from scipy.integrate import solve_ivp

from .diagnostics import BgcError, Diagnostic

__all__ = ["Simulatable", "SimResult", "EventRecord", "simulate", "SimulationError", "from_backend", "instants"]


class SimulationError(BgcError):
    """The simulation cannot go on (chattering, solver failure); a user-facing message."""

    def __init__(self, message: str):
        super().__init__([Diagnostic(message, None)])


@dataclass(frozen=True)
class Simulatable:
    """What the simulator needs of a compiled model, as plain callables and names."""

    state_names: tuple[str, ...]
    output_names: tuple[str, ...]
    mode_names: tuple[str, ...]
    parameter_names: tuple[str, ...]
    default_parameters: Callable[[], np.ndarray]
    initial_modes: Callable[[], np.ndarray]
    x0: Callable[[np.ndarray], np.ndarray]
    rhs: Callable[[float, np.ndarray, np.ndarray, np.ndarray], np.ndarray]
    outputs: Callable[[float, np.ndarray, np.ndarray, np.ndarray], np.ndarray]
    jacobian: Callable | None
    events: Callable[[float, np.ndarray, np.ndarray, np.ndarray], np.ndarray]
    event_directions: tuple[int, ...]
    apply_event: Callable  # (k, t, x, p, modes) -> (x, modes, fired)
    time_events: Callable[[np.ndarray, float, float], list[float]]  # (p, t0, t_end) -> instants
    event_names: tuple[str, ...] = ()


@dataclass(frozen=True)
class EventRecord:
    t: float
    index: int
    name: str
    fired: bool  # False when the guard was false: the crossing changed nothing
    modes: tuple[float, ...]


@dataclass
class SimResult:
    """Time, states and outputs at the reported instants; the mode history and event log."""

    t: np.ndarray
    x: np.ndarray  # (len(t), n_states)
    y: np.ndarray  # (len(t), n_outputs)
    modes: np.ndarray  # (len(t), n_modes)
    state_names: tuple[str, ...]
    output_names: tuple[str, ...]
    mode_names: tuple[str, ...]
    events: list[EventRecord] = field(default_factory=list)

    @property
    def names(self) -> tuple[str, ...]:
        return ("t",) + self.state_names + self.output_names + self.mode_names

    def __getitem__(self, name: str) -> np.ndarray:
        """A column by name: ``'t'``, a state, an output or a mode."""
        if name == "t":
            return self.t
        for names, data in ((self.state_names, self.x), (self.output_names, self.y), (self.mode_names, self.modes)):
            if name in names:
                return data[:, names.index(name)]
        raise KeyError(f"no variable '{name}'; have {', '.join(self.names)}")

    def at(self, name: str, time: float) -> float:
        """The value of ``name`` at the reported instant closest to ``time`` (last one on ties)."""
        index = int(np.searchsorted(self.t, time, side="right")) - 1
        return float(self[name][max(index, 0)])

    def to_records(self) -> np.ndarray:
        columns = [self[n] for n in self.names]
        dtype = [(n, "f8") for n in self.names]
        return np.rec.fromarrays(columns, dtype=dtype)

    def to_csv(self, path: str, variables: Sequence[str] | None = None) -> None:
        names = ["t"] + list(variables or self.names[1:])
        with open(path, "w", newline="", encoding="utf-8") as handle:
            writer = csv.writer(handle)
            writer.writerow(names)
            for row in zip(*(self[n] for n in names), strict=True):
                writer.writerow([repr(float(v)) for v in row])


def instants(static: np.ndarray, periodic: np.ndarray, t0: float, t1: float) -> list[float]:
    """Time events in (t0, t1]: the static instants and every offset + k * period."""
    found = {float(v) for v in np.atleast_1d(static) if t0 < v <= t1}
    for period, offset in np.asarray(periodic, dtype=float).reshape(-1, 2):
        if period <= 0:
            continue
        first, last = math.ceil((t0 - offset) / period), math.floor((t1 - offset) / period)
        found.update(offset + k * period for k in range(first, last + 1) if t0 < offset + k * period <= t1)
    return sorted(found)


def from_backend(model) -> Simulatable:
    """The simulator's view of a generated Python module or a ``bgc.build.CModel``."""

    def apply(k, t, x, p, modes):
        fired = bool(model.guards(t, x, p, modes)[k]) if len(model.EVENT_DIRECTIONS) else False
        new_x, new_modes = model.apply_event(k, t, x, p, modes)
        return new_x, new_modes, fired

    return Simulatable(
        state_names=tuple(model.STATE_NAMES), output_names=tuple(model.OUTPUT_NAMES),
        mode_names=tuple(model.MODE_NAMES), parameter_names=tuple(model.PARAMETER_NAMES),
        default_parameters=model.default_parameters, initial_modes=model.initial_modes, x0=model.x0,
        rhs=model.rhs, outputs=model.outputs, jacobian=model.jacobian if model.JACOBIAN_IS_ANALYTIC else None,
        events=model.events, event_directions=tuple(int(d) for d in model.EVENT_DIRECTIONS), apply_event=apply,
        time_events=lambda p, t0, t1: instants(model.time_events(p), model.periodic_events(p), t0, t1),
        event_names=tuple(model.EVENT_DESCRIPTIONS))


# ---- the simulation loop --------------------------------------------------------------------

CHATTER_EVENTS = 10  # more events than this within CHATTER_WINDOW * (t_end - t_start) is chattering
CHATTER_WINDOW = 1e-6


@dataclass
class _Run:
    model: Simulatable
    p: np.ndarray
    modes: np.ndarray
    t_end: float
    grid: np.ndarray
    options: dict
    times: list = field(default_factory=list)
    states: list = field(default_factory=list)
    mode_rows: list = field(default_factory=list)
    log: list = field(default_factory=list)

    def record(self, t: np.ndarray, x: np.ndarray) -> None:
        for k, tk in enumerate(np.atleast_1d(t)):
            self.times.append(float(tk))
            self.states.append(np.array(x[:, k] if x.ndim == 2 else x, dtype=float))
            self.mode_rows.append(self.modes.copy())


def simulate(model: Simulatable, t_end: float, *, t_start: float = 0.0,
             parameters: Mapping[str, float] | None = None, x0: Sequence[float] | None = None,
             method: str = "LSODA", rtol: float = 1e-8, atol: float = 1e-10, max_step: float = math.inf,
             points: int = 1001, progress: Callable[[float], None] | None = None) -> SimResult:
    """Integrate ``model`` from ``t_start`` to ``t_end`` through its events.

    ``parameters`` overrides defaults by name; ``points`` evenly spaced instants are reported,
    plus every event instant (before and after its actions)."""
    p = _parameters(model, parameters)
    x = np.array(model.x0(p) if x0 is None else x0, dtype=float)
    run = _Run(model, p, np.array(model.initial_modes(), dtype=float), t_end,
               np.linspace(t_start, t_end, max(points, 2)),
               dict(method=method, rtol=rtol, atol=atol, max_step=max_step))
    breaks = sorted({b for b in model.time_events(p, t_start, t_end) if t_start < b < t_end} | {t_end})
    t = t_start
    run.record(np.array([t]), x)
    recent: list[float] = []
    masked: dict[int, float] = {}
    while t < t_end:
        stop = next(b for b in breaks if b > t)
        t, x, event = _segment(run, t, stop, x, masked)
        if progress is not None:
            progress(t)
        if event is None:
            continue
        x = _apply(run, event, t, x)
        masked = {event: t}
        recent = [r for r in recent if t - r <= CHATTER_WINDOW * abs(t_end - t_start)] + [t]
        if len(recent) > CHATTER_EVENTS:
            name = _event_name(model, event)
            raise SimulationError(f"chattering: {len(recent)} events (last: {name}) within "
                                  f"{recent[-1] - recent[0]:.3g} s at t = {t:.9g} s; the model switches "
                                  f"modes without time passing")
    return _result(run)


def _parameters(model: Simulatable, overrides: Mapping[str, float] | None) -> np.ndarray:
    p = np.array(model.default_parameters(), dtype=float)
    for name, value in (overrides or {}).items():
        if name not in model.parameter_names:
            raise SimulationError(f"unknown parameter '{name}'; parameters: {', '.join(model.parameter_names)}")
        p[model.parameter_names.index(name)] = float(value)
    return p


def _event_functions(run: _Run, masked: dict[int, float]) -> list:
    """One solve_ivp event function per model event, terminal, with the model's direction.

    An event that has just fired is masked for a moment after its instant: its function sits
    at zero there and would be found again at once."""
    model = run.model
    functions = []
    for k, direction in enumerate(model.event_directions):
        def g(t, x, _p=None, _modes=None, k=k):  # solve_ivp passes its args on to events
            if k in masked and t - masked[k] <= 1e-10 * max(1.0, abs(t)):
                return 1.0 if model.event_directions[k] >= 0 else -1.0
            return float(model.events(t, x, run.p, run.modes)[k])
        g.terminal = True
        g.direction = float(direction)
        functions.append(g)
    return functions


def _segment(run: _Run, t0: float, t1: float, x: np.ndarray, masked: dict[int, float]):
    """Integrate from t0 towards t1; stop early at the first state event."""
    model = run.model
    grid = run.grid[(run.grid > t0) & (run.grid < t1)]
    # Inside a segment no time event happens: evaluate just inside it, so that a switching
    # function of t (a PWM edge at t0) takes the value it has on the segment, not at its edge.
    margin = 1e-13 * max(1.0, abs(t0), abs(t1))
    low, high = t0 + margin, max(t0 + margin, t1 - margin)

    def rhs(t, y, p, modes):
        return model.rhs(min(max(t, low), high), y, p, modes)

    options = dict(run.options)
    if options["method"] in ("BDF", "Radau", "LSODA") and model.jacobian is not None:
        options["jac"] = model.jacobian
    solution = solve_ivp(
        rhs, (t0, t1), x, args=(run.p, run.modes), t_eval=np.append(grid, t1), dense_output=True,
        events=_event_functions(run, masked) or None, **options)
    if solution.status == -1:
        raise SimulationError(f"the integrator failed at t = {solution.t[-1] if solution.t.size else t0:.9g} s: "
                              f"{solution.message}")
    times = np.asarray(solution.t, dtype=float)  # a plain list when no t_eval point was reached
    values = np.asarray(solution.y, dtype=float).reshape(len(x), len(times))
    if solution.status == 1:
        k, t_event = min(((k, float(te[0])) for k, te in enumerate(solution.t_events) if len(te)),
                         key=lambda kt: kt[1])
        keep = times < t_event
        run.record(times[keep], values[:, keep])
        x_event = solution.sol(t_event) if solution.sol is not None else solution.y_events[k][0]
        run.record(np.array([t_event]), x_event)
        return t_event, x_event, k
    run.record(times, values)
    return t1, values[:, -1], None


def _apply(run: _Run, k: int, t: float, x: np.ndarray) -> np.ndarray:
    """The event's guard and actions; the state after the event is recorded at the same instant."""
    model = run.model
    new_x, new_modes, fired = model.apply_event(k, t, x, run.p, run.modes)
    run.modes = np.array(new_modes, dtype=float)
    x = np.array(new_x, dtype=float)
    run.log.append(EventRecord(t, k, _event_name(model, k), bool(fired), tuple(float(m) for m in run.modes)))
    if fired:
        run.record(np.array([t]), x)
    return x


def _event_name(model: Simulatable, k: int) -> str:
    return model.event_names[k] if k < len(model.event_names) else f"event {k}"


def _result(run: _Run) -> SimResult:
    model = run.model
    t = np.array(run.times)
    x = np.array(run.states).reshape(len(t), len(model.state_names))
    modes = np.array(run.mode_rows).reshape(len(t), len(model.mode_names))
    y = np.array([model.outputs(tk, xk, run.p, mk) for tk, xk, mk in zip(t, x, modes, strict=True)])
    y = y.reshape(len(t), len(model.output_names))
    return SimResult(t, x, y, modes, tuple(model.state_names), tuple(model.output_names),
                     tuple(model.mode_names), run.log)
