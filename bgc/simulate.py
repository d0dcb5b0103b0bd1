"""Hybrid simulation of a compiled model: continuous integration between events.

The model is a compiled model (``bgc.contract.CompiledModel``): a generated Python module or its C
twin from ``bgc.build``, called through the contract's functions only.  Between discontinuities the right-hand side is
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
import re
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field, replace

import numpy as np

from . import contract
from .contract import CompiledModel
from .diagnostics import BgcError, Diagnostic
from .inputs import InputSignals, InputSource
from .suggest import unknown
from .units import column_label

#: the native methods' step budget by default (Hairer's DOPRI5 stops at 100000; a step in C is cheap)
DEFAULT_MAX_STEPS = 1_000_000

__all__ = ["SimResult", "EventRecord", "simulate", "SimulationError", "instants", "parameter_vector"]


class SimulationError(BgcError):
    """The simulation cannot go on (chattering, a non-finite derivative, a singular block, solver
    failure); a user-facing message.  ``partial`` is what was computed up to the failure (a
    ``SimResult``, or None when the run failed before it started)."""

    def __init__(self, message: str, partial: SimResult | None = None):
        super().__init__([Diagnostic(message, None)])
        self.partial = partial


class _NonFinite(Exception):
    """The model gave a NaN or an infinity: which function, where, what."""

    def __init__(self, what: str, t: float, x: np.ndarray, values: np.ndarray):
        super().__init__(what)
        self.what, self.t, self.x, self.values = what, float(t), np.array(x, dtype=float), np.array(values)


@dataclass(frozen=True)
class EventRecord:
    t: float
    index: int
    name: str
    fired: bool  # False when the guard was false: the crossing changed nothing
    modes: tuple[float, ...]


@dataclass
class SimResult:
    """Time, states and outputs at the reported instants; the mode history, the inputs and the event log."""

    t: np.ndarray
    x: np.ndarray  # (len(t), n_states)
    y: np.ndarray  # (len(t), n_outputs)
    modes: np.ndarray  # (len(t), n_modes)
    state_names: tuple[str, ...]
    output_names: tuple[str, ...]
    mode_names: tuple[str, ...]
    events: list[EventRecord] = field(default_factory=list)
    u: np.ndarray | None = None  # (len(t), n_inputs): the inputs the model saw
    input_names: tuple[str, ...] = ()
    #: the crossings of the switching surfaces of the discontinuous functions held on their branch
    #: (``sign(b13.f) in R element 'slip'``): the simulator's events, not the model's, kept apart
    switches: list[EventRecord] = field(default_factory=list)

    @property
    def names(self) -> tuple[str, ...]:
        return ("t",) + self.state_names + self.output_names + self.mode_names + self.input_names

    def __getitem__(self, name: str) -> np.ndarray:
        """A column by name: ``'t'``, a state, an output, a mode or an input."""
        if name == "t":
            return self.t
        tables = ((self.state_names, self.x), (self.output_names, self.y), (self.mode_names, self.modes),
                  (self.input_names, self.u))
        for names, data in tables:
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

    def to_csv(self, path: str, variables: Sequence[str] | None = None, units: Mapping[str, str] | None = None
               ) -> None:
        """The run as CSV: a header, then a row per reported instant; with ``units`` (name -> unit)
        the header gives each column's unit, ``t [s],omega [rad/s]``, as the C driver's does."""
        names = ["t"] + list(variables or self.names[1:])
        with open(path, "w", newline="", encoding="utf-8") as handle:
            writer = csv.writer(handle)
            if units is None:
                writer.writerow(names)
            else:
                writer.writerow([column_label(n, "s" if n == "t" else units.get(n)) for n in names])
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


# ---- the simulation loop --------------------------------------------------------------------

CHATTER_EVENTS = 10  # more events than this within CHATTER_WINDOW * (t_end - t_start) is chattering
CHATTER_WINDOW = 1e-6
ZENO_EVENTS = 15  # this many shrinking intervals in a row between firings of one event is Zeno


@dataclass
class _Run:
    model: CompiledModel
    p: np.ndarray
    u: InputSignals
    modes: np.ndarray
    t_end: float
    grid: np.ndarray
    options: dict
    times: list = field(default_factory=list)
    states: list = field(default_factory=list)
    mode_rows: list = field(default_factory=list)
    log: list = field(default_factory=list)
    switches: list = field(default_factory=list)  # the held branches' crossings (EVENT_BRANCHES)
    computed: list = field(default_factory=list)  # (u, y) of each row, where the C runtime gave them
    progress: Callable[[float], None] | None = None  # called with the time after every accepted step

    def held(self, t: float, x: np.ndarray) -> None:
        """Every held branch re-read from the state (at the start and after every event instant)."""
        self.modes = np.array(self.model.update_branches(t, x, self.u(t), self.p, self.modes), dtype=float)

    def log_event(self, record: EventRecord) -> None:
        """The model's own events go to the event log, the held branches' crossings apart."""
        (self.switches if _is_switch(self.model, record.index) else self.log).append(record)

    def record(self, t: np.ndarray, x: np.ndarray) -> None:
        for k, tk in enumerate(np.atleast_1d(t)):
            self.times.append(float(tk))
            self.states.append(np.array(x[:, k] if x.ndim == 2 else x, dtype=float))
            self.mode_rows.append(self.modes.copy())


def simulate(model: CompiledModel, t_end: float, *, t_start: float = 0.0,
             parameters: Mapping[str, float] | None = None, inputs: Mapping[str, InputSource] | None = None,
             initial: Mapping[str, float] | None = None, x0: Sequence[float] | None = None,
             method: str | None = None, rtol: float = 1e-8, atol: float = 1e-10, max_step: float = math.inf,
             points: int = 1001, progress: Callable[[float], None] | None = None,
             max_steps: int = DEFAULT_MAX_STEPS) -> SimResult:
    """Integrate ``model`` (a compiled model, Python or C) from ``t_start`` to ``t_end`` through its events.

    ``parameters`` overrides defaults by name.  ``inputs`` drives inputs by name: each a constant,
    a function of t, or a table of rows (time, value) (``bgc.inputs.InputTable``; linear
    interpolation, the ends held); the others follow their declared defaults.  ``initial``
    overrides initial states by name (``x0`` replaces the whole initial state).  ``points``
    evenly spaced instants are reported, plus every event instant (before and after its actions).

    ``method`` ``"dopri5"`` (Dormand-Prince 5(4), explicit) or ``"rodas4"`` (Rosenbrock RODAS4,
    L-stable, for stiff models) runs the whole simulation in C, in the C backend's runtime (the
    integrators of the standalone driver and the FMU, ``bgc.contract.NATIVE_METHODS``), calling
    back only to report rows; ``"native"`` is the default of them, dopri5; any other is a
    ``scipy.integrate`` method stepped from Python.  By default a C model runs natively, unless an
    input is a Python function or ``max_step`` is set (the runtime cannot call the one or honour
    the other); a Python model uses LSODA.  ``max_steps`` is the native methods' step budget
    (accepted and rejected steps; 0: none): an explicit method on a stiff model uses it up."""
    _check_model(model)
    p = _parameters(model, parameters)
    x = _initial_state(model, p, x0, initial)
    u = InputSignals(model, inputs, p)
    run = _Run(model, p, u, np.array(model.initial_modes(), dtype=float), t_end,
               np.linspace(t_start, t_end, max(points, 2)),
               dict(method=method, rtol=rtol, atol=atol, max_step=max_step, max_steps=max_steps), progress=progress)
    if not np.all(np.isfinite(x)):
        bad = [n for n, v in zip(model.STATE_NAMES, x, strict=True) if not math.isfinite(v)]
        raise SimulationError(f"simulation failed at t = {t_start:.9g} s: the initial state of {', '.join(bad)} "
                              "is not a finite number")
    tables = u.tables()
    if method is None:
        native = hasattr(model, "run") and tables is not None and max_step == math.inf
        method = contract.NATIVE_ALIAS if native else "LSODA"
    run.options["method"] = method
    if method == contract.NATIVE_ALIAS or method in contract.NATIVE_METHOD:
        return _native(run, x, tables, t_start, progress)
    run.options.pop("max_steps")
    known = instants(model.time_events(p), model.periodic_events(p), t_start, t_end) + u.breaks(t_start, t_end)
    breaks = sorted({b for b in known if t_start < b < t_end} | {t_end})
    t = t_start
    run.held(t, x)
    run.record(np.array([t]), x)
    recent: list[float] = []
    armed: dict[int, float] = {}
    before: np.ndarray | None = None  # the event functions' signs just before a time event
    while t < t_end:
        stop = next(b for b in breaks if b > t)
        try:
            t, x, event, before = _segment(run, t, stop, x, armed, before)
        except _NonFinite as failure:
            raise SimulationError(_non_finite_message(model, failure), _result(run)) from None
        except (ArithmeticError, np.linalg.LinAlgError) as error:  # a singular block, a Newton failure
            raise SimulationError(f"simulation failed: {error}", _result(run)) from None
        except KeyboardInterrupt:  # Ctrl-C: what was computed is the answer so far
            raise SimulationError(f"simulation interrupted at t = {run.times[-1]:.9g} s", _result(run)) from None
        armed = {}
        if event is None:
            continue
        x = _apply(run, event, t, x)
        armed = _heading(run, event, t, x)
        if _is_switch(model, event):
            _release_chattering(run, event, t, t_end - t_start)
            continue
        recent = _recent(recent, t, t_end - t_start)
        _check_chattering(model, event, recent, run.log, t)
    return _finite_outputs(model, _result(run))


def _native(run: _Run, x: np.ndarray, tables, t_start: float, progress) -> SimResult:
    """The whole run in the C runtime (``CModel.run``); rows and events come back through callbacks,
    where the chattering and Zeno checks of the Python path run too."""
    model, method = run.model, run.options["method"]
    if not hasattr(model, "run"):
        raise SimulationError(f"method '{method}' runs in the C backend's runtime: load the model with backend 'c'")
    if tables is None:
        raise SimulationError(f"method '{method}' cannot drive an input by a Python function: give a constant or a "
                              "table (rows of time, value), or choose a scipy method")
    if run.options["max_step"] != math.inf:
        raise SimulationError(f"method '{method}' has no max_step: its step is controlled by rtol and atol alone")
    if not (isinstance(run.options["max_steps"], int) and run.options["max_steps"] >= 0):
        raise SimulationError(f"max_steps must be a whole number >= 0 (0: no budget), got {run.options['max_steps']!r}")
    stopped: list[BaseException] = []
    recent: list[float] = []
    after: list = []  # the row after an event instant, kept only if an event fired there (as _apply does)

    def keep(t, state, u, y, modes):
        run.modes = modes
        run.times.append(t)
        run.states.append(state)
        run.mode_rows.append(modes)
        run.computed.append((u, y))

    def row(t, state, u, y, modes, kind):
        after.clear()
        if kind == 2:
            after.append((t, state, u, y, modes))
            return False
        keep(t, state, u, y, modes)
        if progress is not None and kind == 0:
            progress(t)
        return False

    def event(t, k, fired, modes):
        nonlocal recent
        run.log_event(EventRecord(t, k, _event_name(model, k), fired, tuple(float(m) for m in modes)))
        if _is_switch(model, k):  # the runtime releases a chattering surface itself
            return False
        if fired and after:
            keep(*after.pop())
        if fired:
            recent = _recent(recent, t, run.t_end - t_start)
        try:
            _check_chattering(model, k, recent, run.log, t)
        except SimulationError as error:
            stopped.append(error)
            return True
        return False

    def guarded(function):
        def call(*arguments):
            try:
                return function(*arguments)
            except BaseException as error:  # Ctrl-C, or a bug: stop the run, keep the rows
                stopped.append(error)
                return True
        return call

    # the rows come back as lists, made arrays once at the end
    status, message, _ = model.run(t_start, run.t_end, x, run.p, run.modes, run.options["rtol"], run.options["atol"],
                                   run.grid, tables, guarded(row), guarded(event), method=method,
                                   max_steps=run.options["max_steps"])
    run.modes = np.array(run.modes, dtype=float)
    if stopped:
        error = stopped[0]
        if isinstance(error, SimulationError):
            raise SimulationError(str(error), _result(run)) from None
        if isinstance(error, KeyboardInterrupt):
            raise SimulationError(f"simulation interrupted at t = {run.times[-1]:.9g} s", _result(run)) from None
        raise error
    if status != 0:
        raise SimulationError(_native_message(model, message), _result(run))
    return _finite_outputs(model, _result(run))


def _finite_outputs(model: CompiledModel, result: SimResult) -> SimResult:
    """``result``, or a failure at its first row with an output that is not a number.

    The integrator checks the derivatives; an output the derivatives do not read (``omega2 =
    p2/J2`` with ``J2 = 0``) could otherwise be NaN or infinite in an answer that looks complete."""
    bad_rows = np.flatnonzero(~np.isfinite(result.y).all(axis=1)) if result.y.size else ()
    if not len(bad_rows):
        return result
    row = int(bad_rows[0])
    values = result.y[row]
    bad = [k for k, v in enumerate(values) if not math.isfinite(v)]
    descriptions = getattr(model, "OUTPUT_DESCRIPTIONS", ())
    described = "; ".join(f"output {result.output_names[k]} = {float(values[k])!r}"
                          + (f" ({descriptions[k]})" if k < len(descriptions) and descriptions[k] else "")
                          for k in bad[:3])
    more = f" and {len(bad) - 3} more" if len(bad) > 3 else ""
    raise SimulationError(f"simulation failed at t = {result.t[row]:.9g} s: {described}{more}, at the state "
                          f"{_state_text(result.state_names, result.x[row])}; {_DOMAIN_HINT}", _head(result, row))


def _head(result: SimResult, rows: int) -> SimResult:
    """The first ``rows`` rows of ``result``, with the events and switches up to them."""
    end = result.t[rows] if rows < len(result.t) else math.inf
    return replace(result, t=result.t[:rows], x=result.x[:rows], y=result.y[:rows], modes=result.modes[:rows],
                   u=None if result.u is None else result.u[:rows],
                   events=[e for e in result.events if e.t < end], switches=[e for e in result.switches if e.t < end])


def _native_message(model: CompiledModel, message: str) -> str:
    """The runtime's message in the words of the Python path: a non-finite derivative names the
    element of its state (the C side knows the state's name only)."""
    found = re.match(r"simulation failed at t = \S+ s: der\((.+?)\) = \S+?(?=, at the state)", message)
    if found and found.group(1) in model.STATE_NAMES:
        described = f" ({_description(model, list(model.STATE_NAMES).index(found.group(1)))})"
        return message[:found.end()] + described + message[found.end():]
    return message if message.startswith(("simulation failed", "chattering")) else f"simulation failed: {message}"


def _recent(recent: list[float], t: float, span: float) -> list[float]:
    """The event instants within the chattering window of t, t included."""
    return [r for r in recent if t - r <= CHATTER_WINDOW * abs(span)] + [t]


def _check_chattering(model: CompiledModel, event: int, recent: list[float], log: list, t: float) -> None:
    """Many events in a vanishing interval, or the same event at geometrically shrinking intervals
    (a Zeno accumulation, like a ball bouncing ever lower), stop the run with an error."""
    name = _event_name(model, event)
    if len(recent) > CHATTER_EVENTS:
        raise SimulationError(f"chattering: {len(recent)} events (last: {name}) within "
                              f"{recent[-1] - recent[0]:.3g} s at t = {t:.9g} s; the model switches "
                              f"modes without time passing")
    same = [e.t for e in log if e.index == event and e.fired][-ZENO_EVENTS - 1:]
    gaps = np.diff(same)
    if len(gaps) == ZENO_EVENTS and np.all(gaps[1:] < 0.75 * gaps[:-1]):
        limit = same[-1] + gaps[-1] * 3  # the geometric series of the remaining gaps, about
        raise SimulationError(f"chattering: {name} happened {len(same)} times at ever shorter intervals "
                              f"(last {gaps[-1]:.3g} s); its times accumulate near t = {limit:.9g} s "
                              f"(Zeno behaviour)")


def _release_chattering(run: _Run, event: int, t: float, span: float) -> None:
    """A switching surface that crossed more than CHATTER_EVENTS times within the chattering window
    (a sliding mode, a level held at zero) is released: its side becomes NaN, its function is
    evaluated directly from then on and its crossings are no events (the C runtime's rule).  The
    model's own events are what the chattering and Zeno checks count."""
    recent = [e.t for e in run.switches if e.index == event and t - e.t <= CHATTER_WINDOW * abs(span)]
    if len(recent) > CHATTER_EVENTS:
        run.modes[_branches(run.model)[event]] = math.nan


def _check_model(model) -> None:
    if not isinstance(model, CompiledModel):
        raise TypeError(f"bgc.simulate needs a compiled model (bgc.load_compiled(system, backend)), "
                        f"not {type(model).__name__}")


def parameter_vector(model: CompiledModel, overrides: Mapping[str, float] | None) -> np.ndarray:
    """The default parameters of ``model`` with ``overrides`` by name; an unknown or derived name
    is a SimulationError that says why (and what was meant)."""
    return _parameters(model, overrides)


def _parameters(model: CompiledModel, overrides: Mapping[str, float] | None) -> np.ndarray:
    p = np.array(model.default_parameters(), dtype=float)
    names = tuple(model.PARAMETER_NAMES)
    for name, value in (overrides or {}).items():
        if name not in names:
            raise SimulationError(_not_a_parameter(model, name))
        p[names.index(name)] = float(value)
    return p


def _not_a_parameter(model: CompiledModel, name: str) -> str:
    """Why ``name`` cannot be set: a derived parameter (and its definition), or no parameter at all."""
    derived = tuple(model.CONSTANT_NAMES)
    if name in derived:
        definition = model.CONSTANT_DEFINITIONS[derived.index(name)]
        shown = definition if len(definition) <= 80 else definition[:77] + "..."
        return (f"'{name}' is a derived parameter, {name} = {shown}: set the parameters it is computed "
                f"from, or compile the model with it tunable (bgc.compile_model(path, tunable=['{name}']); "
                f"bgc simulate --set does this itself)")
    return unknown("parameter", name, model.PARAMETER_NAMES)


def _initial_state(model: CompiledModel, p: np.ndarray, x0: Sequence[float] | None,
                   initial: Mapping[str, float] | None) -> np.ndarray:
    """x0(p), or the given x0, with the states of ``initial`` overridden by name."""
    x = np.array(model.x0(p) if x0 is None else x0, dtype=float)
    names = tuple(model.STATE_NAMES)
    for name, value in (initial or {}).items():
        if name not in names:
            raise SimulationError(unknown("state", name, names))
        x[names.index(name)] = float(value)
    return x


#: |g| below this counts as zero: a crossing needs a definite sign on both sides, so the noise of
#: a constraint held at zero (v1 - v2 while the strut sticks) is not taken for events.
ZERO_BAND = 1e-12
#: A step-size collapse (this many steps in a row shorter than STALL_STEP times the simulated span)
#: means the integrator is stuck at a discontinuity: a friction force flipping sign with v1 - v2 at
#: zero (a sliding mode).
STALL_STEPS = 100
STALL_STEP = 1e-8
#: ... and an event function this close to zero there counts as having reached zero.
STALL_BAND = 1e-6
#: the scipy integrators by name (imported when a simulation starts: ``import bgc`` loads no scipy)
_SOLVERS = ("RK45", "RK23", "DOP853", "Radau", "BDF", "LSODA")


def _signs(values: np.ndarray) -> np.ndarray:
    return np.where(np.abs(values) <= ZERO_BAND, 0.0, np.sign(values))


def _crossed(direction: int, before: float, after: float) -> bool:
    if before * after >= 0:
        return False
    return direction == 0 or (direction > 0) == (after > 0)


def _segment(run: _Run, t0: float, t1: float, x: np.ndarray, armed: dict[int, float],
             before: np.ndarray | None):
    """Integrate from t0 towards t1 step by step; stop at the first state event.

    Event functions are watched at every accepted step; a sign change is located by Brent's
    method on the step's dense output.  ``before`` are the event functions' signs just before t0
    when t0 is a time event (a step of an input, a PWM edge): a function that jumps across zero
    there crosses at t0, and its event happens at t0.  Returns (t, x, event or None, the signs just
    before t1 when the segment ended there without an event, or the signs of the time event's other
    jumps still to check when one fired at t0)."""
    model = run.model
    # Inside a segment no time event happens: evaluate just inside it, so that a switching
    # function of t (a PWM edge at t0) takes the value it has on the segment, not at its edge.
    margin = 1e-13 * max(1.0, abs(t0), abs(t1))
    low, high = t0 + margin, max(t0 + margin, t1 - margin)

    def rhs(t, y):
        tc = min(max(t, low), high)
        out = model.rhs(tc, y, run.u(tc), run.p, run.modes)
        if not np.all(np.isfinite(out)):  # a NaN never leaves an integrator: stop here, with names
            raise _NonFinite("rhs", t, y, out)
        return out

    def events(t, y):
        tc = min(max(t, low), high)
        return np.asarray(model.events(tc, y, run.u(tc), run.p, run.modes), dtype=float)

    solver = _solver(run, rhs, t0, x, t1)
    collapsed = 0
    signs = _signs(events(t0, x)) if len(model.EVENT_DIRECTIONS) else np.zeros(0)
    for k, sign in armed.items():  # an event that just fired sits at zero: give it the side it
        signs[k] = sign  # must leave from to fire again, so a bounce at once is seen (Zeno)
    for k, mode in enumerate(_branches(model)):  # a switching surface is on the side its branch is held on
        if mode >= 0 and run.modes[mode] != 0 and not math.isnan(run.modes[mode]):
            signs[k] = run.modes[mode]
    if before is not None and len(signs):
        # a switching surface that jumps across zero at t0 (a limit whose input steps) has crossed,
        # whatever side its branch is still held on
        actual = _signs(events(t0, x))
        after = np.where(actual != 0, actual, signs)
        jumped = [k for k, d in enumerate(model.EVENT_DIRECTIONS) if _crossed(d, before[k], after[k])]
        if jumped:  # the others may still fire at t0, after this one's actions
            rest = np.array(before, dtype=float)
            rest[jumped[0]] = after[jumped[0]]
            return t0, x, jumped[0], rest
    while solver.status == "running":
        message = solver.step()
        if solver.status == "failed":
            raise SimulationError(f"simulation failed at t = {solver.t:.9g} s: the integrator stopped: {message}",
                                  _result(run))
        dense = solver.dense_output()
        found = _first_event(run, events, dense, solver.t_old, solver.t, signs)
        span = run.grid[-1] - run.grid[0]
        collapsed = collapsed + 1 if solver.t - solver.t_old < STALL_STEP * span else 0
        if found is None and collapsed >= STALL_STEPS:
            found, collapsed = _stalled_at(events, solver), 0
        if found is not None:
            k, t_event = found
            _record_grid(run, dense, solver.t_old, t_event, include_end=False)
            x_event = dense(t_event)
            run.record(np.array([t_event]), x_event)
            return t_event, x_event, k, None
        _record_grid(run, dense, solver.t_old, solver.t, include_end=solver.status == "finished")
        if run.progress is not None:
            run.progress(solver.t)
        if len(signs):
            new = _signs(events(solver.t, solver.y))
            signs = np.where(new != 0, new, signs)
    return t1, np.array(solver.y, dtype=float), None, signs


def _non_finite_message(model: CompiledModel, failure: _NonFinite) -> str:
    """Which derivatives became NaN or infinite, of which elements' states, at which time and state."""
    bad = [k for k, v in enumerate(failure.values) if not math.isfinite(v)]
    described = "; ".join(f"der({model.STATE_NAMES[k]}) = {float(failure.values[k])!r} ({_description(model, k)})"
                          for k in bad[:3])
    more = f" and {len(bad) - 3} more" if len(bad) > 3 else ""
    return (f"simulation failed at t = {failure.t:.9g} s: {described}{more}, at the state "
            f"{_state_text(model.STATE_NAMES, failure.x)}; {_DOMAIN_HINT}")


#: what makes a value that is not a number, in the words of every such failure
_DOMAIN_HINT = "a division by zero or a function outside its domain (sqrt, log, acos of a value it does not take)"


def _state_text(names, x) -> str:
    """``x = 0, v = 1.5``: the state a failure happened at."""
    return ", ".join(f"{n} = {v:.6g}" for n, v in zip(names, x, strict=True)) or "(none)"


def _description(model: CompiledModel, k: int) -> str:
    descriptions = getattr(model, "STATE_DESCRIPTIONS", ())
    return descriptions[k] if k < len(descriptions) and descriptions[k] else "a declared state"


def _solver(run: _Run, rhs, t0: float, x: np.ndarray, t1: float):
    options = dict(run.options)
    method = options.pop("method")
    if method not in _SOLVERS:
        methods = (contract.NATIVE_ALIAS, *contract.NATIVE_METHOD, *_SOLVERS)
        raise SimulationError(f"unknown integration method '{method}'; methods: {', '.join(methods)}")
    if method in ("BDF", "Radau", "LSODA") and run.model.JACOBIAN_IS_ANALYTIC:
        jacobian = run.model.jacobian
        options["jac"] = lambda t, y: jacobian(t, y, run.u(t), run.p, run.modes)
    import scipy.integrate

    return getattr(scipy.integrate, method)(rhs, t0, np.array(x, dtype=float), t1, **options)


def _first_event(run: _Run, events, dense, t_old: float, t_new: float, signs: np.ndarray):
    """The earliest crossing in (t_old, t_new], as (event, time).

    Every crossing stops the step, guard or not: the right-hand side may switch there (a friction
    force changing sign), and restarting at the instant keeps the integrator from stepping over it."""
    if not len(signs):
        return None
    after = _signs(events(t_new, dense(t_new)))
    hits = []
    for k, direction in enumerate(run.model.EVENT_DIRECTIONS):
        if not _crossed(direction, signs[k], after[k]):
            continue
        hits.append((_root(lambda t, k=k: events(t, dense(t))[k], t_old, t_new), k))
    if not hits:
        return None
    t_root, k = min(hits)
    return k, t_root


def _stalled_at(events, solver):
    """At a stall, the event whose function sits at zero (within STALL_BAND) happens now; if none
    does, the integrator is only slow (a fast transient), and goes on."""
    values = np.abs(events(solver.t, solver.y))
    if not len(values) or values.min() > STALL_BAND:
        return None
    return int(np.argmin(values)), float(solver.t)


def _root(g, t_old: float, t_new: float) -> float:
    """Where g crosses zero in [t_old, t_new]; the step's ends when the dense output disagrees."""
    before, after = g(t_old), g(t_new)
    if before * after < 0:
        from scipy.optimize import brentq

        tolerance = 1e-15 * max(1.0, abs(t_new))
        root = brentq(g, t_old, t_new, xtol=tolerance, rtol=4 * np.finfo(float).eps)
        return _past(g, root, before, t_new, tolerance)
    return t_old if abs(before) <= ZERO_BAND else t_new


def _past(g, root: float, before: float, t_new: float, tolerance: float) -> float:
    """The first instant at or after Brent's root where g has left the side it came from (at
    most t_new): the event happens there, as the C runtime's does, so that what is evaluated
    at the event (a held branch re-read from the state) sees the new side."""
    while root < t_new and g(root) * before > 0:
        root, tolerance = min(t_new, root + tolerance), 2 * tolerance
    return float(root)


def _record_grid(run: _Run, dense, t_old: float, t_new: float, include_end: bool) -> None:
    grid = run.grid[(run.grid > t_old) & (run.grid < t_new)]
    if len(grid):
        run.record(grid, dense(grid))
    if include_end:
        run.record(np.array([t_new]), dense(t_new))


def _heading(run: _Run, k: int, t: float, x: np.ndarray) -> dict[int, float]:
    """The side event k's function heads to after its event: where it sits at zero, that side is
    its sign from now on -- a ball that bounces heads up and is armed to fall again at once."""
    model = run.model
    delta = 1e-9 * max(1.0, abs(t))
    g0 = float(model.events(t, x, run.u(t), run.p, run.modes)[k])
    ahead = x + delta * np.asarray(model.rhs(t, x, run.u(t), run.p, run.modes), dtype=float)
    trend = float(model.events(t + delta, ahead, run.u(t + delta), run.p, run.modes)[k]) - g0
    return {k: float(np.sign(trend))} if trend != 0 else {}


def _crossed_to(run: _Run, k: int, t: float, x: np.ndarray) -> float:
    """The side of zero event k's function is on at its event (the root is past zero), or, at
    zero, the side it heads to; 0 if neither is known."""
    g = float(run.model.events(t, x, run.u(t), run.p, run.modes)[k])
    if g != 0:
        return float(np.sign(g))
    return _heading(run, k, t, x).get(k, 0.0)


def _apply(run: _Run, k: int, t: float, x: np.ndarray) -> np.ndarray:
    """The event's guard and actions; the state after the event is recorded at the same instant."""
    model = run.model
    u = run.u(t)
    fired = bool(model.guards(t, x, u, run.p, run.modes)[k])
    new_x, new_modes = model.apply_event(k, t, x, u, run.p, run.modes)  # a held branch: its side flips
    run.modes = np.array(new_modes, dtype=float)
    x = np.array(new_x, dtype=float)
    mode = _branches(model)[k] if _is_switch(model, k) else -1
    if mode >= 0 and not math.isnan(run.modes[mode]):  # ... to the side its surface crossed to (from 0 too)
        side = _crossed_to(run, k, t, x)
        run.modes[mode] = side if side else run.modes[mode]
    run.held(t, x)
    run.log_event(EventRecord(t, k, _event_name(model, k), bool(fired), tuple(float(m) for m in run.modes)))
    if fired and not _is_switch(model, k):  # a switch changes no state: the row before it stands
        run.record(np.array([t]), x)
    return x


def _event_name(model: CompiledModel, k: int) -> str:
    names = model.EVENT_DESCRIPTIONS
    return names[k] if k < len(names) else f"event {k}"


def _result(run: _Run) -> SimResult:
    model = run.model
    rows = min(len(run.times), len(run.states), len(run.mode_rows))  # an interrupt may cut a row short
    del run.times[rows:], run.states[rows:], run.mode_rows[rows:], run.computed[rows:]
    t = np.array(run.times)
    x = np.array(run.states).reshape(len(t), len(model.STATE_NAMES))
    modes = np.array(run.mode_rows).reshape(len(t), len(model.MODE_NAMES))
    own = _own_modes(model)
    if len(run.computed) == len(t):  # the C runtime's own inputs and outputs at each row
        u = np.array([c[0] for c in run.computed]).reshape(len(t), len(model.INPUT_NAMES))
        y = np.array([c[1] for c in run.computed]).reshape(len(t), len(model.OUTPUT_NAMES))
    else:
        u = np.array([run.u(tk) for tk in t]).reshape(len(t), len(model.INPUT_NAMES))
        y = np.array([model.outputs(tk, xk, uk, run.p, mk) for tk, xk, uk, mk in zip(t, x, u, modes, strict=True)])
        y = y.reshape(len(t), len(model.OUTPUT_NAMES))
    return SimResult(t, x, y, modes[:, own], tuple(model.STATE_NAMES), tuple(model.OUTPUT_NAMES),
                     tuple(model.MODE_NAMES[i] for i in own), [_own(e, own) for e in run.log], u,
                     tuple(model.INPUT_NAMES), [_own(e, own) for e in run.switches])


def _branches(model: CompiledModel) -> tuple[int, ...]:
    """Per event, the mode holding its switching surface's side, or -1 (one of the model's events)."""
    return tuple(getattr(model, "EVENT_BRANCHES", ()))


def _is_switch(model: CompiledModel, k: int) -> bool:
    branches = _branches(model)
    return k < len(branches) and branches[k] >= 0


def _own_modes(model: CompiledModel) -> list[int]:
    """The model's own modes (the held branches' sides are the simulator's: not in the result)."""
    held = set(_branches(model))
    return [i for i in range(len(model.MODE_NAMES)) if i not in held]


def _own(record: EventRecord, own: list[int]) -> EventRecord:
    return EventRecord(record.t, record.index, record.name, record.fired, tuple(record.modes[i] for i in own))
