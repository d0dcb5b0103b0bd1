"""The examples run: the README's embedding examples print the chapter's numbers (eq. 12.16: 172.4 1/s,
9.257 A), and the closed loops around the generated shunt motor reach their set point."""

from __future__ import annotations

import math
import re
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
EXPECTED = "omega = 172.4000 rad/s, i_a = 9.2574 A"


def test_python_example_uses_the_generated_module():
    result = subprocess.run([sys.executable, "examples/use_python.py"], cwd=ROOT, capture_output=True, text=True)
    assert result.returncode == 0, result.stderr
    assert result.stdout.strip() == EXPECTED


def test_c_example_compiles_warning_free_and_runs(tmp_path):
    compiler = shutil.which("cc") or shutil.which("gcc")
    assert compiler, "a C compiler is needed for the C example"
    program = tmp_path / "use_c"
    build = subprocess.run([compiler, "-std=c99", "-Wall", "-Wextra", "-Werror", "-pedantic", "-O2",
                            "-Igenerated/shunt_motor", "examples/use_c.c", "generated/shunt_motor/shunt_motor.c",
                            "-lm", "-o", str(program)], cwd=ROOT, capture_output=True, text=True)
    assert build.returncode == 0 and build.stderr == "", build.stderr
    run = subprocess.run([str(program)], capture_output=True, text=True)
    assert run.returncode == 0
    assert run.stdout.strip() == EXPECTED  # RK4 with h = 1 ms is converged to the printed digits


# ---- closed loops: a discrete PI speed controller around the generated shunt motor -----------------

#: the steady state the equations give for 150 rad/s (examples/shunt_motor_drive.bg's header):
#: E = sqrt(R_a (R_m omega - M_load) / (k (1 - k omega))), k = K / R_f
_K = 0.0307 / 5.495
STEADY_E = math.sqrt(0.875 * (0.066 * 150.0 + 100.0) / (_K * (1.0 - _K * 150.0)))
_PRINTED = re.compile(r"omega = ([\d.]+) rad/s, E = ([\d.]+) V")


@pytest.fixture(scope="module")
def drive(tmp_path_factory) -> Path:
    directory = tmp_path_factory.mktemp("drive")
    result = subprocess.run([sys.executable, "-m", "bgc", "compile", "examples/shunt_motor_drive.bg", "-o",
                             str(directory)], cwd=ROOT, capture_output=True, text=True)
    assert result.returncode == 0, result.stderr
    return directory


def _reached(stdout: str) -> tuple[float, float]:
    omega, voltage = map(float, _PRINTED.search(stdout).groups())
    return omega, voltage


def test_python_closed_loop_reaches_the_set_point(drive):
    result = subprocess.run([sys.executable, "examples/closed_loop.py", str(drive)], cwd=ROOT, capture_output=True,
                            text=True)
    assert result.returncode == 0, result.stderr
    omega, voltage = _reached(result.stdout)
    # 20 s is over 100 closed-loop time constants: settled to the printed 6 decimals
    assert omega == pytest.approx(150.0, abs=1e-6) and voltage == pytest.approx(STEADY_E, abs=1e-6)


def test_c_closed_loop_reaches_the_set_point(drive, tmp_path):
    compiler = shutil.which("cc") or shutil.which("gcc")
    program = tmp_path / "closed_loop"
    build = subprocess.run([compiler, "-std=c99", "-Wall", "-Wextra", "-Werror", "-pedantic", "-O2", f"-I{drive}",
                            "examples/closed_loop.c", str(drive / "shunt_motor_drive.c"), "-lm", "-o", str(program)],
                           cwd=ROOT, capture_output=True, text=True)
    assert build.returncode == 0 and build.stderr == "", build.stderr
    run = subprocess.run([str(program)], capture_output=True, text=True)
    assert run.returncode == 0
    omega, voltage = _reached(run.stdout)
    assert omega == pytest.approx(150.0, abs=1e-6) and voltage == pytest.approx(STEADY_E, abs=1e-6)
