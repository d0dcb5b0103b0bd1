"""The runs of a study: a full grid, a table of cases, or random samples; each a set of parameter values.

A ``RunSet`` is made in the client, before any run: every run's parameters are fixed here (samples
drawn from one seeded generator in run order), so the study's table does not depend on how many
workers run it or in which order the runs finish.
"""

from __future__ import annotations

import csv
import itertools
import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from .syntax import NAME, Call, Percent, SweepError, parse_call, parse_values, split_assignment

__all__ = ["RunSet", "grid", "cases", "read_cases", "sample", "parse_grid", "parse_sample", "DISTRIBUTIONS"]

#: the distributions of ``--sample`` and their arguments (a percentage is relative to the first)
DISTRIBUTIONS = {"normal": "MEAN, SD or SD%", "uniform": "LOW, HIGH or NOMINAL, HALF-WIDTH%",
                 "loguniform": "LOW, HIGH"}


@dataclass(frozen=True)
class RunSet:
    """The parameter values of every run, in run order, and how they are laid out.

    ``axes`` are the grid's (name, values) in order, the last varying fastest, for a grid; empty for
    cases and samples (one dimension ``run``).  ``labels`` name the cases (``case`` column)."""

    names: tuple[str, ...]
    values: np.ndarray  # (runs, len(names))
    axes: tuple[tuple[str, tuple[float, ...]], ...] = ()
    labels: tuple[str, ...] = ()
    kind: str = "cases"
    description: Mapping[str, str] = field(default_factory=dict)  # parameter -> how its values were made
    seed: int | None = None  # of the generator that drew the samples

    def __len__(self) -> int:
        return len(self.values)

    def parameters(self, k: int) -> dict[str, float]:
        return {name: float(v) for name, v in zip(self.names, self.values[k], strict=True)}


def grid(axes: Mapping[str, Sequence[float]] | Sequence[tuple[str, Sequence[float]]]) -> RunSet:
    """Every combination of the axes' values (the last axis varying fastest)."""
    items = tuple((name, tuple(float(v) for v in values)) for name, values in
                  (axes.items() if isinstance(axes, Mapping) else axes))
    _check_names([name for name, _ in items], "a grid axis")
    for name, values in items:
        if not values:
            raise SweepError(f"grid axis '{name}' has no values")
    values = np.array(list(itertools.product(*(v for _, v in items))), dtype=float).reshape(-1, len(items))
    return RunSet(tuple(n for n, _ in items), values, items, kind="grid",
                  description={n: f"grid of {len(v)} values" for n, v in items})


def cases(table: Mapping[str, Sequence[float]], labels: Sequence[str] = ()) -> RunSet:
    """One run per row of ``table`` (parameter -> a column of values), optionally labelled."""
    names = tuple(table)
    _check_names(names, "a case column")
    lengths = {len(column) for column in table.values()} | ({len(labels)} if labels else set())
    if len(lengths) > 1:
        raise SweepError(f"the case columns have different lengths {sorted(lengths)}")
    runs = lengths.pop() if lengths else 0
    values = np.array([[float(table[n][k]) for n in names] for k in range(runs)], dtype=float).reshape(runs, len(names))
    if not np.all(np.isfinite(values)):
        raise SweepError("every case value must be a finite number")
    return RunSet(names, values, labels=tuple(str(label) for label in labels), kind="cases",
                  description={n: "case table" for n in names})


def read_cases(path: str | Path) -> RunSet:
    """A CSV table of cases: a header of parameter names (and optionally ``case``, the runs' labels),
    one run per row."""
    path = Path(path)
    with open(path, newline="", encoding="utf-8") as handle:
        rows = [row for row in csv.reader(handle) if row and any(cell.strip() for cell in row)]
    if len(rows) < 2:
        raise SweepError(f"--cases {path}: expected a header of parameter names and at least one row")
    header = [cell.strip() for cell in rows[0]]
    for name in header:
        if not NAME.fullmatch(name):
            raise SweepError(f"--cases {path}: column '{name}' of the header is not a parameter name")
    table: dict[str, list[float]] = {name: [] for name in header if name != "case"}
    labels = []
    for line, row in enumerate(rows[1:], start=2):
        if len(row) != len(header):
            raise SweepError(f"--cases {path}:{line}: {len(row)} values for the {len(header)} columns of the header")
        for name, cell in zip(header, row, strict=True):
            if name == "case":
                labels.append(cell.strip())
                continue
            try:
                value = float(cell)
            except ValueError:
                raise SweepError(f"--cases {path}:{line}: '{cell.strip()}' in column '{name}' "
                                 "is not a number") from None
            if not math.isfinite(value):
                raise SweepError(f"--cases {path}:{line}: the value of '{name}' must be a finite number")
            table[name].append(value)
    if len(set(header)) != len(header):
        raise SweepError(f"--cases {path}: a column appears twice in the header")
    return cases(table, labels)


