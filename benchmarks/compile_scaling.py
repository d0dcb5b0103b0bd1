"""Compile time over model size: .bg text -> IR -> causality -> equations -> Python and C source.

    python -m benchmarks.compile_scaling [--quick]                # this section alone
    python -m benchmarks.compile_scaling --one chain 1000 DIR     # one measurement, JSON on stdout
    python -m benchmarks.compile_scaling --profile chain 1000 DIR # the same under cProfile

For each family of ``benchmarks/families.py`` and each size N, every run is a fresh interpreter
(``--one``): its peak memory is that process's ``ru_maxrss``, and no run warms the caches
(sympy's, the parser's) of another.  Inside, each stage is timed with ``perf_counter``: load
(parse and elaborate), units (dimensional inference and checking), causality (SCAP), equations
(sorted system and Jacobian), the Python and
the C source (each from the equations, names and CSE included).  The import of bgc and its
libraries is reported apart, not in the total.  Then ``cc -std=c99 -O2 -c`` compiles the
generated C, and a fresh interpreter imports the generated Python (compiling it to bytecode).
Figures are medians of ``config.times()`` runs, fewer for the large sizes (``REPEATS_UP_TO``).
"""

from __future__ import annotations

import argparse
import json
import os
import resource
import statistics
import subprocess
import sys
import time
from pathlib import Path

from .harness import ROOT, Config, Section, Table, fit_exponent, fmt_time

__all__ = ["run", "measure", "measure_size", "FAMILIES", "LOOP_FAMILIES", "SIZES", "STAGES"]

FAMILIES = ("chain", "rc_ladder", "tanks")
#: the families of one large algebraic loop, measured by the loops section (benchmarks/loops.py)
LOOP_FAMILIES = ("ladder", "grid")
SIZES = (10, 100, 1000, 10000)
#: (key, column title) of each timed stage, in pipeline order
STAGES = (("load", "parse + elaborate"), ("units", "units"), ("causality", "causality"), ("equations", "equations"),
          ("python", "Python source"), ("c", "C source"))
#: runs per size, at most (the time budget of `make bench`: the N = 10000 tanks take 3 minutes, cc included)
REPEATS_UP_TO = ((100, None), (1000, 3), (None, 1))  # (largest N, runs; None: config.times())
LARGE = 1000  # from this size on, cc and the Python import run once
CC_REPEATS = 3  # cc and the Python import: at most this many runs per size below LARGE
FIT_FROM = 100  # the exponent is fitted over N >= FIT_FROM (N = 10 is dominated by fixed costs)
TARGET_SECONDS = 60.0  # the 10000-cell chain, total compile
TARGET_EXPONENT = 1.15
TARGET_FAMILY, TARGET_N = "chain", 10000
#: what the numbers of one family need said
FAMILY_NOTES = {"tanks": ["cc -O2 on the tanks is dominated by the three sqrt() of each valve law, which C99's errno "
                          "semantics keep as calls with a domain check (-fno-math-errno halves cc's time); the CSE of "
                          "the Jacobian (in the Python source column) is the largest part of the compile"]}
PROFILE_N = 1000  # the size of the chain profiled for the note on where the time goes
TIMEOUT = 3600


def run(config: Config) -> Section:
    """The compile section: one table per family, the fitted exponents, the profile summary."""
    sizes = config.sizes(SIZES)
    work = Path(config.work) / "compile"
    section = Section("compile", "Compile time over model size")
    measured: dict[str, list[dict]] = {}
    for family in FAMILIES:
        measured[family] = [_measure_size(family, n, work, config) for n in sizes]
        print(f"  compile: {family} done", flush=True)
    section.tables += [_family_table(family, rows, config) for family, rows in measured.items()]
    section.tables.append(_exponent_table(measured, sizes))
    profile_n = min(PROFILE_N, max(sizes))
    section.tables.append(_profile_table(_profile(TARGET_FAMILY, profile_n, work), profile_n))
    section.headlines.update(_headlines(measured, sizes))
    return section


