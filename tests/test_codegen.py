"""Code generation: generated Python and C against each other, against calculus and against physics.

The systems are built by hand in ``test_codegen_systems.py``.  Python and C evaluate the same
printed expressions in the same order, so they agree to a few ulps; where they may not be
bit-identical (LU in C vs LAPACK in numpy, libm vs numpy's SIMD functions) the tolerance is
1e-12 relative, as the issue asks.
"""

from __future__ import annotations

import functools
import hashlib
import os
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import test_codegen_systems as systems
from scipy.integrate import solve_ivp

from bgc.build import load_backend
from bgc.codegen import compile_system, write_files

TESTS = Path(__file__).parent
REPO = TESTS.parent
RTOL = 1e-12  # Python vs C: same expressions, same order; only LU/LAPACK and libm/numpy rounding differ
STRICT_FLAGS = ["-std=c99", "-Wall", "-Wextra", "-Werror", "-pedantic", "-O2"]
ANALYTIC = [n for n in systems.SYSTEMS if systems.build(n).jacobian is not None]


def _gcc() -> str:
    compiler = shutil.which("gcc") or shutil.which("cc")
    if compiler is None:
        pytest.fail("no C compiler on PATH: the C target cannot be checked")
    return compiler


@pytest.fixture(scope="module")
def cache_dir(tmp_path_factory) -> Path:
    return tmp_path_factory.mktemp("bgc-cache")


@functools.cache
def _backends(name: str, cache: Path):
    system = systems.build(name)
    return load_backend(system, "python", cache_dir=cache), load_backend(system, "c", cache_dir=cache)


def backends(name: str, cache: Path):
    _gcc()
    return _backends(name, cache)


def sample_points(module, rng: np.random.Generator, count: int = 12):
    """Random (t, x, u, p, modes) near the defaults, away from the kinks of the test systems; the
    inputs u at their defaults at t, moved by a random offset."""
    p0, m0 = module.default_parameters(), module.initial_modes()
    x0 = module.x0(p0)
    for _ in range(count):
        p = p0 * rng.uniform(0.8, 1.25, p0.shape)
        x = x0 * rng.uniform(0.5, 1.5, x0.shape) + rng.uniform(0.1, 1.0, x0.shape) * rng.choice([-1, 1], x0.shape)
        if module.MODEL_NAME == "tanks":
            x = np.abs(x) + 0.2  # positive volumes: the outlet's sqrt(max(e, 0)) has a kink at 0
        if module.MODEL_NAME == "bouncing":
            x[0] = abs(x[0]) + 0.2  # above the floor
        modes = m0 + rng.integers(0, 3, m0.shape)
        t = float(rng.uniform(0.0, 4.0))
        u = module.default_inputs(t, p) + rng.uniform(-0.5, 0.5, len(module.INPUT_NAMES))
        yield t, x, u, p, modes


def assert_close(actual, expected, rtol=RTOL, what=""):
    """Relative agreement; an absolute floor of rtol * max|expected| covers entries that cancel to ~0."""
    expected = np.asarray(expected, dtype=float)
    scale = max(1.0, float(np.max(np.abs(expected)))) if expected.size else 1.0
    np.testing.assert_allclose(actual, expected, rtol=rtol, atol=rtol * scale, err_msg=what)


# ---- Python and C agree ---------------------------------------------------------------------


@pytest.mark.parametrize("name", systems.SYSTEMS)
def test_python_and_c_agree_at_random_points(name, cache_dir):
    py, c = backends(name, cache_dir)
    rng = np.random.default_rng(20240612)
    for t, x, u, p, modes in sample_points(py, rng):
        for function in ("rhs", "outputs", "jacobian", "input_jacobian", "output_jacobian", "output_input_jacobian",
                         "events", "guards"):
            assert_close(getattr(c, function)(t, x, u, p, modes), getattr(py, function)(t, x, u, p, modes),
                         what=f"{name}.{function} at t={t}, x={x}, p={p}, modes={modes}")
        for k in range(len(py.EVENT_DIRECTIONS)):
            pairs = zip(c.apply_event(k, t, x, u, p, modes), py.apply_event(k, t, x, u, p, modes), strict=True)
            for got, want in pairs:
                assert_close(got, want, what=f"{name}.apply_event({k})")
        assert_close(c.x0(p), py.x0(p))
        assert_close(c.default_inputs(t, p), py.default_inputs(t, p))
        assert_close(c.constants(p), py.constants(p))
        assert_close(c.time_events(p), py.time_events(p))
        assert_close(c.periodic_events(p), py.periodic_events(p))


