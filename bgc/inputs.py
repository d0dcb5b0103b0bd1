"""The signals that drive a compiled model's inputs during a simulation.

Each input of the top model (``INPUT_NAMES``) is, for ``bgc.simulate``, one of: its declared
default (an expression of t and the parameters, the generated ``default_inputs(t, p)``), a
constant, a function of t, or a table of (time, value) rows -- linear interpolation between the
rows, the first and last value held before and after them, as ``numpy.interp`` does.  A table's
rows are kinks of the signal, so the simulator ends its integration segments there.
``InputSignals`` resolves the sources given by name against a model and evaluates the whole
input vector ``u`` at a time.
"""

from __future__ import annotations

import csv
import math
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from .diagnostics import BgcError, Diagnostic
from .suggest import unknown

__all__ = ["InputTable", "InputSignals", "InputSource", "read_table"]


class InputError(BgcError):
    """A bad input source: an unknown name, a table that is not (time, value) rows."""

    def __init__(self, message: str):
        super().__init__([Diagnostic(message, None)])


@dataclass(frozen=True)
class InputTable:
    """An input given as a table: linear interpolation between rows, the ends held."""

    times: np.ndarray  # increasing
    values: np.ndarray

    @classmethod
    def of(cls, rows, what: str = "an input table") -> InputTable:
        """A table from rows (time, value): an array-like of shape (k, 2), k >= 1, times increasing."""
        data = np.asarray(rows, dtype=float)
        if data.ndim != 2 or data.shape[1] != 2 or len(data) == 0:
            raise InputError(f"{what}: expected rows (time, value), got an array of shape {data.shape}")
        if not np.all(np.isfinite(data)):
            raise InputError(f"{what}: every time and value must be a finite number")
        if np.any(np.diff(data[:, 0]) <= 0):
            row = int(np.argmax(np.diff(data[:, 0]) <= 0)) + 2
            raise InputError(f"{what}: the times must increase from row to row (row {row})")
        return cls(data[:, 0].copy(), data[:, 1].copy())

    def __call__(self, t: float) -> float:
        return float(np.interp(t, self.times, self.values))


#: what drives one input: a constant, a function of t, an InputTable or its rows (time, value)
InputSource = float | Callable[[float], float] | InputTable | Sequence


def read_table(path: str | Path) -> InputTable:
    """An InputTable from a CSV file of rows time,value (a first row that is not numbers is a header)."""
    try:
        with open(path, newline="", encoding="utf-8") as handle:
            lines = list(csv.reader(handle))
    except OSError as error:
        raise InputError(f"cannot read the input table '{path}': {error.strerror or error}") from None
    rows = []
    for number, line in enumerate(lines, start=1):
        cells = [c.strip() for c in line]
        if not any(cells):
            continue
        values = _numbers(cells)
        if values is None or len(values) != 2:
            if number == 1 and not rows:
                continue  # a header
            raise InputError(f"{path}:{number}: expected a row time,value of two numbers, got '{','.join(line)}'")
        rows.append(values)
    if not rows:
        raise InputError(f"{path}: no rows time,value")
    return InputTable.of(rows, str(path))


class InputSignals:
    """The input vector u(t) of a model: its declared defaults, overridden by sources given by name."""

    def __init__(self, model, sources: Mapping[str, InputSource] | None, p: np.ndarray):
        names = tuple(model.INPUT_NAMES)
        self._model, self._p, self.names = model, p, names
        self._sources: dict[int, Callable[[float], float] | float] = {}
        for name, source in (sources or {}).items():
            if name not in names:
                raise InputError(unknown("input", name, names))
            self._sources[names.index(name)] = _source(name, source)
        self._defaults = len(self._sources) < len(names)
        self._constant = None if self._defaults or any(callable(s) for s in self._sources.values()) else \
            np.array([self._sources[i] for i in range(len(names))], dtype=float)

    def __call__(self, t: float) -> np.ndarray:
        """u at time t."""
        if self._constant is not None:
            return self._constant
        u = np.array(self._model.default_inputs(t, self._p), dtype=float) if self._defaults else np.empty(
            len(self.names))
        for i, source in self._sources.items():
            u[i] = source(t) if callable(source) else source
        return u

    def tables(self) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray] | None:
        """The sources as the C runtime reads them: per input its kind (0 default, 1 constant, 2
        table), row count and offset, and all the tables' times and values; None when a source is
        a Python function (only Python can evaluate it)."""
        n = len(self.names)
        kinds, rows, offsets = np.zeros(n, dtype=np.intc), np.zeros(n, dtype=np.int_), np.zeros(n, dtype=np.int_)
        times: list[float] = []
        values: list[float] = []
        for i, source in self._sources.items():
            if isinstance(source, InputTable):
                kinds[i], rows[i], offsets[i] = 2, len(source.times), len(times)
                times += [float(v) for v in source.times]
                values += [float(v) for v in source.values]
            elif callable(source):
                return None
            else:
                kinds[i], rows[i], offsets[i] = 1, 1, len(times)
                times.append(0.0)
                values.append(float(source))
        return kinds, rows, offsets, np.array(times + [0.0]), np.array(values + [0.0])

    def breaks(self, t0: float, t1: float) -> list[float]:
        """The rows of every table inside (t0, t1): where the signals have kinks."""
        found = {float(b) for s in self._sources.values() if isinstance(s, InputTable) for b in s.times}
        return sorted(b for b in found if t0 < b < t1)


def _source(name: str, source: InputSource):
    """A float, a callable of t, or an InputTable for one input."""
    if isinstance(source, InputTable) or callable(source):
        return source
    if isinstance(source, (int, float, np.floating, np.integer)):
        value = float(source)
        if not math.isfinite(value):
            raise InputError(f"input '{name}': the value must be a finite number, got {value}")
        return value
    return InputTable.of(source, f"the table of input '{name}'")


def _numbers(cells: list[str]) -> list[float] | None:
    try:
        return [float(c) for c in cells if c != ""]
    except ValueError:
        return None
