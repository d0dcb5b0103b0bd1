"""Hybrid simulation and analysis against the seed chapter's numbers, through both backends.

Tolerances are those of ../shared/CASES.md for each quantity (stated per assertion); the runs use
rtol 1e-10 so that the integration error is far below them.
"""

from __future__ import annotations

import os
import struct
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from bgc.analysis import cycle_summary, frequency_response, linearize, transfer_function
from bgc.build import load_backend
from bgc.pipeline import compile_file
from bgc.simulate import SimulationError, simulate

ROOT = Path(__file__).resolve().parents[1]
BACKENDS = ["python", "c"]


def model(name: str, backend: str):
    return load_backend(ROOT / "generated" / name, backend)


@pytest.mark.parametrize("backend", BACKENDS)
def test_shunt_motor_idle_and_loaded_steady_states(backend):
    idle = simulate(model("shunt_motor", backend), 20.0, parameters={"M_load": 0.0}, rtol=1e-10, atol=1e-10)
    assert idle["i_a"][-1] == pytest.approx(9.257, rel=5e-4)  # eq. 12.16a, CASES 0.0005 rel
    assert idle["omega"][-1] == pytest.approx(172.4, rel=5e-4)  # eq. 12.16b
    loaded = simulate(model("shunt_motor", backend), 30.0, rtol=1e-10, atol=1e-10)
    assert loaded["i_a"][-1] == pytest.approx(87.621, rel=1e-4)  # loaded steady state, CASES
    assert loaded["omega"][-1] == pytest.approx(116.613, rel=1e-4)
    assert loaded.at("omega", 2.5) == pytest.approx(172.459, rel=1e-4)  # just before the load step


@pytest.mark.parametrize("backend", BACKENDS)
def test_clutch_locks_at_t1_with_the_common_speed_and_moment(backend):
    run = simulate(model("clutch", backend), 10.0, rtol=1e-11, atol=1e-11)
    fired = [e for e in run.events if e.fired]
    assert len(fired) == 1
    t1 = fired[0].t
    assert t1 == pytest.approx(7.142857142857143, abs=1e-6)  # eq. 12.37, event time to 1e-6 s
    assert run.at("omega1", t1) == pytest.approx(271.43, rel=1e-4)
    assert run.at("omega2", t1) == pytest.approx(271.43, rel=1e-4)
    assert run["M"][-1] == pytest.approx(166.7, rel=5e-4)  # eq. 12.40
    assert run["omega1"][-1] == pytest.approx(366.667, rel=1e-4)  # omega at t = 10 s
    assert run["omega1"][-1] == pytest.approx(run["omega2"][-1], rel=1e-9)


@pytest.mark.parametrize("backend", BACKENDS)
@pytest.mark.parametrize("r_on, u_mean, i_mean, i_min, i_max", [
    (0.0, 70.0, 1.4, 1.18846, 1.61142),
    (0.1, 69.8603, 1.39721, 1.18564, 1.60859),
])
def test_buck_converter_cycle_means_slopes_and_ripple(backend, r_on, u_mean, i_mean, i_min, i_max):
    T, alpha = 1e-3, 0.7
    run = simulate(model("buck_converter", backend), 0.1, parameters={"R_on": r_on}, method="RK45",
                   rtol=1e-10, atol=1e-12, points=40001)
    i_L, u_C = cycle_summary(run, "i_L", T), cycle_summary(run, "u_C", T)
    assert u_C.mean == pytest.approx(u_mean, rel=1e-3)  # eq. 12.48 (R_on = 0), CASES 0.1 % / 0.5 %
    assert i_L.mean == pytest.approx(i_mean, rel=1e-3)  # eq. 12.49
    assert i_L.minimum == pytest.approx(i_min, rel=5e-3)
    assert i_L.maximum == pytest.approx(i_max, rel=5e-3)
    assert i_L.ripple / 2 == pytest.approx(0.211478, rel=1e-2)  # eq. 12.53: about 0.21 A
    assert u_C.ripple == pytest.approx(1.0588, rel=5e-2)  # eq. 12.54: about 1.05 V
    t0 = 0.1 - T
    on_slope = (run.at("i_L", t0 + alpha * T) - run.at("i_L", t0)) / (alpha * T)
    off_slope = (run.at("i_L", 0.1) - run.at("i_L", t0 + alpha * T)) / ((1 - alpha) * T)
    assert on_slope == pytest.approx(600, rel=1e-2)  # eq. 12.51 (604.2 from the equations)
    assert off_slope == pytest.approx(-1400, rel=1e-2)  # eq. 12.52 (-1409.9)
    if r_on == 0.1:  # the exact periodic steady state at the start of a period, CASES 1e-5 / 1e-6
        assert run["i_L"][-1] == pytest.approx(1.18564, rel=1e-5)
        assert run["u_C"][-1] == pytest.approx(70.1121, rel=1e-6)


