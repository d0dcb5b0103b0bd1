"""``bgc sweep``: a parameter study of a model on Dask (argparse wiring, progress, output)."""

from __future__ import annotations

import sys

__all__ = ["add_sweep_command", "SWEEP_HANDLERS"]


def add_sweep_command(commands, model_arguments, simulation_arguments, input_arguments) -> None:
    sweep = commands.add_parser(
        "sweep", help="run a model many times over a grid, a table of cases or random samples (on Dask)",
        description="Compile the model once and run it for every point of a full grid (--grid, repeatable: the "
                    "product of the axes), every row of a CSV table of cases (--cases) or --n random samples "
                    "(--sample, with --seed), keeping for each run the quantities of --keep. The runs go to a Dask "
                    "LocalCluster on this machine's cores, or to the cluster of --scheduler; workers get the compiled "
                    "model as bytes. A failed run is recorded with its message and the study goes on; Ctrl-C keeps "
                    "what finished. The same study and seed give the same table on any cluster. Results: -o "
                    "FILE.nc (netCDF), FILE.csv or FILE.parquet; without -o the per-run values are printed as CSV. "
                    "Needs the 'sweep' extra: pip install 'bgc[sweep]'.")
    model_arguments(sweep)
    simulation_arguments(sweep)
    input_arguments(sweep)
    for action in sweep._actions:  # a study runs natively in C unless told otherwise
        if action.dest == "backend":
            action.default, action.help = "c", "compiled C, run natively (default), or the generated Python module"
    sweep.add_argument("--t-start", type=float, default=0.0, metavar="T", help="start time (default 0)")
    runs = sweep.add_argument_group("runs (one kind)")
    runs.add_argument("--grid", action="append", default=[], metavar="NAME=START:STOP:COUNT|NAME=V1,V2,...",
                      help="an axis of a full grid: COUNT evenly spaced values from START to STOP, or a list; "
                           "repeatable (every combination is run)")
    runs.add_argument("--cases", metavar="FILE.csv",
                      help="one run per row: a header of parameter names (and optionally 'case', a label)")
    runs.add_argument("--sample", action="append", default=[], metavar="NAME=DIST(A, B)",
                      help="draw a parameter: normal(MEAN, SD), uniform(LOW, HIGH), loguniform(LOW, HIGH); SD "
                           "or a half-width as a percentage of the first (normal(1e-3, 5%%), uniform(1e-3, 5%%)); "
                           "repeatable")
    runs.add_argument("--n", type=int, metavar="N", help="with --sample: the number of runs")
    runs.add_argument("--seed", type=int, default=0, help="with --sample: the generator's seed (default 0)")
    sweep.add_argument("--keep", action="append", default=[], required=True, metavar="[NAME=]QUANTITY",
                       help="what to keep of each run (repeatable): VAR or final(VAR), at(VAR, T), trajectory(VAR) "
                            "(on the --points grid), event(K[, N]) (time of the N-th firing of the model's K-th "
                            "event), max|min|mean|absmax|absmin(VAR[, T0, T1]) (over the run or T0 < t < T1)")
    sweep.add_argument("-o", "--out", metavar="FILE", help="write the results: .nc (netCDF), .csv or .parquet")
    engine = sweep.add_argument_group("engine")
    engine.add_argument("--scheduler", metavar="tcp://HOST:PORT",
                        help="an existing Dask scheduler (default: a LocalCluster on this machine)")
    engine.add_argument("--workers", type=int, metavar="N",
                        help="worker processes of the LocalCluster (default: the number of cores)")
    engine.add_argument("--batch-size", type=int, metavar="N",
                        help="runs per Dask task (default: about eight tasks per worker thread)")
    engine.add_argument("--no-progress", action="store_true", help="no progress bar on standard error")


def _runset(args):
    from .sweeps import SweepError, parse_grid, parse_sample, read_cases

    kinds = [option for option, given in (("--grid", args.grid), ("--cases", args.cases), ("--sample", args.sample))
             if given]
    if len(kinds) != 1:
        raise SweepError("give the runs one way: --grid, --cases or --sample" +
                         (f" (got {' and '.join(kinds)})" if kinds else ""))
    if args.n is not None and not args.sample:
        raise SweepError("--n is the number of samples: it goes with --sample")
    if args.grid:
        return parse_grid(args.grid)
    if args.cases:
        return read_cases(args.cases)
    if args.n is None:
        raise SweepError("--sample needs --n, the number of runs")
    return parse_sample(args.sample, args.n, args.seed)


def _check_engine(args) -> None:
    from .sweeps import SweepError

    if args.workers is not None and args.workers < 1:
        raise SweepError(f"--workers must be at least 1, got {args.workers}")
    if args.batch_size is not None and args.batch_size < 1:
        raise SweepError(f"--batch-size must be at least 1, got {args.batch_size}")
    if args.scheduler is not None and args.workers is not None:
        raise SweepError("--workers sizes the LocalCluster; an existing --scheduler has its own workers")
    if args.points < 2:
        raise SweepError(f"--points must be at least 2, got {args.points}")


def _sweep(args) -> int:
    from .cli import _assignments, _input_sources, check_writable
    from .sweeps import prepare
    from .sweeps.engine import require_dask
    from .sweeps.results import check_output, scalar_table, write

    require_dask()
    _check_engine(args)
    if args.out:
        check_output(args.out)
        check_writable(args.out, "-o")
    study = prepare(args.model, _runset(args), args.keep, t_end=args.t_end, t_start=args.t_start,
                    model_name=args.model_name, backend=args.backend, parameters=_assignments(args.set),
                    inputs=_input_sources(args.input), method=args.method, rtol=args.rtol, atol=args.atol,
                    points=args.points)
    bar = None if args.no_progress or not sys.stderr.isatty() else _Bar(sys.stderr)
    dataset = study.run(scheduler=args.scheduler, workers=args.workers, batch_size=args.batch_size,
                        progress=bar)
    if bar is not None:
        bar.close()
    failed = int((dataset["status"] == 1).sum())
    if args.out:
        write(dataset, args.out)
    else:
        scalar_table(dataset).to_csv(sys.stdout, index=False)
    done = int((dataset["status"] == 0).sum())
    where = f": written to {args.out}" if args.out else ""
    sys.stderr.write(f"bgc: {done + failed} of {len(study.runs)} runs, {failed} failed{where}\n")
    if dataset.attrs["interrupted"]:
        sys.stderr.write("bgc: interrupted: the runs that finished are kept\n")
        return 130
    return 0


class _Bar:
    """Runs done and failed of the total and the estimated time left, on one terminal line."""

    WIDTH = 30

    def __init__(self, stream):
        self.stream, self.shown = stream, False

    def __call__(self, progress) -> None:
        filled = int(self.WIDTH * progress.done / max(progress.total, 1))
        left = progress.remaining
        eta = f"{left:.0f} s left" if left != float("inf") else "--"
        self.stream.write(f"\r[{'#' * filled}{'.' * (self.WIDTH - filled)}] {progress.done}/{progress.total} runs, "
                          f"{progress.failed} failed, {eta}   ")
        self.stream.flush()
        self.shown = True

    def close(self) -> None:
        if self.shown:
            self.stream.write("\n")


SWEEP_HANDLERS = {"sweep": _sweep}
