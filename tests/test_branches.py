"""Discontinuous functions of the state held on their branch, their switching surfaces events.

``bgc.equations.branches`` gives every switching surface (``v`` of ``sign(v)``, ``a - b`` of
``min(a, b)``, ``x - lo`` and ``x - hi`` of ``limit``) a held side (a mode) and a crossing event;
the simulators switch the side at the crossing and re-read every side after each event instant.
What is checked, on the three runs (the Python module and the C library stepped by scipy's LSODA,
the C runtime):

- integrals of abs, sign, min, max, limit and step of x = t - 1 against their closed forms, to
  1e-8 absolute at rtol 1e-10, atol 1e-12 (the integrands are polynomials of degree <= 1 between
  the kinks, so an integrator that stops at each kink is exact to its rounding and tolerance:
  measured 3e-11 for LSODA, 2e-15 for the runtime), and each surface's crossing located at its
  instant to 1e-9 s;
- a spring-mass with Coulomb friction F sign(v) against its closed form (half cosines about
  +-F/k, the amplitude dropping by 2F/k per half period): the friction reverses at t = n pi, to
  1e-8 s, and x follows the closed form to 1e-7 (relative to an amplitude of 1);
- the quarter vehicle: the friction's surface crosses where v1 - v2 does in the slip mode (the
  crossings of the model's own crossing(v1 - v2) event, whose guard is false there), and holding
  the friction on its branch takes fewer rejected steps in the C runtime than evaluating it
  directly (``noevent``, the opt-out: no held branch and no event; the same breakaway and stick
  instants to 1e-5 s);
- the opt-out in the language, its units, and that the held sides stay out of a result's modes.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

import bgc
from bgc.build import load_backend
from bgc.inputs import InputSignals

ROOT = Path(__file__).resolve().parent.parent
MODELS = ROOT / "tests" / "models" / "branches"
VEHICLE = ROOT / "models" / "quarter_vehicle.bg"
RUNS = [("python", "LSODA"), ("c", "LSODA"), ("c", "native")]
RUN_IDS = ["python", "c", "c-native"]
TOLERANCES = dict(rtol=1e-10, atol=1e-12)


@pytest.fixture(scope="module")
def kinks():
    return bgc.compile_model(str(MODELS / "kinks.bg"))


@pytest.fixture(scope="module")
def coulomb():
    return bgc.compile_model(str(MODELS / "coulomb.bg"))


def _kinks_closed_form(t: np.ndarray) -> dict[str, np.ndarray]:
    """The integrals from 0 of each function of x = s - 1 (lo = -0.5, hi = 0.5)."""
    middle = -0.25 + ((t - 1) ** 2 - 0.25) / 2  # the integral of x from 0.5, after -0.5 * 0.5
    return {"y_abs": np.where(t <= 1, t - t**2 / 2, 0.5 + (t - 1) ** 2 / 2),
            "y_sign": np.where(t <= 1, -t, t - 2),
            "y_min": np.where(t <= 1.5, t**2 / 2 - t, -0.375 + 0.5 * (t - 1.5)),
            "y_max": np.where(t <= 0.5, -0.5 * t, middle),
            "y_limit": np.where(t <= 0.5, -0.5 * t, np.where(t <= 1.5, middle, -0.25 + 0.5 * (t - 1.5))),
            "y_step": np.maximum(t - 1.25, 0.0)}


def test_every_function_of_a_state_gets_a_surface(kinks):
    """abs and sign of x share one surface; limit has two; the held sides follow the model's modes."""
    held = [m for m in kinks.modes if m.branch]
    assert [m.name for m in held] == [f"branch[{k}]" for k in range(1, 7)]
    surfaces = [str(e.function) for e in kinks.events]
    assert surfaces == ["x", "hi - x", "lo - x", "-lo + x", "-hi + x", "x - 1/4"]
    assert all(e.branch is not None for e in kinks.events)


@pytest.mark.parametrize(("backend", "method"), RUNS, ids=RUN_IDS)
def test_kinks_against_their_closed_forms(kinks, backend, method, tmp_path):
    run = bgc.simulate(load_backend(kinks, backend, cache_dir=tmp_path), 3.0, method=method, **TOLERANCES)
    for name, expected in _kinks_closed_form(run.t).items():
        assert np.abs(run[name] - expected).max() <= 1e-8, name
    instants = sorted(e.t for e in run.switches if e.fired)
    assert instants == pytest.approx([0.5, 0.5, 1.0, 1.25, 1.5, 1.5], abs=1e-9)
    assert run.events == []  # the crossings are the simulator's, not the model's events
    assert run.mode_names == () and run.modes.shape == (len(run.t), 0)  # the held sides are not in the result