def test_pendulum_positive_pole_from_the_linearised_bond_graph():
    system = compile_file(str(ROOT / "models" / "inverted_pendulum.bg"))
    lin = linearize(system, ["F"], ["phi_dev"], at={"phi": np.pi / 2})
    poles = lin.eigenvalues.real
    assert poles.max() == pytest.approx(5.087, rel=1e-3)  # 12.13; 5.08353 with J = m(2l)^2/12
    np.testing.assert_allclose(sorted(poles), [-9.70152, -4.42149, 0.0, 5.08353], atol=1e-4)
    tf = transfer_function(lin, "F", "phi_dev")
    np.testing.assert_allclose(tf.cancelled, [0.0], atol=1e-8)  # the pole at the origin cancels
    assert 0.0 not in np.round(tf.poles.real, 8)


def test_linearize_without_inputs_or_outputs_gives_the_state_matrix_alone():
    system = compile_file(str(ROOT / "models" / "inverted_pendulum.bg"))
    lin = linearize(system, [], [], at={"phi": np.pi / 2})
    assert lin.B.shape == (4, 0) and lin.C.shape == (0, 4) and lin.D.shape == (0, 0)
    np.testing.assert_allclose(sorted(lin.eigenvalues.real), [-9.70152, -4.42149, 0.0, 5.08353], atol=1e-4)


@pytest.mark.parametrize("backend", BACKENDS)
def test_pendulum_pole_from_the_jacobian_of_the_compiled_model(backend):
    compiled = load_backend(ROOT / "generated" / "inverted_pendulum", backend)
    p, modes = compiled.default_parameters(), compiled.initial_modes()
    x = compiled.x0(p)
    assert x[list(compiled.STATE_NAMES).index("phi")] == pytest.approx(np.pi / 2)
    eigenvalues = np.linalg.eigvals(compiled.jacobian(0.0, x, compiled.default_inputs(0.0, p), p, modes))
    assert eigenvalues.real.max() == pytest.approx(5.08353, rel=1e-5)


def test_seismometer_lower_corner_frequency():
    system = compile_file(str(ROOT / "models" / "piezo_seismometer.bg"))
    lin = linearize(system, ["a_g"], ["u_a"], at={})
    omega = np.logspace(-3, 2, 2001)
    magnitude, _ = frequency_response(lin, "a_g", "u_a", omega)
    mid = magnitude[np.argmin(np.abs(omega - 20.0))]
    corner = np.interp(mid - 3.0103, magnitude[omega < 20], omega[omega < 20])
    assert corner == pytest.approx(0.2, rel=1e-2)  # omega_c = 1/tau = 0.2 1/s (tau inferred: 5 s)


def test_unknown_parameter_is_a_user_error():
    with pytest.raises(SimulationError, match="unknown parameter 'nope'"):
        simulate(model("shunt_motor", "python"), 1.0, parameters={"nope": 1.0})


def test_simulate_command_writes_csv_and_a_png_of_the_requested_size(tmp_path):
    csv_path, png_path = tmp_path / "run.csv", tmp_path / "run.png"
    result = subprocess.run(
        [sys.executable, "-m", "bgc", "simulate", "models/shunt_motor.bg", "--t-end", "5", "--vars", "omega", "i_a",
         "--out", str(csv_path), "--plot", str(png_path)], cwd=ROOT, capture_output=True, text=True,
        env=dict(os.environ, MPLBACKEND="Agg"))
    assert result.returncode == 0, result.stderr
    assert "final values at t = 5 s:" in result.stdout
    rows = csv_path.read_text().splitlines()
    assert rows[0] == "t [s],omega [rad/s],i_a [A]" and len(rows) == 1002
    data = png_path.read_bytes()
    assert data[:8] == b"\x89PNG\r\n\x1a\n"
    width, height = struct.unpack(">II", data[16:24])
    assert (width, height) == (960, 640)


def test_zeno_bouncing_ball_is_reported_as_chattering():
    system = compile_file(str(ROOT / "tests" / "models" / "zeno.bg"))
    ball = load_backend(system, "python")
    with pytest.raises(SimulationError, match=r"chattering: when falling\(h\) .*happened 16 times.* near t = 1\.354"):
        simulate(ball, 3.0, method="RK45")


def _bgc(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "bgc", *args], cwd=ROOT, capture_output=True, text=True)


def test_steady_command_finds_the_loaded_shunt_motor_state():
    result = _bgc("steady", "models/shunt_motor.bg", "--t-end", "30")
    assert result.returncode == 0, result.stderr
    values = {line.split()[0]: float(line.split()[1]) for line in result.stdout.splitlines()[1:]}
    assert values["omega"] == pytest.approx(116.613, rel=1e-5)  # CASES: loaded steady state
    assert values["i_a"] == pytest.approx(87.621, rel=1e-5)


