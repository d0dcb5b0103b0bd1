"""Hostile input never crashes or hangs bgc, and never yields code that does not build.

Input that is merely large, strange or malicious gets a located error from one of the named limits
of ``bgc.limits`` (never a ``RecursionError``), files that are not regular files are refused without
being waited on, constants generated code cannot hold are compile errors, and text that reaches
generated Python, C or XML cannot break it.  The error messages of the front end are also tested
as exact text in ``tests/errors`` (nesting_too_deep*, number_too_long, constant_not_a_double,
derived_constant_out_of_range, description_control_character, import_device, capacitor_zero_inverse,
signal_defined_through_itself, signal_loop_inconsistent); here are the inputs too large for a golden file,
the files of special kinds, and the code generated from systems built by hand.  A subprocess that
waits on a device or a pipe would hang: each runs under a timeout that only a hang reaches.
"""

from __future__ import annotations

import math
import os
import shutil
import subprocess
import sys
import xml.etree.ElementTree as ElementTree
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest
import sympy
import test_codegen_systems as systems
from test_codegen_systems import S, _der, _output, _param, _state, _system

import bgc
from bgc import cli
from bgc.build import load_backend
from bgc.codegen import compile_system, write_files
from bgc.codegen.fmi import fmu_sources
from bgc.diagnostics import BgcError
from bgc.limits import MAX_EXPRESSION_TOKENS, MAX_FILE_BYTES, MAX_NESTING, MAX_NUMBER_LENGTH, MAX_STATEMENTS

ROOT = Path(__file__).resolve().parent.parent
HANG = 120  # seconds: far more than any of these runs needs; reached only if bgc waits on its input


def _model(value: str, params: str = "") -> str:
    return f"model m\n{params}  Se s = 1\n  R r = {value}\n  bond s -> r\nend\n"


def _error(text: str) -> tuple[str, int, int]:
    """The first diagnostic of loading ``text``: (message, line, column)."""
    with pytest.raises(BgcError) as caught:
        bgc.load_text(text, "hostile.bg")
    first = caught.value.diagnostics[0]
    return first.message, first.span.line, first.span.column


# ---- limits -----------------------------------------------------------------------------------


@pytest.mark.parametrize("depth", [MAX_NESTING + 1, 1_000, 10_000])
def test_nested_calls_beyond_the_limit_are_refused(depth):
    message, line, column = _error(_model("sin(" * depth + "1" + ")" * depth))
    assert message == f"expression nested too deeply: more than {MAX_NESTING} brackets"
    assert (line, column) == (3, 9 + 4 * MAX_NESTING + 3)  # the opening bracket one too many


def test_a_tower_of_powers_beyond_the_limit_is_refused():
    message, line, column = _error(_model("^".join(["k"] * 1_000), "  param k = 1.01\n"))
    assert message == f"expression nested too deeply: more than {MAX_NESTING} levels"
    assert line == 4


