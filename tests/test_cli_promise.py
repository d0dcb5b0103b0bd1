"""The command line keeps its promise: a mistake is one ``bgc: error: ...`` line (and the count), exit 2,
a suggestion where one exists, never a traceback or a silent success, and it is found before any work."""

from __future__ import annotations

import importlib.util
from pathlib import Path

import pytest

from bgc import cli

ROOT = Path(__file__).resolve().parents[1]
MOTOR = str(ROOT / "models" / "shunt_motor.bg")
PENDULUM = str(ROOT / "models" / "inverted_pendulum.bg")
ROTOR = str(ROOT / "models" / "unbalanced_rotor.bg")


def _error(capsys, argv: list[str]) -> str:
    """The first line of stderr of a command that must fail with exit 2 (and no traceback, no stdout)."""
    assert cli.main(argv) == 2
    captured = capsys.readouterr()
    assert "Traceback" not in captured.err and captured.out == ""
    first, *rest = captured.err.splitlines()
    assert rest == ["1 error generated."]
    return first


@pytest.fixture
def nothing_is_compiled(monkeypatch):
    """Fail the test if a command gets as far as compiling the model (checks come first)."""
    import bgc.api
    import bgc.pipeline

    def refuse(*args, **kwargs):
        raise AssertionError("the model was compiled before the command line was checked")

    monkeypatch.setattr(bgc.api, "compile_overridable", refuse)
    monkeypatch.setattr(bgc.pipeline, "compile_file", refuse)


def test_a_typo_in_vars_is_an_error_with_a_suggestion(capsys):
    assert _error(capsys, ["simulate", MOTOR, "--t-end", "1", "--vars", "omega", "omgea"]) == (
        "bgc: error: --vars: unknown variable 'omgea'; did you mean 'omega'? (variables: armature_L.p, "
        "flywheel.p, omega, i_a, i_f, M_motor, u_a)")


def test_a_typo_in_var_is_an_error_with_a_suggestion(capsys):
    first = _error(capsys, ["spectrum", ROTOR, "--var", "y11", "--t-end", "1"])
    assert first.startswith("bgc: error: --var: unknown variable 'y11'; did you mean 'y1'?")


@pytest.mark.parametrize("command", [
    ["simulate", MOTOR, "--t-end", "1"],
    ["steady", MOTOR, "--t-end", "1"],
    ["spectrum", MOTOR, "--var", "omega", "--t-end", "1"],
    ["linearize", PENDULUM, "--input", "F", "--output", "phi_dev"],
    ["bode", PENDULUM, "--input", "F", "--output", "phi_dev", "--count", "2"],
], ids=lambda c: c[0])
def test_an_unknown_set_name_is_an_error_in_every_command(capsys, command):
    name = "M_lod" if command[1] == MOTOR else "ml"
    first = _error(capsys, [*command, "--set", f"{name}=1"])
    assert first.startswith(f"bgc: error: unknown parameter '{name}'; did you mean ")


@pytest.mark.parametrize("command", [["simulate", MOTOR], ["steady", MOTOR], ["spectrum", MOTOR, "--var", "omega"]],
                         ids=lambda c: c[0])
@pytest.mark.parametrize("t_end", ["0", "-2"])
def test_a_span_that_is_not_after_the_start_is_an_error(capsys, nothing_is_compiled, command, t_end):
    assert _error(capsys, [*command, "--t-end", t_end]) == (
        f"bgc: error: --t-end must be after the start time 0 s, got {float(t_end):g}")


def test_t_end_before_t_start_is_an_error(capsys, nothing_is_compiled):
    assert _error(capsys, ["simulate", MOTOR, "--t-start", "2", "--t-end", "1"]) == (
        "bgc: error: --t-end must be after the start time 2 s, got 1")


def test_plot_without_matplotlib_is_an_error_before_simulating(capsys, monkeypatch, nothing_is_compiled, tmp_path):
    real = importlib.util.find_spec
    monkeypatch.setattr(importlib.util, "find_spec", lambda name, *a: None if name == "matplotlib" else real(name, *a))
    assert _error(capsys, ["simulate", MOTOR, "--t-end", "1", "--plot", str(tmp_path / "run.png")]) == (
        "bgc: error: --plot needs matplotlib: pip install 'bgc[plot]'")


def test_an_unwritable_output_is_an_error_before_simulating(capsys, nothing_is_compiled, tmp_path):
    blocker = tmp_path / "a-file"
    blocker.write_text("")
    assert _error(capsys, ["simulate", MOTOR, "--t-end", "1", "--out", f"{blocker}/run.csv"]) == (
        f"bgc: error: --out {blocker}/run.csv: cannot write there, '{blocker.as_posix()}' is not a directory")
    assert _error(capsys, ["simulate", MOTOR, "--t-end", "1", "--out", str(tmp_path)]) == (
        f"bgc: error: --out {tmp_path}: is a directory")
    assert _error(capsys, ["simulate", MOTOR, "--t-end", "1", "--plot", f"{blocker}/run.png"]).startswith(
        f"bgc: error: --plot {blocker}/run.png: cannot write there")


def test_an_unwritable_compile_directory_is_an_error(capsys, nothing_is_compiled, tmp_path):
    blocker = tmp_path / "a-file"
    blocker.write_text("")
    assert _error(capsys, ["compile", MOTOR, "-o", f"{blocker}/generated"]) == (
        f"bgc: error: -o {blocker}/generated: cannot write there, '{blocker.as_posix()}' is not a directory")
    assert _error(capsys, ["compile", MOTOR, "-o", str(blocker)]) == (
        f"bgc: error: -o {blocker}: cannot write there, '{blocker.as_posix()}' is not a directory")


def test_a_malformed_set_is_an_error(capsys, nothing_is_compiled):
    assert _error(capsys, ["simulate", MOTOR, "--t-end", "1", "--set", "M_load"]) == (
        "bgc: error: --set expects NAME=VALUE with a number, got 'M_load'")


@pytest.mark.parametrize("option", ["--version", "--help"])
def test_version_and_help_load_no_heavy_library(option):
    """`bgc --version` and `bgc --help` answer at once: no sympy, scipy, lark or jinja2 is imported."""
    import subprocess
    import sys

    code = ("import sys\nfrom bgc import cli\ntry:\n    cli.main([sys.argv[1]])\nexcept SystemExit:\n    pass\n"
            "print(sorted(m for m in ('sympy', 'scipy', 'lark', 'jinja2') if m in sys.modules))")
    result = subprocess.run([sys.executable, "-c", code, option], capture_output=True, text=True)
    assert result.returncode == 0, result.stderr
    assert result.stdout.splitlines()[-1] == "[]"
