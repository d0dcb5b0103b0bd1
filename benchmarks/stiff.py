"""The stiff family: bgc's implicit native method against scipy's and SUNDIALS' stiff solvers.

A mass-spring-damper chain (``families.chain``: n masses, each with a damper to the ground, joined
by springs, the last to a wall; m = 1, k = 100) with the damping chosen for a stiffness ratio of
1e6 (``stiff_damping``: the fast modes near -d/m, the slowest near -k (pi / 2n)^2 / d; the ratio of
the extreme eigenvalues of the Jacobian is measured and reported), pushed by F = 1 from rest for
three of its slowest time constants.  The same run, rtol 1e-6 and atol 1e-10, by:

- bgc rodas4: ``bgc.simulate(model, ..., method="rodas4")`` on the C backend: the whole run in the C
  runtime, RODAS4 with the analytic Jacobian and a banded LU (the states in reverse Cuthill-McKee
  order, bandwidth 1 for this chain);
- scipy Radau and BDF: ``solve_ivp`` on bgc's generated Python ``rhs`` and its analytic ``jacobian``
  (given to scipy as a sparse matrix of the entries of ``JACOBIAN_SPARSITY``, so that scipy factors
  it with its sparse LU instead of a dense one);
- SUNDIALS CVODE (BDF, through scikit-sundae in its own venv, build/sundae-venv, from
  benchmarks/sundae-requirements.txt) on the same generated Python ``rhs`` and ``jacobian``, with
  its banded direct solver of the chain's bandwidth.

Every run's states at the 101 sampled instants must agree with bgc's to ``AGREEMENT`` of each
state's largest magnitude before a time counts.  Wall times are medians (one run at N = 1000).
"""

from __future__ import annotations

import json
import math
import subprocess
import sys
import venv
from pathlib import Path

import numpy

from .families import chain
from .harness import ROOT, Config, Section, Table, fmt_ratio, fmt_time, median_time, ratio

__all__ = ["run", "SIZES", "RTOL", "ATOL", "AGREEMENT", "STIFFNESS", "stiff_damping", "cvode_python"]

SIZES = (10, 100, 1000)
RTOL, ATOL = 1e-6, 1e-10
POINTS = 101
STIFFNESS = 1e6  # the ratio of the extreme eigenvalues the damping is chosen for
#: each solver's states against bgc's, relative to the state's largest magnitude: all four control
#: their local errors to rtol 1e-6 and their global errors on this damped chain stay within a few
#: times that (measured: up to 2e-5 between CVODE's BDF and RODAS4); a wrong Jacobian, model or
#: parameter is off by far more
AGREEMENT = 1e-4
SUNDAE_VENV = ROOT / "build" / "sundae-venv"
REQUIREMENTS = Path(__file__).with_name("sundae-requirements.txt")
SCRIPT = Path(__file__).with_name("stiff_cvode.py")


def stiff_damping(n: int, m: float = 1.0, k: float = 100.0) -> float:
    """The damping d of ``chain(n)`` for a stiffness ratio of about STIFFNESS: (d/m) / (k (pi/2n)^2 / d)."""
    return math.sqrt(STIFFNESS * m * k) * math.pi / (2 * n)


def cvode_python(venv_dir: Path = SUNDAE_VENV) -> Path:
    """The interpreter of the CVODE venv, created and installed on first use."""
    python = venv_dir / "bin" / "python"
    stamp = venv_dir / ".installed"
    if python.exists() and stamp.exists() and stamp.read_text() == REQUIREMENTS.read_text():
        return python
    print(f"bench: installing scikit-sundae into {venv_dir} ...", flush=True)
    venv.EnvBuilder(with_pip=True, clear=True).create(venv_dir)
    install = subprocess.run([str(python), "-m", "pip", "install", "-q", "--disable-pip-version-check",
                              "-r", str(REQUIREMENTS)], capture_output=True, text=True)
    if install.returncode != 0:
        raise RuntimeError(f"installing scikit-sundae failed:\n{install.stdout}{install.stderr}")
    stamp.write_text(REQUIREMENTS.read_text())
    return python


