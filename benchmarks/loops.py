"""Algebraic loops: compile time of one large loop, and the run time of a torn block.

    python -m benchmarks.loops [--quick]      # this section alone (or: python -m benchmarks.run --only loops)

Compile time (``benchmarks/families.py``): the resistor ladder of 1 to 200 series/shunt stages
into one capacitor, whose whole resistive network is one algebraic loop, and the n x n resistive
grid (up to 30 x 30) with a capacitor at each corner.  Each size is a fresh interpreter, stage by
stage (``compile_scaling.measure_size``), from the .bg text to the Python and C sources, cc and the
Python import apart.  Targets: at most 1 s for 8 stages, at most 10 s for 200, and time growing no
faster than N^1.3 in the number of elements N.

Run time: where a loop is small enough to have both, the rhs with the loop torn into a numeric
block (banded LU with partial pivoting) against the rhs with its symbolic solution: the ladders of
2 and 3 stages (from 4 stages on the symbolic solution swells past any use, which is what tearing
is for).  C: both in one timing program (``block_timing.c``), each its own translation unit, the
loops alternating; Python: the generated modules' ``rhs`` alike.  Target: torn within 1.5x.
"""

from __future__ import annotations

import shutil
import statistics
import subprocess
import sys
from pathlib import Path

import numpy

from . import families
from .compile_scaling import measure_size
from .harness import ROOT, Config, Section, Table, fit_exponent, fmt_ratio, fmt_time, median_time, ratio

__all__ = ["run", "SIZES", "RUNTIME_STAGES"]

SIZES = {"ladder": (1, 2, 4, 8, 16, 32, 64, 128, 200), "grid": (2, 3, 5, 10, 15, 20, 30)}
QUICK = {"ladder": (2, 4), "grid": (2, 3)}
TARGETS = {("ladder", 8): 1.0, ("ladder", 200): 10.0}  # seconds, total compile
TARGET_EXPONENT = 1.3
FIT_FROM = 50  # elements: smaller models are dominated by fixed costs
REPEATS = ((16, 3), (None, 1))  # (largest N, runs): the large sizes once
RUNTIME_STAGES = (2, 3)
RUNTIME_TARGET = 1.5
HERE = Path(__file__).resolve().parent


def run(config: Config) -> Section:
    section = Section("loops", "Algebraic loops: compile time of one large loop, run time of a torn block")
    measured = {}
    for family in SIZES:
        sizes = QUICK[family] if config.quick else SIZES[family]
        measured[family] = [_measure(family, n, config) for n in sizes]
        section.tables.append(_compile_table(family, measured[family]))
        print(f"  loops: {family} done", flush=True)
    section.tables.append(_exponent_table(measured))
    section.tables.append(_runtime_table(config))
    section.headlines.update(_headlines(measured, section.tables[-1]))
    return section


# ---- compile time -------------------------------------------------------------------------------


def _measure(family: str, n: int, config: Config) -> dict:
    repeats = 1 if config.quick else next(r for largest, r in REPEATS if largest is None or n <= largest)
    return measure_size(family, n, Path(config.work) / "loops", config, repeats)


def _compile_table(family: str, rows: list[dict]) -> Table:
    what = ("stages (series R, shunt R) from a source into one C" if family == "ladder"
            else "n x n nodes joined by R, a C at each corner")
    table = Table(f"Compile time: {family} ({what}; benchmarks/families.py:{family})",
                  ["N", "elements", "states", "parse + elaborate", "causality", "equations", "Python source",
                   "C source", "total", "total CPU", "target", "cc -O2"])
    for row in rows:
        target = TARGETS.get((family, row["n"]))
        verdict = "" if target is None else f"<= {target:g} s: {_verdict(row, target)}"
        cells = [str(row["n"]), str(row["elements"]), str(row["states"])]
        cells += [fmt_time(row[key]) for key in ("load", "causality", "equations", "python", "c", "total", "cpu")]
        cells += [verdict, fmt_time(row["cc"])]
        table.add(cells, family=family, **row)
    table.notes.append("each run a fresh interpreter, the stages timed inside it (wall clock; total CPU is the "
                       "process's own time, which a loaded machine does not inflate); medians of "
                       f"{REPEATS[0][1]} runs up to N = {REPEATS[0][0]}, one run above")
    table.notes.append("equations: SCAP, sorting, tearing of the loop, its matrix and the singularity tests, the "
                       "Jacobian with its sensitivity blocks; the loop is one numeric block from 4 stages on")
    table.notes.append("target: judged on the wall clock, and on the CPU time where the machine's load (see its "
                       "load average) stretches the wall clock past it")
    return table


