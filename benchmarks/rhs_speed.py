"""Right-hand-side speed of the generated code on the chain of N mass-spring-damper cells.

Two comparisons, each timed in one run of the same process or program:

- C: the generated ``chain_<N>_rhs`` against a hand-written C loop for the same chain
  (``chain_by_hand.c``), both called from a tiny C harness (``rhs_timing.c``) built with the same
  ``cc -std=c99 -O2``, in separate translation units so that every call is a real call.
  Target: generated within 1.3x of the hand loop.
- Python: the generated module's ``rhs`` (the scalar function ``solve_ivp`` calls) against
  ``sympy.lambdify`` of the same equations (``modules="numpy"``, the same arguments) and against a
  hand-written numpy version (vectorised slices).  Target: not slower than either.

Every variant must give the generated result at a random state (to 1e-12 relative) before its
time counts.  The model is ``benchmarks.families.chain(n)``; its compilation (the slow part at
N = 10000) is cached under ``config.work`` keyed by N and the compiler's own sources.
"""

from __future__ import annotations

import hashlib
import os
import pickle
import shutil
import signal
import statistics
import subprocess
import time
from dataclasses import dataclass
from pathlib import Path

import numpy

from .families import chain
from .harness import ROOT, Config, Section, Table, calls_for, fmt_ratio, fmt_time, median_time, ratio

__all__ = ["run", "chain_rhs_numpy", "SIZES", "C_TARGET", "TOLERANCE"]

SIZES = (10, 100, 1000, 10000)
#: s: a timing program whose build takes longer is reported, not timed.  gcc 12 -O2 needed 8.5 min of
#: CPU and 3 GB for the rhs of the 10000-cell chain generated as one function (547 s for all of
#: chain_10000.c); split into parts (bgc/codegen/parts.py) it builds in about 20 s.
BUILD_TIMEOUT = 180
C_TARGET = 1.3  # generated C / hand-written C
TOLERANCE = 1e-12  # max |difference| / max |generated| at the random state
HEADLINE_SIZE = 1000
C_FLAGS = ("-std=c99", "-O2")
HERE = Path(__file__).resolve().parent
SEED = 20240607


def run(config: Config) -> Section:
    section = Section("rhs", "Right-hand-side speed: chain of N mass-spring-damper cells")
    c_table = Table("Generated C against a hand-written C loop (time per call; ns per state in brackets)",
                    ["N", "states", "generated C", "hand-written C", "generated/hand", "target <= 1.3x"])
    py_table = Table("Generated Python against sympy.lambdify and hand-written numpy (time per call; ns per "
                     "state in brackets)", ["N", "states", "generated rhs", "generated rhs_vectorized", "lambdify",
                                      "numpy by hand", "generated/lambdify", "generated/numpy", "target <= 1x"])
    budget = 0.01 if config.quick else 0.2
    for n in config.sizes(SIZES):
        built = _chain(n, config.work)
        x = numpy.random.default_rng(SEED + n).standard_normal(2 * n)
        _time_c(built, x, config, budget, c_table)
        _time_python(built, x, config, budget, py_table)
    c_table.notes += _c_notes(c_table)
    py_table.notes += _python_notes(py_table)
    section.tables += [c_table, py_table]
    section.headlines.update(_headlines(c_table, py_table))
    return section


def chain_rhs_numpy(t, x, p, modes):
    """The chain's right-hand side by hand with numpy slices (the generated state order: p_i, q_i)."""
    m, k, d, force = p
    v = x[0::2] / m
    e = k * x[1::2]
    out = numpy.empty_like(x)
    out[0::2] = -d * v - e
    out[0] += force
    out[2::2] += e[:-1]
    out[1:-1:2] = v[:-1] - v[1:]
    out[-1] = v[-1]
    return out


# ---- the compiled chain ------------------------------------------------------------------------