def test_steady_command_gives_cycle_mean_and_ripple_of_the_buck_converter():
    result = _bgc("steady", "models/buck_converter.bg", "--t-end", "0.1", "--method", "RK45", "--points", "20001",
                  "--rtol", "1e-10", "--atol", "1e-12")
    assert result.returncode == 0, result.stderr
    rows = {line.split()[0]: line.split()[1:] for line in result.stdout.splitlines()[2:]}
    assert float(rows["u_C"][0]) == pytest.approx(69.8603, rel=1e-3)  # mean, R_on = 0.1
    assert float(rows["i_L"][1]) == pytest.approx(0.422957, rel=1e-2)  # peak-to-peak ripple


def test_linearize_command_reports_poles_and_the_cancellation():
    result = _bgc("linearize", "models/inverted_pendulum.bg", "--input", "F", "--output", "phi_dev")
    assert result.returncode == 0, result.stderr
    assert "poles: -9.70152, -4.42149, 5.08353" in result.stdout
    assert "cancelled pole-zero pairs: 0" in result.stdout


def test_bode_command_prints_the_seismometer_corner():
    result = _bgc("bode", "models/piezo_seismometer.bg", "--input", "a_g", "--output", "u_a",
                  "--from", "0.2", "--to", "20", "--count", "3")
    assert result.returncode == 0, result.stderr
    rows = [line.split() for line in result.stdout.splitlines()[1:]]
    corner, mid = float(rows[0][1]), float(rows[2][1])
    assert corner - mid == pytest.approx(-3.0103, abs=0.05)  # -3 dB at omega_c = 0.2 1/s
    assert float(rows[0][2]) == pytest.approx(45.0, abs=1.0)  # phase +45 deg at the corner (CASES)


def test_spectrum_command_finds_the_rotor_excitation_and_resonance():
    result = _bgc("spectrum", "models/unbalanced_rotor.bg", "--var", "y1", "--t-end", "100", "--peaks", "2",
                  "--points", "8001", "--backend", "c")
    assert result.returncode == 0, result.stderr
    peaks = sorted(float(line.split()[2]) for line in result.stdout.splitlines()[1:])
    assert peaks[0] == pytest.approx(1.992, rel=0.03)  # excitation near omega_m (CASES: 0.03 rel)
    assert peaks[1] == pytest.approx(4.0, rel=0.03)  # resonance near omega_0 = sqrt(k/(m1+m2))


def test_seismometer_upper_corner_near_the_crystal_resonance():
    system = compile_file(str(ROOT / "models" / "piezo_seismometer.bg"))
    lin = linearize(system, ["a_g"], ["u_a"], at={})
    omega = np.logspace(3, 6, 3001)
    magnitude, _ = frequency_response(lin, "a_g", "u_a", omega)
    mid = frequency_response(lin, "a_g", "u_a", np.array([20.0]))[0][0]
    upper = omega[np.argmax((magnitude < mid - 3.0103) & (omega > 2 * np.pi * 1e4))]
    assert upper == pytest.approx(79923.4, rel=2e-3)  # CASES: 1.272 omega0 for zeta = 0.5


@pytest.mark.parametrize("backend", BACKENDS)
def test_seismometer_amplifier_pole_in_the_compiled_jacobian(backend):
    """The lower corner 0.2 1/s is the charge amplifier's pole -1/tau, seen by both backends."""
    compiled = load_backend(ROOT / "generated" / "piezo_seismometer", backend)
    p, modes = compiled.default_parameters(), compiled.initial_modes()
    x, u = compiled.x0(p), compiled.default_inputs(0.0, p)
    eigenvalues = np.linalg.eigvals(compiled.jacobian(0.0, x, u, p, modes))
    pole = eigenvalues[np.argmin(np.abs(eigenvalues + 0.2))]
    # 1e-4: the finite op-amp gain shifts the ideal pole -1/tau by about 5e-6 relative
    assert pole.real == pytest.approx(-0.2, rel=1e-4) and abs(pole.imag) < 1e-9


@pytest.mark.parametrize("backend", BACKENDS)
def test_quarter_vehicle_stick_slip_mode_log(backend):
    """CASES.md 12.7: breakaway at once, two short stick intervals, stuck for good from 1.43 s."""
    run = simulate(model("quarter_vehicle", backend), 5.0, method="RK45", rtol=1e-9, atol=1e-12, points=5001)
    log = [(e.t, e.modes[0]) for e in run.events if e.fired]
    expected = [(0.00107, 0), (0.51474, 1), (0.55914, 0), (1.02353, 1), (1.09492, 0), (1.43191, 1)]
    assert [b for _, b in log] == [b for _, b in expected]
    for (t, _), (t_chapter, _) in zip(log, expected, strict=True):
        assert t == pytest.approx(t_chapter, abs=1e-5)  # CASES.md lists the log to 5 decimals
    guard_false = [e for e in run.events if not e.fired]
    assert any(abs(e.t - 0.11541) < 1e-5 for e in guard_false)  # v1 = v2 but |lambda| > F_s: keeps slipping