def test_an_expression_at_the_nesting_limit_compiles_on_both_targets(tmp_path):
    """50 calls alternating with products and sums: 100 levels, as deep as bgc accepts."""
    inner = "".join("sin(e + " if i % 2 else "cos(e * " for i in range(MAX_NESTING // 2)) + "e" + ")" * 50
    text = (f"model deep\n  Se s = 1\n  C c1 = 1\n  R r: f = {inner}\n  1 j\n  bond s -> j\n  bond j -> c1\n"
            f"  bond j -> r\nend\n")
    path = tmp_path / "deep.bg"
    path.write_text(text, encoding="utf-8")
    system = bgc.compile_model(str(path))
    python, c = (load_backend(system, b, cache_dir=tmp_path / "cache") for b in ("python", "c"))
    x = np.array([0.3])
    for function in ("rhs", "jacobian"):
        a = getattr(python, function)(0.0, x, [], python.default_parameters(), python.initial_modes())
        b = getattr(c, function)(0.0, x, [], c.default_parameters(), c.initial_modes())
        np.testing.assert_allclose(a, b, rtol=1e-13)  # the same libm calls, in the same order
    assert math.isfinite(float(a.ravel()[0]))


def test_signals_nested_into_each_other_beyond_recursion_give_an_error_not_a_traceback(tmp_path):
    """Each signal is within the limit; substituted into each other they are 570 levels deep."""
    n = 95
    signals = "  signal s0 = " + "sin(" * n + "c1.e" + ")" * n + "\n" + "".join(
        f"  signal s{i} = " + "sin(" * n + f"s{i - 1}" + ")" * n + "\n" for i in range(1, 6))
    path = tmp_path / "signals.bg"
    path.write_text(f"model deep\n  Se s = 1\n  C c1 = 1\n{signals}  R r: f = e * s5\n  1 j\n  bond s -> j\n"
                    f"  bond j -> c1\n  bond j -> r\nend\n", encoding="utf-8")
    result = subprocess.run([sys.executable, "-m", "bgc", "equations", str(path)], cwd=ROOT, capture_output=True,
                            text=True, timeout=HANG)
    assert result.returncode == 2 and "Traceback" not in result.stderr
    assert result.stderr.startswith("bgc: error: the equations of model 'deep' nest too deeply to derive")


@pytest.mark.parametrize("term", ["1.5", "a"])
def test_a_megabyte_sum_is_refused_at_the_token_past_the_limit(term):
    terms = 1_000_000 // (len(term) + 3)
    message, line, column = _error(_model(" + ".join([term] * terms), "  param a = 1\n"))
    assert message == f"statement too large: more than {MAX_EXPRESSION_TOKENS:,} tokens"
    # token 100,001 of the statement (after R, r, =): the "+" after term 49,999
    assert (line, column) == (4, 9 + (MAX_EXPRESSION_TOKENS // 2 - 1) * (len(term) + 3) - 2)


def test_a_long_sum_within_the_limit_is_read():
    """20,000 terms (40,000 tokens): collected into one sum, not rebuilt at each '+'."""
    model = bgc.load_text(_model(" + ".join(["t"] * 20_000)), "long.bg")
    (element,) = [e for e in model.elements if e.name == "r"]
    assert element.relations[0].expr.value == 20_000 * sympy.Symbol("t", real=True)


def test_a_number_of_a_million_digits_is_refused():
    message, line, column = _error(_model("1" * 1_000_000))
    assert message == f"number too long: 1,000,000 characters, more than {MAX_NUMBER_LENGTH:,}"
    assert (line, column) == (3, 9)


def test_too_many_statements_are_refused_before_parsing():
    message, line, column = _error("model m\n" + "\n" * MAX_STATEMENTS + "end\n")
    assert message == f"too many statements: more than {MAX_STATEMENTS:,} lines and ';' in one file"
    assert (line, column) == (MAX_STATEMENTS + 1, 1)


# ---- files: only regular files, of a bounded size ---------------------------------------------------


def _check(path: str, stdin=subprocess.DEVNULL) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "bgc", "check", path], cwd=ROOT, capture_output=True, text=True,
                          stdin=stdin, timeout=HANG)


@pytest.mark.parametrize("path, kind", [("/dev/zero", "character device"), ("/dev/stdin", "character device")])
def test_devices_are_not_read(path, kind):
    result = _check(path)  # stdin: /dev/null, a character device
    assert result.returncode == 2
    assert result.stderr == (f"bgc: error: cannot read file '{path}': not a regular file (a {kind})\n"
                             "1 error generated.\n")


def test_a_pipe_is_not_waited_on(tmp_path):
    fifo = tmp_path / "model.bg"
    os.mkfifo(fifo)
    result = _check(str(fifo))
    assert result.returncode == 2 and "not a regular file (a pipe)" in result.stderr
    stdin = subprocess.run([sys.executable, "-m", "bgc", "check", "/dev/stdin"], cwd=ROOT, capture_output=True,
                           text=True, input="model m\nend\n", timeout=HANG)
    assert stdin.returncode == 2 and "cannot read file '/dev/stdin': not a regular file (a pipe)" in stdin.stderr


def test_imports_of_special_files_are_refused_at_the_import(tmp_path):
    fifo = tmp_path / "lib.bg"
    os.mkfifo(fifo)
    model = tmp_path / "plant.bg"
    model.write_text('import "lib.bg"\nimport "/dev/stdin"\nimport "/dev/zero"\n\n'
                     "model plant\n  Sf pump = 0.1\n  C tank = 1\n  bond pump -> tank\nend\n", encoding="utf-8")
    result = _check(str(model))
    assert result.returncode == 2
    lines = [line for line in result.stderr.splitlines() if ": error: " in line]
    assert lines == [f"{model}:1:8: error: cannot read file '{fifo}': not a regular file (a pipe)",
                     f"{model}:2:8: error: cannot read file '/dev/stdin': not a regular file (a character device)",
                     f"{model}:3:8: error: cannot read file '/dev/zero': not a regular file (a character device)"]


def test_a_file_beyond_the_size_limit_is_not_read(tmp_path):
    big = tmp_path / "big.bg"
    with open(big, "wb") as handle:  # sparse: no disk space, no time
        handle.truncate(MAX_FILE_BYTES + 1)
    result = _check(str(big))
    assert result.returncode == 2
    assert result.stderr == (f"bgc: error: cannot read file '{big}': {MAX_FILE_BYTES + 1:,} bytes, more than bgc "
                             f"reads ({MAX_FILE_BYTES:,})\n1 error generated.\n")


# ---- generated code always builds -------------------------------------------------------------------


def _compiler() -> str:
    compiler = shutil.which("gcc") or shutil.which("cc")
    assert compiler is not None, "a C compiler is needed to check the C target"
    return compiler


def _builds(tmp_path: Path, system) -> None:
    """The C of ``system`` compiles with -Werror and its Python imports (both loaded to evaluate)."""
    files = compile_system(system, "all", main=True)
    write_files(tmp_path / "src", files)
    sources = [name for name in files if name.endswith(".c")]
    result = subprocess.run([_compiler(), "-std=c99", "-Wall", "-Wextra", "-Werror", "-pedantic", "-c", *sources],
                            cwd=tmp_path / "src", capture_output=True, text=True)
    assert result.returncode == 0, result.stderr


def _strange_text_system():
    """Descriptions and units with NUL, escape and other control characters, quotes and comment ends."""
    strange = 'a\x00b\x1b[31m\x01 "quoted" */ /* \\ ?? \u2028 µ'
    system = systems.rlc()
    return replace(system, description=strange,
                   states=tuple(replace(s, description=strange + s.description) for s in system.states),
                   parameters=tuple(replace(p, description=strange, unit=strange) for p in system.parameters))


def test_control_characters_in_texts_are_printed_safely(tmp_path):
    system = _strange_text_system()
    _builds(tmp_path, system)
    python = load_backend(system, "python", cache_dir=tmp_path / "cache")
    assert python.MODEL_DESCRIPTION == system.description  # the exact text, as a Python literal
    assert python.PARAMETER_DESCRIPTIONS[0] == system.parameters[0].description
    description = fmu_sources(system)["modelDescription.xml"]
    root = ElementTree.fromstring(description.encode("utf-8"))  # well-formed XML 1.0
    assert "\x00" not in root.get("description") and "\ufffd" in root.get("description")


def test_the_fmu_of_strange_texts_passes_fmpy_validation(tmp_path):
    from bgc.fmi import export_fmu

    path, _ = export_fmu(_strange_text_system(), tmp_path)  # validated by FMPy before it is written
    assert path.is_file()


def test_large_whole_numbers_and_exponents_build(tmp_path):
    """2^1000 (a 302-digit integer), an exponent of 10^30, a fraction of 31-digit integers: printed as the
    nearest doubles, on both targets the same."""
    q = S("q")
    exprs = {"big": sympy.Integer(2) ** 1000 * q, "power": q ** (sympy.Integer(10) ** 30),
             "fraction": sympy.Rational(10**30, 7) * q}
    system = _system("numbers", [_state("q", None, "q", sympy.Rational(1, 2))], [_param("k", 1.0)], [],
                     [_der("q", -S("k") * q, "der(q) = -k q")], [_output(n, e) for n, e in exprs.items()])
    _builds(tmp_path, system)
    python, c = (load_backend(system, b, cache_dir=tmp_path / "cache") for b in ("python", "c"))
    x = np.array([0.5])
    for model in (python, c):
        values = model.outputs(0.0, x, [], model.default_parameters(), model.initial_modes())
        assert list(values) == [float(2**1000) * 0.5, 0.0, float(sympy.Rational(10**30, 7)) * 0.5]


@pytest.mark.parametrize("value, words", [
    (sympy.Float("1e400"), "out of the range of double precision"),
    (sympy.Integer(10) ** 400, "out of the range of double precision"),
    (sympy.Rational(1, 10**400), "out of the range of double precision"),
    (sympy.I, "a complex number"),
    (sympy.zoo, "an infinite value"),
    (sympy.nan, "an undefined value"),
])
def test_constants_no_double_can_hold_are_refused_by_the_printers(value, words):
    q = S("q")
    system = _system("bad", [_state("q", None, "q", 1)], [], [], [_der("q", -q, "der(q) = -q")],
                     [_output("y", value * q)])
    for target in ("python", "c"):
        with pytest.raises(BgcError) as caught:
            compile_system(system, target)
        message = caught.value.diagnostics[0].message
        assert message.startswith("cannot generate code for ") and words in message, message


# ---- the command line: paths checked before any work, --set takes finite numbers only --------------


def _cli_error(capsys, argv: list[str]) -> str:
    """The one error line of a command that fails with exit 2, no traceback, nothing on stdout."""
    assert cli.main(argv) == 2
    captured = capsys.readouterr()
    assert captured.out == "" and captured.err.endswith("\n1 error generated.\n"), captured
    (line,) = captured.err.splitlines()[:-1]
    return line


def _no_compiling(monkeypatch):
    """The paths are checked before the model is read: reading it fails the test."""
    import bgc.api  # imported before the patch: it binds compile_file at import, and would keep the refusal
    import bgc.elaborate
    import bgc.pipeline

    monkeypatch.setattr(bgc.api, "compile_file", _refuse)

    for module in (bgc.elaborate, bgc.pipeline):
        monkeypatch.setattr(module, "load", _refuse)
    monkeypatch.setattr(bgc.pipeline, "compile_file", _refuse)


def _refuse(*args, **kwargs):
    raise AssertionError("the model was read before the command line was checked")


def test_outputs_into_a_missing_directory_are_refused(capsys, monkeypatch, tmp_path):
    _no_compiling(monkeypatch)
    missing = tmp_path / "nosuch"
    motor = str(ROOT / "models" / "shunt_motor.bg")
    for option, name in (("--out", "run.csv"), ("--plot", "run.png")):
        assert _cli_error(capsys, ["simulate", motor, "--t-end", "1", option, str(missing / name)]) == (
            f"bgc: error: {option} {missing / name}: cannot write there, '{missing.as_posix()}' is not a directory")
    assert _cli_error(capsys, ["draw", motor, "-o", str(missing / "motor.svg")]) == (
        f"bgc: error: -o {missing / 'motor.svg'}: cannot write there, '{missing.as_posix()}' is not a directory")


def test_unwritable_outputs_are_refused(capsys, monkeypatch, tmp_path):
    """A directory bgc may not write into (``os.access`` says so: the tests may run as root, which may
    write anywhere), for each option that writes."""
    _no_compiling(monkeypatch)
    real = os.access
    monkeypatch.setattr(os, "access", lambda path, mode, **kw: mode != os.W_OK and real(path, mode, **kw))
    motor = str(ROOT / "models" / "shunt_motor.bg")
    for argv, option, path in (
            (["compile", motor, "-o"], "-o", tmp_path / "generated"),
            (["compile", motor, "--target", "fmu", "-o"], "-o", tmp_path),
            (["simulate", motor, "--t-end", "1", "--out"], "--out", tmp_path / "run.csv"),
            (["draw", motor, "-o"], "-o", tmp_path / "motor.dot")):
        assert _cli_error(capsys, [*argv, str(path)]) == f"bgc: error: {option} {path}: not writable"


def test_an_existing_file_as_compile_directory_is_refused(capsys, monkeypatch, tmp_path):
    _no_compiling(monkeypatch)
    existing = tmp_path / "motor.c"
    existing.write_text("int x;\n")
    motor = str(ROOT / "models" / "shunt_motor.bg")
    for target in ("all", "fmu"):
        assert _cli_error(capsys, ["compile", motor, "--target", target, "-o", str(existing)]) == (
            f"bgc: error: -o {existing}: cannot write there, '{existing.as_posix()}' is not a directory")
    assert existing.read_text() == "int x;\n"



@pytest.mark.parametrize("value", ["inf", "-inf", "nan", "1e999"])
@pytest.mark.parametrize("command, name", [
    (["simulate", "models/shunt_motor.bg", "--t-end", "1"], "R_f"),
    (["steady", "models/shunt_motor.bg", "--t-end", "1"], "R_f"),
    (["spectrum", "models/shunt_motor.bg", "--var", "omega", "--t-end", "1"], "R_f"),
    (["linearize", "models/inverted_pendulum.bg", "--input", "F", "--output", "phi_dev"], "M"),
    (["linearize", "models/inverted_pendulum.bg", "--input", "F", "--output", "phi_dev"], "y0"),
    (["bode", "models/inverted_pendulum.bg", "--input", "F", "--output", "phi_dev", "--count", "2"], "M"),
], ids=lambda c: c[0] if isinstance(c, list) else c)
def test_set_refuses_values_that_are_not_finite(capsys, monkeypatch, command, name, value):
    monkeypatch.chdir(ROOT)
    code = cli.main([*command, "--set", f"{name}={value}"])
    assert code == 2
    assert capsys.readouterr().err == (f"bgc: error: --set {name}={value}: the value of '{name}' must be a finite "
                                       f"number\n1 error generated.\n")