def _models(n: int, work: Path):
    """The C and Python backends of chain(n), and the Python module's file (for the CVODE venv)."""
    import bgc
    from bgc.build import load_backend
    from bgc.codegen import compile_system

    path = work / f"chain_{n}.bg"
    path.write_text(chain(n), encoding="utf-8")
    system = bgc.compile_model(str(path))
    module = work / f"chain_{n}.py"
    module.write_text(compile_system(system, "python")[f"chain_{n}.py"], encoding="utf-8")
    return load_backend(system, "c", cache_dir=work), load_backend(system, "python", cache_dir=work), module


def _setting(py, parameters: dict) -> tuple:
    """The model's vectors at these parameters, its Jacobian at rest, the measured stiffness ratio
    and the span (three of the slowest time constants)."""
    p = py.default_parameters()
    for name, value in parameters.items():
        p[list(py.PARAMETER_NAMES).index(name)] = value
    modes, x0 = py.initial_modes(), py.x0(p)
    u = py.default_inputs(0.0, p)
    rates = numpy.abs(numpy.linalg.eigvals(py.jacobian(0.0, x0, u, p, modes)).real)
    return p, modes, x0, u, float(rates.max() / rates.min()), 3.0 / float(rates.min())


def _scipy(py, p, modes, x0, u, t_end: float, grid, method: str):
    """solve_ivp on the generated Python rhs and jacobian (sparse, from JACOBIAN_SPARSITY)."""
    import scipy.sparse
    from scipy.integrate import solve_ivp

    rows, columns = (numpy.array(v, dtype=int) for v in zip(*py.JACOBIAN_SPARSITY, strict=True))
    shape = (len(x0), len(x0))

    def jacobian(t, x):
        return scipy.sparse.csc_matrix((py.jacobian(t, x, u, p, modes)[rows, columns], (rows, columns)), shape=shape)

    def solve():
        solution = solve_ivp(lambda t, x: py.rhs(t, x, u, p, modes), (0.0, t_end), x0, method=method, t_eval=grid,
                             rtol=RTOL, atol=ATOL, jac=jacobian)
        if not solution.success:
            raise RuntimeError(f"scipy {method} failed: {solution.message}")
        return solution.y.T

    return solve


def _agreement(reference: numpy.ndarray, other: numpy.ndarray) -> float:
    """The largest difference of any state at any sampled instant, relative to the state's largest magnitude."""
    scale = numpy.maximum(numpy.abs(reference).max(axis=0), 1e-300)
    return float((numpy.abs(other - reference) / scale).max())


def _cvode(python: Path, module: Path, parameters: dict, t_end: float, bandwidths: tuple[int, int], repeats: int,
           work: Path) -> dict:
    settings = work / "parameters.json"
    settings.write_text(json.dumps(parameters), encoding="utf-8")
    out = subprocess.run([str(python), str(SCRIPT), str(module), str(settings), repr(t_end), repr(RTOL), repr(ATOL),
                          str(POINTS), *map(str, bandwidths), str(repeats)], capture_output=True,
                         text=True, check=True, timeout=3600)
    return json.loads(out.stdout.strip().splitlines()[-1])


