"""Throughput of parameter studies on Dask (``bgc.sweep``) against a plain Python loop over ``bgc.simulate``.

For each model, ``RUNS`` runs over a grid of one parameter, each kept to its final states and
outputs, on the C backend's native runtime:

- loop: ``bgc.simulate`` called once per run in this process, the final values read off each result;
- Dask, 1 and 2 workers: the same study (``bgc.sweeps.prepare(...).run(client=...)``) on a
  ``LocalCluster`` of worker processes, one thread each, started before the clock starts (its start
  is reported apart): the model shipped to the workers as bytes, the runs batched into tasks.

The study's table must equal the loop's values bit for bit before any time counts.  Throughput is
runs per second (median over the repeats); the engine's per-run overhead is the 1-worker cost less
the loop's, per run, in CPU time (the client's and the workers' processes), and is set against a
10 ms run.  On a machine whose cores are busy with other work, the 2-worker figure can only show what
the free cores allow: the load average is printed with the results.
"""

from __future__ import annotations

import os
import statistics
import time

import numpy

from .harness import ROOT, Config, Section, Table, fmt_ratio, fmt_time, ratio

__all__ = ["run", "CASES", "RUNS", "POINTS"]

RUNS, QUICK_RUNS = 1000, 12
POINTS = 301  # reported instants per run: a run of 5 to 10 ms on the chapter's machines
#: (model, title, t_end, fixed parameters, the swept parameter and its range)
CASES = (
    ("shunt_motor", "shunt motor (12.2), 30 s", 30.0, {}, ("R_a", 0.8, 0.95)),
    ("three_tank", "three tank with PID (12.10), 200 s", 200.0, {"scenario": 1.0}, ("K_c", 0.3, 0.7)),
)
REFERENCE_RUN = 10e-3  # s: the overhead target is set against a run of this length


def run(config: Config) -> Section:
    from distributed import Client

    from bgc.sweeps.engine import local_cluster

    section = Section("sweep", "Parameter studies on Dask (bgc.sweep)")
    table = Table(f"Throughput of {RUNS if not config.quick else QUICK_RUNS} runs (final values kept, {POINTS} "
                  "instants per run, native C runtime), runs per second",
                  ["model", "run (loop)", "loop", "Dask 1 worker", "Dask 2 workers", "2 workers / loop",
                   "overhead per run", "overhead / 10 ms run"])
    starts = {}
    clusters = {}
    try:
        for workers in (1, 2):
            start = time.perf_counter()
            cluster = local_cluster(workers)  # as bgc.sweep starts its own
            clusters[workers] = (cluster, Client(cluster))
            starts[workers] = time.perf_counter() - start
        for case in CASES:
            _measure(case, config, table, {w: c for w, (_, c) in clusters.items()})
    finally:
        for cluster, client in clusters.values():
            client.close()
            cluster.close()
    table.notes += [f"LocalCluster start (not in the times): {fmt_time(starts[1])} for 1 worker, "
                    f"{fmt_time(starts[2])} for 2; the model is compiled once, before the clock starts",
                    f"load average while measured: {_load()} on {os.cpu_count()} cores",
                    "overhead per run: the CPU time of a study on 1 worker (the client's and the worker "
                    "process's, measured by time.process_time) less the loop's, per run: what the engine adds "
                    "(scheduling the batches, pickling the parameters and results, the worker's event loop); "
                    "CPU time, not wall time, so that other programs on the same cores do not inflate it. "
                    "Throughput is wall time: the 2-worker figure can only show the cores that are free"]
    section.tables.append(table)
    for row in table.data:
        section.headlines[f"sweep throughput, 2 workers / loop ({row['model']})"] = fmt_ratio(row["speedup_2"])
        section.headlines[f"sweep overhead per run ({row['model']})"] = (
            f"{_signed(row['overhead_seconds'])} ({100 * row['overhead_share']:.1f}% of a 10 ms run)")
    return section


def _measure(case, config: Config, table: Table, clients: dict) -> None:
    import bgc
    from bgc.sweeps import grid, prepare

    model, title, t_end, fixed, (name, low, high) = case
    runs = QUICK_RUNS if config.quick else RUNS
    values = numpy.linspace(low, high, runs)
    compiled = bgc.load_compiled(bgc.compile_model(str(ROOT / "models" / f"{model}.bg")), "c")
    keep = [*compiled.STATE_NAMES, *compiled.OUTPUT_NAMES]
    study = prepare(str(ROOT / "models" / f"{model}.bg"), grid({name: values}), [f"final({v})" for v in keep],
                    t_end=t_end, parameters=fixed, points=POINTS)

    def loop():
        table_ = numpy.empty((runs, len(keep)))
        for k, value in enumerate(values):
            result = bgc.simulate(compiled, t_end, parameters={**fixed, name: float(value)}, points=POINTS)
            table_[k] = [result[v][-1] for v in keep]
        return table_

    expected = loop()
    for workers, client in clients.items():
        got = study.run(client=client)
        kept = numpy.column_stack([got[q.name].values for q in study.settings.quantities])
        if not numpy.array_equal(kept, expected):
            raise AssertionError(f"{model}: the study on {workers} worker(s) differs from the loop")
    samples = {"loop": [], 1: [], 2: []}
    cpu = {"loop": [], 1: []}
    for _ in range(min(config.times(), 3)):
        samples["loop"].append(_timed(loop))
        cpu["loop"].append(_cpu(loop))
        for workers, client in clients.items():
            samples[workers].append(_timed(lambda c=client: study.run(client=c)))
        cpu[1].append(_cpu(lambda: study.run(client=clients[1]), clients[1]))
    seconds = {k: statistics.median(v) for k, v in samples.items()}
    rates = {k: runs / v for k, v in seconds.items()}
    overhead = (statistics.median(cpu[1]) - statistics.median(cpu["loop"])) / runs
    table.add([title, fmt_time(seconds["loop"] / runs), f"{rates['loop']:.0f}", f"{rates[1]:.0f}", f"{rates[2]:.0f}",
               fmt_ratio(ratio(rates[2], rates["loop"])), _signed(overhead), f"{100 * overhead / REFERENCE_RUN:.1f}%"],
              model=model, runs=runs, loop_seconds=seconds["loop"], dask1_seconds=seconds[1], dask2_seconds=seconds[2],
              loop_cpu_seconds=statistics.median(cpu["loop"]), dask1_cpu_seconds=statistics.median(cpu[1]),
              speedup_1=ratio(rates[1], rates["loop"]), speedup_2=ratio(rates[2], rates["loop"]),
              overhead_seconds=overhead, overhead_share=overhead / REFERENCE_RUN)


def _signed(seconds: float) -> str:
    """A time that may be negative (the engine's overhead, when the workers ran faster than the loop)."""
    return f"-{fmt_time(-seconds)}" if seconds < 0 else fmt_time(seconds)


def _cpu(fn, client=None) -> float:
    """The CPU time ``fn`` costs this process and, with ``client``, every worker process of its
    cluster: unlike wall time, not inflated by other programs running on the same cores."""
    def used(c):
        workers = sum(c.run(time.process_time).values()) if c is not None else 0.0
        return time.process_time() + workers

    before = used(client)
    fn()
    return used(client) - before


def _timed(fn) -> float:
    start = time.perf_counter()
    fn()
    return time.perf_counter() - start


def _load() -> str:
    try:
        return ", ".join(f"{v:.2f}" for v in os.getloadavg())
    except OSError:
        return "unknown"
