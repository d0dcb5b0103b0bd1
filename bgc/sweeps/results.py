"""A study's outcomes as an ``xarray.Dataset``, and the files the command line writes.

Dimensions are the grid's axes (a full grid) or ``run`` (cases, samples), plus ``time`` for kept
trajectories.  The swept parameters are coordinates (with their units and how their values were
made); ``status`` (0 done, 1 failed, 2 not run: the study was interrupted) and ``error`` (the
simulation's message) say what became of each run; failed runs hold NaN.  Attributes carry the
model's identity, the bgc version, the run settings and the values of the parameters held fixed.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from pathlib import Path

import numpy as np

from .. import __version__
from .engine import Outcome, Settings
from .quantities import EventTime, Quantity
from .runs import RunSet
from .syntax import SweepError

__all__ = ["assemble", "write", "scalar_table", "FORMATS", "DONE", "FAILED", "NOT_RUN"]

DONE, FAILED, NOT_RUN = 0, 1, 2
#: output file suffix -> what writes it
FORMATS = (".nc", ".csv", ".parquet")


def assemble(model, runset: RunSet, settings: Settings, outcomes: Mapping[int, Outcome],
             interrupted: bool = False):
    """The Dataset of a study from its outcomes by run index (every run of ``runset`` in order)."""
    import xarray as xr

    dims, shape, coords = _layout(model, runset)
    n = len(runset)
    status = np.full(n, NOT_RUN, dtype=np.int8)
    errors = np.full(n, "not run: the study was interrupted" if interrupted else "", dtype=object)
    data = {}
    grid = settings.grid
    for quantity in settings.quantities:
        data[quantity.name] = np.full((n, len(grid)) if quantity.per_instant else (n,), math.nan)
    for index, outcome in outcomes.items():
        status[index] = FAILED if outcome.error else DONE
        errors[index] = outcome.error
        for name, value in outcome.values.items():
            data[name][index] = value
    variables = {}
    for quantity in settings.quantities:
        values = data[quantity.name]
        extra = ("time",) if quantity.per_instant else ()
        values = values.reshape(shape + values.shape[1:])
        variables[quantity.name] = (dims + extra, values, _attributes(model, quantity))
    variables["status"] = (dims, status.reshape(shape), {"long_name": "0: done, 1: failed, 2: not run"})
    variables["error"] = (dims, errors.astype(str).reshape(shape), {"long_name": "the simulation's error message"})
    if any(q.per_instant for q in settings.quantities):
        coords["time"] = ("time", grid, {"units": "s", "long_name": "the run's output grid"})
    dataset = xr.Dataset(variables, coords=coords)
    dataset.attrs.update(_metadata(model, runset, settings, interrupted))
    return dataset


def _layout(model, runset: RunSet):
    """(dims, shape, coords): grid axes, or one ``run`` dimension with the parameters along it."""
    if runset.axes:
        dims = tuple(name for name, _ in runset.axes)
        shape = tuple(len(values) for _, values in runset.axes)
        coords = {name: (name, np.array(values), _parameter_attributes(model, runset, name))
                  for name, values in runset.axes}
        return dims, shape, coords
    coords = {"run": ("run", np.arange(len(runset)))}
    for k, name in enumerate(runset.names):
        coords[name] = ("run", runset.values[:, k].copy(), _parameter_attributes(model, runset, name))
    if runset.labels:
        coords["case"] = ("run", np.array(runset.labels, dtype=object).astype(str))
    return ("run",), (len(runset),), coords


def _parameter_attributes(model, runset: RunSet, name: str) -> dict:
    names = tuple(model.PARAMETER_NAMES)
    attributes = {"values": runset.description.get(name, "")}
    if name in names:
        k = names.index(name)
        attributes.update(units=model.PARAMETER_UNITS[k] or "1", long_name=model.PARAMETER_DESCRIPTIONS[k] or name)
    return attributes


def _attributes(model, quantity: Quantity) -> dict:
    if isinstance(quantity, EventTime):
        description = model.EVENT_DESCRIPTIONS[quantity.event - 1]
        return {"units": "s", "long_name": f"time of firing {quantity.occurrence} of {description}",
                "quantity": quantity.text()}
    variable = quantity.variable
    units, description = "", ""
    for names, unit_table, descriptions in (
            (model.STATE_NAMES, model.STATE_UNITS, model.STATE_DESCRIPTIONS),
            (model.OUTPUT_NAMES, model.OUTPUT_UNITS, model.OUTPUT_DESCRIPTIONS),
            (model.INPUT_NAMES, model.INPUT_UNITS, model.INPUT_DESCRIPTIONS),
            (model.MODE_NAMES, ("1",) * len(model.MODE_NAMES), model.MODE_DESCRIPTIONS)):
        if variable in names:
            k = tuple(names).index(variable)
            units, description = unit_table[k], descriptions[k]
    return {"units": units or "1", "long_name": description or variable, "quantity": quantity.text()}


def _metadata(model, runset: RunSet, settings: Settings, interrupted: bool) -> dict:
    """bgc's attributes: the model, the run settings, the fixed parameters (netCDF-safe: str and numbers)."""
    fixed = {name: float(value) for name, value in
             zip(model.PARAMETER_NAMES, _fixed_parameters(model, settings), strict=True) if name not in runset.names}
    attributes = {"bgc_version": __version__, "model": model.MODEL_NAME, "model_description": model.MODEL_DESCRIPTION,
                  "source_path": model.SOURCE_PATH, "source_sha256": model.SOURCE_SHA256,
                  "backend": getattr(model, "BACKEND", "python"), "runs": len(runset), "run_set": runset.kind,
                  "t_start": settings.t_start, "t_end": settings.t_end, "method": settings.method or "default",
                  "rtol": settings.rtol, "atol": settings.atol, "points": settings.points,
                  "swept_parameters": " ".join(runset.names), "interrupted": int(interrupted)}
    if runset.seed is not None:
        attributes["seed"] = runset.seed
    attributes.update({f"parameter {name}": value for name, value in fixed.items()})
    return attributes


