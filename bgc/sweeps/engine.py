"""Running a study's runs on Dask: the compiled model shipped as bytes, runs batched into tasks.

The model is compiled once, in the client.  ``ModelBytes`` carries its generated Python module and
(C backend) its shared library as bytes: it pickles, so it reaches workers that share no file system
with the client; a worker writes the two files into a private directory and loads them once per
process (``ModelBytes.load``).  The runs go out in batches of consecutive runs (one task each), so
Dask's per-task cost is spread over many runs; a batch returns one outcome per run, a simulation
error being an outcome, not an exception.  The client scatters the model to every worker once and
collects the batches as they finish: the table is filled by run index, so it does not depend on the
number of workers or on the order of completion.
"""

from __future__ import annotations

import atexit
import hashlib
import math
import os
import shutil
import tempfile
import time
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from ..diagnostics import BgcError
from .quantities import Quantity, Trajectory
from .syntax import SweepError

__all__ = ["ModelBytes", "Settings", "Outcome", "Progress", "run_batch", "run_study", "local_cluster", "batches",
           "require_dask", "INSTALL_HINT"]

INSTALL_HINT = "pip install 'bgc[sweep]'"
#: how long to try to reach a --scheduler before saying it is not there
CONNECT_TIMEOUT = "10s"


def require_dask() -> None:
    """dask.distributed and xarray are the 'sweep' extra: without them, one line saying so."""
    import importlib.util

    missing = [name for name in ("distributed", "xarray") if importlib.util.find_spec(name) is None]
    if missing:
        raise SweepError(f"bgc sweep needs {' and '.join(missing)} (dask.distributed runs the study, xarray holds "
                         f"its results): {INSTALL_HINT}")


# ---- the compiled model, as bytes --------------------------------------------------------------

@dataclass(frozen=True)
class ModelBytes:
    """A compiled model that pickles: the generated module's source and the shared library's bytes."""

    model_name: str
    prefix: str
    module_file: str
    module_source: bytes
    library_file: str | None
    library: bytes | None
    digest: str = field(default="")

    def __post_init__(self):
        if not self.digest:  # the key of the per-process cache: the content itself
            library = self.library or b""
            object.__setattr__(self, "digest", hashlib.sha256(self.module_source + b"\0" + library).hexdigest())

    @classmethod
    def from_system(cls, system, backend: str = "c", cache_dir: str | Path | None = None) -> ModelBytes:
        """Generate and (C) build ``system`` once, here, and read what a worker needs to load it."""
        from ..build import build_artifacts

        built = build_artifacts(system, backend, cache_dir)
        library = built.library.read_bytes() if built.library is not None else None
        return cls(built.module.stem, built.prefix, built.module.name, built.module.read_bytes(),
                   built.library.name if built.library is not None else None, library)

    def load(self):
        """The model loaded in this process (once per process: later calls return the same object)."""
        loaded = _LOADED.get(self.digest)
        if loaded is None:
            loaded = _LOADED[self.digest] = self._load()
        return loaded

    def _load(self):
        from ..build import CModel, load_python_module

        directory = _private_directory() / self.digest[:32]
        directory.mkdir(parents=True, exist_ok=True)
        module_path = directory / self.module_file
        module_path.write_bytes(self.module_source)
        module = load_python_module(module_path)
        if self.library is None:
            return module
        library_path = directory / self.library_file
        library_path.write_bytes(self.library)
        return CModel(library_path, module, self.prefix)


_LOADED: dict[str, object] = {}
_DIRECTORY: list[Path] = []


def _private_directory() -> Path:
    """A directory of this process's own, removed when it exits."""
    if not _DIRECTORY:
        path = Path(tempfile.mkdtemp(prefix=f"bgc-sweep-{os.getpid()}-"))
        atexit.register(shutil.rmtree, path, True)
        _DIRECTORY.append(path)
    return _DIRECTORY[0]


# ---- one batch of runs, on a worker ------------------------------------------------------------

@dataclass(frozen=True)
class Settings:
    """What every run of a study shares: the span, the solver, the fixed parameters, what to keep."""

    t_end: float
    quantities: tuple[Quantity, ...]
    t_start: float = 0.0
    parameters: Mapping[str, float] = field(default_factory=dict)
    inputs: Mapping = field(default_factory=dict)
    initial: Mapping[str, float] = field(default_factory=dict)
    method: str | None = None
    rtol: float = 1e-8
    atol: float = 1e-10
    points: int = 1001

    @property
    def grid(self) -> np.ndarray:
        """The run's output grid (what ``bgc.simulate`` reports besides the events)."""
        return np.linspace(self.t_start, self.t_end, max(self.points, 2))


@dataclass(frozen=True)
class Outcome:
    """One run's result: the kept values by quantity name, or the simulation's error message."""

    index: int
    values: Mapping[str, object]
    error: str = ""


def run_batch(model: ModelBytes, settings: Settings, runs: Sequence[tuple[int, Mapping[str, float]]]) -> list[Outcome]:
    """Simulate each (index, parameters) of ``runs`` with the model loaded in this process."""
    loaded = model.load()
    return [_run_one(loaded, settings, index, parameters) for index, parameters in runs]


