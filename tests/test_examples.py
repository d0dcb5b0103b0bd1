"""The README's embedding examples run and print the chapter's numbers (eq. 12.16: 172.4 1/s, 9.257 A)."""

from __future__ import annotations

import shutil
import subprocess
import sys
from pathlib import Path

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
