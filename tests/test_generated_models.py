"""Every chapter model: generated/ is current, the C compiles warning-free, and Python, C and the
equation system agree.

Golden regression: each ``models/*.bg`` is compiled in-process and compared byte for byte with
``generated/<model>/``; only ``make generate`` writes goldens, a missing one fails.
Cross-checks at random states near each model's initial state: Python vs C to relative 1e-12
(identical expressions; only libm and summation order may differ), the analytic Jacobian vs
central differences to 1e-5 relative to the largest entry (h = 1e-7 |x|; truncation ~h^2 and
rounding ~eps/h both stay far below that, while a wrong entry is off by O(1)).
"""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from bgc.build import load_backend
from bgc.codegen import compile_system
from bgc.pipeline import compile_file
from tools.regen import HINT, compare_tree

ROOT = Path(__file__).resolve().parents[1]
MODELS = sorted(p.stem for p in (ROOT / "models").glob("*.bg"))
STRICT_FLAGS = ["-std=c99", "-Wall", "-Wextra", "-Werror", "-pedantic", "-O2"]


@pytest.fixture(scope="module")
def compiled():
    cache: dict[str, dict[str, str]] = {}

    def get(name: str) -> dict[str, str]:
        if name not in cache:
            cwd = os.getcwd()
            os.chdir(ROOT)  # source paths are recorded as given: relative to the repository
            try:
                cache[name] = compile_system(compile_file(f"models/{name}.bg"), "all")
            finally:
                os.chdir(cwd)
        return cache[name]

    return get


def test_every_model_has_a_golden_directory():
    goldens = sorted(p.name for p in (ROOT / "generated").iterdir() if p.is_dir())
    assert goldens == MODELS


@pytest.mark.parametrize("name", MODELS)
def test_generated_code_is_current(name, compiled):
    differences = compare_tree(ROOT / "generated" / name, compiled(name))
    assert not differences, "\n".join(differences) + f"\n{HINT}"


def test_regression_check_catches_a_hand_edited_golden(tmp_path, compiled):
    shutil.copytree(ROOT / "generated" / "shunt_motor", tmp_path / "shunt_motor")
    edited = tmp_path / "shunt_motor" / "shunt_motor.c"
    text = edited.read_text()
    edited.write_text(text.replace("const double", "const  double", 1))
    differences = compare_tree(tmp_path / "shunt_motor", compiled("shunt_motor"))
    assert len(differences) == 1
    assert "shunt_motor.c (golden)" in differences[0] and "-" in differences[0]


def test_generation_is_identical_under_other_hash_seeds(tmp_path):
    env = dict(os.environ, PYTHONHASHSEED="987654")
    result = subprocess.run([sys.executable, "-m", "tools.regen", "--check"], cwd=ROOT, env=env,
                            capture_output=True, text=True)
    assert result.returncode == 0, result.stdout[-3000:] + result.stderr[-3000:]


@pytest.mark.parametrize("name", MODELS)
def test_generated_c_compiles_with_strict_flags(name, tmp_path):
    compiler = shutil.which(os.environ.get("CC", "cc")) or shutil.which("gcc")
    assert compiler, "a C compiler is needed to check the C target"
    result = subprocess.run([compiler, *STRICT_FLAGS, "-c", str(ROOT / "generated" / name / f"{name}.c"),
                             "-o", str(tmp_path / f"{name}.o")], capture_output=True, text=True)
    assert result.returncode == 0 and result.stderr == "", result.stderr


def _points(module, rng, count=8):
    p0, m0 = module.default_parameters(), module.initial_modes()
    x0 = module.x0(p0)
    for _ in range(count):
        x = x0 * rng.uniform(0.8, 1.2, x0.shape) + rng.uniform(0.05, 0.5, x0.shape)
        p = p0 * rng.uniform(0.9, 1.1, p0.shape)
        yield float(rng.uniform(0.0, 1.0)), x, p, m0


def _close(actual, expected, rtol, what):
    expected = np.asarray(expected, dtype=float)
    scale = max(1.0, float(np.max(np.abs(expected)))) if expected.size else 1.0
    np.testing.assert_allclose(actual, expected, rtol=rtol, atol=rtol * scale, err_msg=what)


@pytest.fixture(scope="module")
def cache_dir(tmp_path_factory):
    return tmp_path_factory.mktemp("bgc-cache")


FUNCTIONS = ("rhs", "outputs", "jacobian", "input_jacobian", "output_jacobian", "output_input_jacobian", "events")


@pytest.mark.parametrize("name", MODELS)
def test_python_and_c_agree_and_jacobians_match_differences(name, cache_dir):
    """Python vs C for every function of the state, at random inputs too; A, B, C and D vs central
    differences of rhs and outputs in x and in u (the tolerance of the module docstring)."""
    directory = ROOT / "generated" / name
    py = load_backend(directory, "python", cache_dir=cache_dir)
    c = load_backend(directory, "c", cache_dir=cache_dir)
    rng = np.random.default_rng(12)
    with np.errstate(all="ignore"):
        for t, x, p, modes in _points(py, rng):
            u = py.default_inputs(t, p) + rng.uniform(-1.0, 1.0, len(py.INPUT_NAMES))
            for function in FUNCTIONS:
                _close(getattr(c, function)(t, x, u, p, modes), getattr(py, function)(t, x, u, p, modes), 1e-12,
                       f"{name}.{function}")
            if not py.JACOBIAN_IS_ANALYTIC:
                continue
            for analytic, of, wrt in (("jacobian", "rhs", 1), ("input_jacobian", "rhs", 2),
                                      ("output_jacobian", "outputs", 1), ("output_input_jacobian", "outputs", 2)):
                numeric = _differences(getattr(py, of), (t, x, u, p, modes), wrt)
                _close(getattr(py, analytic)(t, x, u, p, modes), numeric, 1e-5, f"{name} {analytic}")


def _differences(function, arguments: tuple, wrt: int) -> np.ndarray:
    """Central differences of function(*arguments) with respect to arguments[wrt] (h = 1e-7 max(1, |v|))."""
    rows = len(function(*arguments))
    columns = []
    for j in range(len(arguments[wrt])):
        up, down = list(arguments), list(arguments)
        up[wrt], down[wrt] = np.array(arguments[wrt], dtype=float), np.array(arguments[wrt], dtype=float)
        h = 1e-7 * max(1.0, abs(up[wrt][j]))
        up[wrt][j] += h
        down[wrt][j] -= h
        columns.append((function(*up) - function(*down)) / (2 * h))
    return np.stack(columns, axis=1) if columns else np.zeros((rows, 0))


@pytest.mark.parametrize("name", MODELS)
def test_generated_python_imports_without_bgc(name):
    """The checked-in module runs in a fresh interpreter in which bgc cannot be imported."""
    code = ("import sys; sys.modules['bgc'] = None; sys.path.insert(0, sys.argv[1]); "
            f"import {name} as m; p = m.default_parameters(); "
            "print(len(m.rhs(0.0, m.x0(p), m.default_inputs(0.0, p), p, m.initial_modes())), len(m.STATE_NAMES))")
    result = subprocess.run([sys.executable, "-I", "-c", code, str(ROOT / "generated" / name)],
                            capture_output=True, text=True)
    assert result.returncode == 0, result.stderr
    derivatives, states = map(int, result.stdout.split())
    assert derivatives == states > 0
