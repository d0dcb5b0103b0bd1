"""Parameter studies: one compiled model run many times on Dask, the results as an ``xarray.Dataset``.

    import bgc
    from bgc.sweeps import grid
    study = bgc.sweep("models/clutch.bg", grid({"F_c": [3000, 5000, 8000]}), ["t1=event(1)"], t_end=10)
    study["t1"]                     # engagement time over F_c (NaN where the disks never stick)

The runs are a full grid (``grid``), a table of cases (``cases``, ``read_cases``) or random samples
(``sample``, ``parse_sample``); what is kept is a list of quantities (``bgc.sweeps.quantities``,
or their text: ``omega1``, ``at(omega1, 5)``, ``trajectory(omega1)``, ``t1=event(1)``,
``absmax(f1, 50, 60)``).  The study runs on a ``LocalCluster`` of this machine's cores unless a
``client`` or a ``scheduler`` address is given (``bgc.sweeps.engine``).  Needs the 'sweep' extra
(dask.distributed and xarray).
"""

from __future__ import annotations

from collections.abc import Callable, Iterable, Mapping, Sequence
from pathlib import Path

from .engine import ModelBytes, Progress, Settings, require_dask, run_study
from .quantities import Quantity, parse_quantity
from .runs import RunSet, cases, grid, parse_grid, parse_sample, read_cases, sample
from .syntax import SweepError

__all__ = ["sweep", "prepare", "Study", "RunSet", "grid", "cases", "read_cases", "sample", "parse_grid",
           "parse_sample", "parse_quantity", "Progress", "SweepError", "ModelBytes"]


class Study:
    """A study ready to run: the model compiled (and loaded here, to check names), its runs and settings."""

    def __init__(self, model_bytes: ModelBytes, runs: RunSet, settings: Settings):
        self.model_bytes, self.runs, self.settings = model_bytes, runs, settings
        self.model = model_bytes.load()
        _check(self.model, runs, settings)

    def run(self, *, client=None, scheduler: str | None = None, workers: int | None = None,
            batch_size: int | None = None, progress: Callable[[Progress], None] | None = None):
        """Every run on Dask; the Dataset (``bgc.sweeps.results``).  Interrupted (Ctrl-C), it holds what
        finished, the rest marked not run, and its ``interrupted`` attribute is 1."""
        from .results import assemble

        parameters = [self.runs.parameters(k) for k in range(len(self.runs))]
        outcomes, interrupted = run_study(self.model_bytes, self.settings, parameters, client=client,
                                          scheduler=scheduler, workers=workers, batch_size=batch_size,
                                          progress=progress)
        return assemble(self.model, self.runs, self.settings, outcomes, interrupted)


def prepare(model, runs: RunSet | Mapping[str, Sequence[float]], keep: Iterable[Quantity | str], *, t_end: float,
            t_start: float = 0.0, model_name: str | None = None, backend: str = "c",
            parameters: Mapping[str, float] | None = None, inputs: Mapping | None = None,
            initial: Mapping[str, float] | None = None, method: str | None = None, rtol: float = 1e-8,
            atol: float = 1e-10, points: int = 1001) -> Study:
    """Compile ``model`` (a ``.bg`` path, or an ``OdeSystem``) once and check the study against it.

    ``runs`` is a ``RunSet`` or a mapping parameter -> values (a full grid); ``keep`` quantities or
    their text; ``parameters`` are held fixed for every run; the rest is as for ``bgc.simulate``
    (the C backend runs natively by default)."""
    require_dask()
    runset = runs if isinstance(runs, RunSet) else grid(runs)
    quantities = tuple(q if isinstance(q, Quantity) else parse_quantity(q) for q in keep)
    if not quantities:
        raise SweepError("a study must keep something: give at least one quantity (--keep)")
    if not t_end > t_start:
        raise SweepError(f"--t-end must be after the start time {t_start:g} s, got {t_end:g}")
    system = _system(model, model_name, [*runset.names, *(parameters or {})])
    settings = Settings(float(t_end), quantities, float(t_start), dict(parameters or {}), dict(inputs or {}),
                        dict(initial or {}), method, rtol, atol, points)
    return Study(ModelBytes.from_system(system, backend), runset, settings)


def sweep(model, runs: RunSet | Mapping[str, Sequence[float]], keep: Iterable[Quantity | str], *, t_end: float,
          client=None, scheduler: str | None = None, workers: int | None = None, batch_size: int | None = None,
          progress: Callable[[Progress], None] | None = None, **options):
    """Run ``model`` once per run of ``runs`` and keep ``keep`` of each: an ``xarray.Dataset``.

    ``options`` are those of ``prepare`` (``t_start``, ``backend``, ``parameters``, ``method``, ...).
    The same study gives the same Dataset whatever the cluster: the runs' parameters are fixed
    before any runs, and the results are placed by run index."""
    study = prepare(model, runs, keep, t_end=t_end, **options)
    return study.run(client=client, scheduler=scheduler, workers=workers, batch_size=batch_size, progress=progress)


def _system(model, model_name: str | None, names: Sequence[str]):
    """The model's system, the derived parameters among ``names`` made tunable."""
    from ..ode import OdeSystem
    from ..pipeline import derived_parameters, make_tunable

    if isinstance(model, OdeSystem):
        return make_tunable(model, [n for n in names if n in derived_parameters(model)])
    from ..api import compile_overridable

    return compile_overridable(str(Path(model)), model_name, names)


def _check(model, runs: RunSet, settings: Settings) -> None:
    """Every swept and fixed parameter exists, every quantity can be had: before any run starts."""
    from ..simulate import SimulationError, parameter_vector

    try:
        parameter_vector(model, {**settings.parameters, **runs.parameters(0)} if len(runs) else settings.parameters)
    except SimulationError as error:
        raise SweepError(error.diagnostics[0].message) from None
    names = [q.name for q in settings.quantities]
    for name in names:
        if names.count(name) > 1:
            raise SweepError(f"--keep: two quantities are named '{name}'; name one of them (NAME=...)")
        if name in ("status", "error", "run", "time", "case", *runs.names):
            raise SweepError(f"--keep: the name '{name}' is taken by the study's table; name the quantity (NAME=...)")
    for quantity in settings.quantities:
        quantity.check(model, settings.t_start, settings.t_end)
