"""Inputs at run time: u in every generated function, bgc.simulate's sources, --input, B and D.

The RC circuit of ``tests/models/rc_input.bg`` (tau = R C = 1 s, v(0) = 0) has closed forms:
v = U (1 - e^-t) for a constant U and v = a (t - 1 + e^-t) for the ramp u = a t.  Runs integrate
at rtol 1e-10 / atol 1e-12, so 1e-7 relative leaves a wide margin over the integration error
while any wrong input (a default taken for a given value, a table read wrongly) is off by O(1).
"""

from __future__ import annotations

import math
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import sympy

import bgc
from bgc import cli
from bgc.analysis import linearize
from bgc.build import load_backend
from bgc.inputs import InputError, InputTable, read_table

ROOT = Path(__file__).resolve().parents[1]
RC = str(ROOT / "tests" / "models" / "rc_input.bg")
TIGHT = dict(rtol=1e-10, atol=1e-12)
BACKENDS = ["python", "c"]


@pytest.fixture(scope="module")
def rc(tmp_path_factory):
    cache = tmp_path_factory.mktemp("cache")
    system = bgc.compile_model(RC)
    return {backend: load_backend(system, backend, cache_dir=cache) for backend in BACKENDS}


def _ramp(a: float, t: float) -> float:
    return a * (t - 1.0 + math.exp(-t))


@pytest.mark.parametrize("backend", BACKENDS)
def test_the_declared_default_drives_an_input_nobody_sets(rc, backend):
    run = bgc.simulate(rc[backend], 2.0, **TIGHT)
    assert rc[backend].INPUT_NAMES == ("u",) and rc[backend].INPUT_DEFAULTS == ("1",)
    assert run["v"][-1] == pytest.approx(1.0 - math.exp(-2.0), rel=1e-7)
    assert np.all(run["u"] == 1.0)


@pytest.mark.parametrize("backend", BACKENDS)
def test_a_constant_a_function_of_t_and_a_table_drive_the_input(rc, backend):
    model = rc[backend]
    constant = bgc.simulate(model, 2.0, inputs={"u": 3.0}, **TIGHT)
    assert constant["v"][-1] == pytest.approx(3.0 * (1.0 - math.exp(-2.0)), rel=1e-7)
    function = bgc.simulate(model, 2.0, inputs={"u": lambda t: 2.0 * t}, **TIGHT)
    assert function["v"][-1] == pytest.approx(_ramp(2.0, 2.0), rel=1e-7)
    # a table: the ramp 2 t up to t = 1, then held at 2 (the end held): v(2) from the closed forms
    table = bgc.simulate(model, 2.0, inputs={"u": [(0.0, 0.0), (1.0, 2.0)]}, **TIGHT)
    v1 = _ramp(2.0, 1.0)
    assert table.at("v", 1.0) == pytest.approx(v1, rel=1e-7)
    assert table["v"][-1] == pytest.approx(2.0 + (v1 - 2.0) * math.exp(-1.0), rel=1e-7)
    assert table.at("u", 0.5) == pytest.approx(1.0) and table["u"][-1] == 2.0


def test_a_table_row_is_a_break_of_the_integration(rc):
    """The kink at t = 1 is hit exactly: the state just after it comes from a segment that starts there."""
    from bgc.inputs import InputSignals

    signals = InputSignals(rc["python"], {"u": [(0.0, 0.0), (1.0, 2.0), (5.0, 2.0)]}, np.array([2.0, 0.5]))
    assert signals.breaks(0.0, 3.0) == [1.0]
    assert signals(0.25)[0] == 0.5 and signals(-1.0)[0] == 0.0 and signals(7.0)[0] == 2.0  # ends held


def test_input_sources_are_checked():
    model = load_backend(bgc.compile_model(RC), "python")
    with pytest.raises(InputError, match=r"unknown input 'uu'; did you mean 'u'\? \(inputs: u\)"):
        bgc.simulate(model, 1.0, inputs={"uu": 1.0})
    with pytest.raises(InputError, match=r"the times must increase from row to row \(row 3\)"):
        bgc.simulate(model, 1.0, inputs={"u": [(0, 0), (1, 1), (1, 2)]})
    with pytest.raises(InputError, match=r"expected rows \(time, value\)"):
        bgc.simulate(model, 1.0, inputs={"u": [1.0, 2.0, 3.0]})
    with pytest.raises(InputError, match="finite"):
        bgc.simulate(model, 1.0, inputs={"u": float("nan")})