@pytest.mark.parametrize("name", systems.SYSTEMS)
def test_c_backend_exposes_the_python_tables(name, cache_dir):
    py, c = backends(name, cache_dir)
    for attribute in ("STATE_NAMES", "PARAMETER_NAMES", "MODE_NAMES", "OUTPUT_NAMES", "EVENT_DIRECTIONS",
                      "SOURCE_SHA256", "BGC_VERSION", "JACOBIAN_IS_ANALYTIC"):
        assert getattr(c, attribute) == getattr(py, attribute)
    np.testing.assert_array_equal(c.default_parameters(), py.default_parameters())
    np.testing.assert_array_equal(c.initial_modes(), py.initial_modes())


@pytest.mark.parametrize("name", systems.SYSTEMS)
def test_vectorized_functions_match_column_by_column(name, cache_dir):
    py, c = backends(name, cache_dir)
    points = list(sample_points(py, np.random.default_rng(7), count=6))
    u, p, modes = points[0][2], points[0][3], points[0][4]
    times = np.array([t for t, *_ in points])
    xs = np.stack([x for _, x, *_ in points], axis=1)
    # numpy's element-wise functions may differ from the math module by an ulp: RTOL covers it
    derivatives = np.stack([py.rhs(times[0], x, u, p, modes) for x in xs.T], axis=1)
    assert_close(py.rhs_vectorized(times[0], xs, u, p, modes), derivatives)
    assert_close(c.rhs_vectorized(times[0], xs, u, p, modes), derivatives)
    assert_close(py.rhs_vectorized(times[0], xs[:, 0], u, p, modes), derivatives[:, 0])
    outputs = np.stack([py.outputs(t, x, u, p, modes) for t, x in zip(times, xs.T, strict=True)], axis=1)
    assert_close(py.outputs_vectorized(times, xs, u, p, modes), outputs)
    assert_close(c.outputs_vectorized(times, xs, u, p, modes), outputs)


# ---- calculus and physics -------------------------------------------------------------------


def central_differences(function, t, x, u, p, modes, step=1e-6, wrt="x"):
    """d function / d x (or d u), column by column, with h = step * max(1, |v_j|)."""
    v = np.array(x if wrt == "x" else u, dtype=float)
    columns = []
    for j in range(len(v)):
        h = step * max(1.0, abs(v[j]))
        up, down = v.copy(), v.copy()
        up[j] += h
        down[j] -= h
        at = (lambda w: function(t, w, u, p, modes)) if wrt == "x" else (lambda w: function(t, x, w, p, modes))
        columns.append((at(up) - at(down)) / (up[j] - down[j]))
    rows = len(function(t, x, u, p, modes))
    return np.stack(columns, axis=1) if columns else np.zeros((rows, 0))


@pytest.mark.parametrize("name", ANALYTIC)
def test_analytic_jacobian_matches_central_differences(name, cache_dir):
    py, _ = backends(name, cache_dir)
    assert py.JACOBIAN_IS_ANALYTIC
    for t, x, u, p, modes in sample_points(py, np.random.default_rng(11)):
        # Central differences with h = 1e-6 |x|: truncation ~ h^2 |f'''| ~ 1e-12 and rounding
        # ~ eps |f| / h ~ 1e-10 relative to the largest entry, so 1e-6 leaves a wide margin while
        # still catching any wrong entry (those are off by O(1)).  The same for B, C and D.
        for analytic, function, wrt in (("jacobian", py.rhs, "x"), ("input_jacobian", py.rhs, "u"),
                                        ("output_jacobian", py.outputs, "x"),
                                        ("output_input_jacobian", py.outputs, "u")):
            assert_close(getattr(py, analytic)(t, x, u, p, modes),
                         central_differences(function, t, x, u, p, modes, wrt=wrt), rtol=1e-6,
                         what=f"{name}.{analytic} at x={x}, u={u}")