@dataclass(frozen=True)
class _Built:
    """The generated files of chain(n) in ``directory`` and the derivative expressions for lambdify."""

    n: int
    directory: Path
    compile_seconds: float  # 0 when taken from the cache

    @property
    def prefix(self) -> str:
        return f"chain_{self.n}"

    def module(self):
        from bgc.build import load_python_module

        return load_python_module(self.directory / f"{self.prefix}.py")

    def expressions(self):
        """(state symbols, parameter symbols, derivative expressions in them) for lambdify."""
        return pickle.loads((self.directory / "expressions.pickle").read_bytes())


def _chain(n: int, work: Path) -> _Built:
    """chain(n) compiled (generated files + expressions), from the cache when the compiler is unchanged."""
    text = chain(n)
    key = hashlib.sha256((text + _compiler_digest()).encode()).hexdigest()[:16]
    directory = Path(work) / "rhs" / f"chain_{n}-{key}"
    if (directory / "complete").is_file():
        return _Built(n, directory, 0.0)
    from bgc.codegen import compile_system, write_files
    from bgc.pipeline import compile_file

    for stale in directory.parent.glob(f"chain_{n}-*"):  # compiled by an earlier version of bgc
        shutil.rmtree(stale, ignore_errors=True)
    directory.mkdir(parents=True, exist_ok=True)
    source = directory / f"chain_{n}.bg"
    source.write_text(text, encoding="utf-8")
    start = time.perf_counter()
    system = compile_file(str(source))
    write_files(directory, compile_system(system, "all"))
    seconds = time.perf_counter() - start
    (directory / "expressions.pickle").write_bytes(pickle.dumps(_explicit_derivatives(system)))
    (directory / "complete").write_text(f"{seconds:.3f}\n", encoding="utf-8")
    return _Built(n, directory, seconds)


def _compiler_digest() -> str:
    """A digest of bgc's sources, templates and grammar: a changed compiler invalidates the cache."""
    digest = hashlib.sha256()
    files = [p for pattern in ("bgc/**/*.py", "bgc/templates/**/*.j2", "grammar/*.lark") for p in ROOT.glob(pattern)]
    for path in sorted(files):
        digest.update(str(path.relative_to(ROOT)).encode() + b"\0" + path.read_bytes() + b"\0")
    return digest.hexdigest()


def _explicit_derivatives(system):
    """The derivatives with every intermediate substituted, states renamed x_0, x_1, ...

    Valid Python names spare lambdify its dummification, which substitutes each argument into
    every expression in turn: quadratic, over ten minutes at N = 10000 instead of ten seconds."""
    import sympy

    from bgc.ode import Assignment

    states = [sympy.Symbol(f"x_{i}") for i in range(len(system.states))]
    env = {s.symbol: states[i] for i, s in enumerate(system.states)}
    for step in (*system.constants, *system.steps):
        if not isinstance(step, Assignment):
            raise TypeError(f"chain benchmark: unexpected {type(step).__name__} in the sorted equations")
        env[step.target] = step.rhs.xreplace(env)
    expressions = [d.rhs.xreplace(env) for d in system.derivatives]
    return states, [p.symbol for p in system.parameters], expressions


# ---- C -----------------------------------------------------------------------------------------


def _time_c(built: _Built, x: numpy.ndarray, config: Config, budget: float, table: Table) -> None:
    n, states = built.n, 2 * built.n
    try:
        program = _timing_program(built)
    except subprocess.TimeoutExpired:
        table.add([str(n), str(states), f"not built in {BUILD_TIMEOUT} s", "", "", "not timed"], n=n, states=states,
                  check_passed=False, skipped=f"cc -O2 did not build the timing program in {BUILD_TIMEOUT} s")
        return
    state_text = " ".join(repr(float(v)) for v in x) + "\n"
    error = _c_difference(program, state_text)
    if not error <= TOLERANCE:
        table.add([str(n), str(states), "failed", "failed", f"differ by {error:.1e}", "not timed"],
                  n=n, states=states, check_passed=False, max_relative_difference=error)
        return
    out = _run([str(program), "time", repr(budget), str(config.times())], state_text)
    samples = [tuple(float(v) for v in line.split()) for line in out.splitlines() if line.strip()]
    generated = statistics.median(s[0] for s in samples) * 1e-9
    hand = statistics.median(s[1] for s in samples) * 1e-9
    value = statistics.median(ratio(g, h) for g, h in samples)  # each run's pair: the same machine load
    table.add([str(n), str(states), _per_call(generated, states), _per_call(hand, states), fmt_ratio(value),
               "met" if value <= C_TARGET else f"missed by {value / C_TARGET:.2f}x"],
              n=n, states=states, check_passed=True, max_relative_difference=error, generated_seconds=generated,
              hand_seconds=hand, ratio=value, target=C_TARGET, met=value <= C_TARGET,
              compile_seconds=built.compile_seconds)