def test_csv_tables_with_or_without_a_header(tmp_path):
    (tmp_path / "a.csv").write_text("time,u\n0,1\n\n2.5, 3\n")
    (tmp_path / "b.csv").write_text("0,1\n2.5,3\n")
    for name in ("a.csv", "b.csv"):
        table = read_table(tmp_path / name)
        assert list(table.times) == [0.0, 2.5] and list(table.values) == [1.0, 3.0]
    (tmp_path / "bad.csv").write_text("t,u\n0,1\n1,x\n")
    with pytest.raises(InputError, match=r"bad\.csv:3: expected a row time,value of two numbers, got '1,x'"):
        read_table(tmp_path / "bad.csv")
    with pytest.raises(InputError, match="cannot read the input table"):
        read_table(tmp_path / "missing.csv")
    assert InputTable.of([(0.0, 4.0)])(10.0) == 4.0  # one row: a constant


def test_simulate_command_takes_inputs_as_values_and_tables(tmp_path, capsys):
    (tmp_path / "ramp.csv").write_text("t,u\n0,0\n2,4\n")
    assert cli.main(["simulate", RC, "--t-end", "2", "--input", f"u={tmp_path / 'ramp.csv'}", "--vars", "v", "u",
                     "--rtol", "1e-10", "--atol", "1e-12"]) == 0
    values = dict(line.split() for line in capsys.readouterr().out.splitlines()[1:3])
    assert float(values["v"]) == pytest.approx(_ramp(2.0, 2.0), rel=1e-7) and float(values["u"]) == 4.0
    assert cli.main(["steady", RC, "--t-end", "20", "--input", "u=2.5"]) == 0
    steady = dict(line.split() for line in capsys.readouterr().out.splitlines()[1:])
    assert float(steady["v"]) == pytest.approx(2.5, rel=1e-9) and abs(float(steady["i"])) < 1e-9


def test_bad_input_options_are_one_line_errors(tmp_path, capsys):
    assert cli.main(["simulate", RC, "--t-end", "1", "--input", "u"]) == 2
    assert capsys.readouterr().err.startswith("bgc: error: --input expects NAME=VALUE or NAME=FILE.csv, got 'u'\n")
    assert cli.main(["simulate", RC, "--t-end", "1", "--input", "w=1"]) == 2
    assert "unknown input 'w'" in capsys.readouterr().err
    assert cli.main(["simulate", RC, "--t-end", "1", "--input", f"u={tmp_path / 'none.csv'}"]) == 2
    assert "cannot read the input table" in capsys.readouterr().err


# ---- linearisation from the generated Jacobians ----------------------------------------------------


def _symbolic(system, inputs, outputs, at):
    """A, B, C, D by sympy from the equations (how bgc linearised before the generated B, D)."""
    from bgc.analysis import substituted

    full = substituted(system)
    f = sympy.Matrix([d.rhs.xreplace(full) for d in system.derivatives])
    g = sympy.Matrix([next(o.rhs for o in system.outputs if o.target.name == n).xreplace(full) for n in outputs])
    x = [s.symbol for s in system.states]
    u = [next(i.symbol for i in system.inputs if i.name == n) for n in inputs]
    env = {p.symbol: p.value for p in system.parameters}
    for c in system.constants:
        env[c.target] = c.rhs.xreplace(env)
    env.update({s.symbol: at.get(s.name, 0.0) for s in system.states})
    env.update({i.symbol: 0.0 for i in system.inputs})
    return [np.array(m.xreplace(env).evalf(30).tolist(), dtype=float) for m in
            (f.jacobian(x), f.jacobian(u), g.jacobian(x), g.jacobian(u))]


@pytest.mark.parametrize("model, inputs, outputs, at", [
    ("inverted_pendulum", ["F"], ["phi_dev", "v_cart"], {"phi": math.pi / 2}),
    ("inverted_pendulum", ["F"], ["omega"], {"phi": 1.0, "af_phi.f": 0.3}),
    ("piezo_seismometer", ["a_g"], ["u_a", "v_r"], {}),
])
def test_linearize_reads_a_b_c_d_from_the_generated_code_equal_to_sympys(model, inputs, outputs, at):
    system = bgc.compile_model(str(ROOT / "models" / f"{model}.bg"))
    lin = linearize(system, inputs, outputs, at=at)
    for got, want, name in zip((lin.A, lin.B, lin.C, lin.D), _symbolic(system, inputs, outputs, at), "ABCD",
                               strict=True):
        # the generated code evaluates the same derivatives in floating point: 1e-9 of the largest entry
        np.testing.assert_allclose(got, want, rtol=1e-9, atol=1e-9 * max(1.0, np.abs(want).max()), err_msg=name)