def measure(family: str, n: int, directory: Path) -> dict:
    """One run in a fresh interpreter: stage times, peak memory, the generated files' names."""
    return _child(["--one", family, str(n), str(directory)])


# ---- the parent: repeats, cc, tables -----------------------------------------------------------


def measure_size(family: str, n: int, work: Path, config: Config, repeats: int | None = None) -> dict:
    """The medians of ``repeats`` runs of one size (by default as many as the size allows), cc and
    the Python import included."""
    return _measure_size(family, n, work, config, repeats)


def _measure_size(family: str, n: int, work: Path, config: Config, repeats: int | None = None) -> dict:
    directory = work / f"{family}_{n}"
    repeats = repeats or _repeats(n, config)
    runs = [measure(family, n, directory) for _ in range(repeats)]
    row = {"n": n, "runs": repeats, "states": runs[0]["states"], "c_lines": runs[0]["c_lines"],
           "elements": runs[0]["elements"], "cpu": statistics.median(r["cpu"] for r in runs),
           "import": statistics.median(r["import"] for r in runs),
           "baseline_rss_mib": statistics.median(r["baseline_rss_mib"] for r in runs),
           "peak_rss_mib": statistics.median(r["peak_rss_mib"] for r in runs)}
    for key, _ in STAGES:
        row[key] = statistics.median(r[key] for r in runs)
    row["total"] = statistics.median(r["total"] for r in runs)
    checks = min(repeats, CC_REPEATS) if n < LARGE else 1
    row["cc"] = statistics.median(_cc(directory / runs[0]["c_file"]) for _ in range(checks))
    row["py_import"] = statistics.median(_python_import(directory, runs[0]["py_file"]) for _ in range(checks))
    return row


def _cc(source: Path) -> float:
    from bgc.build import find_compiler

    command = [*find_compiler(), "-std=c99", "-O2", "-c", str(source), "-o", str(source.with_suffix(".o"))]
    start = time.perf_counter()
    result = subprocess.run(command, capture_output=True, text=True, timeout=TIMEOUT)
    elapsed = time.perf_counter() - start
    if result.returncode != 0:
        raise RuntimeError(f"cc failed on {source}:\n{result.stderr[-2000:]}")
    return elapsed


def _python_import(directory: Path, py_file: str) -> float:
    """Import the generated module in a fresh interpreter, compiling it (no cached bytecode)."""
    code = ("import sys, time; sys.path.insert(0, sys.argv[1]); start = time.perf_counter(); "
            f"import {Path(py_file).stem}; print(time.perf_counter() - start)")
    result = subprocess.run([sys.executable, "-B", "-c", code, str(directory)], capture_output=True, text=True,
                            timeout=TIMEOUT)
    if result.returncode != 0:
        raise RuntimeError(f"importing {py_file} failed:\n{result.stderr[-2000:]}")
    return float(result.stdout.split()[-1])


def _child(arguments: list[str]) -> dict:
    command = [sys.executable, "-m", "benchmarks.compile_scaling", *arguments]
    result = subprocess.run(command, cwd=ROOT, capture_output=True, text=True, timeout=TIMEOUT,
                            env=dict(os.environ, PYTHONDONTWRITEBYTECODE="1"))
    if result.returncode != 0:
        raise RuntimeError(f"{' '.join(arguments)} failed:\n{result.stderr[-3000:]}")
    return json.loads(result.stdout.strip().splitlines()[-1])