def _measure(n: int, config: Config, python: Path, table: Table) -> None:
    import bgc
    from bgc.codegen.banded import band_order

    work = config.work / "stiff"
    work.mkdir(parents=True, exist_ok=True)
    c, py, module = _models(n, work)
    parameters = {"d": stiff_damping(n)}
    p, modes, x0, u, stiffness, t_end = _setting(py, parameters)
    grid = numpy.linspace(0.0, t_end, POINTS)
    repeats = config.times() if n <= 100 else 1
    band = band_order(len(x0), py.JACOBIAN_SPARSITY)
    lower = max(i - j for i, j in py.JACOBIAN_SPARSITY)  # CVODE's bandwidths, in the model's own order
    upper = max(j - i for i, j in py.JACOBIAN_SPARSITY)

    def ours():
        return bgc.simulate(c, t_end, parameters=parameters, method="rodas4", rtol=RTOL, atol=ATOL, points=POINTS).x

    reference = ours()
    times, agreements = {"bgc": median_time(ours, repeats, warmup=True)}, {}
    for method in ("Radau", "BDF"):
        solve = _scipy(py, p, modes, x0, u, t_end, grid, method)
        agreements[method] = _agreement(reference, solve())
        times[method] = median_time(solve, repeats)
    cvode = _cvode(python, module, parameters, t_end, (lower, upper), repeats, work)
    agreements["CVODE"] = _agreement(reference, numpy.array(cvode["x"]))
    times["CVODE"] = float(numpy.median(cvode["seconds"]))
    agree = all(value <= AGREEMENT for value in agreements.values())
    worst = max(agreements.values())
    cells = [n, 2 * n, f"{stiffness:.2g}", f"{t_end:.3g} s", f"{band.lower}/{band.upper}", f"{worst:.1e}",
             fmt_time(times["bgc"]), fmt_time(times["Radau"]), fmt_time(times["BDF"]), fmt_time(times["CVODE"])]
    cells += [fmt_ratio(ratio(times[k], times["bgc"])) if agree else "not counted" for k in ("Radau", "BDF", "CVODE")]
    table.add(cells, n=n, states=2 * n, stiffness=stiffness, t_end=t_end, lower=band.lower, upper=band.upper,
              agreement=agreements, agree=agree, seconds=times, repeats=repeats, cvode_version=cvode["version"])
    print(f"  stiff chain N={n}: bgc {times['bgc']:.3g} s, Radau {times['Radau']:.3g} s, BDF {times['BDF']:.3g} s, "
          f"CVODE {times['CVODE']:.3g} s; agreement {worst:.2g}", flush=True)


def run(config: Config) -> Section:
    section = Section("stiff", "Stiff models: bgc's implicit native method (RODAS4) against scipy and SUNDIALS")
    table = Table(f"Stiff mass-spring-damper chain (stiffness ratio {STIFFNESS:g}), rtol {RTOL:g}, atol {ATOL:g}: "
                  "wall time per simulation",
                  ["N", "states", "stiffness", "span", "band (lower/upper)", "agreement", "bgc rodas4", "scipy Radau",
                   "scipy BDF", "CVODE", "Radau / bgc", "BDF / bgc", "CVODE / bgc"])
    python = cvode_python()
    for n in config.sizes(SIZES, quick=(3,)):
        _measure(n, config, python, table)
    version = table.data[-1]["cvode_version"]
    table.notes += [
        "bgc rodas4: bgc.simulate(..., method=\"rodas4\") on the C backend (the whole run in the C runtime, "
        "RODAS4 with the analytic Jacobian and a banded LU in reverse Cuthill-McKee order).",
        "scipy Radau and BDF: solve_ivp on bgc's generated Python rhs and analytic jacobian (as a sparse matrix "
        "of the entries of JACOBIAN_SPARSITY: scipy's sparse LU).",
        f"CVODE: SUNDIALS CVODE (BDF) through scikit-sundae {version} in its own venv (build/sundae-venv), on the "
        "same generated Python rhs and jacobian, with its banded direct solver.",
        f"agreement: the largest difference of any state at {POINTS} sampled instants between any solver and bgc, "
        f"relative to the state's largest magnitude; a time counts only below {AGREEMENT:g}.",
        f"Medians of {config.times()} runs (one at N = 1000). The span is three of the slowest time constants.",
    ]
    section.tables.append(table)
    for row in table.data:
        if row["agree"] and row["n"] in (100, SIZES[-1]) or config.quick:
            seconds = row["seconds"]
            section.headlines[f"stiff chain N = {row['n']} (rodas4 vs Radau / BDF / CVODE)"] = (
                f"bgc {fmt_ratio(ratio(seconds['Radau'], seconds['bgc']))} / "
                f"{fmt_ratio(ratio(seconds['BDF'], seconds['bgc']))} / "
                f"{fmt_ratio(ratio(seconds['CVODE'], seconds['bgc']))} faster")
    return section


if __name__ == "__main__":
    import tempfile

    sys.exit(print(run(Config(quick="--quick" in sys.argv, work=Path(tempfile.mkdtemp()))).markdown()))
