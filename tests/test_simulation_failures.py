"""A simulation that cannot go on ends with a message naming the state, the time and the values,
and hands back what it computed: never a traceback, never a hang.

A NaN or an infinity in the right-hand side would otherwise stay inside the integrator (its error
estimate is NaN, every step is rejected, the step shrinks for ever): ``bgc.simulate`` checks each
evaluation and raises ``SimulationError`` at once, with the partial result.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

import bgc
from bgc import cli
from bgc.build import load_backend
from bgc.simulate import SimulationError

FAILURES = Path(__file__).resolve().parent / "models" / "failures"
#: (backend, method): the Python module and the C library stepped by scipy, and the C runtime
RUNS = [("python", "LSODA"), ("c", "LSODA"), ("c", "native")]
RUN_IDS = ["python", "c", "c-native"]


def _fail(name: str, backend: str, method: str, tmp_path, **options) -> SimulationError:
    model = load_backend(bgc.compile_model(str(FAILURES / f"{name}.bg")), backend, cache_dir=tmp_path)
    with pytest.raises(SimulationError) as caught:
        bgc.simulate(model, 3.0, method=method, **options)
    return caught.value


@pytest.mark.parametrize(("backend", "method"), RUNS, ids=RUN_IDS)
def test_an_infinite_derivative_at_the_start_is_named(backend, method, tmp_path):
    error = _fail("reciprocal", backend, method, tmp_path)
    assert str(error).startswith("simulation failed at t = 0 s: der(x) = inf (")
    assert "at the state x = 0;" in str(error)
    assert error.partial is not None and list(error.partial.t) == [0.0]


@pytest.mark.parametrize(("backend", "method"), RUNS, ids=RUN_IDS)
def test_a_division_by_a_parameter_set_to_zero_is_named(backend, method, tmp_path):
    error = _fail("decay", backend, method, tmp_path, parameters={"k": 0.0})
    assert str(error).startswith("simulation failed at t = 0 s: der(x) = -inf (")


@pytest.mark.parametrize(("backend", "method"), RUNS, ids=RUN_IDS)
def test_leaving_the_domain_of_sqrt_stops_where_the_state_crosses_zero(backend, method, tmp_path):
    """x reaches 0 at t* = 2 (1 - ln 2) = 0.6137; the first evaluation past it is NaN.  1e-4: the
    trial point of the step that crosses lies within one step of t* (rtol 1e-8)."""
    error = _fail("sqrt_domain", backend, method, tmp_path)
    failed_at = float(str(error).split("t = ")[1].split(" s:")[0])
    assert failed_at == pytest.approx(2 * (1 - math.log(2)), abs=1e-4)
    assert "der(x) = nan (" in str(error)
    partial = error.partial
    assert partial.t[-1] <= failed_at and partial.t[-1] > 0.5  # the run up to the failure is kept
    assert partial["y"][0] == 1.0 and 0.0 <= partial["y"][-1] < 0.1


@pytest.mark.parametrize(("backend", "method"), RUNS, ids=RUN_IDS)
def test_the_command_line_reports_the_failure_in_one_line_and_exits_2(backend, method, capsys):
    code = cli.main(["simulate", str(FAILURES / "decay.bg"), "--t-end", "1", "--set", "k=0", "--backend", backend,
                     "--method", method])
    err = capsys.readouterr().err
    assert code == 2 and "Traceback" not in err
    assert err.startswith("bgc: error: simulation failed at t = 0 s: der(x) = -inf (")


@pytest.mark.parametrize(("backend", "method"), RUNS, ids=RUN_IDS)
def test_the_command_line_keeps_the_rows_of_a_failed_run_in_its_csv(backend, method, tmp_path, capsys):
    """--out gets the rows computed before the failure, and the message says where it stopped."""
    out = tmp_path / "run.csv"
    code = cli.main(["simulate", str(FAILURES / "sqrt_domain.bg"), "--t-end", "3", "--backend", backend,
                     "--method", method, "--out", str(out)])
    captured = capsys.readouterr()
    assert code == 2 and captured.err.startswith("bgc: error: simulation failed at t = 0.6137")
    assert "wrote " + str(out) + " (up to t = " in captured.out
    header, *rows = out.read_text().splitlines()
    times = [float(r.split(",")[0]) for r in rows]
    assert header.split(",")[0] == "t [s]" and times[0] == 0.0 and 0.5 < times[-1] < 2 * (1 - math.log(2))


@pytest.mark.parametrize(("backend", "method"), RUNS, ids=RUN_IDS)
def test_ctrl_c_keeps_what_was_computed(backend, method, tmp_path):
    """A KeyboardInterrupt (here from the progress callback, as Ctrl-C arrives in Python code) ends
    the run with a SimulationError carrying the rows up to it, on every path."""
    model = load_backend(bgc.compile_model(str(FAILURES / "decay.bg")), backend, cache_dir=tmp_path)

    def progress(t):
        if t >= 0.5:
            raise KeyboardInterrupt

    with pytest.raises(SimulationError, match=r"simulation interrupted at t = ") as caught:
        bgc.simulate(model, 1.0, method=method, points=11, progress=progress)
    partial = caught.value.partial
    assert 0.5 <= partial.t[-1] < 1.0 and partial["y"][0] == 1.0
    np.testing.assert_allclose(partial["y"], np.exp(-partial.t), rtol=1e-6)  # x = e^-t (k = 1) up to there


@pytest.mark.parametrize(("backend", "method"), RUNS, ids=RUN_IDS)
@pytest.mark.parametrize(("name", "options", "value", "window"), [
    ("log_zero", {}, "-inf", (0.0, 0.0)),  # log(0) at the initial state
    ("acos_domain", {}, "nan", (0.0, 1e-5)),  # acos(1 + x) for the first x > 0, within the first step
    ("blowup", {}, "inf", (0.999, 1.0)),  # x = 1/(1 - t) overflows just before t = 1
    ("pwm_period", {"parameters": {"T": 0.0}}, "nan", (0.0, 0.0)),  # pwm with a period of 0
])
def test_a_domain_error_or_an_overflow_ends_the_run_with_the_state_named(name, options, value, window, backend,
                                                                         method, tmp_path):
    """The windows: where each run must stop, from the closed forms (the blow-up of 1/(1 - t) is
    located by the step that overflows, within 1e-3 of t = 1 at rtol 1e-8)."""
    error = _fail(name, backend, method, tmp_path, **options)
    message = str(error)
    failed_at = float(message.split("t = ")[1].split(" s:")[0])
    assert window[0] <= failed_at <= window[1], message
    assert f"s: der(x) = {value} (declared state der(x)), at the state x = " in message
    assert error.partial is not None and error.partial.t[-1] <= failed_at


@pytest.mark.parametrize(("backend", "method"), RUNS, ids=RUN_IDS)
def test_an_output_that_is_not_a_number_fails_the_run_at_its_first_row(backend, method, tmp_path):
    """p = 0 throughout, so with J = 0 the derivative -p is finite and omega = 0/0 is NaN from the
    first row: the answer is a failure naming the output, not a complete-looking table of NaN."""
    error = _fail("output_nan", backend, method, tmp_path, parameters={"J": 0.0})
    assert str(error).startswith("simulation failed at t = 0 s: output omega = nan (speed of the mass), at the "
                                 "state p = 0; ")
    assert error.partial is not None and len(error.partial.t) == 0