def _family_table(family: str, rows: list[dict], config: Config) -> Table:
    columns = ["N", "states"] + [title for _, title in STAGES] + ["total", "peak RSS", "cc -O2", "Python import"]
    table = Table(f"Compile time: {family} (benchmarks/families.py:{family})", columns)
    for row in rows:
        cells = [str(row["n"]), str(row["states"])] + [fmt_time(row[key]) for key, _ in STAGES]
        cells += [fmt_time(row["total"]), f"{row['peak_rss_mib']:.0f} MiB", fmt_time(row["cc"]),
                  fmt_time(row["py_import"])]
        table.add(cells, **row)
    runs = ", ".join(f"{_runs(r['runs'])} for N = {r['n']}" for r in rows)
    table.notes.append(f"medians: of {runs} (fewer for the large sizes: the time budget of `make bench`); cc and "
                       f"the Python import: of at most {_runs(CC_REPEATS)}, one run for N >= {LARGE}")
    imported = fmt_time(statistics.median(r["import"] for r in rows))
    table.notes.append("each run is a fresh interpreter; the stages are timed inside it; total = the six stages "
                       f"(the import of bgc and its libraries, {imported}, is not included)")
    table.notes.append("Python source + C source = `compile_system(system, \"all\")`, what `bgc compile` does; "
                       "the names and the CSE, which both targets share, are counted in the Python source")
    table.notes.append(f"peak RSS: ru_maxrss of the run, interpreter and libraries included (about "
                       f"{statistics.median(r['baseline_rss_mib'] for r in rows):.0f} MiB after the imports)")
    table.notes.append("cc -O2: `cc -std=c99 -O2 -c` on the generated .c, whose function bodies of more than "
                       "1000 statements are split into static parts of at most 100 (bgc/codegen/parts.py); Python "
                       "import: a fresh interpreter compiling and importing the generated module")
    table.notes += FAMILY_NOTES.get(family, [])
    return table


def _repeats(n: int, config: Config) -> int:
    limit = next(runs for largest, runs in REPEATS_UP_TO if largest is None or n <= largest)
    return config.times() if limit is None else min(config.times(), limit)


def _runs(k: int) -> str:
    return f"{k} run" + ("" if k == 1 else "s")


def _fit_sizes(sizes) -> list[int]:
    large = [n for n in sizes if n >= FIT_FROM]
    return large if len(large) >= 2 else list(sizes)


def _exponents(rows: list[dict], key: str, sizes) -> float:
    chosen = _fit_sizes(sizes)
    picked = [r for r in rows if r["n"] in chosen]
    return fit_exponent([r["n"] for r in picked], [r[key] for r in picked])


def _exponent_table(measured: dict[str, list[dict]], sizes) -> Table:
    keys = [key for key, _ in STAGES] + ["total", "peak_rss_mib", "cc", "py_import"]
    titles = [title for _, title in STAGES] + ["total", "peak RSS", "cc -O2", "Python import"]
    table = Table("Fitted scaling exponents (t ~ N^k)", ["family"] + titles)
    for family, rows in measured.items():
        values = {key: _exponents(rows, key, sizes) for key in keys}
        table.add([family] + [f"{values[k]:.2f}" for k in keys], family=family, **values)
    chosen = _fit_sizes(sizes)
    table.notes.append(f"least-squares slope of log(time) over log(N) for N = {', '.join(map(str, chosen))}"
                       + (f" (N >= {FIT_FROM}: at N = 10 fixed costs dominate)" if min(chosen) >= FIT_FROM else ""))
    table.notes.append(f"target: total at most N^{TARGET_EXPONENT}; the peak RSS exponent includes the "
                       "interpreter's fixed baseline, so it understates the growth of the compiler's own memory")
    return table