@pytest.mark.parametrize("name", systems.SYSTEMS)
def test_input_defaults_are_the_declared_expressions(name, cache_dir):
    py, c = backends(name, cache_dir)
    system = systems.build(name)
    assert py.INPUT_NAMES == c.INPUT_NAMES == tuple(i.name for i in system.inputs)
    assert py.INPUT_DEFAULTS == tuple(str(i.default) for i in system.inputs)
    if name == "bouncing":  # wind = sin(3 t) / 10
        p = py.default_parameters()
        for t in (0.0, 0.3, 2.0):
            for model in (py, c):
                assert model.default_inputs(t, p) == pytest.approx([0.1 * np.sin(3 * t)], rel=1e-15)


def test_finite_difference_fallback_matches_analytic_jacobian(cache_dir):
    numeric, numeric_c = backends("rlc_numeric_jacobian", cache_dir)
    exact, _ = backends("rlc", cache_dir)
    assert not numeric.JACOBIAN_IS_ANALYTIC and numeric.JACOBIAN_SPARSITY is None
    for t, x, u, p, modes in sample_points(exact, np.random.default_rng(5)):
        # The RLC right-hand side is linear, so central differences are exact up to rounding:
        # eps * |f| / h with h ~ 6e-6 gives ~ 4e-11 relative; 1e-8 is safe.
        assert_close(numeric.jacobian(t, x, u, p, modes), exact.jacobian(t, x, u, p, modes), rtol=1e-8)
        # C runs the same difference formula on the same right-hand side: identical but for ulps
        # of rhs amplified by 1/h ~ 2e5, i.e. below 1e-10
        assert_close(numeric_c.jacobian(t, x, u, p, modes), numeric.jacobian(t, x, u, p, modes), rtol=1e-10)
        # the outputs of the RLC are linear too: C by differences, exact to rounding as above
        assert_close(numeric.output_jacobian(t, x, u, p, modes), exact.output_jacobian(t, x, u, p, modes), rtol=1e-8)
        assert_close(numeric_c.output_jacobian(t, x, u, p, modes), numeric.output_jacobian(t, x, u, p, modes),
                     rtol=1e-10)


@pytest.mark.parametrize("backend", [0, 1], ids=["python", "c"])
def test_solve_ivp_reproduces_the_analytic_rlc_response(backend, cache_dir):
    model = backends("rlc", cache_dir)[backend]
    p, modes = model.default_parameters(), model.initial_modes()
    V, R, L, C = (p[model.PARAMETER_NAMES.index(n)] for n in ("V", "R", "L", "C"))
    times = np.linspace(0.0, 3.0, 61)
    solution = solve_ivp(model.rhs, (0.0, 3.0), model.x0(p), args=([], p, modes), jac=model.jacobian,
                         method="Radau", t_eval=times, rtol=1e-11, atol=1e-13)
    assert solution.success
    alpha = R / (2 * L)
    omega = np.sqrt(1 / (L * C) - alpha**2)
    decay = np.exp(-alpha * times)
    charge = C * V * (1 - decay * (np.cos(omega * times) + alpha / omega * np.sin(omega * times)))
    current = V / (L * omega) * decay * np.sin(omega * times)
    # solver tolerance 1e-11 relative; the global error stays below 1e-8 of the amplitudes C V and V / (L omega)
    np.testing.assert_allclose(solution.y[0], charge, rtol=0, atol=1e-8 * C * V)
    np.testing.assert_allclose(solution.y[1] / L, current, rtol=0, atol=1e-8 * V / (L * omega))
    outputs = model.outputs_vectorized(times, solution.y, [], p, modes)
    np.testing.assert_allclose(outputs[0], current, rtol=0, atol=1e-8 * V / (L * omega))


