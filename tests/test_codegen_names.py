"""Identifiers and expression printing for generated code."""

from __future__ import annotations

import shutil
import subprocess
from dataclasses import replace

import numpy as np
import pytest
import sympy
import test_codegen_systems as systems
from test_codegen_systems import S, _assign, _der, _output, _param, _state, _system

from bgc.build import load_backend
from bgc.codegen import build_names, compile_system, write_files
from bgc.codegen.names import identifier_candidate
from bgc.codegen.printers import BgcCPrinter, BgcNumPyPrinter, BgcPythonPrinter, print_expression
from bgc.diagnostics import BgcError
from bgc.expr import limit, pulse, pwm, ramp, step
from bgc.ode import Mode


def awkward() -> object:
    """A model whose names clash with keywords, C library names, internals and each other."""
    lam, x, ab, a__b, integer = (S(n) for n in ("lambda", "x", "a.b", "a__b", "int"))
    return _system(
        "int",
        [_state("lambda", None, "a keyword", 1), _state("x", None, "the state array's name", 2),
         _state("a.b", None, "dotted", 3), _state("a__b", None, "collides with a.b", 4),
         _state("int", None, "a C keyword", 5)],
        [_param("p", 2.0), _param("out", 3.0), _param("bgc_step", 0.5), _param("cse_0", 0.25), _param("1st", 4.0),
         _param("sqrt", 9.0), _param("INT_MODEL_OK", 1.0), _param("M_PI", 3.0)],
        [_assign("_hidden", S("p") * lam, "an underscore name"),
         _assign("der(a.b)", S("out") * x - S("sqrt") * ab, "a derivative as a step target")],
        [_der("lambda", -S("_hidden"), "der(lambda)"), _der("x", S("bgc_step") * step(lam), "der(x)"),
         _der("a.b", S("der(a.b)"), "der(a.b)"), _der("a__b", S("cse_0") * a__b + S("event"), "der(a__b)"),
         _der("int", S("1st") * integer, "der(int)")],
        [_output("return", lam + x)],
        modes=(Mode("event", S("event"), 1.0, "a mode named like the event argument"),),
    )


def test_flat_names_become_readable_identifiers():
    names = build_names(awkward())
    assert names.prefix == "int_model" and names.macro_prefix == "INT_MODEL"
    expected = {"lambda": "lambda_", "x": "x_", "a.b": "a__b", "a__b": "a__b_2", "int": "int_", "p": "p_",
                "out": "out_", "bgc_step": "u_bgc_step", "cse_0": "u_cse_0", "1st": "v_1st", "sqrt": "sqrt_",
                "_hidden": "u_hidden", "der(a.b)": "der_a__b", "event": "event_", "return": "return_", "t": "t",
                "INT_MODEL_OK": "u_INT_MODEL_OK", "M_PI": "M_PI_"}
    assert {k: names[k] for k in expected} == expected
    assert len(set(names.identifiers.values())) == len(names.identifiers)


def test_names_are_deterministic_and_keep_plain_names():
    assert build_names(awkward()).identifiers == build_names(awkward()).identifiers
    assert identifier_candidate("tank1.C1.q") == "tank1__C1__q"
    assert identifier_candidate("der(tank1.C1.q)") == "der_tank1__C1__q"
    assert identifier_candidate("R_f") == "R_f"
    assert identifier_candidate("b3.e") == "b3__e"


def test_awkward_names_compile_and_compute(tmp_path):
    compiler = shutil.which("gcc") or shutil.which("cc")
    assert compiler is not None, "a C compiler is needed to check the C target"
    system = awkward()
    files = compile_system(system, "all")
    assert sorted(files) == ["int_model.c", "int_model.h", "int_model.py"]
    write_files(tmp_path / "src", files)
    result = subprocess.run([compiler, "-std=c99", "-Wall", "-Wextra", "-Werror", "-pedantic", "-O2", "-c",
                             "int_model.c"], cwd=tmp_path / "src", capture_output=True, text=True)
    assert result.returncode == 0, result.stderr
    py = load_backend(tmp_path / "src", "python", cache_dir=tmp_path / "cache")
    c = load_backend(tmp_path / "src", "c", cache_dir=tmp_path / "cache")
    x, p, modes = np.array([1.5, -2.0, 0.5, 4.0, 1.25]), py.default_parameters(), py.initial_modes()
    lam, xx, ab, a__b, integer = x
    expected = [-2.0 * lam, 0.5 * 1.0, 3.0 * xx - 9.0 * ab, 0.25 * a__b + 1.0, 4.0 * integer]
    for model in (py, c):
        np.testing.assert_allclose(model.rhs(0.0, x, [], p, modes), expected, rtol=1e-15)
        assert model.STATE_NAMES == ("lambda", "x", "a.b", "a__b", "int")


# ---- printers -------------------------------------------------------------------------------


NAMES = {"t": "t", "a.x": "a__x", "y": "y", "b": "b"}
X, Y, B, T = S("a.x"), S("y"), S("b"), S("t")