def _headlines(measured: dict[str, list[dict]], sizes) -> dict[str, str]:
    headlines = {}
    rows = measured[TARGET_FAMILY]
    largest = max(rows, key=lambda r: r["n"])
    target = f"target < {TARGET_SECONDS:.0f} s" + ("" if largest["n"] == TARGET_N else f" at N = {TARGET_N}")
    headlines[f"{TARGET_FAMILY} {largest['n']} compile"] = f"{fmt_time(largest['total'])} ({target})"
    for family, family_rows in measured.items():
        k = _exponents(family_rows, "total", sizes)
        verdict = "met" if k <= TARGET_EXPONENT else f"missed by {k - TARGET_EXPONENT:.2f}"
        headlines[f"scaling exponent ({family})"] = f"N^{k:.2f} (target <= {TARGET_EXPONENT}: {verdict})"
    headlines[f"cc -O2 on {TARGET_FAMILY} {largest['n']}"] = fmt_time(largest["cc"])
    headlines[f"peak memory {TARGET_FAMILY} {largest['n']}"] = f"{largest['peak_rss_mib']:.0f} MiB"
    if largest["n"] == TARGET_N and largest["total"] > TARGET_SECONDS:
        over = largest["total"] - TARGET_SECONDS
        headlines[f"{TARGET_FAMILY} {TARGET_N} target"] = (f"missed by {fmt_time(over)} "
                                                          f"({100 * over / TARGET_SECONDS:.0f}%)")
    return headlines


def _profile_table(profile: dict, n: int) -> Table:
    table = Table(f"Where the compile time goes: cProfile of {TARGET_FAMILY} N = {n}, all six stages",
                  ["code", "own time", "share"])
    total = profile["total"]
    for library, seconds in sorted(profile["libraries"].items(), key=lambda kv: -kv[1]):
        table.add([library, fmt_time(seconds), f"{100 * seconds / total:.0f}%"], library=library, tottime=seconds)
    table.notes.append(f"own time of every function, summed by where it is defined, of {fmt_time(total)} under the "
                       "profiler (which slows small functions most)")
    table.notes.append("the functions with the most own time: " + "; ".join(
        f"`{e['function']}` {100 * e['tottime'] / total:.0f}% ({e['calls']} calls)" for e in profile["top"][:8]))
    table.notes.append("what remains is spread thin: building and printing one sympy expression per bond variable "
                       "(`flatten`, `AssocOp.__new__`, the code printers), lark's LALR parser building the parse "
                       "tree with positions, and Python's own work on those objects (about a tenth is the garbage "
                       "collector scanning them); no single function takes more than a few percent. Closing more "
                       "would mean fewer objects: bond variables kept out of sympy where they only copy or sum, "
                       "or a hand-written parser")
    return table


def _profile(family: str, n: int, work: Path) -> dict:
    return _child(["--profile", family, str(n), str(work / f"profile_{family}_{n}")])


# ---- the child: one run -------------------------------------------------------------------------


def _one(family: str, n: int, directory: Path, profile: bool = False) -> dict:
    """Compile one model of the family, stage by stage; what the parent records."""
    start = time.perf_counter()
    from benchmarks import families
    from bgc.causality import assign_causality
    from bgc.codegen import write_files
    from bgc.codegen.render import render  # noqa: F401 -- imported with the rest, not in the first timing
    from bgc.collection import fewer_collections
    from bgc.dimensions import infer_units
    from bgc.elaborate import load
    from bgc.equations import derive

    imported = time.perf_counter() - start
    baseline = _rss_mib()
    directory.mkdir(parents=True, exist_ok=True)
    path = directory / f"{family}_{n}.bg"
    path.write_text(getattr(families, family)(n), encoding="utf-8")
    profiler = None
    if profile:
        import cProfile

        profiler = cProfile.Profile()
        profiler.enable()
    times, files = {}, {}
    cpu = time.process_time()
    clock = time.perf_counter()
    model = load(str(path))
    times["load"], clock = _lap(clock)
    infer_units(model)
    times["units"], clock = _lap(clock)
    causal = assign_causality(model)
    times["causality"], clock = _lap(clock)
    system = derive(causal)
    times["equations"], clock = _lap(clock)
    # compile_system(system, "all"), what `bgc compile` does, in two halves: the names and the
    # CSE shared by both targets are counted with the Python source
    names, common, python_files = fewer_collections(_python_source)(system)
    files.update(python_files)
    times["python"], clock = _lap(clock)
    files.update(fewer_collections(_c_source)(system, names, common))
    times["c"], clock = _lap(clock)
    cpu = time.process_time() - cpu
    if profiler is not None:
        profiler.disable()
        return _summary(profiler)
    write_files(directory, files)
    c_file = next(name for name in files if name.endswith(".c"))
    return {**times, "total": sum(times.values()), "cpu": cpu, "import": imported, "states": len(system.states),
            "elements": len(model.elements),
            "baseline_rss_mib": baseline, "peak_rss_mib": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024,
            "c_file": c_file, "py_file": next(name for name in files if name.endswith(".py")),
            "c_lines": files[c_file].count("\n")}


