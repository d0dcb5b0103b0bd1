"""Whole simulations in the C runtime (``method="native"``): inputs, fallbacks, interruption.

The runtime is the standalone driver's integrator (Dormand-Prince 5(4), events on its dense
output) built into the C backend's library; ``bgc.simulate`` calls it once per run.  The chapter's
96 numbers go through it in ``tests/test_chapter.py`` (the "native" column), the events of time
events and the failures in ``tests/test_events.py`` and ``tests/test_simulation_failures.py``;
here: the inputs it reads from tables, the closed forms of the RC circuit it must reproduce, and
what happens where it cannot run.
"""

from __future__ import annotations

import math
import sys
from pathlib import Path

import numpy as np
import pytest

import bgc
import bgc.cli
from bgc import progress
from bgc.build import load_backend
from bgc.inputs import InputTable
from bgc.simulate import SimulationError

RC = Path(__file__).resolve().parent / "models" / "rc_input.bg"
TAU = 1.0  # R C of rc_input.bg


@pytest.fixture(scope="module")
def rc(tmp_path_factory):
    system = bgc.compile_model(str(RC))
    cache = tmp_path_factory.mktemp("native")
    return load_backend(system, "c", cache_dir=cache), load_backend(system, "python", cache_dir=cache)


def test_a_constant_input_gives_the_closed_form(rc):
    """u = 3: v = 3 (1 - exp(-t)); 1e-8 relative at rtol 1e-10 (the accumulated local errors)."""
    c, _ = rc
    run = bgc.simulate(c, 2.0, inputs={"u": 3.0}, method="native", rtol=1e-10, atol=1e-12, points=21)
    np.testing.assert_allclose(run["v"], 3.0 * (1 - np.exp(-run.t / TAU)), rtol=1e-8, atol=1e-12)
    np.testing.assert_array_equal(run.u[:, 0], 3.0)


def test_a_ramp_table_gives_the_closed_form_and_its_rows_are_breaks(rc):
    """u = 2 t on [0, 1], then held at 2: v = 2 (t - (1 - exp(-t))) up to t = 1, and the table's row at
    t = 1 is a break of the integration (the kink is hit, not smoothed over)."""
    c, _ = rc
    table = InputTable.of([(0.0, 0.0), (1.0, 2.0)])
    run = bgc.simulate(c, 3.0, inputs={"u": table}, method="native", rtol=1e-10, atol=1e-12, points=31)
    ramp = run.t <= 1.0
    expected = 2.0 * (run.t[ramp] - TAU * (1 - np.exp(-run.t[ramp] / TAU)))
    np.testing.assert_allclose(run["v"][ramp], expected, rtol=1e-8, atol=1e-12)
    v1 = 2.0 * math.exp(-1.0)  # v(1) = 2 (1 - 1 + e^-1), then v -> 2 with time constant 1
    later = run.t >= 1.0
    np.testing.assert_allclose(run["v"][later], 2.0 - (2.0 - v1) * np.exp(-(run.t[later] - 1.0)), rtol=1e-8)


def test_native_and_scipy_agree_on_the_declared_default_input(rc):
    """u at its declared default (1 V): the same run through the runtime and through scipy on the
    Python module; 1e-7: both at rtol 1e-10, with different integrators."""
    c, python = rc
    native = bgc.simulate(c, 2.0, method="native", rtol=1e-10, atol=1e-12, points=11)
    stepped = bgc.simulate(python, 2.0, rtol=1e-10, atol=1e-12, points=11)
    np.testing.assert_allclose(native["v"], stepped["v"], rtol=1e-7, atol=1e-12)


def test_by_default_a_c_model_runs_natively_unless_an_input_is_a_python_function(rc, monkeypatch):
    c, _ = rc
    calls = []
    original = type(c).run
    monkeypatch.setattr(type(c), "run", lambda self, *a, **k: calls.append(1) or original(self, *a, **k))
    bgc.simulate(c, 1.0, points=3)
    assert calls == [1]
    run = bgc.simulate(c, 1.0, inputs={"u": lambda t: 3.0}, points=3)  # scipy: only Python can call it
    assert calls == [1] and run["v"][-1] == pytest.approx(3.0 * (1 - math.exp(-1.0)), rel=1e-6)


@pytest.mark.parametrize(("options", "message"), [
    ({"inputs": {"u": lambda t: 1.0}}, "cannot drive an input by a Python function"),
    ({"max_step": 0.1}, "has no max_step"),
])
def test_what_the_runtime_cannot_do_is_an_error_naming_it(rc, options, message):
    c, python = rc
    with pytest.raises(SimulationError, match=message):
        bgc.simulate(c, 1.0, method="native", **options)
    with pytest.raises(SimulationError, match="runs in the C backend's runtime"):
        bgc.simulate(python, 1.0, method="native")


def test_ctrl_c_in_a_progress_callback_stops_the_run_and_keeps_the_rows(rc):
    c, _ = rc

    def progress(t):
        if t >= 0.5:
            raise KeyboardInterrupt

    with pytest.raises(SimulationError, match=r"simulation interrupted at t = 0\.5 s") as caught:
        bgc.simulate(c, 1.0, method="native", points=11, progress=progress)
    partial = caught.value.partial
    assert partial.t[-1] == pytest.approx(0.5) and len(partial.t) == 6


def test_the_runtime_of_every_generated_model_compiles_strictly(tmp_path):
    """C99, -Wall -Wextra -Werror -pedantic: the runtime is generated C like the model's."""
    import subprocess

    from bgc.build import _runtime_sources, find_compiler

    generated = Path(__file__).resolve().parents[1] / "generated"
    for folder in sorted(p for p in generated.iterdir() if p.is_dir()):
        stem = folder.name
        header = (folder / f"{stem}.h").read_text(encoding="utf-8")
        ((name, text),) = _runtime_sources(stem, header).items()
        (tmp_path / name).write_text(text, encoding="utf-8")
        result = subprocess.run([*find_compiler(), "-std=c99", "-Wall", "-Wextra", "-Werror", "-pedantic", "-O2",
                                 "-I", str(folder), "-c", str(tmp_path / name), "-o", str(tmp_path / f"{stem}.o")],
                                capture_output=True, text=True)
        assert result.returncode == 0, f"{name}:\n{result.stderr}"


@pytest.mark.parametrize("terminal", [True, False])
def test_simulate_shows_its_progress_on_a_terminal_only(terminal, capsys, monkeypatch):
    monkeypatch.setattr(sys.stderr, "isatty", lambda: terminal)
    code = bgc.cli.main(["simulate", str(RC), "--t-end", "2", "--backend", "c", "--points", "5"])
    err = capsys.readouterr().err
    assert code == 0
    if terminal:  # a bar rewritten in place (carriage returns), full at t_end, then a newline
        last = err.split("\r")[-1]
        assert err.startswith("\r[") and err.count("\n") == 1 and last.endswith("\n")
        assert last.startswith("[" + "#" * progress.WIDTH + "] 100%  t = 2 / 2 s  (") and "left" not in last
    else:
        assert err == ""