def _coulomb_closed_form(t: np.ndarray, x0: float = 1.0, friction: float = 0.1) -> np.ndarray:
    """x(t) for m = k = 1: on the n-th half period, a cosine about (-1)^n F from the last turning point."""
    x = np.empty_like(t)
    turning = x0
    for n in range(int(t.max() // math.pi) + 1):
        centre = friction if n % 2 == 0 else -friction
        inside = (t >= n * math.pi) & (t <= (n + 1) * math.pi)
        x[inside] = centre + (turning - centre) * np.cos(t[inside] - n * math.pi)
        turning = 2 * centre - turning
    return x


@pytest.mark.parametrize(("backend", "method"), RUNS, ids=RUN_IDS)
def test_coulomb_friction_reverses_at_every_half_period(coulomb, backend, method, tmp_path):
    """From rest at x = 1 the friction reverses at pi, 2 pi, 3 pi, 4 pi (the mass sticks at 5 pi,
    where the spring's force 0 is below F: the run ends before)."""
    run = bgc.simulate(load_backend(coulomb, backend, cache_dir=tmp_path), 4.5 * math.pi, method=method,
                       **TOLERANCES)
    assert [e.t for e in run.switches] == pytest.approx([math.pi * n for n in (1, 2, 3, 4)], abs=1e-8)
    assert {e.name for e in run.switches} == {"sign(b3.f) in R element 'friction'"}
    assert np.abs(run["x"] - _coulomb_closed_form(run.t)).max() <= 1e-7


def test_noevent_opts_out(tmp_path):
    """noevent(sign(f)): evaluated directly, no held side, no event; the same numbers to the tolerance."""
    text = (MODELS / "coulomb.bg").read_text(encoding="utf-8").replace("F * sign(f)", "F * noevent(sign(f))")
    path = tmp_path / "coulomb_noevent.bg"
    path.write_text(text, encoding="utf-8")
    system = bgc.compile_model(str(path))
    assert system.events == () and not any(m.branch for m in system.modes)
    model = load_backend(system, "python", cache_dir=tmp_path)
    assert model.EVENT_BRANCHES == ()
    run = bgc.simulate(model, 4.5 * math.pi, **TOLERANCES)
    assert run.switches == []
    assert np.abs(run["x"] - _coulomb_closed_form(run.t)).max() <= 1e-6  # direct sign: steps straddle the reversals


def _native_counts(system, tmp_path) -> tuple[int, ...]:
    """(steps, rejected, aimed, breaks, events, rhs calls) of a 2 s C-runtime run at rtol 1e-8, atol 1e-10."""
    model = load_backend(system, "c", cache_dir=tmp_path)
    p = model.default_parameters()
    status, message, counts = model.run(0.0, 2.0, model.x0(p), p, model.initial_modes(), 1e-8, 1e-10,
                                        np.linspace(0.0, 2.0, 101), InputSignals(model, None, p).tables(),
                                        lambda *row: False, lambda *event: False)
    assert status == 0, message
    return tuple(counts)


@pytest.fixture(scope="module")
def vehicle():
    return bgc.compile_model(str(VEHICLE))


@pytest.mark.parametrize(("backend", "method"), RUNS, ids=RUN_IDS)
def test_the_vehicle_friction_switches_where_the_relative_velocity_crosses(vehicle, backend, method, tmp_path):
    """In the first slip (from the breakaway at 0.0011 s to the stick at 0.5147 s) v1 - v2 crosses
    zero once, where the strut does not stick (|lambda| > F_s): the friction's held side switches
    there, located to the tolerance.  Every other switch is at an instant of the model's own events
    (a stick, or a breakaway whose slip starts on the other side than the one last held)."""
    run = bgc.simulate(load_backend(vehicle, backend, cache_dir=tmp_path), 2.0, method=method, rtol=1e-8, atol=1e-10)
    fired = [e.t for e in run.events if e.fired]
    assert fired[:2] == pytest.approx([0.0010737, 0.5147], abs=1e-4)
    switches = [e.t for e in run.switches]
    assert {e.name for e in run.switches} == {"sign(b13.f) in R element 'slip'"}
    slip = (run.t > fired[0]) & (run.t < fired[1]) & (np.abs(run["v_rel"]) > 1e-9)  # not the rounding at the start
    t, v = run.t[slip], run["v_rel"][slip]
    (change,) = np.nonzero(np.sign(v[1:]) != np.sign(v[:-1]))[0]
    inside = [s for s in switches if fired[0] + 1e-9 < s < fired[1] - 1e-9]
    assert len(inside) == 1 and t[change] <= inside[0] <= t[change + 1]
    assert inside[0] == pytest.approx(0.11540544, abs=1e-6)
    assert all(min(abs(s - f) for f in fired) <= 1e-9 for s in switches if s not in inside)


def test_holding_the_friction_takes_fewer_rejected_steps(vehicle, tmp_path):
    """The same run with the friction evaluated directly (noevent): its stages past the zero of
    v1 - v2 see the force reversed, and steps are rejected (measured: 91 rejected against 27)."""
    text = VEHICLE.read_text(encoding="utf-8").replace("e = F_s * sign(f)", "e = F_s * noevent(sign(f))")
    path = tmp_path / "quarter_vehicle.bg"
    path.write_text(text, encoding="utf-8")
    direct = bgc.compile_model(str(path))
    held_counts, direct_counts = _native_counts(vehicle, tmp_path), _native_counts(direct, tmp_path)
    assert 2 * held_counts[1] < direct_counts[1]
    assert held_counts[5] < direct_counts[5]  # and fewer right-hand sides
    held_run = bgc.simulate(load_backend(vehicle, "c", cache_dir=tmp_path), 2.0)
    direct_run = bgc.simulate(load_backend(direct, "c", cache_dir=tmp_path), 2.0)
    assert [e.t for e in held_run.events if e.fired] == pytest.approx([e.t for e in direct_run.events if e.fired],
                                                                      abs=1e-5)


def test_a_held_side_says_what_it_holds(coulomb):
    """The mode's description and the event's name: the function and the relation it is in."""
    assert [m.description for m in coulomb.modes] == ["held side of sign(b3.f) in R element 'friction'"]
    assert [m.initial for m in coulomb.modes] == [0.0]  # not held until the run reads it from x0


def test_piecewise_comparisons_are_held(tmp_path):
    """piecewise(x > 0.75, 2, 0) of x = t - 1: its comparison is held, its surface x - 0.75 crosses
    at t = 1.75, and the integral is 2 (t - 1.75) after (1e-8, as the kinks)."""
    path = tmp_path / "pieces.bg"
    path.write_text('model pieces "a held comparison"\n  der(x) = 1\n  init x = -1\n'
                    '  der(y) = piecewise(x > 0.75, 2, 0)\nend\n', encoding="utf-8")
    system = bgc.compile_model(str(path))
    assert [str(e.function) for e in system.events] == ["x - 3/4"]
    for backend, method in RUNS:
        run = bgc.simulate(load_backend(system, backend, cache_dir=tmp_path), 3.0, method=method, **TOLERANCES)
        assert [e.t for e in run.switches] == pytest.approx([1.75], abs=1e-9)
        assert np.abs(run["y"] - 2 * np.maximum(run.t - 1.75, 0.0)).max() <= 1e-8



@pytest.mark.parametrize(("backend", "method"), [("python", "RK45"), ("python", "DOP853"), ("c", "LSODA"),
                                                 ("c", "native"), ("c", "rodas4")])
def test_a_surface_that_jumps_across_its_bound_at_a_time_event_switches_there(backend, method, tmp_path):
    """The heat exchanger's set point steps at t = 1000 s, and the PID's output jumps past the valve's
    saturation bound there: the held side switches at 1000 s exactly, on every path (a scipy run
    took it where its first step after the time event ended, 1000.005 s, and drifted by 1e-3), and
    back at 1019.876 s.  1e-9 s: the time resolution at 1000 s; 1e-3 s for the second, located by
    each integrator's dense output at rtol 1e-8."""
    model = load_backend(bgc.compile_model(str(ROOT / "models" / "heat_exchanger.bg")), backend, cache_dir=tmp_path)
    result = bgc.simulate(model, 1100.0, parameters={"controlled": 1.0}, method=method, rtol=1e-8, atol=1e-10,
                          points=3)
    assert [e.name.split("(")[0] for e in result.switches] == ["limit", "limit"]
    assert result.switches[0].t == pytest.approx(1000.0, abs=1e-9)
    assert result.switches[1].t == pytest.approx(1019.876, abs=1e-3)