def _timing_program(built: _Built) -> Path:
    """rhs_timing.c + chain_by_hand.c + the generated C cut after its rhs, built with cc -O2 (cached).

    The generated file is cut after ``<model>_rhs``: the timing calls only it and
    ``<model>_default_parameters``, so gcc need not compile the Jacobian and the name tables."""
    from bgc.build import find_compiler

    prefix, upper = built.prefix, built.prefix.upper()
    model_c = (built.directory / f"{prefix}.c").read_text(encoding="utf-8")
    start = model_c.index(f"\nint {prefix}_rhs(double")
    cut = model_c[: model_c.index("\n}\n", start) + 3]
    compiler = find_compiler()
    defines = [f'-DBENCH_HEADER="{prefix}.h"', f"-DBENCH_RHS={prefix}_rhs",
               f"-DBENCH_DEFAULTS={prefix}_default_parameters", f"-DBENCH_N_STATES={upper}_N_STATES",
               f"-DBENCH_N_PARAMETERS={upper}_N_PARAMETERS"]
    harness = [HERE / "rhs_timing.c", HERE / "chain_by_hand.c"]
    digest = hashlib.sha256("\0".join([*compiler, *C_FLAGS, *defines, cut, *(p.read_text() for p in harness)])
                            .encode()).hexdigest()[:16]
    program = built.directory / f"rhs_timing-{digest}"
    if program.is_file():
        return program
    cut_path = built.directory / f"{prefix}_upto_rhs.c"
    cut_path.write_text(cut, encoding="utf-8")
    command = [*compiler, *C_FLAGS, f"-I{built.directory}", *defines, *map(str, harness), str(cut_path), "-lm",
               "-o", str(program) + ".tmp"]
    stderr = _compile(command, BUILD_TIMEOUT)
    if stderr is not None:
        raise RuntimeError(f"building the rhs timing harness failed:\n{stderr}")
    Path(str(program) + ".tmp").replace(program)
    return program


def _compile(command: list[str], timeout: float) -> str | None:
    """Run the compiler; its stderr if it failed, None if it succeeded.  On timeout the compiler's
    whole process group (the driver and its cc1) is killed and TimeoutExpired raised."""
    process = subprocess.Popen(command, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                               start_new_session=True)
    try:
        _, stderr = process.communicate(timeout=timeout)
    except subprocess.TimeoutExpired:
        os.killpg(process.pid, signal.SIGKILL)
        process.communicate()
        raise
    return None if process.returncode == 0 else stderr


def _c_difference(program: Path, state_text: str) -> float:
    """max |generated - hand| / max |generated| of the two C right-hand sides at the state."""
    pairs = numpy.array([[float(v) for v in line.split()] for line in _run([str(program), "check"], state_text)
                         .splitlines()])
    return float(numpy.max(numpy.abs(pairs[:, 0] - pairs[:, 1])) / numpy.max(numpy.abs(pairs[:, 0])))


def _run(command: list[str], stdin: str) -> str:
    result = subprocess.run(command, input=stdin, capture_output=True, text=True)
    if result.returncode != 0:
        raise RuntimeError(f"{command[0]} failed ({result.returncode}): {result.stderr}")
    return result.stdout


# ---- Python ------------------------------------------------------------------------------------