def _run_one(loaded, settings: Settings, index: int, parameters: Mapping[str, float]) -> Outcome:
    from ..simulate import simulate

    try:
        result = simulate(loaded, settings.t_end, t_start=settings.t_start,
                          parameters={**settings.parameters, **parameters}, inputs=settings.inputs or None,
                          initial=settings.initial or None, method=settings.method, rtol=settings.rtol,
                          atol=settings.atol, points=settings.points)
        grid = settings.grid
        values = {q.name: q.value(result, grid) if isinstance(q, Trajectory) else q.value(result)
                  for q in settings.quantities}
    except BgcError as error:
        return Outcome(index, {}, "; ".join(d.message for d in error.diagnostics))
    except (ArithmeticError, ValueError, np.linalg.LinAlgError) as error:
        return Outcome(index, {}, f"simulation failed: {type(error).__name__}: {error}")
    return Outcome(index, values)


# ---- the study, from the client ----------------------------------------------------------------

@dataclass
class Progress:
    """How far a study is: runs done (failed among them) of ``total``, and the time so far."""

    total: int
    done: int = 0
    failed: int = 0
    started: float = field(default_factory=time.monotonic)

    @property
    def elapsed(self) -> float:
        return time.monotonic() - self.started

    @property
    def remaining(self) -> float:
        """Estimated seconds left, from the rate so far (inf before the first batch)."""
        return self.elapsed * (self.total - self.done) / self.done if self.done else math.inf


def batches(total: int, threads: int, batch_size: int | None = None) -> list[range]:
    """Consecutive runs in batches: ``batch_size``, or about eight batches per worker thread (enough
    to balance the load and show progress, few enough that a task's cost is small against its runs)."""
    size = batch_size or max(1, min(1000, math.ceil(total / (8 * max(threads, 1)))))
    return [range(start, min(start + size, total)) for start in range(0, total, size)]


def run_study(model: ModelBytes, settings: Settings, runs: Sequence[Mapping[str, float]], *, client=None,
              scheduler: str | None = None, workers: int | None = None, batch_size: int | None = None,
              progress: Callable[[Progress], None] | None = None) -> tuple[dict[int, Outcome], bool]:
    """Every run on Dask: ``client``, or a Client of ``scheduler``'s address, or a LocalCluster of
    ``workers`` processes (default: this machine's cores), one thread each.  Returns the outcomes by
    run index and whether the study was interrupted (Ctrl-C: what finished is kept)."""
    require_dask()
    from distributed import Client

    owned = []
    try:
        if client is None:
            if scheduler is not None:
                client = _connect(Client, scheduler)
            else:
                cluster = local_cluster(workers or os.cpu_count() or 1)
                owned.append(cluster)
                client = Client(cluster)
            owned.insert(0, client)
        return _collect(client, model, settings, runs, batch_size, progress)
    finally:
        for resource in owned:
            resource.close()


def local_cluster(workers: int):
    """The LocalCluster of a study on this machine: ``workers`` processes of one thread each, with
    no dashboard and no sampling profiler (a study's workers only run simulations)."""
    import dask
    from distributed import LocalCluster

    with dask.config.set({"distributed.worker.profile.enabled": False}):
        return LocalCluster(n_workers=workers, threads_per_worker=1, processes=True, dashboard_address=None)


def _connect(client_class, address: str):
    try:
        return client_class(address, timeout=CONNECT_TIMEOUT)
    except (OSError, ValueError) as error:  # refused, timed out, or not an address
        raise SweepError(f"--scheduler {address}: cannot connect to a Dask scheduler there ({error})") from None


def _collect(client, model, settings, runs, batch_size, progress) -> tuple[dict[int, Outcome], bool]:
    from distributed import as_completed

    threads = sum(client.nthreads().values())
    shared = client.scatter(model, broadcast=True, hash=True)
    token = hashlib.sha256(f"{model.digest}{time.time_ns()}{os.getpid()}".encode()).hexdigest()[:12]
    futures = {}
    for k, batch in enumerate(batches(len(runs), threads, batch_size)):
        work = [(i, dict(runs[i])) for i in batch]
        future = client.submit(run_batch, shared, settings, work, key=f"bgc-sweep-{token}-{k}", pure=False)
        futures[future] = batch
    state, outcomes = Progress(len(runs)), {}
    pending = as_completed(list(futures), with_results=True, raise_errors=False)  # results fetched as they finish
    try:
        for future, result in pending:
            for outcome in _outcomes(future, result, futures[future]):
                outcomes[outcome.index] = outcome
                state.done += 1
                state.failed += bool(outcome.error)
            if progress is not None:
                progress(state)
    except KeyboardInterrupt:
        client.cancel(list(futures))
        return outcomes, True
    return outcomes, False


def _outcomes(future, result, batch: range) -> list[Outcome]:
    """The batch's outcomes; if the task itself failed (a worker lost, a library that does not load
    there), each run fails with the reason, and the study goes on."""
    if future.status == "error" or isinstance(result, BaseException):
        error = result[1] if isinstance(result, tuple) else result  # (type, exception, traceback) of an error
        message = f"the task failed on the cluster: {type(error).__name__}: {error}"
        return [Outcome(i, {}, message) for i in batch]
    return result