@pytest.mark.parametrize("expr, python, c", [
    (step(T - 2), "_bgc_step(t - 2)", "bgc_step(t - 2)"),
    (pwm(T, Y, sympy.Rational(1, 2)), "_bgc_pwm(t, y, 1/2)", "bgc_pwm(t, y, 1.0/2.0)"),
    (pulse(T, 1, 2) + ramp(X), "_bgc_pulse(t, 1, 2) + _bgc_ramp(a__x)", "bgc_pulse(t, 1, 2) + bgc_ramp(a__x)"),
    (limit(X, -1, 1), "_bgc_limit(a__x, -1, 1)", "bgc_limit(a__x, -1, 1)"),
    (sympy.sign(X), "_bgc_sign(a__x)", "bgc_sign(a__x)"),
    (sympy.Abs(X), "abs(a__x)", "fabs(a__x)"),
    (sympy.Heaviside(X), "_bgc_heaviside(a__x, 1/2)", "bgc_heaviside(a__x, 1.0/2.0)"),
    (sympy.DiracDelta(X) * Y, "y*0.0", "y*0.0"),
    (sympy.Min(X, Y, 2), "_bgc_min(2, _bgc_min(a__x, y))", "bgc_min(2, bgc_min(a__x, y))"),
    (sympy.Max(X, 0), "_bgc_max(0, a__x)", "bgc_max(0, a__x)"),
    (sympy.Float(0.1) * X, "0.1*a__x", "0.10000000000000001*a__x"),
    (sympy.Float(2.5e-20), "2.5e-20", "2.4999999999999999e-20"),
    (sympy.pi * X, "math.pi*a__x", "3.1415926535897931*a__x"),
    (sympy.sqrt(X) / Y, "_bgc_div(_bgc_sqrt(a__x), y)", "sqrt(a__x)/y"),
    # one meaning of a power for every target: pow, not C's cbrt (NaN for a negative base)
    (X ** sympy.Rational(1, 3), "_bgc_pow(a__x, 1/3)", "pow(a__x, 1.0/3.0)"),
    (1 / sympy.sqrt(X), "_bgc_div(1, _bgc_sqrt(a__x))", "1.0/sqrt(a__x)"),
    (X**2 / Y, "_bgc_div(_bgc_pow(a__x, 2), y)", "pow(a__x, 2)/y"),
    # whole numbers beyond 2^53 print as the nearest double, not as integer literals C cannot hold
    (sympy.Integer(10)**30 * X, "1e+30*a__x", "1e+30*a__x"),
    # C99 has no M_PI_2 / M_SQRT2 (POSIX extensions): they must not appear
    (sympy.pi / 2 + sympy.sqrt(2) * X, "_bgc_sqrt(2)*a__x + (1/2)*math.pi",
     "sqrt(2)*a__x + (1.0/2.0)*3.1415926535897931"),
    (sympy.Piecewise((X, X > 0), (Y, True)), "((a__x) if ((a__x > 0)) else (y))", "((a__x > 0) ? (a__x) : (y))"),
    (sympy.Piecewise((1, sympy.And(X > 0, sympy.Eq(B, 0))), (2, True)),
     "((1) if ((b == 0) and (a__x > 0)) else (2))", "((b == 0 && a__x > 0) ? (1) : (2))"),
    (sympy.Piecewise((X, X > 0)), "(((a__x) if ((a__x > 0)) else math.nan))", "((a__x > 0) ? (a__x) : NAN)"),
])
def test_printers(expr, python, c):
    assert BgcPythonPrinter(NAMES).doprint(expr) == python
    assert BgcCPrinter(NAMES).doprint(expr) == c


def test_numpy_printer_is_element_wise():
    printer = BgcNumPyPrinter(NAMES)
    assert printer.doprint(sympy.Piecewise((X, X > 0), (Y, True))) == "numpy.where(numpy.greater(a__x, 0), a__x, y)"
    assert printer.doprint(sympy.Min(X, Y, 2)) == "numpy.minimum(2, numpy.minimum(a__x, y))"
    assert printer.doprint(1 / X) == "1/a__x"
    assert printer.doprint(X**2) == "a__x**2"
    assert printer.doprint(step(X)) == "_bgc_vstep(a__x)"
    assert printer.used_helpers == {"step"}


def test_printers_record_the_helpers_they_use():
    printer = BgcCPrinter(NAMES)
    printer.doprint(step(X) * limit(Y, 0, 1) + sympy.sign(X))
    assert printer.used_helpers == {"step", "limit", "sign"}


def test_unknown_symbols_and_functions_are_errors():
    with pytest.raises(BgcError, match="refers to 'zeta'"):
        BgcCPrinter(NAMES).doprint(S("zeta") + 1)
    with pytest.raises(BgcError, match="cannot generate code for relation R1"):
        print_expression(BgcCPrinter(NAMES), sympy.Function("f")(X), "relation R1")


def test_a_step_reading_an_uncomputed_quantity_is_reported():
    system = systems.rlc()
    broken = replace(system, steps=system.steps[1:])  # nothing computes b1.e any more
    with pytest.raises(BgcError, match=r"no equation computes 'b1\.e'"):
        compile_system(broken, "python")