def test_linear_block_solves_the_mass_matrix(cache_dir):
    py, c = backends("cart_pendulum", cache_dir)
    names = py.PARAMETER_NAMES
    for t, x, u, p, modes in sample_points(py, np.random.default_rng(3)):
        m1, m2, l, J, g, k, F = (p[names.index(n)] for n in ("m1", "m2", "l", "J", "g", "k", "F"))
        _, phi, v, w = x
        matrix = np.array([[m1 + m2, m2 * l * np.cos(phi)], [m2 * l * np.cos(phi), m2 * l**2 + J]])
        force = np.array([F - k * x[0] + m2 * l * np.sin(phi) * w**2, -m2 * g * l * np.sin(phi)])
        expected = np.concatenate([[v, w], np.linalg.solve(matrix, force)])
        assert_close(py.rhs(t, x, u, p, modes), expected)
        assert_close(c.rhs(t, x, u, p, modes), expected)


def test_newton_block_solves_the_algebraic_loop(cache_dir):
    py, c = backends("newton_loop", cache_dir)
    a_index, b_index = py.PARAMETER_NAMES.index("a"), py.PARAMETER_NAMES.index("b")
    for t, x, u, p, modes in sample_points(py, np.random.default_rng(13)):
        for model in (py, c):
            z1, z2 = model.outputs(t, x, u, p, modes)
            # Newton stops when the step is below 1e-12 (1 + |z|); quadratic convergence leaves
            # residuals far below that, so 1e-12 absolute holds with room
            assert abs(z1 + p[a_index] * z2**3 - x[0]) < 1e-12
            assert abs(z2 - np.tanh(p[b_index] * z1) - x[1]) < 1e-12
            assert_close(model.rhs(t, x, u, p, modes), [-z1, z1 - 2 * z2])


# ---- modes, events, helpers -----------------------------------------------------------------


@pytest.mark.parametrize("backend", [0, 1], ids=["python", "c"])
def test_events_guards_and_actions(backend, cache_dir):
    model = backends("bouncing", cache_dir)[backend]
    p, modes = model.default_parameters(), model.initial_modes()
    e, t_stop, h_mark = (p[model.PARAMETER_NAMES.index(n)] for n in ("e", "t_stop", "h_mark"))
    assert model.EVENT_DIRECTIONS == (-1, 1, 0)
    assert model.EVENT_TRIGGERS == ("falling", "at", "crossing")
    x, u = np.array([0.25, -3.0]), model.default_inputs(1.0, p)
    np.testing.assert_array_equal(model.events(1.0, x, u, p, modes), [0.25, 1.0 - t_stop, 0.25 - h_mark])
    np.testing.assert_array_equal(model.guards(1.0, x, u, p, modes), [1.0, 1.0, 0.0])
    new_x, new_modes = model.apply_event(0, 1.0, x, u, p, modes)
    np.testing.assert_array_equal(new_x, [0.25, 3.0 * e])
    np.testing.assert_array_equal(new_modes, [0.0, 1.0])
    np.testing.assert_array_equal(x, [0.25, -3.0])  # the caller's arrays are untouched
    held = np.array([1.0, 5.0])  # stuck: the guard of the bounce is false, nothing changes
    np.testing.assert_array_equal(model.apply_event(0, 1.0, x, u, p, held)[0], x)
    np.testing.assert_array_equal(model.guards(1.0, x, u, p, held), [0.0, 1.0, 1.0])
    after_x, after_modes = model.apply_event(1, t_stop, x, u, p, modes)
    np.testing.assert_array_equal(after_x, [0.25, 0.0])
    np.testing.assert_array_equal(after_modes, [1.0, 0.0])
    np.testing.assert_array_equal(model.rhs(1.0, after_x, u, p, after_modes), [0.0, 0.0])
    with pytest.raises(IndexError):
        model.apply_event(3, 1.0, x, u, p, modes)
    np.testing.assert_array_equal(model.TIME_EVENTS(p), [p[model.PARAMETER_NAMES.index("t_on")]])
    T, duty = (p[model.PARAMETER_NAMES.index(n)] for n in ("T", "duty"))
    np.testing.assert_array_equal(model.PERIODIC_EVENTS(p), [[T, 0.0], [T, duty * T]])