def _verdict(row: dict, target: float) -> str:
    if row["total"] <= target:
        return "met"
    return "met in CPU time (wall: missed)" if row["cpu"] <= target else "missed"


def _exponent_table(measured: dict[str, list[dict]]) -> Table:
    table = Table("Fitted scaling exponents of the loop families (t ~ N^k, N = elements)",
                  ["family", "total", "total CPU", "equations", "target"])
    for family, rows in measured.items():
        picked = [r for r in rows if r["elements"] >= FIT_FROM] or rows
        values = {key: fit_exponent([r["elements"] for r in picked], [r[key] for r in picked])
                  for key in ("total", "cpu", "equations")}
        verdict = "met" if values["total"] <= TARGET_EXPONENT else f"missed by {values['total'] - TARGET_EXPONENT:.2f}"
        table.add([family, f"{values['total']:.2f}", f"{values['cpu']:.2f}", f"{values['equations']:.2f}",
                   f"<= {TARGET_EXPONENT}: {verdict}"], family=family, **values)
    table.notes.append(f"least-squares slope of log(time) over log(elements) for the sizes of at least {FIT_FROM} "
                       "elements")
    return table


# ---- run time: torn against symbolic -----------------------------------------------------------


def _runtime_table(config: Config) -> Table:
    table = Table("Run time of a torn loop against its symbolic solution (rhs per call, the ladder)",
                  ["stages", "tearing variables", "C torn", "C symbolic", "C torn/symbolic", "Python torn",
                   "Python symbolic", "Python torn/symbolic", f"target <= {RUNTIME_TARGET}x"])
    budget = 0.02 if config.quick else 0.3
    work = Path(config.work) / "loops" / "runtime"
    for n in RUNTIME_STAGES:
        torn, symbolic = _variants(n)
        c_torn, c_symbolic = _time_c(torn, symbolic, n, work / f"ladder_{n}", budget, config)
        py_torn, py_symbolic = _time_python(torn, symbolic, work / f"ladder_{n}", budget, config)
        c_ratio, py_ratio = ratio(c_torn, c_symbolic), ratio(py_torn, py_symbolic)
        verdict = "met" if c_ratio <= RUNTIME_TARGET else "missed"
        k = next(len(s.targets) for s in torn.steps if type(s).__name__ == "LinearBlock")
        table.add([str(n), str(k), fmt_time(c_torn), fmt_time(c_symbolic), fmt_ratio(c_ratio), fmt_time(py_torn),
                   fmt_time(py_symbolic), fmt_ratio(py_ratio), f"C: {verdict}"], stages=n, tearing=k,
                  c_torn=c_torn, c_symbolic=c_symbolic, c_ratio=c_ratio, py_torn=py_torn, py_symbolic=py_symbolic,
                  py_ratio=py_ratio)
    table.notes.append("the same ladder compiled twice: its loop kept as a numeric block (LOOP_SYMBOLIC_UNKNOWNS "
                       "set to 0) and solved symbolically (the default for these sizes); both agree to 1e-12 at "
                       "the timed state before their times count")
    table.notes.append("C: one timing program, cc -std=c99 -O2, the two rhs in their own translation units, "
                       "medians of alternating loops; Python: the generated modules' rhs, medians of "
                       f"{config.times()} runs")
    return table


def _variants(n: int):
    """The ladder's system with the loop torn into a numeric block, and solved symbolically."""
    from bgc.causality import assign_causality
    from bgc.elaborate import load_text
    from bgc.equations import derive, loops

    systems = []
    for kind, limit in (("torn", 0), ("symbolic", None)):
        text = families.ladder(n).replace(f"model ladder_{n}", f"model ladder_{n}_{kind}", 1)
        saved = loops.LOOP_SYMBOLIC_UNKNOWNS
        loops.LOOP_SYMBOLIC_UNKNOWNS = saved if limit is None else limit
        try:
            systems.append(derive(assign_causality(load_text(text, f"ladder_{n}_{kind}.bg"))))
        finally:
            loops.LOOP_SYMBOLIC_UNKNOWNS = saved
    return systems[0], systems[1]


