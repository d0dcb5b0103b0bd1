"""bgc installed from its wheel, in a fresh virtual environment outside the repository.

The wheel is built from this tree (no network: setuptools and wheel come with the dev extra) and
installed by pip into a new venv, with no index; the venv reaches the dependencies (numpy, sympy,
lark, jinja2, scipy, pint) through a path file, never the repository.  From a folder outside the
repository, the installed ``bgc`` command compiles and simulates a model that imports the shipped
library (``import "control.bg"``, from ``bgc/library`` inside the wheel): the lag k/(tau s + 1),
k = 2, tau = 0.5 s, from y = 0 with the input 3, gives y(1) = 6 (1 - e^-2).  The project's tools
(``tools/``) are not in the wheel.
"""

from __future__ import annotations

import math
import os
import subprocess
import sys
import sysconfig
import zipfile
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]

LAGGED = """\
import "control.bg"
model lagged "the shipped library's first-order lag, driven by the input w"
  input w = 3 "the lag's input"
  lag f: k = 2, tau = 0.5, u = w
  output y = f.y "the lag's output"
end
"""


#: the environment of a user's shell: no PYTHONPATH of the test run leading back to the repository
ENV = {k: v for k, v in os.environ.items() if k not in ("PYTHONPATH", "PYTHONHOME", "VIRTUAL_ENV")}


def _run(command: list, cwd: Path) -> subprocess.CompletedProcess:
    result = subprocess.run([str(c) for c in command], cwd=cwd, env=ENV, capture_output=True, text=True, timeout=300)
    assert result.returncode == 0, result.stdout[-2000:] + result.stderr[-2000:]
    return result


def test_the_installed_wheel_compiles_and_simulates_a_model_of_the_shipped_library(tmp_path):
    wheels = tmp_path / "wheels"
    _run([sys.executable, "-m", "pip", "wheel", "--no-build-isolation", "--no-deps", "--no-index", "-q", "-w", wheels,
          ROOT], tmp_path)
    (wheel,) = wheels.glob("bgc-*.whl")
    names = zipfile.ZipFile(wheel).namelist()
    assert "bgc/library/control.bg" in names and "bgc/grammar/bondgraph.lark" in names
    assert "bgc/templates/c/runtime.c.j2" in names and not any(n.startswith("tools/") for n in names)

    venv = tmp_path / "venv"
    _run([sys.executable, "-m", "venv", venv], tmp_path)
    python = venv / "bin" / "python"
    _run([python, "-m", "pip", "install", "-q", "--no-deps", "--no-index", wheel], tmp_path)
    site = Path(_run([python, "-c", "import sysconfig; print(sysconfig.get_paths()['purelib'])"], tmp_path)
                .stdout.strip())
    (site / "bgc_test_dependencies.pth").write_text(sysconfig.get_paths()["purelib"] + "\n")

    work = tmp_path / "work"
    work.mkdir()
    (work / "lagged.bg").write_text(LAGGED)
    where = _run([python, "-c", "import bgc; print(bgc.__file__)"], work).stdout.strip()
    assert Path(where).is_relative_to(site) and not Path(where).is_relative_to(ROOT)
    _run([venv / "bin" / "bgc", "compile", "lagged.bg", "-o", "out", "--target", "all"], work)
    assert sorted(p.name for p in (work / "out").iterdir()) == ["lagged.c", "lagged.h", "lagged.py"]
    run = _run([venv / "bin" / "bgc", "simulate", "lagged.bg", "--t-end", "1", "--rtol", "1e-10", "--atol", "1e-12",
                "--out", "run.csv"], work)
    assert "Traceback" not in run.stderr
    header, *rows = (work / "run.csv").read_text().splitlines()
    columns = [column.split(" [")[0] for column in header.split(",")]  # 't [s]': the units taken off
    last = dict(zip(columns, (float(v) for v in rows[-1].split(",")), strict=True))
    # 1e-7: rtol 1e-10 over one second is far below it
    assert last["t"] == 1.0 and math.isclose(last["y"], 6.0 * (1 - math.exp(-2.0)), rel_tol=1e-7)