@pytest.mark.parametrize("backend", [0, 1], ids=["python", "c"])
def test_signal_helpers_have_the_documented_values(backend, cache_dir):
    model = backends("bouncing", cache_dir)[backend]
    p, modes = model.default_parameters(), np.array([0.0, 2.0])
    index = model.OUTPUT_NAMES.index
    # defaults: F = 3, pwm period 0.25 with duty 0.3 (on for 0.075 s), switched on at t_on = 0.5,
    # pulse window [0.5, 3), ramp from 0.5, limit to [-1, 1]
    cases = [(0.4, 0.0, 0.0, 0.0), (0.5, 3.0, 1.0, 0.0), (0.55, 3.0, 1.0, 0.05), (0.6, 0.0, 1.0, 0.1),
             (0.76, 3.0, 1.0, 0.26), (3.0, 3.0, 0.0, 2.5)]
    for t, force, window, ramp in cases:
        y = model.outputs(t, np.array([1.0, -2.5]), model.default_inputs(t, p), p, modes)
        assert y[index("force_out")] == force, t
        assert y[index("window")] == window, t
        assert y[index("ramp_out")] == pytest.approx(ramp, abs=1e-15), t
        assert y[index("v_limited")] == -1.0
        assert y[index("hits")] == 2.0


# ---- the generated files --------------------------------------------------------------------


def test_generated_python_imports_without_bgc(tmp_path):
    """Each module runs in a fresh interpreter (-I: no PYTHONPATH, no user site) with bgc blocked."""
    for name in systems.SYSTEMS:
        write_files(tmp_path / name, compile_system(systems.build(name), "python"))
    script = "\n".join([
        "import sys, importlib",
        "sys.modules['bgc'] = None  # any 'import bgc' inside a generated module now fails",
        "for name in sys.argv[1:]:",
        "    sys.path.insert(0, name)",
        "    m = importlib.import_module(name)",
        "    p, modes = m.default_parameters(), m.initial_modes()",
        "    x = m.x0(p)",
        "    u = m.default_inputs(0.1, p)",
        "    assert m.rhs(0.1, x, u, p, modes).shape == x.shape",
        "    assert m.jacobian(0.1, x, u, p, modes).shape == (len(x), len(x))",
        "    assert m.input_jacobian(0.1, x, u, p, modes).shape == (len(x), len(u))",
        "    assert m.outputs(0.1, x, u, p, modes).shape == (len(m.OUTPUT_NAMES),)",
        "    print(name, sorted(k for k in sys.modules if k.split('.')[0] in ('bgc', 'sympy', 'jinja2')))",
    ])
    result = subprocess.run([sys.executable, "-I", "-c", script, *systems.SYSTEMS], cwd=tmp_path,
                            capture_output=True, text=True)
    assert result.returncode == 0, result.stderr
    assert result.stdout.split("\n")[:-1] == [f"{name} ['bgc']" for name in systems.SYSTEMS]
    for name in systems.SYSTEMS:
        imports = [line for line in (tmp_path / name / f"{name}.py").read_text().splitlines()
                   if line.startswith(("import ", "from "))]
        assert imports == ["import math", "import numpy"]


