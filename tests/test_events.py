"""Events at the instants of time events: an event function that jumps across zero there fires there.

``bgc.simulate`` integrates between known discontinuities (steps of inputs and parameters, PWM
edges) and evaluates the event functions just inside each segment.  A function that jumps across
zero at such an instant (a push that steps up, and a threshold on the momentum plus the step) never
crosses inside a segment: its sign just before the instant, carried over from the segment that
ended there, against its sign just after decides.  The numbers of the quarter vehicle are those of
its generated C driver, which has always seen this crossing (the driver is independent code: its
own Dormand-Prince integrator and event location).
"""

from __future__ import annotations

from pathlib import Path

import pytest

import bgc
from bgc.build import load_backend

ROOT = Path(__file__).resolve().parent.parent
JUMP = ROOT / "tests" / "models" / "events" / "jump_at_time_event.bg"
#: (backend, method): the Python module and the C library stepped by scipy, and the C runtime with
#: its explicit default (native: dopri5) and its implicit method (rodas4, events on its own dense output)
RUNS = [("python", "LSODA"), ("c", "LSODA"), ("c", "native"), ("c", "rodas4")]
RUN_IDS = ["python", "c", "c-native", "c-rodas4"]


def _fired(run) -> list[tuple[float, str]]:
    return [(e.t, e.name) for e in run.events if e.fired]


@pytest.fixture(scope="module")
def jump_system():
    return bgc.compile_model(str(JUMP))


@pytest.mark.parametrize(("backend", "method"), RUNS, ids=RUN_IDS)
def test_a_function_jumping_across_zero_at_a_time_event_fires_there(jump_system, backend, method, tmp_path):
    """p = t until t_s = 1, so mass.p + 2 step(t - 1) - 2.5 jumps from -1.5 to +0.5 at t = 1."""
    model = load_backend(jump_system, backend, cache_dir=tmp_path)
    run = bgc.simulate(model, 2.0, method=method, rtol=1e-10, atol=1e-12)
    (fired,) = _fired(run)
    assert fired[0] == 1.0  # the time event's instant itself, not a located root
    assert run.modes[-1, 0] == 1.0
    assert run.at("p", 2.0) == pytest.approx(1.0 + 2.0 * 1.0, rel=1e-8)  # e = 1, then 2: p(2) = 3


@pytest.mark.parametrize(("backend", "method"), RUNS, ids=RUN_IDS)
def test_a_jump_the_wrong_way_does_not_fire(backend, method, tmp_path):
    """The same jump under a falling trigger: no event (the direction is respected at a jump)."""
    text = JUMP.read_text(encoding="utf-8").replace("when rising(", "when falling(")
    path = tmp_path / "falling.bg"
    path.write_text(text, encoding="utf-8")
    run = bgc.simulate(load_backend(bgc.compile_model(str(path)), backend, cache_dir=tmp_path), 2.0,
                       method=method, rtol=1e-10, atol=1e-12)
    assert _fired(run) == [] and run.modes[-1, 0] == 0.0


@pytest.mark.parametrize(("backend", "method"), RUNS, ids=RUN_IDS)
def test_a_jump_that_stays_short_of_zero_fires_later_at_the_crossing(jump_system, backend, method, tmp_path):
    """t_s = 0.25 set at run time: the function jumps from -2.25 to -0.25 only, then p = 0.25 + 2 (t - 0.25)
    reaches 0.5 at t = 0.375, a crossing located inside the segment (to Brent's tolerance)."""
    run = bgc.simulate(load_backend(jump_system, backend, cache_dir=tmp_path), 2.0, parameters={"t_s": 0.25},
                       method=method, rtol=1e-10, atol=1e-12)
    assert [t for t, _ in _fired(run)] == [pytest.approx(0.375, abs=1e-9)]


@pytest.mark.parametrize(("backend", "method"), RUNS, ids=RUN_IDS)
def test_quarter_vehicle_breaks_away_at_the_end_of_the_road_step(backend, method, tmp_path):
    """A road step of 5 cm over 10 ms at t = 0.5 s: the strut's stiction force jumps past the 500 N
    threshold at the step itself; then stick, slip and stick again at the driver's instants
    (4 decimals, as the driver's run reports them)."""
    system = bgc.compile_model(str(ROOT / "models" / "quarter_vehicle.bg"))
    # rodas4 at atol 1e-11: just after the breakaway the strut's friction F_s sign(v1 - v2) is 0 at the
    # step's start (v1 = v2) and +-F_s at every stage, and a Rosenbrock method's error estimate of that
    # jump is O(h F_s): below atol 1e-12 on the chassis momentum (0 at rest) only for steps under the
    # time resolution.  dopri5's estimate weighs f(t0) by 71/57600 and copes.
    atol = 1e-11 if method == "rodas4" else 1e-12
    run = bgc.simulate(load_backend(system, backend, cache_dir=tmp_path), 1.0,
                       parameters={"t0": 0.5, "t1": 0.51, "u1": 0.05}, method=method, rtol=1e-10, atol=atol)
    fired = _fired(run)
    times = [t for t, _ in fired[:4]]
    assert times == pytest.approx([0.5, 0.7187, 0.7252, 0.9123], abs=5e-5)
    kinds = ["breakaway" if "lambda_stick" in name else "stick" for _, name in fired[:4]]
    assert kinds == ["breakaway", "stick", "breakaway", "stick"]