def _fixed_parameters(model, settings: Settings) -> np.ndarray:
    from ..simulate import parameter_vector

    return parameter_vector(model, settings.parameters)


def scalar_table(dataset):
    """The per-run values (no trajectories) as a pandas DataFrame, one row per run."""
    scalars = [name for name, v in dataset.data_vars.items() if "time" not in v.dims]
    return _ordered(dataset[scalars].to_dataframe().reset_index(), dataset)


def _ordered(frame, dataset):
    """Columns in the order of the study: dimensions, the parameters and labels along them, the values."""
    first = [*dataset.dims, *(name for name in dataset.coords if name not in dataset.dims)]
    columns = [c for c in first if c in frame.columns]
    return frame[columns + [c for c in frame.columns if c not in columns]]


def write(dataset, path: str | Path) -> None:
    """``.nc``: netCDF (scipy's netCDF-3 writer, no extra package); ``.csv``: one row per run and, with
    trajectories, per instant; ``.parquet``: the same table (needs pyarrow or fastparquet)."""
    path = Path(path)
    suffix = path.suffix.lower()
    if suffix == ".nc":
        dataset.to_netcdf(path, engine="scipy")
    elif suffix == ".csv":
        _table(dataset).to_csv(path, index=False)
    elif suffix == ".parquet":
        _table(dataset).to_parquet(path, index=False)
    else:
        raise SweepError(f"-o {path}: unknown format '{path.suffix}'; expected one of {', '.join(FORMATS)}")


def check_output(path: str) -> None:
    """-o's format is known and its writer installed: said before the study runs, not after."""
    import importlib.util

    suffix = Path(path).suffix.lower()
    if suffix not in FORMATS:
        raise SweepError(f"-o {path}: unknown format '{Path(path).suffix}'; expected one of {', '.join(FORMATS)}")
    if suffix == ".parquet" and not any(importlib.util.find_spec(m) for m in ("pyarrow", "fastparquet")):
        raise SweepError(f"-o {path}: writing Parquet needs pyarrow (pip install pyarrow); "
                         ".nc and .csv need nothing more")


def _table(dataset):
    if any("time" in v.dims for v in dataset.data_vars.values()):
        return _ordered(dataset.to_dataframe().reset_index(), dataset)
    return scalar_table(dataset)