@pytest.mark.parametrize("name", systems.SYSTEMS)
def test_generated_c_compiles_warning_free(name, tmp_path):
    compiler = _gcc()
    write_files(tmp_path, compile_system(systems.build(name), "c"))
    result = subprocess.run([compiler, *STRICT_FLAGS, "-c", f"{name}.c", "-o", f"{name}.o"], cwd=tmp_path,
                            capture_output=True, text=True)
    assert result.returncode == 0, result.stderr
    assert result.stderr == ""
    assert "#include <" not in (tmp_path / f"{name}.c").read_text().replace("#include <math.h>", "")


def test_several_models_link_into_one_program(tmp_path, cache_dir):
    """Prefixes keep models apart: two models in one executable, called from plain C."""
    compiler = _gcc()
    for name in ("rlc", "tanks"):
        write_files(tmp_path, compile_system(systems.build(name), "c"))
    (tmp_path / "main.c").write_text("""\
#include <stdio.h>
#include "rlc.h"
#include "tanks.h"

int main(void)
{
    double p1[RLC_N_PARAMETERS], x1[RLC_N_STATES], d1[RLC_N_STATES];
    double p2[TANKS_N_PARAMETERS], x2[TANKS_N_STATES], d2[TANKS_N_STATES];
    rlc_default_parameters(p1);
    tanks_default_parameters(p2);
    rlc_x0(p1, x1);
    tanks_x0(p2, x2);
    x1[RLC_X_L1__p] = 0.25;
    if (rlc_rhs(0.0, x1, 0, p1, 0, d1) != RLC_OK || tanks_rhs(0.0, x2, 0, p2, 0, d2) != TANKS_OK) {
        return 1;
    }
    printf("%.17g %.17g %.17g %.17g\\n", d1[RLC_X_C1__q], d1[RLC_X_L1__p],
           d2[TANKS_X_tank1__C1__q], d2[TANKS_X_tank2__C1__q]);
    return 0;
}
""")
    build = subprocess.run([compiler, *STRICT_FLAGS, "-o", "both", "main.c", "rlc.c", "tanks.c", "-lm"],
                           cwd=tmp_path, capture_output=True, text=True)
    assert build.returncode == 0, build.stderr
    run = subprocess.run([str(tmp_path / "both")], capture_output=True, text=True, check=True)
    rlc, _ = backends("rlc", cache_dir)
    tanks, _ = backends("tanks", cache_dir)
    p1, p2 = rlc.default_parameters(), tanks.default_parameters()
    expected = [*rlc.rhs(0.0, np.array([0.0, 0.25]), [], p1, []), *tanks.rhs(0.0, tanks.x0(p2), [], p2, [])]
    assert_close([float(v) for v in run.stdout.split()], expected)


def _hash_in_subprocess(seed: str) -> str:
    script = ("import hashlib, sys; sys.path.insert(0, sys.argv[1]); import test_codegen_systems as s; "
              "from bgc.codegen import compile_system; h = hashlib.sha256()\n"
              "for n in s.SYSTEMS:\n"
              "    for name, text in compile_system(s.build(n), 'all').items():\n"
              "        h.update(name.encode() + text.encode())\n"
              "print(h.hexdigest())")
    env = dict(os.environ, PYTHONHASHSEED=seed)
    result = subprocess.run([sys.executable, "-c", script, str(TESTS)], env=env, capture_output=True, text=True,
                            cwd=REPO)
    assert result.returncode == 0, result.stderr
    return result.stdout.strip()


def test_output_is_identical_under_different_hash_seeds():
    first, second = _hash_in_subprocess("0"), _hash_in_subprocess("123")
    assert first == second
    here = hashlib.sha256()
    for n in systems.SYSTEMS:
        for name, text in compile_system(systems.build(n), "all").items():
            here.update(name.encode() + text.encode())
    assert here.hexdigest() == first


def test_header_names_model_source_hash_and_version():
    from bgc import __version__

    files = compile_system(systems.rlc(), "all")
    assert sorted(files) == ["rlc.c", "rlc.h", "rlc.py"]
    for name, text in files.items():
        head = "\n".join(text.splitlines()[:6])
        assert "rlc -- test system rlc" in head, name
        assert f"source: tests/rlc.bg (sha256 {systems.SHA})" in head, name
        assert f"bgc version: {__version__}" in head, name
        assert "generated by bgc; do not edit; regenerate with `make generate`" in head, name
    assert "RLC_X_C1__q 0" in files["rlc.h"]
    assert "#define RLC_P_R 1  /* resistance [Ohm] */" in files["rlc.h"]


