"""What a study keeps of each run: final values, values at given times, whole trajectories on the
run's output grid, event times, and reductions (max, min, mean, absmax, absmin) over a window.

Each quantity is a small frozen record that a worker applies to a ``SimResult``; it is written as
``[NAME=]function(arguments)`` on the command line (``bgc.sweeps.syntax``), a bare variable name
meaning its final value.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ..simulate import SimResult
from ..suggest import unknown
from .syntax import NAME, SweepError, parse_call, split_assignment

__all__ = ["Quantity", "Final", "At", "Trajectory", "EventTime", "Reduction", "parse_quantity", "REDUCTIONS",
           "FUNCTIONS"]

#: reductions over (a window of) a run's reported instants
REDUCTIONS = ("max", "min", "mean", "absmax", "absmin")
#: the functions of ``--keep`` and their arguments
FUNCTIONS = {"final": "VAR", "at": "VAR, T", "trajectory": "VAR", "event": "K[, N]",
             **{r: "VAR[, T0, T1]" for r in REDUCTIONS}}


@dataclass(frozen=True)
class Quantity:
    """A value computed from one run; ``name`` is its variable in the study's Dataset."""

    name: str

    #: True for a value per reported instant (dimension ``time``)
    per_instant = False

    def value(self, result: SimResult):
        raise NotImplementedError

    def check(self, model, t_start: float, t_end: float) -> None:
        """A SweepError if the model or the run's span cannot give this quantity."""

    def text(self) -> str:
        raise NotImplementedError


def _check_variable(model, variable: str, what: str) -> None:
    known = (*model.STATE_NAMES, *model.OUTPUT_NAMES, *model.MODE_NAMES, *model.INPUT_NAMES)
    if variable not in known:
        raise SweepError(f"--keep {what}: {unknown('variable', variable, known)}")


@dataclass(frozen=True)
class Final(Quantity):
    """The value of ``variable`` at the end of the run."""

    variable: str

    def value(self, result: SimResult) -> float:
        return float(result[self.variable][-1])

    def check(self, model, t_start, t_end) -> None:
        _check_variable(model, self.variable, self.text())

    def text(self) -> str:
        return f"final({self.variable})"


@dataclass(frozen=True)
class At(Quantity):
    """The value of ``variable`` at ``time``: the reported instant itself if it is one (after the
    actions of an event there), else linear interpolation between the two reported instants around it."""

    variable: str
    time: float

    def value(self, result: SimResult) -> float:
        t, values = result.t, result[self.variable]
        k = int(np.searchsorted(t, self.time, side="right")) - 1
        if k < 0:
            return float(values[0])
        if t[k] == self.time or k == len(t) - 1:
            return float(values[k])
        share = (self.time - t[k]) / (t[k + 1] - t[k])
        return float(values[k] + share * (values[k + 1] - values[k]))

    def check(self, model, t_start, t_end) -> None:
        _check_variable(model, self.variable, self.text())
        if not t_start <= self.time <= t_end:
            raise SweepError(f"--keep {self.text()}: the time {self.time:g} s is outside the run "
                             f"[{t_start:g}, {t_end:g}] s")

    def text(self) -> str:
        return f"at({self.variable}, {self.time:g})"


@dataclass(frozen=True)
class Trajectory(Quantity):
    """``variable`` at every instant of the run's output grid (``points`` evenly spaced instants;
    at an event on the grid, the value after its actions)."""

    variable: str
    per_instant = True

    def value(self, result: SimResult, grid: np.ndarray | None = None) -> np.ndarray:
        rows = np.searchsorted(result.t, grid, side="right") - 1
        return np.asarray(result[self.variable], dtype=float)[np.maximum(rows, 0)]

    def check(self, model, t_start, t_end) -> None:
        _check_variable(model, self.variable, self.text())

    def text(self) -> str:
        return f"trajectory({self.variable})"