def sample(distributions: Mapping[str, Call], n: int, seed: int) -> RunSet:
    """``n`` runs with each parameter drawn from its distribution, from one generator seeded by
    ``seed``: parameter after parameter in the given order, ``n`` draws each."""
    if n < 1:
        raise SweepError(f"--n must be at least 1, got {n}")
    _check_names(list(distributions), "a sampled parameter")
    generator = np.random.Generator(np.random.PCG64(seed))
    columns = [_draw(generator, name, call, n) for name, call in distributions.items()]
    values = np.column_stack(columns) if columns else np.zeros((n, 0))
    return RunSet(tuple(distributions), values, kind="sample",
                  description={name: _describe(call) for name, call in distributions.items()}, seed=int(seed))


def parse_grid(items: Sequence[str]) -> RunSet:
    """``--grid NAME=START:STOP:COUNT`` or ``NAME=V1,V2,...`` options: their full grid."""
    axes = [(name, parse_values(rest, f"--grid {name}")) for name, rest in
            (split_assignment(item, "--grid") for item in items)]
    return grid(axes)


def parse_sample(items: Sequence[str], n: int, seed: int) -> RunSet:
    """``--sample NAME=normal(MEAN, SD)`` (and uniform, loguniform) options, ``n`` draws."""
    distributions = {}
    for item in items:
        name, rest = split_assignment(item, "--sample")
        if name in distributions:
            raise SweepError(f"--sample: '{name}' is sampled twice")
        distributions[name] = _checked(parse_call(rest, f"--sample {name}", DISTRIBUTIONS), f"--sample {item}")
    return sample(distributions, n, seed)


def _checked(call: Call, what: str) -> Call:
    """Two arguments, numbers; only the second may be a percentage; spreads positive."""
    arguments = call.arguments
    if len(arguments) != 2 or not isinstance(arguments[0], float) or isinstance(arguments[1], str):
        raise SweepError(f"{what}: {call.function} takes two numbers ({DISTRIBUTIONS[call.function]})")
    first, second = arguments
    spread = second.value if isinstance(second, Percent) else second
    if call.function == "normal" and not spread > 0:
        raise SweepError(f"{what}: the standard deviation must be positive")
    if call.function != "normal" and isinstance(second, Percent) and not spread > 0:
        raise SweepError(f"{what}: the half-width must be positive")
    if call.function == "loguniform" and (isinstance(second, Percent) or not 0 < first < second):
        raise SweepError(f"{what}: loguniform takes 0 < LOW < HIGH")
    if call.function == "uniform" and not isinstance(second, Percent) and not first < second:
        raise SweepError(f"{what}: uniform takes LOW < HIGH")
    return call


def _bounds(call: Call) -> tuple[float, float]:
    """(mean, sd) of a normal, (low, high) of the others, percentages made absolute."""
    first, second = call.arguments
    if isinstance(second, Percent):
        spread = abs(first) * second.value / 100.0
        return (first, spread) if call.function == "normal" else (first - spread, first + spread)
    return first, second


def _draw(generator: np.random.Generator, name: str, call: Call, n: int) -> np.ndarray:
    a, b = _bounds(call)
    if call.function == "normal":
        return generator.normal(a, b, n)
    if call.function == "uniform":
        return generator.uniform(a, b, n)
    return np.exp(generator.uniform(math.log(a), math.log(b), n))


def _describe(call: Call) -> str:
    shown = ", ".join(f"{a.value:g}%" if isinstance(a, Percent) else f"{a:g}" for a in call.arguments)
    return f"{call.function}({shown})"


def _check_names(names: Sequence[str], what: str) -> None:
    seen = set()
    for name in names:
        if not NAME.fullmatch(name):
            raise SweepError(f"{what} '{name}' is not a parameter name")
        if name in seen:
            raise SweepError(f"{what} '{name}' appears twice")
        seen.add(name)