def test_absolute_source_paths_do_not_reach_the_output():
    from dataclasses import replace

    system = replace(systems.rlc(), source_path="/home/someone/models/rlc.bg")
    for text in compile_system(system, "all").values():
        assert "/home/someone" not in text
        assert "source: rlc.bg" in text


def test_every_assignment_is_commented_with_its_bond_graph_relation():
    files = compile_system(systems.rlc(), "all")
    assert "    b5__e = b1__e - b3__e - b4__e  # 1-junction j1: e2 = e1 - e3 - e4\n" in files["rlc.py"]
    assert "    const double b5__e = b1__e - b3__e - b4__e;  /* 1-junction j1: e2 = e1 - e3 - e4 */\n" in files["rlc.c"]
    assert "    out[RLC_X_L1__p] = b5__e;  /* I L1: der(p) = e2 */\n" in files["rlc.c"]
    assert "    const double C1__q = x[RLC_X_C1__q];  /* q of C element 'C1' [C] */\n" in files["rlc.c"]


def test_comment_text_cannot_end_a_c_comment(tmp_path):
    from dataclasses import replace

    from bgc.ode import Origin

    system = systems.rlc()
    step = replace(system.steps[0], origin=Origin("tricky */ text ??= with trigraph"))
    system = replace(system, steps=(step, *system.steps[1:]))
    files = compile_system(system, "c")
    assert "tricky * / text ? ?= with trigraph" in files["rlc.c"]
    write_files(tmp_path, files)
    result = subprocess.run([_gcc(), *STRICT_FLAGS, "-c", "rlc.c"], cwd=tmp_path, capture_output=True, text=True)
    assert result.returncode == 0, result.stderr


def test_constants_are_hoisted_into_constants():
    files = compile_system(systems.tanks(), "all")
    c, py = files["tanks.c"], files["tanks.py"]
    assert "    const double tank1__C1__k = rho_g/A1;  /* C tank1.C1: rho_g / A1 */\n" in c
    rhs_c = c[c.index("int tanks_rhs("):c.index("int tanks_outputs(")]
    assert "p[TANKS_P_rho_g]" not in rhs_c and "    tanks_constants(p, bgc_c);\n" in rhs_c
    assert "    const double tank1__C1__k = bgc_c[TANKS_C_tank1__C1__k];  /* C tank1.C1: rho_g / A1 */\n" in rhs_c
    rhs_py = py[py.index("def rhs("):py.index("def rhs_vectorized(")]
    assert "rho_g = p[" not in rhs_py and "    bgc_c = constants(p)\n" in rhs_py
    assert "    tank1__C1__k = bgc_c[0]  # C tank1.C1: rho_g / A1\n" in rhs_py


def test_cse_temporaries_only_in_jacobian_and_blocks():
    files = compile_system(systems.cart_pendulum(), "all")
    py = files["cart_pendulum.py"]
    rhs = py[py.index("def rhs("):py.index("def rhs_vectorized(")]
    assert "        cse_" not in rhs and "    cse_0 = " in rhs  # inside the linear block only
    assert "def jacobian(" in py and "cse_" in py[py.index("def jacobian("):py.index("def events(")]
    # the 2 x 2 mass matrix is within UNROLL_LIMIT: its LU is written out, in C as in the scalar Python
    assert "(derivative causality): LU with partial pivoting, written out */" in files["cart_pendulum.c"]
    assert "Newton's method with the analytic Jacobian" in compile_system(systems.newton_loop(), "c")["newton_loop.c"]


def test_unknown_target_is_rejected():
    with pytest.raises(ValueError, match="unknown target"):
        compile_system(systems.rlc(), "fortran")