def _time_python(built: _Built, x: numpy.ndarray, config: Config, budget: float, table: Table) -> None:
    import sympy

    n, states = built.n, 2 * built.n
    module = built.module()
    p, modes = module.default_parameters(), module.initial_modes()
    u = module.default_inputs(0.0, p)  # the chain has no inputs: an empty vector
    if tuple(module.PARAMETER_NAMES) != ("m", "k", "d", "F") or module.STATE_NAMES[:2] != ("mass1.p", "spring1.q"):
        raise RuntimeError(f"{built.prefix}: the generated state or parameter order is not the hand-written one")
    state_symbols, parameter_symbols, expressions = built.expressions()
    lambdified = sympy.lambdify((sympy.Symbol("t"), state_symbols, parameter_symbols), expressions, modules="numpy")
    variants = {
        "generated": lambda: module.rhs(0.0, x, u, p, modes),
        "vectorized": lambda: module.rhs_vectorized(0.0, x, u, p, modes),
        "lambdify": lambda: lambdified(0.0, x, p),
        "numpy": lambda: chain_rhs_numpy(0.0, x, p, modes),
    }
    reference = numpy.asarray(variants["generated"](), dtype=float)
    scale = float(numpy.max(numpy.abs(reference)))
    errors = {name: float(numpy.max(numpy.abs(numpy.asarray(fn(), dtype=float).ravel() - reference)) / scale)
              for name, fn in variants.items()}
    failed = sorted(name for name, error in errors.items() if not error <= TOLERANCE)
    if failed:
        table.add([str(n), str(states)] + ["failed"] * 4 + [f"{', '.join(failed)} differ", "", "not timed"],
                  n=n, states=states, check_passed=False, max_relative_difference=errors)
        return
    calls = {name: calls_for(fn, budget) for name, fn in variants.items()}
    runs = [{name: median_time(fn, 1, calls[name]) for name, fn in variants.items()}  # alternating, as in C
            for _ in range(config.times())]
    seconds = {name: statistics.median(r[name] for r in runs) for name in variants}
    versus_lambdify = statistics.median(ratio(r["generated"], r["lambdify"]) for r in runs)
    versus_numpy = statistics.median(ratio(r["generated"], r["numpy"]) for r in runs)
    worst = max(versus_lambdify, versus_numpy)
    table.add([str(n), str(states), *(_per_call(seconds[k], states) for k in variants), fmt_ratio(versus_lambdify),
               fmt_ratio(versus_numpy), "met" if worst <= 1 else f"missed by {worst:.2f}x"],
              n=n, states=states, check_passed=True, max_relative_difference=errors,
              **{f"{k}_seconds": v for k, v in seconds.items()}, generated_over_lambdify=versus_lambdify,
              generated_over_numpy=versus_numpy, met=worst <= 1, compile_seconds=built.compile_seconds)


# ---- reporting ---------------------------------------------------------------------------------


def _per_call(seconds: float, states: int) -> str:
    return f"{fmt_time(seconds)} ({seconds / states * 1e9:.3g})"


def _headline_row(table: Table) -> dict | None:
    timed = [d for d in table.data if d.get("check_passed")]
    if not timed:
        return None
    return next((d for d in timed if d["n"] == HEADLINE_SIZE), timed[-1])


def _headlines(c_table: Table, py_table: Table) -> dict[str, str]:
    out = {}
    c = _headline_row(c_table)
    if c is not None:
        out[f"rhs C generated/hand (chain {c['n']})"] = f"{fmt_ratio(c['ratio'])} (target <= {C_TARGET}x)"
    py = _headline_row(py_table)
    if py is not None:
        out[f"rhs Python generated vs lambdify / numpy (chain {py['n']})"] = (
            f"{fmt_ratio(py['generated_over_lambdify'])} / {fmt_ratio(py['generated_over_numpy'])} (target <= 1x each)")
    return out