@dataclass(frozen=True)
class EventTime(Quantity):
    """The time of the ``occurrence``-th firing (guard true) of the model's ``event``-th ``when``
    (1-based, in the order of the model's events); NaN if it does not happen within the run."""

    event: int
    occurrence: int = 1

    def value(self, result: SimResult) -> float:
        fired = [e.t for e in result.events if e.index == self.event - 1 and e.fired]
        return float(fired[self.occurrence - 1]) if len(fired) >= self.occurrence else math.nan

    def check(self, model, t_start, t_end) -> None:
        count = len(model.EVENT_DIRECTIONS)
        if not 1 <= self.event <= count:
            have = "; ".join(f"{k + 1}: {d}" for k, d in enumerate(model.EVENT_DESCRIPTIONS)) or "none"
            raise SweepError(f"--keep {self.text()}: the model has {count} event{'s' if count != 1 else ''} "
                             f"(events: {have})")

    def text(self) -> str:
        return f"event({self.event}{f', {self.occurrence}' if self.occurrence != 1 else ''})"


@dataclass(frozen=True)
class Reduction(Quantity):
    """``operation`` (max, min, mean: time-weighted, absmax, absmin) of ``variable`` over the run, or
    over the open window t0 < t < t1 (an event at a window's edge has a value on each side of it)."""

    operation: str
    variable: str
    t0: float = -math.inf
    t1: float = math.inf

    def value(self, result: SimResult) -> float:
        t, values = result.t, np.asarray(result[self.variable], dtype=float)
        if math.isfinite(self.t0) or math.isfinite(self.t1):
            inside = (t > self.t0) & (t < self.t1)
            t, values = t[inside], values[inside]
        if not len(values):
            return math.nan
        if self.operation == "mean":
            return float(np.trapezoid(values, t) / (t[-1] - t[0])) if t[-1] > t[0] else float(values[0])
        if self.operation.startswith("abs"):
            values = np.abs(values)
        return float(values.max() if self.operation.endswith("max") else values.min())

    def check(self, model, t_start, t_end) -> None:
        _check_variable(model, self.variable, self.text())
        if not self.t0 < self.t1:
            raise SweepError(f"--keep {self.text()}: the window must have T0 < T1")

    def text(self) -> str:
        window = f", {self.t0:g}, {self.t1:g}" if math.isfinite(self.t0) or math.isfinite(self.t1) else ""
        return f"{self.operation}({self.variable}{window})"


def parse_quantity(text: str) -> Quantity:
    """``VAR`` (its final value) or ``[NAME=]function(arguments)`` (``FUNCTIONS``)."""
    stripped = text.strip()
    if NAME.fullmatch(stripped):
        return Final(stripped, stripped)
    name = None
    head = stripped.split("(", 1)[0]
    if "=" in head:
        name, stripped = split_assignment(stripped, "--keep")
    call = parse_call(stripped, "--keep", FUNCTIONS)
    quantity = _quantity(call, text)
    return quantity if name is None else _renamed(quantity, name)


def _quantity(call, text: str) -> Quantity:
    arguments, function = call.arguments, call.function
    kinds = tuple("name" if isinstance(a, str) else "number" if isinstance(a, float) else "percent" for a in arguments)
    expected = {"final": [("name",)], "trajectory": [("name",)], "at": [("name", "number")],
                "event": [("number",), ("number", "number")]}
    expected.update({r: [("name",), ("name", "number", "number")] for r in REDUCTIONS})
    if kinds not in expected[function]:
        raise SweepError(f"--keep '{text}': {function} takes ({FUNCTIONS[function]})")
    if function == "final":
        return Final(arguments[0], arguments[0])
    if function == "trajectory":
        return Trajectory(arguments[0], arguments[0])
    if function == "at":
        return At(f"{arguments[0]}_at_{arguments[1]:g}", arguments[0], arguments[1])
    if function == "event":
        whole = [a for a in arguments if a == int(a) and a >= 1]
        if len(whole) != len(arguments):
            raise SweepError(f"--keep '{text}': event takes whole numbers from 1 (K: the model's K-th event, "
                             "N: its N-th firing)")
        k, n = int(arguments[0]), int(arguments[1]) if len(arguments) == 2 else 1
        return EventTime(f"event{k}" + (f"_{n}" if n != 1 else ""), k, n)
    variable = arguments[0]
    window = tuple(arguments[1:]) or (-math.inf, math.inf)
    return Reduction(f"{function}_{variable}", function, variable, *window)


def _renamed(quantity: Quantity, name: str) -> Quantity:
    from dataclasses import replace

    return replace(quantity, name=name)