def _time_c(torn, symbolic, n: int, work: Path, budget: float, config: Config) -> tuple[float, float]:
    from bgc.build import find_compiler
    from bgc.codegen import compile_system, write_files

    work.mkdir(parents=True, exist_ok=True)
    for system in (torn, symbolic):
        write_files(work, compile_system(system, "c"))
    binary = work / "block_timing"
    a, b = torn.name, symbolic.name
    defines = [f"-DTORN_HEADER=\"{a}.h\"", f"-DTORN_RHS={a}_rhs", f"-DTORN_DEFAULTS={a}_default_parameters",
               f"-DSYMBOLIC_HEADER=\"{b}.h\"", f"-DSYMBOLIC_RHS={b}_rhs",
               f"-DSYMBOLIC_DEFAULTS={b}_default_parameters", f"-DN_PARAMETERS={len(torn.parameters)}"]
    shutil.copy(HERE / "block_timing.c", work / "block_timing.c")
    subprocess.run([*find_compiler(), "-std=c99", "-O2", *defines, "-I", str(work), "-o", str(binary),
                    str(work / "block_timing.c"), str(work / f"{a}.c"), str(work / f"{b}.c"), "-lm"],
                   check=True, capture_output=True, text=True)
    check = subprocess.run([str(binary), "check"], check=True, capture_output=True, text=True).stdout.split()
    if abs(float(check[0]) - float(check[1])) > 1e-12 * max(1.0, abs(float(check[1]))):
        raise RuntimeError(f"ladder {n}: torn {check[0]} and symbolic {check[1]} disagree")
    lines = subprocess.run([str(binary), "time", str(budget), str(max(3, config.times()))], check=True,
                           capture_output=True, text=True).stdout.splitlines()
    pairs = [tuple(float(v) * 1e-9 for v in line.split()) for line in lines]
    return statistics.median(p[0] for p in pairs), statistics.median(p[1] for p in pairs)


def _time_python(torn, symbolic, work: Path, budget: float, config: Config) -> tuple[float, float]:
    from bgc import build

    modules = [build.load_backend(s, "python", cache_dir=work / "python") for s in (torn, symbolic)]
    x = numpy.array([0.3])
    values = [m.rhs(0.0, x, [], m.default_parameters(), m.initial_modes())[0] for m in modules]
    if abs(values[0] - values[1]) > 1e-12 * max(1.0, abs(values[1])):
        raise RuntimeError(f"torn {values[0]} and symbolic {values[1]} disagree")
    times = []
    for m in modules:
        call = _rhs_call(m, x)
        number = max(1, int(budget / max(median_time(call, 1, 10) * 10, 1e-9) * 10))
        times.append(median_time(call, config.times(), number, warmup=True))
    return times[0], times[1]


def _rhs_call(module, x):
    p, modes = module.default_parameters(), module.initial_modes()
    return lambda: module.rhs(0.0, x, [], p, modes)


# ---- headlines ----------------------------------------------------------------------------------


def _headlines(measured: dict[str, list[dict]], runtime: Table) -> dict[str, str]:
    headlines = {}
    for (family, n), target in TARGETS.items():
        row = next((r for r in measured[family] if r["n"] == n), None)
        if row is not None:
            headlines[f"{family} {n} compile"] = (f"{fmt_time(row['total'])}, CPU {fmt_time(row['cpu'])} "
                                                  f"(target <= {target:g} s: {_verdict(row, target)})")
    grid = max(measured["grid"], key=lambda r: r["n"])
    headlines[f"grid {grid['n']}x{grid['n']} compile"] = fmt_time(grid["total"])
    for family, rows in measured.items():
        picked = [r for r in rows if r["elements"] >= FIT_FROM] or rows
        k = fit_exponent([r["elements"] for r in picked], [r["total"] for r in picked])
        verdict = "met" if k <= TARGET_EXPONENT else f"missed by {k - TARGET_EXPONENT:.2f}"
        headlines[f"scaling exponent ({family})"] = f"N^{k:.2f} (target <= {TARGET_EXPONENT}: {verdict})"
    worst = max(runtime.data, key=lambda d: d["c_ratio"])
    headlines["torn / symbolic loop rhs (ladder, C)"] = (f"{fmt_ratio(worst['c_ratio'])} at {worst['stages']} stages "
                                                        f"(target <= {RUNTIME_TARGET}x)")
    return headlines


def main(argv=None) -> int:
    import argparse

    parser = argparse.ArgumentParser(prog="python -m benchmarks.loops", description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="tiny sizes, one repeat")
    args = parser.parse_args(argv)
    work = ROOT / "build" / ("bench-quick" if args.quick else "bench")
    section = run(Config(quick=args.quick, work=work))
    print(section.markdown())
    print("\n".join(f"- {k}: {v}" for k, v in section.headlines.items()))
    return 0


if __name__ == "__main__":
    sys.exit(main())