def _c_notes(table: Table) -> list[str]:
    notes = ["Each figure is the median of the runs; a run is a loop of about 0.2 s of calls at one random state, "
             "the generated and the hand-written loops alternating, and the ratio the median of each run's "
             "ratio. Both right-hand sides are checked equal "
             f"(to {TOLERANCE:g} relative) before timing."]
    skipped = [d for d in table.data if d.get("skipped")]
    if skipped:
        notes.append(f"N = {', '.join(str(d['n']) for d in skipped)}: not timed; {skipped[0]['skipped']}. "
                     "Measured with gcc 12 on the rhs generated as one function: 511 s of CPU and 3 GB for the "
                     "10000-cell rhs alone (547 s for all of chain_10000.c); -ftime-report puts 56% in register "
                     "allocation and 28% in the combiner, passes superlinear in the size of one function. Emitting "
                     "the rhs as several functions (bgc/codegen/parts.py) or as a loop over the cells closes it.")
    missed = [d for d in table.data if d.get("check_passed") and not d["met"]]
    if missed:
        worst = max(missed, key=lambda d: d["ratio"])
        notes.append(f"Target missed at N = {', '.join(str(d['n']) for d in missed)} (worst {fmt_ratio(worst['ratio'])}"
                     f" at N = {worst['n']}, {worst['ratio'] / C_TARGET:.2f}x over the target). " + C_PROFILE)
    return notes


def _python_notes(table: Table) -> list[str]:
    notes = ["Each figure is the median of the runs, a run a loop of about 0.2 s of calls of each variant in turn; "
             "the ratios are medians of each run's ratio. "
             "generated rhs is the scalar function solve_ivp calls (x a numpy vector); rhs_vectorized is timed "
             "with the same 1-D x. lambdify's function returns a list (its natural call); numpy by hand is "
             "chain_rhs_numpy in benchmarks/rhs_speed.py. All four are checked equal to the generated rhs "
             f"(to {TOLERANCE:g} relative) before timing."]
    missed = [d for d in table.data if d.get("check_passed") and not d["met"]]
    if missed:
        notes.append("Target missed at N = " + ", ".join(
            f"{d['n']} (vs lambdify {fmt_ratio(d['generated_over_lambdify'])}, vs numpy "
            f"{fmt_ratio(d['generated_over_numpy'])})" for d in missed) + ". " + PYTHON_PROFILE)
    return notes


#: What the profiles show where a target is missed, and what would close it (measured on the development
#: machine, gcc 12 and CPython 3.11; the figures of the tables above are this run's).
C_PROFILE = ("Profile (cachegrind, N = 1000 and 10000): the generated rhs is straight-line code, about 100 bytes "
             "of machine code and 8 instructions per state (the junction copies are folded away; the divisions "
             "p/m are the hand loop's), split into static parts of 200 statements (bgc/codegen/parts.py) but "
             "still run once through per call: 100 KB at N = 1000, 980 KB at N = 10000, so every call misses "
             "the L1 instruction cache on nearly each of its cache lines (~1400 misses per call at N = 1000, "
             "~13700 at 10000). The hand loop is 166 bytes, 7 instructions per state, and never misses. Smaller "
             "code helps a little (-Os: 1.24x at N = 1000, but the same generated time at 10000); the fetch "
             "stays. What would close it: emitting the repeated, isomorphic cells as a loop over the cells, "
             "which needs bgc to keep the repetition the model has: the chain is N copies in the .bg text and "
             "loses it at elaboration.")
PYTHON_PROFILE = ("Profile: (1) against lambdify, the generated rhs reads x[i] and p[i] as numpy.float64 scalars, "
                  "and any arithmetic with one is numpy scalar arithmetic, about 3x slower than float arithmetic; "
                  "lambdify unpacks the same scalars, so the two are within ~10%. Reading x.tolist() and p.tolist() "
                  "once at the top of the scalar rhs (the reads() macro of bgc/templates/python/model.py.j2; "
                  "sources x[i]/p[i] set by _read in bgc/codegen/context.py) measured 1.5x faster at every N (N = "
                  "1000: 198 -> 129 ns per state, lambdify 178); returning numpy.array([...]) instead of "
                  "numpy.empty and one out[i] store per state adds 3-5%, dropping the pure junction copies "
                  "(b2__f = b1__f) another ~20%. (2) against numpy by hand, a dozen array operations over the "
                  "cells (4 ns per state at N = 1000): no change to straight-line code closes a 10-100x gap; only "
                  "emitting the repeated cells as array operations would.")