def _python_source(system):
    from bgc.codegen.context import build_context, common_subexpressions
    from bgc.codegen.names import build_names
    from bgc.codegen.render import render

    names = build_names(system)
    common = common_subexpressions(system, names)
    return names, common, render(build_context(system, names, "python", common))


def _c_source(system, names, common):
    from bgc.codegen.context import build_context
    from bgc.codegen.render import render

    return render(build_context(system, names, "c", common))


def _lap(clock: float) -> tuple[float, float]:
    now = time.perf_counter()
    return now - clock, now


def _rss_mib() -> float:
    """The resident set size now (Linux), else the peak so far."""
    try:
        for line in Path("/proc/self/status").read_text().splitlines():
            if line.startswith("VmRSS:"):
                return int(line.split()[1]) / 1024
    except OSError:
        pass
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024


def _summary(profiler, top: int = 12) -> dict:
    import pstats

    stats = pstats.Stats(profiler)
    rows = []
    for (file, line, function), (calls, _, tottime, _, _) in stats.stats.items():
        where = file.split("site-packages/")[-1] if "site-packages/" in file else os.path.relpath(file, ROOT)
        rows.append({"function": f"{where}:{line}({function})", "tottime": tottime, "calls": calls})
    rows.sort(key=lambda r: -r["tottime"])
    libraries: dict[str, float] = {}
    for (file, _, _), (_, _, tottime, _, _) in stats.stats.items():
        library = _library(file)
        libraries[library] = libraries.get(library, 0.0) + tottime
    return {"total": stats.total_tt, "top": rows[:top], "libraries": libraries}


def _library(file: str) -> str:
    """Which code a profiled function belongs to, for the summary by library."""
    path = file.replace("\\", "/")
    if path.endswith(".j2"):
        return "bgc templates (jinja2 compiled)"
    for name in ("sympy", "lark", "jinja2", "mpmath"):
        if f"site-packages/{name}/" in path:
            return name
    if "/bgc/" in path:
        return "bgc"
    if path.startswith("~"):
        return "Python built-ins (isinstance, getattr, sorted, ...)"
    return "Python standard library and others"


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(prog="python -m benchmarks.compile_scaling", description=__doc__.splitlines()[0])
    parser.add_argument("--one", nargs=3, metavar=("FAMILY", "N", "DIR"), help="one run; JSON on stdout")
    parser.add_argument("--profile", nargs=3, metavar=("FAMILY", "N", "DIR"), help="one run under cProfile")
    parser.add_argument("--quick", action="store_true", help="tiny sizes, one repeat")
    args = parser.parse_args(argv)
    chosen = args.one or args.profile
    if chosen:
        family, n, directory = chosen
        if family not in FAMILIES + LOOP_FAMILIES:
            parser.error(f"unknown family {family!r}; expected one of {', '.join(FAMILIES + LOOP_FAMILIES)}")
        print(json.dumps(_one(family, int(n), Path(directory), profile=bool(args.profile))))
        return 0
    work = ROOT / "build" / ("bench-quick" if args.quick else "bench")
    section = run(Config(quick=args.quick, work=work))
    print(section.markdown())
    print("\n".join(f"- {k}: {v}" for k, v in section.headlines.items()))
    return 0


if __name__ == "__main__":
    sys.exit(main())