def test_linearize_uses_the_operating_values_of_the_inputs():
    """At phi = 1 the pendulum's A depends on F (F sin(phi) in the cart equation): u0 moves it."""
    system = bgc.compile_model(str(ROOT / "models" / "inverted_pendulum.bg"))
    module = load_backend(system, "python")
    p, modes = module.default_parameters(), module.initial_modes()
    x = np.array([1.0, 0.0, 0.0, 0.0])
    pushed = linearize(module, ["F"], ["phi_dev"], at={"phi": 1.0}, u0={"F": 2.0})
    np.testing.assert_array_equal(pushed.A, module.jacobian(0.0, x, [2.0], p, modes))
    assert not np.allclose(pushed.A, linearize(module, ["F"], ["phi_dev"], at={"phi": 1.0}).A)
    with pytest.raises(bgc.BgcError, match=r"'G' is not an input; inputs: F"):
        linearize(module, ["G"], ["phi_dev"], at={})


def test_linearize_command_takes_operating_values_of_inputs(capsys):
    model = str(ROOT / "models" / "inverted_pendulum.bg")
    assert cli.main(["linearize", model, "--input", "F", "--output", "phi_dev", "--u0", "F=0"]) == 0
    assert "poles: -9.70152, -4.42149, 5.08353" in capsys.readouterr().out
    assert cli.main(["linearize", model, "--input", "F", "--output", "phi_dev", "--u0", "H=1"]) == 2
    assert "'H' is not an input" in capsys.readouterr().err


# ---- the C driver ------------------------------------------------------------------------------------


@pytest.fixture(scope="module")
def rc_driver(tmp_path_factory):
    compiler = shutil.which("cc") or shutil.which("gcc")
    assert compiler, "a C compiler is needed for the driver"
    directory = tmp_path_factory.mktemp("rc-driver")
    assert cli.main(["compile", RC, "-o", str(directory), "--target", "c", "--main"]) == 0
    build = subprocess.run([compiler, "-std=c99", "-Wall", "-Wextra", "-Werror", "-pedantic", "-O2", "rc_input.c",
                            "rc_input_main.c", "-lm", "-o", "rc"], cwd=directory, capture_output=True, text=True)
    assert build.returncode == 0 and build.stderr == "", build.stderr
    return directory


def _drive(directory: Path, *args: str) -> subprocess.CompletedProcess:
    return subprocess.run([str(directory / "rc"), *args], cwd=directory, capture_output=True, text=True, timeout=60)


def _last_v(result: subprocess.CompletedProcess) -> float:
    header, *rows = result.stdout.splitlines()
    return float(rows[-1].split(",")[[c.split(" [")[0] for c in header.split(",")].index("v")])


def test_the_driver_takes_inputs_as_values_and_tables(rc_driver):
    # the driver's defaults, rtol 1e-8 / atol 1e-10: its global error is a few times 1e-8
    assert _last_v(_drive(rc_driver, "--t-end", "2")) == pytest.approx(1.0 - math.exp(-2.0), rel=1e-6)
    assert _last_v(_drive(rc_driver, "--t-end", "2", "--input", "u=3")) == pytest.approx(
        3.0 * (1.0 - math.exp(-2.0)), rel=1e-6)
    (rc_driver / "ramp.csv").write_text("time,u\n0,0\n1,2\n")
    result = _drive(rc_driver, "--t-end", "2", "--input", "u=ramp.csv", "--stats")
    assert "breaks 2," in result.stderr  # the table's row at t = 1 and t_end ended steps exactly
    v1 = _ramp(2.0, 1.0)
    assert _last_v(result) == pytest.approx(2.0 + (v1 - 2.0) * math.exp(-1.0), rel=1e-6)


def test_the_driver_refuses_bad_inputs(rc_driver):
    (rc_driver / "back.csv").write_text("0,1\n0,2\n")
    for args, message in ((("--input", "w=1"), "unknown input 'w'; inputs: u"),
                          (("--input", "u=nothing.csv"), "--input: cannot read 'nothing.csv'"),
                          (("--input", "u=back.csv"), "back.csv:2: the times must increase from row to row"),
                          (("--input", "u="), "--input expects NAME=VALUE or NAME=FILE.csv")):
        result = _drive(rc_driver, *args)
        assert result.returncode == 2 and message in result.stderr, (args, result.stderr)
    assert "u = 1" in _drive(rc_driver, "--help").stdout


def test_the_generated_python_of_a_model_with_inputs_needs_no_bgc():
    code = ("import sys; sys.modules['bgc'] = None; sys.path.insert(0, sys.argv[1]); import inverted_pendulum as m; "
            "p = m.default_parameters(); x = m.x0(p); "
            "print(m.input_jacobian(0.0, x, [1.0], p, m.initial_modes())[3, 0])")
    result = subprocess.run([sys.executable, "-I", "-c", code, str(ROOT / "generated" / "inverted_pendulum")],
                            capture_output=True, text=True)
    assert result.returncode == 0, result.stderr
    assert float(result.stdout) > 0  # a push accelerates the cart
